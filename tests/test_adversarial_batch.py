"""Adversarial checks of the batch kernels and solve_many's outputs.

Each test is one class of defect found by attacking the compiled batch path: the
compiled certificate must refuse a row whose numbers are not finite (numba's
``max(a, nan)`` is ``a``, so a NaN would otherwise vanish into the maxima), the
kernel table of a shared KKT cache must never be kept under a size it does not hold
(a foot solved from two threads), and every returned row must be the one-at-a-time
answer (and the brute-force enumeration's) around the kernels' block and chunk
boundaries, with an undetermined row named wherever it sits.
"""

from __future__ import annotations

import threading

import numpy as np
import pytest

import footqp
import footqp.errors
from footqp.solvers import batch as sb
from footqp.solvers._batch_kernel import LANES
from footqp.solvers._certificate_kernel import certificate_rows

PARAMS = footqp.load_parameters()


def _zero_row(n=10, me=1, mi=1):
    z = {k: np.zeros((1, d)) for k, d in (("x", n), ("y", me), ("z", mi), ("w", n),
                                         ("g", n), ("q", n), ("b", me), ("h", mi))}
    return z


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_compiled_certificate_refuses_non_finite_row_data(bad):
    """A NaN or inf anywhere in a row's x, y, z, w, g, q, b, h: residual inf (refused),
    on the compiled path (shared A, G) as on the numpy definition's."""
    rng = np.random.default_rng(7)
    A, G = rng.random((1, 10)), rng.random((1, 10))
    # a certified zero row first: the refusal below is the bad number's, not the point's
    d = _zero_row()
    out = np.empty(1)
    certificate_rows(A, G, d["b"], d["h"], d["q"], d["x"], d["y"], d["z"], d["w"], d["g"],
                     np.zeros(1), out)
    assert out[0] == 0.0
    for name in d:
        for pos in (0, d[name].shape[1] - 1):
            e = {k: v.copy() for k, v in d.items()}
            e[name][0, pos] = bad
            certificate_rows(A, G, e["b"], e["h"], e["q"], e["x"], e["y"], e["z"], e["w"],
                             e["g"], np.zeros(1), out)
            assert out[0] == np.inf, (name, pos, out[0])
            r = sb.kkt_residual_max(A, G, e["b"], e["h"], e["x"], e["z"], e["w"], None,
                                    y=e["y"], q=e["q"], g=e["g"])
            assert not r[0] <= footqp.problem.EXACT_TOLERANCE, (name, pos, r[0])
    out2 = np.empty(1)
    certificate_rows(A, G, d["b"], d["h"], d["q"], d["x"], d["y"], d["z"], d["w"], d["g"],
                     np.array([bad]), out2)
    assert out2[0] == np.inf


class _RacyCache(dict):
    """A SharedKKT cache another thread adds a set to while the kernel table is built
    (the interleaving of two threads solving one foot, made deterministic)."""

    def __init__(self, *args, add=None):
        super().__init__(*args)
        self.add = add

    def items(self):
        view = list(super().items())
        if self.add is not None:
            code, value = self.add
            self.add = None
            self[code] = value
        return view


