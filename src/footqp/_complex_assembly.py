"""The assembly of eqs. (2)-(14), (24)-(30), written complex-safe for complex-step derivatives.

:mod:`footqp.sensitivity` differentiates the contact QP's data ``(H, g, A, b)`` and
the moment arms with respect to the parameter set's numeric fields and the heel
height by the complex step: ``f'(p) = Im f(p + i eps) / eps`` is exact to
rounding (no subtraction, unlike a finite difference).  The package's own
assembly converts to ``float`` at every step (validation, :class:`Scales`), so
this module restates it with no conversion, no ``abs``/``max`` and no
``polyfit`` (a conjugating least-squares fit): every operation is analytic.
``tests/test_sensitivity.py`` checks that its real part equals
:func:`footqp.assemble` to rounding, so the two cannot drift apart silently.

Everything is non-dimensional (forces / W, lengths / L) as in the paper.
"""

from __future__ import annotations

import numpy as np

from .parameters import N_RAYS, FootParameters

__all__ = ["foot_level", "hessian_linear", "numeric_values", "row_level"]

_SCALARS = ("total_load_N", "foot_length_cm", "talus_load_y_cm", "heel_x_cm",
            "bone_modulus_Pa", "aponeurosis_modulus_N_per_cm2")
_ARRAYS = ("head_x_cm", "head_z_cm", "metatarsal_base_x_cm", "metatarsal_base_y_cm",
           "metatarsal_length_cm", "metatarsal_curvature_per_cm", "aponeurosis_area_cm2",
           "windlass_lever_cm", "cut_position_cm", "outer_diameter_cm", "inner_diameter_cm")


def numeric_values(params: FootParameters) -> dict[str, np.ndarray]:
    """Every numeric field of ``params`` as a complex array, keyed by its ``params:`` name.

    Mappings and joints get dotted names: ``printed_metatarsal_compliance.a``,
    ``proximal_joints.<joint>.x_cm``.  ``aponeurosis_length_cm`` is present only
    when the set gives it (else the rule ``l_pj = x_0j - x_R`` applies).
    """
    v = {f: np.array(getattr(params, f), dtype=complex) for f in (*_SCALARS, *_ARRAYS)}
    if params.aponeurosis_length_cm is not None:
        v["aponeurosis_length_cm"] = np.array(params.aponeurosis_length_cm, dtype=complex)
    if params.printed_metatarsal_compliance is not None:
        for key in "abcd":
            v[f"printed_metatarsal_compliance.{key}"] = np.array(
                params.printed_metatarsal_compliance[key], dtype=complex)
    for jt in params.proximal_joints:
        v[f"proximal_joints.{jt.name}.x_cm"] = np.array(jt.x_cm, dtype=complex)
        v[f"proximal_joints.{jt.name}.y_cm"] = np.array(jt.y_cm, dtype=complex)
    return v


def _joint_units(v, params: FootParameters, L) -> np.ndarray:
    """``(J, 4, 5, 5)``: ``a, b, c, d`` of each joint for ``alpha = 1`` (eqs. 9-11)."""
    x0 = v["head_x_cm"] / L
    table = [((j,), v["metatarsal_base_x_cm"][j:j + 1] / L,
              v["metatarsal_base_y_cm"][j:j + 1] / L) for j in range(N_RAYS)]
    for jt in params.proximal_joints:
        table.append((tuple(r - 1 for r in jt.rays), v[f"proximal_joints.{jt.name}.x_cm"] / L,
                      v[f"proximal_joints.{jt.name}.y_cm"] / L))
    dtype = np.result_type(x0, *(t[1] for t in table), *(t[2] for t in table))
    units = np.zeros((len(table), 4, N_RAYS, N_RAYS), dtype=dtype)
    for n, (rays, xn, yn) in enumerate(table):
        idx = np.asarray(rays)
        i, j = idx[:, None], idx[None, :]
        lever_y = x0[idx] - xn
        units[n, :, i, j] = np.stack([yn[:, None] * lever_y, -yn[:, None] * yn,
                                      lever_y[:, None] * lever_y, -lever_y[:, None] * yn],
                                     axis=-1)
    return units


