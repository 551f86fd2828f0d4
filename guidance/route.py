"""The route layer: the shortest path to the point moved to through free water, between supervisor and NSB.

NSB is a local method: facing a concave zone (a U-shaped pier open towards the boat, a bay whose mouth
faces away) the move-to-target velocity points into the bottom of the U and the boat is trapped or
creeps along the edge. The route layer plans, outside the control period, the shortest path from the
boat to the current point (target, restore point) through *free water*: inside every inclusion fence
by ``NSB_SHORE_MARGIN + SUP_ROUTE_MARGIN`` and outside every exclusion zone (circles, polygons,
concave ones included) by ``NSB_ZONE_BUF + SUP_ROUTE_MARGIN``. The next corner of that path is what
the move-to-target task aims at (:func:`guidance.step.control_step`'s ``route``); NSB stays the local
layer that keeps the zones against disturbances and what the route did not foresee.

Method (as ArduPilot Rover's Dijkstra object avoidance, written here from the idea): the free water is
one polygon with holes (shapely: the fences shrunk, minus the zones grown, circles as circumscribed
16-gons so that the polygon never cuts into the grown circle). The candidate corners are the vertices
of that polygon where the free water is concave (a convex corner of a grown zone, a reflex corner of
the shore): a shortest path in a polygonal domain bends only there. Two corners are joined when the
segment between them lies in the free water (a visibility graph, built once per mission or fence
change); a query joins the start and the goal to the corners they see and runs Dijkstra. A start or a
goal outside the free water (the boat inside a margin, a target close to a zone) is joined through
the nearest free point.

Shapely (GEOS) is used for the planning-time geometry only: buffering, differences, validity and the
segment-in-polygon tests are what it does well, and none of it runs in the control period.
:class:`RouteFollower` is the small stateful shell the companion (and the lab) runs after each
control step: it re-plans on a new point, a mission or fence change, every ``SUP_ROUTE_PERIOD`` from
where the boat is (which also handles being pushed off the route), passes corners within
``SUP_VIA_RAD``, and skips a target with no route at once, with the reason. A goal with no route at
the full clearance (a passage narrower than twice the margins) is planned again with less
(:data:`CLEARANCE_LEVELS`), down to a tenth, before it counts as having none.
"""

from __future__ import annotations

import heapq
import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import shapely
from shapely.geometry import Point, Polygon
from shapely.geometry.base import BaseGeometry
from shapely.geometry.polygon import orient
from shapely.ops import nearest_points

from guidance.memory import GuidanceMemory, skip_target
from guidance.step import Internals
from guidance.types import CircleZone, GuidanceParams, Mission, Phase, PolygonZone, VesselState, Zone

__all__ = [
    "FreeWater",
    "Route",
    "RouteFollower",
    "follow_route",
    "free_water",
    "plan_route",
]

#: Circles are planned as circumscribed polygons of this many sides.
CIRCLE_SIDES = 16

#: How far the planning box reaches beyond everything when the mission has no inclusion fence.
_OPEN_WATER_M = 500.0

NorthEast = tuple[float, float]


@dataclass(frozen=True, slots=True)
class Route:
    """A planned path to ``goal_ne``.

    Attributes
    ----------
    goal_ne
        The point the route leads to (target, restore or hold point), exactly as the supervisor gives it.
    points
        The corners still ahead, the last one the goal itself.
    length_m
        Length from the start of the plan along ``points``.
    """

    goal_ne: NorthEast
    points: tuple[NorthEast, ...]
    length_m: float
    _rest_m: float = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        pts = self.points
        rest = sum(math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in itertools.pairwise(pts))
        object.__setattr__(self, "_rest_m", rest)

    @property
    def via_ne(self) -> NorthEast:
        """The next corner (the goal when nothing is in the way)."""
        return self.points[0]

    def remaining_after_via_m(self) -> float:
        """Length of the route from the next corner to the goal."""
        return self._rest_m


@dataclass(frozen=True)
class FreeWater:
    """The free water of a mission and its visibility graph (built once per zone set)."""

    region: BaseGeometry
    nodes: np.ndarray  # (N, 2) north, east of the corners
    neighbours: tuple[tuple[tuple[int, float], ...], ...]
    water: BaseGeometry  # inside the fences, outside the zones themselves (no margins)
    zones: BaseGeometry  # the exclusion zones themselves (no margins), or an empty geometry
    buffer_m: float = 0.0  # NSB_ZONE_BUF


