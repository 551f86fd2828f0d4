#!/usr/bin/env python3
"""Benchmark: Echo Park end to end in lockstep (nsb-run), the whole command and its parts.

Usage: .venv/bin/python scripts/bench_run.py [--runs N] [--plots] [--compare DIR] [--a-args ARGS]
[--b-args ARGS] [--seed N] [--world FILE --plan FILE] [--keep DIR]

Runs ``python -m mavlink_sim.runner --lockstep --quiet --no-plots`` (with ``--plots``: with the figures,
the command as a user runs it) N times (default 1): simulator, companion and the MAVSDK ground station,
every message over loopback UDP. For each run it prints

* the whole command's wall time (start to exit) and its factor: simulated seconds (the truth track's
  length) over that wall time; the report's in-mission factor (mission start to stop);
* the CPU seconds of every process, sampled from ``/proc/<pid>/stat`` (user + system) while it runs; the
  runner's own process is split into its Python main thread (``runner``) and the threads MAVSDK runs in
  (``MAVSDK GCS``); ``figures`` is the figure process with the child it forks;
* the runner's timeline (``runner.log``: when each step of the run was reached, from the command's start).

``--compare DIR`` runs another checkout of the project (its top folder, put first on ``PYTHONPATH``)
interleaved with this one, A B A B ..., and prints the medians of both (``--a-args``/``--b-args``: extra
nsb-run options for each side, e.g. ``--a-args=--no-pin`` on this checkout alone): on a shared machine the load
changes from minute to minute, so judge a change by CPU seconds per process over interleaved pairs, not
by one wall-clock figure. The load average before each run is printed.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shlex
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TICK = os.sysconf("SC_CLK_TCK")
HERE = Path(__file__).resolve().parent.parent
_NAMES = {"mavlink_sim": "simulator", "companion": "companion", "mavlink_sim.runner.figures": "figures"}
_TIMELINE = re.compile(r"timeline: ([^:]+) at (\d+\.\d+) s \(CPU s: this thread (\d+\.\d+), process (\d+\.\d+)\)$")


def _stat_cpu_s(path: Path) -> float | None:
    try:
        fields = path.read_text().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    return (int(fields[11]) + int(fields[12])) / TICK  # utime + stime


def _children(pid: int) -> list[int]:
    out: list[int] = []
    try:
        tasks = list(Path(f"/proc/{pid}/task").iterdir())
    except OSError:
        return out
    for task in tasks:
        try:
            out += [int(c) for c in (task / "children").read_text().split()]
        except (OSError, ValueError):
            continue
    return out


def _name(pid: int) -> str:
    try:
        argv = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    except OSError:
        return str(pid)
    for i, arg in enumerate(argv):
        if arg == b"-m" and i + 1 < len(argv):
            module = argv[i + 1].decode()
            return _NAMES.get(module, module)
    return argv[0].decode() if argv and argv[0] else str(pid)


def _threads_cpu_s(pid: int) -> tuple[float, float]:
    """(main thread, all other threads, exited ones included) CPU seconds of a process."""
    main = _stat_cpu_s(Path(f"/proc/{pid}/task/{pid}/stat"))
    total = _stat_cpu_s(Path(f"/proc/{pid}/stat"))
    if main is None or total is None:
        return 0.0, 0.0
    return main, total - main


def _track_seconds(path: Path) -> float | None:
    try:
        lines = path.read_text().strip().split("\n")
        return float(lines[-1].split(",", 1)[0]) - float(lines[1].split(",", 1)[0])
    except (OSError, IndexError, ValueError):
        return None


def _timeline(path: Path) -> list[tuple[str, float, float, float]]:
    """The runner's steps: (what, wall s since start, CPU s of its Python thread, of its process)."""
    out = []
    try:
        text = path.read_text()
    except OSError:
        return out
    for line in text.splitlines():
        match = _TIMELINE.search(line)
        if match:
            out.append((match.group(1), float(match.group(2)), float(match.group(3)), float(match.group(4))))
    return out


def one_run(args: argparse.Namespace, tree: Path | None, out: Path, extra: list[str]) -> dict[str, object]:
    out = out.resolve()
    argv = [sys.executable, "-m", "mavlink_sim.runner", "--lockstep", "--quiet", "--out", str(out), *extra]
    if not args.plots:
        argv.append("--no-plots")
    for option in ("world", "plan", "seed"):
        if getattr(args, option) is not None:
            argv += [f"--{option}", str(getattr(args, option))]
    env = dict(os.environ)
    if tree is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(tree), *filter(None, [env.get("PYTHONPATH")])])
    load = Path("/proc/loadavg").read_text().split()[0]
    wall0 = time.monotonic()
    # the checkout's own folder as the working directory: ``python -m`` puts it first on sys.path
    runner = subprocess.Popen(argv, env=env, cwd=tree)
    cpu: dict[int, float] = {}
    names: dict[int, str] = {}
    threads = (0.0, 0.0)
    known: set[int] = set()
    while runner.poll() is None:
        sample = _threads_cpu_s(runner.pid)
        if sample != (0.0, 0.0):
            threads = sample
        todo = _children(runner.pid)
        while todo:  # every descendant (the figure process forks one)
            pid = todo.pop()
            known.add(pid)
            todo += _children(pid)
        for pid in list(known):
            name = _name(pid)  # read each time: a child shows its parent's command line until it has exec'd
            if name != str(pid):
                names[pid] = name
            value = _stat_cpu_s(Path(f"/proc/{pid}/stat"))
            if value is None:
                known.discard(pid)
            else:
                cpu[pid] = value
        time.sleep(0.05)
    wall = time.monotonic() - wall0
    by_name: dict[str, float] = {"runner": threads[0], "MAVSDK GCS": threads[1]}
    for pid, seconds in cpu.items():
        name = names.get(pid, str(pid))
        by_name[name] = by_name.get(name, 0.0) + seconds
    report = json.loads((out / "report.json").read_text())
    simulated = _track_seconds(out / "track.csv")
    return {
        "report": report,
        "cpu": by_name,
        "wall": wall,
        "simulated": simulated,
        "whole_factor": None if simulated is None else simulated / wall,
        "load": load,
        "timeline": _timeline(out / "runner.log"),
    }


