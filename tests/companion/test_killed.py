"""What the thrusters do when the companion is killed (kill -9) while driving, in each output profile.

Real processes over loopback UDP: the simulator (its faithful output model of ArduPilot and PX4, at 5x
real time so that it runs on without the companion), the companion, and a pymavlink station of our own
on a second simulator endpoint that arms, starts the mission and reads SERVO_OUTPUT_RAW. The figures are
the README's profile table:

* DO_SET_SERVO (ArduPilot, ``AP_ServoRelayEvents::do_set_servo``): the last PWM holds, for good.
* RC override (ArduPilot ``RC_Channel::update``): after ``RC_OVERRIDE_TIME`` (3 s) the outputs follow the
  RC receiver again: with a receiver at neutral the thrusters stop; without one the last value holds.
* DO_SET_ACTUATOR (PX4 ``FunctionActuatorSet``): latched, holds in every mode. The companion drives PX4 in
  OFFBOARD with a setpoint stream: when it dies PX4 leaves OFFBOARD after ``COM_OF_LOSS_T`` (1 s) for
  ``COM_OBL_RC_ACT``: the default (Position mode, without RC: Hold) leaves the thrust on; 7 (Disarm) puts
  every output at its disarmed value (failsafe.cpp ``checkModeFallback``; no COM_FAIL_ACT_T delay for it).
* DO_SET_SERVO with the FC-side watchdog (companion/fc/nsb_watchdog.lua in the simulator's scripts folder,
  SCR_ENABLE 1, run under a real Lua 5.3 by mavlink_sim/scripting.py): the thrusters go to trim once the
  companion's heartbeat has been missing for NSBW_TIMEOUT, and the FC says so. This one runs in real time
  (the companion's heartbeat is 1 Hz of *its* clock: at 5x it would be 5 s apart in simulated time and
  trip a 2 s watchdog while the companion lives) with NSBW_TIMEOUT 4 s, set by the station.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion.fc import WATCHDOG_SCRIPT
from tests.companion.peers import BlockingStation

pytestmark = [pytest.mark.integration, pytest.mark.slow, pytest.mark.serial, pytest.mark.timeout(120)]

DATA = Path(__file__).resolve().parent.parent / "runner" / "data" / "small"
TRIM = 1500
SPEEDUP = 5.0


def _ready_endpoints(proc: subprocess.Popen[str], prefix: str) -> list[str]:
    assert proc.stdout is not None
    line = proc.stdout.readline().strip()
    assert line.startswith(prefix), line
    return line[len(prefix) :].split()


class Station(BlockingStation):
    """The operator's station: also the mode, the texts, and when the thrusters stopped after the kill."""

    def __init__(self, port: int) -> None:
        super().__init__(port)
        self.mode: int | None = None
        self.texts: list[str] = []
        self.kill_sim_s: float | None = None
        self.stopped_sim_s: float | None = None  # first SERVO_OUTPUT_RAW at trim after kill_sim_s
        self.sim_time_s = 0.0
        self.speedup = SPEEDUP

    def on_message(self, msg: mavlink.MAVLink_message) -> None:
        super().on_message(msg)
        kind = msg.get_type()
        if kind == "SERVO_OUTPUT_RAW":
            self.sim_time_s = msg.time_usec * 1e-6
            servo = self.servo
            if servo is not None and self.kill_sim_s is not None and self.stopped_sim_s is None and _stopped(servo):
                self.stopped_sim_s = self.sim_time_s
        elif kind == "STATUSTEXT":
            self.texts.append(msg.text)
        elif kind == "HEARTBEAT" and msg.get_srcComponent() == 1:
            self.mode = msg.custom_mode

    def wait_sim(self, seconds: float) -> None:
        """Poll until ``seconds`` of simulated time have passed (SERVO_OUTPUT_RAW carries it)."""
        start = self.sim_time_s
        deadline = time.monotonic() + 4 * seconds / self.speedup + 5.0
        while self.sim_time_s < start + seconds and time.monotonic() < deadline:
            self.poll(0.05)


