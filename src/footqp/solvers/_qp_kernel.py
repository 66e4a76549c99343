"""Compiled (numba) pieces of :func:`footqp.solvers.solve_qp`'s default path.

One small QP (the foot's has 10 variables) costs numpy ~0.5-1 us an operation, and
its Ruiz scaling, Clarabel's CSC arrays and the convexity check are each a few dozen
operations: written out as loops they cost one call each.  Every function here is
the numpy definition it names, operation for operation (same products in the same
order, numpy's pairwise summation where numpy sums), so the results are the same
numbers; tests/test_scaling.py checks them against the numpy references.
"""

from __future__ import annotations

import functools
import math

try:
    import numba
except ImportError as exc:  # pragma: no cover - numba is a core dependency
    raise ImportError(
        "footqp's compiled QP helpers need numba (pip install numba, or reinstall footqp)"
    ) from exc
import numpy as np

from ._certificate_kernel import _shifted_cholesky

__all__ = ["ENERGY_EXPONENT", "MAX_N", "clarabel_data", "convexity", "energy_scale",
           "ruiz_hessian", "ruiz_layout", "unscale"]


#: ``P / energy_scale(P, q)`` has its largest entry in ``[2^(k-1), 2^k)`` for this ``k``:
#: a unit for the energy that does not depend on the caller's.  A tuning choice
#: (measured with ``benchmarks/bench_solvers.py --quick``: success over every set and
#: unpolished setting of Clarabel, OSQP, PIQP, ProxQP, HiGHS, SCS, summed: 2478 with
#: the old unit-dependent scaling; k = 0: 2711, 1: 2769, 2: 2835, 4: 2894, 6: 2993,
#: 8: 3073, 10: 3139).  Larger k suits the interior-point backends, but from k = 2 OSQP
#: reports "solved inaccurate" at the foot's degenerate maximal lever (everything on
#: head 2, tests/test_contact.py), from k = 6 Clarabel stalls on a population case and
#: from k = 8 HiGHS at high accuracy fails more of the population; k = 1 costs only
#: SCS (default accuracy: 2 of 42 paper, 3 of 100 population cases) and OSQP (high
#: accuracy: 1 of 64 stiff cases) against the old scaling.
ENERGY_EXPONENT = 1

#: Largest ``n`` of :func:`ruiz_hessian` (numpy sums at most 128 terms without recursion).
MAX_N = 128


