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
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

pytestmark = [pytest.mark.integration, pytest.mark.slow, pytest.mark.serial, pytest.mark.timeout(120)]

DATA = Path(__file__).resolve().parent.parent / "runner" / "data" / "small"
TRIM = 1500
SPEEDUP = 5.0


def _ready_endpoints(proc: subprocess.Popen[str], prefix: str) -> list[str]:
    assert proc.stdout is not None
    line = proc.stdout.readline().strip()
    assert line.startswith(prefix), line
    return line[len(prefix) :].split()


class Station:
    """A pymavlink station on a simulator endpoint (udpin there: it answers whoever sends)."""

    def __init__(self, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.peer = ("127.0.0.1", port)
        self.mav = mavlink.MAVLink(None, srcSystem=250, srcComponent=190)
        self.parser = mavlink.MAVLink(None)
        self.servo: tuple[int, int, int] | None = None
        self.mode: int | None = None
        self.sim_time_s = 0.0

    def send(self, message: mavlink.MAVLink_message) -> None:
        self.sock.sendto(message.pack(self.mav), self.peer)

    def command(self, command: int, *params: float) -> None:
        p = [*params] + [0.0] * (7 - len(params))
        self.send(mavlink.MAVLink_command_long_message(1, 1, command, 0, *p))

    def poll(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            try:
                data = self.sock.recv(65536)
            except TimeoutError:
                continue
            for msg in self.parser.parse_buffer(data) or []:
                if msg.get_type() == "SERVO_OUTPUT_RAW":
                    self.servo = (msg.servo1_raw, msg.servo2_raw, msg.servo3_raw)
                    self.sim_time_s = msg.time_usec * 1e-6
                elif msg.get_type() == "HEARTBEAT" and msg.get_srcComponent() == 1:
                    self.mode = msg.custom_mode

    def wait_sim(self, seconds: float) -> None:
        """Poll until ``seconds`` of simulated time have passed (SERVO_OUTPUT_RAW carries it)."""
        start = self.sim_time_s
        deadline = time.monotonic() + 4 * seconds / SPEEDUP + 5.0
        while self.sim_time_s < start + seconds and time.monotonic() < deadline:
            self.poll(0.05)


def _fly_and_kill(
    tmp_path: Path, profile: int, sim_params: list[str], px4: bool = False
) -> tuple[tuple[int, ...], ...]:
    """Drive, kill -9 the companion; the thruster PWMs at the kill, 1 s and 6 s (simulated) after it."""
    flavour = ["--autopilot", "px4"] if px4 else []
    sim = subprocess.Popen(
        [sys.executable, "-m", "mavlink_sim", "--world", str(DATA / "world.toml"), "--plan", str(DATA / "mission.plan"),
         "--speedup", str(SPEEDUP), "--listen", "udpin:127.0.0.1:0", "--listen", "udpin:127.0.0.1:0", *flavour,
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
        station.send(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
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
