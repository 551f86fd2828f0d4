"""Fly one scenario end to end through the real MAVLink stack.

Order of events (every message crosses a real loopback socket):

1. pick free loopback UDP ports P1 (simulator) and P2 (ground station);
2. start, at the same time, ``python -m mavlink_sim --world W --lockstep --track T --listen
   udpin:127.0.0.1:P1 [--seed N]`` and ``python -m companion --fc udpout:127.0.0.1:P1 --gcs
   udpout:127.0.0.1:P2 --tlog L --state-dir <tmp>`` (the companion's defaults otherwise, as on a boat), and
   MAVSDK listening on ``udpin://127.0.0.1:P2``, where QGroundControl would listen; wait for
   ``nsb-sim: ready`` and ``nsb-companion: ready``;
3. MAVSDK waits for the autopilot's heartbeat through the companion, imports and uploads the plan
   (geofence, rally points, mission), waits for the companion to report the plan (and to handle a position
   report with it), starts the mission and arms (in lockstep the simulator's time stands still until then:
   :mod:`mavlink_sim.runner.gcs`);
4. follow the STATUSTEXTs and MISSION_ITEM_REACHED, the autopilot's SYSTEM_TIME for simulated time, and
   the truth track's tail for contacts; stop on ``Restore reached``, a contact, the simulated time-out,
   the wall-clock time-out, or a child that exits;
5. SIGTERM the companion (neutral outputs, flushed tlog) and the simulator (flushed track), SIGKILL after
   a grace period;
6. cut the truth track at the simulated time of the event that ended the run (``Restore reached``, the
   first contact, the time-out): what the simulator ran on while the runner was stopping the processes is
   wall-clock timing, not the mission; compute the report from the track, the world and the events (with
   flight-controller times from the companion's tlog), write it, draw the figures.

Times in the report are simulated: the tlog's events carry the flight controller's ``time_boot_ms``, which
the simulator counts from its own start, the same clock as the track's ``t_s``. In lockstep the same world,
plan and seed give the same track and report (bar the wall-clock figures: ``wall_time_s``,
``realtime_factor``, ``realtime_factor_overall``).
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import json
import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mavlink_sim.runner.config import Launch, RunConfig
from mavlink_sim.runner.events import EventKind, RunEvent, reached_order, with_time
from mavlink_sim.runner.figures import FigureJob, FigureWorker
from mavlink_sim.runner.gcs import GroundStation, GroundStationError
from mavlink_sim.runner.plots import FIGURES, FIRST_WINDOW_S, PathData
from mavlink_sim.runner.processes import ChildProcess, ProcessFailedError
from mavlink_sim.runner.progress import ProgressBar
from mavlink_sim.runner.report import ExitReason, JudgeInputs, RunFacts, build_report
from mavlink_sim.runner.scenario import Scenario
from mavlink_sim.runner.timeline import mark
from mavlink_sim.runner.tlog_read import FlightLog, TlogError, TlogReader
from mavlink_sim.runner.track import Track, TrackError, TrackTail, load_track, trim_track_file
from mavlink_sim.world import clearance_m, hull_gap
from params.vessels import VESSELS

__all__ = ["RunConfig", "RunOutcome", "end_time", "fly", "judge_inputs", "run_scenario"]

_log = logging.getLogger(__name__)


@dataclass
class RunOutcome:
    """What the live part of a run found out (the report is computed from this afterwards)."""

    stop_reason: str = ExitReason.ERROR
    detail: str = ""
    events: list[RunEvent] = field(default_factory=list)
    mission_start_s: float | None = None
    sim_start_wall: float | None = None
    mission_start_wall: float | None = None
    stop_wall: float | None = None
    wall_time_s: float = 0.0
    uploaded: tuple[int, int, int] = (0, 0, 0)


class _Follower:
    """Decides when to stop, from the events and the track's tail; draws the progress bar."""

    def __init__(
        self,
        config: RunConfig,
        targets_total: int,
        progress: ProgressBar,
        outcome: RunOutcome,
        sim_clock: Callable[[], float | None] = lambda: None,
        *,
        during: _During | None = None,
    ) -> None:
        self.config = config
        self.sim_clock = sim_clock
        self.during = during
        self.total = targets_total
        self.progress = progress
        self.outcome = outcome
        self.tail = TrackTail(config.track_path)
        self.reached: set[int] = set()
        self.wall_start = time.monotonic()
        self.first_sim: tuple[float, float] | None = None  # (wall, sim) when the track first had a time

    def sim_time_s(self) -> float | None:
        """Simulated time now: the autopilot's SYSTEM_TIME, else the track's tail (written in blocks: behind)."""
        live = self.sim_clock()
        return live if live is not None else self.tail.time_s

    def speedup(self) -> float | None:
        now_sim = self.sim_time_s()
        if self.first_sim is None or now_sim is None:
            return None
        wall = time.monotonic() - self.first_sim[0]
        return (now_sim - self.first_sim[1]) / wall if wall > 0.5 else None

    def on_event(self, event: RunEvent) -> str | None:
        """Record one event; returns a stop reason when it ends the run."""
        event = with_time(event, self.sim_time_s())
        self.outcome.events.append(event)
        if event.kind in (EventKind.REACHED, EventKind.ITEM_REACHED) and event.seq is not None:
            self.reached.add(event.seq)
        if event.kind in (EventKind.REACHED, EventKind.SKIPPED, EventKind.CONTACT, EventKind.RESTORE):
            self.progress.message(f"t={event.sim_time_s or 0.0:7.1f} s  {event.kind.value}: {event.text}")
        if event.kind is EventKind.RESTORE:
            self.outcome.detail = event.text
            return ExitReason.RESTORE_REACHED
        if event.kind is EventKind.CONTACT:
            self.outcome.detail = event.text
            return ExitReason.CONTACT
        return None

    def on_tick(self) -> str | None:
        """Poll the track; returns a stop reason on a contact or a time-out."""
        self.tail.poll()
        if self.during is not None:
            self.during.tick(self.tail)
        now = time.monotonic()
        now_sim = self.sim_time_s()
        if self.first_sim is None and now_sim is not None:
            self.first_sim = (now, now_sim)
        self.progress.update(len(self.reached), self.total, now_sim, self.speedup())
        if self.tail.contact is not None:
            self.outcome.detail = self.tail.contact
            self.outcome.events.append(RunEvent(EventKind.CONTACT, self.tail.contact, None, self.tail.time_s))
            return ExitReason.CONTACT
        if now_sim is not None and now_sim >= self.config.timeout_s:
            self.outcome.detail = f"simulated time {now_sim:.1f} s >= --timeout-s {self.config.timeout_s:g}"
            return ExitReason.TIMEOUT
        if now - self.wall_start >= self.config.wall_limit_s():
            self.outcome.detail = f"wall time {now - self.wall_start:.0f} s >= {self.config.wall_limit_s():.0f} s"
            return ExitReason.TIMEOUT
        return None


