r"""Formulations of the foot problem: the paper's bilateral system, the QP, the LCP.

Unknowns are ``f = [R_1..R_5, T_1..T_5]`` (non-dimensional forces).

**Bilateral system (eq. 21).**  The paper's 11 x 11 system ``N x = s`` with
``x = [R, T, M]`` (eq. 19): five aponeurosis rows (eq. 17), four coplanarity
differences (eq. 18), moment (eq. 2) and force (eq. 1) balance.  It ignores the
signs of ``R`` and ``T``.

**Contact QP (minimum complementary energy).**  In work-conjugate form the
rays' flexibility ``G = [[C, D], [-A, -B]]`` is symmetric positive semidefinite
(docs/model.md §4); with ``[V; U] = P f`` (eq. 5),

.. math::

    \min_f \tfrac12 f^T H f + g^T f, \quad H = P^T G P + \mathrm{diag}(0, 1/k),
    \quad g = [-\Delta;\, -v\theta/k]

subject to ``sum R = 1 - R_0`` and ``R >= 0, T >= 0``.  Its gradient is
``H f + g = [w - Delta; T/k - u - v theta / k]``: the head heights relative to
the tilted floor (eq. 3) and the band's compliance minus its stretch (eq. 4).
The KKT conditions read

* ``w_j - Delta_j = lambda + gap_j`` with ``gap_j >= 0 ⟂ R_j >= 0``: every loaded
  head sits on one plane of height ``lambda`` (the equality's multiplier, sign
  flipped); a head off the plane is above it and carries nothing;
* ``T_j = k_j u_j + v_j theta_j + k_j slack_j`` with ``slack_j >= 0 ⟂ T_j >= 0``:
  eq. (4) holds for every taut band; a slack band carries nothing.

With no bound active they are exactly eqs. (17)-(18) and (1), so the QP's
solution equals ``N x = s`` whenever the latter has ``R, T >= 0``.

**Moment prescribed (heel down, beyond the paper).**  With ``M`` given and
``R_0 = 1 - sum R >= 0`` free, eq. (2b) becomes ``sum (d_j - x_R) R_j = M - x_R``,
with the floor rotating about the heel contact (its multiplier ``phi``: the
floor under head ``j`` rises ``phi (d_j - x_R)``), and ``sum R <= 1`` (``R_0 >= 0``)
complementary to the heel's gap.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .assembly import AssembledFoot
from .errors import IndeterminateError, InfeasibleLoadError
from .parameters import N_RAYS
from .problem import QuadraticProgram
from .solvers._contact_kernel import determined

__all__ = [
    "BilateralSolution",
    "bilateral_system",
    "check_determinate",
    "contact_qp",
    "determinate",
    "moment_equality",
    "solve_bilateral",
]

_NAMES = tuple(f"R{j}" for j in range(1, 6)) + tuple(f"T{j}" for j in range(1, 6))


@dataclass(frozen=True, eq=False)
class BilateralSolution:
    """The paper's solution: every head on the floor, every band taut, signs ignored."""

    R: np.ndarray
    T: np.ndarray
    M: float
    R0: float

    @property
    def valid(self) -> bool:
        """``True`` when it is physical: ``R_j >= 0``, ``T_j >= 0`` and ``R_0 >= 0``."""
        return bool(np.all(self.R >= 0) and np.all(self.T >= 0) and self.R0 >= 0)

    def as_dict(self) -> dict:
        return {"R": self.R.tolist(), "T": self.T.tolist(), "M": float(self.M)}


