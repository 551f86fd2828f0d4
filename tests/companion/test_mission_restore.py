"""A failed plan upload leaves the previous plan on the FC (companion/mission_restore.py), in memory.

The companion core and the simulator's autopilot under one test clock (:class:`tests.companion.pairing.Pair`).
The simulator stores an ArduPilot mission or rally upload item by item as it arrives, cut to the new count at
MISSION_COUNT (libraries/GCS_MAVLink/MissionItemProtocol.cpp ``handle_mission_count`` -> ``truncate``,
``handle_mission_item`` -> ``replace_item`` / ``append_item``), cancels an upload silent for 8 s with
MISSION_ACK(OPERATION_CANCELLED) (MissionItemProtocol::update, ``upload_timeout_ms``), ignores the
uploader's own MISSION_ACK (MissionItemProtocol has no handler for it) and denies a second peer's upload
and every download of that type meanwhile. PX4 writes into the inactive dataman slot and switches on the
last item (src/modules/mavlink/mavlink_mission.cpp ``handle_mission_count``: ``_transfer_dataman_id``):
atomic, nothing to restore.
"""

from __future__ import annotations

import dataclasses
import math
import struct
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion.core import Drive
from companion.messages import MissionItem
from companion.mission_restore import left_over
from mavlink_sim.codec import mission_item_from_message
from mavlink_sim.missions import MISSION
from tests.companion.pairing import AUTO, Pair

_COMPANION = 191


def _reached(pair: Pair) -> list[str]:
    return [t for t in pair.texts() if "reached (seq" in t]


def _state(pair: Pair) -> Drive:
    return pair.core.state


def _new_mission(pair: Pair, count: int = 6) -> list[Any]:
    return [pair.item(0, 16, 0.0, 0.0)] + [pair.item(k, 16, 8.0 * k, -6.0 * k) for k in range(1, count)]


def _partial_upload(pair: Pair, items: list[Any], sent: int, mission_type: int = MISSION) -> None:
    """A station's upload that sends ``sent`` of ``items`` and then goes silent (the radio went away)."""
    mark = len(pair.gcs_received)
    pair.gcs_send(mavlink.MAVLink_mission_count_message(1, 1, len(items), mission_type))
    done = 0
    for _ in range(200):
        fresh = pair.gcs_received[mark:]
        mark = len(pair.gcs_received)
        for m in fresh:
            asked = m.get_type() in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and m.mission_type == mission_type
            if asked and m.seq == done and done < sent:
                item = items[m.seq]
                item.target_system, item.target_component, item.seq = 1, 1, m.seq
                pair.gcs_send(item)
                done += 1
        if done >= sent:
            return
        pair.run(0.05)
    raise AssertionError(pair.texts())


def _from_companion(pair: Pair, name: str) -> list[Any]:
    return [m for m in pair.of_type(name) if m.get_srcComponent() == _COMPANION]


def _fields(items: Any) -> list[bytes]:
    """Each item's fields packed as MAVLink carries them (NaN compares by its bits)."""
    return [
        struct.pack(
            "<HBHBBffffiif", i.seq, i.frame, i.command, i.current, i.autocontinue,
            i.param1, i.param2, i.param3, i.param4, i.x, i.y, i.z,
        )
        for i in items
    ]  # fmt: skip


def _restored(pair: Pair) -> list[str]:
    return [t for t in pair.texts() if "restored" in t]


