"""The contact problem (R_j >= 0, T_j >= 0) of the 28 paper cases, and its certificate.

* every installed backend, polished, gives the exact (active-set / Lemke) answer;
* the QP reduces to the paper's ``N x = s`` when no bound is active;
* complementarity and the physics it encodes (heads on one plane, eq. 4 for taut bands);
* the prescribed-moment extension (heel down);
* errors: never a silent wrong number.
"""

from __future__ import annotations

import importlib
import json

import numpy as np
import pytest

import footqp
import footqp.solvers
from footqp.assembly import assemble
from footqp.cases import CASE_NUMBERS, paper_case
from footqp.errors import (
    IndeterminateError,
    InfeasibleLoadError,
    LoadCaseError,
    SolverError,
    SolverNotAvailableError,
)
from footqp.formulation import bilateral_system, contact_qp, solve_bilateral
from footqp.loadcase import LoadCase
from footqp.problem import kkt_residuals
from footqp.solvers import available_solvers, list_solvers
from footqp.solvers._base import SolverResult
from footqp.solvers.active_set import kkt_on_active_set
from footqp.solvers.lemke import lemke

# Upstream noise: qpsolvers converts our dense matrices for sparse solvers, and osqp
# warns when a wrapper (qpsolvers, cvxpy) calls solve() without raise_error.
pytestmark = [
    pytest.mark.filterwarnings("ignore:Converted matrix"),
    pytest.mark.filterwarnings("ignore:The default value of raise_error"),
]

KINEMATICS = ("paper", "exact")
ALL_CASES = [(n, k) for k in KINEMATICS for n in CASE_NUMBERS]
#: cvxpy backends worth their cost (the others wrap solvers tested directly)
CVXPY_TESTED = ("cvxpy:clarabel", "cvxpy:osqp")

AGREE = 1e-8  # R, T agreement between backends
KKT = 1e-10  # certified KKT residuals
EQUILIBRIUM = 1e-12
POLISH_CHANGE = 1e-2  # the backends' own answers at default accuracy (worst seen 3e-3)
BILATERAL = 1e-12


def _backend_params():
    """Installed backends (cvxpy only through the solvers in ``CVXPY_TESTED``)."""
    return [
        pytest.param(name, id=name)
        for name in available_solvers()
        if not name.startswith("cvxpy") or name in CVXPY_TESTED
    ]


BACKENDS = _backend_params()


# --------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def reference(foot_params):
    """``(n, kinematics) -> (active-set solution, lemke solution)``, both polished."""
    out = {}
    for n, kin in ALL_CASES:
        foot = assemble(foot_params, paper_case(n, kinematics=kin))
        out[n, kin] = (
            footqp.solve(foot, solver="active-set"),
            footqp.solve(foot, solver="lemke"),
        )
    return out


def _err(a, b) -> float:
    return float(max(np.abs(a.R - b.R).max(), np.abs(a.T - b.T).max()))


def _check_certificate(sol, label: str) -> list[str]:
    bad = []
    if not sol.residuals.max <= KKT:
        bad.append(f"{label}: KKT residuals {sol.residuals.max:.2e}")
    if not sol.equilibrium_residual() <= EQUILIBRIUM:
        bad.append(f"{label}: equilibrium residual {sol.equilibrium_residual():.2e}")
    if not (np.all(sol.R >= 0) and np.all(sol.T >= 0)):
        bad.append(f"{label}: negative force R={sol.R} T={sol.T}")
    return bad


