"""The judge's report keys (issue 8): known answers on synthetic truth tracks."""

from __future__ import annotations

import functools
import json
import math
from pathlib import Path

import numpy as np
import pytest

from mavlink_sim.geodesy import LocalFrame
from mavlink_sim.runner.campaign import summarize, worst_of
from mavlink_sim.runner.events import parse_statustext
from mavlink_sim.runner.plan import parse_plan
from mavlink_sim.runner.report import (
    JUDGE_KEYS,
    REPORT_KEYS,
    ExitReason,
    JudgeInputs,
    RunFacts,
    ZoneCircle,
    ZonePolygon,
    build_report,
    max_zone_penetration,
    min_hull_clearance,
    path_between,
    position_at,
    restore_error,
    straight_tour,
    zone_depth,
)
from mavlink_sim.runner.run import deepest_entry
from mavlink_sim.runner.scenario import plan_zones
from mavlink_sim.runner.track import parse_track
from mavlink_sim.world import clearance_m, hull_gap, load_world, point_in_polygon

from .synth import ORIGIN, track_text

DATA = Path(__file__).parent / "data" / "small"
SQUARE = ((0.0, 0.0), (0.0, 10.0), (10.0, 10.0), (10.0, 0.0))
# a U open to the south: arms east 0..3 and 7..10, bottom north 7..10
U_SHAPE = ((0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0), (0.0, 7.0), (7.0, 7.0), (7.0, 3.0), (0.0, 3.0))


def _track(points: list[tuple[float, float, float]]):
    return parse_track(track_text(points), "synthetic.csv")


def test_zone_depth_circle_and_polygon_known_answers() -> None:
    circle = ZoneCircle("circle 4", 0.0, 0.0, 5.0)
    assert zone_depth(circle, [0.0, 3.0, 5.0, 8.0], [0.0, 0.0, 0.0, 0.0]).tolist() == [5.0, 2.0, 0.0, -3.0]
    square = ZonePolygon("polygon 1", SQUARE)
    assert zone_depth(square, [5.0, 1.0, -2.0, 13.0], [5.0, 5.0, 5.0, 14.0]).tolist() == pytest.approx(
        [5.0, 1.0, -2.0, -5.0]
    )
    fence = ZonePolygon("keep-in 2", SQUARE, inclusion=True)
    assert zone_depth(fence, [5.0, -2.0], [5.0, 5.0]).tolist() == pytest.approx([-5.0, 2.0])
    keep_circle = ZoneCircle("keep-in circle 3", 0.0, 0.0, 5.0, inclusion=True)
    assert zone_depth(keep_circle, 8.0, 0.0).tolist() == [3.0]


def test_zone_depth_concave_polygon_agrees_with_the_world() -> None:
    u = ZonePolygon("polygon 1", U_SHAPE)
    # in the notch of the U (north 0..7, east 3..7) the point is outside, 1 m from the west arm at east 4
    assert zone_depth(u, 2.0, 4.0)[0] == pytest.approx(-1.0)
    assert zone_depth(u, 8.5, 5.0)[0] == pytest.approx(1.5)  # in the bottom of the U
    rng = np.random.default_rng(8)
    north, east = rng.uniform(-2.0, 12.0, 400), rng.uniform(-2.0, 12.0, 400)
    depth = zone_depth(u, north, east)
    for n, e, d in zip(north, east, depth, strict=True):
        assert (d > 0.0) == point_in_polygon(float(n), float(e), U_SHAPE)


def test_max_zone_penetration_names_the_deepest_zone_and_row() -> None:
    zones = (ZoneCircle("circle 4", 0.0, 20.0, 6.0), ZonePolygon("polygon 1", SQUARE))
    points = [(0.0, -5.0, 5.0), (1.0, 2.0, 5.0), (2.0, -5.0, 15.0), (3.0, -1.0, 19.0), (4.0, -5.0, 25.0)]
    deepest = max_zone_penetration(_track(points), zones)
    assert deepest.zone == "circle 4"
    assert deepest.index == 3
    assert deepest.depth_m == pytest.approx(6.0 - math.hypot(1.0, 1.0), abs=1e-3)
    outside = max_zone_penetration(_track([(0.0, -5.0, 5.0), (1.0, -6.0, 5.0)]), zones)
    assert (outside.depth_m, outside.zone, outside.index) == (0.0, None, None)
    fence = (ZonePolygon("keep-in 1", SQUARE, inclusion=True),)
    assert max_zone_penetration(_track([(0.0, 5.0, 5.0), (1.0, 5.0, 12.5)]), fence).depth_m == pytest.approx(2.5)
    assert max_zone_penetration(_track([(0.0, 5.0, 5.0)]), ()).depth_m == 0.0


