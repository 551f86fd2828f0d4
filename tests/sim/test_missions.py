"""Sans-I/O tests of the mission server (fake time) and the .plan reader."""

from __future__ import annotations

import json
import math
from typing import Any

import pytest

from mavlink_sim.codec import MissionItem, mavlink, mission_item_from_message
from mavlink_sim.missions import FENCE, MISSION, RALLY, MissionConfig, MissionServer, PlanError
from mavlink_sim.plan import PlanFileError, read_plan
from tests.sim.helpers import PLAN, SCENARIOS, from_peer

M = mavlink
GCS = (255, 190)
OTHER = (245, 190)


def home() -> MissionItem:
    return MissionItem(0, 0, 16, 0, 1, 0, 0, 0, 0, 340727000, -1182606000, 0.0, 0)


def wp(seq: int, lat: float = 34.0727, lon: float = -118.2606, mission_type: int = 0, **kw: float) -> MissionItem:
    fields: dict[str, float] = {
        "frame": 3,
        "command": 16,
        "current": 0,
        "autocontinue": 1,
        "param1": 0.0,
        "param2": 1.5,
        "param3": 0.0,
        "param4": math.nan,
        "x": round(lat * 1e7),
        "y": round(lon * 1e7),
        "z": 0.0,
    }
    fields.update(kw)
    return MissionItem(seq=seq, mission_type=mission_type, **fields)  # type: ignore[arg-type]


def item_msg(item: MissionItem):
    return M.MAVLink_mission_item_int_message(
        1,
        1,
        item.seq,
        item.frame,
        item.command,
        item.current,
        item.autocontinue,
        item.param1,
        item.param2,
        item.param3,
        item.param4,
        item.x,
        item.y,
        item.z,
        item.mission_type,
    )


class Link:
    """Feeds a server as one ground station, time under test control."""

    def __init__(self, server: MissionServer, peer=GCS) -> None:
        self.server, self.peer, self.t = server, peer, 0.0

    def send(self, message):
        return self.server.handle(from_peer(message, *self.peer), self.t)


def requested(replies) -> list[int]:
    return [m.seq for m in replies if m.get_type() == "MISSION_REQUEST_INT"]


def acks(replies) -> list[int]:
    return [m.type for m in replies if m.get_type() == "MISSION_ACK"]


def server(**kw) -> MissionServer:
    return MissionServer(MissionConfig(**kw), home)


def upload(link: Link, items, mission_type: int = 0) -> list[Any]:
    replies = link.send(M.MAVLink_mission_count_message(1, 1, len(items), mission_type))
    out = list(replies)
    while requested(replies):
        (seq,) = requested(replies)
        replies = link.send(item_msg(items[seq]))
        out += replies
    return out


def test_upload_download_roundtrip_and_plan_id():
    srv = server()
    link = Link(srv)
    items = [home(), wp(1), wp(2, lat=34.0728)]
    out = upload(link, items)
    assert acks(out) == [M.MAV_MISSION_ACCEPTED]
    assert all(m.target_system == 255 and m.target_component == 190 for m in out)
    assert [i.seq for i in srv.items(MISSION)] == [0, 1, 2]
    assert srv.total == 2
    assert srv.plan_id(MISSION) != 0
    (count,) = link.send(M.MAVLink_mission_request_list_message(1, 1, 0))
    assert count.count == 3
    for seq in (2, 0, 1, 1):  # any order, any number of times
        (item,) = link.send(M.MAVLink_mission_request_int_message(1, 1, seq, 0))
        assert (item.seq, item.x) == (seq, items[seq].x)
    (nak,) = link.send(M.MAVLink_mission_request_int_message(1, 1, 3, 0))
    assert nak.type == M.MAV_MISSION_INVALID_SEQUENCE
    first_id = srv.plan_id(MISSION)
    upload(link, [home(), wp(1, lat=34.0730)])
    assert srv.plan_id(MISSION) not in (0, first_id)


def test_empty_ardupilot_mission_downloads_home_and_clear():
    srv = server()
    link = Link(srv)
    (count,) = link.send(M.MAVLink_mission_request_list_message(1, 1, 0))
    assert count.count == 1
    (item,) = link.send(M.MAVLink_mission_request_int_message(1, 1, 0, 0))
    assert item.command == 16
    assert item.x == home().x
    (count,) = link.send(M.MAVLink_mission_request_list_message(1, 1, FENCE))
    assert count.count == 0
    assert count.mission_type == FENCE
    upload(link, [home(), wp(1)])
    assert srv.has_mission
    (ack,) = link.send(M.MAVLink_mission_clear_all_message(1, 1, 0))
    assert ack.type == M.MAV_MISSION_ACCEPTED
    assert not srv.has_mission


