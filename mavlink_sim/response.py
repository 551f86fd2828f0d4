"""Open-loop experiments without MAVLink: ``nsb-sim response`` and the model's known answers.

``nsb-sim response --vessel NAME --thrust-left N --thrust-right N [--rudder-deg X] --duration S --track FILE``
starts the hull at rest in open water (calm unless ``--world`` gives wind and current; the world's shapes are
ignored), holds the commanded thrusts (newtons, + forward) and rudder angle, writes the truth track CSV at
10 Hz and prints a one-line summary (final speed and yaw rate, time to 63 % of the final speed, steady
turning radius). Bad input exits with status 2 and ``"<where>: <key>: <reason>"``.

The functions :func:`straight_run`, :func:`spin_rate_rad_s`, :func:`cruise_thrust_n` and
:func:`turning_radius_m` are the experiments whose numbers are documented in :mod:`params.vessels`.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from mavlink_sim.boat import Boat, Truth
from mavlink_sim.geodesy import LocalFrame
from mavlink_sim.track import TrackWriter
from mavlink_sim.world import Current, Wind, World, WorldError, load_world
from params.vessels import VESSELS, VesselProfile

__all__ = [
    "cruise_thrust_n",
    "main_response",
    "open_water",
    "simulate",
    "spin_rate_rad_s",
    "straight_run",
    "turning_radius_m",
]

ECHO_PARK_ORIGIN = (34.0727, -118.2606)
SAMPLE_DT_S = 0.1


def open_water(profile: str, *, wind: Wind | None = None, current: Current | None = None) -> World:
    """A world without shapes, the hull at the origin heading north (calm unless told)."""
    return World(
        path="(open water)",
        origin_lat_deg=ECHO_PARK_ORIGIN[0],
        origin_lon_deg=ECHO_PARK_ORIGIN[1],
        vessel_profile=profile,
        start_north_m=0.0,
        start_east_m=0.0,
        start_heading_rad=0.0,
        wind=wind or Wind(),
        current=current or Current(),
    )


def simulate(
    profile: VesselProfile,
    thrust_left_n: float,
    thrust_right_n: float,
    rudder_rad: float,
    duration_s: float,
    *,
    world: World | None = None,
    seed: int = 0,
    boat: Boat | None = None,
) -> list[Truth]:
    """Hold the thrusts and rudder for ``duration_s`` and return the truth every 0.1 s (first row at the start)."""
    if boat is None:
        boat = Boat(world or open_water(profile.name), profile, seed)
    boat.set_thrust(thrust_left_n, thrust_right_n, rudder_rad)
    samples = [boat.truth]
    for _ in range(round(duration_s / SAMPLE_DT_S)):
        boat.advance(SAMPLE_DT_S)
        samples.append(boat.truth)
    return samples


def straight_run(profile: VesselProfile, duration_s: float = 60.0) -> tuple[float, float]:
    """Both thrusters at full forward from rest: ``(top_speed_m_s, time_to_63_percent_s)``."""
    samples = simulate(profile, profile.thrust_forward_max_n, profile.thrust_forward_max_n, 0.0, duration_s)
    return samples[-1].speed_m_s, _time_to_fraction(samples, 0.632)


def _time_to_fraction(samples: Sequence[Truth], fraction: float) -> float:
    final = samples[-1].speed_m_s
    for truth in samples:
        if truth.speed_m_s >= fraction * final:
            return truth.t_s
    return math.nan


def spin_rate_rad_s(profile: VesselProfile, duration_s: float = 60.0) -> float:
    """Steady yaw rate with full reverse thrust on one side and the same thrust forward on the other."""
    t = profile.thrust_reverse_max_n
    return simulate(profile, t, -t, 0.0, duration_s)[-1].r_rad_s


def cruise_thrust_n(profile: VesselProfile, speed_m_s: float) -> float:
    """Thrust per thruster that holds ``speed_m_s`` on a straight course in calm water (from the damping)."""
    drag = -(profile.surge_damping_n_s_m + profile.surge_damping_quadratic_n_s2_m2 * speed_m_s) * speed_m_s
    return 0.5 * drag


def turning_radius_m(
    profile: VesselProfile, rudder_rad: float, speed_m_s: float = 1.0, *, differential_n: float = 0.0
) -> tuple[float, float]:
    """Steady turn entered from a straight cruise at ``speed_m_s``: ``(radius_m, speed_in_turn_m_s)``.

    The cruise thrust is held; ``rudder_rad`` and an optional thrust difference (``+differential_n`` on the
    left, ``-differential_n`` on the right) are applied after 40 s; the radius is the mean speed over
    ground divided by the mean yaw rate over the last 20 s of a 100 s turn.
    """
    thrust = cruise_thrust_n(profile, speed_m_s)
    boat = Boat(open_water(profile.name), profile, 0)
    simulate(profile, thrust, thrust, 0.0, 40.0, boat=boat)
    samples = simulate(profile, thrust + differential_n, thrust - differential_n, rudder_rad, 100.0, boat=boat)
    tail = samples[-200:]
    speed = sum(t.speed_m_s for t in tail) / len(tail)
    rate = sum(t.r_rad_s for t in tail) / len(tail)
    return (abs(speed / rate) if rate != 0.0 else math.inf), speed


class _InputError(Exception):
    def __init__(self, key: str, reason: str) -> None:
        super().__init__(f"nsb-sim response: {key}: {reason}")


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="nsb-sim response",
        description="Open-loop response of a hull (no MAVLink): hold thrusts and rudder, write the truth track.",
    )
    parser.add_argument("--vessel", default="qboat_i", help=f"vessel profile ({', '.join(sorted(VESSELS))})")
    parser.add_argument("--thrust-left", type=float, required=True, metavar="N", help="left thrust, newtons (+ fwd)")
    parser.add_argument("--thrust-right", type=float, required=True, metavar="N", help="right thrust, newtons")
    parser.add_argument("--rudder-deg", type=float, default=0.0, metavar="X", help="rudder, deg (+ bow to starboard)")
    parser.add_argument("--duration", type=float, required=True, metavar="S", help="simulated seconds")
    parser.add_argument("--track", required=True, metavar="FILE", help="truth track CSV to write (10 Hz)")
    parser.add_argument("--world", metavar="FILE", help="world.toml for origin, wind and current (shapes ignored)")
    parser.add_argument("--seed", type=int, default=None, help="seed of the gusts (default: the world's)")
    return parser


def _check_inputs(args: argparse.Namespace, profile: VesselProfile) -> None:
    for key, value in (("--thrust-left", args.thrust_left), ("--thrust-right", args.thrust_right)):
        low, high = -profile.thrust_reverse_max_n, profile.thrust_forward_max_n
        if not math.isfinite(value) or not low <= value <= high:
            raise _InputError(key, f"{value:g} N is outside [{low:g}, {high:g}] N for {profile.name}")
    limit = math.degrees(profile.rudder_max_rad)
    if not math.isfinite(args.rudder_deg) or abs(args.rudder_deg) > limit + 1e-9:
        raise _InputError("--rudder-deg", f"{args.rudder_deg:g} deg is outside +-{limit:g} deg for {profile.name}")
    if not math.isfinite(args.duration) or args.duration <= 0.0 or args.duration > 86400.0:
        raise _InputError("--duration", f"{args.duration:g} s must be in (0, 86400]")


def main_response(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``nsb-sim response``; returns the exit status (0, or 2 on bad input)."""
    try:
        args = _parser().parse_args(list(argv) if argv is not None else None)
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else 2
    try:
        if args.vessel not in VESSELS:
            raise _InputError(
                "--vessel", f"unknown vessel profile {args.vessel!r} (known: {', '.join(sorted(VESSELS))})"
            )
        profile = VESSELS[args.vessel]
        _check_inputs(args, profile)
        world = open_water(profile.name)
        seed = 0
        if args.world is not None:
            loaded = load_world(args.world)
            world = replace(world, origin_lat_deg=loaded.origin_lat_deg, origin_lon_deg=loaded.origin_lon_deg)
            world = replace(world, wind=loaded.wind, current=loaded.current, path=loaded.path)
            seed = loaded.seed
        if args.seed is not None:
            seed = args.seed
        frame = LocalFrame(world.origin_lat_deg, world.origin_lon_deg)
        try:
            writer = TrackWriter(args.track)
        except OSError as exc:
            print(f"{args.track}: (file): {exc.strerror or exc}", file=sys.stderr)
            return 2
    except (_InputError, WorldError) as exc:
        print(exc, file=sys.stderr)
        return 2
    boat = Boat(world, profile, seed)
    with writer:
        samples = simulate(
            profile, args.thrust_left, args.thrust_right, math.radians(args.rudder_deg), args.duration, boat=boat
        )
        for truth in samples:
            writer.write(truth, *frame.to_geodetic(truth.north_m, truth.east_m))
    final = samples[-1]
    radius = abs(final.speed_m_s / final.r_rad_s) if abs(final.r_rad_s) > 1e-6 else math.inf
    print(
        f"nsb-sim response: {profile.name} {args.duration:g} s: speed {final.speed_m_s:.3f} m/s, "
        f"yaw rate {math.degrees(final.r_rad_s):.2f} deg/s, 63 % of the final speed at "
        f"{_time_to_fraction(samples, 0.632):.1f} s, turning radius {radius:.2f} m, "
        f"{writer.rows} rows -> {Path(args.track)}"
    )
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main_response())
