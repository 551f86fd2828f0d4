"""The mission protocol server (mission, fence, rally) and the mission's progress, without I/O.

:class:`MissionServer` answers the MAVLink mission service as the simulated autopilot:

* **Upload** (the ground station sends ``MISSION_COUNT``), timed as ArduPilot's ``MissionItemProtocol``
  (libraries/GCS_MAVLink/MissionItemProtocol.cpp): the server drives the transfer with
  ``MISSION_REQUEST_INT`` (never legacy ``MISSION_REQUEST``), asking for the next item as soon as one
  arrives; while no item comes it asks again every ``retry_s`` (1 s, ``wp_recv_timeout_ms``); with no
  item for ``upload_timeout_s`` (8 s, ``upload_timeout_ms``) it gives up with
  ``MISSION_ACK(OPERATION_CANCELLED)`` + STATUSTEXT. An item that is not the one requested (a duplicate, one
  out of order) is answered ``MISSION_ACK(INVALID_SEQUENCE)`` and changes nothing (``handle_mission_item``):
  the transfer goes on. Each item is validated (an error ACK names the problem and a STATUSTEXT explains it)
  and the new list is swapped in on the final ``MISSION_ACK(ACCEPTED)``: a failed upload leaves the old
  plan intact (atomic, as ArduPilot's fence upload, MissionItemProtocol_Fence, and PX4's). The types in
  ``MissionConfig.stored_as_received`` are not atomic, as ArduPilot's mission and rally uploads are not
  (MissionItemProtocol_Waypoints.cpp / _Rally.cpp ``truncate``: the stored list is cut to the new count
  at MISSION_COUNT, and ``replace_item`` / ``append_item`` write each item as it arrives): a failed
  upload leaves the new items received so far over the old ones, cut to the new length. An item after the
  transfer ended is ``MISSION_ACK(ERROR)`` (GCS_Common.cpp ``handle_mission_item``: not receiving), so a
  ground station whose final ACK was lost learns nothing more. A second peer starting an upload of the
  same type while one runs gets ``DENIED``, as do downloads of that type meanwhile; the same peer's new
  ``MISSION_COUNT`` restarts. ``count == 0`` clears at once. The uploading peer's ``MISSION_ACK`` ends
  its upload only where the autopilot says so (``MissionConfig.ack_cancels``: ArduPilot never, PX4 on
  OPERATION_CANCELLED).
* **Download**: ``MISSION_REQUEST_LIST`` -> ``MISSION_COUNT``; any ``MISSION_REQUEST_INT`` /
  ``MISSION_REQUEST`` for seq < count, any order, any number of times -> ``MISSION_ITEM_INT``; seq >=
  count -> ``INVALID_SEQUENCE``. The final ACK is accepted but not required.
* **Clear**: ``MISSION_CLEAR_ALL`` (255 = all types) -> ``ACCEPTED``; allowed in every mode (the
  mission then reports NO_MISSION).
* ArduPilot flavour (``home_at_zero``): the mission store holds home at seq 0 (an uploaded seq 0 is
  stored and downloaded as sent, so a plan round-trips identically; an empty store downloads one home
  item built from the current home). Fence and rally stores have no home.

Protocol time-outs run on the time given to :meth:`MissionServer.handle` / :meth:`MissionServer.tick`
(the autopilot passes wall-clock time there, so a lockstep run does not starve slow peers).

Progress (mission type 0) is the autopilot's own: :attr:`MissionServer.sequencer`
(:mod:`mavlink_sim.sequencer`), given every newly stored mission.
"""

from __future__ import annotations

import math
import struct
import zlib
from collections.abc import Callable, Iterable
from dataclasses import dataclass

from mavlink_sim import codec
from mavlink_sim.codec import Message, MissionItem, mavlink
from mavlink_sim.sequencer import Sequencer, ToLocal

__all__ = [
    "FENCE",
    "MISSION",
    "RALLY",
    "MissionConfig",
    "MissionServer",
    "PlanError",
    "plan_id",
    "validate_item",
    "validate_items",
]

MISSION, FENCE, RALLY = 0, 1, 2
_ALL_TYPES = 255
_TYPE_NAMES = {MISSION: "mission", FENCE: "fence", RALLY: "rally"}

