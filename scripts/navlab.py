"""Navigation lab: fly many generated scenarios of each kind on the vessel dynamics, judge them on the truth.

Issue 8's judge flies scenarios of the kinds below that we never see, so the guidance is tuned and
tested on *generated* instances of each kind (random sizes, positions, orientations, wind and current
directions, seeds), never on one layout. Each instance is a simulator world (true obstacles, shore,
wind, current; ``mavlink_sim.world.World``) plus the operator's mission (targets, exclusion zones a
margin around the obstacles, an inclusion fence a few metres inside the shore, a restore point).

The loop is ``scripts/dynamic_echo_park.py``'s (no MAVLink): guidance at 10 Hz on the flight
controller's fused estimate (standard GPS: a slowly varying error of 1.6 m per axis), the QBoat-I
dynamics, wind with gusts and current; the route layer (``guidance.route``) plans as the companion
does. The judge reads the truth: contacts (hull outline), the deepest entry into any exclusion zone or
outside the inclusion fence, the least clearance, targets reached, path against the straight tour,
restore error over the last 10 s.

    .venv/bin/python scripts/navlab.py [--kinds calm_islands u_pier ...] [--instances 3] [--param NAME=VALUE]

Goals (issue 8): no contact; every reachable target reached; entry <= 0.5 m calm, <= 1.0 m at Echo
Park's wind, <= 1.5 m with 2.5 m/s wind and 4.5 m/s gusts or 0.3 m/s current.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from guidance import (
    CircleZone,
    EventKind,
    GuidanceParams,
    Mission,
    PolygonZone,
    Target,
    VesselState,
    Zone,
    control_step,
    initial_memory,
)
from guidance.geometry import polygon_nearest
from guidance.route import RouteFollower, follow_route
from guidance.supervisor import accept_radius_m
from mavlink_sim.boat import Boat
from mavlink_sim.sensors import Sensors
from mavlink_sim.world import GPS_PROFILES, CircleObstacle, Current, PolygonObstacle, Wind, World, load_world
from params import ParamValues
from params.definitions import PARAMS
from params.vessels import vessel

CONTROL_DT_S = 0.1
ECHO_PARK = Path(__file__).resolve().parents[1] / "mavlink_sim" / "scenarios" / "echo_park"

#: With RTK the restore point must be held this close (truth) for the hold time.
RTK_HOLD_M = 1.5

#: Deepest allowed entry (truth) by wind class.
GOAL_PENETRATION_M = {"calm": 0.5, "echo_park": 1.0, "strong": 1.5}

Point = tuple[float, float]


@dataclass(frozen=True)
class Scenario:
    """One generated instance: the world, the mission, which targets are reachable, the wind class."""

    kind: str
    name: str
    world: World
    mission: Mission
    wind_class: str
    unreachable: frozenset[int] = frozenset()


# ------------------------------------------------------------------------------------------ geometry


def _rect(n0: float, e0: float, n1: float, e1: float) -> tuple[Point, ...]:
    return ((n0, e0), (n0, e1), (n1, e1), (n1, e0))


def _rotate(points: Sequence[Point], angle: float, about: Point) -> tuple[Point, ...]:
    c, s = math.cos(angle), math.sin(angle)
    an, ae = about
    return tuple((an + c * (n - an) - s * (e - ae), ae + s * (n - an) + c * (e - ae)) for n, e in points)


def _u_shape(width: float, depth: float, wall: float) -> tuple[Point, ...]:
    """A U open towards -north (the boat comes from the south), bottom at north = depth, centred at east 0."""
    h = width / 2.0
    return (
        (0.0, -h),
        (depth, -h),
        (depth, h),
        (0.0, h),
        (0.0, h - wall),
        (depth - wall, h - wall),
        (depth - wall, -h + wall),
        (0.0, -h + wall),
    )


def _u_zone(width: float, depth: float, wall: float, margin: float) -> tuple[Point, ...]:
    """The U grown by ``margin`` (mitred corners, the notch narrowed; closed if the notch vanishes)."""
    h = width / 2.0 + margin
    inner = width / 2.0 - wall - margin
    if inner <= 0.5:
        return _rect(-margin, -h, depth + margin, h)
    return (
        (-margin, -h),
        (depth + margin, -h),
        (depth + margin, h),
        (-margin, h),
        (-margin, inner),
        (depth - wall - margin, inner),
        (depth - wall - margin, -inner),
        (-margin, -inner),
    )


def _clear_of(point: Point, zones: Sequence[Zone], margin: float) -> bool:
    for z in zones:
        if isinstance(z, CircleZone):
            d = math.hypot(point[0] - z.north_m, point[1] - z.east_m) - z.radius_m
        else:
            d = polygon_nearest(z.vertices_ne_m, point[0], point[1]).distance_m
        if z.inclusion:
            if -d < margin:
                return False
        elif d < margin:
            return False
    return True


def _world(  # noqa: PLR0917 - a private builder, one argument per part of the world
    name: str,
    start: Point,
    heading: float,
    shore: tuple[Point, ...],
    obstacles: Sequence[CircleObstacle | PolygonObstacle],
    wind: Wind,
    current: Current,
    seed: int,
) -> World:
    return World(
        path=f"<navlab {name}>",
        origin_lat_deg=34.0727,
        origin_lon_deg=-118.2606,
        vessel_profile="qboat_i",
        start_north_m=start[0],
        start_east_m=start[1],
        start_heading_rad=heading,
        shore=shore,
        obstacles=tuple(obstacles),
        wind=wind,
        current=current,
        seed=seed,
    )


def _inset(points: tuple[Point, ...], by: float) -> tuple[Point, ...]:
    """An axis-aligned rectangle shrunk by ``by`` (the fences here are rectangles or built by hand)."""
    ns = [p[0] for p in points]
    es = [p[1] for p in points]
    return _rect(min(ns) + by, min(es) + by, max(ns) - by, max(es) - by)


def _targets(points: Sequence[Point], accept: float = 0.0, first_seq: int = 1) -> tuple[Target, ...]:
    return tuple(Target(first_seq + i, p[0], p[1], accept) for i, p in enumerate(points))


def _wind(rng: np.random.Generator, mean: float, gust: float) -> Wind:
    return Wind(mean, gust, float(rng.uniform(0.0, math.tau)))


# ------------------------------------------------------------------------------------------ the kinds


def calm_islands(rng: np.random.Generator, seed: int) -> Scenario:
    """A calm lake with four round islands and 6 m zones; targets placed so that the legs cross zones."""
    ln, le = float(rng.uniform(90, 130)), float(rng.uniform(70, 100))
    shore = _rect(-ln, -le, ln, le)
    fence = _inset(shore, 4.0)
    obstacles: list[CircleObstacle] = []
    zones: list[Zone] = []
    while len(obstacles) < 4:
        r = float(rng.uniform(3.0, 9.0))
        c = (float(rng.uniform(-ln + 35, ln - 35)), float(rng.uniform(-le + 30, le - 30)))
        if all(math.hypot(c[0] - o.north_m, c[1] - o.east_m) > r + o.radius_m + 26.0 for o in obstacles):
            obstacles.append(CircleObstacle(f"island{len(obstacles)}", c[0], c[1], r))
            zones.append(CircleZone(c[0], c[1], r + 6.0, False, f"island{len(obstacles) - 1}_zone"))
    zones.append(PolygonZone(fence, True, "shore"))
    # targets: on the far side of each island from the previous one, so straight legs cross zones
    points: list[Point] = []
    for o in obstacles:
        for _ in range(2):
            for _try in range(50):
                a = float(rng.uniform(0, math.tau))
                d = o.radius_m + 6.0 + float(rng.uniform(3.0, 12.0))
                p = (o.north_m + d * math.cos(a), o.east_m + d * math.sin(a))
                if _clear_of(p, zones, 2.0):
                    points.append(p)
                    break
    start = (-ln + 12.0, -le + 12.0)
    world = _world("calm_islands", start, 0.0, shore, obstacles, Wind(), Current(), seed)
    mission = Mission(_targets(points), tuple(zones), start[0], start[1], seed)
    return Scenario("calm_islands", f"calm_islands/{seed}", world, mission, "calm")


def _echo_park(seed: int, wind: Wind, current: Current, kind: str, wind_class: str) -> Scenario:
    base = load_world(ECHO_PARK / "world.toml")
    layout: dict[str, Any] = json.loads((ECHO_PARK / "layout.json").read_text("utf-8"))
    from guidance.kinematic import mission_from_layout  # noqa: PLC0415 - the lab's one layout user

    mission = replace(mission_from_layout(layout), mission_id=seed)
    world = replace(base, wind=wind, current=current, seed=seed, path=f"<navlab {kind}>")
    return Scenario(kind, f"{kind}/{seed}", world, mission, wind_class)


def echo_park(rng: np.random.Generator, seed: int) -> Scenario:
    """The shipped Echo Park scenario (5 km/h wind, 11 km/h gusts), wind from a random direction."""
    return _echo_park(seed, _wind(rng, 1.39, 3.06), Current(), "echo_park", "echo_park")


def echo_gusty(rng: np.random.Generator, seed: int) -> Scenario:
    """Echo Park's layout with 2.5 m/s wind and 4.5 m/s gusts."""
    return _echo_park(seed, _wind(rng, 2.5, 4.5), Current(), "echo_gusty", "strong")


