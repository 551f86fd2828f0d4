"""The run report: a JSON-ready dict computed from the truth track, the world and the events heard.

Pure functions: the caller reads the files and passes in the world's clearance function (the physics
engineer's ``mavlink_sim.world.clearance_m`` bound to a world) and the plan's targets in the local frame.

Keys (issue 5, exactly these, plus extras)::

    scenario, completed, exit_reason, targets_total, targets_reached, targets_skipped, visit_order,
    collisions, min_clearance_m, mission_time_s, path_length_m, restore_reached, wall_time_s, realtime_factor

``targets_reached`` and ``targets_skipped`` are counts; ``visit_order`` is the mission sequence numbers in
the order reached and the extra ``skipped_seqs`` lists the skipped ones. ``mission_time_s`` is simulated time
from the mission start to the last target reached (None when no target was reached or the times are
unknown); ``realtime_factor`` is simulated time elapsed over wall time.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from mavlink_sim.runner.events import EventKind, RunEvent, reached_order, skipped_seqs
from mavlink_sim.runner.track import Track

__all__ = [
    "REPORT_KEYS",
    "ExitReason",
    "RunFacts",
    "build_report",
    "contact_count",
    "min_clearance",
    "path_length",
]

REPORT_KEYS = (
    "scenario",
    "completed",
    "exit_reason",
    "targets_total",
    "targets_reached",
    "targets_skipped",
    "visit_order",
    "collisions",
    "min_clearance_m",
    "mission_time_s",
    "path_length_m",
    "restore_reached",
    "wall_time_s",
    "realtime_factor",
)


class ExitReason:
    """The ``exit_reason`` values."""

    RESTORE_REACHED = "restore_reached"
    CONTACT = "contact"
    TIMEOUT = "timeout"
    TARGETS_MISSED = "targets_missed"
    PROCESS_EXITED = "process_exited"
    ERROR = "error"


@dataclass(frozen=True)
class RunFacts:
    """What the run itself knows (everything but the track and the world).

    Attributes
    ----------
    scenario
        Scenario name (the world file's directory or stem).
    stop_reason
        Why the runner stopped (an :class:`ExitReason` value).
    detail
        Human-readable detail of the stop (contact name, process that died, error).
    targets
        ``(seq, north_m, east_m)`` of every target in the plan, in plan order.
    events
        Everything heard, in arrival order (times in simulated seconds where known).
    mission_start_s
        Simulated time the mission was started, if known.
    wall_time_s
        Wall time from the simulator's start to the end of the run.
    sim_elapsed_s
        Simulated time that passed during ``sim_wall_s``, if known (the realtime factor's numerator).
    sim_wall_s
        The wall time over which ``sim_elapsed_s`` passed (None: ``wall_time_s``).
    extras
        Anything else to put in the report (seed, profile, mode, ...).
    """

    scenario: str
    stop_reason: str
    detail: str
    targets: tuple[tuple[int, float, float], ...]
    events: tuple[RunEvent, ...]
    mission_start_s: float | None
    wall_time_s: float
    sim_elapsed_s: float | None
    extras: Mapping[str, object]
    sim_wall_s: float | None = None


def path_length(north_m: Sequence[float] | np.ndarray, east_m: Sequence[float] | np.ndarray) -> float:
    """Length of the polyline through the points, metres."""
    north = np.asarray(north_m, dtype=np.float64)
    east = np.asarray(east_m, dtype=np.float64)
    if north.size < 2:
        return 0.0
    return float(np.sum(np.hypot(np.diff(north), np.diff(east))))


def min_clearance(track: Track, clearance: Callable[[float, float], float]) -> float | None:
    """Smallest clearance of the truth track to the true obstacles and shore (None for an empty track)."""
    if len(track) == 0:
        return None
    north, east = track["north_m"], track["east_m"]
    return min(clearance(float(n), float(e)) for n, e in zip(north, east, strict=True))


def contact_count(track: Track) -> int:
    """Number of contacts in the track: rows where ``contact`` turns non-empty."""
    count, previous = 0, ""
    for name in track.contact:
        if name and name != previous:
            count += 1
        previous = name
    return count


def _target_distances(track: Track | None, targets: Sequence[tuple[int, float, float]]) -> dict[str, float]:
    if track is None or len(track) == 0:
        return {}
    north, east = track["north_m"], track["east_m"]
    return {str(seq): float(np.min(np.hypot(north - n, east - e))) for seq, n, e in targets}


def _finite(value: float | None, digits: int) -> float | None:
    if value is None or not math.isfinite(value):
        return None
    return round(value, digits)


def build_report(
    facts: RunFacts, track: Track | None, clearance: Callable[[float, float], float] | None
) -> dict[str, object]:
    """The report dict (JSON-ready), :data:`REPORT_KEYS` first, then extras.

    Parameters
    ----------
    facts
        What the run knows.
    track
        The truth track, or None when the simulator left none.
    clearance
        ``clearance(north_m, east_m)`` against the world's true shapes, or None when there is no world.
    """
    reached = reached_order(facts.events)
    skipped = [seq for seq in skipped_seqs(facts.events) if seq not in {e.seq for e in reached}]
    restore = any(e.kind is EventKind.RESTORE for e in facts.events)
    contacts = [e.text for e in facts.events if e.kind is EventKind.CONTACT]
    collisions = max(contact_count(track) if track is not None else 0, len(contacts))
    clearance_m = min_clearance(track, clearance) if track is not None and clearance is not None else None
    length_m = path_length(track["north_m"], track["east_m"]) if track is not None else None
    times = [e.sim_time_s for e in reached if e.sim_time_s is not None]
    mission_time = None
    if times and facts.mission_start_s is not None and len(times) == len(reached):
        mission_time = max(times) - facts.mission_start_s
    total = len(facts.targets)
    completed = (
        facts.stop_reason == ExitReason.RESTORE_REACHED
        and restore
        and collisions == 0
        and len(reached) == total
        and not skipped
    )
    exit_reason = facts.stop_reason
    if facts.stop_reason == ExitReason.RESTORE_REACHED and not completed:
        exit_reason = ExitReason.CONTACT if collisions else ExitReason.TARGETS_MISSED
    factor = None
    span_wall = facts.sim_wall_s if facts.sim_wall_s is not None else facts.wall_time_s
    if facts.sim_elapsed_s is not None and span_wall > 0:
        factor = facts.sim_elapsed_s / span_wall
    report: dict[str, object] = {
        "scenario": facts.scenario,
        "completed": completed,
        "exit_reason": exit_reason,
        "targets_total": total,
        "targets_reached": len(reached),
        "targets_skipped": len(skipped),
        "visit_order": [e.seq for e in reached],
        "collisions": collisions,
        "min_clearance_m": _finite(clearance_m, 3),
        "mission_time_s": _finite(mission_time, 2),
        "path_length_m": _finite(length_m, 2),
        "restore_reached": restore,
        "wall_time_s": round(facts.wall_time_s, 3),
        "realtime_factor": _finite(factor, 1),
    }
    report["exit_detail"] = facts.detail
    report["skipped_seqs"] = skipped
    report["contacts"] = contacts or ([n for n in dict.fromkeys(track.contact) if n] if track is not None else [])
    report["reached_times_s"] = {
        str(e.seq): _finite(e.sim_time_s - facts.mission_start_s, 2)
        for e in reached
        if e.sim_time_s is not None and facts.mission_start_s is not None
    }
    report["target_min_distance_m"] = {k: round(v, 3) for k, v in _target_distances(track, facts.targets).items()}
    report["sim_time_s"] = _finite(facts.sim_elapsed_s, 2)
    report.update(facts.extras)
    return report
