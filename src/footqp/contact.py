"""Solve the contact problem of one foot: backend, exact polish, KKT certificate."""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np

from .assembly import AssembledFoot, assemble
from .errors import SolverError, SolverNotAvailableError
from .loadcase import LoadCase
from .parameters import FootParameters
from .problem import kkt_residuals
from .solution import ContactSolution

__all__ = ["DEFAULT_SOLVER", "solve"]

DEFAULT_SOLVER = "clarabel"

#: Largest KKT residual a polished answer may have (non-dimensional units).
POLISHED_TOLERANCE = 1e-10


def solve(
    foot: FootParameters | AssembledFoot,
    case: LoadCase | None = None,
    *,
    solver: str = DEFAULT_SOLVER,
    accuracy: str | float = "default",
    scale: bool = True,
    polish: bool = True,
    tolerance: float | None = None,
    fallback: bool | Sequence[str] = False,
) -> ContactSolution:
    """Solve the unilateral foot (``R >= 0``, ``T >= 0``) and certify the answer.

    Parameters
    ----------
    foot
        A parameter set (then give ``case``) or an already assembled foot.
    case
        The load case.
    solver
        Registry name (``footqp.solvers.available_solvers()``); default Clarabel.
    accuracy
        ``"low"``, ``"default"``, ``"high"`` or a tolerance, for iterative backends.
    scale
        Equilibrate the QP for the backend (:mod:`footqp.solvers.scaling`).
    polish
        Solve the KKT system exactly on the backend's active set and verify
        the signs (continuing the active-set iteration if one fails).
    tolerance
        Largest accepted KKT residual: default ``1e-10`` polished, else
        ``max(1e-6, 10 * accuracy)``.
    fallback
        ``True`` tries ``active-set`` then ``lemke`` if ``solver`` fails; a list
        names the backends to try in order.

    Raises
    ------
    SolverError
        Every backend tried failed, or its answer's KKT residuals exceed
        ``tolerance`` (never a silent wrong number).
    """
    from .solvers import solve_qp, tolerance_of
    from .solvers.polish import polish as polish_result
    from .solvers.polish import recover_multipliers

    if isinstance(foot, AssembledFoot):
        if case is not None and case is not foot.case:
            raise ValueError("give either an assembled foot or parameters and a case")
        assembled = foot
    else:
        if case is None:
            raise ValueError("a load case is required with a parameter set")
        assembled = assemble(foot, case)
    qp = assembled.contact_problem

    if fallback is True:
        chain = [solver, "active-set", "lemke"]
    elif fallback:
        chain = [solver, *fallback]
    else:
        chain = [solver]
    chain = list(dict.fromkeys(chain))
    if tolerance is None:
        if polish:
            tolerance = POLISHED_TOLERANCE
        else:
            acc = tolerance_of(accuracy)
            tolerance = max(1e-6, 10 * acc) if acc is not None else 1e-5
    failures = []
    for name in chain:
        t0 = time.perf_counter()
        try:
            result = solve_qp(qp, name, accuracy=accuracy, scale=scale)
        except SolverNotAvailableError:
            raise  # a wrong or missing solver name is the caller's to fix
        except Exception as exc:  # a backend package that raises: a failure like any other
            failures.append(f"{name}: raised {type(exc).__name__}: {exc}")
            continue
        wall = time.perf_counter() - t0
        if not result.success or result.x is None or not np.all(np.isfinite(result.x)):
            failures.append(f"{name}: {result.status}")
            continue
        setup = result.setup_time
        solve_time = result.solve_time if result.solve_time else wall - setup
        t1 = time.perf_counter()
        if polish:
            try:
                x, y, z, w, (bounds, _), _ = polish_result(qp, result)
            except np.linalg.LinAlgError as exc:
                failures.append(f"{name}: polish failed ({exc})")
                continue
            change = float(np.abs(x - result.x).max())
        else:
            x = result.x
            if result.y is None or result.w is None or (qp.m_in and result.z is None):
                y, z, w = recover_multipliers(qp, x)
            else:
                y, z, w = result.y, result.z, result.w
            bounds = w > (x - qp.lb)
            change = 0.0
        polish_time = time.perf_counter() - t1
        res = kkt_residuals(qp, x, y, z, w)
        if res.max > tolerance:
            failures.append(
                f"{name}: inaccurate answer (KKT residuals primal {res.primal:.1e}, dual "
                f"{res.dual:.1e}, complementarity {res.complementarity:.1e} > {tolerance:.0e})"
            )
            continue
        return ContactSolution.from_kkt(
            assembled, x, y, z, w, bounds, res,
            status=result.status, solver=name + ("+polish" if polish else ""),
            setup_time=setup, solve_time=solve_time, polish_time=polish_time,
            polish_change=change, polished=polish,
        )
    raise SolverError(chain[0] if len(chain) == 1 else " -> ".join(chain),
                      "; ".join(failures))
