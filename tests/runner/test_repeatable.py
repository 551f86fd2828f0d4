"""Issue 11 item 7: in lockstep the same world, plan and seed give the same truth track and report.

Two runs of the small scenario side by side (so each runs on a loaded CPU, and their uploads and arming
take different wall times): byte-identical truth tracks and the same report, bar the wall-clock figures.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

DATA = Path(__file__).parent / "data" / "small"
WALL_CLOCK_KEYS = {"wall_time_s", "realtime_factor", "realtime_factor_overall"}
PATH_KEYS = {"track", "tlog", "figures"}


def _argv(out: Path) -> list[str]:
    argv = [sys.executable, "-m", "mavlink_sim.runner", "--world", str(DATA / "world.toml")]
    argv += ["--plan", str(DATA / "mission.plan"), "--out", str(out), "--quiet", "--no-plots"]
    return [*argv, "--seed", "2009", "--timeout-s", "400", "--wall-timeout-s", "100"]


@pytest.mark.integration
@pytest.mark.serial
@pytest.mark.timeout(150)
def test_same_seed_same_track_and_report(tmp_path: Path) -> None:
    outs = [tmp_path / "a", tmp_path / "b"]
    runs = [subprocess.Popen(_argv(out), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE) for out in outs]
    for run in runs:
        _, err = run.communicate(timeout=140)
        assert run.returncode == 0, err.decode(errors="replace")
    reports = [json.loads((out / "report.json").read_text()) for out in outs]
    tracks = [(out / "track.csv").read_bytes() for out in outs]
    assert reports[0]["completed"] is True
    assert reports[0]["mission_start_s"] == 0.0  # the operator's steps all land while time is held
    assert tracks[0] == tracks[1]
    assert tracks[0].count(b"\n") > 500
    numbers = [{k: v for k, v in r.items() if k not in WALL_CLOCK_KEYS | PATH_KEYS} for r in reports]
    assert numbers[0] == numbers[1]
