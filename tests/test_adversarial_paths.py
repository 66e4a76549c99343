"""Adversarial cross-check of every solve path against brute-force active-set enumeration.

The reference is independent of footqp's solvers: for each subset of the ten bounds
``R_j, T_j >= 0`` (and, when the moment is prescribed, the heel inequality
``sum R <= 1``) the equality-constrained KKT system of the assembled contact QP is
solved with ``numpy.linalg.lstsq``; a point that is feasible, solves its system and has
multipliers of the right sign is a KKT point, and the QP is strictly convex where
determinate, so the least objective among them is the solution.  Every path
(``solve`` over backends, ``PreparedFoot``, ``solve_many``, ``cvxpy_block``,
``jacobian``) must return that answer or raise a footqp error.
"""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

import footqp
import footqp.errors

N = 5
REL = 1e-8


def brute_force(qp):
    """(x, y, z, w) of the QP by enumeration of active sets, or None if none found."""
    P, q = np.asarray(qp.P, float), np.asarray(qp.q, float)
    A, b = np.atleast_2d(qp.A), np.atleast_1d(qp.b)
    G, h = np.atleast_2d(qp.G).reshape(-1, len(q)), np.atleast_1d(qp.h)
    lb = np.asarray(qp.lb, float)
    n, me, mi = len(q), len(b), len(h)
    scale = max(np.abs(P).max(), np.abs(q).max(), 1e-300)
    best = None
    for k_ineq in itertools.product((False, True), repeat=mi):
        act_g = np.array(k_ineq, bool)
        C = np.vstack([A, G[act_g]]) if mi else A
        d = np.concatenate([b, h[act_g]]) if mi else b
        for mask in itertools.product((False, True), repeat=n):
            S = np.array(mask, bool)
            F = ~S
            nf, mc = int(F.sum()), C.shape[0]
            K = np.zeros((nf + mc, nf + mc))
            K[:nf, :nf] = P[np.ix_(F, F)]
            K[:nf, nf:] = C[:, F].T
            K[nf:, :nf] = C[:, F]
            rhs = np.concatenate([-q[F] - P[np.ix_(F, S)] @ lb[S], d - C[:, S] @ lb[S]])
            sol = np.linalg.lstsq(K, rhs, rcond=None)[0]
            if np.abs(K @ sol - rhs).max() > 1e-10 * max(1.0, np.abs(rhs).max()):
                continue
            x = lb.copy()
            x[F] = sol[:nf]
            nu = sol[nf:]
            if (x - lb).min() < -1e-12:
                continue
            if mi and (G @ x - h).max() > 1e-12:
                continue
            y, zact = nu[:me], nu[me:]
            if mi and zact.size and zact.min() < -1e-10 * scale:
                continue
            z = np.zeros(mi)
            z[act_g] = zact
            w = P @ x + q + A.T @ y + (G.T @ z if mi else 0.0)
            if w[S].min(initial=0.0) < -1e-10 * scale:
                continue
            w[F] = 0.0
            obj = 0.5 * x @ P @ x + q @ x
            if best is None or obj < best[0] - 1e-14 * max(1.0, abs(obj)):
                best = (obj, x, y, z, w)
    return None if best is None else best[1:]


def reference(foot):
    x, y, z, w = brute_force(foot.contact_problem)
    R, T = x[:N], x[N:2 * N]
    case = foot.case
    if case.prescribes_moment:
        R0, M = 1.0 - R.sum(), float(case.moment)
    else:
        R0 = float(case.heel_load or 0.0)
        M = float(foot.arm @ R + foot.heel_arm * R0)
    return dict(R=R, T=T, M=M, R0=R0, gap=w[:N], slack=w[N:2 * N], y0=float(y[0]),
                z0=float(z[0]) if z.size else None)


def _close(a, b, scale=1.0, rel=REL):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return np.abs(a - b).max(initial=0.0) <= rel * max(scale, np.abs(b).max(initial=0.0))


def check(sol, ref, *, rel=REL, multipliers=True):
    """Mismatch description, or '' when the returned answer agrees with the reference."""
    bad = []
    for k in ("R", "T", "M", "R0"):
        if not _close(getattr(sol, k), ref[k], 1.0, rel):
            bad.append(f"{k}: {np.asarray(getattr(sol, k))} vs {ref[k]}")
    if multipliers:
        wscale = max(np.abs(ref["gap"]).max(), np.abs(ref["slack"]).max(), abs(ref["y0"]))
        for k in ("gap", "slack"):
            if not _close(getattr(sol, k), ref[k], max(wscale, 1e-300), max(rel, 1e-7)):
                bad.append(f"{k}: {np.asarray(getattr(sol, k))} vs {ref[k]}")
    return "; ".join(bad)


