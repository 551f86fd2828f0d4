"""Supervisor: which point the boat heads for, and when a target counts as reached or skipped.

Rules (paper, plus what a field boat needs):

* **Selection** when there is no current target (at the start, after a target is reached or skipped):
  the *nearest unvisited* target (``SUP_ORDER`` = 0, the paper) or the lowest mission seq not yet
  done (``SUP_ORDER`` = 1). The choice then stays until the target is reached or skipped, so the boat
  does not flip between two targets while it goes round a zone. Ties go to the lower seq.
* **Acceptance**: within the item's radius (mission param2), 0 meaning ``SUP_REACH_RAD``.
* **Unreachable**: a target inside an exclusion zone, outside an inclusion zone, or deeper inside the
  shore margin than its acceptance radius can bridge, is skipped as soon as it is selected; a target
  that the boat has not got ``SUP_STALL_DIST`` closer to for ``SUP_STALL_TIME`` is skipped too. Each
  skip is a TARGET_SKIPPED event with the reason; a skipped target is never chased again.
* **Hold times**: a target with a hold time (``Target.hold_s``: NAV_WAYPOINT or LOITER_TIME param1)
  is reached when the boat first comes within its radius (HOLD_STARTED); the boat then keeps station
  there (as at the restore point, below) and the target counts as visited (TARGET_REACHED) once
  ``hold_s`` has passed, wherever the drift has taken it meanwhile (as Rover's ``verify_nav_wp``
  counts its loiter time from arrival). No stall skip while holding. A target held for good
  (LOITER_UNLIM, ``hold_s`` infinite) is selected only when no other target is left, and never
  counts as visited: the boat keeps it instead of going to the restore point.
* **Go-to point** (``SupervisorMemory.goto_ne``, the operator's DO_REPOSITION): while set, the targets
  wait (their stall clock restarts when it is cleared) and the boat goes to that point and keeps it
  (phase GOTO; GOTO_REACHED after ``SUP_HOLD_TIME`` within ``SUP_HOLD_RAD``). RTL still goes to the
  restore point.
* **Restore**: when every target is visited or skipped (ALL_TARGETS_DONE, once), go to the restore
  point and keep it (:class:`StationState`): drive back with the move-to-target task (at least
  ``SUP_HOLD_SPD``) when more than 0.6 ``SUP_HOLD_RAD`` away, and inside 0.25 ``SUP_HOLD_RAD`` stop
  thrusting and turn the bow into the drift (an under-actuated boat cannot hold a position, but it
  can let the drift take it stern first and drive straight back). RESTORE_REACHED after
  ``SUP_HOLD_TIME`` spent continuously within ``SUP_HOLD_RAD``.

Everything is a pure function of frozen values; the control step stores the returned
:class:`SupervisorMemory`.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import NamedTuple

from guidance._records import new_record
from guidance.tasks import (
    ConstraintKind,
    ExclusionCircleTask,
    ExclusionPolygonTask,
    KeepInsideCircleTask,
    KeepInsidePolygonTask,
    ZoneTask,
)
from guidance.types import Event, EventKind, Mission, Phase, Target
from params import SupervisorParams

__all__ = [
    "DRIFT_FILTER_TIME_S",
    "Goal",
    "GoalMode",
    "Progress",
    "StationState",
    "SupervisorMemory",
    "accept_radius_m",
    "select_target",
    "station_keep",
    "supervise",
    "unreachable_reason",
]

#: Time constant of the low-pass filter that estimates the drift velocity while station keeping.
DRIFT_FILTER_TIME_S = 10.0
_DRIVE_BACK_FRACTION = 0.6
_DRIFT_FRACTION = 0.25


@dataclass(frozen=True, slots=True)
class Progress:
    """Best distance to a goal so far and when it was last improved by the progress step."""

    best_distance_m: float
    since_s: float

    def update(self, distance_m: float, time_s: float, step_m: float) -> Progress:
        """A new tracker: improved (and the clock reset) when ``step_m`` closer than the best."""
        if distance_m < self.best_distance_m - step_m:
            return Progress(distance_m, time_s)
        return self

    def stalled_for_s(self, time_s: float) -> float:
        """How long since the last improvement."""
        return time_s - self.since_s


class GoalMode(enum.Enum):
    """What the boat does this period."""

    IDLE = "idle"  # nothing to do (no targets and no restore, or stopped)
    TARGET = "target"  # move to a target
    STATION = "station"  # station keeping: drive back towards the point
    DRIFT = "drift"  # station keeping: no surge, bow into the drift


# Enum members read once here: on CPython 3.11 each read of a member such as ``GoalMode.TARGET`` costs about
# 0.1 us (a plain name about 0.02 us), and the control period reads a dozen of them.
_TARGET, _STATION, _DRIFT = GoalMode.TARGET, GoalMode.STATION, GoalMode.DRIFT
_TRANSIT, _RESTORE, _HOLDING, _GOTO = Phase.TRANSIT, Phase.RESTORE, Phase.HOLDING, Phase.GOTO


@dataclass(frozen=True, slots=True)
class StationState:
    """Station keeping around a point.

    Attributes
    ----------
    north_m, east_m
        The point kept.
    drifting
        Whether the boat is in the drift sub-state.
    inside_since_s
        When the boat last entered ``SUP_HOLD_RAD`` (None while outside).
    reached_reported
        Whether RESTORE_REACHED has been sent.
    drift_n_m_s, drift_e_m_s
        Low-pass estimate of the drift velocity (measured while drifting).
    """

    north_m: float
    east_m: float
    drifting: bool = False
    inside_since_s: float | None = None
    reached_reported: bool = False
    drift_n_m_s: float = 0.0
    drift_e_m_s: float = 0.0


class Goal(NamedTuple):
    """The supervisor's decision for one period.

    A NamedTuple rather than a frozen dataclass: one is built every control period, and a tuple
    costs about a fifth (0.4 us against 1.4 us here; ``scripts/bench_guidance.py``). Immutable all
    the same.

    Attributes
    ----------
    mode
        See :class:`GoalMode`.
    north_m, east_m
        The point to move to (target, restore or hold point).
    distance_m
        Distance from the vessel to it (NaN-free; 0 when idle).
    target
        The current target in TARGET mode.
    min_speed_m_s
        A floor on the move-to-target speed (station keeping drive-back), else 0.
    heading_rad
        The heading to keep in DRIFT mode (bow into the drift), or None to keep the present one.
    """

    mode: GoalMode
    north_m: float
    east_m: float
    distance_m: float
    target: Target | None = None
    min_speed_m_s: float = 0.0
    heading_rad: float | None = None


@dataclass(frozen=True, slots=True)
class SupervisorMemory:
    """What the supervisor remembers between periods.

    Attributes
    ----------
    visited, skipped
        Mission seqs reached, and given up (both never selected again).
    target_seq
        The current target, or None (select at the next period).
    announced_seq
        The last target a TARGET_SELECTED event was sent for.
    progress
        Progress towards the current target (stall detection).
    all_done
        ALL_TARGETS_DONE has been sent.
    station
        Station keeping state (restore point, or the HOLD point), or None.
    target
        The current target item itself (saves a search by seq; trusted only while its seq is
        ``target_seq``, and the control step drops the memory when the mission changes).
    done_for
        The mission's targets (the tuple itself) for which the selection last found none left: while
        ``all_done`` holds with these sets for the same targets, there is nothing to select (a cache,
        not compared: every change to the sets clears ``all_done``).
    hold_since_s
        When the boat reached the current target, if it has a hold time and the hold is under way.
    goto_ne
        The operator's go-to point (north, east), or None: see the module docstring.
    """

    visited: frozenset[int] = frozenset()
    skipped: frozenset[int] = frozenset()
    target_seq: int | None = None
    announced_seq: int | None = None
    progress: Progress | None = None
    all_done: bool = False
    station: StationState | None = None
    target: Target | None = None
    done_for: tuple[Target, ...] | None = field(default=None, repr=False, compare=False)
    hold_since_s: float | None = None
    goto_ne: tuple[float, float] | None = None


def accept_radius_m(target: Target, params: SupervisorParams) -> float:
    """The target's own acceptance radius, or ``SUP_REACH_RAD`` when it is 0 (or not positive)."""
    radius = target.accept_radius_m
    return radius if radius > 0.0 and math.isfinite(radius) else params.reach_radius_m


