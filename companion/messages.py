"""The companion's own frozen message types: what :mod:`companion.codec` decodes MAVLink into.

One small frozen, slotted dataclass per message the service reads, with the fields it uses, in SI
units where the codec converts them (see :mod:`companion.codec`; degE7, centidegrees and cm/s never
get this far, except the ``x``/``y`` integers of :class:`MissionItem`, kept as sent so that a plan
round-trips bit-identical). This module imports nothing from pymavlink: the one protocol number the
types need is written here and checked against the dialect by the codec when it is imported.
:data:`Message` is the union of them all; the service dispatches on it with ``match``/``case``.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    "MAV_MODE_FLAG_SAFETY_ARMED",
    "Attitude",
    "Command",
    "CommandAck",
    "EstimatorStatus",
    "FileTransfer",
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

#: HEARTBEAT ``base_mode`` bit: the vehicle is armed (MAV_MODE_FLAG, checked against the dialect by the codec).
MAV_MODE_FLAG_SAFETY_ARMED = 128
_DEG_E7 = 1e-7


@dataclass(frozen=True, slots=True)
class Heartbeat:
    """HEARTBEAT (0)."""

    type: int
    autopilot: int
    base_mode: int
    custom_mode: int
    system_status: int

    @property
    def is_armed(self) -> bool:
        """Whether the safety-armed bit is set."""
        return bool(self.base_mode & MAV_MODE_FLAG_SAFETY_ARMED)


@dataclass(frozen=True, slots=True)
class GlobalPosition:
    """GLOBAL_POSITION_INT (33) in SI units; ``heading_rad`` is ``None`` when the FC sends 65535."""

    time_s: float
    lat_deg: float
    lon_deg: float
    velocity_north_m_s: float
    velocity_east_m_s: float
    heading_rad: float | None


@dataclass(frozen=True, slots=True)
class Attitude:
    """ATTITUDE (30): yaw and yaw rate."""

    time_s: float
    yaw_rad: float
    yaw_rate_rad_s: float


@dataclass(frozen=True, slots=True)
class GpsRaw:
    """GPS_RAW_INT (24): only the fix type is read."""

    fix_type: int


@dataclass(frozen=True, slots=True)
class HomePosition:
    """HOME_POSITION (242)."""

    lat_deg: float
    lon_deg: float


@dataclass(frozen=True, slots=True)
class MissionCount:
    """MISSION_COUNT (44)."""

    count: int
    mission_type: int


@dataclass(frozen=True, slots=True)
class MissionItem:
    """MISSION_ITEM_INT (73); ``x``/``y`` stay as sent (degE7 for global frames).

    Every field of the message is kept (``current`` and ``autocontinue`` too), so that a downloaded list
    can be uploaded back unchanged (:class:`companion.mission_sync.MissionUpload`).
    """

    seq: int
    frame: int
    command: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float
    mission_type: int
    current: int = 0
    autocontinue: int = 1

    @property
    def lat_deg(self) -> float:
        """Latitude in degrees (global frames)."""
        return self.x * _DEG_E7

    @property
    def lon_deg(self) -> float:
        """Longitude in degrees (global frames)."""
        return self.y * _DEG_E7


@dataclass(frozen=True, slots=True)
class MissionRequest:
    """MISSION_REQUEST_INT (51) or the legacy MISSION_REQUEST (40)."""

    seq: int
    mission_type: int


@dataclass(frozen=True, slots=True)
class MissionRequestList:
    """MISSION_REQUEST_LIST (43)."""

    mission_type: int


@dataclass(frozen=True, slots=True)
class MissionAck:
    """MISSION_ACK (47)."""

    result: int
    mission_type: int


@dataclass(frozen=True, slots=True)
class MissionClearAll:
    """MISSION_CLEAR_ALL (45)."""

    mission_type: int


@dataclass(frozen=True, slots=True)
class MissionCurrent:
    """MISSION_CURRENT (42)."""

    seq: int
    total: int
    mission_state: int


@dataclass(frozen=True, slots=True)
class MissionSetCurrent:
    """MISSION_SET_CURRENT (41)."""

    seq: int


@dataclass(frozen=True, slots=True)
class Command:
    """COMMAND_LONG (76) or COMMAND_INT (75); for COMMAND_INT params 5/6 are x/y as sent."""

    command: int
    params: tuple[float, float, float, float, float, float, float]
    confirmation: int = 0
    is_int: bool = False
    frame: int = 0


@dataclass(frozen=True, slots=True)
class CommandAck:
    """COMMAND_ACK (77)."""

    command: int
    result: int


@dataclass(frozen=True, slots=True)
class ParamRequestList:
    """PARAM_REQUEST_LIST (21)."""


@dataclass(frozen=True, slots=True)
class ParamRequestRead:
    """PARAM_REQUEST_READ (20)."""

    name: str
    index: int


@dataclass(frozen=True, slots=True)
class ParamSet:
    """PARAM_SET (23)."""

    name: str
    value: float
    type: int


@dataclass(frozen=True, slots=True)
class ParamValue:
    """PARAM_VALUE (22): the raw float field and its MAV_PARAM_TYPE (see :func:`companion.codec.param_int`)."""

    name: str
    value: float
    type: int


@dataclass(frozen=True, slots=True)
class RequestDataStream:
    """REQUEST_DATA_STREAM (66): a stream group at a rate (ArduPilot: for the link it came on)."""

    stream_id: int
    rate_hz: int
    start: int


@dataclass(frozen=True, slots=True)
class FileTransfer:
    """FILE_TRANSFER_PROTOCOL (110): the FTP payload (seq, session, opcode, size, req_opcode, ...)."""

    payload: bytes

    @property
    def seq(self) -> int:
        """The request's sequence number."""
        return self.payload[0] | (self.payload[1] << 8)

    @property
    def session(self) -> int:
        """The session id."""
        return self.payload[2]

    @property
    def opcode(self) -> int:
        """The FTP opcode."""
        return self.payload[3]


@dataclass(frozen=True, slots=True)
class EstimatorStatus:
    """EKF_STATUS_REPORT (193, ArduPilot) or ESTIMATOR_STATUS (230, PX4): the estimate's health flags."""

    flags: int
    px4: bool


@dataclass(frozen=True, slots=True)
class NamedValueFloat:
    """NAMED_VALUE_FLOAT (251): a name (at most 10 characters) and a value (may be NaN or infinite)."""

    name: str
    value: float


@dataclass(frozen=True, slots=True)
class StatusText:
    """STATUSTEXT (253)."""

    severity: int
    text: str


Message = (
    Heartbeat
    | GlobalPosition
    | Attitude
    | GpsRaw
    | HomePosition
    | MissionCount
    | MissionItem
    | MissionRequest
    | MissionRequestList
    | MissionAck
    | MissionClearAll
    | MissionCurrent
    | MissionSetCurrent
    | Command
    | CommandAck
    | ParamRequestList
    | ParamRequestRead
    | ParamSet
    | ParamValue
    | RequestDataStream
    | FileTransfer
    | EstimatorStatus
    | NamedValueFloat
    | StatusText
)
