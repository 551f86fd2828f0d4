"""The local frame against pyproj's geodesic (an independent computation of the same ellipsoid)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pyproj import Geod

from mavlink_sim.geodesy import LocalFrame

ORIGIN = (34.0727, -118.2606)
GEOD = Geod(ellps="WGS84")


def test_origin_maps_to_zero():
    frame = LocalFrame(*ORIGIN)
    assert frame.to_geodetic(0.0, 0.0) == pytest.approx(ORIGIN, abs=1e-12)
    assert frame.to_local(*ORIGIN) == pytest.approx((0.0, 0.0), abs=1e-9)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(st.floats(-2000.0, 2000.0), st.floats(-2000.0, 2000.0))
def test_round_trip_and_geodesic_distance_and_bearing(north, east):
    frame = LocalFrame(*ORIGIN)
    lat, lon = frame.to_geodetic(north, east)
    back = frame.to_local(lat, lon)
    assert back == pytest.approx((north, east), abs=1e-6)
    azimuth, _, distance = GEOD.inv(ORIGIN[1], ORIGIN[0], lon, lat)
    assert distance == pytest.approx(math.hypot(north, east), abs=1e-6)
    if distance > 1.0:
        bearing = math.degrees(math.atan2(east, north))
        assert math.remainder(azimuth - bearing, 360.0) == pytest.approx(0.0, abs=1e-6)


def test_one_metre_north_is_the_meridian_arc():
    frame = LocalFrame(*ORIGIN)
    lat, lon = frame.to_geodetic(100.0, 0.0)
    assert lon == pytest.approx(ORIGIN[1], abs=1e-12)
    _, _, distance = GEOD.inv(ORIGIN[1], ORIGIN[0], lon, lat)
    assert distance == pytest.approx(100.0, abs=1e-6)
