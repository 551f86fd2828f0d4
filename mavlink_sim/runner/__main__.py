"""``nsb-run``: fly a scenario through the simulator, the companion and a MAVSDK ground station.

Exit status: 0 mission completed (all targets, no contact, restore point held), 1 mission failed (contact,
time-out, target missed, a process died), 2 bad input (the message names the file and the reason, or the
options that do not go together: an option that would be ignored is refused, never silently dropped). With
``--suite``: 0 only if every scenario met its goals.
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import NoReturn

from mavlink_sim.runner.config import PX4_WHY, Launch, RunConfig, default_plan, default_suite, default_world
from mavlink_sim.runner.processes import ProcessFailedError
from mavlink_sim.runner.progress import ProgressBar
from mavlink_sim.runner.timeline import mark

# Everything else (the scenario's checks, the run itself, campaigns and suites) is imported where it is used:
# a single run starts its children before that (most of a second of imports: see config.py).

__all__ = ["build_parser", "cli", "main"]

EXIT_COMPLETED = 0
EXIT_FAILED = 1
EXIT_BAD_INPUT = 2
DEFAULT_TIMEOUT_S = 3600.0
_single_run_done = False
"""Set by a single run that has stopped its children, its figure process and MAVSDK (see :func:`cli`)."""


def build_parser() -> argparse.ArgumentParser:
    """The command-line parser."""
    parser = argparse.ArgumentParser(
        prog="nsb-run",
        description=(
            "Fly a scenario end to end: start the simulator (nsb-sim) and the companion (nsb-companion) as their "
            "own processes on free loopback ports, act as the ground station with MAVSDK through the companion's "
            "ground-station link (import and upload the plan's mission, fence and rally points, arm, start), "
            "follow the mission until the restore point is held, a contact, or the time-out, then write the "
            "report and the figures. Without options it flies the installed Echo Park scenario."
        ),
    )
    parser.add_argument("--world", type=Path, default=None, help="world.toml (default: installed Echo Park)")
    parser.add_argument("--plan", type=Path, default=None, help="QGroundControl .plan (default: Echo Park)")
    clock = parser.add_mutually_exclusive_group()
    clock.add_argument("--lockstep", action="store_true", help="lockstep clock, as fast as the CPU allows (default)")
    clock.add_argument("--speedup", type=float, metavar="N", help="real time scaled by N instead of lockstep")
    parser.add_argument("--out", type=Path, default=Path("out"), help="output directory for defaults (./out)")
    parser.add_argument("--report", type=Path, help="report JSON (default OUT/report.json)")
    parser.add_argument("--track", type=Path, help="truth track CSV (default OUT/track.csv)")
    parser.add_argument("--plots", type=Path, help="figures directory (default OUT/plots)")
    parser.add_argument("--no-plots", action="store_true", help="do not draw figures")
    parser.add_argument("--tlog", type=Path, help="companion's tlog (default OUT/companion.tlog)")
    parser.add_argument(
        "--timeout-s",
        type=float,
        metavar="S",
        help=f"simulated-time limit, s (default {DEFAULT_TIMEOUT_S:g}; --suite: each scenario's expect.toml)",
    )
    parser.add_argument("--wall-timeout-s", type=float, metavar="S", help="wall-clock limit, s (default derived)")
    parser.add_argument("--seed", type=int, help="simulator seed (default: the world's)")
    parser.add_argument(
        "--lock-timeout-s",
        type=float,
        metavar="S",
        help="lockstep: the simulator's SIM_LOCK_TMO, the longest a frame waits for the driving companion "
        "(default: the simulator's, 0.5 s)",
    )
    parser.add_argument(
        "--autopilot",
        choices=("ardupilot", "px4"),
        default="ardupilot",
        help="the simulated flight controller (default ardupilot); px4: the companion takes OFFBOARD with "
        "OUT_PROFILE 2 and the simulator's COM_OBL_RC_ACT 7 (Disarm on offboard loss); one run only",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar, no report summary")
    parser.add_argument(
        "--campaign",
        type=int,
        metavar="N",
        help="fly N seeds (seed, seed+1, ...) in parallel processes instead: OUT/campaign/campaign.json and a "
        "min/median/max table",
    )
    parser.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="campaign: run the seeds on a Dask distributed cluster, e.g. tcp://HOST:8786 (the optional extra: "
        "pip install 'nsb-boat[cluster]'; workers need the project installed), same table and JSON",
    )
    parser.add_argument(
        "--suite",
        type=Path,
        nargs="?",
        const=default_suite(),
        metavar="DIR",
        help="fly every scenario folder of DIR (world.toml, mission.plan, expect.toml) in parallel processes and "
        "judge each against its goals; OUT/suite.json and a table (default DIR: the installed suite)",
    )
    parser.add_argument(
        "--jobs",
        type=int,
        help="campaign, suite: runs at once (default: the core count; with --scheduler: every seed at once, "
        "the workers' threads set the pace)",
    )
    return parser


def _fail(message: str) -> int:
    print(f"nsb-run: {message}", file=sys.stderr)
    return EXIT_BAD_INPUT


def _summary(report: dict[str, object]) -> str:
    from mavlink_sim.runner.report import JUDGE_KEYS, REPORT_KEYS  # noqa: PLC0415 - see the imports

    # the report's own keys, less those that do not fit on a line
    keys = [key for key in (*REPORT_KEYS, *JUDGE_KEYS) if key not in ("scenario", "visit_order")]
    return "\n".join(f"  {key:<27} {report.get(key)}" for key in keys)


def _check_numbers(args: argparse.Namespace) -> str | None:
    if args.speedup is not None and not (math.isfinite(args.speedup) and args.speedup > 0):
        return f"--speedup: {args.speedup} is not a positive number"
    if args.timeout_s is not None and not (math.isfinite(args.timeout_s) and args.timeout_s > 0):
        return f"--timeout-s: {args.timeout_s} is not a positive number"
    if args.lock_timeout_s is not None and not 0.001 <= args.lock_timeout_s <= 5.0:
        return f"--lock-timeout-s: {args.lock_timeout_s} outside [0.001, 5] (SIM_LOCK_TMO range)"
    if args.campaign is not None and args.campaign < 1:
        return f"--campaign: {args.campaign} < 1"
    return None


def _given(args: argparse.Namespace, *names: str) -> list[str]:
    """The options among ``names`` (dest names) that were given, as ``--option`` names."""
    return ["--" + name.replace("_", "-") for name in names if getattr(args, name) not in (None, False)]


def _check_modes(args: argparse.Namespace) -> str | None:  # noqa: PLR0911 - one answer per clash
    if args.jobs is not None and args.jobs < 1:
        return f"--jobs: {args.jobs} < 1"
    if args.no_plots and args.plots is not None:
        return "--no-plots and --plots DIR do not go together (draw figures or not)"
    if args.autopilot == "px4" and (args.suite is not None or args.campaign is not None):
        return "--autopilot px4 flies one run: not with --suite or --campaign"
    if args.suite is not None:
        clash = _given(args, "campaign", "world", "plan", "scheduler", "report", "track", "tlog")
        if clash:
            return f"--suite flies the suite's own worlds and plans, one run each: not with {', '.join(clash)}"
    elif args.campaign is not None:
        clash = _given(args, "report", "track", "tlog", "plots")
        if clash:
            return (
                f"--campaign writes each run's files to OUT/campaign/seed_S/ (no figures): not with {', '.join(clash)}"
            )
    else:
        clash = _given(args, "jobs", "scheduler")
        if clash:
            return f"{' and '.join(clash)} only go with --campaign (or --jobs with --suite)"
    return None


def _check_writable(args: argparse.Namespace) -> str | None:
    """Every output folder can be made and written to (else exit 2 naming the option, not a traceback)."""
    folders: list[tuple[str, Path]] = [("--out", args.out)]
    for option, name in (("--report", "report"), ("--track", "track"), ("--tlog", "tlog")):
        if getattr(args, name) is not None:
            folders.append((option, getattr(args, name).parent))
    if args.plots is not None:
        folders.append(("--plots", args.plots))
    for option, folder in folders:
        try:
            folder.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryFile(dir=folder):
                pass
        except OSError as exc:
            return f"{option} {folder}: cannot write there: {exc.strerror or exc}"
    return None


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``nsb-run``; returns the exit status."""
    args = build_parser().parse_args(argv)
    world_path = args.world if args.world is not None else default_world()
    plan_path = args.plan if args.plan is not None else default_plan()
    problem = _check_numbers(args) or _check_modes(args) or _check_writable(args)
    if problem is not None:
        return _fail(problem)
    if args.suite is not None:
        return _fly_suite(args)
    timeout_s = args.timeout_s if args.timeout_s is not None else DEFAULT_TIMEOUT_S
    if args.campaign is None:
        return _fly_one(args, world_path, plan_path, timeout_s)
    from mavlink_sim.runner.campaign import run_campaign  # noqa: PLC0415 - see the imports
    from mavlink_sim.runner.cluster import ClusterError  # noqa: PLC0415
    from mavlink_sim.runner.scenario import ScenarioError, load_scenario  # noqa: PLC0415

    try:
        scenario = load_scenario(world_path, plan_path)
    except ScenarioError as exc:
        return _fail(str(exc))
    out: Path = args.out
    seed0 = args.seed if args.seed is not None else scenario.world.seed
    try:
        return run_campaign(
            world_path=world_path,
            plan_path=plan_path,
            out_dir=out,
            seeds=[seed0 + i for i in range(args.campaign)],
            jobs=args.jobs,
            timeout_s=timeout_s,
            speedup=args.speedup,
            quiet=args.quiet,
            lock_timeout_s=args.lock_timeout_s,
            scheduler=args.scheduler,
            wall_timeout_s=args.wall_timeout_s,
        )
    except ClusterError as exc:
        return _fail(str(exc))


