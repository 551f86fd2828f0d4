"""Read a QGroundControl ``.plan`` file into what the runner needs to know about it.

The runner never uploads from this: MAVSDK imports and uploads the file itself (the interoperability check).
This reader checks the file before any process starts, with errors naming the file, the key and the reason,
using the same acceptance rules as MAVSDK 4.1's importer (top ``version`` 1, ``mission.version`` 2,
``geoFence`` and ``rallyPoints`` present with version 2, every SimpleItem with ``command``, ``autoContinue``,
``frame`` and seven ``params``), and extracts the targets (``MAV_CMD_NAV_WAYPOINT`` items with the mission
sequence number they get on the vehicle), safety zones and rally points for the report and the figures.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

__all__ = [
    "ARDUPILOT_HOME_OFFSET",
    "FenceCircle",
    "FencePolygon",
    "Plan",
    "PlanError",
    "Waypoint",
    "load_plan",
    "parse_plan",
]

MAV_CMD_NAV_WAYPOINT = 16
ARDUPILOT_HOME_OFFSET = 1
"""MAVSDK prepends home as item 0 when the vehicle is ArduPilot, so plan item i becomes mission seq i + 1."""


class PlanError(ValueError):
    """A plan file that cannot be flown; ``str`` is ``"<file>: <key>: <reason>"``."""


@dataclass(frozen=True, slots=True)
class Waypoint:
    """One target: a ``NAV_WAYPOINT`` item.

    Attributes
    ----------
    seq
        Mission sequence number on the vehicle (home included).
    lat_deg, lon_deg
        Position.
    acceptance_radius_m
        ``param2``; 0 means the vehicle's default.
    """

    seq: int
    lat_deg: float
    lon_deg: float
    acceptance_radius_m: float


@dataclass(frozen=True, slots=True)
class FenceCircle:
    """A circular geofence (a safety zone when ``inclusion`` is false)."""

    lat_deg: float
    lon_deg: float
    radius_m: float
    inclusion: bool


@dataclass(frozen=True, slots=True)
class FencePolygon:
    """A polygonal geofence; ``vertices`` are ``(lat_deg, lon_deg)`` pairs."""

    vertices: tuple[tuple[float, float], ...]
    inclusion: bool


@dataclass(frozen=True, slots=True)
class Plan:
    """What the runner knows about a plan file.

    Attributes
    ----------
    path
        The file it came from.
    home
        ``plannedHomePosition`` as ``(lat_deg, lon_deg, alt_m)``.
    targets
        The waypoints in plan order.
    mission_count
        Number of mission items on the vehicle (home included).
    circles, polygons
        Geofences.
    rally
        Rally points as ``(lat_deg, lon_deg)``.
    """

    path: str
    home: tuple[float, float, float]
    targets: tuple[Waypoint, ...]
    mission_count: int
    circles: tuple[FenceCircle, ...]
    polygons: tuple[FencePolygon, ...]
    rally: tuple[tuple[float, float], ...]


def load_plan(path: str | Path, home_offset: int = ARDUPILOT_HOME_OFFSET) -> Plan:
    """Read and check a ``.plan`` file.

    Parameters
    ----------
    path
        The file.
    home_offset
        Items the vehicle puts before the plan's first item (1 for ArduPilot, 0 for PX4).

    Raises
    ------
    PlanError
        Missing, unreadable or malformed file, naming the file, the key and the reason.
    """
    name = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise PlanError(f"{name}: file: not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise PlanError(f"{name}: file: cannot read: {exc}") from exc
    return parse_plan(text, name, home_offset)


def parse_plan(text: str, name: str = "<plan>", home_offset: int = ARDUPILOT_HOME_OFFSET) -> Plan:
    """Parse and check the text of a ``.plan`` file (see :func:`load_plan`)."""
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise PlanError(f"{name}: json: {exc}") from exc
    if not isinstance(doc, dict):
        raise PlanError(f"{name}: top level: expected a JSON object")
    _expect_version(doc, "version", 1, name, "version")
    mission = _section(doc, "mission", name)
    fence = _section(doc, "geoFence", name)
    rally = _section(doc, "rallyPoints", name)
    _expect_version(mission, "version", 2, name, "mission.version")
    _expect_version(fence, "version", 2, name, "geoFence.version")
    _expect_version(rally, "version", 2, name, "rallyPoints.version")
    home = _home(mission, name)
    targets, count = _items(mission, name, home_offset)
    circles = tuple(_circle(c, name, f"geoFence.circles[{i}]") for i, c in enumerate(_list(fence, "circles", name)))
    polygons = tuple(_polygon(p, name, f"geoFence.polygons[{i}]") for i, p in enumerate(_list(fence, "polygons", name)))
    points = tuple(_lat_lon(p, name, f"rallyPoints.points[{i}]") for i, p in enumerate(_list(rally, "points", name)))
    return Plan(
        path=name,
        home=home,
        targets=targets,
        mission_count=count,
        circles=circles,
        polygons=polygons,
        rally=points,
    )


def _section(doc: dict[str, object], key: str, name: str) -> dict[str, object]:
    value = doc.get(key)
    if value is None:
        raise PlanError(f"{name}: {key}: missing (MAVSDK and QGroundControl need it, empty lists allowed)")
    if not isinstance(value, dict):
        raise PlanError(f"{name}: {key}: expected an object")
    return value


def _expect_version(doc: dict[str, object], key: str, wanted: int, name: str, label: str) -> None:
    value = doc.get(key)
    if value != wanted:
        raise PlanError(f"{name}: {label}: expected {wanted}, got {value!r}")


def _list(doc: dict[str, object], key: str, name: str) -> list[object]:
    value = doc.get(key, [])
    if not isinstance(value, list):
        raise PlanError(f"{name}: {key}: expected a list")
    return value


def _number(value: object, name: str, label: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise PlanError(f"{name}: {label}: expected a finite number, got {value!r}")
    return float(value)


def _lat_lon(value: object, name: str, label: str) -> tuple[float, float]:
    if not isinstance(value, list) or len(value) < 2:
        raise PlanError(f"{name}: {label}: expected [lat, lon, ...]")
    lat = _number(value[0], name, f"{label}[0]")
    lon = _number(value[1], name, f"{label}[1]")
    _check_lat_lon(lat, lon, name, label)
    return lat, lon


def _check_lat_lon(lat: float, lon: float, name: str, label: str) -> None:
    if not -90.0 <= lat <= 90.0:
        raise PlanError(f"{name}: {label}: latitude {lat} outside [-90, 90]")
    if not -180.0 <= lon <= 180.0:
        raise PlanError(f"{name}: {label}: longitude {lon} outside [-180, 180]")


def _home(mission: dict[str, object], name: str) -> tuple[float, float, float]:
    value = mission.get("plannedHomePosition")
    if not isinstance(value, list) or len(value) != 3:
        raise PlanError(f"{name}: mission.plannedHomePosition: expected [lat, lon, alt]")
    lat, lon = _lat_lon(value, name, "mission.plannedHomePosition")
    return lat, lon, _number(value[2], name, "mission.plannedHomePosition[2]")


def _items(mission: dict[str, object], name: str, home_offset: int) -> tuple[tuple[Waypoint, ...], int]:
    items = mission.get("items")
    if not isinstance(items, list):
        raise PlanError(f"{name}: mission.items: missing or not a list")
    targets: list[Waypoint] = []
    for index, item in enumerate(items):
        label = f"mission.items[{index}]"
        if not isinstance(item, dict):
            raise PlanError(f"{name}: {label}: expected an object")
        kind = item.get("type")
        if kind != "SimpleItem":
            raise PlanError(f"{name}: {label}.type: {kind!r} not supported (only SimpleItem)")
        for key in ("command", "autoContinue", "frame", "params"):
            if key not in item:
                raise PlanError(f"{name}: {label}.{key}: missing")
        command = item["command"]
        if isinstance(command, bool) or not isinstance(command, int):
            raise PlanError(f"{name}: {label}.command: expected an integer MAV_CMD")
        params = item["params"]
        if not isinstance(params, list) or len(params) != 7:
            raise PlanError(f"{name}: {label}.params: expected 7 values")
        for k, value in enumerate(params):
            if value is not None:
                _number(value, name, f"{label}.params[{k}]")
        if command == MAV_CMD_NAV_WAYPOINT:
            lat = _number(params[4], name, f"{label}.params[4]")
            lon = _number(params[5], name, f"{label}.params[5]")
            _check_lat_lon(lat, lon, name, label)
            radius = 0.0 if params[1] is None else float(params[1])
            if radius < 0.0:
                raise PlanError(f"{name}: {label}.params[1]: acceptance radius {radius} < 0")
            targets.append(Waypoint(index + home_offset, lat, lon, radius))
    return tuple(targets), len(items) + home_offset


def _circle(value: object, name: str, label: str) -> FenceCircle:
    if not isinstance(value, dict) or not isinstance(value.get("circle"), dict):
        raise PlanError(f"{name}: {label}.circle: missing")
    circle = value["circle"]
    lat, lon = _lat_lon(circle.get("center"), name, f"{label}.circle.center")
    radius = _number(circle.get("radius"), name, f"{label}.circle.radius")
    if radius <= 0.0:
        raise PlanError(f"{name}: {label}.circle.radius: {radius} <= 0")
    # MAVSDK: a missing ``inclusion`` means an exclusion circle.
    return FenceCircle(lat, lon, radius, bool(value.get("inclusion", False)))


def _polygon(value: object, name: str, label: str) -> FencePolygon:
    if not isinstance(value, dict) or not isinstance(value.get("polygon"), list):
        raise PlanError(f"{name}: {label}.polygon: missing")
    vertices = tuple(_lat_lon(v, name, f"{label}.polygon[{i}]") for i, v in enumerate(value["polygon"]))
    if len(vertices) < 3:
        raise PlanError(f"{name}: {label}.polygon: {len(vertices)} vertices, need at least 3")
    # MAVSDK: a missing ``inclusion`` means an inclusion polygon.
    return FencePolygon(vertices, bool(value.get("inclusion", True)))