# ------------------------------------------------------ every backend, every case
def test_reference_solvers_agree(reference):
    """The two exact methods, and Lemke's unpolished pivoting, give one answer."""
    bad = []
    for (n, kin), (a, b) in reference.items():
        label = f"case {n} {kin}"
        bad += _check_certificate(a, label + " active-set")
        bad += _check_certificate(b, label + " lemke")
        if _err(a, b) > 1e-12:
            bad.append(f"{label}: active-set vs lemke {_err(a, b):.2e}")
        raw = footqp.solve(a.foot, solver="lemke", polish=False)
        if _err(a, raw) > 1e-12 or raw.residuals.max > KKT:
            bad.append(f"{label}: unpolished lemke {_err(a, raw):.2e} {raw.residuals.max:.2e}")
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("kinematics", KINEMATICS)
@pytest.mark.parametrize("solver", BACKENDS)
def test_backend_matches_exact_solution(solver, kinematics, reference):
    bad = []
    for n in CASE_NUMBERS:
        exact, lem = reference[n, kinematics]
        sol = footqp.solve(exact.foot, solver=solver)
        label = f"case {n} {kinematics} {solver}"
        assert sol.solver == solver + "+polish"
        bad += _check_certificate(sol, label)
        # the polish repairs any active set; make sure the backend's own answer was close
        if not sol.polish_change <= POLISH_CHANGE:
            bad.append(f"{label}: backend answer {sol.polish_change:.1e} from the exact one")
        for ref_name, ref in (("active-set", exact), ("lemke", lem)):
            if not _err(sol, ref) <= AGREE:
                bad.append(f"{label}: differs from {ref_name} by {_err(sol, ref):.2e}")
        if sol.lifted_heads != exact.lifted_heads or sol.slack_bands != exact.slack_bands:
            bad.append(f"{label}: active set {sol.lifted_heads}/{sol.slack_bands} vs "
                       f"{exact.lifted_heads}/{exact.slack_bands}")
    assert not bad, "\n".join(bad)


def test_backend_list_is_sane():
    names = available_solvers()
    assert {"active-set", "lemke"} <= set(names)
    registered = {s.name for s in list_solvers()}
    assert set(names) <= registered
    for s in list_solvers():
        assert s.installed == (s.name in names)


# ------------------------------------------------------------- bilateral vs contact
@pytest.mark.parametrize("kinematics", KINEMATICS)
def test_bilateral_is_contact_solution_when_valid(kinematics, reference):
    invalid = []
    for n in CASE_NUMBERS:
        sol = reference[n, kinematics][0]
        bil = sol.bilateral()
        if not bil.valid:
            invalid.append(n)
            assert sol.lifted_heads or sol.slack_bands, f"case {n}: invalid but no bound active"
            continue
        assert sol.lifted_heads == () and sol.slack_bands == ()
        np.testing.assert_allclose(sol.R, bil.R, rtol=0, atol=BILATERAL, err_msg=f"case {n}")
        np.testing.assert_allclose(sol.T, bil.T, rtol=0, atol=BILATERAL, err_msg=f"case {n}")
        assert abs(sol.M - bil.M) <= BILATERAL
    if kinematics == "paper":
        # the paper's Table 1: negative T in cases 1 and 3, a pulling head 5 in case 24
        assert invalid == [1, 3, 24]
    assert len(invalid) < len(CASE_NUMBERS) // 2


@pytest.mark.parametrize("solver", ["active-set", "lemke", "clarabel", "osqp"])
def test_case24_head5_lifts_off(solver, foot_params):
    if solver not in available_solvers():
        pytest.skip(f"{solver} not installed")
    sol = footqp.solve(foot_params, paper_case(24, kinematics="paper"), solver=solver)
    bil = sol.bilateral()
    assert bil.R[4] < 0  # the paper's answer pulls head 5 down
    assert not bil.valid
    assert sol.R[4] == 0.0  # exactly
    assert sol.gap[4] > 0
    assert sol.gap_cm[4] > 0
    assert sol.lifted_heads == (5,)
    assert sol.slack_bands == ()
    np.testing.assert_array_equal(sol.gap[:4], 0.0)
    assert np.all(sol.R[:4] > 0) and np.all(sol.T > 0)
    np.testing.assert_array_equal(sol.slack, 0.0)
    assert abs(sol.R.sum() - 1.0) <= 1e-14


