r"""Exact sensitivities of the certified contact solution: :func:`jacobian`.

The contact QP (:mod:`footqp.formulation`) ``min 1/2 f'H f + g'f`` subject to
``A f = b``, ``G f <= h``, ``f >= 0`` has, on its certified active set (bounds
``B`` active, inequalities ``I`` active), the KKT system

.. math::

    H_{FF}\,f_F + g_F + A_F^T y + G_{IF}^T z_I = 0, \quad A_F f_F = b, \quad
    G_{IF} f_F = h_I, \quad f_B = 0.

Differentiating it with respect to an input ``p`` (implicit function theorem)
gives ``df`` from one solve of the same (masked) KKT matrix::

    K [df_F; dy; dz_I] = [-(dH f + dg + dA'y)_F; db - dA f; 0],   df_B = 0,

valid while the active set stays put, i.e. at a point where every active
constraint is strongly active (``R_j = 0`` with a positive gap, ``T_j = 0``
with a positive slack, ``R_0 = 0`` with the heel above the floor).  The data's
derivatives ``dH, dg, dA, db`` are analytic for ``beta``, the heel share or
moment, the joint constants and the supports (``g`` and ``b`` are explicit in
them, ``H`` linear in each ``alpha``), and by the complex step (exact to
rounding, no finite difference) through :mod:`footqp._complex_assembly` for
the heel height and the parameter set's fields.

**Degenerate points.**  Where a constraint is weakly active (a head exactly
at lift-off, ``R_j = 0`` with zero gap; a band exactly at slack) the solution
map has a kink: :attr:`Jacobian.degenerate` names those constraints, ``matrix``
holds the right derivatives (each input increased) and ``left`` the left ones
(each input decreased), and :meth:`Jacobian.directional` gives the one-sided
derivative along any direction.  Each is the solution of the small QP on the
critical cone (strongly active constraints kept, weakly active ones as
inequalities ``df_j >= 0`` / ``G df <= 0``), solved exactly by enumerating the
weakly active constraints.

Outputs are ``(R1..R5, T1..T5, M, R0)``, non-dimensional as in ``footqp solve
--json`` (forces / W, moments / W L); inputs are per unit as typed (per degree,
per cm, per N, per Pa, ...).
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from itertools import product

import numpy as np

from . import _complex_assembly as cx
from .assembly import AssembledFoot, assemble
from .compliance import DEFAULT_QUADRATURE_POINTS, joint_alphas
from .errors import FootqpError
from .loadcase import LoadCase
from .parameters import N_RAYS, FootParameters
from .solvers.batch import _masked_kkt

__all__ = ["OUTPUTS", "Jacobian", "JacobianError", "jacobian", "valid_inputs"]

#: Output names, in row order of every Jacobian.
OUTPUTS = (*(f"R{j}" for j in range(1, 6)), *(f"T{j}" for j in range(1, 6)), "M", "R0")

_DEG = np.pi / 180.0
#: Complex step (relative to the input's size); exact to rounding for analytic maps.
_STEP = 1e-30
#: Weakly active: primal value and multiplier both below these (times their scales).
_WEAK = 1e-9


class JacobianError(FootqpError, ValueError):
    """A derivative the case cannot have, or an unknown input name."""


# ------------------------------------------------------------------ input names
def _param_fields(params: FootParameters) -> dict[str, tuple[int, ...]]:
    return {k: np.shape(v) for k, v in cx.numeric_values(params).items()}


def valid_inputs(params: FootParameters, case: LoadCase | None = None) -> list[str]:
    """The input names :func:`jacobian` accepts for ``params`` (and ``case``)."""
    names = ["beta_deg", "heel_height_cm"]
    if case is None or case.prescribes_moment:
        names.append("moment")
    if case is None or (case.heel_down and not case.prescribes_moment):
        names.append("heel_load")
    names.append("alpha_deg")
    names += [f"joint_alpha_deg:{n}" for n in params.joint_names]
    names += [f"floor_offset_cm:{j}" for j in range(1, N_RAYS + 1)]
    for f, shape in _param_fields(params).items():
        if shape == ():
            names.append(f"params:{f}")
        else:
            names.append(f"params:{f}[{']['.join(f'0..{s - 1}' for s in shape)}]")
    return names


@dataclass(frozen=True)
class _Input:
    name: str
    kind: str
    arg: object = None


_PARAM_RE = re.compile(r"^params:([A-Za-z_][\w.]*)((?:\[[^\]]*\])*)$")


def _parse(params: FootParameters, case: LoadCase, wrt) -> list[_Input]:
    if isinstance(wrt, str):
        wrt = [w for w in wrt.split(",") if w.strip()]
    wrt = [str(w).strip() for w in wrt]
    if not wrt:
        raise JacobianError("jacobian needs at least one input name (wrt)")
    if len(set(wrt)) != len(wrt):
        raise JacobianError(f"an input is listed twice in wrt={wrt}")
    fields = _param_fields(params)
    out = []

    def unknown(name, why=""):
        return JacobianError(
            f"unknown jacobian input {name!r}{why}; valid inputs: "
            + ", ".join(valid_inputs(params, case))
        )

    for name in wrt:
        if name in ("beta_deg", "alpha_deg"):
            out.append(_Input(name, name))
        elif name == "heel_height_cm":
            if case.prescribes_moment or (case.heel_load or 0.0) > 0:
                raise JacobianError(
                    "heel_height_cm: the case prescribes the "
                    + ("moment" if case.prescribes_moment else f"heel share {case.heel_load:g}")
                    + ", which needs the heel down; a heel height derivative exists only "
                    "with the heel up or down with heel share 0 (then it is one-sided)"
                )
            out.append(_Input(name, name))
        elif name == "heel_load":
            if case.prescribes_moment or not case.heel_down:
                raise JacobianError(
                    "heel_load: the case does not prescribe the heel share ("
                    + ("it prescribes the moment; ask for 'moment'" if case.prescribes_moment
                       else "the heel is up, R0 = 0") + ")"
                )
            out.append(_Input(name, name))
        elif name == "moment":
            if not case.prescribes_moment:
                raise JacobianError(
                    "moment: the case does not prescribe the moment (M follows from "
                    "equilibrium" + ("; ask for 'heel_load'" if case.heel_down else "") + ")"
                )
            out.append(_Input(name, name))
        elif name.startswith("joint_alpha_deg:"):
            joint = name.split(":", 1)[1]
            if joint not in params.joint_names:
                raise unknown(name, f" (joints are {list(params.joint_names)})")
            out.append(_Input(name, "joint", params.joint_names.index(joint)))
        elif name.startswith("floor_offset_cm:"):
            j = name.split(":", 1)[1]
            if j not in [str(i) for i in range(1, N_RAYS + 1)]:
                raise unknown(name, " (heads are 1..5)")
            out.append(_Input(name, "offset", int(j) - 1))
        elif name.startswith("params:"):
            m = _PARAM_RE.match(name)
            if m is None or m.group(1) not in fields:
                if m is not None and m.group(1) == "aponeurosis_length_cm":
                    raise JacobianError(
                        f"{name}: the parameter set gives no aponeurosis_length_cm (the rule "
                        "l_pj = x_0j - x_R applies): differentiate head_x_cm / heel_x_cm"
                    )
                raise unknown(name)
            shape = fields[m.group(1)]
            raw = m.group(2)
            idx = tuple(int(t) for t in re.findall(r"-?\d+", raw)) if raw else ()
            if len(idx) != len(shape) or any(not 0 <= i < s for i, s in zip(idx, shape,
                                                                              strict=True)):
                raise unknown(name, f" (field {m.group(1)} has shape {shape})")
            out.append(_Input(name, "param", (m.group(1), idx)))
        else:
            raise unknown(name)
    return out


# ------------------------------------------------------------------ data derivatives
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


def _units(rows: _Rows) -> np.ndarray:
    if rows.units is None:
        v = {k: val.real for k, val in cx.numeric_values(rows.params).items()}
        rows.units = cx._joint_units(v, rows.params, rows.params.foot_length_cm)
    return rows.units


def _complex_step(rows: _Rows, inp: _Input) -> _Deriv:
    p = rows.params
    v = cx.numeric_values(p)
    h = rows.heel_height_cm.astype(complex)
    if inp.kind == "heel_height_cm":
        eps = _STEP
        h = h + 1j * eps
    else:
        fname, idx = inp.arg
        arr = v[fname].copy()
        eps = _STEP * max(1.0, abs(arr[idx].real))
        arr[idx] += 1j * eps
        v[fname] = arr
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


def _solve_active(rows: _Rows, rhs: np.ndarray) -> np.ndarray:
    """Solve the masked KKT systems of the certified active sets: ``(m, s, k)``."""
    n, me = rows.x.shape[1], rows.A.shape[0]
    K, _ = _masked_kkt(rows.P, rows.A, rows.G, rows.bounds, rows.ineq)
    rhs = rhs.copy()
    rhs[:, :, :n] *= ~rows.bounds[:, None, :]
    rhs[:, :, n + me:] *= rows.ineq[:, None, :]
    return np.linalg.solve(K, np.swapaxes(rhs, 1, 2))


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
        if viol < best_violation:
            best, best_violation = sol, viol
        if viol <= 1e-10 * scale:
            break
    return best


# ------------------------------------------------------------------ results
@dataclass(frozen=True, eq=False)
class Jacobian:
    """Derivatives of ``(R1..R5, T1..T5, M, R0)`` with respect to named inputs.

    Attributes
    ----------
    inputs, outputs
        Column and row names of ``matrix``.
    matrix
        ``(12, k)``: ``d output / d input`` (outputs non-dimensional as in
        ``footqp solve --json``, per unit of the input as typed).  At a
        degenerate point: the right derivatives (each input increased).
    left
        ``(12, k)``: the left derivatives (each input decreased); equal to
        ``matrix`` unless ``degenerate``.
    degenerate
        Weakly active constraints (``"R5 >= 0"``: head 5 exactly at lift-off;
        ``"T2 >= 0"``: band 2 exactly at slack; ``"R0 >= 0"``: the heel exactly
        unloading).  Empty at a regular point, where the map is differentiable.
    solution
        The certified :class:`~footqp.ContactSolution` differentiated.
    """

    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    matrix: np.ndarray
    left: np.ndarray
    degenerate: tuple[str, ...]
    solution: object = field(repr=False)
    _rows: _Rows = field(repr=False)
    _derivs: list = field(repr=False)
    _rhs: np.ndarray = field(repr=False)
    _weak: tuple = field(repr=False)

    def __getitem__(self, key: tuple[str, str]) -> float:
        """``jac["R5", "beta_deg"]``: one entry by names."""
        out, inp = key
        return float(self.matrix[self.outputs.index(out), self.inputs.index(inp)])

    def directional(self, direction) -> np.ndarray:
        """One-sided derivative ``lim_{t -> 0+} (y(p + t d) - y(p)) / t`` (12 values).

        ``direction``: one value per input (``inputs`` order) or a mapping
        input name -> value (others 0).  Exact at degenerate points too (the
        critical-cone QP); at a regular point it equals ``matrix @ direction``.
        """
        if isinstance(direction, Mapping):
            unknown = set(direction) - set(self.inputs)
            if unknown:
                raise JacobianError(f"direction names inputs not in this Jacobian: "
                                    f"{sorted(unknown)} (inputs: {list(self.inputs)})")
            d = np.array([float(direction.get(k, 0.0)) for k in self.inputs])
        else:
            d = np.asarray(direction, dtype=float).reshape(-1)
            if d.size != len(self.inputs):
                raise JacobianError(f"direction needs {len(self.inputs)} values "
                                    f"({list(self.inputs)}), got {d.size}")
        if not self.degenerate:
            return self.matrix @ d
        return _directional(self._rows, self._derivs, self._rhs, self._weak, d)

    def as_dict(self) -> dict:
        """JSON-ready: ``inputs``, ``outputs``, ``matrix``, ``degenerate`` (and ``left``
        when degenerate)."""
        out = {"inputs": list(self.inputs), "outputs": list(self.outputs),
               "matrix": self.matrix.tolist(), "degenerate": list(self.degenerate)}
        if self.degenerate:
            out["left"] = self.left.tolist()
        return out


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


# ------------------------------------------------------------------ public API
def jacobian(
    params: FootParameters,
    case: LoadCase,
    wrt: Sequence[str] | str = ("beta_deg",),
    *,
    solution=None,
    n_points: int = DEFAULT_QUADRATURE_POINTS,
    **solve_kwargs,
) -> Jacobian:
    """Exact derivatives of the certified contact solution (implicit differentiation).

    Parameters
    ----------
    params, case
        The foot and load case (as :func:`footqp.solve`).
    wrt
        Input names (or one comma-separated string): ``beta_deg``,
        ``heel_height_cm``, ``heel_load`` or ``moment`` (whichever the case
        prescribes), ``alpha_deg`` (a common increment of every joint's alpha),
        ``joint_alpha_deg:<joint name>``, ``floor_offset_cm:<head 1..5>``, and
        ``params:<field>[i]`` / ``params:<field>[i,j]`` (0-based) for a numeric
        field of the parameter set (``params:total_load_N``,
        ``params:head_x_cm[4]``, ``params:outer_diameter_cm[1,2]``,
        ``params:printed_metatarsal_compliance.c[0]``,
        ``params:proximal_joints.talonavicular.x_cm[0]``).  See
        :func:`valid_inputs`.
    solution
        An already certified :class:`~footqp.ContactSolution` of ``params`` and
        ``case`` to differentiate; otherwise :func:`footqp.solve` is called with
        ``solve_kwargs``.

    Returns
    -------
    Jacobian
        ``matrix[i, k] = d outputs[i] / d inputs[k]``; ``degenerate``, ``left``
        and :meth:`Jacobian.directional` for the one-sided derivatives at a kink.

    Raises
    ------
    JacobianError
        An unknown input (the message lists the valid ones), or one the case
        does not have (``heel_load`` when the moment is prescribed...).

    Notes
    -----
    ``floor_offset_cm:<j>`` is the derivative of the QP's map; a load case
    itself refuses supports under every head (:class:`footqp.LoadCase`), and with
    the heel share prescribed the five columns sum to zero.
    """
    from .contact import solve

    if not isinstance(case, LoadCase):
        raise TypeError(f"case must be a LoadCase, got {type(case).__name__}")
    inputs = _parse(params, case, wrt)
    if solution is None:
        foot = assemble(params, case, n_points=n_points)
        solution = solve(foot, **solve_kwargs)
    foot: AssembledFoot = solution.foot
    if foot.case != case:
        raise ValueError("solution is not the solution of this case")
    qp = foot.contact_problem
    x = solution.x[None, :]
    n = qp.n
    rhs_y = np.array([-(solution.floor_height if solution.floor_rotation is None
                        else solution.floor_rotation)])
    bounds = np.zeros(n, bool)
    bounds[[j - 1 for j in solution.lifted_heads]] = True
    bounds[[N_RAYS + j - 1 for j in solution.slack_bands]] = True
    mi = qp.G.shape[0]
    z = np.array([solution.heel_gap]) if mi else np.zeros(0)
    ineq = z > 0 if mi else np.zeros(0, bool)
    w = np.concatenate([solution.gap, solution.slack])
    rows = _Rows(
        params=params, kinematics=case.kinematics, metatarsals=case.metatarsals,
        metatarsal_model=case.metatarsal_model, n_points=n_points,
        heel_height_cm=np.array([case.heel_height_cm]), beta_deg=np.array([case.beta_deg]),
        alpha_rad=joint_alphas(params, case.alpha_deg)[None, :],
        support_cm=np.array([case.floor_offset_cm]), moment_mode=case.prescribes_moment,
        r0=np.array([case.heel_load or 0.0]), theta=foot.theta[None, :],
        arm=foot.arm[None, :], xR=foot.heel_arm, x=x, y=rhs_y[None, :], z=z[None, :],
        w=w[None, :], bounds=bounds[None, :], ineq=ineq[None, :], P=qp.P, A=qp.A, G=qp.G,
        h=qp.h[None, :], R0=np.array([solution.R0]),
    )
    derivs = [_derivative(rows, i) for i in inputs]
    rhs = _rhs(rows, derivs)
    weak_b, weak_i = _weak(rows)
    names = _constraint_names(weak_b[0], weak_i[0])
    if not names:
        sol = _solve_active(rows, rhs)
        matrix = _outputs(rows, derivs, sol[:, :n, :])[0]
        left = matrix
    else:
        k = len(inputs)
        eye = np.eye(k)
        weak = (weak_b[0], weak_i[0])
        matrix = np.column_stack([_directional(rows, derivs, rhs, weak, eye[i])
                                  for i in range(k)])
        left = np.column_stack([-_directional(rows, derivs, rhs, weak, -eye[i])
                                for i in range(k)])
    for a in (matrix, left):
        a.setflags(write=False)
    return Jacobian(
        inputs=tuple(i.name for i in inputs), outputs=OUTPUTS, matrix=matrix, left=left,
        degenerate=names, solution=solution, _rows=rows, _derivs=derivs, _rhs=rhs,
        _weak=(weak_b[0], weak_i[0]),
    )