def test_dropped_item_is_re_requested_after_a_second_and_upload_completes():
    """MissionItemProtocol::update: the awaited item is asked for again once no request left for 1 s."""
    srv = server()
    link = Link(srv)
    items = [home(), wp(1), wp(2)]
    assert requested(link.send(M.MAVLink_mission_count_message(1, 1, 3, 0))) == [0]
    assert requested(link.send(item_msg(items[0]))) == [1]
    # item 1 is lost on the way; nothing before the re-request interval
    link.t = 0.9
    assert srv.tick(link.t) == []
    link.t = 1.05
    assert requested(srv.tick(link.t)) == [1]
    link.t = 1.5
    assert srv.tick(link.t) == []
    assert requested(link.send(item_msg(items[1]))) == [2]
    assert acks(link.send(item_msg(items[2]))) == [M.MAV_MISSION_ACCEPTED]


def test_duplicate_or_out_of_order_item_is_answered_invalid_sequence_and_the_upload_goes_on():
    """MissionItemProtocol::handle_mission_item: seq != request_i -> MISSION_ACK(INVALID_SEQUENCE), no change."""
    srv = server()
    link = Link(srv)
    items = [home(), wp(1), wp(2)]
    link.send(M.MAVLink_mission_count_message(1, 1, 3, 0))
    link.send(item_msg(items[0]))
    replies = link.send(item_msg(items[0]))  # the ground station answered a duplicated request twice
    assert acks(replies) == [M.MAV_MISSION_INVALID_SEQUENCE]
    assert requested(replies) == []
    assert acks(link.send(item_msg(items[2]))) == [M.MAV_MISSION_INVALID_SEQUENCE]
    assert requested(link.send(item_msg(items[1]))) == [2]
    assert acks(link.send(item_msg(items[2]))) == [M.MAV_MISSION_ACCEPTED]
    assert len(srv.items(MISSION)) == 3


def test_item_after_the_transfer_is_an_error_and_downloads_wait_for_an_upload():
    """GCS_Common.cpp handle_mission_item: not receiving -> MISSION_ACK(ERROR) (a repeated last item whose
    final ACK was lost learns nothing more); handle_mission_request_list / _int while receiving -> DENIED;
    handle_mission_clear_all while receiving -> ERROR."""
    srv = server()
    link = Link(srv)
    items = [home(), wp(1)]
    upload(link, items)
    link.t = 1.0
    assert acks(link.send(item_msg(items[1]))) == [M.MAV_MISSION_ERROR]
    link.send(M.MAVLink_mission_count_message(1, 1, 2, 0))
    assert acks(link.send(M.MAVLink_mission_request_list_message(1, 1, 0))) == [M.MAV_MISSION_DENIED]
    assert acks(link.send(M.MAVLink_mission_request_int_message(1, 1, 0, 0))) == [M.MAV_MISSION_DENIED]
    assert [m.get_type() for m in link.send(M.MAVLink_mission_request_list_message(1, 1, FENCE))] == ["MISSION_COUNT"]
    assert acks(link.send(M.MAVLink_mission_clear_all_message(1, 1, 0))) == [M.MAV_MISSION_ERROR]


def test_upload_times_out_after_8_s_without_an_item_and_keeps_old_plan():
    """MissionItemProtocol::update: re-requests every second, OPERATION_CANCELLED after upload_timeout_ms."""
    srv = server()
    link = Link(srv)
    upload(link, [home(), wp(1)])
    before = srv.items(MISSION)
    link.send(M.MAVLink_mission_count_message(1, 1, 3, 0))
    replies = []
    for k in range(1, 100):
        link.t = 0.1 * k
        replies += srv.tick(link.t)
    assert requested(replies) == [0] * 7
    assert acks(replies) == [M.MAV_MISSION_OPERATION_CANCELLED]
    assert srv.items(MISSION) == before
    assert srv.texts
    assert "timed out" in srv.texts[-1][1]