async def _follow(
    gcs: GroundStation, follower: _Follower, children: Sequence[ChildProcess], tick_s: float = 0.2
) -> str:
    events = gcs.events()
    exits = {asyncio.ensure_future(child.wait_exit()): child for child in children}
    # One pending "next event" at a time, kept across ticks: cancelling it would close the generator.
    next_event: asyncio.Future[RunEvent] = asyncio.ensure_future(anext(events))
    try:
        while True:
            waitables: set[asyncio.Future[Any]] = {next_event, *exits}
            done, _ = await asyncio.wait(waitables, timeout=tick_s, return_when=asyncio.FIRST_COMPLETED)
            if next_event in done:
                event = next_event.result()
                next_event = asyncio.ensure_future(anext(events))
                reason = follower.on_event(event)
                if reason is not None:
                    return reason
            for future, child in exits.items():
                if future in done:
                    follower.outcome.detail = f"{child.name} exited with status {future.result()}:\n{child.tail()}"
                    return ExitReason.PROCESS_EXITED
            reason = follower.on_tick()
            if reason is not None:
                return reason
    finally:
        next_event.cancel()
        for future in exits:
            future.cancel()
        await asyncio.gather(next_event, *exits, return_exceptions=True)
        await events.aclose()


async def _wait_ready(sim: ChildProcess, companion: ChildProcess, config: RunConfig, outcome: RunOutcome) -> None:
    """Both children's ready lines, waited for together (the first failure is raised)."""

    async def sim_ready() -> None:
        await sim.wait_ready(config.startup_timeout_s)
        outcome.sim_start_wall = time.monotonic()
        mark("simulator ready")

    async def companion_ready() -> None:
        await companion.wait_ready(config.startup_timeout_s)
        mark("companion ready")

    for result in await asyncio.gather(sim_ready(), companion_ready(), return_exceptions=True):
        if isinstance(result, BaseException):
            raise result


