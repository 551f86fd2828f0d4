"""The autopilot's geofence as ArduPilot's ``AC_Fence`` reports it in SYS_STATUS (MAV_SYS_STATUS_GEOFENCE).

``AC_Fence::sys_status_present`` is ``present()``: a circle fence (FENCE_TYPE bit 2) with FENCE_RADIUS > 0,
or a polygon fence (bit 4) with stored polygon or circle items. ``sys_status_enabled``: present and
FENCE_ENABLE. ``sys_status_failed``: present and breached; a breach is only checked while the fence is
enabled (``AC_Fence::check``), so the health bit is set whenever the fence is not enabled, as it is on a
boat that never had one. A ground station that reads a cleared health bit as a breach (MAVProxy's fence
module) therefore stays quiet at connect.

Breaches checked: outside the circle of FENCE_RADIUS around home; outside any inclusion polygon or circle;
inside any exclusion polygon or circle.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from mavlink_sim.codec import MissionItem

__all__ = ["FENCE_TYPE_CIRCLE", "FENCE_TYPE_POLYGON", "FenceStatus", "fence_status"]

FENCE_TYPE_CIRCLE = 2
FENCE_TYPE_POLYGON = 4
_INCLUSION_VERTEX, _EXCLUSION_VERTEX, _INCLUSION_CIRCLE, _EXCLUSION_CIRCLE = 5001, 5002, 5003, 5004

ToLocal = Callable[[float, float], tuple[float, float]]


@dataclass(frozen=True, slots=True)
class FenceStatus:
    """The three SYS_STATUS bits of MAV_SYS_STATUS_GEOFENCE."""

    present: bool
    enabled: bool
    healthy: bool


def fence_status(  # noqa: PLR0917 - the fence's whole configuration
    items: Sequence[MissionItem],
    to_local: ToLocal,
    position_ne: tuple[float, float],
    home_ne: tuple[float, float],
    fence_type: int,
    radius_m: float,
    enable: bool,
) -> FenceStatus:
    """SYS_STATUS's GEOFENCE bits for the stored fence items and the vehicle's position."""
    zones = [
        it for it in items if it.command in (_INCLUSION_VERTEX, _EXCLUSION_VERTEX, _INCLUSION_CIRCLE, _EXCLUSION_CIRCLE)
    ]
    circle = bool(fence_type & FENCE_TYPE_CIRCLE) and radius_m > 0.0
    polygon = bool(fence_type & FENCE_TYPE_POLYGON) and bool(zones)
    present = circle or polygon
    enabled = present and enable
    if not enabled:
        return FenceStatus(present, False, True)
    north, east = position_ne
    breached = circle and math.hypot(north - home_ne[0], east - home_ne[1]) > radius_m
    if polygon and not breached:
        breached = _breaches_zones(zones, to_local, north, east)
    return FenceStatus(present, True, not breached)


def _breaches_zones(zones: list[MissionItem], to_local: ToLocal, north: float, east: float) -> bool:
    k = 0
    while k < len(zones):
        item = zones[k]
        if item.command in (_INCLUSION_CIRCLE, _EXCLUSION_CIRCLE):
            c_north, c_east = to_local(item.x * 1e-7, item.y * 1e-7)
            inside = math.hypot(north - c_north, east - c_east) <= item.param1
            k += 1
        else:
            count = max(1, int(item.param1))
            vertices = [to_local(v.x * 1e-7, v.y * 1e-7) for v in zones[k : k + count]]
            inside = _inside(vertices, north, east)
            k += count
        inclusion = item.command in (_INCLUSION_VERTEX, _INCLUSION_CIRCLE)
        if inside != inclusion:
            return True
    return False


def _inside(vertices: list[tuple[float, float]], north: float, east: float) -> bool:
    """Even-odd rule."""
    inside = False
    j = len(vertices) - 1
    for i, (n_i, e_i) in enumerate(vertices):
        n_j, e_j = vertices[j]
        if (n_i > north) != (n_j > north) and east < e_i + (north - n_i) * (e_j - e_i) / (n_j - n_i):
            inside = not inside
        j = i
    return inside
