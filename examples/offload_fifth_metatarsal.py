"""Offload the fifth metatarsal head: a wedge and pads that minimise R5, by gradients.

The paper's clinical motivation (the Jones fracture of the fifth metatarsal): find
the intervention -- a wedge that changes the floor tilt beta, and supports under
heads 1-4 (``floor_offset_cm`` in [0, 0.5] cm; head 5 stays on the floor plane, the
lowest support) -- that minimises the load on head 5 while no other head carries
more than ``CAP`` of the body load.

The foot: the paper's supinated stance, case 12 (heel down, flexible metatarsals,
alpha = 10 deg per W L, beta = +2 deg: R5 is the largest head load).  The wedge
may pronate the floor by up to 4 degrees (beta in [-2, 2] deg).

Method: ``scipy.optimize.minimize`` (SLSQP) with the objective's and the
constraints' gradients from ``footqp.jacobian`` (exact, implicit differentiation
of the certified contact solution), then a check of the optimum against a
``solve_many`` grid over the same box (every grid point certified).

Run ``python examples/offload_fifth_metatarsal.py [--plot FILE.png]``.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

import footqp
from footqp.cases import paper_case
from footqp.plotting import save_figure

#: Largest load any of heads 1-4 may carry, fraction of W.
CAP = 0.25
BETA_RANGE = (-2.0, 2.0)  # deg: the wedge pronates by up to 4 deg from the case's +2
PAD_RANGE = (0.0, 0.5)  # cm, heads 1-4
WRT = ("beta_deg", "floor_offset_cm:1", "floor_offset_cm:2", "floor_offset_cm:3",
       "floor_offset_cm:4")


def _case(z):
    base = paper_case(12)
    return base.replace(beta_deg=float(z[0]), floor_offset_cm=(*map(float, z[1:]), 0.0))


def optimise(params, start=(2.0, 0.0, 0.0, 0.0, 0.0)):
    """SLSQP with exact gradients: ``(z, R, iterations)``, ``z = (beta, s1..s4)``."""
    try:
        from scipy.optimize import minimize
    except ImportError:  # pragma: no cover
        raise SystemExit('this study needs scipy: pip install "footqp[studies]"') from None

    cache: dict[tuple, footqp.Jacobian] = {}

    def jac_at(z):
        key = tuple(np.round(z, 15))
        if key not in cache:
            cache.clear()
            cache[key] = footqp.jacobian(params, _case(z), WRT, solver="active-set")
        return cache[key]

    def r5(z):
        return jac_at(z).solution.R[4]

    def r5_grad(z):
        return jac_at(z).matrix[4]

    def caps(z):
        return CAP - jac_at(z).solution.R[:4]

    def caps_grad(z):
        return -jac_at(z).matrix[:4]

    bounds = [BETA_RANGE] + [PAD_RANGE] * 4
    res = minimize(r5, np.array(start, float), jac=r5_grad, method="SLSQP", bounds=bounds,
                   constraints=[{"type": "ineq", "fun": caps, "jac": caps_grad}],
                   options={"ftol": 1e-12, "maxiter": 200})
    z = np.clip(res.x, [b[0] for b in bounds], [b[1] for b in bounds])
    sol = footqp.solve(params, _case(z), solver="active-set")
    return z, sol, res.nit


def grid_check(params, n_beta=17, n_pad=5):
    """The best grid point of the box that respects the cap: ``(z, R5, rows)``."""
    betas = np.linspace(*BETA_RANGE, n_beta)
    pads = np.linspace(*PAD_RANGE, n_pad)
    grid = np.array(np.meshgrid(betas, pads, pads, pads, pads, indexing="ij")).reshape(5, -1).T
    base = paper_case(12)
    out = footqp.solve_many(
        params, beta_deg=grid[:, 0], alpha_deg=base.alpha_deg, metatarsals=base.metatarsals,
        floor_offset_cm=np.column_stack([grid[:, 1:], np.zeros(len(grid))]),
    )
    ok = (out.R[:, :4] <= CAP + 1e-12).all(axis=1)
    i = int(np.flatnonzero(ok)[np.argmin(out.R[ok, 4])])
    return grid[i], float(out.R[i, 4]), len(grid)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--plot", metavar="FILE", help="write a figure (PNG)")
    ap.add_argument("--grid", type=int, default=5, help="grid points per pad (default 5)")
    args = ap.parse_args(argv)

    params = footqp.load_parameters()
    base = footqp.solve(params, paper_case(12))
    z, sol, nit = optimise(params)
    gz, gr5, n = grid_check(params, n_pad=args.grid)
    print(f"foot: {paper_case(12).describe()}")
    print(f"cap: heads 1-4 carry at most {CAP} W; beta in {BETA_RANGE} deg, pads on heads 1-4 "
          f"in {PAD_RANGE} cm")
    print("baseline      R = [" + ", ".join(f"{v:.4f}" for v in base.R) + "]")
    print(f"optimum (SLSQP, exact gradients, {nit} iterations): beta = {z[0]:.3f} deg, "
          "pads = (" + ", ".join(f"{v:.3f}" for v in z[1:]) + ", 0) cm")
    print("              R = [" + ", ".join(f"{v:.4f}" for v in sol.R) + "]"
          f"  (KKT residual {sol.residuals.max:.1e})")
    print(f"R5: {base.R[4]:.4f} -> {sol.R[4]:.4f} W ({100 * (1 - sol.R[4] / base.R[4]):.1f}% "
          "less)")
    print(f"grid check ({n} certified solves by solve_many): best feasible R5 = {gr5:.4f} at "
          f"beta = {gz[0]:.2f} deg, pads = (" + ", ".join(f"{v:.3f}" for v in gz[1:]) + ")")
    print(f"optimum - best grid point: {sol.R[4] - gr5:+.2e} W "
          f"({'the optimum is at least as good' if sol.R[4] <= gr5 + 1e-9 else 'GRID BETTER'})")
    if args.plot:
        _plot(params, z, sol, base, args.plot)
        print(f"wrote {args.plot}")
    return 0 if sol.R[4] <= gr5 + 1e-9 and np.all(sol.R[:4] <= CAP + 1e-9) else 1


def _plot(params, z, sol, base, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    betas = np.linspace(*BETA_RANGE, 81)
    pads = np.tile(np.r_[z[1:], 0.0], (len(betas), 1))
    c = paper_case(12)
    out = footqp.solve_many(params, beta_deg=betas, alpha_deg=c.alpha_deg,
                            metatarsals=c.metatarsals, floor_offset_cm=pads)
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    x = np.arange(1, 6)
    ax1.bar(x - 0.2, base.R, 0.4, label="baseline (case 12)")
    ax1.bar(x + 0.2, sol.R, 0.4, label="wedge + pads (optimum)")
    ax1.axhline(CAP, color="k", ls="--", lw=0.8, label=f"cap {CAP} W")
    ax1.set(xlabel="head j", ylabel="R_j / W", title="Head loads")
    ax1.legend(fontsize=8)
    for j in range(5):
        ax2.plot(betas, out.R[:, j], label=f"R{j + 1}")
    ax2.axvline(z[0], color="k", ls=":", lw=0.8)
    ax2.set(xlabel="beta (deg), pads fixed at the optimum", ylabel="R_j / W",
            title="Through the optimum")
    ax2.legend(fontsize=8)
    fig.tight_layout()
    try:
        save_figure(fig, path)  # atomic; the format from the suffix (PNG by default)
    finally:
        plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