async def fly(
    config: RunConfig,
    scenario: Scenario,
    progress: ProgressBar,
    during: _During | None = None,
    launch: Launch | None = None,
) -> RunOutcome:
    """Run the processes and the ground station until the mission ends one way or another.

    ``during``: told when the mission has started and at every tick of the follower (the runner starts
    its figure process, reads the tlog as it grows and has the first 300 s drawn meanwhile). ``launch``:
    the children already started (nsb-run starts them before it loads the scenario), else they are
    started here; they are stopped here either way.

    The simulator, the companion and MAVSDK start at the same time (each takes a good part of a second,
    mostly imports); the simulator is started first, so it has usually bound its port by the time the
    companion sends its first heartbeat there (else the companion's next one, a second later, finds it).
    """
    outcome = RunOutcome()
    wall0 = time.monotonic()
    try:
        launch = launch if launch is not None else Launch.start(config)
    except ProcessFailedError as exc:
        outcome.detail = str(exc)
        outcome.stop_wall = time.monotonic()
        return outcome
    sim, companion = launch.sim, launch.companion
    try:
        progress.message(f"nsb-run: {scenario.name}: simulator on udp 127.0.0.1:{launch.sim_port}")
        async with GroundStation(f"udpin://127.0.0.1:{launch.gcs_port}") as gcs:
            mark("ground station listening")
            follower = _Follower(
                config, len(scenario.targets), progress, outcome, lambda: gcs.sim_time_s, during=during
            )
            await _wait_ready(sim, companion, config, outcome)
            progress.message(f"nsb-run: companion up, ground station (MAVSDK) on udp 127.0.0.1:{launch.gcs_port}")
            await gcs.connect(config.startup_timeout_s)
            mark("autopilot found")
            outcome.uploaded = await gcs.upload_plan(config.plan_path, scenario.plan.mission_count)
            m, f, r = outcome.uploaded
            progress.message(f"nsb-run: uploaded {m} mission items, {f} fence items, {r} rally points")
            mark("plan uploaded")
            await gcs.wait_plan_synced(config.startup_timeout_s)
            mark("plan synced")
            await gcs.start_and_arm()
            follower.tail.poll()
            outcome.mission_start_s = follower.sim_time_s()
            outcome.mission_start_wall = time.monotonic()
            mark("armed")
            progress.message("nsb-run: mission started, armed")
            if during is not None:
                during.armed()
            for event in gcs.pending_events():
                follower.on_event(event)
            outcome.stop_reason = await _follow(gcs, follower, (sim, companion))
    except (ProcessFailedError, GroundStationError) as exc:
        outcome.stop_reason = ExitReason.ERROR
        outcome.detail = str(exc)
    finally:
        outcome.stop_wall = time.monotonic()
        mark("stop")
        progress.close()
        await asyncio.gather(companion.stop(), sim.stop())
        launch.cleanup()
        mark("processes stopped")
        start = outcome.sim_start_wall if outcome.sim_start_wall is not None else wall0
        outcome.wall_time_s = outcome.stop_wall - start
    return outcome


def _log_events_cover(log: FlightLog, live: Sequence[RunEvent]) -> bool:
    """True when the tlog heard at least what the live ground station heard (then its times are used)."""
    reached_log = {e.seq for e in reached_order(log.events)}
    reached_live = {e.seq for e in reached_order(live)}
    kinds_log = {e.kind for e in log.events}
    needed = {e.kind for e in live if e.kind in (EventKind.RESTORE, EventKind.SKIPPED)}
    return reached_live <= reached_log and needed <= kinds_log


def _read_log(tlog: TlogReader) -> tuple[FlightLog | None, list[str]]:
    try:
        return tlog.result(), []
    except TlogError as exc:
        return None, [f"tlog: {exc}"]


