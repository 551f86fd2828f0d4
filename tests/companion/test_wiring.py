"""Stop, ground-station loss, operator set-current, the tlog and the MQTT bridge, wired into the running service."""

from __future__ import annotations

import asyncio
import json
import os

import pytest

from companion.mqtt import MqttConfig
from guidance import Directive
from tests.companion.harness import HOME, Rig, companion_rig, geo, wait_synced
from tests.companion_logs.broker import Mosquitto
from tests.companion_logs.subscriber import Subscriber

pytestmark = [pytest.mark.integration, pytest.mark.timeout(30)]

WAYPOINTS = [geo(20.0, 0.0), geo(30.0, 30.0), geo(0.0, 40.0)]


def _directive(rig: Rig) -> Directive:
    return rig.app.core.controller.memory.last_directive


async def _states(rig, n, *, start_s=1.0, north=0.0, east=0.0):
    t = start_s
    for _ in range(n):
        rig.fc.send_state(t, *geo(north, east))
        t += 0.1
        await asyncio.sleep(0.01)
    return t


async def test_stop_while_driving_sends_neutral(tmp_path):
    async with companion_rig(tmp_path) as rig:
        rig.fc.set_mission(HOME, WAYPOINTS)
        rig.fc.armed, rig.fc.mode = True, 10
        await wait_synced(rig)
        await _states(rig, 10)
        assert rig.app.core.driving
        assert rig.fc.servo_commands()[-1].param2 != 1500
        rig.stop.set()  # what SIGTERM does
        await asyncio.wait_for(rig.task, 5)
        await rig.fc.wait_for(lambda: [m.param2 for m in rig.fc.servo_commands()[-3:]] == [1500, 1500, 1500])


async def test_tlog_records_both_directions(tmp_path):
    tlog = tmp_path / "c.tlog"
    async with companion_rig(tmp_path, tlog=tlog) as rig:
        rig.fc.set_mission(HOME, WAYPOINTS)
        rig.fc.armed, rig.fc.mode = True, 10
        await wait_synced(rig)
        await _states(rig, 5)
    os.environ["MAVLINK20"] = "1"
    from pymavlink import mavutil  # noqa: PLC0415 - an outside reader, after MAVLINK20 is set

    log = mavutil.mavlink_connection(str(tlog))
    seen: set[tuple[str, int]] = set()
    try:
        while (msg := log.recv_msg()) is not None:
            seen.add((msg.get_type(), msg.get_srcComponent()))
    finally:
        log.close()
    assert ("GLOBAL_POSITION_INT", 1) in seen  # from the FC
    assert ("HEARTBEAT", 191) in seen  # our own
    assert ("COMMAND_LONG", 191) in seen  # our actuator commands
    assert ("NAMED_VALUE_FLOAT", 191) in seen


async def test_mqtt_bridge_gets_state_internals_and_events(tmp_path, mosquitto_broker: Mosquitto):
    config = MqttConfig.from_url(mosquitto_broker.url, vessel_id="t1", state_rate_hz=20.0)
    # persistent: a reconnect of the test's own client (a stall at load) must not lose the QoS 1 events
    async with Subscriber(mosquitto_broker.host, mosquitto_broker.port, "nsb/t1/#", persistent=True) as sub:
        async with companion_rig(tmp_path, mqtt=(config,)) as rig:
            rig.fc.set_mission(HOME, WAYPOINTS)
            rig.fc.armed, rig.fc.mode = True, 10
            await wait_synced(rig)
            await _states(rig, 30, north=20.0)
            await sub.wait_until(lambda: bool(sub.on("nsb/t1/state")) and bool(sub.on("nsb/t1/internals")))
            await sub.wait_until(
                lambda: any(json.loads(m.payload).get("kind") == "target_reached" for m in sub.on("nsb/t1/events"))
            )
        state = json.loads(sub.on("nsb/t1/state")[-1].payload)
        assert state["north_m"] == pytest.approx(20.0, abs=0.1)
        assert "U_NSB" in json.loads(sub.on("nsb/t1/internals")[-1].payload)
