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

    Attributes
    ----------
    base_cm, head_cm
        End points ``(x_1j, y_1j)`` and ``(x_0j, 0)``.
    curvature_per_cm
        ``kappa_j``; 0 for a straight bone.
    centre_cm
        Centre ``(x_cj, y_cj)`` of the arc (eq. 24); ``None`` for a straight bone.
    base_angle
        Polar angle ``phi_j`` of the base seen from the centre (eq. 24), radians.
    length_cm
        Arc length ``l_j`` between base and head (eq. 26).  The paper uses this,
        not the measured ``l_bj``, "for mathematical consistency" (p. 994).
    """

    base_cm: tuple[float, float]
    head_cm: tuple[float, float]
    curvature_per_cm: float
    centre_cm: tuple[float, float] | None
    base_angle: float
    length_cm: float

    def points(self, s_cm) -> tuple[np.ndarray, np.ndarray]:
        """``(x_j(s), y_j(s))`` on the centre-line (eq. 25)."""
        s = np.asarray(s_cm, dtype=float)
        k = self.curvature_per_cm
        if self.centre_cm is None:
            (x1, y1), (x0, y0) = self.base_cm, self.head_cm
            t = s / self.length_cm
            return x1 + t * (x0 - x1), y1 + t * (y0 - y1)
        xc, yc = self.centre_cm
        ang = self.base_angle - k * s
        return xc + np.cos(ang) / k, yc + np.sin(ang) / k

    def tangent_angle(self, s_cm) -> np.ndarray:
        """Angle ``phi_j(s)`` of the tangent below the horizontal, in (0, pi/2] (eq. 6)."""
        s = np.asarray(s_cm, dtype=float)
        if self.centre_cm is None:
            (x1, y1), (x0, y0) = self.base_cm, self.head_cm
            return np.full_like(s, math.atan2(y1 - y0, x0 - x1))
        # Walking clockwise round a centre below the bone, the tangent at polar
        # angle a points along (sin a, -cos a): pi/2 - a below the horizontal.
        return math.pi / 2 - (self.base_angle - self.curvature_per_cm * s)


def metatarsal_arc(
    base_x_cm: float, base_y_cm: float, head_x_cm: float, curvature_per_cm: float
) -> MetatarsalArc:
    """The arc of curvature ``kappa`` from the base to the head, eqs. (24)-(26).

    The centre lies on the perpendicular bisector of the chord, on the plantar
    side, at distance ``1/kappa`` from both ends.  Angles are taken with
    ``atan2`` (the OCR'd eq. 26 is garbled; this is the arc it describes).
    """
    x1, y1, x0 = float(base_x_cm), float(base_y_cm), float(head_x_cm)
    k = float(curvature_per_cm)
    cx, cy = x0 - x1, -y1
    chord = math.hypot(cx, cy)
    if k == 0.0:
        return MetatarsalArc((x1, y1), (x0, 0.0), 0.0, None, math.nan, chord)
    radius = 1.0 / k
    half = chord / 2.0
    if half >= radius:
        raise ValueError(
            f"no arc of curvature {k} /cm joins ({x1}, {y1}) and ({x0}, 0): chord {chord:.4f} cm"
        )
    # unit normal to the chord pointing to the plantar (lower-left) side
    nx, ny = cy / chord, -cx / chord
    dist = math.sqrt(radius**2 - half**2)
    xc, yc = (x1 + x0) / 2 + nx * dist, y1 / 2 + ny * dist
    a_base = math.atan2(y1 - yc, x1 - xc)
    a_head = math.atan2(0.0 - yc, x0 - xc)
    return MetatarsalArc((x1, y1), (x0, 0.0), k, (xc, yc), a_base, (a_base - a_head) * radius)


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
