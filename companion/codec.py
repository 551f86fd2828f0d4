"""MAVLink encoding and decoding: the only module of the service that imports pymavlink.

pymavlink's generated ``ardupilotmega`` dialect (MAVLink 2 framing) is used purely as a codec: a
:class:`Decoder` per link turns bytes into :class:`Frame` values (the raw bytes kept for routing,
the header ids, the target ids, and -- for the messages the service reads -- one of our own frozen
message types); an :class:`Encoder` per source identity packs the messages the service sends.
Units are converted here and only here: degE7, cdeg, cm/s and milliseconds become degrees, radians,
metres per second and seconds.

Speed (the service sits on a lockstep loop): pymavlink's parser and ``pack`` cost 10-25 us per message
here, more than everything else the service does per message. So the :class:`Decoder` splits frames
itself (MAVLink 1 and 2, signed or not; a datagram as a unit, a stream in any split), checks each
frame's CRC with the dialect's CRC_EXTRA, reads the target ids at their wire offsets, and decodes only
the messages the service reads: the per-period ones (GLOBAL_POSITION_INT, ATTITUDE, HEARTBEAT,
COMMAND_ACK, MISSION_CURRENT, GPS_RAW_INT) straight from the payload with the dialect's own ``struct``
layout, the rare ones through pymavlink's public ``decode``. Everything else is forwarded as raw bytes,
never decoded. The :class:`Encoder` frames the per-period messages (NAMED_VALUE_FLOAT, COMMAND_LONG,
RC_CHANNELS_OVERRIDE) the same way, with the dialect's layouts. The CRC (CRC-16/MCRF4XX) is
``fastcrc``'s, a hard dependency. Sequence numbers count up per source identity.

The message types themselves live in :mod:`companion.messages` and are re-exported here, so the
service writes ``codec.Heartbeat`` and imports pymavlink nowhere else.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

from fastcrc import crc16 as _fastcrc16
from pymavlink.dialects.v20 import ardupilotmega as _mav

from companion import messages
from companion.messages import (
    Attitude,
    Command,
    CommandAck,
    EstimatorStatus,
    FileTransfer,
    GlobalPosition,
    GpsRaw,
    Heartbeat,
    HomePosition,
    Message,
    MissionAck,
    MissionClearAll,
    MissionCount,
    MissionCurrent,
    MissionItem,
    MissionRequest,
    MissionRequestList,
    MissionSetCurrent,
    NamedValueFloat,
    ParamRequestList,
    ParamRequestRead,
    ParamSet,
    ParamValue,
    RequestDataStream,
    StatusText,
)

__all__ = [
    "GLOBAL_FRAMES",
    "Attitude",
    "Command",
    "CommandAck",
    "Decoder",
    "Encoder",
    "EstimatorStatus",
    "FileTransfer",
    "Frame",
    "GlobalPosition",
    "GpsRaw",
    "Heartbeat",
    "HomePosition",
    "Message",
    "MissionAck",
    "MissionClearAll",
    "MissionCount",
    "MissionCurrent",
    "MissionItem",
    "MissionRequest",
    "MissionRequestList",
    "MissionSetCurrent",
    "NamedValueFloat",
    "ParamRequestList",
    "ParamRequestRead",
    "ParamSet",
    "ParamValue",
    "RequestDataStream",
    "StatusText",
]

# --- numbers the rest of the service uses (re-exported so nobody else imports pymavlink) ----------
MAV_TYPE_ONBOARD_CONTROLLER = _mav.MAV_TYPE_ONBOARD_CONTROLLER
MAV_TYPE_GCS = _mav.MAV_TYPE_GCS
MAV_AUTOPILOT_INVALID = _mav.MAV_AUTOPILOT_INVALID
MAV_AUTOPILOT_ARDUPILOTMEGA = _mav.MAV_AUTOPILOT_ARDUPILOTMEGA
MAV_STATE_STANDBY = _mav.MAV_STATE_STANDBY
MAV_STATE_ACTIVE = _mav.MAV_STATE_ACTIVE
MAV_STATE_CRITICAL = _mav.MAV_STATE_CRITICAL
MAV_MODE_FLAG_SAFETY_ARMED = messages.MAV_MODE_FLAG_SAFETY_ARMED
MAV_RESULT_ACCEPTED = _mav.MAV_RESULT_ACCEPTED
MAV_RESULT_UNSUPPORTED = _mav.MAV_RESULT_UNSUPPORTED
MAV_RESULT_DENIED = _mav.MAV_RESULT_DENIED
MAV_RESULT_IN_PROGRESS = _mav.MAV_RESULT_IN_PROGRESS
MAV_MISSION_ACCEPTED = _mav.MAV_MISSION_ACCEPTED
MAV_MISSION_TYPE_MISSION = _mav.MAV_MISSION_TYPE_MISSION
MAV_MISSION_TYPE_FENCE = _mav.MAV_MISSION_TYPE_FENCE
MAV_MISSION_TYPE_RALLY = _mav.MAV_MISSION_TYPE_RALLY
MAV_MISSION_TYPE_ALL = _mav.MAV_MISSION_TYPE_ALL
MISSION_STATE_PAUSED = 4
MAV_CMD_NAV_WAYPOINT = _mav.MAV_CMD_NAV_WAYPOINT
MAV_CMD_NAV_RETURN_TO_LAUNCH = _mav.MAV_CMD_NAV_RETURN_TO_LAUNCH
MAV_CMD_DO_CHANGE_SPEED = _mav.MAV_CMD_DO_CHANGE_SPEED
MAV_CMD_NAV_FENCE_RETURN_POINT = 5000
MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION = 5001
MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION = 5002
MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION = 5003
MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION = 5004
MAV_CMD_NAV_RALLY_POINT = 5100
MAV_CMD_DO_SET_SERVO = _mav.MAV_CMD_DO_SET_SERVO
MAV_CMD_DO_SET_ACTUATOR = 187
MAV_CMD_DO_SET_MISSION_CURRENT = 224
MAV_CMD_REQUEST_MESSAGE = 512
MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES = 520
MAV_CMD_SET_MESSAGE_INTERVAL = 511
MAV_CMD_DO_SET_MODE = _mav.MAV_CMD_DO_SET_MODE
#: POSITION_TARGET_TYPEMASK with velocity, acceleration, yaw and yaw rate ignored: a position setpoint.
POSITION_ONLY_MASK = 0b110111111000
_FRAME_GLOBAL_RELATIVE_ALT_INT = 6
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = _mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
MSG_ID_AUTOPILOT_VERSION = _mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION
MSG_ID_HOME_POSITION = _mav.MAVLINK_MSG_ID_HOME_POSITION
MSG_ID_HEARTBEAT = _mav.MAVLINK_MSG_ID_HEARTBEAT
MSG_ID_GLOBAL_POSITION_INT = _mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
MSG_ID_ATTITUDE = _mav.MAVLINK_MSG_ID_ATTITUDE
MSG_ID_EKF_STATUS_REPORT = _mav.MAVLINK_MSG_ID_EKF_STATUS_REPORT
MSG_ID_NAV_CONTROLLER_OUTPUT = _mav.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT
MAV_SEVERITY_CRITICAL = _mav.MAV_SEVERITY_CRITICAL
MAV_SEVERITY_ERROR = _mav.MAV_SEVERITY_ERROR
MAV_SEVERITY_WARNING = _mav.MAV_SEVERITY_WARNING
MAV_SEVERITY_NOTICE = _mav.MAV_SEVERITY_NOTICE
MAV_SEVERITY_INFO = _mav.MAV_SEVERITY_INFO
#: Capabilities the companion's own AUTOPILOT_VERSION advertises: MAVLINK2 | PARAM_ENCODE_C_CAST.
COMPANION_CAPABILITIES = _mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | 131072

#: Frames whose x/y are degE7 integers in MISSION_ITEM_INT (QGC and MAVSDK scale 0 and 3 too).
GLOBAL_FRAMES = frozenset({0, 3, 5, 6})
STATUSTEXT_LENGTH = 50
_DEG_E7 = 1e-7
_CDEG_TO_RAD = math.pi / 18000.0
if _mav.MAV_MODE_FLAG_SAFETY_ARMED != MAV_MODE_FLAG_SAFETY_ARMED:  # pragma: no cover - another dialect
    _MSG = f"companion.messages: MAV_MODE_FLAG_SAFETY_ARMED is {_mav.MAV_MODE_FLAG_SAFETY_ARMED} in this dialect"
    raise ImportError(_MSG)


class Frame(NamedTuple):
    """One received MAVLink frame (a named tuple: one is made per frame received, so it must be cheap).

    Attributes
    ----------
    raw
        The bytes exactly as received (routers forward these, never a re-encoding).
    msg_id
        The MAVLink message id.
    src_system, src_component
        Header ids of the sender.
    target_system, target_component
        The message's target fields; 0 when it has none (broadcast).
    message
        Our typed view of it, or ``None`` for messages the service does not read.
    """

    raw: bytes
    msg_id: int
    src_system: int
    src_component: int
    target_system: int
    target_component: int
    message: Message | None

    @property
    def incompat_flags(self) -> int:
        """The frame's MAVLink 2 incompat flags (0x01: signed; no other bit passes the decoder); 0 for MAVLink 1."""
        raw = self.raw
        return raw[2] if raw[0] == _MAGIC_V2 else 0

    @property
    def is_signed(self) -> bool:
        """Whether the frame carries a MAVLink 2 signature (not checked here: the decoder holds no key)."""
        return bool(self.incompat_flags & _SIGNED)


