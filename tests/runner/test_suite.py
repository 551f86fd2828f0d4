"""The scenario suite: its files load and mean what they say, its judge, ``nsb-run --suite``."""

from __future__ import annotations

import importlib.util
import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mavlink_sim.runner.__main__ import main
from mavlink_sim.runner.report import JUDGE_KEYS, REPORT_KEYS, ZonePolygon, zone_depth
from mavlink_sim.runner.scenario import load_scenario
from mavlink_sim.runner.suite import (
    PENETRATION_LIMITS_M,
    Expect,
    SuiteError,
    SuiteScenario,
    default_suite,
    discover,
    format_suite_table,
    judge,
    parse_expect,
)
from mavlink_sim.world import CircleObstacle, PolygonObstacle

ROOT = Path(__file__).resolve().parents[2]
SUITE = default_suite()
KINDS = {
    "calm_islands",
    "echo_park_gusty",
    "echo_park_current",
    "rock_dead_behind",
    "u_pier",
    "bay_mouth_away",
    "narrow_channel",
    "target_in_zone",
    "zone_touching_shore",
    "echo_park_rtk",
}
MIN_MARGIN_M = 4.9  # zones are drawn 5-7 m round the obstacles (degE7 rounding: about a centimetre)


def _boundary(points: tuple[tuple[float, float], ...], step_m: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    north, east = [], []
    for i in range(len(points)):
        (n0, e0), (n1, e1) = points[i - 1], points[i]
        k = max(1, math.ceil(math.hypot(n1 - n0, e1 - e0) / step_m))
        north += list(np.linspace(n0, n1, k, endpoint=False))
        east += list(np.linspace(e0, e1, k, endpoint=False))
    return np.array(north), np.array(east)


def _disc(radius_m: float) -> tuple[np.ndarray, np.ndarray]:
    r, theta = np.meshgrid(np.linspace(0.0, radius_m, 8), np.linspace(0.0, 2.0 * math.pi, 48, endpoint=False))
    return (r * np.cos(theta)).ravel(), (r * np.sin(theta)).ravel()


def test_the_suite_has_every_kind_and_every_folder_loads() -> None:
    scenarios = discover(SUITE)  # world (load_world), plan (load_plan) and expect.toml, each checked
    assert {s.name for s in scenarios} == KINDS
    for s in scenarios:
        assert s.expect.wind_class in PENETRATION_LIMITS_M
        assert s.expect.timeout_s is not None
        assert len(s.targets) >= 1


@pytest.mark.parametrize("name", sorted(KINDS))
def test_zones_contain_the_obstacles_and_the_fence_lies_inside_the_shore(name: str) -> None:
    scenario = load_scenario(SUITE / name / "world.toml", SUITE / name / "mission.plan")
    zones = scenario.zones()
    exclusion = [z for z in zones if not z.inclusion]
    fences = [z for z in zones if z.inclusion]
    assert exclusion, "no safety zone"
    assert len(fences) == 1
    world = scenario.world
    shore = ZonePolygon("shore", world.shore, inclusion=True)
    for obstacle in world.obstacles:
        if isinstance(obstacle, CircleObstacle):
            theta = np.linspace(0.0, 2.0 * math.pi, 144, endpoint=False)
            north = obstacle.north_m + obstacle.radius_m * np.cos(theta)
            east = obstacle.east_m + obstacle.radius_m * np.sin(theta)
        else:
            assert isinstance(obstacle, PolygonObstacle)
            north, east = _boundary(obstacle.points)
        # all water within MIN_MARGIN_M of the obstacle's outline lies in a zone (a dock built out from the shore
        # needs no zone on land; 2 cm: the plan's degE7 rounding)
        ring_n, ring_e = _disc(MIN_MARGIN_M)
        near_n = (north[:, None] + ring_n[None, :]).ravel()
        near_e = (east[:, None] + ring_e[None, :]).ravel()
        water = zone_depth(shore, near_n, near_e) < 0.0
        covered = np.max([zone_depth(z, near_n[water], near_e[water]) for z in exclusion], axis=0) >= -0.02
        assert covered.all(), f"{obstacle.name}: water within {MIN_MARGIN_M} m of it outside every zone"
    fence = fences[0]
    assert isinstance(fence, ZonePolygon)
    fence_n, fence_e = _boundary(fence.vertices)
    assert zone_depth(shore, fence_n, fence_e).max() <= -2.5, "the fence is not a few metres inside the shore"
    shore_n, shore_e = _boundary(world.shore)
    assert zone_depth(fence, shore_n, shore_e).min() >= 2.5
    # the start, the restore point and every reachable target are in free water; the unreachable ones in a zone
    unreachable = set(scenario_expect(name).unreachable)
    start = (world.start_north_m, world.start_east_m)
    for label, (n, e) in [("start", start), ("restore", scenario.restore())]:
        assert all(zone_depth(z, n, e)[0] < 0.0 for z in zones), f"{label} is inside a zone"
    for seq, n, e in scenario.targets:
        inside = max(zone_depth(z, n, e)[0] for z in zones)
        if seq in unreachable:
            assert inside > 0.0, f"target {seq} is listed unreachable but lies in free water"
        else:
            assert inside < -1.0, f"target {seq} is {inside:.2f} m into a zone"


def scenario_expect(name: str) -> Expect:
    return next(s.expect for s in discover(SUITE) if s.name == name)


def test_wind_classes_match_the_worlds() -> None:
    for s in discover(SUITE):
        world = load_scenario(s.world, s.plan).world
        wind, current = world.wind.mean_speed_m_s, world.current.speed_m_s
        if s.expect.wind_class == "calm":
            assert wind == 0.0
            assert current == 0.0
        elif s.expect.wind_class == "strong":
            assert wind >= 2.5 or current >= 0.3
        else:
            assert 0.0 < wind < 2.5


def test_special_layouts() -> None:
    narrow = load_scenario(SUITE / "narrow_channel" / "world.toml", SUITE / "narrow_channel" / "mission.plan")
    polys = [z for z in narrow.zones() if isinstance(z, ZonePolygon) and not z.inclusion]
    assert len(polys) == 2
    # free water between the two zones, across the channel: the narrowest gap between their outlines
    a_n, a_e = _boundary(polys[0].vertices, 0.25)
    b_n, b_e = _boundary(polys[1].vertices, 0.25)
    gap = np.min(np.hypot(a_n[:, None] - b_n[None, :], a_e[:, None] - b_e[None, :]))
    assert 12.0 <= gap <= 16.0
    touching = load_scenario(
        SUITE / "zone_touching_shore" / "world.toml", SUITE / "zone_touching_shore" / "mission.plan"
    )
    fence = next(z for z in touching.zones() if z.inclusion)
    circle = next(z for z in touching.zones() if not z.inclusion)
    assert isinstance(fence, ZonePolygon)
    fence_n, fence_e = _boundary(fence.vertices, 0.25)
    assert zone_depth(circle, fence_n, fence_e).max() > 0.0, "the zone does not reach the fence"
    for name in ("u_pier", "bay_mouth_away"):  # concave shapes: some vertex is reflex
        scenario = load_scenario(SUITE / name / "world.toml", SUITE / name / "mission.plan")
        shapes = [o.points for o in scenario.world.obstacles if isinstance(o, PolygonObstacle)]
        shapes.append(scenario.world.shore)
        assert any(_concave(points) for points in shapes), name


def _concave(points: tuple[tuple[float, float], ...]) -> bool:
    signs = set()
    for i in range(len(points)):
        (n0, e0), (n1, e1), (n2, e2) = points[i - 2], points[i - 1], points[i]
        cross = (n1 - n0) * (e2 - e1) - (e1 - e0) * (n2 - n1)
        signs.add(cross > 0.0)
    return len(signs) == 2


def test_the_generator_and_the_shipped_files_agree() -> None:
    result = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "make_suite.py"), "--out", str(SUITE), "--check"],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert result.returncode == 0, result.stderr


