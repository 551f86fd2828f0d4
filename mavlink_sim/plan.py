"""Read a QGroundControl ``.plan`` file into mission, fence and rally item lists (for ``--plan``).

The lists are what QGC / MAVSDK would upload (see the project's MAVLink notes, section 4): for the
ArduPilot flavour a home item (``MAV_CMD_NAV_WAYPOINT``, frame GLOBAL_INT, from
``plannedHomePosition``) is prepended at seq 0; fence polygons become vertex items (5001 inclusion /
5002 exclusion, p1 = vertex count, frame 0) followed by circles (5003 / 5004, p1 = radius) and the
``breachReturn`` point (5000); rally points are 5100 items in frame 3. ``null`` params are NaN.
Coordinates become degE7 integers. Errors name the file and the field: ``"<file>: <field>: <reason>"``.

What is refused beyond MAVSDK's rules (a file is input like any other): a duplicate key in one object,
``NaN``/``Infinity`` literals and numbers beyond a double (not JSON; QGC writes ``null``), a value that
does not fit its MISSION_ITEM_INT field (command and frame whole numbers in range, params within float32,
at most 65535 items of a kind), a fence polygon that is not simple (:mod:`mavlink_sim.polygons`), a radius
that is not positive, a negative acceptance radius, two ``doJumpId`` alike, a waypoint at the position of
the waypoint before it (a zero-length leg), an unknown key that looks like a typo of one QGC writes
(``"inclusoin"``; other unknown keys are tolerated, as QGC and MAVSDK tolerate them), and an item the
simulated vehicle would refuse on upload (:func:`mavlink_sim.missions.validate_items`: an unsupported
command or frame, a bad param), named by its JSON path rather than found at upload time.
"""

from __future__ import annotations

import difflib
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mavlink_sim.codec import MissionItem, mavlink
from mavlink_sim.missions import FENCE, MISSION, RALLY, validate_items
from mavlink_sim.polygons import open_ring, polygon_problem

__all__ = ["MAX_ITEMS", "Plan", "PlanFileError", "parse_plan", "read_plan"]

_NAV_WAYPOINT = 16
_FLOAT32_MAX = 3.4028234663852886e38
MAX_ITEMS = 65535
"""Items of one kind: MISSION_COUNT's ``count`` is a uint16."""

# Every key QGroundControl writes in each object (QGC's MissionController, SimpleMissionItem, GeoFenceController,
# QGCFencePolygon, QGCFenceCircle, QGCMapCircle, RallyPointController save functions); an unknown key close to
# one of these is a typo.
_KEYS: Mapping[str, frozenset[str]] = {
    "": frozenset({"fileType", "geoFence", "groundStation", "mission", "rallyPoints", "version"}),
    "mission": frozenset(
        {
            "cruiseSpeed",
            "firmwareType",
            "globalPlanAltitudeMode",
            "hoverSpeed",
            "items",
            "plannedHomePosition",
            "vehicleType",
            "version",
        }
    ),
    "item": frozenset(
        {
            "AMSLAltAboveTerrain",
            "Altitude",
            "AltitudeMode",
            "autoContinue",
            "command",
            "doJumpId",
            "frame",
            "params",
            "type",
        }
    ),
    "geoFence": frozenset({"breachReturn", "circles", "polygons", "version"}),
    "polygon": frozenset({"inclusion", "polygon", "version"}),
    "circle": frozenset({"circle", "inclusion", "version"}),
    "circle.circle": frozenset({"center", "radius"}),
    "rallyPoints": frozenset({"points", "version"}),
}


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


# ---------------------------------------------------------------------------------------- JSON decoding


class _Object(dict[str, Any]):
    """A decoded JSON object; ``duplicate`` names a key that occurred twice in it (the last value is kept)."""

    duplicate: str | None = None


class _NotFinite:
    """What the decoder leaves for ``NaN``, ``Infinity`` or a number beyond a double (found by :func:`_bad_value`)."""

    def __init__(self, text: str) -> None:
        self.text = text


