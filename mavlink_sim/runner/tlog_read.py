"""Read a flight log (``.tlog``) into arrays for the report and the figures.

A ``.tlog`` is the standard MAVLink telemetry log: each frame is preceded by 8 bytes of big-endian
microseconds since the Unix epoch. Frames are located from their MAVLink 1/2 headers in one pass and only
the message ids the runner uses are read: the high-rate ones (NAMED_VALUE_FLOAT, GLOBAL_POSITION_INT,
SYSTEM_TIME, and of COMMAND_ACK and HEARTBEAT the fields that say whether one matters) unpacked in place,
the rest with pymavlink's generated dialect (``MAVLink.decode``, CRC checked); everything else (ATTITUDE,
routed traffic, ...) is skipped unparsed. pymavlink's
``mavutil.mavlink_connection`` reads the same files but decodes every frame (about 65 us each here, some
15 s for an Echo Park log), which is why it is not used; any byte that does not start a valid frame is
skipped, so a truncated or partly corrupt log still yields what it holds.

Chunked STATUSTEXTs (longer than 50 bytes) are joined back into one text
(:class:`~mavlink_sim.runner.events.StatusTextAssembler`) before they become events.

Times: every series is in flight-controller time (``time_boot_ms`` / 1000, seconds). Messages without their
own time (STATUSTEXT, MISSION_ITEM_REACHED, COMMAND_ACK) get the latest flight-controller time seen before
them in the log, so events and series share one clock whether the log comes from the simulator or a boat.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mavlink_sim.runner.events import EventKind, RunEvent, StatusTextAssembler, parse_statustext
from mavlink_sim.runner.track import FloatArray

__all__ = ["FlightLog", "Series", "TlogError", "TlogReader", "read_tlog"]

from pymavlink.dialects.v20 import ardupilotmega as mavlink
from pymavlink.dialects.v20.ardupilotmega import MAVLink_message

MAV_CMD_MISSION_START = 300
MAV_RESULT_ACCEPTED = 0
COMPANION_COMPID = 191
_TIMED = frozenset({"GLOBAL_POSITION_INT", "NAMED_VALUE_FLOAT", "SYSTEM_TIME"})
_WANTED = frozenset(
    {
        mavlink.MAVLINK_MSG_ID_HEARTBEAT,
        mavlink.MAVLINK_MSG_ID_SYSTEM_TIME,
        mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
        mavlink.MAVLINK_MSG_ID_MISSION_ITEM_INT,
        mavlink.MAVLINK_MSG_ID_MISSION_ITEM_REACHED,
        mavlink.MAVLINK_MSG_ID_COMMAND_ACK,
        mavlink.MAVLINK_MSG_ID_HOME_POSITION,
        mavlink.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT,
        mavlink.MAVLINK_MSG_ID_STATUSTEXT,
    }
)
_STAMP = 8
_V2, _V1 = 0xFD, 0xFE
# The high-rate messages are unpacked directly (see _scan); MAVLink 2 drops trailing zero bytes of a
# payload, so it is padded back to the full length first.
_NVF = struct.Struct("<If10s")
_GPI = struct.Struct("<IiiiihhhH")


class TlogError(ValueError):
    """A log that cannot be read; ``str`` is ``"<file>: <reason>"``."""


@dataclass(frozen=True)
class Series:
    """A time series: ``t_s`` (flight-controller seconds) and ``value``, both of shape (n,)."""

    t_s: FloatArray
    value: FloatArray


@dataclass(frozen=True)
class FlightLog:
    """What a flight log holds for the runner.

    Attributes
    ----------
    path
        The file.
    named
        NAMED_VALUE_FLOAT series by name (``U_NSB``, ``CHI_NSB``, ``U``, ``CHI``, ``E_CHI``, ...).
    position_t_s, lat_deg, lon_deg, heading_deg, velocity_north_m_s, velocity_east_m_s
        GLOBAL_POSITION_INT from the autopilot (heading NaN where unknown).
    events
        STATUSTEXT and MISSION_ITEM_REACHED, classified, with flight-controller times.
    mission_start_s
        Flight-controller time of the first accepted MAV_CMD_MISSION_START, else of the first HEARTBEAT
        showing the autopilot armed in AUTO; None if neither is in the log.
    home
        ``(lat_deg, lon_deg)`` from HOME_POSITION, if any.
    targets
        ``(seq, lat_deg, lon_deg)`` of NAV_WAYPOINT items seen in a mission upload or download.
    fence_circles
        ``(lat_deg, lon_deg, radius_m, inclusion)`` seen in a fence transfer.
    fence_polygons
        Polygons as tuples of ``(lat_deg, lon_deg)``, with their ``inclusion`` flag.
    rally
        ``(lat_deg, lon_deg)`` of the rally points seen in a rally transfer (the first is the restore point).
    frames
        Number of messages read.
    """

    path: str
    named: dict[str, Series]
    position_t_s: FloatArray
    lat_deg: FloatArray
    lon_deg: FloatArray
    heading_deg: FloatArray
    velocity_north_m_s: FloatArray
    velocity_east_m_s: FloatArray
    events: tuple[RunEvent, ...]
    mission_start_s: float | None
    home: tuple[float, float] | None
    targets: tuple[tuple[int, float, float], ...]
    fence_circles: tuple[tuple[float, float, float, bool], ...] = ()
    fence_polygons: tuple[tuple[tuple[tuple[float, float], ...], bool], ...] = ()
    rally: tuple[tuple[float, float], ...] = ()
    frames: int = 0


@dataclass
class _Builder:
    named_t: dict[str, list[float]] = field(default_factory=dict)
    named_v: dict[str, list[float]] = field(default_factory=dict)
    position: list[tuple[float, float, float, float, float, float]] = field(default_factory=list)
    events: list[RunEvent] = field(default_factory=list)
    mission_start_s: float | None = None
    armed_auto_s: float | None = None
    home: tuple[float, float] | None = None
    targets: dict[int, tuple[float, float]] = field(default_factory=dict)
    fence: dict[int, tuple[int, float, float, float]] = field(default_factory=dict)
    rally: dict[int, tuple[float, float]] = field(default_factory=dict)
    now_s: float | None = None
    frames: int = 0
    texts: StatusTextAssembler = field(default_factory=StatusTextAssembler)


def _handle(b: _Builder, msg: MAVLink_message, autopilot_sysid: int) -> None:
    kind = msg.get_type()
    src_sys = msg.get_srcSystem()
    src_comp = msg.get_srcComponent()
    if kind in _TIMED and src_sys == autopilot_sysid:
        b.now_s = msg.time_boot_ms / 1000.0
    if kind == "NAMED_VALUE_FLOAT":
        name = msg.name.rstrip("\x00") if isinstance(msg.name, str) else msg.name.decode().rstrip("\x00")
        b.named_t.setdefault(name, []).append(msg.time_boot_ms / 1000.0)
        b.named_v.setdefault(name, []).append(float(msg.value))
    elif kind == "GLOBAL_POSITION_INT" and src_comp == 1:
        hdg = msg.hdg
        b.position.append(
            (
                msg.time_boot_ms / 1000.0,
                msg.lat / 1e7,
                msg.lon / 1e7,
                math.nan if hdg == 65535 else hdg / 100.0,
                msg.vx / 100.0,
                msg.vy / 100.0,
            )
        )
    elif kind == "STATUSTEXT":
        text = b.texts.feed((src_sys, src_comp), str(msg.text), int(msg.id), int(msg.chunk_seq))
        if text is not None:
            b.events.append(parse_statustext(text, b.now_s))
    elif kind == "MISSION_ITEM_REACHED" and src_comp == COMPANION_COMPID:
        b.events.append(RunEvent(EventKind.ITEM_REACHED, "", int(msg.seq), b.now_s))
    elif kind == "COMMAND_ACK" and src_comp == 1:
        if msg.command == MAV_CMD_MISSION_START and msg.result == MAV_RESULT_ACCEPTED and b.mission_start_s is None:
            b.mission_start_s = b.now_s
    elif kind == "HEARTBEAT" and src_comp == 1 and b.armed_auto_s is None:
        armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        if armed and msg.custom_mode in _AUTO_MODES:
            b.armed_auto_s = b.now_s
    elif kind == "HOME_POSITION" and b.home is None:
        b.home = (msg.latitude / 1e7, msg.longitude / 1e7)
    elif kind == "MISSION_ITEM_INT":
        _mission_item(b, msg)


def _mission_item(b: _Builder, msg: MAVLink_message) -> None:
    mission_type = getattr(msg, "mission_type", 0)
    command = msg.command
    lat, lon = msg.x / 1e7, msg.y / 1e7
    if mission_type == 0 and command == 16 and msg.seq > 0:
        b.targets[int(msg.seq)] = (lat, lon)
    elif mission_type == 1 and command in (5001, 5002, 5003, 5004):
        b.fence[int(msg.seq)] = (command, lat, lon, float(msg.param1))
    elif mission_type == 2 and command == 5100:
        b.rally[int(msg.seq)] = (lat, lon)


def _fences(
    fence: dict[int, tuple[int, float, float, float]],
) -> tuple[tuple[tuple[float, float, float, bool], ...], tuple[tuple[tuple[tuple[float, float], ...], bool], ...]]:
    circles: list[tuple[float, float, float, bool]] = []
    polygons: list[tuple[tuple[tuple[float, float], ...], bool]] = []
    items = [fence[k] for k in sorted(fence)]
    i = 0
    while i < len(items):
        command, lat, lon, p1 = items[i]
        if command in (5003, 5004):
            circles.append((lat, lon, p1, command == 5003))
            i += 1
            continue
        count = max(int(p1), 1)
        vertices = tuple((v[1], v[2]) for v in items[i : i + count])
        polygons.append((vertices, command == 5001))
        i += count
    return tuple(circles), tuple(polygons)


_SYSTEM_TIME = struct.Struct("<QI")
_ACK_HEAD = struct.Struct("<HB")  # command, result
_HEARTBEAT_HEAD = struct.Struct("<IBBB")  # custom_mode, type, autopilot, base_mode
#: The mission's own mode: ArduPilot Rover AUTO (10), PX4 AUTO.MISSION (main 4, sub 4 in custom_mode; PX4's
#: start through MAVSDK is a mode change, no MAV_CMD_MISSION_START). No ArduPilot mode is a PX4 pair.
_AUTO_MODES = frozenset({10, (4 << 16) | (4 << 24)})
_ID_NVF = mavlink.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT
_ID_GPI = mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
_ID_SYSTEM_TIME = mavlink.MAVLINK_MSG_ID_SYSTEM_TIME
_ID_ACK = mavlink.MAVLINK_MSG_ID_COMMAND_ACK
_ID_HEARTBEAT = mavlink.MAVLINK_MSG_ID_HEARTBEAT
_ID_HOME = mavlink.MAVLINK_MSG_ID_HOME_POSITION


def _payload(data: bytes, at: int, length: int, size: int) -> bytes:
    """A MAVLink 2 payload of ``length`` bytes at ``at``, padded back to ``size`` (trailing zeros are trimmed)."""
    payload = data[at : at + length]
    return payload + bytes(size - length) if length < size else payload[:size]


def _scan(data: bytes, b: _Builder, autopilot_sysid: int) -> tuple[int, int]:  # noqa: PLR0912, PLR0915 - one frame walk, inlined
    """Walk the tlog's records once, filling ``b``; returns the number of frames seen and of bytes used.

    What is left (a record cut off by the end of ``data``, or fewer bytes than a record's smallest start)
    is for the next call, with the bytes that follow it.

    The high-rate messages of MAVLink 2 frames are unpacked in place (no CRC check: ~20x faster than
    ``MAVLink.decode``): NAMED_VALUE_FLOAT, GLOBAL_POSITION_INT and SYSTEM_TIME always; COMMAND_ACK and
    HEARTBEAT only as far as telling whether one can matter (a MISSION_START accepted, the first armed AUTO),
    and such a candidate is then decoded with its CRC checked. HOME_POSITION is skipped once home is known.
    Everything else wanted goes through pymavlink's ``decode`` (CRC checked).
    """
    codec = mavlink.MAVLink(None)
    codec.robust_parsing = True
    wanted = _WANTED
    names: dict[bytes, str] = {}
    named_t, named_v, position = b.named_t, b.named_v, b.position
    nvf_size, gpi_size = _NVF.size, _GPI.size
    nan = math.nan
    seen = 0
    i, n = 0, len(data)
    while i + _STAMP + 8 <= n:
        start = i + _STAMP
        magic = data[start]
        if magic == _V2:
            if start + 10 > n:
                break  # the header is cut off
            length = data[start + 1]
            size = 12 + length + (13 if data[start + 2] & 0x01 else 0)
            msgid = data[start + 7] | (data[start + 8] << 8) | (data[start + 9] << 16)
        elif magic == _V1:
            length = data[start + 1]
            size = 8 + length
            msgid = data[start + 5]
        else:
            i += 1  # not a frame here: resynchronise byte by byte
            continue
        if start + size > n:
            break  # truncated last frame
        seen += 1
        i = start + size
        if msgid not in wanted:
            continue
        if magic == _V2:
            at = start + 10
            if msgid == _ID_NVF:
                time_ms, value, raw_name = _NVF.unpack(_payload(data, at, length, nvf_size))
                name = names.get(raw_name)
                if name is None:
                    name = names[raw_name] = raw_name.split(b"\0", 1)[0].decode("ascii", "replace")
                    named_t.setdefault(name, [])
                    named_v.setdefault(name, [])
                named_t[name].append(time_ms / 1000.0)
                named_v[name].append(float(value))
                if data[start + 5] == autopilot_sysid:
                    b.now_s = time_ms / 1000.0
                b.frames += 1
                continue
            if msgid == _ID_GPI:
                b.frames += 1
                if data[start + 6] != 1:  # another component's GLOBAL_POSITION_INT: not the autopilot's estimate
                    continue
                time_ms, lat, lon, _alt, _rel, vx, vy, _vz, hdg = _GPI.unpack(_payload(data, at, length, gpi_size))
                if data[start + 5] == autopilot_sysid:
                    b.now_s = time_ms / 1000.0
                position.append(
                    (
                        time_ms / 1000.0,
                        lat / 1e7,
                        lon / 1e7,
                        nan if hdg == 65535 else hdg / 100.0,
                        vx / 100.0,
                        vy / 100.0,
                    )
                )
                continue
            if msgid == _ID_SYSTEM_TIME:
                b.frames += 1
                if data[start + 5] == autopilot_sysid:
                    b.now_s = _SYSTEM_TIME.unpack(_payload(data, at, length, _SYSTEM_TIME.size))[1] / 1000.0
                continue
            if msgid == _ID_ACK:
                command, _result = _ACK_HEAD.unpack(_payload(data, at, length, _ACK_HEAD.size))
                if data[start + 6] != 1 or b.mission_start_s is not None or command != MAV_CMD_MISSION_START:
                    b.frames += 1
                    continue  # nothing _handle would act on
            elif msgid == _ID_HEARTBEAT:
                custom_mode, _type, _autopilot, base_mode = _HEARTBEAT_HEAD.unpack(
                    _payload(data, at, length, _HEARTBEAT_HEAD.size)
                )
                armed_auto = base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED and custom_mode in _AUTO_MODES
                if data[start + 6] != 1 or b.armed_auto_s is not None or not armed_auto:
                    b.frames += 1
                    continue
            elif msgid == _ID_HOME and b.home is not None:
                b.frames += 1
                continue
        try:
            msg = codec.decode(bytearray(data[start:i]))
        except mavlink.MAVError:
            continue  # bad CRC or a frame boundary found by chance
        b.frames += 1
        _handle(b, msg, autopilot_sysid)
    return seen, i


class TlogReader:
    """Reads a ``.tlog`` as it grows: :meth:`poll` takes what was appended, :meth:`result` is the log so far.

    The runner polls the companion's log during the mission, so when the mission ends only its last
    second or so is left to read. The records read are the same however the file was cut into polls.

    Parameters
    ----------
    path
        The file (it may not exist yet).
    autopilot_sysid
        The autopilot's system id (whose messages carry the flight-controller time).
    """

    def __init__(self, path: str | Path, autopilot_sysid: int = 1) -> None:
        self.path = Path(path)
        self.autopilot_sysid = autopilot_sysid
        self._builder = _Builder()
        self._rest = b""
        self._offset = 0
        self._seen = 0
        self._found = False

    def _restart(self) -> None:
        self._builder = _Builder()
        self._rest = b""
        self._offset = 0
        self._seen = 0

    def poll(self) -> None:
        """Read what was appended since the last call (nothing if the file is not there yet).

        Raises
        ------
        TlogError
            The file cannot be read.
        """
        try:
            with self.path.open("rb") as handle:
                size = handle.seek(0, 2)
                if size < self._offset:  # the writer cut the file back (a failed write): read it afresh
                    self._restart()
                handle.seek(self._offset)
                chunk = handle.read()
        except FileNotFoundError:
            return
        except OSError as exc:
            raise TlogError(f"{self.path}: cannot read: {exc}") from exc
        self._found = True
        self._offset += len(chunk)
        data = self._rest + chunk if self._rest else chunk
        seen, used = _scan(data, self._builder, self.autopilot_sysid)
        self._seen += seen
        self._rest = data[used:]

    @property
    def named(self) -> dict[str, Series]:
        """The NAMED_VALUE_FLOAT series read so far."""
        b = self._builder
        return {
            k: Series(np.array(b.named_t[k], dtype=np.float64), np.array(b.named_v[k], dtype=np.float64))
            for k in b.named_t
        }

    def result(self) -> FlightLog:
        """The whole log read so far, after a last :meth:`poll`.

        Raises
        ------
        TlogError
            Missing or unreadable file, or a file in which no MAVLink message could be decoded.
        """
        self.poll()
        name = str(self.path)
        if not self._found:
            raise TlogError(f"{name}: not found")
        b = self._builder
        if b.frames == 0 and self._seen == 0:
            raise TlogError(f"{name}: no MAVLink messages in the file (is it a .tlog?)")
        position = np.array(b.position, dtype=np.float64).reshape(-1, 6)
        circles, polygons = _fences(b.fence)
        return FlightLog(
            path=name,
            named=self.named,
            position_t_s=position[:, 0].copy(),
            lat_deg=position[:, 1].copy(),
            lon_deg=position[:, 2].copy(),
            heading_deg=position[:, 3].copy(),
            velocity_north_m_s=position[:, 4].copy(),
            velocity_east_m_s=position[:, 5].copy(),
            events=tuple(b.events),
            mission_start_s=b.mission_start_s if b.mission_start_s is not None else b.armed_auto_s,
            home=b.home,
            targets=tuple((seq, lat, lon) for seq, (lat, lon) in sorted(b.targets.items())),
            fence_circles=circles,
            fence_polygons=polygons,
            rally=tuple(b.rally[k] for k in sorted(b.rally)),
            frames=self._seen,
        )

    @property
    def mission_start_s(self) -> float | None:
        """Flight-controller time of the mission's start as far as read (see :class:`FlightLog`)."""
        b = self._builder
        return b.mission_start_s if b.mission_start_s is not None else b.armed_auto_s

    @property
    def time_s(self) -> float | None:
        """The latest flight-controller time read."""
        return self._builder.now_s


def read_tlog(path: str | Path, autopilot_sysid: int = 1) -> FlightLog:
    """Read a ``.tlog`` (:meth:`TlogReader.result` of a reader that has not read anything yet).

    Raises
    ------
    TlogError
        Missing or unreadable file, or a file in which no MAVLink message could be decoded.
    """
    return TlogReader(path, autopilot_sysid).result()
