"""Lockstep: the same seed and the same answers give the same truth track, frame for frame."""

from __future__ import annotations

import math
import socket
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
    packer, parser = Packer(255, 190), Parser()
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
        for msg in parser.feed_datagram(data):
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
