"""The route layer: free water, visibility graph, shortest paths, and the follower's re-planning rules."""

from __future__ import annotations

import itertools
import math

import pytest
import shapely

from guidance import CircleZone, EventKind, Mission, PolygonZone, Target, VesselState, control_step, initial_memory
from guidance.route import CLEARANCE_LEVELS, Route, RouteFollower, follow_route, free_water, plan_route

from .conftest import guidance_params

SHORE = PolygonZone(((-100.0, -100.0), (-100.0, 100.0), (100.0, 100.0), (100.0, -100.0)), True, "shore")
# a U-shaped pier zone open towards the south (the boat starts south, the target is north of it)
U_ZONE = ((12.0, -12.0), (12.0, 12.0), (-5.0, 12.0), (-5.0, 6.0), (6.0, 6.0), (6.0, -6.0), (-5.0, -6.0), (-5.0, -12.0))


def _legs(route: Route, start: tuple[float, float]) -> list[shapely.LineString]:
    points = [start, *route.points]
    return [shapely.LineString([a, b]) for a, b in itertools.pairwise(points)]


def _clear_of(route: Route, start: tuple[float, float], zone: shapely.Geometry, keep_m: float) -> float:
    """The least distance of the route's legs from ``zone`` (asserted against ``keep_m`` by the caller)."""
    least = min(float(leg.distance(zone)) for leg in _legs(route, start))
    assert least >= keep_m - 1e-6, least
    return least


def test_route_goes_round_a_round_zone_at_the_buffer_plus_the_margin():
    params = guidance_params()
    rock = CircleZone(0.0, 0.0, 10.0, False, "rock")
    free = free_water((rock, SHORE), params)
    route = plan_route(free, (-40.0, 0.0), (40.0, 0.0))
    assert route is not None
    assert route.goal_ne == (40.0, 0.0)
    assert route.points[-1] == (40.0, 0.0)
    assert len(route.points) > 2  # it bends round the zone
    keep = params.nsb.zone_buffer_m + params.supervisor.route_margin_m
    _clear_of(route, (-40.0, 0.0), shapely.Point(0.0, 0.0).buffer(10.0, quad_segs=64), keep)
    # about the shortest way round: two tangents and an arc of the grown circle, within a few percent
    r = 10.0 + keep
    tangent = math.sqrt(40.0**2 - r**2)
    shortest = 2.0 * tangent + r * (math.pi - 2.0 * math.acos(r / 40.0))
    assert shortest <= route.length_m <= 1.03 * shortest


def test_straight_when_nothing_is_in_the_way():
    free = free_water((CircleZone(0.0, 50.0, 5.0, False, "rock"), SHORE), guidance_params())
    route = plan_route(free, (-40.0, 0.0), (40.0, 0.0))
    assert route is not None
    assert route.points == ((40.0, 0.0),)
    assert route.length_m == pytest.approx(80.0)


def test_route_round_a_concave_pier_to_a_target_behind_it():
    params = guidance_params()
    pier = PolygonZone(U_ZONE, False, "pier")
    free = free_water((pier, SHORE), params)
    start, goal = (-20.0, 1.0), (30.0, 3.0)
    route = plan_route(free, start, goal)
    assert route is not None
    _clear_of(route, start, shapely.Polygon(U_ZONE), params.nsb.zone_buffer_m)


def test_target_walled_in_by_zones_has_no_route():
    ring = tuple(
        CircleZone(40.0 + dn, de, 5.0, False, f"rock{k}")
        for k, (dn, de) in enumerate([(6.0, 0.0), (-6.0, 0.0), (0.0, 6.0), (0.0, -6.0)])
    )
    free = free_water((*ring, SHORE), guidance_params())
    assert plan_route(free, (0.0, 0.0), (40.0, 0.0)) is None
    assert plan_route(free, (0.0, 0.0), (0.0, 30.0)) is not None


