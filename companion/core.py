"""The companion without I/O: frames and time in, frames to send and publications out.

:class:`CompanionCore` is the whole service's behaviour as a state machine, in the style of h11 and of
the simulator's :class:`mavlink_sim.autopilot.Autopilot`: no sockets, no sleeps, no clock of its own.

* :meth:`CompanionCore.receive` takes one decoded frame, the name of the link it came on and the
  time ``now`` (seconds on any monotonic clock: the event loop's, or a test's);
* :meth:`CompanionCore.tick` takes the time alone (the shell calls it every ``TICK_S``; a test as
  it pleases): heartbeat, link and position failsafes, RC override refresh, STATUSTEXT pacing,
  mission download and set-up command time-outs;

both return the :class:`Transmit` records to send, in order. What the MQTT bridges should publish
collects in :attr:`CompanionCore.publications` (only with ``publish=True``); the files go through a
:class:`companion.persistence.Store`. :mod:`companion.app` is the shell: links, timers, signals, the
tlog and the bridges.

Driving is one explicit state machine (:class:`Drive`, :data:`TRANSITIONS`): a due control period, a
failsafe check or a link event fires a :class:`Trigger`; the table gives the next state, and leaving or
entering a state says what the operator must hear. Guidance itself runs on the flight controller's
clock (``time_boot_ms``, through :class:`companion.control.Controller`); every other time is ``now``.
"""

from __future__ import annotations

import enum
import logging
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import NamedTuple

from pyproj.exceptions import ProjError

from companion import codec
from companion.commands import CommandQueue, answer_command
from companion.control import Controller, event_report, internals_values
from companion.errors import MissionSyncError
from companion.failsafe import (
    ARDUPILOT_GUIDED,
    MAV_AUTOPILOT_PX4,
    PX4_OFFBOARD,
    ModeMeaning,
    Situation,
    decide,
    mode_meaning,
)
from companion.guided_commands import (
    FOLLOWED,
    MAV_CMD_DO_REPOSITION,
    FollowedCommands,
    Pending,
    check_speed,
    reposition_point,
)
from companion.mission_relay import MissionRelay, RoundTrip, Verdict
from companion.mission_restore import PlanRestore
from companion.mission_sync import MAX_RANGE_M, MISSION_TYPE_NAMES, MissionDownload, build_mission
from companion.nav_output import Leg, nav_fields, next_leg
from companion.outputs import NEUTRAL_DEMAND, ActuatorDemand, OutputProfile, RefusalReporter, demand_from_command
from companion.paramserver import CompanionParams
from companion.persistence import MemoryStore, Store
from companion.router import Router
from companion.signing import Signing
from companion.state import StateTracker
from companion.statustext import StatusTextQueue
from guidance import Directive, GuidanceParams, StepOutput, VesselState
from params import OutputParams, ParamReport, ParamValues, SecurityParams, ServiceParams
from params._companion import PROFILE_ACTUATOR, FailsafeParams

__all__ = [
    "AUTOPILOT_COMPONENT",
    "COMPONENT_ID",
    "FC",
    "TICK_S",
    "TRANSITIONS",
    "CompanionCore",
    "Drive",
    "Publication",
    "Transmit",
    "Trigger",
]

_log = logging.getLogger(__name__)

COMPONENT_ID = 191
AUTOPILOT_COMPONENT = 1
#: The flight controller's link name; ground-station links have any other name.
FC = "fc"
#: How often the shell calls :meth:`CompanionCore.tick` (failsafe resolution).
TICK_S = 0.05
_RC_COMPONENT = 190  # MAV_COMP_ID_MISSIONPLANNER: RC overrides come "from the ground station"
_HEARTBEAT_S = 1.0
#: RC override refresh on the companion's own clock (the FC's not seen moving): not sooner than this,
#: which keeps ArduPilot's default RC_OVERRIDE_TIME (3 s) away and a lockstep run repeatable (see _refresh_rc).
_RC_WALL_REFRESH_S = 1.0
#: OUT_FC_WDOG 1: the FC-side watchdog (companion/fc/nsb_watchdog.lua) sends NAMED_VALUE_FLOAT NSBW (its
#: timeout, s; 0 when disabled) once a second; three missed -> it is taken as not running.
_WATCHDOG_NAME = "NSBW"
_WATCHDOG_BEACON_S = 3.0
_SYNC_RETRY_S = 2.0
_SIGNING_SAVE_S = 30.0
_TAKE_OVER_RETRY_S = 2.0
#: PX4's offboard-loss action, read with PARAM_REQUEST_READ for OUT_PROFILE 2: only 7 (Disarm) stops the
#: actuator-set outputs when the companion dies (commander_params.c; see _check_offboard_loss).
_OBL_PARAM = "COM_OBL_RC_ACT"
_OBL_DISARM = 7
_OBL_RETRY_S = 1.0  # a PARAM_REQUEST_READ unanswered this long is sent again
_OBL_TRIES = 5  # ... this many times in all, then the value stays unknown (said) until the next connect/reboot
#: MAVLink FTP: opcodes and the error code of the NAK (the FTP specification).
_FTP_TERMINATE_SESSION, _FTP_RESET_SESSIONS, _FTP_ACK, _FTP_NAK, _FTP_FILE_NOT_FOUND = 1, 2, 128, 129, 10
#: Estimator flags: a horizontal velocity and an absolute horizontal position are needed (bits 2, 16, the
#: same in EKF_STATUS_REPORT and ESTIMATOR_STATUS); constant-position mode (128) means no position;
#: ArduPilot's uninitialised (1024) and GPS glitching (32768), PX4's GPS glitch (1024) and accel error (2048).
_ESTIMATE_NEEDED = 2 | 16
_ARDUPILOT_ESTIMATE_BAD = 128 | 1024 | 32768
_PX4_ESTIMATE_BAD = 128 | 1024 | 2048
#: REQUEST_DATA_STREAM groups holding what the control loop needs (ArduPilot's stream lists: ALL 0,
#: POSITION 6 with GLOBAL_POSITION_INT, EXTRA1 10 with ATTITUDE).
_NEEDED_IN_STREAM = {0: (33, 30), 6: (33,), 10: (30,)}
_SETUP_SIGNING = 256
_NAV_CONTROLLER_OUTPUT = codec.MSG_ID_NAV_CONTROLLER_OUTPUT
#: The FC mode a go-to is flown in: ArduPilot GUIDED, PX4 AUTO.LOITER (main 4, sub 3 in custom_mode).
_PX4_AUTO_LOITER = (4 << 16) | (3 << 24)
#: How long an accepted go-to waits for the FC to show the mode it takes for it before a different mode ends it.
_GOTO_MODE_WAIT_S = 3.0
#: Mission-protocol frames the upload relay looks at: MISSION_ITEM, MISSION_REQUEST, MISSION_COUNT,
#: MISSION_CLEAR_ALL, MISSION_ACK, MISSION_REQUEST_INT, MISSION_ITEM_INT.
_RELAYED = frozenset({39, 40, 44, 45, 47, 51, 73})
#: Messages that command a vehicle: refused from a GCS system id other than COMP_GCS_SYSID (when set).
_COMMANDING = frozenset(
    {11, 23, 38, 39, 41, 44, 45, 48, 69, 70, 73, 75, 76, 82, 84, 86, 110, 243, 323}
)  # SET_MODE, PARAM_SET, MISSION_WRITE_PARTIAL_LIST, MISSION_ITEM, MISSION_SET_CURRENT, MISSION_COUNT,
# MISSION_CLEAR_ALL, SET_GPS_GLOBAL_ORIGIN, MANUAL_CONTROL, RC_CHANNELS_OVERRIDE, MISSION_ITEM_INT,
# COMMAND_INT, COMMAND_LONG, SET_ATTITUDE_TARGET, SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT,
# FILE_TRANSFER_PROTOCOL, SET_HOME_POSITION, PARAM_EXT_SET
#: flight_sw_version of the companion's AUTOPILOT_VERSION: 0.1.0, FIRMWARE_VERSION_TYPE_DEV (0).
_SW_VERSION = (0 << 24) | (1 << 16) | (0 << 8) | 0


class Transmit(NamedTuple):
    """One frame to send: to these links, now.

    ``urgent``: flush at once, it is an actuator command; ``alone``: in a datagram of its own, so that
    the copies of a frame are lost independently. No links: the frame is only recorded in the tlog (the
    internals of the periods the ground stations skip).
    """

    links: tuple[str, ...]
    data: bytes
    urgent: bool = False
    alone: bool = False


class Publication(NamedTuple):
    """One record for the MQTT bridges: ``kind`` is ``state``, ``internals`` or ``event``."""

    kind: str
    payload: Mapping[str, object]


class Drive(enum.Enum):
    """What the companion does with the outputs."""

    IDLE = "idle"  # nothing sent; the outputs are the flight controller's (RC override released)
    DRIVING = "driving"  # guidance commands every period
    POSITION_LOST = "position lost"  # neutral every period: position stale or no GPS fix
    HEADING_LOST = "heading lost"  # neutral every period: a position without any heading
    FAULT = "fault"  # neutral every period: the control step raised


class Trigger(enum.Enum):
    """What a control period, a failsafe check or a link event found."""

    RUN = "run"  # a due period with a directive, a usable state and a step that succeeded
    STAND_DOWN = "stand down"  # nothing to drive: disarmed, a hands-off mode, no plan, FC lost or rebooted
    POSITION_STALE = "position stale"
    HEADING_MISSING = "heading missing"
    STEP_FAILED = "step failed"


