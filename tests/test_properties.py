"""Property tests: perturbed feet and load cases keep reciprocity, PSD, equilibrium
and coplanarity (hypothesis, 40 examples each)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from footqp.assembly import assemble
from footqp.compliance import total_compliance
from footqp.formulation import contact_qp, solve_bilateral
from footqp.loadcase import LoadCase
from footqp.parameters import load_parameters

PAPER = load_parameters("salathe1986")  # module level: hypothesis forbids function fixtures

PROPS = settings(max_examples=40, deadline=None)


def _factors(n, lo=0.95, hi=1.05):
    return st.lists(st.floats(lo, hi), min_size=n, max_size=n).map(np.array)


# Curvature 0-0.09 /cm, including the straight bone and subnormal curvatures (which a
# centre-based arc construction gets wrong; see test_geometry.py).
_curvature = st.one_of(st.just(0.0), st.floats(0.0, 0.09))


@st.composite
def feet(draw):
    """The paper's foot with head/base coordinates and diameters +-5 %, curvature 0-0.09 /cm,
    bone modulus +-30 %.  Inner diameters: outer minus a wall scaled +-5 %, clipped to
    +-5 % of the printed inner diameter (keeps d_in < d_out along the whole bone)."""
    p = PAPER
    do0, di0 = p.outer_diameter_cm, p.inner_diameter_cm
    do = do0 * draw(_factors(15)).reshape(3, 5)
    di = np.clip(do - (do0 - di0) * draw(_factors(15)).reshape(3, 5), 0.95 * di0, 1.05 * di0)
    return p.replace(
        head_x_cm=p.head_x_cm * draw(_factors(5)),
        metatarsal_base_x_cm=p.metatarsal_base_x_cm * draw(_factors(5)),
        metatarsal_base_y_cm=p.metatarsal_base_y_cm * draw(_factors(5)),
        outer_diameter_cm=do,
        inner_diameter_cm=di,
        metatarsal_curvature_per_cm=draw(st.lists(_curvature, min_size=5, max_size=5)),
        bone_modulus_Pa=p.bone_modulus_Pa * draw(st.floats(0.7, 1.3)),
    )


_alpha = st.one_of(
    st.floats(0.1, 100.0),
    st.lists(st.floats(0.1, 100.0), min_size=10, max_size=10).map(tuple),
)


@st.composite
def load_cases(draw):
    """Heel 0-12 cm (heel down half the time, with a heel share 0-0.6), beta +-5 deg,
    alpha 0.1-100 deg/WL (one or per joint), any kinematics, metatarsals, model."""
    heel_down = draw(st.booleans())
    h = 0.0 if heel_down else draw(st.floats(0.0, 12.0))
    return LoadCase(
        heel_height_cm=h,
        heel_load=draw(st.floats(0.0, 0.6)) if h == 0.0 else None,
        beta_deg=draw(st.floats(-5.0, 5.0)),
        alpha_deg=draw(_alpha),
        metatarsals=draw(st.sampled_from(["flexible", "rigid"])),
        kinematics=draw(st.sampled_from(["paper", "exact"])),
        metatarsal_model=draw(st.sampled_from(["printed", "section"])),
    )


@PROPS
@given(feet(), load_cases())
def test_reciprocity_and_psd(params, case):
    c = total_compliance(params, case.alpha_deg, metatarsals=case.metatarsals,
                         metatarsal_model=case.metatarsal_model)
    G = c.G
    scale = np.abs(G).max()
    assert scale > 0
    # D = -A^T, B = B^T, C = C^T to 1e-14 relative to the largest entry
    assert c.symmetry_error() <= 1e-14 * scale
    assert np.abs(G - G.T).max() <= 1e-14 * scale
    ev = np.linalg.eigvalsh(0.5 * (G + G.T))
    # PSD: min eigenvalue >= -1e-15 * max eigenvalue
    assert ev[0] >= -1e-15 * ev[-1], ev
    # the energy Hessian is PSD as well (positive definite: 1/k on the bands)
    foot = assemble(params, case, compliance=c)
    hv = np.linalg.eigvalsh(foot.hessian)
    assert hv[0] > 0, hv


@PROPS
@given(feet(), load_cases())
def test_bilateral_equilibrium_and_coplanarity(params, case):
    foot = assemble(params, case)
    sol = solve_bilateral(foot)
    L = params.foot_length_cm
    theta = np.arcsin(case.heel_height_cm / (params.head_x_cm - params.heel_x_cm))
    arm = (params.head_x_cm * np.cos(theta) - params.talus_load_y_cm * np.sin(theta)) / L
    r0 = case.heel_load or 0.0
    # eq. (1) and (2): tol 1e-12 (forces in W, moments in W L)
    assert abs(sol.R.sum() + sol.R0 - 1.0) <= 1e-12
    assert sol.R0 == r0
    assert abs(arm @ sol.R + params.heel_x_cm / L * r0 - sol.M) <= 1e-12
    u, _, w = foot.head_displacements(sol.R, sol.T)
    # eq. (3): w_j - Delta_j the same for every head, tol 1e-10
    assert np.ptp(w - foot.delta) <= 1e-10
    # eq. (4): T = k u + v theta, tol 1e-10
    assert np.abs(sol.T - foot.stiffness * u - foot.windlass * foot.theta).max() <= 1e-10


@PROPS
@given(feet(), load_cases())
def test_kkt_matches_bilateral(params, case):
    foot = assemble(params, case)
    qp = contact_qp(foot)
    kkt = np.block([[qp.P, qp.A.T], [qp.A, np.zeros((1, 1))]])
    f = np.linalg.solve(kkt, np.concatenate([-qp.q, qp.b]))[:10]
    sol = solve_bilateral(foot)
    # no bound active: the QP's stationary point is N x = s's solution, tol 1e-9
    # (absolute, forces ~ 1; conditioning of the perturbed systems is up to ~1e5)
    np.testing.assert_allclose(f, np.concatenate([sol.R, sol.T]), rtol=0, atol=1e-9)
