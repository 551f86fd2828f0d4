"""Benchmark: one full control period (supervisor + NSB with the Echo Park fences + maneuvering).

Replays states recorded from a kinematic Echo Park run (so the supervisor, avoidance, the route's corners
and station keeping all take their turn) through ``guidance.control_step``, with the route layer run
after each step as the companion runs it, and prints the median and percentiles of the time per call,
the route planning time separately (it never runs inside the control period), and the load average
(the cores are shared: compare runs at a similar load). Target: <= 20 us median in CPython.

The periods are also reported by situation: *near a zone* when the vessel is within the barrier's band
of some zone's buffered edge (the zone tasks must be evaluated: ``constraint_if_near`` with the full
buffers), else *open water*.

    .venv/bin/python scripts/bench_guidance.py [--periods N] [--repeat R] [--param NAME=VALUE]...
"""

from __future__ import annotations

import argparse
import gc
import json
import statistics
import time
from importlib.resources import files

from guidance import GuidanceParams, Mission, VesselState, control_step, initial_memory
from guidance.kinematic import KinematicBoat, mission_from_layout, run_closed_loop
from guidance.route import RouteFollower, follow_route
from guidance.tasks import tasks_for_zones
from params import ParamValues
from params.definitions import PARAMS


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--periods", type=int, default=3000, help="control periods replayed per repeat")
    parser.add_argument("--repeat", type=int, default=5, help="repeats (the median of all calls is reported)")
    parser.add_argument(
        "--param", action="append", default=[], help="override a parameter, NAME=VALUE (e.g. SUP_ROUTE=0)"
    )
    args = parser.parse_args()
    overrides = {k.strip(): float(v) for k, _, v in (p.partition("=") for p in args.param)}
    layout = json.loads((files("mavlink_sim") / "scenarios" / "echo_park" / "layout.json").read_text())
    mission = mission_from_layout(layout)
    params = GuidanceParams.from_values(ParamValues(PARAMS, overrides))
    states = _states(mission, params, layout["start"], args.periods)
    zone_tasks = tasks_for_zones(mission.zones, params.nsb)
    near = [any(t.constraint_if_near(s.north_m, s.east_m) is not None for t in zone_tasks) for s in states]
    load = _loadavg()
    samples: list[float] = []
    by_situation: dict[bool, list[float]] = {False: [], True: []}
    gc.disable()  # as timeit does: collector pauses are not the control step's cost
    clock = time.perf_counter_ns
    plans: list[float] = []
    builds: list[float] = []
    for _ in range(args.repeat):
        memory = initial_memory()
        follower = RouteFollower(params)  # planning runs after each step, outside the timed call
        for state, is_near in zip(states, near, strict=True):
            t0 = clock()
            out = control_step(state, mission, params, memory, route=follower.route)
            t1 = clock()
            memory = out.memory
            samples.append((t1 - t0) / 1000.0)
            by_situation[is_near].append((t1 - t0) / 1000.0)
            before = follower.plans
            t2 = clock()
            memory = follow_route(follower, state, mission, memory, out.internals)
            t3 = clock()
            if follower.plans > before:
                (plans if builds else builds).append((t3 - t2) / 1e6)
    samples.sort()
    n = len(samples)
    print(f"control_step (Echo Park: {len(mission.targets)} targets, {len(mission.zones)} zones), {n} calls")
    print(
        f"  median {statistics.median(samples):.1f} us   p10 {samples[n // 10]:.1f} us   "
        f"p90 {samples[9 * n // 10]:.1f} us   p99 {samples[99 * n // 100]:.1f} us"
    )
    for label, is_near in (("open water", False), ("near a zone", True)):
        part = sorted(by_situation[is_near])
        if part:
            k = len(part)
            print(
                f"  {label:12s} {k / n:4.0%} of the periods: median {statistics.median(part):.1f} us   "
                f"p90 {part[9 * k // 10]:.1f} us"
            )
    plans.sort()
    if plans:
        print(
            f"route planning (after the step, not in it): {len(plans)} plans, "
            f"median {statistics.median(plans):.2f} ms, "
            f"p99 {plans[99 * len(plans) // 100]:.2f} ms, max {plans[-1]:.2f} ms; free water and visibility graph "
            f"built once per zone set: {builds[0]:.1f} ms"
        )
    print(f"  load average (1, 5, 15 min) before / after: {load} / {_loadavg()}  (other work shares the cores)")
    return 0


def _states(mission: Mission, params: GuidanceParams, start: list[float], periods: int) -> list[VesselState]:
    """About ``periods`` states along a kinematic closed-loop run of the whole mission."""
    run = run_closed_loop(mission, params, KinematicBoat(0.0, start[0], start[1], start[2]), max_time_s=1400.0)
    stride = max(1, len(run.track) // periods)
    states = []
    for a, b in zip(run.track[::stride], run.track[stride::stride], strict=False):
        dt = b.time_s - a.time_s
        vn, ve = (b.north_m - a.north_m) / dt, (b.east_m - a.east_m) / dt
        states.append(VesselState(a.time_s, a.north_m, a.east_m, vn, ve, a.heading_rad, 0.01))
    return states


def _loadavg() -> str:
    """The machine's load average (Linux ``/proc/loadavg``), or "n/a"."""
    try:
        with open("/proc/loadavg", encoding="ascii") as f:
            return " ".join(f.read().split()[:3])
    except OSError:
        return "n/a"


if __name__ == "__main__":
    raise SystemExit(main())
