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

import numpy as np

from ._kkt_sensitivity import (
    OUTPUTS,
    TIED_PRINTED,
    TIED_PRINTED_PARTNER,
    EmptyCone,
    _check_linearised,
    _constraint_names,
    _derivative,
    _directional,
    _Input,
    _one_sided_ok,
    _outputs,
    _rhs,
    _Rows,
    _solve_active,
    _weak,
    real_terms,
)
from .assembly import AssembledFoot, assemble
from .compliance import DEFAULT_QUADRATURE_POINTS, joint_alphas
from .errors import FootqpError
from .loadcase import LoadCase
from .parameters import N_RAYS, FootParameters

__all__ = ["OUTPUTS", "RESOLVED_RESIDUAL", "BatchJacobian", "Jacobian", "JacobianError",
           "jacobian", "valid_inputs"]



#: Largest relative KKT residual of a solution differentiated as given: its active set is
#: then settled far below the weakly-active threshold; a looser answer (``polish=False``,
#: a first-order backend) is re-solved exactly (``active-set``) first.
RESOLVED_RESIDUAL = 1e-11


class JacobianError(FootqpError, ValueError):
    """A derivative the case cannot have, or an unknown input name."""


# ------------------------------------------------------------------ input names
def _param_fields(params: FootParameters) -> dict[str, tuple[int, ...]]:
    # d* = -a* is enforced by the parameter set: one input (a*, moving d* with it)
    return {k: np.shape(v) for k, v in real_terms(params)["values"].items()
            if k != TIED_PRINTED_PARTNER}


def valid_inputs(params: FootParameters, case: LoadCase | None = None) -> list[str]:
    """The input names :func:`jacobian` accepts for ``params`` (and ``case``)."""
    names = ["beta_deg"]
    if case is None or not (case.prescribes_moment or (case.heel_load or 0.0) > 0):
        names.append("heel_height_cm")  # heel up, or down with no heel share (one-sided)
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


_PARAM_RE = re.compile(r"^params:([A-Za-z_][\w.]*)((?:\[[^\]]*\])*)$")


#: An index suffix: ``[i]``, ``[i,j]`` or ``[i][j]`` (non-negative integers, nothing else).
_INDEX_RE = re.compile(r"^(?:\[\s*\d+\s*(?:,\s*\d+\s*)*\])*$")


