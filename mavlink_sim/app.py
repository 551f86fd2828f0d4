"""The ``nsb-sim`` command: a world, the boat, the autopilot, endpoints and the run loop.

``nsb-sim --world FILE [--plan FILE] [--speedup N | --lockstep] [--track FILE] [--listen EP]...
[--autopilot ardupilot|px4] [--seed N] [--param NAME=VALUE]... [--duration S] [--signing-key FILE]
[--allow-unsigned EP]... [--scripts DIR]`` (signing: :mod:`mavlink_sim.signing`; Lua scripts, run with
``--param SCR_ENABLE=1`` as ArduPilot runs its ``APM/scripts``: :mod:`mavlink_sim.scripting`)

``nsb-sim response ...`` is handed to :func:`mavlink_sim.response.main_response`.

Bad input exits with status 2 and ``"<file>: <key>: <reason>"`` on stderr; SIGTERM / SIGINT flush the
track and exit 0. Once every endpoint is open one line ``nsb-sim: ready <endpoint> ...`` is printed
(flushed) with the actual endpoints (port 0 is replaced by the bound port).

:class:`Simulation` is the run loop (usable in-process, e.g. by tests and the pytest plugin): it
advances the boat to each due telemetry time, ticks the autopilot, writes the truth track at 10 Hz and
routes messages through :class:`mavlink_sim.transport.Router`; the clock is real time x ``speedup`` or
lockstep (see :mod:`mavlink_sim.clock`).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import gc
import importlib.resources
import math
import signal
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from mavlink_sim.autopilot import Autopilot
from mavlink_sim.boat import Boat
from mavlink_sim.clock import HOLD_REPEAT_S, LockstepClock, ScaledClock
from mavlink_sim.codec import Message, Packer, mavlink
from mavlink_sim.missions import FENCE, MISSION, RALLY, PlanError
from mavlink_sim.plan import PlanFileError, read_plan
from mavlink_sim.sensors import Sensors
from mavlink_sim.signing import SimSigning, key_from_file, timestamp_of
from mavlink_sim.track import TrackWriter
from mavlink_sim.transport import Channel, EndpointError, Link, Router, open_link, parse_endpoint
from mavlink_sim.world import World, WorldError, load_world
from params._autopilot import AUTOPILOT_SPECS, PX4_SPECS
from params._sim import SIM_SPECS
from params.spec import ParamError
from params.values import ParamValues
from params.vessels import vessel

__all__ = ["DEFAULT_LISTEN", "SimConfig", "Simulation", "build_parser", "default_world_path", "main"]

DEFAULT_LISTEN = "udpin:127.0.0.1:14560"
_TRACK_PERIOD_S = 0.1
_MAX_SETTLE = 10
_EPS = 1e-6
_GC_GEN0_THRESHOLD = 20000
_ADVANCE_BUDGET_S = 0.2  # wall time one advance_to may spend building telemetry
_MISSION_ACK = int(mavlink.MAVLINK_MSG_ID_MISSION_ACK)


def default_world_path() -> str:
    """The installed Echo Park world file."""
    return str(importlib.resources.files("mavlink_sim") / "scenarios" / "echo_park" / "world.toml")


@dataclass(frozen=True, slots=True)
class SimConfig:
    """Everything the command line chooses."""

    world_path: str
    plan_path: str | None = None
    speedup: float = 1.0
    lockstep: bool = False
    track_path: str | None = None
    listen: tuple[str, ...] = (DEFAULT_LISTEN,)
    px4: bool = False
    seed: int | None = None
    params: tuple[tuple[str, float], ...] = ()
    duration_s: float | None = None
    signing_key_path: str | None = None
    allow_unsigned: tuple[str, ...] = ()
    scripts_dir: str | None = None


class Simulation:
    """One simulated boat behind its MAVLink endpoints.

    Parameters
    ----------
    config
        The run's choices. Raises :class:`WorldError`, :class:`PlanFileError`, :class:`PlanError`,
        :class:`ParamError` or :class:`EndpointError` (at :meth:`open`) on bad input.
    """

    def __init__(self, config: SimConfig) -> None:
        self.config = config
        self.world: World = load_world(config.world_path)
        specs = (PX4_SPECS if config.px4 else AUTOPILOT_SPECS) + SIM_SPECS
        overrides: dict[str, float] = {}
        for name, value in config.params:
            overrides[name] = value
        values = ParamValues(specs, overrides)
        seed = self.world.seed if config.seed is None else config.seed
        self.boat = Boat(self.world, vessel(self.world.vessel_profile), seed, physics_dt_s=float(values["SIM_PHYS_DT"]))
        self.sensors = Sensors(self.world.sensors, seed + 1, noise=self.world.sensor_noise)
        self.autopilot = Autopilot(
            self.world,
            self.boat,
            self.sensors,
            values,
            px4=config.px4,
            unix_start_s=time.time(),
            scripts=script_files(config.scripts_dir),
        )
        if config.plan_path is not None:
            plan = read_plan(config.plan_path, home_at_zero=not config.px4)
            for kind, items in ((MISSION, plan.mission), (FENCE, plan.fence), (RALLY, plan.rally)):
                try:
                    self.autopilot.missions.replace(kind, items)
                except PlanError as exc:
                    msg = f"{config.plan_path}: {exc}"
                    raise PlanError(msg) from None
        self.packer = Packer(self.autopilot.system_id, 1)
        self.autopilot.on_system_id = self._on_system_id
        self.signing = SimSigning()
        if config.signing_key_path is not None:
            self.signing.setup(key_from_file(config.signing_key_path), timestamp_of(time.time()))
        self.packer.signer = self.signing
        self.autopilot.on_setup_signing = self._on_setup_signing
        self.router = Router(self.packer, self._on_local, self.signing)
        self.router.on_removed = self._on_removed
        self.autopilot.telemetry.links = lambda: self.router.channels
        self.links: list[Link] = []
        self.track = TrackWriter(config.track_path) if config.track_path else None
        self._t = 0.0
        self._next_track_s = 0.0
        self._lockstep = (
            LockstepClock(float(values["SIM_FRAME_DT"]), float(values["SIM_LOCK_TMO"]), float(values["SIM_LOCK_IDLE"]))
            if config.lockstep
            else None
        )
        self._scaled = None if config.lockstep else ScaledClock(config.speedup)
        self._waiter: asyncio.Future[None] | None = None
        self._deadline = 0.0
        self._timer: asyncio.TimerHandle | None = None
        self.frames = 0
        self.streams_skipped = 0  # advance_to calls that dropped stream slots (behind the clock)
        # Lockstep, driven from the datagram callback (see _next_frame_now): set while a frame waits for
        # its answer, the loop, the stop event and the duration it needs; what ended the wait.
        self._direct: tuple[asyncio.AbstractEventLoop, asyncio.Event, float | None] | None = None
        self._answered = False
        self._settle_due = False
        self._finished = False
        self._holding = False  # the current lockstep frame is held (no peer driving): see _hold
        self._repeat_held = False  # repeat the held frame once the current datagram is handled
        self._peers: set[Channel] = set()  # channels a message came on (a new one gets the held frame at once)
        self.router.after_data = self._next_frame_now
        self.autopilot.defer_outputs = True  # outputs recomputed once per datagram: see _next_frame_now

    def _on_removed(self, channel: Channel) -> None:
        self._peers.discard(channel)
        self.autopilot.telemetry.forget_link(channel)

    def _on_system_id(self, system_id: int) -> None:
        self.packer.system_id = system_id

    def _on_setup_signing(self, secret_key: bytes, initial_timestamp: int) -> None:
        self.signing.setup(secret_key, initial_timestamp)

    async def open(self) -> list[str]:
        """Open every endpoint; returns their descriptions."""
        unsigned = {parse_endpoint(text) for text in self.config.allow_unsigned}
        for text in self.config.listen:
            spec = parse_endpoint(text)
            self.links.append(await open_link(spec, self.router, allow_unsigned=spec in unsigned))
        return [link.description for link in self.links]

    def close(self) -> None:
        """Close endpoints and the track (idempotent)."""
        for link in self.links:
            link.close()
        self.links.clear()
        if self.track is not None:
            self.track.close()

    @property
    def lockstep(self) -> LockstepClock | None:
        """The lockstep clock (its counters), or ``None`` when running on a scaled clock."""
        return self._lockstep

    @property
    def now_s(self) -> float:
        """Simulated time reached."""
        return self._t

    # --- the loop --------------------------------------------------------------------------------

    def _on_local(self, message: Message, channel: Channel) -> None:
        autopilot = self.autopilot
        if channel not in self._peers:
            self._peers.add(channel)
            self._repeat_held = True  # a new peer: the held frame at once, not at the next repeat
        elif message.get_msgId() == _MISSION_ACK:
            self._repeat_held = True  # a peer's download ended: a position report to use the plan with
        replies = autopilot.receive(message, self._t, time.monotonic(), channel)
        if replies:
            self.router.send(replies)
        waiter = self._waiter
        if waiter is None or waiter.done():
            return
        if autopilot.outputs.wired_refreshed():
            if self._direct is not None:
                self._answered = True  # the next frame starts once the whole datagram is handled
            else:
                waiter.set_result(None)
            self.router.hold_flush = True  # replies leave with the next frame's telemetry
        elif self._holding:
            state = autopilot.companion_state()
            if state is not None and state != autopilot.companion_announced():
                # Armed in a companion mode while held: say so now (the companion learns it from the
                # heartbeat) and release the frame; the next one waits for the companion's answer.
                self.router.send([autopilot.announce(self._t)])
                waiter.set_result(None)

    def _next_frame_now(self) -> None:
        """After a datagram that answered the frame: end it and run the next one here, in the callback.

        The same steps, in the same order, as the loop in :meth:`_run_lockstep` after its wait ends with
        a full refresh; only the hand-back to the coroutine (a future, a task step and an extra turn of the
        event loop per frame) is skipped. A settle, a stop or the end of the duration still hand back.
        """
        self.autopilot.settle_outputs()
        if self._repeat_held:
            self._repeat_held = False
            waiter = self._waiter
            if self._holding and waiter is not None and not waiter.done():  # not once this datagram released it
                self._repeat_held_frame()
        if not self._answered:
            return
        self._answered = False
        direct = self._direct
        waiter = self._waiter
        clock = self._lockstep
        if direct is None or waiter is None or waiter.done() or clock is None:
            return
        loop, stop, duration = direct
        if stop.is_set():
            _resolve(waiter)
            return
        if clock.end_frame(True):
            self._settle_due = True
            _resolve(waiter)
            return
        clock.advance()
        self.frames += 1
        try:
            if self._start_frame(clock, duration):
                self._finished = True
                _resolve(waiter)
                return
        except Exception as exc:  # raised in the run loop's task by its await, as before
            waiter.set_exception(exc)
            return
        wait_s = clock.wait_s(self.autopilot.companion_announced())
        # never None here: a frame that ended on a full refresh expects the next answer (a peer drives)
        self._arm(loop, clock.timeout_s if wait_s is None else wait_s)

    def _repeat_held_frame(self) -> None:
        """The held frame's telemetry once more, now (:meth:`Autopilot.hold`: no reading drawn, time held).

        A held frame is repeated every :data:`~mavlink_sim.clock.HOLD_REPEAT_S` of wall time (:meth:`_hold`);
        two events do not wait for that: a peer heard for the first time (a companion that just started
        needs the autopilot's heartbeat, and its ground station with it) and a MISSION_ACK from a peer (it
        has downloaded the plan and needs a position report to start its control clock on it). A real
        autopilot streams all the time; the repeat only stands in for that while lockstep time is held.
        """
        out = self.autopilot.hold(self._t, time.monotonic(), True)
        if out:
            self.router.send(out)
            self.router.flush()

    def _start_frame(self, clock: LockstepClock, duration: float | None) -> bool:
        """Advance to the current frame and send its telemetry; ``True`` once ``duration`` is reached."""
        t = clock.now_s()
        self.advance_to(t)
        self.autopilot.outputs.clear_refreshed()
        router = self.router
        router.hold_flush = False
        router.flush()
        return duration is not None and t >= duration - _EPS

    def advance_to(self, t_s: float) -> None:
        """Advance physics and autopilot to simulated time ``t_s``, queueing every message due on the way."""
        autopilot = self.autopilot
        boat = self.boat
        send = self.router.send
        wall = time.monotonic()
        autopilot.settle_outputs()
        if self.signing.active:
            self.signing.follow_clock(time.time())  # as the vehicle's GPS time moves its timestamp on
        behind = False
        while True:
            due = autopilot.next_due_s()
            if due > t_s + _EPS:
                break
            due = max(due, self._t)
            if due > self._t:
                boat.advance(due - self._t)
                self._t = due
            send(autopilot.tick(self._t, wall))
            if time.monotonic() - wall > _ADVANCE_BUDGET_S:
                # Behind the clock (streams asked for more than this machine can build): drop the stream
                # slots up to t_s instead of spiralling, and return to the event loop (and a SIGTERM) at
                # once, after one tick at t_s for the checks still due (each once, then due after t_s:
                # an overdue check must neither be dropped nor starve the streams of the next frame).
                autopilot.telemetry.skip_to(t_s)
                self.streams_skipped += 1
                behind = True
                break
        if t_s > self._t:
            boat.advance(t_s - self._t)
            self._t = t_s
        if behind:
            send(autopilot.tick(self._t, wall))
        if self.track is not None and self._t + _EPS >= self._next_track_s:
            truth = boat.truth
            lat, lon = autopilot.frame.to_geodetic(truth.north_m, truth.east_m)
            self.track.write(truth, lat, lon)
            self._next_track_s += _TRACK_PERIOD_S
            if self._next_track_s <= self._t:
                self._next_track_s = self._t + _TRACK_PERIOD_S

    async def run(self, stop: asyncio.Event) -> None:
        """Run until ``stop`` is set (or the configured duration is reached)."""
        duration = self.config.duration_s
        if self._lockstep is not None:
            await self._run_lockstep(stop, self._lockstep, duration)
        else:
            assert self._scaled is not None
            await self._run_scaled(stop, self._scaled, duration)
        if self.track is not None:
            self.track.flush()

    async def _end_run(self, stop_task: asyncio.Task[object]) -> None:
        """What both run loops do on the way out: no timer left armed, the stop watcher cancelled."""
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None
        stop_task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await stop_task

    async def _run_scaled(self, stop: asyncio.Event, clock: ScaledClock, duration: float | None) -> None:
        clock.start()
        stop_task = asyncio.get_running_loop().create_task(stop.wait(), name="nsb-sim.stop")
        try:
            while not stop.is_set():
                now = clock.now_s()
                if duration is not None and now >= duration:
                    self.advance_to(duration)
                    self.router.flush()
                    return
                self.advance_to(now)
                self.router.flush()
                self.frames += 1
                nxt = min(self.autopilot.next_due_s(), self._next_track_s if self.track else float("inf"))
                delay = min(0.05, max(0.0, clock.wall_delay_s(nxt)))
                await asyncio.wait((stop_task,), timeout=delay)
        finally:
            await self._end_run(stop_task)

    async def _run_lockstep(self, stop: asyncio.Event, clock: LockstepClock, duration: float | None) -> None:
        loop = asyncio.get_running_loop()
        outputs = self.autopilot.outputs
        autopilot = self.autopilot
        router = self.router

        def wake(_task: object) -> None:  # a stop ends the current wait at once
            if self._waiter is not None:
                _resolve(self._waiter)

        stop_task = loop.create_task(stop.wait(), name="nsb-sim.stop")
        stop_task.add_done_callback(wake)
        self._finished = False
        try:
            while not stop.is_set():
                if self._start_frame(clock, duration):
                    return
                self._settle_due = False
                self._direct = (loop, stop, duration)  # answered frames now run from the callback
                try:
                    wait_s = clock.wait_s(autopilot.companion_announced())
                    if wait_s is None:
                        await self._hold(loop, clock)
                    else:
                        await self._wait(loop, wait_s)
                finally:
                    self._direct = None
                    self._answered = False
                if stop.is_set() or self._finished:
                    break
                if self._settle_due or clock.end_frame(outputs.wired_refreshed()):
                    await self._settle(clock, stop)
                clock.advance()
                self.frames += 1
        finally:
            await self._end_run(stop_task)
            router.hold_flush = False
            router.flush()

    async def _wait(self, loop: asyncio.AbstractEventLoop, wait_s: float) -> None:
        """Wait until every wired output is refreshed (``_on_local`` resolves the waiter) or ``wait_s``.

        One timer serves every frame: it is re-armed only when it fires before the current deadline (or
        when a deadline is earlier than it), not created and cancelled hundreds of times a second.
        """
        waiter: asyncio.Future[None] = loop.create_future()
        self._waiter = waiter
        self._arm(loop, wait_s)
        try:
            await waiter
        finally:
            self._waiter = None

    async def _hold(self, loop: asyncio.AbstractEventLoop, clock: LockstepClock) -> None:
        """Hold the frame (no peer drives): simulated time stays, the link stays alive, until released.

        Released by a full refresh or a driving state (``_on_local``) or a stop. Meanwhile, every
        ``idle_timeout_s`` (SIM_LOCK_IDLE) of wall time, the autopilot serves its protocol time-outs and
        queued texts, and every :data:`~mavlink_sim.clock.HOLD_REPEAT_S` it repeats the frame's telemetry
        (:meth:`Autopilot.hold`): a ground station sees a live vehicle while it uploads and arms.
        """
        waiter: asyncio.Future[None] = loop.create_future()
        self._waiter = waiter
        self._holding = True
        self._deadline = math.inf  # the shared frame timer must not end a held frame
        autopilot = self.autopilot
        router = self.router
        next_repeat = loop.time() + HOLD_REPEAT_S
        try:
            while True:
                done, _ = await asyncio.wait((waiter,), timeout=clock.idle_timeout_s)
                if done:
                    break
                now = loop.time()
                repeat = now >= next_repeat
                if repeat:
                    next_repeat = now + HOLD_REPEAT_S
                out = autopilot.hold(self._t, time.monotonic(), repeat)
                if out:
                    router.send(out)
                    router.flush()
            waiter.result()
        finally:
            self._holding = False
            self._waiter = None

    def _arm(self, loop: asyncio.AbstractEventLoop, wait_s: float) -> None:
        """Set the deadline of the current wait to ``wait_s`` from now (re-arming the timer only if needed)."""
        deadline = loop.time() + wait_s
        self._deadline = deadline
        if self._timer is None or self._timer.when() > deadline:
            if self._timer is not None:
                self._timer.cancel()
            self._timer = loop.call_at(deadline, self._on_timer, loop)

    def _on_timer(self, loop: asyncio.AbstractEventLoop) -> None:
        self._timer = None
        if loop.time() >= self._deadline:
            if self._waiter is not None:
                _resolve(self._waiter)
        elif math.isfinite(self._deadline):  # not while a frame is held
            self._timer = loop.call_at(self._deadline, self._on_timer, loop)

    async def _settle(self, clock: LockstepClock, stop: asyncio.Event) -> None:
        """After a peer started driving unexpectedly: take further answers until it is quiet (see clock)."""
        loop = asyncio.get_running_loop()
        outputs = self.autopilot.outputs
        for _ in range(_MAX_SETTLE):
            outputs.clear_refreshed()
            await self._wait(loop, clock.settle_s)
            if stop.is_set() or not outputs.wired_refreshed():
                return
            clock.settled_answers += 1


def _resolve(future: asyncio.Future[None]) -> None:
    if not future.done():
        future.set_result(None)


# --- command line ---------------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    """The ``nsb-sim`` argument parser."""
    parser = argparse.ArgumentParser(
        prog="nsb-sim",
        description=(
            "A vessel simulator that speaks MAVLink like the boat's flight controller (ArduPilot Rover boat by "
            "default). 'nsb-sim response --help' for open-loop experiments without MAVLink."
        ),
    )
    parser.add_argument("--world", default=None, help="world.toml (default: the installed Echo Park world)")
    parser.add_argument("--plan", default=None, help="QGroundControl .plan to preload as mission, fence and rally")
    clock = parser.add_mutually_exclusive_group()
    clock.add_argument("--speedup", type=float, default=1.0, help="simulated seconds per wall second (default 1)")
    clock.add_argument(
        "--lockstep",
        action="store_true",
        help=(
            "advance one frame (SIM_FRAME_DT) only once every wired output has been refreshed by a peer (or, while "
            "a peer drives, SIM_LOCK_TMO passed without its answer); while nobody drives simulated time stands "
            "still (the telemetry is repeated) until the boat is armed in a companion mode"
        ),
    )
    parser.add_argument("--track", default=None, help="write the truth track CSV (10 Hz) to this file")
    parser.add_argument(
        "--listen",
        action="append",
        default=None,
        metavar="EP",
        help=f"endpoint, repeatable: udpin:H:P, udpout:H:P, tcpin:H:P, tcp:H:P, DEVICE:BAUD (default {DEFAULT_LISTEN})",
    )
    parser.add_argument(
        "--autopilot",
        choices=("ardupilot", "px4"),
        default="ardupilot",
        help="identity and conventions (default ardupilot)",
    )
    parser.add_argument("--seed", type=int, default=None, help="random seed (default: the world's)")
    parser.add_argument(
        "--param", action="append", default=[], metavar="NAME=VALUE", help="set a parameter at start, repeatable"
    )
    parser.add_argument("--duration", type=float, default=None, help="stop after this many simulated seconds")
    parser.add_argument(
        "--signing-key",
        default=None,
        metavar="FILE",
        help=(
            "MAVLink 2 signing from the start: FILE holds a passphrase whose SHA-256 is the key (MAVProxy's "
            "convention); unsigned frames are then refused (RADIO_STATUS/RADIO excepted). SETUP_SIGNING also "
            "sets or clears it at run time"
        ),
    )
    parser.add_argument(
        "--allow-unsigned",
        action="append",
        default=[],
        metavar="EP",
        help="a --listen endpoint that accepts unsigned frames while signing is on (e.g. for MAVSDK), repeatable",
    )
    parser.add_argument(
        "--scripts",
        default=None,
        metavar="DIR",
        help=(
            "the flight controller's Lua scripts folder (APM/scripts): with --param SCR_ENABLE=1 every *.lua in it "
            "runs as ArduPilot runs it (ArduPilot flavour only; e.g. the companion's FC-side watchdog)"
        ),
    )
    return parser


def script_files(directory: str | None) -> tuple[Path, ...]:
    """The scripts of a scripts folder: every ``*.lua`` not starting with a dot (``load_all_scripts_in_dir``).

    Raises :class:`ParamError` when the folder cannot be read.
    """
    if directory is None:
        return ()
    folder = Path(directory)
    if not folder.is_dir():
        msg = f"--scripts: {directory}: not a folder"
        raise ParamError(msg)
    return tuple(sorted(p for p in folder.iterdir() if p.suffix == ".lua" and not p.name.startswith(".")))


def _parse_param(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    if not sep or not name.strip():
        msg = f"--param: {text!r}: expected NAME=VALUE"
        raise ParamError(msg)
    try:
        return name.strip().upper(), float(value)
    except ValueError:
        msg = f"--param: {name.strip()}: {value!r} is not a number"
        raise ParamError(msg) from None


def config_from_args(args: argparse.Namespace) -> SimConfig:
    """Turn parsed arguments into a :class:`SimConfig`; :class:`ParamError` on a bad ``--param``."""
    if not args.speedup > 0.0:
        msg = f"--speedup: {args.speedup!r} must be > 0"
        raise ParamError(msg)
    listen = tuple(args.listen) if args.listen else (DEFAULT_LISTEN,)
    specs = {parse_endpoint(text) for text in listen}
    for text in args.allow_unsigned:
        if parse_endpoint(text) not in specs:
            msg = f"--allow-unsigned: {text!r} is not one of the --listen endpoints"
            raise EndpointError(msg)
    if args.signing_key is not None:
        key_from_file(args.signing_key)  # unreadable or empty: exit 2 before anything opens
    return SimConfig(
        world_path=args.world or default_world_path(),
        plan_path=args.plan,
        speedup=args.speedup,
        lockstep=args.lockstep,
        track_path=args.track,
        listen=listen,
        px4=args.autopilot == "px4",
        seed=args.seed,
        params=tuple(_parse_param(p) for p in args.param),
        duration_s=args.duration,
        signing_key_path=args.signing_key,
        allow_unsigned=tuple(args.allow_unsigned),
        scripts_dir=args.scripts,
    )


def _settle_gc() -> None:
    """Move everything built at start-up out of the collector's sight and collect young objects less often.

    Each frame allocates many short-lived containers (messages, tuples); with the default gen-0 threshold
    (700) the collector ran every few frames and re-scanned start-up objects (modules, pymavlink's classes,
    the world) on each older-generation pass. Frozen objects are never scanned again; cycles are still
    collected.
    """
    gc.collect()
    gc.freeze()
    gc.set_threshold(_GC_GEN0_THRESHOLD, 20, 20)


async def _serve(sim: Simulation) -> int:
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGTERM, signal.SIGINT):
        with contextlib.suppress(NotImplementedError, RuntimeError):
            loop.add_signal_handler(sig, stop.set)
    try:
        endpoints = await sim.open()
    except EndpointError as exc:
        print(f"nsb-sim: --listen: {exc}", file=sys.stderr)
        return 2
    _settle_gc()
    print("nsb-sim: ready " + " ".join(endpoints), flush=True)
    try:
        await sim.run(stop)
    finally:
        sim.close()
    clock = sim.lockstep
    if clock is not None:
        print(
            f"nsb-sim: lockstep {clock.frames} frames, {clock.timed_out_frames} advanced on a time-out, "
            f"{clock.missed_frames} of them while a peer was driving, {clock.settled_answers} late answers settled, "
            f"{clock.held_frames} held until armed in a companion mode, "
            f"{sim.streams_skipped} behind the clock (stream slots dropped)",
            file=sys.stderr,
            flush=True,
        )
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``nsb-sim``; returns the exit status."""
    args_list = list(sys.argv[1:] if argv is None else argv)
    if args_list and args_list[0] == "response":
        from mavlink_sim.response import main_response  # noqa: PLC0415 - only for this sub-command

        return main_response(args_list[1:])
    parser = build_parser()
    args = parser.parse_args(args_list)
    try:
        config = config_from_args(args)
        if config.plan_path is not None and not Path(config.plan_path).exists():
            msg = f"{config.plan_path}: file: not found"
            raise PlanFileError(msg)
        sim = Simulation(config)
    except (WorldError, PlanFileError, PlanError, ParamError, EndpointError, OSError, ValueError) as exc:
        print(f"nsb-sim: {exc}", file=sys.stderr)
        return 2
    try:
        return asyncio.run(_serve(sim))
    except KeyboardInterrupt:
        sim.close()
        return 0