@pytest.mark.parametrize(
    ("bad", "result"),
    [
        (wp(1, frame=10), M.MAV_MISSION_UNSUPPORTED_FRAME),
        (wp(1, command=22), M.MAV_MISSION_UNSUPPORTED),
        (wp(1, x=950_000_000), M.MAV_MISSION_INVALID_PARAM5_X),
        (wp(1, y=1_900_000_000), M.MAV_MISSION_INVALID_PARAM6_Y),
        (wp(1, z=math.nan), M.MAV_MISSION_INVALID_PARAM7),
        (wp(1, param2=-1.0), M.MAV_MISSION_INVALID_PARAM2),
        (wp(1, command=178, frame=2, param1=2.0, x=0, y=0), M.MAV_MISSION_INVALID_PARAM1),
    ],
)
def test_invalid_item_ends_upload_with_code_and_old_plan_stays(bad, result):
    srv = server()
    link = Link(srv)
    upload(link, [home(), wp(1)])
    before = srv.items(MISSION)
    out = upload(link, [home(), bad, wp(2)])
    assert acks(out) == [result]
    assert srv.items(MISSION) == before
    assert srv.texts
    assert "rejected" in srv.texts[-1][1]


def test_fence_polygon_validation_and_rally():
    srv = server()
    link = Link(srv)

    def vertex(seq, n=4, cmd=5001):
        return wp(seq, mission_type=FENCE, frame=0, command=cmd, param1=float(n), param2=0.0, param4=0.0)

    circle = wp(4, mission_type=FENCE, frame=0, command=5004, param1=14.0, param2=0.0, param4=0.0)
    good = [vertex(0), vertex(1), vertex(2), vertex(3), circle]
    assert acks(upload(link, good, FENCE)) == [M.MAV_MISSION_ACCEPTED]
    assert len(srv.items(FENCE)) == 5
    assert srv.items(MISSION) == ()
    assert acks(upload(link, [vertex(0), vertex(1), vertex(2)], FENCE)) == [M.MAV_MISSION_INVALID_PARAM1]
    assert acks(upload(link, [vertex(0, n=2), vertex(1, n=2)], FENCE)) == [M.MAV_MISSION_INVALID_PARAM1]
    assert acks(upload(link, [vertex(0), vertex(1, cmd=5002)], FENCE)) == [M.MAV_MISSION_INVALID_PARAM1]
    assert acks(upload(link, [wp(0, mission_type=FENCE)], FENCE)) == [M.MAV_MISSION_UNSUPPORTED]
    assert len(srv.items(FENCE)) == 5
    rally = [wp(0, mission_type=RALLY, command=5100, param2=0.0)]
    assert acks(upload(link, rally, RALLY)) == [M.MAV_MISSION_ACCEPTED]
    assert acks(upload(link, [wp(0, mission_type=RALLY, command=5100, z=40000.0)], RALLY)) == [
        M.MAV_MISSION_INVALID_PARAM7
    ]


def test_second_peer_is_denied_while_an_upload_runs_and_count_limits():
    srv = server(max_items=50)
    link, other = Link(srv), Link(srv, OTHER)
    link.send(M.MAVLink_mission_count_message(1, 1, 3, 0))
    assert acks(other.send(M.MAVLink_mission_count_message(1, 1, 2, 0))) == [M.MAV_MISSION_DENIED]
    assert acks(other.send(M.MAVLink_mission_count_message(1, 1, 2, RALLY))) == []  # another type is free
    assert acks(link.send(M.MAVLink_mission_count_message(1, 1, 51, FENCE))) == [M.MAV_MISSION_NO_SPACE]
    assert acks(link.send(M.MAVLink_mission_count_message(1, 1, 0, FENCE))) == [M.MAV_MISSION_ACCEPTED]


def test_read_echo_park_plan():
    plan = read_plan(PLAN)
    assert len(plan.mission) == 23
    assert plan.mission[0].frame == 5
    assert [i.seq for i in plan.mission] == list(range(23))
    assert {i.command for i in plan.fence} <= {5001, 5002, 5003, 5004}
    assert len(plan.rally) == 1
    assert plan.rally[0].command == 5100
    srv = server()
    srv.replace(MISSION, plan.mission)
    srv.replace(FENCE, plan.fence)
    srv.replace(RALLY, plan.rally)
    assert srv.total == 22
    assert len(read_plan(PLAN, home_at_zero=False).mission) == 22
    assert len(read_plan(SCENARIOS / "mavlink-example.plan").fence) == 6


def test_plan_errors_name_file_and_field(tmp_path):
    data = json.loads(PLAN.read_text())
    data["mission"]["items"][3]["params"] = [0, 1.5, 0]
    path = tmp_path / "bad.plan"
    path.write_text(json.dumps(data))
    with pytest.raises(PlanFileError, match=r"bad\.plan: mission\.items\[3\]\.params: expected 7 values"):
        read_plan(path)
    data = json.loads(PLAN.read_text())
    del data["geoFence"]
    path.write_text(json.dumps(data))
    with pytest.raises(PlanFileError, match=r"bad\.plan: geoFence: missing"):
        read_plan(path)
    path.write_text("{ not json")
    with pytest.raises(PlanFileError, match=r"bad\.plan: json: line 1"):
        read_plan(path)
    bad_items = [wp(0, frame=10)]
    with pytest.raises(PlanError, match="mission item 0: frame 10 not supported"):
        server().replace(MISSION, bad_items)


