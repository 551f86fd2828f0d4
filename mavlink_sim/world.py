"""The simulator's world: what the boat can hit, weather, sensors, from a ``world.toml`` file.

File format (see ``mavlink_sim/scenarios/echo_park/world.toml``)::

    [origin]    lat, lon (degrees)                                         required
    [vessel]    profile (a name in params.vessels), start = {north, east, heading_deg}   required
    [shore]     points = [[north, east], ...]  inclusion polygon           optional (open water)
    [[obstacle]] name, shape = "circle": north, east, radius
                 name, shape = "polygon": points = [[north, east], ...]    optional, any number
    [wind]      mean_speed, gust_speed (m/s), from_deg                     optional (calm)
    [current]   speed (m/s), to_deg                                        optional (none)
    [sensors]   gps_rate_hz, compass_rate_hz, gyro_rate_hz                 optional (1, 32, 120)
                gps = "standard" | "rtk" and noise figures (see below)     optional ("standard")
    [run]       seed                                                       optional (0)

Inside a table every key is required, except in ``[sensors]`` where each key is optional, and unknown keys
are refused (a typo never passes silently). Every number is finite and in range: coordinates and radii
within :data:`MAX_OFFSET_M` of the origin, angles within +-360 degrees, rates and noise figures below
:data:`SENSOR_RATE_MAXIMA_HZ` and :data:`SENSOR_MAXIMA`; polygons are simple (:mod:`mavlink_sim.polygons`).

``[sensors]`` noise: ``gps`` names a profile of :data:`GPS_PROFILES` (``"standard"``, the u-blox-class
receiver of VESSEL.md, or ``"rtk"``, centimetre level); any figure of the table :data:`SENSOR_KEYS` then
overrides the profile's value (degrees in the file, radians in :class:`NoiseFigures`). Figures are finite
numbers >= 0; time constants are > 0.
Coordinates are metres north/east of the origin. Any problem raises :class:`WorldError` with the message
``"<file>: <key>: <reason>"``.

Geometry: :func:`clearance_m` is the signed distance of a point to the nearest true shape (negative inside
an obstacle or outside the shore); :func:`hull_gap` is the distance between the hull footprint (the
``length x beam`` rectangle at the CG, rotated with the heading) and the nearest shape, 0 when they touch.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from mavlink_sim.polygons import open_ring, polygon_problem, segments_cross
from params.vessels import VESSELS

__all__ = [
    "GPS_PROFILES",
    "SENSOR_KEYS",
    "CircleObstacle",
    "Current",
    "HullPose",
    "NoiseFigures",
    "Obstacle",
    "PolygonObstacle",
    "SensorRates",
    "Wind",
    "World",
    "WorldError",
    "clearance_m",
    "hull_corners",
    "hull_gap",
    "load_world",
    "point_in_polygon",
]

Point = tuple[float, float]
SHORE_NAME = "shore"
_DEG = math.pi / 180.0
MAX_OFFSET_M = 100_000.0
"""The farthest a point of the file may lie from ``[origin]``, per axis: far beyond any water a small boat
crosses, and it keeps a slip (a lost decimal point) from putting a shape or the boat off the map."""
MAX_SEED = 2**63 - 1
"""``[run] seed`` fits a signed 64-bit integer (what TOML itself promises)."""
SENSOR_RATE_MAXIMA_HZ: Mapping[str, float] = {"gps_rate_hz": 20.0, "compass_rate_hz": 100.0, "gyro_rate_hz": 1000.0}
"""Upper bounds of the ``[sensors]`` rates: the fastest a u-blox receiver reports (20 Hz), a fused attitude is
streamed (100 Hz: the simulator sends ATTITUDE at the compass rate) and an IMU is sampled (1 kHz)."""


class WorldError(ValueError):
    """A bad ``world.toml``; ``str()`` is ``"<file>: <key>: <reason>"``."""

    def __init__(self, path: str, key: str, reason: str) -> None:
        super().__init__(f"{path}: {key}: {reason}")
        self.path = path
        self.key = key
        self.reason = reason


@dataclass(frozen=True, slots=True)
class CircleObstacle:
    """A round obstacle (island, fountain)."""

    name: str
    north_m: float
    east_m: float
    radius_m: float


@dataclass(frozen=True, slots=True)
class PolygonObstacle:
    """A polygonal obstacle (dock); vertices ``(north_m, east_m)`` in order."""

    name: str
    points: tuple[Point, ...]


Obstacle = CircleObstacle | PolygonObstacle


@dataclass(frozen=True, slots=True)
class Wind:
    """Mean wind speed, typical peak gust and the mean direction it blows from (true)."""

    mean_speed_m_s: float = 0.0
    gust_speed_m_s: float = 0.0
    from_rad: float = 0.0


@dataclass(frozen=True, slots=True)
class Current:
    """Uniform current: speed and the direction the water flows towards (true)."""

    speed_m_s: float = 0.0
    to_rad: float = 0.0


@dataclass(frozen=True, slots=True)
class SensorRates:
    """Sensor update rates."""

    gps_hz: float = 1.0
    compass_hz: float = 32.0
    gyro_hz: float = 120.0


@dataclass(frozen=True, slots=True)
class NoiseFigures:
    """Noise levels of the sensors (SI units; defaults from VESSEL.md: the ``"standard"`` GPS profile).

    Attributes
    ----------
    gps_slow_sigma_m, gps_slow_tau_s, gps_slow_smoothing_s
        The slowly varying GPS position error, per axis: standard deviation, Gauss-Markov time constant
        and the time constant of the smoother it passes through.
    gps_white_sigma_m
        GPS white position noise per axis.
    gps_velocity_sigma_m_s
        GPS velocity noise per axis (0.07 m/s is about 0.1 m/s on the speed over ground).
    gps_fix_type
        The GPS_FIX_TYPE the receiver reports (3 = 3D fix, 6 = RTK fixed).
    compass_white_sigma_rad, compass_bias_rad, compass_deviation_rad
        Compass white noise, constant bias (sign from the seed) and deviation amplitude.
    gyro_density_rad_s_sqrt_hz, gyro_bias_sigma_rad_s
        Rate gyro noise density and the standard deviation of its turn-on bias.
    fused_velocity_sigma_m_s, fused_velocity_tau_s
        Slowly varying velocity error of the fused estimate, per axis.
    fused_heading_sigma_rad, fused_heading_tau_s
        Slowly varying heading error of the fused estimate (on top of the compass bias and deviation).
    fused_yaw_rate_bias_rad_s
        Residual gyro bias of the fused yaw rate.
    fused_error_bound_sigmas
        The fused position error is clipped to this many ``gps_slow_sigma_m``.
    """

    gps_slow_sigma_m: float = 1.6
    gps_slow_tau_s: float = 90.0
    gps_slow_smoothing_s: float = 10.0
    gps_white_sigma_m: float = 0.4
    gps_velocity_sigma_m_s: float = 0.07
    gps_fix_type: int = 3
    compass_white_sigma_rad: float = 0.5 * _DEG
    compass_bias_rad: float = 1.0 * _DEG
    compass_deviation_rad: float = 1.5 * _DEG
    gyro_density_rad_s_sqrt_hz: float = 0.05 * _DEG
    gyro_bias_sigma_rad_s: float = 0.3 * _DEG
    fused_velocity_sigma_m_s: float = 0.03
    fused_velocity_tau_s: float = 2.0
    fused_heading_sigma_rad: float = 0.3 * _DEG
    fused_heading_tau_s: float = 20.0
    fused_yaw_rate_bias_rad_s: float = 0.05 * _DEG
    fused_error_bound_sigmas: float = 3.0


GPS_PROFILES: Mapping[str, NoiseFigures] = {
    "standard": NoiseFigures(),
    "rtk": NoiseFigures(
        gps_slow_sigma_m=0.02,
        gps_slow_tau_s=60.0,
        gps_white_sigma_m=0.01,
        gps_velocity_sigma_m_s=0.014,
        gps_fix_type=6,
        fused_velocity_sigma_m_s=0.01,
    ),
}
"""Named GPS profiles of ``[sensors] gps``: the whole :class:`NoiseFigures` each one starts from."""

SENSOR_KEYS: Mapping[str, tuple[str, float, bool]] = {
    "gps_slow_error_m": ("gps_slow_sigma_m", 1.0, False),
    "gps_slow_tau_s": ("gps_slow_tau_s", 1.0, True),
    "gps_slow_smoothing_s": ("gps_slow_smoothing_s", 1.0, True),
    "gps_white_noise_m": ("gps_white_sigma_m", 1.0, False),
    "gps_velocity_noise_m_s": ("gps_velocity_sigma_m_s", 1.0, False),
    "compass_noise_deg": ("compass_white_sigma_rad", _DEG, False),
    "compass_bias_deg": ("compass_bias_rad", _DEG, False),
    "compass_deviation_deg": ("compass_deviation_rad", _DEG, False),
    "gyro_noise_density_deg_s_rthz": ("gyro_density_rad_s_sqrt_hz", _DEG, False),
    "gyro_bias_deg_s": ("gyro_bias_sigma_rad_s", _DEG, False),
    "fused_velocity_noise_m_s": ("fused_velocity_sigma_m_s", 1.0, False),
    "fused_velocity_tau_s": ("fused_velocity_tau_s", 1.0, True),
    "fused_heading_noise_deg": ("fused_heading_sigma_rad", _DEG, False),
    "fused_heading_tau_s": ("fused_heading_tau_s", 1.0, True),
    "fused_yaw_rate_bias_deg_s": ("fused_yaw_rate_bias_rad_s", _DEG, False),
}
"""``[sensors]`` noise keys: ``key -> (NoiseFigures field, factor from the file's unit, must be > 0)``."""

SENSOR_MAXIMA: Mapping[str, float] = {
    key: 3600.0 if key.endswith(("_tau_s", "_smoothing_s")) else 100.0 if key.endswith("_m") else 45.0
    for key in SENSOR_KEYS
}
"""Upper bounds of the noise keys, in the file's units: an hour for time constants, 100 m for position errors,
45 (m/s, degrees, deg/s) for the rest: anything worse is no sensor (a runaway figure, 1e12 m, would put
the simulated fix off the Earth)."""


@dataclass(frozen=True, slots=True)
class World:
    """Everything the simulator knows and the boat does not."""

    path: str
    origin_lat_deg: float
    origin_lon_deg: float
    vessel_profile: str
    start_north_m: float
    start_east_m: float
    start_heading_rad: float
    shore: tuple[Point, ...] = ()
    obstacles: tuple[Obstacle, ...] = ()
    wind: Wind = Wind()
    current: Current = Current()
    sensors: SensorRates = SensorRates()
    sensor_noise: NoiseFigures = NoiseFigures()
    gps_profile: str = "standard"
    seed: int = 0


# ----------------------------------------------------------------------------------------------- geometry


def point_in_polygon(north: float, east: float, points: Sequence[Point]) -> bool:
    """Whether the point is inside the polygon (even-odd rule)."""
    inside = False
    n = len(points)
    j = n - 1
    for i in range(n):
        ni, ei = points[i]
        nj, ej = points[j]
        if (ei > east) != (ej > east):
            cross_n = ni + (east - ei) * (nj - ni) / (ej - ei)
            if north < cross_n:
                inside = not inside
        j = i
    return inside


def _segment_distance(p: Point, a: Point, b: Point) -> float:
    pn, pe = p
    an, ae = a
    dn = b[0] - an
    de = b[1] - ae
    length2 = dn * dn + de * de
    t = 0.0 if length2 == 0.0 else max(0.0, min(1.0, ((pn - an) * dn + (pe - ae) * de) / length2))
    return math.hypot(pn - (an + t * dn), pe - (ae + t * de))


def _boundary_distance(p: Point, points: Sequence[Point]) -> float:
    """Distance from ``p`` to the closed polygon boundary (inlined segment distances: a hot path)."""
    pn, pe = p
    best2 = math.inf
    an, ae = points[-1]
    for bn, be in points:
        dn = bn - an
        de = be - ae
        length2 = dn * dn + de * de
        t = ((pn - an) * dn + (pe - ae) * de) / length2 if length2 > 0.0 else 0.0
        t = 0.0 if t < 0.0 else min(t, 1.0)
        qn = pn - an - t * dn
        qe = pe - ae - t * de
        d2 = qn * qn + qe * qe
        best2 = min(d2, best2)
        an, ae = bn, be
    return math.sqrt(best2)


def clearance_m(world: World, north_m: float, east_m: float) -> float:
    """Signed distance from the point to the nearest true obstacle or the shore (negative inside one).

    ``math.inf`` in open water without shapes.
    """
    best = math.inf
    p = (north_m, east_m)
    for obstacle in world.obstacles:
        if isinstance(obstacle, CircleObstacle):
            d = math.hypot(north_m - obstacle.north_m, east_m - obstacle.east_m) - obstacle.radius_m
        else:
            d = _boundary_distance(p, obstacle.points)
            if point_in_polygon(north_m, east_m, obstacle.points):
                d = -d
        best = min(best, d)
    if world.shore:
        d = _boundary_distance(p, world.shore)
        if not point_in_polygon(north_m, east_m, world.shore):
            d = -d
        best = min(best, d)
    return best


@dataclass(frozen=True, slots=True)
class HullPose:
    """The hull footprint: a ``length_m x beam_m`` rectangle centred on the CG, rotated with the heading."""

    north_m: float
    east_m: float
    heading_rad: float
    length_m: float
    beam_m: float

    def corners(self) -> tuple[Point, ...]:
        """The four corners (bow-starboard, stern-starboard, stern-port, bow-port)."""
        c = math.cos(self.heading_rad)
        s = math.sin(self.heading_rad)
        hl = 0.5 * self.length_m
        hb = 0.5 * self.beam_m
        return tuple(
            (self.north_m + c * x - s * y, self.east_m + s * x + c * y)
            for x, y in ((hl, hb), (-hl, hb), (-hl, -hb), (hl, -hb))
        )

    def distance_m(self, north_m: float, east_m: float) -> float:
        """Distance from a point to the footprint (0 inside)."""
        c = math.cos(self.heading_rad)
        s = math.sin(self.heading_rad)
        dn = north_m - self.north_m
        de = east_m - self.east_m
        qx = abs(c * dn + s * de) - 0.5 * self.length_m
        qy = abs(-s * dn + c * de) - 0.5 * self.beam_m
        return math.hypot(max(qx, 0.0), max(qy, 0.0))


def hull_corners(
    north_m: float, east_m: float, heading_rad: float, *, length_m: float, beam_m: float
) -> tuple[Point, ...]:
    """The four corners of the hull footprint (bow-starboard, stern-starboard, stern-port, bow-port)."""
    return HullPose(north_m, east_m, heading_rad, length_m, beam_m).corners()


def _hull_polygon_gap(hull: HullPose, corners: tuple[Point, ...], points: Sequence[Point]) -> float:
    """Distance between the footprint and a polygon's boundary (0 when their edges touch or cross)."""
    for i in range(len(points)):
        a = points[i - 1]
        b = points[i]
        for j in range(4):
            if segments_cross(a, b, corners[j - 1], corners[j]):
                return 0.0
    from_vertices = min(hull.distance_m(pn, pe) for pn, pe in points)
    from_corners = min(_boundary_distance(c, points) for c in corners)
    return min(from_vertices, from_corners)


def hull_gap(
    world: World, north_m: float, east_m: float, heading_rad: float, *, length_m: float, beam_m: float
) -> tuple[float, str | None]:
    """Distance between the hull footprint and the nearest true shape, and that shape's name.

    Returns
    -------
    gap_m : float
        0 when the footprint touches or overlaps an obstacle or leaves the shore; ``math.inf`` when the
        world has no shapes.
    name : str or None
        The nearest (or touched) obstacle's name, ``"shore"``, or None without shapes.
    """
    hull = HullPose(north_m, east_m, heading_rad, length_m, beam_m)
    corners = hull.corners()
    best = math.inf
    best_name: str | None = None
    for obstacle in world.obstacles:
        if isinstance(obstacle, CircleObstacle):
            gap = max(0.0, hull.distance_m(obstacle.north_m, obstacle.east_m) - obstacle.radius_m)
        else:
            gap = _hull_polygon_gap(hull, corners, obstacle.points)
            if gap > 0.0 and point_in_polygon(corners[0][0], corners[0][1], obstacle.points):
                gap = 0.0  # the hull lies inside the polygon
        if gap < best:
            best, best_name = gap, obstacle.name
        if best == 0.0:
            return 0.0, best_name
    if world.shore:
        gap = _hull_polygon_gap(hull, corners, world.shore)
        if gap > 0.0 and not point_in_polygon(corners[0][0], corners[0][1], world.shore):
            gap = 0.0  # the hull lies outside the shore
        if gap < best:
            best, best_name = gap, SHORE_NAME
    return best, best_name


# ------------------------------------------------------------------------------------------------ loading

_TOP_KEYS = {"origin", "vessel", "shore", "obstacle", "wind", "current", "sensors", "run"}


class _Reader:
    """Typed access to one TOML table with errors naming the file and the dotted key."""

    def __init__(self, path: str, table: Mapping[str, object], prefix: str) -> None:
        self.path = path
        self.table = table
        self.prefix = prefix

    def key(self, name: str) -> str:
        return f"{self.prefix}.{name}" if self.prefix else name

    def error(self, name: str, reason: str) -> WorldError:
        return WorldError(self.path, self.key(name), reason)

    def only(self, allowed: set[str]) -> None:
        for name in self.table:
            if name not in allowed:
                close = difflib.get_close_matches(name, allowed, n=1, cutoff=0.7)
                hint = f"did you mean {close[0]!r}?" if close else f"expected one of: {', '.join(sorted(allowed))}"
                raise self.error(name, f"unknown key ({hint})")

    def raw(self, name: str) -> object:
        if name not in self.table:
            raise self.error(name, "missing key")
        return self.table[name]

    def number(self, name: str, minimum: float | None = None, maximum: float | None = None) -> float:
        value = self.raw(name)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.error(name, f"expected a number, got {type(value).__name__} {value!r}")
        number = float(value)
        if not math.isfinite(number):
            raise self.error(name, f"expected a finite number, got {number!r}")
        if minimum is not None and number < minimum:
            raise self.error(name, f"{number:g} is below the minimum {minimum:g}")
        if maximum is not None and number > maximum:
            raise self.error(name, f"{number:g} is above the maximum {maximum:g}")
        return number

    def positive(self, name: str) -> float:
        number = self.number(name)
        if number <= 0.0:
            raise self.error(name, f"must be positive, got {number:g}")
        return number

    def string(self, name: str) -> str:
        value = self.raw(name)
        if not isinstance(value, str) or not value:
            raise self.error(name, f"expected a non-empty string, got {value!r}")
        return value

    def integer(self, name: str) -> int:
        value = self.raw(name)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(name, f"expected an integer, got {value!r}")
        if value < 0:
            raise self.error(name, f"must be >= 0, got {value}")
        return value

    def sub(self, name: str) -> _Reader:
        value = self.raw(name)
        if not isinstance(value, Mapping):
            raise self.error(name, f"expected a table, got {type(value).__name__}")
        return _Reader(self.path, value, self.key(name))

    def polygon(self, name: str) -> tuple[Point, ...]:
        value = self.raw(name)
        if not isinstance(value, list):
            raise self.error(name, f"expected a list of [north, east] pairs, got {type(value).__name__}")
        points: list[Point] = []
        for i, item in enumerate(value):
            ok = (
                isinstance(item, list)
                and len(item) == 2
                and all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in item)
            )
            if not ok:
                raise self.error(f"{name}[{i}]", f"expected a [north, east] pair of finite numbers, got {item!r}")
            north, east = float(item[0]), float(item[1])
            if abs(north) > MAX_OFFSET_M or abs(east) > MAX_OFFSET_M:
                raise self.error(f"{name}[{i}]", f"{item!r} is more than {MAX_OFFSET_M:g} m from the origin")
            points.append((north, east))
        ring = open_ring(points)  # a closed ring is fine
        problem = polygon_problem(ring)
        if problem is not None:
            raise self.error(name, problem)
        return ring


