"""The companion's mission-protocol machinery for lossy radios: round-trip time-outs and the upload relay.

The radio is between the ground station and the companion; the flight controller's link is a wire. A
mission upload from a station passes through the companion's router to the FC, which runs the transfer
as ArduPilot does (libraries/GCS_MAVLink/MissionItemProtocol.cpp): it asks for each item with
MISSION_REQUEST(_INT), asks again only every 1 s (``update``: ``wp_recv_timeout_ms`` 1000), answers an
unexpected seq with MISSION_ACK(INVALID_SEQUENCE), an item after the transfer ended with
MISSION_ACK(ERROR) (GCS_Common.cpp ``handle_mission_item``: not ``receiving``), and sends its final
MISSION_ACK exactly once (``transfer_is_complete``). Over a radio losing 30 % each way that is not enough:

* MAVSDK (src/mavsdk/core/mavlink_mission_transfer_client.cpp, ``UploadWorkItem``) fails the upload on
  *any* MISSION_ACK but ACCEPTED, INVALID_SEQUENCE included; it never re-sends an item unprompted, counts
  every repeated request and every 0.5 s time-out against 5 retries per item, and when the final ACK is
  lost it times out although the vehicle stored the plan;
* QGroundControl (src/MissionManager/PlanManager.cc ``_ackTimeout``, ``AckMissionRequest``) fails with
  "vehicle failed to send final ack" after 1.5 s without it, and re-sends nothing either;
* the MAVLink mission protocol (mavlink-devguide en/services/mission.md, "Timeouts and Retries") says a
  message that needs an answer is sent again after its time-out (1500 ms default, 250 ms for items),
  up to 5 times, and an out-of-sequence item is dropped and the expected one re-requested.

:class:`MissionRelay` sits at the radio end, in the companion, and makes the transfer survive it without
saying anything the FC did not say. Every frame it sends is one of the FC's own frames, byte for byte
(a request the FC made and is still waiting on, the final ACK the FC sent); it never acknowledges for
the FC:

* **re-requests at the radio's pace**: while the FC waits for item N, the FC's request for N is sent to
  the station again whenever no item came within the measured round trip (:class:`RoundTrip`: RFC 6298
  smoothing of request -> item times, Karn's rule; at least ``COMP_MIS_RTX``, at most the FC's own 1 s);
  a repeat of the FC's own request sent moments after ours is not sent twice;
* **out-of-sequence items and radio duplicates are dropped** (the spec), not passed on to an FC that
  would answer INVALID_SEQUENCE, and an INVALID_SEQUENCE the FC sends while its transfer goes on is not
  passed to the station (ArduPilot goes on; MAVSDK would abort);
* **the final ACK survives the radio**: the FC's final MISSION_ACK is remembered per (station, mission
  type), and a station that repeats its last item after the transfer ended (the spec's retry when the
  final ACK does not come) gets that ACK again instead of the FC's ERROR -- PX4 does the same in its own
  mission server (src/modules/mavlink/mavlink_mission.cpp: a repeated last item in the idle state is
  answered with the ACK again). A station that never repeats anything unprompted (MAVSDK, QGC) is
  prompted: until the station shows it moved on (any upload frame from it), the FC's last request is
  sent again every round-trip time-out, at most ``COMP_MIS_PRB`` times, and the item it brings back is
  answered with the remembered ACK. The ACK itself goes ``COMP_MIS_ACKS`` times (default once: MAVSDK
  reads a late copy as the answer to its *next* upload, whatever its mission type).

* **an upload that ends without success is reported** (:attr:`MissionRelay.failed`: its mission type and
  why), once it had begun (the FC asked for an item: ArduPilot has cut its stored list to the new count by
  then, MissionItemProtocol::handle_mission_count ``truncate``): the FC's final MISSION_ACK is an error
  (OPERATION_CANCELLED after its 8 s time-out, an item refused), or nothing came for ``_FORGET_UPLOAD_S``.
  A station's own MISSION_ACK (it gives up) does not end the FC's upload on ArduPilot (MissionItemProtocol
  has no MISSION_ACK handler; GCS_Common.cpp ignores it while receiving): the relay stops re-requesting
  for it but waits for the FC's own end. The companion puts the previous list back
  (:mod:`companion.mission_restore`).

:class:`RoundTrip` is also what the companion's own downloads from the FC (:mod:`companion.mission_sync`)
time out on. The relay is sans-I/O: frames and time in, ``(link, bytes)`` to send out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from companion import codec
from companion.messages import MissionAck, MissionCount, MissionItem, MissionRequest

__all__ = ["ARDUPILOT_RETRY_S", "FailedUpload", "MissionRelay", "RoundTrip"]

#: ArduPilot's own re-request interval (MissionItemProtocol::update, wp_recv_timeout_ms = 1000): the
#: relay never waits longer than this before asking again (the FC would ask itself).
ARDUPILOT_RETRY_S = 1.0
#: ArduPilot cancels an upload with no item for 8 s (MissionItemProtocol.h upload_timeout_ms); a
#: relayed upload silent for longer than this is forgotten (its cancel ACK may have been lost).
_FORGET_UPLOAD_S = 10.0
#: How long the FC's final ACK is remembered for a station that repeats its last item.
_REMEMBER_ACK_S = 30.0
#: A frame identical to one seen on the same link within this is a radio duplicate (they come within a
#: round trip; longer would catch a restarted station that numbers its frames from 0 again).
_DUPLICATE_S = 1.0
_INVALID_SEQUENCE = 13  # MAV_MISSION_INVALID_SEQUENCE
_ACCEPTED = 0
_UPLOAD_IDS = frozenset({39, 44, 45, 73})  # MISSION_ITEM, MISSION_COUNT, MISSION_CLEAR_ALL, MISSION_ITEM_INT


class RoundTrip:
    """A smoothed round-trip time and the time-out it gives (RFC 6298, section 2).

    Parameters
    ----------
    initial_s
        The time-out before the first sample.
    floor_s, ceiling_s
        Bounds of the time-out.
    """

    def __init__(self, initial_s: float, floor_s: float, ceiling_s: float) -> None:
        self._initial_s = initial_s
        self.floor_s = floor_s
        self.ceiling_s = ceiling_s
        self.srtt_s: float | None = None
        self.rttvar_s = 0.0
        self.samples = 0

    def sample(self, rtt_s: float) -> None:
        """One measured round trip (only of a request sent once: Karn's rule is the caller's)."""
        if not (math.isfinite(rtt_s) and 0.0 <= rtt_s < 60.0):
            return
        self.samples += 1
        if self.srtt_s is None:
            self.srtt_s, self.rttvar_s = rtt_s, rtt_s / 2.0
            return
        self.rttvar_s = 0.75 * self.rttvar_s + 0.25 * abs(self.srtt_s - rtt_s)
        self.srtt_s = 0.875 * self.srtt_s + 0.125 * rtt_s

    @property
    def timeout_s(self) -> float:
        """SRTT + max(G, 4 RTTVAR) with a 50 ms clock granularity G, within [floor, ceiling]."""
        if self.srtt_s is None:
            value = self._initial_s
        else:
            value = self.srtt_s + max(0.05, 4.0 * self.rttvar_s)
        return min(self.ceiling_s, max(self.floor_s, value))


@dataclass(slots=True)
class _Upload:
    """One station's upload of one mission type, as seen passing through."""

    link: str
    count: int
    active_s: float  # the count, then each item passed on
    awaited: int | None = None  # the seq the FC last asked for
    request: bytes = b""  # the FC's request for it, as it sent it
    first_asked_s: float = 0.0
    asked_s: float = 0.0  # the last time a request for ``awaited`` went to the station
    repeated: bool = False  # the request for ``awaited`` went more than once (no RTT sample: Karn)
    delivered: bool = False  # the item for ``awaited`` was passed to the FC
    lost: bool = False  # some request or item of this upload went missing on the way (the radio loses frames)
    cancelled: bool = False  # the station sent MISSION_ACK (gave up): no more re-requests for it


