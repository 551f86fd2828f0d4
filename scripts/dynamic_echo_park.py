"""Fly the Echo Park mission on the simulator's vessel dynamics (no MAVLink) and draw the path.

The closed loop a flight controller and the companion would make, without the wire:
``guidance.control_step`` runs at 10 Hz on what the flight controller would report (the fused
position and velocity of ``mavlink_sim.sensors.Sensors``, with its slowly varying GPS error, the
compass heading and the gyro yaw rate, as GLOBAL_POSITION_INT and ATTITUDE carry them), its thrusts
and rudder angle go to ``mavlink_sim.boat.Boat.set_thrust``, and the boat is advanced one period with
the Echo Park world's wind and gusts (``world.toml``, seeded). The mission comes from the scenario's
``layout.json`` as in ``scripts/kinematic_demo.py``.

It prints, per seed, the targets reached and skipped, contacts (``Boat.truth.contact``), the least
clearance to the true obstacles and shore, the deepest penetration of any safety zone (exclusion
zones, and the shore margin of the inclusion fence) by the true and by the estimated position, the
mission time, whether the restore point was held, and heading/speed tracking figures; it writes
``out/dynamic_echo_park.png`` for the first seed. Exit status 0 only if every seed reached every
target without contact and held the restore point.

    .venv/bin/python scripts/dynamic_echo_park.py [--seeds 1 2 3] [--out DIR] [--param NAME=VALUE]...
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from importlib.resources import files
from pathlib import Path
from typing import Any

import matplotlib as mpl

mpl.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.patches import Circle, Polygon

from guidance import (
    CircleZone,
    Event,
    EventKind,
    GuidanceMemory,
    GuidanceParams,
    Mission,
    PolygonZone,
    VesselState,
    control_step,
    initial_memory,
)
from guidance.geometry import wrap_to_pi
from guidance.kinematic import mission_from_layout, zone_penetration_m
from guidance.route import RouteFollower, follow_route
from mavlink_sim.boat import Boat
from mavlink_sim.sensors import NoiseFigures, Sensors
from mavlink_sim.world import World, load_world
from params import ParamValues
from params.definitions import PARAMS
from params.vessels import vessel

SCENARIO = files("mavlink_sim") / "scenarios" / "echo_park"
CONTROL_DT_S = 0.1


def echo_park() -> tuple[World, dict[str, Any], Mission]:
    """The Echo Park world, its parsed layout and the mission flown."""
    world = load_world(str(SCENARIO / "world.toml"))
    layout: dict[str, Any] = json.loads((SCENARIO / "layout.json").read_text("utf-8"))
    return world, layout, mission_from_layout(layout)


@dataclass
class Sample:
    """One control period of a dynamic run (truth and what guidance saw and asked for)."""

    t_s: float
    north_m: float
    east_m: float
    est_north_m: float
    est_east_m: float
    speed_m_s: float
    speed_desired_m_s: float
    course_error_rad: float
    yaw_rate_rad_s: float
    rudder_rad: float
    avoiding: bool
    escape: bool
    distance_m: float
    target_seq: int | None
    via: tuple[float, float] | None = None


@dataclass
class DynamicRun:
    """The result of :func:`run_dynamic`."""

    seed: int
    samples: list[Sample] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)
    memory: GuidanceMemory = field(default_factory=initial_memory)
    contact: str | None = None
    min_clearance_m: float = math.inf
    max_penetration_m: float = 0.0
    max_penetration_zone: str = ""
    max_penetration_t_s: float = 0.0
    max_est_penetration_m: float = 0.0
    max_est_penetration_zone: str = ""
    restore_reached: bool = False
    max_hold_distance_m: float = 0.0
    max_hold_truth_distance_m: float = 0.0
    mission_time_s: float | None = None
    nan_command: bool = False

    @property
    def time_s(self) -> float:
        """Simulated time flown."""
        return self.samples[-1].t_s if self.samples else 0.0

    def kinds(self, kind: EventKind) -> list[Event]:
        """The events of one kind."""
        return [e for e in self.events if e.kind is kind]

    def tracking(self) -> dict[str, float]:
        """Heading and speed tracking figures.

        Steady transit: after a target (or a route corner) is selected (or a zone task turned off), from the moment the
        course error first falls below 10 deg, while more than 12 m from the target with no zone task
        active and no escape. Returns the RMS and 95th-percentile course error there (deg), the mean
        U / U_NSB, the RMS yaw rate (deg/s), the rudder reversals per minute (a limit-cycle
        indicator), the worst course overshoot (deg) past chi_NSB in the 15 s after a turn of more
        than 45 deg comes within 10 deg, and the mean time (s) to bring such a turn within 10 deg.
        """
        steady: list[Sample] = []
        overshoot = 0.0
        settle: list[float] = []
        seq: int | None = None
        settled = False
        turn_sign = 0.0
        selected_at = settled_at = 0.0
        ten = math.radians(10.0)
        via: tuple[float, float] | None = None
        for s in self.samples:
            if s.target_seq != seq or s.via != via:
                # a new target, or the next corner of its route: chi_NSB steps, settle again
                seq, via, settled, selected_at = s.target_seq, s.via, False, s.t_s
                big = abs(s.course_error_rad) > math.radians(45.0) and not s.avoiding and not s.escape
                turn_sign = math.copysign(1.0, s.course_error_rad) if big else 0.0
            if s.avoiding or s.escape:
                # chi_NSB jumps when a zone task turns on or off: settle again afterwards
                settled, turn_sign = False, 0.0
                continue
            if not settled and abs(s.course_error_rad) < ten:
                settled, settled_at = True, s.t_s
                if turn_sign:
                    settle.append(s.t_s - selected_at)
            if not settled:
                continue
            if turn_sign and s.t_s - settled_at < 15.0:
                overshoot = max(overshoot, -turn_sign * math.degrees(s.course_error_rad))
            if s.distance_m > 12.0:
                steady.append(s)
        if not steady:
            return {}
        errors = sorted(abs(math.degrees(s.course_error_rad)) for s in steady)
        ratio = statistics.fmean(s.speed_m_s / s.speed_desired_m_s for s in steady if s.speed_desired_m_s > 0.2)
        reversals = 0
        previous = 0.0
        for s in steady:
            if abs(s.rudder_rad) > math.radians(2.0):
                if previous and math.copysign(1.0, s.rudder_rad) != previous:
                    reversals += 1
                previous = math.copysign(1.0, s.rudder_rad)
        minutes = len(steady) * CONTROL_DT_S / 60.0
        return {
            "course_err_rms_deg": math.sqrt(statistics.fmean(e * e for e in errors)),
            "course_err_p95_deg": errors[int(0.95 * (len(errors) - 1))],
            "speed_ratio": ratio,
            "yaw_rate_rms_deg_s": math.degrees(math.sqrt(statistics.fmean(s.yaw_rate_rad_s**2 for s in steady))),
            "rudder_reversals_per_min": reversals / minutes,
            "overshoot_deg": overshoot,
            "turn_time_s": statistics.fmean(settle) if settle else 0.0,
        }


def run_dynamic(
    world: World,
    mission: Mission,
    params: GuidanceParams,
    seed: int,
    *,
    max_time_s: float = 3000.0,
    hold_after_restore_s: float = 60.0,
    stop_after_reached: int | None = None,
    noise: NoiseFigures | None = None,
) -> DynamicRun:
    """Fly ``mission`` in ``world`` with the vessel dynamics and the sensors, guidance at 10 Hz.

    Parameters
    ----------
    world, mission, params
        The simulator's world, the guidance mission and parameters.
    seed
        Seed of the wind (``Boat``) and of the sensor noise (``Sensors``).
    max_time_s
        Give up after this much simulated time.
    hold_after_restore_s
        Keep flying this long after RESTORE_REACHED (station keeping check).
    stop_after_reached
        Stop as soon as this many targets are reached (short runs for tests).
    noise
        Sensor noise figures (default: the world's, ``world.sensor_noise``, as the simulator uses).

    Returns
    -------
    DynamicRun
    """
    boat = Boat(world, vessel(world.vessel_profile), seed)
    sensors = Sensors(world.sensors, seed, noise=world.sensor_noise if noise is None else noise)
    run = DynamicRun(seed)
    memory = initial_memory()
    follower = RouteFollower(params)  # the route layer, as the companion runs it
    margin = params.nsb.shore_margin_m
    reached_at: float | None = None
    while boat.t_s <= max_time_s:
        truth = boat.truth
        state = VesselState(*sensors.fc_state(truth))
        estimate = state  # the flight controller's estimate (position fields as Estimate names them)
        out = control_step(state, mission, params, memory, route=follower.route)
        memory = follow_route(follower, state, mission, out.memory, out.internals)
        run.events.extend(out.events)
        cmd = out.command
        if not all(math.isfinite(x) for x in (cmd.thrust_left_n, cmd.thrust_right_n, cmd.rudder_rad)):
            run.nan_command = True
        boat.set_thrust(cmd.thrust_left_n, cmd.thrust_right_n, cmd.rudder_rad)
        internals = out.internals
        run.min_clearance_m = min(run.min_clearance_m, truth.clearance_m)
        depth, zone = zone_penetration_m(mission, margin, truth.north_m, truth.east_m)
        if depth > run.max_penetration_m:
            run.max_penetration_m, run.max_penetration_zone = depth, zone
            run.max_penetration_t_s = truth.t_s
        depth, zone = zone_penetration_m(mission, margin, estimate.north_m, estimate.east_m)
        if depth > run.max_est_penetration_m:
            run.max_est_penetration_m, run.max_est_penetration_zone = depth, zone
        run.samples.append(
            Sample(
                truth.t_s,
                truth.north_m,
                truth.east_m,
                estimate.north_m,
                estimate.east_m,
                internals.speed_m_s,
                internals.speed_desired_m_s,
                internals.heading_error_rad,
                truth.r_rad_s,
                cmd.rudder_rad,
                internals.tasks_mask & 5 != 0,
                internals.escape,
                internals.distance_to_target_m,
                internals.target_seq,
                (internals.via_north_m, internals.via_east_m) if math.isfinite(internals.via_north_m) else None,
            )
        )
        if truth.contact is not None:
            run.contact = truth.contact
            break
        for event in out.events:
            if event.kind is EventKind.ALL_TARGETS_DONE and run.mission_time_s is None:
                run.mission_time_s = event.time_s
            if event.kind is EventKind.RESTORE_REACHED and reached_at is None:
                reached_at = event.time_s
                run.restore_reached = True
        if reached_at is not None:
            run.max_hold_distance_m = max(
                run.max_hold_distance_m,
                math.hypot(estimate.north_m - mission.restore_north_m, estimate.east_m - mission.restore_east_m),
            )
            run.max_hold_truth_distance_m = max(
                run.max_hold_truth_distance_m,
                math.hypot(truth.north_m - mission.restore_north_m, truth.east_m - mission.restore_east_m),
            )
            if truth.t_s - reached_at >= hold_after_restore_s:
                break
        if stop_after_reached is not None and len(memory.visited) >= stop_after_reached:
            break
        boat.advance(CONTROL_DT_S)
    run.memory = memory
    return run


def _summary(run: DynamicRun, n_targets: int, hold_radius_m: float) -> tuple[bool, str]:
    held = run.restore_reached and run.max_hold_distance_m <= hold_radius_m
    ok = len(run.memory.visited) == n_targets and run.contact is None and held and not run.nan_command
    track = run.tracking()
    mission_time = f"{run.mission_time_s:.0f} s" if run.mission_time_s is not None else "-"
    lines = [
        f"seed {run.seed}: targets reached {len(run.memory.visited)}/{n_targets}, skipped {len(run.memory.skipped)}, "
        f"contact {run.contact or 'none'}",
        f"  min clearance {run.min_clearance_m:.2f} m; max safety-zone penetration: truth "
        f"{run.max_penetration_m:.2f} m ({run.max_penetration_zone or '-'} at {run.max_penetration_t_s:.0f} s), "
        "estimate "
        f"{run.max_est_penetration_m:.2f} m ({run.max_est_penetration_zone or '-'})",
        f"  mission time {mission_time}; restore held {held} (max {run.max_hold_distance_m:.2f} m from the point "
        f"by the estimate, {run.max_hold_truth_distance_m:.2f} m truth); escapes {len(run.kinds(EventKind.ESCAPE_ON))}",
    ]
    if track:
        lines.append(
            "  steady transit: course error rms {course_err_rms_deg:.1f} deg, p95 {course_err_p95_deg:.1f} deg; "
            "U/U_NSB {speed_ratio:.2f}; yaw rate rms {yaw_rate_rms_deg_s:.1f} deg/s; rudder reversals "
            "{rudder_reversals_per_min:.1f}/min; worst overshoot {overshoot_deg:.1f} deg; "
            "turn time {turn_time_s:.1f} s".format(**track)
        )
    return ok, "\n".join(lines)


def _en(points: Sequence[Sequence[float]]) -> list[tuple[float, float]]:
    return [(float(p[1]), float(p[0])) for p in points]


def plot(figure: Path, layout: dict[str, Any], mission: Mission, run: DynamicRun) -> None:
    """Path (truth and estimate), safety zones, true obstacles, targets; speed and course error below."""
    fig = plt.figure(figsize=(12, 12))
    ax = fig.add_axes((0.05, 0.05, 0.5, 0.9))
    ax.add_patch(Polygon(_en(layout["shore"]), closed=True, fill=False, color="saddlebrown", lw=2))
    for zone in mission.zones:
        if isinstance(zone, CircleZone):
            ax.add_patch(Circle((zone.east_m, zone.north_m), zone.radius_m, fill=False, ls="--", color="tab:orange"))
        elif isinstance(zone, PolygonZone):
            style = {"color": "tab:green", "ls": ":"} if zone.inclusion else {"color": "tab:orange", "ls": "--"}
            ax.add_patch(Polygon(_en(zone.vertices_ne_m), closed=True, fill=False, **style))
    for o in layout["obstacles"]:
        ax.add_patch(Circle((o["east"], o["north"]), o["radius"], color="dimgray"))
    for _name, vertices in layout.get("polygons", ()):
        ax.add_patch(Polygon(_en(vertices), closed=True, color="dimgray"))
    s = run.samples
    ax.plot([p.east_m for p in s], [p.north_m for p in s], color="tab:blue", lw=1, label="path (truth)")
    ax.plot([p.est_east_m for p in s], [p.est_north_m for p in s], color="tab:cyan", lw=0.5, label="estimate")
    esc = [p for p in s if p.escape]
    if esc:
        ax.plot([p.east_m for p in esc], [p.north_m for p in esc], ".", color="tab:red", ms=2, label="escape")
    for t in mission.targets:
        done = t.seq in run.memory.visited
        ax.plot(t.east_m, t.north_m, "x" if done else "o", color="black" if done else "red", ms=6)
        ax.annotate(str(t.seq), (t.east_m, t.north_m), textcoords="offset points", xytext=(3, 3), fontsize=7)
    ax.plot(mission.restore_east_m, mission.restore_north_m, "*", color="tab:purple", ms=12, label="restore")
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.set_title(
        f"Echo Park, dynamic (seed {run.seed}): {len(run.memory.visited)}/{len(mission.targets)} targets, "
        f"min clearance {run.min_clearance_m:.1f} m"
    )
    ax.legend(loc="lower right", fontsize=8)
    times = [p.t_s for p in s]
    top = fig.add_axes((0.62, 0.55, 0.35, 0.38))
    top.plot(times, [p.speed_desired_m_s for p in s], label="U_NSB", lw=0.8)
    top.plot(times, [p.speed_m_s for p in s], label="U", lw=0.8)
    top.set_ylabel("speed [m/s]")
    top.legend(fontsize=8)
    bottom = fig.add_axes((0.62, 0.08, 0.35, 0.38))
    bottom.plot(times, [math.degrees(wrap_to_pi(p.course_error_rad)) for p in s], lw=0.6, label="e_chi")
    bottom.plot(times, [math.degrees(p.rudder_rad) for p in s], lw=0.6, label="rudder")
    bottom.set_xlabel("time [s]")
    bottom.set_ylabel("[deg]")
    bottom.legend(fontsize=8)
    fig.savefig(figure, dpi=110)
    plt.close(fig)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[2009, 1, 2], help="seeds to fly (default 2009 1 2)")
    parser.add_argument("--out", default="out", help="directory for the figure (default: out)")
    parser.add_argument("--param", action="append", default=[], help="override a parameter, NAME=VALUE")
    parser.add_argument("--no-plot", action="store_true", help="skip the figure")
    args = parser.parse_args()
    overrides: dict[str, float] = {}
    for item in args.param:
        name, _, value = item.partition("=")
        overrides[name.strip()] = float(value)
    params = GuidanceParams.from_values(ParamValues(PARAMS, overrides))
    world, layout, mission = echo_park()
    ok_all = True
    for index, seed in enumerate(args.seeds):
        run = run_dynamic(world, mission, params, seed)
        ok, text = _summary(run, len(mission.targets), params.supervisor.hold_radius_m)
        ok_all &= ok
        print(text, flush=True)
        if index == 0 and not args.no_plot:
            out = Path(args.out)
            out.mkdir(parents=True, exist_ok=True)
            figure = out / "dynamic_echo_park.png"
            plot(figure, layout, mission, run)
            print(f"  figure: {figure}")
    return 0 if ok_all else 1


if __name__ == "__main__":
    sys.exit(main())
