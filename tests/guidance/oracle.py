"""Oracles: the general or plainly written forms that the fast public functions are tested against.

Each public function on the control period's hot path is written for speed (plain floats, closed forms,
records reused when nothing changed). Here the same math is written the readable way, without those
shortcuts, so that property tests can compare the two on random inputs:

* :func:`compose_general` for :func:`guidance.nsb.compose`: the NSB composition over any tasks of the
  :class:`guidance.tasks.Task` protocol, with numpy's general pseudo-inverse;
* :func:`maneuver_reference` for :func:`guidance.heading.maneuver`: eqs. 10-12 and both allocations
  written out with ``np.clip``;
* :func:`supervise_reference` for :func:`guidance.supervisor.supervise`: the selection, acceptance,
  skip and restore rules as a plain loop that always builds new records.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import replace
from typing import NamedTuple

import numpy as np

from guidance.nsb import saturate
from guidance.supervisor import (
    Goal,
    GoalMode,
    Progress,
    StationState,
    SupervisorMemory,
    accept_radius_m,
    station_keep,
    unreachable_reason,
)
from guidance.tasks import Task, ZoneTask
from guidance.types import Event, EventKind, Mission, Phase, Target
from params import ManeuveringParams, SupervisorParams


class GeneralOutput(NamedTuple):
    """What :func:`compose_general` gives: the velocity, the active tasks' names, the saturation."""

    velocity_n_m_s: float
    velocity_e_m_s: float
    active: tuple[str, ...]
    saturated: bool
    unsaturated_n_m_s: float
    unsaturated_e_m_s: float


def compose_general(tasks: Sequence[Task], p: np.ndarray, max_speed_m_s: float) -> GeneralOutput:
    """v = v_1 + N_1 (v_2 + N_2 (... v_k)), N_i = I - pinv(J_i) J_i, with set-based activation, then saturation.

    Evaluated from the lowest priority upwards; a task takes part when :meth:`Task.is_active` holds for
    the velocity composed below it, saturated to ``max_speed_m_s`` (what the boat would be asked for).
    The parts c_i = N_1 ... N_{i-1} v_i are then saturated in priority order (:func:`guidance.nsb.saturate`).
    """
    eye = np.eye(2)
    velocity = np.zeros(2)
    active: list[Task] = []
    for task in reversed(tasks):
        speed = float(np.linalg.norm(velocity))
        seen = velocity * (max_speed_m_s / speed) if speed > max_speed_m_s else velocity
        if not task.is_active(p, seen):
            continue
        jac = task.jacobian(p)
        velocity = task.velocity(p) + (eye - np.linalg.pinv(jac) @ jac) @ velocity
        active.append(task)
    active.reverse()
    parts: list[tuple[float, float]] = []
    projector = eye
    for task in active:
        part = projector @ task.velocity(p)
        parts.append((float(part[0]), float(part[1])))
        jac = task.jacobian(p)
        projector = projector @ (eye - np.linalg.pinv(jac) @ jac)
    vn, ve, cut = saturate(parts, max_speed_m_s)
    return GeneralOutput(vn, ve, tuple(t.name for t in active), cut, float(velocity[0]), float(velocity[1]))


class ReferenceManeuver(NamedTuple):
    """The same fields as :class:`guidance.heading.ManeuverOutput`."""

    thrust_left_n: float
    thrust_right_n: float
    rudder_rad: float
    surge_integral_n: float
    course_rad: float
    heading_error_rad: float
    speed_m_s: float
    speed_error_m_s: float
    moment_n_m: float
    surge_n: float


