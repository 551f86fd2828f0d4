"""Contact with the hull footprint against circles, polygons and the shore; a contact latches and stops."""

from __future__ import annotations

import math

import pytest

from mavlink_sim.boat import Boat
from mavlink_sim.world import CircleObstacle, PolygonObstacle, World, hull_gap
from params.vessels import QBOAT_I

L = QBOAT_I.length_m
B = QBOAT_I.beam_m


def world(obstacles=(), shore=()) -> World:
    return World("(test)", 34.0, -118.0, "qboat_i", 0.0, 0.0, 0.0, shore=tuple(shore), obstacles=tuple(obstacles))


def gap(w: World, north: float, east: float, heading: float) -> tuple[float, str | None]:
    return hull_gap(w, north, east, heading, length_m=L, beam_m=B)


def test_circle_ahead_footprint_depends_on_heading():
    rock = CircleObstacle("rock", 0.0, 0.0, 2.0)
    w = world([rock])
    # CG 3.1 m south of the rock's centre: bow 2.035 m from the centre when heading north -> 0.035 m gap;
    # broadside (heading east) the hull only reaches 0.355 m north of the CG: 0.745 m gap.
    g, name = gap(w, -3.1, 0.0, 0.0)
    assert name == "rock"
    assert g == pytest.approx(3.1 - L / 2 - 2.0, abs=1e-9)
    g, _ = gap(w, -3.1, 0.0, math.pi / 2)
    assert g == pytest.approx(3.1 - B / 2 - 2.0, abs=1e-9)
    assert gap(w, -3.0, 0.0, 0.0)[0] == 0.0  # the bow is inside the rock


def test_polygon_corner_poking_into_the_side_of_the_hull():
    # A wedge whose tip lies inside the hull's starboard side although no hull corner is inside it.
    wedge = PolygonObstacle("wedge", ((0.0, 0.2), (-1.0, 3.0), (1.0, 3.0)))
    assert gap(world([wedge]), 0.0, 0.0, 0.0) == (0.0, "wedge")
    moved = gap(world([wedge]), 0.0, -0.2, 0.0)
    assert moved[0] == pytest.approx(0.4 - B / 2, abs=1e-9)


def test_hull_inside_a_large_polygon_is_contact():
    field = PolygonObstacle("reef", ((-10.0, -10.0), (-10.0, 10.0), (10.0, 10.0), (10.0, -10.0)))
    assert gap(world([field]), 0.0, 0.0, 0.3) == (0.0, "reef")


def test_shore_grounding_by_corner_and_by_a_concave_point():
    box = ((-20.0, -20.0), (-20.0, 20.0), (20.0, 20.0), (20.0, -20.0))
    w = world(shore=box)
    g, name = gap(w, 0.0, 0.0, 0.0)
    assert g == pytest.approx(20.0 - L / 2)
    assert name == "shore"
    assert gap(w, 19.0, 0.0, 0.0)[0] == 0.0  # bow beyond the north shore
    assert gap(w, 19.0, 0.0, math.pi / 2)[0] == pytest.approx(1.0 - B / 2)
    # A spit of land reaching in from the east whose tip lies beside the hull.
    spit = ((-20.0, -20.0), (-20.0, 20.0), (-0.1, 20.0), (0.0, 0.3), (0.1, 20.0), (20.0, 20.0), (20.0, -20.0))
    assert gap(world(shore=spit), 0.0, 0.0, 0.0) == (0.0, "shore")


@pytest.mark.parametrize(
    ("obstacles", "shore", "expected"),
    [
        ([CircleObstacle("island", 20.0, 0.0, 3.0)], (), "island"),
        ([PolygonObstacle("dock", ((15.0, -5.0), (15.0, 5.0), (17.0, 5.0), (17.0, -5.0)))], (), "dock"),
        ([], ((-30.0, -30.0), (-30.0, 30.0), (12.0, 30.0), (12.0, -30.0)), "shore"),
    ],
    ids=["circle", "polygon", "shore"],
)
def test_driving_into_a_shape_latches_contact_and_stops(obstacles, shore, expected):
    boat = Boat(world(obstacles, shore), QBOAT_I, 0)
    boat.set_inputs(1.0, 1.0, 0.0)
    boat.advance(60.0)
    t = boat.truth
    assert t.contact == expected
    assert boat.contact == expected
    assert t.speed_m_s == 0.0
    where = t.north_m
    # The hull touched, within one physics step of travel.
    assert gap(world(obstacles, shore), t.north_m, t.east_m, t.heading_rad)[0] == 0.0
    boat.advance(10.0)
    assert boat.truth.north_m == where
    assert boat.truth.t_s == pytest.approx(70.0)
    assert boat.truth.contact == expected


def test_passing_close_without_touching_is_no_contact():
    # Rock 1 m to the east of the track edge: the hull (beam 0.71) passes with 0.65 m to spare.
    rock = CircleObstacle("rock", 30.0, 3.0 + B / 2 + 0.65, 3.0)
    boat = Boat(world([rock]), QBOAT_I, 0)
    boat.set_inputs(1.0, 1.0, 0.0)
    boat.advance(60.0)
    assert boat.truth.contact is None
    assert boat.truth.north_m > 60.0
