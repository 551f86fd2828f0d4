"""The control step: supervisor -> NSB (with escape) -> maneuvering, one pure function per period.

:func:`control_step` is what the companion calls on each new vessel state (INTERFACES section A). It
takes the state, the mission, the parameters and the memory returned by the previous call, and
returns the actuator command, the new memory, the events of this period and the internals worth
plotting. Time comes only from ``state.time_s`` (flight-controller time): dt is the difference of
consecutive states, 0 on the first call and whenever time does not advance.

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
* Avoidance events: AVOIDANCE_ON (detail: the active zone tasks, and the zone an escape goes round
  while within ``NSB_PINCH_DIST`` of it) when a zone task becomes active or such an escape is on,
  AVOIDANCE_OFF after :data:`AVOIDANCE_OFF_DELAY_S` without any, so that the boundary chattering that
  set-based tasks show does not flood the operator.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, NamedTuple

from guidance.escape import PINCH_COS, EscapeState, blocked_pair, follow_velocity, pinch_escape, update_escape
from guidance.geometry import wrap_angle
from guidance.heading import HeadingSurgeState, course_over_ground, maneuver
from guidance.nsb import NsbOutput, compose_planar, compose_planar_parts, saturation_scale
from guidance.supervisor import (
    Goal,
    GoalMode,
    Progress,
    StationState,
    SupervisorMemory,
    _supervise,
    accept_radius_m,
    station_keep,
)
from guidance.tasks import (
    Constraint,
    ConstraintKind,
    ExclusionCircleTask,
    ZoneTask,
    barrier_speed,
    tasks_for_zones,
    with_buffer,
)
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
    Zone,
)
from params import NsbParams

if TYPE_CHECKING:  # the route layer (shapely) is planned outside the control period; only its type here
    from guidance.route import Route

__all__ = [
    "AVOIDANCE_OFF_DELAY_S",
    "STATION_TURN_FIRST_RAD",
    "TASK_BITS",
    "GuidanceMemory",
    "Internals",
    "StepOutput",
    "control_step",
    "initial_memory",
    "pause_memory",
    "restore_memory",
    "skip_target",
    "task_bitmask",
]

#: AVOIDANCE_OFF is reported once no zone task has been active for this long.
AVOIDANCE_OFF_DELAY_S = 2.0

#: Station keeping (or slower than TURN_IN_PLACE_SPEED_M_S): while chi_NSB is further than this from the
#: bow, turn in place before driving.
STATION_TURN_FIRST_RAD = math.radians(60.0)

#: Below this speed over ground a turn of more than STATION_TURN_FIRST_RAD is made in place.
TURN_IN_PLACE_SPEED_M_S = 0.5

#: ... and, within this of a zone's buffered edge with the bow pointing into the zone, of more than
#: BOW_CLEAR_RAD: driving off with the bow still into the zone carried the hull a turning circle into it.
BOW_CLEAR_BAND_M = 1.5
BOW_CLEAR_RAD = math.radians(20.0)

#: The companion's TASKS bitmask: task-name prefix -> bit.
TASK_BITS: dict[str, int] = {"obstacle": 1, "target": 2, "keep_inside": 4, "hold": 8, "escape": 16}


def task_bitmask(active_tasks: Iterable[str]) -> int:
    """The TASKS bitmask (1 obstacle, 2 target, 4 keep-inside, 8 hold, 16 escape) of task names."""
    mask = 0
    for name in active_tasks:
        mask |= TASK_BITS.get(name.split(":", 1)[0], 0)
    return mask


@dataclass(frozen=True, slots=True)
class _Avoidance:
    """The escape and the avoidance-event state (changes only while near a zone)."""

    escape: EscapeState | None = None
    escape_progress: Progress | None = None
    avoidance_on: bool = False
    avoidance_last_s: float = -math.inf
    zone_warned: bool = False


@dataclass(frozen=True, slots=True)
class _Context:
    """What changes only with the directive, the mission or an operator action."""

    mission_id: int | None = None
    hold_station: StationState | None = None
    invalid: bool = False
    last_directive: Directive = Directive.RUN
    pending: tuple[tuple[EventKind, int | None, str], ...] = ()
    zone_cache: _ZoneCache | None = field(default=None, repr=False, compare=False)


_NO_AVOIDANCE = _Avoidance()
_NO_CONTEXT = _Context()
_NO_SUPERVISOR = SupervisorMemory()


@dataclass(frozen=True, slots=True)
class GuidanceMemory:
    """Everything the step remembers between periods (frozen: each step returns a new one).

    The fields are grouped by how often they change, so that a period rebuilds only the small outer
    record and reuses the unchanged parts (a frozen dataclass costs about 0.15 us per field to build;
    see ``scripts/bench_guidance.py``). The properties give every item by name.

    Attributes
    ----------
    supervisor
        Visited/skipped sets, current target, station keeping.
    last_time_s
        ``time_s`` of the last valid state.
    surge_integral_n
        The surge integrator (:class:`guidance.heading.HeadingSurgeState`).
    avoidance
        Escape in progress, its progress clock, avoidance-event state.
    context
        Mission id, HOLD station, invalid flag, last directive, queued events, zone-task cache.
    """

    supervisor: SupervisorMemory = _NO_SUPERVISOR
    last_time_s: float | None = None
    surge_integral_n: float = 0.0
    avoidance: _Avoidance = _NO_AVOIDANCE
    context: _Context = _NO_CONTEXT

    @property
    def visited(self) -> frozenset[int]:
        """Mission seqs of the targets reached."""
        return self.supervisor.visited

    @property
    def skipped(self) -> frozenset[int]:
        """Mission seqs of the targets given up."""
        return self.supervisor.skipped

    @property
    def target_seq(self) -> int | None:
        """The current target's seq, or None."""
        return self.supervisor.target_seq

    @property
    def maneuver(self) -> HeadingSurgeState:
        """The maneuvering controller's memory (the surge integrator)."""
        return HeadingSurgeState(self.surge_integral_n)

    @property
    def mission_id(self) -> int | None:
        """The mission this memory belongs to (None until the first step)."""
        return self.context.mission_id

    @property
    def escape(self) -> EscapeState | None:
        """The escape in progress, if any."""
        return self.avoidance.escape

    @property
    def escape_progress(self) -> Progress | None:
        """Progress while avoiding (escape trigger (b))."""
        return self.avoidance.escape_progress

    @property
    def avoidance_on(self) -> bool:
        """Whether AVOIDANCE_ON has been reported (and not yet AVOIDANCE_OFF)."""
        return self.avoidance.avoidance_on

    @property
    def avoidance_last_s(self) -> float:
        """When a zone task was last active."""
        return self.avoidance.avoidance_last_s

    @property
    def hold_station(self) -> StationState | None:
        """Station keeping for Directive.HOLD."""
        return self.context.hold_station

    @property
    def invalid(self) -> bool:
        """The last state was missing or NaN."""
        return self.context.invalid

    @property
    def last_directive(self) -> Directive:
        """The directive of the last step."""
        return self.context.last_directive

    @property
    def pending(self) -> tuple[tuple[EventKind, int | None, str], ...]:
        """Events queued by :func:`skip_target`, sent at the next step."""
        return self.context.pending