def _fly_suite(args: argparse.Namespace) -> int:
    from mavlink_sim.runner.suite import SuiteError, run_suite  # noqa: PLC0415 - see the imports

    try:
        return run_suite(
            suite_dir=args.suite,
            out_dir=args.out,
            jobs=args.jobs,
            timeout_s=args.timeout_s,
            default_timeout_s=DEFAULT_TIMEOUT_S,
            speedup=args.speedup,
            quiet=args.quiet,
            lock_timeout_s=args.lock_timeout_s,
            seed=args.seed,
            plots=not args.no_plots,
        )
    except SuiteError as exc:
        return _fail(str(exc))
    except KeyboardInterrupt:
        print("nsb-run: interrupted", file=sys.stderr)
        return EXIT_FAILED


def _fly_one(args: argparse.Namespace, world_path: Path, plan_path: Path, timeout_s: float) -> int:
    """One run: its children are started first, the scenario is checked while they load (see the imports)."""
    out: Path = args.out

    config = RunConfig(
        world_path=world_path,
        plan_path=plan_path,
        out_dir=out,
        report_path=args.report or out / "report.json",
        track_path=args.track or out / "track.csv",
        tlog_path=args.tlog or out / "companion.tlog",
        plots_dir=None if args.no_plots else (args.plots or out / "plots"),
        lockstep=args.speedup is None,
        speedup=args.speedup if args.speedup is not None else 1.0,
        timeout_s=timeout_s,
        wall_timeout_s=args.wall_timeout_s,
        seed=args.seed,
        quiet=args.quiet,
        lock_timeout_s=args.lock_timeout_s,
        autopilot=args.autopilot,
    )
    if config.px4:
        print(PX4_WHY, file=sys.stderr)
    out.mkdir(parents=True, exist_ok=True)
    logging.basicConfig(
        filename=str(out / "runner.log"),
        filemode="w",
        level=logging.INFO,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
    )
    progress = ProgressBar(sys.stderr, enabled=not args.quiet)
    try:
        launch = Launch.start(config)
    except ProcessFailedError as exc:
        print(f"nsb-run: {exc}", file=sys.stderr)
        return EXIT_FAILED
    mark("children started")
    try:
        from mavlink_sim.runner.plan import ARDUPILOT_HOME_OFFSET  # noqa: PLC0415 - see the imports
        from mavlink_sim.runner.run import run_scenario  # noqa: PLC0415
        from mavlink_sim.runner.scenario import ScenarioError, load_scenario  # noqa: PLC0415

        try:
            scenario = load_scenario(world_path, plan_path, 0 if config.px4 else ARDUPILOT_HOME_OFFSET)
        except ScenarioError as exc:
            launch.abandon()
            return _fail(str(exc))
        mark("scenario loaded")
        report, status = run_scenario(config, scenario, progress, launch)
    except KeyboardInterrupt:
        launch.abandon()
        print("nsb-run: interrupted", file=sys.stderr)
        return EXIT_FAILED
    except BaseException:
        launch.abandon()
        raise
    if not args.quiet:
        print(f"nsb-run: {scenario.name}: {'COMPLETED' if status == 0 else 'FAILED'}", file=sys.stderr)
        print(_summary(report), file=sys.stderr)
        if report.get("exit_detail") and status != 0:
            print(f"  detail: {report['exit_detail']}", file=sys.stderr)
        print(f"  report: {config.report_path}", file=sys.stderr)
        if config.plots_dir is not None:
            print(f"  figures: {config.plots_dir}", file=sys.stderr)
    global _single_run_done  # noqa: PLW0603 - read by cli(), the command's entry point, once main() returns
    _single_run_done = True
    return status


def cli() -> NoReturn:
    """The ``nsb-run`` command: :func:`main`, then exit without the interpreter's teardown after a single run.

    Once a single run has written its report, every process it started has exited and its files are
    closed; what is left is the interpreter's own teardown (freeing every module and object, MAVSDK's
    library), 0.15 - 0.4 s of wall time here for nothing the user gets. So the log and the standard
    streams are flushed and the process ends at once (``os._exit``). Suites and campaigns exit as usual.
    """
    status = main()
    if not _single_run_done:
        sys.exit(status)
    logging.shutdown()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(status)


if __name__ == "__main__":
    cli()