def _object(pairs: list[tuple[str, Any]]) -> _Object:
    obj = _Object(pairs)
    if len(obj) != len(pairs):
        seen: set[str] = set()
        for key, _ in pairs:
            if key in seen:
                obj.duplicate = key
                break
            seen.add(key)
    return obj


def _float(text: str) -> float | _NotFinite:
    value = float(text)
    return value if math.isfinite(value) else _NotFinite(text)


def _bad_value(value: Any, field: str) -> tuple[str, str] | None:  # noqa: ANN401 - JSON
    """The first duplicate key or non-finite number in the decoded document: ``(field, reason)``."""
    if isinstance(value, _NotFinite):
        return field, f"{value.text} is not a finite number (QGroundControl writes null for an unset param)"
    if isinstance(value, _Object):
        if value.duplicate is not None:
            return f"{field}.{value.duplicate}" if field else value.duplicate, "duplicate key"
        for key, item in value.items():
            found = _bad_value(item, f"{field}.{key}" if field else key)
            if found is not None:
                return found
    elif isinstance(value, list):
        for i, item in enumerate(value):
            found = _bad_value(item, f"{field}[{i}]")
            if found is not None:
                return found
    return None


# ------------------------------------------------------------------------------------------ field checks


def _typos(path: str, field: str, obj: Mapping[str, Any], kind: str) -> None:
    """Refuse an unknown key that looks like a misspelt one of ``_KEYS[kind]``."""
    known = _KEYS[kind]
    lowered = {k.lower(): k for k in known}
    for key in obj:
        if key in known:
            continue
        close = lowered.get(key.lower()) or next(iter(difflib.get_close_matches(key, known, n=1, cutoff=0.8)), None)
        if close is not None:
            where = f"{field}.{key}" if field else key
            raise _fail(path, where, f"unknown key (did you mean {close!r}?)")


def _number(
    path: str,
    field: str,
    value: Any,  # noqa: ANN401 - JSON
    allow_null: bool = False,
    limit: float = _FLOAT32_MAX,
) -> float:
    if value is None and allow_null:
        return math.nan
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise _fail(path, field, f"{value!r} is not a number")
    number = float(value)
    if not math.isfinite(number):
        raise _fail(path, field, f"{value!r} is not a finite number")
    if abs(number) > limit:
        raise _fail(path, field, f"{value!r} does not fit a float32 (|value| <= {limit:.4g})")
    return number


def _whole(path: str, field: str, value: Any, maximum: int) -> int:  # noqa: ANN401 - JSON
    number = _number(path, field, value, limit=math.inf)
    if not number.is_integer() or not 0 <= number <= maximum:
        raise _fail(path, field, f"{value!r} is not a whole number in 0..{maximum}")
    return int(number)


def _flag(path: str, field: str, value: Any) -> bool:  # noqa: ANN401 - JSON
    if not isinstance(value, bool):
        raise _fail(path, field, f"{value!r} is not true or false")
    return value


def _json_type(value: Any) -> str:  # noqa: ANN401 - JSON
    names = {dict: "an object", _Object: "an object", str: "a string", bool: "a boolean", list: "a list"}
    return "null" if value is None else names.get(type(value), "a number")


def _list(path: str, field: str, value: Any) -> list[Any]:  # noqa: ANN401 - JSON
    if not isinstance(value, list):
        raise _fail(path, field, f"not a list (got {_json_type(value)})")
    if len(value) > MAX_ITEMS:
        raise _fail(path, field, f"{len(value)} entries, at most {MAX_ITEMS} (MISSION_COUNT is a uint16)")
    return value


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


def _altitude(path: str, field: str, value: list[Any]) -> float:
    return _number(path, f"{field}[2]", value[2]) if len(value) > 2 else 0.0


def _e7(angle_deg: float) -> int:
    return round(angle_deg * 1e7)