def _read_track(config: RunConfig, notes: list[str]) -> Track | None:
    try:
        return load_track(config.track_path)
    except TrackError as exc:
        notes.append(f"track: {exc}")
        return None


def _cut_track(config: RunConfig, end_s: float | None, tail: TrackTail | None, notes: list[str]) -> Track | None:
    """Cut the track file at ``end_s`` (if given) and the track as it is then: from the tail, else read.

    The tail's rows are the file's (:meth:`~mavlink_sim.runner.track.TrackTail.track`); the file is read
    only without a tail, or where :func:`load_track` would refuse it (its error goes into ``notes``).
    """
    if end_s is not None:
        try:
            trim_track_file(config.track_path, end_s)
        except TrackError as exc:
            notes.append(f"track: {exc}")
            end_s = None  # the file stays whole
    track = tail.track(end_s) if tail is not None else None
    return track if track is not None else _read_track(config, notes)


def end_time(
    outcome: RunOutcome, flight_log: FlightLog | None, config: RunConfig, tail: TrackTail | None = None
) -> float | None:
    """Simulated time of the event that ended the run, where the simulation decides it; else ``None``.

    ``Restore reached``: its flight-controller time in the companion's tlog; a contact: the first contact row
    of the track; the simulated time-out: ``timeout_s``. A wall-clock time-out, a child that died or a
    ground-station error end the run at a wall-clock moment: then the track is left whole.
    """
    reason = outcome.stop_reason
    if reason == ExitReason.RESTORE_REACHED and flight_log is not None:
        times = [e.sim_time_s for e in flight_log.events if e.kind is EventKind.RESTORE and e.sim_time_s is not None]
        return times[0] if times else None
    if reason == ExitReason.CONTACT:
        track = tail.track() if tail is not None else None
        if track is None:
            try:
                track = load_track(config.track_path)
            except TrackError:
                return None
        hits = [i for i, name in enumerate(track.contact) if name]
        return float(track["t_s"][hits[0]]) if hits else None
    if reason == ExitReason.TIMEOUT and outcome.detail.startswith("simulated time"):
        return config.timeout_s
    return None


def run_scenario(
    config: RunConfig, scenario: Scenario, progress: ProgressBar, launch: Launch | None = None
) -> tuple[dict[str, object], int]:
    """Fly, then report and draw; returns the report and the exit status (0 completed, 1 failed).

    ``launch``: the children, if already started (:func:`fly`). The figures are drawn by a process of
    their own (:mod:`mavlink_sim.runner.figures`), started when the mission starts, while this one
    computes the report.
    """
    figures = _Figures(config, scenario)
    try:
        return _run_and_report(config, scenario, progress, figures, launch)
    finally:
        figures.close()


