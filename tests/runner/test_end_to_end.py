"""nsb-run end to end on a small scenario: simulator + companion processes, MAVSDK as the ground station.

Three targets in a small pond with one rock, calm water, lockstep clock; the whole run (start-up, upload,
the mission, 30 s of station keeping at the rally point, shutdown) takes a few seconds of wall time.
"""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest

from mavlink_sim.runner.report import REPORT_KEYS

DATA = Path(__file__).parent / "data" / "small"
MISSING = [m for m in ("mavlink_sim.__main__", "companion.__main__") if importlib.util.find_spec(m) is None]


@pytest.mark.integration
@pytest.mark.timeout(150)
@pytest.mark.skipif(bool(MISSING), reason=f"not built yet: {', '.join(MISSING)} (nsb-sim / nsb-companion)")
def test_small_scenario_completes(tmp_path: Path) -> None:
    argv = [sys.executable, "-m", "mavlink_sim.runner", "--world", str(DATA / "world.toml")]
    argv += ["--plan", str(DATA / "mission.plan"), "--lockstep", "--out", str(tmp_path)]
    argv += ["--timeout-s", "400", "--wall-timeout-s", "100"]
    result = subprocess.run(argv, capture_output=True, text=True, timeout=140, check=False)
    report_path = tmp_path / "report.json"
    logs = "\n".join(f"--- {p.name}\n{p.read_text(errors='replace')[-3000:]}" for p in sorted(tmp_path.glob("*.log")))
    assert report_path.exists(), f"no report; status {result.returncode}\n{result.stderr}\n{logs}"
    report = json.loads(report_path.read_text())
    assert list(report)[: len(REPORT_KEYS)] == list(REPORT_KEYS)
    assert result.returncode == 0, f"{report}\n{result.stderr}\n{logs}"
    assert report["completed"] is True
    assert report["exit_reason"] == "restore_reached"
    assert report["targets_total"] == 3
    assert report["targets_reached"] == 3
    assert sorted(report["visit_order"]) == [1, 2, 3]
    assert report["collisions"] == 0
    assert report["min_clearance_m"] > 0.0
    assert report["restore_reached"] is True
    assert report["mission_time_s"] > 0.0
    assert report["path_length_m"] > 40.0  # at least the three legs
    track = (tmp_path / "track.csv").read_text().splitlines()
    assert len(track) > 100
    figures = sorted(p.name for p in (tmp_path / "plots").glob("*.png"))
    assert "path_full.png" in figures
    assert "speed_full.png" in figures
    # the summary and the log's last lines are out although the command ends without the interpreter's
    # teardown (cli(): os._exit after flushing)
    assert "timeline: report written" in (tmp_path / "runner.log").read_text()
    assert "nsb-run: small: COMPLETED" in result.stderr
    assert result.stderr.rstrip().endswith(f"figures: {tmp_path / 'plots'}")
