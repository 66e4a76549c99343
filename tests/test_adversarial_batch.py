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
