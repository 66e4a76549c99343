"""The compiled inner loops of :func:`footqp.solvers.batch.solve_batch` and
:func:`footqp.solvers.batch.solve_family` (numba).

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

:func:`family_rows` is the same iteration for a family of Hessians (one per row,
built in the kernel from the row's parameters, never stacked), each checked by the
determinacy rule before it is solved; its first pass (the cold start's
equality-constrained QP) is solved on the null space of the equality row with the
Cholesky factor of the determinacy check's ``Z'PZ``, :data:`LANES` rows side by side.

The kernels propose ``x, y, z`` and the active set, prepare a settled row's point
for the certificate (``x``, ``z`` clipped at 0, ``g = P x + q``, ``w``) and
certify it there, on those returned arrays, with
:func:`._certificate_kernel.certificate_row` (the row loop of
:func:`._certificate_kernel.certificate_rows`, i.e. of
:func:`footqp.solvers.batch.kkt_residual_max`); the caller hands rows that did not
settle to the single-QP method and certifies those itself.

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

from ._certificate_kernel import certificate_row

__all__ = ["DONE", "NEED_MAP", "SINGULAR", "UNSETTLED", "active_set_rows", "family_rows"]

#: row status codes
DONE, UNSETTLED, SINGULAR, NEED_MAP = 0, 1, 2, 3


@numba.njit(cache=True, nogil=True, error_model="numpy")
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


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _sign_tolerance(q, b, h, k):
    """``1e-13 * max(1, |q_k|, |b_k|, |h_k|)``: row ``k``'s own sign tolerance (so an
    answer does not depend on its batch-mates)."""
    big = 0.0
    for i in range(q.shape[1]):
        big = max(big, abs(q[k, i]))
    for i in range(b.shape[1]):
        big = max(big, abs(b[k, i]))
    for i in range(h.shape[1]):
        big = max(big, abs(h[k, i]))
    return 1e-13 * max(1.0, big)


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _finish_row(k, Pt, A, G, q, x, y, z, bounds, g, w, clipped, grad):
    """Row ``k``'s returned point as the certificate checks it: ``x`` and ``z`` clipped
    at 0 (``clipped[k]`` how far below 0 ``x`` was), ``g = P x + q`` and the bound
    multipliers ``w = max(g + A'y + G'z, 0)`` on the active bounds (0 elsewhere).
    ``Pt`` is ``P'`` (``Pt[i, j] = P[j, i]``: the sums of ``P x`` run along its rows)."""
    n = x.shape[1]
    me = y.shape[1]
    mi = z.shape[1]
    c = 0.0
    for i in range(n):
        c = max(c, -x[k, i])
        x[k, i] = max(x[k, i], 0.0)
    clipped[k] = c
    for i in range(mi):
        z[k, i] = max(z[k, i], 0.0)
    for j in range(n):
        grad[j] = 0.0
    for i in range(n):
        xi = x[k, i]
        for j in range(n):
            grad[j] += Pt[i, j] * xi
    for j in range(n):
        g[k, j] = grad[j] + q[k, j]
        ya = 0.0
        for i in range(me):
            ya += A[i, j] * y[k, i]
        zg = 0.0
        for i in range(mi):
            zg += G[i, j] * z[k, i]
        gr = (g[k, j] + ya) + zg
        w[k, j] = max(gr, 0.0) if bounds[k, j] else 0.0


