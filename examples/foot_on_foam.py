"""The foot on a compliant foam insole: the cvxpy block composed with springs under the heads.

Each head stands on a spring of compliance ``c_j`` (cm/N): the head sinks ``c_j R_j`` into the
foam, and the energy of the foot-plus-insole is ``block.energy + sum_j c_j R_j^2 / 2``
(non-dimensional: ``c`` times ``W / L``).  The compliances are a cvxpy Parameter, so the
composed problem is DPP and compiled once; each compliance is a re-solve.  Every answer is
checked against the same QP (the foot's Hessian plus ``diag(c, 0)``) solved by
``footqp.solvers.solve_qp`` with footqp's exact polish and KKT certificate.

Run ``python examples/foot_on_foam.py`` (``--plot FILE`` writes a figure of the head loads
against the foam compliance).
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

import footqp
from footqp.plotting import save_figure
from footqp.problem import QuadraticProgram, kkt_residuals
from footqp.solvers.polish import polish

#: Foam compliances under every head, cm/N (0: a rigid floor).  A soft foam under a 50 N
#: head load sinks 50 * 0.01 = 0.5 cm.
COMPLIANCES_CM_PER_N = (0.0, 1e-3, 3e-3, 1e-2, 3e-2)
#: The load cases studied: standing (heel down, the heel share 0 of the paper's cases, floor
#: tilted 2 deg) and a raised heel (10 cm), both with flexible metatarsals and alpha = 10.
CASES = {
    "heel down, beta 2 deg (case 12)": footqp.paper_case(12),
    "heel up 10 cm, beta 2 deg (case 22)": footqp.paper_case(22),
}


def certified_reference(qp0: QuadraticProgram, c: np.ndarray) -> np.ndarray:
    """The foot-on-foam QP (Hessian + diag(c, 0)) by footqp's own solver, certified."""
    P = np.array(qp0.P)
    P[:5, :5] += np.diag(c)
    qp = QuadraticProgram(P=P, q=qp0.q, A=qp0.A, b=qp0.b, G=qp0.G, h=qp0.h, lb=qp0.lb)
    result = footqp.solve_qp(qp, "clarabel")
    x, y, z, w, _, _ = polish(qp, result)
    res = kkt_residuals(qp, x, y, z, w)
    if res.max > 1e-10:
        raise footqp.errors.SolverError("clarabel+polish", f"KKT residual {res.max:.1e}")
    return x


def foam_study(params, case, compliances_cm_per_N=COMPLIANCES_CM_PER_N):
    """Head loads (N) and sink depths (cm) of ``case`` on each foam; the cross-check error."""
    import cvxpy as cp

    block = footqp.cvxpy_block(params, case)
    c = cp.Parameter(5, nonneg=True, name="foam_compliance", value=np.zeros(5))
    problem = block.compose(energy=0.5 * cp.sum(cp.multiply(c, cp.square(block.R))))
    assert problem.is_dpp()
    sc = block.foot.scales
    qp0 = block.foot.contact_problem
    rows = []
    for cc in compliances_cm_per_N:
        c.value = np.full(5, float(sc.compliance(cc)))
        problem.solve(solver="CLARABEL", tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
        if problem.status != "optimal":
            raise footqp.errors.SolverError("cvxpy", str(problem.status))
        x = np.concatenate([block.R.value, block.T.value])
        ref = certified_reference(qp0, np.asarray(c.value))
        R_N = sc.force_N(ref[:5])
        rows.append({
            "compliance_cm_per_N": cc,
            "R_N": R_N,
            "T_N": sc.force_N(ref[5:]),
            "sink_cm": cc * R_N,
            "max_diff": float(np.abs(x - ref).max()),
        })
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plot", metavar="FILE", help="write a PNG of R_j against c")
    args = parser.parse_args(argv)
    params = footqp.load_parameters("salathe1986")
    results = {}
    worst = 0.0
    for label, case in CASES.items():
        rows = foam_study(params, case)
        results[label] = rows
        print(f"{label}: head loads R_j (N) on foam of compliance c (cm/N)")
        print("   c cm/N      R1      R2      R3      R4      R5   peak  sink max (cm)")
        for r in rows:
            R = r["R_N"]
            print(f"  {r['compliance_cm_per_N']:7.3f} " + " ".join(f"{v:7.1f}" for v in R)
                  + f"  R{int(np.argmax(R)) + 1:<4d} {r['sink_cm'].max():8.3f}")
            worst = max(worst, r["max_diff"])
        first, last = rows[0]["R_N"], rows[-1]["R_N"]
        print(f"  peak head load {first.max():.1f} N on a rigid floor -> {last.max():.1f} N "
              f"on the softest foam ({100 * (last.max() / first.max() - 1):+.1f}%); spread "
              f"(max - min) {np.ptp(first):.1f} -> {np.ptp(last):.1f} N")
    print(f"cvxpy composition vs footqp.solve_qp (H + diag(c, 0), certified): max |dx| = "
          f"{worst:.1e} (non-dimensional)")
    if args.plot:
        _plot(results, args.plot)
        print(f"wrote {args.plot}")
    return 0


def _plot(results, path) -> None:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as exc:
        raise ImportError('--plot needs matplotlib: pip install "footqp[plot]"') from exc
    fig, axes = plt.subplots(1, len(results), figsize=(5 * len(results), 3.6), sharey=True)
    for ax, (label, rows) in zip(np.atleast_1d(axes), results.items(), strict=True):
        c = [max(r["compliance_cm_per_N"], 3e-4) for r in rows]
        R = np.array([r["R_N"] for r in rows])
        for j in range(5):
            ax.semilogx(c, R[:, j], "o-", label=f"R{j + 1}")
        ax.set_title(label, fontsize=9)
        ax.set_xlabel("foam compliance c (cm/N; rigid floor at the left)")
    np.atleast_1d(axes)[0].set_ylabel("head load (N)")
    np.atleast_1d(axes)[0].legend(fontsize=8)
    fig.tight_layout()
    try:
        save_figure(fig, path, format="png")  # atomic (footqp._atomic)
    finally:
        plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
