"""QGroundControl's Go to location and Change speed over real UDP: the simulator (nsb-sim subprocess, lockstep),
the companion service, and a pymavlink ground station sending the frames QGroundControl sends.

The wire matters here: COMMAND_INT with degE7 x/y to the autopilot component, the FC's COMMAND_ACK routed
back to the station through the companion, the companion's STATUSTEXT and NAV_CONTROLLER_OUTPUT as component
191, and the FC's own NAV_CONTROLLER_OUTPUT kept off the ground-station link while the companion drives.
"""

from __future__ import annotations

import asyncio
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion.app import CompanionConfig, run
from companion.paramserver import COMPONENT_SPECS
from companion.state import LocalFrame
from params import ParamValues
from tests.companion.peers import GroundStation

pytestmark = [pytest.mark.integration]

SMALL = Path(__file__).resolve().parent.parent / "runner" / "data" / "small"


async def _ack(gcs: GroundStation, command: int, since: int, timeout: float = 5.0) -> int:  # noqa: ASYNC109
    def mine(m: Any) -> bool:
        return bool(m.command == command and m.get_srcComponent() == 1)

    return int((await gcs.wait_message("COMMAND_ACK", mine, since=since, timeout=timeout)).result)


@pytest.mark.timeout(200)
async def test_go_to_location_and_change_speed_over_udp(nsb_sim_factory, tmp_path):
    sim = nsb_sim_factory(lockstep=True, world=SMALL / "world.toml", plan=SMALL / "mission.plan")
    gcs = GroundStation()
    gcs_port = await gcs.open()
    config = CompanionConfig(
        fc=sim.client_endpoint,
        gcs=(f"udpout:127.0.0.1:{gcs_port}",),
        values=ParamValues(COMPONENT_SPECS),
        state_dir=tmp_path,
    )
    stop = asyncio.Event()
    task = asyncio.create_task(run(config, stop=stop))

    async def heartbeats() -> None:  # a ground station heartbeats at 1 Hz, as QGC does
        while True:
            gcs.heartbeat()
            await asyncio.sleep(1.0)

    beat = asyncio.create_task(heartbeats())
    try:
        await gcs.wait_for(lambda: "Mission: 3 targets, 1 zones" in gcs.texts(), timeout=20)
        async with asyncio.timeout(30):
            while True:  # pre-arm clears once the GPS has a fix
                since = len(gcs.received)
                gcs.send(mavlink.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
                if await _ack(gcs, 400, since) == 0:
                    break
                await asyncio.sleep(0.5)
        since = len(gcs.received)
        gcs.send(mavlink.MAVLink_command_long_message(1, 1, 300, 0, 0, 0, 0, 0, 0, 0, 0))
        assert await _ack(gcs, 300, since) == 0
        await gcs.wait_for(lambda: any("reached (seq" in t for t in gcs.texts()), timeout=60)
        # Change speed, as APMFirmwarePlugin::guidedModeChangeGroundSpeedMetersSecond sends it
        since = len(gcs.received)
        gcs.send(mavlink.MAVLink_command_long_message(1, 1, 178, 0, 1, 0.5, -1, 0, 0, 0, 0))
        assert await _ack(gcs, 178, since) == mavlink.MAV_RESULT_ACCEPTED
        await gcs.wait_for(lambda: "Speed 0.50 m/s (FC accepted)" in gcs.texts(since), timeout=5)
        # Go to location, as APMFirmwarePlugin::guidedModeGotoLocation sends it
        lat, lon = LocalFrame(34.0727, -118.2606).to_geodetic(10.0, 34.0)
        since = len(gcs.received)
        gcs.send(
            mavlink.MAVLink_command_int_message(
                1, 1, 0, 192, 0, 0, -1.0, 1.0, 0.0, float("nan"), round(lat * 1e7), round(lon * 1e7), 10.0
            )
        )
        assert await _ack(gcs, 192, since) == mavlink.MAV_RESULT_ACCEPTED
        await gcs.wait_for(lambda: any(t.startswith("Go-to: ") for t in gcs.texts(since)), timeout=5)
        try:
            await gcs.wait_for(lambda: "Go-to point reached" in gcs.texts(since), timeout=120)
        except TimeoutError:
            pytest.fail(f"go-to point not reached: {gcs.texts(since)[-8:]}")
        nco = gcs.of_type("NAV_CONTROLLER_OUTPUT", since)
        assert nco
        assert {m.get_srcComponent() for m in nco} == {191}  # the FC's (GUIDED) never reached the station
        assert nco[-1].wp_dist <= 5
        assert not any(t.startswith("Contact") for t in gcs.texts())
    finally:
        beat.cancel()
        stop.set()
        await asyncio.wait_for(task, 10)
        gcs.close()
        sim.stop()
