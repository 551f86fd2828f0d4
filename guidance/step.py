"""The control step: supervisor -> NSB (with escape) -> maneuvering, one pure function per period.

:func:`control_step` is what the companion calls on each new vessel state (INTERFACES section A). It
takes the state, the mission, the parameters and the memory returned by the previous call, and
returns the actuator command, the new memory, the events of this period and the internals worth
plotting. Time comes only from ``state.time_s`` (flight-controller time): dt is the difference of
consecutive states, 0 on the first call and whenever time does not advance.

The stages live in their own modules: the supervisor (:mod:`guidance.supervisor`), the zone tasks'
composition with the escape rule and the avoidance events (:mod:`guidance.avoidance`), the
maneuvering controller (:mod:`guidance.heading`); the memory and its edits in :mod:`guidance.memory`.

Behaviour at the edges:

* ``state`` None, or any field NaN/infinite -> :data:`~guidance.types.NEUTRAL`, the surge integrator
  reset, and one INVALID_STATE event when the invalid episode begins (not on every period: events are
  reported once when they happen). The supervisor's memory is kept.
* Directive.STOP -> NEUTRAL, integrators reset, the escape dropped, phase IDLE.
* Directive.HOLD -> station keeping at the position where the hold began (released when another
  directive comes). Directive.RETURN -> station keeping at the restore point, the targets untouched.
  Going back to RUN restarts the stall clock of the current target.
* A memory from another ``mission_id`` (once it has seen one) is replaced by a fresh one.
* Station keeping drive-back (GoalMode.STATION) with chi_NSB more than :data:`STATION_TURN_FIRST_RAD`
  from the bow turns the bow in place first (the maneuvering controller's ``hold_heading``: differential
  thrust, surge braking): at the 0.3 m/s drive-back speed the rudder cannot turn the hull inside the
  hold radius, and the boat would orbit the point.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import TYPE_CHECKING, NamedTuple

from guidance._records import new_record
from guidance.avoidance import GOAL_SLACK_SHARE, TURN_AWAY_BAND_M, for_goal, guide, turn_away, zone_cache
from guidance.geometry import wrap_angle
from guidance.heading import maneuver
from guidance.memory import Context, GuidanceMemory
from guidance.supervisor import Goal, GoalMode, StationState, accept_radius_m, station_keep, supervise
from guidance.tasks import TASK_HOLD
from guidance.types import (
    NEUTRAL,
    ActuatorCommand,
    Directive,
    Event,
    EventKind,
    GuidanceParams,
    Mission,
    Phase,
    VesselState,
)
from params import SupervisorParams

# Enum members read once here: on CPython 3.11 each read of a member such as ``GoalMode.TARGET`` costs about
# 0.1 us (a plain name about 0.02 us), and the control period reads a dozen of them.
_TARGET, _STATION, _DRIFT, _IDLE = GoalMode.TARGET, GoalMode.STATION, GoalMode.DRIFT, GoalMode.IDLE
_RUN, _HOLD, _RETURN, _STOP = Directive.RUN, Directive.HOLD, Directive.RETURN, Directive.STOP
_HOLDING, _PHASE_IDLE = Phase.HOLDING, Phase.IDLE

if TYPE_CHECKING:  # the route layer (shapely) is planned outside the control period; only its type here
    from guidance.route import Route

__all__ = [
    "BOW_CLEAR_BAND_M",
    "BOW_CLEAR_RAD",
    "STATION_TURN_FIRST_RAD",
    "TURN_IN_PLACE_SPEED_M_S",
    "Internals",
    "StepOutput",
    "control_step",
]

#: Station keeping (or slower than TURN_IN_PLACE_SPEED_M_S): while chi_NSB is further than this from the
#: bow, turn in place before driving.
STATION_TURN_FIRST_RAD = math.radians(60.0)

#: Below this speed over ground a turn of more than STATION_TURN_FIRST_RAD is made in place.
TURN_IN_PLACE_SPEED_M_S = 0.5
_TURN_IN_PLACE_SPEED2 = TURN_IN_PLACE_SPEED_M_S * TURN_IN_PLACE_SPEED_M_S

#: ... and, within this of a zone's buffered edge with the bow pointing into the zone, of more than
#: BOW_CLEAR_RAD: driving off with the bow still into the zone carried the hull a turning circle into it.
BOW_CLEAR_BAND_M = 1.5
BOW_CLEAR_RAD = math.radians(20.0)


class Internals(NamedTuple):
    """What is worth plotting and telling the operator (the paper's figures).

    A NamedTuple rather than a frozen dataclass (the house default): one is built every control
    period, and building a 14-field frozen dataclass costs about 2.3 us here against 0.4 us for the
    tuple (``scripts/bench_guidance.py`` target: 20 us for the whole period). Immutable all the same;
    read it by attribute name.

    Attributes
    ----------
    speed_desired_m_s, course_desired_rad
        U_NSB and chi_NSB (for DRIFT: 0 and the heading kept).
    speed_m_s, course_rad
        U and chi (course over ground, heading at low speed).
    heading_error_rad, speed_error_m_s
        wrap(chi_NSB - chi) and U_NSB - U.
    active_tasks
        Task names, highest priority first (``obstacle:<zone>``, ``keep_inside:<zone>``, ``target``,
        ``hold``, ``escape``).
    phase
        Supervisor phase.
    target_seq
        Current target, or None.
    distance_to_target_m
        Distance to the point moved to (target, restore or hold point); 0 when there is none.
    escape
        Whether the escape rule is on.
    velocity_desired_n_m_s, velocity_desired_e_m_s
        v_NSB.
    saturated
        Whether the NSB saturation cut anything.
    goal_north_m, goal_east_m
        The point moved to (target, restore or hold point); NaN when idle or drifting. The route
        layer (:class:`guidance.route.RouteFollower`) plans for it.
    via_north_m, via_east_m
        The route corner aimed at this period (NaN when going straight).
    tasks_mask
        The companion's TASKS bitmask of :attr:`active_tasks` (1 obstacle, 2 target, 4 keep-inside,
        8 hold, 16 escape; :mod:`guidance.tasks`), from the tasks' kinds.
    """

    speed_desired_m_s: float
    course_desired_rad: float
    speed_m_s: float
    course_rad: float
    heading_error_rad: float
    speed_error_m_s: float
    active_tasks: tuple[str, ...]
    phase: Phase
    target_seq: int | None
    distance_to_target_m: float
    escape: bool
    velocity_desired_n_m_s: float = 0.0
    velocity_desired_e_m_s: float = 0.0
    saturated: bool = False
    goal_north_m: float = math.nan
    goal_east_m: float = math.nan
    via_north_m: float = math.nan
    via_east_m: float = math.nan
    tasks_mask: int = 0


class StepOutput(NamedTuple):
    """One control period's result (a NamedTuple for the reason given at :class:`Internals`)."""

    command: ActuatorCommand
    memory: GuidanceMemory
    events: tuple[Event, ...]
    internals: Internals


