"""Property tests of the contact solve on perturbed feet and random load cases.

Whatever the foot and the load, the QP is strictly convex (a unique solution),
every exact backend returns that solution, and it is certified: ``R, T >= 0``,
``sum R + R_0 = 1``, KKT residuals at rounding level.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import footqp
from footqp.assembly import assemble
from footqp.errors import ParameterError
from footqp.formulation import contact_qp
from footqp.loadcase import LoadCase
from footqp.parameters import load_parameters
from footqp.solvers import available_solvers

BASE = load_parameters("salathe1986")
EXACT = [s for s in ("active-set", "lemke", "qpsolvers:daqp", "qpsolvers:quadprog")
         if s in available_solvers()]

AGREE = 1e-8
KKT = 1e-10

SETTINGS = settings(max_examples=30, deadline=None,
                    suppress_health_check=[HealthCheck.filter_too_much])


def _factors(draw, shape, rel):
    n = int(np.prod(shape))
    vals = draw(st.lists(st.floats(1 - rel, 1 + rel), min_size=n, max_size=n))
    return np.reshape(vals, shape)


@st.composite
def feet(draw):
    """The paper's foot with geometry, sections and bone modulus perturbed."""
    p = BASE
    # +-5 % per bone (and +-1 % per cut): independent +-5 % per cut would bend the
    # quadratic diameter profiles (eq. 27) through d_in >= d_out between the cuts
    outer = p.outer_diameter_cm * _factors(draw, 5, 0.05) * _factors(draw, (3, 5), 0.01)
    inner = p.inner_diameter_cm * _factors(draw, 5, 0.05) * _factors(draw, (3, 5), 0.01)
    inner = np.minimum(inner, 0.97 * outer)  # keep inner < outer
    changes = dict(
        head_x_cm=p.head_x_cm * _factors(draw, 5, 0.03),
        metatarsal_base_x_cm=p.metatarsal_base_x_cm * _factors(draw, 5, 0.05),
        metatarsal_base_y_cm=p.metatarsal_base_y_cm * _factors(draw, 5, 0.05),
        outer_diameter_cm=outer,
        inner_diameter_cm=inner,
        bone_modulus_Pa=p.bone_modulus_Pa * draw(st.floats(0.7, 1.3)),
    )
    try:
        return p.replace(**changes)
    except ParameterError:  # e.g. an impossible quadratic section along a bone
        assume(False)


@st.composite
def load_cases(draw):
    heel_down = draw(st.booleans())
    h = 0.0 if heel_down else draw(st.floats(0.05, 12.0))
    return LoadCase(
        heel_height_cm=h,
        heel_load=draw(st.floats(0.0, 0.9)) if heel_down else None,
        beta_deg=draw(st.floats(-5.0, 5.0)),
        alpha_deg=10.0 ** draw(st.floats(-1.0, 2.0)),  # 0.1 .. 100 deg per W L
        metatarsals=draw(st.sampled_from(["flexible", "rigid"])),
        kinematics=draw(st.sampled_from(["paper", "exact"])),
        metatarsal_model=draw(st.sampled_from(["printed", "section"])),
    )


def _assert_unique(foot):
    """Strictly convex on the equalities' null space: one minimiser."""
    qp = contact_qp(foot)
    _, sv, vt = np.linalg.svd(qp.A)
    Z = vt[int(np.sum(sv > 1e-12)):].T
    ev = np.linalg.eigvalsh(Z.T @ qp.P @ Z)
    assert ev[0] > 1e-8 * ev[-1] > 0, f"reduced Hessian eigenvalues {ev}"


def _check(foot):
    _assert_unique(foot)
    sols = {name: footqp.solve(foot, solver=name) for name in EXACT}
    sols["lemke (unpolished)"] = footqp.solve(foot, solver="lemke", polish=False)
    ref = sols["active-set"]
    for name, sol in sols.items():
        assert np.abs(sol.R - ref.R).max() <= AGREE, name
        assert np.abs(sol.T - ref.T).max() <= AGREE, name
        assert np.all(sol.R >= 0) and np.all(sol.T >= 0), name
        assert abs(sol.R.sum() + sol.R0 - 1.0) <= 1e-12, name
        assert sol.residuals.max <= KKT, (name, sol.residuals)
        assert sol.equilibrium_residual() <= 1e-12, name
        # polished: exact complementarity; Lemke's own multipliers carry rounding
        eps = 0.0 if sol.polished else 1e-12
        assert sol.gap.min() >= -eps and sol.slack.min() >= -eps, name
        assert np.abs(sol.gap * sol.R).max() <= max(eps, 1e-15), name
        assert np.abs(sol.slack * sol.T).max() <= max(eps, 1e-15), name
    return ref


@SETTINGS
@given(params=feet(), case=load_cases())
def test_unique_certified_solution_from_every_exact_backend(params, case):
    foot = assemble(params, case)
    ref = _check(foot)
    assert ref.R0 == (case.heel_load or 0.0)
    # the paper's solution is the contact one whenever it is physical
    bil = ref.bilateral()
    if bil.valid:
        np.testing.assert_allclose(ref.x, np.r_[bil.R, bil.T], rtol=0, atol=1e-10)
    else:
        assert ref.lifted_heads or ref.slack_bands


@SETTINGS
@given(params=feet(), where=st.floats(0.02, 0.999), beta=st.floats(-5.0, 5.0),
       alpha=st.floats(-1.0, 2.0), mets=st.sampled_from(["flexible", "rigid"]))
def test_prescribed_moment_is_certified(params, where, beta, alpha, mets):
    """Heel down, ``M`` anywhere in ``(x_R, max d_j]``: ``R_0 >= 0`` and the same checks."""
    probe = assemble(params, LoadCase(alpha_deg=1.0))
    lo, hi = probe.heel_arm, float(probe.arm.max())
    M = lo + where * (hi - lo)
    case = LoadCase(moment=M, beta_deg=beta, alpha_deg=10.0**alpha, metatarsals=mets)
    ref = _check(assemble(params, case))
    assert ref.R0 >= -1e-15
    assert ref.heel_gap >= 0 and ref.heel_gap * ref.R0 <= 1e-14
    assert ref.heel_unloaded == (ref.heel_gap > 0 or abs(ref.R0) <= 1e-14)


@pytest.mark.parametrize("h", [0.0, 6.0, 12.0])
def test_extreme_alphas_are_fine(h):
    """Stiff (0.1) and very soft (100) joints at the ends of the heel-height range."""
    for alpha in (0.1, 100.0):
        for mets in ("flexible", "rigid"):
            _check(assemble(BASE, LoadCase(heel_height_cm=h, alpha_deg=alpha,
                                           metatarsals=mets, kinematics="exact")))
