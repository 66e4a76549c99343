"""Implicit differentiation of the contact QP's KKT system, batched (internal).

The machinery behind :func:`footqp.jacobian` and ``solve_many(..., jacobian=...)``
(see :mod:`footqp.sensitivity` for the mathematics): the derivatives of the QP's
data for each kind of input, the right-hand sides, the solve on the certified
active sets and the critical-cone QP at degenerate points.  Every array has a
leading axis of ``m`` cases.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import product

import numpy as np

from . import _complex_assembly as cx
from .parameters import N_RAYS, FootParameters
from .solvers.batch import _masked_kkt

#: Output names, in row order of every Jacobian.
OUTPUTS = (*(f"R{j}" for j in range(1, 6)), *(f"T{j}" for j in range(1, 6)), "M", "R0")

_DEG = np.pi / 180.0
#: Complex step (relative to the input's size); exact to rounding for analytic maps.
_STEP = 1e-30
#: Weakly active: primal value and multiplier both below these (times their scales).
_WEAK = 1e-9
#: The printed ``d*`` is ``-a*`` in every valid parameter set: ``params:...a[i]`` moves
#: both (the only direction a parameter set can take), ``...d[i]`` is not an input.
TIED_PRINTED = "printed_metatarsal_compliance.a"
TIED_PRINTED_PARTNER = "printed_metatarsal_compliance.d"


@dataclass(frozen=True)
class _Input:
    name: str
    kind: str
    arg: object = None


@dataclass
class _Rows:
    """What the derivative needs of ``m`` solved cases (one foot, one kinematics)."""

    params: FootParameters
    kinematics: str
    metatarsals: str
    metatarsal_model: str
    n_points: int
    heel_height_cm: np.ndarray  # (m,)
    beta_deg: np.ndarray  # (m,)
    alpha_rad: np.ndarray  # (m, J)
    support_cm: np.ndarray | None  # (m, 5)
    moment_mode: bool
    r0: np.ndarray  # (m,) heel share (0 heel up)
    theta: np.ndarray  # (m, 5)
    arm: np.ndarray  # (m, 5)
    xR: float
    x: np.ndarray  # (m, n)
    y: np.ndarray  # (m, me)
    z: np.ndarray  # (m, mi)
    w: np.ndarray  # (m, n)
    bounds: np.ndarray
    ineq: np.ndarray
    P: np.ndarray  # (n, n) shared or (m, n, n)
    A: np.ndarray  # (me, n)
    G: np.ndarray  # (mi, n)
    h: np.ndarray  # (m, mi)
    R0: np.ndarray  # (m,)
    units: np.ndarray | None = None
    foot: dict | None = None  # real foot_level terms, when first needed
    shared: object | None = None  # SharedKKT of the shared (P, A, G), if any
    residual: np.ndarray | None = None  # (m,) relative KKT residuals of the batch's answers


@dataclass
class _Deriv:
    """Derivatives of the data and the output maps for one input, over ``m`` rows."""

    dH: np.ndarray | None = None  # (n, n) or (m, n, n)
    dq: np.ndarray | None = None  # (m, n)
    dA: np.ndarray | None = None  # (me, n)
    db: np.ndarray | None = None  # (m, me)
    darm: np.ndarray | None = None  # (m, 5)
    dxR: float = 0.0
    dr0: np.ndarray | float = 0.0
    dmom: np.ndarray | float = 0.0


def _moment_row(x0, xR):
    return np.concatenate([x0 - xR, np.zeros(N_RAYS, dtype=np.result_type(x0, xR))])[None, :]


def real_terms(params: FootParameters) -> dict:
    """``{"values": real numeric fields, "units": unit joint terms}`` of ``params``,
    computed once and kept on the (immutable) parameter object, so repeated Jacobians
    of one foot (an optimiser's iterations) skip rebuilding them.  Kept in the parameter
    set's memo (:func:`footqp.assembly._memo`), which pickles as empty: a parameter set
    sent to a worker does not carry it."""
    from .assembly import _memo

    store = _memo(params)
    memo = store.get("sensitivity")
    if memo is None:
        values = {k: v.real.copy() for k, v in cx.numeric_values(params).items()}
        for v in values.values():
            v.setflags(write=False)
        units = cx._joint_units(values, params, params.foot_length_cm)
        units.setflags(write=False)
        memo = store["sensitivity"] = {"values": values, "units": units}
    return memo


def _units(rows: _Rows) -> np.ndarray:
    if rows.units is None:
        rows.units = real_terms(rows.params)["units"]
    return rows.units


def _complex_step(rows: _Rows, inp: _Input) -> _Deriv:
    """Derivatives of ``H, g, d_j, x_R`` (and ``A, b`` with the moment prescribed) by the
    complex step: the heel height steps the rows only, a parameter field the whole foot."""
    p = rows.params
    h = rows.heel_height_cm.astype(complex)
    if inp.kind == "heel_height_cm":
        eps = _STEP
        h = h + 1j * eps
        if rows.foot is None:  # the foot's own terms are real: only the rows are stepped
            memo = real_terms(p)
            key = ("foot", rows.metatarsals, rows.metatarsal_model, int(rows.n_points))
            rows.foot = memo.get(key)
            if rows.foot is None:  # once per foot model (an optimiser's iterations reuse it)
                rows.foot = cx.foot_level(memo["values"], p, rows.metatarsals,
                                          rows.metatarsal_model, rows.n_points,
                                          units=_units(rows))
                for a in rows.foot.values():
                    if isinstance(a, np.ndarray):
                        a.setflags(write=False)  # shared by every later Jacobian
                memo[key] = rows.foot
        F = rows.foot
    else:
        v = cx.numeric_values(p)
        fname, idx = inp.arg
        arr = v[fname].copy()
        eps = _STEP * max(1.0, abs(arr[idx].real))
        arr[idx] += 1j * eps
        v[fname] = arr
        if fname == TIED_PRINTED:  # d* = -a* (work-conjugate symmetry): they move together
            tied = v[TIED_PRINTED_PARTNER].copy()
            tied[idx] -= 1j * eps
            v[TIED_PRINTED_PARTNER] = tied
        F = cx.foot_level(v, p, rows.metatarsals, rows.metatarsal_model, rows.n_points)
    H, g, arm = cx.row_level(F, h, rows.beta_deg, rows.alpha_rad, rows.support_cm,
                             rows.kinematics, p.heel_angle_rule)
    d = _Deriv(dH=H.imag / eps, dq=g.imag / eps, darm=arm.imag / eps)
    d.dxR = float(np.imag(F["xR"]) / eps)
    if rows.moment_mode:
        A = _moment_row(F["x0"], F["xR"])
        d.dA = A.imag / eps
        # b = M - x_R
        d.db = np.full((len(h), 1), -d.dxR)
    return d


def _derivative(rows: _Rows, inp: _Input) -> _Deriv:
    """The data's derivative for one input: closed forms for beta (``dDelta_j = z_j
    sec^2(beta) dbeta``), supports, heel share, moment and alpha (``H`` is linear in each
    joint's alpha); the complex step for the rest."""
    m = rows.x.shape[0]
    n = 2 * N_RAYS
    L = rows.params.foot_length_cm
    if inp.kind == "beta_deg":
        dq = np.zeros((m, n))
        b = np.deg2rad(rows.beta_deg)
        dq[:, :N_RAYS] = -(rows.params.head_z_cm / L)[None, :] * (_DEG / np.cos(b) ** 2)[:, None]
        return _Deriv(dq=dq)
    if inp.kind == "offset":
        dq = np.zeros((m, n))
        dq[:, inp.arg] = -1.0 / L
        return _Deriv(dq=dq)
    if inp.kind == "heel_load":
        return _Deriv(db=np.full((m, 1), -1.0), dr0=1.0)
    if inp.kind == "moment":
        return _Deriv(db=np.full((m, 1), 1.0), dmom=1.0)
    if inp.kind in ("alpha_deg", "joint"):
        units = _units(rows)
        unit = units.sum(axis=0) if inp.kind == "alpha_deg" else units[inp.arg]
        theta = rows.theta
        if np.all(theta == theta[0]):
            dH = cx.hessian_linear(unit, theta[0], rows.kinematics) * _DEG
        else:
            dH = cx.hessian_linear(unit[None], theta, rows.kinematics) * _DEG
        return _Deriv(dH=dH)
    return _complex_step(rows, inp)


# ------------------------------------------------------------------ the solve
def _rhs(rows: _Rows, derivs: list[_Deriv]) -> np.ndarray:
    """``(m, k, s)``: the right-hand sides ``[-(dH f + dg + dA'y); db - dA f; 0]``."""
    m, n = rows.x.shape
    me, mi = rows.A.shape[0], rows.G.shape[0]
    k = len(derivs)
    rhs = np.zeros((m, k, n + me + mi))
    for i, d in enumerate(derivs):
        r = np.zeros((m, n))
        if d.dH is not None:
            r -= rows.x @ d.dH.T if d.dH.ndim == 2 else np.einsum("mij,mj->mi", d.dH, rows.x)
        if d.dq is not None:
            r -= d.dq
        if d.dA is not None:
            r -= rows.y @ d.dA
        e = np.zeros((m, me))
        if d.db is not None:
            e += d.db
        if d.dA is not None:
            e -= rows.x @ d.dA.T
        rhs[:, i, :n] = r
        rhs[:, i, n:n + me] = e
    return rhs


def _outputs(rows: _Rows, derivs: list[_Deriv], dx: np.ndarray) -> np.ndarray:
    """``(m, 12, k)`` output derivatives from ``dx`` ``(m, n, k)``."""
    m, _, k = dx.shape
    out = np.empty((m, len(OUTPUTS), k))
    out[:, :2 * N_RAYS] = dx
    R = rows.x[:, :N_RAYS]
    dR = dx[:, :N_RAYS]
    for i, d in enumerate(derivs):
        if rows.moment_mode:
            out[:, 10, i] = d.dmom
            out[:, 11, i] = -dR[:, :, i].sum(axis=1)
        else:
            dM = np.einsum("mj,mj->m", rows.arm, dR[:, :, i]) + rows.xR * d.dr0
            if d.darm is not None:
                dM += np.einsum("mj,mj->m", d.darm, R)
            dM += d.dxR * rows.R0
            out[:, 10, i] = dM
            out[:, 11, i] = d.dr0
    return out


#: Largest accepted residual of the linearised KKT system (relative to its scale).
DERIVATIVE_TOLERANCE = 1e-9


def _check_linearised(rows: _Rows, rhs: np.ndarray, sol: np.ndarray, first_row: int = 0):
    """Certificate of the derivative: ``sol`` satisfies the linearised KKT system.

    Free variables: ``H dx + A'dy + G_I'dz = r`` on their rows; ``A dx = e``;
    ``G_I dx = 0``; ``dx_B = 0``; ``dz = 0`` off ``I``.  Relative to the scale of
    the terms, per case; raises :class:`~footqp.errors.SolverError` naming the row.
    """
    from .errors import SolverError

    n, me = rows.x.shape[1], rows.A.shape[0]
    dx, dy, dz = sol[:, :n], sol[:, n:n + me], sol[:, n + me:]
    stat = rows.P @ dx + rows.A.T @ dy - np.swapaxes(rhs[:, :, :n], 1, 2)
    if rows.G.shape[0]:
        stat += rows.G.T @ dz
    bound = rows.bounds[:, :, None]
    parts = [np.where(bound, dx, stat), rows.A @ dx - np.swapaxes(rhs[:, :, n:n + me], 1, 2)]
    if rows.G.shape[0]:
        parts.append(np.where(rows.ineq[:, :, None], rows.G @ dx, dz))
    res = np.abs(np.concatenate(parts, axis=1)).max(axis=(1, 2))
    size_P = np.abs(rows.P).max(axis=(-2, -1))  # scalar (shared foot) or (m,)
    scale = np.maximum.reduce([np.abs(rhs).max(axis=(1, 2)), np.abs(sol).max(axis=(1, 2)),
                               size_P * np.abs(dx).max(axis=(1, 2)),
                               np.full(len(res), 1e-300)])
    bad = ~(res <= DERIVATIVE_TOLERANCE * scale)
    if np.any(bad):
        i = int(np.argmax(bad))
        raise SolverError("jacobian", f"row {first_row + i}: linearised KKT residual "
                          f"{res[i] / scale[i]:.1e} (relative) > {DERIVATIVE_TOLERANCE:.0e}")


def _solve_active(rows: _Rows, rhs: np.ndarray) -> np.ndarray:
    """Solve the masked KKT systems of the certified active sets: ``(m, s, k)``."""
    n, me = rows.x.shape[1], rows.A.shape[0]
    rhs = rhs.copy()
    rhs[:, :, :n] *= ~rows.bounds[:, None, :]
    rhs[:, :, n + me:] *= rows.ineq[:, None, :]
    shared = rows.shared
    if shared is None or rows.P.ndim != 2:
        K, _ = _masked_kkt(rows.P, rows.A, rows.G, rows.bounds, rows.ineq)
        return np.linalg.solve(K, np.swapaxes(rhs, 1, 2))
    # one foot: the cached inverse of each active set (as solve_batch), rows grouped by set
    s = rhs.shape[2]
    codes = shared.code(rows.bounds, rows.ineq)
    order = np.argsort(codes, kind="stable")
    cuts = np.flatnonzero(np.diff(codes[order])) + 1
    out = np.empty_like(rhs)
    for group in np.split(order, cuts):
        f = group[0]
        inv = shared.inverse(int(codes[f]), rows.bounds[f], rows.ineq[f])
        if inv is None:  # dependent active constraints: a least-squares-free direct solve
            K, _ = _masked_kkt(rows.P, rows.A, rows.G, rows.bounds[group], rows.ineq[group])
            out[group] = np.swapaxes(np.linalg.solve(K, np.swapaxes(rhs[group], 1, 2)), 1, 2)
        else:
            out[group] = rhs[group] @ inv[:, :s]
    return np.swapaxes(out, 1, 2)


def _one_sided_ok(rows: _Rows, weak_b, weak_i, rhs: np.ndarray, sol: np.ndarray,
                  sign: float) -> np.ndarray:
    """``(m, k)``: the certified-set derivative ``sign * sol`` is also the one-sided
    derivative along ``sign * e_k`` (the critical cone's KKT signs hold for it).

    Weakly active constraints often stay weakly active along every direction (a band
    exactly at slack on an unloaded ray stays so): there the map has no kink and the
    critical-cone QP is not needed.
    """
    n, me = rows.x.shape[1], rows.A.shape[0]
    dx, dy, dz = sol[:, :n], sol[:, n:n + me], sol[:, n + me:]
    P = rows.P
    dw = P @ dx + rows.A.T @ dy - np.swapaxes(rhs[:, :, :n], 1, 2)
    if rows.G.shape[0]:
        dw += rows.G.T @ dz
    scale = np.maximum(np.abs(sol).max(axis=1), np.abs(rhs).max(axis=2))[:, None, :]
    tol = 1e-9 * np.maximum(scale, 1e-300)
    act = rows.bounds[:, :, None]
    ok = ~weak_b[:, :, None] | np.where(act, sign * dw >= -tol, sign * dx >= -tol)
    ok = ok.all(axis=1)
    if rows.G.shape[0]:
        Gdx = rows.G @ dx
        oki = ~weak_i[:, :, None] | np.where(rows.ineq[:, :, None], sign * dz >= -tol,
                                              sign * Gdx <= tol)
        ok &= oki.all(axis=1)
    return ok


def _weak(rows: _Rows) -> tuple[np.ndarray, np.ndarray]:
    """Weakly active bounds ``(m, n)`` and inequalities ``(m, mi)``."""
    x, w = rows.x, rows.w
    P = rows.P
    Px = x @ P.T if P.ndim == 2 else np.einsum("mij,mj->mi", P, x)
    scale = np.maximum(np.abs(Px).max(axis=1), 1e-300)[:, None]
    weak_b = (x <= _WEAK) & (w <= _WEAK * scale)
    if rows.G.shape[0]:
        slack = rows.h - x @ rows.G.T
        weak_i = (slack <= _WEAK) & (rows.z <= _WEAK * scale)
    else:
        weak_i = np.zeros((x.shape[0], 0), bool)
    return weak_b, weak_i


def _constraint_names(weak_b: np.ndarray, weak_i: np.ndarray) -> tuple[str, ...]:
    names = [f"{OUTPUTS[j]} >= 0" for j in np.flatnonzero(weak_b)]
    names += ["R0 >= 0" for _ in np.flatnonzero(weak_i)]
    return tuple(names)


def _cone(rows: _Rows, weak_b, weak_i, r_e: np.ndarray) -> np.ndarray:
    """One-sided derivative ``[dx, dy, dz]`` along one input direction (row 0 of ``rows``).

    Solves ``min 1/2 dx'H dx - r'dx`` on the critical cone: strongly active
    constraints as equalities, weakly active ones as inequalities, by trying
    each choice of the weakly active set (a handful) and keeping the one that
    satisfies the cone's KKT signs.
    """
    n, me, mi = rows.x.shape[1], rows.A.shape[0], rows.G.shape[0]
    P = rows.P if rows.P.ndim == 2 else rows.P[0]
    strong_b = rows.bounds[0] & ~weak_b
    strong_i = rows.ineq[0] & ~weak_i
    wb, wi = np.flatnonzero(weak_b), np.flatnonzero(weak_i)
    r = r_e[:n]
    scale = max(np.abs(r_e).max(), 1e-300)
    best, best_violation = None, np.inf
    for choice in product((False, True), repeat=len(wb) + len(wi)):
        b = strong_b.copy()
        i = strong_i.copy()
        b[wb] = choice[: len(wb)]
        i[wi] = choice[len(wb):]
        K, _ = _masked_kkt(P, rows.A, rows.G, b, i)
        rhs = r_e.copy()
        rhs[:n][b] = 0.0
        rhs[n + me:][~i] = 0.0
        try:
            sol = np.linalg.solve(K, rhs)
        except np.linalg.LinAlgError:
            continue
        dx, dy, dz = sol[:n], sol[n:n + me], sol[n + me:]
        dw = P @ dx - r + rows.A.T @ dy + (rows.G.T @ dz if mi else 0.0)
        viol = 0.0
        for j in wb:
            viol = max(viol, -dw[j] if b[j] else -dx[j])
        for j in wi:
            viol = max(viol, -dz[j] if i[j] else (rows.G[j] @ dx))
        size = max(scale, np.abs(sol).max())
        if viol / size < best_violation:
            best, best_violation = sol, viol / size
        if viol <= 1e-10 * size:
            break
    if best is None or not best_violation <= 1e-8:
        # H is positive definite on the free forces, so a feasible critical cone has one
        # minimiser and the enumeration finds it: none means the linearised constraints
        # cannot be met -- the load case stops being solvable that way
        raise EmptyCone(best_violation)
    return best


class EmptyCone(Exception):
    """The critical cone's linearised constraints cannot be met along a direction: no
    one-sided derivative exists there (internal; :mod:`footqp.sensitivity` explains it)."""


def _directional(rows, derivs, rhs, weak, d) -> np.ndarray:
    weak_b, weak_i = weak
    r_e = rhs[0].T @ d
    sol = _cone(rows, weak_b, weak_i, r_e)
    n = rows.x.shape[1]
    dx = sol[:n][None, :, None]
    # outputs are linear in (dx, input direction): combine the per-input maps
    k = len(derivs)
    per = _outputs(rows, derivs, np.zeros((1, n, k)))[0] @ d  # input-only parts
    base = _outputs(rows, [_Deriv()], dx)[0, :, 0]  # dx-only parts
    return per + base


