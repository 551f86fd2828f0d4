"""The simulated autopilot's telemetry: which message is due when, and how each is built.

:class:`Telemetry` is part of :class:`mavlink_sim.autopilot.Autopilot` (sans-I/O, time is an argument). It
keeps one stream per message with its interval (defaults below; GPS_RAW_INT at the world's GPS rate and
ATTITUDE at the compass rate), changed by SET_MESSAGE_INTERVAL and REQUEST_DATA_STREAM on the link the request
came on (ArduPilot's SRn_ rates and message intervals are per channel; a link that never asked gets the
defaults), capped as ArduPilot caps them (no faster than 80 % of the 400 Hz main loop; REQUEST_DATA_STREAM
above 1000 Hz stops the stream, its interval being 0 ms); GPS_RAW_INT never goes faster than the
receiver. It builds each message from the
autopilot's state and the sensors' readings of the truth:

* GLOBAL_POSITION_INT, LOCAL_POSITION_NED and VFR_HUD from the fused estimate (one estimate per truth
  snapshot, shared by the three);
* ATTITUDE from compass + gyro, GPS_RAW_INT from the receiver (both draw sensor noise: each call is a new
  reading);
* HEARTBEAT (it also records the state it announces: :attr:`Telemetry.announced`), SYS_STATUS with the
  pre-arm health bit, BATTERY_STATUS from an integrated current, SYSTEM_TIME, HOME_POSITION,
  MISSION_CURRENT, SERVO_OUTPUT_RAW, EXTENDED_SYS_STATE;
* NAV_CONTROLLER_OUTPUT in the ArduPilot flavour, only in Rover's autopilot modes (AUTO, GUIDED, LOITER,
  RTL, SMART_RTL: ``GCS_MAVLINK_Rover::send_nav_controller_output`` returns without one otherwise), in the
  EXTENDED_STATUS group as ArduPilot's ``STREAM_EXTENDED_STATUS_msgs``: the bearing and distance from the
  estimate to the FC's own destination (the current mission item in AUTO, the guided target in GUIDED, home
  in RTL, where it is in LOITER), cross-track and speed errors 0 (the simulator does not steer to it). A
  builder that returns ``None`` sends nothing that time.
* RC_CHANNELS from the RC inputs (the simulated receiver, ``SIM_RC_RX``, and any RC override in force):
  ArduPilot (``GCS_MAVLINK::send_rc_channels``, GCS_Common.cpp) sends ``rc().get_radio_in`` for channels
  1-16 (17-18 zero), ``chancount`` = ``RC_Channels::get_valid_channel_count`` (the receiver's channels,
  ``hal.rcin->num_channels``: 0 without a receiver, overrides do not count) and ``rssi`` from
  ``receiver_rssi`` (255, "unknown", with ``RSSI_TYPE`` 0, the default: no RSSI source); the message is in
  the RC_CHANNELS stream group with SERVO_OUTPUT_RAW (Rover's ``STREAM_RC_CHANNELS_msgs``, rate
  ``SRn_RC_CHAN``), so it has the same default rate here. PX4 (``MavlinkStreamRCChannels``,
  streams/RC_CHANNELS.hpp) sends it only when ``input_rc`` is published, i.e. with a receiver, at 5 Hz
  (mavlink_main.cpp, normal mode); unused channels are UINT16_MAX and ``rssi`` is the receiver's (100,
  full reception, for the simulated one).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from mavlink_sim import codec
from mavlink_sim.boat import Truth
from mavlink_sim.codec import Message, mavlink
from mavlink_sim.fence import FenceStatus, fence_status
from mavlink_sim.missions import FENCE
from mavlink_sim.modes import PX4_ENCODE, Mode
from mavlink_sim.outputs import RC_INPUT_CHANNELS
from mavlink_sim.sensors import Estimate

if TYPE_CHECKING:
    from mavlink_sim.autopilot import Autopilot

__all__ = ["EXCEPT_ATTR", "LINKS_ATTR", "STREAM_GROUPS", "Telemetry"]

#: Attribute set on a stream message due on some links only: the links (a tuple) it is for.
LINKS_ATTR = "_sim_links"
#: Attribute set on a stream message of the shared table: the links (a frozenset) it is not for.
EXCEPT_ATTR = "_sim_except"
_LOOP_PERIOD_US = 2500  # SCHED_LOOP_RATE 400 Hz (Rover)

_M = mavlink
#: Default stream rates in Hz (0 = off); GPS and ATTITUDE follow the world's sensor rates.
_DEFAULT_RATES_HZ: dict[int, float] = {
    _M.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    _M.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    _M.MAVLINK_MSG_ID_SYSTEM_TIME: 1.0,
    _M.MAVLINK_MSG_ID_GPS_RAW_INT: 1.0,
    _M.MAVLINK_MSG_ID_ATTITUDE: 32.0,
    _M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 10.0,
    _M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 10.0,
    _M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: 2.0,
    _M.MAVLINK_MSG_ID_RC_CHANNELS: 2.0,  # same SRn_RC_CHAN group as SERVO_OUTPUT_RAW
    _M.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
    _M.MAVLINK_MSG_ID_VFR_HUD: 4.0,
    _M.MAVLINK_MSG_ID_BATTERY_STATUS: 1.0,
    _M.MAVLINK_MSG_ID_HOME_POSITION: 0.2,
    _M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    _M.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT: 1.0,
}

#: REQUEST_DATA_STREAM groups (ArduPilot Rover's STREAM_*_msgs).
STREAM_GROUPS: dict[int, tuple[int, ...]] = {
    _M.MAV_DATA_STREAM_EXTENDED_STATUS: (
        _M.MAVLINK_MSG_ID_SYS_STATUS,
        _M.MAVLINK_MSG_ID_MISSION_CURRENT,
        _M.MAVLINK_MSG_ID_GPS_RAW_INT,
        _M.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT,
    ),
    # RC_CHANNELS_RAW too on ArduPilot, but only on a MAVLink 1 link (send_rc_channels_raw); links here are MAVLink 2
    _M.MAV_DATA_STREAM_RC_CHANNELS: (_M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, _M.MAVLINK_MSG_ID_RC_CHANNELS),
    _M.MAV_DATA_STREAM_POSITION: (_M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, _M.MAVLINK_MSG_ID_LOCAL_POSITION_NED),
    _M.MAV_DATA_STREAM_EXTRA1: (_M.MAVLINK_MSG_ID_ATTITUDE,),
    _M.MAV_DATA_STREAM_EXTRA2: (_M.MAVLINK_MSG_ID_VFR_HUD,),
    _M.MAV_DATA_STREAM_EXTRA3: (_M.MAVLINK_MSG_ID_SYSTEM_TIME, _M.MAVLINK_MSG_ID_BATTERY_STATUS),
}

_CAPABILITIES_COMMON = (
    _M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | _M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | _M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | _M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    | _M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
)
_GEOFENCE: int = mavlink.MAV_SYS_STATUS_GEOFENCE
_CAP_C_CAST = 131072  # MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
_CAP_ROVER_TARGETS = 64 | 128 | 256  # SET_ATTITUDE_TARGET, SET_POSITION_TARGET_LOCAL_NED, _GLOBAL_INT
_CAP_BYTEWISE = 16  # MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
_RSSI_UNKNOWN = 255  # ArduPilot receiver_rssi() without an RSSI source (RSSI_TYPE 0)
_PX4_RECEIVER_RSSI = 100  # PX4 input_rc.rssi: 100 = full reception
_PX4_UNUSED_CHANNEL = 65535
_PX4_RC_CHANNELS_HZ = 5.0  # PX4 mavlink_main.cpp configure_streams_to_default, MAVLINK_MODE_NORMAL

_SENSORS_PRESENT = (
    _M.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | _M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | _M.MAV_SYS_STATUS_SENSOR_3D_MAG
    | _M.MAV_SYS_STATUS_SENSOR_GPS
    | _M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | _M.MAV_SYS_STATUS_AHRS
    | _M.MAV_SYS_STATUS_SENSOR_BATTERY
    | _M.MAV_SYS_STATUS_PREARM_CHECK
)


#: Streams that carry sensor readings (each new one draws noise): repeated as sent, never rebuilt.
#: Rover modes whose ``is_autopilot_mode()`` is true (HOLD, MANUAL, ACRO, STEERING are not).
_AUTOPILOT_MODES = frozenset({Mode.AUTO, Mode.GUIDED, Mode.LOITER, Mode.RTL, Mode.SMART_RTL})
_READINGS = frozenset(
    {
        _M.MAVLINK_MSG_ID_GPS_RAW_INT,
        _M.MAVLINK_MSG_ID_ATTITUDE,
        _M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
        _M.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
        _M.MAVLINK_MSG_ID_VFR_HUD,
    }
)


@dataclass(slots=True)
class _Stream:
    interval_s: float  # <= 0: off
    default_interval_s: float
    next_s: float = 0.0


def _interval(rate_hz: float) -> float:
    return 1.0 / rate_hz if rate_hz > 0.0 else 0.0


def _advance(stream: _Stream, now_s: float) -> tuple[bool, float]:
    """Whether ``stream`` is due at ``now_s`` (its next time moved on if so), and its next time."""
    interval = stream.interval_s
    if interval <= 0.0:
        return False, math.inf
    next_s = stream.next_s
    if now_s < next_s:
        return False, next_s
    next_s += interval
    if next_s <= now_s:
        next_s = now_s + interval
    stream.next_s = next_s
    return True, next_s


def _capped_ms(interval_ms: int) -> int:
    """``GCS_MAVLINK::set_ap_message_interval``: no faster than 80 % of the main loop (Rover: 400 Hz).

    ``interval_ms * 800 < loop_period_us`` -> ``loop_period_us / 800`` = 3 ms, about 333 Hz at most.
    """
    if interval_ms != 0 and interval_ms * 800 < _LOOP_PERIOD_US:
        return int(_LOOP_PERIOD_US / 800)
    return interval_ms


class Telemetry:
    """The streams of one autopilot and their message builders.

    Parameters
    ----------
    autopilot
        The state the messages report (mode, arming, home, outputs, missions, the boat and its sensors).
    """

    def __init__(self, autopilot: Autopilot) -> None:
        self._ap = autopilot
        world = autopilot.world
        self._world = world
        self._boat = autopilot.boat
        self._sensors = autopilot.sensors
        self._frame = autopilot.frame
        self._params = autopilot.params
        self._outputs = autopilot.outputs
        self._missions = autopilot.missions
        self.streams: dict[int, _Stream] = {}
        for msg_id, default_hz in _DEFAULT_RATES_HZ.items():
            rate = default_hz
            if msg_id == _M.MAVLINK_MSG_ID_GPS_RAW_INT:
                rate = world.sensors.gps_hz
            elif msg_id == _M.MAVLINK_MSG_ID_ATTITUDE:
                rate = world.sensors.compass_hz
            elif msg_id == _M.MAVLINK_MSG_ID_RC_CHANNELS and autopilot.is_px4:
                rate = _PX4_RC_CHANNELS_HZ
            self.streams[msg_id] = _Stream(_interval(rate), _interval(rate))
        self.builders: dict[int, Callable[[float], Message | None]] = {
            _M.MAVLINK_MSG_ID_HEARTBEAT: self.heartbeat,
            _M.MAVLINK_MSG_ID_SYS_STATUS: self._sys_status,
            _M.MAVLINK_MSG_ID_SYSTEM_TIME: self._system_time,
            _M.MAVLINK_MSG_ID_GPS_RAW_INT: self._gps_raw_int,
            _M.MAVLINK_MSG_ID_ATTITUDE: self._attitude,
            _M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self._local_position,
            _M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self._global_position,
            _M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: self._servo_output_raw,
            _M.MAVLINK_MSG_ID_RC_CHANNELS: self._rc_channels,
            _M.MAVLINK_MSG_ID_MISSION_CURRENT: self.mission_current,
            _M.MAVLINK_MSG_ID_VFR_HUD: self._vfr_hud,
            _M.MAVLINK_MSG_ID_BATTERY_STATUS: self._battery_status,
            _M.MAVLINK_MSG_ID_HOME_POSITION: self.home_position,
            _M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: self._extended_sys_state,
            _M.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT: self._nav_controller_output,
        }
        self.next_due_s = 0.0
        """Simulated time at which the next stream is due."""
        self.announced: tuple[bool, int] = (False, autopilot.mode)
        """``(armed, mode)`` as the last HEARTBEAT announced it."""
        self.gps_fix = 0
        """Fix type of the last GPS reading (0 before the first)."""
        self._estimate: Estimate | None = None
        self._estimate_t = -1.0
        self._heading_rad = world.start_heading_rad
        self._yaw_rate_rad_s = 0.0
        self._battery_mah = 0.0
        self._battery_t = 0.0
        self._last: dict[int, Message] = {}  # the latest message of each stream (for repeat)
        self._own: dict[object, dict[int, _Stream]] = {}  # links that asked for rates of their own
        self.links: Callable[[], Iterable[object]] | None = None
        """The links there are now (the simulation's channels; ``None``: not known). While every one of
        them has rates of its own, a message due only in the shared table is not built: no reading is
        drawn for a message no link gets (ArduPilot runs one GCS_MAVLINK per channel with its own rates,
        GCS_Common.cpp ``set_message_interval`` / ``update_send``). Its schedule is not kept either (the
        autopilot is not ticked for it); when a link without rates of its own appears, the shared streams
        start again at once, each due from then on (as a new channel's streams start in ArduPilot)."""
        self.sync_rc_stream()

    # --- scheduling ---------------------------------------------------------------------------------

    def stream(self, now_s: float, out: list[Message]) -> None:
        """Append every stream message due at ``now_s`` to ``out`` and schedule the next of each.

        With per-link tables (a link asked for its own rates) a message is built once and addressed to the
        links it is due on: :data:`LINKS_ATTR` (only these links) or :data:`EXCEPT_ATTR` (every link but
        these, for the shared table).
        """
        if self._own:
            self._stream_per_link(now_s, out)
            return
        builders = self.builders
        last = self._last
        next_due = math.inf
        for msg_id, stream in self.streams.items():
            interval = stream.interval_s
            if interval <= 0.0:
                continue
            next_s = stream.next_s
            if now_s >= next_s:
                message = builders[msg_id](now_s)
                if message is not None:
                    out.append(message)
                    last[msg_id] = message
                next_s += interval
                if next_s <= now_s:
                    next_s = now_s + interval
                stream.next_s = next_s
            if next_s < next_due:  # noqa: PLR1730 - hot loop: a compare is cheaper than min()
                next_due = next_s
        self.next_due_s = next_due

    def _stream_per_link(self, now_s: float, out: list[Message]) -> None:  # noqa: PLR0912 - one hot loop
        """:meth:`stream` when some links have tables of their own: one build per message and time.

        The same schedule as :func:`_advance` on every table, written out: this runs several times per
        lockstep frame over every stream of every table, where a call and a tuple per stream cost more
        than the comparisons themselves.
        """
        own = self._own
        tables = tuple(own.items())
        builders = self.builders
        last = self._last
        next_due = math.inf
        shared_used = self._shared_used()
        for msg_id, stream in self.streams.items():
            shared_due = False
            interval = stream.interval_s
            if interval > 0.0 and shared_used:
                next_s = stream.next_s
                if now_s >= next_s:
                    shared_due = True
                    next_s += interval
                    if next_s <= now_s:
                        next_s = now_s + interval
                    stream.next_s = next_s
                if next_s < next_due:  # noqa: PLR1730 - hot loop: a compare is cheaper than min()
                    next_due = next_s
            due_links: list[object] | None = None
            for link, table in tables:
                link_stream = table[msg_id]
                interval = link_stream.interval_s
                if interval <= 0.0:
                    continue
                next_s = link_stream.next_s
                if now_s >= next_s:
                    if due_links is None:
                        due_links = [link]
                    else:
                        due_links.append(link)
                    next_s += interval
                    if next_s <= now_s:
                        next_s = now_s + interval
                    link_stream.next_s = next_s
                if next_s < next_due:  # noqa: PLR1730
                    next_due = next_s
            if due_links is None and not (shared_due and shared_used):
                continue
            message = builders[msg_id](now_s)
            if message is None:
                continue
            last[msg_id] = message
            if shared_due:
                due = due_links or ()
                setattr(message, EXCEPT_ATTR, frozenset(link for link in own if link not in due))
            else:
                setattr(message, LINKS_ATTR, tuple(due_links or ()))
            out.append(message)
        self.next_due_s = next_due

    def repeat(self, now_s: float) -> list[Message]:
        """Every active stream once more, without moving time: what a held lockstep frame repeats.

        The readings (GPS, ATTITUDE, the positions, VFR_HUD) are the last ones sent, not new ones: a new
        reading would draw sensor noise, and a held frame must leave the random draws where they are. The
        state reports (HEARTBEAT, SYS_STATUS, MISSION_CURRENT, HOME_POSITION, ...) are built anew, so they
        show what the ground station changed meanwhile. The schedule of the streams is not touched (the
        shared table's streams, to every link).
        """
        out: list[Message] = []
        for msg_id, stream in self.streams.items():
            if stream.interval_s <= 0.0:
                continue
            if msg_id in _READINGS:
                message = self._last.get(msg_id)
                if message is not None:
                    out.append(message)
            else:
                built = self.builders[msg_id](now_s)
                if built is not None:
                    out.append(built)
        return out

    def _shared_used(self) -> bool:
        """Whether some link streams by the shared table (has no rates of its own); see :attr:`links`."""
        own = self._own
        if not own:
            return True
        links = self.links
        return links is None or any(link not in own for link in links())

    def _reschedule(self) -> None:
        tables = [*self._own.values()]
        if self._shared_used():  # an unused shared table is not scheduled (as in _stream_per_link)
            tables.append(self.streams)
        self.next_due_s = min(
            (s.next_s for table in tables for s in table.values() if s.interval_s > 0.0), default=math.inf
        )

    def skip_to(self, t_s: float) -> None:
        """Drop every stream slot before ``t_s`` (the run loop fell behind the clock)."""
        for table in (self.streams, *self._own.values()):
            for stream in table.values():
                stream.next_s = max(stream.next_s, t_s + 1e-6)
        self._reschedule()

    def _table(self, link: object | None) -> dict[int, _Stream]:
        """The stream table of ``link`` (``None``: the shared one); a link's own is made at its first request."""
        if link is None:
            return self.streams
        table = self._own.get(link)
        if table is None:
            table = {k: _Stream(v.interval_s, v.default_interval_s, v.next_s) for k, v in self.streams.items()}
            self._own[link] = table
        return table

    def sync_rc_stream(self) -> None:
        """PX4 streams RC_CHANNELS only while a receiver publishes ``input_rc``: on with ``SIM_RC_RX``, else off.

        Called at start and after a parameter change; ArduPilot streams it either way (chancount 0).
        """
        if not self._ap.is_px4:
            return
        receiver = self._outputs.config.rc_receiver
        for table in (self.streams, *self._own.values()):
            stream = table[_M.MAVLINK_MSG_ID_RC_CHANNELS]
            if not receiver:
                stream.interval_s = 0.0
            elif stream.interval_s <= 0.0:
                stream.interval_s = stream.default_interval_s
        self._reschedule()

    def forget_link(self, link: object) -> None:
        """A link went away (its connection closed): drop its own rates."""
        if self._own.pop(link, None) is not None:
            self._reschedule()

    def set_interval(self, msg_id_value: float, interval_us: float, link: object | None = None) -> bool:
        """MAV_CMD_SET_MESSAGE_INTERVAL on the link it came on: ``-1`` off, ``0`` default, else the interval.

        As ``GCS_MAVLINK::set_message_interval``: below 1 ms it is 1 ms, above 60 s it is 60 s, then the
        main-loop cap (:func:`_capped_ms`). ``False`` for a message this autopilot does not stream.
        """
        if not (math.isfinite(msg_id_value) and math.isfinite(interval_us)):
            return False
        msg_id = int(msg_id_value)
        if msg_id not in self.streams:
            return False
        stream = self._table(link)[msg_id]
        if interval_us == -1 or interval_us < 0:
            stream.interval_s = 0.0
        elif interval_us == 0:
            stream.interval_s = stream.default_interval_s
        else:
            interval_ms = 1 if interval_us < 1000 else min(60000, int(interval_us // 1000))
            stream.interval_s = self._cap_interval(msg_id, _capped_ms(interval_ms) * 1e-3)
        stream.next_s = 0.0
        self._reschedule()
        return True

    def interval_us(self, msg_id: int, link: object | None = None) -> int:
        """MAV_CMD_GET_MESSAGE_INTERVAL's answer: 0 for an unknown message, -1 for a stream that is off."""
        if msg_id not in self.streams:
            return 0
        table = self._own.get(link, self.streams) if link is not None else self.streams
        stream = table[msg_id]
        return -1 if stream.interval_s <= 0.0 else round(stream.interval_s * 1e6)

    def _cap_interval(self, msg_id: int, interval_s: float) -> float:
        if msg_id == _M.MAVLINK_MSG_ID_GPS_RAW_INT and self._world.sensors.gps_hz > 0:
            return max(interval_s, 1.0 / self._world.sensors.gps_hz)
        return interval_s

    def request_data_stream(self, stream_id: int, rate_hz: float, start: bool, link: object | None = None) -> None:
        """REQUEST_DATA_STREAM on the link it came on: one group's rate (or all, MAV_DATA_STREAM_ALL).

        As ``GCS_MAVLINK::handle_request_data_stream`` and ``get_interval_for_stream``: the rate is an
        integer number of Hz, the interval ``1000 / rate`` whole milliseconds, so above 1000 Hz the
        interval is 0 and the stream stops; then the main-loop cap (:func:`_capped_ms`).
        """
        table = self._table(link)
        groups = list(STREAM_GROUPS) if stream_id == _M.MAV_DATA_STREAM_ALL else [stream_id]
        rate = int(rate_hz) if start and math.isfinite(rate_hz) else 0
        rate = ((rate + 32768) % 65536) - 32768  # the SRn_ parameter is an int16
        interval_ms = 0 if rate <= 0 else min(60000, 1000 // rate)
        for group in groups:
            for msg_id in STREAM_GROUPS.get(group, ()):
                stream = table[msg_id]
                stream.interval_s = self._cap_interval(msg_id, _capped_ms(interval_ms) * 1e-3) if interval_ms else 0.0
                stream.next_s = 0.0
        self._reschedule()

    def message(self, msg_id: int, now_s: float) -> Message | None:
        """One message built now (MAV_CMD_REQUEST_MESSAGE), or ``None`` for a message this autopilot lacks."""
        if msg_id == _M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return self.autopilot_version()
        builder = self.builders.get(msg_id)
        return None if builder is None else builder(now_s)

    def autopilot_version(self) -> Message:
        """AUTOPILOT_VERSION: capabilities and a version number of the flavour."""
        if self._ap.is_px4:
            caps = _CAPABILITIES_COMMON | _CAP_BYTEWISE
            version = (1 << 24) | (15 << 16) | (0 << 8) | 255
        else:
            caps = _CAPABILITIES_COMMON | _CAP_C_CAST | _CAP_ROVER_TARGETS
            version = (4 << 24) | (5 << 16) | (0 << 8) | 255
        return codec.autopilot_version(caps, version, b"nsbsim01", 0x4E5342)

    # --- builders -----------------------------------------------------------------------------------

    def fused(self, truth: Truth) -> Estimate:
        """The flight controller's fused estimate of ``truth`` (one per truth snapshot)."""
        if self._estimate is None or truth.t_s != self._estimate_t:
            self._estimate = self._sensors.fused(truth)
            self._estimate_t = truth.t_s
        return self._estimate

    def _custom_mode(self) -> int:
        if self._ap.is_px4:
            main, sub = PX4_ENCODE.get(self._ap.mode, (4, 3))
            return (main << 16) | (sub << 24)
        return self._ap.mode

    def heartbeat(self, now_s: float) -> Message:
        """HEARTBEAT; records the announced ``(armed, mode)``."""
        ap = self._ap
        armed, mode = ap.armed, ap.mode
        self.announced = (armed, mode)
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if armed:
            base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        if mode == Mode.AUTO:
            base |= mavlink.MAV_MODE_FLAG_AUTO_ENABLED | mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
        elif mode == Mode.GUIDED:
            base |= mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
        elif mode in (Mode.MANUAL, Mode.ACRO, Mode.STEERING):
            base |= mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        if self._boat.contact is not None:
            status = mavlink.MAV_STATE_CRITICAL
        else:
            status = mavlink.MAV_STATE_ACTIVE if armed else mavlink.MAV_STATE_STANDBY
        autopilot = mavlink.MAV_AUTOPILOT_PX4 if ap.is_px4 else mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
        return codec.heartbeat(mavlink.MAV_TYPE_SURFACE_BOAT, autopilot, base, self._custom_mode(), status)

    def _sys_status(self, now_s: float) -> Message:
        present = enabled = health = _SENSORS_PRESENT
        if self.gps_fix < 3:
            health &= ~mavlink.MAV_SYS_STATUS_SENSOR_GPS
        if self._ap.prearm_failure() is not None:
            health &= ~mavlink.MAV_SYS_STATUS_PREARM_CHECK
        fence = self._fence()
        if fence is not None:
            present |= _GEOFENCE if fence.present else 0
            enabled |= _GEOFENCE if fence.enabled else 0
            health |= _GEOFENCE if fence.healthy else 0
        voltage, current, remaining = self._battery(now_s)
        return codec.sys_status(present, enabled, health, voltage, current, remaining)

    def _fence(self) -> FenceStatus | None:
        """ArduPilot's AC_Fence bits (``sys_status_present/enabled/failed``); PX4 reports none here."""
        ap = self._ap
        if ap.is_px4:
            return None
        values = self._params.values
        return fence_status(
            self._missions.items(FENCE),
            self._frame.to_local,
            ap.position_ne(),
            (ap.home_north_m, ap.home_east_m),
            int(values["FENCE_TYPE"]),
            float(values["FENCE_RADIUS"]),
            values["FENCE_ENABLE"] != 0,
        )

    def _battery(self, now_s: float) -> tuple[float, float, int]:
        values = self._params.values
        truth = self._boat.truth
        profile = self._boat.profile
        load = (abs(truth.thrust_left_n) + abs(truth.thrust_right_n)) / max(1e-6, 2.0 * profile.thrust_forward_max_n)
        current = 0.3 + 15.0 * load
        dt = max(0.0, now_s - self._battery_t)
        self._battery_t = now_s
        self._battery_mah += current * dt / 3.6
        capacity = float(values["SIM_BATT_MAH"])
        remaining = max(0, min(100, round(100.0 * (1.0 - self._battery_mah / capacity))))
        return float(values["SIM_BATT_V"]), current, remaining

    def _system_time(self, now_s: float) -> Message:
        return codec.system_time(round((self._ap.unix_start_s + now_s) * 1e6), round(now_s * 1000.0))

    def _gps_raw_int(self, now_s: float) -> Message:
        truth = self._boat.truth
        if self._params.values["SIM_GPS_DISABLE"] != 0:
            self.gps_fix = 1
            return codec.gps_raw_int(round(now_s * 1e6), 1, 0.0, 0.0, 0.0, 99.99, 0.0, 0.0, 0)
        fix = self._sensors.gps(truth)
        self.gps_fix = fix.fix_type
        lat, lon = self._frame.to_geodetic(fix.north_m, fix.east_m)
        return codec.gps_raw_int(
            round(now_s * 1e6), fix.fix_type, lat, lon, 0.0, fix.eph_m, fix.speed_m_s, fix.course_rad, fix.satellites
        )

    def _attitude(self, now_s: float) -> Message:
        heading_rad, yaw_rate_rad_s = self._boat.heading_and_rate()  # no Truth snapshot: ~3 of 4 ticks need only this
        t_s = self._boat.t_s
        self._heading_rad = self._sensors.compass_of(heading_rad, t_s)
        self._yaw_rate_rad_s = self._sensors.gyro_of(yaw_rate_rad_s, t_s)
        return codec.attitude(round(now_s * 1000.0), self._heading_rad, self._yaw_rate_rad_s)

    def _local_position(self, now_s: float) -> Message:
        e = self.fused(self._boat.truth)
        ap = self._ap
        return codec.local_position_ned(
            round(now_s * 1000.0),
            e.north_m - ap.home_north_m,
            e.east_m - ap.home_east_m,
            e.velocity_north_m_s,
            e.velocity_east_m_s,
        )

    def _global_position(self, now_s: float) -> Message:
        e = self.fused(self._boat.truth)
        lat, lon = self._frame.to_geodetic(e.north_m, e.east_m)
        return codec.global_position_int(
            round(now_s * 1000.0), lat, lon, 0.0, e.velocity_north_m_s, e.velocity_east_m_s, e.heading_rad
        )

    def _servo_output_raw(self, now_s: float) -> Message:
        return codec.servo_output_raw(round(now_s * 1e6), self._outputs.pwm_us)

    def _rc_channels(self, now_s: float) -> Message:
        values = self._outputs.rc_inputs(now_s)
        time_ms = round(now_s * 1000.0)
        if self._ap.is_px4:
            unused = (_PX4_UNUSED_CHANNEL,) * (18 - RC_INPUT_CHANNELS)
            return codec.rc_channels(time_ms, RC_INPUT_CHANNELS, values + unused, _PX4_RECEIVER_RSSI)
        count = RC_INPUT_CHANNELS if self._outputs.config.rc_receiver else 0
        return codec.rc_channels(time_ms, count, values, _RSSI_UNKNOWN)

    def mission_current(self, now_s: float, seq: int | None = None) -> Message:
        """MISSION_CURRENT as ``GCS_MAVLINK::send_mission_current`` sends it (``seq``: echo a set-current).

        total excludes home (UINT16_MAX with no mission); mission_state from the sequencer (never PAUSED);
        mission_mode 1 in AUTO (the mode that needs the mission), else 0.
        """
        sequencer = self._missions.sequencer
        has = sequencer.has_mission
        current = sequencer.current_seq if seq is None else seq
        total = sequencer.total if has else 65535
        mode = 1 if self._ap.mode == Mode.AUTO else 0
        return codec.mission_current(current if has else 0, total, sequencer.mission_state(), mode)

    def _vfr_hud(self, now_s: float) -> Message:
        e = self.fused(self._boat.truth)
        left, right, _ = self._outputs.actuators()
        speed = math.hypot(e.velocity_north_m_s, e.velocity_east_m_s)
        return codec.vfr_hud(speed, e.heading_rad, 50.0 * (left + right))

    def _battery_status(self, now_s: float) -> Message:
        voltage, current, remaining = self._battery(now_s)
        return codec.battery_status(voltage, current, self._battery_mah, remaining)

    def home_position(self, now_s: float) -> Message:
        """HOME_POSITION of the current home."""
        return codec.home_position(self._ap.home_lat_deg, self._ap.home_lon_deg, 0.0, 0.0, 0.0)

    def _nav_controller_output(self, now_s: float) -> Message | None:
        ap = self._ap
        mode = ap.mode
        if ap.is_px4 or mode not in _AUTOPILOT_MODES:
            return None
        e = self.fused(self._boat.truth)
        destination: tuple[float, float] | None = None
        if mode == Mode.AUTO:
            destination = self._missions.sequencer.destination_ne()
        elif mode == Mode.GUIDED and ap.guided_target is not None:
            destination = ap.frame.to_local(*ap.guided_target)
        elif mode in (Mode.RTL, Mode.SMART_RTL):
            destination = (ap.home_north_m, ap.home_east_m)
        to_n, to_e = (0.0, 0.0) if destination is None else (destination[0] - e.north_m, destination[1] - e.east_m)
        bearing = round(math.degrees(math.atan2(to_e, to_n))) % 360 if destination is not None else 0
        distance = min(round(math.hypot(to_n, to_e)), 0xFFFF) if math.isfinite(to_n + to_e) else 0
        return mavlink.MAVLink_nav_controller_output_message(0.0, 0.0, bearing, bearing, distance, 0.0, 0.0, 0.0)

    def _extended_sys_state(self, now_s: float) -> Message:
        return codec.extended_sys_state(mavlink.MAV_LANDED_STATE_ON_GROUND)