def _heartbeat(m: Any) -> Heartbeat:  # noqa: ANN401 - pymavlink messages are untyped
    return Heartbeat(m.type, m.autopilot, m.base_mode, m.custom_mode, m.system_status)


def _global_position(m: Any) -> GlobalPosition:  # noqa: ANN401
    heading = None if m.hdg == 65535 else m.hdg * _CDEG_TO_RAD
    return GlobalPosition(m.time_boot_ms * 1e-3, m.lat * _DEG_E7, m.lon * _DEG_E7, m.vx * 0.01, m.vy * 0.01, heading)


def _attitude(m: Any) -> Attitude:  # noqa: ANN401
    return Attitude(m.time_boot_ms * 1e-3, m.yaw, m.yawspeed)


def _mission_item(m: Any) -> MissionItem:  # noqa: ANN401
    return MissionItem(
        m.seq, m.frame, m.command, m.param1, m.param2, m.param3, m.param4, m.x, m.y, m.z, m.mission_type,
        m.current, m.autocontinue,
    )  # fmt: skip


def _command_long(m: Any) -> Command:  # noqa: ANN401
    params = (m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7)
    return Command(m.command, params, m.confirmation)


def _command_int(m: Any) -> Command:  # noqa: ANN401
    params = (m.param1, m.param2, m.param3, m.param4, float(m.x), float(m.y), m.z)
    return Command(m.command, params, 0, is_int=True, frame=m.frame)


