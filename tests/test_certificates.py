"""The certificate is honest on every path (issue 7, items 2-5, 7; issue 10 statuses).

* one scale-invariant definition (``footqp.problem.kkt_residual_arrays``): multiplying
  ``P`` and ``q`` by ``10^k`` (k in -8..8) leaves every verdict unchanged, on the real
  foot QPs, through ``footqp.solve``, ``PreparedFoot``, ``solve_batch`` and
  ``kkt_residuals``; wrong answers are rejected at every ``k``; the fast path's
  compiled copy and the batched one agree with it;
* tolerances are bounded; no returned force is negative;
* ``PreparedFoot`` returns the multipliers it certified (item 3), errors are footqp
  errors (``b < 0``);
* the moment at the documented limit (dependent active constraints) is solved by every
  backend, with sign-feasible multipliers;
* one determinacy rule for single, prepared and batched solves, down to alpha -> 0 with
  rigid metatarsals;
* the generic ``solve_qp`` refuses non-symmetric / non-convex ``P``, flags wrong answers
  on badly scaled problems; Lemke says "no solution" only with a checked certificate;
* one status vocabulary, the backend's words beside it.
"""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import footqp
from footqp.cases import paper_case
from footqp.errors import (
    IndeterminateError,
    LoadCaseError,
    ProblemDataError,
    SolverError,
    SolverSettingError,
)
from footqp.fast import PreparedFoot, _certificate
from footqp.formulation import DETERMINACY_THRESHOLD, determinate, equality_row
from footqp.loadcase import LoadCase
from footqp.problem import (
    LinearComplementarityProblem,
    QuadraticProgram,
    kkt_residual_arrays,
    kkt_residuals,
)
from footqp.solvers import STATUSES, available_solvers, solve_qp
from footqp.solvers._base import normalize_status
from footqp.solvers.batch import kkt_residual_max, solve_batch
from footqp.solvers.lemke import lemke
from footqp.solvers.polish import recover_multipliers

EXACT = 1e-10
AGREE = 1e-12
KS = range(-8, 9)
LIMIT = LoadCase(moment=0.5867469879518072, beta_deg=-19.931157251377158,
                 alpha_deg=0.3126827796090602)
ITEM3 = LoadCase(moment=0.5867469879518072, beta_deg=-20, alpha_deg=0.3)


def _cases():
    """Real foot QPs: heel down/up, both kinematics, a moment case, the tiny-alpha rigid
    foot whose Hessian is ~1e-7 (the case that fooled the absolute certificate)."""
    return [paper_case(1), paper_case(24), paper_case(26, kinematics="exact"),
            LoadCase(moment=0.5, alpha_deg=10.0), ITEM3,
            LoadCase(alpha_deg=1e-4, metatarsals="rigid")]


@pytest.fixture(scope="module")
def feet(foot_params):
    return [footqp.assemble(foot_params, c) for c in _cases()]


def _scaled(foot, s):
    """The same foot with its energy multiplied by ``s`` (P and q)."""
    return dataclasses.replace(foot, hessian=s * foot.hessian, linear=s * foot.linear)


def _scaled_qp(qp, s):
    return QuadraticProgram(s * qp.P, s * qp.q, qp.A, qp.b, qp.G, qp.h, qp.lb)


def _equal_split(qp):
    """The wrong answer SCS gave (issue 7 item 4): R = 1/5 each, T from the band rows,
    multipliers by least squares at that point."""
    x = np.zeros(qp.n)
    x[:5] = qp.b[0] / qp.A[0, :5].sum()
    y, z, w = recover_multipliers(qp, x)
    return x, y, z, w


