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

The judge's keys (issue 8), :data:`JUDGE_KEYS`, follow them, all on the truth track::

    max_zone_penetration_m, max_zone_penetration_zone, max_zone_penetration_at, min_obstacle_clearance_m,
    min_obstacle_clearance_name, path_to_last_target_m, straight_tour_m, path_ratio, restore_error_m,
    restore_error_mean_m

``max_zone_penetration_m`` is the deepest entry of the track (the hull's centre, as the companion sees its
own position) into any exclusion zone of the plan, or the farthest it went outside an inclusion fence; 0.0
when never inside one, and ``max_zone_penetration_zone`` / ``_at`` (``{t_s, north_m, east_m}``, ``t_s`` on the
track's clock) are then None. ``min_obstacle_clearance_m`` is the least gap between the hull footprint and a
true obstacle or the shore (0 at contact). ``path_to_last_target_m`` is the track's length from the mission
start to the moment the last target was reached, ``straight_tour_m`` the straight legs from the track's
position at the mission start through the reached targets in the order they were reached, ``path_ratio`` their
ratio. ``restore_error_m`` / ``_mean_m`` are the largest and mean distance from the restore point over the last
:data:`RESTORE_WINDOW_S` of the track, when ``Restore reached`` was heard (else None).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from mavlink_sim.runner.events import EventKind, RunEvent, reached_order, skipped_seqs
from mavlink_sim.runner.track import FloatArray, Track

__all__ = [
    "JUDGE_KEYS",
    "REPORT_KEYS",
    "RESTORE_WINDOW_S",
    "ExitReason",
    "HullGap",
    "JudgeInputs",
    "Penetration",
    "RunFacts",
    "ZoneCircle",
    "ZonePolygon",
    "build_report",
    "contact_count",
    "max_zone_penetration",
    "min_clearance",
    "min_hull_clearance",
    "path_between",
    "path_length",
    "position_at",
    "restore_error",
    "straight_tour",
    "zone_depth",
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

JUDGE_KEYS = (
    "max_zone_penetration_m",
    "max_zone_penetration_zone",
    "max_zone_penetration_at",
    "min_obstacle_clearance_m",
    "min_obstacle_clearance_name",
    "path_to_last_target_m",
    "straight_tour_m",
    "path_ratio",
    "restore_error_m",
    "restore_error_mean_m",
)
"""The judge's keys (issue 8); in the report right after :data:`REPORT_KEYS`."""

RESTORE_WINDOW_S = 10.0
"""The restore error is measured over this last stretch of the track, s."""

Point = tuple[float, float]
HullGap = Callable[[float, float, float], tuple[float, "str | None"]]
"""``gap(north_m, east_m, heading_rad) -> (gap_m, name)``: the hull footprint's gap to the nearest true shape
(:func:`mavlink_sim.world.hull_gap` bound to a world and a hull)."""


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


# ------------------------------------------------------------------------------------------ the judge's keys


@dataclass(frozen=True, slots=True)
class ZoneCircle:
    """A circular fence of the plan in the local frame.

    Attributes
    ----------
    name
        As the companion names it (``circle <fence seq>``, ``keep-in circle <fence seq>``).
    north_m, east_m, radius_m
        Centre and radius, metres.
    inclusion
        True for a keep-in fence (the boat must stay inside), False for a safety zone.
    """

    name: str
    north_m: float
    east_m: float
    radius_m: float
    inclusion: bool = False


@dataclass(frozen=True, slots=True)
class ZonePolygon:
    """A polygonal fence of the plan in the local frame.

    Attributes
    ----------
    name
        As the companion names it (``polygon <k>``, ``keep-in <k>``, k counting every polygon from 1).
    vertices
        ``(north_m, east_m)`` in order (open ring).
    inclusion
        True for a keep-in fence (the shore line of the plan), False for a safety zone.
    """

    name: str
    vertices: tuple[Point, ...]
    inclusion: bool = False


Zone = ZoneCircle | ZonePolygon


@dataclass(frozen=True, slots=True)
class Penetration:
    """The deepest entry into a zone.

    Attributes
    ----------
    depth_m
        How far inside an exclusion zone (or outside an inclusion fence), metres; 0.0 when never.
    zone
        The zone's name, or None when never inside.
    index
        The track row where it happened, or None.
    """

    depth_m: float
    zone: str | None
    index: int | None


def _points_in_polygon(north: FloatArray, east: FloatArray, vertices: Sequence[Point]) -> NDArray[np.bool_]:
    """Even-odd rule for many points at once (the same rule as :func:`mavlink_sim.world.point_in_polygon`)."""
    inside = np.zeros(north.shape, dtype=bool)
    vn = [v[0] for v in vertices]
    ve = [v[1] for v in vertices]
    j = len(vertices) - 1
    for i in range(len(vertices)):
        straddles = (ve[i] > east) != (ve[j] > east)
        if ve[j] != ve[i]:
            cross_n = vn[i] + (east - ve[i]) * (vn[j] - vn[i]) / (ve[j] - ve[i])
            inside ^= straddles & (north < cross_n)
        j = i
    return inside


def _distance_to_boundary(north: FloatArray, east: FloatArray, vertices: Sequence[Point]) -> FloatArray:
    """Distance from each point to the closed polygon boundary, metres."""
    best = np.full(north.shape, np.inf)
    an, ae = vertices[-1]
    for bn, be in vertices:
        dn, de = bn - an, be - ae
        length2 = dn * dn + de * de
        t = ((north - an) * dn + (east - ae) * de) / length2 if length2 > 0.0 else np.zeros(north.shape)
        t = np.clip(t, 0.0, 1.0)
        best = np.minimum(best, np.hypot(north - an - t * dn, east - ae - t * de))
        an, ae = bn, be
    return best


def zone_depth(
    zone: Zone, north_m: FloatArray | Sequence[float] | float, east_m: FloatArray | Sequence[float] | float
) -> FloatArray:
    """Signed depth of points into a zone's forbidden side, metres.

    Parameters
    ----------
    zone
        An exclusion zone (forbidden inside) or an inclusion fence (forbidden outside).
    north_m, east_m
        (n,) arrays or scalars, local frame.

    Returns
    -------
    (n,) array: the distance to the zone's edge, positive on the forbidden side (inside an exclusion zone,
    outside an inclusion fence), negative on the allowed side.
    """
    north = np.atleast_1d(np.asarray(north_m, dtype=np.float64))
    east = np.atleast_1d(np.asarray(east_m, dtype=np.float64))
    if isinstance(zone, ZoneCircle):
        inside_by = zone.radius_m - np.hypot(north - zone.north_m, east - zone.east_m)
    else:
        distance = _distance_to_boundary(north, east, zone.vertices)
        inside_by = np.where(_points_in_polygon(north, east, zone.vertices), distance, -distance)
    return np.asarray(-inside_by if zone.inclusion else inside_by, dtype=np.float64)


def max_zone_penetration(track: Track, zones: Sequence[Zone]) -> Penetration:
    """The deepest entry of the track into any zone's forbidden side (see :func:`zone_depth`).

    Returns
    -------
    ``Penetration(0.0, None, None)`` when the track never enters one (or there are no zones or rows).
    """
    best = Penetration(0.0, None, None)
    if len(track) == 0:
        return best
    north, east = track["north_m"], track["east_m"]
    for zone in zones:
        depth = zone_depth(zone, north, east)
        index = int(np.argmax(depth))
        if depth[index] > best.depth_m:
            best = Penetration(float(depth[index]), zone.name, index)
    return best


def min_hull_clearance(
    track: Track,
    gap: HullGap,
    clearance: Callable[[float, float], float] | None = None,
    reach_m: float = 0.0,
) -> tuple[float, str | None, int] | None:
    """Least gap between the hull footprint and the true shapes over the track.

    Parameters
    ----------
    track
        The truth track (``north_m``, ``east_m``, ``heading_deg``).
    gap
        The hull's gap function (:data:`HullGap`).
    clearance
        Optional: the centre point's clearance (:func:`mavlink_sim.world.clearance_m` bound to the world).
        With it, rows are tried nearest first and the search stops once ``clearance - reach_m`` exceeds the
        best gap found: exact, since no part of the hull is farther than ``reach_m`` from its centre.
    reach_m
        Half the hull's diagonal, metres (used with ``clearance``).

    Returns
    -------
    ``(gap_m, name, row)``, or None for an empty track or a world without shapes.
    """
    if len(track) == 0:
        return None
    north, east = track["north_m"], track["east_m"]
    heading = np.radians(track["heading_deg"])
    rows: Sequence[int] | NDArray[np.intp] = range(len(track))
    bounds: FloatArray | None = None
    if clearance is not None:
        bounds = np.array([clearance(float(n), float(e)) for n, e in zip(north, east, strict=True)]) - reach_m
        rows = np.argsort(bounds, kind="stable")
    best: tuple[float, str | None, int] | None = None
    for row in rows:
        if bounds is not None and best is not None and bounds[row] > best[0]:
            break
        value, name = gap(float(north[row]), float(east[row]), float(heading[row]))
        if math.isfinite(value) and (best is None or value < best[0]):
            best = (value, name, int(row))
    return best


def position_at(track: Track, t_s: float) -> Point | None:
    """The track's position at ``t_s`` (linear between rows, clamped to the ends); None for an empty track."""
    if len(track) == 0:
        return None
    t = track["t_s"]
    return float(np.interp(t_s, t, track["north_m"])), float(np.interp(t_s, t, track["east_m"]))


def path_between(track: Track, start_s: float, end_s: float) -> float | None:
    """Length of the track from ``start_s`` to ``end_s`` (ends interpolated), metres; None if not covered.

    None when the track is empty, ``end_s < start_s``, or the span lies outside the track's times.
    """
    if len(track) == 0 or end_s < start_s:
        return None
    t = track["t_s"]
    if end_s < t[0] or start_s > t[-1]:
        return None
    inner = (t > start_s) & (t < end_s)
    first, last = position_at(track, start_s), position_at(track, end_s)
    assert first is not None
    assert last is not None
    north = np.concatenate(([first[0]], track["north_m"][inner], [last[0]]))
    east = np.concatenate(([first[1]], track["east_m"][inner], [last[1]]))
    return path_length(north, east)


def straight_tour(start: Point, points: Sequence[Point]) -> float:
    """Length of the straight legs from ``start`` through ``points`` in order, metres."""
    north = [start[0], *(p[0] for p in points)]
    east = [start[1], *(p[1] for p in points)]
    return path_length(north, east)


def restore_error(track: Track, restore: Point, window_s: float = RESTORE_WINDOW_S) -> tuple[float, float] | None:
    """Largest and mean distance of the track from ``restore`` over its last ``window_s`` seconds.

    Returns
    -------
    ``(max_m, mean_m)``, or None for an empty track.
    """
    if len(track) == 0:
        return None
    t = track["t_s"]
    tail = t >= t[-1] - window_s
    distance = np.hypot(track["north_m"][tail] - restore[0], track["east_m"][tail] - restore[1])
    return float(np.max(distance)), float(np.mean(distance))


@dataclass(frozen=True)
class JudgeInputs:
    """What the judge's keys need beyond the track and the events.

    Attributes
    ----------
    zones
        The plan's fences in the world's local frame.
    restore
        The restore point (first rally point, else home), local frame.
    hull_gap
        The hull footprint's gap to the true shapes, or None when there is no world.
    reach_m
        Half the hull's diagonal, metres (lets :func:`min_hull_clearance` skip far rows).
    """

    zones: tuple[Zone, ...] = ()
    restore: Point | None = None
    hull_gap: HullGap | None = None
    reach_m: float = 0.0


def _judge(
    facts: RunFacts,
    track: Track | None,
    *,
    clearance: Callable[[float, float], float] | None,
    judge: JudgeInputs,
    reached: Sequence[RunEvent],
    restore_heard: bool,
) -> dict[str, object]:
    keys: dict[str, object] = dict.fromkeys(JUDGE_KEYS)
    if track is None or len(track) == 0:
        return keys
    deepest = max_zone_penetration(track, judge.zones)
    keys["max_zone_penetration_m"] = round(deepest.depth_m, 3)
    keys["max_zone_penetration_zone"] = deepest.zone
    if deepest.index is not None:
        i = deepest.index
        keys["max_zone_penetration_at"] = {
            "t_s": round(float(track["t_s"][i]), 2),
            "north_m": round(float(track["north_m"][i]), 2),
            "east_m": round(float(track["east_m"][i]), 2),
        }
    if judge.hull_gap is not None:
        nearest = min_hull_clearance(track, judge.hull_gap, clearance, judge.reach_m)
        if nearest is not None:
            keys["min_obstacle_clearance_m"] = round(nearest[0], 3)
            keys["min_obstacle_clearance_name"] = nearest[1]
    where = {seq: (n, e) for seq, n, e in facts.targets}
    timed = [e for e in reached if e.sim_time_s is not None and e.seq in where]
    if facts.mission_start_s is not None and timed and len(timed) == len(reached):
        last_s = max(e.sim_time_s for e in timed if e.sim_time_s is not None)
        travelled = path_between(track, facts.mission_start_s, last_s)
        start = position_at(track, facts.mission_start_s)
        assert start is not None
        tour = straight_tour(start, [where[e.seq] for e in timed if e.seq is not None])
        keys["path_to_last_target_m"] = _finite(travelled, 2)
        keys["straight_tour_m"] = round(tour, 2)
        if travelled is not None and tour > 0.0:
            keys["path_ratio"] = round(travelled / tour, 3)
    if restore_heard and judge.restore is not None:
        error = restore_error(track, judge.restore)
        if error is not None:
            keys["restore_error_m"] = round(error[0], 3)
            keys["restore_error_mean_m"] = round(error[1], 3)
    return keys


def build_report(
    facts: RunFacts,
    track: Track | None,
    clearance: Callable[[float, float], float] | None,
    judge: JudgeInputs | None = None,
) -> dict[str, object]:
    """The report dict (JSON-ready), :data:`REPORT_KEYS` first, then :data:`JUDGE_KEYS`, then extras.

    Parameters
    ----------
    facts
        What the run knows.
    track
        The truth track, or None when the simulator left none.
    clearance
        ``clearance(north_m, east_m)`` against the world's true shapes, or None when there is no world.
    judge
        The plan's zones and restore point and the hull's gap function; None: no zones, restore point or
        hull (the zone key is then 0.0 and the hull and restore keys None).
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
    report.update(
        _judge(facts, track, clearance=clearance, judge=judge or JudgeInputs(), reached=reached, restore_heard=restore)
    )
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