def _section(path: str, data: dict[str, Any], name: str) -> dict[str, Any]:
    section = data.get(name)
    if section is None:
        raise _fail(path, name, "missing (MAVSDK and QGroundControl need it; empty lists are fine)")
    if not isinstance(section, dict):
        raise _fail(path, name, "not an object")
    _typos(path, name, section, name)
    return section


def _polygon_check(path: str, field: str, vertices: list[tuple[float, float]]) -> None:
    """A fence polygon must be simple (:func:`mavlink_sim.polygons.polygon_problem`).

    Checked on the degE7 integers the vehicle gets, as offsets from the first vertex: crossing and zero area
    do not change under that (affine) map of the plane, and the integers make a collinear ring exactly flat.
    """
    lat0, lon0 = _e7(vertices[0][0]), _e7(vertices[0][1])
    local = [(float(_e7(lat) - lat0), float(_e7(lon) - lon0)) for lat, lon in vertices]
    problem = polygon_problem(open_ring(local), min_area=0.5)
    if problem is not None:
        raise _fail(path, field, problem)


def read_plan(path: str | Path, home_at_zero: bool = True) -> Plan:
    """Read ``path``; :class:`PlanFileError` naming the file and field on bad input."""
    name = str(path)
    try:
        data = Path(path).read_bytes()
    except FileNotFoundError:
        raise _fail(name, "file", "not found") from None
    except OSError as exc:
        raise _fail(name, "file", f"cannot read: {exc.strerror or exc}") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise _fail(name, "file", f"line {line}: not UTF-8 text (byte 0x{data[exc.start]:02x})") from None
    return parse_plan(text, name, home_at_zero)


def _expect_version(path: str, data: dict[str, Any], field: str, wanted: int) -> None:
    value = data.get("version")
    if value != wanted or isinstance(value, bool):
        raise _fail(path, field, f"expected {wanted}, got {value!r}")


def parse_plan(text: str, name: str = "<plan>", home_at_zero: bool = True) -> Plan:
    """Parse the text of a ``.plan`` file (see :func:`read_plan`).

    The acceptance rules are MAVSDK 4.1's importer's (which ``nsb-run`` uploads with): top ``version`` 1,
    ``mission.version`` 2, ``geoFence`` and ``rallyPoints`` present with version 2, every SimpleItem with
    ``command``, ``autoContinue``, ``frame`` and seven ``params``. QGroundControl writes all of these.
    The module's docstring lists what else is refused.
    """
    try:
        data = json.loads(text, object_pairs_hook=_object, parse_constant=_NotFinite, parse_float=_float)
    except json.JSONDecodeError as exc:
        raise _fail(name, "json", f"line {exc.lineno}: {exc.msg}") from None
    except RecursionError:
        raise _fail(name, "json", "nested too deeply") from None
    bad = _bad_value(data, "")
    if bad is not None:
        raise _fail(name, *bad)
    if not isinstance(data, dict) or data.get("fileType", "Plan") != "Plan":
        raise _fail(name, "fileType", "not a QGroundControl plan")
    _typos(name, "", data, "")
    _expect_version(name, data, "version", 1)
    mission_items, mission_fields, home_lat, home_lon = _mission(name, _section(name, data, "mission"), home_at_zero)
    fence_items, fence_fields = _fence(name, _section(name, data, "geoFence"))
    rally = _section(name, data, "rallyPoints")
    _expect_version(name, rally, "rallyPoints.version", 2)
    rally_items: list[MissionItem] = []
    for i, point in enumerate(_list(name, "rallyPoints.points", rally.get("points", []))):
        field = f"rallyPoints.points[{i}]"
        lat, lon = _lat_lon(name, field, point)
        alt = _altitude(name, field, point)
        rally_items.append(MissionItem(i, 3, 5100, 0, 1, 0.0, 0.0, 0.0, 0.0, _e7(lat), _e7(lon), alt, 2))
    rally_fields = [f"rallyPoints.points[{i}]" for i in range(len(rally_items))]
    for kind, items, fields in (
        (MISSION, mission_items, mission_fields),
        (FENCE, fence_items, fence_fields),
        (RALLY, rally_items, rally_fields),
    ):
        result, seq, reason = validate_items(items, kind, complete=True)
        if result != mavlink.MAV_MISSION_ACCEPTED:
            raise _fail(name, fields[seq] if 0 <= seq < len(fields) else "plan", f"{reason} (the vehicle refuses it)")
    return Plan(tuple(mission_items), tuple(fence_items), tuple(rally_items), home_lat, home_lon)


