"""Compiled (numba) row loops of the certificate and the determinacy rule, for batches.

:func:`certificate_rows` is :func:`footqp.problem.kkt_residual_arrays` (the one
definition) written out for shared ``A``, ``G`` and ``lb = 0``, one row after the
other, so a batch is certified in one pass without ``(N, n)`` temporaries;
:func:`reduced_positive_definite` is :func:`footqp.formulation.determinate`'s
test (``Z'PZ - t I`` positive definite, by a Cholesky factorisation) for a stack
of Hessians.  tests/test_certificates.py checks both against the numpy
definitions.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = [
    "certificate_row",
    "certificate_rows",
    "reduced_hessian_sparse",
    "reduced_pd_one",
    "reduced_pd_sparse",
    "reduced_positive_definite",
]

_TINY = 2.2250738585072014e-308


@numba.njit(cache=True, nogil=True, inline="always")
def _row_norm(G, j):  # pragma: no cover
    """``|G_j|``, the infinity norm of row ``j``."""
    gn = 0.0
    for i in range(G.shape[1]):
        gn = max(gn, abs(G[j, i]))
    return gn


@numba.njit(cache=True, nogil=True, inline="always")
def certificate_row(A, G, b, h, q, x, y, z, w, g, clipped, k, cap):  # pragma: no cover
    """``KKTResiduals.max`` of row ``k`` (``g = P x + q``; ``A``, ``G`` the row's
    ``(me, n)``, ``(mi, n)``), and at least ``clipped[k] / primal_scale`` (how far below 0
    the point was before it was clipped); ``inf`` when the result is NaN or any of the
    row's ``x, y, z, w, g, q, b, h, clipped`` is not finite.  The one row of
    :func:`certificate_rows`, inlined into the batch kernels' last pass so a settled
    row is certified on its returned data as it is written."""
    n = x.shape[1]
    me = A.shape[0]
    mi = G.shape[0]
    sp = _TINY
    primal = 0.0
    for i in range(n):
        sp = max(sp, abs(x[k, i]))
        primal = max(primal, -x[k, i])
    for j in range(me):
        acc = 0.0
        for i in range(n):
            acc += A[j, i] * x[k, i]
        sp = max(sp, abs(b[k, j]), abs(acc))
        primal = max(primal, abs(acc - b[k, j]))
    for j in range(mi):
        acc = 0.0
        for i in range(n):
            acc += G[j, i] * x[k, i]
        sp = max(sp, abs(h[k, j]), abs(acc))
        primal = max(primal, acc - h[k, j])
    sg = 0.0  # the gradient's own scale
    sm = 0.0  # the multipliers' terms
    dual = 0.0
    for i in range(n):
        ca = 0.0
        for j in range(me):
            ca += A[j, i] * y[k, j]
        cg = 0.0
        for j in range(mi):
            cg += G[j, i] * z[k, j]
        gi = g[k, i]
        sg = max(sg, abs(gi), abs(q[k, i]))
        sm = max(sm, abs(ca), abs(cg), abs(w[k, i]))
        dual = max(dual, abs(gi + ca + cg - w[k, i]), -w[k, i])
    sd = max(sg, min(sm, cap * sg), _TINY)
    for j in range(mi):
        dual = max(dual, -z[k, j] * _row_norm(G, j))
    comp = 0.0
    for i in range(n):
        comp = max(comp, abs(min(w[k, i] / sd, x[k, i] / sp)))
    for j in range(mi):
        gx = 0.0  # G_j x, the sum of the primal loop again
        for i in range(n):
            gx += G[j, i] * x[k, i]
        comp = max(comp, abs(min(z[k, j] * _row_norm(G, j) / sd, (h[k, j] - gx) / sp)))
    r = max(primal / sp, dual / sd, comp, clipped[k] / sp)
    # numba's max(a, nan) is a (only a NaN first argument propagates): a NaN anywhere in
    # the row's data would be dropped by the maxima above, so the row's numbers are
    # checked on their own (v * 0 is 0 exactly for a finite v, NaN for inf and NaN)
    fin = clipped[k] * 0.0
    for i in range(n):
        fin += x[k, i] * 0.0 + w[k, i] * 0.0 + g[k, i] * 0.0 + q[k, i] * 0.0
    for j in range(me):
        fin += y[k, j] * 0.0 + b[k, j] * 0.0
    for j in range(mi):
        fin += z[k, j] * 0.0 + h[k, j] * 0.0
    return r if r == r and fin == 0.0 else np.inf


@numba.njit(cache=True)
def certificate_rows(A, G, b, h, q, x, y, z, w, g, clipped, out,
                     cap=1e3):  # pragma: no cover
    """``out[k]``: ``KKTResiduals.max`` of row ``k`` (``g = P x + q``),
    and at least ``clipped[k] / primal_scale`` (how far below 0 the point was before it
    was clipped).  ``cap``: :data:`footqp.problem.MULTIPLIER_CAP`.  Each row is
    :func:`certificate_row`."""
    for k in range(x.shape[0]):
        out[k] = certificate_row(A, G, b, h, q, x, y, z, w, g, clipped, k, cap)


@numba.njit(cache=True, nogil=True)
def _shifted_cholesky(R, m, shift):  # pragma: no cover
    """Cholesky of ``R[:m, :m] - shift I`` in place (lower triangle of ``R`` read and
    written); ``False`` at the first pivot that is not > 0, i.e. not positive definite."""
    for j in range(m):
        d = R[j, j] - shift
        for p in range(j):
            d -= R[j, p] * R[j, p]
        if not d > 0.0:
            return False
        d = np.sqrt(d)
        R[j, j] = d
        for i in range(j + 1, m):
            s = R[i, j]
            for p in range(j):
                s -= R[i, p] * R[j, p]
            R[i, j] = s / d
    return True


@numba.njit(cache=True, nogil=True)
def reduced_pd_one(P, Z, shift, T, R):  # pragma: no cover
    """Whether ``Z' P Z - shift I`` is positive definite (Cholesky), for one ``(n, n)``
    ``P``; ``T`` ``(n, m)`` and ``R`` ``(m, m)`` are work arrays.  The one row test of
    :func:`reduced_positive_definite` (and of the fused batch kernel)."""
    n = P.shape[0]
    m = Z.shape[1]
    # T = P Z and R = Z'T (lower triangle), each entry summed over j (i) in order; the
    # loops run the independent entries side by side (same sums, not one long chain)
    for i in range(n):
        for c in range(m):
            T[i, c] = 0.0
        for j in range(n):
            pij = P[i, j]
            for c in range(m):
                T[i, c] += pij * Z[j, c]
    for r in range(m):
        for c in range(r + 1):
            R[r, c] = 0.0
        for i in range(n):
            zir = Z[i, r]
            for c in range(r + 1):
                R[r, c] += zir * T[i, c]
    return _shifted_cholesky(R, m, shift)


@numba.njit(cache=True)
def reduced_positive_definite(P, Z, shift, out):  # pragma: no cover
    """``out[k]``: whether ``Z' P[k] Z - shift[k] I`` is positive definite (Cholesky)."""
    N, n = P.shape[0], P.shape[1]
    m = Z.shape[1]
    T = np.empty((n, m))
    R = np.empty((m, m))
    for k in range(N):
        out[k] = reduced_pd_one(P[k], Z, shift[k], T, R)