@dataclass(frozen=True, slots=True)
class _ZoneCache:
    """Zone tasks built from (zones, NSB parameters, the point moved to), reused while all three hold.

    A cache of a pure function, not state. ``tasks`` are the zone tasks as the parameters give them
    (the supervisor's reachability checks use these); ``near_tasks`` the same with each exclusion
    buffer (and the shore margin) shrunk to the goal's own clearance where the goal lies inside it,
    so that a target placed near a zone stays reachable while every other approach keeps the full
    buffer. ``circles`` lists the near tasks' exclusion circles as (north, east, reach^2, task) so
    the hot path rejects them without a call; ``others`` holds the remaining near tasks.
    """

    zones: object
    nsb: object
    tasks: tuple[ZoneTask, ...]
    goal_ne: tuple[float, float] | None = None
    near_tasks: tuple[ZoneTask, ...] = ()
    circles: tuple[tuple[float, float, float, ExclusionCircleTask], ...] = ()
    others: tuple[ZoneTask, ...] = ()


def _zone_cache(zones: tuple[Zone, ...], nsb: NsbParams) -> _ZoneCache:
    tasks = tasks_for_zones(zones, nsb)
    return _for_goal(_ZoneCache(zones, nsb, tasks), None)


#: A goal within a zone's buffer makes it the goal's clearance plus this share of the acceptance
#: radius: the boat still gets within the radius (from the outer side) and keeps that much more water.
GOAL_SLACK_SHARE = 0.6


def _goal_buffer(task: ZoneTask, goal_ne: tuple[float, float] | None, slack_m: float = 0.0) -> ZoneTask:
    """``task`` keeping the goal's clearance + ``slack_m`` instead of its buffer, if the goal is within the buffer.

    The boat then reaches such a goal from the far side, ``slack_m`` short of it (inside the acceptance
    radius), and keeps that much more water between itself and the zone than the goal has; a goal just
    inside the buffer therefore gets a little more than the buffer.
    """
    if goal_ne is None:
        return task
    keep = task.kept_m
    clearance = keep - task.constraint(goal_ne[0], goal_ne[1]).error_m  # outside the zone, inside the fence
    if clearance >= keep:
        return task
    return with_buffer(task, max(clearance, 0.0) + slack_m)