@pytest.mark.parametrize("number", [1, 3])
@pytest.mark.parametrize("kinematics", KINEMATICS)
def test_negative_bilateral_bands_go_slack(number, kinematics, reference):
    sol = reference[number, kinematics][0]
    bil = sol.bilateral()
    negative = np.flatnonzero(bil.T < 0)
    assert negative.size, "the paper's solution has negative aponeurosis forces here"
    assert sol.slack_bands == tuple(int(j) + 1 for j in negative)
    np.testing.assert_array_equal(sol.T[negative], 0.0)
    assert np.all(sol.slack[negative] > 0)
    assert np.all(sol.slack_cm[negative] > 0)
    np.testing.assert_array_equal(sol.slack * sol.T, 0.0)
    taut = np.setdiff1d(np.arange(5), negative)
    assert np.all(sol.T[taut] > 0)
    assert sol.lifted_heads == ()
    if number == 1:
        assert sol.slack_bands == (1, 2, 3, 4, 5)  # alpha = 0, flat foot: all slack


# ---------------------------------------------------------- complementarity, physics
@pytest.mark.parametrize("kinematics", KINEMATICS)
def test_complementarity_and_physics(kinematics, reference):
    for n in CASE_NUMBERS:
        sol = reference[n, kinematics][0]
        f = sol.foot
        msg = f"case {n} {kinematics}"
        assert np.all(sol.gap >= 0) and np.all(sol.slack >= 0), msg
        assert np.abs(sol.gap * sol.R).max() <= 1e-15, msg
        assert np.abs(sol.slack * sol.T).max() <= 1e-15, msg
        lifted = sol.R == 0
        slack = sol.T == 0
        assert sol.lifted_heads == tuple(int(j) + 1 for j in np.flatnonzero(lifted)), msg
        assert sol.slack_bands == tuple(int(j) + 1 for j in np.flatnonzero(slack)), msg
        assert np.all(sol.gap[lifted] > 0) and np.all(sol.slack[slack] > 0), msg

        u, _, w = f.head_displacements(sol.R, sol.T)
        height = w - f.delta  # head height relative to the tilted floor (eq. 3)
        # loaded heads on one plane; lifted ones above it, by their gap
        np.testing.assert_allclose(height[~lifted], sol.floor_height, rtol=0, atol=1e-13,
                                   err_msg=msg)
        np.testing.assert_allclose(height[lifted] - sol.floor_height, sol.gap[lifted],
                                   rtol=0, atol=1e-13, err_msg=msg)
        assert np.all(height[lifted] > sol.floor_height), msg
        # eq. (4) for taut bands; a slack band would have to push
        stretch = f.stiffness * u + f.pretension
        np.testing.assert_allclose(sol.T[~slack], stretch[~slack], rtol=0, atol=1e-12,
                                   err_msg=msg)
        np.testing.assert_allclose(stretch[slack], -f.stiffness[slack] * sol.slack[slack],
                                   rtol=0, atol=1e-12, err_msg=msg)
        assert np.all(stretch[slack] < 0), msg
        # the moment is the one of eq. (2)
        assert abs(sol.M - (f.arm @ sol.R + f.heel_arm * sol.R0)) <= 1e-15, msg
        assert sol.R0 == 0.0 and sol.floor_rotation is None and sol.heel_gap is None


# ------------------------------------------------------------------ moment given
ALPHA = 10.0


@pytest.fixture(scope="module")
def lever(foot_params):
    """``(x_R, max d_j)`` with the heel down."""
    f = assemble(foot_params, LoadCase(alpha_deg=ALPHA))
    return f.heel_arm, float(f.arm.max())


