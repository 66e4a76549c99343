"""Exact active-set method for small dense QPs (numpy only).

A primal-dual active-set iteration (Hintermüller, Ito & Kunisch, SIAM J. Optim.
13, 2002): guess which bounds ``x_i >= lb_i`` and inequalities ``G_j x <= h_j``
are active, solve the equality-constrained KKT system on that guess exactly,
and move to the set predicted by ``w_i - (x_i - lb_i) > 0`` and
``z_j + (G_j x - h_j) > 0``.  When the set repeats, the point satisfies every
KKT sign condition and is the exact minimiser (up to the rounding of one dense
solve).  Started from a good guess (the previous solution's set, or a
backend's approximate answer, which is how :func:`footqp.solve` polishes) it
stops after one solve.

The iteration is finite for M-matrices but can cycle in general; after
``max_iter`` solves (or a singular KKT matrix) it falls back to Lemke's finite
pivoting (:mod:`.lemke`) and then verifies that answer on its own active set.
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..problem import QuadraticProgram
from ._base import SolverResult

__all__ = ["ActiveSet", "kkt_on_active_set", "solve", "solve_active_set"]

ActiveSet = tuple[np.ndarray, np.ndarray]  # (bounds mask (n,), inequality mask (m_in,))


def kkt_on_active_set(qp: QuadraticProgram, bounds: np.ndarray, ineq: np.ndarray):
    """Exact KKT point with ``x_i = lb_i`` on ``bounds`` and ``G_j x = h_j`` on ``ineq``.

    The KKT matrix keeps its full size: an active bound's (inactive
    inequality's) row and column are replaced by the identity, fixing
    ``x_i - lb_i = 0`` (``z_j = 0``).  Returns ``(x, y, z, w)`` in
    :mod:`footqp.problem`'s convention (``w`` and ``z`` zero off the set).

    A singular but consistent system (dependent active constraints, e.g. all the
    load on one head with the heel unloaded: LICQ fails) still has a unique ``x``
    but a whole polytope of multipliers; the minimum-norm ones may have the wrong
    signs although valid ones exist.  Then the multipliers are recomputed by
    non-negative least squares on the active constraints
    (:func:`sign_feasible_multipliers`), so the set is judged by multipliers that
    can certify it.  An inconsistent system raises ``numpy.linalg.LinAlgError``.
    """
    n, me = qp.n, qp.m_eq
    s, K0, rhs0 = _normalised_kkt(qp)
    keep = np.concatenate((~bounds, _TRUE[:me] if me <= 8 else np.ones(me, bool), ineq))
    if keep.all():  # nothing fixed (the first pass from an empty set): the KKT system
        K, rhs = K0, rhs0
    else:
        drop = ~keep
        K = np.where(keep[:, None] & keep, K0, 0.0)
        K[drop, drop] = 1.0
        rhs = np.where(keep, rhs0, 0.0)
    try:
        sol = np.linalg.solve(K, rhs)
        singular = False
    except np.linalg.LinAlgError as exc:
        sol = np.linalg.lstsq(K, rhs, rcond=None)[0]
        if not _consistent(K, sol, rhs, n):
            raise np.linalg.LinAlgError(
                "the active set gives an inconsistent KKT system"
            ) from exc
        singular = True
    x = qp.lb + sol[:n]
    y = sol[n : n + me] * s  # (the system's multipliers are y / s, z / s)
    z = sol[n + me :] * s
    if bounds.any():  # the gradient P x + q + A'y + G'z on the active bounds
        w = np.where(bounds, (K0[:n] @ sol - rhs0[:n]) * s, 0.0)
    else:
        w = np.zeros(n)
    if singular:
        td = _tolerances(qp, x, y, z, w)[1]
        if (w < -td).any() or (z < -td).any():
            better = sign_feasible_multipliers(qp, x, bounds, ineq)
            if better is not None:
                y, z, w = better
    return x, y, z, w


_TRUE = np.ones(8, bool)
_TRUE.setflags(write=False)


def _consistent(K: np.ndarray, sol: np.ndarray, rhs: np.ndarray, n: int) -> bool:
    """Whether the least-squares ``sol`` solves ``K sol = rhs`` to ``1e-10`` of the
    terms' scale, the first ``n`` rows (stationarity: the units of the gradient) and
    the others (the constraints: the units of ``x``) each against their own: one
    scale for both (it used to be ``max(1, |rhs|)``) let ``P, q`` times 1e12 pass a
    point that misses the constraints by 1e-8, and ``P, q`` times 1e-12 refuse an
    exact one."""
    r = np.abs(K @ sol - rhs)
    size = np.maximum(np.abs(K) @ np.abs(sol), np.abs(rhs))
    return bool(r[:n].max(initial=0.0) <= 1e-10 * max(size[:n].max(initial=0.0), _TINY)
                and r[n:].max(initial=0.0) <= 1e-10 * max(size[n:].max(initial=0.0), _TINY))


def _normalised_kkt(qp: QuadraticProgram) -> tuple[float, np.ndarray, np.ndarray]:
    """``(s, K, rhs)``: the KKT system ``[[P / s, A', G'], [A, 0, 0], [G, 0, 0]]``,
    ``[-(q + P lb) / s; b - A lb; h - G lb]`` (unknowns ``x - lb, y / s, z / s``), ``s``
    the power of two of ``max |P|`` (of ``max |q|`` if ``P = 0``), memoized per problem.

    Dividing by ``s`` is exact, so the system, hence its solution and every decision on
    it, is the same bits for ``P, q`` and ``2^j P, 2^j q``; on ``P`` itself, partial
    pivoting weighed the stationarity rows against the constraint rows by the units of
    the energy (``P, q`` times ``2^21`` left a random foot's constraint 5e-11 off)."""
    v = qp.memo.get("kkt_pow2")
    if v is None:
        n = qp.n
        s = _pow2(float(np.abs(qp.P).max(initial=0.0))
                  or float(np.abs(qp.q).max(initial=0.0)))
        me = qp.m_eq
        K = np.zeros((n + me + qp.m_in, n + me + qp.m_in))  # as QuadraticProgram.kkt_matrix
        np.divide(qp.P, s, out=K[:n, :n])
        K[:n, n : n + me] = qp.A.T
        K[n : n + me, :n] = qp.A
        K[:n, n + me :] = qp.G.T
        K[n + me :, :n] = qp.G
        rhs = np.array(qp.shifted_rhs)
        rhs[:n] /= s
        K.setflags(write=False)
        rhs.setflags(write=False)
        v = qp.memo["kkt_pow2"] = (s, K, rhs)
    return v


def sign_feasible_multipliers(qp: QuadraticProgram, x: np.ndarray, bounds: np.ndarray,
                              ineq: np.ndarray):
    """``(y, z, w)`` with ``z, w >= 0`` supported on the active set, solving
    stationarity at ``x`` exactly, or ``None`` if there are none.

    Non-negative least squares (``scipy.optimize.nnls``) on
    ``A'(y+ - y-) + G_S' z_S - w_B = -(P x + q)``; accepted when the residual is a
    rounding error of the gradient's scale.
    """
    try:
        from scipy.optimize import nnls
    except ImportError:  # pragma: no cover - scipy comes with clarabel and cvxpy
        return None
    g = qp.P @ x + qp.q
    me = qp.m_eq
    GS = qp.G[ineq]
    EB = np.eye(qp.n)[:, bounds]
    M = np.hstack([qp.A.T, -qp.A.T, GS.T, -EB])
    # on -g / s (s a power of two of the gradient's scale: exact), as nnls's own
    # tolerances are absolute: the same decisions whatever the units of P and q
    s = _pow2(max(np.abs(g).max(initial=0.0), np.abs(qp.q).max(initial=0.0)))
    try:
        u, _ = nnls(M, -g / s, maxiter=50 * max(1, M.shape[1]))
    except RuntimeError:  # iteration limit
        return None
    u = u * s
    scale = max(np.abs(g).max(initial=0.0), np.abs(qp.q).max(initial=0.0),
                np.abs(M * u).max(initial=0.0), np.finfo(float).tiny)
    if not np.abs(M @ u + g).max(initial=0.0) <= 1e-12 * scale:
        return None
    y = u[:me] - u[me : 2 * me]
    z = np.zeros(qp.m_in)
    z[ineq] = u[2 * me : 2 * me + GS.shape[0]]
    w = np.zeros(qp.n)
    w[bounds] = u[2 * me + GS.shape[0] :]
    return y, z, w


def _tolerances(qp: QuadraticProgram, x, y, z, w) -> tuple[float, float]:
    """Sign tolerances ``(primal, dual)`` of an iterate: ``1e-13`` times the
    certificate's scales (:class:`footqp.problem.KKTResiduals`), so the decisions
    do not change when ``P`` and ``q`` (or ``b, h, lb``) are rescaled."""
    # one reduction per scale (a max over the stacked terms is the max of their maxima)
    sp = max(qp.primal_data_scale, float(np.abs(x).max(initial=0.0)), _TINY)
    terms = np.concatenate((qp.P @ x + qp.q, qp.q, qp.A.T @ y, qp.G.T @ z, w))
    sd = max(float(np.abs(terms).max(initial=0.0)), _TINY)
    return 1e-13 * sp, 1e-13 * sd


_TINY = float(np.finfo(float).tiny)


def _pow2(m: float) -> float:
    """``2^e`` with ``m = f 2^e``, ``0.5 <= f < 1`` (1 for ``m`` zero or not finite)."""
    if not 0.0 < m < np.inf:
        return 1.0
    return math.ldexp(1.0, math.frexp(m)[1])


def solve_active_set(
    qp: QuadraticProgram,
    initial: ActiveSet | None = None,
    *,
    max_iter: int = 50,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, ActiveSet, int, str]:
    """Run the primal-dual active-set iteration.

    Returns ``(x, y, z, w, active_set, iterations, how)`` where ``how`` is
    ``"active-set"`` or ``"lemke-fallback"``.
    """
    if initial is None:
        bounds = np.zeros(qp.n, dtype=bool)
        ineq = np.zeros(qp.m_in, dtype=bool)
    else:
        bounds = np.array(initial[0], dtype=bool).reshape(qp.n)
        ineq = np.array(initial[1], dtype=bool).reshape(qp.m_in)
    seen: set[bytes] = set()
    for it in range(1, max_iter + 1):
        key = bounds.tobytes() + ineq.tobytes()
        if key in seen:
            break  # cycling
        seen.add(key)
        try:
            x, y, z, w = kkt_on_active_set(qp, bounds, ineq)
        except np.linalg.LinAlgError:
            break
        if not np.all(np.isfinite(x)):
            break
        tp, td = _tolerances(qp, x, y, z, w)
        new_bounds = np.where(bounds, w > td, x - qp.lb < -tp)
        new_ineq = np.where(ineq, z > td, qp.h - qp.G @ x < -tp) if qp.m_in else ineq
        if (new_bounds == bounds).all() and (new_ineq == ineq).all():
            # free variables may sit a rounding error below their bound (weakly
            # active: x_i = lb_i with w_i = 0); put them on it
            return np.maximum(x, qp.lb), y, z, w, (bounds, ineq), it, "active-set"
        bounds, ineq = new_bounds, new_ineq
    # Finite fallback: Lemke's pivoting, then the exact solve on its active set.
    from . import lemke

    res = lemke.solve(qp, tolerance=None, subsolver=None)
    if res.x is None or not res.success:
        raise np.linalg.LinAlgError(f"active-set and Lemke both failed ({res.status})")
    # Lemke's answer is complementary: on each pair one of (multiplier, gap) is zero
    # up to rounding; the larger one *in its own units* (the dual scale, the primal
    # scale: the ratio of the two tolerances) tells whether the constraint is active
    tp, td = _tolerances(qp, res.x, res.y, res.z, res.w)
    bounds = res.w * tp > (res.x - qp.lb) * td
    ineq = res.z * tp > (qp.h - qp.G @ res.x) * td
    try:
        x, y, z, w = kkt_on_active_set(qp, bounds, ineq)
    except np.linalg.LinAlgError:  # keep Lemke's own (exact up to pivoting) answer
        x, y, z, w = res.x, res.y, res.z, np.where(bounds, res.w, 0.0)
    return (np.maximum(x, qp.lb), y, z, w, (bounds, ineq), max_iter + (res.iterations or 0),
            "lemke-fallback")


def solve(
    qp: QuadraticProgram,
    *,
    tolerance: float | None = None,
    subsolver: str | None = None,
    warm_start: ActiveSet | None = None,
    max_iter: int = 50,
) -> SolverResult:
    """Backend entry point (registry name ``active-set``); ``tolerance`` is ignored."""
    t0 = time.perf_counter()
    try:
        x, y, z, w, active, it, how = solve_active_set(qp, warm_start, max_iter=max_iter)
    except np.linalg.LinAlgError as exc:
        return SolverResult(None, None, None, None, False, f"failed: {exc}", "active-set",
                            0.0, time.perf_counter() - t0)
    return SolverResult(
        x, y, z, w, True, "solved", "active-set", 0.0, time.perf_counter() - t0, it,
        {"active_set": active, "method": how},
    )
