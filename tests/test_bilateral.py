"""The paper's bilateral method (eq. 21) and load-case input checks.

Table 1 within its printed rounding, equilibrium, the aponeurosis law,
coplanarity, the paper's remarks on invalid signs, and the equivalence of
``N x = s`` with the contact QP's KKT system when no bound is active.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from footqp.assembly import assemble, ray_angles
from footqp.cases import CASE_NUMBERS, paper_case, paper_cases, published_table1
from footqp.errors import IndeterminateError, InfeasibleLoadError, LoadCaseError
from footqp.formulation import bilateral_system, contact_qp, solve_bilateral
from footqp.loadcase import LoadCase

HEEL_DOWN = [n for n in CASE_NUMBERS if paper_case(n).heel_down]
HEEL_UP = [n for n in CASE_NUMBERS if not paper_case(n).heel_down]
KINEMATICS = ["paper", "exact"]
MODELS = ["printed", "section"]


def _solve(params, case):
    foot = assemble(params, case)
    return foot, solve_bilateral(foot)


def _independent_arms(params, h):
    """theta_j from sin(theta) = h / (x_0j - x_R), d_j = x_0j cos - y_v sin, / L."""
    L = params.foot_length_cm
    x0, xr, yv = np.asarray(params.head_x_cm), params.heel_x_cm, params.talus_load_y_cm
    theta = np.arcsin(h / (x0 - xr))
    return theta, (x0 * np.cos(theta) - yv * np.sin(theta)) / L, xr / L


def test_case_split():
    assert len(CASE_NUMBERS) == 28 and len(HEEL_DOWN) == 14 and len(HEEL_UP) == 14
    assert all(paper_case(n).heel_height_cm == 10.0 for n in HEEL_UP)


def test_defaults_are_the_papers():
    c = LoadCase()
    assert c.kinematics == "paper" and c.metatarsal_model == "printed"
    assert c.metatarsals == "flexible" and c.heel_load == 0.0 and c.heel_down
    c24 = paper_case(24)
    assert (c24.heel_height_cm, c24.metatarsals, c24.alpha_deg, c24.beta_deg) == (
        10.0, "rigid", 10.0, -2.0)
    assert c24.kinematics == "paper" and c24.metatarsal_model == "printed"


# -------------------------------------------------------------------- Table 1
@pytest.mark.parametrize("number", CASE_NUMBERS)
def test_table1(foot_params, number):
    """Every T_j and M of Table 1 within 1e-3 (3 printed decimals; OCR: docs/model.md §7.4)."""
    _, sol = _solve(foot_params, paper_case(number))
    printed = published_table1()[number - 1]
    got = np.append(sol.T, sol.M)
    np.testing.assert_allclose(got, printed, rtol=0, atol=1e-3,
                               err_msg=f"case {number}: T1..T5, M vs Table 1, tol 1e-3")


def test_paper_cases_carry_table(foot_params):
    cases = paper_cases()
    assert [c.number for c in cases] == list(CASE_NUMBERS)
    assert cases[0].published_T == (-0.007, -0.008, -0.007, -0.007, -0.006)
    assert cases[0].published_M == 0.528
    assert cases[22].published_T[1] == 0.411 and cases[5].published_T[1] == 0.381
    with pytest.raises(ValueError):
        paper_case(29)


# ----------------------------------------------------------------- kinematics
@pytest.mark.parametrize("number", CASE_NUMBERS)
def test_exact_vs_paper_kinematics(foot_params, number):
    _, a = _solve(foot_params, paper_case(number, kinematics="paper"))
    _, b = _solve(foot_params, paper_case(number, kinematics="exact"))
    diff = np.abs(np.concatenate([a.R - b.R, a.T - b.T, [a.M - b.M]])).max()
    if number in HEEL_DOWN:
        assert diff <= 1e-14, f"case {number}: heel down, kinematics must agree (1e-14)"
    else:
        assert diff > 0.01, f"case {number}: heel up, the sin(theta) terms matter (> 0.01)"


@pytest.mark.parametrize("h", [0.0, 2.5, 10.0, 14.0])
def test_ray_angles_and_arms(foot_params, h):
    theta, arm, heel_arm = _independent_arms(foot_params, h)
    np.testing.assert_allclose(ray_angles(foot_params, h), theta, rtol=1e-15, atol=0)
    foot = assemble(foot_params, LoadCase(heel_height_cm=h, alpha_deg=1.0))
    np.testing.assert_allclose(foot.arm, arm, rtol=1e-14)  # tol 1e-14 relative
    assert foot.heel_arm == pytest.approx(heel_arm, rel=1e-15)
    # aponeurosis k_j = E_p A_p L / (W l_pj), l_pj = x_0j - x_R (eq. 29), tol 1e-14
    L, W = foot_params.foot_length_cm, foot_params.total_load_N
    lp = np.asarray(foot_params.head_x_cm) - foot_params.heel_x_cm
    k = 2.5e4 * 0.1 * L / (W * lp)
    np.testing.assert_allclose(foot.stiffness, k, rtol=1e-14)
    np.testing.assert_allclose(foot.windlass, k * np.array([2.0, 1.7, 1.5, 1.3, 1.3]) / L,
                               rtol=1e-14)


def test_tan_heel_rule(foot_params):
    p = foot_params.replace(heel_angle_rule="tan")
    span = np.asarray(p.head_x_cm) - p.heel_x_cm
    np.testing.assert_allclose(ray_angles(p, 10.0), np.arctan(10.0 / span), rtol=1e-15)
    assert np.all(ray_angles(p, 10.0) < ray_angles(foot_params, 10.0))


# ---------------------------------------------------------- solution checks
def _all_options():
    return [(n, k, m) for n in CASE_NUMBERS for k in KINEMATICS for m in MODELS]


@pytest.fixture(scope="module")
def solutions(foot_params):
    out = {}
    for n, k, m in _all_options():
        case = paper_case(n, kinematics=k, metatarsal_model=m)
        out[n, k, m] = _solve(foot_params, case)
    for r in (0.25, 0.6):  # a heel share, beyond the paper
        for n in (1, 3, 10, 27):
            case = paper_case(n).replace(heel_load=r)
            out[n, f"heel{r}", "printed"] = _solve(foot_params, case)
    return out


def test_equilibrium(foot_params, solutions):
    """Eq. (1) sum R + R0 = 1 and eq. (2) sum d R + x_R R0 = M, to 1e-12."""
    for key, (foot, sol) in solutions.items():
        _, arm, heel_arm = _independent_arms(foot_params, foot.case.heel_height_cm)
        r0 = foot.case.heel_load or 0.0
        assert sol.R0 == r0
        assert abs(sol.R.sum() + sol.R0 - 1.0) <= 1e-12, key
        assert abs(arm @ sol.R + heel_arm * sol.R0 - sol.M) <= 1e-12, key


def test_aponeurosis_law(solutions):
    """Eq. (4): T_j = k_j u_j + v_j theta_j, u from the compliance (eqs. 13-14), to 1e-12."""
    for key, (foot, sol) in solutions.items():
        u, _, _ = foot.head_displacements(sol.R, sol.T)
        resid = sol.T - (foot.stiffness * u + foot.windlass * foot.theta)
        assert np.abs(resid).max() <= 1e-12, key


def test_coplanarity(solutions):
    """Eq. (3): w_j - Delta_j equal for all heads, to 1e-12."""
    for key, (foot, sol) in solutions.items():
        _, _, w = foot.head_displacements(sol.R, sol.T)
        gap = w - foot.delta
        assert np.ptp(gap) <= 1e-12, (key, gap)


def test_head_displacements_by_hand(foot_params, solutions):
    """u = A V + B U, v = C V + D U with V = R cos, U = T (+ R sin exact); w per kinematics."""
    for kin in KINEMATICS:
        foot, sol = solutions[20, kin, "printed"]
        c, th = foot.compliance, foot.theta
        V = sol.R * np.cos(th)
        U = sol.T + (sol.R * np.sin(th) if kin == "exact" else 0.0)
        u, v = c.A @ V + c.B @ U, c.C @ V + c.D @ U
        w = v * np.cos(th) - (u * np.sin(th) if kin == "exact" else 0.0)
        for got, want in zip(foot.head_displacements(sol.R, sol.T), (u, v, w), strict=True):
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-15)


def test_delta(foot_params):
    foot = assemble(foot_params, paper_case(12))  # beta = 2 deg
    z = np.array([0.0, 2.60, 4.32, 5.76, 6.92]) / 24.9
    np.testing.assert_allclose(foot.delta, z * math.tan(math.radians(2.0)), rtol=1e-15)


def test_invalid_signs_the_paper_mentions(solutions):
    _, s24 = solutions[24, "paper", "printed"]
    assert s24.R[4] < 0, "case 24: R5 < 0 (p. 998)"
    assert not s24.valid
    for n in (1, 3):
        _, s = solutions[n, "paper", "printed"]
        assert np.any(s.T < 0), f"case {n}: some T_j < 0"
        assert not s.valid
    _, s20 = solutions[20, "paper", "printed"]
    assert s20.valid


def test_bilateral_residual(solutions):
    for key, (foot, sol) in solutions.items():
        N, s = bilateral_system(foot)
        x = np.concatenate([sol.R, sol.T, [sol.M]])
        assert np.abs(N @ x - s).max() <= 1e-13, key


# ------------------------------------------------------------- QP's KKT = N x = s
@pytest.mark.parametrize("kinematics", KINEMATICS)
@pytest.mark.parametrize("number", CASE_NUMBERS)
def test_kkt_equals_bilateral(foot_params, number, kinematics):
    foot = assemble(foot_params, paper_case(number, kinematics=kinematics))
    qp = contact_qp(foot)
    n = qp.n
    kkt = np.block([[qp.P, qp.A.T], [qp.A, np.zeros((qp.m_eq, qp.m_eq))]])
    sol = np.linalg.solve(kkt, np.concatenate([-qp.q, qp.b]))
    f = sol[:n]
    bil = solve_bilateral(foot)
    # same forces, tol 1e-12 absolute (forces are O(1) in units of W)
    np.testing.assert_allclose(f, np.concatenate([bil.R, bil.T]), rtol=0, atol=1e-12)
    # and the KKT point satisfies N x = s with M from eq. (2), tol 1e-12
    N, s = bilateral_system(foot)
    M = foot.arm @ f[:5] + foot.heel_arm * (foot.case.heel_load or 0.0)
    assert np.abs(N @ np.append(f, M) - s).max() <= 1e-12
    # the QP data is the documented one
    np.testing.assert_array_equal(qp.A, [[1] * 5 + [0] * 5])
    assert qp.b.tolist() == [1.0] and qp.m_in == 0 and np.all(qp.lb == 0)
    np.testing.assert_allclose(qp.P, qp.P.T, rtol=0, atol=0)


# ------------------------------------------------------------ prescribed moment
@pytest.mark.parametrize("moment", [0.1, 0.3, 0.45, 0.53])
@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("number", [1, 3, 7, 10, 15, 27])
def test_moment_prescribed_model(foot_params, number, model, moment):
    """What the moment mode does (formulation docstring): heel on the floor, the floor
    rotates about it.  Equilibrium to 1e-12 with the prescribed M; eq. (4) to 1e-12;
    w_j - Delta_j = phi (d_j - x_R) for one phi, to 1e-12."""
    case = paper_case(number, metatarsal_model=model).replace(heel_load=None, moment=moment)
    assert case.heel_load is None and case.prescribes_moment
    foot, sol = _solve(foot_params, case)
    _, arm, heel_arm = _independent_arms(foot_params, 0.0)
    assert sol.M == moment
    assert abs(sol.R.sum() + sol.R0 - 1.0) <= 1e-12
    assert abs(arm @ sol.R + heel_arm * sol.R0 - moment) <= 1e-12
    u, _, w = foot.head_displacements(sol.R, sol.T)
    assert np.abs(sol.T - foot.stiffness * u - foot.pretension).max() <= 1e-12
    phi = (w - foot.delta) / (arm - heel_arm)
    assert np.ptp(phi) <= 1e-12
    # a smaller moment moves load to the heel
    _, less = _solve(foot_params, case.replace(moment=moment - 0.05))
    assert less.R0 > sol.R0
    with pytest.raises(ValueError):
        bilateral_system(foot)  # the paper's system prescribes the heel share


# ------------------------------------------------------- contact QP exceptions
def test_rigid_rigid_is_indeterminate(foot_params):
    foot = assemble(foot_params, LoadCase(metatarsals="rigid", alpha_deg=0.0))
    with pytest.raises(IndeterminateError):
        contact_qp(foot)
    foot_up = assemble(foot_params, LoadCase(heel_height_cm=5.0, metatarsals="rigid",
                                             alpha_deg=0.0))
    with pytest.raises(IndeterminateError):
        contact_qp(foot_up)


def test_partly_rigid_is_indeterminate(foot_params):
    """Rigid bones and only ray 1's base joint flexible: rays 2-5 are undetermined."""
    alphas = dict.fromkeys(foot_params.joint_names, 0.0)
    alphas["metatarsal_base_1"] = 1.0
    foot = assemble(foot_params, LoadCase(metatarsals="rigid", alpha_deg=alphas))
    with pytest.raises(IndeterminateError):
        contact_qp(foot)


