"""The companion against the real simulator (nsb-sim subprocess) over real UDP, with a pymavlink ground station.

The Echo Park plan is uploaded *through the companion's ground-station endpoint*, the boat is armed
and the mission started from the ground station; the boat (simulated physics, in lockstep) visits
targets and the companion reports them. The test stops after a few targets to stay short.
"""

from __future__ import annotations

import asyncio
import importlib.resources
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion.app import CompanionConfig, run
from companion.paramserver import COMPONENT_SPECS
from params import ParamValues
from tests.companion.peers import GroundStation
from tests.companion.plan_upload import plan_items, upload

pytestmark = [pytest.mark.integration]

SCENARIO = Path(str(importlib.resources.files("mavlink_sim") / "scenarios" / "echo_park"))


async def _command(gcs: GroundStation, command: int, *params: float, timeout: float = 5.0) -> int:  # noqa: ASYNC109
    since = len(gcs.received)
    p = [*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0][:7]
    gcs.send(mavlink.MAVLink_command_long_message(1, 1, command, 0, *p))
    ack = await gcs.wait_message(
        "COMMAND_ACK", lambda m: m.command == command and m.get_srcComponent() == 1, since=since, timeout=timeout
    )
    return int(ack.result)


@pytest.mark.timeout(150)
async def test_echo_park_uploaded_through_companion_visits_targets(nsb_sim_factory, tmp_path):
    sim = nsb_sim_factory(lockstep=True)
    gcs = GroundStation()
    gcs_port = await gcs.open()
    config = CompanionConfig(
        fc=sim.client_endpoint,
        gcs=(f"udpout:127.0.0.1:{gcs_port}",),
        values=ParamValues(COMPONENT_SPECS),
        state_dir=tmp_path,
        tlog=tmp_path / "run.tlog",
    )
    stop = asyncio.Event()
    task = asyncio.create_task(run(config, stop=stop))

    async def heartbeats() -> None:  # a ground station heartbeats at 1 Hz, as QGC does
        while True:
            gcs.heartbeat()
            await asyncio.sleep(1.0)

    beat = asyncio.create_task(heartbeats())
    try:
        # the FC's heartbeat reaches the ground station through the companion
        hb = await gcs.wait_message("HEARTBEAT", lambda m: m.get_srcComponent() == 1, timeout=10)
        assert hb.autopilot == 3
        items = plan_items(SCENARIO / "mission.plan")
        for mission_type in (0, 1, 2):
            assert await upload(gcs, items[mission_type], mission_type) == 0
        await gcs.wait_for(lambda: "Mission: 22 targets, 5 zones" in gcs.texts(), timeout=20)
        # arm (pre-arm may need a GPS fix first) and start
        async with asyncio.timeout(30):
            while await _command(gcs, 400, 1.0) != 0:  # noqa: ASYNC110 - pre-arm checks clear on their own
                await asyncio.sleep(0.5)
        assert await _command(gcs, 300, 0.0, 0.0) == 0

        # the boat visits targets; the companion reports each (STATUSTEXT + MISSION_ITEM_REACHED)
        def reached() -> list[object]:
            return [m for m in gcs.of_type("MISSION_ITEM_REACHED") if m.get_srcComponent() == 191]

        try:
            await gcs.wait_for(lambda: len(reached()) >= 3, timeout=90)
        except TimeoutError:
            pytest.fail(f"fewer than 3 targets reached: {gcs.texts()[-12:]}")
        assert any(t.startswith("Target 1/22 reached") for t in gcs.texts())
        reached_items = [m for m in gcs.of_type("MISSION_ITEM_REACHED") if m.get_srcComponent() == 191]
        assert len(reached_items) >= 3
        # the internals are streamed
        names = {m.name for m in gcs.of_type("NAMED_VALUE_FLOAT")}
        assert {"U_NSB", "CHI_NSB", "U", "CHI", "E_CHI", "E_U", "TASKS"} <= names
        assert not any(t.startswith("Contact") for t in gcs.texts())
    finally:
        beat.cancel()
        stop.set()
        await asyncio.wait_for(task, 10)
        gcs.close()
        sim.stop()
    assert (tmp_path / "run.tlog").stat().st_size > 10_000
