"""SYS_STATUS's geofence bits as ArduPilot reports them.

ArduPilot/ardupilot: libraries/AC_Fence/AC_Fence.cpp (``sys_status_present``, ``sys_status_enabled``,
``sys_status_failed``: not failed unless present and breached) and the SYS_STATUS builder that ORs them
into present/enabled/health. MAVProxy's fence module (ArduPilot/MAVProxy: MAVProxy/modules/mavproxy_fence.py)
says "fence breach" when the health bit goes from set to clear, so a cleared bit at connect is a false alarm.
"""

from __future__ import annotations

from mavlink_sim.codec import MissionItem, mavlink
from mavlink_sim.missions import FENCE
from tests.sim.helpers import Bench, of_type

M = mavlink
GEOFENCE = M.MAV_SYS_STATUS_GEOFENCE


def _bits(bench: Bench) -> tuple[bool, bool, bool]:
    status = of_type(bench.advance(1.1), "SYS_STATUS")[-1]
    return (
        bool(status.onboard_control_sensors_present & GEOFENCE),
        bool(status.onboard_control_sensors_enabled & GEOFENCE),
        bool(status.onboard_control_sensors_health & GEOFENCE),
    )


def _square(bench: Bench, half_m: float, centre_north_m: float) -> list[MissionItem]:
    corners = [(-half_m, -half_m), (-half_m, half_m), (half_m, half_m), (half_m, -half_m)]
    items = []
    for seq, (n, e) in enumerate(corners):
        lat, lon = bench.ap.frame.to_geodetic(
            bench.world.start_north_m + centre_north_m + n, bench.world.start_east_m + e
        )
        items.append(MissionItem(seq, 0, 5001, 0, 0, 4.0, 0.0, 0.0, 0.0, round(lat * 1e7), round(lon * 1e7), 0.0, 1))
    return items


def test_fence_present_healthy_and_not_enabled_by_default():
    """Rover defaults (FENCE_TYPE circle+polygon, FENCE_RADIUS 300, FENCE_ENABLE 0): present, healthy."""
    assert _bits(Bench()) == (True, False, True)


def test_enabled_fence_breach_clears_the_health_bit():
    """FENCE_ENABLE 1: inside the uploaded inclusion polygon healthy, outside it breached."""
    bench = Bench(params={"FENCE_ENABLE": 1})
    bench.ap.missions.replace(FENCE, _square(bench, 20.0, 0.0))
    assert _bits(bench) == (True, True, True)
    bench.ap.missions.replace(FENCE, _square(bench, 20.0, 100.0))  # the boat is 100 m south of it
    assert _bits(bench) == (True, True, False)


def test_no_fence_type_means_not_present_and_still_healthy():
    """FENCE_TYPE 0: nothing present; the health bit stays set (not failed if not present)."""
    assert _bits(Bench(params={"FENCE_TYPE": 0, "FENCE_ENABLE": 1})) == (False, False, True)