# ---------------------------------------------------------------- scale invariance
def test_verdicts_do_not_depend_on_the_scale_of_the_energy(feet):
    for foot in feet:
        sol = footqp.solve(foot, solver="active-set")
        y, z, w = sol.multipliers()
        ref = footqp.solve(foot)  # default backend, polished
        assert np.abs(ref.x - sol.x).max() <= 1e-9
        wrong = _equal_split(foot.contact_problem)
        for k in KS:
            s = 10.0 ** k
            qp = _scaled_qp(foot.contact_problem, s)
            good = kkt_residuals(qp, sol.x, s * y, s * z, s * w)
            assert good.max <= EXACT, (foot.case, k, good)
            np.testing.assert_allclose(good.dual_scale, s * sol.residuals.dual_scale,
                                       rtol=1e-12)
            bad = kkt_residuals(qp, wrong[0], s * wrong[1], s * wrong[2], s * wrong[3])
            assert bad.max > 1e-3, (foot.case, k, bad)
            # every path solves the scaled foot, certified, with the same forces
            sf = _scaled(foot, s)
            for solver in ("active-set", "clarabel", "lemke"):
                got = footqp.solve(sf, solver=solver)
                assert np.abs(got.x - sol.x).max() <= 1e-9, (solver, k)
                assert got.residuals.max <= EXACT
                # multipliers scale with the energy (a weakly active head, R = gap = 0, may
                # be listed as lifted or not: compare the gaps themselves)
                atol = 1e-9 * s * sol.residuals.dual_scale
                np.testing.assert_allclose(got.gap, s * sol.gap, rtol=1e-6, atol=atol)
                np.testing.assert_allclose(got.slack, s * sol.slack, rtol=1e-6, atol=atol)
            fast = PreparedFoot(sf).solve()
            assert np.abs(fast.x - sol.x).max() <= 1e-9 and fast.residuals.max <= EXACT, k
            np.testing.assert_allclose(fast.gap, s * sol.gap, rtol=1e-6,
                                       atol=1e-9 * s * sol.residuals.dual_scale)
            res = solve_batch(qp.P, qp.q[None], qp.A, qp.b[None], qp.G, qp.h[None])
            assert np.abs(res.x[0] - sol.x).max() <= 1e-9 and res.residual[0] <= EXACT, k


