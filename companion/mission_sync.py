"""Mission, fence and rally download from the flight controller, and conversion to a guidance Mission.

Two parts:

* :func:`build_mission` (pure): the three item lists -> :class:`guidance.Mission` in the local frame,
  plus the origin and the operator warnings for every item the companion cannot honour.
  ``NAV_WAYPOINT`` items are targets (param2 = acceptance radius, 0 = ``SUP_REACH_RAD``; param1 = hold
  time, s), ``LOITER_TIME`` items targets with a hold time (param1, s) and the first ``LOITER_UNLIM``
  a target held for good, selected after every other (:mod:`guidance.supervisor`); ``DO_CHANGE_SPEED``
  items (param1 0 airspeed / 1 ground speed, param2 m/s) are speed changes that apply when the
  target before them in the plan is reached (before any target: from the start); exclusion
  circles and polygons are avoidance zones, inclusion ones keep-inside zones; the first rally point is
  the restore point, else home. In the ArduPilot flavour mission seq 0 is home and is the origin;
  otherwise the origin is HOME_POSITION. ``NAV_RETURN_TO_LAUNCH`` agrees with what the supervisor does
  anyway (go to the restore point at the end) and needs no warning; everything else is reported.
* :class:`MissionDownload` (sans-I/O): the client side of the mission protocol towards component 1
  (MISSION_REQUEST_LIST, MISSION_REQUEST_INT per item with time-outs and re-requests, duplicates and
  stray items ignored, final MISSION_ACK), for the three lists in turn. The time-out follows the FC
  link's measured round trip (:class:`companion.mission_relay.RoundTrip`, shared across downloads);
  after 5 requests of one item without an answer (the mission protocol's retry count) it fails, and the
  caller keeps the previous plan and starts again.

The caller (the app) re-downloads at start, after every FC reconnect and whenever it sees a change
notice: a MISSION_ACK(ACCEPTED) from the FC ending an upload that passed through the router, or a
MISSION_CLEAR_ALL. (pymavlink 2.4.50 has no ``MISSION_CURRENT.mission_id``, so plan-id change notices
are not available; see the MAVLink notes, section 1.1.)
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Sequence
from dataclasses import dataclass

from pyproj.exceptions import ProjError

from companion import codec
from companion.codec import MissionAck, MissionCount, MissionItem, MissionRequest
from companion.errors import MissionSyncError
from companion.mission_relay import RoundTrip
from companion.state import LocalFrame
from guidance import CircleZone, Mission, PolygonZone, Target, Zone

__all__ = [
    "MAX_RANGE_M",
    "MISSION_TYPE_NAMES",
    "MissionDownload",
    "MissionUpload",
    "SyncedMission",
    "build_mission",
    "mission_identity",
]

_COMMAND_NAMES = {
    codec.MAV_CMD_DO_CHANGE_SPEED: "DO_CHANGE_SPEED",
    17: "LOITER_UNLIM",
    19: "LOITER_TIME",
    93: "NAV_DELAY",
    177: "DO_JUMP",
    183: "DO_SET_SERVO",
    179: "DO_SET_HOME",
}


@dataclass(frozen=True, slots=True)
class SyncedMission:
    """A converted plan: the guidance mission, its origin and the warnings for the operator.

    ``mission.mission_id`` identifies all three lists; ``targets_id`` only the mission list (home and
    targets): progress (visited, skipped) belongs to the targets and survives a fence or rally change.
    """

    mission: Mission
    origin_lat_deg: float
    origin_lon_deg: float
    warnings: tuple[str, ...]
    mission_item_count: int
    targets_id: int = 0
    #: DO_CHANGE_SPEED items: (the seq of the target before it in the plan, or None; the speed, m/s as sent).
    speed_changes: tuple[tuple[int | None, float], ...] = ()


def mission_identity(lists: Sequence[Sequence[MissionItem]]) -> int:
    """CRC32 of the items of the three lists (never 0 for a non-empty plan)."""
    crc = 0
    for items in lists:
        for it in items:
            text = (
                f"{it.mission_type},{it.seq},{it.frame},{it.command},{it.param1:.6g},{it.param2:.6g},"
                f"{it.param3:.6g},{it.param4:.6g},{it.x},{it.y};"
            )
            crc = zlib.crc32(text.encode("ascii"), crc)
    if crc == 0 and any(lists):
        crc = 1
    return crc


#: Items farther than this from the origin are ignored (a typo, not a place a small boat goes).
MAX_RANGE_M = 50_000.0
_LABELS = {0: "Item", 1: "Fence item", 2: "Rally item"}


def _plausible(lat_deg: float, lon_deg: float) -> bool:
    """Finite, within range, and not the 0/0 of an unset position."""
    return (
        math.isfinite(lat_deg)
        and math.isfinite(lon_deg)
        and abs(lat_deg) <= 90.0
        and abs(lon_deg) <= 180.0
        and (lat_deg, lon_deg) != (0.0, 0.0)
    )


def _name(command: int) -> str:
    return _COMMAND_NAMES.get(command, f"cmd {command}")


def build_mission(
    mission_items: Sequence[MissionItem],
    fence_items: Sequence[MissionItem],
    rally_items: Sequence[MissionItem],
    *,
    home_in_mission: bool = True,
    home_lat_lon_deg: tuple[float, float] | None = None,
) -> SyncedMission | None:
    """Convert the FC's three lists into a guidance :class:`Mission`.

    Parameters
    ----------
    mission_items, fence_items, rally_items
        The downloaded lists, in seq order.
    home_in_mission
        ArduPilot flavour: mission seq 0 is home (the origin) and not a target.
    home_lat_lon_deg
        HOME_POSITION, used as the origin when seq 0 is not home (PX4) or the mission is empty.

    Returns
    -------
    SyncedMission or None
        ``None`` when there is no origin yet (nothing to anchor the local frame to).

    Raises
    ------
    MissionSyncError
        If the origin (home) is not a usable position (0/0, out of range, refused by pyproj).
    """
    first = 0
    origin: tuple[float, float] | None = home_lat_lon_deg
    if home_in_mission and mission_items:
        home = mission_items[0]
        if home.frame in codec.GLOBAL_FRAMES and (home.x or home.y):
            origin = (home.lat_deg, home.lon_deg)
        first = 1
    if origin is None:
        return None
    if not _plausible(*origin):
        raise MissionSyncError(f"home {origin[0]:.7g},{origin[1]:.7g} is not a position")
    try:
        frame = LocalFrame(*origin)
    except ProjError as exc:
        raise MissionSyncError(f"home {origin[0]:.7g},{origin[1]:.7g}: {exc}") from exc
    converter = _Converter(frame)
    targets = converter.targets(mission_items[first:])
    zones = converter.zones(fence_items)
    default_restore = (
        (0.0, 0.0) if home_in_mission or home_lat_lon_deg is None else converter.frame.to_local(*home_lat_lon_deg)
    )
    restore = converter.restore(rally_items, default_restore)
    identity = mission_identity((mission_items, fence_items, rally_items))
    mission = Mission(targets, zones, restore[0], restore[1], identity)
    targets_id = mission_identity((mission_items,))
    return SyncedMission(
        mission,
        origin[0],
        origin[1],
        tuple(converter.warnings),
        len(mission_items),
        targets_id,
        tuple(converter.speed_changes),
    )


class _Converter:
    """Item lists -> guidance values in one local frame, collecting operator warnings."""

    def __init__(self, frame: LocalFrame) -> None:
        self.frame = frame
        self.warnings: list[str] = []
        self.speed_changes: list[tuple[int | None, float]] = []

    def local(self, item: MissionItem) -> tuple[float, float] | None:
        label = _LABELS.get(item.mission_type, "Item")
        if item.frame not in codec.GLOBAL_FRAMES:
            self.warnings.append(f"{label} {item.seq}: frame {item.frame} unsupported")
            return None
        if not _plausible(item.lat_deg, item.lon_deg):
            self.warnings.append(f"{label} {item.seq}: bad position, ignored")
            return None
        try:
            north, east = self.frame.to_local(item.lat_deg, item.lon_deg)
        except ProjError:
            north = east = math.inf
        distance = math.hypot(north, east)
        if not distance <= MAX_RANGE_M:  # also NaN/inf
            far = f"{distance / 1000:.0f} km away" if math.isfinite(distance) else "bad position"
            self.warnings.append(f"{label} {item.seq}: {far}, ignored")
            return None
        return north, east

    def targets(self, items: Sequence[MissionItem]) -> tuple[Target, ...]:
        targets: list[Target] = []
        forever: int | None = None  # the seq of the LOITER_UNLIM kept
        for item in items:
            command = item.command
            if command in _TARGET_COMMANDS:
                if command == _LOITER_UNLIM and forever is not None:
                    self.warnings.append(f"Item {item.seq}: LOITER_UNLIM after {forever} ignored")
                    continue
                point = self.local(item)
                if point is None:
                    continue
                radius = 0.0
                if command == codec.MAV_CMD_NAV_WAYPOINT and math.isfinite(item.param2) and item.param2 > 0:
                    radius = item.param2
                if command == _LOITER_UNLIM:
                    hold = math.inf
                    forever = item.seq
                else:
                    hold = self.hold_time(item)
                targets.append(Target(item.seq, point[0], point[1], radius, hold))
            elif command == codec.MAV_CMD_DO_CHANGE_SPEED:
                self.speed_change(item, targets[-1].seq if targets else None)
            elif command != codec.MAV_CMD_NAV_RETURN_TO_LAUNCH:
                # RTL agrees with the supervisor (restore point after the last target): no warning.
                self.warnings.append(f"Item {item.seq}: {_name(item.command)} ignored")
        return tuple(targets)

    def hold_time(self, item: MissionItem) -> float:
        """param1 of NAV_WAYPOINT / LOITER_TIME: seconds, at most Rover's uint16 loiter time."""
        hold = item.param1
        if math.isfinite(hold) and 0.0 <= hold <= _MAX_HOLD_S:
            return hold
        self.warnings.append(f"Item {item.seq}: hold time {hold:g} ignored")
        return 0.0

    def speed_change(self, item: MissionItem, after_seq: int | None) -> None:
        """A DO_CHANGE_SPEED item: ground speed or airspeed (the same on water), a speed to check when applied."""
        speed_type, speed = item.param1, item.param2
        if speed_type not in (0.0, 1.0):
            self.warnings.append(f"Item {item.seq}: DO_CHANGE_SPEED type {speed_type:g} ignored")
        elif speed in (-1.0, -2.0) or not math.isfinite(speed) or speed <= 0.0:
            # -1 "no change" and -2 "default" (the MAVLink definition) change nothing here either
            if speed not in (-1.0, -2.0):
                self.warnings.append(f"Item {item.seq}: DO_CHANGE_SPEED {speed:g} m/s ignored")
        else:
            self.speed_changes.append((after_seq, speed))

    def zones(self, items: Sequence[MissionItem]) -> tuple[Zone, ...]:
        zones: list[Zone] = []
        index = 0
        while index < len(items):
            item = items[index]
            if item.command in _POLYGON_COMMANDS:
                polygon, used = self.polygon(items, index, len([z for z in zones if isinstance(z, PolygonZone)]) + 1)
                if polygon is not None:
                    zones.append(polygon)
                index += used
                continue
            if item.command in _CIRCLE_COMMANDS:
                circle = self.circle(item)
                if circle is not None:
                    zones.append(circle)
            elif item.command == codec.MAV_CMD_NAV_FENCE_RETURN_POINT:
                self.warnings.append(f"Fence item {item.seq}: return point ignored")
            else:
                self.warnings.append(f"Fence item {item.seq}: {_name(item.command)} ignored")
            index += 1
        return tuple(zones)

    def polygon(self, items: Sequence[MissionItem], index: int, number: int) -> tuple[PolygonZone | None, int]:
        item = items[index]
        # param1 is the vertex count on every vertex; a NaN, inf or fractional count is no polygon.
        count = int(item.param1) if math.isfinite(item.param1) and item.param1 == int(item.param1) else 0
        group = items[index : index + count]
        if count < 3 or len(group) != count or any(g.command != item.command or g.param1 != count for g in group):
            self.warnings.append(f"Fence item {item.seq}: incomplete polygon ignored")
            return None, 1
        points = [self.local(g) for g in group]
        vertices = tuple(p for p in points if p is not None)
        if len(vertices) != count:
            return None, count
        inclusion = item.command == codec.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
        kind = "keep-in" if inclusion else "polygon"
        return PolygonZone(vertices, inclusion=inclusion, name=f"{kind} {number}"), count

    def circle(self, item: MissionItem) -> CircleZone | None:
        point = self.local(item)
        if point is None:
            return None
        if not (math.isfinite(item.param1) and item.param1 > 0):
            self.warnings.append(f"Fence item {item.seq}: circle radius {item.param1:g} ignored")
            return None
        inclusion = item.command == codec.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION
        kind = "keep-in circle" if inclusion else "circle"
        return CircleZone(point[0], point[1], item.param1, inclusion, f"{kind} {item.seq}")

    def restore(self, items: Sequence[MissionItem], default: tuple[float, float]) -> tuple[float, float]:
        rally_points = [r for r in items if r.command == codec.MAV_CMD_NAV_RALLY_POINT]
        for r in items:
            if r.command != codec.MAV_CMD_NAV_RALLY_POINT:
                self.warnings.append(f"Rally item {r.seq}: {_name(r.command)} ignored")
        if not rally_points:
            return default
        if len(rally_points) > 1:
            self.warnings.append(f"Restore: rally 1 of {len(rally_points)} used")
        point = self.local(rally_points[0])
        return default if point is None else point


