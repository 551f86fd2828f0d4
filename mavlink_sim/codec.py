"""The simulator's own pymavlink adapter: framing, parsing and the messages it sends, in SI units.

This is deliberately separate from the companion's codec (a bug shared by both sides would never show
up in integration tests). Everything above this module speaks SI units (metres, radians, seconds);
degE7, centidegrees, cm/s and millimetres appear only here. The one exception is :class:`MissionItem`,
which keeps the wire integers of ``MISSION_ITEM_INT`` (x/y degE7) so that an uploaded plan downloads
back bit-identical.

Messages are pymavlink message objects (``Message``); incoming ones are read by attribute
(``msg.get_type()``, ``msg.target_system``...). MAVLink 2 framing always. :class:`Parser` splits the
received bytes into frames itself (datagram by datagram for UDP, resynchronising for streams) and
has pymavlink's public ``MAVLink.decode`` build each message; nothing here writes into pymavlink's
private state.

:meth:`Packer.pack` frames a message without pymavlink's ``pack`` when the message has no array or text
fields (all the streamed telemetry): the payload comes from the message class's own ``struct`` layout
with the field values read in wire order, the header and CRC (CRC-16/MCRF4XX with the class's
CRC_EXTRA, computed by ``fastcrc``, a hard dependency) are written here. That is about a third of
pymavlink's cost per message; messages with arrays still go through ``pack``. Sequence numbers count up.
"""

from __future__ import annotations

import math
import operator
import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from fastcrc import crc16 as _fastcrc16
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from params.protocol import ParamReport
from params.spec import ParamType

__all__ = [
    "Message",
    "MissionItem",
    "Packer",
    "Parser",
    "mavlink",
]

#: A pymavlink message object (pymavlink is untyped).
Message = Any

_UINT16_MAX = 65535


@dataclass(frozen=True, slots=True)
class MissionItem:
    """One mission, fence or rally item as ``MISSION_ITEM_INT`` carries it.

    ``x``/``y`` are degE7 integers for global frames (including the non-INT frame numbers 0 and 3, as
    QGC and MAVSDK send them) and unscaled for frame 2 (MISSION); ``z`` is metres.
    """

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float
    mission_type: int

    def with_seq(self, seq: int) -> MissionItem:
        """A copy with another sequence number."""
        return MissionItem(
            seq,
            self.frame,
            self.command,
            self.current,
            self.autocontinue,
            self.param1,
            self.param2,
            self.param3,
            self.param4,
            self.x,
            self.y,
            self.z,
            self.mission_type,
        )

    @property
    def lat_deg(self) -> float:
        """Latitude in degrees (global frames)."""
        return self.x * 1e-7

    @property
    def lon_deg(self) -> float:
        """Longitude in degrees (global frames)."""
        return self.y * 1e-7


_mcrf4xx = _fastcrc16.mcrf4xx  # CRC-16/MCRF4XX, MAVLink's checksum, in C
_HEADER = struct.Struct("<BBBBBBBHB")
_CHECKSUM = struct.Struct("<H")
#: Per message class: (msg id, CRC_EXTRA byte, payload packer, wire-order field reader), or None.
_FAST_LAYOUTS: dict[type, tuple[int, bytes, Callable[..., bytes], Callable[[Any], Any]] | None] = {}


def _fast_layout(cls: type) -> tuple[int, bytes, Callable[..., bytes], Callable[[Any], Any]] | None:
    layout = _FAST_LAYOUTS.get(cls, False)
    if layout is not False:
        return layout  # type: ignore[return-value]
    c: Any = cls
    types = dict(zip(c.fieldnames, c.fieldtypes, strict=True))
    names = list(c.ordered_fieldnames)
    # Arrays and text (pymavlink keeps the raw bytes of a char field apart) go through pymavlink's pack.
    if any(n > 0 or types[name] == "char" for name, n in zip(names, c.array_lengths, strict=True)) or len(names) < 2:
        _FAST_LAYOUTS[cls] = None
        return None
    result = (int(c.id), bytes((c.crc_extra,)), c.unpacker.pack, operator.attrgetter(*names))
    _FAST_LAYOUTS[cls] = result
    return result


