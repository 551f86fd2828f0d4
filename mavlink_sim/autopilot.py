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
  parameter-encoding bit; the ArduPilot flavour also SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT and
  SET_ATTITUDE_TARGET as Rover advertises them (GCS_MAVLINK_Rover::capabilities; the targets are taken in
  GUIDED with Rover's checks but not steered to: the companion drives the outputs); no FTP bit.
* Telemetry streamed unprompted at default rates (GPS_RAW_INT at the world's GPS rate, GLOBAL_POSITION_INT
  and LOCAL_POSITION_NED 10 Hz from the fused estimate, ATTITUDE at the compass rate from compass + gyro,
  ...), changed by SET_MESSAGE_INTERVAL and REQUEST_DATA_STREAM per link (``receive(..., link=)``: the
  link a request came on; messages for some links only carry :data:`mavlink_sim.telemetry.LINKS_ATTR` /
  :data:`~mavlink_sim.telemetry.EXCEPT_ATTR` for the router).
  GPS_RAW_INT never goes faster than the receiver. The streams and the message builders are
  :mod:`mavlink_sim.telemetry`.
* The simulator does not steer (in AUTO, GUIDED, LOITER, RTL its own motor outputs stay at trim), but it
  sequences the mission as Rover does, in AUTO only, on its own fused position
  (:mod:`mavlink_sim.sequencer`: WP_RADIUS, MISSION_ITEM_REACHED of its own, COMPLETE and MIS_DONE_BEHAVE;
  reports from others are not acted on), and passes actuator commands through as ArduPilot's output
  stage does (:mod:`mavlink_sim.outputs`: no time-out on DO_SET_SERVO, pass-through in every mode).
* PX4 OFFBOARD (:mod:`mavlink_sim.offboard`): entered only with a fresh setpoint stream; in it, a stream
  older than ``COM_OF_LOSS_T`` is the ``COM_OBL_RC_ACT`` fallback (Hold, Return or Disarm).
* SYS_STATUS carries the geofence bits as ``AC_Fence`` reports them (:mod:`mavlink_sim.fence`).
* Lua scripts (ArduPilot flavour, ``SCR_ENABLE`` 1, ``scripts=``): run by :mod:`mavlink_sim.scripting` on
  the autopilot's clock; every received frame is offered to them, their texts and NAMED_VALUE_FLOATs are
  sent, their parameters join the table, their servo overrides go to the output stage. A script's error
  stops that script (``Lua: ...`` CRITICAL), never the autopilot.
* Signing (:mod:`mavlink_sim.signing`) is the run loop's: SETUP_SIGNING is handed to
  :attr:`Autopilot.on_setup_signing`.
* Commands (:mod:`mavlink_sim.commands`): retried with a higher ``confirmation`` and the same parameters
  within 3 s they are ACKed again with the first result, not executed twice.
* A contact latched by the physics: STATUSTEXT CRITICAL ``Contact: <name>`` once.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path

from mavlink_sim import codec
from mavlink_sim.boat import Boat
from mavlink_sim.codec import Message, MissionItem, mavlink
from mavlink_sim.commands import Commands
from mavlink_sim.geodesy import LocalFrame
from mavlink_sim.missions import MISSION, RALLY, MissionConfig, MissionServer
from mavlink_sim.modes import ARDUPILOT_MODES, COMPANION_MODES, PX4_MODES, Mode
from mavlink_sim.offboard import LossAction, Offboard, loss_action, setpoint_has_control
from mavlink_sim.outputs import Outputs, output_config
from mavlink_sim.scripting import MAX_TEXT, ScriptHost
from mavlink_sim.sensors import Sensors
from mavlink_sim.telemetry import Telemetry
from mavlink_sim.world import World
from params.protocol import ParamServer
from params.spec import ParamSpec, ParamType
from params.values import ParamValues

__all__ = ["ARDUPILOT_MODES", "COMPANION_MODES", "PX4_MODES", "Autopilot", "Mode"]

_M = mavlink
_SEV_CRITICAL: int = mavlink.MAV_SEVERITY_CRITICAL
_SEV_WARNING: int = mavlink.MAV_SEVERITY_WARNING

_OUTPUT_CHECK_S = 0.05
_MISSION_CHECK_S = 0.1  # AP_Mission::update runs in the 10 Hz+ mode update
#: A check due this close after a tick runs in that tick: the checks' and the streams' times are sums of
#: their periods, which round differently (0.7999999999999999 against 0.8), and a tick of its own a
#: femtosecond later would cost a whole tick.
_DUE_EPS_S = 1e-6


def _next_check(due_s: float, now_s: float, period_s: float) -> float:
    """The next time of a periodic check that ran at ``now_s`` (due at ``due_s``): on its own grid."""
    next_s = due_s + period_s
    return next_s if next_s > now_s else now_s + period_s


_MIS_DONE_ACRO, _MIS_DONE_MANUAL = 2, 3
_ACC_IGNORE = 0b111000000  # POSITION_TARGET_TYPEMASK_AX/AY/AZ_IGNORE

_FTP_OPEN_FILE_RO = 4
_FTP_ACK, _FTP_NAK = 128, 129
_FTP_ERR_UNKNOWN_COMMAND = 7  # MAV_FTP_ERR_UNKNOWNCOMMAND (the dialect's enum value differs by version)
_FTP_ERR_FILE_NOT_FOUND = 10
_SCRIPT_PARAM_LIMIT = 3.4e38  # a script parameter is an AP_Float: any finite float32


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
    scripts
        Lua scripts (the FC's ``APM/scripts``), run when ``SCR_ENABLE`` is 1 (ArduPilot flavour only).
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
        scripts: Sequence[Path] = (),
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
        # ArduPilot writes mission and rally items as they arrive (not atomic); PX4's dataman is double-buffered.
        stored_as_received = frozenset() if px4 else frozenset({MISSION, RALLY})
        self.missions = MissionServer(
            MissionConfig(
                home_at_zero=not px4,
                stored_as_received=stored_as_received,
                ack_cancels=frozenset({mavlink.MAV_MISSION_OPERATION_CANCELLED}) if px4 else frozenset(),
            ),
            self._home_item,
            self.frame.to_local,
        )
        self.armed = False
        self.mode = Mode.HOLD if px4 else Mode.MANUAL
        self.speed_m_s = float(values["CRUISE_SPEED"]) if "CRUISE_SPEED" in values else 1.0
        self.telemetry = Telemetry(self)
        self.commands = Commands(self)
        self._outputs_check_s = 0.0
        self._inputs: tuple[float, float, float] | None = None
        self.defer_outputs = False
        self._outputs_stale_at_s: float | None = None
        self._contact_reported: str | None = None
        self._next_mission_check_s = 0.0
        self.on_setup_signing: Callable[[bytes, int], None] | None = None
        """Called with (secret key, initial timestamp) of a SETUP_SIGNING (the run loop owns signing)."""
        self.link: object | None = None
        """The link of the message being handled (``None``: the shared link of a sans-I/O test)."""
        self.offboard = Offboard()
        """PX4: the offboard proof of life (:mod:`mavlink_sim.offboard`)."""
        self.guided_target: tuple[float, float] | None = None
        """The last GUIDED position target accepted (lat_deg, lon_deg); the simulator does not steer to it."""
        self._pending: list[Message] = []
        self.bad_commands = 0
        self._apply_values(values)
        self._now_s = 0.0
        self._script_outputs = False
        self._links: dict[int, int] = {}
        #: The Lua scripting engine (``None`` unless SCR_ENABLE is 1 and there are scripts).
        self.scripting: ScriptHost | None = None
        if scripts and not px4 and int(values["SCR_ENABLE"]) == 1:
            self.scripting = ScriptHost(self, int(values["SCR_VM_I_COUNT"]))
            for path in scripts:
                self.scripting.load(Path(path))
        self._handlers: dict[int, Callable[[Message, float, float], None]] = {
            _M.MAVLINK_MSG_ID_COMMAND_LONG: self.commands.on_command_long,
            _M.MAVLINK_MSG_ID_COMMAND_INT: self.commands.on_command_int,
            _M.MAVLINK_MSG_ID_RC_CHANNELS_OVERRIDE: self._on_rc_override,
            _M.MAVLINK_MSG_ID_PARAM_REQUEST_LIST: self._on_param_list,
            _M.MAVLINK_MSG_ID_PARAM_REQUEST_READ: self._on_param_read,
            _M.MAVLINK_MSG_ID_PARAM_SET: self._on_param_set,
            _M.MAVLINK_MSG_ID_SET_MODE: self.commands.on_set_mode,
            _M.MAVLINK_MSG_ID_REQUEST_DATA_STREAM: self._on_request_data_stream,
            _M.MAVLINK_MSG_ID_MISSION_SET_CURRENT: self._on_mission_set_current,
            _M.MAVLINK_MSG_ID_SET_POSITION_TARGET_GLOBAL_INT: self._on_position_target,
            _M.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED: self._on_position_target,
            _M.MAVLINK_MSG_ID_FILE_TRANSFER_PROTOCOL: self._on_ftp,
            _M.MAVLINK_MSG_ID_SETUP_SIGNING: self._on_setup_signing,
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

    def receive(
        self, message: Message, now_s: float, wall_s: float | None = None, link: object | None = None
    ) -> list[Message]:
        """Handle one decoded message from a peer (that came on ``link``); returns the messages to send."""
        scripting = self.scripting
        if scripting is not None and scripting.accepts(message.get_msgId()):
            self._now_s = now_s
            channel = self._links.setdefault(id(link), len(self._links))
            scripting.offer(bytes(message.get_msgbuf()), message.get_msgId(), channel, self.script_millis())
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
        self.link = link
        handler(message, now_s, now_s if wall_s is None else wall_s)
        if self.missions.sequencer.dirty:
            self.missions.sequencer.dirty = False
            out.append(self.telemetry.mission_current(now_s))
        self._drain_texts(out)
        if self._pending:
            out.extend(self._pending)
            self._pending = []
        return out

    def tick(self, now_s: float, wall_s: float | None = None) -> list[Message]:
        """Advance the autopilot to ``now_s``: streams that are due, time-outs, contact reports."""
        if self._outputs_stale_at_s is not None:
            self.settle_outputs()
        scripting = self.scripting
        if scripting is not None:
            self._now_s = now_s
            now_ms = self.script_millis()
            if now_ms >= scripting.next_due_ms():
                scripting.run_due(now_ms)
                if self._script_outputs:
                    self._script_outputs = False
                    self.apply_outputs(now_s)
        out = self._pending
        self._pending = []
        if now_s >= self._outputs_check_s - _DUE_EPS_S:  # command time-outs, at 20 Hz
            self._outputs_check_s = _next_check(self._outputs_check_s, now_s, _OUTPUT_CHECK_S)
            self.apply_outputs(now_s)
            if self._pending:
                out.extend(self._pending)
                self._pending = []
        if self.is_px4 and self.mode == Mode.GUIDED and self.armed:
            self._check_offboard(now_s)
        if self.mode == Mode.AUTO and now_s >= self._next_mission_check_s - _DUE_EPS_S:
            self._next_mission_check_s = _next_check(self._next_mission_check_s, now_s, _MISSION_CHECK_S)
            self._run_mission(now_s, out)
        contact = self.boat.contact
        if contact is not None and contact != self._contact_reported:
            self._contact_reported = contact
            out.append(codec.statustext(_SEV_CRITICAL, f"Contact: {contact}"))
        if self.missions.sequencer.dirty:
            self.missions.sequencer.dirty = False
            out.append(self.telemetry.mission_current(now_s))
        out.extend(self.missions.tick(now_s if wall_s is None else wall_s))
        self._drain_texts(out)
        telemetry = self.telemetry
        if now_s >= telemetry.next_due_s:
            telemetry.stream(now_s, out)
        return out

    def next_due_s(self) -> float:
        """Simulated time at which the next stream, output check, mission check or Lua script run is due.

        The checks have times of their own (``_OUTPUT_CHECK_S``, ``_MISSION_CHECK_S``): a tick is not only
        for the streams, which may all be slower than the checks (a companion's 10 Hz per-link rates).
        """
        due = self.telemetry.next_due_s
        if self._outputs_check_s < due - _DUE_EPS_S:  # within it: the stream's tick runs the check
            due = self._outputs_check_s
        if self.mode == Mode.AUTO and self._next_mission_check_s < due - _DUE_EPS_S:
            due = self._next_mission_check_s
        if self.scripting is not None:
            script_s = self.scripting.next_due_ms() * 1e-3
            if script_s < due:
                return script_s
        return due

    def companion_announced(self) -> tuple[bool, int] | None:
        """``(armed, mode)`` as the last HEARTBEAT announced it, if armed in one of :data:`COMPANION_MODES`.

        ``None`` otherwise. A companion learns the state from the heartbeat, so this is when it drives.
        """
        announced = self.telemetry.announced
        armed, mode = announced
        return announced if armed and mode in COMPANION_MODES else None

    def companion_state(self) -> tuple[bool, int] | None:
        """``(armed, mode)`` now (announced or not) if armed in one of :data:`COMPANION_MODES`, else ``None``."""
        return (True, self.mode) if self.armed and self.mode in COMPANION_MODES else None

    def announce(self, now_s: float) -> Message:
        """A HEARTBEAT now, out of its schedule (it records the announced state, see :meth:`companion_announced`)."""
        return self.telemetry.heartbeat(now_s)

    def hold(self, now_s: float, wall_s: float, repeat: bool) -> list[Message]:
        """While lockstep time is held at ``now_s``: protocol time-outs, queued texts, and the telemetry again.

        Nothing moves: no physics, no command time-outs, no new sensor readings (see
        :meth:`mavlink_sim.telemetry.Telemetry.repeat`). ``repeat``: include the repeated telemetry.
        """
        out = self._pending
        self._pending = []
        if self.missions.sequencer.dirty:
            self.missions.sequencer.dirty = False
            out.append(self.telemetry.mission_current(now_s))
        out.extend(self.missions.tick(wall_s))
        self._drain_texts(out)
        if repeat:
            out.extend(self.telemetry.repeat(now_s))
        return out

    def queue(self, *messages: Message) -> None:
        """Queue messages for the next :meth:`receive` / :meth:`tick` (replies of the command dispatch)."""
        self._pending.extend(messages)

    def statustext(self, severity: int, text: str) -> None:
        """Queue a STATUSTEXT for the next :meth:`receive` / :meth:`tick`."""
        self._pending.append(codec.statustext(severity, text))

    def prearm_failure(self) -> str | None:
        """Why arming would be refused now (``None``: it would not be)."""
        checks_on = self.is_px4 or self.params.values["ARMING_CHECK"] != 0
        if not checks_on:
            return None
        if self.telemetry.gps_fix < 3:
            return "GPS 1: Bad fix"
        contact = self.boat.truth.contact
        if contact is not None:
            return f"Hull in contact with {contact}"
        return None

    # --- actuators --------------------------------------------------------------------------------

    def settle_outputs(self) -> None:
        """Apply actuator commands held back by :attr:`defer_outputs` (at the time they arrived)."""
        at_s = self._outputs_stale_at_s
        if at_s is not None:
            self.apply_outputs(at_s)

    def outputs_changed(self, now_s: float) -> None:
        """An actuator message changed an output: push the outputs into the boat now, or once per datagram."""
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

    def _on_rc_override(self, message: Message, now_s: float, wall_s: float) -> None:
        channels = [getattr(message, f"chan{k}_raw", 0) for k in range(1, 19)]
        if self.outputs.rc_override(message.get_srcSystem(), channels, now_s):
            self.outputs_changed(now_s)

    # --- what Lua scripts reach (mavlink_sim.scripting.ScriptVehicle) ---------------------------------

    def script_millis(self) -> int:
        """AP_HAL::millis(): the autopilot's clock in whole milliseconds.

        A time that :meth:`next_due_s` gave (a script's due millisecond / 1000) maps back to that very
        millisecond, whatever the float rounding: the run loop that advanced to it must find it due.
        """
        return math.floor(self._now_s * 1000.0 + 1e-6)

    def script_text(self, severity: int, text: str) -> None:
        """gcs:send_text: a STATUSTEXT cut to 50 characters (GCS_SEND_TEXT)."""
        self.statustext(severity, text[:MAX_TEXT])

    def script_named_float(self, name: str, value: float) -> None:
        """gcs:send_named_float: NAMED_VALUE_FLOAT with the boot time."""
        self._pending.append(
            mavlink.MAVLink_named_value_float_message(self.script_millis() & 0xFFFFFFFF, name.encode()[:10], value)
        )

    def script_param_get(self, name: str) -> float | None:
        """param:get."""
        values = self.params.values
        return float(values[name]) if name in values else None

    def script_param_set(self, name: str, value: float) -> bool:
        """param:set (the parameter's own checks apply)."""
        if name not in self.params.values:
            return False
        outcome = self.params.set(name, value)
        if outcome.changed:
            self._apply_values(self.params.values)
        return outcome.accepted

    def script_add_param(self, name: str, default: float) -> bool:
        """param:add_param: a float parameter joins the table (an existing one keeps its value)."""
        values = self.params.values
        if name in values:
            return True
        if not math.isfinite(default) or abs(default) > _SCRIPT_PARAM_LIMIT:
            return False
        spec = ParamSpec(
            name, default, -_SCRIPT_PARAM_LIMIT, _SCRIPT_PARAM_LIMIT, "", "Lua script parameter", ParamType.REAL32
        )
        self.params = ParamServer(ParamValues((*values.specs, spec), dict(values.items())))
        return True

    def script_servo_override(self, channel: int, pwm_us: int, timeout_ms: int) -> None:
        """SRV_Channels:set_output_pwm_chan_timeout (0-based channel)."""
        self.outputs.script_override(channel, pwm_us, timeout_ms, self._now_s)
        self._script_outputs = True

    def script_rc_override(self, rc_channel: int, pwm_us: int) -> None:
        """RC_Channel:set_override (1-based RC channel)."""
        self.outputs.script_rc_override(rc_channel, pwm_us, self._now_s)
        self._script_outputs = True

    def script_armed(self) -> bool:
        """arming:is_armed."""
        return self.armed

    def script_mode(self) -> int:
        """vehicle:get_mode."""
        return int(self.mode)

    # --- parameters -------------------------------------------------------------------------------

    def _apply_values(self, values: ParamValues) -> None:
        self.outputs.configure(output_config(values, self.is_px4))
        self.telemetry.sync_rc_stream()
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

    # --- streams, missions, FTP -------------------------------------------------------------------

    def _on_request_data_stream(self, message: Message, now_s: float, wall_s: float) -> None:
        if int(message.start_stop) not in (0, 1):
            return  # GCS_MAVLINK::handle_request_data_stream ignores other values
        self.telemetry.request_data_stream(
            int(message.req_stream_id), float(message.req_message_rate), int(message.start_stop) == 1, self.link
        )

    def _on_mission(self, message: Message, now_s: float, wall_s: float) -> None:
        self._pending.extend(self.missions.handle(message, wall_s))

    def _on_mission_set_current(self, message: Message, now_s: float, wall_s: float) -> None:
        # GCS_MAVLINK::handle_mission_set_current: on success MISSION_CURRENT echoes the requested seq (some
        # ground stations take it as the ACK); on failure nothing is sent.
        seq = int(message.seq)
        texts: list[tuple[int, str]] = []
        if self.missions.sequencer.set_current(
            seq, now_s, self.position_ne(), in_auto=self.mode == Mode.AUTO, texts=texts
        ):
            self._pending.extend(codec.statustext(severity, text) for severity, text in texts)
            self.missions.sequencer.dirty = False
            self._pending.append(self.telemetry.mission_current(now_s, seq))

    def _on_position_target(self, message: Message, now_s: float, wall_s: float) -> None:
        """SET_POSITION_TARGET_GLOBAL_INT / _LOCAL_NED as Rover takes them (GCS_MAVLink_Rover.cpp).

        Ignored outside GUIDED; refused with ``Ignoring ...; set ACC_IGNORE in mask`` unless acceleration is
        masked out. The target is recorded, not steered to: the companion drives the pass-through outputs.
        PX4 (``mavlink_receiver.cpp``): in every mode a target that controls something is OFFBOARD's proof of
        life (:mod:`mavlink_sim.offboard`); in OFFBOARD a global one is recorded as the target.
        """
        if self.is_px4:
            self._on_px4_setpoint(message, now_s)
            return
        if self.mode != Mode.GUIDED:
            return
        if int(message.type_mask) & _ACC_IGNORE != _ACC_IGNORE:
            self.statustext(mavlink.MAV_SEVERITY_INFO, f"Ignoring {message.get_type()}; set ACC_IGNORE in mask")
            return
        if message.get_msgId() == _M.MAVLINK_MSG_ID_SET_POSITION_TARGET_GLOBAL_INT and not int(message.type_mask) & 7:
            lat, lon = int(message.lat_int) * 1e-7, int(message.lon_int) * 1e-7
            if -90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0:
                self.guided_target = (lat, lon)

    def _on_px4_setpoint(self, message: Message, now_s: float) -> None:
        mask = int(message.type_mask)
        if not setpoint_has_control(mask):
            return
        if message.get_msgId() == _M.MAVLINK_MSG_ID_SET_POSITION_TARGET_GLOBAL_INT:
            lat, lon = int(message.lat_int) * 1e-7, int(message.lon_int) * 1e-7
            if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
                return
            if self.mode == Mode.GUIDED and not mask & 7:
                self.guided_target = (lat, lon)
        else:
            values = (message.x, message.y, message.z, message.vx, message.vy, message.vz)
            if not all(math.isfinite(float(v)) for v in values):
                return
        self.offboard.on_setpoint(now_s)

    def offboard_signal_ok(self, now_s: float) -> bool:
        """PX4: whether the offboard signal is there (``offboardCheck``: younger than ``COM_OF_LOSS_T``)."""
        return self.offboard.signal_ok(now_s, float(self.params.values["COM_OF_LOSS_T"]))

    def _check_offboard(self, now_s: float) -> None:
        """PX4 in OFFBOARD, armed: a lost offboard signal is the ``COM_OBL_RC_ACT`` fallback (failsafe.cpp)."""
        if self.offboard_signal_ok(now_s):
            return
        action = loss_action(int(self.params.values["COM_OBL_RC_ACT"]))
        self.statustext(_SEV_CRITICAL, "Failsafe activated")
        if action is LossAction.DISARM:
            self.armed = False
            self.apply_outputs(now_s)  # disarmed: every output at PWM_MAIN_DISn, actuator-set ones too
        else:
            self.commands.change_mode(Mode.RTL if action is LossAction.RETURN else Mode.HOLD, now_s)

    def position_ne(self) -> tuple[float, float]:
        """The autopilot's fused position (north_m, east_m) now."""
        estimate = self.telemetry.fused(self.boat.truth)
        return estimate.north_m, estimate.east_m

    def _run_mission(self, now_s: float, out: list[Message]) -> None:
        """AUTO: the mission advances on the autopilot's own position (see :mod:`mavlink_sim.sequencer`)."""
        sequencer = self.missions.sequencer
        if sequencer.state != 1:
            return
        radius = float(self.params.values["NAV_ACC_RAD" if self.is_px4 else "WP_RADIUS"])
        events = sequencer.update(now_s, self.position_ne(), radius)
        for seq in events.reached:
            out.append(codec.mission_item_reached(seq))
        out.extend(codec.statustext(severity, text) for severity, text in events.texts)
        if events.speed_m_s is not None:
            self.speed_m_s = events.speed_m_s
        if events.completed and not self.is_px4:
            behaviour = int(self.params.values["MIS_DONE_BEHAVE"])
            if behaviour == _MIS_DONE_ACRO:
                self.commands.change_mode(Mode.ACRO, now_s)
            elif behaviour == _MIS_DONE_MANUAL:
                self.commands.change_mode(Mode.MANUAL, now_s)

    def _on_setup_signing(self, message: Message, now_s: float, wall_s: float) -> None:
        # GCS_MAVLINK::handle_setup_signing: no reply; the key applies to every link at once
        if self.on_setup_signing is not None:
            self.on_setup_signing(bytes(message.secret_key), int(message.initial_timestamp))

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