_ACCEPTED: int = mavlink.MAV_MISSION_ACCEPTED
_ERROR: int = mavlink.MAV_MISSION_ERROR
_UNSUPPORTED_FRAME: int = mavlink.MAV_MISSION_UNSUPPORTED_FRAME
_UNSUPPORTED: int = mavlink.MAV_MISSION_UNSUPPORTED
_NO_SPACE: int = mavlink.MAV_MISSION_NO_SPACE
_INVALID_PARAM1: int = mavlink.MAV_MISSION_INVALID_PARAM1
_INVALID_PARAM2: int = mavlink.MAV_MISSION_INVALID_PARAM2
_INVALID_PARAM3: int = mavlink.MAV_MISSION_INVALID_PARAM3
_INVALID_X: int = mavlink.MAV_MISSION_INVALID_PARAM5_X
_INVALID_Y: int = mavlink.MAV_MISSION_INVALID_PARAM6_Y
_INVALID_PARAM7: int = mavlink.MAV_MISSION_INVALID_PARAM7
_INVALID_SEQUENCE: int = mavlink.MAV_MISSION_INVALID_SEQUENCE
_DENIED: int = mavlink.MAV_MISSION_DENIED
_CANCELLED: int = mavlink.MAV_MISSION_OPERATION_CANCELLED

_GLOBAL_FRAMES = frozenset({0, 3, 5, 6})
_NON_POSITIONAL_FRAMES = frozenset({0, 2, 3, 5, 6})
_POSITIONAL_NAV = frozenset({16, 17, 18, 19})
_MISSION_COMMANDS = frozenset(
    {16, 17, 18, 19, 20, 92, 93, 112, 114, 115, 177, 178, 179, 181, 182, 183, 184, 189, 194, 207}
)
_FENCE_VERTEX = frozenset({5001, 5002})
_FENCE_CIRCLE = frozenset({5003, 5004})
_FENCE_RETURN = 5000
_RALLY_POINT = 5100

_SEVERITY_WARNING: int = mavlink.MAV_SEVERITY_WARNING
_DOWNLOAD_IDS = frozenset(
    {
        mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_LIST,
        mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_INT,
        mavlink.MAVLINK_MSG_ID_MISSION_REQUEST,
    }
)


class PlanError(ValueError):
    """A list of items that cannot be stored; the message names the item and the reason."""


@dataclass(frozen=True, slots=True)
class MissionConfig:
    """Fixed behaviour of the server."""

    home_at_zero: bool = True
    max_items: int = 1000
    retry_s: float = 1.0  # MissionItemProtocol::update: wp_recv_timeout_ms = 1000 (+ stream slow-down)
    upload_timeout_s: float = 8.0  # MissionItemProtocol.h: upload_timeout_ms
    #: Mission types whose upload writes the store item by item (ArduPilot: mission and rally).
    stored_as_received: frozenset[int] = frozenset()
    #: MISSION_ACK results from the uploading peer that end its upload. ArduPilot: none (MissionItemProtocol
    #: has no MISSION_ACK handler; GCS_Common.cpp's handle_common_mission_message ignores it, "not used"):
    #: the upload stays open until its 8 s time-out. PX4: OPERATION_CANCELLED in the GETLIST state
    #: (mavlink_mission.cpp handle_mission_ack).
    ack_cancels: frozenset[int] = frozenset()


