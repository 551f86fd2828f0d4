"""The simulated flight controller's MAVLink side, as a sans-I/O state machine.

:class:`Autopilot` has no sockets, no sleeps and no clock of its own: :meth:`Autopilot.receive` takes a
decoded message and the simulated time, :meth:`Autopilot.tick` takes the simulated time; both return the
messages to send (pymavlink objects from :mod:`mavlink_sim.codec`; a message with a ``target_system`` is
meant for that peer, everything else is broadcast). Protocol time-outs (mission re-requests, retried
commands) may run on a separate wall-clock time (``wall_s``), so a fast lockstep run does not starve a slow
ground station; without it they run on simulated time.

The boat's physics advance elsewhere (the run loop calls ``boat.advance``); the autopilot reads the truth
through the sensors at their rates and writes the actuator commands into the boat (``boat.set_inputs``)
as soon as an actuator message changes them.

Identity and conventions (see the project's MAVLink notes):

* ArduPilot Rover boat by default: HEARTBEAT type SURFACE_BOAT, autopilot ARDUPILOTMEGA, Rover mode
  numbers (MANUAL 0, ACRO 1, STEERING 3, HOLD 4, LOITER 5, AUTO 10, RTL 11, SMART_RTL 12, GUIDED 15),
  home at mission seq 0, C-cast parameters, FTP parameter download refused (NAK FileNotFound).
  ``px4=True``: autopilot PX4, PX4 main/sub modes in ``custom_mode`` (``main << 16 | sub << 24``), byte-wise
  parameters, no home item.
* AUTOPILOT_VERSION capabilities: MISSION_INT, COMMAND_INT, MAVLINK2, MISSION_FENCE, MISSION_RALLY and the
  parameter-encoding bit; no SET_* target bits (the simulator does not steer in GUIDED: position and
  attitude targets are ignored) and no FTP bit.
* Telemetry streamed unprompted at default rates (GPS_RAW_INT at the world's GPS rate, GLOBAL_POSITION_INT
  and LOCAL_POSITION_NED 10 Hz from the fused estimate, ATTITUDE at the compass rate from compass + gyro,
  ...), changed by SET_MESSAGE_INTERVAL and REQUEST_DATA_STREAM (rates are global, not per link).
  GPS_RAW_INT never goes faster than the receiver.
* The simulator does not steer in AUTO: it keeps the mission state (MISSION_CURRENT, set-current from
  anyone, ACTIVE / PAUSED / COMPLETE from MISSION_ITEM_REACHED reports) and passes actuator commands through
  (see :mod:`mavlink_sim.outputs`).
* Commands retried with a higher ``confirmation`` and the same parameters within 3 s are ACKed again
  with the first result, not executed twice.
* A contact latched by the physics: STATUSTEXT CRITICAL ``Contact: <name>`` once.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from mavlink_sim import codec
from mavlink_sim.boat import Boat, Truth
from mavlink_sim.codec import Message, MissionItem, mavlink
from mavlink_sim.geodesy import LocalFrame
from mavlink_sim.missions import MissionConfig, MissionServer
from mavlink_sim.outputs import Outputs, output_config
from mavlink_sim.sensors import Estimate, Sensors
from mavlink_sim.world import World
from params.protocol import ParamServer
from params.values import ParamValues

__all__ = ["ARDUPILOT_MODES", "COMPANION_MODES", "PX4_MODES", "Autopilot", "Mode"]


class Mode:
    """Rover mode numbers (used internally for both flavours)."""

    MANUAL = 0
    ACRO = 1
    STEERING = 3
    HOLD = 4
    LOITER = 5
    AUTO = 10
    RTL = 11
    SMART_RTL = 12
    GUIDED = 15
    INITIALISING = 16


ARDUPILOT_MODES: dict[int, str] = {
    Mode.MANUAL: "MANUAL",
    Mode.ACRO: "ACRO",
    Mode.STEERING: "STEERING",
    Mode.HOLD: "HOLD",
    Mode.LOITER: "LOITER",
    Mode.AUTO: "AUTO",
    Mode.RTL: "RTL",
    Mode.SMART_RTL: "SMART_RTL",
    Mode.GUIDED: "GUIDED",
}

#: PX4 (main mode, sub mode) -> Rover-equivalent mode.
PX4_MODES: dict[tuple[int, int], int] = {
    (1, 0): Mode.MANUAL,
    (5, 0): Mode.ACRO,
    (4, 3): Mode.HOLD,
    (4, 4): Mode.AUTO,
    (4, 5): Mode.RTL,
    (6, 0): Mode.GUIDED,
}
_PX4_ENCODE = {mode: pair for pair, mode in PX4_MODES.items()}
#: Modes in which a companion computer drives the outputs (the lockstep clock then waits for its answer).
COMPANION_MODES = frozenset({Mode.AUTO, Mode.GUIDED, Mode.HOLD, Mode.LOITER, Mode.RTL, Mode.SMART_RTL})

_CAP = mavlink
_CAPABILITIES_COMMON = (
    _CAP.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | _CAP.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | _CAP.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | _CAP.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    | _CAP.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
)
_CAP_C_CAST = 131072  # MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
_CAP_BYTEWISE = 16  # MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE

_ACCEPTED: int = mavlink.MAV_RESULT_ACCEPTED
_DENIED: int = mavlink.MAV_RESULT_DENIED
_UNSUPPORTED: int = mavlink.MAV_RESULT_UNSUPPORTED
_FAILED: int = mavlink.MAV_RESULT_FAILED

_SEV_CRITICAL: int = mavlink.MAV_SEVERITY_CRITICAL
_SEV_WARNING: int = mavlink.MAV_SEVERITY_WARNING
_SEV_INFO: int = mavlink.MAV_SEVERITY_INFO

_SENSORS_PRESENT = (
    mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG
    | mavlink.MAV_SYS_STATUS_SENSOR_GPS
    | mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | mavlink.MAV_SYS_STATUS_AHRS
    | mavlink.MAV_SYS_STATUS_SENSOR_BATTERY
    | mavlink.MAV_SYS_STATUS_PREARM_CHECK
)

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
    _M.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
    _M.MAVLINK_MSG_ID_VFR_HUD: 4.0,
    _M.MAVLINK_MSG_ID_BATTERY_STATUS: 1.0,
    _M.MAVLINK_MSG_ID_HOME_POSITION: 0.2,
    _M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
}

#: REQUEST_DATA_STREAM groups (ArduPilot Rover's STREAM_*_msgs).
_STREAM_GROUPS: dict[int, tuple[int, ...]] = {
    _M.MAV_DATA_STREAM_EXTENDED_STATUS: (
        _M.MAVLINK_MSG_ID_SYS_STATUS,
        _M.MAVLINK_MSG_ID_MISSION_CURRENT,
        _M.MAVLINK_MSG_ID_GPS_RAW_INT,
    ),
    _M.MAV_DATA_STREAM_RC_CHANNELS: (_M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW,),
    _M.MAV_DATA_STREAM_POSITION: (_M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, _M.MAVLINK_MSG_ID_LOCAL_POSITION_NED),
    _M.MAV_DATA_STREAM_EXTRA1: (_M.MAVLINK_MSG_ID_ATTITUDE,),
    _M.MAV_DATA_STREAM_EXTRA2: (_M.MAVLINK_MSG_ID_VFR_HUD,),
    _M.MAV_DATA_STREAM_EXTRA3: (_M.MAVLINK_MSG_ID_SYSTEM_TIME, _M.MAVLINK_MSG_ID_BATTERY_STATUS),
}

_DEDUP_WINDOW_S = 3.0
_OUTPUT_CHECK_S = 0.05
_DEDUPED_COMMANDS = frozenset({400, 176, 300, 193, 20, 224, 179, 178})
_FORCE_ARM_MAGIC = 21196

_FTP_OPEN_FILE_RO = 4
_FTP_ACK, _FTP_NAK = 128, 129
_FTP_ERR_UNKNOWN_COMMAND = 7  # MAV_FTP_ERR_UNKNOWNCOMMAND (the dialect's enum value differs by version)
_FTP_ERR_FILE_NOT_FOUND = 10


@dataclass(slots=True)
class _Stream:
    interval_s: float  # <= 0: off
    default_interval_s: float
    next_s: float = 0.0


def _interval(rate_hz: float) -> float:
    return 1.0 / rate_hz if rate_hz > 0.0 else 0.0


class Autopilot:
    """The autopilot of one simulated boat.

    Parameters
    ----------
    world
        The world (home is its start pose).
    boat
        The physics; the autopilot reads ``boat.truth`` and calls ``boat.set_inputs``.
    sensors
        The noisy readings of the truth.
    values
        Starting parameters: the autopilot table (ArduPilot or PX4 names) plus the ``SIM_`` table.
    px4
        PX4 identity instead of ArduPilot Rover.
    unix_start_s
        Unix time of simulated time 0 (for SYSTEM_TIME).
    """

    def __init__(
        self,
        world: World,
        boat: Boat,
        sensors: Sensors,
        values: ParamValues,
        *,
        px4: bool = False,
        unix_start_s: float = 0.0,
    ) -> None:
        self.world = world
        self.boat = boat
        self.sensors = sensors
        self.is_px4 = px4
        self.params = ParamServer(values)
        self.frame = LocalFrame(world.origin_lat_deg, world.origin_lon_deg)
        self.system_id = int(values["MAV_SYS_ID" if px4 else "SYSID_THISMAV"])
        self.component_id = 1
        self.on_system_id: Callable[[int], None] | None = None
        self.unix_start_s = unix_start_s
        self.outputs = Outputs(output_config(values, px4))
        self.home_north_m = world.start_north_m
        self.home_east_m = world.start_east_m
        self.home_lat_deg, self.home_lon_deg = self.frame.to_geodetic(self.home_north_m, self.home_east_m)
        self.missions = MissionServer(MissionConfig(home_at_zero=not px4), self._home_item)
        self.armed = False
        self.mode = Mode.HOLD if px4 else Mode.MANUAL
        self.speed_m_s = float(values["CRUISE_SPEED"]) if "CRUISE_SPEED" in values else 1.0
        self._streams: dict[int, _Stream] = {}
        for msg_id, default_hz in _DEFAULT_RATES_HZ.items():
            rate = default_hz
            if msg_id == _M.MAVLINK_MSG_ID_GPS_RAW_INT:
                rate = world.sensors.gps_hz
            elif msg_id == _M.MAVLINK_MSG_ID_ATTITUDE:
                rate = world.sensors.compass_hz
            self._streams[msg_id] = _Stream(_interval(rate), _interval(rate))
        self._builders: dict[int, Callable[[float], Message]] = {
            _M.MAVLINK_MSG_ID_HEARTBEAT: self._heartbeat,
            _M.MAVLINK_MSG_ID_SYS_STATUS: self._sys_status,
            _M.MAVLINK_MSG_ID_SYSTEM_TIME: self._system_time,
            _M.MAVLINK_MSG_ID_GPS_RAW_INT: self._gps_raw_int,
            _M.MAVLINK_MSG_ID_ATTITUDE: self._attitude,
            _M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self._local_position,
            _M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self._global_position,
            _M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: self._servo_output_raw,
            _M.MAVLINK_MSG_ID_MISSION_CURRENT: self._mission_current,
            _M.MAVLINK_MSG_ID_VFR_HUD: self._vfr_hud,
            _M.MAVLINK_MSG_ID_BATTERY_STATUS: self._battery_status,
            _M.MAVLINK_MSG_ID_HOME_POSITION: self._home_position,
            _M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: self._extended_sys_state,
        }
        self._next_due_s = 0.0
        self._outputs_check_s = 0.0
        self._announced: tuple[bool, int] = (False, self.mode)
        self._inputs: tuple[float, float, float] | None = None
        self.defer_outputs = False
        self._outputs_stale_at_s: float | None = None
        self._estimate: Estimate | None = None
        self._estimate_t = -1.0
        self._heading_rad = world.start_heading_rad
        self._yaw_rate_rad_s = 0.0
        self._gps_fix = 0
        self._contact_reported: str | None = None
        self._battery_mah = 0.0
        self._battery_t = 0.0
        self._recent: dict[tuple[int, int, int], tuple[tuple[float, ...], int, float]] = {}
        self._pending: list[Message] = []
        self.bad_commands = 0
        self._apply_values(values)
        self._handlers: dict[int, Callable[[Message, float, float], None]] = {
            _M.MAVLINK_MSG_ID_COMMAND_LONG: self._on_command_long,
            _M.MAVLINK_MSG_ID_COMMAND_INT: self._on_command_int,
            _M.MAVLINK_MSG_ID_RC_CHANNELS_OVERRIDE: self._on_rc_override,
            _M.MAVLINK_MSG_ID_PARAM_REQUEST_LIST: self._on_param_list,
            _M.MAVLINK_MSG_ID_PARAM_REQUEST_READ: self._on_param_read,
            _M.MAVLINK_MSG_ID_PARAM_SET: self._on_param_set,
            _M.MAVLINK_MSG_ID_SET_MODE: self._on_set_mode,
            _M.MAVLINK_MSG_ID_REQUEST_DATA_STREAM: self._on_request_data_stream,
            _M.MAVLINK_MSG_ID_MISSION_SET_CURRENT: self._on_mission_set_current,
            _M.MAVLINK_MSG_ID_MISSION_ITEM_REACHED: self._on_item_reached,
            _M.MAVLINK_MSG_ID_FILE_TRANSFER_PROTOCOL: self._on_ftp,
        }
        for msg_id in (
            _M.MAVLINK_MSG_ID_MISSION_COUNT,
            _M.MAVLINK_MSG_ID_MISSION_ITEM_INT,
            _M.MAVLINK_MSG_ID_MISSION_ITEM,
            _M.MAVLINK_MSG_ID_MISSION_REQUEST_LIST,
            _M.MAVLINK_MSG_ID_MISSION_REQUEST_INT,
            _M.MAVLINK_MSG_ID_MISSION_REQUEST,
            _M.MAVLINK_MSG_ID_MISSION_CLEAR_ALL,
            _M.MAVLINK_MSG_ID_MISSION_ACK,
        ):
            self._handlers[msg_id] = self._on_mission

    # --- public API ----------------------------------------------------------------------------

    def receive(self, message: Message, now_s: float, wall_s: float | None = None) -> list[Message]:
        """Handle one decoded message from a peer; returns the messages to send."""
        handler = self._handlers.get(message.get_msgId())
        if handler is None:
            return []
        target = getattr(message, "target_system", None)
        if target is not None and target not in (0, self.system_id):
            return []
        component = getattr(message, "target_component", 0)
        if component not in (0, self.component_id):
            return []
        if message.get_srcSystem() == self.system_id and message.get_srcComponent() == self.component_id:
            return []  # our own echo
        out = self._pending
        self._pending = []
        handler(message, now_s, now_s if wall_s is None else wall_s)
        if self.missions.current_dirty:
            self.missions.current_dirty = False
            out.append(self._mission_current(now_s))
        self._drain_texts(out)
        if self._pending:
            out.extend(self._pending)
            self._pending = []
        return out

    def tick(self, now_s: float, wall_s: float | None = None) -> list[Message]:
        """Advance the autopilot to ``now_s``: streams that are due, time-outs, contact reports."""
        if self._outputs_stale_at_s is not None:
            self.settle_outputs()
        out = self._pending
        self._pending = []
        if now_s >= self._outputs_check_s:  # command time-outs, at 20 Hz
            self._outputs_check_s = now_s + _OUTPUT_CHECK_S
            self.apply_outputs(now_s)
            if self._pending:
                out.extend(self._pending)
                self._pending = []
        contact = self.boat.contact
        if contact is not None and contact != self._contact_reported:
            self._contact_reported = contact
            out.append(codec.statustext(_SEV_CRITICAL, f"Contact: {contact}"))
        if self.missions.current_dirty:
            self.missions.current_dirty = False
            out.append(self._mission_current(now_s))
        out.extend(self.missions.tick(now_s if wall_s is None else wall_s))
        self._drain_texts(out)
        if now_s >= self._next_due_s:
            builders = self._builders
            next_due = math.inf
            for msg_id, stream in self._streams.items():
                interval = stream.interval_s
                if interval <= 0.0:
                    continue
                next_s = stream.next_s
                if now_s >= next_s:
                    out.append(builders[msg_id](now_s))
                    next_s += interval
                    if next_s <= now_s:
                        next_s = now_s + interval
                    stream.next_s = next_s
                if next_s < next_due:  # noqa: PLR1730 - hot loop: a compare is cheaper than min()
                    next_due = next_s
            self._next_due_s = next_due
        return out

    def next_due_s(self) -> float:
        """Simulated time at which the next stream is due."""
        return self._next_due_s

    def companion_announced(self) -> tuple[bool, int] | None:
        """``(armed, mode)`` as the last HEARTBEAT announced it, if armed in one of :data:`COMPANION_MODES`.

        ``None`` otherwise. A companion learns the state from the heartbeat, so this is when it drives.
        """
        armed, mode = self._announced
        return self._announced if armed and mode in COMPANION_MODES else None

    def _reschedule(self) -> None:
        self._next_due_s = min((s.next_s for s in self._streams.values() if s.interval_s > 0.0), default=math.inf)

    def settle_outputs(self) -> None:
        """Apply actuator commands held back by :attr:`defer_outputs` (at the time they arrived)."""
        at_s = self._outputs_stale_at_s
        if at_s is not None:
            self.apply_outputs(at_s)

    def _outputs_changed(self, now_s: float) -> None:
        # With defer_outputs (set by the run loop) the outputs are recomputed once per datagram (the
        # run loop calls settle_outputs after it and before the physics advance), not once per command
        # (three DO_SET_SERVO per control period); the boat only sees the final inputs either way.
        if self.defer_outputs:
            self._outputs_stale_at_s = now_s
        else:
            self.apply_outputs(now_s)

    def apply_outputs(self, now_s: float) -> None:
        """Recompute the outputs and push them into the boat (after an actuator message)."""
        self._outputs_stale_at_s = None
        text = self.outputs.update(now_s, self.armed, self.mode)
        inputs = self.outputs.actuators()
        if inputs != self._inputs:  # the boat keeps its inputs: only changes need passing on
            self._inputs = inputs
            self.boat.set_inputs(*inputs)
        if text is not None:
            self._pending.append(codec.statustext(_SEV_WARNING, text))

    def statustext(self, severity: int, text: str) -> None:
        """Queue a STATUSTEXT for the next :meth:`receive` / :meth:`tick`."""
        self._pending.append(codec.statustext(severity, text))

    # --- parameters -------------------------------------------------------------------------------

    def _apply_values(self, values: ParamValues) -> None:
        self.outputs.configure(output_config(values, self.is_px4))
        new_id = int(values["MAV_SYS_ID" if self.is_px4 else "SYSID_THISMAV"])
        if new_id != self.system_id:
            self.system_id = new_id
            if self.on_system_id is not None:
                self.on_system_id(new_id)

    def _on_param_list(self, message: Message, now_s: float, wall_s: float) -> None:
        bytewise = self.is_px4
        self._pending.extend(codec.param_value(r, bytewise) for r in self.params.list_all())

    def _on_param_read(self, message: Message, now_s: float, wall_s: float) -> None:
        name = codec.param_name(message)
        report = self.params.read(name, int(message.param_index))
        if report is None:
            self._pending.append(codec.statustext(_SEV_WARNING, f"Param read: unknown {name or message.param_index}"))
            return
        self._pending.append(codec.param_value(report, self.is_px4))

    def _on_param_set(self, message: Message, now_s: float, wall_s: float) -> None:
        name = codec.param_name(message)
        outcome = self.params.set(name, codec.param_set_value(message, self.is_px4))
        if outcome.report is None:
            self._pending.append(codec.statustext(_SEV_WARNING, f"Param set: unknown {name}"))
            return
        if outcome.error is not None:
            self._pending.append(codec.statustext(_SEV_WARNING, outcome.error))
        if outcome.changed:
            self._apply_values(self.params.values)
            self.apply_outputs(now_s)
        self._pending.append(codec.param_value(outcome.report, self.is_px4))

    # --- commands ---------------------------------------------------------------------------------

    def _on_command_long(self, message: Message, now_s: float, wall_s: float) -> None:
        params = (
            message.param1,
            message.param2,
            message.param3,
            message.param4,
            message.param5,
            message.param6,
            message.param7,
        )
        self._command(message, int(message.command), params, int(message.confirmation), False, now_s, wall_s)

    def _on_command_int(self, message: Message, now_s: float, wall_s: float) -> None:
        params = (
            message.param1,
            message.param2,
            message.param3,
            message.param4,
            float(message.x),
            float(message.y),
            message.z,
        )
        self._command(message, int(message.command), params, 0, True, now_s, wall_s)

    def _command(  # noqa: PLR0917 - the decoded envelope of COMMAND_LONG / COMMAND_INT
        self,
        message: Message,
        command: int,
        params: tuple[float, ...],
        confirmation: int,
        is_int: bool,
        now_s: float,
        wall_s: float,
    ) -> None:
        sender_sys, sender_comp = message.get_srcSystem(), message.get_srcComponent()
        key = (sender_sys, sender_comp, command)
        if command in _DEDUPED_COMMANDS:
            previous = self._recent.get(key)
            if (
                previous is not None
                and confirmation > 0
                and wall_s - previous[2] <= _DEDUP_WINDOW_S
                and _same(previous[0], params)
            ):
                self._pending.append(codec.command_ack(command, previous[1], sender_sys, sender_comp))
                return
        result, after = self._execute(command, params, is_int, now_s)
        if command in _DEDUPED_COMMANDS:
            self._recent[key] = (params, result, wall_s)
        self._pending.append(codec.command_ack(command, result, sender_sys, sender_comp))
        if after:
            self._pending.extend(after)

    def _execute(  # noqa: PLR0911, PLR0912 - one branch per MAV_CMD, as the dispatch table it is
        self, command: int, p: tuple[float, ...], is_int: bool, now_s: float
    ) -> tuple[int, list[Message]]:
        if command == _M.MAV_CMD_DO_SET_SERVO:  # first: three of them every control period
            outcome = self.outputs.set_servo(int(p[0]) if math.isfinite(p[0]) else -1, p[1], now_s)
            if outcome.text:
                self.statustext(_SEV_INFO, outcome.text)
            if outcome.result == _ACCEPTED:
                self._outputs_changed(now_s)
            return outcome.result, []
        if command == _M.MAV_CMD_COMPONENT_ARM_DISARM:
            return self._arm(p[0], p[1], now_s), []
        if command == _M.MAV_CMD_DO_SET_MODE:
            return self._set_mode_command(p), []
        if command == _M.MAV_CMD_MISSION_START:
            if p[0] != 0.0 or p[1] != 0.0:
                return _DENIED, []
            if not self.missions.has_mission:
                self.statustext(_SEV_WARNING, "Mission start: no mission")
                return _FAILED, []
            self.mode = Mode.AUTO
            self.missions.start()
            return _ACCEPTED, []
        if command == _M.MAV_CMD_DO_PAUSE_CONTINUE:
            if self.mode != Mode.AUTO:
                return _FAILED, []
            if p[0] == 0.0:
                self.missions.pause(True)
            elif p[0] == 1.0:
                self.missions.pause(False)
            else:
                return _DENIED, []
            return _ACCEPTED, []
        if command == _M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return self._change_mode(Mode.RTL), []
        if command == _M.MAV_CMD_DO_SET_ACTUATOR:
            outcome = self.outputs.set_actuator(p[:6], p[6], now_s)
            if outcome.result == _ACCEPTED:
                self._outputs_changed(now_s)
            return outcome.result, []
        if command == _M.MAV_CMD_DO_SET_MISSION_CURRENT:
            seq = self.missions.current_seq if p[0] == -1.0 else int(p[0]) if math.isfinite(p[0]) else -2
            if not self.missions.set_current(seq, reset=p[1] == 1.0):
                self.statustext(_SEV_WARNING, f"Mission: no item {seq}")
                return _DENIED, []
            return _ACCEPTED, []
        if command == _M.MAV_CMD_DO_CHANGE_SPEED:
            if p[0] not in (0.0, 1.0):
                return _DENIED, []
            if p[1] > 0.0:
                self.speed_m_s = float(p[1])
            return _ACCEPTED, []
        if command == _M.MAV_CMD_DO_SET_HOME:
            return self._set_home(p, is_int), []
        if command == _M.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self._set_interval(p[0], p[1]), []
        if command == _M.MAV_CMD_GET_MESSAGE_INTERVAL:
            msg_id = int(p[0]) if math.isfinite(p[0]) else -1
            stream = self._streams.get(msg_id)
            interval_us = 0 if stream is None else (-1 if stream.interval_s <= 0.0 else round(stream.interval_s * 1e6))
            return _ACCEPTED, [codec.message_interval(max(0, msg_id), interval_us)]
        if command == _M.MAV_CMD_REQUEST_MESSAGE:
            return self._request_message(p[0], now_s)
        if command == _M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            return _ACCEPTED, [self._autopilot_version()]
        return _UNSUPPORTED, []

    def _arm(self, value: float, magic: float, now_s: float) -> int:
        if value == 0.0:
            if self.armed:
                self.armed = False
                self.statustext(_SEV_INFO, "Disarming motors")
                self.apply_outputs(now_s)
            return _ACCEPTED
        if value != 1.0:
            return _DENIED
        if self.armed:
            return _ACCEPTED
        if magic != _FORCE_ARM_MAGIC:
            reason = self._prearm_failure()
            if reason is not None:
                self.statustext(_SEV_CRITICAL, f"PreArm: {reason}")
                return _FAILED
        self.armed = True
        self.statustext(_SEV_INFO, "Arming motors")
        self.apply_outputs(now_s)
        return _ACCEPTED

    def _prearm_failure(self) -> str | None:
        checks_on = self.is_px4 or self.params.values["ARMING_CHECK"] != 0
        if not checks_on:
            return None
        if self._gps_fix < 3:
            return "GPS 1: Bad fix"
        contact = self.boat.truth.contact
        if contact is not None:
            return f"Hull in contact with {contact}"
        return None

    def _set_mode_command(self, p: tuple[float, ...]) -> int:
        if not math.isfinite(p[1]):
            return _DENIED
        if self.is_px4:
            mode = PX4_MODES.get((int(p[1]), int(p[2]) if math.isfinite(p[2]) else 0))
            if mode is None:
                return _DENIED
            return self._change_mode(mode)
        return self._change_mode(int(p[1]))

    def _change_mode(self, mode: int) -> int:
        if (self.is_px4 and mode not in _PX4_ENCODE) or (not self.is_px4 and mode not in ARDUPILOT_MODES):
            return _DENIED
        if mode == Mode.AUTO:
            if not self.missions.has_mission:
                self.statustext(_SEV_WARNING, "Mode change to AUTO failed: no mission")
                return _FAILED
            self.missions.start()
        if mode != self.mode:
            self.mode = mode
            self.missions.current_dirty = True
        return _ACCEPTED

    def _on_set_mode(self, message: Message, now_s: float, wall_s: float) -> None:
        custom = int(message.custom_mode)
        if self.is_px4:
            mode = PX4_MODES.get(((custom >> 16) & 0xFF, (custom >> 24) & 0xFF))
            if mode is not None:
                self._change_mode(mode)
        else:
            self._change_mode(custom)

    def _set_home(self, p: tuple[float, ...], is_int: bool) -> int:
        if p[0] == 1.0:
            estimate = self._fused(self.boat.truth)
            north, east = estimate.north_m, estimate.east_m
        else:
            scale = 1e-7 if is_int else 1.0
            lat, lon = p[4] * scale, p[5] * scale
            if not (math.isfinite(lat) and math.isfinite(lon) and -90 <= lat <= 90 and -180 <= lon <= 180):
                return _DENIED
            if lat == 0.0 and lon == 0.0:
                return _DENIED
            north, east = self.frame.to_local(lat, lon)
        self.home_north_m, self.home_east_m = north, east
        self.home_lat_deg, self.home_lon_deg = self.frame.to_geodetic(north, east)
        self._pending.append(self._home_position(0.0))
        return _ACCEPTED

    def _set_interval(self, msg_id_value: float, interval_us: float) -> int:
        if not (math.isfinite(msg_id_value) and math.isfinite(interval_us)):
            return _DENIED
        stream = self._streams.get(int(msg_id_value))
        if stream is None:
            return _DENIED
        if interval_us < 0:
            stream.interval_s = 0.0
        elif interval_us == 0:
            stream.interval_s = stream.default_interval_s
        else:
            stream.interval_s = self._cap_interval(int(msg_id_value), interval_us * 1e-6)
        stream.next_s = 0.0
        self._reschedule()
        return _ACCEPTED

    def _cap_interval(self, msg_id: int, interval_s: float) -> float:
        if msg_id == _M.MAVLINK_MSG_ID_GPS_RAW_INT and self.world.sensors.gps_hz > 0:
            return max(interval_s, 1.0 / self.world.sensors.gps_hz)
        return interval_s

    def _on_request_data_stream(self, message: Message, now_s: float, wall_s: float) -> None:
        stream_id = int(message.req_stream_id)
        rate = float(message.req_message_rate)
        start = int(message.start_stop) != 0
        groups = list(_STREAM_GROUPS) if stream_id == _M.MAV_DATA_STREAM_ALL else [stream_id]
        for group in groups:
            for msg_id in _STREAM_GROUPS.get(group, ()):
                stream = self._streams[msg_id]
                stream.interval_s = self._cap_interval(msg_id, 1.0 / rate) if start and rate > 0 else 0.0
                stream.next_s = 0.0
        self._reschedule()

    def _request_message(self, msg_id_value: float, now_s: float) -> tuple[int, list[Message]]:
        msg_id = int(msg_id_value) if math.isfinite(msg_id_value) else -1
        if msg_id == _M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return _ACCEPTED, [self._autopilot_version()]
        builder = self._builders.get(msg_id)
        if builder is None:
            return _UNSUPPORTED, []
        return _ACCEPTED, [builder(now_s)]

    def _autopilot_version(self) -> Message:
        if self.is_px4:
            caps = _CAPABILITIES_COMMON | _CAP_BYTEWISE
            version = (1 << 24) | (15 << 16) | (0 << 8) | 255
        else:
            caps = _CAPABILITIES_COMMON | _CAP_C_CAST
            version = (4 << 24) | (5 << 16) | (0 << 8) | 255
        return codec.autopilot_version(caps, version, b"nsbsim01", 0x4E5342)

    # --- actuators, missions, FTP -----------------------------------------------------------------

    def _on_rc_override(self, message: Message, now_s: float, wall_s: float) -> None:
        channels = [getattr(message, f"chan{k}_raw", 0) for k in range(1, 19)]
        if self.outputs.rc_override(message.get_srcSystem(), channels, now_s):
            self._outputs_changed(now_s)

    def _on_mission(self, message: Message, now_s: float, wall_s: float) -> None:
        self._pending.extend(self.missions.handle(message, wall_s))

    def _on_mission_set_current(self, message: Message, now_s: float, wall_s: float) -> None:
        seq = int(message.seq)
        if not self.missions.set_current(seq):
            self._pending.append(codec.statustext(_SEV_WARNING, f"Mission: no item {seq}"))
        self.missions.current_dirty = True  # always answer, so a retrying client sees the state

    def _on_item_reached(self, message: Message, now_s: float, wall_s: float) -> None:
        self.missions.reached(int(message.seq))

    def _on_ftp(self, message: Message, now_s: float, wall_s: float) -> None:
        payload = bytes(message.payload)
        if len(payload) < 12:
            return
        seq = payload[0] | (payload[1] << 8)
        session, opcode = payload[2], payload[3]
        reply = bytearray(12)
        reply[0:2] = ((seq + 1) & 0xFFFF).to_bytes(2, "little")
        reply[2] = session
        reply[5] = opcode
        if opcode in (1, 2):  # TerminateSession, ResetSessions: nothing open, fine
            reply[3] = _FTP_ACK
        else:
            reply[3] = _FTP_NAK
            reply[4] = 1
            error = _FTP_ERR_FILE_NOT_FOUND if opcode in (_FTP_OPEN_FILE_RO, 3, 14) else _FTP_ERR_UNKNOWN_COMMAND
            reply.append(error)
        self._pending.append(codec.ftp(message.get_srcSystem(), message.get_srcComponent(), bytes(reply)))

    def _drain_texts(self, out: list[Message]) -> None:
        texts = self.missions.texts
        if texts:
            out.extend(codec.statustext(sev, text) for sev, text in texts)
            texts.clear()

    def _home_item(self) -> MissionItem:
        return MissionItem(
            0, 0, 16, 0, 1, 0.0, 0.0, 0.0, 0.0, round(self.home_lat_deg * 1e7), round(self.home_lon_deg * 1e7), 0.0, 0
        )

    # --- telemetry ----------------------------------------------------------------------------------

    def _fused(self, truth: Truth) -> Estimate:
        if self._estimate is None or truth.t_s != self._estimate_t:
            self._estimate = self.sensors.fused(truth)
            self._estimate_t = truth.t_s
        return self._estimate

    def _custom_mode(self) -> int:
        if self.is_px4:
            main, sub = _PX4_ENCODE.get(self.mode, (4, 3))
            return (main << 16) | (sub << 24)
        return self.mode

    def _heartbeat(self, now_s: float) -> Message:
        self._announced = (self.armed, self.mode)
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self.armed:
            base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        if self.mode == Mode.AUTO:
            base |= mavlink.MAV_MODE_FLAG_AUTO_ENABLED | mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
        elif self.mode == Mode.GUIDED:
            base |= mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
        elif self.mode in (Mode.MANUAL, Mode.ACRO, Mode.STEERING):
            base |= mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        if self.boat.contact is not None:
            status = mavlink.MAV_STATE_CRITICAL
        else:
            status = mavlink.MAV_STATE_ACTIVE if self.armed else mavlink.MAV_STATE_STANDBY
        autopilot = mavlink.MAV_AUTOPILOT_PX4 if self.is_px4 else mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
        return codec.heartbeat(mavlink.MAV_TYPE_SURFACE_BOAT, autopilot, base, self._custom_mode(), status)

    def _sys_status(self, now_s: float) -> Message:
        health = _SENSORS_PRESENT
        if self._gps_fix < 3:
            health &= ~mavlink.MAV_SYS_STATUS_SENSOR_GPS
        if self._prearm_failure() is not None:
            health &= ~mavlink.MAV_SYS_STATUS_PREARM_CHECK
        voltage, current, remaining = self._battery(now_s)
        return codec.sys_status(_SENSORS_PRESENT, _SENSORS_PRESENT, health, voltage, current, remaining)

    def _battery(self, now_s: float) -> tuple[float, float, int]:
        values = self.params.values
        truth = self.boat.truth
        profile = self.boat.profile
        load = (abs(truth.thrust_left_n) + abs(truth.thrust_right_n)) / max(1e-6, 2.0 * profile.thrust_forward_max_n)
        current = 0.3 + 15.0 * load
        dt = max(0.0, now_s - self._battery_t)
        self._battery_t = now_s
        self._battery_mah += current * dt / 3.6
        capacity = float(values["SIM_BATT_MAH"])
        remaining = max(0, min(100, round(100.0 * (1.0 - self._battery_mah / capacity))))
        return float(values["SIM_BATT_V"]), current, remaining

    def _system_time(self, now_s: float) -> Message:
        return codec.system_time(round((self.unix_start_s + now_s) * 1e6), round(now_s * 1000.0))

    def _gps_raw_int(self, now_s: float) -> Message:
        truth = self.boat.truth
        if self.params.values["SIM_GPS_DISABLE"] != 0:
            self._gps_fix = 1
            return codec.gps_raw_int(round(now_s * 1e6), 1, 0.0, 0.0, 0.0, 99.99, 0.0, 0.0, 0)
        fix = self.sensors.gps(truth)
        self._gps_fix = fix.fix_type
        lat, lon = self.frame.to_geodetic(fix.north_m, fix.east_m)
        return codec.gps_raw_int(
            round(now_s * 1e6), fix.fix_type, lat, lon, 0.0, fix.eph_m, fix.speed_m_s, fix.course_rad, fix.satellites
        )

    def _attitude(self, now_s: float) -> Message:
        heading_rad, yaw_rate_rad_s = self.boat.heading_and_rate()  # no Truth snapshot: ~3 of 4 ticks need only this
        self._heading_rad = self.sensors.compass_of(heading_rad)
        self._yaw_rate_rad_s = self.sensors.gyro_of(yaw_rate_rad_s)
        return codec.attitude(round(now_s * 1000.0), self._heading_rad, self._yaw_rate_rad_s)

    def _local_position(self, now_s: float) -> Message:
        e = self._fused(self.boat.truth)
        return codec.local_position_ned(
            round(now_s * 1000.0),
            e.north_m - self.home_north_m,
            e.east_m - self.home_east_m,
            e.velocity_north_m_s,
            e.velocity_east_m_s,
        )

    def _global_position(self, now_s: float) -> Message:
        e = self._fused(self.boat.truth)
        lat, lon = self.frame.to_geodetic(e.north_m, e.east_m)
        return codec.global_position_int(
            round(now_s * 1000.0), lat, lon, 0.0, e.velocity_north_m_s, e.velocity_east_m_s, e.heading_rad
        )

    def _servo_output_raw(self, now_s: float) -> Message:
        return codec.servo_output_raw(round(now_s * 1e6), self.outputs.pwm_us)

    def _mission_current(self, now_s: float) -> Message:
        return self.missions.current_message(self.mode == Mode.AUTO)

    def _vfr_hud(self, now_s: float) -> Message:
        e = self._fused(self.boat.truth)
        left, right, _ = self.outputs.actuators()
        speed = math.hypot(e.velocity_north_m_s, e.velocity_east_m_s)
        return codec.vfr_hud(speed, e.heading_rad, 50.0 * (left + right))

    def _battery_status(self, now_s: float) -> Message:
        voltage, current, remaining = self._battery(now_s)
        return codec.battery_status(voltage, current, self._battery_mah, remaining)

    def _home_position(self, now_s: float) -> Message:
        return codec.home_position(self.home_lat_deg, self.home_lon_deg, 0.0, 0.0, 0.0)

    def _extended_sys_state(self, now_s: float) -> Message:
        return codec.extended_sys_state(mavlink.MAV_LANDED_STATE_ON_GROUND)


def _same(a: tuple[float, ...], b: tuple[float, ...]) -> bool:
    return all(x == y or (math.isnan(x) and math.isnan(y)) for x, y in zip(a, b, strict=True))
