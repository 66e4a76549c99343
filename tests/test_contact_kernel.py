"""The compiled single-contact-QP route of footqp.solve (solvers/_contact_kernel.py).

``footqp.solve(..., solver="active-set")`` and the polish after every backend run one
compiled active-set iteration and certify its point on the returned data; the general
method (solvers/active_set.py) takes over when the iteration does not settle, meets a
singular system or its point fails the certificate.  Checked here:

* on random perturbed feet (both kinematics, heel share, heel up, moment near both of
  its limits, supports, rigid metatarsals, joints at 0, alpha from 1e-4 to 1e4) the
  route's answer equals the general active-set method's and a brute-force enumeration
  of active sets (1e-12), and PreparedFoot's;
* a tampered kernel output (a moved point, wrong multipliers, a wrong active set, a
  claimed settlement of a set that is not) is never returned: the general method's
  certified answer is, and with the general method broken too, a SolverError;
* the fallbacks (a singular system at the documented limit, too few iterations) give
  the same answer;
* the compiled determinacy rule gives the verdict of the eigenvalue definition away from
  the threshold, and the single and batched rules agree on both sides of it.
"""

from __future__ import annotations

import numpy as np
import pytest

import footqp
import footqp.contact as contact
from footqp.errors import (
    IndeterminateError,
    InfeasibleLoadError,
    LoadCaseError,
    SolverError,
)
from footqp.formulation import (
    _FORCE_ROW,
    DETERMINACY_THRESHOLD,
    determinate,
    null_basis,
)
from footqp.loadcase import LoadCase
from footqp.problem import kkt_residuals
from footqp.solvers import _contact_kernel as ck
from footqp.solvers import active_set
from footqp.solvers.active_set import solve_active_set
from test_adversarial_paths import brute_force, perturbed, random_case

LIMIT = LoadCase(moment=0.5867469879518072, beta_deg=-19.931157251377158,
                 alpha_deg=0.3126827796090602)


def _feet(n, seed):
    """Determinate random feet (the adversarial test's generator, plus alpha extremes)."""
    rng = np.random.default_rng(seed)
    base = footqp.load_parameters()
    out = []
    while len(out) < n:
        params = perturbed(rng, base)
        kw = random_case(rng, params)
        if rng.random() < 0.15 and not isinstance(kw["alpha_deg"], dict):
            kw["alpha_deg"] = float(rng.choice([1e-6, 1e-3, 1e3, 1e6]))
        try:
            foot = footqp.assemble(params, LoadCase(**kw))
            foot.contact_problem  # noqa: B018 - the checked QP
        except (LoadCaseError, InfeasibleLoadError, IndeterminateError):
            continue
        out.append(foot)
    return out


@pytest.fixture(scope="module")
def feet():
    out = _feet(70, seed=901)
    cases = [f.case for f in out]
    assert any(c.prescribes_moment for c in cases)
    assert any(c.heel_height_cm > 0 for c in cases)
    assert any(c.kinematics == "exact" for c in cases)
    assert any(c.metatarsals == "rigid" for c in cases)
    assert any(any(c.floor_offset_cm) for c in cases)
    return out


def _rel(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.abs(a - b).max() / max(1.0, np.abs(b).max()))


def _rounding(qp, x, res):
    """A bound on the rounding of the relative residuals (the gradient's sums in another
    order: ``n eps`` times the sum of the absolute terms, in the dual scale's units)."""
    terms = np.abs(qp.P) @ np.abs(x) + np.abs(qp.q)
    return 1e-15 + 16 * np.finfo(float).eps * float(terms.max()) / res.dual_scale


def _general(qp):
    """The general method from the empty set (solvers/active_set.py, numpy)."""
    x, y, z, w, (bounds, _), _, _ = solve_active_set(qp)
    return x, y, z, w, bounds


