"""Safety behaviour of the running service: idle periods, failed downloads, lost heading, empty plans."""

from __future__ import annotations

import asyncio
import json

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion.codec import MissionItem
from companion.errors import MissionSyncError
from companion.mission_sync import build_mission
from companion.persistence import PROGRESS_FILE
from tests.companion.harness import HOME, Rig, companion_rig, geo, wait_synced
from tests.companion.peers import ScriptedAutopilot, item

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
    await rig.fc.wait_for(
        lambda: rig.app.core.fc_heartbeat is not None and rig.app.core.fc_heartbeat.custom_mode == mode
    )


async def test_hold_after_manual_holds_where_the_new_hold_begins(tmp_path):
    async with companion_rig(tmp_path) as rig:
        rig.fc.set_mission(HOME, WAYPOINTS)
        await _mode(rig, HOLD)
        await wait_synced(rig)
        t = await _states(rig, 5, start_s=1.0)
        station = rig.app.core.controller.memory.hold_station
        assert station is not None
        assert (station.north_m, station.east_m) == pytest.approx((0.0, 0.0), abs=0.05)
        await _mode(rig, MANUAL)  # the operator takes over and drives 80 m east
        await rig.fc.wait_for(lambda: not rig.app.core.driving)
        t = await _states(rig, 3, start_s=t + 60.0, east=80.0)
        await _mode(rig, HOLD)
        await _states(rig, 3, start_s=t, east=80.0)
        station = rig.app.core.controller.memory.hold_station
        assert station is not None
        assert (station.north_m, station.east_m) == pytest.approx((0.0, 80.0), abs=0.05)


async def test_auto_after_a_long_idle_does_not_skip_the_target(tmp_path):
    async with companion_rig(tmp_path, {"SUP_STALL_TIME": 5.0}) as rig:
        rig.fc.set_mission(HOME, WAYPOINTS)
        await _mode(rig, AUTO)
        await wait_synced(rig)
        t = await _states(rig, 5, start_s=1.0)
        assert rig.app.core.controller.memory.target_seq == 1
        assert rig.app.core.controller.memory.supervisor.progress is not None
        await _mode(rig, AUTO, armed=False)  # disarmed for far longer than SUP_STALL_TIME
        await rig.fc.wait_for(lambda: not rig.app.core.driving)
        await _mode(rig, AUTO)
        await _states(rig, 5, start_s=t + 100.0, north=0.5)
        memory = rig.app.core.controller.memory
        assert memory.target_seq == 1
        assert memory.skipped == frozenset()
        assert not any("skipped" in text for text in rig.gcs.texts())


async def test_fc_reboot_restarts_guidance(tmp_path):
    async with companion_rig(tmp_path) as rig:
        rig.fc.set_mission(HOME, WAYPOINTS)
        await _mode(rig, HOLD)
        await wait_synced(rig)
        await _states(rig, 5, start_s=50.0)
        assert rig.app.core.controller.memory.hold_station is not None
        await _states(rig, 1, start_s=1.0, east=30.0)  # time_boot_ms went back: the FC rebooted
        await rig.gcs.wait_for(lambda: "FC rebooted: guidance restarts" in rig.gcs.texts())
        await _states(rig, 3, start_s=1.1, east=30.0)
        station = rig.app.core.controller.memory.hold_station
        assert station is not None
        assert (station.north_m, station.east_m) == pytest.approx((0.0, 30.0), abs=0.05)


class FenceRefusingAutopilot(ScriptedAutopilot):
    """Refuses every fence download (MISSION_ACK ERROR) while ``refuse_fence`` is set."""

    def __init__(self) -> None:
        super().__init__()
        self.refuse_fence = True

    def on_message(self, msg: mavlink.MAVLink_message) -> None:
        if self.refuse_fence and msg.get_type() == "MISSION_REQUEST_LIST" and msg.mission_type == 1:
            self.send(mavlink.MAVLink_mission_ack_message(msg.get_srcSystem(), msg.get_srcComponent(), 1, 1))
            return
        super().on_message(msg)


def _plan_changed(rig: Rig) -> None:
    """What the FC sends at the end of a ground station's upload (the companion re-syncs)."""
    rig.fc.send(mavlink.MAVLink_mission_ack_message(255, 190, 0, 1))


async def test_failed_fence_download_without_a_plan_stays_idle_and_retries(tmp_path):
    fc = FenceRefusingAutopilot()
    async with companion_rig(tmp_path, fc=fc) as rig:
        fc.set_mission(HOME, WAYPOINTS, circles=[(*geo(20.0, 0.0), 5.0)])
        await _mode(rig, AUTO)
        await rig.gcs.wait_for(lambda: any("no plan: idle" in t for t in rig.gcs.texts()))
        assert any(t.startswith("Mission sync failed: fence download") for t in rig.gcs.texts())
        await _states(rig, 5, start_s=1.0)
        assert rig.app.core.controller.mission is None
        assert not rig.app.core.driving
        assert fc.servo_commands() == []
        fc.refuse_fence = False  # the retry gets the whole plan
        await wait_synced(rig, timeout=8.0)
        assert "Mission: 2 targets, 1 zones" in rig.gcs.texts()


