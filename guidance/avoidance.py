"""Avoidance: the mission's zone tasks at the vessel, their NSB composition with the escape rule, the events.

:func:`guide` is the control step's NSB stage (INTERFACES section A): it evaluates the zone tasks that
can bind at the vessel, composes them over the move-to-target velocity (:func:`guidance.nsb.compose`),
runs the escape and blocked-passage rules (:mod:`guidance.escape`) and reports AVOIDANCE_ON/OFF,
ESCAPE_ON/OFF and ZONE_ENTERED.

* The zone tasks of a mission are built once (:class:`ZoneCache`, keyed by the zone tuple and the NSB
  parameters) and adapted to the point moved to (the goal buffer: a target inside a zone's buffer
  gets the buffer shrunk to its own clearance plus a share of the acceptance radius).
* In a passage narrower than two zones' buffers, the buffers share the water (:func:`_share_passage`).
* AVOIDANCE_ON (detail: the active zone tasks, and the zone an escape goes round while within
  ``NSB_PINCH_DIST`` of it) when a zone task becomes active or such an escape is on, AVOIDANCE_OFF
  after :data:`AVOIDANCE_OFF_DELAY_S` without any, so that the boundary chattering that set-based
  tasks show does not flood the operator.
* :func:`turn_away` picks the side of a turn of more than 90 deg near a zone.

Tasks are identified by their kind and zone index (:class:`guidance.tasks.Constraint`), never by name.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

from guidance._records import new_record
from guidance.escape import PINCH_COS, EscapeState, blocked_pair, follow_velocity, pinch_escape, update_escape
from guidance.geometry import wrap_angle
from guidance.heading import course_over_ground
from guidance.nsb import NsbOutput, compose, saturation_scale
from guidance.supervisor import Goal, GoalMode, Progress
from guidance.tasks import (
    TASK_ESCAPE,
    TASK_HOLD,
    TASK_TARGET,
    Constraint,
    ConstraintKind,
    ExclusionCircleTask,
    ZoneTask,
    barrier_speed,
    tasks_for_zones,
    with_buffer,
)
from guidance.types import Event, EventKind, VesselState, Zone
from params import ManeuveringParams, NsbParams

# Enum members read once here: on CPython 3.11 each read of a member such as ``GoalMode.TARGET`` costs about
# 0.1 us (a plain name about 0.02 us), and the control period reads a dozen of them.
_TARGET, _STATION, _DRIFT, _IDLE = GoalMode.TARGET, GoalMode.STATION, GoalMode.DRIFT, GoalMode.IDLE
_OBSTACLE = ConstraintKind.OBSTACLE

if TYPE_CHECKING:  # the route layer (shapely) is planned outside the control period; only its type here
    from guidance.route import Route

__all__ = [
    "AVOIDANCE_OFF_DELAY_S",
    "GOAL_SLACK_SHARE",
    "TURN_AWAY_BAND_M",
    "AvoidanceMemory",
    "ZoneCache",
    "for_goal",
    "guide",
    "turn_away",
    "zone_cache",
]

#: AVOIDANCE_OFF is reported once no zone task has been active for this long.
AVOIDANCE_OFF_DELAY_S = 2.0

#: A goal within a zone's buffer makes it the goal's clearance plus this share of the acceptance
#: radius: the boat still gets within the radius (from the outer side) and keeps that much more water.
GOAL_SLACK_SHARE = 0.6

#: A zone this close (outside its buffered edge) decides the direction of a turn of more than 90 deg.
TURN_AWAY_BAND_M = 3.0


class AvoidanceMemory(NamedTuple):
    """The escape and the avoidance-event state (changes only while near a zone).

    A NamedTuple rather than a frozen dataclass (the house default): one is built every period while
    a zone task is active (the time it was last active moves on). Immutable all the same.

    Attributes
    ----------
    escape
        The escape in progress, if any.
    escape_progress
        Progress towards the point while avoiding (escape trigger (b)).
    avoidance_on
        Whether AVOIDANCE_ON has been reported (and not yet AVOIDANCE_OFF).
    avoidance_last_s
        When a zone task was last active.
    zone_warned
        Whether ZONE_ENTERED has been reported for the present entry.
    """

    escape: EscapeState | None = None
    escape_progress: Progress | None = None
    avoidance_on: bool = False
    avoidance_last_s: float = -math.inf
    zone_warned: bool = False


@dataclass(frozen=True, slots=True)
class ZoneCache:
    """Zone tasks built from (zones, NSB parameters, the point moved to), reused while all three hold.

    A cache of a pure function, not state. ``tasks`` are the zone tasks as the parameters give them
    (the supervisor's reachability checks use these); ``near_tasks`` the same with each exclusion
    buffer (and the shore margin) shrunk to the goal's own clearance where the goal lies inside it,
    so that a target placed near a zone stays reachable while every other approach keeps the full
    buffer. ``circles`` lists the near tasks' exclusion circles as (north, east, reach^2, task) so
    the hot path rejects them without a call; ``others`` holds the remaining near tasks.

    ``clear`` is a disc (north, east, radius^2) in which none of the near tasks can bind
    (:meth:`~guidance.tasks.ExclusionCircleTask.clearance_m`): while the vessel is inside it, the
    zones are not evaluated at all. It holds for as long as the near tasks do, and a new one is drawn
    round the vessel when it leaves the old one in open water (radius 0 at first: no disc).
    """

    zones: object
    nsb: object
    tasks: tuple[ZoneTask, ...]
    goal_ne: tuple[float, float] | None = None
    near_tasks: tuple[ZoneTask, ...] = ()
    circles: tuple[tuple[float, float, float, ExclusionCircleTask], ...] = ()
    others: tuple[ZoneTask, ...] = ()
    clear: tuple[float, float, float] = (0.0, 0.0, 0.0)


def zone_cache(zones: tuple[Zone, ...], nsb: NsbParams) -> ZoneCache:
    """The zone tasks of ``zones`` (:func:`guidance.tasks.tasks_for_zones`), for no goal yet."""
    tasks = tasks_for_zones(zones, nsb)
    return for_goal(ZoneCache(zones, nsb, tasks), None)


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


def for_goal(cache: ZoneCache, goal_ne: tuple[float, float] | None, slack_m: float = 0.0) -> ZoneCache:
    """``cache`` for the point ``goal_ne`` (the same object when it is already for that point)."""
    if cache.near_tasks and cache.goal_ne == goal_ne:
        return cache
    near_tasks = tuple(_goal_buffer(t, goal_ne, slack_m) for t in cache.tasks)
    circles = tuple(
        (t.center_n_m, t.center_e_m, t.reach_m * t.reach_m, t) for t in near_tasks if isinstance(t, ExclusionCircleTask)
    )
    others = tuple(t for t in near_tasks if not isinstance(t, ExclusionCircleTask))
    return ZoneCache(cache.zones, cache.nsb, cache.tasks, goal_ne, near_tasks, circles, others)


#: A clear disc is drawn this much smaller than the least clearance (float rounding of the distances).
_CLEAR_MARGIN_M = 1e-6

#: The largest clear disc drawn (no zones at all: the disc is redrawn every this many metres).
_CLEAR_DISC_MAX_M = 1000.0


def _clear_disc(cache: ZoneCache, north_m: float, east_m: float) -> ZoneCache:
    """``cache`` with a new clear disc round (north_m, east_m) (the same cache if no task leaves room)."""
    radius = _CLEAR_DISC_MAX_M
    for task in cache.near_tasks:
        radius = min(radius, task.clearance_m(north_m, east_m))
    radius -= _CLEAR_MARGIN_M
    if radius <= 0.0:
        return cache
    disc = (north_m, east_m, radius * radius)
    return ZoneCache(
        cache.zones, cache.nsb, cache.tasks, cache.goal_ne, cache.near_tasks, cache.circles, cache.others, disc
    )


def _near(cache: ZoneCache, state: VesselState) -> list[Constraint]:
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
                closing = -(nn * vn + ne * ve)
                speed = barrier_speed(error, closing, circle.gain, circle.barrier_gain, circle.lookahead_s)
                c = (_OBSTACLE, circle.zone_index, circle.zone_name, nn, ne, error, speed)
                near.append(new_record(Constraint, c))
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


def _depth_key(c: Constraint) -> float:
    return -c.error_m


def _zone_order(c: Constraint) -> int:
    return c.zone_index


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


_TARGET_TASKS: tuple[str, ...] = ("target",)
_HOLD_TASKS: tuple[str, ...] = ("hold",)


def guide(  # noqa: PLR0917 - positional on the hot path
    state: VesselState,
    nsb: NsbParams,
    avoidance: AvoidanceMemory,
    seq: int | None,
    goal: Goal,
    cache: ZoneCache,
    events: list[Event],
    route: Route | None = None,
    warn_m: float = math.inf,
    routed: bool = False,
) -> tuple[float, float, tuple[str, ...], int, bool, AvoidanceMemory, Constraint | None, ZoneCache]:
    """NSB composition with the escape rule, and the avoidance events, for one period.

    Parameters
    ----------
    state
        The vessel.
    nsb
        ``NSB_`` parameters.
    avoidance
        From the previous period.
    seq
        The current target's seq (for the events), or None.
    goal
        The supervisor's point to move to.
    cache
        The mission's zone tasks for this goal (:func:`for_goal`).
    events
        This period's events; the avoidance events are appended.
    route
        The route layer's plan for this goal, if it leads there: the move-to-target velocity aims at
        its next corner.
    warn_m
        ``SUP_ZONE_WARN``: ZONE_ENTERED once the estimate is deeper than this in a zone.
    routed
        A route layer is at work (even one still planning): the escape rules stay off.

    Returns
    -------
    tuple
        (v_n, v_e, active task labels highest first, their TASKS bitmask, saturated, the new
        avoidance memory, the deepest zone constraint at the vessel or None, the zone cache with
        its clear disc for the next period).
    """
    north, east = state.north_m, state.east_m
    clear_n, clear_e, clear_r2 = cache.clear
    dn, de = north - clear_n, east - clear_e
    if dn * dn + de * de < clear_r2:
        near: list[Constraint] = []  # inside the clear disc: no zone task can bind
    else:
        near = _near(cache, state)
        if not near:
            cache = _clear_disc(cache, north, east)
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
        mask = 0
        if goal_n != 0.0 or goal_e != 0.0:
            if goal.mode is _TARGET:
                active, mask = _TARGET_TASKS, TASK_TARGET
            else:
                active, mask = _HOLD_TASKS, TASK_HOLD
        progress = avoidance.escape_progress
        if progress is not None and (goal.target.seq if goal.target is not None else None) != seq:
            progress = None
        on, last_s = avoidance.avoidance_on, avoidance.avoidance_last_s
        if on and state.time_s - last_s >= AVOIDANCE_OFF_DELAY_S:
            events.append(Event(EventKind.AVOIDANCE_OFF, state.time_s, seq, ""))
            on = False
        if progress is not avoidance.escape_progress or on is not avoidance.avoidance_on or avoidance.zone_warned:
            # far from every zone: the warning re-arms
            avoidance = new_record(AvoidanceMemory, (None, progress, on, last_s, False))
        return s * goal_n, s * goal_e, active, mask, s < 1.0, avoidance, near[0] if near else None, cache
    vn, ve, active, mask, saturated, avoidance = _guide_near(
        state, nsb, avoidance, seq, goal, cache.near_tasks, near, (goal_n, goal_e), events, warn_m, routed
    )
    return vn, ve, active, mask, saturated, avoidance, near[0] if near else None, cache


def _free_of(near: list[Constraint], goal_n: float, goal_e: float, nsb: NsbParams) -> bool:
    """No constraint binds the (saturated) move-to-target velocity and none holds the vessel in its buffer."""
    speed2 = goal_n * goal_n + goal_e * goal_e
    vmax = nsb.max_speed_m_s
    scale = vmax / math.sqrt(speed2) if speed2 > vmax * vmax else 1.0
    for c in near:  # noqa: SIM110 - a loop, not all() over a generator: 0.3 us less on the hot path
        if c.error_m > 0.0 or (c.jac_n * goal_n + c.jac_e * goal_e) * scale < c.speed_m_s:
            return False
    return True


def _active_tasks(
    bound: tuple[Constraint, ...], lowest: str, lowest_bit: int, lowest_n: float, lowest_e: float
) -> tuple[tuple[str, ...], int, tuple[Constraint, ...]]:
    """(the active task labels, their TASKS bitmask, the zone constraints that AVOIDANCE_ON reports).

    The lowest-priority task takes part while its velocity is not zero. A lone zone task over a zero
    lowest velocity is not reported as avoidance (the hold keeping a still boat off the shore).
    """
    moving = lowest_n != 0.0 or lowest_e != 0.0
    names = tuple(c.name for c in bound)
    mask = 0
    for c in bound:
        mask |= c.bit
    if moving:
        names = (*names, lowest)
        mask |= lowest_bit
    reported = bound if len(bound) > 1 or (bound and moving) else ()
    return names, mask, reported


def _guide_near(  # noqa: PLR0917 - private
    state: VesselState,
    nsb: NsbParams,
    avoidance: AvoidanceMemory,
    seq: int | None,
    goal: Goal,
    zone_tasks: tuple[ZoneTask, ...],
    near: list[Constraint],
    goal_velocity_ne: tuple[float, float],
    events: list[Event],
    warn_m: float,
    routed: bool = False,
) -> tuple[float, float, tuple[str, ...], int, bool, AvoidanceMemory]:
    """:func:`guide` inside or near a zone, or while escaping.

    ``routed``: the move-to-target velocity follows the route layer's plan, which already goes round the
    zones; the escape and blocked-passage rules (the local answers to the same traps) then stay off,
    else boundary following would fight the route and orbit a zone.
    """
    time_s = state.time_s
    if goal.mode is _TARGET:
        lowest, lowest_bit = "target", TASK_TARGET
    else:
        lowest, lowest_bit = "hold", TASK_HOLD
    goal_n, goal_e = goal_velocity_ne
    vmax = nsb.max_speed_m_s
    if routed:
        # the route layer's path: the composition alone (no escape rules)
        out = compose(near, goal_n, goal_e, vmax)
        active, mask, reported = _active_tasks(out.active, lowest, lowest_bit, goal_n, goal_e)
        if avoidance.escape is not None:
            events.append(Event(EventKind.ESCAPE_OFF, time_s, seq, "following the route"))
        on, last_s = _avoidance_events(avoidance, _zone_names(reported), time_s, seq, events)
        warned = _zone_warning(avoidance.zone_warned, near, zone_tasks, warn_m, time_s, seq, events)
        if (
            avoidance.escape is not None
            or avoidance.escape_progress is not None
            or avoidance.avoidance_on is not on
            or avoidance.avoidance_last_s != last_s
            or avoidance.zone_warned is not warned
        ):
            avoidance = new_record(AvoidanceMemory, (None, None, on, last_s, warned))
        return out.velocity_n_m_s, out.velocity_e_m_s, active, mask, out.saturated, avoidance
    out = compose(near, goal_n, goal_e, vmax)
    escape, escape_progress, escape_constraint = _update_escape(
        state,
        nsb,
        avoidance=avoidance,
        seq=seq,
        goal=goal,
        zone_tasks=zone_tasks,
        near=near,
        out=out,
        goal_velocity_ne=(goal_n, goal_e),
        events=events,
    )
    lowest_n, lowest_e = goal_n, goal_e
    if escape is not None and escape_constraint is not None:
        lowest_n, lowest_e = follow_velocity(escape_constraint, escape.side, vmax)
        lowest, lowest_bit = "escape", TASK_ESCAPE
        out = compose(near, lowest_n, lowest_e, vmax)
    if near and goal.mode in (_TARGET, _STATION):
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
            out, escape, escape_constraint, (lowest_n, lowest_e) = pinched
            lowest, lowest_bit = "escape", TASK_ESCAPE
    active, mask, reported = _active_tasks(out.active, lowest, lowest_bit, lowest_n, lowest_e)
    zones = _zone_names(reported)
    if (
        escape is not None
        and escape_constraint is not None
        and escape_constraint.error_m > -nsb.pinch_m
        and all(c.zone_index != escape.zone_index for c in reported)
    ):
        zones = (*zones, escape.zone_name)  # going round a zone, near it, is avoiding it
    on, last_s = _avoidance_events(avoidance, zones, time_s, seq, events)
    warned = _zone_warning(avoidance.zone_warned, near, zone_tasks, warn_m, time_s, seq, events)
    avoidance = new_record(AvoidanceMemory, (escape, escape_progress, on, last_s, warned))
    return out.velocity_n_m_s, out.velocity_e_m_s, active, mask, out.saturated, avoidance


def _zone_names(constraints: tuple[Constraint, ...]) -> tuple[str, ...]:
    return tuple(c.zone_name for c in constraints)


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
        where = "inside" if c.kind is _OBSTACLE else "outside"
        if depth > deepest:
            deepest, detail = depth, f"{where} {task.zone_name}"
    if deepest <= 0.0:
        return False
    if not warned and deepest > warn_m:
        events.append(Event(EventKind.ZONE_ENTERED, time_s, seq, f"{deepest:.1f} m {detail}"))
        return True
    return warned


def _avoidance_events(
    avoidance: AvoidanceMemory, zones: tuple[str, ...], time_s: float, seq: int | None, events: list[Event]
) -> tuple[bool, float]:
    """AVOIDANCE_ON when zones become active, AVOIDANCE_OFF after the delay without any."""
    avoidance_on, avoidance_last_s = avoidance.avoidance_on, avoidance.avoidance_last_s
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
    avoidance: AvoidanceMemory,
    seq: int | None,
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
    escape, escape_progress = avoidance.escape, avoidance.escape_progress
    escape_constraint = None
    if (goal.target.seq if goal.target is not None else None) != seq:
        escape_progress = None  # a new point: the avoiding-progress clock starts again
    # with nothing near and no escape there is nothing to decide; the progress clock is kept (it
    # survives edge chattering and resets on progress)
    if (escape is not None or near) and goal.mode in (_TARGET, _STATION):
        if escape is not None:
            escape_constraint = zone_tasks[escape.zone_index].constraint(north, east)
        decision = update_escape(
            escape,
            escape_progress,
            escape_constraint=escape_constraint,
            active=out.active,
            goal_velocity_ne=goal_velocity_ne,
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
    elif escape is not None and goal.mode not in (_TARGET, _STATION):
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
) -> tuple[NsbOutput, EscapeState, Constraint, tuple[float, float]] | None:
    """The blocked-passage rule (:func:`guidance.escape.blocked_pair`).

    Returns (the composition, the new or flipped escape, its zone's constraint, the boundary-following
    velocity), or None.
    """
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
    follow = follow_velocity(followed, new_escape.side, nsb.max_speed_m_s)
    return compose(near, follow[0], follow[1], nsb.max_speed_m_s), new_escape, followed, follow


def _goal_velocity(goal: Goal, north_m: float, east_m: float, nsb: NsbParams) -> tuple[float, float]:
    """The move-to-target CLIK velocity lambda2 (p_g - p), raised to the goal's speed floor."""
    if goal.mode is _DRIFT or goal.mode is _IDLE:
        return 0.0, 0.0
    vn = nsb.target_gain * (goal.north_m - north_m)
    ve = nsb.target_gain * (goal.east_m - east_m)
    floor = goal.min_speed_m_s if goal.min_speed_m_s <= nsb.max_speed_m_s else nsb.max_speed_m_s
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


def turn_away(state: VesselState, course_d: float, deepest: Constraint, gains: ManeuveringParams) -> float:
    """The side to turn to (+1 starboard, -1 port) when a turn of more than 90 deg is asked near a zone; else 0.

    An under-actuated hull turning round keeps moving along its old course for a turning radius, and
    the shorter way round may swing it into the zone beside it. The side that turns the velocity away
    from the nearest zone (d(J . u)/d chi > 0, u the unit velocity, J the zone's outward normal) is
    taken instead, whatever the length of the turn.
    """
    if deepest.error_m <= -TURN_AWAY_BAND_M:
        return 0.0
    chi = course_over_ground(
        state.velocity_north_m_s, state.velocity_east_m_s, state.heading_rad, gains.course_min_speed_m_s
    )
    if abs(wrap_angle(course_d - chi)) <= 0.5 * math.pi:
        return 0.0
    rate = -deepest.jac_n * math.sin(chi) + deepest.jac_e * math.cos(chi)
    return 1.0 if rate > 0.0 else -1.0
