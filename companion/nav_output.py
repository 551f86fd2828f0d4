"""NAV_CONTROLLER_OUTPUT from the companion: the course it steers, the distance to its point, the cross-track error.

QGroundControl shows ``wp_dist`` (distance to the next waypoint), ``xtrack_error`` and ``aspd_error`` (as an
airspeed setpoint: the vehicle's VFR_HUD airspeed minus it) from *any* NAV_CONTROLLER_OUTPUT of the
vehicle's system id: ``VehicleFactGroup::_handleNavControllerOutput`` does not look at the component, unlike
its attitude handlers, which take only the autopilot's. ArduPilot Rover sends one in every autopilot mode,
GUIDED included (``GCS_MAVLINK_Rover::send_nav_controller_output``, ``is_autopilot_mode()``), about its own
guided destination, which is not where the companion is going. Two senders would make QGroundControl's
value jump between them at each message, so while the companion drives, it sends its own (component 191,
``COMP_NCO_HZ``) and keeps the FC's off the ground-station links; idle, the FC's passes as before.

The fields (:func:`nav_fields`, pure): ``nav_bearing`` the desired course chi_NSB, ``target_bearing`` the
bearing to the point moved to (target, go-to, restore or hold point), ``wp_dist`` the distance to it (whole
metres, at most 65535), ``aspd_error`` U - U_NSB (so QGroundControl's setpoint reads U_NSB), ``xtrack_error``
the distance from the leg (the straight line from where the boat was when the point last changed, to the
point), positive to starboard of it; roll, pitch and altitude error 0. Degrees are whole, 0..359.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from guidance import Internals, VesselState

__all__ = ["Leg", "NavFields", "nav_fields", "next_leg"]


class Leg(NamedTuple):
    """A straight leg: where it began and the point it leads to (north, east, m)."""

    start_north_m: float
    start_east_m: float
    goal_north_m: float
    goal_east_m: float


class NavFields(NamedTuple):
    """NAV_CONTROLLER_OUTPUT's fields as the companion fills them."""

    nav_bearing_deg: int
    target_bearing_deg: int
    wp_dist_m: int
    speed_error_m_s: float
    xtrack_m: float


def _degrees(angle_rad: float) -> int:
    return round(math.degrees(angle_rad)) % 360


def next_leg(leg: Leg | None, internals: Internals, state: VesselState) -> Leg | None:
    """The leg after this period: a new one from here when the point moved to has changed (none without a point)."""
    goal_n, goal_e = internals.goal_north_m, internals.goal_east_m
    if not (math.isfinite(goal_n) and math.isfinite(goal_e)):
        return leg  # drifting at a station (or idle): the leg stays
    if leg is not None and (leg.goal_north_m, leg.goal_east_m) == (goal_n, goal_e):
        return leg
    return Leg(state.north_m, state.east_m, goal_n, goal_e)


def nav_fields(leg: Leg, internals: Internals, state: VesselState) -> NavFields:
    """The fields for this period (``leg`` from :func:`next_leg`)."""
    to_n, to_e = leg.goal_north_m - state.north_m, leg.goal_east_m - state.east_m
    distance = math.hypot(to_n, to_e)
    track_n, track_e = leg.goal_north_m - leg.start_north_m, leg.goal_east_m - leg.start_east_m
    length = math.hypot(track_n, track_e)
    xtrack = 0.0
    if length > 1e-6:  # (boat - start) x track / |track|: positive with the boat to the right of the track
        from_n, from_e = state.north_m - leg.start_north_m, state.east_m - leg.start_east_m
        xtrack = (from_e * track_n - from_n * track_e) / length
    speed_error = internals.speed_m_s - internals.speed_desired_m_s
    return NavFields(
        _degrees(internals.course_desired_rad),
        _degrees(math.atan2(to_e, to_n)),
        min(round(distance), 0xFFFF),
        speed_error if math.isfinite(speed_error) else 0.0,
        xtrack if math.isfinite(xtrack) else 0.0,
    )