def _mission(
    name: str, mission: dict[str, Any], home_at_zero: bool
) -> tuple[list[MissionItem], list[str], float | None, float | None]:
    _expect_version(name, mission, "mission.version", 2)
    items_json = _list(name, "mission.items", mission.get("items", []))
    mission_items: list[MissionItem] = []
    fields: list[str] = []  # the JSON path of each item
    home_lat = home_lon = None
    home = mission.get("plannedHomePosition")
    if home is not None:
        home_lat, home_lon = _lat_lon(name, "mission.plannedHomePosition", home)
        home_alt = _altitude(name, "mission.plannedHomePosition", home)
        if home_at_zero:
            mission_items.append(
                MissionItem(0, 5, 16, 0, 1, 0.0, 0.0, 0.0, 0.0, _e7(home_lat), _e7(home_lon), home_alt, 0)
            )
            fields.append("mission.plannedHomePosition")
    elif home_at_zero:
        raise _fail(name, "mission.plannedHomePosition", "missing (needed for home at seq 0)")
    if len(items_json) + len(mission_items) > MAX_ITEMS:
        raise _fail(name, "mission.items", f"with home more than {MAX_ITEMS} items (MISSION_COUNT is a uint16)")
    jump_ids: dict[int, int] = {}
    previous_waypoint: tuple[int, int, int] | None = None  # (index, x, y) of the last NAV_WAYPOINT
    for i, raw in enumerate(items_json):
        field = f"mission.items[{i}]"
        item = _item(name, field, raw, len(mission_items))
        if "doJumpId" in raw:
            jump_id = _whole(name, f"{field}.doJumpId", raw["doJumpId"], 65535)
            if jump_id in jump_ids:
                raise _fail(name, f"{field}.doJumpId", f"{jump_id} is also mission.items[{jump_ids[jump_id]}]'s")
            jump_ids[jump_id] = i
        if item.command == _NAV_WAYPOINT and item.frame != 2:
            if previous_waypoint is not None and previous_waypoint[1:] == (item.x, item.y):
                where = f"mission.items[{previous_waypoint[0]}]"
                raise _fail(name, f"{field}.params", f"the same position as {where} (a zero-length leg)")
            previous_waypoint = (i, item.x, item.y)
        mission_items.append(item)
        fields.append(field)
    return mission_items, fields, home_lat, home_lon


def _item(name: str, field: str, raw: Any, seq: int) -> MissionItem:  # noqa: ANN401 - JSON
    """One SimpleItem of ``mission.items``, checked field by field."""
    if not isinstance(raw, dict):
        raise _fail(name, field, "not an object")
    _typos(name, field, raw, "item")
    if raw.get("type", "SimpleItem") != "SimpleItem":
        raise _fail(name, f"{field}.type", f"{raw.get('type')!r} items are not supported (only SimpleItem)")
    for key in ("command", "autoContinue", "frame", "params"):
        if key not in raw:
            raise _fail(name, f"{field}.{key}", "missing")
    params = raw["params"]
    if not isinstance(params, list) or len(params) != 7:
        raise _fail(name, f"{field}.params", "expected 7 values")
    p = [_number(name, f"{field}.params[{k}]", v, allow_null=True) for k, v in enumerate(params)]
    frame = _whole(name, f"{field}.frame", raw["frame"], 255)
    command = _whole(name, f"{field}.command", raw["command"], 65535)
    auto = 1 if _flag(name, f"{field}.autoContinue", raw["autoContinue"]) else 0
    if frame == 2:
        if any(math.isfinite(v) and abs(v) > 2**31 - 1 for v in p[4:6]):
            raise _fail(name, f"{field}.params", "x / y do not fit MISSION_ITEM_INT's int32")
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
    if command == _NAV_WAYPOINT and frame != 2 and math.isfinite(p[1]) and p[1] < 0.0:
        raise _fail(name, f"{field}.params[1]", f"acceptance radius {p[1]} < 0")
    z = p[6] if math.isfinite(p[6]) else 0.0
    return MissionItem(seq, frame, command, 0, auto, p[0], p[1], p[2], p[3], x, y, z, 0)


