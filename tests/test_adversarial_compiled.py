"""Adversarial checks of the compiled routes (contact kernel, compiled scaling and
convexity check, ContactSolution held without a copy).

Every answer is compared with an independent reference: brute-force enumeration of
active sets (tests/test_adversarial_paths.py), the numpy definitions of the scaling and
of the convexity test, the serial answer (threads), the library (the CLI).
"""

from __future__ import annotations

import itertools
import json
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

import footqp
import footqp.errors as fe
from footqp.contact import exact_point
from footqp.problem import QuadraticProgram
from footqp.solvers import solve_qp
from footqp.solvers._qp_kernel import convexity
from footqp.solvers.scaling import _scale_qp, scale_qp
from test_adversarial_paths import _close, check, perturbed, random_case, reference

BACKENDS = [b for b in ("active-set", "clarabel", "lemke", "qpsolvers:daqp")
            if b in footqp.available_solvers()]


def _feet(seed: int, n: int, wide_alpha: bool = True, rigid_moment: bool = False):
    """``n`` random determinate feet (perturbed parameters, moments near their limits,
    heel up, supports, rigid metatarsals; alpha 1e-6..1e6 for a third of them);
    ``rigid_moment``: only rigid metatarsals under a prescribed moment (the cases whose
    active constraints are most often dependent)."""
    rng = np.random.default_rng(seed)
    base = footqp.load_parameters()
    out = []
    while len(out) < n:
        params = perturbed(rng, base)
        kw = random_case(rng, params)
        if wide_alpha and rng.random() < 0.3:
            kw["alpha_deg"] = float(10 ** rng.uniform(-6, 6))
        if rigid_moment:
            if "moment" not in kw:
                continue
            kw["metatarsals"] = "rigid"
        try:
            foot = footqp.assemble(params, footqp.LoadCase(**kw))
            footqp.solve(foot, solver="active-set")
        except (fe.LoadCaseError, fe.InfeasibleLoadError, fe.IndeterminateError,
                fe.SolverError):
            continue
        out.append(foot)
    return out


def test_solve_agrees_with_brute_force_and_its_own_certificate():
    """footqp.solve over the exact and iterative backends (polished) returns the
    enumerated answer, and ContactSolution.kkt_residuals() on the held data passes the
    same tolerance as .residuals (and agrees with it to rounding)."""
    bad = []
    for foot in _feet(20261215, 25):
        ref = reference(foot)
        for name in BACKENDS:
            try:
                sol = footqp.solve(foot, solver=name)
            except fe.SolverError:
                continue
            why = check(sol, ref)
            if why:
                bad.append((name, foot.case, why))
            again = sol.kkt_residuals()
            if not again.max <= 1e-10:
                bad.append((name, foot.case, f"kkt_residuals() {again}"))
            for k in ("primal", "dual", "complementarity"):
                if abs(getattr(again, k) - getattr(sol.residuals, k)) > 1e-13:
                    bad.append((name, foot.case, f"{k}: {again} vs {sol.residuals}"))
    assert not bad, bad[:5]


def _scaled(qp, s):
    return QuadraticProgram(P=qp.P * s, q=qp.q * s, A=qp.A, b=qp.b, G=qp.G, h=qp.h, lb=qp.lb)


@pytest.mark.parametrize("k", [-12, -6, 6, 12])
def test_exact_point_is_scale_invariant(k):
    """The exact route (kernel and its general-method fallback) gives the enumerated
    answer when P and q are multiplied by 10^k (the certificate is scale-invariant, so
    must the decision be: the fallback's absolute tolerances used to refuse ~14% of the
    rigid prescribed-moment cases at 10^-12 and 10^12)."""
    failures, wrong = [], []
    for foot in _feet(100 + k, 15, wide_alpha=False, rigid_moment=True):
        qp = foot.contact_problem
        ref = reference(foot)
        xr = np.concatenate([ref["R"], ref["T"]])
        qs = _scaled(qp, 10.0 ** k)
        why = []
        pt = exact_point(qs, (np.zeros(qs.n, bool), np.zeros(qs.m_in, bool)), 1e-10, why)
        if pt is None:
            failures.append((foot.case, why))
        elif not _close(pt[0], xr):
            wrong.append((foot.case, pt[0], xr))
    assert not wrong, wrong[:3]
    assert not failures, failures[:3]