def random_case(rng, params):
    """A random load case (and a perturbed parameter set) as keyword dicts."""
    kw = dict(beta_deg=float(rng.uniform(-40, 40)),
              metatarsals=str(rng.choice(["flexible", "rigid"])),
              kinematics=str(rng.choice(["paper", "exact"])),
              metatarsal_model=str(rng.choice(["printed", "section"])))
    if rng.random() < 0.25:
        a = 10 ** rng.uniform(-4, 4, size=len(params.joint_names))
        a[rng.random(a.size) < 0.2] = 0.0
        kw["alpha_deg"] = {n: float(v) for n, v in zip(params.joint_names, a, strict=True)}
    else:
        kw["alpha_deg"] = float(10 ** rng.uniform(-4, 4))
    if rng.random() < 0.3:
        off = rng.uniform(0, 2, N)
        off[rng.integers(N)] = 0.0
        off -= off.min()
        kw["floor_offset_cm"] = tuple(float(v) for v in off)
    u = rng.random()
    if u < 0.5:
        kw["heel_load"] = float(rng.uniform(0, 0.95))
    elif u < 0.6:
        kw["heel_height_cm"] = float(rng.uniform(0.1, 14.9))  # heel up: no heel share
    else:
        foot = footqp.assemble(params, footqp.LoadCase(heel_load=0.0, **kw))
        lo, hi = float(foot.heel_arm), float(np.max(foot.arm))
        e = rng.random()
        t = 1e-9 if e < 0.1 else (1 - 1e-9 if e < 0.2 else rng.uniform(0, 1))
        kw["moment"] = lo + t * (hi - lo)
    return kw


def perturbed(rng, base):
    if rng.random() < 0.6:
        return base
    s = lambda: float(rng.uniform(0.5, 2.0))  # noqa: E731
    return dataclasses.replace(
        base, bone_modulus_Pa=base.bone_modulus_Pa * s(),
        aponeurosis_modulus_N_per_cm2=base.aponeurosis_modulus_N_per_cm2 * s(),
        total_load_N=base.total_load_N * s())


BACKENDS = footqp.available_solvers()


def paths(params, kw, foot, rng, backends=BACKENDS, unpolished=False):
    """Yield (path name, callable returning a solution-like object or raising).

    Unpolished answers are certified as a backward error (exact for data moved by at
    most the tolerance), not as exact answers: only with ``unpolished``."""
    case = footqp.LoadCase(**kw)
    for name in backends:
        yield f"solve:{name}", lambda n=name: footqp.solve(foot, solver=n)
        if not unpolished:
            continue
        acc = str(rng.choice(["low", "default", "high", 1e-3, 1e-6]))
        acc = float(acc) if acc[0].isdigit() else acc
        yield (f"solve:{name}:nopolish:{acc}",
               lambda n=name, a=acc: footqp.solve(foot, solver=n, polish=False, accuracy=a))
    yield "PreparedFoot.solve", lambda: footqp.PreparedFoot(foot).solve()
    yield "cvxpy_block", lambda: _block(params, case)
    yield "jacobian", lambda: footqp.jacobian(params, case, wrt="beta_deg").solution
    yield "solve_many", lambda: _many(params, kw)


def _block(params, case):
    b = footqp.cvxpy_block(params, case)
    b.solve()
    return b.solution()


class FlaggedRow(Exception):
    """solve_many returned the row flagged (not solved): acceptable, never silent."""


class _Row:
    def __init__(self, bs, i=0):
        for k in ("R", "T", "gap", "slack"):
            setattr(self, k, np.asarray(getattr(bs, k))[i])
        self.M, self.R0 = float(np.asarray(bs.M)[i]), float(np.asarray(bs.R0)[i])
        self.status = np.asarray(bs.status)[i]


def _many(params, kw):
    kw = dict(kw)
    if isinstance(kw.get("alpha_deg"), dict):
        a = kw.pop("alpha_deg")
        kw["joint_alpha_deg"] = [a[n] for n in params.joint_names]
    for k in ("beta_deg", "heel_load", "moment", "heel_height_cm", "alpha_deg"):
        if k in kw and kw[k] is not None:
            kw[k] = [kw[k]]
    if "floor_offset_cm" in kw:
        kw["floor_offset_cm"] = [list(kw["floor_offset_cm"])]
    row = _Row(footqp.solve_many(params, **kw))
    if str(row.status) not in ("solved", "solved-fallback"):
        raise FlaggedRow(str(row.status))
    return row