def _moment_plane_error(sol) -> float:
    """KKT of the moment form: ``w - Delta = phi (d - x_R) - heel_gap + gap``."""
    f = sol.foot
    _, _, w = f.head_displacements(sol.R, sol.T)
    plane = sol.floor_rotation * (f.arm - f.heel_arm) - sol.heel_gap + sol.gap
    return float(np.abs(w - f.delta - plane).max())


@pytest.mark.parametrize("M", [-0.1, 0.0, 0.2, 0.4])
def test_small_moment_loads_the_heel(M, foot_params):
    sol = footqp.solve(foot_params, LoadCase(moment=M, alpha_deg=ALPHA), solver="active-set")
    assert sol.R0 > 0
    assert sol.heel_gap == 0.0
    assert not sol.heel_unloaded
    assert sol.M == M
    assert sol.floor_height is None and sol.floor_rotation is not None
    assert sol.equilibrium_residual() <= EQUILIBRIUM
    assert sol.residuals.max <= KKT
    assert abs(sol.R.sum() + sol.R0 - 1.0) <= 1e-14
    assert _moment_plane_error(sol) <= 1e-13
    # no bound active: the bilateral (moment) solution is the contact one
    bil = sol.bilateral()
    assert bil.valid
    np.testing.assert_allclose(sol.x, np.r_[bil.R, bil.T], rtol=0, atol=BILATERAL)
    assert abs(bil.R0 - sol.R0) <= BILATERAL


@pytest.mark.parametrize("M", [0.56, 0.58])
def test_large_moment_unloads_the_heel(M, foot_params):
    sol = footqp.solve(foot_params, LoadCase(moment=M, alpha_deg=ALPHA), solver="active-set")
    assert sol.heel_unloaded
    assert abs(sol.R0) <= 1e-15
    assert sol.heel_gap > 0
    assert sol.equilibrium_residual() <= EQUILIBRIUM
    assert sol.residuals.max <= KKT
    assert _moment_plane_error(sol) <= 1e-13
    assert sol.bilateral().R0 < 0  # the bilateral heel would pull the foot down


#: alphas at which M = max d_j is probed (the failures below move with rounding)
MAX_LEVER_ALPHAS = tuple(float(a) for a in np.round(np.geomspace(0.1, 100.0, 25), 4))


def _max_lever_problems(foot_params, solver, **kw) -> list[str]:
    bad = []
    dmax = float(assemble(foot_params, LoadCase(alpha_deg=1.0)).arm.max())
    for alpha in MAX_LEVER_ALPHAS:
        try:
            sol = footqp.solve(foot_params, LoadCase(moment=dmax, alpha_deg=alpha),
                               solver=solver, **kw)
        except SolverError as exc:
            bad.append(f"alpha {alpha}: {exc}")
            continue
        if np.abs(sol.R - [0, 1, 0, 0, 0]).max() > 1e-14 or not sol.heel_unloaded:
            bad.append(f"alpha {alpha}: R = {sol.R}, heel_unloaded {sol.heel_unloaded}")
        if sol.residuals.max > KKT or sol.equilibrium_residual() > EQUILIBRIUM:
            bad.append(f"alpha {alpha}: residuals {sol.residuals}")
        if sol.R.min() < 0 or sol.T.min() < 0:
            bad.append(f"alpha {alpha}: negative force R = {sol.R}")
    return bad


@pytest.mark.parametrize("solver", ["active-set", "lemke", "clarabel", "osqp",
                                    "qpsolvers:daqp"])
def test_moment_at_max_lever_puts_everything_on_head_2(solver, foot_params):
    if solver not in available_solvers():
        pytest.skip(f"{solver} not installed")
    bad = _max_lever_problems(foot_params, solver)
    assert not bad, "\n".join(bad)


