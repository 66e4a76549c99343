"""A backend that stops "inaccurate" (converged, to less than its tolerance) still hands
the polish a warm start: ``footqp.solve`` polishes it and returns it only if the exact
point is certified; unpolished, such an answer is refused, and a point stopped by an
iteration limit or any other failure is the backend's failure."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import footqp
from footqp import solvers
from footqp.cases import paper_case
from footqp.errors import SolverError

P = footqp.load_parameters()


@pytest.fixture
def inaccurate_backend(monkeypatch):
    real = solvers.solve_qp

    def fake(qp, name, **kw):
        res = real(qp, "clarabel", **kw)
        rng = np.random.default_rng(0)
        x = np.maximum(res.x + 1e-3 * rng.standard_normal(res.x.shape), 0.0)  # a loose point
        return dataclasses.replace(res, x=x, success=False, status=fake.status,
                                   raw_status="solved inaccurate")

    fake.status = "inaccurate"
    monkeypatch.setattr(solvers, "solve_qp", fake)
    return fake


@pytest.mark.parametrize("case", [12, 17, 24])
def test_an_inaccurate_point_is_polished_to_the_exact_answer(inaccurate_backend, case):
    got = footqp.solve(P, paper_case(case), solver="osqp")
    ref = footqp.solve(P, paper_case(case), solver="active-set")
    np.testing.assert_allclose(np.r_[got.R, got.T], np.r_[ref.R, ref.T], rtol=0, atol=1e-12)
    assert got.residuals.max <= 1e-10 and got.kkt_residuals().max <= 1e-10
    assert got.solver == "osqp+polish"


def test_unpolished_an_inaccurate_point_is_refused(inaccurate_backend):
    with pytest.raises(SolverError, match="inaccurate"):
        footqp.solve(P, paper_case(24), solver="osqp", polish=False)


@pytest.mark.parametrize("status", ["max_iter", "infeasible", "failed"])
def test_other_failures_are_not_polished(inaccurate_backend, status):
    inaccurate_backend.status = status
    with pytest.raises(SolverError, match=status):
        footqp.solve(P, paper_case(24), solver="osqp")
