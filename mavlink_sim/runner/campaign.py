"""``nsb-run --campaign N``: the scenario with N seeds, in parallel processes, and a summary table.

Each run is its own ``python -m mavlink_sim.runner --seed S --quiet --no-plots`` (so its simulator and
companion are separate processes on their own free ports), at most ``jobs`` at once (default: the core
count). With ``--scheduler tcp://HOST:8786`` the same runs go to a Dask distributed cluster instead
(:mod:`mavlink_sim.runner.cluster`), one task per seed. Either way the reports land in
``OUT/campaign/seed_S/report.json`` and one function aggregates them: the summary gives min / median / max
of the report's numeric fields over the runs that left a report; ``campaign.json`` holds the summary and
every report. In lockstep a seed flies the same on any machine, so both ways give the same table.
"""

from __future__ import annotations

import asyncio
import json
import os
import statistics
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

from mavlink_sim.runner.cluster import RemoteRun, run_on_cluster
from mavlink_sim.runner.progress import ProgressBar

__all__ = [
    "SUMMARY_FIELDS",
    "WORST",
    "format_table",
    "format_worst",
    "run_campaign",
    "run_commands",
    "run_options",
    "summarize",
    "worst_of",
]

SUMMARY_FIELDS = (
    "targets_reached",
    "targets_skipped",
    "collisions",
    "min_clearance_m",
    "max_zone_penetration_m",
    "min_obstacle_clearance_m",
    "path_ratio",
    "mission_time_s",
    "path_length_m",
    "wall_time_s",
    "realtime_factor",
)

WORST = {"max_zone_penetration_m": "max", "min_obstacle_clearance_m": "min"}
"""The judge's two safety numbers and which end of their range is the worst."""


def worst_of(reports: Sequence[Mapping[str, object]], labels: Sequence[str]) -> dict[str, object]:
    """The worst value of each :data:`WORST` field and the run it came from.

    Parameters
    ----------
    reports
        One report per run.
    labels
        One label per report (the seed, the scenario name).

    Returns
    -------
    ``{field: {"value": v, "run": label, "zone" | "name": ...}}``; ``value`` None when no report has one.
    """
    out: dict[str, object] = {}
    for name, end in WORST.items():
        found = [
            (float(v), label, r)
            for r, label in zip(reports, labels, strict=True)
            if isinstance(v := r.get(name), int | float) and not isinstance(v, bool)
        ]
        if not found:
            out[name] = {"value": None, "run": None}
            continue
        value, label, report = max(found, key=lambda x: x[0]) if end == "max" else min(found, key=lambda x: x[0])
        what = "zone" if name == "max_zone_penetration_m" else "name"
        source = "max_zone_penetration_zone" if what == "zone" else "min_obstacle_clearance_name"
        out[name] = {"value": value, "run": label, what: report.get(source)}
    return out


def summarize(reports: Sequence[Mapping[str, object]], fields: Sequence[str] = SUMMARY_FIELDS) -> dict[str, object]:
    """Min / median / max of each numeric field over the reports (None values are left out).

    Returns
    -------
    ``{"runs": n, "completed": k, "fields": {name: {"min", "median", "max", "n"}}}``; a field no report
    has a number for gets ``None`` statistics and ``n = 0``.
    """
    stats: dict[str, dict[str, float | int | None]] = {}
    for name in fields:
        values = [float(v) for r in reports if isinstance(v := r.get(name), int | float) and not isinstance(v, bool)]
        if values:
            stats[name] = {
                "min": min(values),
                "median": statistics.median(values),
                "max": max(values),
                "n": len(values),
            }
        else:
            stats[name] = {"min": None, "median": None, "max": None, "n": 0}
    return {
        "runs": len(reports),
        "completed": sum(1 for r in reports if r.get("completed") is True),
        "fields": stats,
    }


def _cell(value: object) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.2f}" if abs(value) < 1000 else f"{value:.0f}"
    return str(value)


