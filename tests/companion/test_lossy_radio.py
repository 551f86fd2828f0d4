"""Plan uploads from a pymavlink station through a lossy radio to the companion, and on to the simulator.

GCS -> :class:`tests.sim.lossy.LossyProxy` (30 % loss each way, 200 ms delay, fixed seed) -> the
companion's ``udpin`` ground-station endpoint -> its FC link -> the simulator (ArduPilot flavour: its
mission server re-requests after 1 s, answers an unexpected seq INVALID_SEQUENCE and an item after
completion ERROR, sends its final ACK once -- libraries/GCS_MAVLink/MissionItemProtocol.cpp). The
station follows the MAVLink mission protocol (mavlink-devguide en/services/mission.md: it repeats the
last item when the final ACK does not come). Every list must end clean: completed (told ACCEPTED, and
a clean download from the simulator gives it back), or failed with the previous list intact (ArduPilot's
mission and rally uploads are not atomic: the companion puts the previous list back,
companion/mission_restore.py). Without
the companion's relay (companion/mission_relay.py) a lost final ACK leaves the station told ERROR for
a list the vehicle stored. The figure for 100 Echo Park plans is ``scripts/bench_lossy.py``.
"""

from __future__ import annotations

import asyncio
from pathlib import Path

import pytest

from tests.companion.peers import companion_on_sim
from tests.sim.lossy import Impairment, LossyProxy, Station, download_items, outcome, plan_lists, upload_items

pytestmark = [pytest.mark.integration, pytest.mark.serial, pytest.mark.slow]  # radio timing on the wall clock
SMALL = Path(__file__).resolve().parents[1] / "runner" / "data" / "small" / "mission.plan"


@pytest.mark.timeout(240)
async def test_plans_through_30_percent_loss_and_the_companion_end_clean(nsb_sim_factory, tmp_path):
    async with companion_on_sim(nsb_sim_factory, tmp_path) as rig:
        clean, apps, gcs_port = rig.clean, rig.apps, rig.gcs_port
        radio = Impairment(drop=0.3, delay_s=0.2)
        before = plan_lists(0, SMALL)
        for kind in (0, 1, 2):
            assert await asyncio.to_thread(upload_items, clean, before[kind], kind) == "accepted"
        await asyncio.sleep(1.0)
        verdicts: list[str] = []
        with LossyProxy(gcs_port, radio, radio, seed=7) as proxy:
            for plan in (1, 2):
                wanted = plan_lists(plan, SMALL)
                station = Station(proxy.port)
                try:
                    results = {
                        kind: await asyncio.to_thread(upload_items, station, wanted[kind], kind) for kind in (0, 1, 2)
                    }
                finally:
                    station.close()
                if any(r != "accepted" for r in results.values()):
                    await asyncio.sleep(9.0)  # a transfer given up on times out on the vehicle (8 s)
                    for _ in range(100):  # ... and the companion restores the previous list
                        if not apps[0].core.restore.holds_sync:
                            break
                        await asyncio.sleep(0.1)
                for kind in (0, 1, 2):
                    stored = await asyncio.to_thread(download_items, clean, kind)
                    what = outcome(results[kind], stored, wanted[kind], before[kind])
                    verdicts.append(what)
                    if what == "completed" or "stored" in what:
                        before[kind] = wanted[kind]
        assert all(v == "completed" or v.startswith("failed cleanly") for v in verdicts), verdicts
        assert verdicts.count("completed") >= 5, verdicts
        counts = apps[0].core.relay.counts
        assert counts.rerequests > 0  # the relay asked again at the radio's pace