def echo_current(rng: np.random.Generator, seed: int) -> Scenario:
    """Echo Park's layout with a 0.3 m/s current (random direction) and Echo Park's wind."""
    current = Current(0.3, float(rng.uniform(0, math.tau)))
    return _echo_park(seed, _wind(rng, 1.39, 3.06), current, "echo_current", "strong")


def rock_behind(rng: np.random.Generator, seed: int) -> Scenario:
    """A target dead behind a round rock as seen from the start (then a second one off to the side)."""
    shore = _rect(-80, -60, 80, 60)
    fence = _inset(shore, 4.0)
    r = float(rng.uniform(2.5, 7.0))
    margin = float(rng.uniform(5.0, 7.0))
    heading = float(rng.uniform(-0.6, 0.6))
    start = (-55.0, float(rng.uniform(-15, 15)))
    dist = float(rng.uniform(30.0, 55.0))
    rock = (start[0] + dist * math.cos(heading), start[1] + dist * math.sin(heading))
    behind = dist + r + margin + float(rng.uniform(6.0, 15.0))
    target = (start[0] + behind * math.cos(heading), start[1] + behind * math.sin(heading))
    side = (rock[0] + float(rng.uniform(-10, 5)), rock[1] + float(rng.choice([-1, 1])) * (r + margin + 15.0))
    zones: list[Zone] = [
        CircleZone(rock[0], rock[1], r + margin, False, "rock_zone"),
        PolygonZone(fence, True, "shore"),
    ]
    world = _world(
        "rock_behind", start, heading, shore, [CircleObstacle("rock", rock[0], rock[1], r)], Wind(), Current(), seed
    )
    mission = Mission(_targets([target, side]), tuple(zones), start[0], start[1], seed)
    return Scenario("rock_behind", f"rock_behind/{seed}", world, mission, "calm")