@numba.njit(cache=True, nogil=True, inline="always")
def reduced_hessian_sparse(P, Z, nz, count, Pt, Tt, R):  # pragma: no cover
    """The lower triangle of ``R = Z' P Z`` skipping the exact zeros of ``Z``
    (``nz[c, :count[c]]``: the rows of column ``c`` that are not 0, increasing), and
    ``Tt = (P Z)'``: the arithmetic of :func:`reduced_pd_sparse` before its Cholesky."""
    n = P.shape[0]
    m = Z.shape[1]
    for i in range(n):
        for j in range(n):
            Pt[j, i] = P[i, j]
    for c in range(m):  # Tt[c, i] = sum_j P[i, j] Z[j, c], j increasing
        for i in range(n):
            Tt[c, i] = 0.0
        for e in range(count[c]):
            j = nz[c, e]
            zjc = Z[j, c]
            for i in range(n):
                Tt[c, i] += Pt[j, i] * zjc
    for r in range(m):  # R[r, c] = sum_i Z[i, r] T[i, c], i increasing
        for c in range(r + 1):
            acc = 0.0
            for e in range(count[r]):
                i = nz[r, e]
                acc += Z[i, r] * Tt[c, i]
            R[r, c] = acc


@numba.njit(cache=True, nogil=True)
def reduced_pd_sparse(P, Z, nz, count, shift, Pt, Tt, R):  # pragma: no cover
    """:func:`reduced_pd_one` skipping the exact zeros of ``Z`` (``nz[c, :count[c]]``:
    the rows of column ``c`` that are not 0, increasing).  The same sums in the same
    order without their ``0 * value`` terms, so the same verdict for a finite ``P``
    (the force row's basis is 25 non-zeros of 90).  Work arrays: ``Pt`` ``(n, n)``,
    ``Tt`` ``(m, n)`` (``P'`` and ``(P Z)'``, so the inner loops run along rows) and
    ``R`` ``(m, m)``."""
    reduced_hessian_sparse(P, Z, nz, count, Pt, Tt, R)
    return _shifted_cholesky(R, Z.shape[1], shift)