def _print_run(label: str, i: int, run: dict[str, object]) -> None:
    report = run["report"]
    assert isinstance(report, dict)
    cpu = run["cpu"]
    assert isinstance(cpu, dict)
    whole = run["whole_factor"]
    print(
        f"{label}run {i} (load {run['load']}): {report['exit_reason']}, targets {report['targets_reached']}/"
        f"{report['targets_total']}, collisions {report['collisions']}; whole command {run['wall']:.2f} s wall for "
        f"{run['simulated']} s simulated = {whole if whole is None else round(whole)}x; in-mission "
        f"{report.get('realtime_factor')}x"
    )
    print("  CPU s: " + ", ".join(f"{k} {v:.2f}" for k, v in cpu.items()) + f"; all {sum(cpu.values()):.2f}")
    timeline = run["timeline"]
    assert isinstance(timeline, list)
    if timeline:
        print("  timeline (wall s, runner thread / process CPU s): "
              + ", ".join(f"{what} {t:.2f} ({main:.2f}/{proc:.2f})" for what, t, main, proc in timeline))  # fmt: skip


def _summary(label: str, runs: list[dict[str, object]]) -> None:
    def med(values: list[float]) -> str:
        return f"{statistics.median(values):.2f} ({min(values):.2f}-{max(values):.2f})" if values else "-"

    walls = [float(r["wall"]) for r in runs]  # type: ignore[arg-type]
    whole = [float(r["whole_factor"]) for r in runs if r["whole_factor"] is not None]  # type: ignore[arg-type]
    mission = [
        float(r["report"]["realtime_factor"])  # type: ignore[index]
        for r in runs
        if isinstance(r["report"].get("realtime_factor"), int | float)  # type: ignore[attr-defined]
    ]
    print(f"{label}median (min-max) over {len(runs)} run(s): whole command {med(walls)} s wall, {med(whole)}x; "
          f"in-mission {med(mission)}x")  # fmt: skip
    names: list[str] = []
    for r in runs:
        names += [n for n in r["cpu"] if n not in names]  # type: ignore[attr-defined]
    parts = [f"{n} {med([float(r['cpu'].get(n, 0.0)) for r in runs])}" for n in names]  # type: ignore[attr-defined]
    total = [sum(r["cpu"].values()) for r in runs]  # type: ignore[attr-defined]
    print(f"{label}  CPU s: " + ", ".join(parts) + f"; all {med(total)}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=1, help="runs (with --compare: pairs)")
    parser.add_argument("--plots", action="store_true", help="draw the figures (the whole command as a user runs it)")
    parser.add_argument("--compare", type=Path, help="another checkout of the project: A/B runs interleaved")
    parser.add_argument(
        "--a-args", default="", help="extra nsb-run options for A (A/B on this checkout without --compare)"
    )
    parser.add_argument("--b-args", default="", help="extra nsb-run options for B")
    parser.add_argument("--seed", type=int)
    parser.add_argument("--world")
    parser.add_argument("--plan")
    parser.add_argument("--keep", type=Path, help="keep the outputs here instead of a temporary directory")
    args = parser.parse_args()
    variants: list[tuple[str, Path | None, list[str]]] = [("", None, shlex.split(args.b_args))]
    if args.compare is not None or args.a_args or args.b_args:
        a_tree = args.compare.resolve() if args.compare is not None else HERE
        variants = [("A ", a_tree, shlex.split(args.a_args)), ("B ", HERE, shlex.split(args.b_args))]
        print(f"A = {a_tree} {args.a_args}, B = {HERE} {args.b_args}")
    results: dict[str, list[dict[str, object]]] = {label: [] for label, _, _ in variants}
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.runs):
            for label, tree, extra in variants:
                out = (args.keep or Path(tmp)) / f"run{i}{label.strip()}"
                run = one_run(args, tree, out, extra)
                results[label].append(run)
                _print_run(label, i, run)
    for label, runs in results.items():
        _summary(label, runs)
    return 0


if __name__ == "__main__":
    sys.exit(main())
