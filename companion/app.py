"""The service: open the links, then run one TaskGroup of named tasks until SIGTERM.

Tasks (``companion.*``): ``fc_rx`` (frames from the flight controller: routing, state, the control
step), ``gcs_rx.<n>`` (frames from each ground station: routing, parameters, commands), ``heartbeat``
(1 Hz), ``mission_sync`` (downloads on every change notice), ``watchdog`` (failsafes, RC override
refresh, STATUSTEXT pacing), ``fc_setup`` (stream requests after each FC connect), ``mqtt.<n>``
(optional bridges) and ``shutdown`` (waits for the stop signal). If a task fails the group cancels the
others and the error surfaces; on stop the outputs are set neutral, the logs flushed, and
:func:`run` returns.

The control step runs inline in ``fc_rx`` on each new position report (a mailbox hand-off to a
separate task would add a task switch to the latency that matters most, for a step that costs
microseconds); every frame is forwarded before the next one is read, so routing keeps the order.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import signal
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from companion import codec
from companion.commands import CommandClient, answer_command
from companion.control import Controller, event_report, internals_values
from companion.errors import CommandRejectedError, CommandTimeoutError, MissionSyncError
from companion.failsafe import Situation, decide, mode_meaning
from companion.link import Link, open_link
from companion.mission_sync import MissionClient, build_mission
from companion.mqtt import MqttBridge, MqttConfig
from companion.outputs import NEUTRAL_DEMAND, ActuatorDemand, OutputProfile, RefusalReporter, demand_from_command
from companion.paramserver import CompanionParams
from companion.persistence import load_progress, save_progress
from companion.router import Router
from companion.state import StateTracker
from companion.statustext import StatusTextQueue
from companion.tlog import TlogWriter
from guidance import Directive, GuidanceParams, StepOutput, VesselState
from params import OutputParams, ParamReport, ParamValues, ServiceParams
from params._companion import FailsafeParams

__all__ = ["COMPONENT_ID", "CompanionConfig", "run"]

_log = logging.getLogger(__name__)

COMPONENT_ID = 191
AUTOPILOT_COMPONENT = 1
_RC_COMPONENT = 190  # MAV_COMP_ID_MISSIONPLANNER: RC overrides come "from the ground station"
_FC = "fc"
_LOCAL = "companion"
_WATCHDOG_S = 0.05
_SYNC_RETRY_S = 2.0
#: flight_sw_version of the companion's AUTOPILOT_VERSION: 0.1.0, FIRMWARE_VERSION_TYPE_DEV (0).
_SW_VERSION = (0 << 24) | (1 << 16) | (0 << 8) | 0


@dataclass(frozen=True, slots=True)
class CompanionConfig:
    """Everything :func:`run` needs, typed (built by ``__main__`` from the CLI and the TOML file)."""

    fc: str = "udpout:127.0.0.1:14560"
    gcs: tuple[str, ...] = ("udpout:127.0.0.1:14550",)
    values: ParamValues | None = None
    params_path: Path | None = None
    state_dir: Path = Path("companion-state")
    tlog: Path | None = None
    mqtt: tuple[MqttConfig, ...] = ()
    system_id: int = 1
    extra: dict[str, object] = field(default_factory=dict)


class _Stop(Exception):  # noqa: N818 - a signal, not an error
    """Raised by the shutdown task to end the TaskGroup."""


class Companion:
    """The service's state and its frame handlers (one instance per :func:`run`)."""

    def __init__(self, config: CompanionConfig, fc: Link, gcs: Sequence[Link], tlog: TlogWriter | None) -> None:
        from params.definitions import COMPANION_SPECS, GUIDANCE_SPECS  # noqa: PLC0415 - table only here

        values = config.values or ParamValues(GUIDANCE_SPECS + COMPANION_SPECS)
        self.config = config
        self.params = CompanionParams(values, config.params_path)
        self.fc = fc
        self.gcs = list(gcs)
        self.links: dict[str, Link] = {_FC: fc} | {link.name: link for link in gcs}
        self.router = Router([*self.links, _LOCAL])
        self.tlog = tlog
        self.bridges = [MqttBridge(c) for c in config.mqtt]
        self.encoder = codec.Encoder(config.system_id, COMPONENT_ID)
        self.tracker = StateTracker()
        self.texts = StatusTextQueue()
        self.refusals = RefusalReporter()
        self.heading_lost = False
        self.control_error: str | None = None  # the last control step's exception, until a step succeeds
        self._apply_params(values)
        self.controller = Controller(GuidanceParams.from_values(values), self.service.control_rate_hz)
        self.mission_client = MissionClient(self.send_fc, self.encoder, self._fc_target)
        self.command_client = CommandClient(self.send_fc, self.encoder, self._fc_target)
        self.sync_needed = asyncio.Event()
        self.stop = asyncio.Event()
        self._tg: asyncio.TaskGroup | None = None
        # Flight-controller status.
        self.fc_heartbeat: codec.Heartbeat | None = None
        self.fc_seen_s: float | None = None
        self.fc_ok = False
        self.fc_system: int | None = None
        self.mission_state = 0
        self.home: tuple[float, float] | None = None
        self.gps_fix_ok = True
        # Ground stations.
        self.gcs_seen_s: float | None = None
        self.gcs_lost = False
        # Output status.
        self.driving = False
        self.position_lost = False
        self.last_position_s: float | None = None
        self.last_output: list[bytes] = []
        self.last_output_s = 0.0
        self.last_internals_s = -math.inf
        self.frames_in = 0
        self.frames_out = 0
        self._tlog_pending: list[bytes] | None = None
        self._reboots_seen = 0

    # --- parameters --------------------------------------------------------------------------------
    def _apply_params(self, values: ParamValues) -> None:
        self.output_params = values.build(OutputParams)
        self.service = values.build(ServiceParams)
        self.failsafe = values.build(FailsafeParams)
        self.tracker.attitude_timeout_s = self.failsafe.position_timeout_s
        self.rc_encoder = codec.Encoder(self.output_params.rc_sysid, _RC_COMPONENT)
        self.profile = OutputProfile(self.output_params, self.encoder, self.rc_encoder, self.encoder.system_id)

    def _params_changed(self) -> None:
        values = self.params.values
        was_rc = self.profile.is_rc_override
        release = self.profile.release_frames() if self.driving else []
        self._apply_params(values)
        self.controller.set_params(GuidanceParams.from_values(values), self.service.control_rate_hz)
        if was_rc and not self.profile.is_rc_override:
            for frame in release:
                self.send_fc(frame)

    # --- sending ----------------------------------------------------------------------------------
    def _record(self, data: bytes) -> None:
        pending = self._tlog_pending
        if pending is not None:
            pending.append(data)  # written as one batch when the received chunk is handled
        elif self.tlog is not None:
            self.tlog.write(data)

    def send_fc(self, data: bytes) -> None:
        """Send our frame to the flight controller."""
        self.frames_out += 1
        self._record(data)
        self.fc.send(data)

    def send_gcs(self, data: bytes) -> None:
        """Send our frame to every ground station."""
        self.frames_out += 1
        self._record(data)
        for link in self.gcs:
            link.send(data)

    def broadcast(self, data: bytes) -> None:
        """Send our frame everywhere (heartbeat, STATUSTEXT, NAMED_VALUE_FLOAT, MISSION_ITEM_REACHED)."""
        self.frames_out += 1
        self._record(data)
        self.fc.send(data)
        for link in self.gcs:
            link.send(data)

    def send_to(self, system: int, component: int, data: bytes) -> None:
        """Send our frame to whoever (system, component) is, by the routing table."""
        self.frames_out += 1
        self._record(data)
        for name in self.router.destinations(_LOCAL, system, component):
            self.links[name].send(data)

    def say(self, severity: int, text: str) -> None:
        """Tell the operator (STATUSTEXT, paced) and the log."""
        _log.log(logging.WARNING if severity <= codec.MAV_SEVERITY_WARNING else logging.INFO, "%s", text)
        self.texts.push(severity, text)
        self._pump_texts()
        for bridge in self.bridges:
            bridge.publish_event({"kind": "statustext", "severity": severity, "text": text})

    def _pump_texts(self) -> None:
        for chunk in self.texts.take(asyncio.get_running_loop().time()):
            self.broadcast(self.encoder.statustext(chunk.severity, chunk.text, chunk.chunk_id, chunk.chunk_seq))

    def _fc_target(self) -> tuple[int, int]:
        return (self.fc_system or self.encoder.system_id, AUTOPILOT_COMPONENT)

    # --- receiving --------------------------------------------------------------------------------
    def on_frame(self, source: str, frame: codec.Frame) -> None:
        """Route one received frame and act on it."""
        self.frames_in += 1
        self._record(frame.raw)
        self.router.learn(source, frame.src_system, frame.src_component)
        own = self.encoder.system_id
        for_us = frame.target_system == own and frame.target_component == COMPONENT_ID
        message = frame.message
        # Act first, then forward: the actuator commands a position report causes leave before the
        # report is copied to the ground stations (latency), and forwarded frames keep their order.
        if message is not None:
            if source == _FC:
                self._from_fc(frame, message, for_us)
            else:
                self._from_gcs(frame, message, for_us)
        if not for_us:
            for name in self.router.destinations(source, frame.target_system, frame.target_component):
                if name != _LOCAL:
                    self.links[name].send(frame.raw)

    def _from_fc(self, frame: codec.Frame, message: codec.Message, for_us: bool) -> None:  # noqa: PLR0912
        match message:
            case codec.GlobalPosition():
                if frame.src_component == AUTOPILOT_COMPONENT:
                    self._on_position(message)
            case codec.Attitude():
                if frame.src_component == AUTOPILOT_COMPONENT:
                    self.tracker.on_attitude(message)
                    self._check_reboot()
            case codec.Heartbeat():
                if frame.src_component == AUTOPILOT_COMPONENT and message.autopilot != codec.MAV_AUTOPILOT_INVALID:
                    self._on_fc_heartbeat(frame.src_system, message)
            case codec.GpsRaw():
                self.gps_fix_ok = message.fix_type >= 3
            case codec.HomePosition():
                if self.home != (message.lat_deg, message.lon_deg):
                    self.home = (message.lat_deg, message.lon_deg)
                    if (
                        self.fc_heartbeat is not None
                        and self.fc_heartbeat.autopilot != codec.MAV_AUTOPILOT_ARDUPILOTMEGA
                    ):
                        self.sync_needed.set()
            case codec.MissionCurrent():
                self.mission_state = message.mission_state
            case codec.MissionCount() | codec.MissionItem():
                if for_us:
                    self.mission_client.feed(message)
            case codec.MissionAck():
                if for_us:
                    self.mission_client.feed(message)
                elif message.result == codec.MAV_MISSION_ACCEPTED:
                    # An upload (or clear) by a ground station just finished: the plan changed.
                    self.sync_needed.set()
            case codec.CommandAck():
                if for_us and not self.command_client.on_ack(message):
                    text = self.refusals.on_ack(message)
                    if text is not None:
                        self.say(codec.MAV_SEVERITY_WARNING, text)
            case codec.Command():
                if for_us:
                    self._answer(frame, message)
            case _:
                pass

    def _from_gcs(self, frame: codec.Frame, message: codec.Message, for_us: bool) -> None:  # noqa: PLR0912
        own = self.encoder.system_id
        to_component = frame.target_system in (0, own) and frame.target_component in (0, COMPONENT_ID)
        match message:
            case codec.Heartbeat():
                if message.type == codec.MAV_TYPE_GCS:
                    self.gcs_seen_s = asyncio.get_running_loop().time()
                    if self.gcs_lost:
                        self.gcs_lost = False
                        self.say(codec.MAV_SEVERITY_INFO, "GCS link back")
            case codec.ParamRequestList():
                if to_component:
                    self._param_answer(self.params.request_list().reports, broadcast=False)
            case codec.ParamRequestRead():
                if for_us:
                    answer = self.params.request_read(message.name, message.index)
                    self._param_answer(answer.reports, broadcast=False)
                    if answer.error:
                        self.say(codec.MAV_SEVERITY_WARNING, answer.error)
            case codec.ParamSet():
                if for_us:
                    answer = self.params.set(message.name, message.value)
                    self._param_answer(answer.reports, broadcast=answer.broadcast)
                    if answer.changed:
                        self._params_changed()
                    if answer.error:
                        self.say(codec.MAV_SEVERITY_WARNING, answer.error)
            case codec.Command():
                if for_us:
                    self._answer(frame, message)
                elif message.command == codec.MAV_CMD_DO_SET_MISSION_CURRENT and message.params[0] >= 0:
                    self._operator_set_current(int(message.params[0]))
            case codec.MissionSetCurrent():
                if frame.target_component == AUTOPILOT_COMPONENT:
                    self._operator_set_current(message.seq)
            case _:
                pass

    def _param_answer(self, reports: Sequence[ParamReport], *, broadcast: bool) -> None:
        for report in reports:
            frame = self.encoder.param_value(report.name, report.value, int(report.type), report.count, report.index)
            if broadcast:
                self.broadcast(frame)
            else:
                self.send_gcs(frame)

    def _answer(self, frame: codec.Frame, command: codec.Command) -> None:
        answer = answer_command(command)
        ack = self.encoder.command_ack(frame.src_system, frame.src_component, command.command, answer.result)
        self.send_to(frame.src_system, frame.src_component, ack)
        if answer.send_autopilot_version:
            self.send_to(frame.src_system, frame.src_component, self.encoder.autopilot_version(_SW_VERSION))

    def _operator_set_current(self, seq: int) -> None:
        mission = self.controller.mission
        if mission is None:
            return
        if any(t.seq == seq for t in mission.targets) and seq != self.controller.memory.target_seq:
            _log.info("operator set the current item to %d", seq)
            self.controller.skip(seq)

    # --- flight controller ------------------------------------------------------------------------
    def _on_fc_heartbeat(self, system: int, heartbeat: codec.Heartbeat) -> None:
        now = asyncio.get_running_loop().time()
        if self.fc_system != system:
            _log.info("autopilot is system %d", system)
            self.fc_system = system
            self.encoder.system_id = system
            self.profile.target_system = system
        self.fc_heartbeat = heartbeat
        self.fc_seen_s = now
        if not self.fc_ok:
            self.fc_ok = True
            self.controller.pause()  # whatever happened while the link was down, start afresh
            self.say(codec.MAV_SEVERITY_INFO, "FC link up")
            self.sync_needed.set()
            if self._tg is not None:
                self._tg.create_task(self._fc_setup(), name="companion.fc_setup")
        if self.driving and self._directive(position_fresh=not self.position_lost) is None:
            self._go_idle()

    async def _fc_setup(self) -> None:
        """Ask for the streams the control loop needs, at the control rate (refusals are fine: we only ask)."""
        interval_us = 1e6 / self.service.control_rate_hz
        for message_id in (codec.MSG_ID_GLOBAL_POSITION_INT, codec.MSG_ID_ATTITUDE):
            try:
                await self.command_client.send(codec.MAV_CMD_SET_MESSAGE_INTERVAL, (message_id, interval_us))
            except (CommandRejectedError, CommandTimeoutError) as exc:
                _log.debug("stream request for message %d: %s", message_id, exc)
        if self.fc_heartbeat is not None and self.fc_heartbeat.autopilot != codec.MAV_AUTOPILOT_ARDUPILOTMEGA:
            try:
                await self.command_client.send(codec.MAV_CMD_REQUEST_MESSAGE, (codec.MSG_ID_HOME_POSITION,))
            except (CommandRejectedError, CommandTimeoutError) as exc:
                _log.warning("HOME_POSITION request: %s", exc)

    def _directive(self, *, position_fresh: bool) -> Directive | None:
        hb = self.fc_heartbeat
        if hb is None or not self.controller.has_mission:
            return None
        situation = Situation(
            fc_link_ok=self.fc_ok,
            armed=hb.is_armed,
            mode=mode_meaning(hb.autopilot, hb.custom_mode),
            mission_paused=self.mission_state == codec.MISSION_STATE_PAUSED,
            position_fresh=position_fresh and self.gps_fix_ok,
            gcs_link_lost=self.gcs_lost,
            gcs_loss_action=self.failsafe.gcs_loss_action,
        )
        return decide(situation)

    def _on_position(self, fix: codec.GlobalPosition) -> None:
        state = self.tracker.on_position(fix)
        self._check_reboot()
        if state is None:
            if self.tracker.heading_lost:
                self._on_heading_lost(fix.time_s)
            return
        if self.heading_lost:
            self.heading_lost = False
            self.say(codec.MAV_SEVERITY_INFO, "Heading back: resuming")
        self.last_position_s = asyncio.get_running_loop().time()
        for bridge in self.bridges:
            bridge.publish_state(_state_record(state, fix))
        if not self.controller.due(state.time_s):
            return
        directive = self._directive(position_fresh=True)
        if directive is None:
            if self.driving:
                self._go_idle()
            return
        if self.position_lost and self.gps_fix_ok:
            self.position_lost = False
            self.say(codec.MAV_SEVERITY_INFO, "Position back: resuming")
        self._drive(state, directive)

    def _on_heading_lost(self, time_s: float) -> None:
        """A position without any heading (stale ATTITUDE, ``hdg`` unknown): neutral, said once."""
        self.last_position_s = asyncio.get_running_loop().time()  # the position itself is fresh
        if not self.heading_lost:
            self.heading_lost = True
            self.say(codec.MAV_SEVERITY_CRITICAL, "Heading lost: outputs neutral")
        if not self.controller.due(time_s):
            return
        if self._directive(position_fresh=True) is None:
            if self.driving:
                self._go_idle()
            return
        self._drive(None, Directive.STOP)
        self._send_demand(NEUTRAL_DEMAND)  # whatever guidance returns for STOP

    def _drive(self, state: VesselState | None, directive: Directive) -> None:
        try:
            out = self.controller.step(state, directive)
        except Exception as exc:  # a fault in one period must neither kill the service nor leave the outputs driving
            self._on_control_error(exc)
            return
        if self.control_error is not None:
            self.control_error = None
            self.say(codec.MAV_SEVERITY_INFO, "Control back: resuming")
        if out is None:
            return
        self._send_demand(demand_from_command(out.command, self.output_params))
        self.driving = True
        self._report(out, state)
        note = self.controller.plan(state, out)  # after the outputs left: planning is off the latency path
        if note is not None:
            self.say(codec.MAV_SEVERITY_WARNING if note.startswith("Route error") else codec.MAV_SEVERITY_INFO, note)

    def _on_control_error(self, exc: Exception) -> None:
        """The control step raised: neutral outputs this period, the operator told once per episode.

        The service keeps running (a deterministic fault would otherwise become a crash-restart loop that
        forgets the mission state); the next period tries again and ``Control back`` reports recovery.
        """
        self._send_demand(NEUTRAL_DEMAND)
        self.driving = True  # outputs are held neutral by us; idle transitions still release them
        text = f"{type(exc).__name__}: {exc}"
        if self.control_error is None:
            _log.error("control step failed, outputs neutral", exc_info=exc)
            self.say(codec.MAV_SEVERITY_CRITICAL, f"Control error: {type(exc).__name__}; neutral")
        self.control_error = text

    def _send_demand(self, demand: ActuatorDemand) -> None:
        frames = self.profile.frames(demand)
        for frame in frames:
            self.send_fc(frame)
        self.fc.flush()  # the commands leave before anything else is handled (latency)
        self.last_output = frames
        self.last_output_s = asyncio.get_running_loop().time()

    def _go_idle(self) -> None:
        """Stop driving: neutral once, then hand the outputs back (RC override release)."""
        self._send_demand(NEUTRAL_DEMAND)
        for frame in self.profile.release_frames():
            self.send_fc(frame)
        self.driving = False
        self.last_output = []
        self.controller.pause()  # a later HOLD holds where it begins; no stale stall clock or integrator
        _log.info("idle: outputs neutral")

    def _check_reboot(self) -> None:
        """The FC clock went backwards (a reboot): neutral if driving, and guidance starts afresh."""
        if self.tracker.reboots == self._reboots_seen:
            return
        self._reboots_seen = self.tracker.reboots
        self.say(codec.MAV_SEVERITY_WARNING, "FC rebooted: guidance restarts")
        if self.driving:
            self._go_idle()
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
                self.broadcast(self.encoder.mission_item_reached(report.reached_seq))
            if report.current_seq is not None:
                system, component = self._fc_target()
                self.send_fc(self.encoder.mission_set_current(system, component, report.current_seq))
            persist = persist or report.persist
            for bridge in self.bridges:
                bridge.publish_event(
                    {"kind": event.kind.value, "time_s": event.time_s, "seq": event.seq, "detail": event.detail}
                )
        if persist:
            progress = self.controller.progress()
            if progress is not None:
                try:
                    save_progress(self.config.state_dir, progress)
                except OSError as exc:
                    self.say(codec.MAV_SEVERITY_ERROR, f"Progress not saved: {exc.strerror}")
        rate = self.service.internals_rate_hz
        if state is None or rate <= 0.0 or state.time_s - self.last_internals_s < 1.0 / rate - 0.002:
            return
        self.last_internals_s = state.time_s
        values = internals_values(out.internals)
        for name, value in values:  # to the ground stations (and the tlog), not to the FC
            self.send_gcs(self.encoder.named_value_float(state.time_s, name, value))
        for bridge in self.bridges:
            bridge.publish_internals(
                dict(values) | {"phase": out.internals.phase.value, "target_seq": out.internals.target_seq}
            )

    # --- tasks ------------------------------------------------------------------------------------
    async def rx(self, link: Link) -> None:
        """Read, decode, route and act on everything a link receives (until the link fails or is closed)."""
        decoder = codec.Decoder()
        name = link.name
        links = tuple(self.links.values())
        failed: asyncio.Future[None] = asyncio.get_running_loop().create_future()

        def handle(data: bytes) -> None:
            # Runs in the transport's callback (no task switch per datagram); errors surface in this task.
            try:
                self._tlog_pending = []
                for frame in decoder.feed(data):
                    self.on_frame(name, frame)
                for out in links:  # what this chunk caused leaves now, one batch per link
                    out.flush()
            except Exception as exc:  # re-raised in this task by the await below
                if not failed.done():
                    failed.set_exception(exc)
            finally:
                pending, self._tlog_pending = self._tlog_pending, None
                if pending and self.tlog is not None:
                    self.tlog.write_batch(pending)

        link.set_receiver(handle)
        try:
            await failed
        finally:
            link.set_receiver(None)

    async def heartbeat(self) -> None:
        """1 Hz HEARTBEAT of component 191 (ONBOARD_CONTROLLER, autopilot INVALID)."""
        while True:
            if self.refusals.has_refusals or (self.driving and self.position_lost):
                status = codec.MAV_STATE_CRITICAL
            elif self.driving:
                status = codec.MAV_STATE_ACTIVE
            else:
                status = codec.MAV_STATE_STANDBY
            self.broadcast(self.encoder.heartbeat(status))
            await asyncio.sleep(1.0)

    async def mission_sync(self) -> None:
        """Download mission, fence and rally whenever they may have changed."""
        while True:
            await self.sync_needed.wait()
            self.sync_needed.clear()
            if not self.fc_ok or self.fc_heartbeat is None:
                continue
            try:
                await self._sync_once()
            except MissionSyncError as exc:
                keeping = "keeping the previous plan" if self.controller.mission is not None else "no plan: idle"
                self.say(codec.MAV_SEVERITY_WARNING, f"Mission sync failed: {exc}; {keeping}")
                await asyncio.sleep(_SYNC_RETRY_S)
                self.sync_needed.set()

    async def _sync_once(self) -> None:
        # All three or nothing: a plan without its fence (or with the wrong restore point) is not the
        # operator's plan. A failed download raises; the caller keeps the previous plan and retries.
        client = self.mission_client
        mission_items = await client.download(codec.MAV_MISSION_TYPE_MISSION)
        fence_items = await client.download(codec.MAV_MISSION_TYPE_FENCE)
        rally_items = await client.download(codec.MAV_MISSION_TYPE_RALLY)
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
        restored = self.controller.set_mission(synced.mission, load_progress(self.config.state_dir), synced.targets_id)
        mission = synced.mission
        text = f"Mission: {len(mission.targets)} targets, {len(mission.zones)} zones"
        self.say(codec.MAV_SEVERITY_INFO, text)
        if restored:
            self.say(codec.MAV_SEVERITY_INFO, f"Resumed: {len(self.controller.memory.visited)} visited")
        if not mission.targets:
            self.say(codec.MAV_SEVERITY_WARNING, "Mission empty: idle")
            if self.driving:
                self._go_idle()

    async def watchdog(self) -> None:
        """Failsafes in loop time, RC override refresh, STATUSTEXT pacing."""
        loop = asyncio.get_running_loop()
        while True:
            await asyncio.sleep(_WATCHDOG_S)
            now = loop.time()
            self._check_fc(now)
            self._check_gcs(now)
            self._check_position(now)
            refresh_s = 1.0 / self.output_params.rc_rate_hz
            if (
                self.driving
                and self.profile.is_rc_override
                and self.last_output
                and now - self.last_output_s >= refresh_s
            ):
                for frame in self.last_output:
                    self.send_fc(frame)
                self.last_output_s = now
            self._pump_texts()

    def _check_fc(self, now: float) -> None:
        if self.fc_ok and self.fc_seen_s is not None and now - self.fc_seen_s > self.failsafe.fc_timeout_s:
            self.fc_ok = False
            if self.driving:
                self._go_idle()
            self.say(codec.MAV_SEVERITY_CRITICAL, "FC link lost: outputs neutral")

    def _check_gcs(self, now: float) -> None:
        if self.gcs_seen_s is None or self.gcs_lost:
            return
        if now - self.gcs_seen_s > self.failsafe.gcs_timeout_s:
            self.gcs_lost = True
            action = {0: "continue", 1: "hold", 2: "return"}.get(self.failsafe.gcs_loss_action, "?")
            self.say(codec.MAV_SEVERITY_WARNING, f"GCS link lost: {action}")

    def _check_position(self, now: float) -> None:
        """Position older than COMP_POS_TMO (FC time, or loop time if telemetry stopped) -> neutral."""
        if self._directive(position_fresh=True) is None:
            return
        timeout = self.failsafe.position_timeout_s
        age_fc = self.tracker.position_age_s()
        stale = (
            not self.gps_fix_ok
            or self.last_position_s is None
            or now - self.last_position_s > timeout
            or (age_fc is not None and age_fc > timeout)
        )
        if not stale:
            return
        if not self.position_lost:
            self.position_lost = True
            self.say(codec.MAV_SEVERITY_CRITICAL, "Position lost: outputs neutral")
        if now - self.last_output_s >= self.controller.period_s:
            self._drive(None, Directive.STOP)
            # guidance returns NEUTRAL for STOP; make sure of it whatever it returns
            self._send_demand(NEUTRAL_DEMAND)

    async def wait_stop(self) -> None:
        """End the TaskGroup when asked to stop."""
        await self.stop.wait()
        raise _Stop

    def shutdown_outputs(self) -> None:
        """On exit: neutral outputs if we were driving, RC override released."""
        if self.driving:
            self._send_demand(NEUTRAL_DEMAND)
            for frame in self.profile.release_frames():
                self.send_fc(frame)
            self.driving = False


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