def _parse(params: FootParameters, case: LoadCase, wrt) -> list[_Input]:
    if isinstance(wrt, np.ndarray) and wrt.ndim == 1:
        wrt = wrt.tolist()
    if isinstance(wrt, str):
        wrt = [w for w in wrt.split(",") if w.strip()]
    elif isinstance(wrt, (bytes, bytearray)) or not isinstance(wrt, (Sequence, set, frozenset)):
        raise JacobianError(f"wrt must be input names (a list of strings or one comma-separated "
                            f"string), got {type(wrt).__name__}")
    if not all(isinstance(w, str) for w in wrt):
        bad = next(w for w in wrt if not isinstance(w, str))
        raise JacobianError(f"wrt must hold input names (strings), got {bad!r}")
    wrt = [w.strip() for w in wrt]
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
                if m is not None and m.group(1) == TIED_PRINTED_PARTNER:
                    raise JacobianError(
                        f"{name}: the printed d* is -a* in every parameter set (work-conjugate "
                        f"symmetry); differentiate params:{TIED_PRINTED}[i], which moves both"
                    )
                if m is not None and m.group(1) == "aponeurosis_length_cm":
                    raise JacobianError(
                        f"{name}: the parameter set gives no aponeurosis_length_cm (the rule "
                        "l_pj = x_0j - x_R applies): differentiate head_x_cm / heel_x_cm"
                    )
                raise unknown(name)
            shape = fields[m.group(1)]
            raw = m.group(2)
            idx = tuple(int(t) for t in re.findall(r"\d+", raw)) if raw else ()
            if (not _INDEX_RE.match(raw) or len(idx) != len(shape)
                    or any(not 0 <= i < s for i, s in zip(idx, shape, strict=True))):
                raise unknown(name, f" (field {m.group(1)} has shape {shape}: give "
                              + ("no index" if not shape else
                                 "[" + ",".join(f"0..{s - 1}" for s in shape) + "]") + ")")
            out.append(_Input(name, "param", (m.group(1), idx)))
        else:
            raise unknown(name)
    seen = {}
    for inp in out:  # one input spelt twice ("[2]" and "[02]", "[1][2]" and "[1,2]")
        key = (inp.kind, inp.arg)
        if key in seen:
            raise JacobianError(f"{inp.name!r} and {seen[key]!r} are the same input (wrt "
                                "lists it twice)")
        seen[key] = inp.name
    return out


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
        for name, names in ((out, self.outputs), (inp, self.inputs)):
            if name not in names:
                raise JacobianError(f"{name!r} is not one of {list(names)}")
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
        if not np.isfinite(d).all():
            raise JacobianError(f"direction must be finite, got {d.tolist()}")
        if not self.degenerate:
            return self.matrix @ d
        try:
            return _directional(self._rows, self._derivs, self._rhs, self._weak, d)
        except EmptyCone:
            along = dict(zip(self.inputs, d.tolist(), strict=True))
            raise JacobianError(_no_one_sided(f"direction {along}", self.degenerate)) from None

    def as_dict(self) -> dict:
        """JSON-ready: ``inputs``, ``outputs``, ``matrix``, ``degenerate`` (and ``left``
        when degenerate)."""
        out = {"inputs": list(self.inputs), "outputs": list(self.outputs),
               "matrix": self.matrix.tolist(), "degenerate": list(self.degenerate)}
        if self.degenerate:
            out["left"] = self.left.tolist()
        return out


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
        ``params:printed_metatarsal_compliance.a[0]`` (moves ``d*`` with it: ``d* = -a*``),
        ``params:proximal_joints.talonavicular.x_cm[0]``).  See
        :func:`valid_inputs`.
    solution
        An already certified :class:`~footqp.ContactSolution` of ``params`` and
        ``case`` to differentiate; otherwise :func:`footqp.solve` is called with
        ``solve_kwargs`` (default ``solver="active-set"``: the exact method, certified,
        which a backend's answer is polished onto anyway).  A solution whose relative KKT
        residual exceeds :data:`RESOLVED_RESIDUAL` (a loose tolerance, no polish) does
        not settle the active set the derivative is taken on: it is re-solved exactly
        (``solver="active-set"``) and ``Jacobian.solution`` is that answer.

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
    the heel share prescribed the five columns sum to zero.  ``heel_height_cm``
    with the heel down (heel share 0) is the right derivative (the heel cannot
    go below the floor).

    At a degenerate point (``degenerate`` not empty) ask for the one-sided
    derivatives: ``jac.matrix`` (each input increased), ``jac.left`` (each
    decreased), ``jac.directional(d)`` along any direction ``d``.  A weakly
    active constraint that stays weakly active along a direction (a band at
    slack on an unloaded ray) gives no kink: then ``left == matrix``.
    """
    from .contact import solve

    if not isinstance(params, FootParameters):
        raise TypeError(f"params must be FootParameters, got {type(params).__name__}")
    if not isinstance(case, LoadCase):
        raise TypeError(f"case must be a LoadCase, got {type(case).__name__}")
    inputs = _parse(params, case, wrt)
    if solution is None:
        foot = assemble(params, case, n_points=n_points)
        # the derivative is taken on the exact active set: the exact method finds it
        # directly (a backend's answer would be polished onto it), in a quarter of the time
        solution = solve(foot, **{"solver": "active-set", **solve_kwargs})
    else:
        _check_solution_of(solution, params, case, n_points)
    if not solution.residuals.max <= RESOLVED_RESIDUAL:
        # certified only to a loose tolerance: which constraints are active is not settled
        # (a head carrying 1e-6 W may be reported lifted), and the derivative depends on it
        solution = solve(solution.foot, solver="active-set")
    foot: AssembledFoot = solution.foot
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
    sol = _solve_active(rows, rhs)
    _check_linearised(rows, rhs, sol)
    matrix = _outputs(rows, derivs, sol[:, :n, :])[0]
    left = matrix
    if names:
        k = len(inputs)
        eye = np.eye(k)
        weak = (weak_b[0], weak_i[0])
        right_ok = _one_sided_ok(rows, weak_b, weak_i, rhs, sol, 1.0)[0]
        left_ok = _one_sided_ok(rows, weak_b, weak_i, rhs, sol, -1.0)[0]
        matrix, left = matrix.copy(), matrix.copy()
        for i in range(k):
            for ok, out, sign, side in ((right_ok, matrix, 1.0, "right"),
                                        (left_ok, left, -1.0, "left")):
                if ok[i]:
                    continue
                try:
                    out[:, i] = sign * _directional(rows, derivs, rhs, weak, sign * eye[i])
                except EmptyCone:
                    raise JacobianError(_no_one_sided(
                        f"{inputs[i].name}: no {side} derivative", names)) from None
    for a in (matrix, left):
        a.setflags(write=False)
    return Jacobian(
        inputs=tuple(i.name for i in inputs), outputs=OUTPUTS, matrix=matrix, left=left,
        degenerate=names, solution=solution, _rows=rows, _derivs=derivs, _rhs=rhs,
        _weak=(weak_b[0], weak_i[0]),
    )


def _no_one_sided(what: str, weak) -> str:
    return (f"{what} at this point: moving the input that way the contact problem has no "
            "solution (a prescribed moment at its limit, the foot about to tip; weakly active: "
            + ", ".join(weak) + "); leave that input out of wrt, or step back from the limit")


def _check_solution_of(solution, params: FootParameters, case: LoadCase, n_points: int):
    """A given ``solution`` must be of this very foot: the derivatives are built from
    ``params``, ``case`` and ``n_points`` around the solution's QP, so a solution of another
    parameter set, quadrature or compliance would mix two feet without any error."""
    foot = getattr(solution, "foot", None)
    if not isinstance(foot, AssembledFoot):
        raise TypeError(f"solution must be a footqp ContactSolution, got "
                        f"{type(solution).__name__}")
    if foot.case != case:
        raise ValueError("solution is not the solution of this case")
    ref = assemble(params, case, n_points=n_points)
    # the QP's data follow from these (H, g; the moment row and M from the arms)
    for name in ("hessian", "linear", "arm", "heel_arm", "theta"):
        a, b = np.asarray(getattr(foot, name)), np.asarray(getattr(ref, name))
        size = max(np.abs(b).max(initial=0.0), 1e-300)
        if a.shape != b.shape or not np.abs(a - b).max(initial=0.0) <= 1e-12 * size:
            raise ValueError(
                f"solution is not the solution of this foot: its {name} differs from the "
                f"assembly of params and case (n_points={n_points}); solve this foot, or "
                "pass the parameter set, n_points and compliance it was solved with"
            )


# ------------------------------------------------------------------ batched
@dataclass(frozen=True, eq=False)
class BatchJacobian:
    """Jacobians of many cases (``solve_many(..., jacobian=...)``).

    Attributes
    ----------
    inputs, outputs
        Names of the last two axes of ``matrix`` (as :class:`Jacobian`).
    matrix
        ``(N, 12, k)``: per case, ``d outputs / d inputs``; at a degenerate case
        the right derivatives (each input increased), as :attr:`Jacobian.matrix`.
    left
        ``(N, 12, k)``: the left derivatives (each input decreased), as
        :attr:`Jacobian.left`; equal to ``matrix`` except at a kink.
    degenerate
        ``(N,)``: the case has a weakly active constraint (use :func:`jacobian` on
        that case for the constraints' names and any directional derivative).
    """

    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    matrix: np.ndarray
    left: np.ndarray
    degenerate: np.ndarray

    def __len__(self) -> int:
        return self.matrix.shape[0]

    @classmethod
    def concatenate(cls, parts: list[BatchJacobian]) -> BatchJacobian:
        return cls(parts[0].inputs, parts[0].outputs,
                   np.concatenate([p.matrix for p in parts]),
                   np.concatenate([p.left for p in parts]),
                   np.concatenate([p.degenerate for p in parts]))


def parse_batch_inputs(params: FootParameters, wrt, *, moment: bool,
                       heel_load: bool) -> list[_Input]:
    """Input names of ``solve_many(..., jacobian=wrt)`` (validated once per batch)."""
    proxy = LoadCase(moment=0.5) if moment else LoadCase(heel_load=0.0)
    if not moment and not heel_load:
        proxy = LoadCase()
    return _parse(params, proxy, wrt)


def batch_jacobian(inputs: list[_Input], rows: _Rows, *, first_row: int = 0) -> BatchJacobian:
    """The Jacobians of the ``m`` solved cases in ``rows`` (internal to ``solve_many``).

    One masked-KKT solve per case, all stacked (no per-case Python loop); only
    degenerate cases (a measure-zero set) take the critical-cone path one by one.
    """
    names = {i.kind for i in inputs}
    if "heel_height_cm" in names and np.any(rows.r0 > 0):
        i = int(np.argmax(rows.r0 > 0))
        raise JacobianError(f"row {first_row + i}: heel_height_cm: a heel share "
                            f"{rows.r0[i]:g} needs the heel down (no heel height derivative)")
    if "heel_load" in names and np.any(rows.heel_height_cm > 0):
        i = int(np.argmax(rows.heel_height_cm > 0))
        raise JacobianError(f"row {first_row + i}: heel_load: the heel is up (R0 = 0), "
                            "the case prescribes no heel share")
    if rows.residual is not None and not np.all(rows.residual <= RESOLVED_RESIDUAL):
        from .errors import SolverError

        i = int(np.argmax(~(rows.residual <= RESOLVED_RESIDUAL)))
        raise SolverError("jacobian", f"row {first_row + i}: KKT residual "
                          f"{rows.residual[i]:.1e} > {RESOLVED_RESIDUAL:.0e} does not settle the "
                          "active set the derivative is taken on")
    n = rows.x.shape[1]
    derivs = [_derivative(rows, i) for i in inputs]
    rhs = _rhs(rows, derivs)
    sol = _solve_active(rows, rhs)
    _check_linearised(rows, rhs, sol, first_row)
    matrix = _outputs(rows, derivs, sol[:, :n, :])
    weak_b, weak_i = _weak(rows)
    degenerate = weak_b.any(axis=1) | weak_i.any(axis=1)
    left = matrix
    if degenerate.any():
        left = matrix.copy()
        k = len(inputs)
        eye = np.eye(k)
        d = np.flatnonzero(degenerate)
        sub = _take(rows, d)
        ok = {}
        for sign in (1.0, -1.0):
            ok[sign] = np.ones((len(degenerate), k), bool)
            ok[sign][d] = _one_sided_ok(sub, weak_b[d], weak_i[d], rhs[d], sol[d], sign)
        kink = degenerate & ~(ok[1.0].all(axis=1) & ok[-1.0].all(axis=1))
        for r in np.flatnonzero(kink):  # a real kink: the critical-cone QP, case by case
            one = _row(rows, r)
            d1 = [_derivative(one, i) for i in inputs]
            rhs1 = _rhs(one, d1)
            weak = (weak_b[r], weak_i[r])
            for sign, out, side in ((1.0, matrix, "right"), (-1.0, left, "left")):
                for i in np.flatnonzero(~ok[sign][r]):
                    try:
                        out[r, :, i] = sign * _directional(one, d1, rhs1, weak, sign * eye[i])
                    except EmptyCone:
                        raise JacobianError(_no_one_sided(
                            f"row {first_row + r}: {inputs[i].name}: no {side} derivative",
                            _constraint_names(weak_b[r], weak_i[r]))) from None
    return BatchJacobian(tuple(i.name for i in inputs), OUTPUTS, matrix, left, degenerate)


def _take(rows: _Rows, idx) -> _Rows:
    """The cases ``idx`` (an index array or a slice) of ``rows``."""
    out = {}
    for f in rows.__dataclass_fields__:
        v = getattr(rows, f)
        if f in ("A", "G", "units", "foot") or not isinstance(v, np.ndarray):
            out[f] = v
        elif f == "P" and v.ndim == 2:
            out[f] = v
        else:
            out[f] = v[idx]
    return _Rows(**out)


def _row(rows: _Rows, r: int) -> _Rows:
    """Case ``r`` of ``rows`` as a one-case ``_Rows``."""
    return _take(rows, slice(r, r + 1))


def batch_rows(params: FootParameters, *, kinematics, metatarsals, metatarsal_model, n_points,
               heel_height_cm, beta_deg, alpha_rad, support_cm, moment_mode, r0, theta, xR,
               res, P, A, G, h, R0, shared=None) -> _Rows:
    """Gather what :func:`batch_jacobian` needs from one solved chunk of ``solve_many``."""
    from .assembly import moment_arms

    m = res.x.shape[0]
    return _Rows(
        params=params, kinematics=kinematics, metatarsals=metatarsals,
        metatarsal_model=metatarsal_model, n_points=n_points,
        heel_height_cm=np.asarray(heel_height_cm, float), beta_deg=np.asarray(beta_deg, float),
        alpha_rad=np.asarray(alpha_rad, float),
        support_cm=None if support_cm is None else np.asarray(support_cm, float),
        moment_mode=moment_mode, r0=np.broadcast_to(np.asarray(r0, float), (m,)),
        theta=theta, arm=moment_arms(params, theta), xR=float(xR), x=res.x, y=res.y, z=res.z,
        w=res.w, bounds=res.bounds, ineq=res.ineq, P=P, A=np.asarray(A, float),
        G=np.asarray(G, float), h=np.asarray(h, float), R0=np.asarray(R0, float),
        shared=shared, residual=np.asarray(res.residual, float),
    )