def _for_goal(cache: _ZoneCache, goal_ne: tuple[float, float] | None, slack_m: float = 0.0) -> _ZoneCache:
    """``cache`` for the point ``goal_ne`` (the same object when it is already for that point)."""
    if cache.near_tasks and cache.goal_ne == goal_ne:
        return cache
    near_tasks = tuple(_goal_buffer(t, goal_ne, slack_m) for t in cache.tasks)
    circles = tuple(
        (t.center_n_m, t.center_e_m, t.reach_m * t.reach_m, t) for t in near_tasks if isinstance(t, ExclusionCircleTask)
    )
    others = tuple(t for t in near_tasks if not isinstance(t, ExclusionCircleTask))
    return _ZoneCache(cache.zones, cache.nsb, cache.tasks, goal_ne, near_tasks, circles, others)


def initial_memory() -> GuidanceMemory:
    """A fresh memory: nothing visited, no target yet."""
    return GuidanceMemory()


def restore_memory(visited: Iterable[int], skipped: Iterable[int] = ()) -> GuidanceMemory:
    """A memory that continues a mission: ``visited`` and ``skipped`` are never selected again."""
    return GuidanceMemory(SupervisorMemory(visited=frozenset(visited), skipped=frozenset(skipped)))


def skip_target(memory: GuidanceMemory, seq: int | None = None, reason: str = "operator") -> GuidanceMemory:
    """Operator skip (``seq`` None: give up the current target) or set-current (``seq``: go there next).

    Skipping queues a TARGET_SKIPPED event (detail ``reason``: "operator", or the route layer's "no
    route ...") for the next step. Setting the current target
    takes ``seq`` out of the visited and skipped sets and makes it the target (if the mission has no
    such seq the next step selects as usual).
    """
    sup = memory.supervisor
    if seq is None:
        if sup.target_seq is None:
            return memory
        sup = replace(sup, skipped=sup.skipped | {sup.target_seq}, target_seq=None, progress=None)
        pending = (*memory.pending, (EventKind.TARGET_SKIPPED, memory.supervisor.target_seq, reason))
        return GuidanceMemory(
            sup,
            memory.last_time_s,
            memory.surge_integral_n,
            replace(memory.avoidance, escape=None, escape_progress=None),
            replace(memory.context, pending=pending),
        )
    sup = replace(
        sup,
        visited=sup.visited - {seq},
        skipped=sup.skipped - {seq},
        target_seq=seq,
        progress=None,
        all_done=False,
    )
    return GuidanceMemory(
        sup,
        memory.last_time_s,
        memory.surge_integral_n,
        replace(memory.avoidance, escape=None, escape_progress=None),
        memory.context,
    )


def pause_memory(memory: GuidanceMemory) -> GuidanceMemory:
    """The memory to resume with after an idle period (disarmed, another mode, link lost, FC reboot).

    Keeps what the mission has achieved and chosen (visited, skipped, the current target, whether
    ALL_TARGETS_DONE / RESTORE_REACHED were reported, the mission id) and forgets everything that
    belongs to the moment the pause began: the HOLD station (a new hold holds where it begins), the
    stall and escape progress clocks, the escape itself (an ESCAPE_OFF "paused" event is queued if
    one was on), the restore-point dwell timer and drift estimate, the surge integrator, and the
    time of the last state (the next step has dt = 0, whatever the clock did meanwhile).
    """
    sup = memory.supervisor
    station = sup.station
    if station is not None:
        station = replace(station, drifting=False, inside_since_s=None, drift_n_m_s=0.0, drift_e_m_s=0.0)
    if sup.progress is not None or station is not sup.station:
        sup = replace(sup, progress=None, station=station)
    avoidance = memory.avoidance
    pending = memory.context.pending
    if avoidance.escape is not None:
        pending = (*pending, (EventKind.ESCAPE_OFF, sup.target_seq, "paused"))
    return GuidanceMemory(
        sup,
        None,
        0.0,
        _Avoidance(None, None, avoidance.avoidance_on, -math.inf),
        replace(memory.context, hold_station=None, last_directive=Directive.STOP, pending=pending),
    )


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

    @property
    def tasks_mask(self) -> int:
        """The TASKS bitmask of :attr:`active_tasks`."""
        return task_bitmask(self.active_tasks)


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
    context: _Context,
) -> StepOutput:
    new = GuidanceMemory(
        memory.supervisor,
        time_s if time_s is not None else memory.last_time_s,
        0.0,
        replace(memory.avoidance, escape=None, escape_progress=None),
        replace(context, last_directive=directive),
    )
    return StepOutput(NEUTRAL, new, tuple(events), _idle_internals(phase, new))