def test_cancelled_upload_restores_the_previous_mission_and_keeps_progress():
    """The FC cancels a half-done upload after 8 s: the companion uploads its copy back; identity and progress stay."""
    pair = Pair()
    pair.start(AUTO)
    assert pair.run(300.0, until=lambda: len(_reached(pair)) >= 1)
    before = _fields(pair.autopilot.missions.items(MISSION))
    mission = pair.core.controller.mission
    assert mission is not None
    identity, targets_id = mission.mission_id, pair.core.controller.targets_id
    visited = set(pair.core.controller.memory.visited)
    assert visited
    _partial_upload(pair, _new_mission(pair), sent=3)
    # ArduPilot wrote the three items over the old ones, cut to the new count
    assert _fields(pair.autopilot.missions.items(MISSION)) != before
    assert pair.run(12.0, until=lambda: bool(_restored(pair))), pair.texts()
    assert _restored(pair) == [f"Mission upload failed: previous mission restored ({len(before)} items)"]
    assert _fields(pair.autopilot.missions.items(MISSION)) == before  # every field, as downloaded
    # the re-sync: the same lists, the same identity, the visited targets kept, still driving
    assert pair.run(5.0, until=lambda: not pair.core.sync_needed and pair.core.download is None)
    mission = pair.core.controller.mission
    assert mission is not None
    assert mission.mission_id == identity
    assert pair.core.controller.targets_id == targets_id
    assert set(pair.core.controller.memory.visited) >= visited
    assert _state(pair) is Drive.DRIVING
    assert pair.core.restore.counts.restored == 1
    assert pair.core.restore.counts.failed == 0
    assert not pair.core.restore.partial
    assert "Mission upload timed out at item 3" in pair.texts()


def test_partial_list_mid_upload_is_never_synced():
    """A sync while a station's upload runs: ArduPilot denies the download (handle_mission_request_list while
    ``receiving``); the companion keeps its previous plan and does not drive from the partial list."""
    pair = Pair()
    pair.start(AUTO)
    assert pair.run(5.0, until=lambda: _state(pair) is Drive.DRIVING)
    mission = pair.core.controller.mission
    assert mission is not None
    _partial_upload(pair, _new_mission(pair), sent=2)
    pair.core.sync_needed = True  # e.g. the FC link came back: a sync now reads the FC mid-upload
    assert pair.run(5.0, until=lambda: any("Mission sync failed" in t for t in pair.texts())), pair.texts()
    assert any("refused with MISSION_ACK 14" in t for t in pair.texts())  # MAV_MISSION_DENIED
    assert pair.core.controller.mission is mission
    assert _state(pair) is Drive.DRIVING
    # after the FC's cancel the previous mission is put back and the retried sync finds it
    before_identity = mission.mission_id
    assert pair.run(15.0, until=lambda: bool(_restored(pair)))
    assert pair.run(6.0, until=lambda: not pair.core.sync_needed and pair.core.download is None)
    assert not any("holds a partial" in t for t in pair.texts())
    current = pair.core.controller.mission
    assert current is not None
    assert current.mission_id == before_identity


def test_station_upload_during_restore_takes_priority():
    """A station's new MISSION_COUNT while the restore runs: the restore ends (count 0, then the station's
    count on the same link, so ArduPilot lets the station in) and the station's plan is stored."""
    pair = Pair()
    pair.start(AUTO)
    previous = len(pair.autopilot.missions.items(MISSION))
    _partial_upload(pair, _new_mission(pair), sent=2)

    def stall(m: Any) -> bool:  # the FC's requests to the companion are lost: the restore hangs mid-way
        return bool(m.get_type() in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and m.target_component == _COMPANION)

    pair.drop_fc = stall
    assert pair.run(12.0, until=lambda: pair.core.restore.upload is not None)
    pair.drop_fc = lambda m: False
    fresh = _new_mission(pair, 4)
    assert pair.upload(MISSION, fresh) == mavlink.MAV_MISSION_ACCEPTED
    assert "Mission restore dropped: a ground station is uploading" in pair.texts()
    assert pair.core.restore.upload is None
    assert pair.core.restore.counts.dropped == 1
    assert pair.core.restore.counts.restored == 0
    stored = pair.autopilot.missions.items(MISSION)
    assert [(i.x, i.y) for i in stored] == [(i.x, i.y) for i in fresh]
    counts = _from_companion(pair, "MISSION_COUNT")
    assert [c.count for c in counts] == [previous, 0]
    assert pair.run(5.0, until=lambda: any("Mission: 3 targets" in t for t in pair.texts()[-5:]))
    assert not _restored(pair)