_CONVERTERS: dict[int, Callable[[Any], Message]] = {
    _mav.MAVLINK_MSG_ID_HEARTBEAT: _heartbeat,
    _mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: _global_position,
    _mav.MAVLINK_MSG_ID_ATTITUDE: _attitude,
    _mav.MAVLINK_MSG_ID_GPS_RAW_INT: lambda m: GpsRaw(m.fix_type),
    _mav.MAVLINK_MSG_ID_HOME_POSITION: lambda m: HomePosition(m.latitude * _DEG_E7, m.longitude * _DEG_E7),
    _mav.MAVLINK_MSG_ID_MISSION_COUNT: lambda m: MissionCount(m.count, m.mission_type),
    _mav.MAVLINK_MSG_ID_MISSION_ITEM_INT: _mission_item,
    _mav.MAVLINK_MSG_ID_MISSION_REQUEST_INT: lambda m: MissionRequest(m.seq, m.mission_type),
    _mav.MAVLINK_MSG_ID_MISSION_REQUEST: lambda m: MissionRequest(m.seq, m.mission_type),
    _mav.MAVLINK_MSG_ID_MISSION_REQUEST_LIST: lambda m: MissionRequestList(m.mission_type),
    _mav.MAVLINK_MSG_ID_MISSION_ACK: lambda m: MissionAck(m.type, m.mission_type),
    _mav.MAVLINK_MSG_ID_MISSION_CLEAR_ALL: lambda m: MissionClearAll(m.mission_type),
    _mav.MAVLINK_MSG_ID_MISSION_CURRENT: lambda m: MissionCurrent(m.seq, m.total, m.mission_state),
    _mav.MAVLINK_MSG_ID_MISSION_SET_CURRENT: lambda m: MissionSetCurrent(m.seq),
    _mav.MAVLINK_MSG_ID_COMMAND_LONG: _command_long,
    _mav.MAVLINK_MSG_ID_COMMAND_INT: _command_int,
    _mav.MAVLINK_MSG_ID_COMMAND_ACK: lambda m: CommandAck(m.command, m.result),
    _mav.MAVLINK_MSG_ID_PARAM_REQUEST_LIST: lambda m: ParamRequestList(),
    _mav.MAVLINK_MSG_ID_PARAM_REQUEST_READ: lambda m: ParamRequestRead(m.param_id, m.param_index),
    _mav.MAVLINK_MSG_ID_PARAM_SET: lambda m: ParamSet(m.param_id, m.param_value, m.param_type),
    _mav.MAVLINK_MSG_ID_PARAM_VALUE: lambda m: ParamValue(m.param_id, float(m.param_value), m.param_type),
    _mav.MAVLINK_MSG_ID_STATUSTEXT: lambda m: StatusText(m.severity, m.text),
    _mav.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: lambda m: NamedValueFloat(str(m.name), float(m.value)),
    _mav.MAVLINK_MSG_ID_FILE_TRANSFER_PROTOCOL: lambda m: FileTransfer(bytes(m.payload)),
    _mav.MAVLINK_MSG_ID_EKF_STATUS_REPORT: lambda m: EstimatorStatus(m.flags, px4=False),
    _mav.MAVLINK_MSG_ID_ESTIMATOR_STATUS: lambda m: EstimatorStatus(m.flags, px4=True),
    _mav.MAVLINK_MSG_ID_REQUEST_DATA_STREAM: lambda m: RequestDataStream(
        m.req_stream_id, m.req_message_rate, m.start_stop
    ),
}


_TYPE_SIZES = {
    "char": 1,
    "uint8_t": 1,
    "int8_t": 1,
    "uint16_t": 2,
    "int16_t": 2,
    "uint32_t": 4,
    "int32_t": 4,
    "float": 4,
    "uint64_t": 8,
    "int64_t": 8,
    "double": 8,
}


def _field_index(cls: Any, name: str) -> int:  # noqa: ANN401
    return int(cls.ordered_fieldnames.index(name))