async def test_failed_fence_download_keeps_the_previous_plan_and_progress(tmp_path):
    fc = FenceRefusingAutopilot()
    fc.refuse_fence = False
    async with companion_rig(tmp_path, fc=fc) as rig:
        fc.set_mission(HOME, WAYPOINTS, circles=[(*geo(20.0, 20.0), 5.0)])
        await _mode(rig, AUTO)
        await wait_synced(rig)
        t = await _states(rig, 5, start_s=1.0, north=40.0)  # on target seq 1: reached
        await rig.gcs.wait_for(lambda: any("reached (seq 1)" in text for text in rig.gcs.texts()))
        previous = rig.app.core.controller.mission
        assert previous is not None
        assert len(previous.zones) == 1
        fc.refuse_fence = True
        _plan_changed(rig)
        await rig.gcs.wait_for(lambda: any("keeping the previous plan" in text for text in rig.gcs.texts()))
        assert rig.app.core.controller.mission is previous
        assert rig.app.core.controller.memory.visited == frozenset({1})
        await _states(rig, 3, start_s=t, north=40.0)
        assert rig.app.core.driving
        # the fence changes (a second circle) and now downloads: same targets, progress kept
        fc.refuse_fence = False
        fc.stores[1].append(item(1, 5004, *geo(50.0, 50.0), p1=4.0, mission_type=1, frame=0))
        before = len(rig.gcs.received)
        await rig.gcs.wait_for(lambda: "Mission: 2 targets, 2 zones" in rig.gcs.texts(before), timeout=8.0)
        assert rig.app.core.controller.memory.visited == frozenset({1})
        saved = json.loads((tmp_path / PROGRESS_FILE).read_text(encoding="utf-8"))
        assert saved["visited"] == [1]


def _position_only(rig: Rig, time_s: float, north: float, east: float, hdg_cdeg: int) -> None:
    lat, lon = geo(north, east)
    ms = round(time_s * 1000)
    rig.fc.send(
        mavlink.MAVLink_global_position_int_message(ms, round(lat * 1e7), round(lon * 1e7), 0, 0, 0, 0, 0, hdg_cdeg)
    )


async def test_stopped_attitude_falls_back_to_hdg_then_heading_lost(tmp_path):
    async with companion_rig(tmp_path) as rig:
        rig.fc.set_mission(HOME, WAYPOINTS)
        await _mode(rig, AUTO)
        await wait_synced(rig)
        rig.fc.send_state(1.0, *geo(0.0, 0.0), yaw=0.0, yaw_rate=0.3)
        t = 1.1
        for _ in range(25):  # ATTITUDE stopped: 2.5 s of positions with hdg 90 degrees
            _position_only(rig, t, 0.0, 0.0, 9000)
            t += 0.1
            await asyncio.sleep(0.01)
        await rig.fc.wait_for(
            lambda: rig.app.core.tracker.latest is not None and rig.app.core.tracker.latest.time_s >= t - 0.15
        )
        latest = rig.app.core.tracker.latest
        assert latest is not None
        assert latest.heading_rad == pytest.approx(1.5708, abs=1e-3)
        assert latest.yaw_rate_rad_s == 0.0
        mark = len(rig.fc.received)
        said = len(rig.gcs.texts())  # before: a "Position lost" while armed and waiting for the first fix is right
        for _ in range(5):  # hdg unknown too
            _position_only(rig, t, 0.0, 0.0, 65535)
            t += 0.1
            await asyncio.sleep(0.01)
        await rig.gcs.wait_for(lambda: "Heading lost: outputs neutral" in rig.gcs.texts())
        await rig.fc.wait_for(lambda: [m.param2 for m in rig.fc.servo_commands(mark)[-3:]] == [1500, 1500, 1500])
        assert rig.gcs.texts().count("Heading lost: outputs neutral") == 1
        assert "Position lost: outputs neutral" not in rig.gcs.texts()[said:]  # the position itself is fresh
        await _states(rig, 3, start_s=t)  # ATTITUDE is back
        await rig.gcs.wait_for(lambda: "Heading back: resuming" in rig.gcs.texts())
        await rig.fc.wait_for(lambda: rig.fc.servo_commands()[-1].param2 != 1500)


async def test_mission_cleared_but_fence_kept_goes_idle(tmp_path):
    async with companion_rig(tmp_path) as rig:
        rig.fc.set_mission(HOME, WAYPOINTS, circles=[(*geo(20.0, 20.0), 5.0)], rally=[geo(-30.0, 0.0)])
        await _mode(rig, AUTO)
        await wait_synced(rig)
        t = await _states(rig, 5, start_s=1.0)
        assert rig.app.core.driving
        rig.fc.stores[0] = rig.fc.stores[0][:1]  # the operator clears the mission (home stays), fence kept
        _plan_changed(rig)
        await rig.gcs.wait_for(lambda: "Mission empty: idle" in rig.gcs.texts())
        await rig.fc.wait_for(lambda: not rig.app.core.driving)
        assert rig.fc.servo_commands()[-1].param2 == 1500
        mark = len(rig.fc.received)
        await _states(rig, 10, start_s=t)  # armed in AUTO: still nothing to drive to
        assert rig.fc.servo_commands(mark) == []
        assert not _is_driving(rig)  # read again after the awaits (mypy keeps the narrowing above)
        assert rig.gcs.texts().count("Mission empty: idle") == 1


