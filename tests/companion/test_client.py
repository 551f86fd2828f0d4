"""The companion's client side against a scripted pymavlink autopilot over real UDP."""

from __future__ import annotations

import asyncio
import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.companion.harness import HOME, companion_rig, geo, wait_synced
from tests.companion.peers import ScriptedAutopilot

pytestmark = [pytest.mark.integration, pytest.mark.timeout(30)]

WAYPOINTS = [geo(20.0, 0.0), geo(30.0, 30.0), geo(0.0, 40.0)]


def _mission(fc, circles=(), rally=()):
    fc.set_mission(HOME, WAYPOINTS, list(circles), list(rally))


async def _drive_until(rig, predicate, *, start_s=1.0, north=0.0, east=0.0, steps=100, dt=0.1):
    t = start_s
    for _ in range(steps):
        rig.fc.send_state(t, *geo(north, east))
        t += dt
        await asyncio.sleep(0.01)
        if predicate():
            return t
    return None


async def test_downloads_mission_fence_rally_at_start(tmp_path):
    async with companion_rig(tmp_path) as rig:
        _mission(rig.fc, circles=[(*geo(15.0, 0.0), 5.0)], rally=[geo(-5.0, -5.0)])
        await wait_synced(rig)
        assert "Mission: 3 targets, 1 zones" in rig.gcs.texts()
        mission = rig.app.core.controller.mission
        assert mission is not None
        assert [t.seq for t in mission.targets] == [1, 2, 3]
        assert mission.targets[0].north_m == pytest.approx(20.0, abs=0.01)
        assert mission.restore_north_m == pytest.approx(-5.0, abs=0.01)
        # the download ends with a MISSION_ACK for each list
        acks = rig.fc.of_type("MISSION_ACK")
        assert sorted(a.mission_type for a in acks) == [0, 1, 2]


async def test_upload_passing_through_triggers_resync(tmp_path):
    async with companion_rig(tmp_path) as rig:
        _mission(rig.fc)
        await wait_synced(rig)
        # a GCS uploads a new plan (to the FC; the scripted FC just swaps its store), FC acks to the GCS
        rig.fc.set_mission(HOME, WAYPOINTS[:1])
        rig.gcs.heartbeat()
        await asyncio.sleep(0.1)
        rig.fc.send(mavlink.MAVLink_mission_ack_message(255, 190, 0, 0))
        await rig.gcs.wait_for(lambda: "Mission: 1 targets, 0 zones" in rig.gcs.texts())


async def test_drives_only_armed_in_auto(tmp_path):
    async with companion_rig(tmp_path) as rig:
        _mission(rig.fc)
        await wait_synced(rig)
        # disarmed, AUTO: nothing
        rig.fc.mode = 10
        await _drive_until(rig, lambda: False, steps=10)
        assert rig.fc.servo_commands() == []
        # armed, MANUAL: nothing
        rig.fc.armed, rig.fc.mode = True, 0
        rig.fc.heartbeat()
        await _drive_until(rig, lambda: False, start_s=3.0, steps=10)
        assert rig.fc.servo_commands() == []
        # armed, AUTO: DO_SET_SERVO on 1, 2, 3 every period, PWM in range
        rig.fc.mode = 10
        rig.fc.heartbeat()
        await asyncio.sleep(0.05)
        await _drive_until(rig, lambda: len(rig.fc.servo_commands()) >= 9, start_s=5.0)
        servos = rig.fc.servo_commands()
        assert {int(m.param1) for m in servos} == {1, 2, 3}
        assert all(1100 <= m.param2 <= 1900 for m in servos)
        # heading north to a target 20 m north: both thrusters forward
        last = {int(m.param1): m.param2 for m in servos[-3:]}
        assert last[1] > 1500
        assert last[3] > 1500
        # the FC's current item is kept in step
        await rig.fc.wait_message("MISSION_SET_CURRENT", lambda m: m.seq == 1)
        # disarm -> neutral once, then silence
        rig.fc.armed = False
        rig.fc.heartbeat()
        await rig.fc.wait_for(lambda: [m.param2 for m in rig.fc.servo_commands()[-3:]] == [1500, 1500, 1500])
        n = len(rig.fc.servo_commands())
        await _drive_until(rig, lambda: False, start_s=20.0, steps=10)
        assert len(rig.fc.servo_commands()) == n


async def test_target_reached_reported_and_persisted_restart_keeps_visited(tmp_path):
    async with companion_rig(tmp_path) as rig:
        _mission(rig.fc)
        rig.fc.armed, rig.fc.mode = True, 10
        await wait_synced(rig)
        # the boat is at the first target (20 m north): it is reached
        t = await _drive_until(rig, lambda: "Target 1/3 reached (seq 1)" in rig.gcs.texts(), north=20.0, east=0.0)
        assert t is not None, rig.gcs.texts()
        await rig.gcs.wait_message("MISSION_ITEM_REACHED", lambda m: m.seq == 1)
        assert rig.gcs.of_type("MISSION_ITEM_REACHED")[0].get_srcComponent() == 191
    assert (tmp_path / "progress.json").exists()
    async with companion_rig(tmp_path) as rig:
        _mission(rig.fc)
        rig.fc.armed, rig.fc.mode = True, 10
        await rig.gcs.wait_for(lambda: "Resumed: 1 visited" in rig.gcs.texts())
        since = len(rig.fc.received)
        await _drive_until(rig, lambda: bool(rig.fc.of_type("MISSION_SET_CURRENT", since)), north=20.0, east=0.0)
        currents = {m.seq for m in rig.fc.of_type("MISSION_SET_CURRENT", since)}
        assert currents
        assert 1 not in currents
        assert not any("reached (seq 1)" in t for t in rig.gcs.texts())


