"""Many load cases of one foot at once: batched assembly and exact batched solves.

:func:`solve_many` is :func:`footqp.solve` (with the exact active-set backend)
vectorised over a batch of load cases: the compliance is assembled for the
whole batch (one joint term per joint, scaled by each case's alpha), the ray
angles, aponeurosis terms and floor tilt per case, and the QPs are solved by
:func:`footqp.solvers.batch.solve_batch`, in chunks so memory stays bounded.
When every case shares heel height and alpha (the foot is fixed, only beta and
the heel share or moment vary) the KKT inverses are cached per active set.  When
each case has its own foot (one alpha for all joints, ``"paper"`` kinematics) the
Hessians are never stacked: :func:`footqp.solvers.batch.solve_family` builds each
row's (the arithmetic of :func:`footqp.assembly.case_hessians`), applies the
determinacy rule of :func:`footqp.formulation.determinate` and solves it in one
compiled pass.  :func:`solve_many` preallocates the whole batch's arrays and each
chunk is solved into its rows (no per-chunk copies).

Every answer carries its KKT residual; an answer above ``tolerance`` is an
error, never a number.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from .assembly import (
    _memo,
    _ray_scale,
    case_hessians,
    check_supports,
    contact_linear,
    floor_offsets,
    foot_terms,
    moment_arms,
    ray_angles,
)
from .compliance import DEFAULT_QUADRATURE_POINTS, joint_alphas
from .errors import IndeterminateError, LoadCaseError, SolverError
from .formulation import (
    _FORCE_ROW,
    _Z_FORCE,
    DETERMINACY_THRESHOLD,
    determinate,
    moment_equality,
    null_basis,
)
from .formulation import _INDETERMINATE as INDETERMINATE_MESSAGE
from .loadcase import KINEMATICS, METATARSAL_MODELS, METATARSALS
from .parameters import N_RAYS, FootParameters
from .problem import EXACT_TOLERANCE, check_tolerance
from .solvers.batch import BatchKKT, SharedKKT, solve_batch, solve_family

__all__ = ["BatchSolution", "iter_solve_many", "solve_many"]

DEFAULT_CHUNK = 4096
#: The two values of :attr:`BatchSolution.status`.
_STATUS_TEXT = np.array(["solved", "solved-fallback"], dtype=object)
_STATUS_TEXT.setflags(write=False)
#: Largest accepted KKT residual per case (relative: :class:`footqp.problem.KKTResiduals`).
BATCH_TOLERANCE = EXACT_TOLERANCE


@dataclass(frozen=True, eq=False)
class BatchSolution:
    """Results of many load cases, one row per case (non-dimensional, as the paper).

    Attributes
    ----------
    R, T, gap, slack
        ``(N, 5)``: head reactions, aponeurosis forces, head lift-off gaps and band
        slacks (see :class:`footqp.ContactSolution`).
    M, R0
        ``(N,)``: talus moment and heel reaction.
    floor
        ``(N,)``: floor height (heel share given / heel up) or floor rotation about
        the heel (moment given).
    heel_gap
        ``(N,)``: heel height above the floor (moment given), else NaN.
    residual
        ``(N,)``: max KKT residual of each answer.
    iterations
        ``(N,)``: active-set solves per case.
    fallback
        ``(N,)``: the case needed the single-QP method.
    """

    R: np.ndarray
    T: np.ndarray
    M: np.ndarray
    R0: np.ndarray
    gap: np.ndarray
    slack: np.ndarray
    floor: np.ndarray
    heel_gap: np.ndarray
    residual: np.ndarray
    iterations: np.ndarray
    fallback: np.ndarray
    #: Per-case Jacobians (:class:`footqp.sensitivity.BatchJacobian`) when
    #: ``solve_many(..., jacobian=...)`` asked for them, else ``None``.
    jacobian: object = None

    def __len__(self) -> int:
        return self.R.shape[0]

    @property
    def status(self) -> np.ndarray:
        """Per case: ``"solved"`` or ``"solved-fallback"`` (an object array of the two
        shared strings: 8 bytes a row, not the 60 of a ``<U15`` array)."""
        return _STATUS_TEXT[np.asarray(self.fallback, dtype=np.intp)]

    def columns(self, scale) -> dict[str, np.ndarray]:
        """Result columns for a table, each in the unit its name says.

        ``R1..R5``, ``T1..T5``, ``R0`` (forces / W), ``M`` (moment / W L), then
        ``gap1_cm..gap5_cm``, ``slack1_cm..slack5_cm``, ``floor_height_cm`` (rise of
        the floor plane at head 1; NaN when the moment is given),
        ``floor_rotation_rad`` (rotation of the floor about the heel contact, the
        multiplier of the moment equality ``sum (d_j - x_R) R_j = M - x_R``: a
        length over a length, a small angle in radians; NaN unless the moment is
        given), ``heel_gap_cm`` (NaN unless the moment is given), ``kkt_residual``
        (non-dimensional) and ``status`` (the units of ``footqp.sweep.UNITS``).

        Parameters
        ----------
        scale
            The foot length ``L`` for the lengths: a :class:`~footqp.FootParameters`,
            a :class:`~footqp.units.Scales` or ``L`` in cm.
        """
        length_cm = float(getattr(scale, "foot_length_cm", scale))
        out: dict[str, np.ndarray] = {}
        for name in ("R", "T"):
            for j in range(N_RAYS):
                out[f"{name}{j + 1}"] = getattr(self, name)[:, j]
        out["M"] = self.M
        out["R0"] = self.R0
        for name in ("gap", "slack"):
            scaled = getattr(self, name) * length_cm  # one product, five column views
            for j in range(N_RAYS):
                out[f"{name}{j + 1}_cm"] = scaled[:, j]
        moment_given = ~np.isnan(self.heel_gap)
        out["floor_height_cm"] = np.where(moment_given, np.nan, self.floor * length_cm)
        out["floor_rotation_rad"] = np.where(moment_given, self.floor, np.nan)
        out["heel_gap_cm"] = self.heel_gap * length_cm
        out["kkt_residual"] = self.residual
        out["status"] = self.status
        return out

    @classmethod
    def concatenate(cls, parts: list[BatchSolution]) -> BatchSolution:
        names = [k for k in cls.__dataclass_fields__ if k != "jacobian"]
        out = {k: np.concatenate([getattr(p, k) for p in parts]) for k in names}
        if parts[0].jacobian is not None:
            out["jacobian"] = type(parts[0].jacobian).concatenate([p.jacobian for p in parts])
        return cls(**out)


#: Output arrays from this size on are mapped prefaulted (:func:`_output_array`).
_MAPPED_BYTES = 16 << 20


def _output_array(shape, dtype=float, *, mapped_bytes: int | None = None) -> np.ndarray:
    """An uninitialised array for a whole batch's results.

    From ``mapped_bytes`` on (default :data:`_MAPPED_BYTES`), an anonymous memory map
    with its pages faulted in by the map call itself (``MAP_POPULATE``, Linux): numpy's
    own large arrays ask for transparent huge pages, whose first touch can stall on
    memory compaction (measured here: 0.03 to 1 s for the ~210 MB of a 10^6-case
    batch, against a steady 0.06 s mapped this way).  The array owns the map (its
    ``base``); it is unmapped with the
    last view.  Elsewhere (small arrays, no ``MAP_POPULATE``): ``numpy.empty``.
    """
    import mmap

    dtype = np.dtype(dtype)
    nbytes = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
    populate = getattr(mmap, "MAP_POPULATE", None)
    limit = _MAPPED_BYTES if mapped_bytes is None else mapped_bytes
    if nbytes < max(limit, 1) or populate is None:
        return np.empty(shape, dtype)
    try:
        buf = mmap.mmap(-1, nbytes, flags=mmap.MAP_PRIVATE | mmap.MAP_ANONYMOUS | populate)
    except (OSError, ValueError):  # pragma: no cover - no map for it: numpy's allocator
        return np.empty(shape, dtype)
    return np.frombuffer(buf, dtype=dtype).reshape(shape)


#: The solver's arrays :func:`solve_many` preallocates for the whole batch.
_KKT_OUT = ("x", "y", "z", "w", "residual", "iterations", "fallback")

#: Most shared KKT caches (one per foot: heel height and alpha) kept across chunks.
_FEET_CACHED = 256


def _solve_by_foot(hessian, feet, first, which, q, A, b, G, hh, cache, out=None,
                   retry_above=None) -> BatchKKT:
    """Solve the rows of each distinct foot with that foot's shared KKT inverses (one
    foot: into ``out``, as :func:`footqp.solvers.batch.solve_batch`)."""
    if which.min() == which.max():  # one foot: its rows in order
        order, cuts = np.arange(len(which)), np.zeros(0, np.intp)
    else:
        order = np.argsort(which, kind="stable")
        cuts = np.flatnonzero(np.diff(which[order])) + 1
    parts = []
    for rows in np.split(order, cuts):
        g = int(which[rows[0]])
        key = feet[g].tobytes()
        shared = cache.get(key)
        if shared is None:
            if len(cache) >= _FEET_CACHED:
                cache.clear()  # bounded memory
            P = hessian(first[g : g + 1])[0]
            shared = cache[key] = SharedKKT(P, A, G)
        if len(rows) == q.shape[0]:  # one foot: its rows in order, nothing to regroup
            return solve_batch(shared.P, q, A, b, G, hh, shared=shared, out=out,
                               retry_above=retry_above)
        parts.append((rows, solve_batch(shared.P, q[rows], A, b[rows], G, hh[rows],
                                        shared=shared, retry_above=retry_above)))
    m = q.shape[0]
    out = {}
    for name in ("x", "y", "z", "w", "bounds", "ineq", "residual", "iterations", "fallback"):
        sample = getattr(parts[0][1], name)
        arr = np.empty((m, *sample.shape[1:]), dtype=sample.dtype)
        for rows, res in parts:
            arr[rows] = getattr(res, name)
        out[name] = arr
    return BatchKKT(**out)


def _check_determinate(hessians, a, which, offset: int) -> None:
    """:class:`IndeterminateError` naming the first row whose foot (``hessians[which]``)
    leaves the forces undetermined (:func:`footqp.formulation.determinate`)."""
    ok = determinate(hessians, a)[which]
    if not ok.all():
        i = int(np.argmin(ok))
        raise IndeterminateError(f"row {offset + i}: {INDETERMINATE_MESSAGE}")


def _null_basis(a) -> np.ndarray:
    """The null-space basis :func:`footqp.formulation.determinate` uses for row ``a``."""
    return _Z_FORCE if np.array_equal(a, _FORCE_ROW) else null_basis(a)


def _numbers(name: str, value) -> np.ndarray:
    """``value`` as a float array; booleans and strings are not numbers (as in LoadCase)."""
    raw = np.asarray(value)
    if raw.dtype.kind in "bUSV" or (raw.dtype.kind == "O" and any(
            isinstance(v, (bool, np.bool_, str, bytes)) for v in raw.ravel())):
        shown = value if raw.size <= 5 else f"{raw.size} values"
        raise LoadCaseError(name, shown, "must be numbers, not booleans or strings")
    return np.asarray(raw, dtype=float)


def _column(name: str, value) -> np.ndarray:
    arr = _numbers(name, value)
    if arr.ndim > 1:
        raise LoadCaseError(name, value, "must be a number or a 1-D array")
    return arr


def _check_rows(name: str, bad: np.ndarray, values: np.ndarray, reason: str, offset: int):
    if np.any(bad):
        i = int(np.argmax(bad))
        raise LoadCaseError(name, float(values[i]), f"row {offset + i}: {reason}")


def _prepare_inputs(heel_height_cm, beta_deg, alpha_deg, heel_load, moment, joint_alpha_deg,
                    floor_offset_cm=None):
    cols = {
        "heel_height_cm": _column("heel_height_cm", heel_height_cm),
        "beta_deg": _column("beta_deg", beta_deg),
    }
    if joint_alpha_deg is None:
        cols["alpha_deg"] = _column("alpha_deg", alpha_deg)
    if heel_load is not None and moment is not None:
        raise LoadCaseError("moment", "...", "give either heel_load or moment, not both")
    if heel_load is not None:
        cols["heel_load"] = _column("heel_load", heel_load)
    if moment is not None:
        cols["moment"] = _column("moment", moment)
    sizes = {k: v.size for k, v in cols.items() if v.ndim == 1}
    if joint_alpha_deg is not None:
        ja = _numbers("joint_alpha_deg", joint_alpha_deg)
        if ja.ndim == 2:
            sizes["joint_alpha_deg"] = ja.shape[0]
    if floor_offset_cm is not None:
        fo = _numbers("floor_offset_cm", floor_offset_cm)
        if fo.ndim not in (1, 2) or fo.shape[-1] != N_RAYS:
            raise LoadCaseError("floor_offset_cm", fo.shape,
                                "must be (5,) or (N, 5): one support height per head (cm)")
        if fo.ndim == 2:
            sizes["floor_offset_cm"] = fo.shape[0]
    n = max(sizes.values(), default=1)
    if n == 0:  # an empty batch is a caller's slip (a filtered-out table), not a result
        k = next(iter(sizes))
        raise LoadCaseError(k, "0 values", "no load cases: every column is empty (give at "
                            "least one row)")
    for k, s in sizes.items():
        if s != n:
            raise LoadCaseError(k, f"{s} values", f"all columns need the same length ({n})")
    cols = {k: np.broadcast_to(v, (n,)) for k, v in cols.items()}
    return n, cols


def iter_solve_many(
    params: FootParameters,
    *,
    heel_height_cm=0.0,
    beta_deg=0.0,
    alpha_deg=None,
    joint_alpha_deg=None,
    heel_load=None,
    moment=None,
    floor_offset_cm=None,
    metatarsals: str = "flexible",
    kinematics: str = "paper",
    metatarsal_model: str = "printed",
    chunk_size: int = DEFAULT_CHUNK,
    tolerance: float = BATCH_TOLERANCE,
    n_points: int = DEFAULT_QUADRATURE_POINTS,
    jacobian=None,
) -> Iterator[BatchSolution]:
    """Like :func:`solve_many`, yielding one :class:`BatchSolution` per chunk.

    Use it to stream a large sweep to disk with memory bounded by ``chunk_size``.
    Inputs are validated chunk by chunk: a bad row raises
    :class:`~footqp.errors.LoadCaseError` naming the row and column after the
    chunks before it have been yielded.
    """
    yield from _iter_chunks(
        params,
        heel_height_cm=heel_height_cm,
        beta_deg=beta_deg,
        alpha_deg=alpha_deg,
        joint_alpha_deg=joint_alpha_deg,
        heel_load=heel_load,
        moment=moment,
        floor_offset_cm=floor_offset_cm,
        metatarsals=metatarsals,
        kinematics=kinematics,
        metatarsal_model=metatarsal_model,
        chunk_size=chunk_size,
        tolerance=tolerance,
        n_points=n_points,
        jacobian=jacobian,
    )


def _iter_chunks(
    params: FootParameters,
    *,
    heel_height_cm=0.0,
    beta_deg=0.0,
    alpha_deg=None,
    joint_alpha_deg=None,
    heel_load=None,
    moment=None,
    floor_offset_cm=None,
    metatarsals: str = "flexible",
    kinematics: str = "paper",
    metatarsal_model: str = "printed",
    chunk_size: int = DEFAULT_CHUNK,
    tolerance: float = BATCH_TOLERANCE,
    n_points: int = DEFAULT_QUADRATURE_POINTS,
    jacobian=None,
    out: dict | None = None,
) -> Iterator[BatchSolution]:
    """:func:`iter_solve_many`; with ``out`` (whole-batch arrays ``x, y, z, w,
    residual, iterations, fallback, M, R0, floor, heel_gap`` of :func:`solve_many`) each
    chunk is solved into its rows of those arrays and yielded as views of them."""
    if not isinstance(params, FootParameters):
        raise TypeError(f"params must be FootParameters, got {type(params).__name__}")
    for name, value, allowed in (
        ("metatarsals", metatarsals, METATARSALS),
        ("kinematics", kinematics, KINEMATICS),
        ("metatarsal_model", metatarsal_model, METATARSAL_MODELS),
    ):
        if value not in allowed:
            raise LoadCaseError(name, value, f"must be one of {allowed}")
    if not isinstance(chunk_size, (int, np.integer)) or chunk_size < 1:
        raise ValueError(f"chunk_size must be a positive integer, got {chunk_size!r}")
    tolerance = check_tolerance(tolerance)
    n, cols = _prepare_inputs(
        heel_height_cm, beta_deg, alpha_deg, heel_load, moment, joint_alpha_deg,
        floor_offset_cm,
    )
    offsets = None
    if floor_offset_cm is not None:
        offsets = _numbers("floor_offset_cm", floor_offset_cm)
        # one (5,) row of supports for the whole batch stays one row: it is checked once
        # and broadcast by floor_offsets (a sweep's default, no supports, is this case)
        if offsets.ndim != 1:
            offsets = np.broadcast_to(offsets, (n, N_RAYS))
    names = params.joint_names
    if joint_alpha_deg is not None:
        ja = _numbers("joint_alpha_deg", joint_alpha_deg)
        if ja.shape[-1] != len(names):
            raise LoadCaseError(
                "joint_alpha_deg", ja.shape, f"needs {len(names)} columns (joints {list(names)})"
            )
        joint_alpha = np.broadcast_to(ja, (n, len(names)))
    else:
        a = cols["alpha_deg"]
        if np.all(np.isnan(a)) and params.joint_alpha_deg_per_WL is not None:
            joint_alpha = np.broadcast_to(np.rad2deg(joint_alphas(params, None)), (n, len(names)))
        else:
            joint_alpha = None  # one alpha per case, in cols["alpha_deg"]

    # The case-independent terms (unit joint terms for alpha = 1 rad per unit moment,
    # eqs. 9-11, bones, aponeurosis, scales), computed once per parameter set.
    terms = foot_terms(params, metatarsals, metatarsal_model, n_points)
    span = terms.span_cm
    x0 = terms.head_x
    xR = terms.heel_arm
    k, v = terms.stiffness, terms.windlass
    mode_moment = moment is not None
    # KKT inverses per foot (heel height, alpha), kept with the parameter set across
    # calls: a foot solved before needs none recomputed (bounded: _FEET_CACHED)
    shared_cache: dict[bytes, SharedKKT] = _memo(params).setdefault(
        ("shared_kkt", metatarsals, metatarsal_model, int(n_points), kinematics, mode_moment),
        {})
    jac_inputs = None
    if jacobian is not None:
        from .sensitivity import parse_batch_inputs

        jac_inputs = parse_batch_inputs(params, jacobian, moment=mode_moment,
                                        heel_load="heel_load" in cols)

    flat = np.zeros((min(n, int(chunk_size)), N_RAYS))  # theta of heel-down rows
    flat.setflags(write=False)
    for start in range(0, n, int(chunk_size)):
        stop = min(n, start + int(chunk_size))
        sl = slice(start, stop)
        m = stop - start
        dest = None if out is None else {k: v[sl] for k, v in out.items()}
        into = None if dest is None else {k: dest[k] for k in _KKT_OUT}
        h = np.asarray(cols["heel_height_cm"][sl], float)
        beta = np.asarray(cols["beta_deg"][sl], float)
        for name, arr in (("heel_height_cm", h), ("beta_deg", beta)):
            _check_rows(name, ~np.isfinite(arr), arr, "must be finite", start)
        _check_rows("heel_height_cm", h < 0, h, "must be >= 0", start)
        _check_rows("beta_deg", np.abs(beta) >= 45, beta, "must lie in (-45, 45)", start)
        if params.heel_angle_rule == "sin":
            _check_rows("heel_height_cm", h >= span.min(), h,
                        f"must be below the heel-to-head distance {span.min():.3f} cm", start)
        if joint_alpha is None:
            a = np.asarray(cols["alpha_deg"][sl], float)
            _check_rows("alpha_deg", ~np.isfinite(a), a,
                        "must be finite (or give joint_alpha_deg)", start)
            _check_rows("alpha_deg", a < 0, a, "must be >= 0", start)
            all_rigid = a == 0
        else:
            a = np.asarray(joint_alpha[sl], float)
            bad = ~np.isfinite(a).all(axis=1) | (a < 0).any(axis=1)
            _check_rows("joint_alpha_deg", bad, np.nanmax(np.abs(a), axis=1),
                        "must be finite and >= 0", start)
            all_rigid = (a == 0).all(axis=1)
        if metatarsals == "rigid" and np.any(all_rigid):
            i = int(np.argmax(all_rigid))
            raise IndeterminateError(
                f"row {start + i}: rigid metatarsals with rigid joints (alpha = 0): the load "
                "distribution among the heads is undetermined"
            )
        if mode_moment or "heel_load" in cols:
            key = "moment" if mode_moment else "heel_load"
            r = np.asarray(cols[key][sl], float)
            _check_rows(key, ~np.isfinite(r), r, "must be finite", start)
            _check_rows(key, h > 0, h, f"a prescribed {key.replace('_', ' ')} needs the "
                        "heel down (heel_height_cm = 0)", start)
        if "heel_load" in cols:
            r0 = np.asarray(cols["heel_load"][sl], float)
            _check_rows("heel_load", (r0 < 0) | (r0 >= 1), r0, "must lie in [0, 1)", start)
        else:
            r0 = np.zeros(m)

        # heel down on every row (a fixed foot's batch): theta = arcsin(0) = 0 exactly;
        # one heel height for the chunk (a grid's slow axis): one row's angles, repeated
        h_one = h.min() == h.max()
        if not h.any():
            theta = flat[:m]
        elif h_one:
            theta = np.repeat(ray_angles(params, h[:1]), m, axis=0)
        else:
            theta = ray_angles(params, h)
        cos_theta = None
        support = None
        if offsets is not None:
            # (5,): the same supports on every row, checked as one row
            support = np.asarray(offsets[sl] if offsets.ndim == 2 else offsets[None], float)
            rows_s = support.shape[0]
            bad = ~np.isfinite(support).all(axis=1)
            first_bad = support[np.arange(rows_s),
                                np.argmax(~np.isfinite(support), axis=1)]
            _check_rows("floor_offset_cm", bad, first_bad, "must be finite", start)
            low = support.min(axis=1)
            _check_rows("floor_offset_cm", low < 0, low,
                        "a support height must be >= 0 (for a recess, raise the others)", start)
            _check_rows("floor_offset_cm", low > 0, low,
                        "a support under every head lifts the whole forefoot off the floor "
                        "plane (see LoadCase.floor_offset_cm); give the heights above the "
                        "lowest support (its value 0)", start)
            check_supports(params, support, first_row=start)
            if rows_s != m:
                support = support[0]  # broadcast over the rows by floor_offsets
        q = contact_linear(floor_offsets(params, beta, support), theta, k, v)
        ones = np.concatenate([np.ones(N_RAYS), np.zeros(N_RAYS)])
        if mode_moment:
            # heel down: theta = 0, so the moment arms are d_j = x_0j for every row
            A, target = moment_equality(x0, xR, np.asarray(cols["moment"][sl], float),
                                        first_row=start)
            b = target[:, None]
            G = ones[None, :]
            hh = np.ones((m, 1))
        else:
            A = ones[None, :]
            b = (1.0 - r0)[:, None]
            G = np.zeros((0, 2 * N_RAYS))
            hh = np.zeros((m, 0))

        def hessian(rows, alpha_deg=a, theta=theta):
            """Hessians of the given rows (one per row), eq. (12) then P'GP: the
            arithmetic of :func:`footqp.assemble` (:func:`case_hessians`)."""
            return case_hessians(terms, np.deg2rad(alpha_deg[rows]), theta[rows], kinematics)

        # Rows that share heel height and alpha share the Hessian: solve each such
        # foot with cached KKT inverses (grids repeat a foot over many betas).
        limit = max(1, m // 32)
        if h_one and (a == a[0]).all():  # one foot: no sorting needed
            few, first, which = True, np.array([0]), np.zeros(m, np.intp)
            feet = np.column_stack([h[:1], a[:1].reshape(1, -1)])
        else:
            few = np.unique(h).size <= limit and (
                a.ndim == 2 or np.unique(a).size <= limit
            )  # cheap 1-D checks first: random cases skip the row-wise unique below
            if few:
                keys = np.column_stack([h, a.reshape(m, -1)])
                feet, first, which = np.unique(keys, axis=0, return_index=True,
                                               return_inverse=True)
                few = len(feet) <= limit
        if few:
            which = which.reshape(-1)
            # the one determinacy rule (footqp.formulation.determinate), per distinct foot;
            # a foot with cached KKT inverses passed it before (same foot, same equality row)
            if not all(f.tobytes() in shared_cache for f in feet):
                _check_determinate(hessian(first), A[0], which, start)
            res = _solve_by_foot(hessian, feet, first, which, q, A, b, G, hh,
                                 shared_cache, into, tolerance)
            hess = None
        elif a.ndim == 1 and kinematics == "paper" and jac_inputs is None:
            # a Hessian per row, never stacked: assembled (case_hessians' arithmetic),
            # checked (formulation.determinate's rule) and solved row by row, compiled
            cos_theta = np.cos(theta)  # kept for the moment arms below
            res, bad_row = solve_family(
                terms.units_sum[100:], terms.bone_flat[100:], terms.inv_stiffness_diag,
                np.deg2rad(a), _ray_scale(cos_theta), _null_basis(A[0]),
                DETERMINACY_THRESHOLD, q, A, b, G, hh, out=into, retry_above=tolerance)
            if res is None:
                raise IndeterminateError(f"row {start + bad_row}: {INDETERMINATE_MESSAGE}")
            hess = None
        else:
            hess = hessian(slice(None))
            _check_determinate(hess, A[0], np.arange(m), start)
            res = solve_batch(hess, q, A, b, G, hh, out=into, retry_above=tolerance)
        bad = ~(res.residual <= tolerance)
        if np.any(bad):
            i = int(np.argmax(bad))
            raise SolverError(
                "active-set (batch)", f"row {start + i}: KKT residual {res.residual[i]:.1e} "
                f"> {tolerance:.0e}"
            )
        if into is not None and res.x is not into["x"]:  # solved elsewhere: copied in
            for field in _KKT_OUT:  # not `k`: that name holds the stiffness above
                into[field][...] = getattr(res, field)
            res = BatchKKT(bounds=res.bounds, ineq=res.ineq, **into)
        if dest is None:
            dest = {"M": np.empty(m), "R0": np.empty(m), "floor": np.empty(m),
                    "heel_gap": np.empty(m)}
        R, T = res.x[:, :N_RAYS], res.x[:, N_RAYS:]
        M, R0, floor, heel_gap = dest["M"], dest["R0"], dest["floor"], dest["heel_gap"]
        np.negative(res.y[:, 0], out=floor)
        if mode_moment:
            np.subtract(1.0, R.sum(axis=1), out=R0)
            M[...] = cols["moment"][sl]
            heel_gap[...] = res.z[:, 0]
        else:
            R0[...] = r0
            if not h.any():  # heel down: d_j = x_0j
                arms = x0
            elif cos_theta is not None:  # moment_arms(params, theta), its cosines reused
                arms = terms.head_x * cos_theta - terms.talus_y * np.sin(theta)
            elif h_one:  # one heel height: one row's arms, repeated
                arms = np.repeat(moment_arms(params, theta[:1]), m, axis=0)
            else:
                arms = moment_arms(params, theta)
            if arms.ndim == 1:  # one set of arms for the chunk (heel down)
                np.einsum("nj,j->n", R, arms, out=M)
            else:
                np.einsum("nj,nj->n", arms, R, out=M)
            M += xR * R0
            heel_gap[...] = np.nan
        jac = None
        if jac_inputs is not None:
            from .sensitivity import batch_jacobian, batch_rows

            if hess is None:  # one Hessian per foot, from the shared caches
                per_foot = [shared_cache[f.tobytes()].P if f.tobytes() in shared_cache
                            else hessian(first[g:g + 1])[0] for g, f in enumerate(feet)]
                hess = per_foot[0] if len(feet) == 1 else np.stack(per_foot)[which.reshape(-1)]
            alpha_rad = np.deg2rad(a if a.ndim == 2 else np.repeat(a[:, None], len(names), 1))
            per_row = None if support is None else np.broadcast_to(support, (m, N_RAYS))
            rows = batch_rows(
                params, kinematics=kinematics, metatarsals=metatarsals,
                metatarsal_model=metatarsal_model, n_points=n_points, heel_height_cm=h,
                beta_deg=beta, alpha_rad=alpha_rad, support_cm=per_row, moment_mode=mode_moment,
                r0=r0, theta=theta, xR=xR, res=res, P=hess, A=A, G=G, h=hh, R0=R0,
                shared=shared_cache.get(feet[0].tobytes()) if few and len(feet) == 1 else None,
            )
            jac = batch_jacobian(jac_inputs, rows, first_row=start)
        yield BatchSolution(
            R=R, T=T, M=M, R0=R0, gap=res.w[:, :N_RAYS], slack=res.w[:, N_RAYS:],
            floor=floor, heel_gap=heel_gap, residual=res.residual,
            iterations=res.iterations, fallback=res.fallback, jacobian=jac,
        )


def solve_many(params: FootParameters, **kwargs) -> BatchSolution:
    """Solve many load cases of one foot exactly (vectorised, certified).

    Parameters
    ----------
    params
        The foot.
    heel_height_cm, beta_deg, alpha_deg, heel_load, moment
        Numbers or 1-D arrays of one length ``N`` (broadcast): one load case per
        row, as in :class:`footqp.LoadCase`.  ``alpha_deg`` is one alpha for all
        joints of a case; ``joint_alpha_deg`` ``(N, J)`` or ``(J,)`` gives one per
        joint (``params.joint_names`` order).  ``heel_load`` / ``moment`` need the
        heel down.
    floor_offset_cm
        ``(N, 5)`` or ``(5,)``: support heights under the heads, cm, as
        :class:`footqp.LoadCase` ``floor_offset_cm`` (each row ``>= 0``, lowest 0).
    jacobian
        Input names as :func:`footqp.jacobian` ``wrt``: the result's ``jacobian``
        is then a :class:`footqp.sensitivity.BatchJacobian`, ``(N, 12, k)``
        derivatives of every case, computed stacked (no per-case loop).
    metatarsals, kinematics, metatarsal_model
        Shared by the batch (group a mixed table by them).
    chunk_size
        Cases per vectorised block (memory ~ 2 kB per case in flight).
    tolerance
        Largest accepted KKT residual per case.

    Returns
    -------
    BatchSolution
        The same answers as :func:`footqp.solve` one at a time (to rounding).

    Raises
    ------
    LoadCaseError, InfeasibleLoadError, IndeterminateError
        A bad row, named with its index and column.
    SolverError
        A case whose answer fails its KKT certificate.
    """
    try:  # the number of cases, to fill preallocated outputs chunk by chunk
        n = _prepare_inputs(
            kwargs.get("heel_height_cm", 0.0), kwargs.get("beta_deg", 0.0),
            kwargs.get("alpha_deg"), kwargs.get("heel_load"), kwargs.get("moment"),
            kwargs.get("joint_alpha_deg"), kwargs.get("floor_offset_cm"))[0]
    except Exception:  # bad inputs: iter_solve_many raises the error, in its order
        n = None
    if n is None:
        return BatchSolution.concatenate(list(iter_solve_many(params, **kwargs)))
    # The whole batch's arrays, preallocated: each chunk is solved into its rows (the
    # kernels write there), no per-chunk arrays to copy or concatenate afterwards.
    n_ineq = 1 if kwargs.get("moment") is not None else 0
    width = 2 * N_RAYS
    shapes = {"x": (n, width), "y": (n, 1), "z": (n, n_ineq), "w": (n, width), "residual": (n,),
              "iterations": (n,), "fallback": (n,), "M": (n,), "R0": (n,), "floor": (n,),
              "heel_gap": (n,)}
    types = {"iterations": np.int32, "fallback": np.bool_}
    out = {k: _output_array(v, types.get(k, np.float64)) for k, v in shapes.items()}
    jacobians = []
    pos = 0
    for part in _iter_chunks(params, out=out, **kwargs):
        if getattr(part, "jacobian", None) is not None:
            jacobians.append(part.jacobian)
        pos += len(part)
    if pos != n:  # pragma: no cover - iter_solve_many yields every row once
        raise RuntimeError(f"solve_many: {pos} rows solved for {n} cases")
    x, w = out["x"], out["w"]
    return BatchSolution(
        R=x[:, :N_RAYS], T=x[:, N_RAYS:], M=out["M"], R0=out["R0"], gap=w[:, :N_RAYS],
        slack=w[:, N_RAYS:], floor=out["floor"], heel_gap=out["heel_gap"],
        residual=out["residual"], iterations=out["iterations"], fallback=out["fallback"],
        jacobian=type(jacobians[0]).concatenate(jacobians) if jacobians else None,
    )
