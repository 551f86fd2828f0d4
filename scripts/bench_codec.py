"""Receive-side cost of both framers: microseconds per datagram of typical lockstep traffic, no sockets.

Usage: .venv/bin/python scripts/bench_codec.py [--repeats 7] [--number 20000]

* companion ``codec.Decoder.feed`` on what the simulator sends per 0.1 s frame (HEARTBEAT, 4 ATTITUDE,
  GLOBAL_POSITION_INT, SERVO_OUTPUT_RAW, VFR_HUD in one datagram) and on one COMMAND_ACK, in datagram
  mode (UDP) and in stream mode (serial, TCP);
* simulator ``Parser.feed`` on what the companion sends per frame (one RC_CHANNELS_OVERRIDE; three
  DO_SET_SERVO in one datagram).

Prints the median over ``--repeats`` runs of ``--number`` calls each (runs on this machine vary by
10-20 %: compare medians, before and after, on an idle machine).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import timeit
from collections.abc import Callable
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion import codec
from mavlink_sim.codec import Parser


def _telemetry() -> bytes:
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    messages = [
        mavlink.MAVLink_heartbeat_message(11, 3, 129, 10, 4, 3),
        *(mavlink.MAVLink_attitude_message(1500 + k, 0.0, 0.0, -1.25 + k, 0.0, 0.0, 0.125) for k in range(4)),
        mavlink.MAVLink_global_position_int_message(1500, 340123456, -1181234567, 0, 0, 120, -45, 0, 9000),
        mavlink.MAVLink_servo_output_raw_message(1500, 0, 1700, 1500, 1650, *([0] * 13)),
        mavlink.MAVLink_vfr_hud_message(1.2, 1.2, 90, 30, 0.0, 0.0),
    ]
    out = b""
    for message in messages:
        out += bytes(message.pack(mav))
        mav.seq = (mav.seq + 1) & 0xFF
    return out


def _commands() -> tuple[bytes, bytes, bytes]:
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=191)
    ack = bytes(mavlink.MAVLink_command_ack_message(183, 0, 0, 0, 1, 191).pack(mav))
    rc = bytes(mavlink.MAVLink_rc_channels_override_message(1, 1, 1800, 1500, 1700, *([65535] * 15)).pack(mav))
    servo = b"".join(
        bytes(mavlink.MAVLink_command_long_message(1, 1, 183, 0, n, 1700, 0, 0, 0, 0, 0).pack(mav)) for n in (1, 2, 3)
    )
    return ack, rc, servo


def _median_us(call: Callable[[], object], number: int, repeats: int) -> float:
    return statistics.median(timeit.repeat(call, number=number, repeat=repeats)) / number * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--number", type=int, default=20000)
    args = parser.parse_args()
    telemetry = _telemetry()
    ack, rc, servo = _commands()
    for datagrams in (True, False):
        mode = "datagram" if datagrams else "stream  "
        decoder = codec.Decoder(datagrams=datagrams)
        assert len(decoder.feed(telemetry)) == 8
        us = _median_us(lambda d=decoder: d.feed(telemetry), args.number, args.repeats)
        print(f"companion Decoder.feed, {mode} telemetry (8 frames): {us:6.2f} us/datagram = {us / 8:5.2f} us/frame")
        us = _median_us(lambda d=decoder: d.feed(ack), args.number, args.repeats)
        print(f"companion Decoder.feed, {mode} COMMAND_ACK (1 frame):  {us:6.2f} us/datagram")
    sim = Parser(datagrams=True)
    assert len(sim.feed(servo)) == 3
    us = _median_us(lambda: sim.feed(rc), args.number, args.repeats)
    print(f"simulator Parser.feed, datagram RC_CHANNELS_OVERRIDE (1 frame): {us:6.2f} us/datagram")
    us = _median_us(lambda: sim.feed(servo), args.number, args.repeats)
    print(f"simulator Parser.feed, datagram 3 DO_SET_SERVO (3 frames):      {us:6.2f} us/datagram")


if __name__ == "__main__":
    main()