def test_target_close_to_a_zone_is_reached_by_a_last_straight_leg():
    params = guidance_params()
    rock = CircleZone(0.0, 0.0, 10.0, False, "rock")
    free = free_water((rock, SHORE), params)
    goal = (0.0, 11.0)  # 1 m outside the zone, inside its buffer and the route margin
    route = plan_route(free, (0.0, 60.0), goal)
    assert route is not None
    assert route.points[-1] == goal


def test_a_passage_narrower_than_the_full_clearance_is_planned_with_less():
    """Two zones 8 m apart: closed at the full clearance (2 x 5 m), open at a lower level."""
    params = guidance_params()
    west = PolygonZone(((-20.0, -40.0), (-20.0, -4.0), (20.0, -4.0), (20.0, -40.0)), False, "west")
    east = PolygonZone(((-20.0, 4.0), (-20.0, 40.0), (20.0, 40.0), (20.0, 4.0)), False, "east")
    shore = PolygonZone(((-60.0, -41.0), (-60.0, 41.0), (60.0, 41.0), (60.0, -41.0)), True, "shore")
    zones = (west, east, shore)
    assert plan_route(free_water(zones, params), (-40.0, 0.0), (40.0, 0.0)) is None
    follower = RouteFollower(params)
    mission = Mission((Target(1, 40.0, 0.0),), zones, -40.0, 0.0)
    assert follower.update(0.0, (-40.0, 0.0), mission, (40.0, 0.0)) is None
    assert follower.route is not None
    assert follower._level > 0
    assert CLEARANCE_LEVELS[follower._level] < 1.0
    for leg in _legs(follower.route, (-40.0, 0.0)):
        assert leg.distance(shapely.Polygon(west.vertices_ne_m)) > 0.0
        assert leg.distance(shapely.Polygon(east.vertices_ne_m)) > 0.0


def test_follower_passes_corners_replans_on_a_new_goal_and_keeps_its_side():
    params = guidance_params()
    rock = CircleZone(0.0, 0.0, 10.0, False, "rock")
    mission = Mission((Target(1, 40.0, 0.0),), (rock, SHORE), -40.0, 0.0)
    follower = RouteFollower(params)
    follower.update(0.0, (-40.0, 0.0), mission, (40.0, 0.0))
    first = follower.route
    assert first is not None
    side = math.copysign(1.0, first.points[0][1])
    # a period later, a little further on: the same corners (no re-plan before SUP_ROUTE_PERIOD)
    follower.update(0.1, (-39.5, 0.1 * side), mission, (40.0, 0.0))
    assert follower.route is not None
    assert follower.route.points == first.points
    # at the first corner: it (and any other within SUP_VIA_RAD) is passed
    corner = first.points[0]
    here = (corner[0] + 0.5, corner[1])
    follower.update(0.2, here, mission, (40.0, 0.0))
    assert follower.route is not None
    radius = params.supervisor.via_radius_m
    ahead = next(k for k, p in enumerate(first.points) if math.hypot(p[0] - here[0], p[1] - here[1]) >= radius)
    assert ahead >= 1
    assert follower.route.points == first.points[ahead:]
    # re-planned a second later from the zone's crest, where the other side is as short: the side is kept
    follower.update(1.5, (0.0, side * 16.0), mission, (40.0, 0.0))
    assert follower.route is not None
    assert all(p[1] * side >= -1e-9 for p in follower.route.points[:-1])
    # a new goal: planned at once
    follower.update(1.6, (0.0, side * 16.0), mission, (-40.0, 0.0))
    assert follower.route is not None
    assert follower.route.goal_ne == (-40.0, 0.0)
    plans = follower.plans
    follower.update(1.7, (0.0, side * 16.0), mission, None)  # idle: no route, no planning
    assert _current(follower) is None
    assert follower.plans == plans


