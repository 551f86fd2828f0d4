"""The truth track CSV and the open-loop ``nsb-sim response`` experiment."""

from __future__ import annotations

import csv
import math

import pytest

from mavlink_sim.boat import Boat
from mavlink_sim.response import main_response, open_water
from mavlink_sim.track import TRACK_HEADER, TrackWriter
from params.vessels import QBOAT_I

HEADER = (
    "t_s,lat,lon,north_m,east_m,heading_deg,course_deg,speed_mps,yaw_rate_dps,thrust_left_n,thrust_right_n,"
    "rudder_deg,wind_speed_mps,wind_from_deg,contact"
)


def test_header_is_the_contract():
    assert TRACK_HEADER == HEADER


def test_track_rows(tmp_path):
    path = tmp_path / "t.csv"
    boat = Boat(open_water("qboat_i"), QBOAT_I, 0)
    boat.set_inputs(0.0, 0.0, -1.0)
    with TrackWriter(path) as writer:
        for _ in range(5):
            boat.advance(0.1)
            writer.write(boat.truth, 34.5, -118.25)
    lines = path.read_text().splitlines()
    assert lines[0] == HEADER
    rows = list(csv.DictReader(lines))
    assert len(rows) == 5
    assert rows[-1]["t_s"] == "0.500"
    assert rows[-1]["lat"] == "34.50000000"
    assert float(rows[-1]["rudder_deg"]) == pytest.approx(-30.0)
    assert rows[-1]["contact"] == ""
    assert 0.0 <= float(rows[-1]["heading_deg"]) < 360.0
    with pytest.raises(ValueError, match="closed"):
        writer.write(boat.truth, 0.0, 0.0)


def test_response_writes_a_10_hz_track_and_reaches_top_speed(tmp_path, capsys):
    path = tmp_path / "r.csv"
    status = main_response(
        ["--vessel", "qboat_i", "--thrust-left", "10", "--thrust-right", "10", "--duration", "30", "--track", str(path)]
    )
    assert status == 0
    rows = list(csv.DictReader(path.read_text().splitlines()))
    assert len(rows) == 301
    assert float(rows[-1]["t_s"]) == pytest.approx(30.0)
    assert float(rows[-1]["speed_mps"]) == pytest.approx(1.81, abs=0.01)
    assert float(rows[-1]["north_m"]) > 40.0
    assert "speed 1.810 m/s" in capsys.readouterr().out


def test_response_spin_with_rudder(tmp_path):
    path = tmp_path / "r.csv"
    argv = ["--thrust-left", "5", "--thrust-right", "-5", "--rudder-deg", "0", "--duration", "40", "--track", str(path)]
    assert main_response(argv) == 0
    last = list(csv.DictReader(path.read_text().splitlines()))[-1]
    assert float(last["yaw_rate_dps"]) == pytest.approx(11.4, abs=0.5)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--vessel", "titanic"], "--vessel: unknown vessel profile 'titanic'"),
        (["--thrust-left", "12"], "--thrust-left: 12 N is outside [-5, 10] N for qboat_i"),
        (["--thrust-right", "nan"], "--thrust-right: nan N is outside"),
        (["--rudder-deg", "40"], "--rudder-deg: 40 deg is outside"),
        (["--duration", "-1"], "--duration: -1 s must be in"),
    ],
)
def test_response_bad_input_exits_2_naming_the_option(tmp_path, capsys, argv, message):
    base = {
        "--vessel": "qboat_i",
        "--thrust-left": "1",
        "--thrust-right": "1",
        "--duration": "1",
        "--track": str(tmp_path / "x.csv"),
    }
    base[argv[0]] = argv[1]
    args = [item for pair in base.items() for item in pair]
    if argv[0] == "--rudder-deg":
        args += argv
    assert main_response(args) == 2
    assert message in capsys.readouterr().err


def test_response_bad_world_and_bad_track_exit_2(tmp_path, capsys):
    bad = tmp_path / "w.toml"
    bad.write_text("[origin]\nlat = 1\n")
    common = ["--thrust-left", "1", "--thrust-right", "1", "--duration", "1"]
    assert main_response([*common, "--track", str(tmp_path / "x.csv"), "--world", str(bad)]) == 2
    assert f"{bad}: origin.lon: missing key" in capsys.readouterr().err
    assert main_response([*common, "--track", str(tmp_path / "no" / "dir" / "x.csv")]) == 2
    assert "x.csv: (file):" in capsys.readouterr().err


def test_response_missing_option_is_an_argparse_error():
    assert main_response(["--thrust-left", "1"]) == 2


def test_response_with_world_wind_and_seed(tmp_path):
    world = tmp_path / "w.toml"
    world.write_text(
        '[origin]\nlat = 10.0\nlon = 20.0\n[vessel]\nprofile = "qboat_i"\n'
        "start = { north = 0, east = 0, heading_deg = 0 }\n"
        "[wind]\nmean_speed = 3.0\ngust_speed = 5.0\nfrom_deg = 270.0\n"
    )
    path = tmp_path / "r.csv"
    argv = [
        "--thrust-left",
        "0",
        "--thrust-right",
        "0",
        "--duration",
        "60",
        "--track",
        str(path),
        "--world",
        str(world),
    ]
    assert main_response([*argv, "--seed", "3"]) == 0
    rows = list(csv.DictReader(path.read_text().splitlines()))
    assert float(rows[0]["lat"]) == pytest.approx(10.0)
    assert float(rows[-1]["east_m"]) > 1.0  # blown east
    assert math.isclose(float(rows[-1]["wind_from_deg"]), 270.0, abs_tol=40.0)