def select_target(
    targets: Sequence[Target], done: frozenset[int], north_m: float, east_m: float, order: int
) -> Target | None:
    """The next target: nearest not in ``done`` (order 0) or lowest seq not in ``done`` (order 1).

    Ties in distance go to the lower seq. A target held for good (LOITER_UNLIM) comes only after every
    other one. None when every target is done.
    """
    best: Target | None = None
    best_key = (math.inf, math.inf, math.inf)
    for target in targets:
        if target.seq in done:
            continue
        last = 1.0 if target.hold_s == math.inf else 0.0
        if order == 1:
            key = (last, float(target.seq), 0.0)
        else:
            key = (last, math.hypot(target.north_m - north_m, target.east_m - east_m), float(target.seq))
        if key < best_key:
            best, best_key = target, key
    return best


def unreachable_reason(target: Target, zone_tasks: Sequence[ZoneTask], accept_m: float) -> str | None:
    """Why ``target`` cannot be reached through the zones, or None if it can.

    A target inside an exclusion zone (deeper than ``accept_m``'s share of nothing: the zone is the
    operator's no-go area, whatever the radius) or outside an inclusion zone is unreachable. A target
    within an exclusion zone's buffer (``NSB_ZONE_BUF``) or the shore margin is reachable: guidance
    shrinks that buffer to the target's own clearance while moving to it (``guidance.avoidance``).
    ``accept_m`` is kept for the callers; it does not widen the zone.
    """
    del accept_m
    for task in zone_tasks:
        c = task.constraint(target.north_m, target.east_m)
        if c.kind is ConstraintKind.OBSTACLE:
            if isinstance(task, ExclusionCircleTask | ExclusionPolygonTask) and c.error_m > task.buffer_m:
                return f"inside exclusion zone {task.zone_name}"
        elif isinstance(task, KeepInsideCircleTask | KeepInsidePolygonTask) and c.error_m > task.margin_m:
            return f"outside inclusion zone {task.zone_name}"
    return None


