"""world.toml loading and its errors: each names the file, the key and the reason."""

from __future__ import annotations

import math
from importlib import resources
from pathlib import Path

import pytest

from mavlink_sim.world import CircleObstacle, PolygonObstacle, WorldError, clearance_m, load_world

ECHO = Path(str(resources.files("mavlink_sim") / "scenarios" / "echo_park" / "world.toml"))

GOOD = """
[origin]
lat = 34.0
lon = -118.0

[vessel]
profile = "qboat_i"
start = { north = 0.0, east = 0.0, heading_deg = 90.0 }

[shore]
points = [[-50.0, -50.0], [-50.0, 50.0], [50.0, 50.0], [50.0, -50.0]]

[[obstacle]]
name = "rock"
shape = "circle"
north = 20.0
east = 0.0
radius = 3.0

[[obstacle]]
name = "pier"
shape = "polygon"
points = [[-20.0, -5.0], [-20.0, 5.0], [-25.0, 5.0], [-25.0, -5.0]]

[wind]
mean_speed = 2.0
gust_speed = 4.0
from_deg = 180.0

[current]
speed = 0.2
to_deg = 45.0

[sensors]
gps_rate_hz = 5
compass_rate_hz = 50
gyro_rate_hz = 200

[run]
seed = 11
"""


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "world.toml"
    path.write_text(text, encoding="utf-8")
    return path


def test_echo_park_loads():
    world = load_world(ECHO)
    assert world.path == str(ECHO)
    assert (world.origin_lat_deg, world.origin_lon_deg) == (34.0727, -118.2606)
    assert world.vessel_profile == "qboat_i"
    assert (world.start_north_m, world.start_east_m, world.start_heading_rad) == (-110.0, -40.0, 0.0)
    assert len(world.shore) == 4
    names = [o.name for o in world.obstacles]
    assert names == ["island_north", "island_south", "island_centre", "fountain", "dock"]
    assert isinstance(world.obstacles[3], CircleObstacle)
    assert world.obstacles[3].radius_m == 4.0
    assert isinstance(world.obstacles[4], PolygonObstacle)
    assert world.wind.mean_speed_m_s == 1.39
    assert world.wind.gust_speed_m_s == 3.06
    assert world.wind.from_rad == pytest.approx(math.radians(240.0))
    assert world.sensors.compass_hz == 32.0
    assert world.seed == 2009


def test_every_field_read(tmp_path):
    world = load_world(write(tmp_path, GOOD))
    assert world.start_heading_rad == pytest.approx(math.pi / 2)
    assert world.current.speed_m_s == 0.2
    assert world.current.to_rad == pytest.approx(math.pi / 4)
    assert world.sensors.gps_hz == 5.0
    assert world.seed == 11


def test_optional_tables_default(tmp_path):
    text = '[origin]\nlat = 1.0\nlon = 2.0\n[vessel]\nprofile = "otter"\n'
    text += "start = { north = 0, east = 0, heading_deg = 0 }\n"
    world = load_world(write(tmp_path, text))
    assert world.shore == ()
    assert world.obstacles == ()
    assert world.wind.mean_speed_m_s == 0.0
    assert world.sensors.gps_hz == 1.0
    assert world.seed == 0
    assert clearance_m(world, 0.0, 0.0) == math.inf


BAD = [
    ("lat = 34.0\n", "", "origin.lat", "missing key"),
    ("lat = 34.0", "lat = 134.0", "origin.lat", "above the maximum"),
    ("lat = 34.0", 'lat = "north"', "origin.lat", "expected a number"),
    ("lat = 34.0", "lat = true", "origin.lat", "expected a number"),
    ('profile = "qboat_i"', 'profile = "titanic"', "vessel.profile", "unknown vessel profile 'titanic'"),
    ("heading_deg = 90.0 }", "heading = 90.0 }", "vessel.start.heading", "unknown key"),
    ("radius = 3.0", "radius = -3.0", "obstacle[0].radius", "must be positive"),
    ('shape = "circle"', 'shape = "blob"', "obstacle[0].shape", "unknown shape 'blob'"),
    ('name = "pier"', 'name = "rock"', "obstacle[1].name", "duplicate obstacle name"),
    (
        "[[-20.0, -5.0], [-20.0, 5.0], [-25.0, 5.0], [-25.0, -5.0]]",
        "[[-20.0, -5.0], [-25.0, 5.0], [-20.0, 5.0], [-25.0, -5.0]]",
        "obstacle[1].points",
        "self-intersecting",
    ),
    (
        "[[-20.0, -5.0], [-20.0, 5.0], [-25.0, 5.0], [-25.0, -5.0]]",
        "[[-20.0, -5.0], [-20.0, 5.0]]",
        "obstacle[1].points",
        "at least 3",
    ),
    (
        "[[-20.0, -5.0], [-20.0, 5.0], [-25.0, 5.0], [-25.0, -5.0]]",
        "[[-20.0, -5.0], [-20.0, 5.0], [-20.0, 9.0]]",
        "obstacle[1].points",
        "zero area",
    ),
    (
        "[[-20.0, -5.0], [-20.0, 5.0], [-25.0, 5.0], [-25.0, -5.0]]",
        '[[-20.0, -5.0], [-20.0, "x"], [-25.0, 5.0]]',
        "obstacle[1].points[1]",
        "[north, east] pair",
    ),
    ("gust_speed = 4.0", "gust_speed = 1.0", "wind.gust_speed", "below the mean speed"),
    ("gps_rate_hz = 5", "gps_rate_hz = 0", "sensors.gps_rate_hz", "must be positive"),
    ("seed = 11", "seed = 1.5", "run.seed", "expected an integer"),
    ("[run]", "[rn]", "rn", "unknown key"),
    (
        "north = 20.0\neast = 0.0\nradius = 3.0",
        "north = 1.0\neast = 0.0\nradius = 3.0",
        "vessel.start",
        "touching obstacle 'rock'",
    ),
    ("north = 0.0, east = 0.0,", "north = 49.8, east = 0.0,", "vessel.start", "outside the shore"),
    ("[origin]", "[origin", "(toml)", "line"),
]


@pytest.mark.parametrize(("old", "new", "key", "reason"), BAD, ids=[f"{b[2]}-{b[3]}" for b in BAD])
def test_errors_name_file_key_and_reason(tmp_path, old, new, key, reason):
    assert old in GOOD
    path = write(tmp_path, GOOD.replace(old, new, 1))
    with pytest.raises(WorldError) as info:
        load_world(path)
    message = str(info.value)
    assert message.startswith(f"{path}: {key}: "), message
    assert reason in message
    assert info.value.key == key


def test_missing_file(tmp_path):
    path = tmp_path / "nope.toml"
    with pytest.raises(WorldError, match=r"nope\.toml: \(file\): "):
        load_world(path)


def test_clearance_signed_distances():
    world = load_world(ECHO)
    # fountain: centre (20, 8), radius 4
    assert clearance_m(world, 20.0, 14.0) == pytest.approx(2.0)
    assert clearance_m(world, 20.0, 9.0) == pytest.approx(-3.0)
    # shore: north edge at 125
    assert clearance_m(world, 124.0, -20.0) == pytest.approx(1.0)
    assert clearance_m(world, 126.0, -20.0) == pytest.approx(-1.0)
    # inside the dock (98..101 north, -55..-40 east): 1 m from its south edge
    assert clearance_m(world, 99.0, -45.0) == pytest.approx(-1.0)