@numba.njit(cache=True, nogil=True, error_model="numpy")
def active_set_rows(P, A, G, q, b, h, rows, bounds, ineq, use_maps, maps, slot, max_iter,
                    x, y, z, iterations, status, need, g, w, clipped, residual=None,
                    cap=1e3):
    """Run the active-set iteration on ``rows`` (in place on the output arrays).

    ``P`` is ``(1 or N, n, n)``, ``A`` ``(1 or N, me, n)``, ``G`` ``(1 or N, mi, n)``;
    ``q, b, h`` ``(N, .)``; ``bounds, ineq`` the starting (and on return the final)
    active sets.  With
    ``use_maps``, ``slot[code]`` is the index in ``maps`` of the ``(s, s + n)``
    map of active set ``code`` (bit i: bound i, bit n + j: inequality j), or -1;
    ``rhs @ map = [solution, P x + A'y + G'z]``.  ``status`` gets :data:`DONE`,
    :data:`UNSETTLED` (no settled set in ``max_iter`` solves), :data:`SINGULAR`, or
    :data:`NEED_MAP` with the missing code in ``need``.  A row that settles
    (:data:`DONE`) is finished at once (:func:`_finish_row`: ``x``, ``z`` clipped,
    ``g``, ``w``, ``clipped``) and, if ``residual`` is given, certified on that returned
    data (:func:`._certificate_kernel.certificate_row`, ``cap`` the multiplier cap); the
    caller finishes and certifies the others after its fallback.
    """
    n = q.shape[1]
    me = b.shape[1]
    mi = h.shape[1]
    s = n + me + mi
    K = np.empty((s, s))
    rhs = np.empty(s)
    sol = np.empty(s)
    grad = np.empty(n)
    Pt = np.empty((n, n))  # P' of the row (of the batch when P is shared)
    for i in range(n):
        for j in range(n):
            Pt[j, i] = P[0, i, j]
    for k in rows:
        pk = k if P.shape[0] > 1 else 0
        ak = k if A.shape[0] > 1 else 0
        gk = k if G.shape[0] > 1 else 0
        t = _sign_tolerance(q, b, h, k)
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
                # masked entries), accumulated along M's contiguous rows; the gradient
                # only when a bound is active (only there is it read)
                any_bound = (code & ((1 << n) - 1)) != 0
                for j in range(s):
                    sol[j] = 0.0
                for j in range(n):
                    grad[j] = 0.0
                for i in range(s):
                    r = rhs[i]
                    if r != 0.0:
                        for j in range(s):
                            sol[j] += r * M[i, j]
                        if any_bound:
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
        if status[k] == DONE:
            if P.shape[0] > 1:
                for i in range(n):
                    for j in range(n):
                        Pt[j, i] = P[pk, i, j]
            _finish_row(k, Pt, A[ak], G[gk], q, x, y, z, bounds, g, w, clipped, grad)
            if residual is not None:
                residual[k] = certificate_row(A[ak], G[gk], b, h, q, x, y, z, w, g, clipped,
                                              k, cap)


#: rows a block of :func:`family_rows` takes through its first stages side by side (the
#: lanes: every row's loops run across them, so the rows' dependency chains overlap)
LANES = 8


@numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _block_first_pass(U, B, D, alpha, p, Z, nz, count, threshold, a, aa, q, b, rows, nb,
                      P4, T4, R4, L4, scale, shift, wk, ok, cold, X1, Y1, v, u, fuse):
    """The first stages of rows ``rows[:nb]`` side by side (lane ``ln``: row ``rows[ln]``,
    lanes past ``nb`` repeat the last row).  Per lane, operation for operation the
    arithmetic of the one-row code: the Hessian ``P4[:, :, ln]`` (:func:`family_rows`),
    ``max_i P_ii`` (``scale``), the determinacy rule's ``Z'PZ`` and its shifted Cholesky
    (:func:`._certificate_kernel.reduced_pd_sparse`; ``ok[ln]`` the verdict), beside it
    the unshifted Cholesky of the same ``Z'PZ`` (``L4``; ``cold[ln]`` whether it exists),
    and with it the first pass of the row's active-set iteration, the
    equality-constrained QP ``min 1/2 x'P x + q'x, a'x = b`` on the null space of
    ``a``: ``x = x_p + Z u`` with ``x_p = a b / a'a`` and ``(Z'P Z) u = -Z'(P x_p + q)``,
    then the multiplier ``y = -a'(P x + q) / a'a`` (``X1``, ``Y1``), only when ``fuse``
    (one equality row ``a``, ``Z`` its null basis: else ``cold`` is all ``False``, and
    ``b``, which may have no column, is not read)."""
    n = P4.shape[0]
    m = Z.shape[1]
    W = LANES
    dd, de, t1, t2 = wk[0], wk[1], wk[2], wk[3]
    for i in range(n):
        for j in range(n):
            uij = U[i * n + j]
            bij = B[i * n + j]
            dij = D[i, j]
            for ln in range(W):
                k = rows[ln]
                P4[i, j, ln] = (alpha[k] * uij + bij) * (p[k, i] * p[k, j]) + dij
    for ln in range(W):
        scale[ln] = P4[0, 0, ln]
    for i in range(1, n):
        for ln in range(W):
            scale[ln] = max(scale[ln], P4[i, i, ln])
    for ln in range(W):
        shift[ln] = threshold * scale[ln] if scale[ln] > 0 else 0.0
        ok[ln] = scale[ln] > 0
        cold[ln] = True
    # T4[c, i] = sum_j P[i, j] Z[j, c], j increasing; R4[r, c] = sum_i Z[i, r] T4[c, i]
    for c in range(m):
        for i in range(n):
            for ln in range(W):
                T4[c, i, ln] = 0.0
        for e in range(count[c]):
            j = nz[c, e]
            zjc = Z[j, c]
            for i in range(n):
                for ln in range(W):
                    T4[c, i, ln] += P4[i, j, ln] * zjc
    for r in range(m):
        for c in range(r + 1):
            for ln in range(W):
                R4[r, c, ln] = 0.0
            for e in range(count[r]):
                i = nz[r, e]
                zir = Z[i, r]
                for ln in range(W):
                    R4[r, c, ln] += zir * T4[c, i, ln]
            for ln in range(W):
                L4[r, c, ln] = R4[r, c, ln]
    # the two Choleskys (_shifted_cholesky with the shift and with 0), side by side
    for j in range(m):
        for ln in range(W):
            dd[ln] = R4[j, j, ln] - shift[ln]
            de[ln] = L4[j, j, ln] - 0.0
        for q_ in range(j):
            for ln in range(W):
                dd[ln] -= R4[j, q_, ln] * R4[j, q_, ln]
                de[ln] -= L4[j, q_, ln] * L4[j, q_, ln]
        for ln in range(W):
            if not dd[ln] > 0.0:
                ok[ln] = False
            if not de[ln] > 0.0:
                cold[ln] = False
            dd[ln] = np.sqrt(abs(dd[ln]))
            de[ln] = np.sqrt(abs(de[ln]))
            R4[j, j, ln] = dd[ln]
            L4[j, j, ln] = de[ln]
        for i in range(j + 1, m):
            for ln in range(W):
                t1[ln] = R4[i, j, ln]
                t2[ln] = L4[i, j, ln]
            for q_ in range(j):
                for ln in range(W):
                    t1[ln] -= R4[i, q_, ln] * R4[j, q_, ln]
                    t2[ln] -= L4[i, q_, ln] * L4[j, q_, ln]
            for ln in range(W):
                R4[i, j, ln] = t1[ln] / dd[ln]
                L4[i, j, ln] = t2[ln] / de[ln]
    if not fuse:  # no null-space pass: every row's first pass is the elimination
        for ln in range(W):
            cold[ln] = False
        return
    # the first pass on the null space (for the lanes whose Cholesky exists)
    for ln in range(W):
        k = rows[ln]
        f = b[k, 0] / aa
        for i in range(n):
            X1[i, ln] = a[i] * f
    for i in range(n):
        for ln in range(W):
            k = rows[ln]
            v[i, ln] = q[k, i]
        for j in range(n):
            for ln in range(W):
                v[i, ln] += P4[i, j, ln] * X1[j, ln]
    for c in range(m):  # forward: L w = -Z'v
        for ln in range(W):
            u[c, ln] = 0.0
        for e in range(count[c]):
            j = nz[c, e]
            zjc = Z[j, c]
            for ln in range(W):
                u[c, ln] -= zjc * v[j, ln]
        for j in range(c):
            for ln in range(W):
                u[c, ln] -= L4[c, j, ln] * u[j, ln]
        for ln in range(W):
            u[c, ln] /= L4[c, c, ln]
    for c in range(m - 1, -1, -1):  # back: L'u = w
        for j in range(c + 1, m):
            for ln in range(W):
                u[c, ln] -= L4[j, c, ln] * u[j, ln]
        for ln in range(W):
            u[c, ln] /= L4[c, c, ln]
    for c in range(m):
        for e in range(count[c]):
            j = nz[c, e]
            zjc = Z[j, c]
            for ln in range(W):
                X1[j, ln] += zjc * u[c, ln]
    for ln in range(W):
        Y1[ln] = 0.0
    for i in range(n):
        for ln in range(W):
            k = rows[ln]
            v[i, ln] = q[k, i]
        for j in range(n):
            for ln in range(W):
                v[i, ln] += P4[i, j, ln] * X1[j, ln]
        for ln in range(W):
            Y1[ln] += a[i] * v[i, ln]
    for ln in range(W):
        Y1[ln] = -Y1[ln] / aa