def station_keep(
    station: StationState,
    *,
    north_m: float,
    east_m: float,
    velocity_n_m_s: float,
    velocity_e_m_s: float,
    time_s: float,
    dt_s: float,
    params: SupervisorParams,
) -> tuple[StationState, Goal]:
    """One period of station keeping around ``station``'s point.

    Returns
    -------
    tuple
        The new :class:`StationState` and the :class:`Goal` (STATION or DRIFT).
    """
    distance = math.hypot(station.north_m - north_m, station.east_m - east_m)
    radius = params.hold_radius_m
    drifting = station.drifting
    if drifting and distance > _DRIVE_BACK_FRACTION * radius:
        drifting = False
    elif not drifting and distance < _DRIFT_FRACTION * radius:
        drifting = True
    inside_since = station.inside_since_s
    if distance <= radius:
        if inside_since is None:
            inside_since = time_s
    else:
        inside_since = None
    drift_n, drift_e = station.drift_n_m_s, station.drift_e_m_s
    if drifting and dt_s > 0.0:
        alpha = dt_s / DRIFT_FILTER_TIME_S
        alpha = 1.0 if alpha > 1.0 else alpha
        drift_n += alpha * (velocity_n_m_s - drift_n)
        drift_e += alpha * (velocity_e_m_s - drift_e)
    if (
        drifting is not station.drifting
        or inside_since != station.inside_since_s
        or drift_n != station.drift_n_m_s
        or drift_e != station.drift_e_m_s
    ):
        # (driving back, nothing changes from one period to the next: the record is kept)
        station = StationState(
            station.north_m, station.east_m, drifting, inside_since, station.reached_reported, drift_n, drift_e
        )
    if drifting:
        heading = math.atan2(-drift_e, -drift_n) if math.hypot(drift_n, drift_e) > 0.02 else None
        return station, new_record(Goal, (_DRIFT, station.north_m, station.east_m, distance, None, 0.0, heading))
    goal = (_STATION, station.north_m, station.east_m, distance, None, params.hold_speed_m_s, None)
    return station, new_record(Goal, goal)


def _target_by_seq(mission: Mission, seq: int | None) -> Target | None:
    if seq is None:
        return None
    for target in mission.targets:
        if target.seq == seq:
            return target
    return None