@dataclass(frozen=True, slots=True)
class FailedUpload:
    """A station's upload that began and ended without success."""

    mission_type: int
    why: str
    count: int  # the MISSION_COUNT it started with
    stored: int  # items the FC took (the seq it asked for last): ArduPilot wrote them over its list


@dataclass(slots=True)
class _Done:
    ack: bytes  # the FC's final MISSION_ACK, as it sent it
    count: int
    at_s: float
    link: str
    request: bytes  # the FC's last request (for the last item)
    probes_left: int
    probed_s: float


@dataclass(slots=True)
class RelayCounts:
    """What the relay did (lossy-link evidence)."""

    rerequests: int = 0
    duplicates_dropped: int = 0
    out_of_sequence_dropped: int = 0
    acks_repeated: int = 0
    acks_replayed: int = 0
    probes: int = 0
    invalid_sequence_withheld: int = 0


@dataclass(slots=True)
class Verdict:
    """What to do with one frame: pass it on (``forward``) and/or send these ``(link, bytes)``."""

    forward: bool = True
    send: list[tuple[str, bytes]] = field(default_factory=list)


_FORWARD = Verdict()


class MissionRelay:
    """Mission uploads from ground stations to the FC, made to survive a lossy radio (sans-I/O).

    Parameters
    ----------
    floor_s
        The shortest re-request time-out (``COMP_MIS_RTX``).
    ack_copies
        How many times the FC's final MISSION_ACK is sent to the station (``COMP_MIS_ACKS``).
    probes
        How often the FC's last request is sent again after its final ACK (``COMP_MIS_PRB``).
    """

    def __init__(self, floor_s: float = 0.25, ack_copies: int = 1, probes: int = 6) -> None:
        self.floor_s = floor_s
        self.ack_copies = ack_copies
        self.probes = probes
        self.counts = RelayCounts()
        self._uploads: dict[tuple[int, int, int], _Upload] = {}
        self._done: dict[tuple[int, int, int], _Done] = {}
        self._round_trips: dict[str, RoundTrip] = {}
        self._recent: dict[str, dict[bytes, float]] = {}
        self._lossy: set[str] = set()  # links on which an upload ever lost a request or an item
        #: Uploads that began and ended without success, for the owner to drain.
        self.failed: list[FailedUpload] = []

    def configure(self, floor_s: float, ack_copies: int, probes: int) -> None:
        """New parameter values."""
        self.floor_s = floor_s
        self.ack_copies = ack_copies
        self.probes = probes
        for trip in self._round_trips.values():
            trip.floor_s = floor_s

    def round_trip(self, link: str) -> RoundTrip:
        """The round-trip estimate of a station link."""
        trip = self._round_trips.get(link)
        if trip is None:
            trip = self._round_trips[link] = RoundTrip(ARDUPILOT_RETRY_S, self.floor_s, ARDUPILOT_RETRY_S)
        return trip

    @property
    def busy(self) -> bool:
        """Whether an upload is being relayed."""
        return bool(self._uploads)

    def uploading(self, mission_type: int) -> bool:
        """Whether a station's upload of ``mission_type`` is under way (the FC is receiving that list)."""
        return any(key[2] == mission_type for key in self._uploads)

    # --- station -> FC ----------------------------------------------------------------------------

    def from_station(self, link: str, frame: codec.Frame, message: object, now: float) -> Verdict:  # noqa: PLR0911 - one answer per case
        """A mission frame from a station on ``link`` addressed to the FC."""
        if frame.msg_id not in _UPLOAD_IDS:
            if isinstance(message, MissionAck):
                upload = self._uploads.get((frame.src_system, frame.src_component, message.mission_type))
                if upload is not None:
                    upload.cancelled = True  # the FC's upload goes on until the FC ends it (ArduPilot)
            return _FORWARD
        if self._duplicate(link, frame.raw, now):
            self.counts.duplicates_dropped += 1
            return Verdict(forward=False)
        key_base = (frame.src_system, frame.src_component)
        replay = self._replay(link, key_base, message, now)
        if replay is not None:
            return replay
        if isinstance(message, MissionCount):
            key = (*key_base, message.mission_type)
            self._done.pop(key, None)
            self._uploads[key] = _Upload(link, message.count, now)
            return _FORWARD
        if not isinstance(message, MissionItem):
            return _FORWARD
        key = (*key_base, message.mission_type)
        upload = self._uploads.get(key)
        if upload is None:
            return _FORWARD  # not an upload we saw start: the FC answers it
        if upload.awaited is None or message.seq == upload.awaited:
            if upload.awaited is not None and not upload.delivered and not upload.repeated:
                self.round_trip(link).sample(now - upload.first_asked_s)
            upload.delivered = True
            upload.active_s = now
            return _FORWARD
        self.counts.out_of_sequence_dropped += 1  # the spec: dropped, the expected item is asked for again
        return Verdict(forward=False)

    def _replay(self, link: str, station: tuple[int, int], message: object, now: float) -> Verdict | None:
        """The station repeats the last item of a finished upload: the FC's ACK again.

        Any other upload frame from it says it has moved on: no more prompting.
        """
        replay = None
        for key, done in self._done.items():
            if key[:2] != station:
                continue
            if (
                isinstance(message, MissionItem)
                and key[2] == message.mission_type
                and message.seq == done.count - 1
                and now - done.at_s < _REMEMBER_ACK_S
            ):
                self.counts.acks_replayed += 1
                replay = Verdict(forward=False, send=[(link, done.ack)])
            else:
                done.probes_left = 0
        return replay

    def _duplicate(self, link: str, raw: bytes, now: float) -> bool:
        recent = self._recent.setdefault(link, {})
        seen = recent.get(raw)
        recent[raw] = now
        return seen is not None and now - seen < _DUPLICATE_S

    # --- FC -> station ----------------------------------------------------------------------------

    def from_fc(self, frame: codec.Frame, message: object, now: float) -> Verdict:
        """A mission frame from the FC addressed to a station."""
        if not isinstance(message, MissionRequest | MissionAck):
            return _FORWARD
        key = (frame.target_system, frame.target_component, message.mission_type)
        upload = self._uploads.get(key)
        if upload is None:
            return _FORWARD
        if isinstance(message, MissionRequest):
            return self._on_request(upload, frame.raw, message.seq, now)
        if message.result == _INVALID_SEQUENCE:
            self.counts.invalid_sequence_withheld += 1  # ArduPilot goes on and asks again; MAVSDK would abort
            return Verdict(forward=False)
        del self._uploads[key]
        if message.result != _ACCEPTED and upload.awaited is not None:
            why = f"the FC answered MISSION_ACK {message.result}"
            self.failed.append(FailedUpload(key[2], why, upload.count, upload.awaited))
        if message.result != _ACCEPTED or upload.awaited is None:
            return _FORWARD  # an error ends it: nothing to repeat (the station fails either way)
        # Prompt a silent station only on a link that has lost frames of an upload (this one or an earlier
        # one): on a clean link the final ACK arrives, and a prompt (the previous list's last request)
        # reaching a station that has moved on to its next list is read by MAVSDK as that list's request
        # (it is type-blind).
        if upload.lost:
            self._lossy.add(upload.link)
        probes = self.probes if upload.link in self._lossy else 0
        self._done[key] = _Done(frame.raw, upload.count, now, upload.link, upload.request, probes, now)
        extra = max(0, self.ack_copies - 1)
        self.counts.acks_repeated += extra
        return Verdict(send=[(upload.link, frame.raw)] * extra)

    def _on_request(self, upload: _Upload, raw: bytes, seq: int, now: float) -> Verdict:
        if upload.cancelled:
            return _FORWARD  # the station gave up: the FC's own requests pass as they are
        if seq == upload.awaited and not upload.delivered:
            if now - upload.asked_s < 0.5 * self.round_trip(upload.link).timeout_s:
                return Verdict(forward=False)  # we asked for it moments ago
            upload.repeated = upload.lost = True
        elif seq == upload.awaited:
            upload.delivered, upload.repeated, upload.lost = False, True, True  # the FC did not get it: asks again
        else:
            upload.awaited, upload.first_asked_s, upload.repeated, upload.delivered = seq, now, False, False
        upload.request, upload.asked_s = raw, now
        return _FORWARD

    # --- time -------------------------------------------------------------------------------------

    def tick(self, now: float) -> list[tuple[str, bytes]]:
        """Re-requests due, and forgetting what is over."""
        out: list[tuple[str, bytes]] = []
        for key, upload in list(self._uploads.items()):
            if now - upload.active_s > _FORGET_UPLOAD_S:
                del self._uploads[key]
                if upload.awaited is not None:
                    why = f"no answer for {_FORGET_UPLOAD_S:g} s"
                    self.failed.append(FailedUpload(key[2], why, upload.count, upload.awaited))
                continue
            if upload.awaited is None or upload.delivered or upload.cancelled:
                continue
            if now - upload.asked_s >= self.round_trip(upload.link).timeout_s:
                upload.asked_s, upload.repeated, upload.lost = now, True, True
                self.counts.rerequests += 1
                out.append((upload.link, upload.request))
        for key, done in list(self._done.items()):
            if now - done.at_s > _REMEMBER_ACK_S:
                del self._done[key]
            elif done.probes_left > 0 and now - done.probed_s >= self.round_trip(done.link).timeout_s:
                done.probes_left -= 1
                done.probed_s = now
                self.counts.probes += 1
                out.append((done.link, done.request))
        for recent in self._recent.values():
            if len(recent) > 64:
                for raw, seen in list(recent.items()):
                    if now - seen >= _DUPLICATE_S:
                        del recent[raw]
        return out
