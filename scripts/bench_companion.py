"""Companion latency and memory: FC message in -> actuator command out, at 50 Hz telemetry on loopback.

Starts ``python -m companion`` as a subprocess against a scripted autopilot in this process (blocking
UDP sockets, pymavlink's dialect): the autopilot serves a 3-target mission, reports armed in AUTO, and
streams ATTITUDE + GLOBAL_POSITION_INT at 50 Hz. For each GLOBAL_POSITION_INT sent it measures the time
until the first MAV_CMD_DO_SET_SERVO that follows it. The control rate is set to 50 Hz (every position
is stepped) unless ``--ctrl-hz`` says otherwise; then only stepped positions count. Prints p50/p99/max
and the companion's resident memory (VmRSS, VmHWM). Targets: p99 <= 2 ms, RSS <= 80 MB.

    .venv/bin/python scripts/bench_companion.py [--seconds 20] [--ctrl-hz 50] [--profile 0]

``--encode`` measures instead, in this process and without sockets, what the companion builds per control
period on its hot path: the seven NAMED_VALUE_FLOAT, the actuator frames of ``--profile``, and the tlog
batch of a datagram's 21 frames (median microseconds over 7 repeats).
"""

from __future__ import annotations

import argparse
import math
import os
import select
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import ardupilotmega as mavlink

HOME = (47.0, 8.0)
M_PER_DEG_LAT = 111_195.0


def _item(seq: int, lat: float, lon: float, frame: int = 3) -> mavlink.MAVLink_mission_item_int_message:
    return mavlink.MAVLink_mission_item_int_message(
        0, 0, seq, frame, 16, 0, 1, 0.0, 0.0, 0.0, 0.0, round(lat * 1e7), round(lon * 1e7), 0.0, 0
    )


def _rss_kb(pid: int) -> tuple[int, int]:
    rss = hwm = 0
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            rss = int(line.split()[1])
        elif line.startswith("VmHWM:"):
            hwm = int(line.split()[1])
    return rss, hwm


def _encode_costs(profile: int) -> int:
    import timeit  # noqa: PLC0415 - only for --encode

    from companion import codec, outputs  # noqa: PLC0415 - the companion's own modules, in this process
    from companion.tlog import TlogWriter  # noqa: PLC0415
    from params import OutputParams, ParamValues  # noqa: PLC0415
    from params.definitions import COMPANION_SPECS, GUIDANCE_SPECS  # noqa: PLC0415

    values = ParamValues(GUIDANCE_SPECS + COMPANION_SPECS, {"OUT_PROFILE": float(profile)})
    encoder = codec.Encoder(1, 191)
    output = outputs.OutputProfile(values.build(OutputParams), encoder, codec.Encoder(255, 190), 1)
    demand = outputs.ActuatorDemand(0.61, -0.2, 0.55)
    names = [("U_NSB", 1.0), ("CHI_NSB", 1.554), ("U", 0.97), ("CHI", 1.2), ("E_CHI", 0.35), ("E_U", 0.03)]
    names.append(("TASKS", 2.0))

    def internals() -> None:
        for name, value in names:
            encoder.named_value_float(123.4, name, value)

    tlog = TlogWriter(os.devnull)  # its usual buffering and writes, to nowhere
    batch = [encoder.named_value_float(1.0, name, value) for name, value in names] * 3

    def log_batch() -> None:
        tlog.write_batch(batch)

    def us(call: object, number: int = 20000) -> float:
        runs = timeit.repeat(call, number=number, repeat=7)  # type: ignore[arg-type]
        return statistics.median(runs) / number * 1e6

    print(f"per control period, in-process: 7 NAMED_VALUE_FLOAT {us(internals):.2f} us, "
          f"OUT_PROFILE {profile} frames {us(lambda: output.frames(demand)):.2f} us, "
          f"tlog batch of 21 frames {us(log_batch):.2f} us")  # fmt: skip
    tlog.close()
    return 0


