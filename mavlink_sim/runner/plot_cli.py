"""``nsb-plot FILE.tlog``: the run's figures from a flight log (real boat or simulator).

Position comes from the autopilot's GLOBAL_POSITION_INT, converted to local north/east metres with pyproj
about the world's origin (``--world``), else the log's HOME_POSITION, else its first position. Targets,
safety zones, the keep-in fence (the operator's shore line) and the restore point (first rally point, else
home) come from ``--plan`` when given, else from the mission, fence and rally items seen in the log (an
upload or download passing through the companion); the true obstacles and shore only with ``--world``.
The figures go to ``FILE_plots/`` beside the log unless ``--out`` says otherwise.
Exit status 0 figures written, 2 bad input (the message names the file and the reason).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from mavlink_sim.geodesy import LocalFrame
from mavlink_sim.runner.plan import PlanError, load_plan
from mavlink_sim.runner.plots import MapLayers, PathData, draw_figures
from mavlink_sim.runner.scenario import plan_layers
from mavlink_sim.runner.tlog_read import FlightLog, TlogError, read_tlog
from mavlink_sim.world import CircleObstacle, PolygonObstacle, World, WorldError, load_world

__all__ = ["build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    """The command-line parser."""
    parser = argparse.ArgumentParser(
        prog="nsb-plot",
        description=(
            "Draw the paper's figures from a .tlog: path over the map with targets and safety zones, desired vs "
            "measured speed (U_NSB, U), desired vs measured heading (CHI_NSB, CHI) and heading error (E_CHI), "
            "for the first 300 s and the whole mission."
        ),
    )
    parser.add_argument("tlog", type=Path, help="flight log (.tlog)")
    parser.add_argument("--plan", type=Path, help="QGroundControl .plan for targets and safety zones")
    parser.add_argument("--world", type=Path, help="world.toml for the true obstacles, shore and local origin")
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        help="output directory (default: FILE_plots beside the log, e.g. out/companion_plots)",
    )
    return parser


def _log_layers(log: FlightLog, frame: LocalFrame) -> MapLayers:
    targets = tuple((seq, *frame.to_local(lat, lon)) for seq, lat, lon in log.targets)
    circles = tuple((*frame.to_local(lat, lon), r, inc) for lat, lon, r, inc in log.fence_circles)
    polygons = tuple((tuple(frame.to_local(a, b) for a, b in v), inc) for v, inc in log.fence_polygons)
    restore_ll = log.rally[0] if log.rally else log.home
    restore = frame.to_local(*restore_ll) if restore_ll is not None else None
    return MapLayers(targets=targets, zone_circles=circles, zone_polygons=polygons, restore=restore)


def _with_world(layers: MapLayers, world: World | None) -> MapLayers:
    if world is None:
        return layers
    return MapLayers(
        targets=layers.targets,
        zone_circles=layers.zone_circles,
        zone_polygons=layers.zone_polygons,
        obstacle_circles=tuple(
            (o.name, o.north_m, o.east_m, o.radius_m) for o in world.obstacles if isinstance(o, CircleObstacle)
        ),
        obstacle_polygons=tuple((o.name, o.points) for o in world.obstacles if isinstance(o, PolygonObstacle)),
        shore=world.shore,
        restore=layers.restore,
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``nsb-plot``; returns the exit status."""
    args = build_parser().parse_args(argv)
    try:
        log = read_tlog(args.tlog)
        world = load_world(args.world) if args.world is not None else None
        plan = load_plan(args.plan) if args.plan is not None else None
    except (TlogError, WorldError, PlanError) as exc:
        print(f"nsb-plot: {exc}", file=sys.stderr)
        return 2
    if world is not None:
        origin = (world.origin_lat_deg, world.origin_lon_deg)
    elif log.home is not None:
        origin = log.home
    elif len(log.lat_deg):
        origin = (float(log.lat_deg[0]), float(log.lon_deg[0]))
    else:
        print(f"nsb-plot: {args.tlog}: no HOME_POSITION or GLOBAL_POSITION_INT, and no --world", file=sys.stderr)
        return 2
    frame = LocalFrame(*origin)
    layers = plan_layers(plan, frame) if plan is not None else _log_layers(log, frame)
    layers = _with_world(layers, world)
    path = None
    if len(log.lat_deg):
        local = np.array([frame.to_local(float(a), float(b)) for a, b in zip(log.lat_deg, log.lon_deg, strict=True)])
        path = PathData(log.position_t_s, local[:, 0].copy(), local[:, 1].copy(), "logged position")
    if log.mission_start_s is not None:
        t0 = log.mission_start_s
    elif len(log.position_t_s):
        t0 = float(log.position_t_s[0])
    else:
        t0 = min((float(s.t_s[0]) for s in log.named.values() if len(s.t_s)), default=0.0)
    try:
        out = args.out if args.out is not None else args.tlog.parent / f"{args.tlog.stem}_plots"
        written = draw_figures(out, layers, path, log.named, t0_s=t0, title=args.tlog.stem)
    except OSError as exc:
        print(f"nsb-plot: {out}: {exc}", file=sys.stderr)
        return 2
    if not written:
        print(f"nsb-plot: {args.tlog}: nothing to draw (no position, no NAMED_VALUE_FLOAT)", file=sys.stderr)
        return 2
    for path_written in written:
        print(path_written)
    return 0


if __name__ == "__main__":
    sys.exit(main())
