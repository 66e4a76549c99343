"""Compliance of the rays: metatarsal beams (eqs. 6-8) and joints (eqs. 9-11).

The head displacements of the five rays are linear in the head forces (eq. 13-14)::

    u = A V + B U        (along +x_j, towards the toes)
    v = C V + D U        (along +y_j)

with ``V_j`` along ``+y_j`` and ``U_j`` along ``-x_j`` (eq. 5).  ``A = a + a*`` etc.
(eq. 12): ``a, b, c, d`` from the joints, ``a*, ...`` (diagonal) from the bones.

In work-conjugate form, ``[v; -u] = G [V; U]`` with ``G = [[C, D], [-A, -B]]``;
Maxwell-Betti reciprocity makes ``G`` symmetric positive semidefinite, i.e.
``D = -A^T``, ``B = B^T``, ``C = C^T`` (docs/model.md §4).  All matrices here are
non-dimensional (units of ``L / W``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from .errors import LoadCaseError
from .geometry import metatarsal_arcs, section_diameters, section_properties
from .parameters import N_RAYS, FootParameters
from .units import Scales

__all__ = [
    "DEFAULT_QUADRATURE_POINTS",
    "Compliance",
    "joint_alphas",
    "joint_compliance",
    "metatarsal_compliance",
    "printed_metatarsal_compliance",
    "section_metatarsal_compliance",
    "total_compliance",
]

#: Gauss-Legendre points per bone.  The integrands of (7)-(8) are smooth (ratios of
#: polynomials and trigonometric functions of s), so the rule converges
#: exponentially; 24 points agree with 200 to 5e-15 relative on the paper's foot
#: (``tests/test_compliance.py::test_quadrature_converges``).
DEFAULT_QUADRATURE_POINTS = 24
#: Most Gauss-Legendre points accepted (24 already agree with 200 to 5e-15; 10**7 points
#: would need terabytes).
MAX_QUADRATURE_POINTS = 1000


def check_quadrature_points(n_points) -> int:
    """``n_points`` as an int in ``1..MAX_QUADRATURE_POINTS``, else :class:`SolverSettingError`.

    Booleans and floats are refused rather than truncated (``2.5`` is not 2, ``True``
    is not 1).
    """
    from .errors import SolverSettingError

    if (isinstance(n_points, (bool, np.bool_)) or not isinstance(n_points, (int, np.integer))
            or not 1 <= n_points <= MAX_QUADRATURE_POINTS):
        raise SolverSettingError(
            "n_points", n_points,
            f"must be an integer in 1..{MAX_QUADRATURE_POINTS} (Gauss-Legendre points of "
            "the section model, eqs. 6-8)",
        )
    return int(n_points)


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Compliance:
    """The 5 x 5 compliance matrices ``A, B, C, D`` of eqs. (13)-(14), non-dimensional."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray

    def __post_init__(self):
        for name in "ABCD":
            m = _readonly(getattr(self, name))
            if m.shape != (N_RAYS, N_RAYS):
                raise ValueError(f"compliance matrix {name} must be 5 x 5, got {m.shape}")
            object.__setattr__(self, name, m)

    @classmethod
    def _trusted(cls, A, B, C, D) -> Compliance:
        """From read-only 5 x 5 float arrays, without the copies and checks (internal:
        :func:`footqp.assembly.assemble` builds them so)."""
        obj = object.__new__(cls)
        obj.__dict__.update(A=A, B=B, C=C, D=D)
        return obj

    @classmethod
    def zero(cls) -> Compliance:
        z = np.zeros((N_RAYS, N_RAYS))
        return cls(z, z, z, z)

    def __add__(self, other: Compliance) -> Compliance:
        return Compliance(
            self.A + other.A, self.B + other.B, self.C + other.C, self.D + other.D
        )

    @property
    def G(self) -> np.ndarray:
        """Work-conjugate flexibility ``[[C, D], [-A, -B]]`` (10 x 10): ``[v; -u] = G [V; U]``."""
        return np.block([[self.C, self.D], [-self.A, -self.B]])

    def symmetry_error(self) -> float:
        """``max(|D + A^T|, |B - B^T|, |C - C^T|)``: zero for a reciprocal structure."""
        return float(
            max(
                np.abs(self.D + self.A.T).max(),
                np.abs(self.B - self.B.T).max(),
                np.abs(self.C - self.C.T).max(),
            )
        )

    def as_dict(self) -> dict[str, list[list[float]]]:
        return {k: getattr(self, k).tolist() for k in "ABCD"}