def u_pier(rng: np.random.Generator, seed: int) -> Scenario:
    """A U-shaped pier open towards the boat, the target behind it (Echo Park's wind)."""
    shore = _rect(-90, -70, 90, 70)
    fence = _inset(shore, 4.0)
    width, depth, wall = float(rng.uniform(16, 30)), float(rng.uniform(12, 22)), float(rng.uniform(1.5, 3.0))
    margin = float(rng.uniform(4.0, 6.0))
    angle = float(rng.uniform(-0.5, 0.5))
    origin = (float(rng.uniform(-15, 5)), float(rng.uniform(-10, 10)))
    pier = _rotate([(origin[0] + n, origin[1] + e) for n, e in _u_shape(width, depth, wall)], angle, origin)
    zone = _rotate([(origin[0] + n, origin[1] + e) for n, e in _u_zone(width, depth, wall, margin)], angle, origin)
    behind = _rotate(
        [(origin[0] + depth + margin + float(rng.uniform(6, 14)), origin[1] + float(rng.uniform(-4, 4)))], angle, origin
    )[0]
    start = _rotate([(origin[0] - float(rng.uniform(35, 55)), origin[1] + float(rng.uniform(-5, 5)))], angle, origin)[0]
    zones: list[Zone] = [PolygonZone(zone, False, "pier_zone"), PolygonZone(fence, True, "shore")]
    world = _world(
        "u_pier", start, angle, shore, [PolygonObstacle("pier", pier)], _wind(rng, 1.39, 3.06), Current(), seed
    )
    mission = Mission(_targets([behind]), tuple(zones), start[0], start[1], seed)
    return Scenario("u_pier", f"u_pier/{seed}", world, mission, "echo_park")