class Packer:
    """Frames messages from one (system id, component id) as MAVLink 2.

    With :attr:`signer` set (an object with ``active`` and ``sign(frame, crc_extra)``, see
    :class:`mavlink_sim.signing.SimSigning`) every frame is signed while it is active.
    """

    __slots__ = ("_mav", "signer")

    def __init__(self, system_id: int, component_id: int) -> None:
        self._mav = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self.signer: Any = None

    @property
    def system_id(self) -> int:
        """The source system id of every frame."""
        return int(self._mav.srcSystem)

    @system_id.setter
    def system_id(self, value: int) -> None:
        self._mav.srcSystem = value

    def pack(self, message: Message) -> bytes:
        """The frame bytes of ``message``."""
        mav = self._mav
        layout = _fast_layout(type(message))
        seq = mav.seq
        mav.seq = (seq + 1) & 0xFF
        signer = self.signer
        if layout is None:
            mav.seq = seq
            frame = bytes(message.pack(mav))
            mav.seq = (seq + 1) & 0xFF
            if signer is not None and signer.active:
                return bytes(signer.sign(frame, int(message.crc_extra)))
            return frame
        msg_id, crc_extra, pack_payload, fields = layout
        payload = pack_payload(*fields(message)).rstrip(b"\0") or b"\0"
        header = _HEADER.pack(
            0xFD, len(payload), 0, 0, seq, mav.srcSystem, mav.srcComponent, msg_id & 0xFFFF, msg_id >> 16
        )
        crc = _mcrf4xx(crc_extra, _mcrf4xx(header[1:] + payload, 0xFFFF))
        frame = header + payload + _CHECKSUM.pack(crc)
        if signer is not None and signer.active:
            return bytes(signer.sign(frame, crc_extra[0]))
        return frame


_START_V2 = int(mavlink.PROTOCOL_MARKER_V2)  # 0xFD
_START_V1 = int(mavlink.PROTOCOL_MARKER_V1)  # 0xFE
_HEADER_V2 = int(mavlink.HEADER_LEN_V2)  # 10 bytes from the start byte to the payload
_HEADER_V1 = int(mavlink.HEADER_LEN_V1)  # 6
_SIGNED = int(mavlink.MAVLINK_IFLAG_SIGNED)
_SIGNATURE = int(mavlink.MAVLINK_SIGNATURE_BLOCK_LEN)  # 13 bytes after the checksum
#: MAVLink 2 incompat flags the parser accepts: only SIGNED exists. Frames with any other bit are
#: rejected here, in this one place (pymavlink rejects them too, "invalid incompat_flags").
_ACCEPTED_INCOMPAT_FLAGS = _SIGNED


def _frame_start(buf: bytes, pos: int) -> int:
    """Where the next frame can start: the first 0xFD or 0xFE at or after ``pos`` (``len(buf)`` if none)."""
    starts = [k for k in (buf.find(b"\xfd", pos), buf.find(b"\xfe", pos)) if k >= 0]
    return min(starts) if starts else len(buf)


def _frame_length(buf: bytes, pos: int) -> int:
    """The length of the frame starting at ``pos``, signature included, as its header claims.

    0 if the header is not all there yet, -1 if ``buf[pos]`` is not a start byte.
    """
    start = buf[pos]
    if start == _START_V2:
        if len(buf) - pos < 3:
            return 0
        return _HEADER_V2 + buf[pos + 1] + 2 + (_SIGNATURE if buf[pos + 2] & _SIGNED else 0)
    if start == _START_V1:
        return _HEADER_V1 + buf[pos + 1] + 2 if len(buf) - pos > 1 else 0
    return -1


