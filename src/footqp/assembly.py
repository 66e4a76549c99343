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

__all__ = [
    "AssembledFoot",
    "aponeurosis_constants",
    "assemble",
    "contact_hessian",
    "contact_linear",
    "floor_offsets",
    "moment_arms",
    "ray_angles",
]


def ray_angles(params: FootParameters, heel_height_cm) -> np.ndarray:
    """``theta_j`` (radians) of the ray frames for a heel raised by ``h`` (p. 991).

    The paper leaves the rule unstated; ``sin(theta_j) = h / (x_0j - x_R)`` (the
    heel contact at ``x_R`` is raised ``h`` above the head's floor contact)
    reproduces Table 1.  ``heel_angle_rule = "tan"`` gives the alternative.

    ``heel_height_cm`` may be an array: the result then has a last axis of 5.
    """
    h = np.asarray(heel_height_cm, dtype=float)
    span = params.head_x_cm - params.heel_x_cm
    # The heel cannot rise above the heel-to-head distance under either rule (the
    # foot would stand on its heads, vertical); the "tan" rule alone would accept any h.
    if np.any(h >= span.min()):
        rule = ("sin(theta_j) = h / (x_0j - x_R) < 1" if params.heel_angle_rule == "sin"
                else "tan rule: theta_j = atan(h / (x_0j - x_R)) < 45 deg")
        raise LoadCaseError(
            "heel_height_cm",
            float(np.max(h)) if h.ndim else float(h),
            f"must be below the heel-to-head distance {span.min():.3f} cm, the highest "
            f"heel the foot can reach ({rule})",
        )
    if params.heel_angle_rule == "tan":
        return np.arctan(h[..., None] / span)
    return np.arcsin(h[..., None] / span)


def moment_arms(params: FootParameters, theta: np.ndarray) -> np.ndarray:
    """``d_j = x_0j cos(theta_j) - y_v sin(theta_j)`` (eq. 2), non-dimensional."""
    sc = Scales(params.total_load_N, params.foot_length_cm)
    return sc.length(params.head_x_cm) * np.cos(theta) - sc.length(
        params.talus_load_y_cm
    ) * np.sin(theta)


def aponeurosis_constants(params: FootParameters) -> tuple[np.ndarray, np.ndarray]:
    """``(k_j, v_j)`` of eq. (4): ``k_j = E_p A_p L / (W l_pj)`` (eq. 29) and
    ``v_j = k_j delta_x_j / L`` (eq. 30), non-dimensional."""
    sc = Scales(params.total_load_N, params.foot_length_cm)
    lp = params.aponeurosis_lengths_cm
    k = sc.stiffness(params.aponeurosis_modulus_N_per_cm2 * params.aponeurosis_area_cm2 / lp)
    return k, k * sc.length(params.windlass_lever_cm)


def floor_offsets(params: FootParameters, beta_deg, support_cm=None) -> np.ndarray:
    """``Delta_j = z_j tan(beta) + s_j`` (eq. 3): the tilted floor under head ``j``,
    raised by the support ``s_j`` under that head (``LoadCase.floor_offset_cm``).

    ``beta_deg`` may be an array and ``support_cm`` ``(..., 5)``: the result then
    has a last axis of 5.
    """
    sc = Scales(params.total_load_N, params.foot_length_cm)
    delta = sc.length(params.head_z_cm) * np.tan(np.deg2rad(np.asarray(beta_deg, float)))[
        ..., None
    ]
    if support_cm is not None:
        delta = delta + sc.length(support_cm)
    return delta


def contact_hessian(A, B, C, D, theta, stiffness, kinematics: str) -> np.ndarray:
    """``H = P^T G P + diag(0, 1/k)`` of the complementary energy, batched.

    ``G = [[C, D], [-A, -B]]`` and ``[V; U] = P [R; T]`` with ``V = R cos(theta)``
    and ``U = T`` (``"paper"``) or ``U = R sin(theta) + T`` (``"exact"``, eq. 5).
    ``A..D`` are ``(..., 5, 5)``, ``theta`` ``(..., 5)``.  Written by blocks: the
    lower off-diagonal block is the transpose of the upper one (``D = -A^T``,
    ``B = B^T`` hold exactly), and the R block is symmetrised against rounding.
    """
    cos = np.cos(theta)
    ci, cj = cos[..., :, None], cos[..., None, :]
    RR = ci * C * cj
    RT = ci * D
    if kinematics == "exact":
        sin = np.sin(theta)
        si, sj = sin[..., :, None], sin[..., None, :]
        RR = RR + ci * D * sj - si * A * cj - si * B * sj
        RT = RT - si * B
    shape = np.broadcast_shapes(RR.shape, B.shape)[:-2]
    H = np.empty((*shape, 2 * N_RAYS, 2 * N_RAYS))
    H[..., :N_RAYS, :N_RAYS] = 0.5 * (RR + np.swapaxes(RR, -1, -2))
    H[..., :N_RAYS, N_RAYS:] = RT
    H[..., N_RAYS:, :N_RAYS] = np.swapaxes(RT, -1, -2)
    H[..., N_RAYS:, N_RAYS:] = -B + np.diag(1.0 / stiffness)
    return H


def contact_linear(delta, theta, stiffness, windlass) -> np.ndarray:
    """``g = [-Delta; -v theta / k]``: the linear term of the complementary energy."""
    delta, theta = np.asarray(delta, float), np.asarray(theta, float)
    shape = np.broadcast_shapes(delta.shape, theta.shape)
    return np.concatenate(
        [np.broadcast_to(-delta, shape), np.broadcast_to(-(windlass / stiffness) * theta,
                                                         shape)],
        axis=-1,
    )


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
        ``Delta_j = z_j tan(beta) + s_j``, the imposed height of the floor under head
        ``j`` relative to head 1 (eq. 3), ``s_j`` the support under head ``j``
        (``case.floor_offset_cm``).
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
    arm = moment_arms(params, theta)
    stiffness, windlass = aponeurosis_constants(params)
    delta = floor_offsets(params, case.beta_deg, case.floor_offset_cm)

    P = np.zeros((2 * N_RAYS, 2 * N_RAYS))
    P[:N_RAYS, :N_RAYS] = np.diag(np.cos(theta))  # V = R cos(theta)
    if case.kinematics == "exact":
        P[N_RAYS:, :N_RAYS] = np.diag(np.sin(theta))  # U = R sin(theta) + T
    P[N_RAYS:, N_RAYS:] = np.eye(N_RAYS)
    c = compliance
    H = contact_hessian(c.A, c.B, c.C, c.D, theta, stiffness, case.kinematics)
    g = contact_linear(delta, theta, stiffness, windlass)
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