_D, _T = Drive, Trigger
#: The driving state machine. A stale position outranks a missing heading and a failed step (the
#: outputs are neutral in all three; the operator hears the most basic cause).
TRANSITIONS: Mapping[tuple[Drive, Trigger], Drive] = {
    (_D.IDLE, _T.RUN): _D.DRIVING,
    (_D.IDLE, _T.STAND_DOWN): _D.IDLE,
    (_D.IDLE, _T.POSITION_STALE): _D.POSITION_LOST,
    (_D.IDLE, _T.HEADING_MISSING): _D.HEADING_LOST,
    (_D.IDLE, _T.STEP_FAILED): _D.FAULT,
    (_D.DRIVING, _T.RUN): _D.DRIVING,
    (_D.DRIVING, _T.STAND_DOWN): _D.IDLE,
    (_D.DRIVING, _T.POSITION_STALE): _D.POSITION_LOST,
    (_D.DRIVING, _T.HEADING_MISSING): _D.HEADING_LOST,
    (_D.DRIVING, _T.STEP_FAILED): _D.FAULT,
    (_D.POSITION_LOST, _T.RUN): _D.DRIVING,
    (_D.POSITION_LOST, _T.STAND_DOWN): _D.IDLE,
    (_D.POSITION_LOST, _T.POSITION_STALE): _D.POSITION_LOST,
    (_D.POSITION_LOST, _T.HEADING_MISSING): _D.HEADING_LOST,  # the position is back, the heading is not
    (_D.POSITION_LOST, _T.STEP_FAILED): _D.POSITION_LOST,
    (_D.HEADING_LOST, _T.RUN): _D.DRIVING,
    (_D.HEADING_LOST, _T.STAND_DOWN): _D.IDLE,
    (_D.HEADING_LOST, _T.POSITION_STALE): _D.POSITION_LOST,
    (_D.HEADING_LOST, _T.HEADING_MISSING): _D.HEADING_LOST,
    (_D.HEADING_LOST, _T.STEP_FAILED): _D.HEADING_LOST,
    (_D.FAULT, _T.RUN): _D.DRIVING,
    (_D.FAULT, _T.STAND_DOWN): _D.IDLE,
    (_D.FAULT, _T.POSITION_STALE): _D.POSITION_LOST,
    (_D.FAULT, _T.HEADING_MISSING): _D.HEADING_LOST,
    (_D.FAULT, _T.STEP_FAILED): _D.FAULT,
}
#: Said when a state is entered from another one (severity, text).
_ENTER_TEXT = {
    Drive.POSITION_LOST: (codec.MAV_SEVERITY_CRITICAL, "Position lost: outputs neutral"),
    Drive.HEADING_LOST: (codec.MAV_SEVERITY_CRITICAL, "Heading lost: outputs neutral"),
}
#: Said when a failsafe state is left for DRIVING.
_RESUME_TEXT = {
    Drive.POSITION_LOST: "Position back: resuming",
    Drive.HEADING_LOST: "Heading back: resuming",
    Drive.FAULT: "Control back: resuming",
}
_NEUTRAL_STATES = frozenset({Drive.POSITION_LOST, Drive.HEADING_LOST, Drive.FAULT})


def _setup_commands(autopilot: int, control_rate_hz: float) -> list[tuple[int, tuple[float, ...]]]:
    """The requests after each FC connect.

    The control loop's streams at its rate, the estimator's health at 2 Hz (EKF_STATUS_REPORT on
    ArduPilot, ESTIMATOR_STATUS 230 on PX4), and HOME_POSITION where home is not mission item 0.
    """
    interval_us = 1e6 / control_rate_hz
    ardupilot = autopilot == codec.MAV_AUTOPILOT_ARDUPILOTMEGA
    commands: list[tuple[int, tuple[float, ...]]] = [
        (codec.MAV_CMD_SET_MESSAGE_INTERVAL, (codec.MSG_ID_GLOBAL_POSITION_INT, interval_us)),
        (codec.MAV_CMD_SET_MESSAGE_INTERVAL, (codec.MSG_ID_ATTITUDE, interval_us)),
        (codec.MAV_CMD_SET_MESSAGE_INTERVAL, (codec.MSG_ID_EKF_STATUS_REPORT if ardupilot else 230, 500_000.0)),
    ]
    if not ardupilot:
        commands.append((codec.MAV_CMD_REQUEST_MESSAGE, (codec.MSG_ID_HOME_POSITION,)))
    return commands


@dataclass(frozen=True, slots=True)
class CoreConfig:
    """What the core is: its parameter values, the names of its ground-station links, its system id.

    ``publish`` fills :attr:`CompanionCore.publications` for MQTT bridges (off: no per-period dicts).
    ``signing`` (with the key from ``--signing-key``) signs every frame of ours and admits from the
    ground-station links (and with ``COMP_SIGN_FC`` from the FC link) only frames signed with that key;
    ``unix_offset_s`` is the wall clock minus ``now`` (signing timestamps follow the wall clock).
    """

    values: ParamValues
    gcs_links: tuple[str, ...] = ("gcs0",)
    system_id: int = 1
    publish: bool = False
    signing: Signing | None = None
    unix_offset_s: float = 0.0


