"""Geometry: angle wrapping, circles and polygons (convex and concave), against hand-computed answers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from matplotlib.path import Path

from guidance.geometry import (
    GuidanceDimensionError,
    circle_nearest,
    point_in_polygon,
    polygon_nearest,
    rotation_from_yaw,
    wrap_to_pi,
)

SQUARE = ((0.0, 0.0), (0.0, 10.0), (10.0, 10.0), (10.0, 0.0))
# a U open towards south (north is the first coordinate): pocket 4 < east < 6, north < 8
U_SHAPE = ((10.0, 0.0), (10.0, 10.0), (0.0, 10.0), (0.0, 6.0), (8.0, 6.0), (8.0, 4.0), (0.0, 4.0), (0.0, 0.0))

finite_angles = st.floats(min_value=-1e4, max_value=1e4, allow_nan=False)


@pytest.mark.parametrize(
    ("angle", "expected"),
    [
        (0.0, 0.0),
        (math.pi, -math.pi),
        (-math.pi, -math.pi),
        (3 * math.pi / 2, -math.pi / 2),
        (-7.0, -7.0 + 2 * math.pi),
    ],
)
def test_wrap_to_pi_known_values(angle, expected):
    assert wrap_to_pi(angle) == pytest.approx(expected, abs=1e-12)


@settings(derandomize=True, max_examples=300)
@given(finite_angles)
def test_wrap_to_pi_range_and_periodicity(angle):
    wrapped = wrap_to_pi(angle)
    assert -math.pi <= wrapped < math.pi
    assert math.isclose(math.cos(wrapped), math.cos(angle), abs_tol=1e-9)
    assert math.isclose(math.sin(wrapped), math.sin(angle), abs_tol=1e-9)
    assert wrap_to_pi(angle + 2 * math.pi) == pytest.approx(wrapped, abs=1e-9) or abs(wrapped) > math.pi - 1e-9


def test_wrap_to_pi_vectorised_matches_scalar():
    angles = np.linspace(-20.0, 20.0, 101)
    wrapped = wrap_to_pi(angles)
    np.testing.assert_allclose(wrapped, [wrap_to_pi(float(a)) for a in angles], atol=1e-12)


def test_rotation_from_yaw_turns_surge_to_east_at_90_degrees():
    np.testing.assert_allclose(rotation_from_yaw(math.pi / 2) @ np.array([1.0, 0.0]), [0.0, 1.0], atol=1e-12)


def test_circle_nearest_known_answer():
    near = circle_nearest(0.0, 0.0, 5.0, 3.0, 4.0 + 5.0 * 0.8)  # point (3, 8): |p| = sqrt(73)
    rho = math.hypot(3.0, 8.0)
    assert near.distance_m == pytest.approx(rho - 5.0)
    assert (near.normal_north, near.normal_east) == pytest.approx((3.0 / rho, 8.0 / rho))
    assert (near.point_north_m, near.point_east_m) == pytest.approx((15.0 / rho, 40.0 / rho))
    inside = circle_nearest(0.0, 0.0, 5.0, 0.0, -2.0)
    assert inside.distance_m == pytest.approx(-3.0)
    assert (inside.normal_north, inside.normal_east) == pytest.approx((0.0, -1.0))
    assert circle_nearest(1.0, 1.0, 2.0, 1.0, 1.0).normal_north == 1.0  # centre: north by convention


@pytest.mark.parametrize(
    ("point", "distance", "closest", "normal"),
    [
        ((5.0, -3.0), 3.0, (5.0, 0.0), (0.0, -1.0)),  # outside, facing an edge
        ((13.0, 14.0), 5.0, (10.0, 10.0), (0.6, 0.8)),  # outside, facing a vertex
        ((5.0, 2.0), -2.0, (5.0, 0.0), (0.0, -1.0)),  # inside: normal still points out
        ((9.0, 5.0), -1.0, (10.0, 5.0), (1.0, 0.0)),
    ],
)
def test_polygon_nearest_square(point, distance, closest, normal):
    near = polygon_nearest(SQUARE, *point)
    assert near.distance_m == pytest.approx(distance)
    assert (near.point_north_m, near.point_east_m) == pytest.approx(closest)
    assert (near.normal_north, near.normal_east) == pytest.approx(normal)


def test_polygon_nearest_concave_pocket():
    # in the pocket of the U (outside the polygon), nearest to the bottom of the U at north 8
    near = polygon_nearest(U_SHAPE, 6.0, 5.0)
    assert near.distance_m == pytest.approx(1.0)
    assert (near.point_north_m, near.point_east_m) == pytest.approx((6.0, 4.0)) or near.point_east_m == pytest.approx(
        6.0
    )
    bottom = polygon_nearest(U_SHAPE, 7.5, 5.0)
    assert bottom.distance_m == pytest.approx(0.5)
    assert (bottom.normal_north, bottom.normal_east) == pytest.approx((-1.0, 0.0))
    arm = polygon_nearest(U_SHAPE, 2.0, 2.0)  # inside the left arm
    assert arm.distance_m == pytest.approx(-2.0)


def test_polygon_on_boundary_normal_points_out():
    near = polygon_nearest(SQUARE, 0.0, 5.0)
    assert near.distance_m == pytest.approx(0.0)
    assert (near.normal_north, near.normal_east) == pytest.approx((-1.0, 0.0))


def test_polygon_needs_three_vertices():
    with pytest.raises(GuidanceDimensionError, match="at least 3 vertices"):
        polygon_nearest(((0.0, 0.0), (1.0, 1.0)), 0.0, 0.0)


coords = st.floats(min_value=-5.0, max_value=15.0, allow_nan=False)


@settings(derandomize=True, max_examples=300)
@given(coords, coords)
def test_inside_test_matches_matplotlib_and_sign_of_distance(north, east):
    for polygon in (SQUARE, U_SHAPE):
        path = Path(np.array(polygon))
        near = polygon_nearest(polygon, north, east)
        if abs(near.distance_m) < 1e-6:
            continue
        assert point_in_polygon(polygon, north, east) == bool(path.contains_point((north, east)))
        assert (near.distance_m < 0.0) == point_in_polygon(polygon, north, east)
        # the closest point is on the boundary and the normal is a unit vector along p - q (signed)
        assert math.hypot(near.normal_north, near.normal_east) == pytest.approx(1.0)
        sign = 1.0 if near.distance_m > 0 else -1.0
        assert north - near.point_north_m == pytest.approx(sign * abs(near.distance_m) * near.normal_north, abs=1e-9)
        assert east - near.point_east_m == pytest.approx(sign * abs(near.distance_m) * near.normal_east, abs=1e-9)