_TARGET_TASKS: tuple[str, ...] = ("target",)
_HOLD_TASKS: tuple[str, ...] = ("hold",)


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
        return _stopped(memory, events, Phase.IDLE, None, directive, replace(memory.context, invalid=True))
    time_s = state.time_s
    context = memory.context
    if context.mission_id is not None and context.mission_id != mission.mission_id:
        memory = GuidanceMemory()
        context = memory.context
    last = memory.last_time_s
    dt = time_s - last if last is not None and time_s > last else 0.0
    pending = context.pending
    events = [Event(kind, time_s, seq, detail) for kind, seq, detail in pending] if pending else []
    if directive is Directive.STOP:
        context = replace(context, invalid=False, pending=(), mission_id=mission.mission_id)
        return _stopped(memory, events, Phase.IDLE, time_s, directive, context)

    nsb = params.nsb
    cache = context.zone_cache
    if cache is None or cache.zones is not mission.zones or cache.nsb is not nsb:
        cache = _zone_cache(mission.zones, nsb)
    sup, hold_station, goal, phase = _plan(state, mission, params, memory, directive, cache.tasks, dt, events)
    if (goal.mode is GoalMode.TARGET or goal.mode is GoalMode.STATION) and cache.goal_ne != (goal.north_m, goal.east_m):
        if goal.target is not None:
            slack = GOAL_SLACK_SHARE * accept_radius_m(goal.target, params.supervisor)
        else:
            slack = GOAL_SLACK_SHARE * params.supervisor.hold_radius_m
        cache = _for_goal(cache, (goal.north_m, goal.east_m), slack)
    via = None
    if route is not None and route.goal_ne == (goal.north_m, goal.east_m) and goal.mode is not GoalMode.DRIFT:
        via = route
    warn_m = params.supervisor.zone_warn_m
    # a route layer at work (even one still planning for a new point) keeps the escape rules off
    routed = route is not None
    vn, ve, active, saturated, avoidance, deepest = _guide(state, nsb, memory, goal, cache, events, via, warn_m, routed)
    mode = goal.mode
    heading = state.heading_rad
    if mode is GoalMode.DRIFT:
        speed_d, course_d, hold_heading = 0.0, goal.heading_rad if goal.heading_rad is not None else heading, True
        active = (*active, "hold")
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
            if mode is GoalMode.STATION or vel_n * vel_n + vel_e * vel_e < TURN_IN_PLACE_SPEED_M_S**2:
                off = abs(wrap_angle(course_d - heading))
                hold_heading = off > STATION_TURN_FIRST_RAD or (
                    # close to a zone with the bow into it: finish the turn before driving off
                    off > BOW_CLEAR_RAD
                    and mode is GoalMode.TARGET
                    and deepest is not None
                    and deepest.error_m > -BOW_CLEAR_BAND_M
                    and deepest.jac_n * math.cos(heading) + deepest.jac_e * math.sin(heading) < 0.0
                )
    turn = 0.0 if hold_heading or speed_d <= 0.0 or deepest is None else _turn_away(state, course_d, deepest, params)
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
        context = _Context(mission_id, hold_station, False, directive, (), cache)
    new_memory = GuidanceMemory(sup, time_s, integral, avoidance, context)
    internals = Internals(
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
        goal.north_m if mode is not GoalMode.IDLE else math.nan,
        goal.east_m if mode is not GoalMode.IDLE else math.nan,
        via.via_ne[0] if via is not None else math.nan,
        via.via_ne[1] if via is not None else math.nan,
    )
    return StepOutput(ActuatorCommand(left, right, rudder), new_memory, tuple(events) if events else (), internals)


def _plan(  # noqa: PLR0917 - private, positional on the hot path
    state: VesselState,
    mission: Mission,
    params: GuidanceParams,
    memory: GuidanceMemory,
    directive: Directive,
    zone_tasks: tuple[ZoneTask, ...],
    dt: float,
    events: list[Event],
) -> tuple[SupervisorMemory, StationState | None, Goal, Phase]:
    """Supervisor (RUN / RETURN) or the HOLD station: where to go this period."""
    north, east = state.north_m, state.east_m
    sup = memory.supervisor
    if directive is Directive.RUN and memory.context.last_directive is not Directive.RUN:
        sup = replace(sup, progress=None)  # the stall clock restarts after a pause
    if directive is Directive.HOLD:
        hold_station = memory.context.hold_station or StationState(north, east)
        hold_station, goal = station_keep(
            hold_station,
            north_m=north,
            east_m=east,
            velocity_n_m_s=state.velocity_north_m_s,
            velocity_e_m_s=state.velocity_east_m_s,
            time_s=state.time_s,
            dt_s=dt,
            params=params.supervisor,
        )
        return sup, hold_station, goal, Phase.HOLDING
    sup, goal, phase, sup_events = _supervise(
        sup,
        mission,
        zone_tasks,
        north,
        east,
        state.velocity_north_m_s,
        state.velocity_east_m_s,
        state.time_s,
        dt,
        params.supervisor,
        directive is Directive.RETURN,
    )
    if sup_events:
        events.extend(sup_events)
    return sup, None, goal, phase