def _circle(zone: CircleZone, grow_m: float) -> Polygon:
    radius = (zone.radius_m + grow_m) / math.cos(math.pi / CIRCLE_SIDES)
    return Point(zone.north_m, zone.east_m).buffer(radius, quad_segs=CIRCLE_SIDES // 4)


def _zone_shape(zone: Zone, grow_m: float) -> BaseGeometry:
    """The zone grown by ``grow_m`` (shrunk for a negative value), made valid."""
    if isinstance(zone, CircleZone):
        if grow_m < 0.0:
            return Point(zone.north_m, zone.east_m).buffer(
                max(zone.radius_m + grow_m, 0.0), quad_segs=CIRCLE_SIDES // 4
            )
        return _circle(zone, grow_m)
    shape = shapely.make_valid(Polygon(zone.vertices_ne_m))
    return shape.buffer(grow_m, join_style="mitre", mitre_limit=2.0) if grow_m != 0.0 else shape


def _concave_corners(region: BaseGeometry) -> list[NorthEast]:
    """Vertices of the region's rings where the free water is concave (where a shortest path may bend)."""
    corners: list[NorthEast] = []
    polygons = list(region.geoms) if hasattr(region, "geoms") else [region]
    for part in polygons:
        if not isinstance(part, Polygon) or part.is_empty:
            continue
        poly = orient(part, 1.0)  # exterior counter-clockwise, holes clockwise: free water on the left
        for ring in (poly.exterior, *poly.interiors):
            pts = list(ring.coords)[:-1]
            count = len(pts)
            for i in range(count):
                a, b, c = pts[i - 1], pts[i], pts[(i + 1) % count]
                cross = (b[0] - a[0]) * (c[1] - b[1]) - (b[1] - a[1]) * (c[0] - b[0])
                if cross < -1e-9:  # a right turn with the water on the left: the water is concave here
                    corners.append((b[0], b[1]))
    return corners


#: A re-plan replaces the route being followed only if it is shorter by this much (and this fraction).
SWITCH_GAIN_M = 5.0
SWITCH_GAIN_FRACTION = 0.1

#: Clearance levels tried in turn when a goal has no route with the full clearance (a passage, a bay's
#: mouth, narrower than twice NSB_SHORE_MARGIN + SUP_ROUTE_MARGIN): the route then keeps what it can.
CLEARANCE_LEVELS = (1.0, 0.6, 0.3, 0.1)


def free_water(
    zones: Sequence[Zone],
    params: GuidanceParams,
    extra_points: Sequence[NorthEast] = (),
    clearance_scale: float = 1.0,
) -> FreeWater:
    """The free water of ``zones`` for the route, and its visibility graph.

    Parameters
    ----------
    zones
        The mission's fences (exclusion and inclusion).
    params
        ``NSB_ZONE_BUF``, ``NSB_SHORE_MARGIN``, ``SUP_ROUTE_MARGIN``.
    extra_points
        Points that must lie in the planning box when there is no inclusion fence (targets, start).
    clearance_scale
        Fraction of the clearances kept (:data:`CLEARANCE_LEVELS`).
    """
    margin = params.supervisor.route_margin_m
    grow = clearance_scale * (params.nsb.zone_buffer_m + margin)
    shrink = clearance_scale * (params.nsb.shore_margin_m + margin)
    inclusions = [z for z in zones if z.inclusion]
    exclusions = [z for z in zones if not z.inclusion]
    if inclusions:
        region = _zone_shape(inclusions[0], -shrink)
        for z in inclusions[1:]:
            region = region.intersection(_zone_shape(z, -shrink))
    else:
        pts = [(z.north_m, z.east_m) for z in zones if isinstance(z, CircleZone)]
        pts += [v for z in zones if isinstance(z, PolygonZone) for v in z.vertices_ne_m]
        pts += list(extra_points)
        if not pts:
            pts = [(0.0, 0.0)]
        arr = np.asarray(pts, dtype=float)
        lo, hi = arr.min(axis=0) - _OPEN_WATER_M, arr.max(axis=0) + _OPEN_WATER_M
        region = shapely.box(lo[0], lo[1], hi[0], hi[1])
    water = region if not inclusions else shapely.intersection_all([_zone_shape(z, 0.0) for z in inclusions])
    hard = shapely.union_all([_zone_shape(z, 0.0) for z in exclusions]) if exclusions else Polygon()
    if exclusions:
        region = region.difference(shapely.union_all([_zone_shape(z, grow) for z in exclusions]))
        water = water.difference(hard)
    shapely.prepare(hard)
    water = shapely.make_valid(water)
    shapely.prepare(water)
    region = shapely.make_valid(region)
    shapely.prepare(region)
    corners = _concave_corners(region)
    nodes = np.asarray(corners, dtype=float).reshape(-1, 2)
    neighbours: list[list[tuple[int, float]]] = [[] for _ in range(len(nodes))]
    if len(nodes) > 1:
        ii, jj = np.triu_indices(len(nodes), k=1)
        lines = shapely.linestrings(np.stack([nodes[ii], nodes[jj]], axis=1))
        ok = shapely.covers(region, lines)
        lengths = np.hypot(*(nodes[jj] - nodes[ii]).T)
        for i, j, d in zip(ii[ok].tolist(), jj[ok].tolist(), lengths[ok].tolist(), strict=True):
            neighbours[i].append((j, d))
            neighbours[j].append((i, d))
    return FreeWater(region, nodes, tuple(tuple(n) for n in neighbours), water, hard, params.nsb.zone_buffer_m)


def _into_free(region: BaseGeometry, point: NorthEast) -> NorthEast:
    """``point`` itself if it is in the free water, else the nearest free point."""
    p = Point(point)
    if region.covers(p):
        return point
    q = nearest_points(region, p)[0]
    dn, de = q.x - point[0], q.y - point[1]
    d = math.hypot(dn, de)
    if d > 0.0:
        # the nearest point lies on the boundary, where rounding may put it just outside: step 5 cm in
        inner = (q.x + 0.05 * dn / d, q.y + 0.05 * de / d)
        if region.covers(Point(inner)):
            return inner
    return (q.x, q.y)


def _visible(region: BaseGeometry, origin: NorthEast, targets: np.ndarray) -> np.ndarray:
    """Which of ``targets`` (K, 2) the segment from ``origin`` reaches within the free water."""
    if len(targets) == 0:
        return np.zeros(0, dtype=bool)
    starts = np.broadcast_to(np.asarray(origin, dtype=float), targets.shape)
    lines = shapely.linestrings(np.stack([starts, targets], axis=1))
    return np.asarray(shapely.covers(region, lines), dtype=bool)


def _open_leg(free: FreeWater, a: NorthEast, b: NorthEast, *ends: NorthEast) -> bool:
    """Whether the straight leg a-b stays in the fences and as far from every zone as ``ends`` are.

    ``ends`` (default: both ends of the leg) are the points whose own clearance the leg must keep, up
    to the buffer: near a goal inside the margins guidance keeps the zones by the goal's clearance
    (``NSB_ZONE_BUF`` shrunk to it), so a leg that passes closer (a target in a gap between zones
    narrower than that: walled in) is closed.
    """
    leg = shapely.linestrings([a, b])
    if not free.water.covers(leg):
        return False
    if free.zones.is_empty:
        return True
    clearance = min(float(free.zones.distance(Point(p))) for p in (ends or (a, b)))
    return float(free.zones.distance(leg)) >= min(free.buffer_m, clearance) - 0.05


def plan_route(free: FreeWater, start_ne: NorthEast, goal_ne: NorthEast) -> Route | None:
    """The shortest path from ``start_ne`` to ``goal_ne`` through ``free``; None when there is none.

    A start or goal outside the free water is joined through its nearest free point (the first or the
    last leg is then straight, NSB keeps the zone on it); a goal whose last leg would cross a zone (a
    target walled in by zones) has no route.
    """
    region = free.region
    if region.is_empty:
        return None
    start = _into_free(region, start_ne)
    goal = _into_free(region, goal_ne)
    if (start != start_ne or goal != goal_ne) and _open_leg(free, start_ne, goal_ne):
        # near a zone or the fence (a target, the restore point or the boat inside the margins): the
        # straight leg is fine as long as it keeps what the endpoints themselves keep
        return _route(goal_ne, start_ne, (goal_ne,))
    if goal != goal_ne and not _open_leg(free, goal, goal_ne, goal_ne):  # the goal is walled off
        return None
    tail: tuple[NorthEast, ...] = (goal_ne,) if goal != goal_ne else ()
    head: tuple[NorthEast, ...] = (start,) if start != start_ne else ()
    if _visible(region, start, np.asarray([goal], dtype=float))[0]:
        return _route(goal_ne, start_ne, (*head, goal, *tail))
    chain = _shortest_corners(free, start, goal)
    if chain is None:
        return None
    return _route(goal_ne, start_ne, (*head, *chain, goal, *tail))


def _shortest_corners(free: FreeWater, start: NorthEast, goal: NorthEast) -> tuple[NorthEast, ...] | None:
    """Dijkstra from ``start`` over the corners to ``goal`` (neither sees the other): the corners passed."""
    nodes = free.nodes
    if len(nodes) == 0:
        return None
    from_start = _visible(free.region, start, nodes)
    to_goal = _visible(free.region, goal, nodes)
    if not from_start.any() or not to_goal.any():
        return None
    goal_cost = {int(j): math.hypot(nodes[j, 0] - goal[0], nodes[j, 1] - goal[1]) for j in np.flatnonzero(to_goal)}
    dist = {int(j): math.hypot(nodes[j, 0] - start[0], nodes[j, 1] - start[1]) for j in np.flatnonzero(from_start)}
    previous: dict[int, int] = {}
    queue = [(d, j) for j, d in dist.items()]
    heapq.heapify(queue)
    best_total, best_last = math.inf, -1
    done: set[int] = set()
    while queue:
        d, j = heapq.heappop(queue)
        if d >= best_total:
            break
        if j in done or d > dist.get(j, math.inf):
            continue
        done.add(j)
        if j in goal_cost and d + goal_cost[j] < best_total:
            best_total, best_last = d + goal_cost[j], j
        for k, w in free.neighbours[j]:
            nd = d + w
            if nd < dist.get(k, math.inf):
                dist[k] = nd
                previous[k] = j
                heapq.heappush(queue, (nd, k))
    if best_last < 0:
        return None
    chain = [best_last]
    while chain[-1] in previous:
        chain.append(previous[chain[-1]])
    chain.reverse()
    return tuple((float(nodes[j, 0]), float(nodes[j, 1])) for j in chain)


def _route(goal_ne: NorthEast, start_ne: NorthEast, points: tuple[NorthEast, ...]) -> Route:
    deduped: list[NorthEast] = []
    for p in points:
        if not deduped or math.hypot(p[0] - deduped[-1][0], p[1] - deduped[-1][1]) > 1e-6:
            deduped.append(p)
    length = 0.0
    prev = start_ne
    for p in deduped:
        length += math.hypot(p[0] - prev[0], p[1] - prev[1])
        prev = p
    return Route(goal_ne, tuple(deduped), length)


@dataclass
class RouteFollower:
    """The route layer's shell: when to plan, which corner is next, and skipping a target with no route.

    Run :meth:`update` after each control step with that step's internals (they carry the point moved
    to); pass :attr:`route` to the next step. Planning happens here, never inside ``control_step``.
    Time is the vessel state's ``time_s`` (flight-controller time).

    Attributes
    ----------
    route
        The route for the next control step, or None (straight to the point, the paper's behaviour).
    plans
        How many plans were made.
    """

    params: GuidanceParams
    route: Route | None = None
    plans: int = 0
    _free: FreeWater | None = field(default=None, repr=False)
    _levels: dict[int, FreeWater] = field(default_factory=dict, repr=False)
    _level: int = field(default=0, repr=False)
    _goal: NorthEast | None = field(default=None, repr=False)
    _zones: object = field(default=None, repr=False)
    _planned_at_s: float = field(default=-math.inf, repr=False)
    _no_route: set[tuple[int, NorthEast]] = field(default_factory=set, repr=False)

    def update(
        self,
        time_s: float,
        position_ne: NorthEast,
        mission: Mission,
        goal_ne: NorthEast | None,
    ) -> str | None:
        """Plan or advance the route after a control step; the reason if the goal has no route.

        Parameters
        ----------
        time_s, position_ne
            The vessel state the step ran on.
        mission
            The mission flown (a new zone set rebuilds the free water).
        goal_ne
            The point the step moved to (None when idle or drifting: no route).

        Returns
        -------
        str or None
            "no route to (n, e) through the zones" once per goal with no route, else None.
        """
        sup = self.params.supervisor
        if not sup.route or goal_ne is None or not all(math.isfinite(v) for v in (*position_ne, *goal_ne)):
            self.route = None
            return None
        if self._free is None or (self._zones is not mission.zones and self._zones != mission.zones):
            self._levels = {}
            self._free = self._build(mission, position_ne, 0)
            self._zones = mission.zones
            self.route = None
        if goal_ne != self._goal:
            self._goal, self._level = goal_ne, 0
        route = self.route
        if route is not None and route.goal_ne == goal_ne:
            points = route.points
            while (
                len(points) > 1
                and math.hypot(points[0][0] - position_ne[0], points[0][1] - position_ne[1]) < sup.via_radius_m
            ):
                points = points[1:]
            if points is not route.points:
                self.route = route = Route(goal_ne, points, route.length_m)
            # a clock that went back (the flight controller restarted) plans at once
            if 0.0 <= time_s - self._planned_at_s < sup.route_period_s:
                return None
        return self._plan(time_s, position_ne, goal_ne, mission)

    def _keep_or_switch(self, old: Route, new: Route, position_ne: NorthEast) -> Route:
        """Keep the route being followed unless the new plan is clearly shorter or the next leg is closed.

        Re-planning from where the boat is every period could flip between the two sides of a zone as
        the boat moves (each plan a little shorter on the other side) and the boat would orbit it.
        """
        via = old.via_ne
        remaining = math.hypot(via[0] - position_ne[0], via[1] - position_ne[1]) + old.remaining_after_via_m()
        if new.length_m < remaining - max(SWITCH_GAIN_M, SWITCH_GAIN_FRACTION * remaining):
            return new
        free = self._levels.get(self._level)
        if free is None:
            return new
        if not free.water.covers(shapely.linestrings([position_ne, via])):
            return new  # the leg to the next corner crosses a zone (pushed off the route): take the new plan
        return Route(old.goal_ne, old.points, remaining)

    def _build(self, mission: Mission, position_ne: NorthEast, level: int) -> FreeWater:
        free = self._levels.get(level)
        if free is None:
            extra = [position_ne, *((t.north_m, t.east_m) for t in mission.targets)]
            free = free_water(mission.zones, self.params, extra, CLEARANCE_LEVELS[level])
            self._levels[level] = free
        return free

    def _plan(self, time_s: float, position_ne: NorthEast, goal_ne: NorthEast, mission: Mission) -> str | None:
        route = None
        for level in range(self._level, len(CLEARANCE_LEVELS)):
            route = plan_route(self._build(mission, position_ne, level), position_ne, goal_ne)
            if route is not None:
                self._level = level
                break
        old = self.route
        if route is not None and old is not None and old.goal_ne == goal_ne and len(old.points) > 1:
            route = self._keep_or_switch(old, route, position_ne)
        self.plans += 1
        self._planned_at_s = time_s
        self.route = route
        if route is not None:
            return None
        key = (mission.mission_id, goal_ne)
        if key in self._no_route:
            return None
        self._no_route.add(key)
        return f"no route to ({goal_ne[0]:.1f}, {goal_ne[1]:.1f}) through the zones"


def follow_route(
    follower: RouteFollower, state: VesselState, mission: Mission, memory: GuidanceMemory, internals: Internals
) -> GuidanceMemory:
    """Run the route layer after a control step; a target with no route is skipped at once, with the reason.

    Returns the memory to pass to the next step (``memory`` itself unless a target was skipped).
    """
    gn, ge = internals.goal_north_m, internals.goal_east_m
    goal: NorthEast | None = (gn, ge) if math.isfinite(gn) and math.isfinite(ge) else None
    reason = follower.update(state.time_s, (state.north_m, state.east_m), mission, goal)
    if reason is not None and internals.phase is Phase.TRANSIT and memory.target_seq is not None:
        return skip_target(memory, reason=reason)
    return memory
