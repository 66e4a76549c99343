"""What assembly computes once per parameter set (foot_terms), and the batch kernel.

The fast paths must give the numbers of the slow, obvious ones: the compliance of
eq. (12) joint by joint (footqp.compliance.total_compliance), the Hessian as
P' G P written out with G = [[C, D], [-A, -B]], and the batched solves of
solve_batch by either of its linear-algebra routes.
"""

from __future__ import annotations

import pickle

import numpy as np
import pytest

import footqp
from footqp.assembly import assemble, case_hessians, foot_terms, ray_angles
from footqp.compliance import total_compliance
from footqp.loadcase import LoadCase
from footqp.solvers.batch import SharedKKT, solve_batch
from footqp.testsets import _random_case, perturb_parameters


def _reference_hessian(params, case):
    """H = P' G P + diag(0, 1/k) from eqs. (5), (12)-(14), (29), written out."""
    c = total_compliance(params, case.alpha_deg, metatarsals=case.metatarsals,
                         metatarsal_model=case.metatarsal_model)
    theta = ray_angles(params, case.heel_height_cm)
    P = np.zeros((10, 10))
    P[:5, :5] = np.diag(np.cos(theta))
    if case.kinematics == "exact":
        P[5:, :5] = np.diag(np.sin(theta))
    P[5:, 5:] = np.eye(5)
    G = np.block([[c.C, c.D], [-c.A, -c.B]])
    k = footqp.assembly.aponeurosis_constants(params)[0]
    H = P.T @ G @ P
    H[5:, 5:] += np.diag(1.0 / k)
    return c, 0.5 * (H + H.T)


def test_assemble_matches_the_written_out_formulas():
    rng = np.random.default_rng(5)
    base = footqp.load_parameters()
    for _ in range(60):
        params = perturb_parameters(base, rng)
        case = _random_case(params, rng)
        foot = assemble(params, case)
        c, H = _reference_hessian(params, case)
        for m in "ABCD":
            ref = getattr(c, m)
            assert np.abs(getattr(foot.compliance, m) - ref).max() <= 1e-15 * np.abs(ref).max()
        assert np.abs(foot.hessian - H).max() <= 1e-14 * np.abs(H).max()
        np.testing.assert_array_equal(foot.hessian, foot.hessian.T)  # symmetric exactly
        assert not foot.hessian.flags.writeable and not foot.linear.flags.writeable


def test_foot_terms_once_per_parameter_set_and_model():
    params = footqp.load_parameters()
    t = foot_terms(params, "flexible", "section", 24)
    assert foot_terms(params, "flexible", "section", 24) is t  # memoized on the instance
    assert foot_terms(params, "flexible", "section", 12) is not t  # keyed by n_points
    assert foot_terms(params, "flexible", "printed", 24) is not t
    other = params.replace(bone_modulus_Pa=2 * params.bone_modulus_Pa)
    t2 = foot_terms(other, "flexible", "section", 24)
    np.testing.assert_allclose(t2.bone, t.bone / 2, rtol=1e-14)  # bones: 1/E
    # a pickled parameter set leaves its (derived) memo behind, and rebuilds it equal
    clone = pickle.loads(pickle.dumps(params))
    assert clone == params and not clone.__dict__.get("_footqp_memo")
    np.testing.assert_array_equal(foot_terms(clone, "flexible", "section", 24).units, t.units)


@pytest.mark.parametrize("kinematics", ["paper", "exact"])
def test_case_hessians_are_assembles(kinematics):
    params = footqp.load_parameters()
    rng = np.random.default_rng(2)
    h = np.r_[0.0, rng.uniform(0.0, 10.0, 7)]
    alpha = 10.0 ** rng.uniform(-1, 2, 8)
    terms = foot_terms(params, "flexible", "printed")
    H = case_hessians(terms, np.deg2rad(alpha), ray_angles(params, h), kinematics)
    for i in range(8):
        foot = assemble(params, LoadCase(heel_height_cm=h[i], alpha_deg=alpha[i],
                                         kinematics=kinematics))
        assert np.abs(H[i] - foot.hessian).max() <= 1e-16 * np.abs(foot.hessian).max()
        if kinematics == "paper":  # the same arithmetic, to the bit
            np.testing.assert_array_equal(H[i], foot.hessian)


def test_kernel_routes_agree():
    """Shared KKT inverses (one foot) and per-row elimination give the same answers."""
    params = footqp.load_parameters()
    foot = assemble(params, LoadCase(heel_load=0.2, alpha_deg=5.0))
    qp = foot.contact_problem
    rng = np.random.default_rng(0)
    N = 400
    q = qp.q + 0.01 * rng.standard_normal((N, 10))
    b = np.full((N, 1), 0.8)
    h = np.zeros((N, 0))
    G = np.zeros((0, 10))
    shared = solve_batch(qp.P, q, qp.A, b, G, h, shared=SharedKKT(qp.P, qp.A, G))
    rows = solve_batch(np.broadcast_to(qp.P, (N, 10, 10)).copy(), q, qp.A, b, G, h)
    assert (shared.iterations > 1).any()  # some rows moved their active set
    np.testing.assert_array_equal(shared.bounds, rows.bounds)
    assert np.abs(shared.x - rows.x).max() <= 1e-13
    assert shared.residual.max() <= 1e-12 and rows.residual.max() <= 1e-12