ACCEPTABLE = (footqp.errors.SolverError, footqp.errors.IndeterminateError, FlaggedRow)


def run_cases(n, seed, backends=BACKENDS, stats=None, unpolished=False):
    """Cross-check ``n`` random cases on every path; return the list of silent mismatches."""
    rng = np.random.default_rng(seed)
    base = footqp.load_parameters()
    failures = []
    stats = {} if stats is None else stats
    for _ in range(n):
        params = perturbed(rng, base)
        kw = random_case(rng, params)
        try:
            foot = footqp.assemble(params, footqp.LoadCase(**kw))
        except (footqp.errors.LoadCaseError, footqp.errors.InfeasibleLoadError,
                footqp.errors.IndeterminateError):
            continue
        ref = reference(foot)
        qp = foot.contact_problem
        try:
            footqp.solve(foot, solver="active-set")
            determinate = True
        except footqp.errors.IndeterminateError:
            determinate = False
        for name, fn in paths(params, kw, foot, rng, backends, unpolished):
            st = stats.setdefault(name, [0, 0, 0])
            try:
                sol = fn()
            except ACCEPTABLE:
                st[1] += 1
                continue
            except ImportError:
                continue
            st[0] += 1
            if not determinate:
                failures.append((name, kw, "answered an indeterminate case"))
                continue
            bad = check(sol, ref, multipliers=not name.startswith("jacobian"))
            if bad:
                st[2] += 1
                failures.append((name, kw, bad))
        # solve_arrays with the case's own q must give the reference x
        if determinate:
            try:
                x, _ = footqp.PreparedFoot(foot).solve_arrays(q=qp.q)
            except ACCEPTABLE:
                continue
            xr = np.concatenate([ref["R"], ref["T"]])
            if not _close(x, xr):
                failures.append(("solve_arrays", kw, f"{x} vs {xr}"))
    return failures


def independent_residual(qp, x, y, z, w):
    """The relative KKT residual of :class:`footqp.problem.KKTResiduals`, recomputed here
    from its documented definition (not footqp's code)."""
    P, q = np.asarray(qp.P, float), np.asarray(qp.q, float)
    A, b = np.atleast_2d(qp.A), np.atleast_1d(qp.b)
    G, h = np.atleast_2d(qp.G).reshape(-1, len(q)), np.atleast_1d(qp.h)
    lb = np.asarray(qp.lb, float)
    inf = lambda v: float(np.abs(v).max(initial=0.0))  # noqa: E731
    ps = max(inf(b), inf(h), inf(lb), inf(x), inf(A @ x), inf(G @ x))
    sg = max(inf(P @ x + q), inf(q))
    ds = max(sg, min(max(inf(A.T @ y), inf(G.T @ z), inf(w)), 1e3 * sg))
    gn = np.abs(G).max(axis=1) if len(h) else np.zeros(0)  # infinity norm of row j
    primal = max(inf(A @ x - b), inf(np.maximum(G @ x - h, 0)), inf(np.maximum(lb - x, 0))) / ps
    dual = max(inf(P @ x + q + A.T @ y + G.T @ z - w), inf(np.maximum(-w, 0)),
               inf(gn * np.maximum(-z, 0))) / ds
    comp = max(inf(np.minimum(w / ds, (x - lb) / ps)),
               inf(np.minimum(gn * z / ds, (h - G @ x) / ps)))
    return max(primal, dual, comp)


