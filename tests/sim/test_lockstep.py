"""Lockstep: the same seed and the same answers give the same truth track, frame for frame."""

from __future__ import annotations

import math
import socket
import subprocess
import sys
import time

import pytest

from mavlink_sim.codec import Packer, Parser, mavlink

pytestmark = [pytest.mark.integration]


def _drive(sim_factory, track, seconds: float, bound: socket.socket) -> int:
    """Answer every telemetry datagram with an RC override steering towards east; returns answers sent."""
    port = bound.getsockname()[1]
    sim = sim_factory(
        lockstep=True,
        listen=(f"udpout:127.0.0.1:{port}",),
        track=track,
        params={"SIM_LOCK_TMO": 2.0},
        extra_args=("--duration", str(seconds)),
    )
    packer, parser = Packer(255, 190), Parser(datagrams=True)
    arm = packer.pack(mavlink.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
    armed = False
    answers = 0
    bound.settimeout(0.5)
    deadline = time.monotonic() + 60
    while sim.process.poll() is None and time.monotonic() < deadline:
        try:
            data, addr = bound.recvfrom(65536)
        except TimeoutError:
            continue
        yaw = None
        for msg in parser.feed(data):
            if msg.get_type() == "ATTITUDE":
                yaw = msg.yaw
        if yaw is None:
            continue
        turn = max(-0.5, min(0.5, math.remainder(math.pi / 2 - yaw, math.tau)))
        left, right = 1500 + int(300 * (0.6 + turn)), 1500 + int(300 * (0.6 - turn))
        chans = [left, 1500, right] + [65535] * 15  # all three wired outputs, or the frame waits
        out = packer.pack(mavlink.MAVLink_rc_channels_override_message(1, 1, *chans))
        if not armed:
            out = arm + out
            armed = True
        bound.sendto(out, addr)
        answers += 1
    assert sim.stop() == 0
    return answers


@pytest.mark.timeout(120)
def test_same_seed_lockstep_gives_identical_tracks(nsb_sim_factory, tmp_path):
    tracks = []
    for run in range(2):
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as bound:
            bound.bind(("127.0.0.1", 0))
            track = tmp_path / f"track{run}.csv"
            answers = _drive(nsb_sim_factory, track, 15.0, bound)
        assert answers > 100
        tracks.append(track.read_text())
    rows = tracks[0].splitlines()
    assert len(rows) >= 150
    last = rows[-1].split(",")
    assert float(last[4]) > -40.0 + 3.0  # it went east under the peer's commands
    assert tracks[0] == tracks[1]


_GUIDED = 15  # ArduPilot Rover mode number


def _drive_like_a_companion(sim_factory, track, seconds: float, bound: socket.socket) -> tuple[int, str]:
    """Arm and switch to GUIDED, then answer every telemetry datagram once the heartbeat says so.

    A companion learns the mode from the heartbeat, so it starts driving in the frame that announces it;
    the simulator's lockstep clock waits for its answer from that frame on (default time-outs). Returns the
    number of answers and the simulator's stderr.
    """
    port = bound.getsockname()[1]
    sim = sim_factory(
        lockstep=True,
        listen=(f"udpout:127.0.0.1:{port}",),
        track=track,
        extra_args=("--duration", str(seconds)),
    )
    packer, parser = Packer(255, 190), Parser(datagrams=True)
    setup = packer.pack(mavlink.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)) + packer.pack(
        mavlink.MAVLink_command_long_message(1, 1, 176, 0, 1, _GUIDED, 0, 0, 0, 0, 0)
    )
    sent_setup = False
    driving = False
    answers = 0
    bound.settimeout(0.5)
    deadline = time.monotonic() + 90
    while sim.process.poll() is None and time.monotonic() < deadline:
        try:
            data, addr = bound.recvfrom(65536)
        except TimeoutError:
            continue
        if not sent_setup:
            bound.sendto(setup, addr)
            sent_setup = True
        yaw = None
        for msg in parser.feed(data):
            if msg.get_type() == "HEARTBEAT" and msg.get_srcComponent() == 1:
                driving = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED) and msg.custom_mode == _GUIDED
            elif msg.get_type() == "ATTITUDE":
                yaw = msg.yaw
        if not driving or yaw is None:
            continue
        turn = max(-0.5, min(0.5, math.remainder(math.pi / 2 - yaw, math.tau)))
        for channel, pwm in ((1, 1500 + 300 * (0.6 + turn)), (2, 1500.0), (3, 1500 + 300 * (0.6 - turn))):
            bound.sendto(
                packer.pack(mavlink.MAVLink_command_long_message(1, 1, 183, 0, channel, pwm, 0, 0, 0, 0, 0)), addr
            )
        answers += 1
    sim.process.wait(30)
    stderr = sim.stderr()
    assert sim.stop() == 0
    return answers, stderr