def _section_bones(v, n_points: int, W, L) -> np.ndarray:
    """``(4, 5, 5)``: ``a*, b*, c*, d*`` by Gauss-Legendre quadrature (eqs. 6-8, 24-27)."""
    nodes, weights = np.polynomial.legendre.leggauss(int(n_points))
    E = v["bone_modulus_Pa"] * 1e-4  # N / cm^2
    diag = []
    for j in range(N_RAYS):
        x1, y1 = v["metatarsal_base_x_cm"][j], v["metatarsal_base_y_cm"][j]
        x0, kap = v["head_x_cm"][j], v["metatarsal_curvature_per_cm"][j]
        chord = np.sqrt((x0 - x1) ** 2 + y1**2)
        half = kap * chord / 2.0
        if half == 0:
            gamma, length = 0.0 * half, chord
        else:
            gamma = np.arcsin(half)
            length = chord * gamma / half
        base_angle = np.arctan(y1 / (x0 - x1)) - gamma  # x0 > x1: the atan2 branch
        hl = length / 2.0
        s = hl * (nodes + 1.0)
        w = hl * weights
        ks = kap * s
        if kap == 0:
            along, across = s, 0.0 * s
        else:
            along, across = np.sin(ks) / kap, 2.0 * np.sin(ks / 2.0) ** 2 / kap
        ca, sa = np.cos(base_angle), np.sin(base_angle)
        x = x1 + along * ca - across * sa
        y = y1 - along * sa - across * ca
        phi = base_angle + ks
        s_cut = v["cut_position_cm"][:, j] * length / v["metatarsal_length_cm"][j]
        V = np.stack([s_cut**2, s_cut, np.ones_like(s_cut)], axis=1)
        po = np.linalg.solve(V, v["outer_diameter_cm"][:, j])
        pi = np.linalg.solve(V, v["inner_diameter_cm"][:, j])
        do = po[0] * s**2 + po[1] * s + po[2]
        di = pi[0] * s**2 + pi[1] * s + pi[2]
        area = np.pi * (do**2 - di**2) / 4.0
        inertia = np.pi * (do**4 - di**4) / 64.0
        ei, ea = E * inertia, E * area
        lever = x0 - x
        sp, cp = np.sin(phi), np.cos(phi)
        a_star = w @ (lever * y / ei - sp * cp / ea)
        b_star = -(w @ (y * y / ei + cp * cp / ea))
        c_star = w @ (lever * lever / ei + sp * sp / ea)
        diag.append(np.array([a_star, b_star, c_star, -a_star]) * W / L)
    diag = np.array(diag).T  # (4, 5)
    out = np.zeros((4, N_RAYS, N_RAYS), dtype=diag.dtype)
    idx = np.arange(N_RAYS)
    out[:, idx, idx] = diag
    return out


def foot_level(v: dict, params: FootParameters, metatarsals: str, metatarsal_model: str,
               n_points: int, *, units: np.ndarray | None = None) -> dict:
    """The case-independent terms from the (possibly complex) numeric values ``v``
    (``units``: the joint terms, when already known for these ``v``)."""
    W, L = v["total_load_N"], v["foot_length_cm"]
    span = v["head_x_cm"] - v["heel_x_cm"]
    lp = v.get("aponeurosis_length_cm", span)
    k = v["aponeurosis_modulus_N_per_cm2"] * v["aponeurosis_area_cm2"] / lp * L / W
    if metatarsals == "rigid":
        bone = np.zeros((4, N_RAYS, N_RAYS))
    elif metatarsal_model == "printed":
        bone = np.stack([np.diag(v[f"printed_metatarsal_compliance.{c}"]) for c in "abcd"])
    else:
        bone = _section_bones(v, n_points, W, L)
    return {
        "L": L, "x0": v["head_x_cm"] / L, "yv": v["talus_load_y_cm"] / L,
        "xR": v["heel_x_cm"] / L, "z": v["head_z_cm"] / L, "span": span,
        "k": k, "windlass": k * v["windlass_lever_cm"] / L,
        "units": _joint_units(v, params, L) if units is None else units, "bone": bone,
    }


def hessian_linear(comp: np.ndarray, theta: np.ndarray, kinematics: str) -> np.ndarray:
    """``P^T G P`` for compliances ``comp = (..., 4, 5, 5)`` (A, B, C, D) and ``theta``
    ``(..., 5)``: the contact Hessian without its ``diag(0, 1/k)`` (linear in ``comp``)."""
    A, B, C, D = comp[..., 0, :, :], comp[..., 1, :, :], comp[..., 2, :, :], comp[..., 3, :, :]
    cos = np.cos(theta)
    ci, cj = cos[..., :, None], cos[..., None, :]
    RR = ci * C * cj
    RT = ci * D
    if kinematics == "exact":
        sin = np.sin(theta)
        si, sj = sin[..., :, None], sin[..., None, :]
        RR = RR + ci * D * sj - si * A * cj - si * B * sj
        RT = RT - si * B
    shape = np.broadcast_shapes(RR.shape, B.shape)[:-2]
    H = np.zeros((*shape, 2 * N_RAYS, 2 * N_RAYS), dtype=np.result_type(RR, RT, B))
    H[..., :N_RAYS, :N_RAYS] = 0.5 * (RR + np.swapaxes(RR, -1, -2))
    H[..., :N_RAYS, N_RAYS:] = RT
    H[..., N_RAYS:, :N_RAYS] = np.swapaxes(RT, -1, -2)
    H[..., N_RAYS:, N_RAYS:] = -B
    return H


def row_level(F: dict, heel_height_cm, beta_deg, alpha_rad, support_cm, kinematics: str,
              rule: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(H, g, arm)`` of ``N`` cases: ``H (N, 10, 10)``, ``g (N, 10)``, ``d_j (N, 5)``.

    ``heel_height_cm``, ``beta_deg`` ``(N,)``; ``alpha_rad`` ``(N, J)``;
    ``support_cm`` ``(N, 5)`` or ``None``.
    """
    h = np.asarray(heel_height_cm)[:, None]
    theta = np.arctan(h / F["span"]) if rule == "tan" else np.arcsin(h / F["span"])
    arm = F["x0"] * np.cos(theta) - F["yv"] * np.sin(theta)
    comp = np.einsum("nj,jcab->ncab", alpha_rad, F["units"]) + F["bone"]
    H = hessian_linear(comp, theta, kinematics)
    idx = np.arange(N_RAYS, 2 * N_RAYS)
    H[:, idx, idx] += 1.0 / F["k"]
    delta = F["z"] * np.tan(np.deg2rad(1.0) * np.asarray(beta_deg))[:, None]
    if support_cm is not None:
        delta = delta + np.asarray(support_cm) / F["L"]
    g = np.concatenate([-delta, -(F["windlass"] / F["k"]) * theta], axis=1)
    return H, g, arm
