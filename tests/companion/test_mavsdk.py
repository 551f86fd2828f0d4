"""MAVSDK (a client this project did not write) as the ground station, through the companion, to the simulator.

Mission upload (MAVSDK's own .plan import), telemetry, and the companion's parameters with MAVSDK's
param plugin on component 191.
"""

from __future__ import annotations

import asyncio
import contextlib
import importlib.resources
import math
import socket
from pathlib import Path

import pytest
from mavsdk.asyncio import Autopilot, ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
from mavsdk.asyncio.plugins.param import ParamAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from mavsdk.plugins.param.param import ProtocolVersion

from companion.app import Companion, CompanionConfig, run
from companion.paramserver import COMPONENT_SPECS
from params import ParamValues, read_parm

pytestmark = [pytest.mark.integration]

PLAN = Path(str(importlib.resources.files("mavlink_sim") / "scenarios" / "echo_park" / "mission.plan"))


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.mark.timeout(90)
async def test_mavsdk_mission_telemetry_and_companion_params(nsb_sim_factory, tmp_path):
    sim = nsb_sim_factory()
    port = _free_udp_port()
    parm = tmp_path / "companion.parm"
    config = CompanionConfig(
        fc=sim.client_endpoint,
        gcs=(f"udpout:127.0.0.1:{port}",),
        values=ParamValues(COMPONENT_SPECS),
        params_path=parm,
        state_dir=tmp_path,
    )
    stop = asyncio.Event()
    ready: asyncio.Future[Companion] = asyncio.get_running_loop().create_future()
    task = asyncio.create_task(run(config, ready=ready.set_result, stop=stop))
    app = await asyncio.wait_for(ready, 5)
    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    plugins: list[object] = []
    try:
        await mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = await mavsdk.first_autopilot(timeout_s=10)
        assert system is not None
        async with asyncio.timeout(10):
            while await system.autopilot_type() != Autopilot.ARDUPILOT:  # noqa: ASYNC110 - MAVSDK offers no event
                await asyncio.sleep(0.1)
        # mission upload through the companion; the companion re-syncs from the FC
        mission = MissionRawAsync(system)
        plugins.append(mission)
        data = await mission.import_qgroundcontrol_mission(str(PLAN))
        assert len(data.mission_items) == 23  # home + 22 targets
        await mission.upload_mission(data.mission_items)
        await mission.upload_geofence(data.geofence_items)
        await mission.upload_rally_points(data.rally_items)
        async with asyncio.timeout(20):
            while not (  # noqa: ASYNC110 - the sync is observed from outside, as a test should
                app.core.controller.mission
                and len(app.core.controller.mission.targets) == 22
                and len(app.core.controller.mission.zones) == 5
            ):
                await asyncio.sleep(0.1)
        # telemetry passes through untouched
        telemetry = TelemetryAsync(system)
        plugins.append(telemetry)
        async with asyncio.timeout(10):
            position = await telemetry.position()
            while math.isnan(position.latitude_deg):
                await asyncio.sleep(0.1)
                position = await telemetry.position()
        assert position.latitude_deg == pytest.approx(34.07, abs=0.01)
        assert position.longitude_deg == pytest.approx(-118.26, abs=0.01)
        # the companion's parameters on component 191
        param = ParamAsync(system)
        plugins.append(param)
        # MAVSDK 4.1's Python wrapper reports UNKNOWN for select_component although the selection takes
        # effect: the list below is exactly component 191's table, and the set lands in its .parm file.
        with contextlib.suppress(Exception):
            await param.select_component(191, ProtocolVersion.V1)
        every = await param.get_all_params()
        names = {p.name for p in every.float_params} | {p.name for p in every.int_params}
        assert {"COMP_CTRL_HZ", "NSB_LAMBDA1", "OUT_PROFILE", "COMP_GCS_ACTION"} <= names
        assert len(names) == len(COMPONENT_SPECS)
        await param.set_param_float("COMP_CTRL_HZ", 20.0)
        assert await param.get_param_float("COMP_CTRL_HZ") == pytest.approx(20.0)
        assert read_parm(parm)["COMP_CTRL_HZ"] == 20.0
        assert app.core.service.control_rate_hz == 20.0
        # out of range: refused, value unchanged, the operator told
        with pytest.raises(Exception):  # noqa: B017, PT011 - MAVSDK's ParamError
            await param.set_param_float("COMP_CTRL_HZ", 500.0)
        assert await param.get_param_float("COMP_CTRL_HZ") == pytest.approx(20.0)
        assert read_parm(parm)["COMP_CTRL_HZ"] == 20.0
    finally:
        for plugin in plugins:
            with contextlib.suppress(Exception):
                plugin.destroy()  # type: ignore[attr-defined]
        mavsdk.destroy()
        stop.set()
        await asyncio.wait_for(task, 10)
        sim.stop()