@pytest.mark.timeout(180)
def test_lockstep_is_repeatable_on_a_busy_cpu_with_default_timeouts(nsb_sim_factory, tmp_path):
    """Same seed, one run on an idle CPU and one beside busy loops: identical tracks, no frame missed.

    The peer answers each frame with three separate DO_SET_SERVO datagrams, the slow way, so a frame
    that advanced before the whole answer arrived would show in the track.
    """
    tracks = []
    for run in range(2):
        hogs = []
        if run == 1:
            hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)]
        try:
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as bound:
                bound.bind(("127.0.0.1", 0))
                track = tmp_path / f"track{run}.csv"
                answers, stderr = _drive_like_a_companion(nsb_sim_factory, track, 12.0, bound)
        finally:
            for hog in hogs:
                hog.kill()
                hog.wait()
        assert answers > 80
        summary = [line for line in stderr.splitlines() if "lockstep" in line]
        assert summary, stderr
        assert " 0 of them while a peer was driving" in summary[-1], summary[-1]
        tracks.append(track.read_text())
    rows = tracks[0].splitlines()
    assert len(rows) >= 120
    assert float(rows[-1].split(",")[4]) > -40.0 + 2.0  # it went east under the peer's commands
    assert tracks[0] == tracks[1]


@pytest.mark.timeout(60)
def test_held_frames_keep_simulated_time_until_armed_in_a_companion_mode(nsb_sim_factory, tmp_path):
    """Issue 11 item 7: while nobody drives, lockstep time does not move on the wall clock.

    The peer listens for a second of wall time without answering (as a ground station uploading a plan
    would): the telemetry keeps coming (repeated), all of it at time 0, the track has one row. Then it
    arms and switches to GUIDED: the simulator announces it at once and from the next frame on waits for
    the peer's answers; the boat moves only under them.
    """
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as bound:
        bound.bind(("127.0.0.1", 0))
        port = bound.getsockname()[1]
        track = tmp_path / "track.csv"
        sim = nsb_sim_factory(lockstep=True, listen=(f"udpout:127.0.0.1:{port}",), track=track)
        packer, parser = Packer(255, 190), Parser(datagrams=True)
        bound.settimeout(0.5)
        heard: list[tuple[str, int]] = []
        deadline = time.monotonic() + 1.0
        addr = None
        while time.monotonic() < deadline:
            try:
                data, addr = bound.recvfrom(65536)
            except TimeoutError:
                continue
            for msg in parser.feed(data):
                if msg.get_type() in ("HEARTBEAT", "GLOBAL_POSITION_INT", "ATTITUDE"):
                    heard.append((msg.get_type(), getattr(msg, "time_boot_ms", 0)))
        assert addr is not None
        assert sum(1 for kind, _ in heard if kind == "HEARTBEAT") >= 3  # repeated while held
        assert {t for kind, t in heard if kind != "HEARTBEAT"} == {0}
        setup = packer.pack(mavlink.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
        setup += packer.pack(mavlink.MAVLink_command_long_message(1, 1, 176, 0, 1, _GUIDED, 0, 0, 0, 0, 0))
        bound.sendto(setup, addr)
        times: list[int] = []
        announced = False
        answers = 0
        deadline = time.monotonic() + 20
        while answers < 30 and time.monotonic() < deadline:
            try:
                data, addr = bound.recvfrom(65536)
            except TimeoutError:
                continue
            position = False
            for msg in parser.feed(data):
                if msg.get_type() == "HEARTBEAT" and msg.custom_mode == _GUIDED:
                    announced = True
                elif msg.get_type() == "GLOBAL_POSITION_INT":
                    times.append(msg.time_boot_ms)
                    position = True
            if announced and position:
                chans = [1800, 1500, 1800] + [65535] * 15
                bound.sendto(packer.pack(mavlink.MAVLink_rc_channels_override_message(1, 1, *chans)), addr)
                answers += 1
        assert answers == 30
        stderr_done = sim.stop()
    assert stderr_done == 0
    moving = [t for t in times if t > 0]
    assert moving[:5] == [100, 200, 300, 400, 500]  # one frame per answer, from the frame after the arming
    rows = track.read_text().splitlines()
    assert rows[1].startswith("0.000,")
    assert rows[2].startswith("0.100,")