def validate_item(item: MissionItem, mission_type: int) -> tuple[int, str | None]:  # noqa: PLR0911, PLR0912 - one rule per line
    """Check one item on its own: (MAV_MISSION_RESULT, reason or ``None``)."""
    command, frame = item.command, item.frame
    if mission_type == MISSION:
        if command not in _MISSION_COMMANDS:
            return _UNSUPPORTED, f"command {command} not supported"
        if command in _POSITIONAL_NAV:
            if frame not in _GLOBAL_FRAMES:
                return _UNSUPPORTED_FRAME, f"frame {frame} not supported"
            result = _check_position(item)
            if result[0] != _ACCEPTED:
                return result
            if command == 16:
                if not (math.isfinite(item.param1) and item.param1 >= 0.0):
                    return _INVALID_PARAM1, "hold time must be >= 0"
                if not (math.isfinite(item.param2) and item.param2 >= 0.0):
                    return _INVALID_PARAM2, "acceptance radius must be >= 0"
        elif frame not in _NON_POSITIONAL_FRAMES:
            return _UNSUPPORTED_FRAME, f"frame {frame} not supported"
        if command == 178:
            if item.param1 not in (0.0, 1.0):
                return _INVALID_PARAM1, "speed type must be 0 or 1"
            if not math.isfinite(item.param2):
                return _INVALID_PARAM2, "speed must be a number"
        if command == 177 and not (math.isfinite(item.param1) and item.param1 >= 0.0):
            return _INVALID_PARAM1, "jump target must be >= 0"
        return _ACCEPTED, None
    if mission_type == FENCE:
        if command not in _FENCE_VERTEX | _FENCE_CIRCLE | {_FENCE_RETURN}:
            return _UNSUPPORTED, f"command {command} is not a fence item"
        if frame not in _GLOBAL_FRAMES:
            return _UNSUPPORTED_FRAME, f"frame {frame} not supported"
        result = _check_position(item, check_z=command == _FENCE_RETURN)
        if result[0] != _ACCEPTED:
            return result
        if command in _FENCE_CIRCLE and not (math.isfinite(item.param1) and item.param1 > 0.0):
            return _INVALID_PARAM1, "circle radius must be > 0"
        if command in _FENCE_VERTEX and not (item.param1 >= 3.0 and float(item.param1).is_integer()):
            return _INVALID_PARAM1, "polygon needs >= 3 vertices"
        return _ACCEPTED, None
    if mission_type == RALLY:
        if command != _RALLY_POINT:
            return _UNSUPPORTED, f"command {command} is not a rally point"
        if frame not in _GLOBAL_FRAMES:
            return _UNSUPPORTED_FRAME, f"frame {frame} not supported"
        result = _check_position(item)
        if result[0] != _ACCEPTED:
            return result
        if not -32768.0 <= item.z <= 32767.0:
            return _INVALID_PARAM7, "altitude out of range"
        return _ACCEPTED, None
    return _UNSUPPORTED, f"mission type {mission_type} not supported"


def _check_position(item: MissionItem, check_z: bool = True) -> tuple[int, str | None]:
    if not -900_000_000 <= item.x <= 900_000_000:
        return _INVALID_X, "latitude out of range"
    if not -1_800_000_000 <= item.y <= 1_800_000_000:
        return _INVALID_Y, "longitude out of range"
    if check_z and not math.isfinite(item.z):
        return _INVALID_PARAM7, "altitude must be a number"
    return _ACCEPTED, None


def validate_items(items: Iterable[MissionItem], mission_type: int, complete: bool) -> tuple[int, int, str | None]:
    """Check a list: (result, offending seq, reason); a ``complete`` list must close its polygons."""
    open_command, open_count, remaining, returns = 0, 0.0, 0, 0
    last_seq = -1
    for item in items:
        last_seq = item.seq
        result, reason = validate_item(item, mission_type)
        if result != _ACCEPTED:
            return result, item.seq, reason
        if mission_type != FENCE:
            continue
        if remaining > 0:
            if item.command != open_command or item.param1 != open_count:
                return _INVALID_PARAM1, item.seq, "polygon vertex count changes mid-polygon"
            remaining -= 1
        elif item.command in _FENCE_VERTEX:
            open_command, open_count, remaining = item.command, item.param1, int(item.param1) - 1
        elif item.command == _FENCE_RETURN:
            returns += 1
            if returns > 1:
                return _ERROR, item.seq, "more than one fence return point"
    if complete and remaining > 0:
        return _INVALID_PARAM1, last_seq, "polygon has too few vertices"
    return _ACCEPTED, -1, None


def plan_id(items: Iterable[MissionItem]) -> int:
    """An opaque id that changes whenever the list changes (CRC32, never 0 for a non-empty list)."""
    crc = 0
    count = 0
    for it in items:
        count += 1
        packed = struct.pack(
            "<HBHBBffffiif",
            it.seq,
            it.frame,
            it.command,
            it.current,
            it.autocontinue,
            it.param1,
            it.param2,
            it.param3,
            it.param4,
            it.x,
            it.y,
            it.z,
        )
        crc = zlib.crc32(packed, crc)
    if count == 0:
        return 0
    return crc or 1


@dataclass(slots=True)
class _Upload:
    peer: tuple[int, int]
    mission_type: int
    count: int
    items: list[MissionItem]
    last_receive_s: float  # the count, then each accepted item (timelast_receive_ms)
    last_request_s: float  # the last MISSION_REQUEST_INT sent (timelast_request_ms)


