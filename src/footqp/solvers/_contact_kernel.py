"""Compiled helpers of one contact QP (numba): the active-set step, its sign tests, the
certificate's terms and the determinacy rule, for the shape of
:func:`footqp.formulation.contact_qp` (one equality row, at most one inequality row,
``lb = 0``).

These are the pieces :func:`footqp.solve` (``solver="active-set"``, and the polish after
any backend) and :class:`footqp.PreparedFoot` share, so the two cannot drift apart:

* :func:`sign_update`: the sign tests of the primal-dual active-set iteration (dual
  tolerance ``1e-13`` times the gradient's scale ``max(|q|, |P x + A'y + G'z + q|)``,
  primal ``1e-13 max(|b|, |h|)``: both scale-invariant), used by
  :func:`solve_contact` and by ``PreparedFoot``'s cached-inverse step;
* :func:`solve_contact`: the iteration for a QP seen once (a new load case: no inverse
  to cache), the KKT system restricted to the free rows and solved by the Gaussian
  elimination of :func:`._batch_kernel._lu_solve`;
* :func:`certificate`: the terms of :func:`footqp.problem.kkt_residual_arrays` (the
  one definition) written out for this shape (tests/test_certificates.py checks they
  agree);
* :func:`detect_contact`: :func:`footqp.solvers.polish.detect_active_set`'s guess of
  the active set from a backend's approximate answer (the polish's warm start);
* :func:`determined`: :func:`footqp.formulation.determinate`'s rule (the reduced Hessian
  minus the threshold positive definite: one Cholesky), by the batch kernels' own
  :func:`._certificate_kernel.reduced_pd_sparse`.

The kernels propose; the caller certifies the returned data and falls back to the
general method (:mod:`.active_set`) when the iteration does not settle, meets a
singular system or its answer fails the certificate.  Compiled on first use and
cached on disk (``cache=True``); ``python benchmarks/bench_fastpath.py`` reports the
first-call compile time.
"""

from __future__ import annotations

import numba
import numpy as np

from ..problem import MULTIPLIER_CAP
from ._batch_kernel import DONE, SINGULAR, UNSETTLED, _lu_solve
from ._certificate_kernel import reduced_pd_sparse

__all__ = ["DONE", "SINGULAR", "UNSETTLED", "certificate", "detect_contact", "determined",
           "max_abs_diff", "sign_update", "solve_contact"]


@numba.njit(cache=True, nogil=True)
def sign_update(sol, gl, q, h, gr, has_ineq, n, s, tp, nb, ni):  # pragma: no cover
    """The sign tests of one active-set step; updates ``nb`` (bounds), ``ni``
    (inequality) in place and returns whether the set is settled (unchanged).

    ``sol = [x, y, z]`` solves the KKT system of the current set, ``gl = P x + A'y +
    G'z`` (the gradient of the Lagrangian without ``q``), ``gr`` the inequality row
    (or any row when there is none), ``tp`` the primal tolerance.  An active bound
    stays active while its multiplier ``gl_i + q_i`` exceeds ``1e-13`` times the
    gradient's scale; a free variable becomes active when it is below ``-tp``; the
    inequality likewise with ``z`` and ``h - G x``.
    """
    gscale = 0.0
    for i in range(n):
        gscale = max(gscale, abs(q[i]), abs(gl[i] + q[i]))
    td = 1e-13 * gscale
    settled = True
    for i in range(n):
        if nb[i]:
            new = gl[i] + q[i] > td
        else:
            new = sol[i] < -tp
        if new != nb[i]:
            settled = False
            nb[i] = new
    if has_ineq:
        gx = 0.0
        for i in range(n):
            gx += gr[i] * sol[i]
        z = sol[s - 1]
        new = z > td if ni[0] else h[0] - gx < -tp
        if new != ni[0]:
            settled = False
            ni[0] = new
    return settled


