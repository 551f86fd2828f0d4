"""RC_CHANNELS from the simulator, as ArduPilot Rover and PX4 stream it, read by pymavlink over UDP.

ArduPilot/ardupilot: libraries/GCS_MAVLink/GCS_Common.cpp ``GCS_MAVLINK::send_rc_channels`` (the values are
``rc().get_radio_in`` for 16 channels, 17-18 zero; ``chancount`` is ``RC_Channels::get_valid_channel_count``
= ``MIN(NUM_RC_CHANNELS, hal.rcin->num_channels())``, the receiver's channels, so 0 without one even while an
override drives the inputs; ``rssi`` from ``receiver_rssi``, 255 = unknown without an RSSI source), Rover's
GCS_MAVLink_Rover.cpp ``STREAM_RC_CHANNELS_msgs`` (SERVO_OUTPUT_RAW, RC_CHANNELS; RC_CHANNELS_RAW only on a
MAVLink 1 link) at ``SRn_RC_CHAN``; libraries/RC_Channel/RC_Channel.cpp ``update`` / ``has_override`` (an
override in force, else the receiver, else the last value). PX4/PX4-Autopilot:
src/modules/mavlink/streams/RC_CHANNELS.hpp (sent only when ``input_rc`` updates, i.e. with a receiver;
unused channels UINT16_MAX; ``rssi`` the receiver's).
"""

from __future__ import annotations

import itertools
import os
import struct
import time

import pytest

from mavlink_sim.codec import mavlink
from tests.sim.helpers import Bench, of_type

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil

M = mavutil.mavlink
RC = mavlink.MAVLINK_MSG_ID_RC_CHANNELS


def _channels(msg) -> list[int]:
    return [getattr(msg, f"chan{k}_raw") for k in range(1, 19)]


def _override_send(conn, **channels: int) -> None:
    values = [channels.get(f"ch{k}", 65535 if k <= 8 else 0) for k in range(1, 19)]
    conn.mav.rc_channels_override_send(1, 1, *values)


def _connect(sim):
    conn = mavutil.mavlink_connection(sim.client_endpoint, source_system=255, source_component=190)
    conn.mav.heartbeat_send(6, 8, 0, 0, 0)
    assert conn.wait_heartbeat(timeout=5) is not None
    return conn


