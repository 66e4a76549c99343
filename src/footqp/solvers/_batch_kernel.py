"""The compiled inner loop of :func:`footqp.solvers.batch.solve_batch` (numba).

One primal-dual active-set iteration per QP, row after row, on the fixed-size
masked KKT system of :mod:`.batch` (an active bound's, or an inactive
inequality's, row and column replaced by the identity).  Two ways to solve that
system, chosen by the caller:

* ``maps`` given (one ``P, A, G`` for the whole batch): the system's inverse for
  each active set met is computed once, in numpy, by
  :class:`footqp.solvers.batch.SharedKKT`, and a solve is one small product;
  a row that meets a set not yet in the table stops with :data:`NEED_MAP` and
  its code, and the caller adds that inverse and resumes it;
* otherwise (a Hessian per row): Gaussian elimination with partial pivoting of
  the masked system.

The kernel only proposes ``x, y, z`` and the active set; the caller certifies
every row on the returned data with :func:`footqp.solvers.batch.kkt_residual_max`
(numpy) and hands rows that did not settle to the single-QP method.

Compiled on first use and cached on disk (``cache=True``, in ``__pycache__``);
``python benchmarks/bench_batch.py`` reports the first-call compile time.
"""

from __future__ import annotations

import numpy as np

try:
    import numba
except ImportError as exc:  # pragma: no cover - numba is a core dependency
    raise ImportError(
        "footqp's batched solver needs numba (pip install numba, or reinstall footqp)"
    ) from exc

__all__ = ["DONE", "NEED_MAP", "SINGULAR", "UNSETTLED", "active_set_rows"]

#: row status codes
DONE, UNSETTLED, SINGULAR, NEED_MAP = 0, 1, 2, 3


@numba.njit(cache=True, nogil=True)
def _lu_solve(K, rhs, s):
    """Solve ``K sol = rhs`` in place (``K`` is overwritten); ``False`` if singular."""
    for c in range(s):
        piv = c
        big = abs(K[c, c])
        for r in range(c + 1, s):
            v = abs(K[r, c])
            if v > big:
                big = v
                piv = r
        if big == 0.0:
            return False
        if piv != c:
            for j in range(s):
                tmp = K[c, j]
                K[c, j] = K[piv, j]
                K[piv, j] = tmp
            tmp = rhs[c]
            rhs[c] = rhs[piv]
            rhs[piv] = tmp
        d = K[c, c]
        for r in range(c + 1, s):
            f = K[r, c] / d
            if f != 0.0:
                for j in range(c + 1, s):
                    K[r, j] -= f * K[c, j]
                rhs[r] -= f * rhs[c]
    for c in range(s - 1, -1, -1):
        acc = rhs[c]
        for j in range(c + 1, s):
            acc -= K[c, j] * rhs[j]
        rhs[c] = acc / K[c, c]
    return True


