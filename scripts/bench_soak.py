"""Soak: repeated Echo Park missions in lockstep for hours of simulated time; memory and speed per mission.

    .venv/bin/python scripts/bench_soak.py                 # 3 simulated hours
    .venv/bin/python scripts/bench_soak.py --hours 0.5 --json out/soak.json

The real simulator and companion (the processes ``nsb-run`` starts, in lockstep) and a MAVSDK ground station:
the Echo Park plan is uploaded once, then the operator starts the mission, waits for the companion's
"Restore reached", switches to HOLD and starts it again (ArduPilot restarts a completed mission from its first
item; the companion flies every target again), until the simulated time is reached. After each mission the
script samples each process's resident memory (VmRSS) and CPU time (/proc/PID/stat), and the wall time.

Pass: resident memory of each process grows by less than 5 MB from the end of the first mission (warm:
imports, caches and the route layer built) to the end of the last, and each process's CPU time per simulated
second over the last third of the missions is within 15 % of the first third's (no drift in the work per
frame: on a lockstep clock this is the latency; the wall time is printed too, but it follows the machine's
load); every mission reaches all its targets without contact. Exit 1 otherwise.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import statistics
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


import itertools

from mavlink_sim.runner.config import Launch, RunConfig
from mavlink_sim.runner.events import EventKind
from mavlink_sim.runner.gcs import GroundStation
from mavlink_sim.runner.scenario import load_scenario

ECHO_PARK = Path(__file__).resolve().parent.parent / "mavlink_sim" / "scenarios" / "echo_park"
MEMORY_GROWTH_MB = 5.0
DRIFT = 0.15


@dataclass
class Mission:
    """One mission of the soak, with the processes' state at its end."""

    index: int
    sim_end_s: float
    sim_s: float
    wall_s: float
    reached: int
    contacts: int
    rss_mb: dict[str, float]
    cpu_s: dict[str, float]


def _rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    raise RuntimeError(f"no VmRSS for {pid}")


def _cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime + stime


async def soak(hours: float, out_dir: Path) -> list[Mission]:
    world, plan = ECHO_PARK / "world.toml", ECHO_PARK / "mission.plan"
    scenario = load_scenario(world, plan)
    config = RunConfig(
        world_path=world,
        plan_path=plan,
        out_dir=out_dir,
        report_path=out_dir / "report.json",
        track_path=out_dir / "track.csv",
        tlog_path=out_dir / "companion.tlog",
        plots_dir=None,
        timeout_s=hours * 3600.0 + 3600.0,
    )
    launch = Launch.start(config)
    processes = {"nsb-sim": launch.sim, "nsb-companion": launch.companion}
    missions: list[Mission] = []
    try:
        async with GroundStation(f"udpin://127.0.0.1:{launch.gcs_port}") as gcs:
            for child in processes.values():
                await child.wait_ready(config.startup_timeout_s)
            await gcs.connect(config.startup_timeout_s)
            await gcs.upload_plan(config.plan_path, scenario.plan.mission_count)
            await gcs.wait_plan_synced(config.startup_timeout_s)
            events = gcs.events()
            await gcs.start_and_arm()
            while True:
                start_sim, start_wall = gcs.sim_time_s or 0.0, time.monotonic()
                reached = contacts = 0
                async for event in events:
                    if event.kind is EventKind.REACHED:
                        reached += 1
                    elif event.kind is EventKind.CONTACT:
                        contacts += 1
                    elif event.kind is EventKind.RESTORE:
                        break
                end_sim = gcs.sim_time_s or 0.0
                pids = {name: child.pid for name, child in processes.items()}
                mission = Mission(
                    len(missions) + 1,
                    round(end_sim, 1),
                    round(end_sim - start_sim, 1),
                    round(time.monotonic() - start_wall, 2),
                    reached,
                    contacts,
                    {name: round(_rss_mb(pid), 2) for name, pid in pids.items() if pid is not None},
                    {name: round(_cpu_s(pid), 2) for name, pid in pids.items() if pid is not None},
                )
                missions.append(mission)
                print(json.dumps(asdict(mission)), flush=True)
                if end_sim >= hours * 3600.0:
                    break
                await gcs.hold()
                await asyncio.sleep(0.5)
                for attempt in range(10):
                    try:
                        await gcs.start_mission()
                        break
                    except Exception:  # MAVSDK raises its own error types; a refusal is retried
                        if attempt == 9:
                            raise
                        await asyncio.sleep(0.5)
            await events.aclose()
    finally:
        await asyncio.gather(launch.companion.stop(), launch.sim.stop())
        launch.cleanup()
    return missions


def judge(missions: list[Mission], targets: int) -> list[str]:
    """What failed (empty: passed)."""
    failures = [
        f"mission {m.index}: {m.reached}/{targets} reached, {m.contacts} contacts"
        for m in missions
        if m.reached != targets or m.contacts
    ]
    if len(missions) < 3:
        return [*failures, f"only {len(missions)} missions: too few to judge growth and drift"]
    first, last = missions[0], missions[-1]
    for name, rss in last.rss_mb.items():
        if rss - first.rss_mb[name] >= MEMORY_GROWTH_MB:
            failures.append(f"{name}: resident memory {first.rss_mb[name]:.1f} -> {rss:.1f} MB")
    # CPU per simulated second of each mission after the first (the first carries the start-up)
    for name in last.cpu_s:
        rates = [(m.cpu_s[name] - p.cpu_s[name]) / m.sim_s for p, m in itertools.pairwise(missions)]
        third = max(1, len(rates) // 3)
        early, late = statistics.fmean(rates[:third]), statistics.fmean(rates[-third:])
        if late > early * (1.0 + DRIFT):
            failures.append(f"{name}: CPU per simulated second drifted {early * 1000:.2f} -> {late * 1000:.2f} ms")
    return failures


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--hours", type=float, default=3.0, help="simulated hours (default 3)")
    parser.add_argument("--json", type=Path, help="write the missions here too")
    args = parser.parse_args()
    started = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="nsb-soak-") as tmp:
        missions = asyncio.run(soak(args.hours, Path(tmp)))
    targets = len(load_scenario(ECHO_PARK / "world.toml", ECHO_PARK / "mission.plan").targets)
    failures = judge(missions, targets)
    print(
        "| mission | simulated s | wall s | targets | RSS MB sim / companion | CPU ms per simulated s sim / companion |"
    )
    print("|---|---|---|---|---|---|")
    previous: Mission | None = None
    for m in missions:
        rates = "start-up included"
        if previous is not None:
            sim, comp = ((m.cpu_s[n] - previous.cpu_s[n]) / m.sim_s * 1000.0 for n in ("nsb-sim", "nsb-companion"))
            rates = f"{sim:.2f} / {comp:.2f}"
        rss = f"{m.rss_mb['nsb-sim']:.2f} / {m.rss_mb['nsb-companion']:.2f}"
        print(f"| {m.index} | {m.sim_s:.0f} | {m.wall_s:.1f} | {m.reached}/{targets} | {rss} | {rates} |")
        previous = m
    total_sim = missions[-1].sim_end_s if missions else 0.0
    print(f"{len(missions)} missions, {total_sim / 3600:.2f} simulated h in {time.monotonic() - started:.0f} s wall")
    if args.json:
        args.json.write_text(json.dumps([asdict(m) for m in missions], indent=2))
    for failure in failures:
        print("FAIL:", failure)
    return 1 if failures else 0


if __name__ == "__main__":
    raise SystemExit(main())