def _wrap(angle: float) -> float:
    """angle + 2 k pi in [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def _clip(value: float, low: float, high: float) -> float:
    return float(np.clip(value, low, high))


def maneuver_reference(
    surge_integral_n: float,
    *,
    velocity_n_m_s: float,
    velocity_e_m_s: float,
    heading_rad: float,
    yaw_rate_rad_s: float,
    speed_desired_m_s: float,
    course_desired_rad: float,
    gains: ManeuveringParams,
    dt_s: float,
    hold_heading: bool = False,
    turn_sign: float = 0.0,
) -> ReferenceManeuver:
    """Eqs. 10-12 and the thrust allocation (:mod:`guidance.heading`'s notes), written out."""
    fwd, rev = gains.thrust_forward_max_n, gains.thrust_reverse_max_n
    speed = math.hypot(velocity_n_m_s, velocity_e_m_s)
    slow = speed < gains.course_min_speed_m_s
    chi = _wrap(heading_rad) if hold_heading or slow else math.atan2(velocity_e_m_s, velocity_n_m_s)
    error = _wrap(course_desired_rad - chi)
    if turn_sign != 0.0 and abs(error) > math.pi / 2 and math.copysign(1.0, error) != math.copysign(1.0, turn_sign):
        error += math.copysign(2.0 * math.pi, turn_sign)  # forced: the long way round
    moment = gains.kp_diff * error - gains.kd_diff * yaw_rate_rad_s
    rudder = _clip(
        gains.kp_rudder * error - gains.kd_rudder * yaw_rate_rad_s, -gains.rudder_max_rad, gains.rudder_max_rad
    )
    speed_error = speed_desired_m_s - speed
    wanted_diff = 2.0 * moment / gains.thruster_spacing_m
    if hold_heading:
        bow_n, bow_e = math.cos(heading_rad), math.sin(heading_rad)
        total = _clip(-gains.kp_surge * (velocity_n_m_s * bow_n + velocity_e_m_s * bow_e), -2.0 * rev, 2.0 * fwd)
        room = max(min(2.0 * fwd - total, 2.0 * rev + total), 0.0)
        diff = _clip(wanted_diff, -room, room)
        integral = 0.0
    else:
        shaping = math.cos(error / 2.0) ** 4
        limit = gains.integrator_limit_n
        integral = _clip(surge_integral_n + gains.ki_surge * speed_error * shaping * max(dt_s, 0.0), -limit, limit)
        wanted = (gains.kp_surge * speed_error + integral) * shaping
        diff = _clip(wanted_diff, -(fwd + rev), fwd + rev)
        total = _clip(wanted, -2.0 * rev + abs(diff), 2.0 * fwd - abs(diff))
        if (total < wanted and speed_error > 0.0) or (total > wanted and speed_error < 0.0):
            integral = _clip(surge_integral_n, -limit, limit)  # saturated the way e_U pushes: no wind-up
    left = _clip(0.5 * (total + diff), -rev, fwd)
    right = _clip(0.5 * (total - diff), -rev, fwd)
    return ReferenceManeuver(left, right, rudder, integral, chi, error, speed, speed_error, moment, total)


def _nearest(targets: Sequence[Target], done: set[int], north_m: float, east_m: float, order: int) -> Target | None:
    candidates = [t for t in targets if t.seq not in done]
    if not candidates:
        return None
    if order == 1:
        return min(candidates, key=lambda t: t.seq)
    return min(candidates, key=lambda t: (math.hypot(t.north_m - north_m, t.east_m - east_m), t.seq))


def supervise_reference(
    memory: SupervisorMemory,
    mission: Mission,
    zone_tasks: Sequence[ZoneTask],
    *,
    north_m: float,
    east_m: float,
    velocity_n_m_s: float,
    velocity_e_m_s: float,
    time_s: float,
    dt_s: float,
    params: SupervisorParams,
    go_home: bool = False,
) -> tuple[SupervisorMemory, Goal, Phase, tuple[Event, ...]]:
    """The supervisor's rules (:mod:`guidance.supervisor`'s docstring) as a plain loop."""
    events: list[Event] = []
    if not go_home:
        memory, goal = _targets_reference(memory, mission, zone_tasks, north_m, east_m, time_s, params, events)
        if goal is not None:
            return memory, goal, Phase.TRANSIT, tuple(events)
    station = memory.station
    restore = (mission.restore_north_m, mission.restore_east_m)
    if station is None or (station.north_m, station.east_m) != restore:
        station = StationState(*restore)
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
    inside_long_enough = station.inside_since_s is not None and time_s - station.inside_since_s >= params.hold_time_s
    if not station.reached_reported and inside_long_enough:
        station = replace(station, reached_reported=True)
        events.append(Event(EventKind.RESTORE_REACHED, time_s, None, "restore point held"))
    phase = Phase.HOLDING if station.inside_since_s is not None or station.reached_reported else Phase.RESTORE
    return replace(memory, station=station), goal, phase, tuple(events)


def _targets_reference(  # noqa: PLR0917 - the oracle's own helper
    memory: SupervisorMemory,
    mission: Mission,
    zone_tasks: Sequence[ZoneTask],
    north_m: float,
    east_m: float,
    time_s: float,
    params: SupervisorParams,
    events: list[Event],
) -> tuple[SupervisorMemory, Goal | None]:
    """Select, accept and skip targets until one is to be moved to (its goal) or none is left (None)."""
    visited, skipped = set(memory.visited), set(memory.skipped)
    target = next((t for t in mission.targets if t.seq == memory.target_seq), None)
    if target is not None and target.seq in visited | skipped:
        target = None
    progress = memory.progress
    while True:
        if target is None:
            target = _nearest(mission.targets, visited | skipped, north_m, east_m, params.order)
            if target is None:
                break
            progress = None
            reason = unreachable_reason(target, zone_tasks, accept_radius_m(target, params))
            if reason is not None:
                skipped.add(target.seq)
                events.append(Event(EventKind.TARGET_SKIPPED, time_s, target.seq, reason))
                target = None
                continue
        distance = math.hypot(target.north_m - north_m, target.east_m - east_m)
        if distance <= accept_radius_m(target, params):
            visited.add(target.seq)
            events.append(Event(EventKind.TARGET_REACHED, time_s, target.seq, f"within {distance:.1f} m"))
            target = None
            continue
        if progress is None:
            progress = Progress(distance, time_s)
        progress = progress.update(distance, time_s, params.stall_progress_m)
        if progress.stalled_for_s(time_s) > params.stall_time_s:
            skipped.add(target.seq)
            events.append(
                Event(EventKind.TARGET_SKIPPED, time_s, target.seq, f"no progress for {params.stall_time_s:g} s")
            )
            target = None
            continue
        if memory.announced_seq != target.seq:
            events.append(Event(EventKind.TARGET_SELECTED, time_s, target.seq, f"{distance:.1f} m away"))
        new = SupervisorMemory(
            frozenset(visited), frozenset(skipped), target.seq, target.seq, progress, False, memory.station, target
        )
        return new, Goal(GoalMode.TARGET, target.north_m, target.east_m, distance, target)
    if not memory.all_done:
        events.append(
            Event(EventKind.ALL_TARGETS_DONE, time_s, None, f"{len(visited)} reached, {len(skipped)} skipped")
        )
    done = replace(
        memory,
        visited=frozenset(visited),
        skipped=frozenset(skipped),
        target_seq=None,
        progress=None,
        all_done=True,
        target=None,
    )
    return done, None