@pytest.mark.parametrize("where", ["below", "above"])
def test_unbalanceable_moment(foot_params, where):
    _, arm, heel_arm = _independent_arms(foot_params, 0.0)
    # balanceable: x_R < M <= max d_j (heel and heads on the floor)
    moment = heel_arm - 0.01 if where == "below" else arm.max() + 0.01
    foot = assemble(foot_params, LoadCase(moment=moment, alpha_deg=1.0))
    with pytest.raises(InfeasibleLoadError):
        contact_qp(foot)
    with pytest.raises(InfeasibleLoadError):
        solve_bilateral(foot)
    edge = assemble(foot_params, LoadCase(moment=heel_arm, alpha_deg=1.0))
    with pytest.raises(InfeasibleLoadError):
        contact_qp(edge)  # all on the heel: R0 = 1 is excluded


# -------------------------------------------------------------- LoadCase input
def _lc_error(field, **kw) -> LoadCaseError:
    with pytest.raises(LoadCaseError) as info:
        LoadCase(**kw)
    assert field in info.value.field, (info.value.field, field)
    assert field in str(info.value)
    return info.value


@pytest.mark.parametrize("r", [-0.1, 1.0, 1.5, -1e-300])
def test_heel_load_out_of_range(r):
    _lc_error("heel_load", heel_load=r)


