"""What one control step takes and returns: the contract between guidance and its callers.

Everything here is a frozen value in SI units and the local NED frame (metres north and east of the
mission origin, angles in radians, headings true). The companion builds :class:`VesselState` from
MAVLink telemetry and :class:`Mission` from the flight controller's mission, fence and rally lists,
calls :func:`guidance.control_step` once per control period and turns the returned
:class:`ActuatorCommand` into actuator messages. Nothing here knows about MAVLink, clocks or I/O.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import NamedTuple

from params import ManeuveringParams, NsbParams, ParamValues, SupervisorParams

__all__ = [
    "NEUTRAL",
    "ActuatorCommand",
    "CircleZone",
    "Directive",
    "Event",
    "EventKind",
    "GuidanceParams",
    "Mission",
    "Phase",
    "PolygonZone",
    "Target",
    "VesselState",
    "Zone",
]


@dataclass(frozen=True, slots=True)
class VesselState:
    """The vessel as the flight controller reports it, in the local NED frame.

    Attributes
    ----------
    time_s
        Flight-controller time (``time_boot_ms / 1000``), never the wall clock.
    north_m, east_m
        Position relative to the mission origin.
    velocity_north_m_s, velocity_east_m_s
        Velocity over ground.
    heading_rad
        psi, true heading of the bow.
    yaw_rate_rad_s
        r, positive turning to starboard (NED).
    """

    time_s: float
    north_m: float
    east_m: float
    velocity_north_m_s: float
    velocity_east_m_s: float
    heading_rad: float
    yaw_rate_rad_s: float


@dataclass(frozen=True, slots=True)
class Target:
    """A target of the mission: a NAV_WAYPOINT, LOITER_TIME or LOITER_UNLIM item.

    ``accept_radius_m`` is the item's param2 (NAV_WAYPOINT); 0 means the supervisor's default
    (``SUP_REACH_RAD``). ``seq`` is the mission sequence number, reported back in events.
    ``hold_s`` is how long the boat keeps station at the target once within that radius before it
    counts as visited (NAV_WAYPOINT and LOITER_TIME param1; 0: visited on arrival); ``math.inf`` holds
    for good (LOITER_UNLIM: selected only when no other target is left, never visited).
    """

    seq: int
    north_m: float
    east_m: float
    accept_radius_m: float = 0.0
    hold_s: float = 0.0


@dataclass(frozen=True, slots=True)
class CircleZone:
    """A circular fence: an exclusion zone (an obstacle's safety region) or an inclusion zone."""

    north_m: float
    east_m: float
    radius_m: float
    inclusion: bool = False
    name: str = ""


@dataclass(frozen=True, slots=True)
class PolygonZone:
    """A simple polygon fence (convex or concave), vertices in order, (north_m, east_m) pairs."""

    vertices_ne_m: tuple[tuple[float, float], ...]
    inclusion: bool = False
    name: str = ""


Zone = CircleZone | PolygonZone


@dataclass(frozen=True, slots=True)
class Mission:
    """Targets, safety zones and the restore point (the rally point, else home).

    ``mission_id`` identifies the plan (e.g. a CRC of the items); when it changes the caller starts
    from a fresh memory, when it is unchanged a restored memory keeps its visited set.
    """

    targets: tuple[Target, ...]
    zones: tuple[Zone, ...]
    restore_north_m: float
    restore_east_m: float
    mission_id: int = 0


class Directive(enum.Enum):
    """What the operator asks for, on top of the mission."""

    RUN = "run"  # visit targets, then go to and keep the restore point
    HOLD = "hold"  # pause: keep the position where the pause began
    RETURN = "return"  # RTL: go to the restore point now and keep it
    STOP = "stop"  # neutral outputs (disarmed, wrong mode, failsafe)


class Phase(enum.Enum):
    """Where the supervisor is."""

    IDLE = "idle"  # no mission, or stopped
    TRANSIT = "transit"  # going to a target
    RESTORE = "restore"  # all targets done (or RTL): going to the restore point
    HOLDING = "holding"  # keeping the restore point, the pause point or a target with a hold time
    GOTO = "goto"  # going to, or keeping, the operator's go-to point (DO_REPOSITION)


class EventKind(enum.Enum):
    """Things worth telling the operator, each reported once when it happens."""

    TARGET_SELECTED = "target_selected"
    TARGET_REACHED = "target_reached"
    TARGET_SKIPPED = "target_skipped"
    AVOIDANCE_ON = "avoidance_on"
    AVOIDANCE_OFF = "avoidance_off"
    ESCAPE_ON = "escape_on"
    ESCAPE_OFF = "escape_off"
    ALL_TARGETS_DONE = "all_targets_done"
    RESTORE_REACHED = "restore_reached"
    INVALID_STATE = "invalid_state"
    ZONE_ENTERED = "zone_entered"  # the estimate is inside a zone (or outside the fence) by > SUP_ZONE_WARN
    HOLD_STARTED = "hold_started"  # a target with a hold time reached: station keeping there begins
    GOTO_REACHED = "goto_reached"  # the go-to point held for SUP_HOLD_TIME


@dataclass(frozen=True, slots=True)
class Event:
    """One event: its kind, the flight-controller time, the target's mission seq if any, and a short text."""

    kind: EventKind
    time_s: float
    seq: int | None = None
    detail: str = ""


class ActuatorCommand(NamedTuple):
    """What the thrusters and the rudder should do.

    Thrusts are in newtons along the bow (positive forward, negative reverse), each within that
    thruster's limits; the rudder angle is in radians, positive turning the bow to starboard.
    Never NaN.

    A NamedTuple rather than a frozen dataclass (the house default): one is built every control
    period, and the frozen dataclass cost 0.57 us to build here against 0.25 us for the tuple
    (``scripts/bench_guidance.py``). Immutable all the same; read it by attribute name.
    """

    thrust_left_n: float
    thrust_right_n: float
    rudder_rad: float


NEUTRAL = ActuatorCommand(0.0, 0.0, 0.0)


@dataclass(frozen=True, slots=True)
class GuidanceParams:
    """The three parameter groups guidance reads, built once from :class:`params.ParamValues`."""

    nsb: NsbParams
    supervisor: SupervisorParams
    maneuvering: ManeuveringParams

    @classmethod
    def from_values(cls, values: ParamValues) -> GuidanceParams:
        """Build the groups from a validated parameter set."""
        return cls(values.build(NsbParams), values.build(SupervisorParams), values.build(ManeuveringParams))


# The step's output and its internals are defined in guidance/step.py, its memory in guidance/memory.py;
# the contract for them (names the companion relies on) is:
#   control_step(state: VesselState | None, mission: Mission, params: GuidanceParams,
#                memory: GuidanceMemory, directive: Directive = Directive.RUN) -> StepOutput
#   StepOutput.command: ActuatorCommand; .memory: GuidanceMemory; .events: tuple[Event, ...];
#   .internals: Internals
#   Internals: speed_desired_m_s (U_NSB), course_desired_rad (chi_NSB), speed_m_s, course_rad,
#              heading_error_rad (chi_NSB - chi, wrapped), speed_error_m_s, active_tasks: tuple[str, ...],
#              phase: Phase, target_seq: int | None, distance_to_target_m: float, escape: bool,
#              tasks_mask: int (the TASKS bitmask, from the active tasks' kinds)
#   GuidanceMemory: visited: frozenset[int], skipped: frozenset[int], target_seq: int | None
#   initial_memory() -> GuidanceMemory
#   restore_memory(visited: Iterable[int], skipped: Iterable[int]) -> GuidanceMemory
#   skip_target(memory, seq: int | None = None) -> GuidanceMemory   (operator skip / set-current)