def test_no_previous_list_says_so_and_never_drives_the_partial_one():
    """Nothing synced yet (the downloads fail): the failed upload is reported, nothing is restored, and the
    partial list the FC holds is never adopted."""
    pair = Pair()

    def no_count(m: Any) -> bool:  # the FC's MISSION_COUNT to the companion is lost: no download succeeds
        return bool(m.get_type() == "MISSION_COUNT" and m.target_component == _COMPANION)

    pair.drop_fc = no_count
    assert pair.run(5.0, until=lambda: pair.core.fc_ok)
    _partial_upload(pair, _new_mission(pair), sent=3)
    assert pair.run(12.0, until=lambda: any("no previous mission" in t for t in pair.texts()))
    assert "Mission upload failed: no previous mission to restore" in pair.texts()
    assert pair.core.restore.counts.unknown == 1
    assert not _from_companion(pair, "MISSION_COUNT")
    assert pair.core.restore.partial == {MISSION}
    pair.drop_fc = lambda m: False
    assert pair.run(6.0, until=lambda: any("FC holds a partial mission" in t for t in pair.texts()))
    assert pair.core.controller.mission is None
    assert _state(pair) is Drive.IDLE


def test_px4_upload_is_atomic_and_nothing_is_restored():
    """PX4 keeps the previous list until the last item (the alternate dataman slot): no restore upload."""
    pair = Pair(px4=True)
    assert pair.run(10.0, until=lambda: pair.core.controller.mission is not None)
    before = _fields(pair.autopilot.missions.items(MISSION))
    items = [pair.item(k, 16, 8.0 * k, -6.0 * k) for k in range(5)]
    _partial_upload(pair, items, sent=2)
    assert _fields(pair.autopilot.missions.items(MISSION)) == before
    assert pair.run(12.0, until=lambda: "Mission upload timed out at item 2" in pair.texts())
    pair.run(3.0)
    assert _fields(pair.autopilot.missions.items(MISSION)) == before
    assert not _from_companion(pair, "MISSION_COUNT")
    assert not _restored(pair)
    assert not pair.core.restore.partial
    assert pair.core.restore.counts.unknown == pair.core.restore.counts.restored == 0


def test_restore_off_reports_and_keeps_the_previous_plan():
    """COMP_MIS_RST 0: the FC keeps the partial list, the operator is told, the companion drives its previous plan."""
    pair = Pair(params={"COMP_MIS_RST": 0})
    pair.start(AUTO)
    mission = pair.core.controller.mission
    assert mission is not None
    before = _fields(pair.autopilot.missions.items(MISSION))
    _partial_upload(pair, _new_mission(pair), sent=3)
    assert pair.run(12.0, until=lambda: any("not restored" in t for t in pair.texts()))
    assert pair.core.restore.counts.off == 1
    assert _fields(pair.autopilot.missions.items(MISSION)) != before
    assert not _from_companion(pair, "MISSION_COUNT")
    # a fence upload that succeeds makes the companion download again: the partial mission is refused
    fence = [pair.item(0, 5004, 10.0, 25.0, p1=5.0, mission_type=1)]
    assert pair.upload(1, fence) == mavlink.MAV_MISSION_ACCEPTED
    assert pair.run(5.0, until=lambda: any("FC holds a partial mission" in t for t in pair.texts()))
    assert pair.core.controller.mission is mission
    assert _state(pair) is Drive.DRIVING


def _to_companion(m: Any, name: str) -> bool:
    return bool(m.get_type() == name and m.target_component == _COMPANION)


