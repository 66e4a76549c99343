"""Assemble one foot under one load case: compliance, ray angles, aponeurosis, loads.

The result, :class:`AssembledFoot`, holds everything the formulations need, in
the paper's non-dimensional units (forces / W, lengths / L, moments / W L).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .compliance import DEFAULT_QUADRATURE_POINTS, Compliance, total_compliance
from .errors import LoadCaseError
from .loadcase import LoadCase
from .parameters import N_RAYS, FootParameters
from .units import Scales

__all__ = ["AssembledFoot", "assemble", "ray_angles"]


def ray_angles(params: FootParameters, heel_height_cm: float) -> np.ndarray:
    """``theta_j`` (radians) of the ray frames for a heel raised by ``h`` (p. 991).

    The paper leaves the rule unstated; ``sin(theta_j) = h / (x_0j - x_R)`` (the
    heel contact at ``x_R`` is raised ``h`` above the head's floor contact)
    reproduces Table 1.  ``heel_angle_rule = "tan"`` gives the alternative.
    """
    h = float(heel_height_cm)
    span = params.head_x_cm - params.heel_x_cm
    if params.heel_angle_rule == "tan":
        return np.arctan(h / span)
    if h >= span.min():
        raise LoadCaseError(
            "heel_height_cm",
            heel_height_cm,
            f"must be below the heel-to-head distance {span.min():.3f} cm "
            "(sin(theta_j) = h / (x_0j - x_R) <= 1)",
        )
    return np.arcsin(h / span)


@dataclass(frozen=True, eq=False)
class AssembledFoot:
    """A foot and a load case, assembled (non-dimensional).

    Attributes
    ----------
    params, case
        What was assembled.
    compliance
        ``A, B, C, D`` (eqs. 12-14).
    theta
        Ray angles ``theta_j`` (radians).
    arm
        ``d_j = x_0j cos(theta_j) - y_v sin(theta_j)``, moment arms of ``R_j`` (eq. 2).
    heel_arm
        ``x_R``, moment arm of ``R_0`` (eq. 2b).
    stiffness
        ``k_j = E_p A_p L / (W l_pj)`` (eq. 29).
    windlass
        ``v_j = E_p delta_x_j A_p / (W l_pj)`` (eq. 30); ``v_j theta_j`` is the
        windlass pre-tension of band ``j`` (eq. 4).
    delta
        ``Delta_j = z_j tan(beta)``, the imposed height of the floor under head ``j``
        relative to head 1 (eq. 3).
    force_map
        ``P`` with ``[V; U] = P [R; T]`` (eq. 5; without the ``R sin(theta)``
        term under ``"paper"`` kinematics).
    hessian
        ``H = P^T G P + diag(0, 1/k)``: the complementary energy's Hessian.
    linear
        ``g = [-Delta; -windlass theta / k]``: its linear term.
    """

    params: FootParameters
    case: LoadCase
    compliance: Compliance
    theta: np.ndarray
    arm: np.ndarray
    heel_arm: float
    stiffness: np.ndarray
    windlass: np.ndarray
    delta: np.ndarray
    force_map: np.ndarray
    hessian: np.ndarray
    linear: np.ndarray

    @property
    def scales(self) -> Scales:
        return Scales(self.params.total_load_N, self.params.foot_length_cm)

    @property
    def heel_down(self) -> bool:
        return self.case.heel_down

    @cached_property
    def contact_problem(self):
        """The contact QP (:func:`footqp.formulation.contact_qp`, checked), built once."""
        from .formulation import contact_qp

        return contact_qp(self)

    @property
    def pretension(self) -> np.ndarray:
        """``v_j theta_j``, the windlass term of eq. (4)."""
        return self.windlass * self.theta

    def head_displacements(self, R: np.ndarray, T: np.ndarray):
        """``(u, v, w)``: along ``x_j``, along ``y_j`` and vertical (eq. 3 in the chosen
        kinematics) displacements of the heads under ``R, T``."""
        VU = self.force_map @ np.concatenate([R, T])
        V, U = VU[:N_RAYS], VU[N_RAYS:]
        c = self.compliance
        u = c.A @ V + c.B @ U
        v = c.C @ V + c.D @ U
        # the vertical displacement that is work-conjugate to R (gradient of the energy)
        w = self.force_map[:N_RAYS, :N_RAYS].T @ v - self.force_map[N_RAYS:, :N_RAYS].T @ u
        return u, v, w


def assemble(
    params: FootParameters,
    case: LoadCase,
    *,
    n_points: int = DEFAULT_QUADRATURE_POINTS,
    compliance: Compliance | None = None,
) -> AssembledFoot:
    """Assemble ``params`` under ``case`` (eqs. 2-5, 12-14, 29-30).

    Parameters
    ----------
    compliance
        Reuse an already assembled compliance (it depends only on ``params``,
        ``case.alpha_deg``, ``case.metatarsals`` and ``case.metatarsal_model``).
    """
    if not isinstance(params, FootParameters):
        raise TypeError(f"params must be FootParameters, got {type(params).__name__}")
    if not isinstance(case, LoadCase):
        raise TypeError(f"case must be a LoadCase, got {type(case).__name__}")
    sc = Scales(params.total_load_N, params.foot_length_cm)
    if compliance is None:
        compliance = total_compliance(
            params,
            case.alpha_deg,
            metatarsals=case.metatarsals,
            metatarsal_model=case.metatarsal_model,
            n_points=n_points,
        )
    theta = ray_angles(params, case.heel_height_cm)
    cos, sin = np.cos(theta), np.sin(theta)
    x0 = sc.length(params.head_x_cm)
    arm = x0 * cos - sc.length(params.talus_load_y_cm) * sin
    lp = params.aponeurosis_lengths_cm
    stiffness = sc.stiffness(
        params.aponeurosis_modulus_N_per_cm2 * params.aponeurosis_area_cm2 / lp
    )
    windlass = stiffness * sc.length(params.windlass_lever_cm)
    delta = sc.length(params.head_z_cm) * np.tan(np.deg2rad(case.beta_deg))

    P = np.zeros((2 * N_RAYS, 2 * N_RAYS))
    P[:N_RAYS, :N_RAYS] = np.diag(cos)  # V = R cos(theta)
    if case.kinematics == "exact":
        P[N_RAYS:, :N_RAYS] = np.diag(sin)  # U = R sin(theta) + T
    P[N_RAYS:, N_RAYS:] = np.eye(N_RAYS)
    H = P.T @ compliance.G @ P
    H[N_RAYS:, N_RAYS:] += np.diag(1.0 / stiffness)
    H = 0.5 * (H + H.T)  # exact symmetry: G is symmetric up to rounding
    g = np.concatenate([-delta, -windlass * theta / stiffness])
    for a in (theta, arm, stiffness, windlass, delta, P, H, g):
        a.setflags(write=False)
    return AssembledFoot(
        params=params,
        case=case,
        compliance=compliance,
        theta=theta,
        arm=arm,
        heel_arm=float(sc.length(params.heel_x_cm)),
        stiffness=stiffness,
        windlass=windlass,
        delta=delta,
        force_map=P,
        hessian=H,
        linear=g,
    )