@numba.njit(cache=True, nogil=True)
def solve_contact(P, q, a, b0, gr, h, has_ineq, tp, max_iter, nb, ni, sol, gl):
    """The active-set iteration on one contact QP, from the set ``nb``, ``ni``.

    Each step solves the KKT system of the set on its free rows (inactive bounds, the
    equality, the inequality when active; the others are ``x_i = 0``, ``z = 0``) by
    :func:`._batch_kernel._lu_solve`, then applies :func:`sign_update`.  Returns
    ``(status, solves, max |a_i|, max |gr_i|)``: status :data:`DONE` (the set is
    settled: ``sol = [x, y, z]`` is its KKT point, ``gl = P x + a y + gr z``, and
    ``nb``, ``ni`` the set), :data:`UNSETTLED` (``max_iter`` solves) or
    :data:`SINGULAR` (a singular or non-finite system).  The caller certifies.
    """
    n = q.shape[0]
    s = n + 1 + (1 if has_ineq else 0)
    amax = 0.0
    gmax = 0.0
    for i in range(n):
        amax = max(amax, abs(a[i]))
        gmax = max(gmax, abs(gr[i]))
    if not has_ineq:
        gmax = 0.0
    K = np.empty((s, s))
    rhs = np.empty(s)
    idx = np.empty(s, np.int64)
    for it in range(max_iter):
        f = 0  # the free rows: inactive bounds, the equality, the active inequality
        for i in range(n):
            if not nb[i]:
                idx[f] = i
                f += 1
        fx = f
        idx[f] = n
        f += 1
        if has_ineq and ni[0]:
            idx[f] = n + 1
            f += 1
        for r in range(f):
            ir = idx[r]
            for c in range(f):
                ic = idx[c]
                if ir < n and ic < n:
                    v = P[ir, ic]
                elif ir < n:
                    v = a[ir] if ic == n else gr[ir]
                elif ic < n:
                    v = a[ic] if ir == n else gr[ic]
                else:
                    v = 0.0
                K[r, c] = v
            if ir < n:
                rhs[r] = -q[ir]
            elif ir == n:
                rhs[r] = b0
            else:
                rhs[r] = h[0]
        if not _lu_solve(K, rhs, f):
            return SINGULAR, it + 1, amax, gmax
        for i in range(s):
            sol[i] = 0.0
        for r in range(f):
            v = rhs[r]
            if not np.isfinite(v):
                return SINGULAR, it + 1, amax, gmax
            sol[idx[r]] = v
        y0 = sol[n]
        z0 = sol[n + 1] if has_ineq else 0.0
        for i in range(n):
            acc = 0.0
            for r in range(fx):
                j = idx[r]
                acc += P[i, j] * sol[j]
            acc += a[i] * y0
            if has_ineq:
                acc += gr[i] * z0
            gl[i] = acc
        if sign_update(sol, gl, q, h, gr, has_ineq, n, s, tp, nb, ni):
            return DONE, it + 1, amax, gmax
    return UNSETTLED, max_iter, amax, gmax


@numba.njit(cache=True)
def certificate(x_raw, y0, z0, has_ineq, q, b0, h0, bounds, P, a, gr, amax, gmax, x, w,
                cap=MULTIPLIER_CAP):  # pragma: no cover
    """The certificate's terms for one contact QP point.

    Fills ``x`` (``x_raw`` clipped at 0) and ``w`` (the gradient on the active
    bounds, clipped at 0); returns ``(primal, dual, complementarity, primal_scale,
    dual_scale, negative part)``: those of :func:`footqp.problem.kkt_residual_arrays`
    at ``(x, y0, max(z0, 0), w)``, and how far below 0 ``x_raw`` or ``z0`` was (in the
    certificate's units).
    """
    n = x_raw.shape[0]
    tiny = 2.2250738585072014e-308
    clip = 0.0
    sp = abs(b0)
    for i in range(n):
        xi = x_raw[i]
        if xi < 0.0:
            clip = max(clip, -xi)
            xi = 0.0
        x[i] = xi
        sp = max(sp, xi)
    zc = max(z0, 0.0)
    ax = 0.0
    gx = 0.0
    for i in range(n):
        ax += a[i] * x[i]
        gx += gr[i] * x[i]
    sp = max(sp, abs(ax))
    if has_ineq:
        sp = max(sp, abs(h0), abs(gx))
    sp = max(sp, tiny)
    sm = max(abs(y0) * amax, zc * gmax)  # the multipliers' terms
    sg = 0.0  # the gradient's own scale
    stat = 0.0
    for i in range(n):
        gi = q[i]
        sg = max(sg, abs(gi))
        for j in range(n):
            gi += P[i, j] * x[j]
        sg = max(sg, abs(gi))
        gf = gi + y0 * a[i]
        if has_ineq:
            gf += zc * gr[i]
        wi = max(gf, 0.0) if bounds[i] else 0.0
        w[i] = wi
        sm = max(sm, wi)
        stat = max(stat, abs(gf - wi))
    sd = max(sg, min(sm, cap * sg), tiny)
    primal = abs(ax - b0)
    if has_ineq:
        primal = max(primal, gx - h0)
    primal /= sp
    comp = 0.0
    for i in range(n):
        comp = max(comp, min(w[i] / sd, x[i] / sp))
    if has_ineq:
        comp = max(comp, abs(min(zc * gmax / sd, (h0 - gx) / sp)))
    clip = clip / sp
    if has_ineq:
        clip = max(clip, -z0 * gmax / sd)
    dual = stat / sd
    return primal, dual, comp, sp, sd, clip