def supervise(  # noqa: PLR0917 - the control step calls it positionally (the hot path)
    memory: SupervisorMemory,
    mission: Mission,
    zone_tasks: Sequence[ZoneTask],
    north_m: float,
    east_m: float,
    velocity_n_m_s: float,
    velocity_e_m_s: float,
    time_s: float,
    dt_s: float,
    params: SupervisorParams,
    go_home: bool = False,
) -> tuple[SupervisorMemory, Goal, Phase, tuple[Event, ...]]:
    """One supervisor period for Directive.RUN (or RETURN with ``go_home``).

    Parameters
    ----------
    memory
        From the previous period.
    mission
        Targets, zones and the restore point.
    zone_tasks
        The mission's zone tasks (for the unreachable check).
    north_m, east_m, velocity_n_m_s, velocity_e_m_s
        The vessel.
    time_s, dt_s
        Flight-controller time and the period.
    params
        ``SUP_`` parameters.
    go_home
        RTL: leave the targets alone and keep the restore point.

    Returns
    -------
    tuple
        (new memory, goal, phase, events). The memory is ``memory`` itself when nothing in it changed.
    """
    events: list[Event] = []
    goto = memory.goto_ne if not go_home else None
    if not go_home and goto is None:
        memory, goal = _run_targets(
            memory, mission, zone_tasks, north_m, east_m, velocity_n_m_s, velocity_e_m_s, time_s, dt_s, params, events
        )
        if goal is not None:
            phase = _TRANSIT if goal.mode is _TARGET else _HOLDING
            return memory, goal, phase, tuple(events) if events else ()
    point = goto if goto is not None else (mission.restore_north_m, mission.restore_east_m)
    station = memory.station
    if station is None or (station.north_m, station.east_m) != point:
        station = StationState(point[0], point[1])
    station, goal = station_keep(
        station,
        north_m=north_m,
        east_m=east_m,
        velocity_n_m_s=velocity_n_m_s,
        velocity_e_m_s=velocity_e_m_s,
        time_s=time_s,
        dt_s=dt_s,
        params=params,
    )
    if (
        not station.reached_reported
        and station.inside_since_s is not None
        and time_s - station.inside_since_s >= params.hold_time_s
    ):
        station = replace(station, reached_reported=True)
        if goto is None:
            events.append(Event(EventKind.RESTORE_REACHED, time_s, None, "restore point held"))
        else:
            events.append(Event(EventKind.GOTO_REACHED, time_s, None, "go-to point held"))
    if goto is not None:
        phase = _GOTO
    else:
        phase = _HOLDING if station.inside_since_s is not None or station.reached_reported else _RESTORE
    if station is not memory.station:
        memory = SupervisorMemory(
            memory.visited,
            memory.skipped,
            memory.target_seq,
            memory.announced_seq,
            memory.progress,
            memory.all_done,
            station,
            memory.target,
            memory.done_for,
            memory.hold_since_s,
            memory.goto_ne,
        )
    return memory, goal, phase, tuple(events) if events else ()