_GP = _mav.MAVLink_global_position_int_message
_GP_T, _GP_LAT, _GP_LON, _GP_VX, _GP_VY, _GP_HDG = (
    _field_index(_GP, n) for n in ("time_boot_ms", "lat", "lon", "vx", "vy", "hdg")
)
_AT = _mav.MAVLink_attitude_message
_AT_T, _AT_YAW, _AT_YAWSPEED = (_field_index(_AT, n) for n in ("time_boot_ms", "yaw", "yawspeed"))
_HB = _mav.MAVLink_heartbeat_message
_HB_FIELDS = tuple(_field_index(_HB, n) for n in ("type", "autopilot", "base_mode", "custom_mode", "system_status"))
_CA = _mav.MAVLink_command_ack_message
_CA_COMMAND, _CA_RESULT = (_field_index(_CA, n) for n in ("command", "result"))
_MC = _mav.MAVLink_mission_current_message
_MC_FIELDS = tuple(_field_index(_MC, n) for n in ("seq", "total", "mission_state"))
_GR_FIX = _field_index(_mav.MAVLink_gps_raw_int_message, "fix_type")


def _fast_global_position(t: tuple[Any, ...]) -> GlobalPosition:
    hdg = t[_GP_HDG]
    return GlobalPosition(
        t[_GP_T] * 1e-3,
        t[_GP_LAT] * _DEG_E7,
        t[_GP_LON] * _DEG_E7,
        t[_GP_VX] * 0.01,
        t[_GP_VY] * 0.01,
        None if hdg == 65535 else hdg * _CDEG_TO_RAD,
    )


def _fast_heartbeat(t: tuple[Any, ...]) -> Heartbeat:
    return Heartbeat(*(t[i] for i in _HB_FIELDS))


#: Messages decoded straight from the payload tuple (the per-period ones).
_FAST: dict[int, Callable[[tuple[Any, ...]], Message]] = {
    _mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: _fast_global_position,
    _mav.MAVLINK_MSG_ID_ATTITUDE: lambda t: Attitude(t[_AT_T] * 1e-3, t[_AT_YAW], t[_AT_YAWSPEED]),
    _mav.MAVLINK_MSG_ID_HEARTBEAT: _fast_heartbeat,
    _mav.MAVLINK_MSG_ID_COMMAND_ACK: lambda t: CommandAck(t[_CA_COMMAND], t[_CA_RESULT]),
    _mav.MAVLINK_MSG_ID_MISSION_CURRENT: lambda t: MissionCurrent(*(t[i] for i in _MC_FIELDS)),
    _mav.MAVLINK_MSG_ID_GPS_RAW_INT: lambda t: GpsRaw(t[_GR_FIX]),
}


class _Layout(NamedTuple):
    """What the decoder needs to know of a message id, from the dialect (unpacked as a plain tuple)."""

    crc_extra: bytes
    wire_size: int
    target_system: int  # byte offset in the payload, -1 if none
    target_component: int
    unpack: Callable[[bytes], tuple[Any, ...]]
    fast: Callable[[tuple[Any, ...]], Message] | None  # decodes the unpacked payload, or
    convert: Callable[[Any], Message] | None  # converts pymavlink's decoding of the frame, or neither


def _layout(cls: Any) -> _Layout:  # noqa: ANN401 - a pymavlink message class
    types = dict(zip(cls.fieldnames, cls.fieldtypes, strict=True))
    offsets: dict[str, int] = {}
    offset = 0
    for name, count in zip(cls.ordered_fieldnames, cls.array_lengths, strict=True):
        offsets[name] = offset
        offset += _TYPE_SIZES[types[name]] * max(1, count)
    fast = _FAST.get(cls.id)
    return _Layout(
        bytes((cls.crc_extra,)),
        cls.unpacker.size,
        offsets.get("target_system", -1),
        offsets.get("target_component", -1),
        cls.unpacker.unpack,
        fast,
        None if fast is not None else _CONVERTERS.get(cls.id),
    )


_LAYOUTS: dict[int, _Layout] = {msg_id: _layout(cls) for msg_id, cls in _mav.mavlink_map.items()}

_crc16 = _fastcrc16.mcrf4xx  # CRC-16/MCRF4XX, MAVLink's "X.25" checksum, in C

_MAGIC_V2 = 0xFD
_MAGIC_V1 = 0xFE
_SIGNED = 0x01
_SIGNATURE_LEN = 13
#: The MAVLink 2 incompat flags this decoder understands: only SIGNED is defined. A frame with any other
#: bit set is rejected like a bad CRC (pymavlink rejects it too: "invalid incompat_flags"); this is the
#: one place that decides which flags pass.
_KNOWN_INCOMPAT_FLAGS = _SIGNED
_UNKNOWN_INCOMPAT_FLAGS = 0xFF & ~_KNOWN_INCOMPAT_FLAGS
_V2_SIGNED_OVERHEAD = 12 + _SIGNATURE_LEN  # header, CRC and signature


def _next_magic(buf: bytes, start: int) -> int:
    """Index of the next MAVLink start byte at or after ``start`` (``len(buf)`` if none)."""
    v2 = buf.find(b"\xfd", start)
    v1 = buf.find(b"\xfe", start)
    if v2 < 0:
        return len(buf) if v1 < 0 else v1
    return v2 if v1 < 0 or v2 < v1 else v1