class MissionServer:
    """Mission, fence and rally stores with their transfer state machines and the mission's progress.

    Parameters
    ----------
    config
        Fixed behaviour (home at seq 0, limits, retry timing).
    home_item
        Builds the home item (seq 0) for an empty ArduPilot mission from the current home.
    to_local
        (lat_deg, lon_deg) -> (north_m, east_m), for the sequencer's position checks.
    """

    def __init__(
        self, config: MissionConfig, home_item: Callable[[], MissionItem], to_local: ToLocal | None = None
    ) -> None:
        self._config = config
        self._home_item = home_item
        self._stores: dict[int, tuple[MissionItem, ...]] = {MISSION: (), FENCE: (), RALLY: ()}
        self._ids: dict[int, int] = {MISSION: 0, FENCE: 0, RALLY: 0}
        self._uploads: dict[int, _Upload] = {}
        self.texts: list[tuple[int, str]] = []  # STATUSTEXTs to send (severity, text), drained by the owner
        self.sequencer = Sequencer(config.home_at_zero, to_local or (lambda lat, lon: (0.0, 0.0)))

    # --- stores --------------------------------------------------------------------------------

    def items(self, mission_type: int) -> tuple[MissionItem, ...]:
        """The stored items of one type."""
        return self._stores[mission_type]

    def plan_id(self, mission_type: int) -> int:
        """The opaque id of the stored list of one type (0 when empty)."""
        return self._ids[mission_type]

    def replace(self, mission_type: int, items: Iterable[MissionItem]) -> None:
        """Store a whole list (e.g. a preloaded plan) after validating it; :class:`PlanError` if invalid."""
        numbered = tuple(item.with_seq(i) for i, item in enumerate(items))
        result, seq, reason = validate_items(numbered, mission_type, complete=True)
        if result != _ACCEPTED:
            msg = f"{_TYPE_NAMES.get(mission_type, mission_type)} item {seq}: {reason}"
            raise PlanError(msg)
        self._swap(mission_type, numbered)

    def _swap(self, mission_type: int, items: tuple[MissionItem, ...]) -> None:
        self._stores[mission_type] = items
        self._ids[mission_type] = plan_id(items)
        if mission_type == MISSION:
            self.sequencer.load(items)

    def _download(self, mission_type: int) -> tuple[MissionItem, ...]:
        items = self._stores[mission_type]
        if mission_type == MISSION and self._config.home_at_zero and not items:
            return (self._home_item().with_seq(0),)
        return items

    # --- protocol -------------------------------------------------------------------------------

    def handle(self, message: Message, now_s: float) -> list[Message]:  # noqa: PLR0911 - dispatch
        """Answer one mission-protocol message addressed to this autopilot."""
        msg_id = message.get_msgId()
        peer = (message.get_srcSystem(), message.get_srcComponent())
        mission_type = int(getattr(message, "mission_type", 0))
        if msg_id == mavlink.MAVLINK_MSG_ID_MISSION_COUNT:
            return self._on_count(peer, mission_type, int(message.count), now_s)
        if msg_id in (mavlink.MAVLINK_MSG_ID_MISSION_ITEM_INT, mavlink.MAVLINK_MSG_ID_MISSION_ITEM):
            return self._on_item(peer, codec.mission_item_from_message(message), now_s)
        if msg_id in _DOWNLOAD_IDS and mission_type in self._uploads:
            return [codec.mission_ack(*peer, _DENIED, mission_type)]  # someone is uploading this type
        if msg_id == mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_LIST:
            if mission_type not in self._stores:
                return [codec.mission_ack(*peer, _UNSUPPORTED, mission_type)]
            return [codec.mission_count(*peer, len(self._download(mission_type)), mission_type)]
        if msg_id in (mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_INT, mavlink.MAVLINK_MSG_ID_MISSION_REQUEST):
            if mission_type not in self._stores:
                return [codec.mission_ack(*peer, _UNSUPPORTED, mission_type)]
            items = self._download(mission_type)
            seq = int(message.seq)
            if 0 <= seq < len(items):
                return [codec.mission_item_int(*peer, items[seq])]
            return [codec.mission_ack(*peer, _INVALID_SEQUENCE, mission_type)]
        if msg_id == mavlink.MAVLINK_MSG_ID_MISSION_CLEAR_ALL:
            return self._on_clear(peer, mission_type)
        if msg_id == mavlink.MAVLINK_MSG_ID_MISSION_ACK:
            upload = self._uploads.get(mission_type)
            if upload is not None and upload.peer == peer and int(message.type) in self._config.ack_cancels:
                del self._uploads[mission_type]  # the ground station gave up (PX4)
            return []
        return []

    def tick(self, now_s: float) -> list[Message]:
        """Re-request the awaited item every ``retry_s``; cancel an upload silent for ``upload_timeout_s``."""
        if not self._uploads:
            return []
        out: list[Message] = []
        config = self._config
        for mission_type, upload in list(self._uploads.items()):
            if now_s - upload.last_receive_s > config.upload_timeout_s:
                del self._uploads[mission_type]
                out.append(codec.mission_ack(*upload.peer, _CANCELLED, mission_type))
                name = _TYPE_NAMES[mission_type]
                self.texts.append(
                    (_SEVERITY_WARNING, f"{name.capitalize()} upload timed out at item {len(upload.items)}")
                )
                continue
            if now_s - upload.last_request_s > config.retry_s:
                upload.last_request_s = now_s
                out.append(codec.mission_request_int(*upload.peer, len(upload.items), mission_type))
        return out

    def _on_count(self, peer: tuple[int, int], mission_type: int, count: int, now_s: float) -> list[Message]:
        if mission_type not in self._stores:
            return [codec.mission_ack(*peer, _UNSUPPORTED, mission_type)]
        running = self._uploads.get(mission_type)
        if running is not None and running.peer != peer:
            self.texts.append((_SEVERITY_WARNING, f"{_TYPE_NAMES[mission_type].capitalize()} upload busy: denied"))
            return [codec.mission_ack(*peer, _DENIED, mission_type)]
        if count > self._config.max_items:
            self._uploads.pop(mission_type, None)
            self.texts.append((_SEVERITY_WARNING, f"Mission upload: {count} items, max {self._config.max_items}"))
            return [codec.mission_ack(*peer, _NO_SPACE, mission_type)]
        if count <= 0:
            self._uploads.pop(mission_type, None)
            self._swap(mission_type, ())
            return [codec.mission_ack(*peer, _ACCEPTED, mission_type)]
        self._uploads[mission_type] = _Upload(peer, mission_type, count, [], now_s, now_s)
        if mission_type in self._config.stored_as_received:
            self._swap(mission_type, self._stores[mission_type][:count])  # truncate(packet)
        return [codec.mission_request_int(*peer, 0, mission_type)]

    def _on_item(self, peer: tuple[int, int], item: MissionItem, now_s: float) -> list[Message]:
        mission_type = item.mission_type
        upload = self._uploads.get(mission_type)
        if upload is None:
            return [codec.mission_ack(*peer, _ERROR, mission_type)]  # not receiving (a late or repeated item)
        if item.seq != len(upload.items):  # a duplicate or out of order: said so, nothing changes
            return [codec.mission_ack(*peer, _INVALID_SEQUENCE, mission_type)]
        if upload.peer != peer:
            return [codec.mission_ack(*peer, _DENIED, mission_type)]
        result, reason = validate_item(item, mission_type)
        if result == _ACCEPTED:
            result, _, reason = validate_items(
                [*upload.items, item], mission_type, complete=item.seq == upload.count - 1
            )
        if result != _ACCEPTED:
            del self._uploads[mission_type]
            name = _TYPE_NAMES[mission_type].capitalize()
            self.texts.append((_SEVERITY_WARNING, f"{name} item {item.seq} rejected: {reason}"))
            return [codec.mission_ack(*peer, result, mission_type)]
        upload.items.append(item)
        upload.last_receive_s = now_s
        if mission_type in self._config.stored_as_received:  # replace_item / append_item: stored at once
            stored = list(self._stores[mission_type])
            if item.seq < len(stored):
                stored[item.seq] = item
            else:
                stored.append(item)
            self._swap(mission_type, tuple(stored))
        if len(upload.items) < upload.count:
            upload.last_request_s = now_s
            return [codec.mission_request_int(*peer, len(upload.items), mission_type)]
        del self._uploads[mission_type]
        self._swap(mission_type, tuple(upload.items))
        return [codec.mission_ack(*peer, _ACCEPTED, mission_type)]

    def _on_clear(self, peer: tuple[int, int], mission_type: int) -> list[Message]:
        if self._uploads and (mission_type == _ALL_TYPES or mission_type in self._uploads):
            return [codec.mission_ack(*peer, _ERROR, mission_type)]  # handle_mission_clear_all: not while receiving
        if mission_type == _ALL_TYPES:
            for kind in self._stores:
                self._swap(kind, ())
        elif mission_type in self._stores:
            self._swap(mission_type, ())
        else:
            return [codec.mission_ack(*peer, _UNSUPPORTED, mission_type)]
        return [codec.mission_ack(*peer, _ACCEPTED, mission_type)]

    # --- progress ---------------------------------------------------------------------------------

    @property
    def total(self) -> int:
        """Number of mission items excluding a home at seq 0."""
        return self.sequencer.total

    @property
    def has_mission(self) -> bool:
        """Whether there is at least one item to run."""
        return self.sequencer.has_mission
