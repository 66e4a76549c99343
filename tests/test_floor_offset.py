"""Supports under the heads (LoadCase.floor_offset_cm): physics, paths agree, bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest

import footqp
from footqp.cases import paper_case
from footqp.cli import main
from footqp.errors import LoadCaseError
from footqp.formulation import solve_bilateral

PARAMS = footqp.load_parameters()
PAD1 = (0.2, 0.0, 0.0, 0.0, 0.0)


def _many(case, offsets):
    return footqp.solve_many(
        PARAMS, heel_height_cm=case.heel_height_cm, beta_deg=case.beta_deg,
        alpha_deg=case.alpha_deg, heel_load=case.heel_load, moment=case.moment,
        floor_offset_cm=offsets, metatarsals=case.metatarsals, kinematics=case.kinematics,
        metatarsal_model=case.metatarsal_model,
    )


def test_uniform_offset_changes_nothing_with_heel_share():
    """The floor rises to meet the heads: a uniform shift of q's R part is absorbed by
    the floor height (the multiplier of sum R = 1 - R0), so R and T do not move and
    the floor height moves by exactly the shift."""
    from dataclasses import replace

    for n in (1, 7, 24):
        case = paper_case(n).replace(floor_offset_cm=(0.0, 0.1, 0.3, 0.05, 0.2))
        foot = footqp.assemble(PARAMS, case)
        fast = footqp.PreparedFoot(foot)
        x0, _ = fast.solve_arrays()
        c = 0.25 / PARAMS.foot_length_cm
        q = fast.qp.q.copy()
        q[:5] -= c  # every support 0.25 cm higher
        x1, _ = fast.solve_arrays(q=q)
        np.testing.assert_allclose(x1, x0, rtol=0, atol=1e-13)
        r0 = footqp.solve_qp(fast.qp, "active-set")
        r1 = footqp.solve_qp(replace(fast.qp, q=q), "active-set")
        np.testing.assert_allclose(-r1.y[0], -r0.y[0] - c, rtol=0, atol=1e-13)
    # the same statement on the load case itself is refused, with the reason
    with pytest.raises(LoadCaseError, match="support under every head"):
        paper_case(1).replace(floor_offset_cm=(0.25,) * 5)


def test_only_differences_of_supports_matter():
    """Raising heads 1..4 by c (head 5 at 0) equals lowering head 5 by c: the solution
    depends only on differences of the supports when the heel share is prescribed."""
    base = paper_case(7)
    up = footqp.solve(PARAMS, base.replace(floor_offset_cm=(0.1, 0.1, 0.1, 0.1, 0.0)))
    fast = footqp.PreparedFoot(footqp.assemble(PARAMS, base))
    q = fast.qp.q.copy()
    q[4] += 0.1 / PARAMS.foot_length_cm  # head 5's floor 0.1 cm lower
    x, _ = fast.solve_arrays(q=q)
    np.testing.assert_allclose(x, up.x, rtol=0, atol=1e-10)


@pytest.mark.parametrize("n", [1, 7, 13, 24])
def test_raised_support_under_head1_loads_head1_more(n):
    case = paper_case(n)
    before = footqp.solve(PARAMS, case)
    after = footqp.solve(PARAMS, case.replace(floor_offset_cm=PAD1))
    assert after.R[0] > before.R[0] + 1e-3
    assert after.R.sum() == pytest.approx(before.R.sum(), abs=1e-12)  # same load


def test_raised_support_with_moment_prescribed():
    case = footqp.LoadCase(moment=0.3, alpha_deg=1.0)
    before = footqp.solve(PARAMS, case)
    after = footqp.solve(PARAMS, case.replace(floor_offset_cm=(0.0, 0.0, 0.1, 0.0, 0.0)))
    assert after.R[2] > before.R[2]
    assert after.equilibrium_residual() < 1e-12


@pytest.mark.parametrize("mode", ["share", "moment", "heel_up"])
def test_single_batch_prepared_agree(mode):
    rng = np.random.default_rng(3)
    offsets = rng.uniform(0.0, 0.5, (6, 5))
    offsets[np.arange(6), rng.integers(0, 5, 6)] = 0.0
    kw = {"share": {"heel_load": 0.3}, "moment": {"moment": 0.25},
          "heel_up": {"heel_height_cm": 6.0}}[mode]
    case = footqp.LoadCase(alpha_deg=1.5, beta_deg=3.0, **kw)
    batch = _many(case, offsets)
    fast = footqp.PreparedFoot(footqp.assemble(PARAMS, case))
    for i, s in enumerate(offsets):
        c = case.replace(floor_offset_cm=tuple(s))
        one = footqp.solve(PARAMS, c, solver="active-set")
        xf, _ = fast.solve_arrays(q=fast.linear_term(floor_offset_cm=tuple(s)))
        np.testing.assert_allclose(batch.R[i], one.R, rtol=0, atol=1e-12)
        np.testing.assert_allclose(batch.T[i], one.T, rtol=0, atol=1e-12)
        np.testing.assert_allclose(xf, one.x, rtol=0, atol=1e-12)
        assert batch.M[i] == pytest.approx(one.M, abs=1e-12)
    # one (5,) row broadcast to every case
    b1 = footqp.solve_many(PARAMS, beta_deg=[0.0, 2.0], heel_load=0.2, alpha_deg=1.0,
                           floor_offset_cm=PAD1)
    s1 = footqp.solve(PARAMS, footqp.LoadCase(beta_deg=2.0, heel_load=0.2, alpha_deg=1.0,
                                              floor_offset_cm=PAD1), solver="active-set")
    np.testing.assert_allclose(b1.R[1], s1.R, rtol=0, atol=1e-12)


@pytest.mark.parametrize("n", [10, 20])
def test_bilateral_equals_qp_when_no_bound_active(n):
    case = paper_case(n).replace(floor_offset_cm=(0.0, 0.02, 0.0, 0.01, 0.0))
    sol = footqp.solve(PARAMS, case)
    assert not sol.lifted_heads and not sol.slack_bands
    bil = solve_bilateral(sol.foot)
    np.testing.assert_allclose(bil.R, sol.R, rtol=0, atol=1e-10)
    np.testing.assert_allclose(bil.T, sol.T, rtol=0, atol=1e-10)
    # and the support does change the bilateral answer (eq. 21 uses Delta)
    assert np.abs(bil.R - solve_bilateral(footqp.assemble(PARAMS, paper_case(n))).R).max() > 1e-4


def test_delta_includes_supports():
    case = footqp.LoadCase(beta_deg=4.0, alpha_deg=1.0, floor_offset_cm=(0.0, 0.3, 0.0, 0.0, 0.1))
    foot = footqp.assemble(PARAMS, case)
    L = PARAMS.foot_length_cm
    expected = PARAMS.head_z_cm / L * np.tan(np.deg2rad(4.0)) + np.array(case.floor_offset_cm) / L
    np.testing.assert_allclose(foot.delta, expected, rtol=1e-15)
    assert "supports (0, 0.3, 0, 0, 0.1) cm" in case.describe()
    assert "supports" not in paper_case(1).describe()
    assert hash(case) != hash(case.replace(floor_offset_cm=(0.0,) * 5))


@pytest.mark.parametrize(
    "value, match",
    [
        ((0.1, 0.0, 0.0, 0.0), "needs 5 values"),
        ((float("nan"),) * 4, "needs 5 values, one per head, got 4"),  # the count first
        (list(range(10_000)), "'10000 values': needs 5 values"),
        ((float("nan"), 0.0, 0.0, 0.0, 0.0), r"floor_offset_cm\[1\].*finite"),
        ((0.0, -0.1, 0.0, 0.0, 0.0), "head 2.*>= 0"),
        ((0.1, 0.1, 0.2, 0.1, 0.3), "support under every head"),
        (0.1, "five numbers"),
        ("0,0,0,0,0", "five numbers"),
    ],
)
def test_bad_offsets(value, match):
    with pytest.raises(LoadCaseError, match=match):
        footqp.LoadCase(floor_offset_cm=value)


def test_bad_offsets_in_batch_name_the_row():
    rows = np.zeros((3, 5))
    rows[2] = [0.1, 0.2, 0.1, 0.1, 0.1]
    with pytest.raises(LoadCaseError, match="row 2: a support under every head"):
        footqp.solve_many(PARAMS, beta_deg=[0, 1, 2], alpha_deg=1.0, floor_offset_cm=rows)
    rows[2] = [np.nan, 0, 0, 0, 0]
    with pytest.raises(LoadCaseError, match="row 2: must be finite"):
        footqp.solve_many(PARAMS, beta_deg=[0, 1, 2], alpha_deg=1.0, floor_offset_cm=rows)
    with pytest.raises(LoadCaseError, match="same length"):
        footqp.solve_many(PARAMS, beta_deg=[0, 1], alpha_deg=1.0, floor_offset_cm=rows)
    with pytest.raises(LoadCaseError, match=r"\(5,\) or \(N, 5\)"):
        footqp.solve_many(PARAMS, alpha_deg=1.0, floor_offset_cm=np.zeros((3, 4)))


def test_cli_floor_offset(capsys):
    assert main(["solve", "--case", "1", "--floor-offset-cm", "0.2,0,0,0,0", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    ref = footqp.solve(PARAMS, paper_case(1).replace(floor_offset_cm=PAD1))
    np.testing.assert_allclose(out["R"], ref.R, rtol=0, atol=1e-12)
    assert main(["solve", "--case", "1", "--floor-offset-cm", "0.2,0.1,0.1,0.1,0.1"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("footqp: error:") and "floor_offset_cm" in err


def test_support_out_of_the_foot_reach():
    """A support as high as a ray's heel-to-head distance cannot be reached by its head
    (the heel height's bound): refused on every path, naming the head (and the row)."""
    span = np.asarray(PARAMS.head_x_cm) - PARAMS.heel_x_cm
    high = (0.0, 0.0, float(span[2]), 0.0, 0.0)
    case = footqp.LoadCase(alpha_deg=1.0, floor_offset_cm=high)  # PARAMS-free: accepted
    with pytest.raises(LoadCaseError, match="head 3: a support at least as high"):
        footqp.solve(PARAMS, case)
    rows = np.zeros((3, 5))
    rows[1, 4] = 1e300
    with pytest.raises(LoadCaseError, match="row 1: head 5"):
        footqp.solve_many(PARAMS, beta_deg=[0, 1, 2], alpha_deg=1.0, floor_offset_cm=rows)
    fast = footqp.PreparedFoot(footqp.assemble(PARAMS, footqp.LoadCase(alpha_deg=1.0)))
    with pytest.raises(LoadCaseError, match="head 3"):
        fast.linear_term(floor_offset_cm=high)
    below = (0.0, 0.0, float(span[2]) * 0.999, 0.0, 0.0)  # just within reach: solved
    assert footqp.solve(PARAMS, case.replace(floor_offset_cm=below)).R[2] == pytest.approx(1.0)


def test_cli_support_out_of_reach(capsys):
    assert main(["solve", "--alpha-deg", "1", "--floor-offset-cm", "0,0,1e300,0,0"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("footqp: error:") and err.count("\n") == 1 and "head 3" in err


def test_sweep_support_out_of_reach_names_its_column(capsys, tmp_path):
    out = tmp_path / "o.csv"
    code = main(["sweep", "--floor-offset3-cm", "0,20", "--floor-offset5-cm", "0",
                 "--alpha-deg", "1", "--out", str(out), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("footqp: error:"), err
    assert "'floor_offset3_cm' = 20" in err and "data row 2" in err and not out.exists()


@pytest.mark.parametrize("kwargs, field", [
    ({"floor_offset_cm": ["0.1", "0", "0", "0", "0"]}, "floor_offset_cm"),
    ({"floor_offset_cm": [True, False, False, False, False]}, "floor_offset_cm"),
    ({"floor_offset_cm": np.array([[0.1, 0, 0, 0, 0], [0, 0, True, 0, 0]], dtype=object)},
     "floor_offset_cm"),
    ({"beta_deg": ["5"]}, "beta_deg"),
    ({"beta_deg": [True, False]}, "beta_deg"),
    ({"joint_alpha_deg": [True] * 10, "alpha_deg": None}, "joint_alpha_deg"),
])
def test_batch_refuses_booleans_and_strings(kwargs, field):
    """As LoadCase does: solve_many took '0.1' and True as numbers (True = 1 cm pad)."""
    kw = {"alpha_deg": 1.0, **kwargs}
    with pytest.raises(LoadCaseError, match=f"'{field}'.*not booleans or strings"):
        footqp.solve_many(PARAMS, **kw)