@numba.njit(cache=True)
def _pairwise_sum(a, n):  # pragma: no cover
    """``a[:n].sum()`` for ``n <= 128`` as numpy computes it (``pairwise_sum`` of
    ``numpy/_core/src/umath/loops_utils.h``: below 8 terms in order, else 8 partial
    sums combined pairwise, then the remainder)."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[i]
        return res
    r0, r1, r2, r3 = a[0], a[1], a[2], a[3]
    r4, r5, r6, r7 = a[4], a[5], a[6], a[7]
    i = 8
    while i < n - (n % 8):
        r0 += a[i]
        r1 += a[i + 1]
        r2 += a[i + 2]
        r3 += a[i + 3]
        r4 += a[i + 4]
        r5 += a[i + 5]
        r6 += a[i + 6]
        r7 += a[i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[i]
        i += 1
    return res


@numba.njit(cache=True)
def _row_factors(M, D, out):  # pragma: no cover
    """``out = 1 / sqrt(r)`` with ``r = max(|M * D[None, :]|, axis=1)`` (1 where ``r = 0``)."""
    for j in range(M.shape[0]):
        r = 0.0
        for i in range(M.shape[1]):
            r = max(r, abs(M[j, i] * D[i]))
        out[j] = 1.0 / np.sqrt(r if r > 0.0 else 1.0)


@functools.lru_cache(maxsize=16)
def ruiz_layout(n: int, me: int, mi: int) -> tuple[int, ...]:
    """Offsets of :func:`ruiz_hessian`'s output: ``P~ (n x n), q~ (n), A~ (me x n),
    b~ (me), G~ (mi x n), h~ (mi), lb~ (n), D (n), E (me), F (mi)``, end to end; the
    last offset is the length (a constant per shape)."""
    sizes = (n * n, n, me * n, me, mi * n, mi, n, n, me, mi)
    out = [0]
    for k in sizes:
        out.append(out[-1] + k)
    return tuple(out)


@numba.njit(cache=True)
def energy_scale(P, q):  # pragma: no cover
    """:func:`footqp.solvers.scaling.energy_scale`: ``2^(e - ENERGY_EXPONENT)`` with
    ``max |P| = m 2^e``, ``0.5 <= m < 1`` (``max |q|`` when ``P = 0``; 1 when both are
    zero or not finite)."""
    m = 0.0
    for i in range(P.shape[0]):
        for j in range(P.shape[1]):
            m = max(m, abs(P[i, j]))
    if not m > 0.0:
        for i in range(q.shape[0]):
            m = max(m, abs(q[i]))
    if not (m > 0.0 and m < np.inf):
        return 1.0
    return math.ldexp(1.0, math.frexp(m)[1] - ENERGY_EXPONENT)


@numba.njit(cache=True)
def ruiz_hessian(P, q, A, b, G, h, lb, iterations):  # pragma: no cover
    """:func:`footqp.solvers.scaling._scale_qp` with ``method="hessian"``, for
    ``1 <= n <= MAX_N``.

    Returns ``(out, c)``: ``out`` holds ``c P~, c q~, A~, b~, G~, h~, lb~`` (the scaled
    problem's data) and ``D, E, F`` (the factors of
    :class:`~footqp.solvers.scaling.Scaling`) end to end, as :func:`ruiz_layout` lays
    them out (one array: each array numba hands back costs ~0.6 us)."""
    n = q.shape[0]
    me = A.shape[0]
    mi = G.shape[0]
    out = np.empty(n * n + 3 * n + (me + mi) * (n + 2))
    o = n * n
    Ps = out[:o].reshape((n, n))
    qs = out[o:o + n]
    o += n
    As = out[o:o + me * n].reshape((me, n))
    o += me * n
    bs = out[o:o + me]
    o += me
    Gs = out[o:o + mi * n].reshape((mi, n))
    o += mi * n
    hs = out[o:o + mi]
    o += mi
    lbs = out[o:o + n]
    o += n
    D = out[o:o + n]
    o += n
    E = out[o:o + me]
    o += me
    F = out[o:o + mi]
    # P and q read as P / s, q / s (s a power of two: exact), as _scale_qp does
    s = energy_scale(P, q)
    for i in range(n):  # Jacobi: 1/sqrt(diag P) where positive, else 1
        d = P[i, i] / s
        D[i] = 1.0 / np.sqrt(d) if d > 0.0 else 1.0
    col = np.empty(n)
    final = False  # Ps = D P D with the final D
    for _ in range(iterations):
        for i in range(n):
            for j in range(n):
                Ps[i, j] = D[i] * (P[i, j] / s) * D[j]
        for j in range(n):
            m = 0.0
            for i in range(n):
                m = max(m, abs(Ps[i, j]))
            col[j] = m
        lo = col.min()
        hi = col.max()
        if (1.0 - 1e-12 <= lo and hi <= 1.0 + 1e-12) or hi == 0.0:
            final = True
            break
        for j in range(n):
            D[j] = D[j] / np.sqrt(col[j] if col[j] > 0.0 else 1.0)
    if not final or not (D.min() >= 1e-4 and D.max() <= 1e4):
        for i in range(n):
            D[i] = min(max(D[i], 1e-4), 1e4)
        final = False
    _row_factors(A, D, E)
    _row_factors(G, D, F)
    if not final:
        for i in range(n):
            for j in range(n):
                Ps[i, j] = D[i] * (P[i, j] / s) * D[j]
    qmax = 0.0
    for i in range(n):
        qs[i] = D[i] * (q[i] / s)
        qmax = max(qmax, abs(qs[i]))
    for j in range(n):
        m = 0.0
        for i in range(n):
            m = max(m, abs(Ps[i, j]))
        col[j] = m
    c = 1.0 / max(1.0, _pairwise_sum(col, n) / n, qmax)
    for i in range(n):
        qs[i] = c * qs[i]
        for j in range(n):
            Ps[i, j] = c * Ps[i, j]
    for j in range(me):
        bs[j] = E[j] * b[j]
        for i in range(n):
            As[j, i] = E[j] * A[j, i] * D[i]
    for j in range(mi):
        hs[j] = F[j] * h[j]
        for i in range(n):
            Gs[j, i] = F[j] * G[j, i] * D[i]
    for i in range(n):
        lbs[i] = lb[i] / D[i]
    return out, c / s


@numba.njit(cache=True)
def clarabel_data(P, q, A, b, G, h, lb):  # pragma: no cover
    """The values Clarabel is handed (:mod:`footqp.solvers.clarabel_`), end to end in
    one array: ``P``'s upper triangle column by column (``n (n + 1) / 2`` values), then
    ``[A; G; -I]`` column by column (every entry of ``A`` and ``G``, then the bound's
    ``-1``: ``n (me + mi + 1)``), then ``[b; h; -lb]`` (``me + mi + n``), then ``q``
    (``n``)."""
    n = q.shape[0]
    me = A.shape[0]
    mi = G.shape[0]
    k = me + mi
    out = np.empty(n * (n + 1) // 2 + n * (k + 1) + k + 2 * n)
    e = 0
    for j in range(n):
        for i in range(j + 1):
            out[e] = P[i, j]
            e += 1
    for j in range(n):
        for i in range(me):
            out[e] = A[i, j]
            e += 1
        for i in range(mi):
            out[e] = G[i, j]
            e += 1
        out[e] = -1.0
        e += 1
    for i in range(me):
        out[e + i] = b[i]
    for i in range(mi):
        out[e + me + i] = h[i]
    for i in range(n):
        out[e + k + i] = -lb[i]
    e += k + n
    for i in range(n):
        out[e + i] = q[i]
    return out


@numba.njit(cache=True)
def convexity(P):  # pragma: no cover
    """``(max |P|, max |P - P'|, Cholesky of P + 1e-12 max|P| I succeeded)``: the test of
    :meth:`footqp.problem.QuadraticProgram.check_convex`, on ``P``'s lower triangle as
    LAPACK's ``potrf`` reads it (a pivot that is not ``> 0`` fails)."""
    n = P.shape[0]
    scale = 0.0
    asym = 0.0
    for i in range(n):
        for j in range(n):
            scale = max(scale, abs(P[i, j]))
            asym = max(asym, abs(P[i, j] - P[j, i]))
    if not scale > 0.0:
        return scale, asym, True
    L = P.copy()  # the determinacy rule's Cholesky, on P's lower triangle
    return scale, asym, _shifted_cholesky(L, n, -1e-12 * scale)


@numba.njit(cache=True)
def unscale(D, E, F, c, x, y, z, w):  # pragma: no cover
    """:meth:`footqp.solvers.scaling.Scaling.unscale`'s arrays ``D x, E y / c, F z / c,
    w / (c D)`` (each product in numpy's order), end to end in one array."""
    n = x.shape[0]
    me = y.shape[0]
    mi = z.shape[0]
    out = np.empty(2 * n + me + mi)
    for i in range(n):
        out[i] = D[i] * x[i]
        out[n + me + mi + i] = w[i] / (c * D[i])
    for j in range(me):
        out[n + j] = E[j] * y[j] / c
    for j in range(mi):
        out[n + me + j] = F[j] * z[j] / c
    return out