def test_route_equals_general_method_and_brute_force(feet):
    worst_general = worst_brute = 0.0
    for i, foot in enumerate(feet):
        qp = foot.contact_problem
        sol = footqp.solve(foot, solver="active-set")
        assert sol.solver == "active-set+polish" and sol.residuals.max <= 1e-10
        x = _general(qp)[0]
        worst_general = max(worst_general, _rel(sol.x, x))
        if i % 3 == 0:  # the enumeration (2^10 or 2^11 systems) on a third of the feet
            xb, yb, _, wb = brute_force(qp)
            worst_brute = max(worst_brute, _rel(sol.x, xb))
            # the multipliers too: the floor's and the gaps / slacks
            wscale = max(1.0, np.abs(wb).max(), abs(yb[0]))
            assert abs(sol.multipliers()[0][0] - yb[0]) <= 1e-9 * wscale, foot.case
            assert np.abs(np.concatenate([sol.gap, sol.slack]) - wb).max() <= 1e-9 * wscale
        # the certificate held is the definition's on the data held
        ref = sol.kkt_residuals()
        assert abs(ref.max - sol.residuals.max) <= _rounding(qp, sol.x, ref), foot.case
        # after a backend: the same compiled route, warm-started from the backend's set
        pol = footqp.solve(foot)
        assert pol.solver == "clarabel+polish"
        assert _rel(pol.x, x) <= 1e-12, foot.case
    assert worst_general <= 1e-12, worst_general
    assert worst_brute <= 1e-12, worst_brute


def test_route_equals_prepared_foot(feet):
    for foot in feet[:40]:
        a = footqp.solve(foot, solver="active-set")
        b = footqp.PreparedFoot(foot).solve()
        assert _rel(a.x, b.x) <= 1e-12, foot.case
        assert a.lifted_heads == b.lifted_heads and a.slack_bands == b.slack_bands


def test_compiled_detection_is_polish_detect_active_set(feet):
    """The polish's warm start: the compiled guess equals the numpy rule's, for backend
    answers with and without multipliers, exact and perturbed."""
    from footqp.solvers import SolverResult, solve_qp
    from footqp.solvers.polish import detect_active_set

    rng = np.random.default_rng(17)
    checked = 0
    for foot in feet[:30]:
        qp = foot.contact_problem
        for backend in ("clarabel", "osqp"):
            r = solve_qp(qp, backend, check=False)
            if r.x is None:
                continue
            for k in range(4):
                x = r.x * (1 + (k > 1) * rng.normal(scale=1e-6, size=qp.n))
                w = r.w if k % 2 == 0 else None
                z = r.z if k % 2 == 0 else None
                res = SolverResult(x, r.y, z, w, True, "solved", backend)
                b1, i1 = detect_active_set(qp, res)
                b2, i2 = contact._detected(qp, res)
                assert (b1 == b2).all() and (i1 == i2).all(), (foot.case, backend, k)
                checked += 1
    assert checked >= 200


# --------------------------------------------------------------- tampered output
def _tamper(monkeypatch, change):
    """``ck.solve_contact`` as footqp.solve calls it, its output changed by ``change``."""
    original = ck.solve_contact

    def tampered(P, q, a, b0, gr, h, has_ineq, tp, max_iter, nb, ni, sol, gl):
        out = original(P, q, a, b0, gr, h, has_ineq, tp, max_iter, nb, ni, sol, gl)
        change(sol, nb, ni)
        return out

    monkeypatch.setattr(ck, "solve_contact", tampered)


def _moved(sol, nb, ni):
    sol[0] += 1e-7  # a head's reaction off by 1e-7 W


def _multiplier(sol, nb, ni):
    sol[10] *= 1.0 + 1e-6  # the floor's height


def _wrong_set(sol, nb, ni):
    k = int(np.argmax(sol[:10]))  # the largest force declared on its bound
    nb[k] = True


TAMPERS = {"moved": _moved, "multiplier": _multiplier, "wrong set": _wrong_set}


