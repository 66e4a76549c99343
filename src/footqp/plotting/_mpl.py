"""The one place footqp imports matplotlib (Agg backend) and writes a PNG."""

from __future__ import annotations

from pathlib import Path

__all__ = ["_pyplot", "_save_png"]


def _pyplot():
    """``matplotlib.pyplot`` with the non-interactive Agg backend.

    Raises
    ------
    ImportError
        matplotlib is missing, naming the pip extra ``footqp[plot]``.
    """
    try:
        import matplotlib
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(
            'plotting needs matplotlib: pip install "footqp[plot]"'
        ) from exc
    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _save_png(fig, path, *, dpi: int = 120, tight: bool = True) -> Path:
    """Lay out ``fig`` and write it as a PNG, atomically; the path written.

    The parent folders are made; the image goes to a temporary file beside the
    target, renamed over it only once complete (an interrupted run never leaves
    a truncated PNG).  :mod:`footqp._atomic`: a symlink is written through, a
    device or FIFO written into, a new file gets ``0o666`` less the umask and a
    replaced one keeps its mode.
    """
    from .._atomic import atomic_output

    if tight:
        fig.tight_layout()
    out = Path(path)
    with atomic_output(out, "wb", make_parents=True) as fh:
        fig.savefig(fh, dpi=dpi, format="png")
    return out
