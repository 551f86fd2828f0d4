"""The simulated autopilot's command dispatch: COMMAND_LONG / COMMAND_INT (and SET_MODE) executed and ACKed.

:class:`Commands` is part of :class:`mavlink_sim.autopilot.Autopilot` (sans-I/O, time is an argument). Every
command gets one COMMAND_ACK (queued on the autopilot, followed by whatever the command asks for, e.g.
MESSAGE_INTERVAL or AUTOPILOT_VERSION); what is not supported is ACKed UNSUPPORTED.

* A command retried with a higher ``confirmation`` and the same parameters within 3 s (of the wall-clock time
  the autopilot passes, so a lockstep run does not starve a slow ground station) is ACKed again with the first
  result, not executed twice (arming, mode changes, mission start, servo and actuator commands, ...).
* Arming runs the pre-arm checks (a GPS fix, the hull clear of obstacles; ArduPilot ``ARMING_CHECK`` 0 skips
  them, as does the force-arm magic 21196) and reports a failure as STATUSTEXT ``PreArm: <reason>``.
* Mode changes as ``Rover::set_mode``: the same mode again changes nothing (so MISSION_START in AUTO does not
  restart the mission); AUTO (by mode change or MAV_CMD_MISSION_START) needs a mission and starts or resumes
  it; leaving AUTO stops it. DO_REPOSITION as Rover's ``handle_command_int_do_reposition`` (GUIDED, or its
  change-mode flag; PX4: AUTO.LOITER), DO_CHANGE_SPEED as Rover's ``handle_command_int_packet``,
  DO_SET_MISSION_CURRENT FAILED when ``AP_Mission::set_current_cmd`` refuses.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from mavlink_sim import codec
from mavlink_sim.codec import Message, mavlink
from mavlink_sim.modes import ARDUPILOT_MODES, PX4_ENCODE, PX4_MODES, Mode

if TYPE_CHECKING:
    from mavlink_sim.autopilot import Autopilot

__all__ = ["Commands"]

_M = mavlink
_ACCEPTED: int = mavlink.MAV_RESULT_ACCEPTED
_TEMPORARILY_REJECTED: int = mavlink.MAV_RESULT_TEMPORARILY_REJECTED
_DENIED: int = mavlink.MAV_RESULT_DENIED
_UNSUPPORTED: int = mavlink.MAV_RESULT_UNSUPPORTED
_FAILED: int = mavlink.MAV_RESULT_FAILED
#: COMMAND_INT frames ``mavlink_coordinate_frame_to_location_alt_frame`` maps to a Location altitude frame
#: (GLOBAL, GLOBAL_RELATIVE_ALT, their _INT forms, GLOBAL_TERRAIN_ALT and _INT).
_LOCATION_FRAMES = frozenset({0, 3, 5, 6, 10, 11})

_SEV_CRITICAL: int = mavlink.MAV_SEVERITY_CRITICAL
_SEV_WARNING: int = mavlink.MAV_SEVERITY_WARNING
_SEV_INFO: int = mavlink.MAV_SEVERITY_INFO

_DEDUP_WINDOW_S = 3.0
_DEDUPED_COMMANDS = frozenset({400, 176, 300, 193, 20, 224, 179, 178})
_FORCE_ARM_MAGIC = 21196


class Commands:
    """COMMAND_LONG / COMMAND_INT / SET_MODE of one autopilot.

    Parameters
    ----------
    autopilot
        The state the commands change; replies are queued on it (:meth:`Autopilot.queue`).
    """

    def __init__(self, autopilot: Autopilot) -> None:
        self._ap = autopilot
        self._recent: dict[tuple[int, int, int], tuple[tuple[float, ...], int, float]] = {}
        self._frame = 0  # the frame of the COMMAND_INT being executed

    def on_command_long(self, message: Message, now_s: float, wall_s: float) -> None:
        """Handle one COMMAND_LONG."""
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

    def on_command_int(self, message: Message, now_s: float, wall_s: float) -> None:
        """Handle one COMMAND_INT (``x``, ``y`` as params 5 and 6, unscaled; its frame in ``_frame``)."""
        self._frame = int(message.frame)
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

    def on_set_mode(self, message: Message, now_s: float, wall_s: float) -> None:
        """Handle the legacy SET_MODE message (no ACK, as on the real autopilots)."""
        custom = int(message.custom_mode)
        if self._ap.is_px4:
            mode = PX4_MODES.get(((custom >> 16) & 0xFF, (custom >> 24) & 0xFF))
            if mode is not None:
                self.change_mode(mode, now_s)
        else:
            self.change_mode(custom, now_s)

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
        ap = self._ap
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
                ap.queue(codec.command_ack(command, previous[1], sender_sys, sender_comp))
                return
        result, after = self._execute(command, params, is_int, now_s)
        if command in _DEDUPED_COMMANDS:
            self._recent[key] = (params, result, wall_s)
        ap.queue(codec.command_ack(command, result, sender_sys, sender_comp))
        if after:
            ap.queue(*after)

    def _execute(  # noqa: PLR0911, PLR0912 - one branch per MAV_CMD, as the dispatch table it is
        self, command: int, p: tuple[float, ...], is_int: bool, now_s: float
    ) -> tuple[int, list[Message]]:
        ap = self._ap
        if command == _M.MAV_CMD_DO_SET_SERVO:  # first: three of them every control period
            outcome = ap.outputs.set_servo(int(p[0]) if math.isfinite(p[0]) else -1, p[1], now_s)
            if outcome.text:
                ap.statustext(_SEV_INFO, outcome.text)
            if outcome.result == _ACCEPTED:
                ap.outputs_changed(now_s)
            return outcome.result, []
        if command == _M.MAV_CMD_COMPONENT_ARM_DISARM:
            return self._arm(p[0], p[1], now_s), []
        if command == _M.MAV_CMD_DO_SET_MODE:
            return self._set_mode_command(p, now_s), []
        if command == _M.MAV_CMD_MISSION_START:
            # GCS_MAVLink_Rover.cpp handle_command_int_packet: first/last item must be 0, then set_mode(AUTO)
            # (already in AUTO: nothing happens, Rover::set_mode returns early)
            if p[0] != 0.0 or p[1] != 0.0:
                return _DENIED, []
            return (_ACCEPTED if self.change_mode(Mode.AUTO, now_s) == _ACCEPTED else _FAILED), []
        if command == _M.MAV_CMD_DO_PAUSE_CONTINUE:
            # not confirmed in Rover's command table: modelled as stopping / resuming the mission in AUTO
            if ap.mode != Mode.AUTO:
                return _FAILED, []
            if p[0] == 0.0:
                ap.missions.sequencer.stop()
            elif p[0] == 1.0:
                ap.missions.sequencer.start_or_resume(now_s, ap.position_ne())
            else:
                return _DENIED, []
            return _ACCEPTED, []
        if command == _M.MAV_CMD_DO_REPOSITION:
            return self._reposition(p, is_int, now_s), []
        if command == _M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return self.change_mode(Mode.RTL, now_s), []
        if command == _M.MAV_CMD_DO_SET_ACTUATOR:
            outcome = ap.outputs.set_actuator(p[:6], p[6], now_s)
            if outcome.result == _ACCEPTED:
                ap.outputs_changed(now_s)
            return outcome.result, []
        if command == _M.MAV_CMD_DO_SET_MISSION_CURRENT:
            # GCS_MAVLINK::handle_command_do_set_mission_current: AP_Mission::set_current_cmd, FAILED if refused
            sequencer = ap.missions.sequencer
            seq = sequencer.current_seq if p[0] == -1.0 else int(p[0]) if math.isfinite(p[0]) else -2
            texts: list[tuple[int, str]] = []
            if not sequencer.set_current(
                seq, now_s, ap.position_ne(), reset=p[1] > 0.5, in_auto=ap.mode == Mode.AUTO, texts=texts
            ):
                return _FAILED, []
            for severity, text in texts:
                ap.statustext(severity, text)
            return _ACCEPTED, []
        if command == _M.MAV_CMD_DO_CHANGE_SPEED:
            return self._change_speed(p), []
        if command == _M.MAV_CMD_DO_SET_HOME:
            return self._set_home(p, is_int), []
        telemetry = ap.telemetry
        if command == _M.MAV_CMD_SET_MESSAGE_INTERVAL:
            return (_ACCEPTED if telemetry.set_interval(p[0], p[1], ap.link) else _DENIED), []
        if command == _M.MAV_CMD_GET_MESSAGE_INTERVAL:
            msg_id = int(p[0]) if math.isfinite(p[0]) else -1
            return _ACCEPTED, [codec.message_interval(max(0, msg_id), telemetry.interval_us(msg_id, ap.link))]
        if command == _M.MAV_CMD_REQUEST_MESSAGE:
            reply = telemetry.message(int(p[0]) if math.isfinite(p[0]) else -1, now_s)
            return (_UNSUPPORTED, []) if reply is None else (_ACCEPTED, [reply])
        if command == _M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            return _ACCEPTED, [telemetry.autopilot_version()]
        return _UNSUPPORTED, []

    def _arm(self, value: float, magic: float, now_s: float) -> int:
        ap = self._ap
        if value == 0.0:
            if ap.armed:
                ap.armed = False
                ap.statustext(_SEV_INFO, "Disarming motors")
                ap.apply_outputs(now_s)
            return _ACCEPTED
        if value != 1.0:
            return _DENIED
        if ap.armed:
            return _ACCEPTED
        if magic != _FORCE_ARM_MAGIC:
            reason = ap.prearm_failure()
            if reason is not None:
                ap.statustext(_SEV_CRITICAL, f"PreArm: {reason}")
                return _FAILED
        ap.armed = True
        ap.statustext(_SEV_INFO, "Arming motors")
        ap.apply_outputs(now_s)
        return _ACCEPTED

    def _set_mode_command(self, p: tuple[float, ...], now_s: float) -> int:
        if not math.isfinite(p[1]):
            return _DENIED
        if self._ap.is_px4:
            mode = PX4_MODES.get((int(p[1]), int(p[2]) if math.isfinite(p[2]) else 0))
            if mode is None:
                return _DENIED
            return self.change_mode(mode, now_s)
        return self.change_mode(int(p[1]), now_s)

    def change_mode(self, mode: int, now_s: float) -> int:
        """Switch to ``mode`` as ``Rover::set_mode`` does; returns the MAV_RESULT.

        The same mode again changes nothing. Entering AUTO needs a mission (``ModeAuto::_enter``: "No
        Mission. Can't set AUTO.") and starts or resumes it; leaving AUTO stops it (``ModeAuto::_exit``).
        """
        ap = self._ap
        if (ap.is_px4 and mode not in PX4_ENCODE) or (not ap.is_px4 and mode not in ARDUPILOT_MODES):
            return _DENIED
        if mode == ap.mode:
            return _ACCEPTED
        if ap.is_px4 and mode == Mode.GUIDED and not ap.offboard_signal_ok(now_s):
            # PX4 Commander: OFFBOARD needs the offboard signal (mode_req_offboard_signal); the mode intention
            # change fails and the command is answered TEMPORARILY_REJECTED
            return _TEMPORARILY_REJECTED
        sequencer = ap.missions.sequencer
        if mode == Mode.AUTO:
            if not sequencer.has_mission:
                ap.statustext(mavlink.MAV_SEVERITY_NOTICE, "No Mission. Can't set AUTO.")
                return _FAILED
            sequencer.start_or_resume(now_s, ap.position_ne())
        elif ap.mode == Mode.AUTO:
            sequencer.stop()
        ap.mode = mode
        sequencer.dirty = True
        return _ACCEPTED

    def _change_speed(self, p: tuple[float, ...]) -> int:
        """MAV_CMD_DO_CHANGE_SPEED as Rover's ``GCS_MAVLINK_Rover::handle_command_int_packet`` takes it.

        Speed type 2 and 3 (climb, descent; and 4, the enum's end) DENIED; then ``Mode::set_desired_speed``:
        a negative speed FAILED, any other ACCEPTED (NaN too: ``is_negative(NaN)`` is false). The PX4
        flavour takes the same rules (the simulator does not steer with the speed; it only reports it).
        """
        speed_type = int(p[0]) if math.isfinite(p[0]) else -1
        if speed_type in (2, 3, 4):
            return _DENIED
        if p[1] < 0.0:
            return _FAILED
        self._ap.speed_m_s = float(p[1])
        return _ACCEPTED

    def _reposition(self, p: tuple[float, ...], is_int: bool, now_s: float) -> int:
        """MAV_CMD_DO_REPOSITION as GCS_MAVLink_Rover::handle_command_int_do_reposition takes it.

        Rover: outside GUIDED only with MAV_DO_REPOSITION_FLAGS_CHANGE_MODE (else DENIED); x = y = 0 DENIED;
        ``location_from_command_t`` DENIES a COMMAND_INT frame with no altitude frame (the local ones); then
        GUIDED and the point as the guided destination. PX4 (``Commander::handle_command``,
        VEHICLE_CMD_DO_REPOSITION): without the change-mode flag, or with other bits, UNSUPPORTED; else
        AUTO.LOITER, whose navigator flies the point (TEMPORARILY_REJECTED if the mode change is refused).
        """
        ap = self._ap
        flags = int(p[1]) if math.isfinite(p[1]) else 0
        change_mode = flags & 1
        if ap.is_px4:
            return self._px4_reposition(p, flags, is_int, now_s)
        if ap.mode != Mode.GUIDED and not change_mode:
            return _DENIED
        if is_int and self._frame not in _LOCATION_FRAMES:
            return _DENIED
        scale = 1e-7 if is_int else 1.0
        lat, lon = p[4] * scale, p[5] * scale
        if (p[4] == 0.0 and p[5] == 0.0) or not (
            math.isfinite(lat) and math.isfinite(lon) and -90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0
        ):
            return _DENIED
        if ap.mode != Mode.GUIDED and self.change_mode(Mode.GUIDED, now_s) != _ACCEPTED:
            return _FAILED
        if math.isfinite(p[0]) and p[0] > 0.0:
            ap.speed_m_s = float(p[0])
        ap.guided_target = (lat, lon)
        return _ACCEPTED

    def _px4_reposition(self, p: tuple[float, ...], flags: int, is_int: bool, now_s: float) -> int:
        if flags != 1:
            return _UNSUPPORTED
        if self.change_mode(Mode.HOLD, now_s) != _ACCEPTED:  # AUTO.LOITER (PX4_MODES (4, 3))
            return _TEMPORARILY_REJECTED
        scale = 1e-7 if is_int else 1.0
        lat, lon = p[4] * scale, p[5] * scale
        if math.isfinite(lat) and math.isfinite(lon):
            self._ap.guided_target = (lat, lon)
        return _ACCEPTED

    def _set_home(self, p: tuple[float, ...], is_int: bool) -> int:
        ap = self._ap
        if p[0] == 1.0:
            estimate = ap.telemetry.fused(ap.boat.truth)
            north, east = estimate.north_m, estimate.east_m
        else:
            scale = 1e-7 if is_int else 1.0
            lat, lon = p[4] * scale, p[5] * scale
            if not (math.isfinite(lat) and math.isfinite(lon) and -90 <= lat <= 90 and -180 <= lon <= 180):
                return _DENIED
            if lat == 0.0 and lon == 0.0:
                return _DENIED
            north, east = ap.frame.to_local(lat, lon)
        ap.home_north_m, ap.home_east_m = north, east
        ap.home_lat_deg, ap.home_lon_deg = ap.frame.to_geodetic(north, east)
        ap.queue(ap.telemetry.home_position(0.0))
        return _ACCEPTED


def _same(a: tuple[float, ...], b: tuple[float, ...]) -> bool:
    return all(x == y or (math.isnan(x) and math.isnan(y)) for x, y in zip(a, b, strict=True))