def _bay_water(o: float, wall_n: float, wall_e: float, tip_n: float, thick: float) -> tuple[Point, ...]:
    """The lake with an L-shaped spit on the east shore, every edge moved ``o`` into the water.

    The spit: a wall from the east shore west to ``wall_e`` (north ``wall_n`` .. ``wall_n + thick``),
    then north along ``wall_e`` .. ``wall_e + thick`` up to ``tip_n``. The bay east of it opens north.
    """
    return (
        (-80.0 + o, -70.0 + o),
        (-80.0 + o, 70.0 - o),
        (wall_n - o, 70.0 - o),
        (wall_n - o, wall_e - o),
        (tip_n + o, wall_e - o),
        (tip_n + o, wall_e + thick + o),
        (wall_n + thick + o, wall_e + thick + o),
        (wall_n + thick + o, 70.0 - o),
        (80.0 - o, 70.0 - o),
        (80.0 - o, -70.0 + o),
    )


def bay_away(rng: np.random.Generator, seed: int) -> Scenario:
    """A concave shore: a bay whose mouth faces away from the boat (north), a target inside the bay."""
    wall_n, wall_e = float(rng.uniform(-10, 5)), float(rng.uniform(0, 20))
    tip_n, thick = wall_n + float(rng.uniform(30, 45)), float(rng.uniform(4, 8))
    shore = _bay_water(0.0, wall_n, wall_e, tip_n, thick)
    fence = _bay_water(4.0, wall_n, wall_e, tip_n, thick)
    start = (-70.0, float(rng.uniform(-50, 0)))
    target = (wall_n + thick + float(rng.uniform(8, 15)), float(rng.uniform(wall_e + thick + 12, 60)))
    zones: list[Zone] = [PolygonZone(fence, True, "shore")]
    world = _world("bay_away", start, 0.0, shore, [], _wind(rng, 1.39, 3.06), Current(), seed)
    mission = Mission(_targets([target]), tuple(zones), start[0], start[1], seed)
    return Scenario("bay_away", f"bay_away/{seed}", world, mission, "echo_park")


def channel(rng: np.random.Generator, seed: int) -> Scenario:
    """A narrow channel (12-16 m of free water) between two zones, targets at both ends."""
    shore = _rect(-90, -60, 90, 60)
    fence = _inset(shore, 4.0)
    gap = float(rng.uniform(12.0, 16.0))
    margin = float(rng.uniform(5.0, 7.0))
    length = float(rng.uniform(30, 50))
    angle = float(rng.uniform(-0.4, 0.4))
    west = _rect(-length / 2, -40.0, length / 2, -gap / 2 - margin)
    east = _rect(-length / 2, gap / 2 + margin, length / 2, 40.0)
    west_obs = _rect(-length / 2 + margin, -40.0 + margin, length / 2 - margin, -gap / 2 - 2 * margin)
    east_obs = _rect(-length / 2 + margin, gap / 2 + 2 * margin, length / 2 - margin, 40.0 - margin)
    o = (0.0, 0.0)
    zones: list[Zone] = [
        PolygonZone(_rotate(west, angle, o), False, "west_zone"),
        PolygonZone(_rotate(east, angle, o), False, "east_zone"),
        PolygonZone(fence, True, "shore"),
    ]
    ends = _rotate(
        [(-length / 2 - 12.0, float(rng.uniform(-2, 2))), (length / 2 + 12.0, float(rng.uniform(-2, 2)))], angle, o
    )
    start = (-75.0, float(rng.uniform(-30, 30)))
    obstacles = [
        PolygonObstacle("west", _rotate(west_obs, angle, o)),
        PolygonObstacle("east", _rotate(east_obs, angle, o)),
    ]
    world = _world("channel", start, 0.0, shore, obstacles, _wind(rng, 1.39, 3.06), Current(), seed)
    mission = Mission(_targets(list(ends)), tuple(zones), ends[1][0] + 5.0, ends[1][1], seed)
    return Scenario("channel", f"channel/{seed}", world, mission, "echo_park")