def test_moment_at_max_lever_with_fallback(foot_params, lever):
    """With the fallback chain the degenerate end of the interval is solved, to rounding."""
    dmax = lever[1]
    for alpha in MAX_LEVER_ALPHAS:
        sol = footqp.solve(foot_params, LoadCase(moment=dmax, alpha_deg=alpha),
                           solver="clarabel", fallback=True)
        np.testing.assert_allclose(sol.R, [0, 1, 0, 0, 0], rtol=0, atol=1e-14)
        assert sol.R.min() >= -1e-14 and sol.heel_unloaded
        assert sol.residuals.max <= KKT


@pytest.mark.parametrize("M", [0.1, 0.3, 0.5, 0.55, 0.585])
@pytest.mark.parametrize("solver", ["lemke", "clarabel", "osqp", "qpsolvers:daqp"])
def test_moment_backends_agree(M, solver, foot_params):
    if solver not in available_solvers():
        pytest.skip(f"{solver} not installed")
    foot = assemble(foot_params, LoadCase(moment=M, alpha_deg=ALPHA))
    ref = footqp.solve(foot, solver="active-set")
    sol = footqp.solve(foot, solver=solver)
    assert _err(sol, ref) <= AGREE
    assert abs(sol.R0 - ref.R0) <= AGREE
    assert sol.heel_unloaded == ref.heel_unloaded
    assert sol.residuals.max <= KKT and sol.equilibrium_residual() <= EQUILIBRIUM


@pytest.mark.parametrize("r", [0.0, 0.3, 0.6])
def test_moment_and_heel_share_bound_each_other(r, foot_params):
    """What does hold: each form's solution is feasible for the other's problem.

    The heel-share solution (share ``r``, moment ``M_r``) is feasible for the problem
    with ``M_r`` prescribed, and the latter's (heel share ``R0'``) for the problem
    with share ``R0'``: the energies are ordered accordingly.
    """
    share = footqp.solve(foot_params, LoadCase(heel_load=r, alpha_deg=ALPHA),
                         solver="active-set")
    moment = footqp.solve(foot_params, LoadCase(moment=share.M, alpha_deg=ALPHA),
                          solver="active-set")
    back = footqp.solve(foot_params, LoadCase(heel_load=moment.R0, alpha_deg=ALPHA),
                        solver="active-set")
    energy = {k: contact_qp(s.foot).objective(s.x)
              for k, s in (("share", share), ("moment", moment), ("back", back))}
    assert energy["moment"] <= energy["share"] + 1e-15
    assert energy["back"] <= energy["moment"] + 1e-15
    assert moment.R0 > 0 and moment.heel_gap == 0.0
    # the moment solution's heads lie on a plane through the heel, the share's on a level one
    assert _moment_plane_error(moment) <= 1e-13
    assert share.floor_height != 0.0


@pytest.mark.parametrize("offset", ["x_R", "below x_R", "above max d", "far above"])
def test_untenable_moment_is_infeasible(offset, foot_params, lever):
    xr, dmax = lever
    M = {"x_R": xr, "below x_R": xr - 0.1, "above max d": dmax + 1e-9, "far above": 1.0}
    case = LoadCase(moment=M[offset], alpha_deg=ALPHA)
    with pytest.raises(InfeasibleLoadError, match="cannot be balanced"):
        footqp.solve(foot_params, case)


@pytest.mark.parametrize("field", ["moment", "heel_load"])
def test_moment_or_heel_share_needs_the_heel_down(field):
    with pytest.raises(LoadCaseError, match="heel down"):
        LoadCase(heel_height_cm=10.0, alpha_deg=ALPHA, **{field: 0.2})
    with pytest.raises(LoadCaseError):
        LoadCase(heel_load=0.1, moment=0.2)


# ------------------------------------------------------------------------ errors
def test_unknown_solver_lists_installed(foot_params):
    with pytest.raises(SolverNotAvailableError) as info:
        footqp.solve(foot_params, paper_case(24), solver="no-such-solver")
    msg = str(info.value)
    assert "no-such-solver" in msg
    for name in available_solvers():
        assert name in msg
    assert isinstance(info.value, ValueError)


