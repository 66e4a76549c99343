"""The one place footqp imports matplotlib (Agg backend) and writes a PNG."""

from __future__ import annotations

import os
import tempfile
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
    a truncated PNG).
    """
    if tight:
        fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fig.savefig(fh, dpi=dpi, format="png")
        os.chmod(tmp, 0o644)  # mkstemp makes it private; a picture is for sharing
        os.replace(tmp, out)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return out