def _fence(name: str, fence: dict[str, Any]) -> tuple[list[MissionItem], list[str]]:
    _expect_version(name, fence, "geoFence.version", 2)
    fence_items: list[MissionItem] = []
    fields: list[str] = []  # the JSON path of each item
    for i, poly in enumerate(_list(name, "geoFence.polygons", fence.get("polygons", []))):
        field = f"geoFence.polygons[{i}]"
        if isinstance(poly, dict):
            _typos(name, field, poly, "polygon")
        vertices = poly.get("polygon") if isinstance(poly, dict) else None
        if not isinstance(vertices, list) or len(vertices) < 3:
            raise _fail(name, f"{field}.polygon", "needs at least 3 vertices")
        command = 5001 if _flag(name, f"{field}.inclusion", poly.get("inclusion", True)) else 5002
        points = [_lat_lon(name, f"{field}.polygon[{k}]", vertex) for k, vertex in enumerate(vertices)]
        _polygon_check(name, f"{field}.polygon", points)
        for k, (lat, lon) in enumerate(points):
            fields.append(f"{field}.polygon[{k}]")
            fence_items.append(
                MissionItem(
                    len(fence_items), 0, command, 0, 1, float(len(points)), 0.0, 0.0, 0.0, _e7(lat), _e7(lon), 0.0, 1
                )
            )
    for i, circle in enumerate(_list(name, "geoFence.circles", fence.get("circles", []))):
        field = f"geoFence.circles[{i}]"
        if isinstance(circle, dict):
            _typos(name, field, circle, "circle")
        body = circle.get("circle") if isinstance(circle, dict) else None
        if not isinstance(body, dict):
            raise _fail(name, f"{field}.circle", "missing or not an object")
        _typos(name, f"{field}.circle", body, "circle.circle")
        lat, lon = _lat_lon(name, f"{field}.circle.center", body.get("center"))
        radius = _number(name, f"{field}.circle.radius", body.get("radius"))
        if radius <= 0.0:
            raise _fail(name, f"{field}.circle.radius", f"{radius} must be > 0")
        command = 5003 if _flag(name, f"{field}.inclusion", circle.get("inclusion", False)) else 5004
        fields.append(field)
        fence_items.append(
            MissionItem(len(fence_items), 0, command, 0, 1, radius, 0.0, 0.0, 0.0, _e7(lat), _e7(lon), 0.0, 1)
        )
    breach = fence.get("breachReturn")
    if breach:
        lat, lon = _lat_lon(name, "geoFence.breachReturn", breach)
        alt = _altitude(name, "geoFence.breachReturn", breach)
        fields.append("geoFence.breachReturn")
        fence_items.append(MissionItem(len(fence_items), 3, 5000, 0, 1, 0.0, 0.0, 0.0, 0.0, _e7(lat), _e7(lon), alt, 1))
    if len(fence_items) > MAX_ITEMS:
        raise _fail(name, "geoFence", f"more than {MAX_ITEMS} fence items (MISSION_COUNT is a uint16)")
    return fence_items, fields
