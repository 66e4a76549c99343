"""Exceptions raised by footqp.

Every error that footqp raises on purpose derives from :class:`FootqpError`, and
the input errors also derive from :class:`ValueError`, so ``except ValueError``
keeps working for code that does not know footqp.
"""

from __future__ import annotations

__all__ = [
    "FootqpError",
    "IndeterminateError",
    "InfeasibleLoadError",
    "LoadCaseError",
    "ParameterError",
    "ProblemDataError",
    "SolverError",
    "SolverNotAvailableError",
    "SolverSettingError",
]


class FootqpError(Exception):
    """Base class of all footqp errors."""


class _FieldError(FootqpError, ValueError):
    """An input error naming its field: ``<what> 'field' = value: reason``."""

    _what = "input"

    def __init__(self, field: str, value: object, reason: str):
        self.field = field
        self.value = value
        self.reason = reason
        super().__init__(f"{self._what} {field!r} = {_short(value)}: {reason}")


class ParameterError(_FieldError):
    """A parameter set has a missing, non-finite, out-of-range or inconsistent value.

    The message names the field and the offending value.
    """

    _what = "parameter"


class LoadCaseError(_FieldError):
    """A load case is invalid (e.g. a heel share with the heel raised)."""

    _what = "load case"


class InfeasibleLoadError(FootqpError, ValueError):
    """The load cannot be balanced by the heel and the heads (the foot would tip)."""


class IndeterminateError(FootqpError, ValueError):
    """The load distribution is not determined by the model (e.g. a rigid foot)."""


class SolverError(FootqpError, RuntimeError):
    """A solver failed or returned an answer that does not pass the KKT certificate."""

    def __init__(self, solver: str, status: str, detail: str = ""):
        self.solver = solver
        self.status = status
        msg = f"solver {solver!r} failed: {status}"
        super().__init__(msg + (f" ({detail})" if detail else ""))


class SolverSettingError(_FieldError):
    """A solver setting (tolerance, accuracy, ...) is invalid; the message names it."""

    _what = "solver setting"


class ProblemDataError(FootqpError, ValueError):
    """A QP or LCP handed to a generic solver is malformed: wrong shape, non-finite,
    a non-symmetric or non-convex Hessian.  The message names the data."""


class SolverNotAvailableError(FootqpError, ValueError):
    """An unknown solver name, or a known solver whose package is not installed."""


def _short(value: object) -> str:
    text = repr(value).replace("\n", " ")  # one line: a numpy repr spans several
    return text if len(text) <= 200 else text[:197] + "..."
