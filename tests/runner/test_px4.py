"""``nsb-run --autopilot px4`` end to end on the small scenario: the PX4 flavour's whole chain.

Real processes (the simulator as PX4 1.14, the companion, MAVSDK as the ground station): MAVSDK imports the
plan with PX4's numbering (no home item: plan item i is mission seq i), uploads it and starts the mission
(for PX4 a mode change to AUTO.MISSION, no MAV_CMD_MISSION_START) and arms; the companion takes OFFBOARD
(:mod:`companion.failsafe`) and drives with DO_SET_ACTUATOR (OUT_PROFILE 2) without OUT_NOSTOP_OK: the
runner sets the simulator's COM_OBL_RC_ACT 7 (offboard loss: Disarm, PX4's failsafe.cpp
``fromOffboardLossActParam``) and says why, and the companion reads it (PARAM_REQUEST_READ) before it drives.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from pymavlink import mavutil

DATA = Path(__file__).parent / "data" / "small"
_PX4_OFFBOARD = (6, 0)


@pytest.mark.integration
@pytest.mark.timeout(200)
def test_px4_small_scenario_completes_in_offboard(tmp_path: Path) -> None:
    argv = [sys.executable, "-m", "mavlink_sim.runner", "--autopilot", "px4", "--world", str(DATA / "world.toml")]
    argv += ["--plan", str(DATA / "mission.plan"), "--out", str(tmp_path), "--quiet", "--no-plots"]
    argv += ["--timeout-s", "400", "--wall-timeout-s", "150"]
    result = subprocess.run(argv, capture_output=True, text=True, timeout=190, check=False)
    logs = "\n".join(f"--- {p.name}\n{p.read_text(errors='replace')[-3000:]}" for p in sorted(tmp_path.glob("*.log")))
    report_path = tmp_path / "report.json"
    assert report_path.exists(), f"no report; status {result.returncode}\n{result.stderr}\n{logs}"
    report = json.loads(report_path.read_text())
    assert result.returncode == 0, f"{report}\n{result.stderr}\n{logs}"
    assert "OUT_NOSTOP_OK" not in result.stderr
    assert "COM_OBL_RC_ACT 7" in result.stderr
    assert report["completed"] is True
    assert report["restore_reached"] is True
    assert report["targets_reached"] == 3
    assert sorted(report["visit_order"]) == [0, 1, 2]  # PX4 numbering: no home at seq 0
    assert report["collisions"] == 0
    modes: set[tuple[int, int]] = set()
    texts: list[str] = []
    tlog = mavutil.mavlink_connection(str(tmp_path / "companion.tlog"))
    try:
        while (msg := tlog.recv_match(blocking=False)) is not None:
            if msg.get_type() == "HEARTBEAT" and msg.get_srcComponent() == 1 and msg.base_mode & 128:
                modes.add(((msg.custom_mode >> 16) & 0xFF, msg.custom_mode >> 24))
            elif msg.get_type() == "STATUSTEXT":
                texts.append(msg.text)
    finally:
        tlog.close()  # pymavlink's reader keeps the file open; a ResourceWarning is an error in this suite
    assert _PX4_OFFBOARD in modes  # the autopilot showed OFFBOARD, armed
    assert "AUTO: companion takes OFFBOARD" in texts
    assert "Failsafe activated" not in texts
