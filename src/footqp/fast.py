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

import numpy as np

from .assembly import AssembledFoot
from .errors import SolverError
from .formulation import contact_qp
from .problem import kkt_residuals
from .solution import ContactSolution
from .solvers.batch import SharedKKT

__all__ = ["PreparedFoot"]


class PreparedFoot:
    """Exact, certified contact solves of one assembled foot, many right-hand sides.

    Parameters
    ----------
    foot
        The assembled foot; its QP's ``P, A, G`` are kept, ``q, b, h`` may vary.
    tolerance
        Largest accepted KKT residual.
    max_iter
        Active-set steps before giving up (then :class:`SolverError`).

    Notes
    -----
    Holds a cache (one ``11 x 21`` array per active set met); it is the caller's
    object, not global state.
    """

    def __init__(self, foot: AssembledFoot, *, tolerance: float = 1e-10, max_iter: int = 30):
        self.foot = foot
        self.qp = contact_qp(foot)
        qp = self.qp
        self._kkt = SharedKKT(qp.P, qp.A, qp.G)
        self.n, self.me, self.mi = qp.n, qp.m_eq, qp.m_in
        self._bounds = np.zeros(self.n, bool)
        self._ineq = np.zeros(self.mi, bool)
        self._code = 0
        self._weights = [1 << i for i in range(self.n + self.mi)]
        self.tolerance = float(tolerance)
        self.max_iter = int(max_iter)
        self._P, self._A, self._G = qp.P, qp.A, qp.G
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
        from .assembly import contact_linear, floor_offsets

        changes = {}
        if beta_deg is not None:
            changes["beta_deg"] = beta_deg
        if floor_offset_cm is not None:
            changes["floor_offset_cm"] = floor_offset_cm
        case = self.foot.case.replace(**changes)
        f = self.foot
        delta = floor_offsets(f.params, case.beta_deg, case.floor_offset_cm)
        return contact_linear(delta, f.theta, f.stiffness, f.windlass)

    def solve_arrays(self, q=None, b=None, h=None) -> tuple[np.ndarray, float]:
        """``(x, kkt_residual)`` for ``q, b, h`` (default: the foot's own).

        ``x = [R_1..R_5, T_1..T_5]``; raises :class:`SolverError` if the
        certificate fails.
        """
        qp = self.qp
        q = qp.q if q is None else q
        b = qp.b if b is None else b
        h = qp.h if h is None else h
        n, me, s = self.n, self.me, self.n + self.me + self.mi
        rhs_full = np.concatenate((-q, b, h))
        tol = 1e-13
        bounds, ineq, code = self._bounds, self._ineq, self._code
        for _ in range(self.max_iter):
            mapping, keep = self._entry(code, bounds, ineq)
            if mapping is None:  # dependent active constraints: the general method
                return self._solve_general(q, b, h, bounds, ineq)
            out = (rhs_full * keep) @ mapping
            x = out[:n]
            grad = out[s:] + q
            z = out[n + me : s]
            if self.mi:
                slack = h - self._G @ x
                ni = np.where(ineq, z > tol, slack < -tol)
            else:
                ni = ineq
            nb = np.where(bounds, grad > tol, x < -tol)
            if (nb == bounds).all() and (ni == ineq).all():
                break
            bounds, ineq = nb, ni
            code = int(np.dot(np.concatenate((bounds, ineq)), self._weights))
        else:
            raise SolverError("active-set (fast)", f"no settled active set in {self.max_iter}")
        self._bounds, self._ineq, self._code = bounds, ineq, code
        x = np.maximum(x, 0.0)  # weakly active variables a rounding error below 0
        w = np.where(bounds, grad, 0.0)
        # The KKT certificate of the unscaled problem: the terms of
        # footqp.solvers.batch.kkt_residual_max, written out for one point (the
        # batched function costs ~7 us more here, a third of the whole solve;
        # tests/test_batch.py checks the two agree).  x >= 0 holds by the clip above.
        parts = [np.abs(self._A @ x - b), np.abs(grad - w), -w, np.abs(np.minimum(w, x))]
        if self.mi:
            parts += [-slack, -z, np.abs(np.minimum(z, slack))]
        res = float(np.concatenate(parts).max())
        if not res <= self.tolerance:
            raise SolverError("active-set (fast)", f"KKT residual {res:.1e} > {self.tolerance}")
        return x, res

    def _solve_general(self, q, b, h, bounds, ineq) -> tuple[np.ndarray, float]:
        from .problem import QuadraticProgram
        from .solvers.active_set import solve_active_set

        qp = self.qp
        sub = QuadraticProgram(P=qp.P, q=q, A=qp.A, b=b, G=qp.G, h=h, lb=qp.lb)
        x, y, z, w, _, _, _ = solve_active_set(sub, (bounds, ineq))
        res = kkt_residuals(sub, x, y, z, w).max
        if not res <= self.tolerance:
            raise SolverError("active-set (fast)", f"KKT residual {res:.1e} > {self.tolerance}")
        return x, res

    def solve(self) -> ContactSolution:
        """The full certified :class:`~footqp.ContactSolution` of the foot's own case."""
        x, _ = self.solve_arrays()
        qp = self.qp
        n, me, s = self.n, self.me, self.n + self.me + self.mi
        rhs = np.concatenate((-qp.q, qp.b, qp.h))
        rhs[:n][self._bounds] = 0.0
        if self.mi:
            rhs[n + me :][~self._ineq] = 0.0
        out = rhs @ self._kkt.inverse(self._code, self._bounds, self._ineq)
        y, z = out[n : n + me], out[n + me : s]
        w = np.where(self._bounds, out[s:] + qp.q, 0.0)
        res = kkt_residuals(qp, x, y, z, w)
        return ContactSolution.from_kkt(
            self.foot, x, y, z, w, self._bounds, res, status="solved",
            solver="active-set (fast)", setup_time=0.0, solve_time=0.0, polish_time=0.0,
            polish_change=0.0, polished=True,
        )