def _snap(sol):
    return (sol.R.copy(), sol.T.copy(), sol.gap.copy(), sol.slack.copy(), sol.residuals,
            json.dumps(sol.as_dict(bilateral=False)["R"]))


def _same(a, b):
    return all(np.array_equal(u, v) for u, v in zip(a[:4], b[:4], strict=True)) and \
        a[4:] == b[4:]


@pytest.mark.parametrize("solver", ["active-set", "clarabel"])
def test_returned_arrays_are_not_shared_or_overwritten(solver):
    """The held buffers are read-only, distinct per solve, unchanged by later solves,
    PreparedFoot calls and concurrent solves; threads give the serial answers."""
    feet = _feet(99, 12)
    sols = [footqp.solve(f, solver=solver) for f in feet]
    snaps = [_snap(s) for s in sols]
    for s in sols:
        for a in (s.R, s.T, s.gap, s.slack):
            assert not a.flags.writeable
            with pytest.raises(ValueError):
                a[0] = 1.0
        s.x[:] = -1.0  # copies: nothing held changes
        for m in s.multipliers():
            m[:] = 7.0
    for a, b in itertools.pairwise(sols):
        assert not np.shares_memory(a.R, b.R) and not np.shares_memory(a.gap, b.gap)
    for f in feet:
        footqp.solve(f, solver=solver)
        pf = footqp.PreparedFoot(f)
        pf.solve()
        pf.solve_arrays(q=pf.qp.q * 1.1)
    with ThreadPoolExecutor(4) as ex:
        par = list(ex.map(lambda f: footqp.solve(f, solver=solver), feet * 3))
    for i, s in enumerate(sols):
        assert _same(snaps[i], _snap(s))
    for i, s in enumerate(par):
        assert np.array_equal(s.R, snaps[i % len(feet)][0])
        assert np.array_equal(s.T, snaps[i % len(feet)][1])


def test_prepared_foot_arrays_independent_across_calls_and_threads():
    for f in _feet(5, 4):
        pf = footqp.PreparedFoot(f)
        x1, _ = pf.solve_arrays()
        keep = x1.copy()
        qs = [pf.qp.q * (1 + 0.01 * (k % 5)) for k in range(20)]
        serial = [footqp.PreparedFoot(f).solve_arrays(q=q)[0] for q in qs]
        with ThreadPoolExecutor(4) as ex:
            par = list(ex.map(lambda q, pf=pf: pf.solve_arrays(q=q)[0], qs))
        assert np.array_equal(x1, keep)
        for a, b in zip(par, serial, strict=True):
            assert np.allclose(a, b, rtol=0, atol=1e-12)


def test_foreign_memo_cannot_produce_an_uncertified_answer():
    """A problem's memo filled with another problem's Clarabel data, scaling and a
    convexity flag: footqp.solve certifies on the problem's own data, so it returns the
    right answer (polished) or refuses (unpolished), never the other problem's."""
    params = footqp.load_parameters()
    other = footqp.assemble(params, footqp.paper_case(7)).contact_problem
    for case in (1, 12, 20):
        foot = footqp.assemble(params, footqp.paper_case(case))
        good = footqp.solve(foot, solver="active-set")
        qp = foot.contact_problem
        for name in ("clarabel", "osqp"):
            solve_qp(other, name)
            for polish in (True, False):
                qp.memo.clear()
                qp.memo.update(other.memo)
                try:
                    sol = footqp.solve(foot, solver=name, polish=polish)
                except fe.SolverError:
                    assert not polish or name == "osqp"
                    continue
                assert np.allclose(sol.R, good.R, rtol=0, atol=1e-9 if polish else 1e-4)
                assert sol.kkt_residuals().max <= (1e-10 if polish else 1e-5)
        qp.memo.clear()


def _random_qp(rng, n, k):
    M = rng.standard_normal((n, n))
    P = M @ M.T / n * 10.0 ** k
    if n > 2:
        P[:, 0] = P[0, :] = 0.0  # a zero row and column
    me, mi = int(rng.integers(0, 3)), int(rng.integers(0, 3))
    A, G = rng.standard_normal((me, n)), rng.standard_normal((mi, n))
    return P, rng.standard_normal(n) * 10.0 ** k, A, A @ np.abs(rng.standard_normal(n)), \
        G, G @ np.abs(rng.standard_normal(n)) + 1, np.zeros(n)


