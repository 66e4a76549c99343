"""Solve the contact problem of one foot: backend, exact polish, KKT certificate.

The exact part is one compiled route for the contact QP (:func:`exact_point`,
:mod:`footqp.solvers._contact_kernel`): ``solver="active-set"`` runs its active-set
iteration from the empty set, and the polish after any other backend runs it from the
set that backend's answer points to.  Its point is certified on exactly the data
returned; a point that does not settle, meets a singular system or fails is handed to
the general method (:mod:`footqp.solvers.active_set`), whose answer is certified alike.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np

from . import solvers as _solvers  # looked up per call (tests patch solvers.solve_qp)
from .assembly import AssembledFoot, assemble
from .errors import SolverError, SolverNotAvailableError
from .formulation import _ZEROS, contact_qp
from .loadcase import LoadCase
from .parameters import FootParameters
from .problem import (
    EXACT_TOLERANCE,
    MAX_TOLERANCE,
    KKTResiduals,
    check_tolerance,
    kkt_residuals,
)
from .solution import ContactSolution
from .solvers import _contact_kernel as ck
from .solvers import tolerance_of
from .solvers.polish import DETECT_THRESHOLD, recover_multipliers

__all__ = ["DEFAULT_SOLVER", "certify", "exact_point", "solve"]

DEFAULT_SOLVER = "clarabel"

#: Largest (relative, :class:`~footqp.problem.KKTResiduals`) KKT residual a polished
#: answer may have.
POLISHED_TOLERANCE = EXACT_TOLERANCE


def default_tolerance(polish: bool, accuracy: str | float = "default") -> float:
    """The certificate tolerance :func:`solve` uses when none is given.

    Polished: ``1e-10``.  Unpolished: ``10 * accuracy`` clamped to
    ``[1e-6, 1e-3]`` (``1e-5`` at the backend's default accuracy).
    """
    if polish:
        return POLISHED_TOLERANCE
    acc = tolerance_of(accuracy)
    return min(MAX_TOLERANCE, max(1e-6, 10 * acc)) if acc is not None else 1e-5


def certify(qp, x, y, z, w, tolerance: float):
    """``((x, y, z, w), residuals)`` as returned, or ``(None, residuals)`` if the
    certificate fails.

    The point is checked as the backend gave it (so a force below zero by more
    than the tolerance is refused, not clipped away), then the tiny negatives
    within the tolerance are clipped (``x >= lb``, ``z, w >= 0``) and the
    certificate is computed again on exactly the data that will be returned.
    """
    x, y, z, w = (np.asarray(a, dtype=float) for a in (x, y, z, w))
    raw = kkt_residuals(qp, x, y, z, w)
    if not raw.max <= tolerance:
        return None, raw
    if (x >= qp.lb).all() and (z >= 0).all() and (w >= 0).all():
        return (x, y, z, w), raw  # nothing to clip: the data checked are the data returned
    x = np.maximum(x, qp.lb)
    z = np.maximum(z, 0.0)
    w = np.maximum(w, 0.0)
    res = kkt_residuals(qp, x, y, z, w)
    if not res.max <= tolerance:
        return None, res
    return (x, y, z, w), res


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
        the signs (continuing the active-set iteration if one fails).  With
        ``solver="active-set"`` the exact iteration is the solver itself (the compiled
        route of :func:`exact_point`, no backend call).
    tolerance
        Largest accepted relative KKT residual (:class:`~footqp.problem.KKTResiduals`):
        finite, ``> 0`` and ``<= 1e-3``; default ``1e-10`` polished, else ``10 *
        accuracy`` clamped to ``[1e-6, 1e-3]``.
    fallback
        ``True`` tries ``active-set`` then ``lemke`` if ``solver`` fails; a list
        names the backends to try in order.

    Returns
    -------
    ContactSolution
        Certified on the data it holds: ``R, T`` (clipped to ``>= 0`` only within
        the tolerance), ``gap``, ``slack`` and the floor multipliers satisfy
        ``residuals.max <= tolerance``.

    Raises
    ------
    SolverError
        Every backend tried failed, or its answer's KKT residuals exceed
        ``tolerance`` (never a silent wrong number).
    SolverSettingError
        A tolerance or accuracy that is not finite, ``> 0`` and ``<= 1e-3``.
    IndeterminateError
        The forces are not determined (:func:`footqp.formulation.check_determinate`).
    """
    if isinstance(foot, AssembledFoot):
        if case is not None and case is not foot.case:
            raise ValueError("give either an assembled foot or parameters and a case")
        assembled = foot
    else:
        if case is None:
            raise ValueError("a load case is required with a parameter set")
        assembled = assemble(foot, case)
    # the foot's checked QP (what AssembledFoot.contact_problem builds once and keeps:
    # built here directly, the cached property's import and lookup cost a new case more)
    qp = assembled.__dict__.get("contact_problem")
    if qp is None:
        qp = assembled.__dict__["contact_problem"] = contact_qp(assembled)

    if fallback is True:
        chain = [solver, "active-set", "lemke"]
    elif fallback:
        chain = [solver, *fallback]
    else:
        chain = [solver]
    chain = list(dict.fromkeys(chain))
    if not (type(accuracy) is str and accuracy == "default"):
        tolerance_of(accuracy)  # a bad accuracy is the caller's error, not a backend failure
    if tolerance is None:
        tolerance = POLISHED_TOLERANCE if polish else default_tolerance(polish, accuracy)
    else:
        tolerance = check_tolerance(tolerance)
    failures = []
    for name in chain:
        t0 = time.perf_counter()
        if polish and name == "active-set":
            # the exact method itself: the compiled iteration from the empty set (no
            # backend answer to polish), certified as any polished answer
            point = exact_point(qp, _free(qp), tolerance, failures, name)
            if point is None:
                continue
            x, y, z, w, bounds, res = point
            meta = dict(status="solved", raw_status="solved", solver="active-set+polish",
                        setup_time=0.0, solve_time=time.perf_counter() - t0,
                        polish_time=0.0, polish_change=0.0, polished=True)
            # x and w: the halves of exact_point's own buffer, held as they are
            return ContactSolution._from_buffer(assembled, x.base, y, z, bounds, res, meta)
        try:
            result = _solvers.solve_qp(qp, name, accuracy=accuracy, scale=scale, check=False)
        except SolverNotAvailableError:
            raise  # a wrong or missing solver name is the caller's to fix
        except Exception as exc:  # a backend package that raises: a failure like any other
            failures.append(f"{name}: raised {type(exc).__name__}: {exc}")
            continue
        wall = time.perf_counter() - t0
        # (polished: the warm start's compiled rule checks x finite)
        active = None
        # polished, a backend's "inaccurate" point (it converged, to less than its own
        # tolerance) is still a warm start: the exact iteration from its active set and
        # the certificate decide (OSQP stops "solved inaccurate" on a quarter of the
        # population set at default accuracy; the polished answers are exact).  A point
        # stopped by an iteration limit is the backend's failure.
        usable = result.success or (polish and result.status == "inaccurate")
        if usable and result.x is not None:
            if polish:
                active = _detected(qp, result)
            elif np.all(np.isfinite(result.x)):
                active = True
        if active is None:
            raw_st = f" ({result.raw_status})" if result.raw_status != result.status else ""
            failures.append(f"{name}: {result.status}{raw_st}")
            continue
        setup = result.setup_time
        solve_time = result.solve_time if result.solve_time else wall - setup
        t1 = time.perf_counter()
        if polish:
            # the exact KKT point of the set the backend's answer points to (the same
            # compiled iteration, warm-started there), certified on the returned data
            point = exact_point(qp, active, tolerance, failures, name)
            if point is None:
                continue
            x, y, z, w, bounds, res = point
            meta = dict(status="solved", raw_status=result.raw_status,
                        solver=name + "+polish", setup_time=setup, solve_time=solve_time,
                        polish_time=0.0,
                        polish_change=ck.max_abs_diff(x, np.asarray(result.x, float)),
                        polished=True)
            meta["polish_time"] = time.perf_counter() - t1
            # x and w: the halves of exact_point's own buffer, held as they are
            return ContactSolution._from_buffer(assembled, x.base, y, z, bounds, res, meta)
        else:
            x = result.x
            if result.y is None or result.w is None or (qp.m_in and result.z is None):
                y, z, w = recover_multipliers(qp, x)
            else:
                y, z, w = result.y, result.z, result.w
            point, res = certify(qp, x, y, z, w, tolerance)
            if point is None:
                failures.append(
                    f"{name}: inaccurate answer (relative KKT residuals primal "
                    f"{res.primal:.1e}, dual {res.dual:.1e}, complementarity "
                    f"{res.complementarity:.1e} > {tolerance:.0e})"
                )
                continue
            x, y, z, w = point
            # the bounds the point sits on, in the certificate's units
            bounds = w / res.dual_scale > (x - qp.lb) / res.primal_scale
        return ContactSolution.from_kkt(
            assembled, x, y, z, w, bounds, res,
            status="solved", raw_status=result.raw_status, solver=name,
            setup_time=setup, solve_time=solve_time,
            polish_time=time.perf_counter() - t1, polish_change=0.0, polished=False,
        )
    raise SolverError(chain[0] if len(chain) == 1 else " -> ".join(chain),
                      "; ".join(failures))


#: Active-set steps of the compiled iteration before the general method takes over.
MAX_ITER = 30


def _detected(qp, result) -> tuple[np.ndarray, np.ndarray] | None:
    """The active set a backend's answer points to: the rule of
    :func:`footqp.solvers.polish.detect_active_set`, compiled for the contact QP
    (:func:`footqp.solvers._contact_kernel.detect_contact`); ``None`` if ``x`` is not
    finite (or the answer's arrays do not have the problem's sizes)."""
    n = qp.q.shape[0]
    has_ineq = qp.G.shape[0] == 1
    bounds = np.empty(n, bool)
    ineq = np.zeros(qp.G.shape[0], bool)
    h0 = float(qp.h[0]) if has_ineq else 0.0
    x = np.asarray(result.x, float)
    w = _NO_Z if result.w is None else np.asarray(result.w, float)
    z = _NO_Z if result.z is None or not has_ineq else np.asarray(result.z, float)
    if x.shape != (n,) or w.shape not in ((0,), (n,)) or z.shape not in ((0,), (1,)):
        return None  # a malformed answer (the compiled rule reads n entries)
    if not ck.detect_contact(x, w, z, qp.P, qp.q,
                             qp.G[0] if has_ineq else qp.A[0], has_ineq, h0,
                             max(abs(float(qp.b[0])), abs(h0)), DETECT_THRESHOLD, bounds,
                             ineq):
        return None  # x is not finite
    return bounds, ineq


def _free(qp) -> tuple[np.ndarray, np.ndarray]:
    """The empty active set (every bound and inequality inactive)."""
    return np.zeros(qp.n, bool), np.zeros(qp.m_in, bool)


def exact_point(qp, active, tolerance: float, failures: list | None = None,
                name: str = "active-set"):
    """``(x, y, z, w, bounds, residuals)``: the exact, certified KKT point of a contact QP
    (:func:`footqp.formulation.contact_qp`), or ``None`` (the reason appended to
    ``failures``).

    The compiled active-set iteration (:func:`footqp.solvers._contact_kernel.solve_contact`)
    from ``active = (bounds, ineq)`` (boolean arrays, updated in place); when it does
    not settle, meets a singular system (dependent active constraints) or its point
    fails the certificate, the general method
    (:func:`footqp.solvers.active_set.solve_active_set`: non-negative least squares
    multipliers, Lemke's pivoting as its last resort) from the set it reached, as
    :class:`footqp.PreparedFoot` does; where that fails too, once more on ``P / s``,
    ``q / s`` (``s`` the power of two nearest ``max |P|``: its absolute tolerances then
    meet the data in the same units whatever the energy's).  Either answer is certified
    on exactly the returned data (the terms of :class:`~footqp.problem.KKTResiduals`,
    :func:`footqp.solvers._contact_kernel.certificate`): ``x`` clipped at 0 only within
    the tolerance, ``w`` the gradient on the active bounds (and, for the kernel's
    point, every bound it calls active holding exactly 0, so the lifted heads and slack
    bands named are the point's).  ``x`` and ``w`` are the two halves of one fresh
    ``(2n,)`` buffer (``x.base is w.base``).
    """
    A, G = qp.A, qp.G
    if A.shape[0] != 1 or G.shape[0] > 1 or not (qp.lb is _ZEROS or not qp.lb.any()):
        raise ValueError("exact_point needs a contact QP (one equality row, at most one "
                         "inequality row, lb = 0)")
    n = qp.q.shape[0]
    has_ineq = G.shape[0] == 1
    a = A[0]
    gr = G[0] if has_ineq else a
    b0 = float(qp.b[0])
    h0 = float(qp.h[0]) if has_ineq else 0.0
    # sign tolerances in the units of each side (scale-invariant, as the certificate)
    tp = 1e-13 * max(abs(b0), abs(h0))
    bounds, ineq = active
    if not (bounds.flags.writeable and ineq.flags.writeable):
        bounds, ineq = bounds.copy(), ineq.copy()
    sol = np.empty(n + 2)
    gl = np.empty(n)
    status, _, amax, gmax = ck.solve_contact(qp.P, qp.q, a, b0, gr, qp.h, has_ineq, tp,
                                             MAX_ITER, bounds, ineq, sol, gl)
    if status == ck.DONE:
        point = _certified(qp, sol[:n], float(sol[n]), float(sol[n + 1]), has_ineq, b0, h0,
                           bounds, a, gr, amax, gmax, tolerance, True)
        if type(point) is tuple:
            return point
    # the general method decides (from the set the iteration reached); its
    # least-squares consistency test and Lemke's pivots use absolute tolerances, so
    # where it fails it is run again on P and q divided by the power of two nearest
    # max |P| (exact: the same minimiser, multipliers divided by s) -- the verdict
    # must not depend on the units of the energy, as the certificate's does not
    from .solvers.active_set import solve_active_set

    start = (bounds.copy(), ineq.copy())
    reason = ""
    for s in (1.0, _energy_scale(qp.P)):
        if s == 1.0 and reason:
            break  # already normalised: nothing else to try
        sub = qp if s == 1.0 else _scaled_energy(qp, s)
        try:
            x, y, z, _, (bounds, ineq), _, _ = solve_active_set(
                sub, (start[0].copy(), start[1].copy()))
        except np.linalg.LinAlgError as exc:
            reason = f"{name}: polish failed ({exc})"
            continue
        point = _certified(qp, np.asarray(x, float), float(y[0]) * s,
                           float(z[0]) * s if has_ineq else 0.0, has_ineq, b0, h0, bounds, a,
                           gr, amax, gmax, tolerance, False)
        if type(point) is tuple:
            return point
        reason = f"{name}: inaccurate answer ({point} > {tolerance:.0e})"
    if failures is not None:
        failures.append(reason)
    return None
    point = _certified(qp, np.asarray(x, float), float(y[0]) * s,
                       float(z[0]) * s if has_ineq else 0.0, has_ineq, b0, h0, bounds, a, gr,
                       amax, gmax, tolerance, False)
    if type(point) is tuple:
        return point
    if failures is not None:
        failures.append(f"{name}: inaccurate answer ({point} > {tolerance:.0e})")
    return None


def _energy_scale(P) -> float:
    """The power of two nearest ``max |P|`` (1 for a zero or non-finite scale): dividing
    ``P`` and ``q`` by it is exact in floating point (barring underflow)."""
    m = float(np.abs(P).max(initial=0.0))
    if not (0.0 < m < np.inf):
        return 1.0
    return float(np.ldexp(1.0, int(np.round(np.log2(m)))))


def _scaled_energy(qp, s: float):
    """``qp`` with ``P / s`` and ``q / s`` (the same minimiser; multipliers divided by
    ``s``), built as a trusted problem from the checked one."""
    from .problem import QuadraticProgram

    P = qp.P / s
    q = qp.q / s
    P.setflags(write=False)
    q.setflags(write=False)
    return QuadraticProgram._trusted(P, q, qp.A, qp.b, qp.G, qp.h, qp.lb, qp.names, qp.name)


def _certified(qp, x_raw, y0, z0, has_ineq, b0, h0, bounds, a, gr, amax, gmax, tolerance,
               exact_bounds):
    """The point the certificate passes (a tuple), or the reason it fails (a str).

    ``exact_bounds``: the kernel's point, whose active bounds it set to exactly 0 (the
    general method's may hold a rounding error there, e.g. from a least-squares solve
    of a singular system or Lemke's pivots: its certificate alone decides)."""
    n = x_raw.shape[0]
    xw = np.empty(2 * n)
    x, w = xw[:n], xw[n:]
    if not has_ineq:
        z0 = 0.0
    primal, dual, comp, sp, sd, clip = ck.certificate(
        x_raw, y0, z0, has_ineq, qp.q, b0, h0, bounds, qp.P, a, gr, amax, gmax, x, w)
    if not max(primal, dual, comp, clip) <= tolerance:
        return (f"relative KKT residuals primal {primal:.1e}, dual {dual:.1e}, "
                f"complementarity {comp:.1e}, negative part {clip:.1e}")
    if exact_bounds and x[bounds].any():  # the set named must be the point's
        return "a force on a bound called active is not 0"
    z = np.array([max(z0, 0.0)]) if has_ineq else _NO_Z
    return x, np.array([y0]), z, w, bounds, KKTResiduals(primal, dual, comp, sp, sd)


_NO_Z = np.zeros(0)
_NO_Z.setflags(write=False)