def bilateral_system(foot: AssembledFoot) -> tuple[np.ndarray, np.ndarray]:
    """The paper's ``N x = s`` (eqs. 17-21), ``x = [R_1..R_5, T_1..T_5, M]``.

    Rows: aponeurosis ``T_k - k_k u_k = v_k theta_k`` (eq. 17); coplanarity
    ``(w_j - Delta_j) - (w_{j+1} - Delta_{j+1}) = 0`` (eq. 18); moment
    ``sum d_j R_j - M = -x_R R_0`` (eq. 2); force ``sum R_j = 1 - R_0`` (eq. 1).

    Raises
    ------
    ValueError
        For a load case that prescribes the moment (not the paper's system).
    """
    if foot.case.prescribes_moment:
        raise ValueError("the paper's system (21) prescribes the heel share, not the moment")
    n = N_RAYS
    r0 = foot.case.heel_load or 0.0
    c = foot.compliance
    P = foot.force_map
    # u = uR R + uT T, w = wR R + wT T (eqs. 13-16)
    VU_R, VU_T = P[:, :n], P[:, n:]
    uR = c.A @ VU_R[:n] + c.B @ VU_R[n:]
    uT = c.A @ VU_T[:n] + c.B @ VU_T[n:]
    vR = c.C @ VU_R[:n] + c.D @ VU_R[n:]
    vT = c.C @ VU_T[:n] + c.D @ VU_T[n:]
    cw, sw = np.diag(P[:n, :n]), np.diag(P[n:, :n])  # cos(theta), sin(theta) or 0
    wR = cw[:, None] * vR - sw[:, None] * uR
    wT = cw[:, None] * vT - sw[:, None] * uT
    k = foot.stiffness
    N = np.zeros((2 * n + 1, 2 * n + 1))
    s = np.zeros(2 * n + 1)
    N[:n, :n] = -k[:, None] * uR
    N[:n, n : 2 * n] = np.eye(n) - k[:, None] * uT
    s[:n] = foot.pretension
    N[n : 2 * n - 1, :n] = wR[:-1] - wR[1:]
    N[n : 2 * n - 1, n : 2 * n] = wT[:-1] - wT[1:]
    s[n : 2 * n - 1] = foot.delta[:-1] - foot.delta[1:]
    N[2 * n - 1, :n] = foot.arm
    N[2 * n - 1, 2 * n] = -1.0
    s[2 * n - 1] = -foot.heel_arm * r0
    N[2 * n, :n] = 1.0
    s[2 * n] = 1.0 - r0
    return N, s


#: The one determinacy rule (:func:`check_determinate`, :func:`determinate`, and so
#: :func:`footqp.solve`, :class:`footqp.PreparedFoot`, :func:`footqp.solve_many` and
#: the sweeps): the forces are determined when the smallest eigenvalue of the
#: Hessian reduced to the equality's null space exceeds this times the Hessian's
#: scale (its largest diagonal entry).  Relative, so scaling the energy does not
#: change the verdict.  With rigid metatarsals the head block of the Hessian is
#: proportional to alpha: the rule then calls alpha below ~8e-11 deg / W L
#: undetermined, in every path.
DETERMINACY_THRESHOLD = 1e-12

_INDETERMINATE = (
    "the compliance is singular on the admissible forces (some rays are rigid with "
    "rigid joints, or alpha is too small for the rigid metatarsals: smallest reduced "
    "eigenvalue <= 1e-12 x the largest compliance): the load distribution is undetermined"
)


def null_basis(a: np.ndarray) -> np.ndarray:
    """Orthonormal ``Z`` ``(n, n - 1)`` with ``a' Z = 0`` (one Householder reflection)."""
    a = np.asarray(a, dtype=float)
    n = a.shape[0]
    k = int(np.argmax(np.abs(a)))
    v = a.copy()
    v[k] += np.copysign(float(np.sqrt(a @ a)), a[k])
    H = np.eye(n) - (2.0 / float(v @ v)) * np.outer(v, v)
    return H[:, [c for c in range(n) if c != k]]


#: The force balance row ``[1 1 1 1 1 0 0 0 0 0]`` and its null basis (constant data,
#: built once: the heel-share problems all share it).
_FORCE_ROW = np.concatenate([np.ones(N_RAYS), np.zeros(N_RAYS)])
_FORCE_ROW.setflags(write=False)
_Z_FORCE = null_basis(_FORCE_ROW)
_Z_FORCE.setflags(write=False)
#: Constant read-only data of :func:`contact_qp` (shared by every problem it builds).
_FORCE_ROWS = _FORCE_ROW[None, :]
_ONE = np.ones(1)
_NO_ROWS = np.zeros((0, 2 * N_RAYS))
_NONE = np.zeros(0)
_ZEROS = np.zeros(2 * N_RAYS)
for _a in (_ONE, _NO_ROWS, _NONE, _ZEROS):
    _a.setflags(write=False)