# --------------------------------------------------------------------- joints
def joint_alphas(
    params: FootParameters, alpha_deg: float | Sequence[float] | Mapping[str, float] | None
) -> np.ndarray:
    """Per-joint ``alpha_nj`` in radians per unit moment, in ``params.joint_names`` order.

    Parameters
    ----------
    alpha_deg
        Degrees of joint rotation per moment ``W L``: one number for every joint
        (the paper's assumption, p. 995), one per joint in ``params.joint_names``
        order, a mapping from joint name (unlisted joints take
        ``params.joint_alpha_deg_per_WL`` or raise), or ``None`` to use the
        parameter set's ``joint_alpha_deg_per_WL``.
    """
    names = params.joint_names
    defaults = params.joint_alpha_deg_per_WL
    if alpha_deg is None:
        if defaults is None:
            raise LoadCaseError(
                "alpha_deg",
                None,
                f"no alpha given and parameter set {params.name!r} has no joint_alpha_deg_per_WL",
            )
        values = [defaults[n] for n in names]
    elif isinstance(alpha_deg, Mapping):
        unknown = set(alpha_deg) - set(names)
        if unknown:
            raise LoadCaseError(
                "alpha_deg", dict(alpha_deg), f"unknown joints {sorted(unknown)}; "
                f"joints are {list(names)}"
            )
        values = []
        for n in names:
            if n in alpha_deg:
                values.append(alpha_deg[n])
            elif defaults is not None:
                values.append(defaults[n])
            else:
                raise LoadCaseError(
                    "alpha_deg", dict(alpha_deg), f"no value for joint {n!r} and no default"
                )
    elif np.ndim(alpha_deg) == 0:
        values = [alpha_deg] * len(names)
    else:
        values = list(alpha_deg)
        if len(values) != len(names):
            raise LoadCaseError(
                "alpha_deg", alpha_deg, f"needs {len(names)} values (joints {list(names)})"
            )
    arr = np.asarray(values, dtype=float)
    if not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise LoadCaseError("alpha_deg", alpha_deg, "must be finite and >= 0")
    return Scales.rotational_compliance(arr)


def _joint_table(params: FootParameters, alphas: np.ndarray):
    """(alpha, rays (0-based), x, y) per joint, lengths non-dimensional."""
    sc = Scales(params.total_load_N, params.foot_length_cm)
    table = [
        (alphas[j], (j,), sc.length([params.metatarsal_base_x_cm[j]]),
         sc.length([params.metatarsal_base_y_cm[j]]))
        for j in range(N_RAYS)
    ]
    for i, jt in enumerate(params.proximal_joints):
        table.append(
            (alphas[N_RAYS + i], tuple(r - 1 for r in jt.rays), sc.length(jt.x_cm),
             sc.length(jt.y_cm))
        )
    return table


def joint_compliance(params: FootParameters, alpha_rad: np.ndarray) -> Compliance:
    """Joint matrices ``a, b, c, d`` (eqs. 9-11).

    Joint ``n`` turns by ``theta_n = alpha_n * sum_k [(x_0k - x_nk) V_k - y_nk U_k]``
    over the rays ``k`` it carries; the turn moves head ``j`` by ``theta_n y_nj``
    along ``x_j`` and ``theta_n (x_0j - x_nj)`` along ``y_j`` (p. 992).  Shared
    joints (talonavicular, calcaneocuboid) give the off-diagonal terms.

    Parameters
    ----------
    alpha_rad
        Per joint, in ``params.joint_names`` order (see :func:`joint_alphas`).
    """
    sc = Scales(params.total_load_N, params.foot_length_cm)
    x0 = sc.length(params.head_x_cm)
    a, b, c, d = (np.zeros((N_RAYS, N_RAYS)) for _ in range(4))
    for alpha, rays, xn, yn in _joint_table(params, np.asarray(alpha_rad, float)):
        if alpha == 0.0:
            continue
        idx = np.asarray(rays)
        lever_x = yn  # head motion along x per unit turn
        lever_y = x0[idx] - xn  # head motion along y per unit turn (= moment arm of V)
        ix = np.ix_(idx, idx)
        a[ix] += alpha * np.outer(lever_x, lever_y)
        b[ix] -= alpha * np.outer(lever_x, yn)
        c[ix] += alpha * np.outer(lever_y, lever_y)
        d[ix] -= alpha * np.outer(lever_y, yn)
    return Compliance(a, b, c, d)


