"""The contact QP as data: a JSON or ``.npz`` file any solver can read.

A file holds one :class:`~footqp.problem.QuadraticProgram` in footqp's standard form
(``docs/qp.md``)::

    minimise    1/2 x'Px + q'x
    subject to  A x = b,  G x <= h,  x >= lb

with multipliers ``y`` (free), ``z >= 0``, ``w >= 0`` and stationarity
``P x + q + A'y + G'z - w = 0``.  Both formats carry the same header: a format
tag and version, the problem name, the variable names with their units and
meaning, the meaning and units of every multiplier, and the scales ``W`` (N) and
``L`` (cm) that turn the non-dimensional numbers into newtons and centimetres.

The round trip is exact: JSON writes every float as its shortest repr (which
reads back to the same double), ``.npz`` stores the arrays as they are.  Files
are written atomically (a temporary file beside the target, renamed on success).
"""

from __future__ import annotations

import dataclasses
import io
import json
import os
import re
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .errors import FootqpError
from .parameters import N_RAYS
from .problem import QuadraticProgram

__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "ProblemFileError",
    "contact_problem_header",
    "load_problem",
    "save_problem",
]

#: Format tag written in every file.
FORMAT = "footqp.qp"
#: Version of the file layout; :func:`load_problem` refuses newer ones.
FORMAT_VERSION = 1
FORMATS = ("json", "npz")

STANDARD_FORM = "minimise 1/2 x'Px + q'x subject to A x = b, G x <= h, x >= lb"
KKT_CONDITIONS = ("P x + q + A'y + G'z - w = 0; A x = b; z >= 0 complementary to h - G x >= 0;"
                  " w >= 0 complementary to x - lb >= 0")
_ARRAYS = ("P", "q", "A", "b", "G", "h", "lb")
_FORCE = re.compile(r"^([RT])([1-9][0-9]*)$")


class ProblemFileError(FootqpError, ValueError):
    """A problem file (or a format name) that footqp cannot read or write."""


# ------------------------------------------------------------------ the header
def _variable_entry(name: str) -> dict[str, Any]:
    m = _FORCE.match(name)
    if m is None:
        return {"name": name, "unit": None, "meaning": None}
    j = m.group(2)
    if m.group(1) == "R":
        meaning = f"reaction of the floor on metatarsal head {j} (eq. 1)"
    else:
        meaning = f"force in plantar aponeurosis band {j} (eq. 4)"
    return {"name": name, "unit": "W", "meaning": meaning}


def contact_problem_header(foot) -> dict[str, Any]:
    """What the rows and multipliers of ``foot.contact_problem`` mean (JSON-ready).

    Parameters
    ----------
    foot
        A :class:`footqp.AssembledFoot`.

    Returns
    -------
    dict
        ``multipliers`` (one entry per ``y``, ``z`` and ``w`` component: the
        constraint row, the multiplier's physical meaning and unit), ``scales``
        and ``case``.
    """
    n = N_RAYS
    if foot.case.prescribes_moment:
        y = [{"row": "sum_j (d_j - x_R) R_j = M - x_R (eq. 2 with R_0 = 1 - sum R)",
              "meaning": "-y is the rotation of the floor about the heel contact: the floor "
                         "under head j rises -y (d_j - x_R)",
              "unit": "rad (L / L)"}]
        z = [{"row": "sum_j R_j <= 1 (R_0 >= 0)",
              "meaning": "z is the height of the heel above the floor (0 while it carries "
                         "load)",
              "unit": "L"}]
    else:
        y = [{"row": "sum_j R_j = 1 - R_0 (eq. 1)",
              "meaning": "-y is the height of the floor plane at head 1 (lambda): every "
                         "loaded head sits on it",
              "unit": "L"}]
        z = []
    w = [{"row": f"R{j} >= 0", "meaning": f"height of head {j} above the floor plane "
          "(lift-off gap, 0 while it carries load)", "unit": "L"} for j in range(1, n + 1)]
    w += [{"row": f"T{j} >= 0", "meaning": f"slack of aponeurosis band {j} (0 while it is "
           "taut)", "unit": "L"} for j in range(1, n + 1)]
    case = foot.case
    return {
        "multipliers": {"y": y, "z": z, "w": w},
        "scales": {"W_N": float(foot.params.total_load_N),
                   "L_cm": float(foot.params.foot_length_cm)},
        "case": {"parameters": foot.params.name, "description": case.describe(),
                 "load_case": _jsonable(dataclasses.asdict(case))},
    }