@numba.njit(cache=True, nogil=True)
def active_set_rows(P, A, G, q, b, h, tol, rows, bounds, ineq, use_maps, maps, slot, max_iter,
                    x, y, z, iterations, status, need):
    """Run the active-set iteration on ``rows`` (in place on the output arrays).

    ``P`` is ``(1 or N, n, n)``, ``A`` ``(1 or N, me, n)``, ``G`` ``(1 or N, mi, n)``;
    ``q, b, h`` ``(N, .)``; ``tol`` ``(N,)`` the sign tolerance of each row;
    ``bounds, ineq`` the starting (and on return the final) active sets.  With
    ``use_maps``, ``slot[code]`` is the index in ``maps`` of the ``(s, s + n)``
    map of active set ``code`` (bit i: bound i, bit n + j: inequality j), or -1;
    ``rhs @ map = [solution, P x + A'y + G'z]``.  ``status`` gets :data:`DONE`,
    :data:`UNSETTLED` (no settled set in ``max_iter`` solves), :data:`SINGULAR`, or
    :data:`NEED_MAP` with the missing code in ``need``.
    """
    n = q.shape[1]
    me = b.shape[1]
    mi = h.shape[1]
    s = n + me + mi
    K = np.empty((s, s))
    rhs = np.empty(s)
    sol = np.empty(s)
    grad = np.empty(n)
    for k in rows:
        pk = k if P.shape[0] > 1 else 0
        ak = k if A.shape[0] > 1 else 0
        gk = k if G.shape[0] > 1 else 0
        t = tol[k]
        status[k] = UNSETTLED
        for _ in range(max_iter):
            # right-hand side on this set: 0 for an active bound / inactive inequality
            for i in range(n):
                rhs[i] = 0.0 if bounds[k, i] else -q[k, i]
            for i in range(me):
                rhs[n + i] = b[k, i]
            for i in range(mi):
                rhs[n + me + i] = h[k, i] if ineq[k, i] else 0.0
            iterations[k] += 1
            if use_maps:
                code = 0
                for i in range(n):
                    if bounds[k, i]:
                        code |= 1 << i
                for i in range(mi):
                    if ineq[k, i]:
                        code |= 1 << (n + i)
                m = slot[code]
                if m == -2:
                    status[k] = SINGULAR
                    break
                if m < 0:
                    status[k] = NEED_MAP
                    need[k] = code
                    iterations[k] -= 1
                    break
                M = maps[m]
                # rows of M scaled by the right-hand side (zero on the active set's
                # masked entries), accumulated along M's contiguous rows
                for j in range(s):
                    sol[j] = 0.0
                for j in range(n):
                    grad[j] = 0.0
                for i in range(s):
                    r = rhs[i]
                    if r != 0.0:
                        for j in range(s):
                            sol[j] += r * M[i, j]
                        for j in range(n):
                            grad[j] += r * M[i, s + j]
                for j in range(n):
                    grad[j] += q[k, j]
            else:
                # the masked KKT matrix [[P, A', G'], [A, 0, 0], [G, 0, 0]]
                for i in range(s):
                    for j in range(s):
                        K[i, j] = 0.0
                for i in range(n):
                    for j in range(n):
                        K[i, j] = P[pk, i, j]
                    for j in range(me):
                        K[i, n + j] = A[ak, j, i]
                        K[n + j, i] = A[ak, j, i]
                    for j in range(mi):
                        K[i, n + me + j] = G[gk, j, i]
                        K[n + me + j, i] = G[gk, j, i]
                for i in range(n):
                    if bounds[k, i]:
                        for j in range(s):
                            K[i, j] = 0.0
                            K[j, i] = 0.0
                        K[i, i] = 1.0
                for i in range(mi):
                    if not ineq[k, i]:
                        r = n + me + i
                        for j in range(s):
                            K[r, j] = 0.0
                            K[j, r] = 0.0
                        K[r, r] = 1.0
                for i in range(s):
                    sol[i] = rhs[i]
                if not _lu_solve(K, sol, s):
                    status[k] = SINGULAR
                    break
                for j in range(n):
                    acc = q[k, j]
                    for i in range(n):
                        acc += P[pk, j, i] * sol[i]
                    for i in range(me):
                        acc += A[ak, i, j] * sol[n + i]
                    for i in range(mi):
                        acc += G[gk, i, j] * sol[n + me + i]
                    grad[j] = acc
            finite = True
            for i in range(s):
                if not np.isfinite(sol[i]):
                    finite = False
            if not finite:
                status[k] = SINGULAR
                break
            for i in range(n):
                x[k, i] = sol[i]
            for i in range(me):
                y[k, i] = sol[n + i]
            for i in range(mi):
                z[k, i] = sol[n + me + i]
            changed = False
            for i in range(n):
                nb = grad[i] > t if bounds[k, i] else sol[i] < -t
                if nb != bounds[k, i]:
                    bounds[k, i] = nb
                    changed = True
            for i in range(mi):
                if ineq[k, i]:
                    ni = sol[n + me + i] > t
                else:
                    acc = h[k, i]
                    for j in range(n):
                        acc -= G[gk, i, j] * sol[j]
                    ni = acc < -t
                if ni != ineq[k, i]:
                    ineq[k, i] = ni
                    changed = True
            if not changed:
                status[k] = DONE
                break
