"""The generic solvers are invariant to the units of the QP's energy.

``P, q -> c P, c q`` leaves the minimiser unchanged and multiplies the multipliers by
``c``; a correct method gives the same ``x`` and the same verdict for every ``c``.  For
``c = 2^j`` the rescale is exact in floating point, so the checks here are tight:

* ``solve_qp(qp, "active-set")`` and ``solve_qp(qp, "lemke")``: the same ``x`` (to
  1e-12 relative) and the same success verdict as at ``j = 0``, for ``j`` in
  ``-40..40``, multipliers ``2^j`` times as large (their tolerances are relative to
  the data's own primal and dual scales; Lemke runs on ``P / s, q / s``);
* the scaled problem handed to a backend (:func:`footqp.solvers.scaling.scale_qp`,
  compiled and numpy, both methods) is the same bit for bit, its cost factor ``2^-j``
  times as large;
* so Clarabel through ``solve_qp`` is as accurate at ``j = +-40`` as at ``j = 0``
  (the old unit-dependent scaling refused 191 of 200 random feet at ``4^-12``).

The feet are random perturbed ones (tests/test_adversarial_paths.py); the reference
``x`` is :func:`footqp.solve`'s certified answer.
"""

from __future__ import annotations

import numpy as np
import pytest

import footqp
import footqp.errors as fe
from footqp.problem import QuadraticProgram
from footqp.solvers import solve_qp
from footqp.solvers.scaling import _scale_qp, energy_scale, scale_qp
from test_adversarial_paths import perturbed, random_case

JS = range(-40, 41)
_QP_ARRAYS = ("P", "q", "A", "b", "G", "h", "lb")


def _feet(n, seed):
    """``n`` random perturbed feet that footqp.solve certifies: (qp, certified x)."""
    rng = np.random.default_rng(seed)
    base = footqp.load_parameters()
    out = []
    while len(out) < n:
        params = perturbed(rng, base)
        kw = random_case(rng, params)
        try:
            foot = footqp.assemble(params, footqp.LoadCase(**kw))
            sol = footqp.solve(foot, solver="active-set")
        except (fe.LoadCaseError, fe.InfeasibleLoadError, fe.IndeterminateError,
                fe.SolverError):
            continue
        out.append((foot.contact_problem, np.asarray(sol.x, float)))
    return out


@pytest.fixture(scope="module")
def feet():
    return _feet(24, 20261215)


def _rescaled(qp, j):
    c = 2.0 ** j
    return QuadraticProgram(P=qp.P * c, q=qp.q * c, A=qp.A, b=qp.b, G=qp.G, h=qp.h,
                            lb=qp.lb)


@pytest.mark.parametrize("solver", ["active-set", "lemke"])
def test_exact_solvers_give_the_same_answer_in_every_unit(feet, solver):
    bad = []
    for f, (qp, xref) in enumerate(feet):
        r0 = solve_qp(qp, solver)
        assert r0.success, (f, r0.status)
        # the j = 0 answer is the certified one (an independent route: the contact
        # kernel), to rounding of the primal scale
        assert np.abs(r0.x - xref).max() <= 1e-9 * max(np.abs(xref).max(),
                                                        qp.primal_data_scale), f
        for j in JS:
            r = solve_qp(_rescaled(qp, j), solver)
            if r.success != r0.success:
                bad.append((f, j, "verdict", r.status))
                continue
            dx = np.abs(r.x - r0.x).max() / np.abs(r0.x).max()
            if not dx <= 1e-12:
                bad.append((f, j, "x", dx))
            # the multipliers carry the energy's units: 2^j times those at j = 0
            ys = max(np.abs(r0.y).max(), np.abs(r0.w).max(), np.abs(r0.z).max(initial=0.0))
            for k in ("y", "z", "w"):
                dm = np.abs(getattr(r, k) / 2.0 ** j - getattr(r0, k)).max(initial=0.0)
                if not dm <= 1e-10 * ys:
                    bad.append((f, j, k, dm / ys))
    assert not bad, bad[:10]


def _arrays(scaled, scaling):
    return [getattr(scaled, k) for k in _QP_ARRAYS] + [scaling.D, scaling.E, scaling.F]


@pytest.mark.parametrize("how", ["compiled", "numpy-hessian", "numpy-kkt"])
def test_the_scaled_problem_is_the_same_bits_in_every_unit(feet, how):
    def scale(qp):
        if how == "compiled":
            return scale_qp(qp)
        return _scale_qp(qp, 25, how.split("-")[1])

    for qp, _ in feet[:8]:
        s0, f0 = scale(qp)
        ref = _arrays(s0, f0)
        for j in JS:
            qj = _rescaled(qp, j)
            assert energy_scale(qj.P, qj.q) == energy_scale(qp.P, qp.q) * 2.0 ** j
            sj, fj = scale(qj)
            for name, a, b in zip((*_QP_ARRAYS, "D", "E", "F"), ref, _arrays(sj, fj),
                                  strict=True):
                assert a.tobytes() == b.tobytes(), (j, name)
            assert fj.c == f0.c / 2.0 ** j, j


def test_clarabel_is_as_accurate_in_every_unit(feet):
    def errors(j):  # inf where solve_qp does not call its answer solved
        out = []
        for qp, xref in feet:
            r = solve_qp(_rescaled(qp, j), "clarabel")
            out.append(np.abs(r.x - xref).max() if r.success else np.inf)
        return np.array(out)

    e0 = errors(0)
    ok = np.isfinite(e0)
    assert ok.mean() >= 0.9 and np.median(e0[ok]) < 1e-3, e0
    for j in (-40, 40):
        ej = errors(j)
        assert (np.isfinite(ej) == ok).all(), (j, ej, e0)  # the same verdicts
        assert np.median(ej[ok]) <= 10 * np.median(e0[ok]), (j, ej)
        assert ej[ok].max() <= 10 * e0[ok].max(), (j, ej)


def test_lemke_lcp_is_invariant_to_a_power_of_two_rescale_of_q(feet):
    """The LCP solver alone: ``q -> 2^j q`` multiplies ``z`` by ``2^j`` exactly (its
    ratio and tie tests run on ``q`` divided by the power of two of ``max |q|``)."""
    from footqp.problem import LinearComplementarityProblem
    from footqp.solvers.lemke import lemke

    for qp, _ in feet[:6]:
        lcp = qp.as_lcp()
        r0 = lemke(lcp)
        assert r0.success
        for j in (-40, -7, 3, 40):
            rj = lemke(LinearComplementarityProblem(lcp.M, lcp.q * 2.0 ** j))
            assert rj.success
            assert (rj.z / 2.0 ** j).tobytes() == r0.z.tobytes(), j
