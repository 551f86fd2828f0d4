"""Closed loop with the kinematic boat: Echo Park end to end, and the trap cases of the escape rule."""

from __future__ import annotations

import math

import pytest

from guidance import CircleZone, EventKind, Mission, PolygonZone, Target
from guidance.geometry import polygon_nearest
from guidance.kinematic import (
    KinematicBoat,
    KinematicLimits,
    TrueObstacles,
    mission_from_layout,
    obstacles_from_layout,
    run_closed_loop,
)

from .conftest import guidance_params

# A U-shaped pier open towards the south (the boat starts south, the target is north of it).
# The zone (safety region) is the pier grown by 3 m.
U_ZONE = ((12.0, -12.0), (12.0, 12.0), (-5.0, 12.0), (-5.0, 6.0), (6.0, 6.0), (6.0, -6.0), (-5.0, -6.0), (-5.0, -12.0))
U_PIER = ((9.0, -9.0), (9.0, 9.0), (-2.0, 9.0), (-2.0, 8.9), (8.9, 8.9), (8.9, -8.9), (-2.0, -8.9), (-2.0, -9.0))


#: The paper's local layer alone: no route, no barrier ahead of the zone, no buffer (the escape rule's tests).
PAPER_LOCAL = {"SUP_ROUTE": 0, "NSB_BARRIER_K": 0.0, "NSB_ZONE_BUF": 0.0, "NSB_LOOKAHEAD": 0.0}


def _assert_done(result, n_targets, hold_radius_m=3.0):
    assert not result.nan_command
    assert len(result.memory.visited) == n_targets, result.events
    assert result.min_clearance_m > 0.0, (result.min_clearance_m, result.min_clearance_name)
    assert result.restore_reached
    assert result.max_hold_distance_m <= hold_radius_m


@pytest.mark.parametrize("drift", [(0.0, 0.0), (-0.05, 0.08)], ids=["calm", "drift"])
def test_echo_park_all_targets_no_collision_restore_held(layout, drift):
    params = guidance_params()
    mission = mission_from_layout(layout)
    start = layout["start"]
    result = run_closed_loop(
        mission,
        params,
        KinematicBoat(0.0, start[0], start[1], start[2]),
        limits=KinematicLimits(drift_n_m_s=drift[0], drift_e_m_s=drift[1]),
        obstacles=obstacles_from_layout(layout),
        max_time_s=2500.0,
    )
    _assert_done(result, 22, params.supervisor.hold_radius_m)
    assert len(result.kinds(EventKind.TARGET_REACHED)) == 22
    assert not result.kinds(EventKind.TARGET_SKIPPED)
    assert len(result.kinds(EventKind.ALL_TARGETS_DONE)) == 1
    # never outside the shore: the inclusion fence keeps it at least inside the true shore line
    shore = tuple(tuple(v) for v in layout["shore"])
    assert all(polygon_nearest(shore, p.north_m, p.east_m).distance_m < 0.0 for p in result.track)
    assert all(p.speed_desired_m_s <= params.nsb.max_speed_m_s + 1e-9 for p in result.track)


def test_target_dead_behind_a_round_obstacle():
    mission = Mission((Target(1, 40.0, 0.0),), (CircleZone(20.0, 0.0, 8.0, False, "rock"),), 0.0, 0.0)
    rock = TrueObstacles(circles=(("rock", 20.0, 0.0, 4.0),))
    # the escape rule is the local layer's answer (the route layer, off here, would plan round the rock)
    result = run_closed_loop(
        mission, guidance_params(**PAPER_LOCAL), KinematicBoat(0.0, 0.0, 0.0, 0.0), obstacles=rock, max_time_s=400.0
    )
    _assert_done(result, 1)
    on = result.kinds(EventKind.ESCAPE_ON)
    assert on
    assert on[0].seq == 1
    assert "behind rock" in on[0].detail
    assert result.kinds(EventKind.ESCAPE_OFF)
    assert any(p.escape for p in result.track)


