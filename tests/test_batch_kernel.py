"""The fused batch kernel (one Hessian per row, assembled, checked and solved compiled)
against the numpy definitions it replaces: the Hessians of ``case_hessians``, the
determinacy rule of ``formulation.determinate`` and the stacked ``solve_batch``."""

from __future__ import annotations

import numpy as np
import pytest

import footqp
from footqp.assembly import (
    _ray_scale,
    case_hessians,
    contact_linear,
    floor_offsets,
    foot_terms,
    ray_angles,
)
from footqp.errors import IndeterminateError
from footqp.formulation import _FORCE_ROW, _Z_FORCE, DETERMINACY_THRESHOLD, determinate
from footqp.solvers.batch import family_hessians, solve_batch, solve_family


def _rows(params, n, seed, metatarsals="flexible", alpha_exp=(-1.0, 2.0)):
    rng = np.random.default_rng(seed)
    terms = foot_terms(params, metatarsals)
    h = rng.uniform(0.0, 12.0, n)
    h[::5] = 0.0  # heel-down rows too (theta = 0)
    alpha = np.deg2rad(10.0 ** rng.uniform(*alpha_exp, n))
    theta = ray_angles(params, h)
    q = contact_linear(floor_offsets(params, rng.uniform(-5, 5, n), None), theta,
                       terms.stiffness, terms.windlass)
    return terms, alpha, theta, q


def _family(terms, alpha, theta):
    return (terms.units_sum[100:], terms.bone_flat[100:], terms.inv_stiffness_diag, alpha,
            _ray_scale(np.cos(theta)))


@pytest.mark.parametrize("metatarsals", ["flexible", "rigid"])
def test_family_hessians_are_case_hessians_bit_for_bit(foot_params, metatarsals):
    terms, alpha, theta, _ = _rows(foot_params, 200, 1, metatarsals)
    H = family_hessians(*_family(terms, alpha, theta))
    assert np.array_equal(H, case_hessians(terms, alpha, theta, "paper"))


@pytest.mark.parametrize("seed", range(4))
def test_fused_kernel_matches_the_stacked_solver(foot_params, seed):
    terms, alpha, theta, q = _rows(foot_params, 300, seed)
    n = len(alpha)
    A, b = _FORCE_ROW[None, :], np.full((n, 1), 0.7)
    G, h = np.zeros((0, 10)), np.zeros((n, 0))
    res, bad = solve_family(*_family(terms, alpha, theta), _Z_FORCE, DETERMINACY_THRESHOLD,
                            q, A, b, G, h)
    assert bad == -1
    ref = solve_batch(case_hessians(terms, alpha, theta, "paper"), q, A, b, G, h)
    assert np.array_equal(res.bounds, ref.bounds)
    for name in ("x", "y", "w"):
        assert np.abs(getattr(res, name) - getattr(ref, name)).max() <= 1e-13, name
    assert res.residual.max() <= 1e-12 and np.array_equal(res.iterations, ref.iterations)
    assert (res.x == 0).any()  # some heads lift off: the bounds are exercised


@pytest.mark.parametrize("seed", range(3))
def test_fused_determinacy_names_the_row_the_stacked_rule_names(foot_params, seed):
    """alpha spread across the rule's threshold (rigid metatarsals: determined down to
    alpha ~ 1e-10): the first row the fused kernel refuses is the first row
    ``formulation.determinate`` refuses on the stacked Hessians."""
    terms, alpha, theta, q = _rows(foot_params, 400, seed, "rigid", (-14.0, -8.0))
    stacked = determinate(case_hessians(terms, alpha, theta, "paper"), _FORCE_ROW)
    assert stacked.any() and not stacked.all()
    args = (q, _FORCE_ROW[None, :], np.full((len(q), 1), 0.7), np.zeros((0, 10)),
            np.zeros((len(q), 0)))
    for start in range(0, 400, 40):  # each window's first refused row
        sl = slice(start, start + 40)
        res, bad = solve_family(*_family(terms, alpha[sl], theta[sl]), _Z_FORCE,
                                DETERMINACY_THRESHOLD, *(a[sl] if a.shape[0] == 400 else a
                                                         for a in args))
        expect = -1 if stacked[sl].all() else int(np.argmin(stacked[sl]))
        assert bad == expect
        assert (res is None) == (expect >= 0)


def test_solve_many_names_the_first_undetermined_row(foot_params):
    terms, alpha, _theta, _ = _rows(foot_params, 64, 5, "rigid", (-14.0, -8.0))
    h = np.random.default_rng(5).uniform(0.0, 12.0, 64)
    h[::5] = 0.0
    alpha_deg = np.rad2deg(alpha)
    hess = case_hessians(terms, np.deg2rad(alpha_deg), ray_angles(foot_params, h), "paper")
    ok = determinate(hess, _FORCE_ROW)
    assert not ok.all()
    with pytest.raises(IndeterminateError, match=f"row {int(np.argmin(ok))}:"):
        footqp.solve_many(foot_params, heel_height_cm=h, alpha_deg=alpha_deg,
                          metatarsals="rigid")