class Decoder:
    """Bytes from one link -> :class:`Frame` values (one decoder per link: parsing keeps state).

    Parameters
    ----------
    datagrams
        The link delivers datagrams (UDP; :attr:`companion.link.Link.datagrams`): every :meth:`feed`
        is one whole datagram, and a frame never spans two. ``False`` for a byte stream (serial, TCP),
        where a frame may arrive in any number of pieces.

    Notes
    -----
    The framing rule, the same in both modes, is MAVLink's: a frame starts with ``0xFD`` (MAVLink 2,
    header 10 bytes, plus a 13-byte signature when incompat flag 0x01 is set) or ``0xFE`` (MAVLink 1,
    header 6 bytes) and its length byte gives its size. A frame of a message id the dialect knows is
    accepted when its CRC (with the id's CRC_EXTRA) matches; one of an id it does not know has no CRC
    to check, so it is believed only when a start byte follows it (or the datagram ends there) and is
    then returned with ``message=None``, to be routed. A frame with an incompat flag other than SIGNED,
    a bad CRC, or an unknown id followed by something else is rejected: it is counted in
    :attr:`bad_frames`, only its start byte is skipped, and parsing resumes at the next start byte
    (which may lie inside it: a corrupt length byte must not swallow the frames behind it). Bytes
    that are in no returned frame are counted in :attr:`dropped_bytes`.

    The modes differ only at the end of the input. A stream keeps an incomplete frame (or an unknown
    id that may still be followed by a start byte) for the next :meth:`feed`, so the frames returned
    never depend on how the stream was split into reads. A datagram is a unit: a frame that does not
    end inside it can never be completed and is rejected like any other bad frame, so a stray
    fragment such as ``FD C8 00`` holds back nothing, and nothing is carried into the next datagram.

    A frame whose CRC is right but that pymavlink cannot decode (a message read through pymavlink)
    is still returned, with ``message=None``, and counted in :attr:`undecoded_frames`.
    """

    def __init__(self, datagrams: bool = False) -> None:
        self._mav = _mav.MAVLink(None)  # decode() only, for the messages read through pymavlink
        self._datagrams = datagrams
        self._rest = b""
        self.bad_frames = 0
        self.dropped_bytes = 0
        self.undecoded_frames = 0

    @property
    def datagrams(self) -> bool:
        """Whether every :meth:`feed` is one whole datagram."""
        return self._datagrams

    @property
    def buffered_bytes(self) -> int:
        """Bytes of a stream kept for the next :meth:`feed` (the start of a frame; always 0 for datagrams)."""
        return len(self._rest)

    def feed(self, data: bytes) -> list[Frame]:  # noqa: PLR0912, PLR0915 - one frame-splitting loop, inlined
        """Parse ``data`` (a datagram, or any piece of a stream); return the complete, valid frames in it."""
        buf = self._rest + data if self._rest else bytes(data)
        n = len(buf)
        i = 0
        frames: list[Frame] = []
        layouts = _LAYOUTS
        datagrams = self._datagrams
        while i < n:
            magic = buf[i]
            left = n - i
            # size: the whole frame's, once its header is there (n + 1 until then: more than is left)
            if magic == _MAGIC_V2:
                size = buf[i + 1] + (_V2_SIGNED_OVERHEAD if buf[i + 2] & _SIGNED else 12) if left > 11 else n + 1
                if left >= size:
                    head = 10
                    bad_flags = buf[i + 2] & _UNKNOWN_INCOMPAT_FLAGS
                    msg_id = buf[i + 7] | (buf[i + 8] << 8) | (buf[i + 9] << 16)
                    src_system, src_component = buf[i + 5], buf[i + 6]
            elif magic == _MAGIC_V1:
                size = buf[i + 1] + 8 if left > 7 else n + 1
                if left >= size:
                    head = 6
                    bad_flags = 0
                    msg_id = buf[i + 5]
                    src_system, src_component = buf[i + 3], buf[i + 4]
            else:  # not a frame: skip to the next start byte
                j = _next_magic(buf, i)
                self.dropped_bytes += j - i
                i = j
                continue
            if left >= size:  # the whole frame is there
                layout = layouts.get(msg_id)
                if bad_flags:
                    pass  # rejected below
                elif layout is not None:
                    crc_extra, wire_size, ts_at, tc_at, unpack, fast, convert = layout
                    raw = buf[i : i + size]
                    end = head + buf[i + 1]
                    if raw[end] | (raw[end + 1] << 8) == _crc16(crc_extra, _crc16(raw[1:end], 0xFFFF)):
                        i += size
                        payload = raw[head:end]
                        if end - head < wire_size:
                            payload += bytes(wire_size - end + head)  # MAVLink 2 trims trailing zeros
                        typed: Message | None = None
                        try:
                            if fast is not None:
                                typed = fast(unpack(payload[:wire_size]))
                            elif convert is not None:
                                typed = convert(self._mav.decode(bytearray(raw)))
                        except (AttributeError, TypeError, ValueError, struct.error, _mav.MAVError):
                            self.undecoded_frames += 1
                        frames.append(
                            Frame(
                                raw,
                                msg_id,
                                src_system,
                                src_component,
                                payload[ts_at] if ts_at >= 0 else 0,
                                payload[tc_at] if tc_at >= 0 else 0,
                                typed,
                            )
                        )
                        continue
                elif i + size == n and not datagrams:
                    break  # an unknown id at the end of what a stream has sent so far: the next byte decides
                elif i + size == n or buf[i + size] == _MAGIC_V2 or buf[i + size] == _MAGIC_V1:
                    # An unknown id, believed as a frame starts right after it (or the datagram ends with it).
                    frames.append(Frame(buf[i : i + size], msg_id, src_system, src_component, 0, 0, None))
                    i += size
                    continue
            elif not datagrams:
                break  # the rest of the frame comes with the next piece of the stream
            # Rejected (a datagram's incomplete frame too): skip its start byte only.
            self.bad_frames += 1
            j = _next_magic(buf, i + 1)
            self.dropped_bytes += j - i
            i = j
        self._rest = buf[i:] if i < n else b""
        return frames