class Parser:
    """Turns the bytes of one channel into messages; bad input is counted, never raised.

    Parameters
    ----------
    datagrams
        Every :meth:`feed` is one whole UDP datagram (a frame never spans two), else a piece of a byte
        stream (TCP, serial) that may end anywhere.

    Notes
    -----
    This is the simulator's own frame splitter; messages are built by pymavlink's public
    ``MAVLink.decode`` from each frame's bytes, so they are exactly what pymavlink's parser returns.
    A frame starts at 0xFD (MAVLink 2, with a 13-byte signature when incompat flag SIGNED is set) or
    0xFE (MAVLink 1). A known message id needs its CRC (with CRC_EXTRA) to match; an id the dialect
    does not know cannot be checked and is believed (counted in :attr:`unknown_frames`, routed byte for
    byte) only when a frame start follows it or the datagram ends with it. A frame that fails (a bad
    CRC, an incompat flag other than SIGNED, an unbelievable unknown id, or, in a datagram, a frame cut
    off by the datagram's end) counts in :attr:`bad_frames`, and parsing goes on from the next start
    byte after its first one, so a corrupt length cannot swallow the frames behind it. Every byte in
    no returned message counts in :attr:`dropped_bytes`. A stream keeps what may still become a frame
    for the next :meth:`feed`; a datagram keeps nothing, so a stray fragment in one datagram can never
    hold back the frames of the next.
    """

    __slots__ = ("_datagrams", "_mav", "_pending", "bad_frames", "dropped_bytes", "unknown_frames")

    def __init__(self, datagrams: bool = False) -> None:
        self._mav = mavlink.MAVLink(None)  # used for decode() only, never fed bytes
        self._datagrams = datagrams
        self._pending = b""
        self.bad_frames = 0
        self.dropped_bytes = 0
        self.unknown_frames = 0

    @property
    def datagrams(self) -> bool:
        """Whether every :meth:`feed` is one whole datagram."""
        return self._datagrams

    @property
    def buffered_bytes(self) -> int:
        """Bytes of a stream kept for the next :meth:`feed` (always 0 for datagrams)."""
        return len(self._pending)

    def feed(self, data: bytes) -> list[Message]:
        """The complete, valid messages in ``data`` (for a stream: after what earlier calls left over)."""
        buf = self._pending + data if self._pending else bytes(data)
        size = len(buf)
        out: list[Message] = []
        pos = 0
        while pos < size:
            length = _frame_length(buf, pos)
            if length < 0:  # not a frame: on to the next start byte
                start = _frame_start(buf, pos + 1)
                self.dropped_bytes += start - pos
                pos = start
                continue
            stop = pos + length
            if length and stop <= size:
                message = self._decode(buf[pos:stop])
                if isinstance(message, mavlink.MAVLink_unknown):
                    if stop == size and not self._datagrams:
                        break  # a stream: the byte after it decides
                    if stop < size and buf[stop] not in (_START_V2, _START_V1):
                        message = None
                    else:
                        self.unknown_frames += 1
            elif self._datagrams:
                message = None  # cut off by the end of the datagram
            else:
                break  # the rest of the frame is still on its way
            if message is None:
                self.bad_frames += 1
                self.dropped_bytes += 1
                pos += 1
            else:
                out.append(message)
                pos = stop
        self._pending = buf[pos:] if pos < size and not self._datagrams else b""
        return out

    def _decode(self, frame: bytes) -> Message | None:
        """The message pymavlink decodes from one whole frame, or ``None`` if the frame is not valid.

        ``decode`` checks the CRC (with CRC_EXTRA) of a known id and returns a ``MAVLink_unknown`` for
        an id the dialect does not know; the incompat flags are checked here.
        """
        if frame[0] == _START_V2 and frame[2] & ~_ACCEPTED_INCOMPAT_FLAGS:
            return None
        try:
            return self._mav.decode(bytearray(frame))
        except Exception:  # MAVError, or anything else pymavlink may raise: bad input must not stop the sim
            return None


# --- conversions -----------------------------------------------------------------------------


def _deg_e7(angle_deg: float) -> int:
    return round(angle_deg * 1e7)


def _cdeg_0_36000(angle_rad: float) -> int:
    return round(math.degrees(angle_rad) * 100.0) % 36000


def _clamp_i16(value: float) -> int:
    return max(-32768, min(32767, round(value)))


def _clamp_u16(value: float) -> int:
    return max(0, min(_UINT16_MAX, round(value)))


