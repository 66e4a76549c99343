"""The fused batch kernels: the first pass on the determinacy check's null space, the
blocks of rows taken side by side, the certificate computed in the kernel on the
returned rows, and solve_many's preallocated outputs.  Each against an independent
computation (numpy solves, the certificate's own row loop, one-at-a-time solves), and
the certificate shown to refuse a kernel output that is wrong."""

from __future__ import annotations

import numpy as np
import pytest

import footqp
import footqp.batch
from footqp.assembly import _ray_scale, contact_linear, floor_offsets, foot_terms, ray_angles
from footqp.errors import SolverError
from footqp.formulation import _FORCE_ROW, _Z_FORCE, DETERMINACY_THRESHOLD, null_basis
from footqp.problem import MULTIPLIER_CAP
from footqp.solvers import batch as sbatch
from footqp.solvers._batch_kernel import DONE, LANES, family_rows
from footqp.solvers._certificate_kernel import certificate_rows
from footqp.solvers.batch import family_hessians, solve_family

AGREE = 1e-12


def _family_inputs(params, n, seed, metatarsals="flexible"):
    rng = np.random.default_rng(seed)
    terms = foot_terms(params, metatarsals)
    h = rng.uniform(0.0, 12.0, n)
    h[::4] = 0.0
    alpha = np.deg2rad(10.0 ** rng.uniform(-1.0, 2.0, n))
    theta = ray_angles(params, h)
    q = contact_linear(floor_offsets(params, rng.uniform(-5, 5, n), None), theta,
                       terms.stiffness, terms.windlass)
    fam = tuple(np.ascontiguousarray(a, dtype=float) for a in (
        terms.units_sum[100:], terms.bone_flat[100:], terms.inv_stiffness_diag, alpha,
        _ray_scale(np.cos(theta))))
    return fam, np.ascontiguousarray(q), rng


def _kernel(fam, Z, q, A, b, G, h, max_iter=30):
    """family_rows called directly: every array it writes, returned."""
    N, n = q.shape
    me, mi = b.shape[1], h.shape[1]
    out = {"x": np.zeros((N, n)), "y": np.zeros((N, me)), "z": np.zeros((N, mi)),
           "w": np.empty((N, n)), "g": np.empty((N, n)), "clipped": np.empty(N),
           "bounds": np.zeros((N, n), bool), "ineq": np.zeros((N, mi), bool),
           "iterations": np.zeros(N, np.int32), "status": np.zeros(N, np.int8),
           "residual": np.empty(N)}
    bad = family_rows(*fam, np.ascontiguousarray(Z), DETERMINACY_THRESHOLD, A, G, q, b, h,
                      max_iter, out["x"], out["y"], out["z"], out["w"], out["g"],
                      out["clipped"], out["bounds"], out["ineq"], out["iterations"],
                      out["status"], out["residual"], float(MULTIPLIER_CAP))
    return bad, out


@pytest.mark.parametrize("n", [1, LANES - 1, LANES, 3 * LANES + 5])
@pytest.mark.parametrize("metatarsals", ["flexible", "rigid"])
def test_null_space_first_pass_is_the_kkt_solve(foot_params, n, metatarsals):
    """One pass from the cold start (max_iter = 1): the equality-constrained QP solved
    on the null space, against numpy's solve of its KKT system ``[[P, a], [a', 0]]``
    (the returned point clipped at 0 as the kernel returns it); any block size."""
    fam, q, rng = _family_inputs(foot_params, n, 3, metatarsals)
    b = rng.uniform(0.1, 1.0, (n, 1))
    A, G, h = _FORCE_ROW[None, :].copy(), np.zeros((0, 10)), np.zeros((n, 0))
    bad, out = _kernel(fam, _Z_FORCE, q, A, b, G, h, max_iter=1)
    assert bad == -1 and (out["iterations"] == 1).all()
    P = family_hessians(*fam)
    for k in range(n):
        K = np.zeros((11, 11))
        K[:10, :10], K[:10, 10], K[10, :10] = P[k], A[0], A[0]
        sol = np.linalg.solve(K, np.concatenate([-q[k], b[k]]))
        scale = max(1.0, np.abs(sol).max())
        assert np.abs(out["x"][k] - np.maximum(sol[:10], 0.0)).max() <= AGREE * scale, k
        assert abs(out["y"][k, 0] - sol[10]) <= AGREE * scale, k
        settled = out["status"][k] == DONE
        assert settled == (sol[:10] >= -1e-13 * max(1.0, np.abs(q[k]).max())).all(), k


