"""Generic, foot-agnostic problem data: a convex QP and its (mixed) LCP.

Standard form used throughout footqp (the same as qpsolvers')::

    minimise    1/2 x^T P x + q^T x
    subject to  A x  = b          (m_eq rows)
                G x <= h          (m_in rows, may be empty)
                x   >= lb         (every variable bounded below)

KKT conditions, with multipliers ``y`` (free), ``z >= 0`` and ``w >= 0``::

    P x + q + A^T y + G^T z - w = 0
    A x = b,   z ⟂ (h - G x) >= 0,   w ⟂ (x - lb) >= 0

A backend (``footqp.solvers``) sees only this module.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

__all__ = ["KKTResiduals", "LinearComplementarityProblem", "QuadraticProgram", "kkt_residuals"]


def _ro(a, shape=None) -> np.ndarray:
    arr = np.array(a, dtype=float)
    if shape is not None and arr.shape != shape:
        raise ValueError(f"expected shape {shape}, got {arr.shape}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class QuadraticProgram:
    """``min 1/2 x'Px + q'x  s.t.  Ax = b, Gx <= h, x >= lb`` (dense, small).

    Attributes
    ----------
    P, q, A, b, G, h, lb
        Problem data; ``G`` may have zero rows.
    names
        Optional variable names, for messages only.
    name
        Optional problem name (kept by :meth:`to_qpsolvers` and by
        :func:`footqp.export.save_problem`).
    """

    P: np.ndarray
    q: np.ndarray
    A: np.ndarray
    b: np.ndarray
    G: np.ndarray
    h: np.ndarray
    lb: np.ndarray
    names: tuple[str, ...] = field(default=())
    name: str = ""

    def __post_init__(self):
        n = np.shape(self.q)[0]
        object.__setattr__(self, "P", _ro(self.P, (n, n)))
        object.__setattr__(self, "q", _ro(self.q, (n,)))
        A = _ro(np.reshape(self.A, (-1, n)))
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "b", _ro(self.b, (A.shape[0],)))
        G = _ro(np.reshape(self.G, (-1, n)))
        object.__setattr__(self, "G", G)
        object.__setattr__(self, "h", _ro(self.h, (G.shape[0],)))
        object.__setattr__(self, "lb", _ro(self.lb, (n,)))
        for name in ("P", "q", "A", "b", "G", "h", "lb"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise ValueError(f"QP data {name} is not finite")

    @property
    def n(self) -> int:
        return self.q.shape[0]

    @cached_property
    def memo(self) -> dict:
        """Derived data memoized per problem (its scaled form, a backend's matrices).

        The problem is immutable, so what is derived from it never goes stale;
        repeated solves of one problem then skip rebuilding it.
        """
        return {}

    @cached_property
    def kkt_matrix(self) -> np.ndarray:
        """``[[P, A', G'], [A, 0, 0], [G, 0, 0]]`` (read-only, built once)."""
        n, me, mi = self.n, self.m_eq, self.m_in
        K = np.zeros((n + me + mi, n + me + mi))
        K[:n, :n] = self.P
        K[:n, n : n + me] = self.A.T
        K[n : n + me, :n] = self.A
        K[:n, n + me :] = self.G.T
        K[n + me :, :n] = self.G
        K.setflags(write=False)
        return K

    @cached_property
    def shifted_rhs(self) -> np.ndarray:
        """``[-(q + P lb); b - A lb; h - G lb]``: the KKT right-hand side in ``x - lb``."""
        out = np.concatenate(
            [-(self.q + self.P @ self.lb), self.b - self.A @ self.lb, self.h - self.G @ self.lb]
        )
        out.setflags(write=False)
        return out

    @cached_property
    def data_scale(self) -> float:
        """``max(1, |q|, |b|, |h|, |lb|)``: the scale of sign tolerances."""
        return max(1.0, *(float(np.abs(a).max(initial=0.0)) for a in (self.q, self.b, self.h,
                                                                     self.lb)))

    @property
    def m_eq(self) -> int:
        return self.A.shape[0]

    @property
    def m_in(self) -> int:
        return self.G.shape[0]

    def objective(self, x: np.ndarray) -> float:
        return float(0.5 * x @ self.P @ x + self.q @ x)

    def to_qpsolvers(self, name: str | None = None):
        """The same problem as a ``qpsolvers.Problem`` (imports qpsolvers).

        ``name`` (default: this problem's :attr:`name`) is kept as the returned
        problem's ``name`` attribute, as qpbenchmark's test sets name theirs.
        """
        import qpsolvers

        problem = qpsolvers.Problem(
            P=np.array(self.P), q=np.array(self.q),
            G=np.array(self.G) if self.m_in else None,
            h=np.array(self.h) if self.m_in else None,
            A=np.array(self.A), b=np.array(self.b), lb=np.array(self.lb), ub=None,
        )
        problem.name = self.name if name is None else str(name)
        return problem

    def as_lcp(self) -> LinearComplementarityProblem:
        """The equivalent LCP ``w = M z + q >= 0, z >= 0, z'w = 0`` (monotone).

        Shift ``x = lb + xi``; the free multiplier of each equality is split into
        ``y+ - y-`` and each equality into two inequalities; every inequality is
        complementary to its multiplier.  With ``P`` positive semidefinite the
        matrix ``M = [[P, -C^T], [C, 0]]`` (``C`` the stacked ``A; -A; -G``
        constraint rows, ``C xi + d >= 0``) has ``z'Mz = xi'P xi >= 0``: Lemke's method
        processes it (copositive-plus).  Unknown order: ``[xi, y+, y-, z]``.
        """
        n = self.n
        # Constraints written as C xi + d >= 0:  A xi - b' >= 0, -A xi + b' >= 0, h' - G xi >= 0
        b_s = self.b - self.A @ self.lb
        h_s = self.h - self.G @ self.lb
        C = np.vstack([self.A, -self.A, -self.G])
        d = np.concatenate([-b_s, b_s, h_s])
        m = C.shape[0]
        M = np.block([[self.P, -C.T], [C, np.zeros((m, m))]])
        qv = np.concatenate([self.q + self.P @ self.lb, d])
        return LinearComplementarityProblem(M=M, q=qv, n_primal=n, m_eq=self.m_eq)


@dataclass(frozen=True, eq=False)
class LinearComplementarityProblem:
    """``find z >= 0 with w = M z + q >= 0 and z'w = 0``.

    ``n_primal`` and ``m_eq`` record how :meth:`QuadraticProgram.as_lcp` built it,
    so a solution maps back with :meth:`to_qp_solution`.
    """

    M: np.ndarray
    q: np.ndarray
    n_primal: int = 0
    m_eq: int = 0

    def __post_init__(self):
        k = np.shape(self.q)[0]
        object.__setattr__(self, "M", _ro(self.M, (k, k)))
        object.__setattr__(self, "q", _ro(self.q, (k,)))

    def to_qp_solution(self, qp: QuadraticProgram, z: np.ndarray):
        """``(x, y, z_in, w)`` of ``qp`` from an LCP solution ``z``."""
        n, me = self.n_primal, self.m_eq
        xi = z[:n]
        y_plus, y_minus = z[n : n + me], z[n + me : n + 2 * me]
        z_in = z[n + 2 * me :]
        x = qp.lb + xi
        # Multipliers of A xi - b >= 0 (y+) and -A xi + b >= 0 (y-): y = y- - y+
        y = y_minus - y_plus
        w = qp.P @ x + qp.q + qp.A.T @ y + qp.G.T @ z_in
        return x, y, z_in, w


@dataclass(frozen=True)
class KKTResiduals:
    """Infinity-norm KKT residuals of a point, in the units of the problem's data.

    primal
        ``max(|Ax - b|, (Gx - h)+, (lb - x)+)``.
    dual
        ``max(|Px + q + A'y + G'z - w|, (-z)+, (-w)+)``.
    complementarity
        ``max(|min(z_i, (h - Gx)_i)|, |min(w_i, (x - lb)_i)|)``: the natural
        residual, zero exactly when each pair has one member zero and neither is
        negative.  (The product ``|w_i (x - lb)_i|`` would let a point with a
        small multiplier sit far from its bound.)
    """

    primal: float
    dual: float
    complementarity: float

    @property
    def max(self) -> float:
        return max(self.primal, self.dual, self.complementarity)

    def as_dict(self) -> dict[str, float]:
        return {"primal": self.primal, "dual": self.dual,
                "complementarity": self.complementarity}


def kkt_residuals(
    qp: QuadraticProgram, x: np.ndarray, y: np.ndarray, z: np.ndarray, w: np.ndarray
) -> KKTResiduals:
    """KKT residuals of ``(x, y, z, w)`` for ``qp`` (see :class:`KKTResiduals`)."""
    zero = np.zeros(1)
    r_eq = np.abs(qp.A @ x - qp.b) if qp.m_eq else zero
    slack_in = qp.h - qp.G @ x
    r_in = np.maximum(-slack_in, 0.0) if qp.m_in else zero
    gap = x - qp.lb
    primal = max(r_eq.max(), r_in.max(), np.maximum(-gap, 0.0).max())
    stat = qp.P @ x + qp.q + qp.A.T @ y + qp.G.T @ z - w
    dual = max(
        np.abs(stat).max(),
        np.maximum(-z, 0.0).max() if qp.m_in else 0.0,
        np.maximum(-w, 0.0).max(),
    )
    comp = max(
        np.abs(np.minimum(z, slack_in)).max() if qp.m_in else 0.0,
        np.abs(np.minimum(w, gap)).max(),
    )
    return KKTResiduals(float(primal), float(dual), float(comp))