def load_world(path: str | Path) -> World:
    """Read and validate a ``world.toml``.

    Raises
    ------
    WorldError
        With ``"<file>: <key>: <reason>"`` for an unreadable file, bad TOML, a missing key, a wrong type,
        a bad polygon, an unknown vessel profile or a start pose that touches a shape.
    """
    name = str(path)
    try:
        raw = Path(path).read_bytes()
    except OSError as exc:
        raise WorldError(name, "(file)", exc.strerror or str(exc)) from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise WorldError(name, "(file)", f"line {line}: not UTF-8 text (byte 0x{raw[exc.start]:02x})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise WorldError(name, "(toml)", str(exc)) from None
    top = _Reader(name, data, "")
    top.only(_TOP_KEYS)

    origin = top.sub("origin")
    origin.only({"lat", "lon"})
    lat = origin.number("lat", -90.0, 90.0)
    lon = origin.number("lon", -180.0, 180.0)
    vessel_table = top.sub("vessel")
    vessel_table.only({"profile", "start"})
    profile = vessel_table.string("profile")
    if profile not in VESSELS:
        raise vessel_table.error("profile", f"unknown vessel profile {profile!r} (known: {', '.join(sorted(VESSELS))})")
    start = vessel_table.sub("start")
    start.only({"north", "east", "heading_deg"})
    shore: tuple[Point, ...] = ()
    if "shore" in data:
        shore_table = top.sub("shore")
        shore_table.only({"points"})
        shore = shore_table.polygon("points")

    rates, noise, gps_profile = _sensors(top)
    world = World(
        path=name,
        origin_lat_deg=lat,
        origin_lon_deg=lon,
        vessel_profile=profile,
        start_north_m=start.number("north", -MAX_OFFSET_M, MAX_OFFSET_M),
        start_east_m=start.number("east", -MAX_OFFSET_M, MAX_OFFSET_M),
        start_heading_rad=math.radians(start.number("heading_deg", -360.0, 360.0)),
        shore=shore,
        obstacles=_obstacles(name, data.get("obstacle")),
        wind=_wind(top) if "wind" in data else Wind(),
        current=_current(top) if "current" in data else Current(),
        sensors=rates,
        sensor_noise=noise,
        gps_profile=gps_profile,
        seed=_seed(top) if "run" in data else 0,
    )
    hull = VESSELS[profile]
    gap, touched = hull_gap(
        world,
        world.start_north_m,
        world.start_east_m,
        world.start_heading_rad,
        length_m=hull.length_m,
        beam_m=hull.beam_m,
    )
    if gap <= 0.0:
        where = "outside the shore" if touched == SHORE_NAME else f"touching obstacle {touched!r}"
        raise WorldError(name, "vessel.start", f"the hull at the start pose is {where}")
    return world


def _obstacles(path: str, raw: object) -> tuple[Obstacle, ...]:
    if raw is None:
        return ()
    if not isinstance(raw, list):
        raise WorldError(path, "obstacle", "expected an array of tables ([[obstacle]])")
    obstacles: list[Obstacle] = []
    seen: set[str] = set()
    for i, item in enumerate(raw):
        if not isinstance(item, Mapping):
            raise WorldError(path, f"obstacle[{i}]", "expected a table")
        reader = _Reader(path, item, f"obstacle[{i}]")
        obstacle_name = reader.string("name")
        if obstacle_name in seen:
            raise reader.error("name", f"duplicate obstacle name {obstacle_name!r}")
        if obstacle_name == SHORE_NAME:
            raise reader.error("name", f"{SHORE_NAME!r} is reserved for the shore")
        seen.add(obstacle_name)
        shape = reader.string("shape")
        if shape == "circle":
            reader.only({"name", "shape", "north", "east", "radius"})
            obstacles.append(
                CircleObstacle(
                    obstacle_name,
                    reader.number("north", -MAX_OFFSET_M, MAX_OFFSET_M),
                    reader.number("east", -MAX_OFFSET_M, MAX_OFFSET_M),
                    _radius(reader),
                )
            )
        elif shape == "polygon":
            reader.only({"name", "shape", "points"})
            obstacles.append(PolygonObstacle(obstacle_name, reader.polygon("points")))
        else:
            raise reader.error("shape", f"unknown shape {shape!r} (expected 'circle' or 'polygon')")
    return tuple(obstacles)


def _radius(reader: _Reader) -> float:
    radius = reader.positive("radius")
    if radius > MAX_OFFSET_M:
        raise reader.error("radius", f"{radius:g} is above the maximum {MAX_OFFSET_M:g}")
    return radius


def _wind(top: _Reader) -> Wind:
    w = top.sub("wind")
    w.only({"mean_speed", "gust_speed", "from_deg"})
    mean = w.number("mean_speed", 0.0, 40.0)
    gust = w.number("gust_speed", 0.0, 60.0)
    if gust < mean:
        raise w.error("gust_speed", f"the gust speed {gust:g} m/s is below the mean speed {mean:g} m/s")
    return Wind(mean, gust, math.radians(w.number("from_deg", -360.0, 360.0)) % math.tau)


def _current(top: _Reader) -> Current:
    c = top.sub("current")
    c.only({"speed", "to_deg"})
    return Current(c.number("speed", 0.0, 5.0), math.radians(c.number("to_deg", -360.0, 360.0)) % math.tau)


def _sensors(top: _Reader) -> tuple[SensorRates, NoiseFigures, str]:
    """The ``[sensors]`` table: rates, noise figures (profile plus overrides) and the GPS profile's name."""
    if "sensors" not in top.table:
        return SensorRates(), GPS_PROFILES["standard"], "standard"
    s = top.sub("sensors")
    rate_keys = {"gps_rate_hz": "gps_hz", "compass_rate_hz": "compass_hz", "gyro_rate_hz": "gyro_hz"}
    s.only({"gps", *rate_keys, *SENSOR_KEYS})
    rates = SensorRates(**{field: _rate(s, key) for key, field in rate_keys.items() if key in s.table})
    profile = s.string("gps") if "gps" in s.table else "standard"
    if profile not in GPS_PROFILES:
        raise s.error("gps", f"unknown GPS profile {profile!r} (known: {', '.join(sorted(GPS_PROFILES))})")
    overrides: dict[str, Any] = {}  # float figures only (Any: replace() would check them against every field)
    for key, (field, factor, positive) in SENSOR_KEYS.items():
        if key in s.table:
            value = s.positive(key) if positive else s.number(key, 0.0)
            if value > SENSOR_MAXIMA[key]:
                raise s.error(key, f"{value:g} is above the maximum {SENSOR_MAXIMA[key]:g}")
            overrides[field] = value * factor
    noise = replace(GPS_PROFILES[profile], **overrides) if overrides else GPS_PROFILES[profile]
    return rates, noise, profile


def _rate(s: _Reader, key: str) -> float:
    rate = s.positive(key)
    if rate > SENSOR_RATE_MAXIMA_HZ[key]:
        raise s.error(key, f"{rate:g} Hz is above the maximum {SENSOR_RATE_MAXIMA_HZ[key]:g} Hz")
    return rate


def _seed(top: _Reader) -> int:
    run = top.sub("run")
    run.only({"seed"})
    seed = run.integer("seed")
    if seed > MAX_SEED:
        raise run.error("seed", f"{seed} does not fit a signed 64-bit integer")
    return seed
