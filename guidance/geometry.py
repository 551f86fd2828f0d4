"""Plane geometry in the local NED frame: angle wrapping, circles and simple polygons.

Points are ``(north_m, east_m)`` pairs. The functions work on plain floats (one control period calls
them a handful of times, where numpy's per-call overhead would dominate); :func:`wrap_to_pi` and
:func:`rotation_from_yaw` also take arrays.

Signed distances are positive *outside* a shape and negative inside. The outward normal at a point is
the unit vector that points from the shape's boundary towards the outside through that point: for a
point outside, ``(p - q) / |p - q|`` with ``q`` the closest boundary point; for a point inside,
``(q - p) / |q - p|``. At the centre of a circle (and on a polygon's boundary) the direction is
defined by convention, see each function.

References
----------
T. I. Fossen, *Handbook of Marine Craft Hydrodynamics and Motion Control*, 2nd ed., Wiley 2021
(``ssa`` and ``Rzyx`` are the book's names for :func:`wrap_to_pi` and :func:`rotation_from_yaw`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import overload

import numpy as np

from guidance._arrays import FloatArray

__all__ = [
    "GuidanceDimensionError",
    "Nearest",
    "circle_nearest",
    "point_in_polygon",
    "polygon_nearest",
    "rotation_from_yaw",
    "wrap_angle",
    "wrap_to_pi",
]

_TWO_PI = 2.0 * math.pi


class GuidanceDimensionError(ValueError):
    """An array of the wrong shape; the message names the argument, the shape and what was expected."""


@overload
def wrap_to_pi(angle_rad: float) -> float: ...
@overload
def wrap_to_pi(angle_rad: FloatArray) -> FloatArray: ...
def wrap_to_pi(angle_rad: float | FloatArray) -> float | FloatArray:
    """Wrap an angle to [-pi, pi).

    Parameters
    ----------
    angle_rad
        Angle(s) in radians, a float or an array of any shape.

    Returns
    -------
    float or array
        ``angle_rad + 2 k pi`` lying in ``[-pi, pi)``; a float for a float input.

    Notes
    -----
    Fossen's smallest signed angle, ``ssa``. ``pi`` maps to ``-pi``.
    """
    if isinstance(angle_rad, np.ndarray):
        wrapped: FloatArray = np.mod(angle_rad + math.pi, _TWO_PI) - math.pi
        return wrapped
    return wrap_angle(angle_rad)


def wrap_angle(angle_rad: float) -> float:
    """:func:`wrap_to_pi` for a float only (the hot path: no type dispatch)."""
    result = math.fmod(angle_rad + math.pi, _TWO_PI)
    if result < 0.0:
        result += _TWO_PI
    result -= math.pi
    # fmod rounding can land exactly on +pi for inputs just below an odd multiple of pi
    return -math.pi if result >= math.pi else result


def rotation_from_yaw(psi_rad: float) -> FloatArray:
    """The 2x2 rotation from body (surge, sway) to NED (north, east) axes for the heading ``psi_rad``.

    Returns
    -------
    (2, 2) array
        ``[[cos psi, -sin psi], [sin psi, cos psi]]``.
    """
    c, s = math.cos(psi_rad), math.sin(psi_rad)
    return np.array([[c, -s], [s, c]])


@dataclass(frozen=True, slots=True)
class Nearest:
    """Where a point stands relative to a shape's boundary.

    Attributes
    ----------
    distance_m
        Signed distance to the boundary: positive outside, negative inside.
    point_north_m, point_east_m
        The closest boundary point.
    normal_north, normal_east
        Unit outward normal (see the module docstring).
    """

    distance_m: float
    point_north_m: float
    point_east_m: float
    normal_north: float
    normal_east: float


def circle_nearest(center_n_m: float, center_e_m: float, radius_m: float, north_m: float, east_m: float) -> Nearest:
    """Signed distance, closest point and outward normal of a circle.

    Parameters
    ----------
    center_n_m, center_e_m
        Centre of the circle.
    radius_m
        Radius (>= 0).
    north_m, east_m
        The point.

    Returns
    -------
    Nearest
        ``distance_m = |p - c| - R``; the normal is ``(p - c) / |p - c|``, or north ``(1, 0)`` at the
        centre itself.
    """
    dn = north_m - center_n_m
    de = east_m - center_e_m
    rho = math.hypot(dn, de)
    if rho > 1e-12:
        nn, ne = dn / rho, de / rho
    else:
        nn, ne = 1.0, 0.0
    return Nearest(rho - radius_m, center_n_m + radius_m * nn, center_e_m + radius_m * ne, nn, ne)


def point_in_polygon(vertices_ne_m: Sequence[tuple[float, float]], north_m: float, east_m: float) -> bool:
    """Even-odd (ray crossing) inside test for a simple polygon, convex or concave.

    Parameters
    ----------
    vertices_ne_m
        Vertices in order (either orientation), not repeating the first at the end.
    north_m, east_m
        The point.

    Returns
    -------
    bool
        Whether the point lies inside. Points exactly on the boundary may go either way.
    """
    inside = False
    count = len(vertices_ne_m)
    an, ae = vertices_ne_m[count - 1]
    for bn, be in vertices_ne_m:
        if (be > east_m) != (ae > east_m):
            crossing_n = an + (east_m - ae) * (bn - an) / (be - ae)
            if north_m < crossing_n:
                inside = not inside
        an, ae = bn, be
    return inside


def polygon_nearest(vertices_ne_m: Sequence[tuple[float, float]], north_m: float, east_m: float) -> Nearest:
    """Signed distance, closest boundary point and outward normal of a simple polygon.

    Parameters
    ----------
    vertices_ne_m
        At least three vertices in order (either orientation), convex or concave.
    north_m, east_m
        The point.

    Returns
    -------
    Nearest
        Distance positive outside, negative inside. On the boundary itself the normal is the
        closest edge's perpendicular pointing outwards.

    Raises
    ------
    GuidanceDimensionError
        If there are fewer than three vertices.

    Notes
    -----
    One pass over the edges does both the closest-point search (projection clamped to each segment)
    and the even-odd crossing count.
    """
    count = len(vertices_ne_m)
    if count < 3:
        msg = f"vertices_ne_m: a polygon needs at least 3 vertices, got {count}"
        raise GuidanceDimensionError(msg)
    best_d2 = math.inf
    best_n = best_e = 0.0
    edge_n = edge_e = 0.0
    inside = False
    an, ae = vertices_ne_m[count - 1]
    for bn, be in vertices_ne_m:
        sn, se = bn - an, be - ae
        length2 = sn * sn + se * se
        t = ((north_m - an) * sn + (east_m - ae) * se) / length2 if length2 > 0.0 else 0.0
        if t < 0.0:
            t = 0.0
        elif t > 1.0:
            t = 1.0
        qn, qe = an + t * sn, ae + t * se
        d2 = (north_m - qn) ** 2 + (east_m - qe) ** 2
        if d2 < best_d2:
            best_d2, best_n, best_e, edge_n, edge_e = d2, qn, qe, sn, se
        if (be > east_m) != (ae > east_m) and north_m < an + (east_m - ae) * sn / se:
            inside = not inside
        an, ae = bn, be
    distance = math.sqrt(best_d2)
    if distance > 1e-12:
        sign = -1.0 if inside else 1.0
        nn = sign * (north_m - best_n) / distance
        ne = sign * (east_m - best_e) / distance
    else:
        # on the boundary: the edge's perpendicular, oriented away from the polygon's inside
        length = math.hypot(edge_n, edge_e) or 1.0
        nn, ne = -edge_e / length, edge_n / length
        probe_n, probe_e = best_n + 1e-6 * nn, best_e + 1e-6 * ne
        if point_in_polygon(vertices_ne_m, probe_n, probe_e):
            nn, ne = -nn, -ne
    return Nearest(-distance if inside else distance, best_n, best_e, nn, ne)