@pytest.mark.parametrize("n", [1, 2, 127, 128, 129])
def test_compiled_scaling_and_convexity_match_numpy_on_any_layout(n):
    """float32, Fortran-ordered, strided and read-only P at the compiled limit's edges:
    the same scaled problem as the numpy definition and the same convexity verdict as
    the eigenvalues (away from the 1e-12 threshold)."""
    rng = np.random.default_rng(n)
    for k in (-100, -3, 0, 5, 100):
        P, q, A, b, G, h, lb = _random_qp(rng, n, k)
        ro = P.copy()
        ro.setflags(write=False)
        layouts = [P, np.asfortranarray(P), np.repeat(P, 2, axis=1)[:, ::2], ro]
        if abs(k) < 30:
            layouts.append(P.astype(np.float32))
        for Pv in layouts:
            qp = QuadraticProgram(P=Pv, q=q, A=A, b=b, G=G, h=h, lb=lb)
            qp.check_convex()  # PSD by construction
            s1, f1 = scale_qp(qp)
            s2, f2 = _scale_qp(qp, 25, "hessian")
            for name in ("P", "q", "A", "b", "G", "h", "lb"):
                assert np.allclose(getattr(s1, name), getattr(s2, name), rtol=1e-13, atol=0)
            assert np.allclose(f1.D, f2.D, rtol=1e-14) and np.isclose(f1.c, f2.c, rtol=1e-14)
    for shift, convex in ((-1e-14, True), (-1e-10, False)):  # max |P| = 1 (n > 1)
        P = np.eye(n)
        P[-1, -1] = shift if n > 1 else -1.0
        ev = float(np.linalg.eigvalsh(P)[0])
        assert convexity(P)[2] == (ev >= -1e-12) == (convex and n > 1)
        qp = QuadraticProgram(P=P, q=np.ones(n), A=np.ones((1, n)), b=[1.0],
                              G=np.zeros((0, n)), h=[], lb=np.zeros(n))
        if convex and n > 1:
            qp.check_convex()
        else:
            with pytest.raises(fe.ProblemDataError, match="not positive semidefinite"):
                qp.check_convex()
    P = np.eye(n) * 2.0
    P[0, -1] = np.nextafter(P[0, -1], 1.0) if n > 1 else P[0, -1]
    QuadraticProgram(P=P, q=np.ones(n), A=np.ones((1, n)), b=[1.0], G=np.zeros((0, n)),
                     h=[], lb=np.zeros(n)).check_convex()  # 1 ulp: within 1e-12


def test_documented_errors_for_bad_generic_qps():
    for bad in (np.nan, np.inf):
        with pytest.raises(fe.ProblemDataError, match="not finite"):
            QuadraticProgram(P=[[bad]], q=[1.0], A=[[1.0]], b=[1.0], G=np.zeros((0, 1)),
                             h=[], lb=[0.0])
    with pytest.raises(fe.ProblemDataError, match="not symmetric"):
        solve_qp(QuadraticProgram(P=[[1.0, 0.5], [0.5 + 1e-9, 1.0]], q=[1, 1], A=[[1, 1]],
                                  b=[1], G=np.zeros((0, 2)), h=[], lb=[0, 0]))
    empty = QuadraticProgram(P=np.zeros((0, 0)), q=np.zeros(0), A=np.zeros((0, 0)), b=[],
                             G=np.zeros((0, 0)), h=[], lb=[])
    for name in ("clarabel", "active-set"):
        with pytest.raises(fe.ProblemDataError, match="no variables"):
            solve_qp(empty, name)


def test_cli_json_is_the_library_answer(capsys):
    from footqp.cli import main

    params = footqp.load_parameters()
    for case, solver, polish in ((3, "clarabel", True), (17, "active-set", True),
                                 (24, "clarabel", False)):
        argv = ["solve", "--case", str(case), "--solver", solver, "--json"]
        if not polish:
            argv.append("--no-polish")
        assert main(argv) == 0
        got = json.loads(capsys.readouterr().out)
        lib = footqp.solve(params, footqp.paper_case(case), solver=solver, polish=polish)
        want = json.loads(json.dumps(lib.as_dict()))
        for key in ("R", "T", "gap", "slack", "M", "R0"):
            assert np.allclose(got[key], want[key], rtol=0, atol=1e-12 if polish else 1e-7)
        assert got["solver"] == want["solver"]
        assert got["residuals"]["max"] <= (1e-10 if polish else 1e-5)