def _jsonable(value):
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (tuple, list, np.ndarray)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def _header(qp: QuadraticProgram, extra: Mapping[str, Any] | None) -> dict[str, Any]:
    names = list(qp.names) if qp.names else [f"x{i + 1}" for i in range(qp.n)]
    out: dict[str, Any] = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "name": qp.name,
        "standard_form": STANDARD_FORM,
        "kkt": KKT_CONDITIONS,
        "units": "non-dimensional: forces / W, lengths / L, moments / W L",
        "n": qp.n,
        "m_eq": qp.m_eq,
        "m_in": qp.m_in,
        "variables": [_variable_entry(s) for s in names],
        "names_given": bool(qp.names),
    }
    if extra:
        out.update({k: v for k, v in extra.items() if k not in out})
    return out


# ------------------------------------------------------------------- writing
def _format_of(path: Path, fmt: str | None) -> str:
    if fmt is None:
        fmt = path.suffix.lower().lstrip(".")
        if fmt not in FORMATS:
            raise ProblemFileError(
                f"cannot tell the format of {str(path)!r} from its suffix: give format "
                f"'json' or 'npz' (or name the file *.json / *.npz)"
            )
    if fmt not in FORMATS:
        raise ProblemFileError(f"format {fmt!r}: must be 'json' or 'npz'")
    return fmt


