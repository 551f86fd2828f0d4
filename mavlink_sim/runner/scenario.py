"""A scenario as the runner sees it: the world (simulator truth) and the plan (what the operator uploads).

Both files are checked here, before any process starts; a problem raises :class:`ScenarioError` naming the
file, the key and the reason (``nsb-run`` exits with status 2). The plan's geometry is converted to the
world's local frame with the simulator's own :class:`~mavlink_sim.geodesy.LocalFrame` (pyproj).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from mavlink_sim.geodesy import LocalFrame
from mavlink_sim.runner.config import default_plan, default_world
from mavlink_sim.runner.plan import ARDUPILOT_HOME_OFFSET, Plan, PlanError, load_plan
from mavlink_sim.runner.plots import MapLayers
from mavlink_sim.runner.report import Zone, ZoneCircle, ZonePolygon
from mavlink_sim.world import CircleObstacle, PolygonObstacle, World, WorldError, load_world

__all__ = [
    "Scenario",
    "ScenarioError",
    "default_plan",
    "default_world",
    "load_scenario",
    "plan_layers",
    "plan_zones",
]


class ScenarioError(ValueError):
    """A world or plan file that cannot be flown; ``str`` names the file, the key and the reason."""


@dataclass(frozen=True)
class Scenario:
    """A checked world + plan pair.

    Attributes
    ----------
    name
        The world file's directory name when the file is ``world.toml``, else the file's stem.
    world, plan
        The parsed files.
    frame
        The world's local frame (origin of ``north_m``/``east_m`` in the truth track).
    targets
        ``(seq, north_m, east_m)`` of the plan's targets in the world's frame.
    """

    name: str
    world: World
    plan: Plan
    frame: LocalFrame
    targets: tuple[tuple[int, float, float], ...]

    def zones(self) -> tuple[Zone, ...]:
        """The plan's fences in the world's frame (see :func:`plan_zones`)."""
        return plan_zones(self.plan, self.frame)

    def restore(self) -> tuple[float, float]:
        """The restore point in the world's frame: the first rally point, else the plan's home."""
        return self.frame.to_local(*(self.plan.rally[0] if self.plan.rally else self.plan.home[:2]))

    def layers(self) -> MapLayers:
        """Map layers for the figures: plan zones and targets plus the world's true shapes."""
        base = plan_layers(self.plan, self.frame)
        circles = tuple(
            (o.name, o.north_m, o.east_m, o.radius_m) for o in self.world.obstacles if isinstance(o, CircleObstacle)
        )
        polygons = tuple((o.name, o.points) for o in self.world.obstacles if isinstance(o, PolygonObstacle))
        return MapLayers(
            targets=base.targets,
            zone_circles=base.zone_circles,
            zone_polygons=base.zone_polygons,
            obstacle_circles=circles,
            obstacle_polygons=polygons,
            shore=self.world.shore,
            restore=base.restore,
        )


def plan_layers(plan: Plan, frame: LocalFrame) -> MapLayers:
    """The plan's targets, zones and restore point (first rally point, else home) in ``frame``."""
    targets = tuple((t.seq, *frame.to_local(t.lat_deg, t.lon_deg)) for t in plan.targets)
    circles = tuple((*frame.to_local(c.lat_deg, c.lon_deg), c.radius_m, c.inclusion) for c in plan.circles)
    polygons = tuple((tuple(frame.to_local(lat, lon) for lat, lon in p.vertices), p.inclusion) for p in plan.polygons)
    restore_ll = plan.rally[0] if plan.rally else plan.home[:2]
    return MapLayers(
        targets=targets,
        zone_circles=circles,
        zone_polygons=polygons,
        restore=frame.to_local(*restore_ll),
    )


def plan_zones(plan: Plan, frame: LocalFrame) -> tuple[Zone, ...]:
    """The plan's fences in ``frame``, named as the companion names them (``companion/mission_sync.py``).

    The fence items reach the vehicle as every polygon's vertices (file order) then every circle
    (:mod:`mavlink_sim.plan`); the companion calls a circle ``circle <seq>`` (``keep-in circle <seq>``),
    ``seq`` being its fence item number, and a polygon ``polygon <k>`` (``keep-in <k>``), ``k`` counting
    every polygon from 1.
    """
    zones: list[Zone] = []
    for k, polygon in enumerate(plan.polygons, start=1):
        vertices = tuple(frame.to_local(lat, lon) for lat, lon in polygon.vertices)
        name = f"keep-in {k}" if polygon.inclusion else f"polygon {k}"
        zones.append(ZonePolygon(name, vertices, polygon.inclusion))
    seq = sum(len(p.vertices) for p in plan.polygons)
    for i, circle in enumerate(plan.circles):
        north, east = frame.to_local(circle.lat_deg, circle.lon_deg)
        name = f"keep-in circle {seq + i}" if circle.inclusion else f"circle {seq + i}"
        zones.append(ZoneCircle(name, north, east, circle.radius_m, circle.inclusion))
    return tuple(zones)


def scenario_name(world_path: Path) -> str:
    """``echo_park`` for ``.../echo_park/world.toml``, else the file's stem."""
    return world_path.parent.name if world_path.name == "world.toml" and world_path.parent.name else world_path.stem


def load_scenario(world_path: str | Path, plan_path: str | Path, home_offset: int = ARDUPILOT_HOME_OFFSET) -> Scenario:
    """Load and check both files.

    Raises
    ------
    ScenarioError
        Either file missing or malformed (the message names the file, the key and the reason), or a plan
        without targets.
    """
    world_path, plan_path = Path(world_path), Path(plan_path)
    try:
        world = load_world(world_path)
    except WorldError as exc:
        raise ScenarioError(str(exc)) from exc
    except FileNotFoundError:
        raise ScenarioError(f"{world_path}: file: not found") from None
    except OSError as exc:
        raise ScenarioError(f"{world_path}: file: cannot read: {exc}") from exc
    try:
        plan = load_plan(plan_path, home_offset)
    except PlanError as exc:
        raise ScenarioError(str(exc)) from exc
    if not plan.targets:
        raise ScenarioError(f"{plan_path}: mission.items: no NAV_WAYPOINT (16) item, nothing to fly")
    frame = LocalFrame(world.origin_lat_deg, world.origin_lon_deg)
    targets = tuple((t.seq, *frame.to_local(t.lat_deg, t.lon_deg)) for t in plan.targets)
    return Scenario(scenario_name(world_path), world, plan, frame, targets)
