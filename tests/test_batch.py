"""Batched solves (``footqp.solve_many``) and the fast path (``footqp.PreparedFoot``)
give the certified answers of one-at-a-time ``footqp.solve``."""

from __future__ import annotations

import numpy as np
import pytest

import footqp
from footqp.cases import CASE_NUMBERS, paper_case
from footqp.errors import IndeterminateError, InfeasibleLoadError, LoadCaseError
from footqp.testsets import population_testset

AGREE = 1e-12  # batched vs one at a time (both exact; rounding only)


def _one_at_a_time(params, cases):
    return [footqp.solve(params, c, solver="active-set") for c in cases]


def _compare(batch, singles):
    for i, s in enumerate(singles):
        assert np.abs(batch.R[i] - s.R).max() <= AGREE, i
        assert np.abs(batch.T[i] - s.T).max() <= AGREE, i
        assert np.abs(batch.gap[i] - s.gap).max() <= AGREE, i
        assert np.abs(batch.slack[i] - s.slack).max() <= AGREE, i
        assert abs(batch.M[i] - s.M) <= AGREE and abs(batch.R0[i] - s.R0) <= AGREE, i
    assert batch.residual.max() <= 1e-10


@pytest.mark.parametrize("kinematics", ["paper", "exact"])
@pytest.mark.parametrize("metatarsals,model", [("flexible", "printed"),
                                               ("flexible", "section"), ("rigid", "printed")])
def test_varying_foot_matches_single_solves(foot_params, kinematics, metatarsals, model):
    rng = np.random.default_rng(7)
    n = 60
    h = rng.choice([0.0, 2.0, 10.0, 12.0], n)
    beta = rng.uniform(-5, 5, n)
    alpha = 10 ** rng.uniform(-1, 2, n)
    batch = footqp.solve_many(foot_params, heel_height_cm=h, beta_deg=beta, alpha_deg=alpha,
                              kinematics=kinematics, metatarsals=metatarsals,
                              metatarsal_model=model, chunk_size=16)
    cases = [footqp.LoadCase(heel_height_cm=h[i], beta_deg=beta[i], alpha_deg=alpha[i],
                             kinematics=kinematics, metatarsals=metatarsals,
                             metatarsal_model=model) for i in range(n)]
    _compare(batch, _one_at_a_time(foot_params, cases))
    assert (batch.R == 0).any()  # some heads lift off in this sample: the bounds matter


def test_fixed_foot_heel_share_and_moment_match(foot_params):
    rng = np.random.default_rng(3)
    beta = rng.uniform(-5, 5, 80)
    share = rng.uniform(0, 0.9, 80)
    batch = footqp.solve_many(foot_params, beta_deg=beta, heel_load=share, alpha_deg=10.0)
    cases = [footqp.LoadCase(beta_deg=b, heel_load=r, alpha_deg=10.0)
             for b, r in zip(beta, share, strict=True)]
    _compare(batch, _one_at_a_time(foot_params, cases))
    moment = np.concatenate([rng.uniform(-0.1, 0.5, 76), [0.55, 0.56, 0.57, 0.585]])
    batch = footqp.solve_many(foot_params, beta_deg=beta, moment=moment, alpha_deg=10.0)
    cases = [footqp.LoadCase(beta_deg=b, moment=m, alpha_deg=10.0)
             for b, m in zip(beta, moment, strict=True)]
    singles = _one_at_a_time(foot_params, cases)
    _compare(batch, singles)
    for i, s in enumerate(singles):
        assert abs(batch.heel_gap[i] - s.heel_gap) <= AGREE
    assert (batch.R0 == 0).any() and (batch.R0 > 0).any()  # heel loaded and unloaded


def test_per_joint_alpha_matches(foot_params):
    rng = np.random.default_rng(5)
    names = foot_params.joint_names
    ja = 10 ** rng.uniform(-1, 2, (40, len(names)))
    h = rng.uniform(0, 12, 40)
    batch = footqp.solve_many(foot_params, heel_height_cm=h, joint_alpha_deg=ja)
    cases = [footqp.LoadCase(heel_height_cm=h[i], alpha_deg=dict(zip(names, ja[i],
                                                                     strict=True)))
             for i in range(40)]
    _compare(batch, _one_at_a_time(foot_params, cases))