def target_in_zone(rng: np.random.Generator, seed: int) -> Scenario:
    """One target inside an exclusion zone (must be skipped at once), the others reachable."""
    shore = _rect(-80, -60, 80, 60)
    fence = _inset(shore, 4.0)
    r = float(rng.uniform(3.0, 6.0))
    margin = float(rng.uniform(5.0, 8.0))
    rock = (float(rng.uniform(-10, 20)), float(rng.uniform(-15, 15)))
    a = float(rng.uniform(0, math.tau))
    inside = (rock[0] + (r + margin * 0.5) * math.cos(a), rock[1] + (r + margin * 0.5) * math.sin(a))
    others = [(rock[0] + 30.0, rock[1] - 20.0), (rock[0] - 25.0, rock[1] + 25.0)]
    zones: list[Zone] = [
        CircleZone(rock[0], rock[1], r + margin, False, "rock_zone"),
        PolygonZone(fence, True, "shore"),
    ]
    start = (-65.0, -45.0)
    world = _world(
        "target_in_zone", start, 0.0, shore, [CircleObstacle("rock", rock[0], rock[1], r)], Wind(), Current(), seed
    )
    mission = Mission(_targets([inside, *others]), tuple(zones), start[0], start[1], seed)
    return Scenario("target_in_zone", f"target_in_zone/{seed}", world, mission, "calm", frozenset({1}))


def zone_touching_shore(rng: np.random.Generator, seed: int) -> Scenario:
    """An exclusion zone that overlaps the inclusion fence (no passage on that side); a target beyond it."""
    shore = _rect(-80, -60, 80, 60)
    fence = _inset(shore, 4.0)
    r = float(rng.uniform(6.0, 12.0))
    margin = 6.0
    east_side = 60.0 - r + float(rng.uniform(-2.0, 3.0))  # the island near the east shore
    island = (float(rng.uniform(-10, 10)), east_side)
    start = (-65.0, 40.0)
    target = (island[0] + r + margin + float(rng.uniform(10, 20)), 45.0)
    zones: list[Zone] = [
        CircleZone(island[0], island[1], r + margin, False, "island_zone"),
        PolygonZone(fence, True, "shore"),
    ]
    world = _world(
        "zone_touching_shore",
        start,
        0.0,
        shore,
        [CircleObstacle("island", island[0], island[1], r)],
        _wind(rng, 1.39, 3.06),
        Current(),
        seed,
    )
    mission = Mission(_targets([target]), tuple(zones), start[0], start[1], seed)
    return Scenario("zone_touching_shore", f"zone_touching_shore/{seed}", world, mission, "echo_park")


KINDS: dict[str, Callable[[np.random.Generator, int], Scenario]] = {
    "calm_islands": calm_islands,
    "echo_park": echo_park,
    "echo_gusty": echo_gusty,
    "echo_current": echo_current,
    "rock_behind": rock_behind,
    "u_pier": u_pier,
    "bay_away": bay_away,
    "channel": channel,
    "target_in_zone": target_in_zone,
    "zone_touching_shore": zone_touching_shore,
}


SUITE = Path(__file__).resolve().parents[1] / "mavlink_sim" / "scenarios" / "suite"