def _text(value: str, size: int) -> bytes:
    return value.encode("utf-8")[:size]


class Encoder:
    """Packs the messages the service sends, from one source identity (system id, component id).

    The system id may change (it is latched from the autopilot's heartbeat): assign
    :attr:`system_id`.
    """

    def __init__(self, system_id: int, component_id: int) -> None:
        self._mav = _mav.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        # per message id, for each sequence number: the header's bytes from the sequence number on
        # (seq, system, component, id): a frame's fixed part, built once per identity
        self._heads: dict[int, list[bytes]] = {}

    @property
    def system_id(self) -> int:
        """The source system id of the packed frames."""
        return int(self._mav.srcSystem)

    @system_id.setter
    def system_id(self, value: int) -> None:
        self._mav.srcSystem = value
        self._heads.clear()

    @property
    def component_id(self) -> int:
        """The source component id of the packed frames."""
        return int(self._mav.srcComponent)

    def _pack(self, message: Any) -> bytes:  # noqa: ANN401
        mav = self._mav
        frame = bytes(message.pack(mav))
        mav.seq = (mav.seq + 1) & 0xFF
        return frame

    def _frame(self, msg_id: int, crc_extra: bytes, payload: bytes) -> bytes:
        """A MAVLink 2 frame around a payload in the dialect's wire layout (trailing zeros trimmed)."""
        return self._trimmed(msg_id, crc_extra, payload.rstrip(b"\0") or b"\0")

    def _trimmed(self, msg_id: int, crc_extra: bytes, payload: bytes) -> bytes:
        """:meth:`_frame` for a payload already without trailing zeros (MAVLink 2 sends at least one byte).

        The header is the length's prefix (start byte, length, flags 0) and the identity's precomputed
        bytes for this sequence number; the CRC runs on from the prefix's precomputed CRC.
        """
        mav = self._mav
        seq: int = mav.seq
        mav.seq = (seq + 1) & 0xFF
        heads = self._heads.get(msg_id)
        if heads is None:
            heads = self._heads[msg_id] = _heads(mav.srcSystem, mav.srcComponent, msg_id)
        body = heads[seq] + payload
        length = len(payload)
        crc: int = _crc16(crc_extra, _crc16(body, _PREFIX_CRC[length]))
        return _PREFIX[length] + body + crc.to_bytes(2, "little")

    def heartbeat(self, system_status: int) -> bytes:
        """HEARTBEAT of an onboard controller (type 18, autopilot INVALID, modes 0)."""
        return self._pack(
            _mav.MAVLink_heartbeat_message(MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID, 0, 0, system_status, 3)
        )

    def gcs_heartbeat(self) -> bytes:
        """HEARTBEAT of a ground station (for the RC override identity and test peers)."""
        return self._pack(_mav.MAVLink_heartbeat_message(MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID, 0, 0, 4, 3))

    def statustext(self, severity: int, text: str, chunk_id: int = 0, chunk_seq: int = 0) -> bytes:
        """STATUSTEXT; ``text`` must already fit 50 bytes (see :mod:`companion.statustext`)."""
        return self._pack(
            _mav.MAVLink_statustext_message(severity, _text(text, STATUSTEXT_LENGTH), chunk_id, chunk_seq)
        )

    def named_value_float(self, time_s: float, name: str, value: float) -> bytes:
        """NAMED_VALUE_FLOAT with ``time_boot_ms`` from the FC clock."""
        time_ms = int(time_s * 1000.0)
        if not 0 <= time_ms <= 0xFFFFFFFF:
            time_ms = max(0, min(time_ms, 0xFFFFFFFF))
        name_bytes = _NVF_NAMES.get(name)
        if name_bytes is None:
            name_bytes = _nvf_name(name)
        if name_bytes:  # wire order: time_boot_ms, value, name; the name's last byte is the payload's last
            return self._trimmed(_NVF_ID, _NVF_EXTRA, _NVF_HEAD(time_ms, value) + name_bytes)
        return self._frame(_NVF_ID, _NVF_EXTRA, _NVF_PACK(time_ms, value, _text(name, 10)))

    def command_long(
        self, target_system: int, target_component: int, command: int, params: Sequence[float], confirmation: int = 0
    ) -> bytes:
        """COMMAND_LONG with up to 7 params (missing ones are 0)."""
        # wire order: param1..param7, command, target_system, target_component, confirmation
        if len(params) == 2:  # DO_SET_SERVO (channel, PWM), three each control period
            p1, p2 = params
            payload = _COMMAND_LONG_PACK(
                float(p1), float(p2), 0.0, 0.0, 0.0, 0.0, 0.0, command, target_system, target_component, confirmation
            )
        else:
            p = [float(x) for x in params] + [0.0] * (7 - len(params))
            payload = _COMMAND_LONG_PACK(*p[:7], command, target_system, target_component, confirmation)
        return self._frame(_COMMAND_LONG_ID, _COMMAND_LONG_EXTRA, payload)

    def nav_controller_output(
        self, nav_bearing_deg: int, target_bearing_deg: int, wp_dist_m: int, speed_error_m_s: float, xtrack_m: float
    ) -> bytes:
        """NAV_CONTROLLER_OUTPUT of a surface vessel (roll, pitch and altitude error 0); the caller clamps the ints."""
        return self._pack(
            _mav.MAVLink_nav_controller_output_message(
                0.0, 0.0, nav_bearing_deg, target_bearing_deg, wp_dist_m, 0.0, speed_error_m_s, xtrack_m
            )
        )

    def command_ack(self, target_system: int, target_component: int, command: int, result: int) -> bytes:
        """COMMAND_ACK addressed to the sender of the command."""
        return self._pack(_mav.MAVLink_command_ack_message(command, result, 0, 0, target_system, target_component))

    def autopilot_version(self, flight_sw_version: int) -> bytes:
        """AUTOPILOT_VERSION of the companion component."""
        return self._pack(
            _mav.MAVLink_autopilot_version_message(
                COMPANION_CAPABILITIES, flight_sw_version, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 0, [0] * 18
            )
        )

    def mission_request_list(self, target_system: int, target_component: int, mission_type: int) -> bytes:
        """MISSION_REQUEST_LIST."""
        return self._pack(_mav.MAVLink_mission_request_list_message(target_system, target_component, mission_type))

    def mission_request_int(self, target_system: int, target_component: int, seq: int, mission_type: int) -> bytes:
        """MISSION_REQUEST_INT."""
        return self._pack(_mav.MAVLink_mission_request_int_message(target_system, target_component, seq, mission_type))

    def mission_ack(self, target_system: int, target_component: int, result: int, mission_type: int) -> bytes:
        """MISSION_ACK."""
        return self._pack(_mav.MAVLink_mission_ack_message(target_system, target_component, result, mission_type))

    def mission_count(self, target_system: int, target_component: int, count: int, mission_type: int) -> bytes:
        """MISSION_COUNT (an upload of ``count`` items)."""
        return self._pack(_mav.MAVLink_mission_count_message(target_system, target_component, count, mission_type))

    def mission_item_int(self, target_system: int, target_component: int, item: MissionItem) -> bytes:
        """MISSION_ITEM_INT carrying every field of ``item`` as it is."""
        return self._pack(
            _mav.MAVLink_mission_item_int_message(
                target_system, target_component, item.seq, item.frame, item.command, item.current,
                item.autocontinue, item.param1, item.param2, item.param3, item.param4, item.x, item.y, item.z,
                item.mission_type,
            )
        )  # fmt: skip

    def mission_item_reached(self, seq: int) -> bytes:
        """MISSION_ITEM_REACHED."""
        return self._pack(_mav.MAVLink_mission_item_reached_message(seq))

    def mission_set_current(self, target_system: int, target_component: int, seq: int) -> bytes:
        """MISSION_SET_CURRENT."""
        return self._pack(_mav.MAVLink_mission_set_current_message(target_system, target_component, seq))

    def set_position_target_global_int(
        self, target_system: int, target_component: int, time_s: float, lat_deg: float, lon_deg: float
    ) -> bytes:
        """SET_POSITION_TARGET_GLOBAL_INT of a position only (relative altitude 0; the rest ignored)."""
        time_ms = max(0, min(int(time_s * 1000.0), 0xFFFFFFFF)) if math.isfinite(time_s) else 0
        lat = max(-900_000_000, min(900_000_000, round(lat_deg * 1e7))) if math.isfinite(lat_deg) else 0
        lon = max(-1_800_000_000, min(1_800_000_000, round(lon_deg * 1e7))) if math.isfinite(lon_deg) else 0
        return self._pack(
            _mav.MAVLink_set_position_target_global_int_message(
                time_ms, target_system, target_component, _FRAME_GLOBAL_RELATIVE_ALT_INT, POSITION_ONLY_MASK,
                lat, lon, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
            )
        )  # fmt: skip

    def param_value(self, name: str, value: float, param_type: int, count: int, index: int) -> bytes:
        """PARAM_VALUE."""
        return self._pack(_mav.MAVLink_param_value_message(_text(name, 16), value, param_type, count, index))

    def param_request_read(self, target_system: int, target_component: int, name: str) -> bytes:
        """PARAM_REQUEST_READ by name (param_index -1: the name counts)."""
        return self._pack(_mav.MAVLink_param_request_read_message(target_system, target_component, _text(name, 16), -1))

    def file_transfer(self, target_system: int, target_component: int, payload: bytes) -> bytes:
        """FILE_TRANSFER_PROTOCOL with ``payload`` (at most 251 bytes, zero-padded)."""
        data = list(payload[:251]) + [0] * (251 - min(len(payload), 251))
        return self._pack(_mav.MAVLink_file_transfer_protocol_message(0, target_system, target_component, data))

    def rc_channels_override(self, target_system: int, target_component: int, channels: Sequence[int]) -> bytes:
        """RC_CHANNELS_OVERRIDE with 18 channel values (0/65535 conventions are the caller's)."""
        values = list(channels) + [0] * (18 - len(channels))
        # wire order: chan1..chan8, target_system, target_component, chan9..chan18
        payload = _RC_OVERRIDE_PACK(*values[:8], target_system, target_component, *values[8:18])
        return self._frame(_RC_OVERRIDE_ID, _RC_OVERRIDE_EXTRA, payload)