def _near(cache: _ZoneCache, state: VesselState) -> list[Constraint]:
    """The zone constraints whose barrier can bind at the vessel, deepest first."""
    north_m, east_m = state.north_m, state.east_m
    vn, ve = state.velocity_north_m_s, state.velocity_east_m_s
    near: list[Constraint] = []
    for cn, ce, reach2, circle in cache.circles:
        dn = north_m - cn
        de = east_m - ce
        rho2 = dn * dn + de * de
        if rho2 < reach2:
            # ExclusionCircleTask.constraint inlined (the hot path: no closest-point object)
            rho = math.sqrt(rho2)
            nn, ne = (dn / rho, de / rho) if rho > 1e-12 else (1.0, 0.0)
            error = circle.buffer_m - (rho - circle.radius_m)
            if error > -circle.band_m:
                speed = barrier_speed(error, -(nn * vn + ne * ve), circle.gain, circle.barrier_gain, circle.lookahead_s)
                near.append(Constraint(circle.name, ConstraintKind.OBSTACLE, circle.zone_index, nn, ne, error, speed))
    for task in cache.others:
        other = task.constraint_if_near(north_m, east_m, vn, ve)
        if other is not None:
            near.append(other)
    if len(near) > 1:
        near = _share_passage(near, cache.near_tasks, state)
        # deepest first; ties keep the zones' order (a stable sort, as tasks_for_zones lists them)
        near.sort(key=_zone_order)
        near.sort(key=_depth_key)
    return near


#: A zone this close (outside its buffered edge) decides the direction of a turn of more than 90 deg.
TURN_AWAY_BAND_M = 3.0


def _turn_away(state: VesselState, course_d: float, deepest: Constraint, params: GuidanceParams) -> float:
    """The side to turn to (+1 starboard, -1 port) when a turn of more than 90 deg is asked near a zone; else 0.

    An under-actuated hull turning round keeps moving along its old course for a turning radius, and
    the shorter way round may swing it into the zone beside it. The side that turns the velocity away
    from the nearest zone (d(J . u)/d chi > 0, u the unit velocity, J the zone's outward normal) is
    taken instead, whatever the length of the turn.
    """
    if deepest.error_m <= -TURN_AWAY_BAND_M:
        return 0.0
    chi = course_over_ground(
        state.velocity_north_m_s, state.velocity_east_m_s, state.heading_rad, params.maneuvering.course_min_speed_m_s
    )
    if abs(wrap_angle(course_d - chi)) <= 0.5 * math.pi:
        return 0.0
    rate = -deepest.jac_n * math.sin(chi) + deepest.jac_e * math.cos(chi)
    return 1.0 if rate > 0.0 else -1.0


def _share_passage(near: list[Constraint], tasks: tuple[ZoneTask, ...], state: VesselState) -> list[Constraint]:
    """In a passage narrower than the two buffers, the buffers share the water: the boat keeps the middle.

    Two zone constraints whose normals oppose and whose buffered regions both hold the vessel would
    push it against each other, and the higher priority one would push it into the other zone (an
    island's zone against the shore margin, a narrow channel). Their buffers shrink, in proportion, to
    what the passage between the zones themselves leaves (each zone's distance from the vessel added
    up), so both barriers meet in the middle and neither zone is entered.
    """
    out = list(near)
    count = len(out)
    for i in range(count):
        a = out[i]
        if a.error_m <= 0.0:
            continue
        for j in range(i + 1, count):
            b = out[j]
            if b.error_m <= 0.0 or a.jac_n * b.jac_n + a.jac_e * b.jac_e >= PINCH_COS:
                continue
            task_a, task_b = tasks[a.zone_index], tasks[b.zone_index]
            keep_a, keep_b = task_a.kept_m, task_b.kept_m
            gap = (keep_a - a.error_m) + (keep_b - b.error_m)  # water between the zones themselves
            if keep_a + keep_b <= 0.0 or gap >= keep_a + keep_b:
                continue
            share = max(gap, 0.0) / (keep_a + keep_b)
            north, east = state.north_m, state.east_m
            vn, ve = state.velocity_north_m_s, state.velocity_east_m_s
            out[i] = a = with_buffer(task_a, keep_a * share).constraint(north, east, vn, ve)
            out[j] = with_buffer(task_b, keep_b * share).constraint(north, east, vn, ve)
    return out


