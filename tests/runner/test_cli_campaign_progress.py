"""nsb-run input checks (exit 2 naming the file), campaign statistics, the progress bar."""

from __future__ import annotations

import io
import json
from pathlib import Path
from typing import Any

import pytest

from mavlink_sim.runner.__main__ import main
from mavlink_sim.runner.campaign import format_table, summarize
from mavlink_sim.runner.ports import free_udp_ports
from mavlink_sim.runner.progress import ProgressBar, render_progress

DATA = Path(__file__).parent / "data" / "small"


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    status = main(argv)
    return status, capsys.readouterr().err


def test_missing_world_exits_2_naming_it(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    world = tmp_path / "nowhere.toml"
    status, err = _run(["--world", str(world), "--plan", str(DATA / "mission.plan"), "--out", str(tmp_path)], capsys)
    assert status == 2
    assert str(world) in err


def _children() -> list[int]:
    tasks = Path("/proc/self/task")
    return [int(pid) for task in tasks.iterdir() for pid in (task / "children").read_text().split()]


@pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="needs /proc")
def test_bad_scenario_stops_the_children_started_before_it_was_checked(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A single run starts the simulator and the companion before it loads the scenario: both go again."""
    before = set(_children())
    world = tmp_path / "world.toml"
    world.write_text("not toml [")
    status, err = _run(["--world", str(world), "--plan", str(DATA / "mission.plan"), "--out", str(tmp_path)], capsys)
    assert status == 2
    assert str(world) in err
    assert set(_children()) <= before  # killed and reaped


def test_malformed_world_exits_2_naming_file_and_key(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    world = tmp_path / "world.toml"
    world.write_text((DATA / "world.toml").read_text().replace("radius = 2.0", 'radius = "big"'))
    status, err = _run(["--world", str(world), "--plan", str(DATA / "mission.plan"), "--out", str(tmp_path)], capsys)
    assert status == 2
    assert str(world) in err
    assert "radius" in err


def test_malformed_plan_exits_2_naming_it(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    plan = tmp_path / "bad.plan"
    doc = json.loads((DATA / "mission.plan").read_text())
    del doc["rallyPoints"]
    plan.write_text(json.dumps(doc))
    status, err = _run(["--world", str(DATA / "world.toml"), "--plan", str(plan), "--out", str(tmp_path)], capsys)
    assert status == 2
    assert f"{plan}: rallyPoints: missing" in err
    plan.write_text("{")
    status, err = _run(["--world", str(DATA / "world.toml"), "--plan", str(plan), "--out", str(tmp_path)], capsys)
    assert status == 2
    assert f"{plan}: json:" in err


def test_plan_without_targets_and_bad_numbers_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    plan = tmp_path / "empty.plan"
    doc = json.loads((DATA / "mission.plan").read_text())
    doc["mission"]["items"] = []
    plan.write_text(json.dumps(doc))
    status, err = _run(["--world", str(DATA / "world.toml"), "--plan", str(plan)], capsys)
    assert status == 2
    assert "no NAV_WAYPOINT" in err
    status, err = _run(["--timeout-s", "-1"], capsys)
    assert status == 2
    assert "--timeout-s" in err


def test_campaign_summary_min_median_max() -> None:
    reports: list[dict[str, object]] = [
        {"completed": True, "mission_time_s": 300.0, "path_length_m": 900.0, "collisions": 0},
        {"completed": True, "mission_time_s": 320.0, "path_length_m": 950.0, "collisions": 0},
        {"completed": False, "mission_time_s": None, "path_length_m": 400.0, "collisions": 1},
        {"completed": False},  # a run that left no report
    ]
    summary = summarize(reports)
    assert summary["runs"] == 4
    assert summary["completed"] == 2
    fields: Any = summary["fields"]
    assert fields["mission_time_s"] == {"min": 300.0, "median": 310.0, "max": 320.0, "n": 2}
    assert fields["path_length_m"] == {"min": 400.0, "median": 900.0, "max": 950.0, "n": 3}
    assert fields["collisions"]["max"] == 1.0
    assert fields["realtime_factor"]["n"] == 0
    table = format_table(summary)
    assert "mission_time_s" in table
    assert "completed: 2/4" in table


def test_progress_bar_renders_and_quiet_is_silent() -> None:
    assert render_progress(11, 22, 300.0, 150.0) == "[############------------] 11/22 targets  t=300.0 s  x150"
    assert render_progress(0, 0, None, None) == "[------------------------] 0/0 targets"
    loud, quiet = io.StringIO(), io.StringIO()
    ProgressBar(loud, force_bar=True).update(1, 3, 1.0, 2.0)
    piped = io.StringIO()
    ProgressBar(piped).update(1, 3, 1.0, 2.0)  # not a terminal: no bar
    assert piped.getvalue() == ""
    bar = ProgressBar(quiet, enabled=False)
    bar.update(1, 3, 1.0, 2.0)
    bar.message("x")
    bar.close()
    assert "1/3" in loud.getvalue()
    assert quiet.getvalue() == ""


def test_free_ports_are_distinct() -> None:
    ports = free_udp_ports(4)
    assert len(set(ports)) == 4
    assert all(1024 <= p < 65536 for p in ports)
