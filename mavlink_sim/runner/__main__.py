"""``nsb-run``: fly a scenario through the simulator, the companion and a MAVSDK ground station.

Exit status: 0 mission completed (all targets, no contact, restore point held), 1 mission failed (contact,
time-out, target missed, a process died), 2 bad input (the message names the file and the reason).
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
from collections.abc import Sequence
from pathlib import Path

from mavlink_sim.runner.campaign import run_campaign
from mavlink_sim.runner.progress import ProgressBar
from mavlink_sim.runner.report import REPORT_KEYS
from mavlink_sim.runner.run import RunConfig, run_scenario
from mavlink_sim.runner.scenario import Scenario, ScenarioError, default_plan, default_world, load_scenario

__all__ = ["build_parser", "main"]

EXIT_COMPLETED = 0
EXIT_FAILED = 1
EXIT_BAD_INPUT = 2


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
        "--timeout-s", type=float, default=3600.0, metavar="S", help="simulated-time limit, s (default 3600)"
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
    parser.add_argument("--quiet", action="store_true", help="no progress bar, no report summary")
    parser.add_argument(
        "--campaign", type=int, metavar="N", help="fly N seeds (seed, seed+1, ...) in parallel processes instead"
    )
    parser.add_argument("--jobs", type=int, help="campaign: runs at once (default: the core count)")
    return parser


def _fail(message: str) -> int:
    print(f"nsb-run: {message}", file=sys.stderr)
    return EXIT_BAD_INPUT


def _summary(report: dict[str, object]) -> str:
    # the report's own keys, less the two that do not fit on a line
    keys = [key for key in REPORT_KEYS if key not in ("scenario", "visit_order")]
    return "\n".join(f"  {key:<16} {report.get(key)}" for key in keys)


def _check_numbers(args: argparse.Namespace) -> str | None:
    if args.speedup is not None and not (math.isfinite(args.speedup) and args.speedup > 0):
        return f"--speedup: {args.speedup} is not a positive number"
    if not (math.isfinite(args.timeout_s) and args.timeout_s > 0):
        return f"--timeout-s: {args.timeout_s} is not a positive number"
    if args.lock_timeout_s is not None and not 0.001 <= args.lock_timeout_s <= 5.0:
        return f"--lock-timeout-s: {args.lock_timeout_s} outside [0.001, 5] (SIM_LOCK_TMO range)"
    if args.campaign is not None and args.campaign < 1:
        return f"--campaign: {args.campaign} < 1"
    return None


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``nsb-run``; returns the exit status."""
    args = build_parser().parse_args(argv)
    world_path = args.world if args.world is not None else default_world()
    plan_path = args.plan if args.plan is not None else default_plan()
    problem = _check_numbers(args)
    if problem is not None:
        return _fail(problem)
    try:
        scenario = load_scenario(world_path, plan_path)
    except ScenarioError as exc:
        return _fail(str(exc))
    out: Path = args.out
    if args.campaign is not None:
        seed0 = args.seed if args.seed is not None else scenario.world.seed
        return run_campaign(
            world_path=world_path,
            plan_path=plan_path,
            out_dir=out,
            seeds=[seed0 + i for i in range(args.campaign)],
            jobs=args.jobs,
            timeout_s=args.timeout_s,
            speedup=args.speedup,
            quiet=args.quiet,
            lock_timeout_s=args.lock_timeout_s,
        )
    return _fly_one(args, world_path, plan_path, scenario)


def _fly_one(args: argparse.Namespace, world_path: Path, plan_path: Path, scenario: Scenario) -> int:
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
        timeout_s=args.timeout_s,
        wall_timeout_s=args.wall_timeout_s,
        seed=args.seed,
        quiet=args.quiet,
        lock_timeout_s=args.lock_timeout_s,
    )
    out.mkdir(parents=True, exist_ok=True)
    logging.basicConfig(
        filename=str(out / "runner.log"),
        filemode="w",
        level=logging.INFO,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
    )
    progress = ProgressBar(sys.stderr, enabled=not args.quiet)
    try:
        report, status = run_scenario(config, scenario, progress)
    except KeyboardInterrupt:
        print("nsb-run: interrupted", file=sys.stderr)
        return EXIT_FAILED
    if not args.quiet:
        print(f"nsb-run: {scenario.name}: {'COMPLETED' if status == 0 else 'FAILED'}", file=sys.stderr)
        print(_summary(report), file=sys.stderr)
        if report.get("exit_detail") and status != 0:
            print(f"  detail: {report['exit_detail']}", file=sys.stderr)
        print(f"  report: {config.report_path}", file=sys.stderr)
        if config.plots_dir is not None:
            print(f"  figures: {config.plots_dir}", file=sys.stderr)
    return status


if __name__ == "__main__":
    sys.exit(main())