def test_missing_package_solver_is_not_available(foot_params):
    missing = [s for s in list_solvers() if not s.installed]
    if not missing:
        pytest.skip("every registered backend is installed")
    with pytest.raises(SolverNotAvailableError, match="not installed"):
        footqp.solve(foot_params, paper_case(24), solver=missing[0].name)


@pytest.mark.parametrize("given", ["one alpha", "per joint"])
def test_rigid_foot_is_indeterminate(given, foot_params):
    alpha = 0.0 if given == "one alpha" else dict.fromkeys(foot_params.joint_names, 0.0)
    case = LoadCase(alpha_deg=alpha, metatarsals="rigid")
    with pytest.raises(IndeterminateError, match="undetermined"):
        footqp.solve(foot_params, case)
    # flexible metatarsals with rigid joints are fine (case 1)
    footqp.solve(foot_params, LoadCase(alpha_deg=alpha, metatarsals="flexible"),
                 solver="active-set")


@pytest.mark.parametrize("beta", [float("nan"), float("inf"), "x"])
def test_bad_beta_is_a_load_case_error(beta):
    with pytest.raises(LoadCaseError, match="beta_deg"):
        LoadCase(beta_deg=beta, alpha_deg=1.0)


@pytest.mark.parametrize("solver", ["clarabel", "osqp"])
def test_unpolished_inaccurate_answer_is_refused(solver, foot_params):
    case = paper_case(24)
    with pytest.raises(SolverError, match="inaccurate answer"):
        footqp.solve(foot_params, case, solver=solver, accuracy="low", polish=False,
                     tolerance=1e-14)
    # with its default tolerance (10 x accuracy, at most 1e-3: the relative certificate)
    # the unpolished answer is either refused or returned within that tolerance
    try:
        sol = footqp.solve(foot_params, case, solver=solver, accuracy="low", polish=False)
    except SolverError as exc:
        assert "inaccurate answer" in str(exc) and "> 1e-03" in str(exc)
    else:
        assert sol.solver == solver and not sol.polished and sol.polish_change == 0.0
        assert sol.residuals.max <= 1e-3
        assert (sol.R >= 0).all() and (sol.T >= 0).all()
    # ... and polishing makes it exact
    exact = footqp.solve(foot_params, case, solver=solver, accuracy="low")
    ref = footqp.solve(foot_params, case, solver="active-set")
    assert _err(exact, ref) <= AGREE and exact.residuals.max <= KKT
    assert exact.polish_change > 0


def test_unpolished_near_degenerate_answer_is_rejected(foot_params):
    """Exact-kinematics case 26: head 5 lifts by a gap of only 1.7e-7, and Clarabel at
    accuracy 'high' leaves R5 ~ 1e-4.  The certificate's natural complementarity residual
    min(x, w) sees it (a product x * w would not): a clear error, not a silent number."""
    case = paper_case(26, kinematics="exact")
    with pytest.raises(SolverError, match="complementarity"):
        footqp.solve(foot_params, case, solver="clarabel", accuracy="high", polish=False,
                     tolerance=1e-9)
    # polished, the same backend is exact
    sol = footqp.solve(foot_params, case, solver="clarabel", accuracy="high")
    ref = footqp.solve(foot_params, case, solver="active-set")
    assert _err(sol, ref) <= AGREE and sol.residuals.max <= KKT


def test_backend_options_reach_osqp(foot_params):
    """``max_iter=1`` makes OSQP fail: the failure used to simulate one below."""
    qp = contact_qp(assemble(foot_params, paper_case(24)))
    res = footqp.solvers.solve_qp(qp, "osqp", max_iter=1)
    assert not res.success


@pytest.fixture
def failing_osqp(monkeypatch):
    """``footqp.solvers.solve_qp`` with OSQP stopped after one iteration; records calls."""
    original = footqp.solvers.solve_qp
    calls = []

    def patched(qp, solver="clarabel", **kw):
        calls.append(solver)
        if solver == "osqp":
            kw["max_iter"] = 1
        return original(qp, solver, **kw)

    monkeypatch.setattr(footqp.solvers, "solve_qp", patched)
    return calls


