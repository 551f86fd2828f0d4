"""Benchmark: the simulator's physics alone (Boat.advance at the 0.01 s step), in multiples of real time.

Usage: ``.venv/bin/python scripts/bench_physics.py [--seconds S] [--repeat N]``. Runs the Echo Park world
(wind with gusts, five obstacles and the shore) and open water, steering so the boat keeps turning, and prints
the median and best speed-up over real time and the cost of one physics step.
"""

from __future__ import annotations

import argparse
import statistics
import time
from importlib import resources

from mavlink_sim.boat import Boat
from mavlink_sim.world import World, load_world
from params.vessels import vessel


def run(world: World, seconds: float) -> float:
    boat = Boat(world, vessel(world.vessel_profile), seed=1)
    boat.set_inputs(0.6, 0.5, 0.2)
    frames = round(seconds / 0.1)
    start = time.perf_counter()
    for k in range(frames):
        if k % 100 == 0:
            boat.set_inputs(0.6, 0.5, -0.2 if (k // 100) % 2 else 0.2)
        boat.advance(0.1)
        _ = boat.truth
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=120.0, help="simulated seconds per run")
    parser.add_argument("--repeat", type=int, default=7, help="runs per case (median reported)")
    args = parser.parse_args()
    echo = load_world(str(resources.files("mavlink_sim") / "scenarios" / "echo_park" / "world.toml"))
    cases = {
        "echo_park (wind, shapes)": echo,
        "open water, calm": World("open", echo.origin_lat_deg, echo.origin_lon_deg, "qboat_i", 0.0, 0.0, 0.0),
    }
    steps = args.seconds / 0.01
    for label, world in cases.items():
        times = [run(world, args.seconds) for _ in range(args.repeat)]
        median = statistics.median(times)
        print(
            f"{label:26s} physics alone: median {args.seconds / median:7.0f}x real time "
            f"(best {args.seconds / min(times):.0f}x), {median / steps * 1e6:.2f} us per 0.01 s step "
            f"incl. a truth snapshot per 0.1 s"
        )


if __name__ == "__main__":
    main()
