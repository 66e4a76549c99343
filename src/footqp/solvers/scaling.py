"""Diagonal scaling of a QP, so iterative backends meet their tolerance.

The foot's Hessian has entries ~1e-3 (R block) and ~1e-1 (T block) and a smallest
eigenvalue ~1e-4: at default tolerances interior-point and first-order solvers
stop 1e-5..1e-1 away from the exact answer on the unscaled data.  footqp hands
them instead the equilibrated problem

.. math::

    \\min_{\\tilde x} \\tfrac12 c\\,\\tilde x^T D P D \\tilde x + c\\,(Dq)^T \\tilde x
    \\quad\\text{s.t.}\\quad E A D \\tilde x = E b,\\; F G D \\tilde x \\le F h,\\;
    \\tilde x \\ge D^{-1} lb,

with ``x = D x~``.  ``D`` (variables), ``E`` and ``F`` (constraint rows) come
from Ruiz equilibration of the KKT matrix ``[[P, A', G'], [A, 0, 0], [G, 0, 0]]``
(every row and column brought to unit infinity norm, 25 sweeps), and the cost
factor ``c = 1 / max(1, mean column norm of D P D, |D q|_inf)`` as in OSQP.
Multipliers map back as ``y = E y~ / c``, ``z = F z~ / c``, ``w = w~ / (c D)``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..problem import QuadraticProgram
from ._base import SolverResult

__all__ = ["Scaling", "scale_qp"]


@dataclass(frozen=True, eq=False)
class Scaling:
    """The factors of one scaling: ``x = D x~``, rows ``E`` (equalities), ``F`` (inequalities),
    cost ``c``."""

    D: np.ndarray
    E: np.ndarray
    F: np.ndarray
    c: float

    def unscale(self, result: SolverResult) -> SolverResult:
        """Map a backend's answer on the scaled problem back to the original."""
        if result.x is None:
            return result
        x = self.D * result.x
        y = None if result.y is None else self.E * result.y / self.c
        z = None if result.z is None else self.F * result.z / self.c
        w = None if result.w is None else result.w / (self.c * self.D)
        return replace(result, x=x, y=y, z=z, w=w)


def scale_qp(qp: QuadraticProgram, iterations: int = 25) -> tuple[QuadraticProgram, Scaling]:
    """Ruiz-equilibrate ``qp`` (see the module docstring)."""
    n, me, mi = qp.n, qp.m_eq, qp.m_in
    P, A, G = np.array(qp.P), np.array(qp.A), np.array(qp.G)
    D, E, F = np.ones(n), np.ones(me), np.ones(mi)
    for _ in range(iterations):
        Ps = D[:, None] * P * D[None, :]
        As = E[:, None] * A * D[None, :]
        Gs = F[:, None] * G * D[None, :]
        col = np.max(np.abs(Ps), axis=0)
        if me:
            col = np.maximum(col, np.max(np.abs(As), axis=0))
        if mi:
            col = np.maximum(col, np.max(np.abs(Gs), axis=0))
        col = np.where(col > 0, col, 1.0)
        D = D / np.sqrt(col)
        if me:
            r = np.max(np.abs(As), axis=1)
            E = E / np.sqrt(np.where(r > 0, r, 1.0))
        if mi:
            r = np.max(np.abs(Gs), axis=1)
            F = F / np.sqrt(np.where(r > 0, r, 1.0))
    Ps = D[:, None] * P * D[None, :]
    qs = D * qp.q
    c = 1.0 / max(1.0, float(np.mean(np.max(np.abs(Ps), axis=0))), float(np.abs(qs).max()))
    scaled = QuadraticProgram(
        P=c * Ps,
        q=c * qs,
        A=E[:, None] * A * D[None, :],
        b=E * qp.b,
        G=F[:, None] * G * D[None, :],
        h=F * qp.h,
        lb=qp.lb / D,
        names=qp.names,
    )
    return scaled, Scaling(D, E, F, c)