def from_files(folder: Path) -> Scenario:
    """A shipped suite scenario (``world.toml`` + ``mission.plan`` + ``expect.toml``), in the world's frame."""
    from mavlink_sim.runner.report import ZoneCircle  # noqa: PLC0415 - the lab's one file-scenario user
    from mavlink_sim.runner.scenario import load_scenario  # noqa: PLC0415
    from mavlink_sim.runner.suite import load_expect  # noqa: PLC0415

    sc = load_scenario(folder / "world.toml", folder / "mission.plan")
    expect = load_expect(folder / "expect.toml")
    zones: list[Zone] = []
    for z in sc.zones():
        if isinstance(z, ZoneCircle):
            zones.append(CircleZone(z.north_m, z.east_m, z.radius_m, z.inclusion, z.name))
        else:
            zones.append(PolygonZone(tuple(z.vertices), z.inclusion, z.name))
    accept = {w.seq: w.acceptance_radius_m for w in sc.plan.targets}
    targets = tuple(Target(seq, n, e, accept.get(seq, 0.0)) for seq, n, e in sc.targets)
    rn, re = sc.restore()
    mission = Mission(targets, tuple(zones), rn, re, 1)
    return Scenario(folder.name, folder.name, sc.world, mission, expect.wind_class, frozenset(expect.unreachable))


def generate(kind: str, instance: int) -> Scenario:
    """Instance ``instance`` of ``kind`` (deterministic: its own generator seeded by kind and instance)."""
    seed = 1000 * (list(KINDS).index(kind) + 1) + instance
    return KINDS[kind](np.random.default_rng(seed), seed)


# ------------------------------------------------------------------------------------------ the judge


def _depth(zone: Zone, north_m: float, east_m: float) -> float:
    """How far a point is inside an exclusion zone, or outside an inclusion fence (<= 0: not)."""
    if isinstance(zone, CircleZone):
        d = math.hypot(north_m - zone.north_m, east_m - zone.east_m) - zone.radius_m
    else:
        d = polygon_nearest(zone.vertices_ne_m, north_m, east_m).distance_m
    return d if zone.inclusion else -d


@dataclass
class Result:
    """What the judge reads off one flight."""

    name: str
    wind_class: str
    reached: set[int] = field(default_factory=set)
    skipped: dict[int, str] = field(default_factory=dict)
    contact: str | None = None
    penetration_m: float = 0.0
    penetration_zone: str = ""
    penetration_at: tuple[float, float, float] = (0.0, 0.0, 0.0)
    min_clearance_m: float = math.inf
    path_m: float = 0.0
    tour_m: float = 0.0
    restore_error_m: float | None = None
    time_s: float = 0.0
    done: bool = False
    nan_command: bool = False
    unreachable: frozenset[int] = frozenset()
    targets: int = 0
    track: list[tuple[float, float, float]] = field(default_factory=list)
    target_min_m: dict[int, float] = field(default_factory=dict)
    accept_m: dict[int, float] = field(default_factory=dict)
    hold_max_m: float | None = None
    rtk: bool = False

    @property
    def path_ratio(self) -> float:
        """Path up to the last target over the straight tour in the same visit order."""
        return self.path_m / self.tour_m if self.tour_m > 0.0 else math.nan

    def failures(self) -> list[str]:
        """The goals not met."""
        out = []
        if self.contact:
            out.append(f"contact {self.contact}")
        if self.nan_command:
            out.append("NaN command")
        missed = {t for t in range(1, self.targets + 1) if t not in self.unreachable} - self.reached
        if missed:
            out.append(f"missed {sorted(missed)} ({self.skipped})")
        wrongly = self.reached & self.unreachable
        if wrongly:
            out.append(f"reached unreachable {sorted(wrongly)}")
        goal = GOAL_PENETRATION_M[self.wind_class]
        if self.penetration_m > goal:
            out.append(f"entry {self.penetration_m:.2f} m > {goal} m ({self.penetration_zone})")
        if not self.done:
            out.append("not finished")
        if self.rtk:
            far = {s: round(d, 2) for s, d in self.target_min_m.items() if s in self.reached and d > self.accept_m[s]}
            if far:
                out.append(f"RTK: reached but not within the radius in truth {far}")
            if self.hold_max_m is not None and self.hold_max_m > RTK_HOLD_M:
                out.append(f"RTK: restore held {self.hold_max_m:.2f} m > {RTK_HOLD_M} m")
        return out