def _run_targets(  # noqa: PLR0912, PLR0915, PLR0917 - private, positional on the hot path; one loop of cases
    memory: SupervisorMemory,
    mission: Mission,
    zone_tasks: Sequence[ZoneTask],
    north_m: float,
    east_m: float,
    velocity_n_m_s: float,
    velocity_e_m_s: float,
    time_s: float,
    dt_s: float,
    params: SupervisorParams,
    events: list[Event],
) -> tuple[SupervisorMemory, Goal | None]:
    """Select, accept, hold at and skip targets (events appended to ``events``): (memory, goal or None when done)."""
    if memory.all_done and memory.target_seq is None and memory.done_for is mission.targets:
        return memory, None  # as the last period found, with the same sets: nothing left (keeping the restore)
    visited, skipped = memory.visited, memory.skipped
    target = memory.target
    if target is None or target.seq != memory.target_seq:
        target = _target_by_seq(mission, memory.target_seq)
    progress = memory.progress
    hold_since = memory.hold_since_s
    if target is not None and (target.seq in visited or target.seq in skipped):
        target = None
    # a bounded loop: each pass either returns or moves one target into visited/skipped
    for _ in range(len(mission.targets) + 1):
        if target is None:
            hold_since = None
            target = select_target(mission.targets, visited | skipped, north_m, east_m, params.order)
            if target is None:
                break
            progress = None
            reason = unreachable_reason(target, zone_tasks, accept_radius_m(target, params))
            if reason is not None:
                skipped = skipped | {target.seq}
                events.append(Event(EventKind.TARGET_SKIPPED, time_s, target.seq, reason))
                target = None
                continue
        distance = math.hypot(target.north_m - north_m, target.east_m - east_m)
        radius = target.accept_radius_m  # accept_radius_m(), inlined
        within = distance <= (radius if radius > 0.0 and math.isfinite(radius) else params.reach_radius_m)
        if hold_since is not None or (within and target.hold_s > 0.0):
            if hold_since is None:
                hold_since = time_s
                how_long = "unlimited" if target.hold_s == math.inf else f"{target.hold_s:g} s"
                events.append(Event(EventKind.HOLD_STARTED, time_s, target.seq, how_long))
            if time_s - hold_since >= target.hold_s:
                visited = visited | {target.seq}
                events.append(Event(EventKind.TARGET_REACHED, time_s, target.seq, f"held {target.hold_s:g} s"))
                target = None
                continue
            return _hold_at(
                memory, target, visited, skipped, hold_since, north_m, east_m, velocity_n_m_s, velocity_e_m_s,
                time_s, dt_s, params, events,
            )  # fmt: skip
        if within:
            visited = visited | {target.seq}
            events.append(Event(EventKind.TARGET_REACHED, time_s, target.seq, f"within {distance:.1f} m"))
            target = None
            continue
        # Progress.update and .stalled_for_s, inlined
        if progress is None or distance < progress.best_distance_m - params.stall_progress_m:
            progress = Progress(distance, time_s)
        if time_s - progress.since_s > params.stall_time_s:
            skipped = skipped | {target.seq}
            events.append(
                Event(
                    EventKind.TARGET_SKIPPED,
                    time_s,
                    target.seq,
                    f"no progress for {params.stall_time_s:g} s",
                )
            )
            target = None
            continue
        announced = memory.announced_seq
        if announced != target.seq:
            events.append(Event(EventKind.TARGET_SELECTED, time_s, target.seq, f"{distance:.1f} m away"))
            announced = target.seq
        if (
            visited is memory.visited
            and skipped is memory.skipped
            and target.seq == memory.target_seq
            and announced == memory.announced_seq
            and progress is memory.progress
            and not memory.all_done
            and target is memory.target
            and memory.hold_since_s is None
        ):
            new = memory  # nothing changed: no new record (the common case in transit)
        else:
            new = SupervisorMemory(
                visited,
                skipped,
                target.seq,
                announced,
                progress,
                False,
                memory.station,
                target,
                None,
                None,
                memory.goto_ne,
            )
        return new, new_record(Goal, (_TARGET, target.north_m, target.east_m, distance, target, 0.0, None))
    all_done = memory.all_done
    if not all_done:
        all_done = True
        detail = f"{len(visited)} reached, {len(skipped)} skipped"
        events.append(Event(EventKind.ALL_TARGETS_DONE, time_s, None, detail))
    if (
        visited is memory.visited
        and skipped is memory.skipped
        and memory.target_seq is None
        and memory.progress is None
        and all_done == memory.all_done
        and memory.target is None
        and memory.done_for is mission.targets
        and memory.hold_since_s is None
    ):
        return memory, None  # nothing changed
    new = replace(
        memory,
        visited=visited,
        skipped=skipped,
        target_seq=None,
        progress=None,
        all_done=all_done,
        target=None,
        done_for=mission.targets,
        hold_since_s=None,
    )
    return new, None


def _hold_at(  # noqa: PLR0917 - private, positional: the arguments of _run_targets' hold case
    memory: SupervisorMemory,
    target: Target,
    visited: frozenset[int],
    skipped: frozenset[int],
    hold_since_s: float,
    north_m: float,
    east_m: float,
    velocity_n_m_s: float,
    velocity_e_m_s: float,
    time_s: float,
    dt_s: float,
    params: SupervisorParams,
    events: list[Event],
) -> tuple[SupervisorMemory, Goal]:
    """Station keeping at ``target`` during its hold time (the station state kept in ``memory.station``)."""
    station = memory.station
    if station is None or (station.north_m, station.east_m) != (target.north_m, target.east_m):
        station = StationState(target.north_m, target.east_m)
    station, goal = station_keep(
        station,
        north_m=north_m,
        east_m=east_m,
        velocity_n_m_s=velocity_n_m_s,
        velocity_e_m_s=velocity_e_m_s,
        time_s=time_s,
        dt_s=dt_s,
        params=params,
    )
    announced = memory.announced_seq
    if announced != target.seq:  # reached on selection (already there): still say it is the current item
        events.append(Event(EventKind.TARGET_SELECTED, time_s, target.seq, f"{goal.distance_m:.1f} m away"))
        announced = target.seq
    if (
        station is memory.station
        and hold_since_s == memory.hold_since_s
        and target is memory.target
        and announced == memory.announced_seq
        and visited is memory.visited
        and skipped is memory.skipped
    ):
        return memory, goal
    new = SupervisorMemory(
        visited, skipped, target.seq, announced, None, False, station, target, None, hold_since_s, memory.goto_ne
    )
    return new, goal
