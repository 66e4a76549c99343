"""Batched exact active-set solves of many small QPs that share their structure.

The same primal-dual active-set iteration as :mod:`.active_set`, vectorised
over a batch: each QP's KKT system is written at fixed size, the active bounds
(``x_i = lb_i``) and inactive inequalities (``z_j = 0``) replacing their row and
column by the identity, so one ``numpy.linalg.solve`` on a stack serves every
active set at once.  When ``P``, ``A`` and ``G`` are shared by the whole batch
(one foot, many load cases) the masked KKT matrix depends only on the active
set, and its inverse is cached per set: a solve is then one small matrix
product.  :class:`SharedKKT` is that cache; it belongs to the caller (no global
state).

Every answer is certified by its own KKT residuals (:func:`kkt_residual_max`'s
definition; the compiled kernels compute it for each row they settle, on the
returned data); the rare case that the iteration does not settle is handed to the
single-QP method (with its Lemke fallback) and certified after it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._batch_kernel import NEED_MAP, SINGULAR, UNSETTLED, active_set_rows, family_rows

__all__ = ["BatchKKT", "SharedKKT", "kkt_residual_max", "solve_batch", "solve_family"]


@dataclass(frozen=True, eq=False)
class BatchKKT:
    """Solutions of a batch: ``x, y, z, w`` (stacked), active masks, residuals.

    ``residual`` is the max of the primal, dual and complementarity residuals
    (see :func:`footqp.problem.kkt_residuals`) per QP; ``fallback`` marks QPs that
    needed the single-QP method.
    """

    x: np.ndarray
    y: np.ndarray
    z: np.ndarray
    w: np.ndarray
    bounds: np.ndarray
    ineq: np.ndarray
    residual: np.ndarray
    iterations: np.ndarray
    fallback: np.ndarray


def _masked_kkt(P, A, G, bounds, ineq):
    """Masked KKT matrices, shape (N, s, s) (or (s, s) for unbatched inputs)."""
    n = P.shape[-1]
    me, mi = A.shape[-2], G.shape[-2]
    s = n + me + mi
    batch = np.broadcast_shapes(P.shape[:-2], A.shape[:-2], G.shape[:-2], bounds.shape[:-1])
    K = np.zeros((*batch, s, s))
    K[..., :n, :n] = P
    K[..., :n, n : n + me] = np.swapaxes(A, -1, -2)
    K[..., n : n + me, :n] = A
    K[..., :n, n + me :] = np.swapaxes(G, -1, -2)
    K[..., n + me :, :n] = G
    off = np.concatenate([bounds, ~ineq], axis=-1)  # rows/cols replaced by identity
    idx = np.concatenate([np.arange(n), n + me + np.arange(mi)])
    mask = np.zeros((*batch, s), dtype=bool)
    mask[..., idx] = np.broadcast_to(off, (*batch, n + mi))
    if not mask.any():
        return K, mask
    K = np.where(mask[..., :, None] | mask[..., None, :], 0.0, K)
    diag = np.einsum("...ii->...i", K)
    diag[...] = np.where(mask, 1.0, diag)
    return K, mask


class SharedKKT:
    """Cache of masked KKT inverses for one ``(P, A, G)``, keyed by active set.

    Parameters
    ----------
    P, A, G
        Shared QP matrices (``lb = 0`` assumed; shift variables first).
    """

    def __init__(self, P: np.ndarray, A: np.ndarray, G: np.ndarray):
        self.P = np.asarray(P, float)
        self.A = np.asarray(A, float).reshape(-1, self.P.shape[0])
        self.G = np.asarray(G, float).reshape(-1, self.P.shape[0])
        self.n, self.me, self.mi = self.P.shape[0], self.A.shape[0], self.G.shape[0]
        self._weights = 1 << np.arange(self.n + self.mi, dtype=np.int64)
        self._cache: dict[int, np.ndarray] = {}

    def code(self, bounds: np.ndarray, ineq: np.ndarray) -> np.ndarray:
        """Integer code of each active set (bit i: bound i; bit n + j: inequality j)."""
        return np.concatenate([bounds, ineq], axis=-1) @ self._weights

    def inverse(self, code: int, bounds: np.ndarray, ineq: np.ndarray) -> np.ndarray | None:
        """``(s, s + n)`` map of one active set: ``rhs @ map = [solution, P x + A'y + G'z]``.

        The first ``s`` columns are the transposed masked KKT inverse; the last
        ``n`` give the gradient in the same product (computed once per set).
        ``None`` when that KKT matrix is singular.
        """
        if code in self._cache:
            return self._cache[code]
        K, _ = _masked_kkt(self.P, self.A, self.G, bounds, ineq)
        try:
            Kinv = np.linalg.inv(K)
        except np.linalg.LinAlgError:  # dependent active constraints: single-QP method
            self._cache[code] = None
            return None
        rows = np.hstack([self.P, self.A.T, self.G.T])  # gradient = rows @ solution
        inv = np.ascontiguousarray(np.hstack([Kinv.T, (rows @ Kinv).T]))
        self._cache[code] = inv
        return inv

    def __len__(self) -> int:
        return len(self._cache)


def _map_table(shared: SharedKKT, bits: int) -> tuple[np.ndarray, np.ndarray]:
    """``(maps, slot)`` for the kernel: the cached inverses stacked, and per active-set
    code its index in ``maps``, -1 when not computed yet, -2 when singular.  Rebuilt
    only when ``shared`` has met new sets (kept on it: a foot's later batches reuse it)."""
    kept = shared.__dict__.get("_kernel_table")
    if kept is not None and kept[0] == len(shared._cache):
        return kept[1], kept[2]
    # one snapshot of the cache, and the table keyed by the snapshot's size: another
    # thread solving the same foot may add sets meanwhile, and a table kept under a size
    # it does not hold would be reused without them (its rows asking for them forever)
    items = list(shared._cache.items())
    slot = np.full(1 << bits, -1, np.int64)
    found = [(c, m) for c, m in items if m is not None]
    for c, m in items:
        if m is None:
            slot[c] = -2
    for i, (c, _) in enumerate(found):
        slot[c] = i
    s = shared.n + shared.me + shared.mi
    maps = (np.stack([m for _, m in found]) if found else np.zeros((0, s, s + shared.n)))
    shared.__dict__["_kernel_table"] = (len(items), maps, slot)
    return maps, slot


def solve_batch(
    P: np.ndarray,
    q: np.ndarray,
    A: np.ndarray,
    b: np.ndarray,
    G: np.ndarray,
    h: np.ndarray,
    *,
    shared: SharedKKT | None = None,
    bounds0: np.ndarray | None = None,
    ineq0: np.ndarray | None = None,
    max_iter: int = 30,
    out: dict | None = None,
    retry_above: float | None = None,
) -> BatchKKT:
    """Solve ``N`` QPs ``min 1/2 x'P x + q'x, A x = b, G x <= h, x >= 0`` exactly.

    Parameters
    ----------
    P, A, G
        ``(n, n)``, ``(me, n)``, ``(mi, n)`` shared, or stacked ``(N, ...)``.
    q, b, h
        ``(N, n)``, ``(N, me)``, ``(N, mi)``.
    shared
        A :class:`SharedKKT` for the shared ``P, A, G`` (reused across calls);
        created here when the matrices are 2-D and none is given.
    bounds0, ineq0
        Warm-start active sets ``(N, n)``, ``(N, mi)``.
    out
        Optional preallocated C-contiguous outputs ``x (N, n)``, ``y (N, me)``, ``z (N,
        mi)``, ``w (N, n)``, ``residual (N,)``, ``iterations (N,) int32``, ``fallback (N,)
        bool`` (e.g. row slices of a whole batch's arrays): written in place and
        returned in the :class:`BatchKKT`, no copy.
    retry_above
        Rows the kernel settled whose certificate is not ``<= retry_above`` are solved
        again by the single-QP method (its elimination on the free rows only is more
        accurate than a batch solve when the forces are many orders below the load) and
        keep whichever answer certifies better (``fallback`` marks the second).
    """
    q = np.asarray(q, float)
    N, n = q.shape
    b = np.asarray(b, float).reshape(N, -1)
    h = np.asarray(h, float).reshape(N, -1)
    P, A, G = np.asarray(P, float), np.asarray(A, float), np.asarray(G, float)
    me, mi = b.shape[1], h.shape[1]
    A = A.reshape(*A.shape[:-2], me, n) if A.ndim >= 2 else A.reshape(me, n)
    G = G.reshape(*G.shape[:-2], mi, n) if G.size else np.zeros((*P.shape[:-2], mi, n))
    is_shared = P.ndim == 2 and A.ndim == 2 and G.ndim == 2
    if is_shared and shared is None:
        shared = SharedKKT(P, A, G)
    bounds = np.zeros((N, n), bool) if bounds0 is None else np.array(bounds0, bool)
    ineq = np.zeros((N, mi), bool) if ineq0 is None else np.array(ineq0, bool)
    x, y, z, w, residual, iterations, fallback = _outputs(out, N, n, me, mi)
    status = np.zeros(N, np.int8)
    need = np.zeros(N, np.int64)
    g, clipped = np.empty((N, n)), np.empty(N)  # set per row
    cap = _cap()
    # C-contiguous, writable float arrays only: one compiled signature of the kernel
    # (numba compiles, and caches, one version per layout and read-only flag)
    P3, A3, G3, q, b, h = (np.require(M, float, ["C", "W"]) for M in (
        P if P.ndim == 3 else P[None], A if A.ndim == 3 else A[None],
        G if G.ndim == 3 else G[None], q, b, h))
    bounds, ineq = np.require(bounds, bool, ["C", "W"]), np.require(ineq, bool, ["C", "W"])
    rows = np.arange(N)
    if is_shared:
        # One inverse per active set met (SharedKKT, numpy); the kernel stops a row at
        # a set not in the table yet, the missing inverses are added, the rows resume.
        while rows.size:
            maps, slot = _map_table(shared, n + mi)
            active_set_rows(P3, A3, G3, q, b, h, rows, bounds, ineq, True, maps, slot,
                            max_iter, x, y, z, iterations, status, need, g, w, clipped,
                            residual, cap)
            rows = rows[status[rows] == NEED_MAP]
            for code in np.unique(need[rows]):
                bits = (int(code) >> np.arange(n + mi)) & 1 == 1
                shared.inverse(int(code), bits[:n], bits[n:])
    else:
        empty_maps, empty_slot = np.zeros((0, 1, 1)), np.zeros(0, np.int64)
        active_set_rows(P3, A3, G3, q, b, h, rows, bounds, ineq, False, empty_maps,
                        empty_slot, max_iter, x, y, z, iterations, status, need, g, w, clipped,
                        residual, cap)
    pending = np.flatnonzero(status == UNSETTLED)
    stuck = [np.flatnonzero(status == SINGULAR)]  # singular KKT on a set: single-QP method
    pending = np.concatenate([pending, *stuck]).astype(int)
    arrays = (q, A, b, G, h, x, y, z, w, g, clipped, bounds, ineq, residual, iterations,
              fallback)
    if pending.size:
        _single_qp(lambda rows: P[rows] if P.ndim == 3 else P, pending, *arrays)
    if retry_above is not None:
        _retry(lambda rows: P[rows] if P.ndim == 3 else P, retry_above, *arrays)
    return BatchKKT(x, y, z, w, bounds, ineq, residual, iterations, fallback)


def _single_qp(hessians, rows, q, A, b, G, h, x, y, z, w, g, clipped, bounds, ineq, residual,
               iterations, fallback) -> None:
    """``rows`` solved by the single-QP method (:func:`.active_set.solve_active_set`, from
    their last active sets), finished and certified on their returned data (a row it
    cannot solve is NaN, certified ``inf``: the caller names it).
    ``hessians(rows)``: their ``P``, shared ``(n, n)`` or ``(len(rows), n, n)``."""
    from ..problem import QuadraticProgram
    from .active_set import solve_active_set

    n = q.shape[1]
    Pr = hessians(rows)
    for j, k in enumerate(rows):
        qp = QuadraticProgram(
            P=Pr[j] if Pr.ndim == 3 else Pr, q=q[k], A=A[k] if A.ndim == 3 else A, b=b[k],
            G=G[k] if G.ndim == 3 else G, h=h[k], lb=np.zeros(n),
        )
        try:
            xk, yk, zk, _, (bk, ik), it, _ = solve_active_set(qp, (bounds[k], ineq[k]))
        except np.linalg.LinAlgError:  # no answer: NaN, which the certificate refuses
            x[k], y[k], z[k] = np.nan, np.nan, np.nan
        else:
            x[k], y[k], z[k], bounds[k], ineq[k] = xk, yk, zk, bk, ik
            iterations[k] += it
        fallback[k] = True
    # weakly active variables a rounding error below 0: clipped, the clipped part
    # counted in the certificate (a large one fails it); the kernel did the others
    _finish(Pr, A, G, q, x, y, z, bounds, rows, g, w, clipped)
    _certify(A, G, b, h, q, x, y, z, w, g, clipped, rows, residual)


def _retry(hessians, above, q, A, b, G, h, x, y, z, w, g, clipped, bounds, ineq, residual,
           iterations, fallback) -> None:
    """Rows whose certificate is not ``<= above`` solved again by :func:`_single_qp`,
    then (those still above) their multipliers fitted anew at their point
    (:func:`_refit_multipliers`: at a degenerate vertex the equality and inequality rows
    are dependent on the active bounds, and a solve's multipliers can be far from the
    small sign-feasible ones); each row keeps the answer that certifies best (the
    first on a tie or a failure)."""
    arrays = (q, A, b, G, h, x, y, z, w, g, clipped, bounds, ineq, residual, iterations,
              fallback)
    for attempt in (_single_qp, _refit_multipliers):
        rows = np.flatnonzero(~(residual <= above))
        if not rows.size:
            return
        kept = [a[rows].copy() for a in (x, y, z, w, g, clipped, bounds, ineq, residual,
                                         fallback)]
        try:
            attempt(hessians, rows, *arrays)
        except ValueError:  # no second answer: the first stands
            better = np.zeros(rows.size, bool)
        else:
            old = kept[8]
            better = (residual[rows] < old) | (np.isnan(old) & ~np.isnan(residual[rows]))
        back = rows[~better]
        for a, v in zip((x, y, z, w, g, clipped, bounds, ineq, residual, fallback), kept,
                        strict=True):
            a[back] = v[~better]


def _refit_multipliers(hessians, rows, q, A, b, G, h, x, y, z, w, g, clipped, bounds, ineq,
                       residual, iterations, fallback) -> None:
    """``rows``' multipliers fitted at their (clipped) point on the active set the point
    itself shows (bounds at 0, inequalities within a rounding error of ``h``):
    :func:`.active_set.sign_feasible_multipliers`; finished and certified again."""
    from ..problem import QuadraticProgram
    from .active_set import sign_feasible_multipliers

    n = q.shape[1]
    Pr = hessians(rows)
    for j, k in enumerate(rows):
        Gk = G[k] if G.ndim == 3 else G
        xk = np.maximum(x[k], 0.0)
        qp = QuadraticProgram(
            P=Pr[j] if Pr.ndim == 3 else Pr, q=q[k], A=A[k] if A.ndim == 3 else A, b=b[k],
            G=Gk, h=h[k], lb=np.zeros(n),
        )
        gx = Gk @ xk
        near = 1e-12 * np.maximum(np.maximum(np.abs(h[k]), np.abs(gx)), 1.0)
        bk, ik = xk <= 0.0, np.abs(h[k] - gx) <= near
        fit = sign_feasible_multipliers(qp, xk, bk, ik)
        if fit is None:
            continue
        y[k], z[k] = fit[0], fit[1]
        bounds[k], ineq[k] = bk, ik
        fallback[k] = True
    _finish(Pr, A, G, q, x, y, z, bounds, rows, g, w, clipped)
    _certify(A, G, b, h, q, x, y, z, w, g, clipped, rows, residual)


def _finish(P, A, G, q, x, y, z, bounds, rows, g, w, clipped) -> None:
    """The kernel's finishing of a row (``_batch_kernel._finish_row``) in numpy, for
    ``rows`` (the fallback's): ``x``, ``z`` clipped at 0, ``clipped``, ``g = P x + q``,
    ``w``.  ``P`` ``(n, n)`` shared or ``(len(rows), n, n)``; ``A``, ``G`` shared or
    stacked ``(N, ., n)``."""
    xs = x[rows]
    clipped[rows] = np.maximum(-xs.min(axis=1, initial=0.0), 0.0)
    x[rows] = xs = np.maximum(xs, 0.0)
    z[rows] = zs = np.maximum(z[rows], 0.0)
    gs = _matvec(P, xs) + q[rows]
    grad = gs.copy()
    if A.shape[-2]:
        grad += y[rows] @ A if A.ndim == 2 else np.einsum("kij,ki->kj", A[rows], y[rows])
    if G.shape[-2]:
        grad += zs @ G if G.ndim == 2 else np.einsum("kij,ki->kj", G[rows], zs)
    g[rows] = gs
    w[rows] = np.where(bounds[rows], np.maximum(grad, 0.0), 0.0)


def family_hessians(U, B, D, alpha, p) -> np.ndarray:
    """``P_k = (alpha_k U + B) * (p_k p_k') + D``, stacked ``(N, n, n)`` (numpy): the
    Hessians of :func:`solve_family`'s rows, the same operations in the same order."""
    n = D.shape[0]
    G = np.asarray(alpha, float)[:, None] * U
    G += B
    p = np.asarray(p, float)
    H = G.reshape(-1, n, n) * (p[:, :, None] * p[:, None, :])
    H += D
    return H


def solve_family(U, B, D, alpha, p, Z, threshold, q, A, b, G, h, *, max_iter: int = 30,
                 out: dict | None = None, retry_above: float | None = None):
    """Solve ``N`` QPs whose Hessians are one family, assembled, checked and solved in
    one compiled pass (no ``(N, n, n)`` stack): ``P_k = (alpha_k U + B) * (p_k p_k') + D``.

    ``U``, ``B`` flat ``(n * n,)``, ``D`` ``(n, n)``, ``alpha`` ``(N,)``, ``p``
    ``(N, n)``; ``A``, ``G`` shared; ``q, b, h`` as :func:`solve_batch`.  Before a
    row is solved its Hessian must pass the determinacy rule (``Z' P_k Z -
    threshold * max_i P_k,ii`` positive definite, ``Z`` a basis of the equalities'
    null space: :func:`footqp.formulation.determinate`).  ``out``: preallocated outputs,
    and ``retry_above``, as :func:`solve_batch`'s.

    Returns
    -------
    (BatchKKT or None, int)
        The certified solutions and -1, or ``None`` and the first row whose Hessian
        fails the rule.
    """
    q = np.require(q, float, ["C", "W"])
    N, n = q.shape
    b = np.require(np.asarray(b, float).reshape(N, -1), float, ["C", "W"])
    h = np.require(np.asarray(h, float).reshape(N, -1), float, ["C", "W"])
    me, mi = b.shape[1], h.shape[1]
    A = np.ascontiguousarray(np.asarray(A, float).reshape(me, n))
    G = np.ascontiguousarray(np.asarray(G, float).reshape(mi, n))
    U, B, D = (np.ascontiguousarray(M, dtype=float) for M in (U, B, D))
    alpha = np.ascontiguousarray(alpha, dtype=float)
    p = np.ascontiguousarray(p, dtype=float)
    Z = np.ascontiguousarray(Z, dtype=float)
    x, y, z, w, residual, iterations, fallback = _outputs(out, N, n, me, mi)
    g, clipped = np.empty((N, n)), np.empty(N)
    bounds, ineq = np.zeros((N, n), bool), np.zeros((N, mi), bool)
    status = np.zeros(N, np.int8)
    bad = family_rows(U, B, D, alpha, p, Z, float(threshold), A, G, q, b, h, int(max_iter),
                      x, y, z, w, g, clipped, bounds, ineq, iterations, status, residual,
                      _cap())
    if bad >= 0:
        return None, int(bad)
    pending = np.flatnonzero((status == UNSETTLED) | (status == SINGULAR))

    def hessians(rows):
        return family_hessians(U, B, D, alpha[rows], p[rows])

    arrays = (q, A, b, G, h, x, y, z, w, g, clipped, bounds, ineq, residual, iterations,
              fallback)
    if pending.size:  # the single-QP method, then the point prepared as solve_batch does
        _single_qp(hessians, pending, *arrays)
    if retry_above is not None:
        _retry(hessians, retry_above, *arrays)
    return BatchKKT(x, y, z, w, bounds, ineq, residual, iterations, fallback), -1


def _outputs(out, N, n, me, mi):
    """``x, y, z, w, residual, iterations, fallback``: the caller's ``out`` arrays (checked,
    and reset where the kernels accumulate), else new ones."""
    if out is None:
        return (np.zeros((N, n)), np.zeros((N, me)), np.zeros((N, mi)), np.empty((N, n)),
                np.empty(N), np.zeros(N, np.int32), np.zeros(N, bool))
    spec = (("x", (N, n), np.float64), ("y", (N, me), np.float64), ("z", (N, mi), np.float64),
            ("w", (N, n), np.float64), ("residual", (N,), np.float64),
            ("iterations", (N,), np.int32), ("fallback", (N,), np.bool_))
    arrays = []
    for name, shape, dtype in spec:
        a = out[name]
        if a.shape != shape or a.dtype != dtype or not a.flags.c_contiguous or \
                not a.flags.writeable:
            raise ValueError(f"out[{name!r}] must be a writable C-contiguous {shape} "
                             f"{np.dtype(dtype).name} array, got {a.shape} {a.dtype}")
        arrays.append(a)
    x, y, z, w, residual, iterations, fallback = arrays
    iterations[...] = 0  # x, y, z, w, residual: written for every row before they are read
    fallback[...] = False
    return x, y, z, w, residual, iterations, fallback


def _cap() -> float:
    from ..problem import MULTIPLIER_CAP

    return float(MULTIPLIER_CAP)


def _certify(A, G, b, h, q, x, y, z, w, g, clipped, rows, residual) -> None:
    """``residual[rows]``: the certificate (:func:`kkt_residual_max`) of those rows, on
    their returned data (the rows the kernel did not settle and certify itself)."""
    if not len(rows):
        return
    A = A[rows] if A.ndim == 3 else A
    G = G[rows] if G.ndim == 3 else G
    residual[rows] = kkt_residual_max(A, G, b[rows], h[rows], x[rows], z[rows], w[rows], None,
                                      y=y[rows], q=q[rows], clipped=clipped[rows], g=g[rows])


def _matvec(M, v):
    """``M @ v`` row-wise for shared ``M`` (2-D) or stacked ``M`` (3-D)."""
    if M.ndim == 2:
        return v @ M.T
    return np.einsum("kij,kj->ki", M, v)


def _grad(P, A, G, x, y, z, q):
    """``P x + q + A'y + G'z`` per QP."""
    out = _matvec(P, x) + q
    if A.shape[-2]:
        out += y @ A if A.ndim == 2 else np.einsum("kij,ki->kj", A, y)
    if G.shape[-2]:
        out += z @ G if G.ndim == 2 else np.einsum("kij,ki->kj", G, z)
    return out


def kkt_residual_max(A, G, b, h, x, z, w, grad, *, y, q, clipped=None, g=None):
    """The certificate per QP (``lb = 0``), batched: ``KKTResiduals.max`` of each row.

    :func:`footqp.problem.kkt_residual_arrays` (the one definition, relative to
    the scales of :class:`footqp.problem.KKTResiduals`) for stacked points
    ``(N, n)`` with ``grad = P x + q + A'y + G'z``.  ``A`` and ``G`` are shared
    ``(m, n)`` or stacked ``(N, m, n)``.  ``clipped`` ``(N,)``: how far below 0 the
    point was before it was clipped (counted relative to the primal scale).  ``g``
    ``(N, n)``: ``P x + q`` if the caller has it (else derived from ``grad``, which
    loses digits when the multipliers' terms are much larger than the gradient).
    """
    from ..problem import MULTIPLIER_CAP, kkt_residual_arrays

    N = x.shape[0]
    y = np.asarray(y, float).reshape(N, -1)
    z = np.asarray(z, float).reshape(N, -1)
    if g is None:
        g = grad - (y @ A if A.ndim == 2 else np.einsum("kij,ki->kj", A, y))
        if G.shape[-2]:
            g = g - (z @ G if G.ndim == 2 else np.einsum("kij,ki->kj", G, z))
    if G.ndim == 3 and G.shape[-2] == 0:  # no inequality rows: nothing per row
        G = np.zeros((0, x.shape[1]))
    if A.ndim == 3 and A.shape[-2] == 0:
        A = np.zeros((0, x.shape[1]))
    if A.ndim == 2 and G.ndim == 2:  # shared constraints: one compiled pass
        from ._certificate_kernel import certificate_rows

        def rows(a):
            a = np.asarray(a, float)
            return np.ascontiguousarray(np.broadcast_to(a, (N, a.shape[-1])))

        out = np.empty(N)
        certificate_rows(np.ascontiguousarray(A, dtype=float),
                         np.ascontiguousarray(G, dtype=float).reshape(-1, x.shape[1]),
                         rows(b), rows(h), rows(q), np.ascontiguousarray(x), y, z,
                         np.ascontiguousarray(w), np.ascontiguousarray(g, dtype=float),
                         np.zeros(N) if clipped is None else np.asarray(clipped, float), out,
                         MULTIPLIER_CAP)
        return out
    primal, dual, comp, sp, _ = kkt_residual_arrays(A, G, b, h, 0.0, q, x, y, z, w, g)
    out = np.maximum(np.maximum(primal, dual), comp)
    if clipped is not None:
        out = np.maximum(out, clipped / sp)
    return np.where(np.isnan(out), np.inf, out)