def test_parse_expect_and_its_errors() -> None:
    expect = parse_expect('wind_class = "strong"\nunreachable = [3]\ntimeout_s = 600\nmax_path_ratio = 1.15\n')
    assert expect == Expect("strong", (3,), "", 600.0, 1.5, 1.15)
    assert parse_expect('wind_class = "calm"\nmax_penetration_m = 0.8').max_penetration_m == 0.8
    for text, key in [
        ("unreachable = []", "wind_class: missing key"),
        ('wind_class = "breezy"', "wind_class: 'breezy' is not one of calm, echo_park, strong"),
        ('wind_class = "calm"\nunreachable = ["a"]', "unreachable: expected a list"),
        ('wind_class = "calm"\ntimeout_s = -1', "timeout_s: expected a positive number"),
        ('wind_class = "calm"\ncolour = 1', "colour: unknown key"),
        ("wind_class = ", "(toml):"),
    ]:
        with pytest.raises(SuiteError, match=r"^x\.toml: " + key.replace("(", r"\(").replace(")", r"\)")):
            parse_expect(text, "x.toml")


def _scenario(unreachable: tuple[int, ...] = (), ratio: float | None = None) -> SuiteScenario:
    expect = Expect("echo_park", unreachable, max_penetration_m=1.0, max_path_ratio=ratio)
    return SuiteScenario("s", Path("w"), Path("p"), expect, (1, 2, 3))


def test_judge_goals() -> None:
    report = {
        "collisions": 0,
        "visit_order": [1, 3],
        "skipped_seqs": [2],
        "restore_reached": True,
        "max_zone_penetration_m": 0.9,
        "path_ratio": 1.2,
    }
    assert all(judge(report, _scenario(unreachable=(2,))).values())
    goals = judge(report, _scenario(ratio=1.15))
    assert not goals["reachable_reached"]
    assert not goals["path_ratio"]
    assert goals["unreachable_skipped"]
    assert not judge({**report, "max_zone_penetration_m": 1.01}, _scenario((2,)))["zone_penetration"]
    assert not judge({**report, "collisions": 1}, _scenario((2,)))["no_contact"]
    assert not judge({**report, "visit_order": [1, 2, 3]}, _scenario((2,)))["unreachable_skipped"]
    assert not any(judge(None, _scenario()).values())
    table = format_suite_table(
        [
            {"name": "s", "report": {**report, "max_zone_penetration_zone": "circle 4"}, "goal_met": True,
             "expect": {"max_penetration_m": 1.0}, "goals": {"report": True}},
            {"name": "t", "report": None, "goal_met": False, "expect": {}, "goals": {"report": False}},
        ]
    )  # fmt: skip
    assert "0.90/1.0 (circle 4)" in table
    assert "NOT met: report" in table
    assert "goals met: 1/2" in table