def test_heel_load_range_edges():
    assert LoadCase(heel_load=0.0).heel_load == 0.0
    assert LoadCase(heel_load=0.999).heel_load == 0.999


def test_heel_load_or_moment_with_heel_raised():
    _lc_error("heel_load", heel_height_cm=5.0, heel_load=0.2)
    _lc_error("moment", heel_height_cm=5.0, moment=0.3)
    assert LoadCase(heel_height_cm=5.0).heel_load is None


def test_heel_load_and_moment():
    _lc_error("moment", heel_load=0.2, moment=0.3)


_NUMBERS = ["heel_height_cm", "heel_load", "moment", "beta_deg", "alpha_deg"]


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("name", _NUMBERS)
def test_non_finite_numbers(name, bad):
    _lc_error(name, **{name: bad})


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_non_finite_alpha_containers(foot_params, bad):
    _lc_error("alpha_deg", alpha_deg=[1.0] * 9 + [bad])
    _lc_error("alpha_deg", alpha_deg={"talonavicular": bad})


@pytest.mark.parametrize("name", ["heel_height_cm", "beta_deg", "moment", "heel_load"])
def test_not_a_number(name):
    _lc_error(name, **{name: "ten"})


def test_negative_heel_height():
    _lc_error("heel_height_cm", heel_height_cm=-0.5)