def test_restore_survives_lost_requests_and_fails_cleanly_when_the_fc_never_answers():
    """The restore re-sends on the FC link's round trip (MissionUpload: the count again while no request came);
    when the FC never asks, it gives up after 5 sends, says so, and the partial list is never adopted."""
    pair = Pair()
    pair.start(AUTO)
    assert pair.run(5.0, until=lambda: _state(pair) is Drive.DRIVING)
    before = _fields(pair.autopilot.missions.items(MISSION))
    lost = [2]

    def lose_two(m: Any) -> bool:  # the FC's first two item requests to the companion are lost
        if _to_companion(m, "MISSION_REQUEST_INT") and lost[0] > 0:
            lost[0] -= 1
            return True
        return False

    pair.drop_fc = lose_two
    _partial_upload(pair, _new_mission(pair), sent=3)
    assert pair.run(15.0, until=lambda: bool(_restored(pair))), pair.texts()
    assert _fields(pair.autopilot.missions.items(MISSION)) == before
    sends = len(_from_companion(pair, "MISSION_COUNT")) + len(_from_companion(pair, "MISSION_ITEM_INT"))
    assert sends > 1 + len(before)  # the count or an item went again
    # now the FC's requests to the companion never arrive: the restore fails after its retries
    mission = pair.core.controller.mission
    pair.drop_fc = lambda m: _to_companion(m, "MISSION_REQUEST_INT") or _to_companion(m, "MISSION_REQUEST")
    _partial_upload(pair, _new_mission(pair), sent=3)
    assert pair.run(30.0, until=lambda: any("restore failed" in t for t in pair.texts())), pair.texts()
    assert pair.core.restore.counts.failed == 1
    assert pair.core.restore.partial == {MISSION}
    pair.drop_fc = lambda m: False
    pair.core.sync_needed = True  # whatever makes it download again: the partial list is refused
    assert pair.run(5.0, until=lambda: any("FC holds a partial mission" in t for t in pair.texts()))
    assert pair.core.controller.mission is mission


def test_left_over_is_what_a_failed_ardupilot_upload_leaves_of_the_copy():
    """MissionItemProtocol::handle_mission_count truncates (only ever shorter), handle_mission_item writes items
    0 .. stored-1 over the list or appends them: the rest must still be the copy's."""
    copy = [MissionItem(k, 3, 16, 0.0, 1.5, 0.0, math.nan, 100 + k, 200, 0.0, 0) for k in range(5)]
    new = [dataclasses.replace(it, x=900 + it.seq) for it in copy]
    assert left_over([*new[:2], *copy[2:4]], copy, count=4, stored=2)  # cut to 4, two new items
    assert left_over([*new[:2], *copy[2:]], copy, count=7, stored=2)  # a longer upload: nothing cut yet
    assert left_over([*new, new[0]], copy, count=7, stored=6)  # appended past the copy's end
    assert left_over([dataclasses.replace(copy[0], current=1), *copy[1:]], copy, count=5, stored=0)
    assert not left_over([*new[:2], *copy[2:]], copy, count=4, stored=2)  # not cut: not from this upload
    assert not left_over([*new[:3], *copy[3:4]], copy, count=4, stored=2)  # item 2 is not the copy's
    assert not left_over(copy[:1], copy, count=4, stored=0)  # changed elsewhere


def test_a_list_changed_where_the_companion_could_not_see_is_not_overwritten():
    """Another station on another FC port replaced the mission: the FC's list after the failed upload is not what
    it would leave of the companion's copy, so the copy does not go back."""
    pair = Pair()
    pair.start(AUTO)
    assert pair.run(5.0, until=lambda: _state(pair) is Drive.DRIVING)
    elsewhere = [mission_item_from_message(m) for m in _new_mission(pair, 8)]
    pair.autopilot.missions.replace(MISSION, elsewhere)  # not through the companion: it never hears of it
    _partial_upload(pair, _new_mission(pair, 6), sent=2)
    left = _fields(pair.autopilot.missions.items(MISSION))
    assert pair.run(12.0, until=lambda: any("changed elsewhere" in t for t in pair.texts())), pair.texts()
    assert "Mission upload failed: FC's mission changed elsewhere, not restored" in pair.texts()
    assert _fields(pair.autopilot.missions.items(MISSION)) == left
    assert not _from_companion(pair, "MISSION_COUNT")
    assert pair.core.restore.counts.unknown == 1