def _is_driving(rig) -> bool:
    return bool(rig.app.core.driving)


def _mi(seq: int, lat: float, lon: float, *, command: int = 16, p1: float = 0.0, mission_type: int = 0) -> MissionItem:
    frame = 0 if seq == 0 and mission_type == 0 else 6
    return MissionItem(seq, frame, command, p1, 0.0, 0.0, 0.0, round(lat * 1e7), round(lon * 1e7), 0.0, mission_type)


def test_absurd_item_positions_are_ignored_with_a_warning_naming_the_item():
    home = _mi(0, *HOME)
    good = _mi(5, *geo(30.0, 0.0))
    mission = [home, _mi(1, 0.0, 0.0), _mi(2, 95.0, 8.0), _mi(3, 47.0, 200.0), _mi(4, 47.5, 8.0), good]
    fence = [
        _mi(0, 0.0, 0.0, command=5004, p1=5.0, mission_type=1),
        _mi(1, *geo(10.0, 10.0), command=5004, p1=5.0, mission_type=1),
    ]
    rally = [_mi(0, -91.0, 8.0, command=5100, mission_type=2)]
    synced = build_mission(mission, fence, rally)
    assert synced is not None
    assert [t.seq for t in synced.mission.targets] == [5]
    assert len(synced.mission.zones) == 1
    assert (synced.mission.restore_north_m, synced.mission.restore_east_m) == (0.0, 0.0)
    warnings = synced.warnings
    assert "Item 1: bad position, ignored" in warnings
    assert "Item 2: bad position, ignored" in warnings
    assert "Item 3: bad position, ignored" in warnings
    assert "Item 4: 56 km away, ignored" in warnings
    assert "Fence item 0: bad position, ignored" in warnings
    assert "Rally item 0: bad position, ignored" in warnings
    assert all(len(w) <= 50 for w in warnings)


@pytest.mark.parametrize("home", [(95.0, 8.0), (0.0, 0.0), (47.0, 181.0)])
def test_bad_home_is_a_sync_error_naming_home(home):
    with pytest.raises(MissionSyncError, match="home"):
        build_mission([], [], [], home_in_mission=False, home_lat_lon_deg=home)
    if home != (0.0, 0.0):  # an ArduPilot home item at 0/0 means "not set": the plan waits for HOME_POSITION
        with pytest.raises(MissionSyncError, match="home"):
            build_mission([_mi(0, *home), _mi(1, 47.0001, 8.0)], [], [])


async def test_bad_home_keeps_the_previous_plan_and_the_service_running(tmp_path):
    async with companion_rig(tmp_path) as rig:
        rig.fc.set_mission(HOME, WAYPOINTS)
        await _mode(rig, AUTO)
        await wait_synced(rig)
        previous = rig.app.core.controller.mission
        rig.fc.set_mission((95.0, 8.0), WAYPOINTS)
        _plan_changed(rig)
        wanted = "Mission sync failed: home 95,8 is not a position; keeping the previous plan"
        await rig.gcs.wait_for(lambda: wanted in "".join(rig.gcs.texts()))  # long texts come in 50-char chunks
        assert rig.app.core.controller.mission is previous
        await _states(rig, 3, start_s=1.0)
        assert rig.app.core.driving
        assert not rig.task.done()


async def test_a_failing_control_step_goes_neutral_reports_once_and_recovers(tmp_path):
    """Fault injection: whatever raises inside one control period must not kill the service or keep driving."""
    async with companion_rig(tmp_path) as rig:
        rig.fc.set_mission(HOME, WAYPOINTS)
        await _mode(rig, AUTO)
        await wait_synced(rig)
        t = await _states(rig, 5, start_s=1.0)
        assert rig.app.core.driving
        real_step = rig.app.core.controller.step

        def broken_step(*_args, **_kwargs):
            raise ZeroDivisionError("injected")

        rig.app.core.controller.step = broken_step  # type: ignore[method-assign]
        mark = len(rig.fc.received)
        t = await _states(rig, 5, start_s=t)
        commands = rig.fc.servo_commands(mark)
        assert commands
        assert {c.param2 for c in commands} == {1500}  # neutral on every output, every period
        assert rig.gcs.texts().count("Control error: ZeroDivisionError; neutral") == 1
        rig.app.core.controller.step = real_step  # type: ignore[method-assign]
        mark = len(rig.fc.received)
        await _states(rig, 5, start_s=t)
        await rig.gcs.wait_for(lambda: "Control back: resuming" in rig.gcs.texts())
        assert any(c.param2 != 1500 for c in rig.fc.servo_commands(mark))  # driving again