def test_a_clock_that_goes_back_replans_at_once():
    """Found by the long fuzz run: a route planned on a position far off (a spoofed fix), then the FC restarts.

    The flight controller's time starts again at zero; a follower that waited for ``SUP_ROUTE_PERIOD`` after
    the old plan's time never planned again, and the boat followed the stale route's first corner (hundreds
    of metres away, across the shore) for the rest of the mission.
    """
    params = guidance_params()
    mission = Mission((Target(1, 40.0, 0.0),), (CircleZone(0.0, 0.0, 10.0, False, "rock"), SHORE), -40.0, 0.0)
    follower = RouteFollower(params)
    follower.update(500.0, (-40.0, 60.0), mission, (40.0, 0.0))  # planned from where the boat is not
    stale = follower.route
    assert stale is not None
    follower.update(3.0, (-40.0, 0.0), mission, (40.0, 0.0))  # the FC restarted: time 3 s, the true position
    fresh = _current(follower)
    assert fresh is not None
    assert fresh.points != stale.points
    assert fresh.length_m < stale.length_m


def _current(follower: RouteFollower) -> Route | None:
    return follower.route  # read through a call: mypy keeps no narrowing from an earlier assert


def test_route_off_flies_straight():
    params = guidance_params(SUP_ROUTE=0)
    mission = Mission((Target(1, 40.0, 0.0),), (CircleZone(0.0, 0.0, 10.0, False, "rock"), SHORE), -40.0, 0.0)
    follower = RouteFollower(params)
    assert follower.update(0.0, (-40.0, 0.0), mission, (40.0, 0.0)) is None
    assert follower.route is None
    assert follower.plans == 0


def test_a_target_with_no_route_is_skipped_at_once_with_the_reason():
    params = guidance_params()
    ring = tuple(
        CircleZone(40.0 + dn, de, 5.0, False, f"rock{k}")
        for k, (dn, de) in enumerate([(6.0, 0.0), (-6.0, 0.0), (0.0, 6.0), (0.0, -6.0)])
    )
    mission = Mission((Target(1, 40.0, 0.0), Target(2, 0.0, 30.0)), (*ring, SHORE), 0.0, 0.0)
    follower = RouteFollower(params)
    memory = initial_memory()
    skipped = []
    for k in range(30):
        state = VesselState(0.1 * k, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        out = control_step(state, mission, params, memory, route=follower.route)
        skipped += [e for e in out.events if e.kind is EventKind.TARGET_SKIPPED]
        memory = follow_route(follower, state, mission, out.memory, out.internals)
    # nearest first is target 2 (30 m) ... unless target 1 (40 m) came first: either way 1 is skipped once
    assert [e.seq for e in skipped] == [1] or memory.target_seq == 2
    if skipped:
        assert skipped[0].detail.startswith("no route to (40.0, 0.0)")


def test_the_control_step_aims_at_the_next_corner_at_the_speed_of_the_whole_route():
    params = guidance_params()
    rock = CircleZone(0.0, 0.0, 10.0, False, "rock")
    mission = Mission((Target(1, 40.0, 0.0),), (rock, SHORE), -40.0, 0.0)
    route = Route((40.0, 0.0), ((-20.0, 15.0), (0.0, 15.0), (40.0, 0.0)), 100.0)
    state = VesselState(0.0, -40.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    out = control_step(state, mission, params, initial_memory(), route=route)
    internals = out.internals
    assert (internals.via_north_m, internals.via_east_m) == (-20.0, 15.0)
    assert internals.course_desired_rad == pytest.approx(math.atan2(15.0, 20.0))
    assert internals.speed_desired_m_s == pytest.approx(params.nsb.max_speed_m_s)
    # a route to another point is not used
    other = Route((0.0, 40.0), ((-20.0, 15.0), (0.0, 40.0)), 60.0)
    out = control_step(state, mission, params, initial_memory(), route=other)
    assert math.isnan(out.internals.via_north_m)
    assert out.internals.course_desired_rad == pytest.approx(0.0)
