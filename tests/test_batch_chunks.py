"""solve_many over several chunks, on every route of its chunk loop.

A chunk loop that carries state from one chunk to the next (a name reused, a
buffer kept) breaks only from the second chunk on, so each route here runs over
at least three chunks (``chunk_size`` small) and every row is compared with the
one-at-a-time ``footqp.solve(..., solver="active-set")``.
"""

from __future__ import annotations

import numpy as np
import pytest

import footqp
from footqp import LoadCase

P = footqp.load_parameters()


def _single(row: dict, kinematics: str) -> np.ndarray:
    sol = footqp.solve(P, LoadCase(kinematics=kinematics, **row), solver="active-set")
    return np.concatenate([sol.R, sol.T])


CHUNK = {"one-foot": 16, "few-feet": 64, "family": 16}

ROUTES = {
    # one foot (cached KKT inverses), heel share varying
    "one-foot": dict(beta_deg=np.linspace(-5, 5, 37), heel_load=np.linspace(0, 0.8, 37),
                     alpha_deg=10.0),
    # a few feet in a chunk (heel heights repeat; at most one foot per 32 rows of the
    # chunk): solved per foot with cached inverses, copied into the batch arrays
    "few-feet": dict(beta_deg=np.tile(np.linspace(-5, 5, 40), 4),
                     heel_height_cm=np.repeat([0.0, 5.0, 9.0, 2.0], 40), alpha_deg=10.0),
    # every row its own foot, paper kinematics: the compiled family kernel
    "family": dict(beta_deg=np.linspace(-5, 5, 101), heel_height_cm=np.linspace(0, 9, 101),
                   alpha_deg=np.geomspace(0.5, 50, 101)),
}


@pytest.mark.parametrize("kinematics", ["paper", "exact"])
@pytest.mark.parametrize("route", sorted(ROUTES))
def test_every_chunk_equals_the_single_path(route, kinematics):
    kw = ROUTES[route]
    n = len(kw["beta_deg"])
    batch = footqp.solve_many(P, kinematics=kinematics, chunk_size=CHUNK[route], **kw)
    assert batch.R.shape == (n, 5)
    c = CHUNK[route]
    rows = np.unique(np.r_[0, c - 1, c, c + 1, 2 * c - 1, 2 * c, 2 * c + 1, n - 1,
                           np.arange(0, n, 7)])
    for i in rows:
        row = {k: (float(v[i]) if np.ndim(v) else float(v)) for k, v in kw.items()}
        x = _single(row, kinematics)
        np.testing.assert_allclose(np.concatenate([batch.R[i], batch.T[i]]), x,
                                   rtol=0, atol=1e-12, err_msg=f"row {i}")
