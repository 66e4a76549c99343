"""Metatarsal centre-lines and cross-sections, eqs. (24)-(27) of Salathe et al. (1986).

All lengths here are in cm, in the frame of ray j (x_j along the floor line
from the heel towards the head, y_j upwards, p. 990).  A metatarsal is a circular
arc of curvature ``kappa`` from its base joint ``(x_1j, y_1j)`` to its head
``(x_0j, 0)``, with its centre on the plantar side, so the bone is convex
upwards (dorsally).  ``kappa = 0`` gives the straight bone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .parameters import FootParameters

__all__ = [
    "MetatarsalArc",
    "metatarsal_arc",
    "metatarsal_arcs",
    "section_diameters",
    "section_properties",
]


@dataclass(frozen=True)
class MetatarsalArc:
    """Centre-line of one metatarsal, parametrised by arc length ``s`` from the base.

    The arc is written from the base, ``p(s) = p_1 + sin(ks)/k t_1 + (1 - cos(ks))/k n_1``
    with ``t_1`` the tangent at the base and ``n_1`` the normal towards the
    centre, which is the circle of eq. (25) but stays accurate as ``k -> 0``
    (the centre, at distance ``1/k``, is never needed).

    Attributes
    ----------
    base_cm, head_cm
        End points ``(x_1j, y_1j)`` and ``(x_0j, 0)``.
    curvature_per_cm
        ``kappa_j``; 0 for a straight bone.
    base_tangent_angle
        Angle of the tangent at the base below the horizontal (radians): the
        chord's angle less the half-angle ``asin(kappa c / 2)`` of the arc.
    length_cm
        Arc length ``l_j`` between base and head (eq. 26): ``2 asin(kappa c / 2) / kappa``.
        The paper uses this, not the measured ``l_bj``, "for mathematical
        consistency" (p. 994).
    """

    base_cm: tuple[float, float]
    head_cm: tuple[float, float]
    curvature_per_cm: float
    base_tangent_angle: float
    length_cm: float

    @property
    def centre_cm(self) -> tuple[float, float] | None:
        """Centre ``(x_cj, y_cj)`` of the circle (eq. 24); ``None`` for a straight bone."""
        k = self.curvature_per_cm
        if k == 0.0:
            return None
        a = self.base_tangent_angle
        # normal towards the centre: the tangent (cos a, -sin a) turned clockwise
        return (self.base_cm[0] - math.sin(a) / k, self.base_cm[1] - math.cos(a) / k)

    def points(self, s_cm) -> tuple[np.ndarray, np.ndarray]:
        """``(x_j(s), y_j(s))`` on the centre-line (eq. 25)."""
        s = np.asarray(s_cm, dtype=float)
        k = self.curvature_per_cm
        a = self.base_tangent_angle
        along = s * np.sinc(k * s / np.pi)  # sin(ks)/k, exact as k -> 0
        across = s * np.sin(k * s / 2) * np.sinc(k * s / (2 * np.pi))  # (1 - cos ks)/k
        tx, ty = math.cos(a), -math.sin(a)
        nx, ny = -math.sin(a), -math.cos(a)
        return (self.base_cm[0] + along * tx + across * nx,
                self.base_cm[1] + along * ty + across * ny)

    def tangent_angle(self, s_cm) -> np.ndarray:
        """Angle ``phi_j(s)`` of the tangent below the horizontal (eq. 6).

        It lies in (0, pi/2] for the paper's bones.

        Walking from base to head the bone turns clockwise (centre on the plantar
        side), so the angle grows by ``kappa`` per unit length.
        """
        s = np.asarray(s_cm, dtype=float)
        return self.base_tangent_angle + self.curvature_per_cm * s


def metatarsal_arc(
    base_x_cm: float, base_y_cm: float, head_x_cm: float, curvature_per_cm: float
) -> MetatarsalArc:
    """The arc of curvature ``kappa`` from the base to the head, eqs. (24)-(26).

    The arc bulges dorsally (centre on the plantar side); its half-angle is
    ``gamma = asin(kappa c / 2)`` for a chord ``c``, the base tangent lies
    ``gamma`` above the chord and ``l = 2 gamma / kappa`` (the OCR'd eq. 26 is
    garbled; this is the arc it describes).
    """
    x1, y1, x0 = float(base_x_cm), float(base_y_cm), float(head_x_cm)
    k = float(curvature_per_cm)
    chord = math.hypot(x0 - x1, y1)
    half = k * chord / 2.0
    if not (k >= 0.0 and half < 1.0):
        raise ValueError(
            f"no arc of curvature {k} /cm joins ({x1}, {y1}) and ({x0}, 0): chord {chord:.4f} cm"
        )
    gamma = math.asin(half)
    length = chord * (gamma / half if half > 0 else 1.0)
    chord_angle = math.atan2(y1, x0 - x1)  # below the horizontal, towards the head
    return MetatarsalArc((x1, y1), (x0, 0.0), k, chord_angle - gamma, length)


def metatarsal_arcs(params: FootParameters) -> tuple[MetatarsalArc, ...]:
    """The five metatarsal arcs of a foot."""
    return tuple(
        metatarsal_arc(
            params.metatarsal_base_x_cm[j],
            params.metatarsal_base_y_cm[j],
            params.head_x_cm[j],
            params.metatarsal_curvature_per_cm[j],
        )
        for j in range(5)
    )


def section_diameters(
    params: FootParameters, ray: int, s_cm, arc_length_cm: float
) -> tuple[np.ndarray, np.ndarray]:
    """Outer and inner diameters along the bone, the quadratics of eq. (27), in cm.

    A cut at distance ``s_m`` from the base along the measured bone (length
    ``l_bj``) is at ``s = l_j s_m / l_bj`` on the arc (p. 994); the quadratic
    interpolates the three cuts exactly.

    Parameters
    ----------
    ray
        0-based ray index.
    s_cm
        Arc-length positions from the base.
    arc_length_cm
        ``l_j`` of the arc (eq. 26).
    """
    s_cut = params.cut_position_cm[:, ray] * arc_length_cm / params.metatarsal_length_cm[ray]
    p_out = np.polyfit(s_cut, params.outer_diameter_cm[:, ray], 2)
    p_in = np.polyfit(s_cut, params.inner_diameter_cm[:, ray], 2)
    s = np.asarray(s_cm, dtype=float)
    return np.polyval(p_out, s), np.polyval(p_in, s)


def section_properties(d_out_cm, d_in_cm) -> tuple[np.ndarray, np.ndarray]:
    """Area ``pi (d_o^2 - d_i^2) / 4`` (cm^2) and second moment ``pi (d_o^4 - d_i^4) / 64``
    (cm^4) of a hollow circular section."""
    do = np.asarray(d_out_cm, dtype=float)
    di = np.asarray(d_in_cm, dtype=float)
    return math.pi * (do**2 - di**2) / 4.0, math.pi * (do**4 - di**4) / 64.0