def test_min_hull_clearance_is_the_hull_not_the_centre() -> None:
    world = load_world(DATA / "world.toml")  # rock r=2 at (10, 25); shore -30..40
    gap = functools.partial(hull_gap, world, length_m=2.0, beam_m=1.0)
    # heading 0 (north) at (10, 21): the hull's side is 0.5 m east of the centre, 1.5 m from the rock
    track = _track([(0.0, 0.0, 0.0), (1.0, 10.0, 21.0), (2.0, 0.0, 0.0)])
    value, name, row = min_hull_clearance(track, gap) or (0.0, None, -1)
    assert (round(value, 6), name, row) == (1.5, "rock", 1)
    bounded = min_hull_clearance(track, gap, functools.partial(clearance_m, world), 0.5 * math.hypot(2.0, 1.0))
    assert bounded == (value, name, row)
    assert min_hull_clearance(_track([]), gap) is None


def test_path_between_position_at_and_straight_tour() -> None:
    track = _track([(0.0, 0.0, 0.0), (10.0, 10.0, 0.0), (20.0, 10.0, 10.0)])
    assert position_at(track, 5.0) == (5.0, 0.0)
    assert path_between(track, 5.0, 15.0) == pytest.approx(10.0)
    assert path_between(track, 0.0, 20.0) == pytest.approx(20.0)
    assert path_between(track, 15.0, 5.0) is None
    assert path_between(track, 25.0, 30.0) is None
    assert straight_tour((0.0, 0.0), [(3.0, 4.0), (3.0, 10.0)]) == 11.0
    assert straight_tour((0.0, 0.0), []) == 0.0


def test_restore_error_over_the_last_ten_seconds() -> None:
    points = [(float(t), 20.0, 0.0) for t in range(10)] + [(10.0 + t, 1.0 + (t % 2), 0.0) for t in range(11)]
    worst, mean = restore_error(_track(points), (0.0, 0.0)) or (0.0, 0.0)
    assert worst == 2.0
    assert mean == pytest.approx((6 * 1.0 + 5 * 2.0) / 11)
    assert restore_error(_track([]), (0.0, 0.0)) is None


def _facts(events, targets):
    return RunFacts(
        scenario="synthetic",
        stop_reason=ExitReason.RESTORE_REACHED,
        detail="",
        targets=targets,
        events=tuple(events),
        mission_start_s=2.0,
        wall_time_s=1.0,
        sim_elapsed_s=50.0,
        extras={},
    )


def test_build_report_judge_keys_known_answers() -> None:
    world = load_world(DATA / "world.toml")
    targets = ((1, 0.0, 20.0), (2, 20.0, 20.0))
    # start at (0, 0) at t = 2, through the circle zone round (0, 10) r 3, then north to target 2
    points = [(0.0, 0.0, 0.0), (2.0, 0.0, 0.0), (7.0, 0.0, 10.0), (12.0, 0.0, 20.0), (32.0, 20.0, 20.0)]
    points += [(40.0 + t, 0.5, 0.0) for t in range(12)]
    events = [
        parse_statustext("Target 1/2 reached (seq 1)", 12.0),
        parse_statustext("Target 2/2 reached (seq 2)", 32.0),
        parse_statustext("Restore reached", 51.0),
    ]
    judge = JudgeInputs(
        zones=(ZoneCircle("circle 7", 0.0, 10.0, 3.0), ZonePolygon("keep-in 1", SQUARE, inclusion=True)),
        restore=(0.0, 0.0),
        hull_gap=functools.partial(hull_gap, world, length_m=2.0, beam_m=1.0),
        reach_m=0.5 * math.hypot(2.0, 1.0),
    )
    report = build_report(_facts(events, targets), _track(points), functools.partial(clearance_m, world), judge)
    keys = list(report)
    assert keys[: len(REPORT_KEYS) + len(JUDGE_KEYS)] == [*REPORT_KEYS, *JUDGE_KEYS]
    # the keep-in square (0..10 x 0..10) is left by 10 m at (0, 20) and (20, 20)... deepest (20, 20): 10 * sqrt 2
    assert report["max_zone_penetration_m"] == round(10.0 * math.sqrt(2.0), 3)
    assert report["max_zone_penetration_zone"] == "keep-in 1"
    assert report["max_zone_penetration_at"] == {"t_s": 32.0, "north_m": 20.0, "east_m": 20.0}
    assert report["path_to_last_target_m"] == 40.0
    assert report["straight_tour_m"] == 40.0
    assert report["path_ratio"] == 1.0
    assert report["restore_error_m"] == 0.5
    assert report["restore_error_mean_m"] == 0.5
    assert report["min_obstacle_clearance_name"] == "rock"  # rock r=2 at (10, 25): nearest from (12, 20) onwards
    assert isinstance(report["min_obstacle_clearance_m"], float)
    assert deepest_entry(report) == (20.0, 20.0, "14.14 m into keep-in 1")
    json.dumps(report, allow_nan=False)

    # without judge inputs: no zones -> 0.0; no hull, no restore point -> None
    bare = build_report(_facts(events, targets), _track(points), None)
    assert bare["max_zone_penetration_m"] == 0.0
    assert bare["max_zone_penetration_zone"] is None
    assert bare["min_obstacle_clearance_m"] is None
    assert bare["restore_error_m"] is None
    assert bare["path_ratio"] == 1.0
    assert deepest_entry(bare) is None
    # no track at all: every judge key None
    none = build_report(_facts(events, targets), None, None, judge)
    assert all(none[k] is None for k in JUDGE_KEYS)