def test_target_that_cannot_be_gained_on_is_skipped_after_the_stall_time():
    """A current stronger than the boat: no progress, so the target is skipped, never chased forever."""
    params = guidance_params(SUP_STALL_TIME=60.0)
    mission = Mission((Target(1, 40.0, 0.0), Target(2, -30.0, 0.0)), (), -60.0, 0.0)
    limits = KinematicLimits(drift_n_m_s=-1.2)
    result = run_closed_loop(mission, params, KinematicBoat(0.0, 0.0, 0.0, 0.0), limits=limits, max_time_s=200.0)
    skipped = result.kinds(EventKind.TARGET_SKIPPED)
    assert [e.seq for e in skipped] == [1]
    assert "no progress for 60 s" in skipped[0].detail
    assert 60.0 < skipped[0].time_s < 120.0  # 60 s after the last 2 m of progress
    assert result.memory.visited == {2}


def test_target_walled_in_by_zones_is_skipped_after_the_stall_time():
    """Not inside any zone, but four overlapping zones close it in: skipped, never chased forever.

    The local layer alone (no route layer, which finds no route and skips it at once: next test).
    """
    params = guidance_params(SUP_STALL_TIME=60.0, **PAPER_LOCAL)
    ring = tuple(
        CircleZone(40.0 + dn, de, 5.0, False, f"rock{k}")
        for k, (dn, de) in enumerate([(6.0, 0.0), (-6.0, 0.0), (0.0, 6.0), (0.0, -6.0)])
    )
    mission = Mission((Target(1, 40.0, 0.0), Target(2, 0.0, 30.0)), ring, 0.0, 0.0)
    start = KinematicBoat(0.0, 0.0, 0.0, 0.0)
    result = run_closed_loop(mission, params, start, max_time_s=900.0)
    skipped = result.kinds(EventKind.TARGET_SKIPPED)
    assert [e.seq for e in skipped] == [1]
    assert "no progress" in skipped[0].detail
    assert result.memory.visited == {2}
    assert result.restore_reached


@pytest.mark.parametrize("tangent_trigger", [0.17, 0.0], ids=["symmetry-trigger", "stall-trigger"])
def test_u_shaped_pier_between_boat_and_target(tangent_trigger):
    params = guidance_params(NSB_ESC_TAN=tangent_trigger, **PAPER_LOCAL)  # the escape rule alone
    mission = Mission((Target(1, 30.0, 3.0),), (PolygonZone(U_ZONE, False, "pier"),), -20.0, 0.0)
    pier = TrueObstacles(polygons=(("pier", U_PIER),))
    result = run_closed_loop(mission, params, KinematicBoat(0.0, -20.0, 1.0, 0.0), obstacles=pier, max_time_s=600.0)
    _assert_done(result, 1)
    assert result.kinds(EventKind.ESCAPE_ON)
    detail = result.kinds(EventKind.ESCAPE_ON)[0].detail
    assert ("no progress" in detail) == (tangent_trigger == 0.0)
    depth = max(-polygon_nearest(U_ZONE, p.north_m, p.east_m).distance_m for p in result.track)
    assert depth < 2.5  # the safety region is entered, but never by more than the turning limits need


def test_target_inside_a_zone_is_skipped_and_the_rest_flown():
    mission = Mission(
        (Target(1, 20.0, 0.0), Target(2, 0.0, 20.0)), (CircleZone(20.0, 0.0, 5.0, False, "rock"),), 0.0, 0.0
    )
    result = run_closed_loop(mission, guidance_params(), KinematicBoat(0.0, 0.0, 0.0, 0.0), max_time_s=300.0)
    skipped = result.kinds(EventKind.TARGET_SKIPPED)
    assert [(e.seq, e.detail) for e in skipped] == [(1, "inside exclusion zone rock")]
    assert result.memory.visited == {2}
    assert result.restore_reached


def test_constant_drift_station_keeping_bow_into_drift():
    mission = Mission(
        (Target(1, 40.0, 0.0), Target(2, 0.0, 40.0)), (CircleZone(20.0, 10.0, 6.0, False, "rock"),), 0.0, 0.0
    )
    limits = KinematicLimits(drift_n_m_s=0.05, drift_e_m_s=-0.1)
    result = run_closed_loop(
        mission,
        guidance_params(),
        KinematicBoat(0.0, 0.0, 0.0, 0.0),
        limits=limits,
        max_time_s=600.0,
        hold_after_restore_s=120.0,
    )
    _assert_done(result, 2)
    # while drifting the bow points into the drift (towards north-east... i.e. against (0.05, -0.1))
    into = math.atan2(0.1, -0.05)
    drifting = [p for p in result.track[-300:] if p.speed_desired_m_s == 0.0]
    assert drifting
    assert all(abs(math.remainder(p.heading_rad - into, 2 * math.pi)) < 0.3 for p in drifting[-50:])


