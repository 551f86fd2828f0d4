"""Mission, fence and rally uploads from a pymavlink station through a lossy radio (tests/sim/lossy.py).

The simulator's upload timing follows ArduPilot/ardupilot: libraries/GCS_MAVLink/MissionItemProtocol.cpp
(``update``: the awaited item asked for again after 1 s without one, the upload cancelled after 8 s;
``handle_mission_item``: an unexpected seq is INVALID_SEQUENCE and changes nothing). An upload completes
or fails cleanly: the previous plan stays until the last item is in.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.sim.lossy import Impairment, Station, download_items, outcome, plan_lists, upload_through

pytestmark = [pytest.mark.integration, pytest.mark.serial]  # radio timing on the wall clock
SMALL = Path(__file__).resolve().parents[1] / "runner" / "data" / "small" / "mission.plan"


@pytest.mark.timeout(90)
def test_fence_and_rally_upload_complete_over_a_slow_radio(nsb_sim):
    """Issue 9 reported a fence upload failing with 200 ms each way and no loss. This station did not
    reproduce that against the old simulator (0.4 s re-requests); the test keeps the slow, lossless case
    working with ArduPilot's 1 s re-request, under which an answer 0.4 s away is never asked for twice."""
    wanted = plan_lists(3)
    results = upload_through(nsb_sim.port, Impairment(delay_s=0.2), 0, wanted, kinds=(1, 2))
    assert results == {1: "accepted", 2: "accepted"}
    clean = Station(nsb_sim.port, system_id=250)
    try:
        assert download_items(clean, 1) == [(it.command, it.x, it.y) for it in wanted[1]]
    finally:
        clean.close()


@pytest.mark.slow
@pytest.mark.timeout(120)
@pytest.mark.parametrize("seed", [5, 6])
def test_plan_upload_through_30_percent_loss_completes_or_fails_cleanly(nsb_sim, seed):
    """30 % loss each way, 200 ms delay, duplicates and reordering: what the vehicle stores afterwards is
    either the new list (the station was told ACCEPTED, or its final ACK was lost) or the previous one."""
    before, wanted = plan_lists(0, SMALL), plan_lists(1, SMALL)
    clean = Station(nsb_sim.port, system_id=250)
    try:
        for kind in (0, 1, 2):
            assert upload_through(nsb_sim.port, Impairment(), 0, before, kinds=(kind,)) == {kind: "accepted"}
        radio = Impairment(drop=0.3, duplicate=0.1, reorder=0.1, delay_s=0.2, jitter_s=0.05)
        results = upload_through(nsb_sim.port, radio, seed, wanted)
        for kind in (0, 1, 2):
            what = outcome(results[kind], download_items(clean, kind), wanted[kind], before[kind])
            assert not what.startswith(("BROKEN", "ACCEPTED BUT")), (kind, what)
    finally:
        clean.close()
