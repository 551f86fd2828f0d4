"""Stream rates per link and capped as ArduPilot caps them; SIGTERM honoured under a stream flood.

ArduPilot/ardupilot: libraries/GCS_MAVLink/GCS_Common.cpp ``handle_request_data_stream`` and
``get_interval_for_stream`` (SRn_ rates are members of each channel's GCS_MAVLINK: a request changes the
link it came on; the interval is ``1000 / rate`` whole ms, so above 1000 Hz it is 0 and the stream stops),
``set_message_interval`` (below 1 ms -> 1 ms, above 60 s -> 60 s) and ``set_ap_message_interval`` (no
faster than 80 % of the main loop: ``loop_period_us / 800`` = 3 ms at Rover's 400 Hz).
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import time

import pytest

from mavlink_sim.app import SimConfig, Simulation, default_world_path
from mavlink_sim.codec import Parser, mavlink
from mavlink_sim.telemetry import EXCEPT_ATTR, LINKS_ATTR
from mavlink_sim.transport import Channel
from tests.sim.helpers import Bench, from_peer, of_type

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil

M = mavlink
ATTITUDE, GPI = M.MAVLINK_MSG_ID_ATTITUDE, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT


def _interval_us(bench: Bench, msg_id: int, link: object | None = None) -> int:
    command = M.MAVLink_command_long_message(1, 1, M.MAV_CMD_GET_MESSAGE_INTERVAL, 0, msg_id, 0, 0, 0, 0, 0, 0)
    (reply,) = of_type(bench.ap.receive(from_peer(command), bench.t, link=link), "MESSAGE_INTERVAL")
    return int(reply.interval_us)


def _request(bench: Bench, stream: int, rate: int, link: object | None = None, start: int = 1) -> None:
    bench.ap.receive(from_peer(M.MAVLink_request_data_stream_message(1, 1, stream, rate, start)), bench.t, link=link)


def test_request_data_stream_rates_are_capped_as_ardupilot_caps_them():
    """10 kHz stops the stream (0 ms interval); 500 Hz is 3 ms (the main-loop cap); 0 Hz or stop: off."""
    bench = Bench()
    _request(bench, M.MAV_DATA_STREAM_EXTRA1, 10000)
    assert _interval_us(bench, ATTITUDE) == -1
    _request(bench, M.MAV_DATA_STREAM_EXTRA1, 500)
    assert _interval_us(bench, ATTITUDE) == 3000
    _request(bench, M.MAV_DATA_STREAM_EXTRA1, 4)
    assert _interval_us(bench, ATTITUDE) == 250000
    _request(bench, M.MAV_DATA_STREAM_EXTRA1, 4, start=0)
    assert _interval_us(bench, ATTITUDE) == -1
    got = bench.advance(1.0)
    assert not of_type(got, "ATTITUDE")


def test_set_message_interval_is_capped_at_the_main_loop():
    """1 us -> 1 ms -> the 3 ms cap; 100 s -> 60 s; 0 -> the default; -1 off (set_message_interval)."""
    bench = Bench()
    for interval_us, expected in ((1, 3000), (100e6, 60e6), (0, 100000), (-1, -1)):
        command = M.MAVLink_command_long_message(
            1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, GPI, interval_us, 0, 0, 0, 0, 0
        )
        bench.send(command)
        assert _interval_us(bench, GPI) == expected


def test_a_request_changes_only_the_link_it_came_on():
    """Link A asks for POSITION at 1 Hz: A gets 1 Hz, every other link keeps the default 10 Hz."""
    bench = Bench()
    _request(bench, M.MAV_DATA_STREAM_POSITION, 1, link="A")
    assert _interval_us(bench, GPI, link="A") == 1000000
    assert _interval_us(bench, GPI, link="B") == 100000
    assert _interval_us(bench, GPI) == 100000
    raw = [m for t in range(200) for m in bench.ap.tick(bench.t + 0.01 * (t + 1)) if m.get_msgId() == GPI]
    for_a = [m for m in raw if getattr(m, LINKS_ATTR, ()) == ("A",) or "A" not in getattr(m, EXCEPT_ATTR, {"A"})]
    for_others = [m for m in raw if hasattr(m, EXCEPT_ATTR)]  # the shared table: every link but those listed
    assert 1 <= len(for_a) <= 3
    assert 19 <= len(for_others) <= 21


@pytest.mark.integration
@pytest.mark.timeout(60)
def test_per_link_rates_over_udp(nsb_sim):
    """Two ground stations on one endpoint: the one that slows ATTITUDE down does not slow the other."""
    slow = mavutil.mavlink_connection(nsb_sim.client_endpoint, source_system=255, source_component=190)
    fast = mavutil.mavlink_connection(nsb_sim.client_endpoint, source_system=254, source_component=190)
    try:
        for conn in (slow, fast):
            conn.mav.heartbeat_send(6, 8, 0, 0, 0)
            assert conn.wait_heartbeat(timeout=5) is not None
        slow.mav.request_data_stream_send(1, 1, M.MAV_DATA_STREAM_EXTRA1, 1, 1)
        time.sleep(0.5)
        for conn in (slow, fast):
            while conn.recv_match(blocking=False) is not None:
                pass
        counts = {"slow": 0, "fast": 0}
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline:
            for name, conn in (("slow", slow), ("fast", fast)):
                while (msg := conn.recv_match(type="ATTITUDE", blocking=False)) is not None:
                    counts[name] += msg.get_type() == "ATTITUDE"
            time.sleep(0.01)
        assert counts["slow"] <= 4, counts
        assert counts["fast"] >= 40, counts
    finally:
        slow.close()
        fast.close()


@pytest.mark.integration
@pytest.mark.serial
@pytest.mark.timeout(60)
def test_sigterm_is_honoured_within_a_second_under_a_10_khz_request(nsb_sim_factory):
    """REQUEST_DATA_STREAM at 10 kHz and SET_MESSAGE_INTERVAL 1 us for every stream, at 20x: the output
    stays bounded by the caps and SIGTERM still ends the simulator within 1 s (exit 0)."""
    sim = nsb_sim_factory(speedup=20)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.settimeout(0.2)
    mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
    mav.robust_parsing = True
    try:
        address = ("127.0.0.1", sim.port)
        sock.sendto(mav.heartbeat_encode(6, 8, 0, 0, 0).pack(mav), address)
        sock.sendto(mav.request_data_stream_encode(1, 1, M.MAV_DATA_STREAM_ALL, 10000, 1).pack(mav), address)
        for msg_id in (0, 1, 2, 24, 30, 32, 33, 36, 42, 74, 147, 242, 245):
            command = mav.command_long_encode(1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msg_id, 1, 0, 0, 0, 0, 0)
            sock.sendto(command.pack(mav), address)
        received = 0
        start = time.monotonic()
        while time.monotonic() - start < 2.0:
            with contextlib.suppress(TimeoutError):
                received += len(sock.recv(65536))
        rate = received / 2.0
        # 13 streams x 333 Hz x 20 (speed-up) x ~40 bytes would be ~3.5 MB/s; the machine and the caps
        # keep it well below what the uncapped 10 kHz request produced (1.8 MB/s of real time at 1x)
        assert rate < 4e6, rate
        assert sim.process.poll() is None
        stopped = time.monotonic()
        sim.process.send_signal(signal.SIGTERM)
        assert sim.process.wait(timeout=5) == 0
        assert time.monotonic() - stopped < 1.0
    finally:
        sock.close()
        sim.stop()


def _readings(own_rates: bool) -> list[tuple[str, int, float, float]]:
    """ATTITUDE and GLOBAL_POSITION_INT at 10 Hz for 10 s to one channel: asked on its link, or as the defaults."""
    sim = Simulation(SimConfig(world_path=default_world_path(), listen=()))
    written: list[bytes] = []
    channel = Channel("peer", written.append, is_datagram=True)
    sim.router.add(channel)
    for msg_id in (mavlink.MAVLINK_MSG_ID_ATTITUDE, mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT):
        assert sim.autopilot.telemetry.set_interval(msg_id, 100_000.0, channel if own_rates else None)
    for frame in range(1, 101):
        sim.advance_to(frame * 0.1)
        sim.router.flush()
    parser = Parser(datagrams=True)
    out = []
    for data in written:
        for m in parser.feed(data):
            if m.get_type() == "ATTITUDE":
                out.append(("ATTITUDE", m.time_boot_ms, m.yaw, m.yawspeed))
            elif m.get_type() == "GLOBAL_POSITION_INT":
                out.append(("GLOBAL_POSITION_INT", m.time_boot_ms, float(m.lat), float(m.lon)))
    sim.close()
    return out


def test_a_link_with_rates_of_its_own_gets_the_readings_it_would_get_as_the_only_link():
    """No reading is drawn for a message no link receives: a peer that set its rates on its own link (as
    the companion does) sees the same noisy ATTITUDE and position as if those were the default rates,
    although the default table (ATTITUDE faster) is still scheduled. ArduPilot runs one GCS_MAVLINK per
    channel, each with its own rates (libraries/GCS_MAVLink/GCS_Common.cpp: ``set_message_interval``,
    ``update_send``): a message is made for a channel that is due to send it."""
    own, shared = _readings(True), _readings(False)
    assert sum(1 for kind, *_ in own if kind == "ATTITUDE") >= 99
    assert own == shared