def _text50(text: str) -> bytes:
    data = text.encode("utf-8")[:50]
    while data:  # never cut a UTF-8 sequence in half
        try:
            data.decode("utf-8")
            break
        except UnicodeDecodeError:
            data = data[:-1]
    return data


# --- messages the autopilot sends ------------------------------------------------------------


def heartbeat(vehicle_type: int, autopilot: int, base_mode: int, custom_mode: int, system_status: int) -> Message:
    """HEARTBEAT."""
    return mavlink.MAVLink_heartbeat_message(vehicle_type, autopilot, base_mode, custom_mode, system_status, 3)


def sys_status(  # noqa: PLR0917 - the message fields, in order
    present: int, enabled: int, health: int, voltage_v: float, current_a: float, remaining_pct: int
) -> Message:
    """SYS_STATUS (load 0, no comm errors)."""
    return mavlink.MAVLink_sys_status_message(
        present,
        enabled,
        health,
        0,
        _clamp_u16(voltage_v * 1000.0),
        _clamp_i16(current_a * 100.0),
        remaining_pct,
        0,
        0,
        0,
        0,
        0,
        0,
    )


def gps_raw_int(  # noqa: PLR0917 - the message fields, in order
    time_us: int,
    fix_type: int,
    lat_deg: float,
    lon_deg: float,
    alt_m: float,
    eph_m: float,
    speed_m_s: float,
    course_rad: float,
    satellites: int,
) -> Message:
    """GPS_RAW_INT (epv unknown)."""
    return mavlink.MAVLink_gps_raw_int_message(
        time_us,
        fix_type,
        _deg_e7(lat_deg),
        _deg_e7(lon_deg),
        round(alt_m * 1000.0),
        _clamp_u16(eph_m * 100.0),
        _UINT16_MAX,
        _clamp_u16(speed_m_s * 100.0),
        _cdeg_0_36000(course_rad),
        satellites,
    )


def global_position_int(  # noqa: PLR0917 - the message fields, in order
    time_boot_ms: int,
    lat_deg: float,
    lon_deg: float,
    alt_m: float,
    velocity_north_m_s: float,
    velocity_east_m_s: float,
    heading_rad: float,
) -> Message:
    """GLOBAL_POSITION_INT (relative altitude 0, vertical speed 0)."""
    return mavlink.MAVLink_global_position_int_message(
        time_boot_ms & 0xFFFFFFFF,
        _deg_e7(lat_deg),
        _deg_e7(lon_deg),
        round(alt_m * 1000.0),
        0,
        _clamp_i16(velocity_north_m_s * 100.0),
        _clamp_i16(velocity_east_m_s * 100.0),
        0,
        _cdeg_0_36000(heading_rad),
    )


def local_position_ned(
    time_boot_ms: int, north_m: float, east_m: float, velocity_north_m_s: float, velocity_east_m_s: float
) -> Message:
    """LOCAL_POSITION_NED (z = 0)."""
    return mavlink.MAVLink_local_position_ned_message(
        time_boot_ms & 0xFFFFFFFF, north_m, east_m, 0.0, velocity_north_m_s, velocity_east_m_s, 0.0
    )


def attitude(time_boot_ms: int, yaw_rad: float, yaw_rate_rad_s: float) -> Message:
    """ATTITUDE of a boat (roll = pitch = 0); yaw wrapped to (-pi, pi]."""
    yaw = math.atan2(math.sin(yaw_rad), math.cos(yaw_rad))
    return mavlink.MAVLink_attitude_message(time_boot_ms & 0xFFFFFFFF, 0.0, 0.0, yaw, 0.0, 0.0, yaw_rate_rad_s)


def vfr_hud(groundspeed_m_s: float, heading_rad: float, throttle_pct: float) -> Message:
    """VFR_HUD (airspeed = groundspeed, altitude and climb 0).

    ``throttle`` is a uint16 percentage on the wire, so reverse thrust is reported by its magnitude
    (as ArduPilot Rover does); a negative value used to make ``pack`` raise and stop the simulator.
    """
    heading_deg = round(math.degrees(heading_rad)) % 360
    throttle = min(100, round(abs(throttle_pct))) if math.isfinite(throttle_pct) else 0
    return mavlink.MAVLink_vfr_hud_message(groundspeed_m_s, groundspeed_m_s, heading_deg, throttle, 0.0, 0.0)


