"""Clarabel (interior point) through its own Python API.

Clarabel solves ``min 1/2 x'Px + q'x  s.t.  A x + s = b, s in K`` with dual
``z in K*`` and stationarity ``P x + q + A'z = 0``.  footqp's problem is stacked as

* ``A x + s = b``, ``s`` in the zero cone (equalities),
* ``G x + s = h``, ``s >= 0`` (inequalities),
* ``-x + s = -lb``, ``s >= 0`` (bounds),

so Clarabel's ``z`` is directly ``(y, z, w)`` in footqp's convention
(``P x + q + A'y + G'z - w = 0``).
"""

from __future__ import annotations

import functools
import time

import numpy as np

from ..problem import QuadraticProgram
from ._base import SolverResult

__all__ = ["solve"]

NAME = "clarabel"


class _CSC:
    """A CSC matrix as Clarabel reads it (``data, indices, indptr, nnz, shape``).

    Built here with a canonical pattern (sorted, no duplicates), so scipy's
    construction checks (~50 us a matrix, as long as Clarabel's whole solve of
    a foot) are not needed.
    """

    __slots__ = ("data", "indices", "indptr", "nnz", "shape")
    has_canonical_format = True
    has_sorted_indices = True

    def __init__(self, data, indices, indptr, shape):
        self.data = np.ascontiguousarray(data, dtype=float)
        self.indices = indices
        self.indptr = indptr
        self.nnz = int(indptr[-1])
        self.shape = shape


@functools.lru_cache(maxsize=8)
def _upper_pattern(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(rows, cols, indptr)`` of the full upper triangle of an ``n x n`` matrix in CSC
    order (a constant per ``n``, read-only)."""
    cols, rows = np.tril_indices(n)  # column-major order of the upper triangle
    indptr = np.zeros(n + 1, np.int64)
    np.cumsum(np.arange(1, n + 1), out=indptr[1:])
    out = (rows.astype(np.int64), cols.astype(np.int64), indptr)
    for a in out:
        a.setflags(write=False)
    return out


def _upper_csc(P: np.ndarray) -> _CSC:
    """The upper triangle of ``P``, every entry stored (these problems are small and
    dense: a sparsity search costs more than it saves)."""
    n = P.shape[0]
    rows, cols, indptr = _upper_pattern(n)
    return _CSC(P[rows, cols], rows, indptr, (n, n))


def _constraint_csc(M: np.ndarray) -> _CSC:
    """``[M; -I]`` in CSC: ``M`` (the equality and inequality rows) dense, then the
    bounds' identity, one entry per column."""
    k, n = M.shape
    data = np.empty((n, k + 1))  # column by column: M's column, then the -1
    data[:, :k] = M.T
    data[:, k] = -1.0
    indices, indptr = _constraint_pattern(k, n)
    return _CSC(data.ravel(), indices, indptr, (k + n, n))


@functools.lru_cache(maxsize=8)
def _constraint_pattern(k: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``(indices, indptr)`` of :func:`_constraint_csc` (a constant per shape, read-only)."""
    idx = np.empty((k + 1, n), np.int64)
    idx[:k] = np.arange(k)[:, None]
    idx[k] = k + np.arange(n)
    indices = idx.ravel(order="F")
    indptr = np.arange(0, (k + 1) * n + 1, k + 1, dtype=np.int64)
    for a in (indices, indptr):
        a.setflags(write=False)
    return indices, indptr


def solve(
    qp: QuadraticProgram,
    *,
    tolerance: float | None = None,
    subsolver: str | None = None,
    warm_start=None,
    **options,
) -> SolverResult:
    """Solve ``qp`` with Clarabel.

    ``tolerance`` sets ``tol_gap_abs``, ``tol_gap_rel`` and ``tol_feas`` (``None``:
    Clarabel's defaults); ``options`` are further ``DefaultSettings`` attributes.
    ``subsolver`` and ``warm_start`` are ignored.
    """
    del subsolver, warm_start
    import clarabel

    t0 = time.perf_counter()
    n, me, mi = qp.n, qp.m_eq, qp.m_in
    if "clarabel" not in qp.memo:
        qp.memo["clarabel"] = (
            _upper_csc(qp.P),
            _constraint_csc(np.vstack([qp.A, qp.G])),
            np.concatenate([qp.b, qp.h, -qp.lb]),
            np.array(qp.q),
        )
    P, Ac, bc, qc = qp.memo["clarabel"]
    cones = []
    if me:
        cones.append(clarabel.ZeroConeT(me))
    cones.append(clarabel.NonnegativeConeT(mi + n))
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    if tolerance is not None:
        settings.tol_gap_abs = tolerance
        settings.tol_gap_rel = tolerance
        settings.tol_feas = tolerance
    for key, value in options.items():
        if not hasattr(settings, key):
            raise ValueError(f"unknown Clarabel setting {key!r}")
        setattr(settings, key, value)
    solver = clarabel.DefaultSolver(P, qc, Ac, bc, cones, settings)
    t1 = time.perf_counter()
    sol = solver.solve()
    t2 = time.perf_counter()

    status = str(sol.status)
    success = sol.status == clarabel.SolverStatus.Solved
    if sol.status == clarabel.SolverStatus.AlmostSolved:
        status = "AlmostSolved (reduced accuracy; not counted as solved)"
    info = {"obj_val": sol.obj_val, "r_prim": sol.r_prim, "r_dual": sol.r_dual,
            "wall_time": t2 - t1}
    x = np.array(sol.x)
    zc = np.array(sol.z)
    if x.shape != (n,) or not np.all(np.isfinite(x)):
        return SolverResult(None, None, None, None, False, status, NAME,
                            setup_time=t1 - t0, solve_time=sol.solve_time,
                            iterations=int(sol.iterations), info=info)
    y, z, w = zc[:me], zc[me:me + mi], zc[me + mi:]
    return SolverResult(x, y, z, w, bool(success), status, NAME, setup_time=t1 - t0,
                        solve_time=float(sol.solve_time), iterations=int(sol.iterations),
                        info=info)