def _guide(  # noqa: PLR0917 - private, positional on the hot path
    state: VesselState,
    nsb: NsbParams,
    memory: GuidanceMemory,
    goal: Goal,
    cache: _ZoneCache,
    events: list[Event],
    route: Route | None = None,
    warn_m: float = math.inf,
    routed: bool = False,
) -> tuple[float, float, tuple[str, ...], bool, _Avoidance, Constraint | None]:
    """NSB composition with the escape rule, and the avoidance events.

    Returns (v_n, v_e, active task names, saturated, the new avoidance memory, the deepest zone
    constraint at the vessel or None).
    """
    north, east = state.north_m, state.east_m
    near = _near(cache, state)
    avoidance = memory.avoidance
    if route is not None and len(route.points) > 1:
        goal_n, goal_e = _via_velocity(route, north, east, nsb)
    else:
        goal_n, goal_e = _goal_velocity(goal, north, east, nsb)
    if (not near and avoidance.escape is None) or (
        routed and avoidance.escape is None and _free_of(near, goal_n, goal_e, nsb)
    ):
        # open water, or (following a route) near zones that neither bind nor hold the vessel in a
        # buffer: nothing to decide (the escape progress clock is kept, or dropped on a new point,
        # exactly as the full path below does)
        vmax = nsb.max_speed_m_s
        s = saturation_scale(0.0, 0.0, goal_n, goal_e, vmax)
        active: tuple[str, ...] = ()
        if goal_n != 0.0 or goal_e != 0.0:
            active = _TARGET_TASKS if goal.mode is GoalMode.TARGET else _HOLD_TASKS
        progress = avoidance.escape_progress
        seq = memory.supervisor.target_seq
        if progress is not None and (goal.target.seq if goal.target is not None else None) != seq:
            progress = None
        on, last_s = avoidance.avoidance_on, avoidance.avoidance_last_s
        if on and state.time_s - last_s >= AVOIDANCE_OFF_DELAY_S:
            events.append(Event(EventKind.AVOIDANCE_OFF, state.time_s, seq, ""))
            on = False
        if progress is not avoidance.escape_progress or on is not avoidance.avoidance_on or avoidance.zone_warned:
            avoidance = _Avoidance(None, progress, on, last_s)  # far from every zone: the warning re-arms
        return s * goal_n, s * goal_e, active, s < 1.0, avoidance, near[0] if near else None
    vn, ve, active, saturated, avoidance = _guide_near(
        state, nsb, memory, goal, cache.near_tasks, near, (goal_n, goal_e), events, warn_m, routed
    )
    return vn, ve, active, saturated, avoidance, near[0] if near else None


def _free_of(near: list[Constraint], goal_n: float, goal_e: float, nsb: NsbParams) -> bool:
    """No constraint binds the (saturated) move-to-target velocity and none holds the vessel in its buffer."""
    speed2 = goal_n * goal_n + goal_e * goal_e
    vmax = nsb.max_speed_m_s
    scale = vmax / math.sqrt(speed2) if speed2 > vmax * vmax else 1.0
    return all(c.error_m <= 0.0 and (c.jac_n * goal_n + c.jac_e * goal_e) * scale >= c.speed_m_s for c in near)


def _guide_near(  # noqa: PLR0917 - private
    state: VesselState,
    nsb: NsbParams,
    memory: GuidanceMemory,
    goal: Goal,
    zone_tasks: tuple[ZoneTask, ...],
    near: list[Constraint],
    goal_velocity_ne: tuple[float, float],
    events: list[Event],
    warn_m: float,
    routed: bool = False,
) -> tuple[float, float, tuple[str, ...], bool, _Avoidance]:
    """:func:`_guide` inside or near a zone, or while escaping.

    ``routed``: the move-to-target velocity follows the route layer's plan, which already goes round the
    zones; the escape and blocked-passage rules (the local answers to the same traps) then stay off,
    else boundary following would fight the route and orbit a zone.
    """
    time_s = state.time_s
    seq = memory.supervisor.target_seq
    lowest_name = "target" if goal.mode is GoalMode.TARGET else "hold"
    goal_n, goal_e = goal_velocity_ne
    vmax = nsb.max_speed_m_s
    if routed:
        # the route layer's path: the composition alone (no escape rules), no output object built
        vn, ve, bound, saturated, _, _ = compose_planar_parts(near, goal_n, goal_e, vmax)
        names = tuple(c.name for c in bound)
        active = (*names, lowest_name) if goal_n != 0.0 or goal_e != 0.0 else names
        if memory.escape is not None:
            events.append(Event(EventKind.ESCAPE_OFF, time_s, seq, "following the route"))
        zones = _zone_names(active) if len(active) > 1 else ()
        avoidance_on, avoidance_last_s = _avoidance_events(memory, zones, time_s, seq, events)
        warned = _zone_warning(memory.avoidance.zone_warned, near, zone_tasks, warn_m, time_s, seq, events)
        avoidance = memory.avoidance
        if (
            avoidance.escape is not None
            or avoidance.escape_progress is not None
            or avoidance.avoidance_on is not avoidance_on
            or avoidance.avoidance_last_s != avoidance_last_s
            or avoidance.zone_warned is not warned
        ):
            avoidance = _Avoidance(None, None, avoidance_on, avoidance_last_s, warned)
        return vn, ve, active, saturated, avoidance
    out = compose_planar(
        near, goal_n, goal_e, max_speed_m_s=vmax, lowest_name=lowest_name, lowest_error_m=goal.distance_m
    )
    escape, escape_progress, escape_constraint = _update_escape(
        state,
        nsb,
        memory=memory,
        goal=goal,
        zone_tasks=zone_tasks,
        near=near,
        out=out,
        goal_velocity_ne=(goal_n, goal_e),
        events=events,
    )
    if escape is not None and escape_constraint is not None:
        fol_n, fol_e = follow_velocity(escape_constraint, escape.side, vmax)
        out = compose_planar(
            near, fol_n, fol_e, max_speed_m_s=vmax, lowest_name="escape", lowest_error_m=goal.distance_m
        )
    if near and goal.mode in (GoalMode.TARGET, GoalMode.STATION):
        pinched = _pinch(
            state,
            nsb,
            goal=goal,
            zone_tasks=zone_tasks,
            near=near,
            out=out,
            escape=escape,
            escape_constraint=escape_constraint,
            events=events,
            seq=seq,
        )
        if pinched is not None:
            if escape is None:
                escape_progress = None  # a new escape: its own clocks take over
            out, escape, escape_constraint = pinched
    zones = _zone_names(out.active) if len(out.active) > 1 else ()
    if escape is not None and escape_constraint is not None and escape_constraint.error_m > -nsb.pinch_m:
        zones = _with(zones, escape.zone_name)  # going round a zone, near it, is avoiding it
    avoidance_on, avoidance_last_s = _avoidance_events(memory, zones, time_s, seq, events)
    warned = _zone_warning(memory.avoidance.zone_warned, near, zone_tasks, warn_m, time_s, seq, events)
    avoidance = _Avoidance(escape, escape_progress, avoidance_on, avoidance_last_s, warned)
    return out.velocity_n_m_s, out.velocity_e_m_s, out.active, out.saturated, avoidance