_LOITER_UNLIM, _LOITER_TIME = 17, 19
_TARGET_COMMANDS = (codec.MAV_CMD_NAV_WAYPOINT, _LOITER_TIME, _LOITER_UNLIM)
#: Rover keeps its loiter time in a uint16 (seconds).
_MAX_HOLD_S = 65535.0
_POLYGON_COMMANDS = (codec.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, codec.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION)
_CIRCLE_COMMANDS = (codec.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, codec.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION)


class _Exchange:
    """What the companion's two mission clients share: the time-out on the FC link's round trip, retries.

    A step (one request, or one frame of an upload) is sent, and :meth:`tick` sends it again when no
    answer came within the round trip's time-out; the answer to a step sent once is a round-trip sample
    (Karn's rule). After ``retries`` sends of one step without an answer the exchange fails.
    """

    def __init__(
        self, encoder: codec.Encoder, target: tuple[int, int], round_trip: RoundTrip | None, retries: int
    ) -> None:
        self._encoder = encoder
        self.target = target
        self._system, self._component = target
        self.round_trip = round_trip if round_trip is not None else RoundTrip(0.5, 0.25, 1.5)
        self._retries = retries
        self._asked_s = 0.0
        self._attempts = 0
        self._deadline_s = math.inf
        self.error: MissionSyncError | None = None
        self.rerequests = 0

    @property
    def done(self) -> bool:
        """Whether the exchange is over."""
        raise NotImplementedError

    @property
    def mission_type(self) -> int:
        """The list being transferred."""
        raise NotImplementedError

    def _sent(self, now_s: float, *, factor: float = 1.0) -> None:
        """A step went out: its time-out starts."""
        self._attempts += 1
        self._asked_s = now_s
        self._deadline_s = now_s + factor * self.round_trip.timeout_s

    def _answered(self, now_s: float) -> None:
        """The current step was answered."""
        if self._attempts == 1:
            self.round_trip.sample(now_s - self._asked_s)
        self._attempts = 0
        self._deadline_s = math.inf

    def tick(self, now_s: float) -> list[bytes]:
        """Send the current step again on a time-out; fail after the last retry."""
        if self.done or now_s < self._deadline_s:
            return []
        self.rerequests += 1
        if self._attempts >= self._retries:
            self._fail(self._unanswered())
            return []
        return [self._repeat(now_s)]

    def _unanswered(self) -> str:
        """Why it failed when the last retry went unanswered."""
        raise NotImplementedError

    def _repeat(self, now_s: float) -> bytes:
        raise NotImplementedError

    def _fail(self, reason: str) -> None:
        self.error = MissionSyncError(f"{MISSION_TYPE_NAMES.get(self.mission_type, 'mission')} {self._verb}: {reason}")
        self._deadline_s = math.inf

    _verb = "transfer"