@pytest.mark.parametrize("how", sorted(TAMPERS))
def test_tampered_kernel_output_is_refused(feet, monkeypatch, how):
    refs = [(foot, _general(foot.contact_problem)[0]) for foot in feet[:15]]
    calls = []
    original = active_set.solve_active_set

    def spy(qp, initial=None, **kw):
        calls.append(1)
        return original(qp, initial, **kw)

    monkeypatch.setattr(active_set, "solve_active_set", spy)
    _tamper(monkeypatch, TAMPERS[how])
    for foot, x in refs:
        sol = footqp.solve(foot, solver="active-set")
        # what is returned is the general method's answer, certified on it
        assert _rel(sol.x, x) <= 1e-12, (how, foot.case)
        assert sol.kkt_residuals().max <= 1e-10
    assert len(calls) == len(refs)  # every tampered point went to the general method


def test_tampered_kernel_and_general_method_raise(feet, monkeypatch):
    foot = feet[0]
    _tamper(monkeypatch, _moved)
    original = active_set.solve_active_set

    def wrong(qp, initial=None, **kw):
        x, y, z, w, act, it, how = original(qp, initial, **kw)
        x = x.copy()
        x[np.argmax(x)] *= 1.0 + 1e-6
        return x, y, z, w, act, it, how

    monkeypatch.setattr(active_set, "solve_active_set", wrong)
    with pytest.raises(SolverError, match="inaccurate answer"):
        footqp.solve(foot, solver="active-set")
    with pytest.raises(SolverError, match="inaccurate answer"):
        footqp.solve(foot)  # the polish after Clarabel is the same route


def test_claimed_settlement_is_not_trusted(feet, monkeypatch):
    """A kernel that stops after its first solve and calls it settled (the bilateral
    answer, negative forces and all) is refused when that answer is not the solution."""
    original = ck.solve_contact

    def first_pass(P, q, a, b0, gr, h, has_ineq, tp, max_iter, nb, ni, sol, gl):
        original(P, q, a, b0, gr, h, has_ineq, tp, 1, nb.copy(), ni.copy(), sol, gl)
        return ck.DONE, 1, float(np.abs(a).max()), float(np.abs(gr).max()) * has_ineq

    monkeypatch.setattr(ck, "solve_contact", first_pass)
    changed = 0
    for foot in feet[:30]:
        x = _general(foot.contact_problem)[0]
        sol = footqp.solve(foot, solver="active-set")
        assert _rel(sol.x, x) <= 1e-12
        changed += bool(x.min() == 0.0)
    assert changed  # some of these feet do lift a head or slacken a band


# ------------------------------------------------------------------- fallbacks
def test_singular_system_at_the_limit_falls_back(foot_params, monkeypatch):
    """At the documented moment limit the active constraints are dependent: the kernel
    meets a singular system and the general method (NNLS multipliers) answers."""
    foot = footqp.assemble(foot_params, LIMIT)
    qp = foot.contact_problem
    statuses = []
    original = ck.solve_contact

    def spy(*args):
        out = original(*args)
        statuses.append(out[0])
        return out

    monkeypatch.setattr(ck, "solve_contact", spy)
    sol = footqp.solve(foot, solver="active-set")
    assert statuses == [ck.SINGULAR]  # the kernel declined: the general method answered
    xb = brute_force(qp)[0]
    assert _rel(sol.x, xb) <= 1e-10
    assert sol.kkt_residuals().max <= 1e-10


def test_too_few_iterations_fall_back(feet, monkeypatch):
    monkeypatch.setattr(contact, "MAX_ITER", 1)
    for foot in feet[:25]:
        x = _general(foot.contact_problem)[0]
        assert _rel(footqp.solve(foot, solver="active-set").x, x) <= 1e-12


# ----------------------------------------------------------------- determinacy
def _reference_rule(P, Z):
    """The rule by its definition: smallest eigenvalue of Z'PZ vs the threshold."""
    scale = P.diagonal().max()
    return bool(scale > 0 and np.linalg.eigvalsh(Z.T @ P @ Z)[0]
                > DETERMINACY_THRESHOLD * scale)