@numba.njit(cache=True, nogil=True, error_model="numpy")
def family_rows(U, B, D, alpha, p, Z, threshold, A, G, q, b, h, max_iter,
                x, y, z, w, g, clipped, bounds, ineq, iterations, status,
                residual, cap):  # pragma: no cover
    """Rows of a Hessian family, each row its own ``P``, built, checked, solved and
    certified in one pass.

    ``P_k = (alpha_k U + B) * (p_k p_k') + D`` (elementwise; ``U``, ``B`` flat
    ``(n * n,)``, ``D`` ``(n, n)``, ``p`` ``(N, n)``): the arithmetic of
    :func:`footqp.assembly.case_hessians` under ``"paper"`` kinematics, operation
    for operation, so ``P_k`` is the single path's Hessian to the last bit.  Per
    row, first the determinacy rule of :func:`footqp.formulation.determinate`
    (``Z' P_k Z - threshold * max_i P_k,ii`` positive definite, the Cholesky of
    :func:`._certificate_kernel.reduced_pd_one` skipping ``Z``'s exact zeros, and
    ``max_i P_k,ii > 0``): the index of the first row that fails is returned (rows
    after it are not solved), -1 if none.  Then the active-set iteration of
    :func:`active_set_rows` (shared ``A``, ``G``) from the cold start (no bound
    active, every inequality inactive).  Its first pass, the equality-constrained
    QP, reuses the determinacy check's ``Z'P_k Z`` (``Z`` the null basis of the one
    equality row ``A[0]``): its Cholesky factor solves the pass on the null space
    instead of a fresh elimination of the KKT system (when ``A`` has one row and that
    factor exists; else the elimination).  These first stages run :data:`LANES` rows
    side by side (:func:`_block_first_pass`: the same arithmetic per row, the rows'
    dependency chains overlapped).  Later passes solve the masked KKT system of one
    row on its free rows only (the masked rows are identity rows with a zero
    right-hand side: the same elimination, skipped).  The
    returned point is prepared as :func:`footqp.solvers.batch.solve_batch` prepares
    it (``x``, ``z`` clipped at 0, ``clipped`` the clipped part, ``g = P_k x + q``,
    ``w`` the bound multipliers) and certified on those returned arrays:
    ``residual[k]`` is :func:`._certificate_kernel.certificate_row` (``cap`` the
    multiplier cap).  ``status`` as in :func:`active_set_rows` (no
    :data:`NEED_MAP`); the caller solves, finishes and certifies again the rows that
    did not settle.
    """
    N, n = q.shape
    me = b.shape[1]
    mi = h.shape[1]
    s = n + me + mi
    mz = Z.shape[1]
    W = LANES
    P = np.empty((n, n))
    Pt = np.empty((n, n))
    nz = np.zeros((mz, n), np.int64)  # the non-zero rows of each column of Z
    count = np.zeros(mz, np.int64)
    for c in range(mz):
        for j in range(n):
            if Z[j, c] != 0.0:
                nz[c, count[c]] = j
                count[c] += 1
    fuse = me == 1 and mz == n - 1  # Z the null basis of the one equality row
    a = np.zeros(n)
    aa = 0.0
    for i in range(n):
        a[i] = A[0, i] if me else 0.0
        aa += a[i] * a[i]
    fuse = fuse and aa > 0.0
    P4 = np.empty((n, n, W))
    T4 = np.empty((mz, n, W))
    R4 = np.empty((mz, mz, W))
    L4 = np.empty((mz, mz, W))
    scale = np.empty(W)
    shift = np.empty(W)
    wk = np.empty((4, W))
    ok = np.empty(W, np.bool_)
    cold = np.empty(W, np.bool_)
    X1 = np.empty((n, W))
    Y1 = np.empty(W)
    v = np.empty((n, W))
    u = np.empty((mz, W))
    rows = np.empty(W, np.int64)
    Kf = np.zeros((s, s))  # the unmasked KKT matrix of the row
    for i in range(n):
        for j in range(me):
            Kf[i, n + j] = A[j, i]
            Kf[n + j, i] = A[j, i]
        for j in range(mi):
            Kf[i, n + me + j] = G[j, i]
            Kf[n + me + j, i] = G[j, i]
    K = np.empty((s, s))
    rhs = np.empty(s)
    sol = np.empty(s)
    grad = np.empty(n)
    idx = np.empty(s, np.int64)
    for k0 in range(0, N, W):
        nb = min(W, N - k0)
        for ln in range(W):
            rows[ln] = k0 + min(ln, nb - 1)
        _block_first_pass(U, B, D, alpha, p, Z, nz, count, threshold, a, aa, q, b, rows, nb,
                          P4, T4, R4, L4, scale, shift, wk, ok, cold, X1, Y1, v, u, fuse)
        for ln in range(nb):
            if not ok[ln]:
                return k0 + ln
        for ln in range(nb):
            k = k0 + ln
            for i in range(n):
                for j in range(n):
                    P[i, j] = P4[i, j, ln]
                    Pt[j, i] = P[i, j]
                    Kf[i, j] = P[i, j]
            first = fuse and cold[ln]  # a cold start: no bound active, no inequality
            for i in range(n):
                first = first and not bounds[k, i]
            for i in range(mi):
                first = first and not ineq[k, i]
            t = _sign_tolerance(q, b, h, k)
            status[k] = UNSETTLED
            for it in range(max_iter):
                iterations[k] += 1
                if it == 0 and first:  # the block's null-space pass
                    for i in range(n):
                        sol[i] = X1[i, ln]
                    sol[n] = Y1[ln]
                    for i in range(n + 1, s):
                        sol[i] = 0.0
                else:
                    f = 0  # the free rows: inactive bounds, equalities, active inequalities
                    for i in range(n):
                        if not bounds[k, i]:
                            idx[f] = i
                            rhs[f] = -q[k, i]
                            f += 1
                    fx = f
                    for i in range(me):
                        idx[f] = n + i
                        rhs[f] = b[k, i]
                        f += 1
                    for i in range(mi):
                        if ineq[k, i]:
                            idx[f] = n + me + i
                            rhs[f] = h[k, i]
                            f += 1
                    for r in range(f):
                        for c in range(f):
                            K[r, c] = Kf[idx[r], idx[c]]
                    if not _lu_solve(K, rhs, f):
                        status[k] = SINGULAR
                        break
                    for i in range(s):
                        sol[i] = 0.0
                    for r in range(f):
                        sol[idx[r]] = rhs[r]
                    for j in range(n):  # q + P sol + A'y + G'z where a bound is active
                        if not bounds[k, j]:  # (only there is it read); masked zeros skipped
                            continue
                        acc = q[k, j]
                        for r in range(fx):
                            acc += P[j, idx[r]] * sol[idx[r]]
                        for i in range(me):
                            acc += A[i, j] * sol[n + i]
                        for i in range(mi):
                            acc += G[i, j] * sol[n + me + i]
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
                    nb_ = grad[i] > t if bounds[k, i] else sol[i] < -t
                    if nb_ != bounds[k, i]:
                        bounds[k, i] = nb_
                        changed = True
                for i in range(mi):
                    if ineq[k, i]:
                        ni = sol[n + me + i] > t
                    else:
                        acc = h[k, i]
                        for j in range(n):
                            acc -= G[i, j] * sol[j]
                        ni = acc < -t
                    if ni != ineq[k, i]:
                        ineq[k, i] = ni
                        changed = True
                if not changed:
                    status[k] = DONE
                    break
            # the returned point, as solve_batch hands it to the certificate, certified
            _finish_row(k, Pt, A, G, q, x, y, z, bounds, g, w, clipped, grad)
            residual[k] = certificate_row(A, G, b, h, q, x, y, z, w, g, clipped, k, cap)
    return -1