# ------------------------------------------------------------------ metatarsals
def section_metatarsal_compliance(
    params: FootParameters, n_points: int = DEFAULT_QUADRATURE_POINTS
) -> Compliance:
    """Bone compliances ``a*, b*, c*, d*`` by Gauss-Legendre quadrature of eqs. (6)-(8).

    With ``M(s) = (x_0 - x) V - y U`` and ``N(s) = V sin(phi) + U cos(phi)`` (eq. 6),
    a curvature change ``M ds / EI`` and a shortening ``N ds / EA`` at ``s`` move
    the head by ``du = M y ds / EI - N cos(phi) ds / EA`` and
    ``dv = M (x_0 - x) ds / EI + N sin(phi) ds / EA`` (p. 992), so::

        a* = int (x_0 - x) y / EI - sin(phi) cos(phi) / EA ds
        b* = -int y^2 / EI + cos(phi)^2 / EA ds
        c* = int (x_0 - x)^2 / EI + sin(phi)^2 / EA ds
        d* = -a*

    This is the physical sign (``a* > 0``): the paper's printed case-1 ``A`` is
    negative (see :func:`printed_metatarsal_compliance` and docs/model.md §7.1).
    """
    n_points = check_quadrature_points(n_points)
    sc = Scales(params.total_load_N, params.foot_length_cm)
    modulus_N_cm2 = params.bone_modulus_Pa * 1e-4
    nodes, weights = np.polynomial.legendre.leggauss(int(n_points))
    diag = np.zeros((4, N_RAYS))
    for j, arc in enumerate(metatarsal_arcs(params)):
        half = arc.length_cm / 2.0
        s = half * (nodes + 1.0)
        w = half * weights
        x, y = arc.points(s)
        phi = arc.tangent_angle(s)
        d_out, d_in = section_diameters(params, j, s, arc.length_cm)
        area, inertia = section_properties(d_out, d_in)
        ei, ea = modulus_N_cm2 * inertia, modulus_N_cm2 * area
        lever = params.head_x_cm[j] - x
        sin, cos = np.sin(phi), np.cos(phi)
        a_star = w @ (lever * y / ei - sin * cos / ea)
        b_star = -(w @ (y * y / ei + cos * cos / ea))
        c_star = w @ (lever * lever / ei + sin * sin / ea)
        diag[:, j] = sc.compliance([a_star, b_star, c_star, -a_star])
    return Compliance(*(np.diag(row) for row in diag))


def printed_metatarsal_compliance(params: FootParameters) -> Compliance:
    """The paper's printed case-1 diagonals (p. 996), signs as printed (docs/model.md §7.1).

    Raises
    ------
    LoadCaseError
        The parameter set carries no printed diagonals.
    """
    p = params.printed_metatarsal_compliance
    if p is None:
        raise LoadCaseError(
            "metatarsal_model",
            "printed",
            f"parameter set {params.name!r} has no printed_metatarsal_compliance; use 'section'",
        )
    return Compliance(np.diag(p["a"]), np.diag(p["b"]), np.diag(p["c"]), np.diag(p["d"]))


def metatarsal_compliance(
    params: FootParameters, model: str = "printed", n_points: int = DEFAULT_QUADRATURE_POINTS
) -> Compliance:
    """Bone compliance by model name: ``"printed"`` or ``"section"``."""
    if model == "printed":
        return printed_metatarsal_compliance(params)
    if model == "section":
        return section_metatarsal_compliance(params, n_points)
    raise LoadCaseError("metatarsal_model", model, "must be 'printed' or 'section'")


def total_compliance(
    params: FootParameters,
    alpha_deg: float | Sequence[float] | Mapping[str, float] | None,
    *,
    metatarsals: str = "flexible",
    metatarsal_model: str = "printed",
    n_points: int = DEFAULT_QUADRATURE_POINTS,
) -> Compliance:
    """``A = a + a*`` etc. (eq. 12): joints plus (unless rigid) bones."""
    total = joint_compliance(params, joint_alphas(params, alpha_deg))
    if metatarsals == "flexible":
        total = total + metatarsal_compliance(params, metatarsal_model, n_points)
    elif metatarsals != "rigid":
        raise LoadCaseError("metatarsals", metatarsals, "must be 'flexible' or 'rigid'")
    return total