def _fly_and_kill(
    tmp_path: Path, profile: int, sim_params: list[str], px4: bool = False, stations: list[Station] | None = None
) -> tuple[tuple[int, ...], ...]:
    """Drive, kill -9 the companion; the thruster PWMs at the kill, 1 s and 6 s (simulated) after it.

    ``stations``: a list that gets the station (what it saw) appended.
    """
    flavour = ["--autopilot", "px4"] if px4 else []
    watchdog = "SCR_ENABLE=1" in sim_params
    speedup = 1.0 if watchdog else SPEEDUP
    if watchdog:
        scripts = tmp_path / "scripts"  # the FC's APM/scripts
        scripts.mkdir()
        shutil.copy(WATCHDOG_SCRIPT, scripts)
        flavour += ["--scripts", str(scripts)]
    sim = subprocess.Popen(
        [sys.executable, "-m", "mavlink_sim", "--world", str(DATA / "world.toml"), "--plan", str(DATA / "mission.plan"),
         "--speedup", str(speedup), "--listen", "udpin:127.0.0.1:0", "--listen", "udpin:127.0.0.1:0", *flavour,
         *(arg for p in sim_params for arg in ("--param", p))],
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    companion = None
    station = None
    try:
        fc_endpoint, watch_endpoint = _ready_endpoints(sim, "nsb-sim: ready ")[:2]
        parm = tmp_path / "c.parm"
        parm.write_text(f"OUT_PROFILE {profile}\nOUT_NOSTOP_OK 1\n")
        fc_port = int(fc_endpoint.rsplit(":", 1)[1])
        companion = subprocess.Popen(
            [sys.executable, "-m", "companion", "--fc", f"udpout:127.0.0.1:{fc_port}", "--gcs", "udpout:127.0.0.1:9",
             "--params", str(parm), "--state-dir", str(tmp_path / "state")],
            stdout=subprocess.PIPE, text=True,
        )  # fmt: skip
        assert _ready_endpoints(companion, "nsb-companion: ready") == []
        station = Station(int(watch_endpoint.rsplit(":", 1)[1]))
        if stations is not None:
            stations.append(station)
        station.speedup = speedup
        station.send(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
        if watchdog:
            station.send(mavlink.MAVLink_param_set_message(1, 1, b"NSBW_TIMEOUT", 4.0, mavlink.MAV_PARAM_TYPE_REAL32))
            station.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, 50_000)
        station.poll(2.0)  # the companion connects and downloads the plan
        for _ in range(20):
            station.command(mavlink.MAV_CMD_MISSION_START, 0, 0)
            station.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            station.poll(0.5)
            if station.servo is not None and abs(station.servo[0] - TRIM) > 30:
                break
        assert station.servo is not None
        assert abs(station.servo[0] - TRIM) > 30, station.servo  # driving
        station.wait_sim(2.0)
        os.kill(companion.pid, signal.SIGKILL)
        companion.wait(5)
        station.kill_sim_s = station.sim_time_s
        at_kill = station.servo
        station.wait_sim(1.0)
        after_1 = station.servo
        station.wait_sim(5.0)
        after_6 = station.servo
        assert at_kill is not None
        assert after_1 is not None
        assert after_6 is not None
        return at_kill, after_1, after_6
    finally:
        if station is not None:
            station.sock.close()
        for proc in (companion, sim):
            if proc is not None:
                if proc.poll() is None:
                    proc.send_signal(signal.SIGTERM)
                    proc.wait(10)
                if proc.stdout is not None:
                    proc.stdout.close()


def _stopped(pwm: tuple[int, ...]) -> bool:
    return all(abs(p - TRIM) <= 5 for p in (pwm[0], pwm[2]))


def test_do_set_servo_holds_the_last_thrust_after_the_companion_dies(tmp_path: Path) -> None:
    _, after_1, after_6 = _fly_and_kill(tmp_path, 0, [])
    assert not _stopped(after_1)
    assert not _stopped(after_6)


def test_rc_override_stops_with_a_receiver_at_neutral_after_rc_override_time(tmp_path: Path) -> None:
    _, after_1, after_6 = _fly_and_kill(tmp_path, 1, ["SIM_RC_RX=1"])
    assert not _stopped(after_1)  # the override still holds within RC_OVERRIDE_TIME
    assert _stopped(after_6)


def test_rc_override_without_a_receiver_holds_the_last_thrust(tmp_path: Path) -> None:
    _, _, after_6 = _fly_and_kill(tmp_path, 1, ["SIM_RC_RX=0"])
    assert not _stopped(after_6)


def test_px4_actuator_set_holds_the_last_thrust(tmp_path: Path) -> None:
    _, _, after_6 = _fly_and_kill(tmp_path, 2, [], px4=True)
    assert not _stopped(after_6)


def test_px4_offboard_loss_with_disarm_stops_the_thrusters(tmp_path: Path) -> None:
    at_kill, _, after_6 = _fly_and_kill(tmp_path, 2, ["COM_OBL_RC_ACT=7"], px4=True)
    assert not _stopped(at_kill)
    assert _stopped(after_6)


def test_do_set_servo_with_the_fc_watchdog_stops_within_its_timeout(tmp_path: Path) -> None:
    """The real watchdog script, in the simulator's scripts folder, run by the real-process simulator."""
    stations: list[Station] = []
    _, _, after_6 = _fly_and_kill(tmp_path, 0, ["SCR_ENABLE=1"], stations=stations)
    station = stations[0]
    assert _stopped(after_6)
    assert after_6[1] == TRIM  # the rudder too (NSBW_MASK 7: outputs 1-3)
    assert station.texts.count("NSBW: no companion 4.0s, outputs 1,2,3 neutral") == 1  # and not before the kill
    assert station.kill_sim_s is not None
    assert station.stopped_sim_s is not None
    # the last heartbeat came at most at the kill: neutral by NSBW_TIMEOUT + the script's 0.1 s period
    # (+ SERVO_OUTPUT_RAW's 50 ms and the loopback)
    print(f"watchdog: thrusters at trim {station.stopped_sim_s - station.kill_sim_s:.2f} s after kill -9")
    assert station.stopped_sim_s - station.kill_sim_s <= 4.0 + 0.1 + 0.1