def test_kernel_table_is_rebuilt_when_the_cache_grew_while_it_was_built():
    """The table kept on a SharedKKT covers every set its kept size claims: a set added
    by another thread during the build is in the next table (no row asking for it
    forever), and a batch solved with that cache is the fresh cache's answer."""
    foot = footqp.assemble(PARAMS, footqp.LoadCase(alpha_deg=5.0, beta_deg=10.0))
    qp = foot.contact_problem
    P, A, G = np.asarray(qp.P), np.atleast_2d(qp.A), np.zeros((0, 10))
    shared = sb.SharedKKT(P, A, G)
    n = shared.n
    none = np.zeros(n, bool)
    shared.inverse(0, none, np.zeros(0, bool))
    late = np.zeros(n, bool)
    late[3] = True
    late_code = int(shared.code(late, np.zeros(0, bool)))
    other = sb.SharedKKT(P, A, G)
    value = other.inverse(late_code, late, np.zeros(0, bool))
    shared._cache = _RacyCache(shared._cache, add=(late_code, value))
    sb._map_table(shared, n)
    maps, slot = sb._map_table(shared, n)
    assert slot[late_code] >= 0
    np.testing.assert_array_equal(maps[slot[late_code]], value)
    rng = np.random.default_rng(3)
    beta = rng.uniform(-40, 40, 64)
    qs = np.stack([footqp.assemble(PARAMS, footqp.LoadCase(alpha_deg=5.0, beta_deg=float(t)))
                   .contact_problem.q for t in beta[:8]])
    b = np.ones((8, 1))
    got = sb.solve_batch(P, qs, A, b, G, np.zeros((8, 0)), shared=shared)
    ref = sb.solve_batch(P, qs, A, b, G, np.zeros((8, 0)))
    np.testing.assert_array_equal(got.x, ref.x)


def test_solve_many_from_two_threads_equals_serial():
    """Two threads solving batches of one parameter set at once (shared KKT caches,
    nogil kernels) return the serial answers bit for bit."""
    rng = np.random.default_rng(11)
    params = footqp.load_parameters()  # one set (one memo of KKT caches) for both threads
    kws = [dict(beta_deg=rng.uniform(-40, 40, 600), heel_load=rng.uniform(0, 0.9, 600),
                alpha_deg=np.repeat(rng.uniform(0.1, 50, 20), 30)),
           dict(beta_deg=rng.uniform(-40, 40, 600), heel_load=rng.uniform(0, 0.9, 600),
                alpha_deg=rng.uniform(0.1, 50, 600)),
           dict(beta_deg=rng.uniform(-40, 40, 600), moment=rng.uniform(0.2, 0.4, 600),
                alpha_deg=np.repeat(rng.uniform(0.1, 50, 20), 30))]
    out, errors = [None] * len(kws), []

    def work(i):
        try:
            out[i] = footqp.solve_many(params, chunk_size=257, **kws[i])
        except Exception as exc:  # reported below
            errors.append(exc)

    threads = [threading.Thread(target=work, args=(i,)) for i in range(len(kws))]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=120)
    assert not any(t.is_alive() for t in threads)
    assert not errors
    for kw, got in zip(kws, out, strict=True):
        ref = footqp.solve_many(footqp.load_parameters(), chunk_size=257, **kw)
        for k in ("R", "T", "M", "R0", "gap", "slack", "floor", "residual"):
            np.testing.assert_array_equal(getattr(got, k), getattr(ref, k), err_msg=k)


_PURE = r"""
import json, sys
import numpy as np
import footqp
from footqp.solvers.batch import solve_family

out = {}
rng = np.random.default_rng(0)
n, N = 6, 3
M = rng.random((n, n))
U, B, D = (M @ M.T).ravel(), np.zeros(n * n), np.eye(n)
alpha, p, q = rng.uniform(0.5, 2, N), rng.uniform(0.5, 1.5, (N, n)), rng.normal(size=(N, n))
for me, mi in ((0, 0), (0, 1), (1, 0), (1, 1), (2, 0)):
    A, G = np.abs(rng.random((me, n))), rng.random((mi, n))
    Z = np.linalg.svd(A)[2][me:].T if me else np.eye(n)
    b = A @ rng.uniform(0.5, 1, (n, N))  # feasible: b = A x for an x > 0
    h = rng.random((N, mi)) + 10
    res, bad = solve_family(U, B, D, alpha, p, Z, 1e-10, q, A, b.T, G, h)
    out[f"family{me}{mi}"] = res.x.tolist()
params = footqp.load_parameters()
sys.path.insert(0, sys.argv[2])
from test_adversarial_batch import _pure_case
for N, mode, chunk in json.loads(sys.argv[1]):
    s = footqp.solve_many(params, chunk_size=chunk, **_pure_case(N, mode))
    out[f"{N}-{mode}-{chunk}"] = [s.R.tolist(), s.T.tolist(), s.residual.tolist()]
print(json.dumps(out))
"""

