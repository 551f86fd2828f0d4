"""The mission upload relay and the round-trip estimate (companion/mission_relay.py), without I/O.

Frames are packed by pymavlink as a ground station (255/190) and as ArduPilot (1/1) would send them;
what the relay answers is checked byte for byte against the FC's own frames: it repeats the FC's
request and the FC's final ACK, and never makes up one of its own. The FC side follows ArduPilot's
MissionItemProtocol.cpp (INVALID_SEQUENCE for an unexpected seq while receiving, ERROR after).
"""

from __future__ import annotations

import math
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion import codec
from companion.mission_relay import ARDUPILOT_RETRY_S, FailedUpload, MissionRelay, RoundTrip

_GCS, _FC = mavlink.MAVLink(None, 255, 190), mavlink.MAVLink(None, 1, 1)


def _frame(sender: Any, message: Any) -> codec.Frame:
    data = message.pack(sender)
    sender.seq = (sender.seq + 1) % 256
    (frame,) = codec.Decoder(datagrams=True).feed(data)
    return frame


def _item(seq: int, mission_type: int = 0) -> Any:
    return mavlink.MAVLink_mission_item_int_message(1, 1, seq, 0, 16, 0, 1, 0, 0, 0, 0, 10 + seq, 20, 0, mission_type)


def _request(seq: int, mission_type: int = 0) -> codec.Frame:
    return _frame(_FC, mavlink.MAVLink_mission_request_int_message(255, 190, seq, mission_type))


def _ack(result: int, mission_type: int = 0) -> codec.Frame:
    return _frame(_FC, mavlink.MAVLink_mission_ack_message(255, 190, result, mission_type))


def _station(relay: MissionRelay, frame: codec.Frame, now: float) -> Any:
    return relay.from_station("gcs0", frame, frame.message, now)


def _fc(relay: MissionRelay, frame: codec.Frame, now: float) -> Any:
    return relay.from_fc(frame, frame.message, now)


def _started(relay: MissionRelay, count: int = 2) -> codec.Frame:
    return _started_at(relay, 0.0, count)


def _started_at(relay: MissionRelay, t: float, count: int = 2) -> codec.Frame:
    count_frame = _frame(_GCS, mavlink.MAVLink_mission_count_message(1, 1, count, 0))
    assert _station(relay, count_frame, t).forward
    request = _request(0)
    verdict = _fc(relay, request, t + 0.01)
    assert verdict.forward
    assert verdict.send == []
    return request


def test_round_trip_follows_samples_within_bounds():
    trip = RoundTrip(1.0, 0.25, 1.0)
    assert trip.timeout_s == 1.0  # no sample yet
    for _ in range(20):
        trip.sample(0.4)
    assert 0.4 < trip.timeout_s < 0.5  # SRTT + max(G, 4 RTTVAR) once the variation has settled
    for bad in (math.nan, math.inf, -1.0):
        trip.sample(bad)
    assert trip.samples == 20
    fast = RoundTrip(1.0, 0.25, 1.0)
    fast.sample(0.001)
    for _ in range(20):
        fast.sample(0.001)
    assert fast.timeout_s == 0.25  # the floor (COMP_MIS_RTX)
    slow = RoundTrip(1.0, 0.25, 1.0)
    slow.sample(5.0)
    assert slow.timeout_s == 1.0  # never slower than the FC's own re-request


def test_the_fcs_own_request_goes_again_at_the_round_trip_then_not_twice():
    relay = MissionRelay(floor_s=0.25)
    request = _started(relay)
    assert relay.tick(0.5) == []
    assert relay.tick(ARDUPILOT_RETRY_S + 0.02) == [("gcs0", request.raw)]  # the FC's frame, byte for byte
    # the FC's own re-request moments later is not sent a second time
    assert not _fc(relay, _request(0), ARDUPILOT_RETRY_S + 0.05).forward
    assert relay.counts.rerequests == 1


def test_round_trip_learns_from_requests_answered_once():
    relay = MissionRelay(floor_s=0.25)
    _started(relay, count=3)
    assert _station(relay, _frame(_GCS, _item(0)), 0.41).forward
    trip = relay.round_trip("gcs0")
    assert trip.samples == 1
    assert trip.srtt_s == pytest.approx(0.40, abs=1e-9)  # request at 0.01, item at 0.41
    # a request that went twice gives no sample (Karn's rule)
    assert _fc(relay, _request(1), 0.42).forward
    assert relay.tick(0.42 + trip.timeout_s + 0.01) != []
    assert _station(relay, _frame(_GCS, _item(1)), 2.0).forward
    assert trip.samples == 1


def test_duplicates_and_out_of_sequence_items_do_not_reach_the_fc():
    relay = MissionRelay()
    _started(relay, count=3)
    item0 = _frame(_GCS, _item(0))
    assert _station(relay, item0, 0.4).forward
    assert not _station(relay, item0, 0.45).forward  # the radio delivered it twice
    assert _fc(relay, _request(1), 0.41).forward
    assert not _station(relay, _frame(_GCS, _item(0)), 0.5).forward  # a resend of an item already in
    assert not _station(relay, _frame(_GCS, _item(2)), 0.5).forward  # ahead of the one asked for
    assert relay.counts.duplicates_dropped == 1
    assert relay.counts.out_of_sequence_dropped == 2
    # ArduPilot's INVALID_SEQUENCE while its transfer goes on is not passed on (MAVSDK would abort)
    assert not _fc(relay, _ack(mavlink.MAV_MISSION_INVALID_SEQUENCE), 0.52).forward
    assert relay.busy


