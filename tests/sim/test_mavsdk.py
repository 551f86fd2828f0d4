"""MAVSDK-Python 4.1 as an outside ground station against the real simulator over loopback UDP."""

from __future__ import annotations

import asyncio
import csv
import math
import socket

import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
from mavsdk.asyncio.plugins.param import ParamAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

from mavlink_sim.geodesy import LocalFrame
from mavlink_sim.world import load_world
from tests.sim.helpers import PLAN, WORLD

pytestmark = [pytest.mark.integration]

_FIELDS = (
    "seq",
    "frame",
    "command",
    "autocontinue",
    "param1",
    "param2",
    "param3",
    "param4",
    "x",
    "y",
    "z",
    "mission_type",
)


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _same(a, b) -> bool:
    for name in _FIELDS:
        x, y = getattr(a, name), getattr(b, name)
        if isinstance(x, float) and math.isnan(x):
            if not (isinstance(y, float) and math.isnan(y)):
                return False
        elif x != y:
            return False
    return True


@pytest.mark.timeout(90)
async def test_mavsdk_sees_autopilot_position_mission_fence_rally_params(nsb_sim_factory, tmp_path):
    port = _free_udp_port()
    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        await mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}")
        track = tmp_path / "track.csv"
        sim = nsb_sim_factory(listen=(f"udpout:127.0.0.1:{port}",), track=track)
        system = await mavsdk.first_autopilot(timeout_s=15.0)
        assert system is not None
        assert await system.has_autopilot()

        telemetry = TelemetryAsync(system)
        position = None
        for _ in range(100):
            position = await telemetry.position()
            if math.isfinite(position.latitude_deg) and position.latitude_deg != 0.0:
                break
            await asyncio.sleep(0.05)
        assert position is not None
        assert math.isfinite(position.latitude_deg)

        mission = MissionRawAsync(system)
        imported = await mission.import_qgroundcontrol_mission(str(PLAN))
        assert len(imported.mission_items) == 23  # ArduPilot: home prepended
        assert len(imported.rally_items) == 1
        assert imported.geofence_items
        await mission.upload_mission(imported.mission_items)
        await mission.upload_geofence(imported.geofence_items)
        await mission.upload_rally_points(imported.rally_items)
        down_mission = await mission.download_mission()
        down_fence = await mission.download_geofence()
        down_rally = await mission.download_rallypoints()
        for sent, got in (
            (imported.mission_items, down_mission),
            (imported.geofence_items, down_fence),
            (imported.rally_items, down_rally),
        ):
            assert len(sent) == len(got)
            assert all(_same(a, b) for a, b in zip(sent, got, strict=True))

        params = ParamAsync(system)
        all_params = await params.get_all_params()
        names = {p.name for p in all_params.int_params} | {p.name for p in all_params.float_params}
        assert {"SERVO1_FUNCTION", "RC_OVERRIDE_TIME", "SYSID_MYGCS", "SIM_CMD_TMO"} <= names
        await params.set_param_int("SERVO4_FUNCTION", 1)
        assert await params.get_param_int("SERVO4_FUNCTION") == 1
        await params.set_param_float("SIM_CMD_TMO", 2.5)
        assert await params.get_param_float("SIM_CMD_TMO") == pytest.approx(2.5)
    finally:
        mavsdk.destroy()
    sim.stop()
    world = load_world(str(WORLD))
    frame = LocalFrame(world.origin_lat_deg, world.origin_lon_deg)
    north, east = frame.to_local(position.latitude_deg, position.longitude_deg)
    rows = list(csv.DictReader(track.read_text().splitlines()))
    truth_north, truth_east = float(rows[-1]["north_m"]), float(rows[-1]["east_m"])
    assert math.hypot(north - truth_north, east - truth_east) < 3.0  # the fused estimate's bounded error