#: MAV_MISSION_TYPE 0, 1, 2 as the operator reads them.
MISSION_TYPE_NAMES = {0: "mission", 1: "fence", 2: "rally"}


class MissionDownload(_Exchange):
    """Downloads mission, fence and rally from the FC's component 1, in that order (sans-I/O).

    :meth:`start` returns the first request; :meth:`feed` takes every mission message the FC addressed
    to the companion and :meth:`tick` the time, and both return the frames to send next. The download
    is over when :attr:`done` is true: then :attr:`lists` holds the three lists in seq order, or
    :attr:`error` says why it failed (a time-out after all retries, or an error MISSION_ACK).
    Duplicate, stray and stale answers are ignored; each list ends with our MISSION_ACK(ACCEPTED).

    Parameters
    ----------
    encoder
        Packs our requests (as the companion component).
    target
        (system id, component id) of the autopilot.
    round_trip
        The FC link's round-trip estimate: an item is asked for again after its time-out (the list
        after twice that), and it learns from every answer to a request sent once (Karn's rule).
    retries
        Requests of one step without an answer before the download fails.
    types
        The lists to download, in order (default all three).
    """

    TYPES: tuple[int, ...] = (
        codec.MAV_MISSION_TYPE_MISSION,
        codec.MAV_MISSION_TYPE_FENCE,
        codec.MAV_MISSION_TYPE_RALLY,
    )
    _verb = "download"

    def __init__(
        self,
        encoder: codec.Encoder,
        target: tuple[int, int],
        round_trip: RoundTrip | None = None,
        retries: int = 5,
        types: tuple[int, ...] = TYPES,
    ) -> None:
        super().__init__(encoder, target, round_trip, retries)
        self.types = types
        self.lists: list[list[MissionItem]] = []
        self._items: list[MissionItem] = []
        self._count: int | None = None  # None while waiting for MISSION_COUNT

    @property
    def done(self) -> bool:
        """Whether the download is over (all three lists, or an error)."""
        return self.error is not None or len(self.lists) == len(self.types)

    @property
    def mission_type(self) -> int:
        """The list being downloaded."""
        return self.types[min(len(self.lists), len(self.types) - 1)]

    def start(self, now_s: float) -> list[bytes]:
        """The first request."""
        return [self._request(now_s)]

    def _request(self, now_s: float) -> bytes:
        if self._count is None:
            self._sent(now_s, factor=2.0)
            return self._encoder.mission_request_list(self._system, self._component, self.mission_type)
        self._sent(now_s)
        seq = len(self._items)
        return self._encoder.mission_request_int(self._system, self._component, seq, self.mission_type)

    _repeat = _request

    def _unanswered(self) -> str:
        if self._count is None:
            return f"no MISSION_COUNT after {self._retries} requests"
        return f"item {len(self._items)} of {self._count} not received after {self._retries} requests"

    def _next(self, now_s: float) -> list[bytes]:
        """The current step succeeded: request the next item, or end this list and start the next one."""
        self._answered(now_s)
        assert self._count is not None
        if len(self._items) < self._count:
            return [self._request(now_s)]
        ack = self._encoder.mission_ack(self._system, self._component, codec.MAV_MISSION_ACCEPTED, self.mission_type)
        self.lists.append(self._items)
        self._items = []
        self._count = None
        if self.done:
            return [ack]
        return [ack, self._request(now_s)]

    def feed(self, message: MissionCount | MissionItem | MissionAck, now_s: float) -> list[bytes]:  # noqa: PLR0911
        """Take one mission message addressed to the companion; the frames to send next."""
        if self.done or message.mission_type != self.mission_type:
            return []
        if isinstance(message, MissionAck):
            where = "" if self._count is None else f"item {len(self._items)}: "
            self._fail(f"{where}refused with MISSION_ACK {message.result}")
            return []
        if self._count is None:
            if isinstance(message, MissionCount):
                if not 0 <= message.count <= _MAX_ITEMS:
                    self._fail(f"MISSION_COUNT {message.count} out of range")
                    return []
                self._count = message.count
                return self._next(now_s)
            return []
        if isinstance(message, MissionItem) and message.seq == len(self._items):
            self._items.append(message)
            return self._next(now_s)
        return []


