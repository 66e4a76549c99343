"""The new-case path of footqp.solve (issue 9, target 1): its shortcuts change nothing.

* the active-set backend's answer is not polished a second time when the polish would
  re-solve the very set the backend returned: the answer equals the one a full polish
  gives, and footqp.solve's compiled route returns it (to rounding);
* contact_qp holds assemble's arrays (internal constructor): the same data, read-only, as
  the public, validating constructor builds;
* ContactSolution.from_kkt sets its fields directly: the same object the dataclass's
  __init__ builds.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import footqp
from footqp.errors import IndeterminateError, ProblemDataError
from footqp.formulation import check_determinate, contact_qp, determinate, equality_row
from footqp.loadcase import LoadCase
from footqp.problem import QuadraticProgram, kkt_residuals
from footqp.solution import ContactSolution
from footqp.solvers import solve_qp
from footqp.solvers.active_set import solve_active_set
from footqp.solvers.polish import detect_active_set, polish


def _cases(n, seed):
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        common = dict(beta_deg=float(rng.uniform(-5, 5)),
                      alpha_deg=float(10 ** rng.uniform(-1, 2)),
                      kinematics=("paper", "exact")[i % 2])
        kind = i % 3
        if kind == 0:
            out.append(LoadCase(heel_load=float(rng.uniform(0.0, 0.8)), **common))
        elif kind == 1:
            out.append(LoadCase(heel_height_cm=float(rng.uniform(0.5, 10.0)), **common))
        else:
            out.append(LoadCase(moment=float(rng.uniform(0.1, 0.55)), beta_deg=0.0,
                                alpha_deg=common["alpha_deg"]))
    return out


@pytest.fixture(scope="module")
def feet(foot_params):
    out = []
    for c in _cases(60, seed=11):
        foot = footqp.assemble(foot_params, c)
        foot.contact_problem  # noqa: B018 - raises for a moment the foot cannot balance
        out.append(foot)
    assert any(f.case.prescribes_moment for f in out)
    return out


def test_active_set_answer_is_what_a_full_polish_gives(feet):
    skipped = 0
    for foot in feet:
        qp = foot.contact_problem
        result = solve_qp(qp, "active-set", check=False)
        x, y, z, w, (bounds, ineq), _ = polish(qp, result)
        # the polish as it was: solve the detected set again, from scratch
        guess = detect_active_set(qp, result)
        x2, y2, z2, w2, (b2, i2), _, _ = solve_active_set(qp, guess)
        for a, b in ((x, x2), (y, y2), (z, z2), (w, w2)):
            np.testing.assert_array_equal(a, b)
        assert (bounds == b2).all() and (ineq == i2).all()
        skipped += x is result.x
        # and footqp.solve (the compiled route) returns that point to rounding, on the
        # same active set, certified on the data it holds
        sol = footqp.solve(foot, solver="active-set")
        np.testing.assert_allclose(sol.x, x2, rtol=0, atol=1e-14)
        assert sol.lifted_heads == tuple(j + 1 for j in range(5) if b2[j])
        assert sol.slack_bands == tuple(j + 1 for j in range(5) if b2[5 + j])
        _same_residuals(sol.kkt_residuals(), sol.residuals)
        assert sol.residuals.max <= 1e-10
        assert sol.polish_change == 0.0
    assert skipped == len(feet)  # the shortcut is the common case, not a dead branch


def _same_residuals(a, b):
    """The compiled certificate and the numpy definition: equal to rounding."""
    for f in ("primal", "dual", "complementarity"):
        assert abs(getattr(a, f) - getattr(b, f)) <= 1e-15, (f, a, b)
    for f in ("primal_scale", "dual_scale"):
        np.testing.assert_allclose(getattr(a, f), getattr(b, f), rtol=1e-14)


def test_contact_qp_holds_the_data_the_public_constructor_builds(feet):
    for foot in feet:
        qp = contact_qp(foot)
        ref = QuadraticProgram(P=np.array(qp.P), q=np.array(qp.q), A=np.array(qp.A),
                               b=np.array(qp.b), G=np.array(qp.G), h=np.array(qp.h),
                               lb=np.array(qp.lb), names=qp.names)
        for name in ("P", "q", "A", "b", "G", "h", "lb"):
            a, r = getattr(qp, name), getattr(ref, name)
            assert a.dtype == r.dtype and a.shape == r.shape
            np.testing.assert_array_equal(a, r)
            assert not a.flags.writeable
        np.testing.assert_array_equal(foot.hessian, qp.P)
        np.testing.assert_array_equal(foot.linear, qp.q)
        # the determinacy rule is the one of formulation.determinate
        assert determinate(foot.hessian, equality_row(foot))


def test_contact_qp_non_finite_data_is_the_constructors_error(feet):
    foot = feet[0]
    bad = np.array(foot.hessian)
    bad[0, 0] = np.nan
    bad.setflags(write=False)
    broken = dataclasses.replace(foot, hessian=bad)
    with pytest.raises(ProblemDataError, match="P is not finite"):
        contact_qp(broken, check=False)


def test_indeterminate_case_still_refused(foot_params):
    foot = footqp.assemble(foot_params, LoadCase(alpha_deg=1e-13, metatarsals="rigid"))
    with pytest.raises(IndeterminateError):
        check_determinate(foot)
    with pytest.raises(IndeterminateError):
        footqp.solve(foot, solver="active-set")


def test_from_kkt_builds_what_the_dataclass_builds(feet):
    names = [f.name for f in dataclasses.fields(ContactSolution)]
    for foot in feet[:10]:
        sol = footqp.solve(foot)
        y, z, w = sol.multipliers()
        active = np.concatenate([sol.gap, sol.slack]) > 0
        res = kkt_residuals(foot.contact_problem, sol.x, y, z, w)
        meta = dict(status="solved", solver="s", setup_time=0.1, solve_time=0.2,
                    polish_time=0.3, polish_change=0.0, polished=True)
        direct = ContactSolution.from_kkt(foot, sol.x, y, z, w, active, res, **meta)
        fields = {k: getattr(direct, k) for k in names}
        rebuilt = ContactSolution(**fields)  # the dataclass's own __init__
        assert direct.raw_status == ""
        for k in names:
            a, b = getattr(direct, k), getattr(rebuilt, k)
            if isinstance(a, np.ndarray):
                np.testing.assert_array_equal(a, b)
                assert not a.flags.writeable
            else:
                assert a == b or a is b
        with pytest.raises(dataclasses.FrozenInstanceError):
            direct.R0 = 1.0
        with pytest.raises(TypeError):  # an unknown keyword is still the dataclass's error
            ContactSolution.from_kkt(foot, sol.x, y, z, w, active, res, bogus=1, **meta)