def servo_output_raw(time_us: int, pwm_us: Sequence[int]) -> Message:
    """SERVO_OUTPUT_RAW for outputs 1..16 (missing ones 0)."""
    values = [int(v) for v in pwm_us[:16]] + [0] * (16 - min(16, len(pwm_us)))
    return mavlink.MAVLink_servo_output_raw_message(time_us & 0xFFFFFFFF, 0, *values)


def rc_channels(time_ms: int, channel_count: int, values_us: Sequence[int], rssi: int) -> Message:
    """RC_CHANNELS: channels 1..18 (missing ones 0), the number of receiver channels and the RSSI."""
    values = [int(v) for v in values_us[:18]] + [0] * (18 - min(18, len(values_us)))
    return mavlink.MAVLink_rc_channels_message(time_ms & 0xFFFFFFFF, channel_count, *values, rssi)


def battery_status(voltage_v: float, current_a: float, consumed_mah: float, remaining_pct: int) -> Message:
    """BATTERY_STATUS of one LiPo pack (cell voltages not reported)."""
    voltages = [_clamp_u16(voltage_v * 1000.0)] + [_UINT16_MAX] * 9
    return mavlink.MAVLink_battery_status_message(
        0,
        mavlink.MAV_BATTERY_FUNCTION_ALL,
        mavlink.MAV_BATTERY_TYPE_LIPO,
        32767,
        voltages,
        _clamp_i16(current_a * 100.0),
        int(consumed_mah),
        -1,
        remaining_pct,
        0,
        mavlink.MAV_BATTERY_CHARGE_STATE_OK,
        [0, 0, 0, 0],
        0,
        0,
    )


def home_position(lat_deg: float, lon_deg: float, alt_m: float, north_m: float, east_m: float) -> Message:
    """HOME_POSITION (q identity, no approach vector)."""
    return mavlink.MAVLink_home_position_message(
        _deg_e7(lat_deg),
        _deg_e7(lon_deg),
        round(alt_m * 1000.0),
        north_m,
        east_m,
        0.0,
        [1.0, 0.0, 0.0, 0.0],
        0.0,
        0.0,
        0.0,
        0,
    )


def extended_sys_state(landed_state: int) -> Message:
    """EXTENDED_SYS_STATE (vtol state undefined)."""
    return mavlink.MAVLink_extended_sys_state_message(mavlink.MAV_VTOL_STATE_UNDEFINED, landed_state)


def mission_current(seq: int, total: int, mission_state: int, mission_mode: int) -> Message:
    """MISSION_CURRENT (pymavlink 2.4.50 has no mission/fence/rally id fields)."""
    return mavlink.MAVLink_mission_current_message(seq, total, mission_state, mission_mode)


def mission_item_reached(seq: int) -> Message:
    """MISSION_ITEM_REACHED (the autopilot's own, as ``GCS::send_mission_item_reached_message``)."""
    return mavlink.MAVLink_mission_item_reached_message(seq)


def system_time(unix_time_us: int, time_boot_ms: int) -> Message:
    """SYSTEM_TIME."""
    return mavlink.MAVLink_system_time_message(unix_time_us, time_boot_ms & 0xFFFFFFFF)


def statustext(severity: int, text: str) -> Message:
    """STATUSTEXT, cut to 50 bytes of UTF-8."""
    return mavlink.MAVLink_statustext_message(severity, _text50(text), 0, 0)


def command_ack(command: int, result: int, target_system: int, target_component: int, progress: int = 0) -> Message:
    """COMMAND_ACK addressed to the sender of the command."""
    return mavlink.MAVLink_command_ack_message(command, result, progress, 0, target_system, target_component)


def autopilot_version(capabilities: int, flight_sw_version: int, custom_version: bytes, uid: int) -> Message:
    """AUTOPILOT_VERSION."""
    custom = list(custom_version[:8].ljust(8, b"\0"))
    return mavlink.MAVLink_autopilot_version_message(
        capabilities, flight_sw_version, 0, 0, 0, custom, [0] * 8, [0] * 8, 0, 0, uid, [0] * 18
    )