#: A MAVLink 2 header's first four bytes for each payload length (start byte, length, no flags), and their
#: CRC (the CRC covers the header from the length byte on).
_PREFIX = tuple(bytes((_MAGIC_V2, length, 0, 0)) for length in range(256))
_PREFIX_CRC = tuple(_crc16(prefix[1:], 0xFFFF) for prefix in _PREFIX)


def _heads(system_id: int, component_id: int, msg_id: int) -> list[bytes]:
    """The header's bytes from the sequence number on, for each of the 256 sequence numbers."""
    tail = bytes((system_id, component_id, msg_id & 0xFF, (msg_id >> 8) & 0xFF, msg_id >> 16))
    return [bytes((seq,)) + tail for seq in range(256)]


_NVF_NAMES: dict[str, bytes] = {}
"""NAMED_VALUE_FLOAT names as sent (at most 10 bytes); ``b""`` where the payload could end in zeros
(an empty name, or one ending in NUL), which the generic, trimming path then frames. Seven names are in use."""


def _nvf_name(name: str) -> bytes:
    raw = _text(name, 10)
    usable = raw if raw and raw[-1] != 0 else b""
    if len(_NVF_NAMES) < 256:
        _NVF_NAMES[name] = usable
    return usable


def _wire(cls: Any, order: Sequence[str]) -> tuple[int, bytes, Callable[..., bytes]]:  # noqa: ANN401
    """(id, CRC_EXTRA, pack) of a dialect message whose wire field order the encoder relies on."""
    if list(cls.ordered_fieldnames) != list(order):  # pragma: no cover - a different pymavlink dialect
        msg = f"{cls.msgname}: wire field order {cls.ordered_fieldnames} is not the expected {list(order)}"
        raise ImportError(msg)
    return int(cls.id), bytes((cls.crc_extra,)), cls.unpacker.pack