def test_compiled_determinacy_rule_is_the_definition(feet):
    rng = np.random.default_rng(5)
    Z = null_basis(_FORCE_ROW)
    for foot in feet:
        P = np.asarray(foot.hessian)
        row = foot.contact_problem.A[0]
        assert determinate(P, row) == _reference_rule(P, null_basis(row))
    # Hessians built with a chosen smallest reduced eigenvalue, on both sides of the
    # threshold (a margin of 1 % keeps rounding out of the verdict)
    singles, stack = [], []
    for k in range(40):
        Q, _ = np.linalg.qr(rng.normal(size=(10, 10)))
        ev = 10 ** rng.uniform(-3, 1, 10)
        P = (Q * ev) @ Q.T
        P = 0.5 * (P + P.T)
        R = Z.T @ P @ Z
        lo = np.linalg.eigvalsh(R)[0]
        t = DETERMINACY_THRESHOLD * P.diagonal().max()
        # move the smallest reduced eigenvalue to t (1 +- 1 %) along its eigenvector
        target = t * (1.01 if k % 2 else 0.99)
        v = Z @ np.linalg.eigh(R)[1][:, 0]
        P = P + (target - lo) * np.outer(v, v)
        expect = _reference_rule(P, Z)
        assert expect == bool(k % 2)
        singles.append(determinate(P, _FORCE_ROW))
        stack.append(P)
        assert singles[-1] == expect, k
    assert list(determinate(np.array(stack), _FORCE_ROW)) == singles


def test_undetermined_foot_is_refused_by_every_route(foot_params):
    foot = footqp.assemble(foot_params, LoadCase(alpha_deg=0.0, metatarsals="rigid"))
    for solver in ("active-set", "clarabel"):
        with pytest.raises(IndeterminateError, match="rigid joints"):
            footqp.solve(foot, solver=solver)
    foot = footqp.assemble(foot_params, LoadCase(alpha_deg=1e-13, metatarsals="rigid"))
    with pytest.raises(IndeterminateError, match="smallest reduced"):
        footqp.solve(foot, solver="active-set")


def test_exact_point_needs_the_contact_shape(feet):
    from footqp.problem import QuadraticProgram

    qp = feet[0].contact_problem
    other = QuadraticProgram(P=qp.P, q=qp.q, A=np.vstack([qp.A, qp.A]),
                             b=np.concatenate([qp.b, qp.b]), G=qp.G, h=qp.h, lb=qp.lb)
    with pytest.raises(ValueError, match="contact QP"):
        contact.exact_point(other, contact._free(other), 1e-10)
    # a point it returns is the definition's KKT point of the QP it was given
    x, y, z, w, _, res = contact.exact_point(qp, contact._free(qp), 1e-10)
    ref = kkt_residuals(qp, x, y, z, w)
    assert ref.max <= 1e-10 and abs(ref.max - res.max) <= 1e-15


@pytest.mark.parametrize("bad", ["nan", "short"])
def test_malformed_backend_answer_is_a_failure_not_a_polish(feet, monkeypatch, bad):
    """The polish's compiled warm start reads n entries: a non-finite or short answer is
    the backend's failure (the chain goes on), never read."""
    import footqp.solvers
    from footqp.solvers import SolverResult

    def broken(qp, solver="clarabel", **kw):
        x = np.full(qp.n, np.nan) if bad == "nan" else np.zeros(qp.n - 1)
        return SolverResult(x, None, None, None, True, "solved", solver)

    monkeypatch.setattr(footqp.solvers, "solve_qp", broken)
    foot = feet[0]
    with pytest.raises(SolverError, match="clarabel: solved"):
        footqp.solve(foot)
    sol = footqp.solve(foot, fallback=True)  # then the active-set route
    assert sol.solver == "active-set+polish"
    assert _rel(sol.x, _general(foot.contact_problem)[0]) <= 1e-12