def main() -> int:  # noqa: PLR0912, PLR0915 - one straight-line measurement loop
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--rate-hz", type=float, default=50.0, help="telemetry rate")
    parser.add_argument("--ctrl-hz", type=float, default=50.0, help="COMP_CTRL_HZ")
    parser.add_argument("--profile", type=int, default=0, help="OUT_PROFILE (0 servo, 1 RC override, 2 actuator)")
    parser.add_argument("--cprofile", help="run the companion under cProfile, writing stats to this file")
    parser.add_argument("--encode", action="store_true", help="in-process cost of the per-period frames instead")
    args = parser.parse_args()
    if args.encode:
        return _encode_costs(args.profile)

    fc = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    fc.bind(("127.0.0.1", 0))
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", 0))
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    parser_mav = mavlink.MAVLink(None)
    tmp = Path(tempfile.mkdtemp(prefix="bench-companion-"))
    (tmp / "bench.parm").write_text(f"COMP_CTRL_HZ {args.ctrl_hz}\nOUT_PROFILE {args.profile}\nOUT_NOSTOP_OK 1\n")
    cmd = [
        sys.executable, *(["-m", "cProfile", "-o", args.cprofile] if args.cprofile else []), "-m", "companion",
        "--fc", f"udpout:127.0.0.1:{fc.getsockname()[1]}",
        "--gcs", f"udpout:127.0.0.1:{gcs.getsockname()[1]}",
        "--params", str(tmp / "bench.parm"),
        "--state-dir", str(tmp),
    ]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    if proc.stdout.readline().strip() != "nsb-companion: ready":
        proc.kill()
        print("companion did not start", file=sys.stderr)
        return 1

    dlat = 20.0 / M_PER_DEG_LAT
    dlon = 20.0 / (M_PER_DEG_LAT * math.cos(math.radians(HOME[0])))
    stores = {
        0: [_item(0, *HOME, frame=0), _item(1, HOME[0] + dlat, HOME[1]), _item(2, HOME[0] + dlat, HOME[1] + dlon),
            _item(3, HOME[0], HOME[1] + dlon)],
        1: [],
        2: [],
    }  # fmt: skip
    peer: tuple[str, int] | None = None

    def send(msg: object) -> None:
        if peer is not None:
            fc.sendto(msg.pack(mav), peer)  # type: ignore[attr-defined]

    period = 1.0 / args.rate_hz
    start = time.perf_counter()
    next_send = start
    next_hb = start
    t_boot_ms = 1000
    pending_ns: int | None = None  # send time of the last position not yet answered
    latencies_us: list[float] = []
    warmup_s = 3.0
    answered = 0
    positions = 0
    while True:
        now = time.perf_counter()
        if now - start > args.seconds + warmup_s:
            break
        if now >= next_hb:
            send(mavlink.MAVLink_heartbeat_message(11, 3, 129, 10, 4, 3))
            next_hb += 1.0
        if now >= next_send:
            t_boot_ms += round(period * 1000)
            send(mavlink.MAVLink_attitude_message(t_boot_ms, 0.0, 0.0, 0.3, 0.0, 0.0, 0.01))
            lat, lon = round(HOME[0] * 1e7), round(HOME[1] * 1e7)
            send(mavlink.MAVLink_global_position_int_message(t_boot_ms, lat, lon, 0, 0, 10, 5, 0, 1719))
            pending_ns = time.perf_counter_ns()
            positions += 1
            next_send += period
        timeout = max(0.0, min(next_send, next_hb) - time.perf_counter())
        readable, _, _ = select.select([fc, gcs], [], [], timeout)
        for sock in readable:
            data, addr = sock.recvfrom(65536)
            arrived_ns = time.perf_counter_ns()
            if sock is gcs:
                continue
            peer = addr
            for msg in parser_mav.parse_buffer(data) or []:
                kind = msg.get_type()
                actuator = (kind == "COMMAND_LONG" and msg.command in (183, 187)) or kind == "RC_CHANNELS_OVERRIDE"
                if actuator:
                    if pending_ns is not None:
                        if now - start > warmup_s:
                            latencies_us.append((arrived_ns - pending_ns) / 1000.0)
                        answered += 1
                        pending_ns = None
                    if kind == "COMMAND_LONG":
                        send(
                            mavlink.MAVLink_command_ack_message(
                                msg.command, 0, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
                            )
                        )
                elif kind == "MISSION_REQUEST_LIST":
                    send(
                        mavlink.MAVLink_mission_count_message(
                            msg.get_srcSystem(), msg.get_srcComponent(), len(stores[msg.mission_type]), msg.mission_type
                        )
                    )
                elif kind == "MISSION_REQUEST_INT":
                    it = stores[msg.mission_type][msg.seq]
                    it.target_system, it.target_component = msg.get_srcSystem(), msg.get_srcComponent()
                    send(it)
                elif kind == "COMMAND_LONG":
                    send(
                        mavlink.MAVLink_command_ack_message(
                            msg.command, 0, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
                        )
                    )
    rss_kb, hwm_kb = _rss_kb(proc.pid)
    proc.send_signal(signal.SIGTERM)
    code = proc.wait(10)
    fc.close()
    gcs.close()
    if not latencies_us:
        print("no actuator commands received", file=sys.stderr)
        return 1
    latencies_us.sort()
    n = len(latencies_us)
    p50 = statistics.median(latencies_us)
    p99 = latencies_us[min(n - 1, math.ceil(0.99 * n) - 1)]
    print(f"telemetry {args.rate_hz:g} Hz, COMP_CTRL_HZ {args.ctrl_hz:g}, OUT_PROFILE {args.profile}: "
          f"{positions} positions sent, {answered} answered, {n} measured after {warmup_s:g} s warm-up")  # fmt: skip
    print(f"latency FC position in -> actuator command out: p50 {p50 / 1000:.3f} ms, p99 {p99 / 1000:.3f} ms, "
          f"max {latencies_us[-1] / 1000:.3f} ms (target p99 <= 2 ms)")  # fmt: skip
    print(f"companion resident memory: {rss_kb / 1024:.1f} MB (peak {hwm_kb / 1024:.1f} MB; target <= 80 MB)")
    print(f"companion exit status after SIGTERM: {code}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