def test_failing_solver_without_fallback_raises(failing_osqp, foot_params):
    with pytest.raises(SolverError, match="maximum iterations"):
        footqp.solve(foot_params, paper_case(24), solver="osqp")
    assert failing_osqp == ["osqp"]


def test_fallback_after_failing_solver(failing_osqp, foot_params):
    sol = footqp.solve(foot_params, paper_case(24), solver="osqp", fallback=True)
    # the polished active-set method is footqp.solve's own compiled route (no backend)
    assert failing_osqp == ["osqp"]
    assert sol.solver == "active-set+polish"
    ref = footqp.solve(foot_params, paper_case(24), solver="lemke")
    assert _err(sol, ref) <= 1e-12
    failing_osqp.clear()
    sol = footqp.solve(foot_params, paper_case(24), solver="osqp", fallback=["lemke"])
    assert failing_osqp == ["osqp", "lemke"] and sol.solver == "lemke+polish"


def test_fallback_chain_exhausted(monkeypatch, foot_params):
    def broken(qp, solver="clarabel", **kw):
        return SolverResult(None, None, None, None, False, f"{solver} broken", solver)

    def no_point(qp, active, tolerance, failures=None, name="active-set"):
        failures.append(f"{name} broken")  # the compiled route and its general fallback
        return None

    monkeypatch.setattr(footqp.solvers, "solve_qp", broken)
    monkeypatch.setattr(importlib.import_module("footqp.contact"), "exact_point", no_point)
    with pytest.raises(SolverError) as info:
        footqp.solve(foot_params, paper_case(24), solver="osqp", fallback=True)
    msg = str(info.value)
    assert "osqp -> active-set -> lemke" in msg
    assert "osqp broken" in msg and "active-set broken" in msg and "lemke broken" in msg


def test_fallback_after_raising_solver(monkeypatch, foot_params):
    original = footqp.solvers.solve_qp

    def crash(qp, solver="clarabel", **kw):
        if solver == "clarabel":
            raise RuntimeError("backend crashed")
        return original(qp, solver, **kw)

    monkeypatch.setattr(footqp.solvers, "solve_qp", crash)
    sol = footqp.solve(foot_params, paper_case(24), solver="clarabel", fallback=True)
    assert sol.solver == "active-set+polish"


def test_wrong_backend_answer_is_refused(monkeypatch, foot_params):
    """A backend claiming success with a wrong point is caught (polish off)."""
    original = footqp.solvers.solve_qp

    def liar(qp, solver="clarabel", **kw):
        res = original(qp, solver, **kw)
        x = res.x.copy()
        x[0] += 1e-4
        return SolverResult(x, res.y, res.z, res.w, True, "solved", solver)

    monkeypatch.setattr(footqp.solvers, "solve_qp", liar)
    with pytest.raises(SolverError, match="inaccurate"):
        footqp.solve(foot_params, paper_case(24), solver="active-set", polish=False,
                     tolerance=1e-8)


def test_assembled_foot_or_parameters(foot_params):
    case = paper_case(24)
    foot = assemble(foot_params, case)
    a = footqp.solve(foot, solver="active-set")
    b = footqp.solve(foot_params, case, solver="active-set")
    assert _err(a, b) == 0.0
    with pytest.raises(ValueError):
        footqp.solve(foot_params, solver="active-set")
    with pytest.raises(ValueError):
        footqp.solve(foot, paper_case(23), solver="active-set")