@settings(max_examples=25, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(number=st.integers(1, 28), u=st.floats(-8, 8), beta=st.floats(-10, 10))
def test_random_scalings_of_real_foot_qps(foot_params, number, u, beta):
    """Any scale of the energy (not only powers of ten): the same forces, certified, from
    the exact paths (active set, Lemke, the fast path, the batched solver); the polished
    default backend gives them too, or refuses (Clarabel's own iteration is not scale
    invariant: case 17 at 1e5 stops at MaxIterations), never a wrong number."""
    case = paper_case(number).replace(beta_deg=beta)
    foot = footqp.assemble(foot_params, case)
    ref = footqp.solve(foot, solver="active-set")
    s = 10.0 ** u
    sf = _scaled(foot, s)
    sols = [footqp.solve(sf, solver="active-set"), footqp.solve(sf, solver="lemke"),
            PreparedFoot(sf).solve()]
    try:
        sols.append(footqp.solve(sf))
    except SolverError:
        pass
    for sol in sols:
        assert np.abs(sol.x - ref.x).max() <= 1e-9 and sol.residuals.max <= EXACT
    qp = sf.contact_problem
    res = solve_batch(qp.P, qp.q[None], qp.A, qp.b[None], qp.G, qp.h[None])
    assert np.abs(res.x[0] - ref.x).max() <= 1e-9 and res.residual[0] <= EXACT


def test_scs_equal_split_is_rejected(foot_params):
    """Issue 7 item 4: SCS unpolished, unscaled, gives R = 0.2 on every head (exact 0.168,
    0.114, 0.147, 0.228, 0.343) with an absolute residual of 1.2e-7."""
    if "qpsolvers:scs" not in available_solvers():
        pytest.skip("scs not installed")
    case = LoadCase(alpha_deg=1e-4, metatarsals="rigid")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(SolverError, match="inaccurate answer"):
            footqp.solve(foot_params, case, solver="qpsolvers:scs", polish=False, scale=False)
        exact = footqp.solve(foot_params, case, solver="qpsolvers:scs")  # polished
    np.testing.assert_allclose(exact.R, [0.168, 0.114, 0.147, 0.228, 0.343], atol=1e-3)


_SETTINGS = settings(max_examples=40, deadline=None,
                     suppress_health_check=[HealthCheck.function_scoped_fixture])


@_SETTINGS
@given(number=st.integers(1, 28), k=st.integers(-8, 8), seed=st.integers(0, 2**31),
       size=st.floats(1e-4, 1e-1))
def test_random_wrong_answers_are_rejected(foot_params, number, k, seed, size):
    """A feasible point off the solution (moved along the equality's null space, kept
    >= 0) with the best multipliers for it fails the certificate, at any scale."""
    foot = footqp.assemble(foot_params, paper_case(number))
    sol = footqp.solve(foot, solver="active-set")
    qp = _scaled_qp(foot.contact_problem, 10.0 ** k)
    rng = np.random.default_rng(seed)
    d = rng.normal(size=qp.n)
    d -= qp.A[0] * (qp.A[0] @ d) / (qp.A[0] @ qp.A[0])  # keep A x = b
    d *= size / np.abs(d).max()
    x = sol.x + d
    x = np.where(x < 0, 0.0, x)  # a point on the bounds where it would leave them
    x[:5] *= qp.b[0] / (qp.A[0, :5] @ x[:5])
    if np.abs(x - sol.x).max() < 1e-5:
        return
    y, z, w = recover_multipliers(qp, x)
    assert kkt_residuals(qp, x, y, z, np.maximum(w, 0.0)).max > EXACT


# ------------------------------------------------------- the copies agree with it
def _points(foot_params, rng):
    for n in (1, 3, 17, 24, 27):
        for kin in ("paper", "exact"):
            yield footqp.assemble(foot_params, paper_case(n, kinematics=kin))
    for m in (0.45, 0.5, 0.55, 0.5867469879518072):
        yield footqp.assemble(foot_params, LoadCase(moment=m, beta_deg=float(rng.uniform(-20, 5)),
                                                    alpha_deg=float(rng.uniform(0.3, 20))))


def test_fast_and_batched_certificates_equal_the_definition(foot_params):
    rng = np.random.default_rng(3)
    for foot in _points(foot_params, rng):
        fast = PreparedFoot(foot)
        qp = fast.qp
        x, y, z, w, _, res = fast._solve(None, None, None)
        ref = kkt_residuals(qp, x, y, z, w)
        for f in ("primal", "dual", "complementarity"):
            assert abs(getattr(res, f) - getattr(ref, f)) <= 1e-15, (foot.case, f)
        for f in ("primal_scale", "dual_scale"):
            np.testing.assert_allclose(getattr(res, f), getattr(ref, f), rtol=1e-14)
        # wrong points: the compiled copy, the batched function and the definition
        # give the same (large) residuals
        for _ in range(5):
            xr = np.abs(x + rng.normal(scale=0.05, size=qp.n)) * rng.integers(0, 2, qp.n)
            yr = y + rng.normal(scale=0.05, size=1)
            zr = np.abs(z + rng.normal(scale=0.05, size=z.shape))
            bd = rng.integers(0, 2, qp.n).astype(bool)
            xo, wo = np.empty(qp.n), np.empty(qp.n)
            g = qp.G[0] if qp.m_in else qp.A[0]
            p, d, c, sp, sd, _ = _certificate(
                xr, float(yr[0]), float(zr[0]) if qp.m_in else 0.0, qp.m_in > 0, qp.q,
                float(qp.b[0]), float(qp.h[0]) if qp.m_in else 0.0, bd, qp.P, qp.A[0], g,
                float(np.abs(qp.A[0]).max()), float(np.abs(g).max()) if qp.m_in else 0.0,
                xo, wo)
            ref = kkt_residuals(qp, xo, yr, zr, wo)
            np.testing.assert_allclose([p, d, c, sp, sd],
                                       [ref.primal, ref.dual, ref.complementarity,
                                        ref.primal_scale, ref.dual_scale], rtol=1e-12,
                                       atol=1e-15)
            grad = qp.P @ xo + qp.q + qp.A.T @ yr + qp.G.T @ zr
            batched = kkt_residual_max(qp.A, qp.G, qp.b[None], qp.h[None], xo[None], zr[None],
                                       wo[None], grad[None], y=yr[None], q=qp.q[None])
            np.testing.assert_allclose(batched[0], ref.max, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("mode", ["heel_load", "moment", "heel_up"])
def test_batch_residual_is_the_certificate_of_the_rows_it_returns(foot_params, mode):
    """``BatchSolution.residual`` equals the definition evaluated on the R, T, gaps,
    slacks and floor multipliers the batch holds (so nothing is certified but them)."""
    rng = np.random.default_rng(8)
    m = 12
    kw = {"beta_deg": rng.uniform(-20, 5, m), "alpha_deg": rng.uniform(0.3, 30, m)}
    if mode == "heel_load":
        kw["heel_load"] = rng.uniform(0, 0.6, m)
    elif mode == "moment":
        kw["moment"] = rng.uniform(0.45, 0.5867469879518072, m)
    else:
        kw["heel_height_cm"] = rng.uniform(1, 12, m)
    batch = footqp.solve_many(foot_params, **kw)
    for i in range(m):
        case = LoadCase(**{k: float(v[i]) for k, v in kw.items()})
        qp = footqp.assemble(foot_params, case).contact_problem
        x = np.concatenate([batch.R[i], batch.T[i]])
        w = np.concatenate([batch.gap[i], batch.slack[i]])
        y = np.array([-batch.floor[i]])
        z = np.array([batch.heel_gap[i]]) if mode == "moment" else np.zeros(0)
        ref = kkt_residuals(qp, x, y, z, w)
        assert abs(ref.max - batch.residual[i]) <= 1e-14, (i, ref, batch.residual[i])
        assert ref.max <= EXACT and (x >= 0).all() and (w >= 0).all()


def test_solution_holds_the_data_it_certified(foot_params):
    for case in (*(paper_case(n) for n in (1, 24, 27)), ITEM3, LIMIT):
        for sol in (footqp.solve(foot_params, case),
                    footqp.solve(foot_params, case, solver="lemke"),
                    PreparedFoot(footqp.assemble(foot_params, case)).solve()):
            again = sol.kkt_residuals()
            assert again.max <= EXACT
            np.testing.assert_allclose(again.max, sol.residuals.max, rtol=1e-6, atol=1e-15)
            d = sol.as_dict(bilateral=False)
            assert d["residuals"]["relative"] is True and d["residuals"]["max"] <= EXACT


# ------------------------------------------------------------------ tolerances
@pytest.mark.parametrize("bad", [float("nan"), float("inf"), 0.0, -1e-6, 1e-2, 1e300, True,
                                 "1e-6"])
def test_tolerance_must_be_finite_positive_and_at_most_1e_3(foot_params, bad):
    case = paper_case(24)
    for polish in (True, False):
        with pytest.raises(SolverSettingError, match="tolerance"):
            footqp.solve(foot_params, case, tolerance=bad, polish=polish)
    with pytest.raises(SolverSettingError, match="tolerance"):
        PreparedFoot(footqp.assemble(foot_params, case), tolerance=bad)
    with pytest.raises(SolverSettingError, match="tolerance"):
        footqp.solve_many(foot_params, beta_deg=[0.0], alpha_deg=10.0, tolerance=bad)


@pytest.mark.parametrize("bad", [float("nan"), 1.0, 1e300, -1.0, 0.0, "abc"])
def test_accuracy_is_bounded_too(foot_params, bad):
    """``--accuracy 1e300 --no-polish`` accepted sum R ~ 2, ``--accuracy 1`` R5 = -2e-4."""
    for polish in (True, False):
        with pytest.raises(SolverSettingError, match="accuracy"):
            footqp.solve(foot_params, paper_case(24), accuracy=bad, polish=polish)


@pytest.mark.filterwarnings("ignore")
@pytest.mark.parametrize("solver", ["clarabel", "osqp"])
def test_unpolished_answers_are_never_negative(foot_params, solver):
    for n in (1, 3, 24, 26, 27):
        for accuracy in ("low", "default", 1e-3):
            try:
                sol = footqp.solve(foot_params, paper_case(n), solver=solver,
                                   accuracy=accuracy, polish=False)
            except SolverError as exc:
                assert "inaccurate" in str(exc) or "failed" in str(exc)
                continue
            assert (sol.R >= 0).all() and (sol.T >= 0).all(), (n, accuracy)
            assert (sol.gap >= 0).all() and (sol.slack >= 0).all()
            assert sol.residuals.max <= 1e-3
            assert abs(sol.R.sum() + sol.R0 - 1.0) <= 1e-3
            again = sol.kkt_residuals()
            np.testing.assert_allclose(again.max, sol.residuals.max, rtol=1e-9, atol=1e-15)


# ------------------------------------------------------------ PreparedFoot, item 3
def test_prepared_foot_returns_the_certified_multipliers(foot_params):
    foot = footqp.assemble(foot_params, ITEM3)
    ref = footqp.solve(foot, solver="active-set")
    assert ref.lifted_heads == (3, 4, 5)
    sol = PreparedFoot(foot).solve()
    assert sol.lifted_heads == ref.lifted_heads and sol.slack_bands == ref.slack_bands
    assert np.abs(sol.x - ref.x).max() <= AGREE
    assert np.abs(sol.gap - ref.gap).max() <= 1e-9 and np.abs(sol.slack - ref.slack).max() <= 1e-9
    assert abs(sol.floor_rotation - ref.floor_rotation) <= 1e-9  # 1.505, not 0.089
    assert abs(sol.heel_gap - ref.heel_gap) <= 1e-9  # 1.02, not 0
    assert sol.residuals.max <= EXACT and sol.kkt_residuals().max <= EXACT
    # the set it certified is kept: a second solve starts from it and agrees
    again = PreparedFoot(foot)
    again.solve_arrays()
    x, res = again.solve_arrays()
    assert np.abs(x - ref.x).max() <= AGREE and res <= EXACT


def test_prepared_foot_infeasible_right_hand_side_is_a_solver_error(foot_params):
    fast = PreparedFoot(footqp.assemble(foot_params, paper_case(24)))
    with pytest.raises(SolverError):
        fast.solve_arrays(b=[-0.1])
    with pytest.raises(ProblemDataError, match="b must have 1"):
        fast.solve_arrays(b=[1.0, 2.0])
    x, res = fast.solve_arrays()  # still usable afterwards
    assert res <= EXACT and abs(x[:5].sum() - 1.0) <= 1e-12


# ------------------------------------------- dependent active constraints, item 6
@pytest.mark.filterwarnings("ignore")
def test_moment_at_the_documented_limit_is_solved_everywhere(foot_params):
    """All load on head 2 with the heel unloaded: the moment row, the heel row and four
    bounds are active on five forces (LICQ fails).  The minimum-norm multipliers had the
    wrong signs (dual residual 5e-2 in every backend); sign-feasible ones exist."""
    ref = footqp.solve(foot_params, LIMIT, solver="active-set")
    np.testing.assert_allclose(ref.R, [0, 1, 0, 0, 0], atol=1e-12)
    assert ref.heel_unloaded and (ref.gap >= 0).all() and ref.heel_gap >= 0
    for solver in ("clarabel", "lemke", "osqp", *[s for s in ("qpsolvers:daqp",)
                                                  if s in available_solvers()]):
        sol = footqp.solve(foot_params, LIMIT, solver=solver)
        assert np.abs(sol.x - ref.x).max() <= 1e-9 and sol.residuals.max <= EXACT, solver
    batch = footqp.solve_many(foot_params, moment=[LIMIT.moment], beta_deg=[LIMIT.beta_deg],
                              alpha_deg=[LIMIT.alpha_deg])
    assert np.abs(batch.R[0] - ref.R).max() <= AGREE and batch.residual[0] <= EXACT
    fast = PreparedFoot(footqp.assemble(foot_params, LIMIT)).solve()
    assert np.abs(fast.x - ref.x).max() <= AGREE and fast.residuals.max <= EXACT


def test_huge_multipliers_do_not_buy_a_wrong_answer(foot_params):
    """At the documented limit the multipliers are unbounded (y = -t, z = t max(d - x_R)
    balance every head for any t).  A point with a wrong T and such multipliers must
    still fail: the multipliers count in the dual scale only up to 1e3 x the gradient's."""
    foot = footqp.assemble(foot_params, LIMIT)
    qp = foot.contact_problem
    sol = footqp.solve(foot, solver="active-set")
    x = sol.x.copy()
    x[5:] *= 1.5  # a wrong T (R is forced by the constraints)
    a, c = qp.A[0], qp.A[0].max()
    for t in (1e3, 1e8, 1e14):
        y, z = np.array([-t]), np.array([t * c])
        grad = qp.P @ x + qp.q + qp.A.T @ y + qp.G.T @ z
        bounds = x == 0
        w = np.where(bounds, np.maximum(grad, 0.0), 0.0)
        ref = kkt_residuals(qp, x, y, z, w)
        assert ref.max > 1e-6, (t, ref)
        batched = kkt_residual_max(qp.A, qp.G, qp.b[None], qp.h[None], x[None], z[None],
                                   w[None], grad[None], y=y[None], q=qp.q[None],
                                   g=(qp.P @ x + qp.q)[None])
        np.testing.assert_allclose(batched[0], ref.max, rtol=1e-9)
        xo, wo = np.empty(qp.n), np.empty(qp.n)
        out = _certificate(x, float(y[0]), float(z[0]), True, qp.q, float(qp.b[0]),
                           float(qp.h[0]), bounds, qp.P, a, qp.G[0], float(np.abs(a).max()),
                           1.0, xo, wo)
        np.testing.assert_allclose(max(out[:3]), ref.max, rtol=1e-9)
    assert np.abs(a @ x - qp.b[0]) <= 1e-12  # the wrong point is primal feasible


# ------------------------------------------------------------------ determinacy
def _joints(params, zero, other=10.0):
    J = np.full(len(params.joint_names), other)
    for name in zero:
        J[list(params.joint_names).index(name)] = 0.0
    return J


def test_batch_refuses_the_undetermined_foot_single_solve_refuses(foot_params):
    """Issue 7 item 2: rays 4 and 5 rigid (their base joints and the calcaneocuboid at 0,
    rigid metatarsals): solve_many returned an arbitrary split marked solved."""
    J = _joints(foot_params, ("metatarsal_base_4", "metatarsal_base_5", "calcaneocuboid"))
    case = LoadCase(alpha_deg=tuple(J), metatarsals="rigid")
    with pytest.raises(IndeterminateError):
        footqp.solve(foot_params, case)
    with pytest.raises(IndeterminateError):
        PreparedFoot(footqp.assemble(foot_params, case))
    with pytest.raises(IndeterminateError, match="row 0"):
        footqp.solve_many(foot_params, beta_deg=[0.0], joint_alpha_deg=J, metatarsals="rigid")
    good = _joints(foot_params, ())
    with pytest.raises(IndeterminateError, match="row 2"):
        footqp.solve_many(foot_params, beta_deg=[0.0, 1.0, 2.0],
                          joint_alpha_deg=np.stack([good, good, J]), metatarsals="rigid")


@pytest.mark.parametrize("mode", [{}, {"moment": 0.5}, {"heel_load": 0.3}])
def test_alpha_to_zero_is_decided_alike_by_every_path(foot_params, mode):
    verdicts = []
    for k in range(16):
        a = 10.0 ** -k
        case = LoadCase(alpha_deg=a, metatarsals="rigid", **mode)
        out = []
        for run in (
            lambda case=case: footqp.solve(foot_params, case),
            lambda case=case: PreparedFoot(footqp.assemble(foot_params, case)).solve(),
            lambda a=a: footqp.solve_many(foot_params, alpha_deg=[a], metatarsals="rigid",
                                          **{key: [v] for key, v in mode.items()}),
        ):
            try:
                run()
                out.append(True)
            except IndeterminateError:
                out.append(False)
        assert len(set(out)) == 1, (a, out)
        verdicts.append(out[0])
    # determined down to alpha ~ 1e-10, undetermined below (one relative rule)
    assert verdicts[:11] == [True] * 11 and verdicts[11:] == [False] * 5


def test_sweep_and_solve_cli_apply_the_same_rule(capsys, tmp_path):
    """The CLI's sweep (solve_many underneath) and solve decide alpha -> 0 alike."""
    from footqp.cli import main

    for alpha, ok in (("1e-10", True), ("1e-12", False)):
        out = tmp_path / f"a{alpha}.csv"
        code_sweep = main(["sweep", "--no-progress", "--beta-deg", "0", "--alpha-deg", alpha,
                           "--metatarsals", "rigid", "--out", str(out)])
        _, err_sweep = capsys.readouterr()
        code_solve = main(["solve", "--alpha-deg", alpha, "--metatarsals", "rigid"])
        _, err_solve = capsys.readouterr()
        assert (code_sweep == 0) == ok and (code_solve == 0) == ok, (err_sweep, err_solve)
        if not ok:
            for err in (err_sweep, err_solve):
                assert "footqp: error:" in err and "undetermined" in err
                assert "Traceback" not in err
            assert not out.exists()


def test_determinacy_rule_is_relative(foot_params):
    for case in (paper_case(24), LoadCase(alpha_deg=1e-10, metatarsals="rigid"),
                 LoadCase(alpha_deg=1e-12, metatarsals="rigid")):
        foot = footqp.assemble(foot_params, case)
        a = equality_row(foot)
        verdict = determinate(foot.hessian, a)
        for k in KS:
            assert determinate(10.0 ** k * foot.hessian, a) == verdict
        stack = np.stack([foot.hessian, np.zeros_like(foot.hessian)])
        assert list(determinate(stack, a)) == [verdict, False]
    assert DETERMINACY_THRESHOLD == 1e-12


def test_batched_determinacy_equals_the_single_rule(foot_params):
    """The compiled row loop (batches) and numpy's Cholesky (single solves) decide alike,
    on both sides of the threshold."""
    rng = np.random.default_rng(5)
    feet = [footqp.assemble(foot_params, LoadCase(alpha_deg=float(10.0 ** -k),
                                                   metatarsals="rigid", **mode))
            for k in np.r_[np.arange(0, 16), rng.uniform(9.5, 11.5, 10)]
            for mode in ({}, {"moment": 0.5})]
    for mode_moment in (False, True):
        group = [f for f in feet if f.case.prescribes_moment == mode_moment]
        a = equality_row(group[0])
        stack = np.stack([f.hessian for f in group])
        batched = determinate(stack, a)
        single = [determinate(f.hessian, a) for f in group]
        assert list(batched) == single
        assert any(single) and not all(single)


def test_empty_batch_is_a_clear_error(foot_params):
    with pytest.raises(LoadCaseError, match="no load cases"):
        footqp.solve_many(foot_params, beta_deg=[], alpha_deg=[])
    with pytest.raises(LoadCaseError, match="no load cases"):
        footqp.solve_many(foot_params, beta_deg=np.zeros(0), alpha_deg=10.0)


# ------------------------------------------------------------ generic solve_qp
def test_non_symmetric_and_non_convex_p_are_refused():
    A, b, G, h, lb = [[1.0, 1.0]], [1.0], np.zeros((0, 2)), [], [0.0, 0.0]
    nonsym = QuadraticProgram([[1.0, 2.0], [0.0, 1.0]], [0.0, 0.0], A, b, G, h, lb)
    nonconvex = QuadraticProgram([[1.0, 0.0], [0.0, -1.0]], [0.0, 0.0], A, b, G, h, lb)
    for name in ("active-set", "lemke", "clarabel"):
        with pytest.raises(ProblemDataError, match="P is not symmetric"):
            solve_qp(nonsym, name)
        with pytest.raises(ProblemDataError,
                           match=r"P is not positive semidefinite \(min eigenvalue -1"):
            solve_qp(nonconvex, name)


@pytest.mark.filterwarnings("ignore")
@pytest.mark.parametrize("s", [1e-12, 1e-6, 1e6, 1e12])
def test_badly_scaled_problems_are_solved_right_or_refused(s):
    rng = np.random.default_rng(11)
    for _ in range(3):
        n = 5
        q = rng.normal(size=n)
        qp = QuadraticProgram(s * np.eye(n), s * q, np.ones((1, n)), [1.0], np.zeros((0, n)),
                              [], np.zeros(n))
        truth = solve_qp(QuadraticProgram(np.eye(n), q, np.ones((1, n)), [1.0],
                                          np.zeros((0, n)), [], np.zeros(n)), "lemke").x
        for name in [n_ for n_ in available_solvers()
                     if n_ in ("active-set", "lemke", "clarabel", "osqp", "qpsolvers:daqp",
                               "qpsolvers:quadprog", "qpsolvers:piqp")]:
            r = solve_qp(qp, name)
            assert r.status in STATUSES
            if r.success:
                assert np.abs(r.x - truth).max() <= 1e-3, (name, s, r.x, truth)


def test_lemke_says_no_solution_only_with_a_certificate():
    # M = [[-1, 3], [3, -1]] (not copositive-plus): z = (0.5, 0.5) solves it
    res = lemke(LinearComplementarityProblem(M=[[-1.0, 3.0], [3.0, -1.0]], q=[-1.0, -1.0]))
    assert not res.success and "cannot decide" in res.status and "no solution" not in res.status
    z = np.array([0.5, 0.5])
    assert np.abs(z * (np.array([[-1.0, 3.0], [3.0, -1.0]]) @ z - 1.0)).max() == 0.0
    # an infeasible convex QP: a checked Farkas ray
    qp = QuadraticProgram(np.eye(2), np.zeros(2), [[1.0, 1.0]], [-1.0], np.zeros((0, 2)),
                          [], [0.0, 0.0])
    r = solve_qp(qp, "lemke")
    assert r.status == "infeasible" and "Farkas" in r.raw_status
    with pytest.raises(ProblemDataError, match="not finite"):
        LinearComplementarityProblem(M=np.eye(2), q=[np.nan, 1.0])
    with pytest.raises(ProblemDataError, match="not finite"):
        QuadraticProgram(np.eye(2), [np.nan, 0.0], [[1.0, 1.0]], [1.0], np.zeros((0, 2)),
                         [], [0.0, 0.0])


def test_huge_alpha_lemke_does_not_claim_no_solution(foot_params):
    """``--alpha-deg 1e200 --solver lemke`` said "no solution" (the QP has one; the
    load case now refuses such an alpha, so the QP is built here)."""
    foot = footqp.assemble(foot_params, paper_case(24))
    for s in (1e100, 1e200):  # the energy of a joint term ~alpha, at any alpha
        qp = QuadraticProgram(s * foot.hessian, foot.linear, *(
            getattr(foot.contact_problem, f) for f in ("A", "b", "G", "h", "lb")))
        r = solve_qp(qp, "lemke")
        assert r.status != "infeasible" and "no solution" not in r.raw_status
        if r.success:
            y, z, w = r.y, r.z, r.w
            assert kkt_residuals(qp, r.x, y, z, w).max <= 1e-3


# ------------------------------------------------------------------- statuses
@pytest.mark.filterwarnings("ignore")
def test_one_status_vocabulary(foot_params):
    tiny = QuadraticProgram(np.eye(3), [1.0, 1.0, 3.0], [[1.0, 1.0, 1.0]], [1.0],
                            [[1.0, -1.0, 0.0]], [-0.5], [0.0, 0.0, 0.0])
    for name in available_solvers():
        r = solve_qp(tiny, name)
        assert r.status == "solved" and r.success, (name, r.status, r.raw_status)
        assert r.raw_status
        sol = footqp.solve(foot_params, paper_case(24), solver=name)
        d = sol.as_dict(bilateral=False)
        assert d["status"] == "solved" and d["raw_status"] == sol.raw_status
    raw = {"Solved": "solved", "AlmostSolved": "inaccurate", "optimal_inaccurate": "inaccurate",
           "PrimalInfeasible": "infeasible", "primal infeasible": "infeasible",
           "DualInfeasible": "unbounded", "unbounded": "unbounded",
           "MaxIterations": "max_iter", "maximum iterations reached": "max_iter",
           "not found": "failed", "NumericalError": "failed"}
    for text, want in raw.items():
        assert normalize_status(text, success=False) == (want if want != "solved" else "failed")
    assert normalize_status("optimal", success=True) == "solved"


def test_batched_definition_matches_on_stacked_data(foot_params):
    """kkt_residual_arrays with stacked A, G (one per row) equals the shared form."""
    qp = footqp.assemble(foot_params, LoadCase(moment=0.5, alpha_deg=10.0)).contact_problem
    sol = footqp.solve(foot_params, LoadCase(moment=0.5, alpha_deg=10.0))
    y, z, w = sol.multipliers()
    X = np.stack([sol.x, _equal_split(qp)[0]])
    Y, Z, W = np.stack([y, y]), np.stack([z, z]), np.stack([w, w])
    g = X @ qp.P.T + qp.q
    shared = kkt_residual_arrays(qp.A, qp.G, qp.b, qp.h, qp.lb, qp.q, X, Y, Z, W, g)
    stacked = kkt_residual_arrays(np.stack([qp.A] * 2), np.stack([qp.G] * 2), qp.b, qp.h,
                                  qp.lb, qp.q, X, Y, Z, W, g)
    for a, b in zip(shared, stacked, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-14)
    assert shared[0][0] <= EXACT and max(shared[i][1] for i in range(3)) > 1e-3