def _wait(conn, predicate=lambda m: True, timeout=5.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        msg = conn.recv_match(type="RC_CHANNELS", blocking=True, timeout=0.2)
        if msg is not None and predicate(msg):
            return msg
    raise AssertionError(f"no RC_CHANNELS matching within {timeout} s")


def _px4_int(value: int) -> float:
    """PX4's bytewise PARAM_SET encoding of an integer: its bytes in the float."""
    return float(struct.unpack("<f", struct.pack("<i", value))[0])


def _sim_times_ms(conn, count: int) -> list[int]:
    return [_wait(conn).time_boot_ms for _ in range(count)]


@pytest.mark.integration
@pytest.mark.timeout(60)
def test_ardupilot_without_receiver_reports_no_channels_then_the_override(nsb_sim_factory):
    """No receiver: chancount 0, every value 0, rssi 255; an override shows in the values, chancount stays 0.

    The stream is 2 Hz of simulated time (SERVO_OUTPUT_RAW's group); REQUEST_DATA_STREAM RC_CHANNELS at 5 Hz
    makes it 200 ms.
    """
    sim = nsb_sim_factory(speedup=4)
    conn = _connect(sim)
    try:
        first = _wait(conn)
        assert first.chancount == 0
        assert _channels(first) == [0] * 18
        assert first.rssi == 255
        times = _sim_times_ms(conn, 3)
        assert [b - a for a, b in itertools.pairwise(times)] == [500, 500]

        _override_send(conn, ch1=1700, ch3=1300)
        msg = _wait(conn, lambda m: m.chan1_raw == 1700)
        assert (msg.chan1_raw, msg.chan2_raw, msg.chan3_raw) == (1700, 0, 1300)
        assert msg.chancount == 0

        conn.mav.request_data_stream_send(1, 1, M.MAV_DATA_STREAM_RC_CHANNELS, 5, 1)
        _wait(conn)  # the first one after the request may come at once
        times = _sim_times_ms(conn, 4)
        assert all(abs((b - a) - 200) <= 10 for a, b in itertools.pairwise(times[1:]))
    finally:
        conn.close()


@pytest.mark.integration
@pytest.mark.timeout(60)
def test_ardupilot_with_receiver_shows_sticks_override_and_its_expiry(nsb_sim_factory):
    """Receiver: 16 channels at trim (17-18 zero); the override shows, and RC_OVERRIDE_TIME later the sticks."""
    sim = nsb_sim_factory(speedup=4, params={"SIM_RC_RX": 1, "RC_OVERRIDE_TIME": 1.0})
    conn = _connect(sim)
    try:
        first = _wait(conn)
        assert first.chancount == 16
        assert _channels(first) == [1500] * 16 + [0, 0]
        assert first.rssi == 255  # no RSSI source configured (RSSI_TYPE 0)
        _override_send(conn, ch1=1800, ch17=1200)  # 17-18 are beyond NUM_RC_CHANNELS: dropped
        shown = _wait(conn, lambda m: m.chan1_raw == 1800)
        assert shown.chan17_raw == 0
        back = _wait(conn, lambda m: m.chan1_raw == 1500, timeout=10.0)
        assert 1000 <= back.time_boot_ms - shown.time_boot_ms <= 1600
    finally:
        conn.close()


@pytest.mark.integration
@pytest.mark.timeout(60)
def test_px4_streams_rc_channels_only_with_a_receiver(nsb_sim_factory):
    """PX4 without a receiver sends none (no input_rc); with one: 16 channels, 17-18 UINT16_MAX, rssi 100, 5 Hz."""
    sim = nsb_sim_factory(speedup=4, autopilot="px4")
    conn = _connect(sim)
    try:
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline:
            assert conn.recv_match(type="RC_CHANNELS", blocking=True, timeout=0.2) is None
    finally:
        conn.close()
    sim = nsb_sim_factory(speedup=4, autopilot="px4", params={"SIM_RC_RX": 1})
    conn = _connect(sim)
    try:
        msg = _wait(conn)
        assert msg.chancount == 16
        assert _channels(msg) == [1500] * 16 + [65535, 65535]
        assert msg.rssi == 100
        times = _sim_times_ms(conn, 3)
        assert [b - a for a, b in itertools.pairwise(times)] == [200, 200]
    finally:
        conn.close()


def test_rc_channels_is_in_the_rc_channels_stream_group():
    """Sans-I/O: the group's request changes RC_CHANNELS with SERVO_OUTPUT_RAW; stopping it stops both."""
    bench = Bench()
    bench.send(M.MAVLink_request_data_stream_message(1, 1, M.MAV_DATA_STREAM_RC_CHANNELS, 10, 1))
    got = bench.advance(1.0)
    assert 9 <= len(of_type(got, "RC_CHANNELS")) <= 11
    assert 9 <= len(of_type(got, "SERVO_OUTPUT_RAW")) <= 11
    bench.send(M.MAVLink_request_data_stream_message(1, 1, M.MAV_DATA_STREAM_RC_CHANNELS, 0, 0))
    got = bench.advance(1.0)
    assert not of_type(got, "RC_CHANNELS")
    assert not of_type(got, "SERVO_OUTPUT_RAW")


def test_px4_rc_stream_follows_the_receiver_parameter():
    """Sans-I/O PX4: SIM_RC_RX set to 1 starts RC_CHANNELS (input_rc now published), 0 stops it."""
    bench = Bench(px4=True)
    assert not of_type(bench.advance(1.0), "RC_CHANNELS")
    bench.send(M.MAVLink_param_set_message(1, 1, b"SIM_RC_RX", _px4_int(1), M.MAV_PARAM_TYPE_INT8))
    assert 4 <= len(of_type(bench.advance(1.0), "RC_CHANNELS")) <= 6
    bench.send(M.MAVLink_param_set_message(1, 1, b"SIM_RC_RX", _px4_int(0), M.MAV_PARAM_TYPE_INT8))
    assert not of_type(bench.advance(1.0), "RC_CHANNELS")
