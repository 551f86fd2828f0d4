"""Simulator speed: physics + autopilot frames per second, alone and in lockstep with a pymavlink peer.

Usage: .venv/bin/python scripts/bench_sim.py [--seconds WALL_S] [--profile rc|servo|actuator] [--count N]

1. in-process: the run loop's ``advance_to`` frame by frame (physics, sensors, telemetry encoded by
   pymavlink, one RC override decoded and applied per frame), no sockets, with one peer that asked for
   its own stream rates as the companion does (ATTITUDE and GLOBAL_POSITION_INT at 10 Hz, EKF status at
   2 Hz; nsb-run's case);
2. lockstep: ``nsb-sim --lockstep`` in a subprocess, this process answering every telemetry datagram
   (one per 0.1 s frame) with the actuator messages of the chosen profile (RC override: 1 message;
   servo: 3 DO_SET_SERVO without waiting for each ack; actuator: the PX4 flavour, 1 DO_SET_ACTUATOR).
Prints frames/s and x real time (simulated seconds per wall second). Median of 3 runs each.

``--count N`` runs only the in-process loop, 200 frames then N more, and prints nothing: for an
instruction count that the machine's load does not change, run it under
``valgrind --tool=callgrind --callgrind-out-file=/dev/null`` with N and with 0 and divide the difference
of the two "Collected" totals by N (instructions per frame).
"""

from __future__ import annotations

import argparse
import socket
import statistics
import subprocess
import sys
import time

from mavlink_sim.app import SimConfig, Simulation, default_world_path
from mavlink_sim.codec import Packer, Parser, mavlink
from mavlink_sim.transport import Channel


def _in_process() -> tuple[Simulation, Channel, bytes]:
    """A simulation with one peer channel that asked for the companion's stream rates and armed."""
    sim = Simulation(SimConfig(world_path=default_world_path(), listen=()))
    channel = Channel("peer", lambda data: None, is_datagram=True)
    sim.router.add(channel)
    peer = Packer(1, 191)
    setup = b"".join(
        peer.pack(mavlink.MAVLink_command_long_message(1, 1, 511, 0, msg_id, interval_us, 0, 0, 0, 0, 0))
        for msg_id, interval_us in ((33, 100_000), (30, 100_000), (193, 500_000))
    )
    setup += peer.pack(mavlink.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
    sim.router.on_data(channel, setup)
    override = peer.pack(mavlink.MAVLink_rc_channels_override_message(1, 1, 1800, 1500, 1700, *([65535] * 15)))
    return sim, channel, override


def _frames(sim: Simulation, channel: Channel, override: bytes, first: int, count: int) -> None:
    for frame in range(first, first + count):
        sim.advance_to(frame * 0.1)
        sim.router.flush()
        sim.router.on_data(channel, override)  # parsed by the simulator's parser, applied at once
        sim.autopilot.settle_outputs()


def bench_in_process(seconds: float) -> tuple[float, float]:
    sim, channel, override = _in_process()
    frame_s = 0.1
    frames = 0
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        _frames(sim, channel, override, frames, 10)
        frames += 10
    wall = time.perf_counter() - start
    sim.close()
    return frames / wall, frames * frame_s / wall


def bench_lockstep(seconds: float, profile: str) -> tuple[float, float]:  # noqa: PLR0912 - one loop, three profiles
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
        args = [sys.executable, "-m", "mavlink_sim", "--lockstep", "--listen", f"udpout:127.0.0.1:{port}"]
        if profile == "actuator":
            args += ["--autopilot", "px4"]
        proc = subprocess.Popen(args, stdout=subprocess.PIPE, text=True)
        try:
            assert proc.stdout is not None
            proc.stdout.readline()
            packer, parser = Packer(255, 190), Parser(datagrams=True)
            sock.settimeout(2.0)
            arm = packer.pack(mavlink.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
            first_t = last_t = None
            wall_start = None
            armed = False
            while True:
                data, addr = sock.recvfrom(65536)
                t_ms = None
                for msg in parser.feed(data):
                    if msg.get_type() == "ATTITUDE":
                        t_ms = msg.time_boot_ms
                if t_ms is None:
                    continue
                if profile == "rc":
                    out = packer.pack(
                        mavlink.MAVLink_rc_channels_override_message(1, 1, 1700, 1500, 1700, *([65535] * 15))
                    )
                elif profile == "servo":
                    out = b"".join(
                        packer.pack(mavlink.MAVLink_command_long_message(1, 1, 183, 0, n, 1700, 0, 0, 0, 0, 0))
                        for n in (1, 2, 3)
                    )
                else:
                    out = packer.pack(
                        mavlink.MAVLink_command_long_message(1, 1, 187, 0, 0.4, 0.0, 0.4, *([float("nan")] * 3), 0)
                    )
                if not armed:
                    out, armed = arm + out, True
                sock.sendto(out, addr)
                now = time.perf_counter()
                if wall_start is None and t_ms > 2000:
                    wall_start, first_t = now, t_ms
                if wall_start is not None:
                    last_t = t_ms
                    if now - wall_start >= seconds:
                        break
            wall = time.perf_counter() - wall_start
            sim_s = (last_t - first_t) / 1000.0
            return sim_s / 0.1 / wall, sim_s / wall
        finally:
            proc.terminate()
            proc.wait(10)
            if proc.stdout is not None:
                proc.stdout.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=3.0)
    parser.add_argument("--profile", choices=("rc", "servo", "actuator"), default="rc")
    parser.add_argument("--count", type=int, help="only the in-process loop: 200 frames, then this many (callgrind)")
    args = parser.parse_args()
    if args.count is not None:
        sim, channel, override = _in_process()
        _frames(sim, channel, override, 0, 200)
        _frames(sim, channel, override, 200, args.count)
        sim.close()
        return
    runs = [bench_in_process(args.seconds) for _ in range(3)]
    fps, speed = statistics.median(r[0] for r in runs), statistics.median(r[1] for r in runs)
    print(f"in-process physics+autopilot+encode: {fps:8.0f} frames/s = {speed:7.0f}x real time")
    runs = [bench_lockstep(args.seconds, args.profile) for _ in range(3)]
    fps, speed = statistics.median(r[0] for r in runs), statistics.median(r[1] for r in runs)
    print(f"lockstep with a pymavlink peer ({args.profile}): {fps:8.0f} frames/s = {speed:7.0f}x real time")


if __name__ == "__main__":
    main()