def test_population_feet_match(foot_params):
    """Perturbed feet and degenerate cases of ``footqp.testsets``, one batch per problem."""
    for item in population_testset(40, seed=1).problems:
        c = item.case
        kw = {"heel_height_cm": [c.heel_height_cm], "beta_deg": [c.beta_deg],
              "metatarsals": c.metatarsals, "kinematics": c.kinematics,
              "metatarsal_model": c.metatarsal_model}
        if isinstance(c.alpha_deg, dict):
            kw["joint_alpha_deg"] = [[c.alpha_deg[n] for n in item.params.joint_names]]
        else:
            kw["alpha_deg"] = [c.alpha_deg]
        if c.heel_down and c.heel_load is not None:
            kw["heel_load"] = [c.heel_load]
        batch = footqp.solve_many(item.params, **kw)
        assert np.abs(np.concatenate([batch.R[0], batch.T[0]]) - item.x).max() <= AGREE, (
            item.name)


def test_chunking_does_not_change_answers(foot_params):
    rng = np.random.default_rng(11)
    kw = {"heel_height_cm": rng.uniform(0, 12, 100), "beta_deg": rng.uniform(-5, 5, 100),
          "alpha_deg": 10 ** rng.uniform(-1, 2, 100)}
    a = footqp.solve_many(foot_params, chunk_size=7, **kw)
    b = footqp.solve_many(foot_params, chunk_size=4096, **kw)
    assert np.abs(a.R - b.R).max() <= AGREE and np.abs(a.T - b.T).max() <= AGREE
    chunks = list(footqp.iter_solve_many(foot_params, chunk_size=30, **kw))
    assert [len(c) for c in chunks] == [30, 30, 30, 10]


@pytest.mark.parametrize(
    ("kw", "error", "needle"),
    [
        ({"heel_load": [0.1, 1.5, 0.2]}, LoadCaseError, "row 1"),
        ({"heel_height_cm": [0.0, 0.0, 5.0], "heel_load": [0.1, 0.1, 0.1]}, LoadCaseError,
         "row 2"),
        ({"beta_deg": [0.0, np.nan, 0.0]}, LoadCaseError, "row 1"),
        ({"moment": [0.3, 0.3, 5.0]}, InfeasibleLoadError, "row 2"),
        ({"alpha_deg": [1.0, -1.0, 1.0]}, LoadCaseError, "row 1"),
    ],
)
def test_bad_rows_are_named(foot_params, kw, error, needle):
    kw = {"alpha_deg": 1.0, **kw}
    with pytest.raises(error, match=needle):
        footqp.solve_many(foot_params, **kw)


def test_rigid_foot_row_is_indeterminate(foot_params):
    with pytest.raises(IndeterminateError, match="row 1"):
        footqp.solve_many(foot_params, alpha_deg=[1.0, 0.0], metatarsals="rigid")


@pytest.mark.parametrize("number", CASE_NUMBERS)
def test_prepared_foot_matches_solve(foot_params, number):
    for kinematics in ("paper", "exact"):
        foot = footqp.assemble(foot_params, paper_case(number, kinematics=kinematics))
        ref = footqp.solve(foot, solver="active-set")
        fast = footqp.PreparedFoot(foot)
        x, res = fast.solve_arrays()
        assert np.abs(x - ref.x).max() <= AGREE and res <= 1e-10
        # its inlined certificate is the general one
        sol_full = fast.solve()
        assert abs(res - sol_full.residuals.max) <= 1e-15
        sol = sol_full
        assert sol.lifted_heads == ref.lifted_heads and sol.slack_bands == ref.slack_bands
        assert np.abs(sol.gap - ref.gap).max() <= AGREE


def test_prepared_foot_warm_starts_across_beta(foot_params):
    """A beta sweep through one PreparedFoot: every answer exact, the active set carried."""
    foot = footqp.assemble(foot_params, paper_case(24))
    fast = footqp.PreparedFoot(foot)
    qp = foot.contact_problem
    z = foot_params.head_z_cm / foot_params.foot_length_cm
    for beta in np.linspace(-5, 5, 41):
        q = np.array(qp.q)
        q[:5] = -z * np.tan(np.deg2rad(beta))
        x, res = fast.solve_arrays(q=q)
        ref = footqp.solve(foot_params, paper_case(24).replace(beta_deg=float(beta)),
                           solver="active-set")
        assert np.abs(x - ref.x).max() <= AGREE and res <= 1e-10