def _run_and_report(
    config: RunConfig, scenario: Scenario, progress: ProgressBar, figures: _Figures, launch: Launch | None
) -> tuple[dict[str, object], int]:
    # the report asks twice for every row (its own minimum, then the hull search's bounds): once each, and
    # for the rows written during the mission, then (the runner polls the track as it grows)
    clearance = functools.cache(functools.partial(clearance_m, scenario.world))
    during = _During(TlogReader(config.tlog_path), figures, clearance)
    outcome = asyncio.run(fly(config, scenario, progress, during, launch))
    mark("ground station closed")
    flight_log, notes = _read_log(during.tlog)
    mark("tlog read")
    events: Sequence[RunEvent] = outcome.events
    mission_start = outcome.mission_start_s
    time_source = "track tail (live)"
    if flight_log is not None and _log_events_cover(flight_log, outcome.events):
        live_contacts = [e for e in outcome.events if e.kind is EventKind.CONTACT]
        log_contacts = [e for e in flight_log.events if e.kind is EventKind.CONTACT]
        events = list(flight_log.events) + (live_contacts if not log_contacts else [])
        if flight_log.mission_start_s is not None:
            mission_start = flight_log.mission_start_s
        time_source = "tlog (flight-controller time)"
    if during.tail is not None:  # the rows the simulator wrote as it stopped
        during.tail.poll()
    track = _cut_track(config, end_time(outcome, flight_log, config, during.tail), during.tail, notes)
    mark("track read")
    sim_elapsed = None
    wall = outcome.wall_time_s
    overall = None
    if track is not None and len(track):
        sim_elapsed = float(track["t_s"][-1] - track["t_s"][0])
        overall = round(sim_elapsed / wall, 1) if wall > 0 else None
        if mission_start is not None and outcome.mission_start_wall is not None and outcome.stop_wall is not None:
            # the factor of the mission itself: before it starts the ground station uploads and arms while
            # the lockstep clock holds (no simulated time passes, wall time does)
            sim_elapsed = float(track["t_s"][-1]) - mission_start
            wall = outcome.stop_wall - outcome.mission_start_wall
    facts = RunFacts(
        scenario=scenario.name,
        stop_reason=outcome.stop_reason,
        detail=outcome.detail,
        targets=scenario.targets,
        events=tuple(events),
        mission_start_s=mission_start,
        wall_time_s=outcome.wall_time_s,
        sim_elapsed_s=sim_elapsed,
        sim_wall_s=wall,
        extras={
            "seed": config.seed if config.seed is not None else scenario.world.seed,
            "profile": scenario.world.vessel_profile,
            "clock": "lockstep" if config.lockstep else f"speedup {config.speedup:g}",
            "mission_start_s": None if mission_start is None else round(mission_start, 2),
            "realtime_factor_overall": overall,
            "event_times": time_source,
            "uploaded": {"mission": outcome.uploaded[0], "fence": outcome.uploaded[1], "rally": outcome.uploaded[2]},
            "world": str(config.world_path),
            "plan": str(config.plan_path),
            "track": str(config.track_path),
            "tlog": str(config.tlog_path),
            "notes": notes,
        },
    )
    report = build_report(facts, track, clearance, judge_inputs(scenario))
    mark("report built")
    if config.plots_dir is not None:
        figures.draw_rest(track, flight_log, mission_start, deepest_entry(report))
        report["figures"] = [str(p) for p in figures.results()]
        mark("figures drawn")
    config.report_path.parent.mkdir(parents=True, exist_ok=True)
    config.report_path.write_text(json.dumps(report, indent=2, allow_nan=False) + "\n", encoding="utf-8")
    mark("report written")
    return report, 0 if report["completed"] else 1


def deepest_entry(report: dict[str, object]) -> tuple[float, float, str] | None:
    """The deepest zone entry as the map marks it: ``(north_m, east_m, "<depth> m into <zone>")``, or None."""
    depth = report.get("max_zone_penetration_m")
    at = report.get("max_zone_penetration_at")
    zone = report.get("max_zone_penetration_zone")
    if not isinstance(depth, float) or not isinstance(at, dict) or depth <= 0.0:
        return None
    return float(at["north_m"]), float(at["east_m"]), f"{depth:.2f} m into {zone}"


def judge_inputs(scenario: Scenario) -> JudgeInputs:
    """The plan's zones, its restore point and the hull's gap to the world's true shapes."""
    vessel = VESSELS[scenario.world.vessel_profile]
    gap = functools.partial(hull_gap, scenario.world, length_m=vessel.length_m, beam_m=vessel.beam_m)
    return JudgeInputs(
        zones=scenario.zones(),
        restore=scenario.restore(),
        hull_gap=gap,
        reach_m=0.5 * math.hypot(vessel.length_m, vessel.beam_m),
    )