def _zone_warning(  # noqa: PLR0917 - private
    warned: bool,
    near: list[Constraint],
    zone_tasks: tuple[ZoneTask, ...],
    warn_m: float,
    time_s: float,
    seq: int | None,
    events: list[Event],
) -> bool:
    """ZONE_ENTERED once the estimate is deeper than ``warn_m`` in a zone; re-armed once out of every zone."""
    if all(c.error_m <= 0.0 for c in near):
        return False  # outside every buffered edge, so outside every zone: re-armed
    deepest, detail = 0.0, ""
    for c in near:
        task = zone_tasks[c.zone_index]
        depth = c.error_m - task.kept_m
        where = "inside" if c.kind is ConstraintKind.OBSTACLE else "outside"
        if depth > deepest:
            deepest, detail = depth, f"{where} {task.zone_name}"
    if deepest <= 0.0:
        return False
    if not warned and deepest > warn_m:
        events.append(Event(EventKind.ZONE_ENTERED, time_s, seq, f"{deepest:.1f} m {detail}"))
        return True
    return warned


def _with(names: tuple[str, ...], name: str) -> tuple[str, ...]:
    return names if name in names else (*names, name)


def _avoidance_events(
    memory: GuidanceMemory, zones: tuple[str, ...], time_s: float, seq: int | None, events: list[Event]
) -> tuple[bool, float]:
    """AVOIDANCE_ON when zones become active, AVOIDANCE_OFF after the delay without any."""
    avoidance_on, avoidance_last_s = memory.avoidance_on, memory.avoidance_last_s
    if zones:
        if not avoidance_on:
            events.append(Event(EventKind.AVOIDANCE_ON, time_s, seq, ", ".join(zones)))
        return True, time_s
    if avoidance_on and time_s - avoidance_last_s >= AVOIDANCE_OFF_DELAY_S:
        events.append(Event(EventKind.AVOIDANCE_OFF, time_s, seq, ""))
        return False, avoidance_last_s
    return avoidance_on, avoidance_last_s