class CompanionCore:
    """The companion's behaviour, sans I/O.

    Parameters
    ----------
    config
        Parameters, link names, identity.
    store
        Progress and parameter persistence (default: in memory).
    """

    def __init__(self, config: CoreConfig, store: Store | None = None) -> None:  # noqa: PLR0915 - the state, listed
        values = config.values
        self.store: Store = store if store is not None else MemoryStore()
        self.params = CompanionParams(values, self.store.save_params)
        self.gcs_links = config.gcs_links
        self.links = (FC, *config.gcs_links)
        self.router = Router([*self.links, _LOCAL])
        self.publish = config.publish
        self.publications: list[Publication] = []
        self.signing = config.signing
        self.unix_offset_s = config.unix_offset_s
        self._next_signing_save_s = -math.inf
        #: Frames refused at the door, by reason (unsigned, bad signature, replayed, GCS sysid, SETUP_SIGNING).
        self.refused: dict[str, int] = {}
        self.encoder = codec.Encoder(config.system_id, COMPONENT_ID)
        self.tracker = StateTracker()
        self.texts = StatusTextQueue()
        self.refusals = RefusalReporter()
        #: Mission uploads from the stations, made to survive the radio (companion.mission_relay).
        self.relay = MissionRelay()
        self._apply_params(values)
        self.controller = Controller(GuidanceParams.from_values(values), self.service.control_rate_hz)
        self.commands = CommandQueue(self.encoder)
        self.followed = FollowedCommands()
        self._goto_mode = 0  # the FC custom mode the go-to belongs to (valid while one is set)
        self._goto_since_s = -math.inf
        self._goto_confirmed = False
        self._speed_items: dict[int | None, float] = {}  # the plan's DO_CHANGE_SPEED items, by the target before
        self.state = Drive.IDLE
        self.control_error: str | None = None  # the last control step's exception, until a step succeeds
        # Flight controller.
        self.fc_heartbeat: codec.Heartbeat | None = None
        self.fc_seen_s: float | None = None
        self.fc_ok = False
        self.fc_system: int | None = None
        self.mission_state = 0  # MISSION_CURRENT's, for the record (not a driving input: see companion.failsafe)
        self.home: tuple[float, float] | None = None
        self.gps_fix_ok = True
        self.estimate_ok = True  # until an EKF_STATUS_REPORT / ESTIMATOR_STATUS says otherwise
        #: The FC-side watchdog's beacon (OUT_FC_WDOG): when last seen running, and the timeout it reported.
        self.fc_watchdog_s: float | None = None
        self.fc_watchdog_timeout_s = 0.0
        self._watchdog_ok: bool | None = None  # as last told to the operator
        #: PX4's COM_OBL_RC_ACT as last read (None: unknown), the reads sent for it, when the next one may go.
        self.fc_offboard_loss: int | None = None
        self._obl_reads = 0
        self._obl_next_s = -math.inf
        self._obl_told: tuple[int | str | None] | None = None  # the value last told to the operator (None: nothing)
        # Mission sync.
        self.sync_needed = False
        self.download: MissionDownload | None = None
        self._sync_after_s = -math.inf
        self.sync_rerequests = 0  # re-requests of every download so far (lossy-link evidence)
        #: The FC link's request -> answer time, which the downloads time out on (kept across downloads).
        self.fc_round_trip = RoundTrip(0.5, self.service.mission_retry_floor_s, 1.5)
        #: The previous mission or rally list put back after a failed upload (companion.mission_restore).
        self.restore = PlanRestore(self.encoder, self.fc_round_trip)
        self.restore.enabled = bool(self.service.mission_restore)
        # Ground stations.
        self.gcs_seen_s: float | None = None
        self.gcs_lost = False
        # Outputs and timing.
        self.last_position_s: float | None = None
        self.last_output: list[bytes] = []
        self.last_output_s = -math.inf
        self.last_output_fc_s: float | None = None  # the FC clock (its telemetry's) when they were sent
        self.last_internals_s = -math.inf
        self.last_nav_output_s = -math.inf
        self._leg: Leg | None = None  # NAV_CONTROLLER_OUTPUT's leg (companion.nav_output)
        self.last_internals_gcs_s = -math.inf
        self._next_heartbeat_s = -math.inf
        self._reboots_seen = 0
        self.frames_in = 0
        self.frames_out = 0
        self._out: list[Transmit] = []
        self._text_clock_kind = False
        self._take_over_after_s = -math.inf
        self._took_over = False
        self._last_fix: codec.GlobalPosition | None = None  # PX4: the OFFBOARD setpoint is the boat's position
        self._deferred: tuple[StepOutput, VesselState] | None = None
        self._decided_key: tuple[object, ...] | None = None
        self._decided: Directive | None = None
        self._keep = False  # the frame being handled is answered here and not forwarded
        #: Control periods per second of FC time, measured (sent as NAMED_VALUE_FLOAT CTRL_HZ).
        self.control_rate_hz = 0.0
        self._rate_start_s: float | None = None
        self._rate_steps = 0
        self._rate_told = False
        #: Per ground-station link: the intervals it asked for messages we keep faster on the FC link.
        self._gcs_intervals: dict[str, dict[int, float]] = {}
        self._forwarded_s: dict[tuple[str, int], float] = {}
        #: Unexpected exceptions caught by the supervisor, by "where: type" (each told to the operator once).
        self.faults: dict[str, int] = {}
        self._tick_jobs: tuple[Callable[[float], None], ...] = (
            self._heartbeat,
            self._check_fc,
            self._check_gcs,
            self._check_watchdog,
            self._check_offboard_loss,
            self._check_position,
            self._refresh_rc,
            self._retry_commands,
            self._relay_tick,
            self._restore_tick,
            self._run_sync,
            self._signing_clock,
            self._pump,
        )
        self._fc_only = (FC,)
        self._everywhere = self.links
        self._now = 0.0

    # --- the two entry points -------------------------------------------------------------------
    def receive(self, link: str, frame: codec.Frame, now: float) -> list[Transmit]:
        """Route one frame that arrived on ``link`` and act on it; the frames to send, in order.

        Acting comes first, then forwarding: the actuator commands a position report causes leave
        before the report is copied to the ground stations (latency), and forwarded frames keep
        their order.
        """
        self._now = now
        if self._deferred is not None:
            self._finish_period()
        self.frames_in += 1
        if not self._admit(link, frame):
            return self._take()
        self.router.learn(link, frame.src_system, frame.src_component)
        for_us = frame.target_system == self.encoder.system_id and frame.target_component == COMPONENT_ID
        message = frame.message
        if message is not None and frame.msg_id in _RELAYED and not for_us:
            try:
                self._relay(link, frame, message)
            except Exception as exc:  # the frame is still forwarded
                self._fault("mission relay", exc)
        if message is not None:
            try:
                if link == FC:
                    self._from_fc(frame, message, for_us)
                else:
                    self._from_gcs(link, frame, message, for_us)
            except Exception as exc:  # one bad frame must not stop the service; it is still forwarded
                self._fault(type(message).__name__, exc)
        if self._keep:
            self._keep = False  # answered here, not forwarded (a ground station's request that would slow our streams)
        elif not for_us:
            self._forward(link, frame)
        return self._take()

    def _forward(self, link: str, frame: codec.Frame) -> None:
        """Route a frame not for us to where its target is (or everywhere), paced for slow ground stations."""
        destinations = tuple(
            name
            for name in self.router.destinations(link, frame.target_system, frame.target_component)
            if name != _LOCAL
        )
        if link == FC:
            if self._gcs_intervals:
                destinations = self._paced(destinations, frame.msg_id)
            if frame.msg_id == _NAV_CONTROLLER_OUTPUT and self.state is not Drive.IDLE:
                # ours is the honest one while we drive (companion.nav_output): the FC's stays off the GCS links
                destinations = tuple(name for name in destinations if name not in self.gcs_links)
        if destinations:
            self._out.append(Transmit(destinations, frame.raw))

    def _relay(self, link: str, frame: codec.Frame, message: codec.Message) -> None:
        """Mission uploads between a station and our FC go through :class:`MissionRelay`."""
        fc_system = self.fc_system or self.encoder.system_id
        if link == FC:
            if frame.src_system != fc_system or frame.src_component != AUTOPILOT_COMPONENT or frame.target_system == 0:
                return
            verdict = self.relay.from_fc(frame, message, self._now)
        else:
            if frame.target_system != fc_system or frame.target_component not in (0, AUTOPILOT_COMPONENT):
                return
            verdict = self.relay.from_station(link, frame, message, self._now)
            if verdict.forward and isinstance(message, codec.MissionCount):
                for data in self.restore.station_upload(message.mission_type):  # before the station's count
                    self._send_fc(data)
        self._apply_verdict(verdict)
        self._upload_outcomes()

    def _apply_verdict(self, verdict: Verdict) -> None:
        if not verdict.forward:
            self._keep = True
        for name, data in verdict.send:
            self._out.append(Transmit((name,), data, alone=True))  # the FC's own frame, as it sent it

    def _relay_tick(self, now: float) -> None:
        for name, data in self.relay.tick(now):
            self._out.append(Transmit((name,), data, alone=True))
        self._upload_outcomes()

    def _upload_outcomes(self) -> None:
        """Relayed uploads that failed: the previous list goes back (ArduPilot's mission and rally)."""
        ardupilot = self.fc_heartbeat is not None and self.fc_heartbeat.autopilot == codec.MAV_AUTOPILOT_ARDUPILOTMEGA
        for failed in self.relay.failed:
            self.restore.upload_failed(failed, ardupilot=ardupilot)
        self.relay.failed.clear()
        self._restore_texts()

    def _restore_tick(self, now: float) -> None:
        busy = [kind for kind in (0, 1, 2) if self.relay.uploading(kind)]
        may_start = self.fc_ok and self.download is None
        for data in self.restore.tick(now, self._fc_target(), may_start=may_start, busy=busy):
            self._send_fc(data)
        self._restore_texts()

    def _feed_restore(
        self, message: codec.MissionCount | codec.MissionItem | codec.MissionRequest | codec.MissionAck
    ) -> None:
        """An FC's answer during a restore upload (or its check download): what to send, what to say."""
        for out in self.restore.feed(message, self._now):
            self._send_fc(out)
        self._restore_texts()

    def _restore_texts(self) -> None:
        for severity, text in self.restore.texts:
            self.say(severity, text)
        self.restore.texts.clear()
        if self.restore.restored:  # re-sync as after any upload: the same lists, the same identity
            self.restore.restored.clear()
            self.sync_needed = True
            self._sync_after_s = -math.inf

    def _paced(self, destinations: tuple[str, ...], msg_id: int) -> tuple[str, ...]:
        """Leave out the ground stations that asked for ``msg_id`` slower than the FC link carries it."""
        kept = []
        for name in destinations:
            interval = self._gcs_intervals.get(name, {}).get(msg_id)
            if interval is not None:
                key = (name, msg_id)
                if self._now - self._forwarded_s.get(key, -math.inf) < 0.95 * interval:
                    continue
                self._forwarded_s[key] = self._now
            kept.append(name)
        return tuple(kept)

    def _protect_stream(self, link: str, frame: codec.Frame, msg_ids: tuple[int, ...], interval_s: float) -> bool:
        """A ground station asks for streams the control loop needs (at ``interval_s``, inf = stop).

        ArduPilot applies stream requests per link, and the companion's link is the one the FC streams
        GLOBAL_POSITION_INT and ATTITUDE on: a request slower than the control rate is not forwarded
        (it would slow the control loop to the ground station's rate); that station gets those messages
        at the rate it asked for instead. Returns whether the request was kept back.
        """
        if interval_s <= self.controller.period_s + 1e-9:
            return False  # as fast as ours or faster: the FC may have it
        rates = self._gcs_intervals.setdefault(link, {})
        for msg_id in msg_ids:
            rates[msg_id] = interval_s
        self.refused["slower stream request"] = self.refused.get("slower stream request", 0) + 1
        self._keep = True
        _log.info(
            "stream request from %d/%d kept back: %s at %.3g s",
            frame.src_system,
            frame.src_component,
            msg_ids,
            interval_s,
        )
        return True

    def tick(self, now: float) -> list[Transmit]:
        """Everything that happens with time: heartbeat, failsafes, refreshes, time-outs."""
        self._now = now
        if self._deferred is not None:
            self._finish_period()
        for job in self._tick_jobs:
            try:
                job(now)
            except Exception as exc:  # each job on its own: one failing never starves the others
                self._fault(job.__name__, exc)
        return self._take()

    def _admit(self, link: str, frame: codec.Frame) -> bool:
        """Whether a frame may be acted on and forwarded: signing, the GCS system id, SETUP_SIGNING.

        A refused frame is neither acted on nor routed, only counted (:attr:`refused`).
        """
        msg_id = frame.msg_id
        reason = None
        if msg_id == _SETUP_SIGNING:
            reason = "SETUP_SIGNING"  # carries a key: never acted on from the wire, never forwarded (the spec)
        elif link == FC:
            if self.signing is not None and self.security.sign_fc_link:
                reason = self._signing_reason(frame)
        else:
            gcs_sysid = self.security.gcs_sysid
            if gcs_sysid and frame.src_system != gcs_sysid and msg_id in _COMMANDING:
                reason = "GCS sysid"
            elif self.signing is not None:
                reason = self._signing_reason(frame)
        if reason is None:
            return True
        self.refused[reason] = self.refused.get(reason, 0) + 1
        return False

    def _signing_reason(self, frame: codec.Frame) -> str | None:
        assert self.signing is not None
        verdict = self.signing.check(frame.raw, frame.msg_id, frame.src_system, frame.src_component)
        return None if verdict.accepted else verdict.value

    def _sign(self, data: bytes) -> bytes:
        signing = self.signing
        if signing is None or len(data) < 12:
            return data
        extra = codec.crc_extra(data[7] | (data[8] << 8) | (data[9] << 16))
        return data if extra is None else signing.sign(data, extra)

    def _signing_clock(self, now: float) -> None:
        """The signing timestamp follows the wall clock, and is persisted every ``_SIGNING_SAVE_S``."""
        signing = self.signing
        if signing is None:
            return
        signing.clock(now + self.unix_offset_s)
        if now < self._next_signing_save_s:
            return
        self._next_signing_save_s = now + _SIGNING_SAVE_S
        try:
            self.store.save_signing_timestamp(signing.persist_value())
        except OSError as exc:
            if "signing state" not in self.refused:
                self.refused["signing state"] = 0
                self.say(codec.MAV_SEVERITY_ERROR, f"Signing state not saved: {exc.strerror}")

    def _heartbeat(self, now: float) -> None:
        if now >= self._next_heartbeat_s:
            self._next_heartbeat_s = now + _HEARTBEAT_S
            self._broadcast(self.encoder.heartbeat(self._system_status()))

    def _retry_commands(self, now: float) -> None:
        for frame in self.commands.tick(now):
            self._send_fc(frame)
        self._log_command_outcomes()

    def _pump(self, now: float) -> None:
        del now
        self._pump_texts()

    def _fault(self, where: str, exc: Exception) -> None:
        """The supervisor: an unexpected exception while handling ``where`` is logged, counted, told once."""
        key = f"{where}: {type(exc).__name__}"
        first = key not in self.faults
        self.faults[key] = self.faults.get(key, 0) + 1
        if first:
            _log.error("internal error handling %s (the service goes on)", where, exc_info=exc)
            self.say(codec.MAV_SEVERITY_CRITICAL, f"Internal error: {key}")

    def after_outputs(self, now: float) -> list[Transmit]:
        """The rest of a control period, once its actuator commands are on their way.

        The operator reports of the step's events and the route layer's planning run here, off the
        latency path: the shell sends what :meth:`receive` returned, then calls this. (If it does not,
        the next :meth:`receive` or :meth:`tick` does the work first: nothing is lost.)
        """
        self._now = now
        if self._deferred is not None:
            self._finish_period()
        return self._take()

    @property
    def has_deferred(self) -> bool:
        """Whether :meth:`after_outputs` has work (a control period's reports and planning)."""
        return self._deferred is not None

    def shutdown(self, now: float) -> list[Transmit]:
        """On exit: neutral outputs if driving, RC override released."""
        self._now = now
        if self.state is not Drive.IDLE:
            self._release()
        return self._take()

    # --- views ---------------------------------------------------------------------------------
    @property
    def driving(self) -> bool:
        """Whether the companion holds the outputs (driving them, or neutral in a failsafe)."""
        return self.state is not Drive.IDLE

    @property
    def position_lost(self) -> bool:
        """Whether the outputs are neutral because the position is stale."""
        return self.state is Drive.POSITION_LOST

    # --- sending --------------------------------------------------------------------------------
    def _take(self) -> list[Transmit]:
        out, self._out = self._out, []
        self.frames_out += len(out)
        return out

    def _to(self, links: tuple[str, ...], data: bytes, urgent: bool = False) -> None:
        """Queue a frame of ours for ``links`` (signed when signing is on): the one place that does."""
        self._out.append(Transmit(links, self._sign(data) if self.signing else data, urgent))

    def _send_fc(self, data: bytes, *, urgent: bool = False) -> None:
        self._to(self._fc_only, data, urgent)

    def _send_gcs(self, data: bytes) -> None:
        self._to(self.gcs_links, data)

    def _broadcast(self, data: bytes) -> None:
        """Heartbeat, STATUSTEXT, NAMED_VALUE_FLOAT, MISSION_ITEM_REACHED: to every link."""
        self._to(self._everywhere, data)

    def _send_to(self, system: int, component: int, data: bytes) -> None:
        destinations = tuple(n for n in self.router.destinations(_LOCAL, system, component) if n != _LOCAL)
        self._to(destinations, data)

    def say(self, severity: int, text: str) -> None:
        """Tell the operator (STATUSTEXT, paced) and the log."""
        _log.log(logging.WARNING if severity <= codec.MAV_SEVERITY_WARNING else logging.INFO, "%s", text)
        self.texts.push(severity, text)
        self._pump_texts()
        if self.publish:
            self.publications.append(Publication("event", {"kind": "statustext", "severity": severity, "text": text}))

    def _pump_texts(self) -> None:
        for chunk in self.texts.take(self._text_clock()):
            self._broadcast(self.encoder.statustext(chunk.severity, chunk.text, chunk.chunk_id, chunk.chunk_seq))

    def _text_clock(self) -> float:
        """The clock STATUSTEXT pacing runs on: the FC's (its last position report) while its link is up, else ``now``.

        The pacing protects the radio link, whose time is the vehicle's: in real time both clocks run
        alike, and in a lockstep simulation the texts then leave at the simulated rate, so when an event
        is told (``Restore reached`` ends a run) never depends on the wall clock. A switch between the
        two clocks starts the bucket's refill afresh on the new one.
        """
        fc_time = self.tracker.position_time_s  # steps once a position report, so pumping there is exact
        kind = self.fc_ok and fc_time is not None
        value = fc_time if kind and fc_time is not None else self._now
        if kind != self._text_clock_kind:
            self._text_clock_kind = kind
            self.texts.rebase(value)
        return value

    def _fc_target(self) -> tuple[int, int]:
        return (self.fc_system or self.encoder.system_id, AUTOPILOT_COMPONENT)

    def _system_status(self) -> int:
        if self.refusals.has_refusals or self.state in _NEUTRAL_STATES:
            return int(codec.MAV_STATE_CRITICAL)
        if self.state is Drive.DRIVING:
            return int(codec.MAV_STATE_ACTIVE)
        return int(codec.MAV_STATE_STANDBY)

    # --- parameters -----------------------------------------------------------------------------
    def _apply_params(self, values: ParamValues) -> None:
        self.output_params = values.build(OutputParams)
        self.service = values.build(ServiceParams)
        self.failsafe = values.build(FailsafeParams)
        self.security = values.build(SecurityParams)
        self.relay.configure(
            self.service.mission_retry_floor_s, self.service.mission_ack_copies, self.service.mission_probes
        )
        self.tracker.attitude_timeout_s = self.failsafe.position_timeout_s
        self.rc_encoder = codec.Encoder(self.output_params.rc_sysid, _RC_COMPONENT)
        self.profile = OutputProfile(self.output_params, self.encoder, self.rc_encoder, self.encoder.system_id)

    def _params_changed(self) -> None:
        values = self.params.values
        was_rc = self.profile.is_rc_override
        release = self.profile.release_frames() if self.driving else []
        self._apply_params(values)
        self.restore.enabled = bool(self.service.mission_restore)
        self.controller.set_params(GuidanceParams.from_values(values), self.service.control_rate_hz)
        if was_rc and not self.profile.is_rc_override:
            for frame in release:
                self._send_fc(frame)

    def _param_answer(self, reports: Sequence[ParamReport], *, to: str | None) -> None:
        """PARAM_VALUEs to the station that asked (link ``to``), or to everyone (``None``: a change)."""
        links = self._everywhere if to is None else (to,)
        for report in reports:
            frame = self.encoder.param_value(report.name, report.value, int(report.type), report.count, report.index)
            self._to(links, frame)

    # --- receiving ------------------------------------------------------------------------------
    def _from_fc(self, frame: codec.Frame, message: codec.Message, for_us: bool) -> None:  # noqa: PLR0912, PLR0915
        from_autopilot = frame.src_component == AUTOPILOT_COMPONENT
        match message:
            case codec.GlobalPosition():
                if from_autopilot:
                    self._on_position(message)
            case codec.Attitude():
                if from_autopilot:
                    self.tracker.on_attitude(message)
                    self._check_reboot()
            case codec.Heartbeat():
                if from_autopilot and message.autopilot != codec.MAV_AUTOPILOT_INVALID:
                    self._on_fc_heartbeat(frame.src_system, message)
            case codec.GpsRaw():
                self.gps_fix_ok = message.fix_type >= 3
            case codec.EstimatorStatus():
                if from_autopilot:
                    self._on_estimate(message)
            case codec.HomePosition():
                if self.home != (message.lat_deg, message.lon_deg):
                    self.home = (message.lat_deg, message.lon_deg)
                    if (
                        self.fc_heartbeat is not None
                        and self.fc_heartbeat.autopilot != codec.MAV_AUTOPILOT_ARDUPILOTMEGA
                    ):
                        self.sync_needed = True
            case codec.MissionCurrent():
                self.mission_state = message.mission_state
            case codec.MissionCount() | codec.MissionItem():
                if for_us and self.restore.active(message.mission_type):
                    self._feed_restore(message)
                elif for_us and self.download is not None:
                    for out in self.download.feed(message, self._now):
                        self._send_fc(out)
                    self._sync_progress()
            case codec.MissionRequest():
                if for_us:
                    self._feed_restore(message)
            case codec.MissionAck():
                if for_us:
                    if self.restore.active(message.mission_type):
                        self._feed_restore(message)
                    elif self.download is not None:
                        for out in self.download.feed(message, self._now):
                            self._send_fc(out)
                        self._sync_progress()
                elif message.result == codec.MAV_MISSION_ACCEPTED:
                    # An upload (or clear) by a ground station just finished: the plan changed. Download it
                    # now, even if a sync failed a moment ago (the upload had cancelled it): the retry's
                    # wait is for a failing FC, and this one has just answered.
                    self.restore.changed(message.mission_type)
                    self.sync_needed = True
                    self._sync_after_s = -math.inf
            case codec.CommandAck():
                if for_us:
                    self._on_command_ack(message)
                elif from_autopilot:
                    accepted = self.followed.answered((frame.target_system, frame.target_component), message, self._now)
                    if accepted is not None:
                        self._follow(accepted)
            case codec.Command():
                if for_us:
                    self._answer(frame, message)
            case codec.NamedValueFloat():
                if from_autopilot and message.name == _WATCHDOG_NAME:
                    self._on_watchdog_beacon(message.value)
            case codec.ParamValue():
                if from_autopilot and message.name == _OBL_PARAM:
                    self._on_offboard_loss_value(message)
            case _:
                pass

    def _on_command_ack(self, ack: codec.CommandAck) -> None:
        """The FC answers one of the companion's own commands (set-up, mode, output)."""
        ours, frames = self.commands.on_ack(ack, self._now)
        for out in frames:
            self._send_fc(out)
        self._log_command_outcomes()
        if not ours:
            text = self.refusals.on_ack(ack)
            if text is not None:
                self.say(codec.MAV_SEVERITY_WARNING, text)

    def _from_gcs(self, link: str, frame: codec.Frame, message: codec.Message, for_us: bool) -> None:  # noqa: PLR0912
        own = self.encoder.system_id
        to_component = frame.target_system in (0, own) and frame.target_component in (0, COMPONENT_ID)
        to_our_autopilot = frame.target_system in (0, own) and frame.target_component in (0, AUTOPILOT_COMPONENT)
        match message:
            case codec.Heartbeat():
                if message.type == codec.MAV_TYPE_GCS:
                    self.gcs_seen_s = self._now
                    if self.gcs_lost:
                        self.gcs_lost = False
                        self.say(codec.MAV_SEVERITY_INFO, "GCS link back")
            case codec.ParamRequestList():
                if to_component:
                    self._param_answer(self.params.request_list().reports, to=link)  # only the asker, as ArduPilot
            case codec.ParamRequestRead():
                if for_us:
                    answer = self.params.request_read(message.name, message.index)
                    self._param_answer(answer.reports, to=link)
                    if answer.error:
                        self.say(codec.MAV_SEVERITY_WARNING, answer.error)
            case codec.ParamSet():
                if for_us:
                    answer = self.params.set(message.name, message.value)
                    self._param_answer(answer.reports, to=None if answer.broadcast else link)
                    if answer.changed:
                        self._params_changed()
                    if answer.error:
                        self.say(codec.MAV_SEVERITY_WARNING, answer.error)
            case codec.FileTransfer():
                if for_us and len(message.payload) >= 6:
                    self._answer_ftp(link, frame, message)
            case codec.RequestDataStream():
                needed = _NEEDED_IN_STREAM.get(message.stream_id)
                if needed and to_our_autopilot:
                    rate = message.rate_hz if message.start else 0
                    self._protect_stream(link, frame, needed, 1.0 / rate if rate > 0 else math.inf)
            case codec.Command():
                if for_us:
                    self._answer(frame, message)
                elif to_our_autopilot:
                    self._command_to_fc(link, frame, message)
            case codec.MissionSetCurrent():
                if frame.target_system == own and frame.target_component == AUTOPILOT_COMPONENT:
                    self._operator_set_current(message.seq)
            case _:
                pass

    def _command_to_fc(self, link: str, frame: codec.Frame, command: codec.Command) -> None:
        """A ground station's command to our FC, passing through: what the companion notes of it (it is forwarded)."""
        if command.command in FOLLOWED:
            self.followed.sent((frame.src_system, frame.src_component), command, self._now)
        elif command.command == codec.MAV_CMD_SET_MESSAGE_INTERVAL:
            self._on_interval_request(link, frame, command)
        elif command.command == codec.MAV_CMD_DO_SET_MISSION_CURRENT:
            seq = command.params[0]
            if math.isfinite(seq) and 0 <= seq <= 0xFFFF:
                self._operator_set_current(int(seq))

    def _answer_ftp(self, link: str, frame: codec.Frame, request: codec.FileTransfer) -> None:
        """MAVLink FTP to component 191: there are no files here, and saying so at once matters.

        MAVProxy tries ``@PARAM/param.pck`` by FTP first and waits 11 s for an answer before it falls
        back to PARAM_REQUEST_LIST. Session resets are acknowledged; everything else is a NAK
        ``FileNotFound`` (the request's seq + 1, its session, ``req_opcode`` = its opcode).
        """
        opcode = request.opcode
        reply = _FTP_ACK if opcode in (_FTP_TERMINATE_SESSION, _FTP_RESET_SESSIONS) else _FTP_NAK
        seq = (request.seq + 1) & 0xFFFF
        size, data = (0, b"") if reply == _FTP_ACK else (1, bytes((_FTP_FILE_NOT_FOUND,)))
        header = bytes((seq & 0xFF, seq >> 8, request.session, reply, size, opcode, 0, 0, 0, 0, 0, 0))
        answer = self.encoder.file_transfer(frame.src_system, frame.src_component, header + data)
        self._to((link,), answer)

    def _on_estimate(self, status: codec.EstimatorStatus) -> None:
        """The FC's estimator health: a horizontal position and velocity it trusts, or no driving."""
        flags = status.flags
        bad_bits = _PX4_ESTIMATE_BAD if status.px4 else _ARDUPILOT_ESTIMATE_BAD
        ok = flags & _ESTIMATE_NEEDED == _ESTIMATE_NEEDED and not flags & bad_bits
        if ok != self.estimate_ok:
            self.estimate_ok = ok
            if ok:
                self.say(codec.MAV_SEVERITY_INFO, "Estimate good")
            else:
                self.say(codec.MAV_SEVERITY_CRITICAL, f"Estimate bad (flags 0x{flags:04x}): outputs neutral")

    def _on_interval_request(self, link: str, frame: codec.Frame, command: codec.Command) -> None:
        """SET_MESSAGE_INTERVAL for a message the control loop needs: kept back if slower, and acknowledged."""
        msg_id, interval_us = command.params[0], command.params[1]
        if msg_id not in (codec.MSG_ID_GLOBAL_POSITION_INT, codec.MSG_ID_ATTITUDE) or not math.isfinite(interval_us):
            return
        # -1 stops the message, 0 restores the FC's default rate (slower than ours, the reason we asked).
        interval_s = math.inf if interval_us < 0 else (interval_us * 1e-6 if interval_us > 0 else 1.0)
        if self._protect_stream(link, frame, (int(msg_id),), interval_s):
            ack = self.encoder.command_ack(
                frame.src_system, frame.src_component, command.command, codec.MAV_RESULT_ACCEPTED
            )
            self._to((link,), ack)

    def _answer(self, frame: codec.Frame, command: codec.Command) -> None:
        answer = answer_command(command)
        if command.command == codec.MAV_CMD_DO_CHANGE_SPEED:
            answer = replace(answer, result=self._change_speed(command, "DO_CHANGE_SPEED"))
        ack = self.encoder.command_ack(frame.src_system, frame.src_component, command.command, answer.result)
        self._send_to(frame.src_system, frame.src_component, ack)
        if answer.send_autopilot_version:
            self._send_to(frame.src_system, frame.src_component, self.encoder.autopilot_version(_SW_VERSION))

    def _operator_set_current(self, seq: int) -> None:
        mission = self.controller.mission
        if mission is None:
            return
        if any(t.seq == seq for t in mission.targets) and seq != self.controller.memory.target_seq:
            _log.info("operator set the current item to %d", seq)
            self.controller.skip(seq)

    # --- commands to the FC the companion follows (companion.guided_commands) --------------------
    def _follow(self, pending: Pending) -> None:
        """The FC accepted a followed command from a ground station: adopt it."""
        command = pending.command
        if command.command == MAV_CMD_DO_REPOSITION:
            self._adopt_goto(command)
        else:
            self._change_speed(command, "FC accepted")

    def _adopt_goto(self, command: codec.Command) -> None:
        point = reposition_point(command)
        frame = self.tracker.frame
        mission = self.controller.mission
        if point is None or frame is None or mission is None or self.fc_heartbeat is None:
            why = "no position in it" if point is None else "no plan"
            self.say(codec.MAV_SEVERITY_WARNING, f"Go-to ignored: {why}")
            return
        try:
            north, east = frame.to_local(*point)
        except ProjError:
            north = east = math.inf
        if not math.hypot(north, east) <= MAX_RANGE_M:
            self.say(codec.MAV_SEVERITY_WARNING, "Go-to ignored: too far from home")
            return
        self.controller.goto(north, east)
        px4 = self.fc_heartbeat.autopilot == MAV_AUTOPILOT_PX4
        self._goto_mode = _PX4_AUTO_LOITER if px4 else ARDUPILOT_GUIDED
        self._goto_since_s = self._now
        self._goto_confirmed = self.fc_heartbeat.custom_mode == self._goto_mode
        here = self.tracker.latest
        away = math.hypot(north - here.north_m, east - here.east_m) if here is not None else math.hypot(north, east)
        self.say(codec.MAV_SEVERITY_INFO, f"Go-to: {away:.0f} m away, holding there")
        reason = self.controller.goto_unreachable(north, east)
        if reason is not None:
            self.say(codec.MAV_SEVERITY_WARNING, f"Go-to point {reason}"[:50])
        if command.params[0] > 0.0:  # a speed with it (Rover takes a positive param1 as its speed; QGC sends -1)
            self._speed_item(command.params[0], "go-to")

    def _speed_item(self, speed_m_s: float, source: str = "mission item") -> None:
        """A DO_CHANGE_SPEED mission item comes due, or a reposition's speed (its range checked as the command's)."""
        spec = self.params.values.spec("NSB_VMAX")
        answer = check_speed(1.0, speed_m_s, spec.minimum, spec.maximum)
        if answer.result == codec.MAV_RESULT_ACCEPTED:
            self._set_speed(answer.speed_m_s, source)
        else:
            self.say(codec.MAV_SEVERITY_WARNING, f"Speed refused ({source}): {answer.reason}"[:50])

    def _check_goto_mode(self, heartbeat: codec.Heartbeat) -> None:
        """A go-to lasts while the FC stays in the mode it took for it (Start Mission, RTL, HOLD... end it)."""
        if not self.controller.has_goto:
            return
        if heartbeat.custom_mode == self._goto_mode:
            self._goto_confirmed = True
        elif self._goto_confirmed or self._now - self._goto_since_s > _GOTO_MODE_WAIT_S:
            self.controller.resume()
            self.say(codec.MAV_SEVERITY_INFO, "Go-to ended: mission resumes")

    def _change_speed(self, command: codec.Command, source: str) -> int:
        """DO_CHANGE_SPEED (to us, or accepted by the FC): checked, then the NSB saturation; the MAV_RESULT."""
        spec = self.params.values.spec("NSB_VMAX")
        answer = check_speed(command.params[0], command.params[1], spec.minimum, spec.maximum)
        if answer.result != codec.MAV_RESULT_ACCEPTED:
            self.say(codec.MAV_SEVERITY_WARNING, f"Speed refused: {answer.reason}"[:50])
        elif answer.changes:
            self._set_speed(answer.speed_m_s, source)
        return answer.result

    def _set_speed(self, speed_m_s: float | None, source: str) -> None:
        self.controller.set_speed(speed_m_s)
        shown = self.controller.params.nsb.max_speed_m_s
        self.say(codec.MAV_SEVERITY_INFO, f"Speed {shown:.2f} m/s ({source})"[:50])

    # --- flight controller ----------------------------------------------------------------------
    def _on_fc_heartbeat(self, system: int, heartbeat: codec.Heartbeat) -> None:
        if self.fc_system != system:
            _log.info("autopilot is system %d", system)
            self.fc_system = system
            self.encoder.system_id = system
            self.profile.target_system = system
        self.fc_heartbeat = heartbeat
        self.fc_seen_s = self._now
        if not self.fc_ok:
            self.fc_ok = True
            self.estimate_ok = self.gps_fix_ok = True  # until its own reports say otherwise
            self.controller.pause()  # whatever happened while the link was down, start afresh
            self.say(codec.MAV_SEVERITY_INFO, "FC link up")
            self.sync_needed = True
            self._forget_offboard_loss()
            setup = _setup_commands(heartbeat.autopilot, self.service.control_rate_hz)
            for frame in self.commands.replace(setup, self._fc_target(), self._now):
                self._send_fc(frame)
        self._check_goto_mode(heartbeat)
        if self.driving and self._directive(position_fresh=self.state is not Drive.POSITION_LOST) is None:
            self._fire(Trigger.STAND_DOWN)
        self._take_over(heartbeat)

    def _take_over(self, heartbeat: codec.Heartbeat) -> None:
        """AUTO with our plan, armed: switch ArduPilot to GUIDED, PX4 to OFFBOARD (see :mod:`companion.failsafe`).

        Asked again at most every ``_TAKE_OVER_RETRY_S`` while the FC stays in AUTO (a refusal is told). PX4
        grants OFFBOARD only with a fresh setpoint: one goes first, then the stream runs with the outputs.
        """
        if (
            not heartbeat.is_armed
            or mode_meaning(heartbeat.autopilot, heartbeat.custom_mode) is not ModeMeaning.TAKE_OVER
            or not self.controller.has_mission
            or not self.fc_stop_ok
            or self._now < self._take_over_after_s
        ):
            return
        self._take_over_after_s = self._now + _TAKE_OVER_RETRY_S
        px4 = heartbeat.autopilot == MAV_AUTOPILOT_PX4
        if not self._took_over:
            self._took_over = True
            self.say(codec.MAV_SEVERITY_INFO, f"AUTO: companion takes {'OFFBOARD' if px4 else 'GUIDED'}")
        if self.controller.complete and not px4:
            # The operator started a mission that is already flown: ArduPilot restarts a completed
            # mission from its first item on the next AUTO (AP_Mission::resume starts it again when its
            # state is MISSION_COMPLETE), and so does the companion: every target again. (PX4's navigator
            # does not: a finished mission stays finished on re-entry, and so does the companion's.)
            self.controller.restart()
            self._save_progress()
            count = len(self.controller.mission.targets) if self.controller.mission else 0
            self.say(codec.MAV_SEVERITY_INFO, f"Mission restarted: {count} targets")
        flag = float(codec.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
        params = (flag, *map(float, PX4_OFFBOARD)) if px4 else (flag, float(ARDUPILOT_GUIDED))
        if px4:
            self._send_setpoint()
        for frame in self.commands.add(codec.MAV_CMD_DO_SET_MODE, params, self._fc_target(), self._now):
            self._send_fc(frame)

    def _log_command_outcomes(self) -> None:
        for outcome in self.commands.outcomes:
            if outcome.result == codec.MAV_RESULT_ACCEPTED:
                continue
            if outcome.command == codec.MAV_CMD_DO_SET_MODE:
                what = "no answer" if outcome.result is None else f"result {outcome.result}"
                mode = "OFFBOARD" if self._is_px4 else "GUIDED"
                self.say(codec.MAV_SEVERITY_WARNING, f"{mode} refused: {what}")
            what = "no answer" if outcome.result is None else f"MAV_RESULT {outcome.result}"
            level = logging.WARNING if outcome.command == codec.MAV_CMD_REQUEST_MESSAGE else logging.DEBUG
            _log.log(level, "set-up command %d: %s", outcome.command, what)
        self.commands.outcomes.clear()

    def _directive(self, *, position_fresh: bool) -> Directive | None:
        """What the FC's mode and the failsafes ask of guidance (:func:`companion.failsafe.decide`), cached.

        Its inputs change a few times a mission and it is asked on every position report: the decision
        is made again only when one of them changed.
        """
        hb = self.fc_heartbeat
        if hb is None or not self.controller.has_mission or not self.watchdog_ok or not self.fc_stop_ok:
            return None
        key = (
            hb.autopilot,
            hb.custom_mode,
            hb.is_armed,
            self.fc_ok,
            position_fresh and self.gps_fix_ok and self.estimate_ok,
            self.gcs_lost,
            self.failsafe.gcs_loss_action,
            self.controller.has_goto,
        )
        if key == self._decided_key:
            return self._decided
        situation = Situation(
            fc_link_ok=self.fc_ok,
            armed=hb.is_armed,
            mode=mode_meaning(hb.autopilot, hb.custom_mode),
            position_fresh=position_fresh and self.gps_fix_ok and self.estimate_ok,
            gcs_link_lost=self.gcs_lost,
            gcs_loss_action=self.failsafe.gcs_loss_action,
            go_to=self.controller.has_goto,
        )
        self._decided_key, self._decided = key, decide(situation)
        return self._decided

    def _on_position(self, fix: codec.GlobalPosition) -> None:
        state = self.tracker.on_position(fix)
        self._check_reboot()
        if state is None and not self.tracker.heading_lost:
            return  # no origin yet (or an unusable fix, counted by the tracker)
        self.last_position_s = self._now  # the position itself is fresh, with or without a heading
        self._last_fix = fix
        if self.texts:
            self._pump_texts()  # waiting texts leave on the FC's clock (see _text_clock)
        if state is not None and self.publish:
            self.publications.append(Publication("state", _state_record(state, fix)))
        if not self.controller.due(fix.time_s):
            return
        directive = self._directive(position_fresh=True)
        if directive is None:
            self._fire(Trigger.STAND_DOWN)
        elif state is None:
            self._fire(Trigger.HEADING_MISSING)
        elif directive is Directive.STOP:  # no 3D GPS fix
            self._fire(Trigger.POSITION_STALE)
        else:
            self._period(state, directive)

    def _period(self, state: VesselState, directive: Directive) -> None:
        """One control period: guidance, outputs, reports; then the route layer, off the latency path."""
        try:
            out = self.controller.step(state, directive)
        except Exception as exc:  # a fault in one period must neither kill the service nor leave the outputs driving
            self._on_control_error(exc)
            return
        if out is None:
            return
        self._fire(Trigger.RUN)
        self._count_rate(state.time_s)
        self.control_error = None
        self._send_demand(demand_from_command(out.command, self.output_params))
        self._deferred = (out, state)  # reports and planning: after the outputs have left (after_outputs)

    def _count_rate(self, time_s: float) -> None:
        """The control rate actually achieved, per second of FC time (``CTRL_HZ``; told when it falls short)."""
        start = self._rate_start_s
        if start is None or time_s < start:
            self._rate_start_s, self._rate_steps = time_s, 0
            return
        self._rate_steps += 1
        elapsed = time_s - start
        if elapsed < 1.0:
            return
        self.control_rate_hz = self._rate_steps / elapsed
        self._rate_start_s, self._rate_steps = time_s, 0
        wanted = self.service.control_rate_hz
        slow = self.control_rate_hz < 0.8 * wanted
        if slow and not self._rate_told:
            self.say(
                codec.MAV_SEVERITY_WARNING, f"Control rate {self.control_rate_hz:.1f} Hz < COMP_CTRL_HZ {wanted:g}"
            )
        self._rate_told = slow

    def _finish_period(self) -> None:
        assert self._deferred is not None
        out, state = self._deferred
        self._deferred = None
        self._report(out, state)
        note = self.controller.plan(state, out)
        if note is not None:
            self.say(codec.MAV_SEVERITY_WARNING if note.startswith("Route error") else codec.MAV_SEVERITY_INFO, note)

    def _on_control_error(self, exc: Exception) -> None:
        """The control step raised: neutral this period, the operator told once per episode.

        The service keeps running (a deterministic fault would otherwise become a crash-restart loop that
        forgets the mission state); the next period tries again and ``Control back`` reports recovery.
        """
        if self.control_error is None:
            _log.error("control step failed, outputs neutral", exc_info=exc)
            self.say(codec.MAV_SEVERITY_CRITICAL, f"Control error: {type(exc).__name__}; neutral")
        self.control_error = f"{type(exc).__name__}: {exc}"
        self._fire(Trigger.STEP_FAILED)

    def _fire(self, trigger: Trigger) -> None:
        """Move the driving state machine; say what changed; hold neutral in a failsafe state."""
        before = self.state
        after = TRANSITIONS[(before, trigger)]
        self.state = after
        if after is not before:
            _log.info("drive: %s -> %s (%s)", before.value, after.value, trigger.value)
            if after is Drive.IDLE:
                self._go_idle()
                return
            if after is Drive.DRIVING and before in _RESUME_TEXT:
                self.say(codec.MAV_SEVERITY_INFO, _RESUME_TEXT[before])
            elif after in _ENTER_TEXT:
                self.say(*_ENTER_TEXT[after])
        if after in _NEUTRAL_STATES:
            self._hold_neutral(tell_guidance=after is not Drive.FAULT)

    def _hold_neutral(self, *, tell_guidance: bool) -> None:
        """A failsafe period: neutral on the outputs; guidance is told to STOP (unless it is what failed)."""
        if tell_guidance:
            try:
                out = self.controller.step(None, Directive.STOP)
            except Exception:  # the outputs go neutral below in any case
                out = None
            if out is not None:
                self._report(out, None)
        self._send_demand(NEUTRAL_DEMAND)

    def _send_demand(self, demand: ActuatorDemand, *, keep_alive: bool = True) -> None:
        frames = self.profile.frames(demand)
        for frame in frames:
            self._send_fc(frame, urgent=True)
        self.last_output = frames
        self.last_output_s = self._now
        self.last_output_fc_s = self.tracker.fc_time_s
        if keep_alive and self._is_px4:
            self._send_setpoint()

    @property
    def _is_px4(self) -> bool:
        hb = self.fc_heartbeat
        return hb is not None and hb.autopilot == MAV_AUTOPILOT_PX4

    def _send_setpoint(self) -> None:
        """PX4: OFFBOARD's proof of life, sent with every period's outputs while the companion holds them.

        A position setpoint at the boat's own position (PX4's rover controller, which is not wired to the
        thrusters, would only hold there); what counts is its arrival (``mavlink_receiver.cpp`` publishes
        ``offboard_control_mode``, and OFFBOARD lasts while that is younger than ``COM_OF_LOSS_T``).
        """
        fix = self._last_fix
        if fix is None:
            return
        system, component = self._fc_target()
        self._send_fc(
            self.encoder.set_position_target_global_int(system, component, fix.time_s, fix.lat_deg, fix.lon_deg)
        )

    def _release(self) -> None:
        """Neutral once, then hand the outputs back (RC override release); no OFFBOARD setpoint any more."""
        self._send_demand(NEUTRAL_DEMAND, keep_alive=False)
        for frame in self.profile.release_frames():
            self._send_fc(frame, urgent=True)
        self.last_output = []

    def _go_idle(self) -> None:
        """Stop driving: outputs released; a later HOLD holds where it begins, no stale stall clock."""
        self._release()
        self.controller.pause()
        _log.info("idle: outputs neutral")

    def _check_reboot(self) -> None:
        """The FC clock went backwards (a reboot): neutral if driving, and guidance starts afresh."""
        if self.tracker.reboots == self._reboots_seen:
            return
        self._reboots_seen = self.tracker.reboots
        self.say(codec.MAV_SEVERITY_WARNING, "FC rebooted: guidance restarts")
        self.sync_needed = True  # what it holds now is its own word: download the plan again
        self._forget_offboard_loss()  # and its COM_OBL_RC_ACT may be another one: read it again
        self.estimate_ok = self.gps_fix_ok = True  # until the new FC's own reports say otherwise
        if self.driving:
            self._fire(Trigger.STAND_DOWN)
        else:
            self.controller.pause()

    def _report(self, out: StepOutput, state: VesselState | None) -> None:
        mission = self.controller.mission
        assert mission is not None
        persist = False
        for event in out.events:
            report = event_report(event, mission, out.memory)
            if report.text and report.severity is not None:
                self.say(report.severity, report.text)
            if report.reached_seq is not None:
                self._on_reached(report.reached_seq)
            if report.current_seq is not None:
                system, component = self._fc_target()
                self._send_fc(self.encoder.mission_set_current(system, component, report.current_seq))
            persist = persist or report.persist
            if self.publish:
                payload = {"kind": event.kind.value, "time_s": event.time_s, "seq": event.seq, "detail": event.detail}
                self.publications.append(Publication("event", payload))
        if persist:
            self._save_progress()
        if state is not None:
            self._nav_output(out, state)
        rate = self.service.internals_rate_hz
        if state is None or rate <= 0.0 or state.time_s - self.last_internals_s < 1.0 / rate - 0.002:
            return
        self.last_internals_s = state.time_s
        values = (
            *internals_values(out.internals),
            ("CTRL_HZ", self.control_rate_hz),
            ("VMAX", self.controller.params.nsb.max_speed_m_s),
        )
        # To the ground stations at most at COMP_NVF_GCS_HZ, never to the FC; the tlog records every
        # period's (a frame queued for no link is only recorded): each is a message a ground station
        # decodes, eight per period, and a chart in QGC needs no more than a few per second.
        gcs_rate = self.service.internals_gcs_rate_hz
        links: tuple[str, ...] = ()
        if gcs_rate > 0.0 and state.time_s - self.last_internals_gcs_s >= 1.0 / gcs_rate - 0.002:
            self.last_internals_gcs_s = state.time_s
            links = self.gcs_links
        for name, value in values:
            self._to(links, self.encoder.named_value_float(state.time_s, name, value))
        if self.publish:
            payload = dict(values) | {"phase": out.internals.phase.value, "target_seq": out.internals.target_seq}
            self.publications.append(Publication("internals", payload))

    def _save_progress(self) -> None:
        progress = self.controller.progress()
        if progress is not None:
            try:
                self.store.save_progress(progress)
            except OSError as exc:
                self.say(codec.MAV_SEVERITY_ERROR, f"Progress not saved: {exc.strerror}")

    def _on_reached(self, seq: int) -> None:
        """A target reached: MISSION_ITEM_REACHED everywhere, and the DO_CHANGE_SPEED item after it comes due."""
        self._broadcast(self.encoder.mission_item_reached(seq))
        speed = self._speed_items.get(seq)
        if speed is not None:
            self._speed_item(speed)

    def _nav_output(self, out: StepOutput, state: VesselState) -> None:
        """NAV_CONTROLLER_OUTPUT at ``COMP_NCO_HZ`` of FC time, to the ground stations (:mod:`companion.nav_output`)."""
        leg = self._leg = next_leg(self._leg, out.internals, state)
        rate = self.service.nav_output_rate_hz
        since = state.time_s - self.last_nav_output_s
        if leg is None or rate <= 0.0 or 0.0 <= since < 1.0 / rate - 0.002:  # (since < 0: the FC clock restarted)
            return
        self.last_nav_output_s = state.time_s
        self._send_gcs(self.encoder.nav_controller_output(*nav_fields(leg, out.internals, state)))

    # --- mission sync ---------------------------------------------------------------------------
    def _run_sync(self, now: float) -> None:
        download = self.download
        if download is not None:
            for frame in download.tick(now):
                self._send_fc(frame)
            self._sync_progress()
            return
        if not self.sync_needed or now < self._sync_after_s or not self.fc_ok or self.fc_heartbeat is None:
            return
        if self.restore.holds_sync:
            return  # a list is being put back: download it after
        self.sync_needed = False
        self.download = MissionDownload(self.encoder, self._fc_target(), self.fc_round_trip)
        self.restore.download_started()
        for frame in self.download.start(now):
            self._send_fc(frame)

    def _sync_progress(self) -> None:
        """The download moved: if it is over, use the plan (or report the failure and retry)."""
        download = self.download
        if download is None or not download.done:
            return
        self.download = None
        self.sync_rerequests += download.rerequests
        try:
            if download.error is not None:
                raise download.error
            self.restore.synced(download.lists)
            if self.restore.partial:
                # A failed upload left the FC a partial list (companion.mission_restore): never drive from it.
                names = ", ".join(sorted(MISSION_TYPE_NAMES[k] for k in self.restore.partial))
                keeping = "keeping the previous plan" if self.controller.mission is not None else "no plan: idle"
                self.say(codec.MAV_SEVERITY_WARNING, f"Mission sync: FC holds a partial {names}; {keeping}")
                return
            self._use_plan(*download.lists)
        except MissionSyncError as exc:
            keeping = "keeping the previous plan" if self.controller.mission is not None else "no plan: idle"
            self.say(codec.MAV_SEVERITY_WARNING, f"Mission sync failed: {exc}; {keeping}")
            self.sync_needed = True
            self._sync_after_s = self._now + _SYNC_RETRY_S

    def _use_plan(
        self,
        mission_items: list[codec.MissionItem],
        fence_items: list[codec.MissionItem],
        rally_items: list[codec.MissionItem],
    ) -> None:
        # All three or nothing: a plan without its fence (or with the wrong restore point) is not the
        # operator's plan. A failed conversion raises; the caller keeps the previous plan and retries.
        assert self.fc_heartbeat is not None
        ardupilot = self.fc_heartbeat.autopilot == codec.MAV_AUTOPILOT_ARDUPILOTMEGA
        synced = build_mission(
            mission_items, fence_items, rally_items, home_in_mission=ardupilot, home_lat_lon_deg=self.home
        )
        if synced is None:
            self.say(codec.MAV_SEVERITY_WARNING, "Mission: no home position yet")
            return
        for warning in synced.warnings:
            self.say(codec.MAV_SEVERITY_WARNING, warning)
        self.tracker.set_origin(synced.origin_lat_deg, synced.origin_lon_deg)
        new_targets = self.controller.targets_id != synced.targets_id
        restored = self.controller.set_mission(synced.mission, self.store.load_progress(), synced.targets_id)
        self._speed_items = dict(synced.speed_changes)
        if new_targets:  # a speed is "for the rest of the mission": a new one starts at NSB_VMAX (or its first item)
            first = self._speed_items.get(None)
            if first is not None:
                self._speed_item(first)
            elif self.controller.speed_m_s is not None:
                self._set_speed(None, "new plan")
        mission = synced.mission
        self.say(codec.MAV_SEVERITY_INFO, f"Mission: {len(mission.targets)} targets, {len(mission.zones)} zones")
        if restored:
            self.say(codec.MAV_SEVERITY_INFO, f"Resumed: {len(self.controller.memory.visited)} visited")
        if not mission.targets:
            self.say(codec.MAV_SEVERITY_WARNING, "Mission empty: idle")
            if self.driving:
                self._fire(Trigger.STAND_DOWN)

    # --- failsafes in time ----------------------------------------------------------------------
    def _check_fc(self, now: float) -> None:
        if self.fc_ok and self.fc_seen_s is not None and now - self.fc_seen_s > self.failsafe.fc_timeout_s:
            self.fc_ok = False
            self.download = None  # the FC is gone: the transfer with it (a reconnect syncs afresh)
            if self.driving:
                self._fire(Trigger.STAND_DOWN)
            self.say(codec.MAV_SEVERITY_CRITICAL, "FC link lost: outputs neutral")

    @property
    def watchdog_ok(self) -> bool:
        """Whether the outputs may drive as far as the FC-side watchdog goes (always, unless OUT_FC_WDOG 1)."""
        if not self.output_params.fc_watchdog:
            return True
        seen = self.fc_watchdog_s
        return seen is not None and self._now - seen <= _WATCHDOG_BEACON_S

    def _on_watchdog_beacon(self, value: float) -> None:
        """NSBW from the autopilot: the watchdog's timeout (s) while it runs, 0 when it is disabled."""
        if math.isfinite(value) and value > 0.0:
            self.fc_watchdog_s = self._now
            self.fc_watchdog_timeout_s = value
        else:
            self.fc_watchdog_s = None  # disabled (0) or nonsense: no FC-side stop
        self._check_watchdog(self._now)

    def _check_watchdog(self, now: float) -> None:
        """OUT_FC_WDOG 1: no beacon for _WATCHDOG_BEACON_S -> outputs neutral (said once), back -> said."""
        if not self.output_params.fc_watchdog:
            self._watchdog_ok = None
            return
        ok = self.watchdog_ok
        if ok == self._watchdog_ok:
            return
        self._watchdog_ok = ok
        if ok:
            self.say(codec.MAV_SEVERITY_INFO, f"FC watchdog running: stops after {self.fc_watchdog_timeout_s:.1f}s")
        else:
            if self.driving:
                self._fire(Trigger.STAND_DOWN)
            self.say(codec.MAV_SEVERITY_CRITICAL, "FC watchdog not running: outputs neutral")

    @property
    def fc_stop_ok(self) -> bool:
        """Whether OUT_PROFILE 2 may drive: with OUT_NOSTOP_OK 1, or on PX4 with COM_OBL_RC_ACT 7 (Disarm).

        PX4 holds actuator-set values in every mode (``FunctionActuatorSet``); if the companion dies its
        setpoint stream stops, and PX4 leaves OFFBOARD for ``COM_OBL_RC_ACT``: only 7 disarms (every output
        to ``PWM_MAIN_DISn``), the others leave the last thrust on. Profiles 0 and 1 are not concerned here.
        """
        if self.output_params.profile != PROFILE_ACTUATOR or self.output_params.nostop_ok:
            return True
        return self._is_px4 and self.fc_offboard_loss == _OBL_DISARM

    def _forget_offboard_loss(self) -> None:
        """A new FC (link up, reboot): COM_OBL_RC_ACT unknown until read again."""
        self.fc_offboard_loss = None
        self._obl_reads = 0
        self._obl_next_s = -math.inf

    def _on_offboard_loss_value(self, message: codec.ParamValue) -> None:
        """PARAM_VALUE COM_OBL_RC_ACT from a PX4: our read's answer, or a ground station's change passing by."""
        if not self._is_px4:
            return
        self.fc_offboard_loss = codec.param_int(message, bytewise=True)  # PX4 encodes integers bytewise
        self._obl_reads = _OBL_TRIES  # answered: no more reads until the next connect or reboot
        self._check_offboard_loss(self._now)

    def _check_offboard_loss(self, now: float) -> None:
        """OUT_PROFILE 2 on PX4: read COM_OBL_RC_ACT (PARAM_REQUEST_READ, every ``_OBL_RETRY_S``, ``_OBL_TRIES`` times).

        Unless OUT_NOSTOP_OK 1, any value but 7 (or none) -> no driving, said once.
        """
        if self.output_params.profile != PROFILE_ACTUATOR or self.fc_heartbeat is None or not self.fc_ok:
            return
        if not self._is_px4:
            if not self.output_params.nostop_ok and self._obl_told != ("not PX4",):
                self._obl_told = ("not PX4",)
                self.say(codec.MAV_SEVERITY_CRITICAL, "OUT_PROFILE 2 needs a PX4 FC (or OUT_NOSTOP_OK 1): not driving")
            return
        if self.fc_offboard_loss is None and self._obl_reads < _OBL_TRIES and now >= self._obl_next_s:
            self._obl_reads += 1
            self._obl_next_s = now + _OBL_RETRY_S
            system, component = self._fc_target()
            self._send_fc(self.encoder.param_request_read(system, component, _OBL_PARAM))
        if self.output_params.nostop_ok:
            self._obl_told = None
            return
        value = self.fc_offboard_loss
        if value is None and (self._obl_reads < _OBL_TRIES or now < self._obl_next_s):
            return  # still asking
        if self._obl_told == (value,):
            return
        self._obl_told = (value,)
        if value == _OBL_DISARM:
            self.say(codec.MAV_SEVERITY_INFO, f"PX4 {_OBL_PARAM} 7: offboard loss disarms")
            return
        if self.driving:
            self._fire(Trigger.STAND_DOWN)
        shown = "unknown" if value is None else str(value)
        self.say(
            codec.MAV_SEVERITY_CRITICAL,
            f"PX4 {_OBL_PARAM} {shown}: offboard loss leaves the thrust on; set it to 7 (Disarm) or OUT_NOSTOP_OK 1",
        )

    def _check_gcs(self, now: float) -> None:
        if self.gcs_seen_s is None or self.gcs_lost:
            return
        if now - self.gcs_seen_s > self.failsafe.gcs_timeout_s:
            self.gcs_lost = True
            action = {0: "continue", 1: "hold", 2: "return"}.get(self.failsafe.gcs_loss_action, "?")
            self.say(codec.MAV_SEVERITY_WARNING, f"GCS link lost: {action}")

    def _check_position(self, now: float) -> None:
        """Position older than COMP_POS_TMO (FC time, or ``now`` if telemetry stopped) -> neutral."""
        if self._directive(position_fresh=True) is None:
            return
        timeout = self.failsafe.position_timeout_s
        age_fc = self.tracker.position_age_s()
        stale = (
            not self.gps_fix_ok
            or not self.estimate_ok
            or self.last_position_s is None
            or now - self.last_position_s > timeout
            or (age_fc is not None and age_fc > timeout)
        )
        if stale and (self.state is not Drive.POSITION_LOST or now - self.last_output_s >= self.controller.period_s):
            self._fire(Trigger.POSITION_STALE)

    def _refresh_rc(self, now: float) -> None:
        """RC overrides time out on the FC (RC_OVERRIDE_TIME): the last ones again at ``OUT_RC_HZ``.

        The FC counts the time-out on its own clock, so the refresh follows that clock while its telemetry
        shows it moving (FC time since the last output); only while it is not seen moving does the
        companion's own clock decide, and then not before :data:`_RC_WALL_REFRESH_S`. A lockstep
        simulator's clock moves only when the companion answers, and a refresh sent on the wall clock
        during a stall of the machine would arrive as the answer to the next frame, which then ran on the
        previous period's command (and every later one a frame late): runs at load were not repeatable.
        """
        if not (self.driving and self.profile.is_rc_override and self.last_output):
            return
        period_s = 1.0 / self.output_params.rc_rate_hz
        fc_now = self.tracker.fc_time_s
        sent_fc = self.last_output_fc_s
        if fc_now is not None and sent_fc is not None and fc_now > sent_fc:
            due = fc_now - sent_fc >= period_s
        else:
            due = now - self.last_output_s >= max(period_s, _RC_WALL_REFRESH_S)
        if due:
            for frame in self.last_output:
                self._send_fc(frame, urgent=True)
            self.last_output_s = now
            self.last_output_fc_s = fc_now


_LOCAL = "companion"


def _state_record(state: VesselState, fix: codec.GlobalPosition) -> dict[str, object]:
    return {
        "time_s": state.time_s,
        "lat": fix.lat_deg,
        "lon": fix.lon_deg,
        "north_m": state.north_m,
        "east_m": state.east_m,
        "heading_rad": state.heading_rad,
        "speed_m_s": math.hypot(state.velocity_north_m_s, state.velocity_east_m_s),
        "yaw_rate_rad_s": state.yaw_rate_rad_s,
    }