def _atomic_write(path: Path, data: bytes) -> None:
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise ProblemFileError(f"cannot write {str(path)!r}: directory {str(parent)!r} "
                               "does not exist")
    fd, tmp = tempfile.mkstemp(dir=parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _dumps(doc: Mapping[str, Any]) -> str:
    """JSON with one key per line, one matrix row or list entry per line."""

    def value(v, pad: str) -> str:
        inner_pad = pad + " "
        if isinstance(v, list) and v and isinstance(v[0], (list, dict)):
            inner = ",\n".join(inner_pad + json.dumps(e, allow_nan=False) for e in v)
            return "[\n" + inner + "\n" + pad + "]"
        if isinstance(v, dict) and v:
            inner = ",\n".join(f"{inner_pad}{json.dumps(k)}: {value(e, inner_pad)}"
                               for k, e in v.items())
            return "{\n" + inner + "\n" + pad + "}"
        return json.dumps(v, allow_nan=False)

    return value(dict(doc), "") + "\n"


def save_problem(qp, path, *, format: str | None = None, name: str | None = None,
                 header: Mapping[str, Any] | None = None) -> Path:
    """Write a QP to ``path`` as JSON or ``.npz`` (atomically).

    Parameters
    ----------
    qp
        A :class:`~footqp.problem.QuadraticProgram`, or a :class:`footqp.AssembledFoot`
        (its ``contact_problem``, with :func:`contact_problem_header` added).
    path
        Target file; its suffix picks the format unless ``format`` is given.
    format
        ``"json"`` or ``"npz"``.
    name
        Problem name to store (default: ``qp.name``).
    header
        Extra JSON-ready entries for the header (kept on a round trip).

    Returns
    -------
    Path
        ``path``.
    """
    from .assembly import AssembledFoot

    extra: dict[str, Any] = {}
    if isinstance(qp, AssembledFoot):
        extra.update(contact_problem_header(qp))
        qp = qp.contact_problem
    if not isinstance(qp, QuadraticProgram):
        raise TypeError(f"qp must be a QuadraticProgram or AssembledFoot, got "
                        f"{type(qp).__name__}")
    if name is not None:
        qp = dataclasses.replace(qp, name=str(name))
    if header:
        extra.update(header)
    path = Path(path)
    fmt = _format_of(path, format)
    head = _header(qp, extra)
    if fmt == "json":
        doc = dict(head)
        for key in _ARRAYS:
            doc[key] = np.asarray(getattr(qp, key)).tolist()
        data = _dumps(doc).encode("utf-8")
    else:
        buf = io.BytesIO()
        np.savez(buf, header=np.array(json.dumps(head, allow_nan=False)),
                 names=np.array(list(qp.names), dtype=str),
                 **{k: np.asarray(getattr(qp, k)) for k in _ARRAYS})
        data = buf.getvalue()
    _atomic_write(path, data)
    return path


# ------------------------------------------------------------------- reading
def _check_header(head: Mapping[str, Any], where: str) -> None:
    if head.get("format") != FORMAT:
        raise ProblemFileError(f"{where}: not a footqp problem file (format "
                               f"{head.get('format')!r}, expected {FORMAT!r})")
    version = head.get("format_version")
    if not isinstance(version, int) or not 1 <= version <= FORMAT_VERSION:
        raise ProblemFileError(f"{where}: format_version {version!r} is not supported "
                               f"(this footqp reads versions 1..{FORMAT_VERSION})")


def _build(arrays: Mapping[str, Any], names, name: str, where: str) -> QuadraticProgram:
    try:
        data = {k: np.asarray(arrays[k], dtype=float) for k in _ARRAYS}
    except KeyError as exc:
        raise ProblemFileError(f"{where}: field {exc.args[0]!r} is missing") from None
    except (TypeError, ValueError) as exc:
        raise ProblemFileError(f"{where}: a matrix field is not numeric ({exc})") from None
    n = data["q"].shape[0] if data["q"].ndim == 1 else -1
    for key in ("A", "G"):
        if data[key].size == 0:
            data[key] = data[key].reshape(0, max(n, 0))
    try:
        return QuadraticProgram(**data, names=tuple(str(s) for s in names), name=str(name))
    except ValueError as exc:
        raise ProblemFileError(f"{where}: {exc}") from None


def load_problem(path, *, with_header: bool = False):
    """Read a problem written by :func:`save_problem` (JSON or ``.npz``, told by content).

    Returns
    -------
    QuadraticProgram
        Bit-for-bit the problem that was saved (or ``(qp, header)`` with
        ``with_header``).

    Raises
    ------
    ProblemFileError
        Not a footqp problem file, an unsupported format version, or bad data
        (the message names the field).
    OSError
        The file cannot be read.
    """
    path = Path(path)
    raw = path.read_bytes()
    where = str(path)
    if raw[:2] == b"PK":  # a zip archive: .npz
        try:
            with np.load(io.BytesIO(raw), allow_pickle=False) as npz:
                files = {k: npz[k] for k in npz.files}
        except (ValueError, OSError) as exc:
            raise ProblemFileError(f"{where}: unreadable .npz ({exc})") from None
        if "header" not in files:
            raise ProblemFileError(f"{where}: field 'header' is missing")
        try:
            head = json.loads(str(files["header"]))
        except json.JSONDecodeError as exc:
            raise ProblemFileError(f"{where}: header is not JSON ({exc})") from None
        _check_header(head, where)
        names = files["names"].tolist() if "names" in files else []
    else:
        try:
            doc = json.loads(raw.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ProblemFileError(f"{where}: neither JSON nor .npz ({exc})") from None
        if not isinstance(doc, dict):
            raise ProblemFileError(f"{where}: not a footqp problem file (not a JSON object)")
        _check_header(doc, where)
        head = {k: v for k, v in doc.items() if k not in _ARRAYS}
        files = doc
        variables = doc.get("variables", [])
        if not isinstance(variables, list) or not all(
            isinstance(v, dict) and isinstance(v.get("name"), str) for v in variables
        ):
            raise ProblemFileError(f"{where}: field 'variables' must be a list of "
                                   "{\"name\": ...} objects")
        names = [v["name"] for v in variables] if head.get("names_given", True) else []
    qp = _build(files, names, head.get("name", ""), where)
    return (qp, head) if with_header else qp