def _idle_internals(phase: Phase, memory: GuidanceMemory) -> Internals:
    return Internals(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, (), phase, memory.supervisor.target_seq, 0.0, False)


def _state_is_valid(state: VesselState | None) -> bool:
    if state is None:
        return False
    # x * 0.0 is 0 for a finite x and NaN for an infinite or NaN one: one check for all seven fields
    return math.isfinite(
        state.time_s * 0.0
        + state.north_m * 0.0
        + state.east_m * 0.0
        + state.velocity_north_m_s * 0.0
        + state.velocity_east_m_s * 0.0
        + state.heading_rad * 0.0
        + state.yaw_rate_rad_s * 0.0
    )


def _stopped(  # noqa: PLR0917 - private
    memory: GuidanceMemory,
    events: list[Event],
    phase: Phase,
    time_s: float | None,
    directive: Directive,
    context: Context,
) -> StepOutput:
    new = GuidanceMemory(
        memory.supervisor,
        time_s if time_s is not None else memory.last_time_s,
        0.0,
        memory.avoidance._replace(escape=None, escape_progress=None),
        replace(context, last_directive=directive),
    )
    return StepOutput(NEUTRAL, new, tuple(events), _idle_internals(phase, new))


def control_step(  # noqa: PLR0912, PLR0915, PLR0917 - the period's one flow, kept flat (calls cost here)
    state: VesselState | None,
    mission: Mission,
    params: GuidanceParams,
    memory: GuidanceMemory,
    directive: Directive = Directive.RUN,
    route: Route | None = None,
) -> StepOutput:
    """One control period: supervisor -> NSB (with escape) -> maneuvering.

    Parameters
    ----------
    state
        The vessel now, or None if there is no valid estimate.
    mission
        Targets, zones, restore point.
    params
        Guidance parameters.
    memory
        What the previous call returned (:func:`initial_memory` at the start).
    directive
        RUN, HOLD, RETURN or STOP.
    route
        The route layer's plan (:class:`guidance.route.RouteFollower`), used only if it leads to this
        period's point: the move-to-target task then aims at its next corner at the speed
        lambda_2 x (the length left along the route), saturated. None: straight to the point.

    Returns
    -------
    StepOutput
        Never a NaN command.

    Raises
    ------
    guidance.geometry.GuidanceDimensionError
        If a zone of the mission is malformed (fewer than 3 polygon vertices, bad radius).
    """
    if state is None or not _state_is_valid(state):
        events: list[Event] = []
        if not memory.context.invalid:
            when = memory.last_time_s if memory.last_time_s is not None else 0.0
            detail = "no vessel state" if state is None else "vessel state has NaN or infinite fields"
            events.append(Event(EventKind.INVALID_STATE, when, None, detail))
        return _stopped(memory, events, _PHASE_IDLE, None, directive, replace(memory.context, invalid=True))
    time_s = state.time_s
    context = memory.context
    if context.mission_id is not None and context.mission_id != mission.mission_id:
        memory = GuidanceMemory()
        context = memory.context
    last = memory.last_time_s
    dt = time_s - last if last is not None and time_s > last else 0.0
    pending = context.pending
    events = [Event(kind, time_s, seq, detail) for kind, seq, detail in pending] if pending else []
    if directive is _STOP:
        context = replace(context, invalid=False, pending=(), mission_id=mission.mission_id)
        return _stopped(memory, events, _PHASE_IDLE, time_s, directive, context)

    nsb = params.nsb
    cache = context.zone_cache
    if cache is None or cache.zones is not mission.zones or cache.nsb is not nsb:
        cache = zone_cache(mission.zones, nsb)
    # the supervisor (RUN / RETURN) or the HOLD station: where to go this period
    sup = memory.supervisor
    if directive is _RUN and context.last_directive is not _RUN:
        sup = replace(sup, progress=None)  # the stall clock restarts after a pause
    if directive is _HOLD:
        hold_station, goal = _hold(state, context.hold_station, dt, params.supervisor)
        phase = _HOLDING
    else:
        hold_station = None
        sup, goal, phase, sup_events = supervise(
            sup,
            mission,
            cache.tasks,
            state.north_m,
            state.east_m,
            state.velocity_north_m_s,
            state.velocity_east_m_s,
            time_s,
            dt,
            params.supervisor,
            directive is _RETURN,
        )
        if sup_events:
            events.extend(sup_events)
    if (goal.mode is _TARGET or goal.mode is _STATION) and cache.goal_ne != (goal.north_m, goal.east_m):
        if goal.target is not None:
            slack = GOAL_SLACK_SHARE * accept_radius_m(goal.target, params.supervisor)
        else:
            slack = GOAL_SLACK_SHARE * params.supervisor.hold_radius_m
        cache = for_goal(cache, (goal.north_m, goal.east_m), slack)
    via = None
    if route is not None and route.goal_ne == (goal.north_m, goal.east_m) and goal.mode is not _DRIFT:
        via = route
    warn_m = params.supervisor.zone_warn_m
    # a route layer at work (even one still planning for a new point) keeps the escape rules off
    routed = route is not None
    vn, ve, active, mask, saturated, avoidance, deepest, cache = guide(
        state, nsb, memory.avoidance, memory.supervisor.target_seq, goal, cache, events, via, warn_m, routed
    )
    mode = goal.mode
    heading = state.heading_rad
    if mode is _DRIFT:
        speed_d, course_d, hold_heading = 0.0, goal.heading_rad if goal.heading_rad is not None else heading, True
        active = (*active, "hold")
        mask |= TASK_HOLD
    else:
        speed_d = math.hypot(vn, ve)
        course_d, hold_heading = heading, False
        if speed_d > 0.0:
            course_d = math.atan2(ve, vn)
            # slow (station keeping's drive-back, or leaving a target for one behind), the rudder has little
            # authority: turn the bow first (differential thrust, surge braking). Else the boat orbits the
            # point, or a full spin's forward push (T_fwd - T_rev) carries it on, with any drift, a
            # turning circle towards what lies ahead
            vel_n, vel_e = state.velocity_north_m_s, state.velocity_east_m_s
            if mode is _STATION or vel_n * vel_n + vel_e * vel_e < _TURN_IN_PLACE_SPEED2:
                off = abs(wrap_angle(course_d - heading))
                hold_heading = off > STATION_TURN_FIRST_RAD or (
                    # close to a zone with the bow into it: finish the turn before driving off
                    off > BOW_CLEAR_RAD
                    and mode is _TARGET
                    and deepest is not None
                    and deepest.error_m > -BOW_CLEAR_BAND_M
                    and deepest.jac_n * math.cos(heading) + deepest.jac_e * math.sin(heading) < 0.0
                )
    turn = 0.0
    if not hold_heading and speed_d > 0.0 and deepest is not None and deepest.error_m > -TURN_AWAY_BAND_M:
        turn = turn_away(state, course_d, deepest, params.maneuvering)
    left, right, rudder, integral, chi, error, speed, speed_error, _, _ = maneuver(
        memory.surge_integral_n,
        state.velocity_north_m_s,
        state.velocity_east_m_s,
        heading,
        state.yaw_rate_rad_s,
        speed_d,
        course_d,
        params.maneuvering,
        dt,
        hold_heading,
        turn,
    )
    mission_id = mission.mission_id
    if (
        context.mission_id != mission_id
        or context.hold_station is not hold_station
        or context.invalid
        or context.last_directive is not directive
        or context.pending
        or context.zone_cache is not cache
    ):
        context = Context(mission_id, hold_station, False, directive, (), cache)
    new_memory = new_record(GuidanceMemory, (sup, time_s, integral, avoidance, context))
    internals = new_record(
        Internals,
        (
            speed_d,
            course_d,
            speed,
            chi,
            error,
            speed_error,
            active,
            phase,
            sup.target_seq,
            goal.distance_m,
            avoidance.escape is not None,
            vn,
            ve,
            saturated,
            goal.north_m if mode is not _IDLE else math.nan,
            goal.east_m if mode is not _IDLE else math.nan,
            via.via_ne[0] if via is not None else math.nan,
            via.via_ne[1] if via is not None else math.nan,
            mask,
        ),
    )
    command = new_record(ActuatorCommand, (left, right, rudder))
    return new_record(StepOutput, (command, new_memory, tuple(events) if events else (), internals))


def _hold(
    state: VesselState, station: StationState | None, dt: float, params: SupervisorParams
) -> tuple[StationState, Goal]:
    """Directive.HOLD: station keeping where the hold began (``station`` None: here)."""
    north, east = state.north_m, state.east_m
    return station_keep(
        station or StationState(north, east),
        north_m=north,
        east_m=east,
        velocity_n_m_s=state.velocity_north_m_s,
        velocity_e_m_s=state.velocity_east_m_s,
        time_s=state.time_s,
        dt_s=dt,
        params=params,
    )
