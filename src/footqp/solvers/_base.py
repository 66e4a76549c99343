"""What every backend returns, and the named accuracy settings."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["ACCURACIES", "SolverResult", "tolerance_of"]

#: Named accuracy settings: the absolute/relative tolerance passed to a backend
#: (``None``: the backend's own default).
ACCURACIES: dict[str, float | None] = {"low": 1e-3, "default": None, "high": 1e-9}


def tolerance_of(accuracy: str | float) -> float | None:
    """The tolerance of a named setting, or a float given directly."""
    if isinstance(accuracy, str):
        if accuracy not in ACCURACIES:
            raise ValueError(f"accuracy must be one of {list(ACCURACIES)} or a float")
        return ACCURACIES[accuracy]
    tol = float(accuracy)
    if not (tol > 0 and np.isfinite(tol)):
        raise ValueError(f"tolerance must be a positive number, got {accuracy!r}")
    return tol


@dataclass(frozen=True, eq=False)
class SolverResult:
    """A backend's answer to a :class:`~footqp.problem.QuadraticProgram`.

    Multipliers follow :mod:`footqp.problem`'s sign convention
    (``P x + q + A'y + G'z - w = 0``, ``z, w >= 0``); ``None`` where the backend
    does not give them (the certificate then recovers them from ``x``).

    Attributes
    ----------
    x, y, z, w
        Primal point; equality, inequality and lower-bound multipliers.
    success
        The backend reports a solution (its own status says solved).
    status
        The backend's status, as text.
    solver
        Registry name, e.g. ``"qpsolvers:daqp"``.
    setup_time, solve_time
        Seconds spent building the backend's problem and solving it.
    iterations
        Backend iterations, where reported.
    info
        Anything else the backend reports.
    """

    x: np.ndarray | None
    y: np.ndarray | None
    z: np.ndarray | None
    w: np.ndarray | None
    success: bool
    status: str
    solver: str
    setup_time: float = 0.0
    solve_time: float = 0.0
    iterations: int | None = None
    info: dict = field(default_factory=dict)
