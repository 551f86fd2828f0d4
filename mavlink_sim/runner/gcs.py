"""The ground station of a run: MAVSDK (a MAVLink client this project did not write), as QGroundControl.

It listens where a ground station listens (``udpin://127.0.0.1:PORT``, the companion's ``--gcs udpout``),
waits for the autopilot's heartbeat (routed through the companion), imports the QGroundControl plan with
MAVSDK's own importer, uploads geofence, rally points and then the mission, waits until the companion has
the whole plan (its ``Mission: N targets, M zones``), starts the mission (MAVSDK sends ``DO_SET_MODE(AUTO)``
then ``MAV_CMD_MISSION_START``) and arms last. In lockstep the simulator holds its time until it is armed in
AUTO (:mod:`mavlink_sim.clock`), so in that order every step of the operator lands at the same simulated
time, with the companion's plan complete: the same world, plan and seed fly the same mission, bit for bit.
(Arming first would release the time at ``DO_SET_MODE(AUTO)``, before ``MISSION_START`` is through:
not repeatable.) It arms with a plain ``MAV_CMD_COMPONENT_ARM_DISARM`` through MAVSDK's MavlinkDirect, as
QGroundControl sends it, not with MAVSDK's ``arm()``: that one switches an ArduPilot it already sees in AUTO
to HOLD before it arms (``ActionImpl::arm_async``, ``need_hold_before_arm_apm``), so whenever the AUTO
heartbeat had reached MAVSDK first (seen at load 10) the run sat armed in HOLD until its wall-clock time-out.
Before arming it waits only for the companion's plan and for one position report the companion has
handled with it (at most one repeat of the held frame, :meth:`GroundStation.wait_plan_synced`). An earlier
version also waited ~1.8 s for the companion's STATUSTEXT pacing bucket to refill; the companion paces its
texts on the flight controller's clock now, which stands still while the frame is held, so that wait
bought nothing but the position report it happened to let through.

It turns what it hears (STATUSTEXT from any component, chunked ones joined, MISSION_ITEM_REACHED from the
companion) into :class:`~mavlink_sim.runner.events.RunEvent`, and follows the autopilot's SYSTEM_TIME for the
current simulated time (:attr:`GroundStation.sim_time_s`). MAVSDK's own log lines go to the Python logger
``mavlink_sim.runner.gcs.mavsdk``, not the console.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import re
from collections.abc import AsyncGenerator
from pathlib import Path
from types import TracebackType

from mavsdk import LogLevel, log_subscribe
from mavsdk.asyncio import Autopilot, ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.mavlink_direct import MavlinkDirectAsync
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
from mavsdk.plugins.mavlink_direct import MavlinkMessage

from mavlink_sim.runner.events import EventKind, RunEvent, StatusTextAssembler, parse_statustext

__all__ = ["GroundStation", "GroundStationError"]

_log = logging.getLogger(__name__)
_mavsdk_log = logging.getLogger(__name__ + ".mavsdk")
COMPANION_COMPID = 191
AUTOPILOT_TYPE_WAIT_S = 3.0
"""How long to wait for MAVSDK to settle on ARDUPILOT or PX4 (autopilot heartbeats come at 1 Hz)."""
AUTOPILOT_COMPID = 1
_PLAN_SYNCED = re.compile(r"^Mission: ([1-9]\d*) targets")
_LEVELS = {LogLevel.DEBUG: logging.DEBUG, LogLevel.INFO: logging.INFO, LogLevel.WARN: logging.WARNING}


class GroundStationError(RuntimeError):
    """A ground-station step failed (no vehicle, upload refused, arming refused, ...)."""


def _route_mavsdk_log(level: LogLevel, message: str, file: str | None, line: int) -> bool:
    _mavsdk_log.log(_LEVELS.get(level, logging.ERROR), "%s", message)
    return True  # suppress MAVSDK's own console output (it would break the progress bar)


class GroundStation:
    """MAVSDK as the operator's ground station; an async context manager.

    Parameters
    ----------
    url
        MAVSDK connection URL, e.g. ``udpin://127.0.0.1:14550``.
    """

    def __init__(self, url: str) -> None:
        self.url = url
        self._mavsdk: Mavsdk | None = None
        self._system: object | None = None
        self._mission: MissionRawAsync | None = None
        self._action: ActionAsync | None = None
        self._direct: MavlinkDirectAsync | None = None
        self._autopilot_system = 1  # the autopilot's system id, from its messages (ArduPilot's SYSID_THISMAV)
        self._events: asyncio.Queue[RunEvent] = asyncio.Queue()
        self.autopilot = Autopilot.UNKNOWN
        self._listeners: list[asyncio.Task[None]] = []
        self._texts = StatusTextAssembler()
        self._plan_synced = asyncio.Event()
        self.sim_time_s: float | None = None
        """The autopilot's time (SYSTEM_TIME ``time_boot_ms``, s): simulated time now, ``None`` before any."""

    async def __aenter__(self) -> GroundStation:
        log_subscribe(_route_mavsdk_log)
        self._mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        await self._mavsdk.add_any_connection(self.url)
        return self

    async def __aexit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        for task in self._listeners:
            task.cancel()
        for task in self._listeners:
            with contextlib.suppress(asyncio.CancelledError):
                await task
        self._listeners.clear()
        for plugin in (self._direct, self._action, self._mission):
            if plugin is not None:
                plugin.destroy()
        self._direct = self._action = self._mission = None
        if self._mavsdk is not None:
            self._mavsdk.destroy()
            self._mavsdk = None

    async def connect(self, timeout_s: float) -> None:
        """Wait for the autopilot (its heartbeat through the companion) and start listening for events."""
        assert self._mavsdk is not None
        system = await self._mavsdk.first_autopilot(timeout_s=timeout_s)
        if system is None:
            raise GroundStationError(f"{self.url}: no autopilot heartbeat within {timeout_s:.0f} s")
        self._system = system
        # MAVSDK's plan import prepends home only once it knows the system is ArduPilot. Through the
        # companion, MAVSDK first reports GENERIC (it has seen the companion's heartbeat, autopilot INVALID)
        # and switches to ARDUPILOT at the autopilot's next heartbeat (1 Hz): wait for a definite answer.
        loop = asyncio.get_running_loop()
        deadline = loop.time() + min(timeout_s, AUTOPILOT_TYPE_WAIT_S)
        kind = await system.autopilot_type()
        while kind not in (Autopilot.ARDUPILOT, Autopilot.PX4) and loop.time() < deadline:
            await asyncio.sleep(0.05)
            kind = await system.autopilot_type()
        self.autopilot = kind
        _log.info("autopilot found: %s", kind.name)
        self._mission = MissionRawAsync(system)
        self._action = ActionAsync(system)
        self._direct = MavlinkDirectAsync(system)
        for name in ("STATUSTEXT", "MISSION_ITEM_REACHED", "SYSTEM_TIME"):
            self._listeners.append(asyncio.create_task(self._listen(name), name=f"runner.gcs.{name}"))

    async def _listen(self, message_name: str) -> None:
        assert self._direct is not None
        async for message in self._direct.subscribe_message(message_name):
            try:
                fields = json.loads(message.fields_json)
            except json.JSONDecodeError:
                _log.warning("%s: unreadable fields %r", message_name, message.fields_json)
                continue
            if message_name == "SYSTEM_TIME":
                if message.component_id == AUTOPILOT_COMPID:
                    self.sim_time_s = int(fields.get("time_boot_ms", 0)) / 1000.0
                    self._autopilot_system = message.system_id
            elif message_name == "STATUSTEXT":
                self._on_statustext(message.system_id, message.component_id, fields)
            elif message.component_id == COMPANION_COMPID:
                self._events.put_nowait(RunEvent(EventKind.ITEM_REACHED, "", int(fields.get("seq", -1))))

    def _on_statustext(self, system_id: int, component_id: int, fields: dict[str, object]) -> None:
        chunk_id, chunk_seq = fields.get("id", 0), fields.get("chunk_seq", 0)
        text = self._texts.feed(
            (system_id, component_id),
            str(fields.get("text", "")),
            chunk_id if isinstance(chunk_id, int) else 0,
            chunk_seq if isinstance(chunk_seq, int) else 0,
        )
        if text is None:
            return  # a chunk of a longer text: it is complete with its last chunk
        event = parse_statustext(text, self.sim_time_s)
        _log.info("STATUSTEXT %d/%d: %s", system_id, component_id, event.text)
        if component_id == COMPANION_COMPID and _PLAN_SYNCED.match(event.text):
            self._plan_synced.set()
        self._events.put_nowait(event)

    async def events(self) -> AsyncGenerator[RunEvent, None]:
        """Events in arrival order, forever."""
        while True:
            yield await self._events.get()

    def pending_events(self) -> list[RunEvent]:
        """Events that arrived and were not taken yet (non-blocking)."""
        out = []
        while not self._events.empty():
            out.append(self._events.get_nowait())
        return out

    async def upload_plan(
        self, plan_path: str | Path, expected_mission_items: int | None = None
    ) -> tuple[int, int, int]:
        """Import the plan with MAVSDK and upload mission, geofence and rally points.

        ``expected_mission_items`` (home included) guards against an import that did not prepend home for
        an ArduPilot vehicle, which would shift every sequence number by one.

        Returns
        -------
        (mission items, geofence items, rally points) uploaded.
        """
        assert self._mission is not None
        try:
            data = await self._mission.import_qgroundcontrol_mission(str(plan_path))
        except Exception as exc:
            raise GroundStationError(f"{plan_path}: MAVSDK could not import the plan: {exc}") from exc
        if expected_mission_items is not None and len(data.mission_items) != expected_mission_items:
            raise GroundStationError(
                f"{plan_path}: MAVSDK imported {len(data.mission_items)} mission items, expected "
                f"{expected_mission_items} (home + plan items) for a {self.autopilot.name} vehicle"
            )
        # The mission last: the companion re-reads the whole plan after each upload, so the first plan it
        # reports with targets (see wait_plan_synced) already has the fence and rally points.
        steps = (
            ("geofence", self._mission.upload_geofence, data.geofence_items),
            ("rally points", self._mission.upload_rally_points, data.rally_items),
            ("mission", self._mission.upload_mission, data.mission_items),
        )
        for what, upload, items in steps:
            if not items:
                continue
            if what == "mission":
                self._plan_synced.clear()
            try:
                await upload(items)
            except Exception as exc:
                raise GroundStationError(f"{plan_path}: {what} upload failed: {exc}") from exc
            _log.info("uploaded %d %s items", len(items), what)
        return len(data.mission_items), len(data.geofence_items), len(data.rally_items)

    async def wait_plan_synced(self, timeout_s: float) -> bool:
        """Wait until the companion has the uploaded plan and has handled a position with it; ``False`` on time-out.

        The plan: the companion reports it (``Mission: N targets``, N > 0). Starting before that would let
        the companion drive its first frames on an older plan (one without its fence, say), and how many
        depends on how fast its download went: not repeatable.

        The position report: the companion's control clock takes the held frame's time as its first control
        period at the first position report it handles with a mission origin (the held frame's telemetry is
        repeated every :data:`~mavlink_sim.clock.HOLD_REPEAT_S` of wall time); if that report came only after
        arming, the first control step would be a frame earlier. Waiting for one position report forwarded
        after the plan text (at most one repeat) makes that the same in every run.
        """
        assert self._direct is not None
        try:
            async with asyncio.timeout(timeout_s):
                await self._plan_synced.wait()
                positions = self._direct.subscribe_message("GLOBAL_POSITION_INT")  # subscribed from here on
                try:
                    async for message in positions:
                        if message.component_id == AUTOPILOT_COMPID:
                            break
                finally:
                    await positions.aclose()
        except TimeoutError:
            _log.warning("the companion reported no plan within %.0f s; starting anyway", timeout_s)
            return False
        return True

    async def hold(self) -> None:
        """The operator's HOLD (the companion hands the outputs back; a Rover in HOLD stops its motors)."""
        assert self._action is not None
        await self._action.hold()

    async def start_mission(self) -> None:
        """The operator's Start Mission alone (the vehicle already armed), e.g. to fly a completed mission again."""
        assert self._mission is not None
        await self._mission.start_mission()

    async def _arm(self) -> None:
        """MAV_CMD_COMPONENT_ARM_DISARM(1) to the autopilot and its final COMMAND_ACK (no mode change first)."""
        assert self._direct is not None
        params = {f"param{i}": 0.0 for i in range(1, 8)} | {"param1": 1.0}
        fields = {"target_system": self._autopilot_system, "target_component": AUTOPILOT_COMPID, "command": 400}
        command = MavlinkMessage(
            message_name="COMMAND_LONG",
            target_system_id=self._autopilot_system,
            target_component_id=AUTOPILOT_COMPID,
            fields_json=json.dumps(fields | {"confirmation": 0} | params),
        )
        ack = await self._direct.send_command(command)
        try:
            result = json.loads(ack.fields_json).get("result")
        except (json.JSONDecodeError, TypeError, AttributeError) as exc:
            msg = f"arm: no final COMMAND_ACK ({exc})"
            raise GroundStationError(msg) from exc
        if result != 0:
            msg = f"arm refused: MAV_RESULT {result}"
            raise GroundStationError(msg)

    async def start_and_arm(self, attempts: int = 10, retry_s: float = 1.0) -> None:
        """Start the mission (AUTO), then arm: arming is the operator's last step (see the module docstring).

        Each step is retried a few times (a fresh vehicle may still be getting ready, e.g. its GPS fix).
        """
        assert self._action is not None
        assert self._mission is not None
        for what, call in (("start_mission", self._mission.start_mission), ("arm", self._arm)):
            for attempt in range(1, attempts + 1):
                try:
                    await call()
                    break
                except Exception as exc:
                    if attempt == attempts:
                        raise GroundStationError(f"{what} refused {attempts} times: {exc}") from exc
                    _log.info("%s failed (%s), retrying", what, exc)
                    await asyncio.sleep(retry_s)
