"""Safety behaviour of the running service: idle periods, failed downloads, lost heading, empty plans."""

from __future__ import annotations

import asyncio

import pytest

from tests.companion.harness import HOME, Rig, companion_rig, geo, wait_synced

pytestmark = [pytest.mark.integration, pytest.mark.timeout(30)]

WAYPOINTS = [geo(40.0, 0.0), geo(60.0, 30.0)]
AUTO, HOLD, MANUAL = 10, 4, 0


async def _states(rig: Rig, n: int, *, start_s: float, north: float = 0.0, east: float = 0.0) -> float:
    t = start_s
    for _ in range(n):
        rig.fc.send_state(t, *geo(north, east))
        t += 0.1
        await asyncio.sleep(0.01)
    return t


async def _mode(rig: Rig, mode: int, *, armed: bool = True) -> None:
    rig.fc.armed, rig.fc.mode = armed, mode
    rig.fc.heartbeat()
    await rig.fc.wait_for(lambda: rig.app.fc_heartbeat is not None and rig.app.fc_heartbeat.custom_mode == mode)


async def test_hold_after_manual_holds_where_the_new_hold_begins(tmp_path):
    async with companion_rig(tmp_path) as rig:
        rig.fc.set_mission(HOME, WAYPOINTS)
        await _mode(rig, HOLD)
        await wait_synced(rig)
        t = await _states(rig, 5, start_s=1.0)
        station = rig.app.controller.memory.hold_station
        assert station is not None
        assert (station.north_m, station.east_m) == pytest.approx((0.0, 0.0), abs=0.05)
        await _mode(rig, MANUAL)  # the operator takes over and drives 80 m east
        await rig.fc.wait_for(lambda: not rig.app.driving)
        t = await _states(rig, 3, start_s=t + 60.0, east=80.0)
        await _mode(rig, HOLD)
        await _states(rig, 3, start_s=t, east=80.0)
        station = rig.app.controller.memory.hold_station
        assert station is not None
        assert (station.north_m, station.east_m) == pytest.approx((0.0, 80.0), abs=0.05)


async def test_auto_after_a_long_idle_does_not_skip_the_target(tmp_path):
    async with companion_rig(tmp_path, {"SUP_STALL_TIME": 5.0}) as rig:
        rig.fc.set_mission(HOME, WAYPOINTS)
        await _mode(rig, AUTO)
        await wait_synced(rig)
        t = await _states(rig, 5, start_s=1.0)
        assert rig.app.controller.memory.target_seq == 1
        assert rig.app.controller.memory.supervisor.progress is not None
        await _mode(rig, AUTO, armed=False)  # disarmed for far longer than SUP_STALL_TIME
        await rig.fc.wait_for(lambda: not rig.app.driving)
        await _mode(rig, AUTO)
        await _states(rig, 5, start_s=t + 100.0, north=0.5)
        memory = rig.app.controller.memory
        assert memory.target_seq == 1
        assert memory.skipped == frozenset()
        assert not any("skipped" in text for text in rig.gcs.texts())


async def test_fc_reboot_restarts_guidance(tmp_path):
    async with companion_rig(tmp_path) as rig:
        rig.fc.set_mission(HOME, WAYPOINTS)
        await _mode(rig, HOLD)
        await wait_synced(rig)
        await _states(rig, 5, start_s=50.0)
        assert rig.app.controller.memory.hold_station is not None
        await _states(rig, 1, start_s=1.0, east=30.0)  # time_boot_ms went back: the FC rebooted
        await rig.gcs.wait_for(lambda: "FC rebooted: guidance restarts" in rig.gcs.texts())
        await _states(rig, 3, start_s=1.1, east=30.0)
        station = rig.app.controller.memory.hold_station
        assert station is not None
        assert (station.north_m, station.east_m) == pytest.approx((0.0, 30.0), abs=0.05)
