"""Figures 7-11 of the paper: load fraction ``R_j`` on each metatarsal head.

One PNG per figure, two panels (a, b) each, one curve per case, grouped as in
the paper.  The input is the plain data of :func:`footqp.reproduce.reproduce_paper`
(or its JSON, :func:`footqp.reproduce.results_to_json`).  When the cases carry
a ``"contact"`` solution (a dict with ``"R"``), it is overlaid dashed.

matplotlib is optional (``pip install "footqp[plot]"``) and imported only when
a figure is drawn, with the non-interactive Agg backend.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ._mpl import _pyplot, _save_png

__all__ = ["FIGURES", "plot_figure", "plot_paper_figures"]

#: Figure number -> (cases of panel a, cases of panel b), as in the paper.
FIGURES: dict[int, tuple[tuple[int, ...], tuple[int, ...]]] = {
    7: ((1, 2, 3), (4, 5, 6)),
    8: ((7, 8, 9), (10, 11, 12)),
    9: ((7, 13, 14), (10, 15, 16)),
    10: ((17, 18, 19), (20, 21, 22)),
    11: ((17, 23, 24), (20, 25, 26)),
}

_MARKERS = ("o", "s", "^")


def _by_case(results: Mapping[str, Any]) -> dict[int, Mapping[str, Any]]:
    try:
        cases = results["cases"]
    except (KeyError, TypeError):
        raise ValueError("results must be a mapping with a 'cases' list") from None
    return {int(c["case"]): c for c in cases}


def _label(entry: Mapping[str, Any]) -> str:
    text = f"case {entry['case']}"
    bits = []
    if "metatarsals" in entry:
        bits.append(str(entry["metatarsals"]))
    if isinstance(entry.get("alpha_deg"), (int, float)):
        bits.append(f"α = {entry['alpha_deg']:g}")
    if "beta_deg" in entry:
        bits.append(f"β = {entry['beta_deg']:g}°")
    if bits:
        text += ": " + ", ".join(bits)
    if entry.get("valid") is False:
        text += " (invalid)"
    return text


def plot_figure(
    results: Mapping[str, Any],
    figure: int,
    path: str | os.PathLike,
    *,
    contact: bool | None = None,
) -> Path:
    """Draw figure ``figure`` (7..11) of the paper and save it as PNG at ``path``.

    Parameters
    ----------
    contact
        Overlay the contact solutions (dashed): ``None`` = when the cases carry them.
    """
    if figure not in FIGURES:
        raise ValueError(f"the paper's load figures are {sorted(FIGURES)}, not {figure!r}")
    plt = _pyplot()
    by_case = _by_case(results)
    wanted = [n for panel in FIGURES[figure] for n in panel]
    missing = [n for n in wanted if n not in by_case]
    if missing:
        raise ValueError(f"figure {figure} needs cases {missing}, absent from the results")
    if contact is None:
        contact = any(isinstance(by_case[n].get("contact"), Mapping) for n in wanted)
    rays = [1, 2, 3, 4, 5]
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2), sharey=True)
    try:
        for ax, panel, letter in zip(axes, FIGURES[figure], "ab", strict=True):
            for i, n in enumerate(panel):
                entry = by_case[n]
                color = f"C{i}"
                R = [float(v) for v in entry["bilateral"]["R"]]
                ax.plot(rays, R, marker=_MARKERS[i % 3], color=color, label=_label(entry))
                sol = entry.get("contact")
                if contact and isinstance(sol, Mapping) and "R" in sol:
                    ax.plot(
                        rays,
                        [float(v) for v in sol["R"]],
                        linestyle="--",
                        marker=_MARKERS[i % 3],
                        markerfacecolor="none",
                        color=color,
                        label=f"case {n} contact",
                    )
            ax.axhline(0.0, color="0.6", linewidth=0.8)
            ax.set_xticks(rays)
            ax.set_xlabel("metatarsal j")
            title = f"Fig. {figure}{letter}: cases {', '.join(map(str, panel))}"
            heights = {by_case[n].get("heel_height_cm") for n in panel}
            if len(heights) == 1 and None not in heights:
                h = float(heights.pop())
                title += ", heel down" if h == 0 else f", heel up {h:g} cm"
            ax.set_title(title)
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=8)
        axes[0].set_ylabel("load fraction R_j (of W)")
        suffix = "  (dashed: contact solution)" if contact else ""
        fig.suptitle(f"Salathe et al. (1986), Fig. {figure}: bilateral solution{suffix}")
        return _save_png(fig, path)
    finally:
        plt.close(fig)


def plot_paper_figures(
    results: Mapping[str, Any],
    outdir: str | os.PathLike,
    *,
    contact: bool | None = None,
) -> list[Path]:
    """Write figures 7-11 as ``outdir/fig07.png`` .. ``outdir/fig11.png``.

    Parameters
    ----------
    results
        :func:`footqp.reproduce.reproduce_paper` output, or its JSON form.
    contact
        Overlay contact solutions (dashed): ``None`` = when the results carry them.

    Returns
    -------
    list of Path
        The files written, in figure order.

    Raises
    ------
    ImportError
        matplotlib is not installed (``pip install "footqp[plot]"``).
    """
    _pyplot()  # fail early, before creating the directory
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    return [
        plot_figure(results, n, outdir / f"fig{n:02d}.png", contact=contact) for n in FIGURES
    ]