@pytest.mark.parametrize("layer", ["local", "route"])
def test_zone_reaching_into_the_shore_margin_is_passed_on_the_open_side(layer):
    """An exclusion zone overlapping the shore margin closes that passage: go round the other side.

    Plain NSB slid along the shared tangent with both zones entered (the Echo Park fountain zone
    against the east shore). Locally, the blocked-passage rule turns the boat back at the pinch; the
    route layer plans round the open side from the start.
    """
    shore = PolygonZone(((-60.0, -60.0), (-60.0, 60.0), (60.0, 60.0), (60.0, -60.0)), True, "shore")
    rock = CircleZone(25.0, 48.0, 10.0, False, "rock")  # reaches east 58: 1 m into the 3 m margin
    mission = Mission((Target(1, 50.0, 52.0),), (rock, shore), 0.0, 45.0)
    params = guidance_params(**PAPER_LOCAL) if layer == "local" else guidance_params()
    result = run_closed_loop(mission, params, KinematicBoat(0.0, 0.0, 50.0, 0.0), max_time_s=600.0)
    assert result.memory.visited == {1}
    if layer == "local":
        assert any("passage blocked" in e.detail for e in result.kinds(EventKind.ESCAPE_ON))
    else:
        assert not result.kinds(EventKind.ESCAPE_ON)
        assert max(10.0 - math.hypot(p.north_m - 25.0, p.east_m - 48.0) for p in result.track) <= 0.0

    def depth(p):
        rock_depth = 10.0 - math.hypot(p.north_m - 25.0, p.east_m - 48.0)
        margin_depth = 3.0 + polygon_nearest(shore.vertices_ne_m, p.north_m, p.east_m).distance_m
        return rock_depth, margin_depth

    # never in both at once (beyond what the edge chattering of the set-based tasks gives)
    assert max(min(depth(p)) for p in result.track) < 0.3
    # and it went round the west (open) side of the rock: turned back short of its widest point
    reached_s = result.kinds(EventKind.TARGET_REACHED)[0].time_s
    passing = [p for p in result.track if 24.0 < p.north_m < 30.0 and p.time_s < reached_s]
    assert passing
    assert max(p.east_m for p in passing) < 40.0


def test_u_shaped_pier_is_flown_round_by_the_route_without_entering_the_zone():
    """The route layer plans round the concave pier zone: no escape needed, the zone never entered."""
    mission = Mission((Target(1, 30.0, 3.0),), (PolygonZone(U_ZONE, False, "pier"),), -20.0, 0.0)
    pier = TrueObstacles(polygons=(("pier", U_PIER),))
    result = run_closed_loop(
        mission, guidance_params(), KinematicBoat(0.0, -20.0, 1.0, 0.0), obstacles=pier, max_time_s=600.0
    )
    _assert_done(result, 1)
    assert not result.kinds(EventKind.ESCAPE_ON)
    assert max(-polygon_nearest(U_ZONE, p.north_m, p.east_m).distance_m for p in result.track) <= 0.0


def test_target_walled_in_has_no_route_and_is_skipped_at_once():
    """With the route layer a target closed in by zones is skipped at the start, with the reason."""
    ring = tuple(
        CircleZone(40.0 + dn, de, 5.0, False, f"rock{k}")
        for k, (dn, de) in enumerate([(6.0, 0.0), (-6.0, 0.0), (0.0, 6.0), (0.0, -6.0)])
    )
    mission = Mission((Target(1, 40.0, 0.0), Target(2, 0.0, 30.0)), ring, 0.0, 0.0)
    result = run_closed_loop(mission, guidance_params(), KinematicBoat(0.0, 0.0, 0.0, 0.0), max_time_s=300.0)
    skipped = result.kinds(EventKind.TARGET_SKIPPED)
    assert [e.seq for e in skipped] == [1]
    assert skipped[0].detail.startswith("no route to (40.0, 0.0)")
    selected = [e for e in result.kinds(EventKind.TARGET_SELECTED) if e.seq == 1]
    assert skipped[0].time_s - selected[0].time_s < 0.5  # at once, not after the stall time
    assert result.memory.visited == {2}