def _update_escape(
    state: VesselState,
    nsb: NsbParams,
    *,
    memory: GuidanceMemory,
    goal: Goal,
    zone_tasks: tuple[ZoneTask, ...],
    near: list[Constraint],
    out: NsbOutput,
    goal_velocity_ne: tuple[float, float],
    events: list[Event],
) -> tuple[EscapeState | None, Progress | None, Constraint | None]:
    """The escape rule for one period: (escape, its progress clock, the followed zone's constraint)."""
    north, east = state.north_m, state.east_m
    time_s = state.time_s
    seq = memory.supervisor.target_seq
    goal_n, goal_e = goal_velocity_ne
    escape, escape_progress = memory.escape, memory.escape_progress
    escape_constraint = None
    if (goal.target.seq if goal.target is not None else None) != seq:
        escape_progress = None  # a new point: the avoiding-progress clock starts again
    # with nothing near and no escape there is nothing to decide; the progress clock is kept (it
    # survives edge chattering and resets on progress)
    if (escape is not None or near) and goal.mode in (GoalMode.TARGET, GoalMode.STATION):
        if escape is not None:
            escape_constraint = zone_tasks[escape.zone_index].constraint(north, east)
        decision = update_escape(
            escape,
            escape_progress,
            near,
            escape_constraint=escape_constraint,
            active_names=out.active,
            goal_velocity_ne=(goal_n, goal_e),
            goal_ne=(goal.north_m, goal.east_m),
            position_ne=(north, east),
            velocity_ne=(state.velocity_north_m_s, state.velocity_east_m_s),
            time_s=time_s,
            params=nsb,
        )
        if decision.state is not None and (escape is None or decision.state.zone_index != escape.zone_index):
            escape_constraint = zone_tasks[decision.state.zone_index].constraint(north, east)
        escape, escape_progress = decision.state, decision.progress
        if decision.turned_on:
            events.append(Event(EventKind.ESCAPE_ON, time_s, seq, decision.reason))
        if decision.turned_off:
            events.append(Event(EventKind.ESCAPE_OFF, time_s, seq, decision.reason))
    elif escape is not None and goal.mode not in (GoalMode.TARGET, GoalMode.STATION):
        events.append(Event(EventKind.ESCAPE_OFF, time_s, seq, "station keeping"))
        escape, escape_progress = None, None
    return escape, escape_progress, escape_constraint


def _pinch(
    state: VesselState,
    nsb: NsbParams,
    *,
    goal: Goal,
    zone_tasks: tuple[ZoneTask, ...],
    near: list[Constraint],
    out: NsbOutput,
    escape: EscapeState | None,
    escape_constraint: Constraint | None,
    events: list[Event],
    seq: int | None,
) -> tuple[NsbOutput, EscapeState, Constraint] | None:
    """The blocked-passage rule (:func:`guidance.escape.blocked_pair`): a new or flipped escape, or None."""
    north, east = state.north_m, state.east_m
    pinch = nsb.pinch_m
    close = list(near)
    near_zones = {c.zone_index for c in near}
    for task in zone_tasks:
        if task.zone_index not in near_zones:
            c = task.constraint(north, east)
            if c.error_m > -pinch:
                close.append(c)
    pair = blocked_pair(close, (out.velocity_n_m_s, out.velocity_e_m_s), pinch)
    if pair is None:
        return None
    new_escape, turned_on, reason = pinch_escape(
        escape,
        pair,
        escape_constraint,
        goal_ne=(goal.north_m, goal.east_m),
        position_ne=(north, east),
        time_s=state.time_s,
    )
    if turned_on:
        events.append(Event(EventKind.ESCAPE_ON, state.time_s, seq, reason))
    if new_escape is escape:
        return None
    followed = zone_tasks[new_escape.zone_index].constraint(north, east)
    vmax = nsb.max_speed_m_s
    fol_n, fol_e = follow_velocity(followed, new_escape.side, vmax)
    out = compose_planar(near, fol_n, fol_e, max_speed_m_s=vmax, lowest_name="escape", lowest_error_m=goal.distance_m)
    return out, new_escape, followed


def _depth_key(c: Constraint) -> float:
    return -c.error_m


def _zone_order(c: Constraint) -> int:
    return c.zone_index


def _goal_velocity(goal: Goal, north_m: float, east_m: float, nsb: NsbParams) -> tuple[float, float]:
    """The move-to-target CLIK velocity lambda2 (p_g - p), raised to the goal's speed floor."""
    if goal.mode in (GoalMode.DRIFT, GoalMode.IDLE):
        return 0.0, 0.0
    vn = nsb.target_gain * (goal.north_m - north_m)
    ve = nsb.target_gain * (goal.east_m - east_m)
    floor = min(goal.min_speed_m_s, nsb.max_speed_m_s)
    speed = math.hypot(vn, ve)
    if 0.0 < speed < floor:
        vn, ve = vn * floor / speed, ve * floor / speed
    return vn, ve


def _via_velocity(route: Route, north_m: float, east_m: float, nsb: NsbParams) -> tuple[float, float]:
    """Towards the route's next corner at lambda_2 x the length left along the route (saturated later).

    Aiming at a corner with lambda_2 (p_via - p) would slow the boat at every corner; the speed is the
    move-to-target law's for the whole remaining route instead, so the boat passes corners at cruise
    and slows only on the last leg.
    """
    via_n, via_e = route.via_ne
    dn, de = via_n - north_m, via_e - east_m
    distance = math.hypot(dn, de)
    if distance <= 0.0:
        return 0.0, 0.0
    speed = nsb.target_gain * (distance + route.remaining_after_via_m())
    return speed * dn / distance, speed * de / distance


def _zone_names(active: Sequence[str]) -> tuple[str, ...]:
    return tuple(name.split(":", 1)[1] for name in active if name.startswith(("obstacle:", "keep_inside:")))