@pytest.mark.parametrize("beta", [45.0, -45.0, 90.0])
def test_beta_out_of_range(beta):
    _lc_error("beta_deg", beta_deg=beta)


@pytest.mark.parametrize(
    "name, value",
    [("metatarsals", "bendy"), ("metatarsals", "Rigid"), ("kinematics", "approx"),
     ("kinematics", None), ("metatarsal_model", "beam"), ("metatarsal_model", "")],
)
def test_bad_enum_strings(name, value):
    _lc_error(name, **{name: value})


@pytest.mark.parametrize("alpha", [-1.0, [1.0] * 9 + [-0.1], {"talonavicular": -2.0}],
                         ids=str)
def test_negative_alpha(alpha):
    _lc_error("alpha_deg", alpha_deg=alpha)


@pytest.mark.parametrize("h", [11.80 + 3.18, 15.0, 30.0])
def test_heel_height_above_heel_to_head(foot_params, h):
    """sin(theta) = h / (x_0j - x_R) needs h < min(x_0j - x_R) = 14.98 cm; raised at assemble."""
    case = LoadCase(heel_height_cm=h, alpha_deg=1.0)  # the load case alone is fine
    with pytest.raises(LoadCaseError) as info:
        assemble(foot_params, case)
    assert info.value.field == "heel_height_cm" and "heel_height_cm" in str(info.value)
    assemble(foot_params, case.replace(heel_height_cm=14.9))  # just below: fine


def test_unknown_joint_in_alpha_mapping(foot_params):
    case = LoadCase(alpha_deg={"subtalar": 1.0})
    with pytest.raises(LoadCaseError) as info:
        assemble(foot_params, case)
    assert "alpha_deg" in str(info.value) and "subtalar" in str(info.value)


def test_alpha_missing(foot_params):
    with pytest.raises(LoadCaseError, match="alpha_deg"):
        assemble(foot_params, LoadCase())  # no alpha and no joint_alpha_deg_per_WL
    with pytest.raises(LoadCaseError, match="alpha_deg"):
        assemble(foot_params, LoadCase(alpha_deg=[1.0, 2.0]))  # wrong count


def test_assemble_type_checks(foot_params):
    with pytest.raises(TypeError):
        assemble(foot_params.to_dict(), LoadCase(alpha_deg=1.0))
    with pytest.raises(TypeError):
        assemble(foot_params, {"alpha_deg": 1.0})


def test_loadcase_errors_are_value_errors():
    with pytest.raises(ValueError):
        LoadCase(heel_height_cm=-1.0)