class _Judge:
    """Reads the truth after each period: path, clearance, deepest entry, events, restore error."""

    def __init__(self, scenario: Scenario, result: Result) -> None:
        self.mission = scenario.mission
        self.result = result
        self.order: list[int] = []
        self.restore_at: float | None = None
        self.errors: list[tuple[float, float]] = []
        self.counting = True
        self.last = (scenario.world.start_north_m, scenario.world.start_east_m)

    def observe(self, t_s: float, pos: tuple[float, float], clearance_m: float, keep_track: bool) -> None:
        r = self.result
        if self.counting:
            r.path_m += math.hypot(pos[0] - self.last[0], pos[1] - self.last[1])
        self.last = pos
        if keep_track:
            r.track.append((t_s, pos[0], pos[1]))
        r.min_clearance_m = min(r.min_clearance_m, clearance_m)
        for t in self.mission.targets:
            d = math.hypot(pos[0] - t.north_m, pos[1] - t.east_m)
            if d < r.target_min_m.get(t.seq, math.inf):
                r.target_min_m[t.seq] = d
        for zone in self.mission.zones:
            depth = _depth(zone, pos[0], pos[1])
            if depth > r.penetration_m:
                r.penetration_m, r.penetration_zone = depth, zone.name
                r.penetration_at = (t_s, pos[0], pos[1])

    def events(self, t_s: float, pos: tuple[float, float], events: Sequence[Any]) -> None:
        r = self.result
        for event in events:
            if event.kind is EventKind.TARGET_REACHED and event.seq is not None:
                r.reached.add(event.seq)
                self.order.append(event.seq)
            elif event.kind is EventKind.TARGET_SKIPPED and event.seq is not None:
                r.skipped[event.seq] = event.detail
            elif event.kind is EventKind.ALL_TARGETS_DONE:
                self.counting = False
            elif event.kind is EventKind.RESTORE_REACHED and self.restore_at is None:
                self.restore_at = t_s
        if self.restore_at is not None:
            m = self.mission
            error = math.hypot(pos[0] - m.restore_north_m, pos[1] - m.restore_east_m)
            self.errors.append((t_s, error))
            r.hold_max_m = max(r.hold_max_m or 0.0, error)

    def finish(self, start: Point) -> None:
        r = self.result
        by_seq = {t.seq: t for t in self.mission.targets}
        points = [start] + [(by_seq[s].north_m, by_seq[s].east_m) for s in self.order]
        r.tour_m = sum(math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in itertools.pairwise(points))
        if self.errors:
            last = self.errors[-1][0]
            r.restore_error_m = max(e for t, e in self.errors if t >= last - 10.0)


def _time_limit(mission: Mission) -> float:
    legs = sum(math.hypot(a.north_m - b.north_m, a.east_m - b.east_m) for a, b in itertools.pairwise(mission.targets))
    return 900.0 + 4.0 * legs


def fly(
    scenario: Scenario,
    params: GuidanceParams,
    *,
    max_time_s: float | None = None,
    hold_s: float = 40.0,
    keep_track: bool = False,
    gps: str = "standard",
) -> Result:
    """Fly ``scenario`` with the guidance (and the route layer, unless ``SUP_ROUTE`` is 0) on the dynamics."""
    world, mission = scenario.world, scenario.mission
    if gps != "standard":
        world = replace(world, sensor_noise=GPS_PROFILES[gps], gps_profile=gps)
    boat = Boat(world, vessel(world.vessel_profile), world.seed)
    sensors = Sensors(world.sensors, world.seed, noise=world.sensor_noise)
    memory = initial_memory()
    follower = RouteFollower(params)
    result = Result(scenario.name, scenario.wind_class, unreachable=scenario.unreachable, targets=len(mission.targets))
    result.rtk = gps == "rtk" or world.gps_profile == "rtk"
    result.accept_m = {t.seq: accept_radius_m(t, params.supervisor) for t in mission.targets}
    judge = _Judge(scenario, result)
    limit = max_time_s if max_time_s is not None else _time_limit(mission)
    while boat.t_s <= limit:
        truth = boat.truth
        state = VesselState(*sensors.fc_state(truth))
        out = control_step(state, mission, params, memory, route=follower.route)
        memory = follow_route(follower, state, mission, out.memory, out.internals)
        cmd = out.command
        if not all(math.isfinite(x) for x in (cmd.thrust_left_n, cmd.thrust_right_n, cmd.rudder_rad)):
            result.nan_command = True
        boat.set_thrust(cmd.thrust_left_n, cmd.thrust_right_n, cmd.rudder_rad)
        pos = (truth.north_m, truth.east_m)
        judge.observe(truth.t_s, pos, truth.clearance_m, keep_track)
        if truth.contact is not None:
            result.contact = truth.contact
            break
        judge.events(truth.t_s, pos, out.events)
        if judge.restore_at is not None and truth.t_s - judge.restore_at >= hold_s:
            result.done = True
            break
        boat.advance(CONTROL_DT_S)
    result.time_s = boat.t_s
    judge.finish((world.start_north_m, world.start_east_m))
    return result