def _pure_case(N: int, mode: str) -> dict:
    """The ``solve_many`` inputs of one case of :data:`_PURE_CASES` (seeded by ``N``),
    built alike in the child process and here."""
    r = np.random.default_rng(N)
    kw = dict(beta_deg=r.uniform(-40, 40, N), alpha_deg=r.uniform(0.1, 50, N))
    if mode == "moment":
        kw["moment"] = r.uniform(0.2, 0.4, N)
    elif mode == "heel_up":
        kw["heel_height_cm"] = r.uniform(0, 10, N)
    else:
        kw["heel_load"] = r.uniform(0, 0.9, N)
    if mode == "shared":
        kw["alpha_deg"] = 7.0
    return kw


_PURE_CASES = [[1, "heel_load", 1], [9, "heel_load", 8], [LANES + 1, "moment", LANES],
               [5, "heel_up", 4], [3, "shared", 2], [3, "moment", 3]]


def test_kernels_index_in_bounds_run_as_python():
    """The compiled kernels run as plain Python (``NUMBA_DISABLE_JIT=1``: numpy's own
    bounds checks on every index) over equality counts 0-2, inequality counts 0-1,
    batches across a lane block and chunk boundaries, on every solve_many kernel:
    no index out of bounds (the family kernel read ``b[k, 0]`` of a batch without
    equality rows), and the compiled answers are the Python ones."""
    import json
    import os
    import subprocess
    import sys

    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    here = os.path.dirname(os.path.abspath(__file__))
    run = subprocess.run([sys.executable, "-c", _PURE, json.dumps(_PURE_CASES), here], env=env,
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr[-2000:]
    pure = json.loads(run.stdout)
    for N, mode, chunk in _PURE_CASES:
        s = footqp.solve_many(PARAMS, chunk_size=chunk, **_pure_case(N, mode))
        R, T, res = pure[f"{N}-{mode}-{chunk}"]
        np.testing.assert_allclose(s.R, R, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(s.T, T, rtol=1e-12, atol=1e-14)
        assert max(res) <= footqp.problem.EXACT_TOLERANCE


# A foot the batch kernels solve to a residual just above the tolerance (1.3e-10): rigid
# metatarsals, joint alphas 12 orders apart, a support under four heads and the heel
# carrying all but 1e-6 of the load (the heads' forces ~1e-6: the primal scale)
_TIGHT = dict(
    joint_alpha_deg=[10505.041206191307, 1605.5514198514475, 53.13350714586108,
                     19999.31411787202, 718648.9523151023, 6.025947079974999e-06, 0.0,
                     0.007032759542268763, 9.309633656500997e-06, 71.59331120050199],
    beta_deg=21.05935849449161, heel_load=0.999999, metatarsals="rigid",
    floor_offset_cm=[1.0072846853055357, 0.9679808074202176, 0.0, 0.5272133983556526,
                     0.38136215578714])


def test_a_row_the_kernel_leaves_just_above_tolerance_is_solved_again():
    """The single path certifies this case (1e-15); the batch kernels leave 1.3e-10, so
    the row is solved again by the single-QP method: the single path's numbers, flagged,
    on the stacked (per-row Hessian) and the cached-inverse (one foot) kernels alike."""
    alpha = dict(zip(PARAMS.joint_names, _TIGHT["joint_alpha_deg"], strict=True))
    case = footqp.LoadCase(**{k: v for k, v in _TIGHT.items() if k != "joint_alpha_deg"},
                           alpha_deg=alpha)
    single = footqp.solve(footqp.assemble(PARAMS, case), solver="active-set")
    other = np.full(10, 5.0)
    for rows in ([_TIGHT["joint_alpha_deg"]], [other, _TIGHT["joint_alpha_deg"], other]):
        n = len(rows)
        k = 0 if n == 1 else 1
        kw = {key: ([v] * n if key in ("beta_deg", "heel_load") else v)
              for key, v in _TIGHT.items() if key != "joint_alpha_deg"}
        kw["floor_offset_cm"] = [_TIGHT["floor_offset_cm"]] * n
        got = footqp.solve_many(PARAMS.replace(), joint_alpha_deg=rows, **kw)
        assert got.residual[k] <= footqp.batch.BATCH_TOLERANCE
        assert got.status[k] == "solved-fallback"
        np.testing.assert_allclose(got.R[k], single.R, rtol=1e-9, atol=1e-15)
        np.testing.assert_allclose(got.T[k], single.T, rtol=1e-9, atol=1e-15)


def test_a_wrong_row_is_refused_when_the_second_solve_is_wrong_too(monkeypatch):
    """Kernel rows made wrong (perturbed cached inverses) and the single-QP method made
    wrong as well: no answer passes, so solve_many names the first row."""
    from footqp.solvers import active_set

    real_table, real_solve = sb._map_table, active_set.solve_active_set

    def table(shared, bits):
        maps, slot = real_table(shared, bits)
        return maps * (1.0 + 1e-3), slot

    def solve(qp, start):
        x, *rest = real_solve(qp, start)
        return (x * (1.0 + 1e-3), *rest)

    monkeypatch.setattr(sb, "_map_table", table)
    monkeypatch.setattr(active_set, "solve_active_set", solve)
    rng = np.random.default_rng(4)
    with pytest.raises(footqp.errors.SolverError, match="row 0: KKT residual"):
        footqp.solve_many(PARAMS.replace(), beta_deg=rng.uniform(-5, 5, 20),
                          heel_load=rng.uniform(0, 0.9, 20), alpha_deg=13.7)


@pytest.mark.parametrize("pos", [0, LANES - 1, LANES, 2 * LANES])
@pytest.mark.parametrize("chunk", [LANES, 4096])
def test_one_undetermined_row_is_named_wherever_it_sits(pos, chunk):
    """One row of a per-row-foot batch (rigid metatarsals, alpha far below the
    determinacy threshold) at a lane block's first or last row, or the batch's last:
    IndeterminateError naming it, and iter_solve_many yields the chunks before it."""
    n = 2 * LANES + 1
    alpha = np.linspace(5.0, 10.0, n)
    alpha[pos] = 1e-12
    kw = dict(alpha_deg=alpha, metatarsals="rigid", heel_load=np.full(n, 0.3),
              beta_deg=np.linspace(-10, 10, n), chunk_size=chunk)
    with pytest.raises(footqp.errors.IndeterminateError, match=f"row {pos}:"):
        footqp.solve_many(PARAMS, **kw)
    done = 0
    with pytest.raises(footqp.errors.IndeterminateError, match=f"row {pos}:"):
        for part in footqp.iter_solve_many(PARAMS, **kw):
            assert (part.residual <= footqp.batch.BATCH_TOLERANCE).all()
            done += len(part)
    assert done == pos // chunk * chunk


def test_degenerate_vertex_multipliers_are_refitted():
    """The moment at its upper limit (all the load on head 2, the heel unloaded): the
    moment equality, the heel inequality and eight bounds meet at one vertex, and the
    batch kernel's and the single-QP method's multipliers (y ~ 123) fail the
    certificate (1.0); fitted again at the point (sign-feasible least squares), the row
    is the single path's answer, flagged."""
    alpha = [844.2550849535713, 0.13908305227175086, 0.45189056606963734,
             0.48860983880484693, 0.004208437686193096, 85.65552988406593,
             0.10885608740080488, 54826.08610587401, 0.0, 27901.04367239054]
    beta, moment = 23.17862461501857, 0.5867469879518072
    case = footqp.LoadCase(alpha_deg=dict(zip(PARAMS.joint_names, alpha, strict=True)),
                           beta_deg=beta, moment=moment)
    single = footqp.solve(footqp.assemble(PARAMS, case), solver="active-set")
    got = footqp.solve_many(PARAMS.replace(), joint_alpha_deg=[alpha], beta_deg=[beta],
                            moment=[moment])
    assert got.residual[0] <= footqp.batch.BATCH_TOLERANCE
    assert got.status[0] == "solved-fallback"
    np.testing.assert_allclose(got.R[0], single.R, rtol=1e-9, atol=1e-13)
    np.testing.assert_allclose(got.T[0], single.T, rtol=1e-9, atol=1e-12)
    assert got.R0[0] == pytest.approx(float(single.R0), abs=1e-12)


def test_mapped_outputs_are_independent_picklable_and_fall_back(monkeypatch):
    """Whole-batch outputs from an anonymous map (the threshold lowered so a small batch
    takes that path): the same numbers as numpy's arrays; two solves share no memory;
    writing R leaves T, gap and slack alone; a pickled copy equals the original; and
    when the map cannot be made, numpy's allocator serves the same answers."""
    import mmap
    import pickle

    rng = np.random.default_rng(9)
    kw = dict(beta_deg=rng.uniform(-40, 40, 2 * LANES + 3),
              heel_load=rng.uniform(0, 0.9, 2 * LANES + 3),
              alpha_deg=rng.uniform(1, 50, 2 * LANES + 3), chunk_size=LANES + 1)
    plain = footqp.solve_many(PARAMS, **kw)
    monkeypatch.setattr(footqp.batch, "_MAPPED_BYTES", 1)
    a = footqp.solve_many(PARAMS, **kw)
    b = footqp.solve_many(PARAMS, **kw)
    assert isinstance(a.R.base.base, (mmap.mmap, memoryview))  # the map, not numpy's
    names = ("R", "T", "M", "R0", "gap", "slack", "floor", "residual", "iterations")
    for k in names:
        np.testing.assert_array_equal(getattr(a, k), getattr(plain, k), err_msg=k)
        assert not np.shares_memory(getattr(a, k), getattr(b, k))
    T, gap, slack = a.T.copy(), a.gap.copy(), a.slack.copy()
    a.R[...] = -1.0
    np.testing.assert_array_equal(a.T, T)
    np.testing.assert_array_equal(a.gap, gap)
    np.testing.assert_array_equal(a.slack, slack)
    np.testing.assert_array_equal(b.R, plain.R)
    c = pickle.loads(pickle.dumps(b))
    for k in names:
        np.testing.assert_array_equal(getattr(c, k), getattr(b, k), err_msg=k)

    def no_map(*args, **kwargs):
        raise OSError(12, "Cannot allocate memory")

    monkeypatch.setattr(mmap, "mmap", no_map)
    d = footqp.solve_many(PARAMS, **kw)
    for k in names:
        np.testing.assert_array_equal(getattr(d, k), getattr(plain, k), err_msg=k)


def test_a_row_the_single_qp_method_cannot_solve_is_refused_not_raised_raw(monkeypatch):
    """Rows left to the single-QP method (no kernel iteration allowed) when that method
    fails (numpy's LinAlgError): each row NaN and certified inf -- a row the caller
    names -- never numpy's exception or a number."""
    from footqp.solvers import active_set

    def fail(qp, start):
        raise np.linalg.LinAlgError("active-set and Lemke both failed")

    foot = footqp.assemble(PARAMS, footqp.LoadCase(alpha_deg=5.0, heel_load=0.2))
    qp = foot.contact_problem
    P, A = np.asarray(qp.P), np.atleast_2d(qp.A)
    q = np.repeat(np.asarray(qp.q)[None], 3, axis=0)
    b, G, h = np.full((3, 1), float(qp.b[0])), np.zeros((0, 10)), np.zeros((3, 0))
    ok = sb.solve_batch(P, q, A, b, G, h, max_iter=0)
    assert ok.fallback.all() and (ok.residual <= footqp.problem.EXACT_TOLERANCE).all()
    monkeypatch.setattr(active_set, "solve_active_set", fail)
    res = sb.solve_batch(P, q, A, b, G, h, max_iter=0, retry_above=1e-10)
    assert np.isinf(res.residual).all() and np.isnan(res.x).all()