# ----------------------------------------------------------------------- as_dict
def test_as_dict(reference):
    sol = reference[24, "paper"][0]
    d = sol.as_dict()
    keys = {"R", "T", "M", "R0", "gap", "slack", "active", "status", "solver", "residuals",
            "bilateral"}
    assert keys <= set(d), keys - set(d)
    assert d["R"] == sol.R.tolist() and d["T"] == sol.T.tolist()
    assert d["M"] == sol.M and d["R0"] == sol.R0
    assert d["active"]["lifted_heads"] == [5]
    assert d["residuals"]["primal"] == sol.residuals.primal
    assert d["bilateral"]["R"][4] < 0
    assert "bilateral" not in sol.as_dict(bilateral=False)
    back = json.loads(json.dumps(d))
    assert back["gap"] == sol.gap.tolist()
    text = sol.summary()
    assert "head 5 lifted" in text


# ---------------------------------------------------------------- LCP and N x = s
def _lcp_cases():
    cases = [paper_case(n) for n in CASE_NUMBERS]
    cases += [paper_case(n, kinematics="exact") for n in (19, 24, 26)]
    cases += [LoadCase(moment=M, alpha_deg=ALPHA) for M in (0.2, 0.58)]
    return cases


@pytest.mark.parametrize("case", _lcp_cases(), ids=lambda c: c.describe())
def test_lcp_solution_maps_back_to_qp(case, foot_params):
    foot = assemble(foot_params, case)
    qp = contact_qp(foot)
    lcp = qp.as_lcp()
    k = lcp.q.shape[0]
    assert k == qp.n + 2 * qp.m_eq + qp.m_in
    # monotone: z'Mz = xi'P xi
    rng = np.random.default_rng(0)
    for _ in range(3):
        z = rng.standard_normal(k)
        assert abs(z @ lcp.M @ z - z[: qp.n] @ qp.P @ z[: qp.n]) <= 1e-12
    res = lemke(lcp)
    assert res.success, res.status
    z = res.z
    wl = lcp.M @ z + lcp.q
    assert z.min() >= 0 and wl.min() >= -1e-12 and abs(z @ wl) <= 1e-12
    x, y, zi, w = lcp.to_qp_solution(qp, z)
    assert kkt_residuals(qp, x, y, zi, w).max <= KKT
    ref = footqp.solve(foot, solver="active-set")
    np.testing.assert_allclose(x, ref.x, rtol=0, atol=1e-10)
    np.testing.assert_allclose(w[:5], ref.gap, rtol=0, atol=1e-10)
    np.testing.assert_allclose(w[5:], ref.slack, rtol=0, atol=1e-10)


@pytest.mark.parametrize("kinematics", KINEMATICS)
def test_kkt_without_active_bounds_is_the_papers_system(kinematics, foot_params):
    for n in CASE_NUMBERS:
        foot = assemble(foot_params, paper_case(n, kinematics=kinematics))
        qp = contact_qp(foot)
        none = np.zeros(qp.n, dtype=bool)
        x, _, _, w = kkt_on_active_set(qp, none, np.zeros(qp.m_in, dtype=bool))
        assert np.all(w == 0)
        N, s = bilateral_system(foot)
        paper = np.linalg.solve(N, s)
        np.testing.assert_allclose(x, paper[:10], rtol=0, atol=1e-12, err_msg=f"case {n}")
        M = foot.arm @ x[:5] + foot.heel_arm * (foot.case.heel_load or 0.0)
        assert abs(M - paper[10]) <= 1e-12, f"case {n}"
        # the residual of N x = s at the QP point, too
        assert np.abs(N @ np.r_[x, M] - s).max() <= 1e-12, f"case {n}"
        bil = solve_bilateral(foot)
        np.testing.assert_allclose(np.r_[bil.R, bil.T, bil.M], paper, rtol=0, atol=1e-15)


def test_papers_system_refuses_a_prescribed_moment(foot_params):
    foot = assemble(foot_params, LoadCase(moment=0.3, alpha_deg=ALPHA))
    with pytest.raises(ValueError, match="prescribes"):
        bilateral_system(foot)