@pytest.mark.parametrize("seed", range(3))
def test_kernel_certificate_is_the_certificate_of_the_returned_rows(foot_params, seed):
    """The residual the kernel writes is certificate_rows (the one row loop of the
    definition) applied to the very arrays it returns, bit for bit; heel-share and
    moment rows (an inequality), blocks of every fill."""
    fam, q, rng = _family_inputs(foot_params, 4 * LANES + 3, seed)
    n = q.shape[0]
    for moment in (False, True):
        if moment:
            a = np.concatenate([rng.uniform(0.3, 0.9, 5), np.zeros(5)])
            A, G = a[None, :], np.concatenate([np.ones(5), np.zeros(5)])[None, :]
            b, h = rng.uniform(0.05, 0.4, (n, 1)), np.ones((n, 1))
            Z = null_basis(a)
        else:
            A, G, b, h, Z = (_FORCE_ROW[None, :].copy(), np.zeros((0, 10)),
                             rng.uniform(0.1, 1.0, (n, 1)), np.zeros((n, 0)), _Z_FORCE)
        A, G = np.ascontiguousarray(A), np.ascontiguousarray(G)
        bad, out = _kernel(fam, Z, q, A, b, G, h)
        assert bad == -1 and (out["status"] == DONE).all()
        ref = np.empty(n)
        certificate_rows(A, G, b, h, q, out["x"], out["y"], out["z"], out["w"], out["g"],
                         out["clipped"], ref, float(MULTIPLIER_CAP))
        assert np.array_equal(out["residual"], ref)
        assert out["residual"].max() <= 1e-12
        # a tampered output (T scaled, its gradient P x + q recomputed) is refused by that
        # same row loop
        x = out["x"].copy()
        x[:, 5:] *= 1.5
        g = np.einsum("kij,kj->ki", family_hessians(*fam), x) + q
        certificate_rows(A, G, b, h, q, x, out["y"], out["z"], out["w"], g, out["clipped"],
                         ref, float(MULTIPLIER_CAP))
        changed = (x != out["x"]).any(axis=1)  # rows with a band force to scale
        assert changed.sum() > n // 2 and (ref[changed] > 1e-6).all()


def test_a_wrong_null_space_pass_is_refused_by_the_kernel(foot_params):
    """A basis that is not the equality row's null space (orthonormal, so the
    determinacy rule still passes) makes the first pass wrong: every row that settles
    on it is refused by the kernel's own certificate, and solve_family's caller sees
    residuals far above any tolerance."""
    fam, q, _ = _family_inputs(foot_params, 2 * LANES + 1, 4)
    n = q.shape[0]
    wrong = null_basis(np.concatenate([np.ones(4), [3.0], np.zeros(5)]))
    A, G = _FORCE_ROW[None, :].copy(), np.zeros((0, 10))
    b, h = np.full((n, 1), 0.8), np.zeros((n, 0))
    res, bad = solve_family(*fam, wrong, DETERMINACY_THRESHOLD, q, A, b, G, h)
    assert bad == -1
    one_pass = res.iterations == 1
    assert one_pass.any()
    assert (res.residual[one_pass] > 1e-6).all()