def test_build_report_path_keys_need_timed_targets_and_restore_needs_the_event() -> None:
    targets = ((1, 0.0, 20.0),)
    points = [(0.0, 0.0, 0.0), (2.0, 0.0, 0.0), (12.0, 0.0, 20.0)]
    judge = JudgeInputs(restore=(0.0, 0.0))
    report = build_report(
        _facts([parse_statustext("Target 1/1 reached (seq 1)")], targets), _track(points), None, judge
    )
    assert report["path_to_last_target_m"] is None  # the event has no time
    assert report["restore_error_m"] is None  # "Restore reached" never heard


def test_plan_zones_are_named_as_the_companion_names_them() -> None:
    frame = LocalFrame(*ORIGIN)

    def ll(n: float, e: float) -> list[float]:
        return list(frame.to_geodetic(n, e))

    doc = json.loads((DATA / "mission.plan").read_text())
    doc["geoFence"] = {
        "version": 2,
        "polygons": [
            {"inclusion": True, "version": 1, "polygon": [ll(-20, -20), ll(-20, 30), ll(30, 30), ll(30, -20)]},
            {"inclusion": False, "version": 1, "polygon": [ll(0, 0), ll(0, 3), ll(3, 3)]},
        ],
        "circles": [{"inclusion": False, "version": 1, "circle": {"center": ll(10, 25), "radius": 7.0}}],
    }
    zones = plan_zones(parse_plan(json.dumps(doc), "zones.plan"), frame)
    assert [z.name for z in zones] == ["keep-in 1", "polygon 2", "circle 7"]  # 4 + 3 vertex items, then seq 7
    circle = zones[2]
    assert isinstance(circle, ZoneCircle)
    # degE7 on the vehicle: about a centimetre
    assert (circle.north_m, circle.east_m, circle.radius_m) == pytest.approx((10.0, 25.0, 7.0), abs=0.02)
    assert [z.inclusion for z in zones] == [True, False, False]


def test_campaign_summary_has_the_worst_safety_numbers() -> None:
    reports = [
        {"completed": True, "max_zone_penetration_m": 0.4, "max_zone_penetration_zone": "circle 4",
         "min_obstacle_clearance_m": 3.0, "min_obstacle_clearance_name": "rock"},
        {"completed": True, "max_zone_penetration_m": 1.2, "max_zone_penetration_zone": "polygon 1",
         "min_obstacle_clearance_m": 4.0, "min_obstacle_clearance_name": "pier"},
    ]  # fmt: skip
    summary = summarize(reports)
    fields = summary["fields"]
    assert isinstance(fields, dict)
    assert fields["max_zone_penetration_m"]["max"] == 1.2
    assert fields["min_obstacle_clearance_m"]["min"] == 3.0
    worst = worst_of(reports, ["seed 1", "seed 2"])
    assert worst["max_zone_penetration_m"] == {"value": 1.2, "run": "seed 2", "zone": "polygon 1"}
    assert worst["min_obstacle_clearance_m"] == {"value": 3.0, "run": "seed 1", "name": "rock"}
    assert worst_of([{}], ["x"])["max_zone_penetration_m"] == {"value": None, "run": None}
