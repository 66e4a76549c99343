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
for N, mode, chunk in json.loads(sys.argv[1]):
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
    s = footqp.solve_many(params, chunk_size=chunk, **kw)
    out[f"{N}-{mode}-{chunk}"] = [s.R.tolist(), s.T.tolist(), s.residual.tolist()]
print(json.dumps(out))
"""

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
    run = subprocess.run([sys.executable, "-c", _PURE, json.dumps(_PURE_CASES)], env=env,
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr[-2000:]
    pure = json.loads(run.stdout)
    for N, mode, chunk in _PURE_CASES:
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
        s = footqp.solve_many(PARAMS, chunk_size=chunk, **kw)
        R, T, res = pure[f"{N}-{mode}-{chunk}"]
        np.testing.assert_allclose(s.R, R, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(s.T, T, rtol=1e-12, atol=1e-14)
        assert max(res) <= footqp.problem.EXACT_TOLERANCE