def test_the_fcs_final_ack_answers_a_repeated_last_item_and_the_station_is_prompted():
    relay = MissionRelay(floor_s=0.25)
    first_request = _started(relay, count=2)
    assert relay.tick(1.02) == [("gcs0", first_request.raw)]  # item 0 lost on the radio: asked again
    assert _station(relay, _frame(_GCS, _item(0)), 1.1).forward
    last_request = _request(1)
    assert _fc(relay, last_request, 1.11).forward
    assert _station(relay, _frame(_GCS, _item(1)), 1.5).forward
    ack = _ack(mavlink.MAV_MISSION_ACCEPTED)
    verdict = _fc(relay, ack, 1.51)
    assert verdict.forward
    assert verdict.send == []  # COMP_MIS_ACKS 1: the ACK once
    assert not relay.busy
    # no sign of the station: the FC's last request again (byte for byte), so it repeats its last item
    assert relay.tick(1.55) == []
    assert relay.tick(2.6) == [("gcs0", last_request.raw)]
    repeat = _station(relay, _frame(_GCS, _item(1)), 3.0)
    assert not repeat.forward  # the FC would answer ERROR: it is no longer receiving
    assert repeat.send == [("gcs0", ack.raw)]
    # a new upload (any other frame of the station's) stops the prompting
    assert _station(relay, _frame(_GCS, mavlink.MAVLink_mission_count_message(1, 1, 1, 1)), 3.1).forward
    assert relay.tick(10.0) == []
    assert relay.counts.acks_replayed == 1
    assert relay.counts.probes == 1


def test_a_station_on_a_clean_link_is_never_prompted():
    """Nothing of any upload on the link went missing: the final ACK will arrive, and a prompt after it could reach
    a station already uploading its next list (MAVSDK reads any mission request as its current list's: type-blind).
    Once an upload on the link lost something, later ones are prompted too (a short list may lose only its ACK)."""
    relay = MissionRelay(floor_s=0.25)
    _started(relay, count=2)
    assert _station(relay, _frame(_GCS, _item(0)), 0.1).forward
    assert _fc(relay, _request(1), 0.11).forward
    assert _station(relay, _frame(_GCS, _item(1)), 0.2).forward
    assert _fc(relay, _ack(mavlink.MAV_MISSION_ACCEPTED), 0.21).forward
    assert relay.tick(1.0) == []
    assert relay.tick(5.0) == []
    assert relay.counts.probes == 0
    # a lossy upload on the same link: from then on, a clean one is prompted as well
    relay.tick(40.0)  # the first upload's ACK is forgotten
    first = _started_at(relay, 50.0)
    assert relay.tick(51.02) == [("gcs0", first.raw)]  # lost: asked again
    assert _station(relay, _frame(_GCS, _item(0)), 51.1).forward
    assert _fc(relay, _request(1), 51.11).forward
    assert _station(relay, _frame(_GCS, _item(1)), 51.2).forward
    assert _fc(relay, _ack(mavlink.MAV_MISSION_ACCEPTED), 51.21).forward
    relay.tick(80.0)
    _started_at(relay, 90.0)
    assert _station(relay, _frame(_GCS, _item(0)), 90.1).forward
    assert _fc(relay, _request(1), 90.11).forward
    assert _station(relay, _frame(_GCS, _item(1)), 90.2).forward
    assert _fc(relay, _ack(mavlink.MAV_MISSION_ACCEPTED), 90.21).forward
    assert relay.tick(91.5) != []  # prompted


@pytest.mark.parametrize("result", [mavlink.MAV_MISSION_INVALID_PARAM1, mavlink.MAV_MISSION_OPERATION_CANCELLED])
def test_an_error_ack_ends_the_upload_and_is_not_replayed(result):
    relay = MissionRelay()
    _started(relay, count=1)
    assert _fc(relay, _ack(result), 0.5).forward
    assert not relay.busy
    assert _station(relay, _frame(_GCS, _item(0)), 0.6).forward  # the FC answers it (ERROR), not us
    assert relay.tick(5.0) == []


def test_an_upload_the_relay_did_not_see_start_is_left_alone():
    relay = MissionRelay()
    assert _fc(relay, _request(0), 0.0).forward
    assert _station(relay, _frame(_GCS, _item(3)), 0.1).forward
    assert _fc(relay, _ack(mavlink.MAV_MISSION_ERROR), 0.2).forward
    assert relay.tick(100.0) == []


def test_an_upload_that_began_and_ended_without_success_is_reported_once():
    """The FC's final error ACK (OPERATION_CANCELLED after ArduPilot's 8 s upload_timeout_ms) or silence past the
    forget time: :attr:`MissionRelay.failed`. A station's own MISSION_ACK does not end it (ArduPilot goes on)."""
    relay = MissionRelay()
    _started(relay)
    cancel = _frame(_GCS, mavlink.MAVLink_mission_ack_message(1, 1, mavlink.MAV_MISSION_OPERATION_CANCELLED, 0))
    assert _station(relay, cancel, 0.5).forward
    assert relay.uploading(0)
    assert relay.tick(3.0) == []  # no re-request for a station that gave up
    assert relay.failed == []
    assert _fc(relay, _ack(mavlink.MAV_MISSION_OPERATION_CANCELLED), 8.1).forward
    assert relay.failed == [FailedUpload(0, "the FC answered MISSION_ACK 15", 2, 0)]
    assert not relay.uploading(0)
    silent = MissionRelay()
    _started(silent)
    silent.tick(20.0)
    assert silent.failed == [FailedUpload(0, "no answer for 10 s", 2, 0)]
    refused = MissionRelay()  # refused at the count (DENIED, NO_SPACE): the FC's list was not touched
    count = _frame(_GCS, mavlink.MAVLink_mission_count_message(1, 1, 2, 0))
    _station(refused, count, 0.0)
    _fc(refused, _ack(mavlink.MAV_MISSION_DENIED), 0.01)
    assert refused.failed == []