@pytest.mark.parametrize("value", [math.inf, -math.inf, math.nan, 3.0e38])
def test_a_legacy_mission_item_with_a_number_that_is_no_coordinate_never_raises(value):
    """Found by the fuzz of the companion (x = inf in a MISSION_ITEM, frame MAV_FRAME_MISSION, routed here)."""
    for frame in (mavlink.MAV_FRAME_MISSION, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT):
        message = mavlink.MAVLink_mission_item_message(1, 1, 0, frame, 16, 0, 1, 0, 0, 0, 0, value, value, 0, 0)
        item = mission_item_from_message(message)
        assert (item.x, item.y) == (0, 0)


def test_ardupilot_mission_and_rally_uploads_are_not_atomic_the_fence_upload_is():
    """ArduPilot: MissionItemProtocol_Waypoints.cpp / _Rally.cpp ``truncate`` cut the stored list to the new
    count at MISSION_COUNT and ``replace_item`` / ``append_item`` store each item as it arrives, so a failed
    upload leaves the items received so far over the old list; the fence (MissionItemProtocol_Fence) is
    swapped in whole at the end."""
    srv = server(stored_as_received=frozenset({MISSION, RALLY}))
    link = Link(srv)
    old = [home(), wp(1), wp(2), wp(3)]
    upload(link, old)
    new = [home(), wp(1, x=111), wp(2, x=222)]
    replies = link.send(M.MAVLink_mission_count_message(1, 1, len(new), 0))
    assert [(it.x, it.y) for it in srv.items(MISSION)] == [(it.x, it.y) for it in old[:3]]  # cut to 3
    replies = link.send(item_msg(new[0]))
    replies = link.send(item_msg(new[1]))
    assert requested(replies) == [2]
    for k in range(1, 100):  # the last item never comes: cancelled after 8 s
        link.t = 0.1 * k
        srv.tick(link.t)
    assert [it.x for it in srv.items(MISSION)] == [new[0].x, 111, old[2].x]
    # the fence is atomic: a failed fence upload keeps the old fence
    fence_items = [wp(i, 34.07 + 0.001 * i, mission_type=FENCE, frame=0, command=5001, param1=3.0) for i in range(3)]
    upload(link, fence_items, FENCE)
    before = srv.items(FENCE)
    assert len(before) == 3
    link.send(M.MAVLink_mission_count_message(1, 1, 3, FENCE))
    link.send(item_msg(fence_items[0]))
    for k in range(100, 300):
        link.t = 0.1 * k
        srv.tick(link.t)
    assert srv.items(FENCE) == before


def test_the_uploaders_mission_ack_ends_its_upload_only_where_the_autopilot_says_so():
    """ArduPilot has no MISSION_ACK handler in MissionItemProtocol (GCS_Common.cpp: "not used"): a station
    that gives up leaves the upload open until the 8 s time-out, so another peer is still DENIED; PX4 ends
    it on OPERATION_CANCELLED in the GETLIST state (mavlink_mission.cpp handle_mission_ack)."""
    cancel = M.MAVLink_mission_ack_message(1, 1, mavlink.MAV_MISSION_OPERATION_CANCELLED, 0)
    ardupilot = server(stored_as_received=frozenset({MISSION, RALLY}))
    link, other = Link(ardupilot), Link(ardupilot, OTHER)
    link.send(M.MAVLink_mission_count_message(1, 1, 3, 0))
    assert link.send(cancel) == []
    assert acks(other.send(M.MAVLink_mission_count_message(1, 1, 2, 0))) == [mavlink.MAV_MISSION_DENIED]
    assert requested(link.send(item_msg(home()))) == [1]  # still receiving from the first station
    link.t = 9.0
    assert acks(ardupilot.tick(link.t)) == [mavlink.MAV_MISSION_OPERATION_CANCELLED]
    px4 = server(home_at_zero=False, ack_cancels=frozenset({mavlink.MAV_MISSION_OPERATION_CANCELLED}))
    link, other = Link(px4), Link(px4, OTHER)
    link.send(M.MAVLink_mission_count_message(1, 1, 3, 0))
    link.send(cancel)
    assert requested(other.send(M.MAVLink_mission_count_message(1, 1, 2, 0))) == [0]
