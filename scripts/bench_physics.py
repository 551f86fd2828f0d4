"""Benchmark: the simulator's physics alone (Boat.advance at the 0.01 s step), in multiples of real time.

Usage: ``.venv/bin/python scripts/bench_physics.py [--seconds S] [--repeat N] [--responses]``. Runs the Echo Park
world (wind with gusts, five obstacles and the shore) and open water, steering so the boat keeps turning, and
prints the median and best speed-up over real time and the cost of one physics step. ``--responses`` also prints
the open-loop numbers of every vessel profile (documented in params/vessels.py).
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
from importlib import resources

from mavlink_sim.boat import Boat
from mavlink_sim.response import cruise_thrust_n, spin_rate_rad_s, straight_run, turning_radius_m
from mavlink_sim.world import World, load_world
from params.vessels import VESSELS, vessel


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


def responses() -> None:
    for profile in VESSELS.values():
        top, t63 = straight_run(profile)
        cruise = cruise_thrust_n(profile, 1.0)
        print(
            f"{profile.name}: top speed {top:.3f} m/s, 63 % at {t63:.1f} s, {cruise:.2f} N per thruster for 1 m/s, "
            f"spin {math.degrees(spin_rate_rad_s(profile)):.2f} deg/s"
        )
        if profile.rudder_max_rad > 0.0:
            for deg in (10.0, 20.0, 35.0):
                radius, speed = turning_radius_m(profile, math.radians(deg))
                print(
                    f"  turning radius at 1 m/s, {deg:.0f} deg rudder: {radius:.2f} m (speed in turn {speed:.2f} m/s)"
                )
        else:
            for diff in (10.0, 20.0):
                radius, _ = turning_radius_m(profile, 0.0, differential_n=diff)
                print(f"  turning radius at 1 m/s, thrust +-{diff:.1f} N: {radius:.2f} m")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=120.0, help="simulated seconds per run")
    parser.add_argument("--repeat", type=int, default=7, help="runs per case (median reported)")
    parser.add_argument("--responses", action="store_true", help="also print the open-loop numbers")
    args = parser.parse_args()
    if args.responses:
        responses()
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