def sweep_rows(n, seed, tmp_path, fmt="csv"):
    """``n`` random cases of the stock foot through ``footqp sweep --cases``; returns
    [(row kwargs, reference, output row dict)]."""
    import csv
    import subprocess
    import sys

    rng = np.random.default_rng(seed)
    params = footqp.load_parameters()
    names = params.joint_names
    cols = (["heel_height_cm", "beta_deg", "alpha_deg", "heel_load", "moment"]
            + [f"floor_offset{j + 1}_cm" for j in range(N)]
            + ["metatarsals", "kinematics", "metatarsal_model"] + [f"alpha_{n}" for n in names])
    rows, cases = [], []
    while len(rows) < n:
        kw = random_case(rng, params)
        try:
            foot = footqp.assemble(params, footqp.LoadCase(**kw))
            footqp.solve(foot, solver="active-set")
        except (footqp.errors.LoadCaseError, footqp.errors.InfeasibleLoadError,
                footqp.errors.IndeterminateError):
            continue
        a = kw.get("alpha_deg")
        off = kw.get("floor_offset_cm", (0.0,) * N)
        rows.append([repr(kw.get("heel_height_cm", 0.0)), repr(kw["beta_deg"]),
                     "" if isinstance(a, dict) else repr(a),
                     "" if kw.get("heel_load") is None else repr(kw["heel_load"]),
                     "" if kw.get("moment") is None else repr(kw["moment"])]
                    + [repr(v) for v in off] + [kw["metatarsals"], kw["kinematics"],
                                                  kw["metatarsal_model"]]
                    + [repr(a[n]) if isinstance(a, dict) else "" for n in names])
        cases.append((kw, reference(foot)))
    src = tmp_path / "cases.csv"
    with open(src, "w", newline="") as fh:
        csv.writer(fh).writerows([cols, *rows])
    out = tmp_path / f"out.{fmt}"
    proc = subprocess.run([sys.executable, "-m", "footqp", "sweep", "--cases", str(src),
                           "--out", str(out), "--no-progress"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    if fmt == "csv":
        with open(out, newline="") as fh:
            table = list(csv.DictReader(fh))
    else:
        import pyarrow.parquet as pq

        table = pq.read_table(out).to_pylist()
    assert len(table) == len(cases)
    return [(kw, ref, row) for (kw, ref), row in zip(cases, table, strict=True)]


def sweep_mismatch(ref, row):
    """'' if a written row agrees with the reference (or is flagged), else what differs."""
    if not str(row["status"]).startswith("solved"):
        return ""
    f = lambda k: float(row[k]) if row[k] not in ("", None) else np.nan  # noqa: E731
    got = dict(R=[f(f"R{j + 1}") for j in range(N)], T=[f(f"T{j + 1}") for j in range(N)],
               M=f("M"), R0=f("R0"))
    bad = [f"{k}: {got[k]} vs {ref[k]}" for k in got if not _close(got[k], ref[k])]
    return "; ".join(bad)


def test_every_path_agrees_with_brute_force_enumeration():
    """Seeded random feet and load cases (perturbed moduli and load, both kinematics and
    bone models, heel share / moment / heel up, per-joint alpha, supports): every path
    returns the brute-force answer (R, T, M, R0 to 1e-8, gaps and slacks to 1e-7) or a
    footqp error; none answers an indeterminate case."""
    backends = [b for b in ("active-set", "lemke", "clarabel", "osqp", "qpsolvers:daqp")
                if b in BACKENDS]
    stats: dict = {}
    failures = run_cases(24, 20261215, backends=backends, stats=stats)
    assert not failures, failures[:3]
    answered = sum(v[0] for v in stats.values())
    assert answered >= 100, stats  # the check ran on real answers


@pytest.mark.parametrize("fmt", ["csv", "parquet"])
def test_sweep_rows_agree_with_brute_force_enumeration(tmp_path, fmt):
    """A table of random load cases (mixed bone models, kinematics, per-joint alpha,
    supports) through ``footqp sweep --cases``: every written row solved is the
    brute-force answer."""
    if fmt == "parquet":
        pytest.importorskip("pyarrow")
    rows = sweep_rows(30, 77, tmp_path, fmt)
    bad = [(kw, m) for kw, ref, row in rows if (m := sweep_mismatch(ref, row))]
    assert not bad, bad[:3]
    assert sum(str(row["status"]).startswith("solved") for _, _, row in rows) == len(rows)


def test_unpolished_answers_satisfy_the_documented_certificate():
    """An unpolished answer is certified as a backward error: recomputed here from
    KKTResiduals' documented definition (not footqp's code), its relative residual is
    within the tolerance footqp accepted it at."""
    rng = np.random.default_rng(5)
    base = footqp.load_parameters()
    checked = 0
    for _ in range(20):
        params = perturbed(rng, base)
        kw = random_case(rng, params)
        try:
            foot = footqp.assemble(params, footqp.LoadCase(**kw))
        except (footqp.errors.LoadCaseError, footqp.errors.InfeasibleLoadError,
                footqp.errors.IndeterminateError):
            continue
        for name in ("clarabel", "osqp"):
            for acc, tol in (("low", 1e-3), (1e-6, 1e-5)):
                try:
                    sol = footqp.solve(foot, solver=name, polish=False, accuracy=acc,
                                       tolerance=tol)
                except (footqp.errors.SolverError, footqp.errors.IndeterminateError):
                    continue
                y, z, w = sol.multipliers()
                res = independent_residual(foot.contact_problem, sol.x, y, z, w)
                assert res <= tol * (1 + 1e-9), (name, acc, kw, res)
                checked += 1
    assert checked >= 20