class MissionUpload(_Exchange):
    """Uploads one list to the FC's component 1 as a ground station does (sans-I/O).

    The companion's own upload: the previous plan's list put back after a station's upload failed
    (:mod:`companion.mission_restore`). The client side of the MAVLink mission protocol's upload
    (https://mavlink.io/en/services/mission.html, "Upload a Mission to the Vehicle"): MISSION_COUNT,
    then every MISSION_REQUEST(_INT) for a seq < count is answered with that item (again, if the FC
    asks again: its own re-request, ArduPilot MissionItemProtocol::update every second), until the FC's
    MISSION_ACK. With no answer within the round trip's time-out the last frame is sent again (the
    count waits twice that), at most ``retries`` times. INVALID_SEQUENCE is what ArduPilot answers to an
    unexpected item while the transfer goes on (MissionItemProtocol::handle_mission_item): ignored; any
    other error ACK ends the upload with :attr:`error`. :attr:`accepted` once the FC's
    MISSION_ACK(ACCEPTED) came after the last item. Items go out with every field as downloaded
    (:meth:`companion.codec.Encoder.mission_item_int`).

    Parameters
    ----------
    encoder, target, round_trip, retries
        As :class:`MissionDownload`'s.
    mission_type
        The list's type.
    items
        The list, in seq order (seq 0 .. n-1).
    """

    _verb = "upload"

    def __init__(  # noqa: PLR0917 - the list and the link's parts
        self,
        encoder: codec.Encoder,
        target: tuple[int, int],
        mission_type: int,
        items: Sequence[MissionItem],
        round_trip: RoundTrip | None = None,
        retries: int = 5,
    ) -> None:
        super().__init__(encoder, target, round_trip, retries)
        self._type = mission_type
        self.items = tuple(items)
        self.accepted = False
        self._last = b""  # the frame of the current step (the count or an item)
        self._sent_seq: int | None = None  # the highest item sent (None: only the count)

    @property
    def done(self) -> bool:
        """Whether the upload is over (accepted, or an error)."""
        return self.accepted or self.error is not None

    @property
    def mission_type(self) -> int:
        """The list being uploaded."""
        return self._type

    def start(self, now_s: float) -> list[bytes]:
        """MISSION_COUNT."""
        self._last = self._encoder.mission_count(self._system, self._component, len(self.items), self._type)
        self._sent(now_s, factor=2.0)
        return [self._last]

    def _repeat(self, now_s: float) -> bytes:
        self._sent(now_s)
        return self._last

    def _unanswered(self) -> str:
        step = "MISSION_COUNT" if self._sent_seq is None else f"item {self._sent_seq} of {len(self.items)}"
        return f"no answer to {step} after {self._retries} sends"

    def _item(self, seq: int) -> bytes:
        return self._encoder.mission_item_int(self._system, self._component, self.items[seq])

    def feed(self, message: MissionRequest | MissionAck, now_s: float) -> list[bytes]:
        """Take one MISSION_REQUEST(_INT) or MISSION_ACK addressed to the companion; the frames to send next."""
        if self.done or message.mission_type != self._type:
            return []
        last = len(self.items) - 1
        if isinstance(message, MissionAck):
            if message.result == codec.MAV_MISSION_ACCEPTED:
                if self._sent_seq == last or not self.items:
                    self._answered(now_s)
                    self.accepted = True
                return []  # (an ACCEPTED before the last item is a stale answer)
            if message.result != _INVALID_SEQUENCE:
                self._fail(f"refused with MISSION_ACK {message.result}")
            return []
        seq = message.seq
        if not 0 <= seq <= last:
            self._fail(f"the FC asked for item {seq} of {len(self.items)}")
            return []
        if self._sent_seq is None or seq == self._sent_seq + 1:
            self._answered(now_s)  # the request is the answer to the previous step
            self._sent_seq = seq
        elif seq > self._sent_seq:
            return []  # a skip ahead: not how the protocol goes
        # seq <= the highest sent: the FC asks again (its retry; our item was lost): send it again
        self._last = self._item(seq)
        self._sent(now_s)
        return [self._last]


_INVALID_SEQUENCE = 13  # MAV_MISSION_INVALID_SEQUENCE


#: More items than any autopilot stores (ArduPilot's largest mission storage holds a few thousand).
_MAX_ITEMS = 65535