def params_with(overrides: dict[str, float]) -> GuidanceParams:
    """The guidance parameters with ``overrides``."""
    return GuidanceParams.from_values(ParamValues(PARAMS, overrides))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--kinds", nargs="+", default=list(KINDS), choices=list(KINDS))
    parser.add_argument("--instances", type=int, default=3, help="instances of each kind (default 3)")
    parser.add_argument("--first", type=int, default=0, help="first instance number")
    parser.add_argument("--param", action="append", default=[], help="override a parameter, NAME=VALUE")
    parser.add_argument("--no-route", action="store_true", help="fly the paper's straight-to-target behaviour")
    parser.add_argument("--suite", action="store_true", help="fly the shipped suite (mavlink_sim/scenarios/suite)")
    parser.add_argument("--gps", choices=sorted(GPS_PROFILES), default="standard", help="GPS profile")
    parser.add_argument("--json", help="write the results here")
    args = parser.parse_args()
    overrides = {k.strip(): float(v) for k, _, v in (p.partition("=") for p in args.param)}
    if args.no_route:
        overrides["SUP_ROUTE"] = 0
    params = params_with(overrides)
    rows = []
    bad = 0
    cases: list[Callable[[], Scenario]] = []
    if args.suite:
        cases += [lambda d=d: from_files(d) for d in sorted(SUITE.iterdir()) if (d / "world.toml").exists()]
    else:
        for kind in args.kinds:
            cases += [lambda k=kind, i=i: generate(k, i) for i in range(args.first, args.first + args.instances)]
    for make in cases:
        if True:
            sc = make()
            t0 = time.perf_counter()
            r = fly(sc, params, gps=args.gps)
            wall = time.perf_counter() - t0
            fails = r.failures()
            bad += bool(fails)
            restore = "-" if r.restore_error_m is None else f"{r.restore_error_m:.2f}"
            t_at, n_at, e_at = r.penetration_at
            print(
                f"{r.name:26s} reached {len(r.reached)}/{r.targets} entry {r.penetration_m:5.2f} m "
                f"({r.penetration_zone or '-'} t={t_at:.0f} at {n_at:.0f},{e_at:.0f}) clear {r.min_clearance_m:5.2f} "
                f"ratio {r.path_ratio:4.2f} restore {restore} t {r.time_s:5.0f} s wall {wall:4.1f} s "
                f"{'OK' if not fails else 'FAIL: ' + '; '.join(fails)}",
                flush=True,
            )
            rows.append(
                {
                    "name": r.name,
                    "entry_m": r.penetration_m,
                    "zone": r.penetration_zone,
                    "fails": fails,
                    "clearance_m": r.min_clearance_m,
                    "path_ratio": r.path_ratio,
                }
            )
    worst = {}
    for row in rows:
        k = row["name"].split("/")[0]
        worst[k] = max(worst.get(k, 0.0), row["entry_m"])
    print("worst entry by kind:", {k: round(v, 2) for k, v in worst.items()})
    print(f"{len(rows) - bad}/{len(rows)} met every goal")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    return 0 if bad == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