def message_interval(message_id: int, interval_us: int) -> Message:
    """MESSAGE_INTERVAL (-1 disabled, 0 not available)."""
    return mavlink.MAVLink_message_interval_message(message_id, interval_us)


def param_value(report: ParamReport, bytewise: bool) -> Message:
    """PARAM_VALUE; integers C-cast (ArduPilot) or reinterpreted bitwise (PX4)."""
    value = float(report.value)
    if bytewise and report.type is not ParamType.REAL32:
        value = struct.unpack("<f", struct.pack("<i", int(report.value)))[0]
    return mavlink.MAVLink_param_value_message(
        report.name.encode("ascii"), value, int(report.type), report.count, report.index
    )


def param_set_value(message: Message, bytewise: bool) -> float:
    """The value of a PARAM_SET in the stored units (undoing PX4's bitwise encoding)."""
    value = float(message.param_value)
    if bytewise and message.param_type != mavlink.MAV_PARAM_TYPE_REAL32:
        return float(struct.unpack("<i", struct.pack("<f", value))[0])
    return value


def param_name(message: Message) -> str:
    """The param_id of a PARAM_SET / PARAM_REQUEST_READ as text."""
    raw = message.param_id
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", errors="replace")
    return str(raw).split("\0", 1)[0]


def mission_count(target_system: int, target_component: int, count: int, mission_type: int) -> Message:
    """MISSION_COUNT."""
    return mavlink.MAVLink_mission_count_message(target_system, target_component, count, mission_type)


def mission_request_int(target_system: int, target_component: int, seq: int, mission_type: int) -> Message:
    """MISSION_REQUEST_INT."""
    return mavlink.MAVLink_mission_request_int_message(target_system, target_component, seq, mission_type)


def mission_ack(target_system: int, target_component: int, result: int, mission_type: int) -> Message:
    """MISSION_ACK."""
    return mavlink.MAVLink_mission_ack_message(target_system, target_component, result, mission_type)


def mission_item_int(target_system: int, target_component: int, item: MissionItem) -> Message:
    """MISSION_ITEM_INT from a stored item."""
    return mavlink.MAVLink_mission_item_int_message(
        target_system,
        target_component,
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


def _int32(value: float) -> int:
    """``value`` as an int32 field holds it (rounded), or 0 if it is not finite or does not fit."""
    if not math.isfinite(value) or not -(2**31) <= value < 2**31:
        return 0
    return round(value)


def mission_item_from_message(message: Message) -> MissionItem:
    """A :class:`MissionItem` from MISSION_ITEM_INT, or from legacy MISSION_ITEM (float degrees)."""
    # Legacy MISSION_ITEM carries floats (degrees, or plain numbers in MAV_FRAME_MISSION): anything not
    # finite, or beyond an int32 once converted, is 0 here and refused by the item checks (a value from the
    # wire must never raise: it came through the fuzz of the companion's core as x = inf).
    if message.get_msgId() == mavlink.MAVLINK_MSG_ID_MISSION_ITEM and message.frame != mavlink.MAV_FRAME_MISSION:
        x = _int32(message.x * 1e7) if math.isfinite(message.x) else 0
        y = _int32(message.y * 1e7) if math.isfinite(message.y) else 0
    else:
        x, y = _int32(message.x), _int32(message.y)
    return MissionItem(
        int(message.seq),
        int(message.frame),
        int(message.command),
        int(message.current),
        int(message.autocontinue),
        float(message.param1),
        float(message.param2),
        float(message.param3),
        float(message.param4),
        x,
        y,
        float(message.z),
        int(getattr(message, "mission_type", 0)),
    )


def ftp(target_system: int, target_component: int, payload: bytes) -> Message:
    """FILE_TRANSFER_PROTOCOL with a 251-byte payload."""
    return mavlink.MAVLink_file_transfer_protocol_message(
        0, target_system, target_component, list(payload.ljust(251, b"\0")[:251])
    )
