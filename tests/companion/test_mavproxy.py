"""MAVProxy (the real one, from PyPI) as an outside ground station on the companion's GCS endpoint.

Real processes over loopback UDP: the simulator (Echo Park, real time), the companion, an operator station
of our own on a second simulator endpoint (it arms and starts the mission, as a second ground station
would), and ``mavproxy.py`` headless (``--daemon --non-interactive``) with ``--master`` on the companion's
GCS endpoint and ``--out`` to a pymavlink listener of ours, which sees what MAVProxy receives. MAVProxy's
own source says what it does (MAVProxy/mavproxy.py ``set_stream_rates``: REQUEST_DATA_STREAM
MAV_DATA_STREAM_ALL at ``streamrate`` = 4 Hz to every vehicle component on the link, once the link is up
and again every 15 s; modules/mavproxy_param.py ``fetch_check``: the parameters of the target component by
FTP ``@PARAM/param.pck`` first, PARAM_REQUEST_LIST only after the FTP failed, which takes its 11 s of
retries if nobody answers).

MAVProxy's FTP replies are taken only from its ``target_system`` (modules/mavproxy_link.py: packets of
other systems reach only multi-vehicle modules), which stays 0 unless given, so the station is started as
an operator starts it for the companion's parameters: ``--target-system 1 --target-component 191``.
"""

from __future__ import annotations

import importlib.resources
import itertools
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

# mavutil picks its dialect at its first import: MAVLink 2, as every test module here has it (imported
# first under MAVLINK20 unset, it would hand the MAVLink 1 dialect to the modules collected after this one)
os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil

from companion.paramserver import COMPONENT_SPECS
from tests.companion.peers import BlockingStation

pytest.importorskip("MAVProxy", reason="MAVProxy is in the test extras (pip install -e .[test])")

pytestmark = [pytest.mark.integration, pytest.mark.slow, pytest.mark.serial, pytest.mark.timeout(180)]

SCENARIO = Path(str(importlib.resources.files("mavlink_sim") / "scenarios" / "echo_park"))
MAVPROXY = Path(sys.executable).parent / "mavproxy.py"
TRIM = 1500
CONTROL_HZ = 10.0  # COMP_CTRL_HZ default
WATCH_AFTER_CONNECT_S = 36.0  # MAVProxy's first requests come with its 15 s period (at connect it knows no
# vehicle yet), so this sees two rounds of them


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Lines:
    """A process's stdout, read on a thread (so the pipe never fills), each line with its arrival time."""

    def __init__(self, proc: subprocess.Popen[str]) -> None:
        self.lines: list[tuple[float, str]] = []
        self._proc = proc
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        assert self._proc.stdout is not None
        for line in self._proc.stdout:
            self.lines.append((time.monotonic(), line.rstrip()))

    def first(self, text: str) -> tuple[float, str] | None:
        return next(((t, line) for t, line in self.lines if text in line), None)

    def wait(self, text: str, timeout_s: float) -> tuple[float, str]:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            found = self.first(text)
            if found is not None:
                return found
            time.sleep(0.05)
        raise AssertionError(f"no {text!r} within {timeout_s} s; got {[line for _, line in self.lines][-15:]}")


class Listener:
    """What MAVProxy forwards to its ``--out``: the companion's control rate, positions and texts."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.port = int(self.sock.getsockname()[1])
        self.parser = mavlink.MAVLink(None)
        self.ctrl_hz: list[tuple[float, float]] = []  # (arrival, unix time; value)
        self.positions: list[tuple[float, int]] = []  # (arrival, unix time; GLOBAL_POSITION_INT time_boot_ms)
        self.texts: list[str] = []

    def poll(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            try:
                data = self.sock.recv(65536)
            except TimeoutError:
                continue
            for msg in self.parser.parse_buffer(data) or []:
                kind = msg.get_type()
                if kind == "NAMED_VALUE_FLOAT" and msg.get_srcComponent() == 191 and msg.name == "CTRL_HZ":
                    self.ctrl_hz.append((time.time(), float(msg.value)))  # tlog times are unix times too
                elif kind == "GLOBAL_POSITION_INT" and msg.get_srcComponent() == 1:
                    self.positions.append((time.time(), int(msg.time_boot_ms)))
                elif kind == "STATUSTEXT" and msg.get_srcComponent() == 191:
                    self.texts.append(str(msg.text))


class Operator(BlockingStation):
    """A station of ours on the simulator's second endpoint: arms, starts the mission, reads the outputs."""

    def driving(self) -> bool:
        return self.servo is not None and abs(self.servo[0] - TRIM) > 30


def _stop(proc: subprocess.Popen[str] | None, sig: int = signal.SIGTERM) -> None:
    if proc is None:
        return
    if proc.poll() is None:
        proc.send_signal(sig)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)
    if proc.stdout is not None:
        proc.stdout.close()


def _sent_stream_requests(tlog: Path) -> list[tuple[float, Any]]:
    """REQUEST_DATA_STREAMs MAVProxy sent (its tlog records its own frames too), with their tlog times."""
    log = mavutil.mavlink_connection(str(tlog))
    found: list[tuple[float, Any]] = []
    while True:
        msg = log.recv_match(type="REQUEST_DATA_STREAM")
        if msg is None:
            break
        if msg.get_srcSystem() == 255:
            found.append((float(msg._timestamp), msg))
    log.close()
    return found


