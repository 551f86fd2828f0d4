"""The simulator's own pymavlink adapter: framing, parsing and the messages it sends, in SI units.

This is deliberately separate from the companion's codec (a bug shared by both sides would never show
up in integration tests). Everything above this module speaks SI units (metres, radians, seconds);
degE7, centidegrees, cm/s and millimetres appear only here. The one exception is :class:`MissionItem`,
which keeps the wire integers of ``MISSION_ITEM_INT`` (x/y degE7) so that an uploaded plan downloads
back bit-identical.

Messages are pymavlink message objects (``Message``); incoming ones are read by attribute
(``msg.get_type()``, ``msg.target_system``...). MAVLink 2 framing always.

:meth:`Packer.pack` frames a message without pymavlink's ``pack`` when the message has no array or text
fields (all the streamed telemetry): the payload comes from the message class's own ``struct`` layout
with the field values read in wire order, the header and CRC (CRC-16/MCRF4XX with the class's
CRC_EXTRA, computed by ``fastcrc``, which pymavlink depends on) are written here. That is about a third of
pymavlink's cost per message; messages with arrays still go through ``pack``. Sequence numbers count up.
"""

from __future__ import annotations

import math
import operator
import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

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


try:
    from fastcrc import crc16 as _fastcrc16

    _mcrf4xx: Callable[[bytes, int], int] = _fastcrc16.mcrf4xx
except ImportError:  # pragma: no cover - fastcrc is a dependency of pymavlink

    def _mcrf4xx(data: bytes, crc: int) -> int:
        for byte in data:
            tmp = byte ^ (crc & 0xFF)
            tmp = (tmp ^ (tmp << 4)) & 0xFF
            crc = ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF
        return crc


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
    """Frames messages from one (system id, component id) as MAVLink 2."""

    __slots__ = ("_mav",)

    def __init__(self, system_id: int, component_id: int) -> None:
        self._mav = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=component_id)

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
        if layout is None:
            mav.seq = seq
            frame = bytes(message.pack(mav))
            mav.seq = (seq + 1) & 0xFF
            return frame
        msg_id, crc_extra, pack_payload, fields = layout
        payload = pack_payload(*fields(message)).rstrip(b"\0") or b"\0"
        header = _HEADER.pack(
            0xFD, len(payload), 0, 0, seq, mav.srcSystem, mav.srcComponent, msg_id & 0xFFFF, msg_id >> 16
        )
        crc = _mcrf4xx(crc_extra, _mcrf4xx(header[1:] + payload, 0xFFFF))
        return header + payload + _CHECKSUM.pack(crc)


#: Per message id: (class, payload unpacker, wire size, constructor order, CRC_EXTRA byte), or None.
_FAST_DECODE: dict[int, tuple[Any, Callable[[bytes], tuple[Any, ...]], int, tuple[int, ...], bytes] | None] = {}


def _decode_layout(msg_id: int) -> tuple[Any, Callable[[bytes], tuple[Any, ...]], int, tuple[int, ...], bytes] | None:
    if msg_id in _FAST_DECODE:
        return _FAST_DECODE[msg_id]
    cls: Any = mavlink.mavlink_map.get(msg_id)
    layout = None
    if cls is not None:
        types = dict(zip(cls.fieldnames, cls.fieldtypes, strict=True))
        plain = all(
            n == 0 and types[name] != "char" for name, n in zip(cls.ordered_fieldnames, cls.array_lengths, strict=True)
        )
        if plain:
            layout = (cls, cls.unpacker.unpack, cls.unpacker.size, tuple(cls.orders), bytes((cls.crc_extra,)))
    _FAST_DECODE[msg_id] = layout
    return layout


class Parser:
    """Parses a byte stream into messages; garbage, bad CRCs and unknown ids are counted, never raised.

    :meth:`feed_datagram` reads the leading run of plain MAVLink 2 frames of a datagram itself (unsigned,
    a known message without array or text fields, good CRC: the actuator commands of every frame) and
    builds the same message objects pymavlink's parser would; from the first frame that is anything else
    on, the rest of the datagram goes through pymavlink's parser as before.
    """

    __slots__ = ("_mav", "bad_frames", "unknown_frames")

    def __init__(self) -> None:
        self._mav = mavlink.MAVLink(None)
        self._mav.robust_parsing = True
        self.bad_frames = 0
        self.unknown_frames = 0

    def feed_datagram(self, data: bytes) -> list[Message]:
        """Like :meth:`feed` for one UDP datagram: frames never span datagrams, so leftovers are dropped.

        A garbage header claiming a long payload therefore cannot swallow the next datagram's frames.
        """
        mav = self._mav
        if mav.buf_len():
            mav.buf = bytearray()
            mav.buf_index = 0
            self.bad_frames += 1
        out: list[Message] = []
        i = 0
        n = len(data)
        while n - i >= 12 and data[i] == 0xFD and data[i + 2] == 0:
            plen = data[i + 1]
            size = 12 + plen
            if n - i < size:
                break
            msg_id = data[i + 7] | (data[i + 8] << 8) | (data[i + 9] << 16)
            layout = _decode_layout(msg_id)
            if layout is None:
                break
            cls, unpack, wire_size, orders, crc_extra = layout
            raw = data[i : i + size]
            crc = raw[-2] | (raw[-1] << 8)
            if _mcrf4xx(crc_extra, _mcrf4xx(raw[1:-2], 0xFFFF)) != crc:
                break
            payload = raw[10:-2]
            if plen < wire_size:
                payload += bytes(wire_size - plen)  # MAVLink 2 trims trailing zeros
            values = unpack(payload[:wire_size])
            message = cls(*[values[k] for k in orders])
            message._signed = False
            message._msgbuf = bytearray(raw)
            message._payload = raw[6:-2]
            message._crc = crc
            message._header = mavlink.MAVLink_header(msg_id, 0, raw[3], plen, raw[4], raw[5], raw[6])
            out.append(message)
            i += size
        if i < n:
            out.extend(self.feed(data[i:] if i else data))
        return out

    def feed(self, data: bytes) -> list[Message]:
        """The complete, valid messages in ``data`` (and earlier partial input)."""
        try:
            messages = self._mav.parse_buffer(data)
        except Exception:
            self.bad_frames += 1
            self._mav = mavlink.MAVLink(None)
            self._mav.robust_parsing = True
            return []
        if not messages:
            return []
        good: list[Message] = []
        for message in messages:
            if isinstance(message, mavlink.MAVLink_bad_data):
                self.bad_frames += 1
            elif isinstance(message, mavlink.MAVLink_unknown):
                self.unknown_frames += 1
                good.append(message)  # still routed, byte for byte
            else:
                good.append(message)
        return good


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


def mission_item_from_message(message: Message) -> MissionItem:
    """A :class:`MissionItem` from MISSION_ITEM_INT, or from legacy MISSION_ITEM (float degrees)."""
    if message.get_msgId() == mavlink.MAVLINK_MSG_ID_MISSION_ITEM and message.frame != mavlink.MAV_FRAME_MISSION:
        x = _deg_e7(message.x) if math.isfinite(message.x) else 0
        y = _deg_e7(message.y) if math.isfinite(message.y) else 0
    else:
        x, y = int(message.x), int(message.y)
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
