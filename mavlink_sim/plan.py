"""Read a QGroundControl ``.plan`` file into mission, fence and rally item lists (for ``--plan``).

The lists are what QGC / MAVSDK would upload (see the project's MAVLink notes, section 4): for the
ArduPilot flavour a home item (``MAV_CMD_NAV_WAYPOINT``, frame GLOBAL_INT, from
``plannedHomePosition``) is prepended at seq 0; fence polygons become vertex items (5001 inclusion /
5002 exclusion, p1 = vertex count, frame 0) followed by circles (5003 / 5004, p1 = radius) and the
``breachReturn`` point (5000); rally points are 5100 items in frame 3. ``null`` params are NaN.
Coordinates become degE7 integers. Errors name the file and the field: ``"<file>: <field>: <reason>"``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mavlink_sim.codec import MissionItem

__all__ = ["Plan", "PlanFileError", "parse_plan", "read_plan"]

_NAV_WAYPOINT = 16


class PlanFileError(ValueError):
    """A plan file that cannot be read; ``str()`` is ``"<file>: <field>: <reason>"``."""


@dataclass(frozen=True, slots=True)
class Plan:
    """Item lists of one plan file, numbered from 0."""

    mission: tuple[MissionItem, ...]
    fence: tuple[MissionItem, ...]
    rally: tuple[MissionItem, ...]
    home_lat_deg: float | None
    home_lon_deg: float | None


def _fail(path: str, field: str, reason: str) -> PlanFileError:
    return PlanFileError(f"{path}: {field}: {reason}")


def _number(path: str, field: str, value: Any, allow_null: bool = False) -> float:  # noqa: ANN401 - JSON
    if value is None and allow_null:
        return math.nan
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise _fail(path, field, f"{value!r} is not a number")
    return float(value)


def _lat_lon(path: str, field: str, value: Any) -> tuple[float, float]:  # noqa: ANN401 - JSON
    if not isinstance(value, list) or len(value) < 2:
        raise _fail(path, field, "expected [lat, lon, ...]")
    lat = _number(path, f"{field}[0]", value[0])
    lon = _number(path, f"{field}[1]", value[1])
    if not -90.0 <= lat <= 90.0:
        raise _fail(path, f"{field}[0]", f"latitude {lat} out of range")
    if not -180.0 <= lon <= 180.0:
        raise _fail(path, f"{field}[1]", f"longitude {lon} out of range")
    return lat, lon


def _e7(angle_deg: float) -> int:
    return round(angle_deg * 1e7)


def _section(path: str, data: dict[str, Any], name: str) -> dict[str, Any]:
    section = data.get(name)
    if section is None:
        raise _fail(path, name, "missing (MAVSDK and QGroundControl need it; empty lists are fine)")
    if not isinstance(section, dict):
        raise _fail(path, name, "not an object")
    return section


def read_plan(path: str | Path, home_at_zero: bool = True) -> Plan:
    """Read ``path``; :class:`PlanFileError` naming the file and field on bad input."""
    name = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise _fail(name, "file", "not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise _fail(name, "file", f"cannot read: {getattr(exc, 'strerror', None) or exc}") from None
    return parse_plan(text, name, home_at_zero)


def _expect_version(path: str, data: dict[str, Any], field: str, wanted: int) -> None:
    value = data.get("version")
    if value != wanted:
        raise _fail(path, field, f"expected {wanted}, got {value!r}")


def parse_plan(text: str, name: str = "<plan>", home_at_zero: bool = True) -> Plan:  # noqa: PLR0912, PLR0915 - one check per field
    """Parse the text of a ``.plan`` file (see :func:`read_plan`).

    The acceptance rules are MAVSDK 4.1's importer's (which ``nsb-run`` uploads with): top ``version`` 1,
    ``mission.version`` 2, ``geoFence`` and ``rallyPoints`` present with version 2, every SimpleItem with
    ``command``, ``autoContinue``, ``frame`` and seven ``params``. QGroundControl writes all of these.
    """
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise _fail(name, "json", f"line {exc.lineno}: {exc.msg}") from None
    if not isinstance(data, dict) or data.get("fileType", "Plan") != "Plan":
        raise _fail(name, "fileType", "not a QGroundControl plan")
    _expect_version(name, data, "version", 1)
    mission = _section(name, data, "mission")
    _expect_version(name, mission, "mission.version", 2)
    items_json = mission.get("items", [])
    if not isinstance(items_json, list):
        raise _fail(name, "mission.items", "not a list")
    mission_items: list[MissionItem] = []
    home_lat = home_lon = None
    home = mission.get("plannedHomePosition")
    if home is not None:
        home_lat, home_lon = _lat_lon(name, "mission.plannedHomePosition", home)
        home_alt = _number(name, "mission.plannedHomePosition[2]", home[2]) if len(home) > 2 else 0.0
        if home_at_zero:
            mission_items.append(
                MissionItem(0, 5, 16, 0, 1, 0.0, 0.0, 0.0, 0.0, _e7(home_lat), _e7(home_lon), home_alt, 0)
            )
    elif home_at_zero:
        raise _fail(name, "mission.plannedHomePosition", "missing (needed for home at seq 0)")
    for i, raw in enumerate(items_json):
        field = f"mission.items[{i}]"
        if not isinstance(raw, dict):
            raise _fail(name, field, "not an object")
        if raw.get("type", "SimpleItem") != "SimpleItem":
            raise _fail(name, f"{field}.type", f"{raw.get('type')!r} items are not supported (only SimpleItem)")
        for key in ("command", "autoContinue", "frame", "params"):
            if key not in raw:
                raise _fail(name, f"{field}.{key}", "missing")
        params = raw["params"]
        if not isinstance(params, list) or len(params) != 7:
            raise _fail(name, f"{field}.params", "expected 7 values")
        p = [_number(name, f"{field}.params[{k}]", v, allow_null=True) for k, v in enumerate(params)]
        frame = int(_number(name, f"{field}.frame", raw["frame"]))
        command = int(_number(name, f"{field}.command", raw["command"]))
        if frame == 2:
            x, y = int(p[4]) if math.isfinite(p[4]) else 0, int(p[5]) if math.isfinite(p[5]) else 0
        elif command == _NAV_WAYPOINT and not (math.isfinite(p[4]) and math.isfinite(p[5])):
            raise _fail(name, f"{field}.params", "a waypoint needs a latitude and a longitude")
        else:
            if math.isfinite(p[4]) and not -90.0 <= p[4] <= 90.0:
                raise _fail(name, f"{field}.params[4]", f"latitude {p[4]} out of range")
            if math.isfinite(p[5]) and not -180.0 <= p[5] <= 180.0:
                raise _fail(name, f"{field}.params[5]", f"longitude {p[5]} out of range")
            x = _e7(p[4]) if math.isfinite(p[4]) else 0
            y = _e7(p[5]) if math.isfinite(p[5]) else 0
        z = p[6] if math.isfinite(p[6]) else 0.0
        auto = 1 if raw.get("autoContinue", True) else 0
        mission_items.append(
            MissionItem(len(mission_items), frame, command, 0, auto, p[0], p[1], p[2], p[3], x, y, z, 0)
        )

    fence = _section(name, data, "geoFence")
    _expect_version(name, fence, "geoFence.version", 2)
    fence_items: list[MissionItem] = []
    for i, poly in enumerate(fence.get("polygons", [])):
        field = f"geoFence.polygons[{i}]"
        vertices = poly.get("polygon") if isinstance(poly, dict) else None
        if not isinstance(vertices, list) or len(vertices) < 3:
            raise _fail(name, f"{field}.polygon", "needs at least 3 vertices")
        command = 5001 if poly.get("inclusion", True) else 5002
        for k, vertex in enumerate(vertices):
            lat, lon = _lat_lon(name, f"{field}.polygon[{k}]", vertex)
            fence_items.append(
                MissionItem(
                    len(fence_items), 0, command, 0, 1, float(len(vertices)), 0.0, 0.0, 0.0, _e7(lat), _e7(lon), 0.0, 1
                )
            )
    for i, circle in enumerate(fence.get("circles", [])):
        field = f"geoFence.circles[{i}]"
        body = circle.get("circle") if isinstance(circle, dict) else None
        if not isinstance(body, dict):
            raise _fail(name, f"{field}.circle", "missing or not an object")
        lat, lon = _lat_lon(name, f"{field}.circle.center", body.get("center"))
        radius = _number(name, f"{field}.circle.radius", body.get("radius"))
        if radius <= 0.0:
            raise _fail(name, f"{field}.circle.radius", f"{radius} must be > 0")
        command = 5003 if circle.get("inclusion", False) else 5004
        fence_items.append(
            MissionItem(len(fence_items), 0, command, 0, 1, radius, 0.0, 0.0, 0.0, _e7(lat), _e7(lon), 0.0, 1)
        )
    breach = fence.get("breachReturn")
    if breach:
        lat, lon = _lat_lon(name, "geoFence.breachReturn", breach)
        alt = _number(name, "geoFence.breachReturn[2]", breach[2]) if len(breach) > 2 else 0.0
        fence_items.append(MissionItem(len(fence_items), 3, 5000, 0, 1, 0.0, 0.0, 0.0, 0.0, _e7(lat), _e7(lon), alt, 1))

    rally = _section(name, data, "rallyPoints")
    _expect_version(name, rally, "rallyPoints.version", 2)
    rally_items: list[MissionItem] = []
    for i, point in enumerate(rally.get("points", [])):
        field = f"rallyPoints.points[{i}]"
        lat, lon = _lat_lon(name, field, point)
        alt = _number(name, f"{field}[2]", point[2]) if len(point) > 2 else 0.0
        rally_items.append(MissionItem(i, 3, 5100, 0, 1, 0.0, 0.0, 0.0, 0.0, _e7(lat), _e7(lon), alt, 2))
    return Plan(tuple(mission_items), tuple(fence_items), tuple(rally_items), home_lat, home_lon)