@numba.njit(cache=True, nogil=True)
def determined(P, Z, threshold):  # pragma: no cover
    """The determinacy rule for one Hessian: ``max_i P_ii > 0`` and ``Z'PZ - threshold
    max_i P_ii I`` positive definite (:func:`._certificate_kernel.reduced_pd_sparse`,
    which skips the exact zeros of ``Z``: the same verdict as the dense product)."""
    n = P.shape[0]
    m = Z.shape[1]
    scale = P[0, 0]
    for i in range(1, n):
        scale = max(scale, P[i, i])
    if not scale > 0:
        return False
    nz = np.zeros((m, n), np.int64)
    count = np.zeros(m, np.int64)
    for c in range(m):
        for j in range(n):
            if Z[j, c] != 0.0:
                nz[c, count[c]] = j
                count[c] += 1
    Pt = np.empty((n, n))
    Tt = np.empty((m, n))
    R = np.empty((m, m))
    return reduced_pd_sparse(P, Z, nz, count, threshold * scale, Pt, Tt, R)


@numba.njit(cache=True, nogil=True)
def detect_contact(x, w, z, P, q, gr, has_ineq, h0, data_scale, threshold, nb, ni):
    """The active set a backend's approximate answer points to, for one contact QP: the
    rule of :func:`footqp.solvers.polish.detect_active_set` (``lb = 0``) written out.

    ``w`` (``z``) empty when the backend gives no bound (inequality) multipliers; fills
    ``nb``, ``ni``; returns ``False`` (nothing filled) if ``x`` is not finite.  Bound
    ``i`` is active when ``w_i / s_d > x_i / s_p`` (each side divided by its own scale:
    ``s_p = max(max(|b|, |h|), |x|)``, ``s_d = max(|w|, |P x + q|)``), or without
    multipliers when ``x_i < threshold s_p``; the inequality likewise with
    ``z max|G| / max(|G'z|, |P x + q|)`` and the slack ``h - G x``.
    """
    n = x.shape[0]
    tiny = 2.2250738585072014e-308
    sp = data_scale
    for i in range(n):
        if not np.isfinite(x[i]):
            return False
        sp = max(sp, abs(x[i]))
    sp = max(sp, tiny)
    grad = 0.0
    if w.shape[0] or (has_ineq and z.shape[0]):
        for i in range(n):
            acc = 0.0
            for j in range(n):
                acc += P[i, j] * x[j]
            grad = max(grad, abs(acc + q[i]))
    if w.shape[0]:
        sd = max(grad, tiny)
        for i in range(n):
            sd = max(sd, abs(w[i]))
        for i in range(n):
            nb[i] = w[i] / sd > x[i] / sp
    else:
        for i in range(n):
            nb[i] = x[i] < threshold * sp
    if has_ineq:
        gx = 0.0
        gmax = 0.0
        for i in range(n):
            gx += gr[i] * x[i]
            gmax = max(gmax, abs(gr[i]))
        slack = h0 - gx
        if z.shape[0]:
            gz = 0.0
            for i in range(n):
                gz = max(gz, abs(gr[i] * z[0]))
            sd = max(gz, grad, tiny)
            ni[0] = z[0] * gmax / sd > slack / sp
        else:
            ni[0] = slack < threshold * sp
    return True


@numba.njit(cache=True, nogil=True)
def max_abs_diff(a, b):  # pragma: no cover
    """``max |a - b|`` (the polish's change of the backend's answer)."""
    d = 0.0
    for i in range(a.shape[0]):
        d = max(d, abs(a[i] - b[i]))
    return d
