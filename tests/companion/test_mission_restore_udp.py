"""A station that goes silent half-way through plan B leaves plan A on the FC: the real simulator, real sockets.

A pymavlink ground station -> the companion's ``udpin`` ground-station endpoint -> its FC link -> the
simulator (ArduPilot flavour, Echo Park). The station uploads plan A (mission, fence, rally), then starts
plan B's mission and goes silent after half its items, then B's rally after one of two. ArduPilot writes
mission and rally items as they arrive (libraries/GCS_MAVLink/MissionItemProtocol.cpp ``truncate`` /
``replace_item`` / ``append_item``) and cancels an upload silent for 8 s (``upload_timeout_ms``); the
companion then uploads its copy of plan A's list back (companion/mission_restore.py). An outside pymavlink
client on the simulator's second endpoint downloads the lists afterwards: they are plan A's.
"""

from __future__ import annotations

import asyncio
import dataclasses
import time
from collections.abc import Callable, Sequence

import pytest

from companion.messages import MissionItem as CompanionItem
from mavlink_sim.codec import MissionItem
from tests.companion.peers import companion_on_sim
from tests.sim.lossy import M, Station, download_items, plan_lists, upload_items

pytestmark = [pytest.mark.integration, pytest.mark.serial, pytest.mark.slow]  # the FC's 8 s time-out, twice


def _signature(items: Sequence[MissionItem | CompanionItem]) -> list[tuple[int, int, int]]:
    return [(it.command, it.x, it.y) for it in items]


def _upload_part(station: Station, items: Sequence[MissionItem], mission_type: int, sent: int) -> None:
    """MISSION_COUNT, the first ``sent`` items, then silence (returns once the FC asked for item ``sent``)."""
    station.send(M.MAVLink_mission_count_message(1, 1, len(items), mission_type))
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline:
        for msg in station.receive(0.05):
            if msg.get_type() not in ("MISSION_REQUEST_INT", "MISSION_REQUEST") or msg.mission_type != mission_type:
                continue
            if msg.seq == sent:
                return
            if msg.seq < sent:
                item = items[msg.seq]
                station.send(
                    M.MAVLink_mission_item_int_message(
                        1, 1, item.seq, item.frame, item.command, item.current, item.autocontinue,
                        item.param1, item.param2, item.param3, item.param4, item.x, item.y, item.z, mission_type,
                    )
                )  # fmt: skip
    msg = "the FC did not ask for the items"
    raise AssertionError(msg)


async def _wait(condition: Callable[[], bool], timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline
        await asyncio.sleep(0.1)


@pytest.mark.timeout(120)
async def test_silent_station_half_way_through_plan_b_leaves_plan_a_on_the_fc(nsb_sim_factory, tmp_path):
    async with companion_on_sim(nsb_sim_factory, tmp_path) as rig:
        clean, apps = rig.clean, rig.apps
        station = Station(rig.gcs_port)
        try:
            await _wait(lambda: bool(apps) and apps[0].core.controller.mission is not None, 20.0)
            core = apps[0].core
            plan_a, plan_b = plan_lists(1), plan_lists(2)
            for kind in (0, 1, 2):
                assert await asyncio.to_thread(upload_items, station, plan_a[kind], kind) == "accepted"
            # the companion synced plan A (its copy is what it restores)
            await _wait(lambda: core.restore.previous(0) is not None and core.restore.previous(2) is not None, 10.0)
            previous = core.restore.previous(0)
            assert previous is not None
            assert _signature(previous) == _signature(plan_a[0])
            identity = core.controller.mission.mission_id if core.controller.mission else None
            # plan B's mission: half of it, then silence
            await asyncio.to_thread(_upload_part, station, plan_b[0], 0, len(plan_b[0]) // 2)
            assert await asyncio.to_thread(download_items, clean, 1) == _signature(plan_a[1])  # the fence is untouched
            await _wait(lambda: core.restore.counts.restored == 1, 15.0)
            # plan B's rally (two points this time): one, then silence
            rally_b = [*plan_b[2], dataclasses.replace(plan_b[2][0], seq=1, x=plan_b[2][0].x + 500)]
            await asyncio.to_thread(_upload_part, station, rally_b, 2, 1)
            await _wait(lambda: core.restore.counts.restored == 2, 15.0)
            assert core.restore.counts.failed == 0
            for kind in (0, 1, 2):
                assert await asyncio.to_thread(download_items, clean, kind) == _signature(plan_a[kind]), kind
            await _wait(lambda: not core.sync_needed and core.download is None, 10.0)
            mission = core.controller.mission
            assert mission is not None
            assert mission.mission_id == identity  # the re-sync found plan A again
        finally:
            station.close()