@pytest.mark.skipif(not MAVPROXY.exists(), reason=f"{MAVPROXY} not installed (the test extras)")
def test_mavproxy_connects_fetches_params_and_its_stream_requests_leave_the_control_rate(tmp_path: Path) -> None:
    """Connects; parameters of component 191 without the FTP time-out; 4 Hz requests mid-mission, CTRL_HZ 10.

    * Connect: MAVProxy detects the autopilot (1:1) and the companion (1:191) through the companion.
    * Parameters: "Received N parameters" for component 191 (N = the companion's parameters) and never
      "FTP: request timed out" (the companion NAKs ``@PARAM/param.pck`` at once, FileNotFound, so MAVProxy
      falls back to PARAM_REQUEST_LIST without its 11 s of retries).
    * Stream requests mid-mission: while the companion drives, MAVProxy's REQUEST_DATA_STREAM ALL at 4 Hz
      (at connect and every 15 s; read from MAVProxy's own tlog) reach the companion, which serves MAVProxy
      at 4 Hz (GLOBAL_POSITION_INT about 250 ms apart in FC time) and keeps its own control rate: every
      CTRL_HZ it reports (periods per second of FC time) after the first request is at least 90 % of 10 Hz.
    """
    sim = companion = station = None
    operator = None
    listener = Listener()
    try:
        sim = subprocess.Popen(
            [sys.executable, "-m", "mavlink_sim", "--world", str(SCENARIO / "world.toml"),
             "--plan", str(SCENARIO / "mission.plan"), "--listen", "udpin:127.0.0.1:0",
             "--listen", "udpin:127.0.0.1:0"],
            stdout=subprocess.PIPE, text=True,
        )  # fmt: skip
        assert sim.stdout is not None
        ready = sim.stdout.readline().split()
        assert ready[:2] == ["nsb-sim:", "ready"], ready
        fc_port, watch_port = (int(e.rsplit(":", 1)[1]) for e in ready[2:4])
        gcs_port = _free_udp_port()
        companion = subprocess.Popen(
            [sys.executable, "-m", "companion", "--fc", f"udpout:127.0.0.1:{fc_port}",
             "--gcs", f"udpin:127.0.0.1:{gcs_port}", "--state-dir", str(tmp_path / "state")],
            stdout=subprocess.PIPE, text=True,
        )  # fmt: skip
        assert companion.stdout is not None
        assert companion.stdout.readline().startswith("nsb-companion: ready")

        operator = Operator(watch_port)
        operator.send(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
        operator.poll(2.0)  # the companion connects and downloads the plan
        for _ in range(30):
            operator.command(mavlink.MAV_CMD_MISSION_START, 0, 0)
            operator.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            operator.poll(0.5)
            if operator.driving():
                break
        assert operator.driving(), operator.servo

        station = subprocess.Popen(
            [sys.executable, "-u", str(MAVPROXY), f"--master=udpout:127.0.0.1:{gcs_port}",
             f"--out=udpout:127.0.0.1:{listener.port}", "--daemon", "--non-interactive",
             "--target-system=1", "--target-component=191"],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=tmp_path,
        )  # fmt: skip
        out = Lines(station)
        listener.poll(0.5)
        connected_at, _ = out.wait("Detected vehicle 1:1", 60.0)
        out.wait("Detected vehicle 1:191", 30.0)
        received_at, received = out.wait("parameters", 30.0)
        end = connected_at + WATCH_AFTER_CONNECT_S
        while time.monotonic() < end:
            listener.poll(0.5)
            operator.poll(0.01)
        assert operator.driving(), operator.servo  # still mid-mission
    finally:
        _stop(station, signal.SIGINT)
        _stop(companion)
        _stop(sim)
        listener.sock.close()
        if operator is not None:
            operator.sock.close()

    assert received == f"Received {len(COMPONENT_SPECS)} parameters", received
    assert out.first("FTP: request timed out") is None
    print(f"MAVProxy: component 191's parameters {received_at - connected_at:.2f} s after connecting")

    requests = [(t, m) for t, m in _sent_stream_requests(tmp_path / "mav.tlog") if m.target_component == 1]
    assert len(requests) >= 2, [m for _, m in requests]
    for _, message in requests:
        assert (message.req_stream_id, message.req_message_rate, message.start_stop) == (0, 4, 1)
    assert requests[-1][0] - requests[0][0] >= 14.0  # a periodic repeat, not only the one at connect

    first_request_s = requests[0][0]
    # Served about the rate MAVProxy asked for, no faster: the companion forwards every third of the FC's
    # 10 Hz positions (300 ms apart in FC time; 3.3 Hz for the 4 Hz asked), the FC link stays at 10 Hz.
    after = [ms for t, ms in listener.positions if t >= first_request_s + 1.0]
    gaps = sorted(b - a for a, b in itertools.pairwise(after))
    assert len(gaps) >= 30, len(gaps)
    assert 250 <= gaps[len(gaps) // 2] <= 350, gaps[len(gaps) // 2]

    rates = [value for t, value in listener.ctrl_hz if t >= first_request_s + 1.0]
    assert len(rates) >= 10, listener.ctrl_hz
    assert min(rates) >= 0.9 * CONTROL_HZ, rates
    print(f"CTRL_HZ after MAVProxy's first request: {len(rates)} reports, {min(rates):.2f} .. {max(rates):.2f} Hz")
