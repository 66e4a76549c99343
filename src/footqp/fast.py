"""The fast exact path: one assembled foot, cached KKT inverses, warm-started solves.

For a fixed foot (compliance, heel height, alpha) only the right-hand side of
the contact QP changes between load cases (beta, heel share, moment).
:class:`PreparedFoot` caches the masked KKT inverse of each active set it meets
(:class:`footqp.solvers.batch.SharedKKT`) and starts every solve from the
previous answer's active set, so a solve is usually one 11 x 21 product plus
the KKT certificate.

>>> import footqp
>>> from footqp.cases import paper_case
>>> fast = footqp.PreparedFoot(footqp.assemble(footqp.load_parameters(), paper_case(24)))
>>> x, residual = fast.solve_arrays()
>>> bool(x[4] == 0.0 and residual < 1e-12)
True
"""

from __future__ import annotations

import numba  # a core dependency (footqp.solvers._batch_kernel)
import numpy as np

from .assembly import AssembledFoot
from .errors import SolverError
from .formulation import contact_qp
from .problem import EXACT_TOLERANCE, KKTResiduals, check_tolerance
from .solution import ContactSolution
from .solvers._contact_kernel import certificate as _certificate
from .solvers._contact_kernel import sign_update
from .solvers.batch import SharedKKT

__all__ = ["PreparedFoot"]

_TINY = float(np.finfo(float).tiny)
_EMPTY = np.zeros(0)
_EMPTY.setflags(write=False)