def test_solve_many_refuses_a_wrong_kernel_row(foot_params, monkeypatch):
    """The same wrong basis through solve_many (every case its own foot): an error, or
    the refused rows solved again by the single-QP method (flagged) -- never the
    kernel's numbers."""
    rng = np.random.default_rng(2)
    kw = dict(heel_height_cm=rng.uniform(0, 12, 50), beta_deg=rng.uniform(-5, 5, 50),
              alpha_deg=rng.uniform(1, 50, 50))
    right = footqp.solve_many(foot_params, **kw)
    wrong = null_basis(np.concatenate([np.ones(4), [3.0], np.zeros(5)]))
    monkeypatch.setattr(footqp.batch, "_null_basis", lambda a: wrong)
    try:
        got = footqp.solve_many(foot_params.replace(), **kw)
    except SolverError as exc:
        assert "KKT residual" in str(exc)
        return
    assert got.fallback.any() and (got.residual <= footqp.batch.BATCH_TOLERANCE).all()
    np.testing.assert_allclose(got.R, right.R, rtol=1e-9, atol=1e-12)


def test_fixed_foot_kernel_refuses_a_wrong_inverse(foot_params, monkeypatch):
    """The fixed-foot kernel certifies each row it settles: cached KKT maps made wrong
    (a perturbed inverse) give rows the certificate refuses: solve_many raises, or
    those rows are solved again by the single-QP method (flagged, the right numbers)."""
    real = sbatch._map_table

    def perturbed(shared, bits):
        maps, slot = real(shared, bits)
        return maps * (1.0 + 1e-3), slot

    rng = np.random.default_rng(8)
    kw = dict(beta_deg=rng.uniform(-5, 5, 40), heel_load=rng.uniform(0, 0.9, 40),
              alpha_deg=13.7)
    right = footqp.solve_many(foot_params.replace(), **kw)
    monkeypatch.setattr(sbatch, "_map_table", perturbed)
    try:
        got = footqp.solve_many(foot_params, **kw)
    except SolverError as exc:
        assert "KKT residual" in str(exc)
        return
    assert got.fallback.all() and (got.residual <= footqp.batch.BATCH_TOLERANCE).all()
    np.testing.assert_allclose(got.R, right.R, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("window", [LANES + 5, 2 * LANES - 3])
def test_first_refused_row_inside_a_block(foot_params, window):
    """Rigid metatarsals with alpha across the determinacy threshold: the row the fused
    kernel names is the first the stacked rule refuses, wherever it falls in a block."""
    from footqp.assembly import case_hessians
    from footqp.formulation import determinate

    rng = np.random.default_rng(6)
    terms = foot_terms(foot_params, "rigid")
    n = 6 * window
    alpha = np.deg2rad(10.0 ** rng.uniform(-14.0, -8.0, n))
    theta = ray_angles(foot_params, rng.uniform(0, 12, n))
    q = contact_linear(floor_offsets(foot_params, np.zeros(n), None), theta,
                       terms.stiffness, terms.windlass)
    stacked = determinate(case_hessians(terms, alpha, theta, "paper"), _FORCE_ROW)
    assert stacked.any() and not stacked.all()
    fam = (terms.units_sum[100:], terms.bone_flat[100:], terms.inv_stiffness_diag)
    for start in range(0, n, window):
        sl = slice(start, start + window)
        res, bad = solve_family(*fam, alpha[sl], _ray_scale(np.cos(theta[sl])), _Z_FORCE,
                                DETERMINACY_THRESHOLD, q[sl], _FORCE_ROW[None, :],
                                np.full((window, 1), 0.7), np.zeros((0, 10)),
                                np.zeros((window, 0)))
        expect = -1 if stacked[sl].all() else int(np.argmin(stacked[sl]))
        assert bad == expect and (res is None) == (expect >= 0)


@pytest.mark.parametrize("case", ["fixed", "feet", "family", "moment-family", "stacked"])
def test_solve_many_outputs_are_the_chunks(foot_params, case):
    """solve_many solves into preallocated whole-batch arrays: the same numbers, bit for
    bit, as iter_solve_many's chunks concatenated, on every route (one foot; a few
    feet; a Hessian per row; per row with a moment; per-joint alphas, stacked)."""
    rng = np.random.default_rng(12)
    n = 300
    kw = {"beta_deg": rng.uniform(-5, 5, n), "chunk_size": 64}
    if case == "fixed":
        kw.update(heel_load=rng.uniform(0, 0.9, n), alpha_deg=10.0)
    elif case == "feet":
        kw.update(heel_height_cm=rng.choice([0.0, 4.0], n), alpha_deg=rng.choice([5.0, 20.0], n))
    elif case == "family":
        kw.update(heel_height_cm=rng.uniform(0, 12, n), alpha_deg=rng.uniform(1, 50, n))
    elif case == "moment-family":
        kw.update(moment=rng.uniform(-0.1, 0.5, n), alpha_deg=rng.uniform(1, 50, n))
    else:
        kw.update(heel_height_cm=rng.uniform(0, 12, n),
                  joint_alpha_deg=rng.uniform(1, 50, (n, len(foot_params.joint_names))))
    whole = footqp.solve_many(foot_params, **kw)
    parts = footqp.batch.BatchSolution.concatenate(
        list(footqp.batch.iter_solve_many(foot_params, **kw)))
    for name in ("R", "T", "M", "R0", "gap", "slack", "floor", "heel_gap", "residual",
                 "iterations", "fallback"):
        a, b = getattr(whole, name), getattr(parts, name)
        assert a.shape == b.shape and np.array_equal(a, b, equal_nan=True), name
    assert whole.residual.max() <= 1e-12


def test_moment_rows_with_their_own_alpha_match_single_solves(foot_params):
    """Heel down, the talus moment given, every case its own alpha (the family kernel
    with the heel-gap inequality): the one-at-a-time answers, heel loaded and lifted."""
    rng = np.random.default_rng(9)
    n = 40
    beta = rng.uniform(-5, 5, n)
    moment = np.concatenate([rng.uniform(-0.1, 0.5, n - 4), [0.55, 0.56, 0.57, 0.585]])
    alpha = 10.0 ** rng.uniform(-1, 2, n)
    batch = footqp.solve_many(foot_params, beta_deg=beta, moment=moment, alpha_deg=alpha)
    for i in range(n):
        s = footqp.solve(foot_params, footqp.LoadCase(beta_deg=beta[i], moment=moment[i],
                                                      alpha_deg=alpha[i]),
                         solver="active-set")
        assert np.abs(batch.R[i] - s.R).max() <= AGREE and abs(batch.R0[i] - s.R0) <= AGREE
        assert np.abs(batch.T[i] - s.T).max() <= AGREE, i
        assert abs(batch.heel_gap[i] - s.heel_gap) <= AGREE, i
    assert (batch.R0 == 0).any() and (batch.R0 > 0).any()


def test_mapped_output_arrays_behave_as_numpy_arrays():
    """Large outputs come from a prefaulted anonymous map: the right shape and dtype,
    C-contiguous, writable, kept alive by their views; small ones are numpy.empty."""
    import gc

    from footqp.batch import _output_array

    for dtype in (np.float64, np.int32, np.bool_):
        a = _output_array((1000, 10), dtype, mapped_bytes=1)
        assert a.shape == (1000, 10) and a.dtype == dtype
        assert a.flags.c_contiguous and a.flags.writeable and a.base is not None
        a[...] = 1
        view = a[:, :5]
        del a
        gc.collect()
        view[3, 2] = 0
        assert view.sum() == 1000 * 5 - 1
    small = _output_array((10, 3), np.float64)
    assert small.shape == (10, 3) and small.flags.owndata


def test_solve_many_in_mapped_outputs_is_the_same(foot_params, monkeypatch):
    """solve_many with every output mapped gives the same numbers, bit for bit."""
    rng = np.random.default_rng(13)
    kw = {"beta_deg": rng.uniform(-5, 5, 200), "heel_height_cm": rng.uniform(0, 12, 200),
          "alpha_deg": rng.uniform(1, 50, 200), "chunk_size": 64}
    plain = footqp.solve_many(foot_params, **kw)
    monkeypatch.setattr(footqp.batch, "_MAPPED_BYTES", 1)
    mapped = footqp.solve_many(foot_params, **kw)
    assert mapped.R.base is not None and not mapped.R.flags.owndata
    for name in ("R", "T", "M", "R0", "gap", "slack", "floor", "heel_gap", "residual",
                 "iterations", "fallback"):
        assert np.array_equal(getattr(plain, name), getattr(mapped, name), equal_nan=True)