del _a


def determinate(P: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Whether each Hessian determines the forces: ``(N,)`` booleans (or one bool).

    ``P`` ``(n, n)`` or ``(N, n, n)``; ``a`` the equality row (shared).  True when
    ``Z'PZ - t I`` is positive definite, ``t = DETERMINACY_THRESHOLD * max_i P_ii``
    (one Cholesky per Hessian: the smallest eigenvalue of the reduced Hessian is
    above ``t``).
    """
    P = np.asarray(P, dtype=float)
    a = np.asarray(a, dtype=float)
    if a is _FORCE_ROW or np.array_equal(a, _FORCE_ROW):
        Z = _Z_FORCE
    else:
        Z = null_basis(a)
    if P.ndim == 2:  # one Hessian (footqp.solve, PreparedFoot): numpy's Cholesky
        return _reduced_positive_definite(P, Z)
    # a batch: one compiled pass, the same test row by row
    from .solvers._certificate_kernel import reduced_positive_definite

    scale = np.einsum("kii->ki", P).max(axis=1)
    shift = DETERMINACY_THRESHOLD * np.where(scale > 0, scale, 0.0)
    ok = np.empty(len(P), bool)
    reduced_positive_definite(np.ascontiguousarray(P), np.ascontiguousarray(Z), shift, ok)
    return ok & (scale > 0)


def _reduced_positive_definite(P: np.ndarray, Z: np.ndarray) -> bool:
    """The rule of :func:`determinate` for one Hessian and a null basis ``Z``.

    Compiled (:func:`footqp.solvers._contact_kernel.determined`): the batch kernels'
    own Cholesky of ``Z'PZ - t I`` (same sums, same verdict, row for row), at a
    fraction of numpy's per-call cost on a 9 x 9 matrix.
    """
    return bool(determined(P, Z, DETERMINACY_THRESHOLD))


def check_determinate(foot: AssembledFoot) -> None:
    """Raise :class:`IndeterminateError` if the contact forces are not determined.

    Rigid metatarsals with rigid joints (all ``alpha = 0``) leave ``G = 0``: any
    ``R`` on the floor's plane balances the load (p. 998).  More generally the
    energy must be strictly convex on the equality's null space, by the rule of
    :func:`determinate` (the one every path applies).
    """
    _check_determinate(foot, None)


def _check_determinate(foot: AssembledFoot, row: np.ndarray | None) -> None:
    """:func:`check_determinate` with the equality row already built (``None``: build it).

    The heel-share row is the constant ``[1 1 1 1 1 0 0 0 0 0]``: its null basis is
    built once (``_Z_FORCE``), so one case costs two products and one Cholesky.
    """
    if row is None:
        row = equality_row(foot)
    Z = _Z_FORCE if row is _FORCE_ROW else null_basis(row)
    if _reduced_positive_definite(np.asarray(foot.hessian, dtype=float), Z):
        return
    # undetermined; the message says why (with G = 0 the heads' block of the Hessian
    # is 0 and the rule above always fails, so this is only the message's choice)
    c = foot.compliance
    if not (c.A.any() or c.B.any() or c.C.any() or c.D.any()):
        raise IndeterminateError(
            "rigid metatarsals with rigid joints (alpha = 0): the load distribution "
            "among the heads is undetermined (any R on the floor plane balances the "
            "load); make the metatarsals flexible or give alpha > 0"
        )
    raise IndeterminateError(_INDETERMINATE)


def equality_row(foot: AssembledFoot) -> np.ndarray:
    """The equality row of :func:`contact_qp`: ``[d - x_R, 0]`` (moment given) or
    ``[1 1 1 1 1 0 0 0 0 0]``."""
    if foot.case.prescribes_moment:
        return np.concatenate([foot.arm - foot.heel_arm, np.zeros(N_RAYS)])
    return _FORCE_ROW


def contact_qp(foot: AssembledFoot, *, check: bool = True) -> QuadraticProgram:
    """The contact problem as a :class:`~footqp.problem.QuadraticProgram`.

    Variable order ``[R_1..R_5, T_1..T_5]``; all bounded below by 0.

    * heel share given (or heel up): ``A = [1 1 1 1 1 0 0 0 0 0]``, ``b = 1 - R_0``, no ``G``;
    * moment given (heel down): ``A = [d - x_R, 0]``, ``b = M - x_R``;
      ``G = [1 1 1 1 1 0 0 0 0 0]``, ``h = 1`` (``R_0 >= 0``).

    Raises
    ------
    InfeasibleLoadError
        A moment the heel and the heads cannot balance (the foot would tip).
    IndeterminateError
        See :func:`check_determinate` (when ``check``).
    """
    case = foot.case
    if case.prescribes_moment:
        A, b = moment_equality(foot.arm, foot.heel_arm, np.array([case.moment]))
        row = A[0]
        G, h = _FORCE_ROWS, _ONE
    else:
        A, row = _FORCE_ROWS, _FORCE_ROW
        b = np.array([1.0 - (case.heel_load or 0.0)])
        G, h = _NO_ROWS, _NONE
    P, q = foot.hessian, foot.linear
    # assemble built P and q (float, read-only, (10, 10) and (10,)) and validated every
    # input, so the QP holds them as they are; only a non-finite value (an overflow)
    # goes through the public constructor, for its error
    if (P.dtype == float and q.dtype == float and not P.flags.writeable
            and not q.flags.writeable and P.shape == (2 * N_RAYS, 2 * N_RAYS)
            and q.shape == (2 * N_RAYS,) and math.isfinite(P.sum() + q.sum() + b[0])):
        A.setflags(write=False)
        b.setflags(write=False)
        qp = QuadraticProgram._trusted(P, q, A, b, G, h, _ZEROS, _NAMES)
    else:
        qp = QuadraticProgram(P=P, q=q, A=A, b=b, G=G, h=h, lb=np.zeros(2 * N_RAYS),
                              names=_NAMES)
    if check:
        _check_determinate(foot, row)
    return qp


def moment_equality(
    arm: np.ndarray, heel_arm: float, moment: np.ndarray, *, first_row: int | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """``sum (d_j - x_R) R_j = M - x_R`` (eq. 2b with ``R_0 = 1 - sum R``) for moments ``M``.

    Returns the row ``A = [d - x_R, 0]`` and ``b = M - x_R`` (one entry per moment).

    Raises
    ------
    InfeasibleLoadError
        A moment outside ``(x_R, max d_j]``: the heel and heads cannot balance it
        and the foot tips.  With ``first_row``, the message names the row.
    """
    lever = arm - heel_arm
    target = np.asarray(moment, dtype=float) - heel_arm
    bad = ~((target > 0.0) & (target <= lever.max()))
    if np.any(bad):
        i = int(np.argmax(bad))
        where = "" if first_row is None else f"row {first_row + i}: "
        raise InfeasibleLoadError(
            f"{where}moment {moment[i]:g} W L cannot be balanced: with the heel down the "
            f"heel and heads balance moments in ({heel_arm:.4f}, {arm.max():.4f}] W L "
            f"(x_R, max d_j); outside it the foot tips "
            f"{'backwards onto the heel' if target[i] <= 0 else 'forwards over the heads'}"
        )
    return np.concatenate([lever, np.zeros(N_RAYS)])[None, :], target


def solve_bilateral(foot: AssembledFoot) -> BilateralSolution:
    """The paper's method: solve ``N x = s`` (eq. 21), ignoring the signs of the forces.

    With the moment prescribed (beyond the paper), the bilateral solution keeps
    the heel on the floor with ``R_0 = 1 - sum R`` of either sign: the QP's KKT
    system with no bound active.
    """
    n = N_RAYS
    if not foot.case.prescribes_moment:
        N, s = bilateral_system(foot)
        x = np.linalg.solve(N, s)
        R, T, M = x[:n], x[n : 2 * n], float(x[2 * n])
        return BilateralSolution(R, T, M, float(foot.case.heel_load or 0.0))
    qp = contact_qp(foot)
    kkt = np.block([[qp.P, qp.A.T], [qp.A, np.zeros((1, 1))]])
    sol = np.linalg.solve(kkt, np.concatenate([-qp.q, qp.b]))
    R, T = sol[:n], sol[n : 2 * n]
    return BilateralSolution(R, T, float(foot.case.moment), float(1.0 - R.sum()))