def test_suite_refuses_other_modes_and_bad_folders(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    world = SUITE / "u_pier" / "world.toml"
    for extra in (["--world", str(world)], ["--plan", str(SUITE / "u_pier" / "mission.plan")], ["--campaign", "2"]):
        assert main(["--suite", str(SUITE), *extra, "--out", str(tmp_path)]) == 2
        assert "--suite" in capsys.readouterr().err
    assert main(["--suite", str(tmp_path / "nowhere"), "--out", str(tmp_path)]) == 2
    assert "nowhere: directory: not found" in capsys.readouterr().err
    broken = tmp_path / "suite" / "one"
    broken.mkdir(parents=True)
    shutil.copy(world, broken / "world.toml")
    shutil.copy(SUITE / "u_pier" / "mission.plan", broken / "mission.plan")
    assert main(["--suite", str(tmp_path / "suite"), "--out", str(tmp_path)]) == 2
    assert f"{broken / 'expect.toml'}: file: not found" in capsys.readouterr().err
    (broken / "expect.toml").write_text('wind_class = "calm"\nunreachable = [9]\n')
    assert main(["--suite", str(tmp_path / "suite"), "--out", str(tmp_path)]) == 2
    assert "unreachable: seq 9 is not a target" in capsys.readouterr().err


MISSING = [m for m in ("mavlink_sim.__main__", "companion.__main__") if importlib.util.find_spec(m) is None]


@pytest.mark.integration
@pytest.mark.timeout(200)
@pytest.mark.skipif(bool(MISSING), reason=f"not built yet: {', '.join(MISSING)}")
def test_nsb_run_suite_end_to_end_one_short_scenario(tmp_path: Path) -> None:
    suite = tmp_path / "suite"
    shutil.copytree(SUITE / "rock_dead_behind", suite / "rock_dead_behind")
    out = tmp_path / "out"
    argv = [sys.executable, "-m", "mavlink_sim.runner", "--suite", str(suite), "--out", str(out)]
    argv += ["--timeout-s", "240", "--no-plots", "--jobs", "1"]
    result = subprocess.run(argv, capture_output=True, text=True, timeout=180, check=False)
    document = json.loads((out / "suite.json").read_text())
    assert result.returncode in (0, 1), result.stderr  # goals are the guidance's business, not this test's
    (entry,) = document["scenarios"]
    assert entry["name"] == "rock_dead_behind"
    assert entry["expect"]["wind_class"] == "calm"
    assert set(entry["goals"]) >= {"no_contact", "reachable_reached", "zone_penetration", "restore_reached"}
    assert entry["goal_met"] == all(entry["goals"].values())
    report = entry["report"]
    assert report is not None, result.stderr
    assert list(report)[: len(REPORT_KEYS) + len(JUDGE_KEYS)] == [*REPORT_KEYS, *JUDGE_KEYS]
    for key in ("max_zone_penetration_m", "min_obstacle_clearance_m"):
        assert math.isfinite(report[key]), key
    assert report["max_zone_penetration_m"] >= 0.0
    if report["targets_reached"]:
        for key in ("path_to_last_target_m", "straight_tour_m", "path_ratio"):
            assert math.isfinite(report[key]), key
    if report["restore_reached"]:
        assert math.isfinite(report["restore_error_m"])
        assert math.isfinite(report["restore_error_mean_m"])
    assert "rock_dead_behind" in result.stderr  # the table
    assert "max penetration (zone)" in result.stderr


def test_rtk_goals_read_the_truth_of_every_reached_target_and_the_restore_error() -> None:
    scenario = next(s for s in discover(SUITE) if s.name == "echo_park_rtk")
    assert scenario.expect.max_target_distance_m == 1.5
    assert scenario.expect.max_restore_error_m == 1.5
    good: dict[str, object] = {
        "collisions": 0,
        "visit_order": list(scenario.targets),
        "skipped_seqs": [],
        "restore_reached": True,
        "max_zone_penetration_m": 0.0,
        "target_min_distance_m": {str(seq): 0.4 for seq in scenario.targets},
        "restore_error_m": 0.8,
    }
    assert all(judge(good, scenario).values())
    closest = {str(seq): 0.4 for seq in scenario.targets}
    closest[str(scenario.targets[3])] = 1.6
    far = {**good, "target_min_distance_m": closest}
    assert judge(far, scenario)["target_distance"] is False
    drifting = {**good, "restore_error_m": 1.7}
    assert judge(drifting, scenario)["restore_error"] is False
    assert judge({**good, "restore_error_m": None}, scenario)["restore_error"] is False
