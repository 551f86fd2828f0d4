#!/usr/bin/env python3
"""Benchmark: Echo Park end to end in lockstep (nsb-run), realtime factor and wall time.

Usage: .venv/bin/python scripts/bench_run.py [--runs N] [--world FILE --plan FILE] [--keep DIR]

Runs ``python -m mavlink_sim.runner --lockstep --quiet --no-plots`` (simulator, companion and the MAVSDK
ground station as three processes, every message over loopback UDP), N times (default 1), and prints the
report's realtime factor (simulated mission time over wall time, from mission start to stop), the wall time
and the outcome. Target: >= 100x on a 2-core machine (aim 200x). While it runs, the CPU time of each process
is sampled from /proc/<pid>/stat, and a breakdown is printed so a slow run shows where the time went.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TICK = os.sysconf("SC_CLK_TCK")


def _cpu_s(pid: int) -> float | None:
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / TICK  # utime + stime


def _children(pid: int) -> list[int]:
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            if ppid == pid:
                out.append(int(entry.name))
    return out


def _name(pid: int) -> str:
    try:
        argv = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    except OSError:
        return str(pid)
    for i, arg in enumerate(argv):
        if arg == b"-m" and i + 1 < len(argv):
            return argv[i + 1].decode()
    return argv[0].decode() if argv else str(pid)


def one_run(world: str | None, plan: str | None, out: Path) -> tuple[dict[str, object], dict[str, float], float]:
    argv = [sys.executable, "-m", "mavlink_sim.runner", "--lockstep", "--quiet", "--no-plots", "--out", str(out)]
    if world:
        argv += ["--world", world]
    if plan:
        argv += ["--plan", plan]
    wall0 = time.monotonic()
    runner = subprocess.Popen(argv)
    cpu: dict[int, float] = {}
    names: dict[int, str] = {runner.pid: "runner (MAVSDK GCS)"}
    while runner.poll() is None:
        for pid in [runner.pid, *_children(runner.pid)]:
            names.setdefault(pid, _name(pid))
            value = _cpu_s(pid)
            if value is not None:
                cpu[pid] = value
        time.sleep(0.25)
    wall = time.monotonic() - wall0
    report = json.loads((out / "report.json").read_text())
    return report, {names[pid]: seconds for pid, seconds in cpu.items()}, wall


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=1)
    parser.add_argument("--world")
    parser.add_argument("--plan")
    parser.add_argument("--keep", type=Path, help="keep the outputs here instead of a temporary directory")
    args = parser.parse_args()
    factors, walls = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.runs):
            out = (args.keep or Path(tmp)) / f"run{i}"
            report, cpu, wall = one_run(args.world, args.plan, out)
            factor = report.get("realtime_factor")
            print(
                f"run {i}: {report['exit_reason']}, targets {report['targets_reached']}/{report['targets_total']}, "
                f"collisions {report['collisions']}, mission {report['mission_time_s']} s simulated, "
                f"realtime factor {factor}x (mission phase), overall {report.get('realtime_factor_overall')}x, "
                f"nsb-run wall {wall:.1f} s"
            )
            if isinstance(factor, int | float):
                factors.append(float(factor))
            walls.append(wall)
            total = sum(cpu.values())
            print("  CPU seconds by process: " + ", ".join(f"{k} {v:.1f}" for k, v in sorted(cpu.items())))
            if not isinstance(factor, int | float) or factor < 100.0:
                busiest = max(cpu, key=lambda k: cpu[k]) if cpu else "?"
                print(
                    f"  hint: below 100x; {total:.1f} CPU s over {wall:.1f} s wall on {os.cpu_count()} cores; "
                    f"the busiest process is {busiest}"
                )
    if factors:
        median = statistics.median(factors)
        print(f"realtime factor median {median:.0f}x over {len(factors)} run(s) (target >= 100x, aim 200x)")
    print(f"wall time median {statistics.median(walls):.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