class _Figures:
    """The figures of a run, drawn by the figure process: the first 300 s during the mission, the rest after.

    The first-window figures are drawn once the tlog and the track hold more than the mission's first
    300 s (what they show cannot change any more), from what has been read so far; the map among them is
    drawn again at the end if the run turned out to have a contact or a zone entry to mark, which the map
    shows whenever it happened.
    """

    FIRST = tuple(name for name in FIGURES if name.endswith("_300s"))
    SERIES = ("U_NSB", "U", "CHI_NSB", "CHI", "E_CHI")
    MARGIN_S = 1.0

    def __init__(self, config: RunConfig, scenario: Scenario) -> None:
        self.config = config
        self.scenario = scenario
        self._worker: FigureWorker | None = None
        self._early_t0: float | None = None

    def start(self) -> None:
        """Start the figure process (it imports matplotlib while the mission flies)."""
        if self.config.plots_dir is not None and self._worker is None:
            self._worker = FigureWorker()

    def early(self, tail: TrackTail, tlog: TlogReader) -> None:
        """Hand over the first-window figures once the track and the tlog are complete past them."""
        if self._worker is None or self._early_t0 is not None or self.config.plots_dir is None:
            return
        t0 = tlog.mission_start_s
        if t0 is None or not math.isfinite(t0) or tail.time_s is None:
            return
        end = t0 + FIRST_WINDOW_S + self.MARGIN_S
        now = tlog.time_s
        if tail.time_s < end or now is None or now < end:
            return
        named = tlog.named
        if any(name not in named or not len(named[name].t_s) or named[name].t_s[-1] < end for name in self.SERIES):
            return
        path = PathData(np.array(tail.t_s), np.array(tail.north_m), np.array(tail.east_m), "truth track")
        layers = self.scenario.layers()
        job = FigureJob(self.config.plots_dir, layers, path, named, t0, self.scenario.name, self.FIRST, background=True)
        self._worker.submit(job)
        self._early_t0 = t0
        mark("first 300 s handed to the figure process")

    def draw_rest(
        self,
        track: Track | None,
        flight_log: FlightLog | None,
        mission_start_s: float | None,
        deepest: tuple[float, float, str] | None,
    ) -> None:
        """Hand over every figure not drawn yet (or drawn from data that has changed)."""
        if self.config.plots_dir is None:
            return
        if self._worker is None:  # the mission never started: every figure is drawn here
            self._worker = FigureWorker(start=False)
        t0 = mission_start_s
        if t0 is None or not math.isfinite(t0):
            t0 = float(track["t_s"][0]) if track is not None and len(track) else 0.0
        path = None
        contacts: tuple[tuple[float, float], ...] = ()
        if track is not None and len(track):
            contacts = _first_contact(track)
            path = PathData(track["t_s"], track["north_m"], track["east_m"], "truth track", contacts, deepest)
        names = set(FIGURES)
        if self._early_t0 is not None and self._early_t0 == t0:
            names -= set(self.FIRST)
            if contacts or deepest is not None:
                names.add("path_300s")  # the early map has no marks
        named = flight_log.named if flight_log is not None else {}
        job = FigureJob(
            self.config.plots_dir, self.scenario.layers(), path, named, t0, self.scenario.name, tuple(sorted(names))
        )
        self._worker.submit(job)

    def results(self) -> list[Path]:
        """Every figure written, in :data:`~mavlink_sim.runner.plots.FIGURES` order."""
        return [] if self._worker is None else self._worker.results()

    def close(self) -> None:
        """End the figure process if it is still there."""
        if self._worker is not None:
            self._worker.close()


class _During:
    """What the runner does while the mission flies (:func:`fly`'s ``during``)."""

    def __init__(
        self, tlog: TlogReader, figures: _Figures, clearance: Callable[[float, float], float] | None = None
    ) -> None:
        self.tlog = tlog
        self.figures = figures
        self.clearance = clearance
        self._cleared = 0  # the track rows whose clearance is known
        self.tail: TrackTail | None = None
        """The follower's track tail, once the mission has started (the runner's track after it)."""

    def armed(self) -> None:
        """The mission started: start the figure process."""
        self.figures.start()

    def tick(self, tail: TrackTail) -> None:
        """Read what the tlog has grown by; draw the first 300 s when they are complete.

        Also ask ``clearance`` (a cache the report then asks again) for the track's new rows, so that the
        report after the mission finds most of them known.
        """
        self.tail = tail
        with contextlib.suppress(TlogError):  # read again, and reported, after the run
            self.tlog.poll()
        self.figures.early(tail, self.tlog)
        if self.clearance is not None:
            for north, east in zip(tail.north_m[self._cleared :], tail.east_m[self._cleared :], strict=True):
                self.clearance(north, east)
            self._cleared = len(tail.north_m)


def _first_contact(track: Track) -> tuple[tuple[float, float], ...]:
    contacts = ((float(track["north_m"][i]), float(track["east_m"][i])) for i, name in enumerate(track.contact) if name)
    return tuple(contacts)[:1]
