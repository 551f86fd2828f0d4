"""A kinematic boat and a closed-loop runner around :func:`guidance.control_step` (no MAVLink, pure).

The model is a unicycle with limits, not the vessel dynamics (that is the simulator's job): the hull
turns its heading towards chi_NSB at a bounded rate (first order, ``turn_gain_1_s``, clipped to
``max_turn_rate_rad_s``), its speed through the water goes towards U_NSB cos(e/2)^4 (the paper's
eq. 12 shaping, e the heading error) at a bounded acceleration, and an optional constant drift
(wind, current) adds to the velocity over ground. The runner feeds the resulting state back to
:func:`guidance.control_step` every ``dt_s``, as the companion does with telemetry, and records the
track, the events and the clearance to the *true* obstacles (which guidance never sees).

:func:`mission_from_layout` and :func:`obstacles_from_layout` read the parsed ``layout.json`` of a
scenario (``mavlink_sim/scenarios/echo_park/layout.json``): targets (mission seqs 1..N, seq 0 being
the home item as on ArduPilot), exclusion fence circles and polygons, the inclusion polygon, the
rally point (restore), the true obstacles and the shore. The file itself is opened by the caller.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from guidance.geometry import circle_nearest, polygon_nearest, wrap_to_pi
from guidance.memory import GuidanceMemory, initial_memory
from guidance.route import RouteFollower, follow_route
from guidance.step import control_step
from guidance.types import (
    CircleZone,
    Directive,
    Event,
    EventKind,
    GuidanceParams,
    Mission,
    PolygonZone,
    Target,
    VesselState,
    Zone,
)

__all__ = [
    "KinematicBoat",
    "KinematicLimits",
    "RunResult",
    "TrackPoint",
    "TrueObstacles",
    "advance",
    "mission_from_layout",
    "obstacles_from_layout",
    "run_closed_loop",
    "zone_penetration_m",
]


@dataclass(frozen=True, slots=True)
class KinematicLimits:
    """Limits of the kinematic boat and the drift it is subject to.

    Defaults are of the QBoat-I order: about 3.3 m turning radius at 1 m/s (0.3 rad/s).
    """

    max_speed_m_s: float = 1.5
    max_accel_m_s2: float = 0.3
    max_turn_rate_rad_s: float = 0.3
    turn_gain_1_s: float = 1.0
    drift_n_m_s: float = 0.0
    drift_e_m_s: float = 0.0


@dataclass(frozen=True, slots=True)
class KinematicBoat:
    """Pose and speed of the kinematic boat (speed along the heading, through the water)."""

    time_s: float
    north_m: float
    east_m: float
    heading_rad: float
    speed_m_s: float = 0.0
    yaw_rate_rad_s: float = 0.0

    def state(self, limits: KinematicLimits) -> VesselState:
        """The :class:`VesselState` a flight controller would report (velocity over ground)."""
        vn = self.speed_m_s * math.cos(self.heading_rad) + limits.drift_n_m_s
        ve = self.speed_m_s * math.sin(self.heading_rad) + limits.drift_e_m_s
        return VesselState(self.time_s, self.north_m, self.east_m, vn, ve, self.heading_rad, self.yaw_rate_rad_s)


def advance(
    boat: KinematicBoat, speed_desired_m_s: float, course_desired_rad: float, limits: KinematicLimits, dt_s: float
) -> KinematicBoat:
    """Integrate the kinematic boat over ``dt_s`` (explicit Euler) towards (U_d, chi_d)."""
    error = wrap_to_pi(course_desired_rad - boat.heading_rad)
    rate = min(max(limits.turn_gain_1_s * error, -limits.max_turn_rate_rad_s), limits.max_turn_rate_rad_s)
    wanted = min(max(speed_desired_m_s, 0.0), limits.max_speed_m_s) * math.cos(0.5 * error) ** 4
    step = limits.max_accel_m_s2 * dt_s
    speed = boat.speed_m_s + min(max(wanted - boat.speed_m_s, -step), step)
    heading = wrap_to_pi(boat.heading_rad + rate * dt_s)
    vn = speed * math.cos(heading) + limits.drift_n_m_s
    ve = speed * math.sin(heading) + limits.drift_e_m_s
    return KinematicBoat(boat.time_s + dt_s, boat.north_m + vn * dt_s, boat.east_m + ve * dt_s, heading, speed, rate)


@dataclass(frozen=True, slots=True)
class TrueObstacles:
    """What the boat must never touch: circles, polygons (north, east vertices) and the shore."""

    circles: tuple[tuple[str, float, float, float], ...] = ()  # name, north, east, radius
    polygons: tuple[tuple[str, tuple[tuple[float, float], ...]], ...] = ()
    shore: tuple[tuple[float, float], ...] = ()

    def clearance_m(self, north_m: float, east_m: float) -> tuple[float, str]:
        """Distance to the nearest obstacle or the shore (negative inside), and its name."""
        best, name = math.inf, ""
        for cname, cn, ce, radius in self.circles:
            d = circle_nearest(cn, ce, radius, north_m, east_m).distance_m
            if d < best:
                best, name = d, cname
        for pname, vertices in self.polygons:
            d = polygon_nearest(vertices, north_m, east_m).distance_m
            if d < best:
                best, name = d, pname
        if self.shore:
            d = -polygon_nearest(self.shore, north_m, east_m).distance_m
            if d < best:
                best, name = d, "shore"
        return best, name


def zone_penetration_m(mission: Mission, shore_margin_m: float, north_m: float, east_m: float) -> tuple[float, str]:
    """How deep a point is inside any safety zone of ``mission`` (0 outside all), and which zone.

    Exclusion circle or polygon: the depth inside it. Inclusion fence: the depth inside its shore
    margin (``NSB_SHORE_MARGIN``), the band the keep-inside task guards.
    """
    best, name = 0.0, ""
    for zone in mission.zones:
        if isinstance(zone, CircleZone):
            d = math.hypot(north_m - zone.north_m, east_m - zone.east_m) - zone.radius_m
        else:
            d = polygon_nearest(zone.vertices_ne_m, north_m, east_m).distance_m
        depth = shore_margin_m + d if zone.inclusion else -d
        if depth > best:
            best, name = depth, zone.name
    return best, name


def _pairs(raw: Sequence[Sequence[float]]) -> tuple[tuple[float, float], ...]:
    return tuple((float(p[0]), float(p[1])) for p in raw)


def mission_from_layout(layout: Mapping[str, Any], mission_id: int = 0) -> Mission:
    """The mission an operator would fly from a parsed ``layout.json``.

    Targets get seqs 1..N in file order with the file's ``accept_radius``; ``fence_circles`` and
    ``fence_polygons`` become exclusion zones, ``inclusion`` the inclusion polygon ``shore``, and
    ``rally`` the restore point (``start`` if there is no rally point).
    """
    accept = float(layout.get("accept_radius", 0.0))
    targets = tuple(
        Target(index + 1, float(t[0]), float(t[1]), accept) for index, t in enumerate(layout.get("targets", ()))
    )
    zones: list[Zone] = [
        CircleZone(float(c["north"]), float(c["east"]), float(c["radius"]), False, str(c.get("name", "")))
        for c in layout.get("fence_circles", ())
    ]
    zones.extend(
        PolygonZone(_pairs(vertices), False, f"fence_polygon{index}")
        for index, vertices in enumerate(layout.get("fence_polygons", ()))
    )
    if layout.get("inclusion"):
        zones.append(PolygonZone(_pairs(layout["inclusion"]), True, "shore"))
    restore = layout.get("rally") or layout.get("start") or (0.0, 0.0)
    return Mission(targets, tuple(zones), float(restore[0]), float(restore[1]), mission_id)


def obstacles_from_layout(layout: Mapping[str, Any]) -> TrueObstacles:
    """The true obstacles (``obstacles``, ``polygons``) and the ``shore`` of a parsed ``layout.json``."""
    circles = tuple(
        (str(o["name"]), float(o["north"]), float(o["east"]), float(o["radius"])) for o in layout.get("obstacles", ())
    )
    polygons = tuple((str(name), _pairs(vertices)) for name, vertices in layout.get("polygons", ()))
    return TrueObstacles(circles, polygons, _pairs(layout.get("shore", ())))


@dataclass(frozen=True, slots=True)
class TrackPoint:
    """One recorded period of a run."""

    time_s: float
    north_m: float
    east_m: float
    heading_rad: float
    speed_m_s: float
    speed_desired_m_s: float
    course_desired_rad: float
    escape: bool
    clearance_m: float


@dataclass(frozen=True, slots=True)
class RunResult:
    """A closed-loop run.

    Attributes
    ----------
    track
        Every period.
    events
        Every event, in order.
    memory
        The guidance memory at the end.
    min_clearance_m, min_clearance_name
        Closest approach to a true obstacle or the shore (negative: a collision) and what it was.
    restore_reached
        Whether RESTORE_REACHED was reported.
    max_hold_distance_m
        After RESTORE_REACHED: the largest distance from the restore point.
    nan_command
        Whether any command had a NaN (must never be true).
    """

    track: tuple[TrackPoint, ...]
    events: tuple[Event, ...]
    memory: GuidanceMemory
    min_clearance_m: float
    min_clearance_name: str
    restore_reached: bool
    max_hold_distance_m: float
    nan_command: bool

    @property
    def time_s(self) -> float:
        """Duration of the run."""
        return self.track[-1].time_s - self.track[0].time_s if self.track else 0.0

    def kinds(self, kind: EventKind) -> tuple[Event, ...]:
        """The events of one kind."""
        return tuple(e for e in self.events if e.kind is kind)


def run_closed_loop(
    mission: Mission,
    params: GuidanceParams,
    start: KinematicBoat,
    *,
    limits: KinematicLimits | None = None,
    obstacles: TrueObstacles | None = None,
    dt_s: float = 0.1,
    max_time_s: float = 4000.0,
    hold_after_restore_s: float = 60.0,
    memory: GuidanceMemory | None = None,
    directive: Callable[[float], Directive] | None = None,
) -> RunResult:
    """Fly ``mission`` with the kinematic boat until the restore point has been held, or time runs out.

    Parameters
    ----------
    mission, params
        What :func:`guidance.control_step` gets.
    start
        The boat at the start.
    limits
        Kinematic limits and drift (defaults: :class:`KinematicLimits`).
    obstacles
        True obstacles for the clearance record (none: clearance is +inf).
    dt_s
        Control period.
    max_time_s
        Give up after this long.
    hold_after_restore_s
        Keep running this long after RESTORE_REACHED (to check the station keeping).
    memory
        Initial guidance memory (default: fresh).
    directive
        Directive as a function of time (default: always RUN).

    Returns
    -------
    RunResult
    """
    lim = limits or KinematicLimits()
    walls = obstacles or TrueObstacles()
    mem = memory or initial_memory()
    boat = start
    track: list[TrackPoint] = []
    events: list[Event] = []
    min_clear, min_name = math.inf, ""
    reached_at: float | None = None
    max_hold = 0.0
    nan_command = False
    follower = RouteFollower(params)  # the route layer, as the companion runs it (SUP_ROUTE turns it off)
    while boat.time_s - start.time_s <= max_time_s:
        state = boat.state(lim)
        command = directive(boat.time_s) if directive else Directive.RUN
        out = control_step(state, mission, params, mem, command, follower.route)
        mem = follow_route(follower, state, mission, out.memory, out.internals)
        events.extend(out.events)
        cmd = out.command
        if not all(math.isfinite(x) for x in (cmd.thrust_left_n, cmd.thrust_right_n, cmd.rudder_rad)):
            nan_command = True
        clear, name = walls.clearance_m(boat.north_m, boat.east_m)
        if clear < min_clear:
            min_clear, min_name = clear, name
        internals = out.internals
        track.append(
            TrackPoint(
                boat.time_s,
                boat.north_m,
                boat.east_m,
                boat.heading_rad,
                boat.speed_m_s,
                internals.speed_desired_m_s,
                internals.course_desired_rad,
                internals.escape,
                clear,
            )
        )
        if reached_at is None and any(e.kind is EventKind.RESTORE_REACHED for e in out.events):
            reached_at = boat.time_s
        if reached_at is not None:
            max_hold = max(
                max_hold, math.hypot(boat.north_m - mission.restore_north_m, boat.east_m - mission.restore_east_m)
            )
            if boat.time_s - reached_at >= hold_after_restore_s:
                break
        boat = advance(boat, internals.speed_desired_m_s, internals.course_desired_rad, lim, dt_s)
    return RunResult(
        tuple(track), tuple(events), mem, min_clear, min_name, reached_at is not None, max_hold, nan_command
    )
