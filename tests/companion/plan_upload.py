"""A pymavlink ground station's mission upload from a QGroundControl .plan (the test's own reader)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.companion.peers import GroundStation


def _int(item: dict[str, Any], seq: int, mission_type: int) -> Any:
    p = [float("nan") if v is None else float(v) for v in item["params"]]
    return mavlink.MAVLink_mission_item_int_message(
        1,
        1,
        seq,
        item["frame"],
        item["command"],
        0,
        1,
        p[0],
        p[1],
        p[2],
        p[3],
        round(p[4] * 1e7),
        round(p[5] * 1e7),
        p[6],
        mission_type,
    )


def plan_items(path: Path) -> dict[int, list[Any]]:
    """mission (home at seq 0, ArduPilot flavour), fence and rally items of a .plan."""
    plan = json.loads(path.read_text(encoding="utf-8"))
    home = plan["mission"]["plannedHomePosition"]
    mission = [_int({"params": [0, 0, 0, 0, home[0], home[1], home[2]], "frame": 0, "command": 16}, 0, 0)]
    for it in plan["mission"]["items"]:
        mission.append(_int(it, len(mission), 0))
    fence: list[Any] = []
    for poly in plan["geoFence"]["polygons"]:
        command = 5001 if poly.get("inclusion", True) else 5002
        for lat, lon in poly["polygon"]:
            fence.append(
                _int(
                    {"params": [len(poly["polygon"]), 0, 0, 0, lat, lon, 0], "frame": 0, "command": command},
                    len(fence),
                    1,
                )
            )
    for circle in plan["geoFence"]["circles"]:
        command = 5003 if circle.get("inclusion", False) else 5004
        lat, lon = circle["circle"]["center"]
        fence.append(
            _int(
                {"params": [circle["circle"]["radius"], 0, 0, 0, lat, lon, 0], "frame": 0, "command": command},
                len(fence),
                1,
            )
        )
    rally = [
        _int({"params": [0, 0, 0, 0, lat, lon, alt], "frame": 3, "command": 5100}, i, 2)
        for i, (lat, lon, alt) in enumerate(plan["rallyPoints"]["points"])
    ]
    return {0: mission, 1: fence, 2: rally}


async def upload(gcs: GroundStation, items: list[Any], mission_type: int, timeout: float = 10.0) -> int:  # noqa: ASYNC109
    """Upload one list; answer every MISSION_REQUEST_INT; return the final MISSION_ACK result."""
    since = len(gcs.received)
    gcs.send(mavlink.MAVLink_mission_count_message(1, 1, len(items), mission_type))
    answered = since

    def step() -> Any:
        nonlocal answered
        for msg in gcs.received[answered:]:
            answered += 1
            kind = msg.get_type()
            if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and msg.mission_type == mission_type:
                gcs.send(items[msg.seq])
            elif kind == "MISSION_ACK" and msg.mission_type == mission_type and msg.get_srcComponent() == 1:
                return msg
        return None

    ack = await gcs.wait_for(step, timeout)
    return int(ack.type)