_NVF_ID, _NVF_EXTRA, _NVF_PACK = _wire(_mav.MAVLink_named_value_float_message, ("time_boot_ms", "value", "name"))
_NVF_HEAD = struct.Struct("<If").pack  # time_boot_ms, value: the name follows, unpadded
_COMMAND_LONG_ID, _COMMAND_LONG_EXTRA, _COMMAND_LONG_PACK = _wire(
    _mav.MAVLink_command_long_message,
    (*(f"param{k}" for k in range(1, 8)), "command", "target_system", "target_component", "confirmation"),
)
_RC_OVERRIDE_ID, _RC_OVERRIDE_EXTRA, _RC_OVERRIDE_PACK = _wire(
    _mav.MAVLink_rc_channels_override_message,
    (
        *(f"chan{k}_raw" for k in range(1, 9)),
        "target_system",
        "target_component",
        *(f"chan{k}_raw" for k in range(9, 19)),
    ),
)


def param_int(message: ParamValue, *, bytewise: bool) -> int | None:
    """An integer parameter's value from a PARAM_VALUE; ``None`` if it is not a finite whole number.

    PX4 (``bytewise``) puts the bytes of an INT32 parameter into the float field and says
    MAV_PARAM_TYPE_INT32 (``MavlinkParametersManager::send_param`` in PX4's ``mavlink_parameters.cpp``
    memcpy's the int; it advertises MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE); a REAL32 is the
    float itself. ArduPilot C-casts (PARAM_ENCODE_C_CAST): the float is the number.
    """
    value = message.value
    if bytewise and message.type != _mav.MAV_PARAM_TYPE_REAL32:
        return int(struct.unpack("<i", struct.pack("<f", value))[0])
    if not math.isfinite(value) or value != int(value):
        return None
    return int(value)


def crc_extra(msg_id: int) -> int | None:
    """The dialect's CRC_EXTRA byte of ``msg_id`` (what signing needs to redo a frame's CRC), ``None`` if unknown."""
    cls = _mav.mavlink_map.get(msg_id)
    return None if cls is None else int(cls.crc_extra)