async def run(
    config: CompanionConfig,
    *,
    ready: Callable[[Companion], None] | None = None,
    stop: asyncio.Event | None = None,
) -> None:
    """Run the service until SIGTERM/SIGINT (or ``stop`` is set).

    Parameters
    ----------
    config
        The typed configuration.
    ready
        Called once every link is open (``__main__`` prints ``nsb-companion: ready``).
    stop
        Set it to stop; by default SIGTERM and SIGINT set it.
    """
    loop = asyncio.get_running_loop()
    async with contextlib.AsyncExitStack() as stack:
        fc = await stack.enter_async_context(open_link(config.fc, _FC))
        gcs = [await stack.enter_async_context(open_link(ep, f"gcs{i}")) for i, ep in enumerate(config.gcs)]
        tlog = stack.enter_context(TlogWriter(config.tlog)) if config.tlog is not None else None
        app = Companion(config, fc, gcs, tlog)
        if stop is not None:
            app.stop = stop
        else:
            for sig in (signal.SIGTERM, signal.SIGINT):
                loop.add_signal_handler(sig, app.stop.set)
                stack.callback(loop.remove_signal_handler, sig)
        if ready is not None:
            ready(app)
        try:
            async with asyncio.TaskGroup() as tg:
                app._tg = tg
                tg.create_task(app.rx(fc), name="companion.fc_rx")
                for link in gcs:
                    tg.create_task(app.rx(link), name=f"companion.gcs_rx.{link.name}")
                tg.create_task(app.heartbeat(), name="companion.heartbeat")
                tg.create_task(app.mission_sync(), name="companion.mission_sync")
                tg.create_task(app.watchdog(), name="companion.watchdog")
                for i, bridge in enumerate(app.bridges):
                    tg.create_task(bridge.run(), name=f"companion.mqtt.{i}")
                tg.create_task(app.wait_stop(), name="companion.shutdown")
        except* _Stop:
            _log.info("stopping")
        finally:
            app._tg = None
            app.shutdown_outputs()
            if tlog is not None:
                tlog.flush()
