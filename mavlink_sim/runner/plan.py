"""What the runner needs to know about a QGroundControl ``.plan`` file.

The runner never uploads from this: MAVSDK imports and uploads the file itself (the interoperability check).
The file is read once, by the project's one plan reader (:func:`mavlink_sim.plan.parse_plan`, which checks
MAVSDK 4.1's acceptance rules and names the file, the key and the reason on bad input) before any process
starts; this module turns its item lists, as the vehicle will hold them, into the targets (with the mission
sequence numbers they get on the vehicle), safety zones and rally points for the report and the figures.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from mavlink_sim import plan as plan_items
from mavlink_sim.plan import PlanFileError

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
_FENCE_POLYGON_INCLUSION = 5001
_FENCE_POLYGON_EXCLUSION = 5002
_FENCE_CIRCLE_INCLUSION = 5003
_FENCE_CIRCLE_EXCLUSION = 5004
_RALLY_POINT = 5100
ARDUPILOT_HOME_OFFSET = 1
"""MAVSDK prepends home as item 0 when the vehicle is ArduPilot, so plan item i becomes mission seq i + 1."""

PlanError = PlanFileError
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
    return _from_items(str(path), plan_items.read_plan(path, home_at_zero=home_offset == ARDUPILOT_HOME_OFFSET))


def parse_plan(text: str, name: str = "<plan>", home_offset: int = ARDUPILOT_HOME_OFFSET) -> Plan:
    """Parse and check the text of a ``.plan`` file (see :func:`load_plan`)."""
    return _from_items(name, plan_items.parse_plan(text, name, home_at_zero=home_offset == ARDUPILOT_HOME_OFFSET))


def _deg(value_e7: int) -> float:
    return value_e7 / 1e7


def _from_items(name: str, items: plan_items.Plan) -> Plan:
    mission, fence, rally = items.mission, items.fence, items.rally
    home_lat_deg, home_lon_deg = items.home_lat_deg, items.home_lon_deg
    if home_lat_deg is None or home_lon_deg is None:
        raise PlanError(f"{name}: mission.plannedHomePosition: missing")
    # read_plan puts the planned home at seq 0 (frame GLOBAL_INT) for an ArduPilot vehicle.
    has_home = bool(mission) and mission[0].frame == 5 and mission[0].command == MAV_CMD_NAV_WAYPOINT
    home_alt_m = mission[0].z if has_home else 0.0
    first_plan_seq = 1 if has_home else 0
    targets = tuple(
        Waypoint(item.seq, _deg(item.x), _deg(item.y), item.param2)
        for item in mission[first_plan_seq:]
        if item.command == MAV_CMD_NAV_WAYPOINT
    )
    circles = tuple(
        FenceCircle(_deg(item.x), _deg(item.y), item.param1, item.command == _FENCE_CIRCLE_INCLUSION)
        for item in fence
        if item.command in (_FENCE_CIRCLE_INCLUSION, _FENCE_CIRCLE_EXCLUSION)
    )
    polygons: list[FencePolygon] = []
    vertex_items = [i for i in fence if i.command in (_FENCE_POLYGON_INCLUSION, _FENCE_POLYGON_EXCLUSION)]
    while vertex_items:
        count = int(vertex_items[0].param1)
        run, vertex_items = vertex_items[:count], vertex_items[count:]
        vertices = tuple((_deg(v.x), _deg(v.y)) for v in run)
        polygons.append(FencePolygon(vertices, run[0].command == _FENCE_POLYGON_INCLUSION))
    points = tuple((_deg(item.x), _deg(item.y)) for item in rally if item.command == _RALLY_POINT)
    return Plan(
        path=name,
        home=(home_lat_deg, home_lon_deg, home_alt_m),
        targets=targets,
        mission_count=len(mission),
        circles=circles,
        polygons=tuple(polygons),
        rally=points,
    )
