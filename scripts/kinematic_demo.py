"""Fly the Echo Park mission with the kinematic boat (no MAVLink) and draw the path.

Reads the scenario's ``layout.json`` (targets, fence circles and polygon as exclusion zones, the
inclusion polygon, the rally point as the restore point), runs ``guidance.control_step`` in closed
loop with a unicycle model, prints a summary and writes ``out/kinematic_echo_park.png``.
Exit status 0 only if every target was reached, nothing was hit and the restore point was held.

    .venv/bin/python scripts/kinematic_demo.py [--out DIR] [--drift-north M_S] [--drift-east M_S]
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from importlib.resources import files
from pathlib import Path
from typing import Any

import matplotlib as mpl

mpl.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.patches import Circle, Polygon

from guidance import CircleZone, EventKind, GuidanceParams, Mission, PolygonZone
from guidance.kinematic import (
    KinematicBoat,
    KinematicLimits,
    RunResult,
    TrueObstacles,
    mission_from_layout,
    obstacles_from_layout,
    run_closed_loop,
    zone_penetration_m,
)
from params import ParamValues
from params.definitions import PARAMS


def _en(points: Sequence[Sequence[float]]) -> list[tuple[float, float]]:
    """(north, east) pairs -> (east, north) for plotting with east to the right."""
    return [(float(p[1]), float(p[0])) for p in points]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out", help="directory for the figure (default: out)")
    parser.add_argument("--drift-north", type=float, default=0.0, help="constant drift north, m/s")
    parser.add_argument("--drift-east", type=float, default=0.0, help="constant drift east, m/s")
    args = parser.parse_args()

    layout = json.loads((files("mavlink_sim") / "scenarios" / "echo_park" / "layout.json").read_text("utf-8"))
    mission = mission_from_layout(layout)
    params = GuidanceParams.from_values(ParamValues(PARAMS))
    walls = obstacles_from_layout(layout)
    start = layout["start"]
    result = run_closed_loop(
        mission,
        params,
        KinematicBoat(0.0, float(start[0]), float(start[1]), float(start[2])),
        limits=KinematicLimits(drift_n_m_s=args.drift_north, drift_e_m_s=args.drift_east),
        obstacles=walls,
        max_time_s=4000.0,
    )
    reached = len(result.memory.visited)
    total = len(mission.targets)
    collided = result.min_clearance_m <= 0.0
    hold_ok = result.restore_reached and result.max_hold_distance_m <= params.supervisor.hold_radius_m
    print(f"kinematic Echo Park: targets reached {reached}/{total}, skipped {len(result.memory.skipped)}")
    print(f"  min clearance to true obstacles/shore {result.min_clearance_m:.2f} m ({result.min_clearance_name})")
    escapes, episodes = len(result.kinds(EventKind.ESCAPE_ON)), len(result.kinds(EventKind.AVOIDANCE_ON))
    print(f"  escapes {escapes}, avoidance episodes {episodes}")
    print(
        f"  restore reached: {result.restore_reached}, max distance while held {result.max_hold_distance_m:.2f} m "
        f"(hold radius {params.supervisor.hold_radius_m:g} m)"
    )
    margin = params.nsb.shore_margin_m
    depth, zone = max(zone_penetration_m(mission, margin, p.north_m, p.east_m) for p in result.track)
    print(f"  max safety-zone penetration {depth:.2f} m ({zone or '-'})")
    print(f"  simulated time {result.time_s:.0f} s")

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    figure = out / "kinematic_echo_park.png"
    _plot(figure, layout, mission, walls, result, drift=(args.drift_north, args.drift_east))
    print(f"  figure: {figure}")
    ok = reached == total and not collided and hold_ok and not result.nan_command
    return 0 if ok else 1


def _plot(
    figure: Path,
    layout: dict[str, Any],
    mission: Mission,
    walls: TrueObstacles,
    result: RunResult,
    *,
    drift: tuple[float, float],
) -> None:
    start = layout["start"]
    reached, total = len(result.memory.visited), len(mission.targets)
    fig, ax = plt.subplots(figsize=(7, 12))
    if layout.get("shore"):
        ax.add_patch(Polygon(_en(layout["shore"]), closed=True, fill=False, color="saddlebrown", lw=2, label="shore"))
    for zone in mission.zones:
        if isinstance(zone, CircleZone):
            ax.add_patch(Circle((zone.east_m, zone.north_m), zone.radius_m, fill=False, ls="--", color="tab:orange"))
        elif isinstance(zone, PolygonZone):
            style = {"color": "tab:green", "ls": ":"} if zone.inclusion else {"color": "tab:orange", "ls": "--"}
            ax.add_patch(Polygon(_en(zone.vertices_ne_m), closed=True, fill=False, **style))
    for _name, n, e, r in walls.circles:
        ax.add_patch(Circle((e, n), r, color="dimgray"))
    for _name, vertices in walls.polygons:
        ax.add_patch(Polygon(_en(vertices), closed=True, color="dimgray"))
    ax.plot([p.east_m for p in result.track], [p.north_m for p in result.track], color="tab:blue", lw=1, label="path")
    esc = [p for p in result.track if p.escape]
    if esc:
        ax.plot([p.east_m for p in esc], [p.north_m for p in esc], ".", color="tab:red", ms=2, label="escape")
    done = result.memory.visited
    for t in mission.targets:
        ax.plot(t.east_m, t.north_m, "x" if t.seq in done else "o", color="black" if t.seq in done else "red", ms=6)
        ax.annotate(str(t.seq), (t.east_m, t.north_m), textcoords="offset points", xytext=(3, 3), fontsize=7)
    ax.plot(mission.restore_east_m, mission.restore_north_m, "*", color="tab:purple", ms=12, label="restore")
    ax.plot(start[1], start[0], "s", color="tab:blue", ms=6, label="start")
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.set_title(
        f"Echo Park, kinematic: {reached}/{total} targets, min clearance {result.min_clearance_m:.1f} m"
        + ("" if drift == (0.0, 0.0) else ", drift")
    )
    ax.legend(loc="lower right", fontsize=8)
    fig.savefig(figure, dpi=120, bbox_inches="tight")
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