async def test_nan_attitude_never_reaches_an_output(tmp_path):
    async with companion_rig(tmp_path) as rig:
        _mission(rig.fc)
        rig.fc.armed, rig.fc.mode = True, 10
        await wait_synced(rig)
        t = 1.0
        for _ in range(10):
            rig.fc.send(mavlink.MAVLink_attitude_message(int(t * 1000), 0, 0, math.nan, 0, 0, math.nan))
            lat, lon = geo(0.0, 0.0)
            rig.fc.send(
                mavlink.MAVLink_global_position_int_message(
                    int(t * 1000), round(lat * 1e7), round(lon * 1e7), 0, 0, 0, 0, 0, 65535
                )
            )
            t += 0.1
            await asyncio.sleep(0.01)
        await rig.fc.wait_for(lambda: len(rig.fc.servo_commands()) >= 6)
        assert all(math.isfinite(m.param2) for m in rig.fc.servo_commands())
        assert all(m.param2 == 1500 for m in rig.fc.servo_commands())
        assert any(x.startswith("Invalid state") for x in rig.gcs.texts())


async def test_refused_servo_command_reported_once(tmp_path):
    fc = ScriptedAutopilot()
    fc.faults.command_results = {183: 4}
    _mission(fc)
    fc.armed, fc.mode = True, 10
    async with companion_rig(tmp_path, fc=fc) as rig:
        await wait_synced(rig)
        await _drive_until(rig, lambda: len(fc.servo_commands()) >= 30)
        await asyncio.sleep(0.2)
        refusals = [x for x in rig.gcs.texts() if "refused" in x]
        assert refusals == ["DO_SET_SERVO refused: FAILED"]
        assert rig.app.core.refusals.refusals >= 20
        hb = [m for m in rig.gcs.of_type("HEARTBEAT") if m.get_srcComponent() == 191]
        await rig.gcs.wait_for(
            lambda: any(m.system_status == 5 for m in rig.gcs.of_type("HEARTBEAT") if m.get_srcComponent() == 191),
            timeout=3,
        )
        assert hb


async def test_rc_override_profile_from_gcs_sysid(tmp_path):
    async with companion_rig(tmp_path, {"OUT_PROFILE": 1}) as rig:
        _mission(rig.fc)
        rig.fc.armed, rig.fc.mode = True, 10
        await wait_synced(rig)
        await _drive_until(rig, lambda: len(rig.fc.of_type("RC_CHANNELS_OVERRIDE")) >= 5)
        rc = rig.fc.of_type("RC_CHANNELS_OVERRIDE")
        assert all(m.get_srcSystem() == 255 for m in rc)
        last = rc[-1]
        assert 1100 <= last.chan1_raw <= 1900
        assert 1100 <= last.chan2_raw <= 1900
        assert 1100 <= last.chan3_raw <= 1900
        assert last.chan4_raw == 65535
        assert last.chan9_raw == 0
        assert rig.fc.servo_commands() == []
        # telemetry pauses (the FC's clock is not seen moving): the override is refreshed on the
        # companion's own clock, once a second (until the position time-out): RC_OVERRIDE_TIME is 3 s
        n = len(rig.fc.of_type("RC_CHANNELS_OVERRIDE"))
        await asyncio.sleep(1.3)
        assert 1 <= len(rig.fc.of_type("RC_CHANNELS_OVERRIDE")) - n <= 2
        # disarm: released with 0
        rig.fc.armed = False
        rig.fc.heartbeat()
        await rig.fc.wait_message("RC_CHANNELS_OVERRIDE", lambda m: m.chan1_raw == 0 and m.chan3_raw == 0)


async def test_px4_actuator_profile_is_normalised(tmp_path):
    async with companion_rig(tmp_path, {"OUT_PROFILE": 2, "OUT_NOSTOP_OK": 1}) as rig:
        _mission(rig.fc)
        rig.fc.armed, rig.fc.mode = True, 10
        await wait_synced(rig)
        await _drive_until(rig, lambda: any(m.command == 187 for m in rig.fc.commands))
        act = [m for m in rig.fc.commands if m.command == 187][-1]
        assert -1 <= act.param1 <= 1
        assert -1 <= act.param2 <= 1
        assert -1 <= act.param3 <= 1
        assert act.param1 > 0
        assert act.param3 > 0
        assert math.isnan(act.param4)
        assert act.param7 == 0