def format_table(summary: Mapping[str, object]) -> str:
    """The summary as a fixed-width text table."""
    fields = summary["fields"]
    assert isinstance(fields, Mapping)
    lines = [f"{'field':<18}{'min':>10}{'median':>10}{'max':>10}{'n':>5}"]
    for name, stat in fields.items():
        lines.append(
            f"{name:<18}{_cell(stat['min']):>10}{_cell(stat['median']):>10}{_cell(stat['max']):>10}{stat['n']:>5}"
        )
    lines.append(f"completed: {summary['completed']}/{summary['runs']}")
    return "\n".join(lines)


def format_worst(worst: object) -> str:
    """The :func:`worst_of` result as two lines."""
    lines = []
    if isinstance(worst, Mapping):
        for name, entry in worst.items():
            if isinstance(entry, Mapping) and entry.get("value") is not None:
                where = entry.get("zone", entry.get("name"))
                lines.append(f"worst {name}: {_cell(entry['value'])} ({entry['run']}, {where})")
            else:
                lines.append(f"worst {name}: -")
    return "\n".join(lines)


async def _one(
    argv: list[str], run_dir: Path, gate: asyncio.Semaphore, progress: ProgressBar, state: dict[str, int]
) -> tuple[int, dict[str, object] | None]:
    async with gate:
        with (run_dir / "runner.out").open("wb") as log:
            process = await asyncio.create_subprocess_exec(
                *argv, stdin=asyncio.subprocess.DEVNULL, stdout=log, stderr=asyncio.subprocess.STDOUT
            )
            try:
                status = await process.wait()
            except asyncio.CancelledError:
                process.terminate()
                await process.wait()
                raise
    state["done"] += 1
    progress.update(state["done"], state["total"], None, None, label="runs")
    try:
        report = json.loads((run_dir / "report.json").read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        return status, None
    return status, report if isinstance(report, dict) else None


async def _all(
    commands: Sequence[tuple[list[str], Path]], jobs: int, progress: ProgressBar
) -> list[tuple[int, dict[str, object] | None]]:
    gate = asyncio.Semaphore(jobs)
    state = {"done": 0, "total": len(commands)}
    progress.update(0, len(commands), None, None, label="runs")
    return list(await asyncio.gather(*(_one(argv, d, gate, progress, state) for argv, d in commands)))


def run_commands(
    commands: Sequence[tuple[list[str], Path]], jobs: int | None, progress: ProgressBar
) -> list[tuple[int, dict[str, object] | None]]:
    """Run ``nsb-run`` command lines, at most ``jobs`` at once (default: the core count).

    Parameters
    ----------
    commands
        ``(argv, run_dir)``: each run writes ``run_dir/report.json``; its output goes to ``run_dir/runner.out``.
    jobs
        Runs at once.
    progress
        Counts the finished runs.

    Returns
    -------
    ``(exit_status, report or None)`` per command, in order.
    """
    workers = max(1, jobs if jobs is not None else (os.cpu_count() or 1))
    return asyncio.run(_all(commands, workers, progress))


def run_options(
    seed: int | None,
    timeout_s: float,
    speedup: float | None,
    lock_timeout_s: float | None,
    wall_timeout_s: float | None = None,
) -> list[str]:
    """The ``nsb-run`` options of one campaign or suite run (after ``--world``, ``--plan`` and ``--out``).

    ``seed`` None: the world's; ``speedup`` None: lockstep (with ``lock_timeout_s``, if given).
    """
    options = (
        ["--timeout-s", repr(timeout_s)] if seed is None else ["--seed", str(seed), "--timeout-s", repr(timeout_s)]
    )
    if wall_timeout_s is not None:
        options += ["--wall-timeout-s", repr(wall_timeout_s)]
    if speedup is not None:
        options += ["--speedup", repr(speedup)]
    elif lock_timeout_s is not None:
        options += ["--lock-timeout-s", repr(lock_timeout_s)]
    return options


def run_campaign(
    *,
    world_path: Path,
    plan_path: Path,
    out_dir: Path,
    seeds: Sequence[int],
    jobs: int | None,
    timeout_s: float,
    speedup: float | None,
    quiet: bool,
    lock_timeout_s: float | None = None,
    scheduler: str | None = None,
    wall_timeout_s: float | None = None,
) -> int:
    """Fly every seed, write ``OUT/campaign/campaign.json``, print the table; 0 if every run completed.

    ``scheduler``: the address of a Dask scheduler to run on (else local processes); raises
    :class:`~mavlink_sim.runner.cluster.ClusterError` when it cannot be used.
    """
    base = out_dir / "campaign"
    options = [run_options(seed, timeout_s, speedup, lock_timeout_s, wall_timeout_s) for seed in seeds]
    run_dirs = [base / f"seed_{seed}" for seed in seeds]
    for run_dir in run_dirs:
        run_dir.mkdir(parents=True, exist_ok=True)
    progress = ProgressBar(sys.stderr, enabled=not quiet)
    wall0 = time.monotonic()
    if scheduler is None:
        workers = max(1, jobs if jobs is not None else (os.cpu_count() or 1))
        commands = []
        for opts, run_dir in zip(options, run_dirs, strict=True):
            argv = [sys.executable, "-m", "mavlink_sim.runner", "--world", str(world_path), "--plan", str(plan_path)]
            commands.append(([*argv, "--quiet", "--no-plots", "--out", str(run_dir), *opts], run_dir))
        results = run_commands(commands, workers, progress)
    else:
        remote, workers = run_on_cluster(
            scheduler=scheduler,
            world_path=world_path,
            plan_path=plan_path,
            options=options,
            jobs=jobs,
            progress=progress,
        )
        results = [
            _store_remote(run, run_dir, world_path, plan_path) for run, run_dir in zip(remote, run_dirs, strict=True)
        ]
    progress.close()
    return _aggregate(
        base=base,
        world_path=world_path,
        plan_path=plan_path,
        seeds=seeds,
        run_dirs=run_dirs,
        results=results,
        wall0=wall0,
        workers=workers,
        scheduler=scheduler,
        quiet=quiet,
    )


def _store_remote(
    run: RemoteRun, run_dir: Path, world_path: Path, plan_path: Path
) -> tuple[int, dict[str, object] | None]:
    """Write a cluster run's report and output where a local run leaves them; returns (status, report)."""
    (run_dir / "runner.out").write_text(f"(ran on {run.host})\n{run.output}", encoding="utf-8")
    report = run.report
    if report is not None:
        # the worker's temporary files are gone: name the campaign's own files, no track or tlog
        report = {**report, "world": str(world_path), "plan": str(plan_path), "track": None, "tlog": None}
        (run_dir / "report.json").write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
    return run.status, report


def _aggregate(
    *,
    base: Path,
    world_path: Path,
    plan_path: Path,
    seeds: Sequence[int],
    run_dirs: Sequence[Path],
    results: Sequence[tuple[int, dict[str, object] | None]],
    wall0: float,
    workers: int,
    scheduler: str | None,
    quiet: bool,
) -> int:
    """The summary, ``campaign.json`` and the table, the same for local and cluster runs."""
    reports = []
    runs = []
    for seed, run_dir, (status, report) in zip(seeds, run_dirs, results, strict=True):
        runs.append({"seed": seed, "exit_status": status, "dir": str(run_dir), "report": report})
        reports.append(report if report is not None else {"completed": False})
    summary = summarize(reports)
    summary["worst"] = worst_of(reports, [f"seed {seed}" for seed in seeds])
    summary["wall_time_s"] = round(time.monotonic() - wall0, 1)
    summary["jobs"] = workers
    document = {
        "world": str(world_path),
        "plan": str(plan_path),
        "scheduler": scheduler,
        "summary": summary,
        "runs": runs,
    }
    base.mkdir(parents=True, exist_ok=True)
    (base / "campaign.json").write_text(json.dumps(document, indent=2) + "\n", encoding="utf-8")
    if not quiet:
        for seed, (status, report) in zip(seeds, results, strict=True):
            reason = report.get("exit_reason") if report else f"no report (exit status {status})"
            print(f"seed {seed}: {reason}", file=sys.stderr)
        print(format_table(summary), file=sys.stderr)
        print(format_worst(summary["worst"]), file=sys.stderr)
        print(f"campaign: {base / 'campaign.json'}", file=sys.stderr)
    return 0 if summary["completed"] == len(seeds) else 1
