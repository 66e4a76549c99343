"""Assemble one foot under one load case: compliance, ray angles, aponeurosis, loads.

The result, :class:`AssembledFoot`, holds everything the formulations need, in
the paper's non-dimensional units (forces / W, lengths / L, moments / W L).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .compliance import (
    DEFAULT_QUADRATURE_POINTS,
    Compliance,
    check_quadrature_points,
    joint_alphas,
    joint_compliance,
    metatarsal_compliance,
)
from .errors import LoadCaseError
from .loadcase import LoadCase
from .parameters import N_RAYS, FootParameters
from .units import Scales

__all__ = [
    "AssembledFoot",
    "FootTerms",
    "aponeurosis_constants",
    "assemble",
    "case_hessians",
    "check_supports",
    "contact_hessian",
    "contact_linear",
    "flexibility_hessian",
    "flexibility_matrix",
    "floor_offsets",
    "foot_terms",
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
            float(np.max(h)),
            f"must be below the heel-to-head distance {span.min():.3f} cm, the highest "
            f"heel the foot can reach ({rule})",
        )
    if params.heel_angle_rule == "tan":
        return np.arctan(h[..., None] / span)
    return np.arcsin(h[..., None] / span)


def moment_arms(params: FootParameters, theta: np.ndarray) -> np.ndarray:
    """``d_j = x_0j cos(theta_j) - y_v sin(theta_j)`` (eq. 2), non-dimensional."""
    t = foot_terms(params)
    return t.head_x * np.cos(theta) - t.talus_y * np.sin(theta)


def aponeurosis_constants(params: FootParameters) -> tuple[np.ndarray, np.ndarray]:
    """``(k_j, v_j)`` of eq. (4): ``k_j = E_p A_p L / (W l_pj)`` (eq. 29) and
    ``v_j = k_j delta_x_j / L`` (eq. 30), non-dimensional."""
    t = foot_terms(params)
    return t.stiffness, t.windlass


def _aponeurosis(params: FootParameters) -> tuple[np.ndarray, np.ndarray]:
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


def check_supports(params: FootParameters, support_cm, *, first_row: int | None = None):
    """Every support lower than its ray's heel-to-head distance ``x_0j - x_R`` (cm).

    A support that high would stand the ray on end (the bound the heel height has under
    the ``sin`` rule); the sign and lowest-is-0 rules are :func:`footqp.loadcase.
    check_floor_offsets`.  ``support_cm`` ``(5,)`` or ``(m, 5)``; ``first_row`` names the
    row of a batch in the error.
    """
    s = np.asarray(support_cm, float)
    span = np.asarray(params.head_x_cm, float) - float(params.heel_x_cm)
    bad = ~(s < span)  # NaN is refused earlier; keep it refused here too
    if np.any(bad):
        r, j = np.unravel_index(int(np.argmax(bad)), bad.shape) if s.ndim == 2 else (0, None)
        j = int(np.argmax(bad)) if j is None else int(j)
        row = "" if first_row is None else f"row {first_row + int(r)}: "
        raise LoadCaseError(
            "floor_offset_cm", float(np.reshape(s, (-1, N_RAYS))[r, j]),
            f"{row}head {j + 1}: a support at least as high as the ray's heel-to-head "
            f"distance (x_0{j + 1} - x_R = {span[j]:.4g} cm) is out of the foot's reach",
        )


def flexibility_matrix(A, B, C, D) -> np.ndarray:
    """``G = [[C, D], [D^T, -B]]`` (``..., 10, 10``): the work-conjugate flexibility.

    ``[v; -u] = G [V; U]`` (eqs. 13-14 with ``D = -A^T``, Maxwell-Betti): the lower
    off-diagonal block is written as the transpose of the upper one, so ``G`` is
    symmetric whenever ``B`` and ``C`` are.
    """
    shape = np.broadcast_shapes(np.shape(A), np.shape(B), np.shape(C), np.shape(D))[:-2]
    G = np.empty((*shape, 2 * N_RAYS, 2 * N_RAYS))
    G[..., :N_RAYS, :N_RAYS] = C
    G[..., :N_RAYS, N_RAYS:] = D
    G[..., N_RAYS:, :N_RAYS] = np.swapaxes(D, -1, -2)
    G[..., N_RAYS:, N_RAYS:] = -np.asarray(B)
    return G


def flexibility_hessian(G, theta, inv_stiffness, kinematics: str, *, cos=None, sin=None):
    """``H = P^T G P + diag(0, 1/k)`` from the flexibility ``G`` (:func:`flexibility_matrix`).

    The one formula of the contact Hessian: :func:`assemble`, :func:`contact_hessian`
    and :func:`footqp.solve_many` all come here, so a batch and a single case get
    the same numbers.  ``G`` is ``(..., 10, 10)`` and symmetric, ``theta`` ``(..., 5)``;
    ``cos``/``sin`` of ``theta`` may be passed when already known.

    With ``"paper"`` kinematics ``P = diag(cos theta, 1)``, so ``H = G * p p^T`` with
    ``p = [cos theta, 1]`` (symmetric exactly); with ``"exact"`` ``P`` also has the
    ``sin theta`` block (``U = R sin theta + T``, eq. 5) and ``P^T G P`` is
    symmetrised against rounding.
    """
    theta = np.asarray(theta, float)
    cos = np.cos(theta) if cos is None else cos
    sin = (np.sin(theta) if sin is None else sin) if kinematics == "exact" else None
    diag = np.zeros((2 * N_RAYS, 2 * N_RAYS))
    diag[_DIAG_T] = inv_stiffness
    return _hessian(G, _ray_scale(cos), sin, diag, kinematics)


def _force_map(p, sin, kinematics: str) -> np.ndarray:
    """``P`` of ``[V; U] = P [R; T]`` (eq. 5), batched, from ``p = [cos theta, 1]``:
    ``V = R cos(theta)`` and ``U = T`` (``"paper"``) or ``U = R sin(theta) + T``
    (``"exact"``)."""
    lead = p.shape[:-1]
    P = np.zeros((*lead, 4 * N_RAYS * N_RAYS))
    P[..., :: 2 * N_RAYS + 1] = p  # the diagonal
    if kinematics == "exact":
        # the diagonal of the lower-left block: entries (5 + i, i) of the 10 x 10
        P[..., 2 * N_RAYS * N_RAYS : 2 * N_RAYS * N_RAYS + (2 * N_RAYS + 1) * N_RAYS
          : 2 * N_RAYS + 1] = sin
    return P.reshape(*lead, 2 * N_RAYS, 2 * N_RAYS)


def _ray_scale(cos) -> np.ndarray:
    """``p = [cos theta, 1]`` (``..., 10``)."""
    p = np.ones((*cos.shape[:-1], 2 * N_RAYS))
    p[..., :N_RAYS] = cos
    return p


def _hessian(G, p, sin, diag, kinematics: str) -> np.ndarray:
    """:func:`flexibility_hessian` from ``p = [cos theta, 1]`` and ``diag = diag(0, 1/k)``."""
    if kinematics == "exact":
        P = _force_map(p, sin, kinematics)
        H = np.swapaxes(P, -1, -2) @ G @ P
        H = 0.5 * (H + np.swapaxes(H, -1, -2))
    else:
        H = G * (p[..., :, None] * p[..., None, :])
    H += diag
    return H


def contact_hessian(A, B, C, D, theta, stiffness, kinematics: str) -> np.ndarray:
    """``H = P^T G P + diag(0, 1/k)`` of the complementary energy, batched.

    ``G = [[C, D], [-A, -B]]`` and ``[V; U] = P [R; T]`` with ``V = R cos(theta)``
    and ``U = T`` (``"paper"``) or ``U = R sin(theta) + T`` (``"exact"``, eq. 5).
    ``A..D`` are ``(..., 5, 5)``, ``theta`` ``(..., 5)``.  The lower off-diagonal
    block of ``G`` is taken as the transpose of the upper one (``D = -A^T``,
    ``B = B^T`` hold exactly): see :func:`flexibility_hessian`.
    """
    return flexibility_hessian(flexibility_matrix(A, B, C, D), theta,
                               1.0 / np.asarray(stiffness, float), kinematics)


def contact_linear(delta, theta, stiffness, windlass) -> np.ndarray:
    """``g = [-Delta; -v theta / k]``: the linear term of the complementary energy."""
    delta, theta = np.asarray(delta, float), np.asarray(theta, float)
    shape = np.broadcast_shapes(delta.shape, theta.shape)
    return np.concatenate(
        [np.broadcast_to(-delta, shape), np.broadcast_to(-(windlass / stiffness) * theta,
                                                         shape)],
        axis=-1,
    )


#: index pairs of the T diagonal
_DIAG_T = (np.arange(N_RAYS, 2 * N_RAYS), np.arange(N_RAYS, 2 * N_RAYS))


# ------------------------------------------------------- per parameter set, once
def _readonly(*arrays):
    for a in arrays:
        a.setflags(write=False)


@dataclass(frozen=True, eq=False)
class FootTerms:
    """What assembly needs that depends only on the parameter set and the bone model.

    Built once per ``(params, metatarsals, metatarsal_model, n_points)`` by
    :func:`foot_terms` and kept on the (immutable) parameter object, so a new
    load case costs only what depends on the case: the joint constants, the heel
    height, the floor.  Non-dimensional; arrays read-only.

    Attributes
    ----------
    head_x, talus_y, heel_arm, head_z
        ``x_0j``, ``y_v``, ``x_R``, ``z_j`` (eqs. 2-3).
    span_cm, span_min_cm
        ``x_0j - x_R`` in cm (the heel rule's denominator) and its minimum.
    stiffness, windlass, inv_stiffness, windlass_over_k
        ``k_j``, ``v_j`` (eqs. 29-30), ``1/k_j`` and ``v_j/k_j``.
    joint_units
        ``(J, 4, 5, 5)``: ``a, b, c, d`` of each joint for ``alpha = 1`` rad per unit
        moment (eqs. 9-11); the joint compliance is linear in each joint's alpha.
    bone
        ``(4, 5, 5)``: ``a*, b*, c*, d*`` of the bones (zero when rigid).
    units
        ``(J, 200)``: per joint, ``joint_units`` flattened then its flexibility
        ``G`` (:func:`flexibility_matrix`) flattened; ``units_sum`` their sum over
        joints and ``bone_flat`` the bones' in the same layout, so one product
        ``alpha @ units + bone_flat`` gives a case's compliance and flexibility.
    """

    metatarsals: str
    metatarsal_model: str
    n_points: int
    head_x: np.ndarray
    talus_y: float
    heel_arm: float
    head_z: np.ndarray
    span_cm: np.ndarray
    span_min_cm: float
    stiffness: np.ndarray
    windlass: np.ndarray
    inv_stiffness: np.ndarray
    windlass_over_k: np.ndarray
    joint_units: np.ndarray
    bone: np.ndarray
    units: np.ndarray
    units_sum: np.ndarray
    bone_flat: np.ndarray
    #: arrays of a heel-down case (theta = 0), shared by every such case
    zeros: np.ndarray
    identity_map: np.ndarray
    inv_stiffness_diag: np.ndarray


class _Memo(dict):
    """A memo that pickles (and copies) as empty: what it holds is derived, so a
    parameter set sent to a worker process does not carry it along."""

    def __reduce__(self):
        return (_Memo, ())


def _memo(params: FootParameters) -> dict:
    """Per-instance memo of a parameter set (kept in its ``__dict__``; the set is frozen
    and its arrays read-only, so what is derived from it never goes stale, and
    ``params.replace(...)`` starts a fresh one)."""
    memo = params.__dict__.get("_footqp_memo")
    if memo is None:
        memo = _Memo()
        object.__setattr__(params, "_footqp_memo", memo)
    return memo


def foot_terms(
    params: FootParameters,
    metatarsals: str = "flexible",
    metatarsal_model: str = "printed",
    n_points: int = DEFAULT_QUADRATURE_POINTS,
) -> FootTerms:
    """The case-independent terms of ``params`` (:class:`FootTerms`), computed once.

    Memoized on the parameter object, keyed by ``(metatarsals, metatarsal_model,
    n_points)``: the bone compliances by quadrature (eqs. 6-8), the unit joint
    terms (eqs. 9-11), the aponeurosis constants (eqs. 29-30) and the scales.

    Raises
    ------
    LoadCaseError
        An unknown ``metatarsals`` or ``metatarsal_model``, or ``"printed"`` bones
        on a parameter set without them.
    """
    n_points = check_quadrature_points(n_points)
    memo = _memo(params)
    key = ("foot_terms", metatarsals, metatarsal_model, int(n_points))
    terms = memo.get(key)
    if terms is None:
        terms = memo[key] = _foot_terms(params, metatarsals, metatarsal_model, int(n_points))
    return terms


def _foot_terms(params, metatarsals, metatarsal_model, n_points) -> FootTerms:
    if metatarsals not in ("flexible", "rigid"):
        raise LoadCaseError("metatarsals", metatarsals, "must be 'flexible' or 'rigid'")
    sc = Scales(params.total_load_N, params.foot_length_cm)
    names = params.joint_names
    units = []
    for j in range(len(names)):
        e = np.zeros(len(names))
        e[j] = 1.0
        c = joint_compliance(params, e)
        units.append(np.stack([c.A, c.B, c.C, c.D]))
    joint_units = np.stack(units)  # (J, 4, 5, 5)
    if metatarsals == "flexible":
        c = metatarsal_compliance(params, metatarsal_model, n_points)
        bone = np.stack([c.A, c.B, c.C, c.D])
    else:
        metatarsal_compliance(params, metatarsal_model, n_points)  # validates the model
        bone = np.zeros((4, N_RAYS, N_RAYS))

    def layout(abcd):  # (..., 4, 5, 5) -> (..., 200): [a b c d | G]
        G = flexibility_matrix(abcd[..., 0, :, :], abcd[..., 1, :, :], abcd[..., 2, :, :],
                               abcd[..., 3, :, :])
        lead = abcd.shape[:-3]
        return np.concatenate([abcd.reshape(*lead, 100), G.reshape(*lead, 100)], axis=-1)

    k, v = _aponeurosis(params)
    span = params.head_x_cm - params.heel_x_cm
    n = 2 * N_RAYS
    inv_k = 1.0 / k
    diag_t = np.zeros((n, n))
    diag_t[_DIAG_T] = inv_k
    terms = FootTerms(
        metatarsals=metatarsals,
        metatarsal_model=metatarsal_model,
        n_points=n_points,
        head_x=sc.length(params.head_x_cm),
        talus_y=float(sc.length(params.talus_load_y_cm)),
        heel_arm=float(sc.length(params.heel_x_cm)),
        head_z=sc.length(params.head_z_cm),
        span_cm=np.array(span, float),
        span_min_cm=float(span.min()),
        stiffness=k,
        windlass=v,
        inv_stiffness=inv_k,
        windlass_over_k=v / k,
        joint_units=joint_units,
        bone=bone,
        units=layout(joint_units),
        units_sum=layout(joint_units.sum(axis=0)),
        bone_flat=layout(bone),
        zeros=np.zeros(N_RAYS),
        identity_map=np.eye(n),
        inv_stiffness_diag=diag_t,
    )
    _readonly(*(getattr(terms, f) for f in terms.__dataclass_fields__
                if isinstance(getattr(terms, f), np.ndarray)))
    return terms


def case_hessians(terms: FootTerms, alpha_rad, theta, kinematics: str) -> np.ndarray:
    """Contact Hessians ``(N, 10, 10)`` of ``N`` cases of one foot, batched.

    ``alpha_rad`` is ``(N,)`` (one alpha for every joint) or ``(N, J)`` (per joint),
    ``theta`` ``(N, 5)``.  The same arithmetic as :func:`assemble` (the flexibility
    ``alpha * units_sum + bones``, or ``alpha @ units + bones`` symmetrised, then
    :func:`flexibility_hessian`), so :func:`footqp.solve_many` and one-at-a-time
    solves start from the same numbers.
    """
    alpha_rad = np.asarray(alpha_rad, float)
    bone = terms.bone_flat[100:]
    if alpha_rad.ndim == 1:
        G = alpha_rad[:, None] * terms.units_sum[100:]
        G += bone
        G = G.reshape(-1, 10, 10)
    else:
        G = (alpha_rad @ terms.units[:, 100:] + bone).reshape(-1, 10, 10)
        G = 0.5 * (G + np.swapaxes(G, -1, -2))
    theta = np.asarray(theta, float)
    cos = np.cos(theta)
    sin = np.sin(theta) if kinematics == "exact" else None
    return _hessian(G, _ray_scale(cos), sin, terms.inv_stiffness_diag, kinematics)


def _alpha_rad(params: FootParameters, alpha_deg):
    """A case's joint constants in radians: a float (one for every joint) or a vector."""
    if type(alpha_deg) is float:  # LoadCase's normal form of one alpha for all joints
        return math.radians(alpha_deg)
    return joint_alphas(params, alpha_deg)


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

    What depends only on the parameter set (bone compliances, unit joint terms,
    aponeurosis constants, scales: :func:`foot_terms`) is computed once per
    parameter set and bone model; a new case costs one product for its joint
    constants plus its ray angles, floor and Hessian.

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
    t = foot_terms(params, case.metatarsals, case.metatarsal_model, n_points)
    if compliance is None:
        alpha = _alpha_rad(params, case.alpha_deg)
        if type(alpha) is float:
            flat = alpha * t.units_sum + t.bone_flat
            G = flat[100:].reshape(2 * N_RAYS, 2 * N_RAYS)
        else:
            flat = alpha @ t.units + t.bone_flat
            G = flat[100:].reshape(2 * N_RAYS, 2 * N_RAYS)
            G = 0.5 * (G + G.T)  # the product need not round both triangles alike
        abcd = flat[:100].reshape(4, N_RAYS, N_RAYS)
        abcd.setflags(write=False)
        compliance = Compliance._trusted(abcd[0], abcd[1], abcd[2], abcd[3])
    else:
        c = compliance
        G = flexibility_matrix(c.A, c.B, c.C, c.D)
    h = case.heel_height_cm
    kin = case.kinematics
    if h == 0.0:  # heel down: theta = 0, P = I
        theta, arm, P = t.zeros, t.head_x, t.identity_map
        H = G + t.inv_stiffness_diag
        g_t = t.zeros
    else:
        if h >= t.span_min_cm:  # out of reach under either heel rule
            ray_angles(params, h)  # raises the LoadCaseError
        if params.heel_angle_rule == "tan":
            theta = np.arctan(h / t.span_cm)
        else:
            theta = np.arcsin(h / t.span_cm)
        cos, sin = np.cos(theta), np.sin(theta)
        arm = t.head_x * cos - t.talus_y * sin
        p = _ray_scale(cos)
        H = _hessian(G, p, sin, t.inv_stiffness_diag, kin)
        P = _force_map(p, sin, kin)
        g_t = -t.windlass_over_k * theta
    delta = t.head_z * math.tan(math.radians(case.beta_deg))
    support = case.floor_offset_cm
    if any(support):
        check_supports(params, support)
        delta = delta + np.asarray(support, float) / params.foot_length_cm
    g = np.concatenate((-delta, g_t))
    for a in (theta, arm, delta, P, H, g):
        a.setflags(write=False)
    # the fields of AssembledFoot, set directly: the frozen dataclass's __init__ costs
    # as much as the rest of a heel-down assembly, and every value here is final
    foot = object.__new__(AssembledFoot)
    foot.__dict__.update(
        params=params, case=case, compliance=compliance, theta=theta, arm=arm,
        heel_arm=t.heel_arm, stiffness=t.stiffness, windlass=t.windlass, delta=delta,
        force_map=P, hessian=H, linear=g,
    )
    return foot