class PreparedFoot:
    """Exact, certified contact solves of one assembled foot, many right-hand sides.

    Parameters
    ----------
    foot
        The assembled foot; its QP's ``P, A, G`` are kept, ``q, b, h`` may vary.
    tolerance
        Largest accepted relative KKT residual (:class:`~footqp.problem.KKTResiduals`;
        finite, ``> 0``, ``<= 1e-3``).
    max_iter
        Active-set steps before giving up (then :class:`SolverError`).

    Notes
    -----
    Holds a cache (one ``11 x 21`` array per active set met); it is the caller's
    object, not global state.
    """

    def __init__(self, foot: AssembledFoot, *, tolerance: float = EXACT_TOLERANCE,
                 max_iter: int = 30):
        self.foot = foot
        self.qp = contact_qp(foot)
        qp = self.qp
        self._kkt = SharedKKT(qp.P, qp.A, qp.G)
        self.n, self.me, self.mi = qp.n, qp.m_eq, qp.m_in
        self._bounds = np.zeros(self.n, bool)
        self._ineq = np.zeros(self.mi, bool)
        self._code = 0
        self._weights = [1 << i for i in range(self.n + self.mi)]
        self.tolerance = check_tolerance(tolerance)
        self.max_iter = int(max_iter)
        self._P, self._A, self._G = qp.P, qp.A, qp.G
        if self.me != 1 or self.mi > 1:  # the shape of footqp.formulation.contact_qp
            raise ValueError("PreparedFoot needs a contact QP (one equality row, at most "
                             "one inequality row)")
        self._a = np.ascontiguousarray(qp.A[0])
        self._amax = float(np.abs(self._a).max())
        self._g = np.ascontiguousarray(qp.G[0]) if self.mi else _EMPTY
        self._gmax = float(np.abs(self._g).max()) if self.mi else 0.0
        self._entries: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def _entry(self, code: int, bounds: np.ndarray, ineq: np.ndarray):
        """``(map, keep)`` of an active set: ``(rhs * keep) @ map = [x, y, z, grad - q]``."""
        entry = self._entries.get(code)
        if entry is None:
            keep = np.ones(self.n + self.me + self.mi)
            keep[: self.n] = ~bounds
            keep[self.n + self.me :] = ineq
            entry = (self._kkt.inverse(code, bounds, ineq), keep)
            self._entries[code] = entry
        return entry

    def linear_term(self, *, beta_deg=None, floor_offset_cm=None) -> np.ndarray:
        """``q`` of this foot's contact QP for another floor tilt and/or supports.

        ``beta`` and the supports under the heads change only ``q`` (eq. 3:
        ``Delta_j = z_j tan(beta) + s_j``), so ``solve_arrays(q=...)`` solves them
        with this foot's cached KKT inverses.  The values are validated as in
        :class:`footqp.LoadCase` (``None`` keeps the foot's own)::

            x, res = fast.solve_arrays(q=fast.linear_term(floor_offset_cm=(0.2, 0, 0, 0, 0)))
        """
        from .assembly import check_supports, contact_linear, floor_offsets

        changes = {}
        if beta_deg is not None:
            changes["beta_deg"] = beta_deg
        if floor_offset_cm is not None:
            changes["floor_offset_cm"] = floor_offset_cm
        case = self.foot.case.replace(**changes)
        f = self.foot
        check_supports(f.params, case.floor_offset_cm)
        delta = floor_offsets(f.params, case.beta_deg, case.floor_offset_cm)
        return contact_linear(delta, f.theta, f.stiffness, f.windlass)

    def solve_arrays(self, q=None, b=None, h=None) -> tuple[np.ndarray, float]:
        """``(x, kkt_residual)`` for ``q, b, h`` (default: the foot's own).

        ``x = [R_1..R_5, T_1..T_5]`` and the certificate's ``max``
        (:class:`~footqp.problem.KKTResiduals`, relative); raises
        :class:`SolverError` if the certificate fails or the problem has no
        solution (e.g. ``b < 0``).
        """
        x, _, _, _, _, res = self._solve(q, b, h)
        return x, res.max

    def _check(self, name: str, value, size: int) -> np.ndarray:
        arr = np.asarray(value, dtype=float)
        if arr.shape != (size,):
            from .errors import ProblemDataError

            arr = arr.reshape(-1)
            if arr.shape != (size,):
                raise ProblemDataError(f"PreparedFoot: {name} must have {size} entries, "
                                       f"got shape {np.shape(value)}")
        return arr

    def _solve(self, q, b, h):
        """``(x, y, z, w, (bounds, ineq), residuals)`` of one solve, certified."""
        qp = self.qp
        n, me, mi = self.n, self.me, self.mi
        q = qp.q if q is None else self._check("q", q, n)
        b = qp.b if b is None else self._check("b", b, me)
        h = qp.h if h is None else self._check("h", h, mi)
        s = n + me + mi
        rhs_full = np.concatenate((-q, b, h))
        # sign tolerances in the units of each side (scale-invariant, as the certificate)
        tp = 1e-13 * max(abs(float(b[0])), abs(float(h[0])) if mi else 0.0)
        gr = self._g if mi else self._a
        out = np.empty(s + n)
        bounds, ineq, code = self._bounds, self._ineq, self._code
        for _ in range(self.max_iter):
            mapping, keep = self._entry(code, bounds, ineq)
            if mapping is None:  # dependent active constraints: the general method
                return self._solve_general(q, b, h, bounds, ineq)
            nb = bounds.copy()
            ni = ineq.copy()
            if _step(rhs_full, keep, mapping, q, h, gr, mi > 0, n, s, tp, out, nb, ni):
                break
            bounds, ineq = nb, ni
            code = int(np.dot(np.concatenate((bounds, ineq)), self._weights))
        else:  # cycling (e.g. a nearly dependent active set): the general method decides
            return self._solve_general(q, b, h, bounds, ineq)
        x = out[:n]
        self._bounds, self._ineq, self._code = bounds, ineq, code
        return self._certify(x, out[n : n + me], out[n + me : s], q, b, h, bounds, ineq)

    def _certify(self, x_raw, y, z_raw, q, b, h, bounds, ineq):
        """The certificate of :class:`~footqp.problem.KKTResiduals` on the returned point.

        The terms of :func:`footqp.problem.kkt_residual_arrays`, written out for this
        QP's shape (one equality row, at most one inequality row, ``lb = 0``) in one
        compiled loop (:func:`_certificate`): the batched numpy function costs more
        than the whole solve here.  tests/test_certificates.py checks the two agree.
        ``x`` and ``z`` are clipped at 0 only when their negative part is within the
        tolerance; the gaps and slacks ``w`` are the gradient on the active bounds
        (clipped at 0, the clipped part counted in the stationarity residual).
        """
        tol = self.tolerance
        x = np.empty(self.n)
        w = np.empty(self.n)
        y0 = float(y[0])
        z0 = float(z_raw[0]) if self.mi else 0.0
        primal, dual, comp, sp, sd, clip = _certificate(
            x_raw, y0, z0, self.mi > 0, q, float(b[0]), float(h[0]) if self.mi else 0.0,
            bounds, self._P, self._a, self._g if self.mi else self._a, self._amax,
            self._gmax, x, w,
        )
        res = KKTResiduals(primal, dual, comp, sp, sd)
        if not max(primal, dual, comp, clip) <= tol:
            raise SolverError(
                "active-set (fast)", "inaccurate answer",
                f"relative KKT residuals primal {primal:.1e}, dual {dual:.1e}, "
                f"complementarity {comp:.1e}, negative part {clip:.1e} > {tol:.0e}",
            )
        z = np.array([max(z0, 0.0)]) if self.mi else _EMPTY
        return x, y, z, w, (bounds, ineq), res

    def _solve_general(self, q, b, h, bounds, ineq):
        from .problem import QuadraticProgram
        from .solvers.active_set import solve_active_set

        qp = self.qp
        sub = QuadraticProgram(P=qp.P, q=q, A=qp.A, b=b, G=qp.G, h=h, lb=qp.lb)
        try:
            x, y, z, _, (bounds, ineq), _, _ = solve_active_set(sub, (bounds, ineq))
        except np.linalg.LinAlgError as exc:
            raise SolverError("active-set (fast)", "failed", str(exc)) from None
        out = self._certify(x, y, z, q, b, h, bounds, ineq)
        # the next solve starts from this set (its KKT matrix may be singular: the
        # general method is then taken again)
        self._bounds, self._ineq = bounds, ineq
        self._code = int(np.dot(np.concatenate((bounds, ineq)), self._weights))
        return out

    def solve(self) -> ContactSolution:
        """The full certified :class:`~footqp.ContactSolution` of the foot's own case.

        Built from exactly the point the certificate was computed on (its active
        set's multipliers: gaps, slacks, floor height or rotation, heel gap).
        """
        x, y, z, w, (bounds, _), res = self._solve(None, None, None)
        return ContactSolution.from_kkt(
            self.foot, x, y, z, w, bounds, res, status="solved", raw_status="solved",
            solver="active-set (fast)", setup_time=0.0, solve_time=0.0, polish_time=0.0,
            polish_change=0.0, polished=True,
        )


@numba.njit(cache=True)
def _step(rhs, keep, mapping, q, h, gr, has_ineq, n, s, tp, out, nb, ni):  # pragma: no cover
    """One active-set step: ``out = (rhs * keep) @ mapping`` (``[x, y, z, grad - q]``),
    then the sign tests shared with :func:`footqp.solve`
    (:func:`footqp.solvers._contact_kernel.sign_update`).  Updates ``nb``, ``ni`` in
    place; returns whether the set is settled."""
    m = out.shape[0]
    k = rhs.shape[0]
    for j in range(m):
        acc = 0.0
        for i in range(k):
            acc += rhs[i] * keep[i] * mapping[i, j]
        out[j] = acc
    return sign_update(out[:s], out[s:], q, h, gr, has_ineq, n, s, tp, nb, ni)
