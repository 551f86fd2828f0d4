"""pymavlink (mavutil) as a plain ground station against the real simulator over loopback UDP."""

from __future__ import annotations

import csv
import os
import socket
import time

import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil

M = mavutil.mavlink

pytestmark = [pytest.mark.integration]


_OPEN: list[mavutil.mavfile] = []


@pytest.fixture(autouse=True)
def _close_connections():
    yield
    while _OPEN:
        _OPEN.pop().close()


def connect(sim, system_id=255, component_id=190):
    conn = mavutil.mavlink_connection(sim.client_endpoint, source_system=system_id, source_component=component_id)
    _OPEN.append(conn)
    conn.mav.heartbeat_send(6, 8, 0, 0, 0)
    assert conn.wait_heartbeat(timeout=5) is not None
    return conn


def wait(conn, msg_type, predicate=lambda m: True, timeout=5.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        msg = conn.recv_match(type=msg_type, blocking=True, timeout=0.2)
        if msg is not None and predicate(msg):
            return msg
    raise AssertionError(f"no {msg_type} matching within {timeout} s")


def command(conn, cmd, *params, timeout=3.0):
    p = list(params) + [0.0] * (7 - len(params))
    conn.mav.command_long_send(1, 1, cmd, 0, *p)
    return wait(conn, "COMMAND_ACK", lambda m: m.command == cmd, timeout).result


def last_track_row(path):
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return rows[-1]


@pytest.mark.timeout(60)
def test_arm_mode_servo_override_and_thrust_held_through_silence(nsb_sim_factory, tmp_path):
    """Over UDP: DO_SET_SERVO holds through silence (ArduPilot has no time-out: AP_ServoRelayEvents.cpp
    ``do_set_servo``), and an RC override from the GCS sysid takes over the pass-through outputs once it
    moves their input (SRV_Channel_aux.cpp ``output_ch``)."""
    track = tmp_path / "track.csv"
    sim = nsb_sim_factory(speedup=4, track=track, params={"SERVO2_FUNCTION": 26})
    conn = connect(sim)
    assert command(conn, M.MAV_CMD_DO_SET_MODE, 1, 4) == M.MAV_RESULT_ACCEPTED
    wait(conn, "HEARTBEAT", lambda m: m.custom_mode == 4 and m.get_srcComponent() == 1)
    assert command(conn, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    wait(conn, "HEARTBEAT", lambda m: m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
    # the rudder output is a steering function: DO_SET_SERVO refused with ArduPilot's text
    conn.mav.command_long_send(1, 1, M.MAV_CMD_DO_SET_SERVO, 0, 2, 1700, 0, 0, 0, 0, 0)
    text = wait(conn, "STATUSTEXT", lambda m: "ServoRelayEvent" in m.text)
    assert text.text == "ServoRelayEvent: Channel 2 is already in use"
    # both thrusters forward with DO_SET_SERVO for ~1.5 s of sim time: the boat moves north
    for _ in range(4):
        conn.mav.command_long_send(1, 1, M.MAV_CMD_DO_SET_SERVO, 0, 1, 1900, 0, 0, 0, 0, 0)
        conn.mav.command_long_send(1, 1, M.MAV_CMD_DO_SET_SERVO, 0, 3, 1900, 0, 0, 0, 0, 0)
        time.sleep(0.1)
    servo = wait(conn, "SERVO_OUTPUT_RAW", lambda m: m.servo1_raw == 1900 and m.servo3_raw == 1900)
    assert servo.servo2_raw == 1500
    # silence: the thrust stays on, as on ArduPilot (no time-out, no STATUSTEXT)
    deadline = time.monotonic() + 2.0
    while time.monotonic() < deadline:
        msg = conn.recv_match(type=["SERVO_OUTPUT_RAW", "STATUSTEXT"], blocking=True, timeout=0.5)
        if msg is not None and msg.get_type() == "STATUSTEXT":
            assert "neutral" not in msg.text
        elif msg is not None:
            assert (msg.servo1_raw, msg.servo3_raw) == (1900, 1900)
    # RC override from the GCS sysid: left forward, right reverse -> the boat turns clockwise
    for _ in range(6):
        conn.mav.rc_channels_override_send(1, 1, 1800, 65535, 1200, 65535, 65535, 65535, 65535, 65535)
        time.sleep(0.1)
    servo = wait(conn, "SERVO_OUTPUT_RAW", lambda m: m.servo1_raw == 1800)
    assert servo.servo3_raw == 1200
    att = wait(conn, "ATTITUDE", lambda m: m.yawspeed > 0.05)
    assert att.yawspeed > 0.05
    sim.stop()
    row = last_track_row(track)
    assert float(row["north_m"]) > -110.0 + 0.05  # it moved forward from the start pose
    assert float(row["thrust_left_n"]) > 3.0 > -1.0 > float(row["thrust_right_n"])  # the override at the end


@pytest.mark.timeout(60)
def test_rc_override_from_companion_sysid_is_ignored_and_params_over_mavlink(nsb_sim):
    conn = connect(nsb_sim, system_id=1, component_id=191)
    assert command(conn, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    for _ in range(3):
        conn.mav.rc_channels_override_send(1, 1, 1800, 65535, 1800, 65535, 65535, 65535, 65535, 65535)
        time.sleep(0.05)
    servo = wait(conn, "SERVO_OUTPUT_RAW")
    assert (servo.servo1_raw, servo.servo3_raw) == (0, 0)  # ignored: no RC input yet, no pulse
    # make sysid 1 the GCS over MAVLink: now the override reaches the outputs
    conn.mav.param_set_send(1, 1, b"SYSID_MYGCS", 1.0, M.MAV_PARAM_TYPE_INT16)
    value = wait(conn, "PARAM_VALUE", lambda m: m.param_id == "SYSID_MYGCS")
    assert value.param_value == 1.0
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline:
        conn.mav.rc_channels_override_send(1, 1, 1800, 65535, 1800, 65535, 65535, 65535, 65535, 65535)
        msg = conn.recv_match(type="SERVO_OUTPUT_RAW", blocking=True, timeout=0.2)
        if msg is not None and msg.servo1_raw == 1800:
            break
    else:
        raise AssertionError("override from the configured GCS sysid never reached the outputs")


@pytest.mark.timeout(60)
def test_lossy_upload_garbage_and_bad_crc_over_udp(nsb_sim):
    conn = connect(nsb_sim)
    # garbage, a bad-CRC frame and an unknown message id first: the simulator keeps answering
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        target = ("127.0.0.1", nsb_sim.port)
        raw.sendto(os.urandom(300), target)
        frame = bytearray(conn.mav.heartbeat_encode(6, 8, 0, 0, 0).pack(conn.mav))
        frame[-1] ^= 0x55
        raw.sendto(bytes(frame), target)
        raw.sendto(b"\xfd\x00\x00\x00\x00\xff\xbe\x39\x30\x00\x00\x00", target)  # msgid 12345, no payload
    finally:
        raw.close()
    # upload 3 items; drop the first answer to request #1 and answer request #2 twice
    items = []
    for seq in range(3):
        items.append(
            M.MAVLink_mission_item_int_message(
                1, 1, seq, 3, 16, 0, 1, 0, 1.5, 0, 0, 340727000 + seq * 100, -1182606000, 0, 0
            )
        )
    conn.mav.mission_count_send(1, 1, 3, 0)
    dropped = False
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        msg = conn.recv_match(type=["MISSION_REQUEST_INT", "MISSION_ACK"], blocking=True, timeout=0.5)
        if msg is None:
            continue
        if msg.get_type() == "MISSION_ACK":
            break
        if msg.seq == 1 and not dropped:
            dropped = True  # lost on the way: the simulator must ask again
            continue
        conn.mav.send(items[msg.seq])
        if msg.seq == 2:
            conn.mav.send(items[msg.seq])  # duplicate
    else:
        raise AssertionError("upload never finished")
    assert msg.type == M.MAV_MISSION_ACCEPTED
    assert dropped
    # the duplicate of the last item, and a re-sent last item (its final ACK "was lost"), arrive after the
    # transfer: MISSION_ACK(ERROR), as ArduPilot answers an item when not receiving (GCS_Common.cpp
    # handle_mission_item)
    conn.mav.send(items[2])
    assert wait(conn, "MISSION_ACK").type == M.MAV_MISSION_ERROR
    # download it back
    conn.mav.mission_request_list_send(1, 1, 0)
    assert wait(conn, "MISSION_COUNT").count == 3
    conn.mav.mission_request_int_send(1, 1, 1, 0)
    assert wait(conn, "MISSION_ITEM_INT", lambda m: m.seq == 1).x == 340727100
    assert command(conn, M.MAV_CMD_MISSION_START, 0, 0) == M.MAV_RESULT_ACCEPTED
    wait(conn, "MISSION_CURRENT", lambda m: m.mission_state == M.MISSION_STATE_ACTIVE)


@pytest.mark.timeout(60)
def test_routing_between_peers_on_udp_and_tcp(nsb_sim_factory):
    sim = nsb_sim_factory(listen=("udpin:127.0.0.1:0", "tcpin:127.0.0.1:0"))
    udp_ep = sim.endpoints[0].replace("udpin", "udpout")
    tcp_ep = sim.endpoints[1].replace("tcpin", "tcp")
    companion = mavutil.mavlink_connection(udp_ep, source_system=1, source_component=191)
    gcs = mavutil.mavlink_connection(tcp_ep, source_system=255, source_component=190)
    try:
        companion.mav.heartbeat_send(18, 8, 0, 0, 4)
        gcs.mav.heartbeat_send(6, 8, 0, 0, 0)
        assert gcs.wait_heartbeat(timeout=5) is not None
        deadline = time.monotonic() + 5
        seen = False
        while time.monotonic() < deadline and not seen:
            companion.mav.heartbeat_send(18, 8, 0, 0, 4)
            companion.mav.statustext_send(6, b"Target 1/22 reached (seq 1)")
            msg = gcs.recv_match(type=["HEARTBEAT", "STATUSTEXT"], blocking=True, timeout=0.3)
            seen = msg is not None and msg.get_srcComponent() == 191
        assert seen, "the GCS on TCP never saw the companion's component on UDP"
        # and an addressed message from the GCS to 191 reaches the companion
        gcs.mav.command_long_send(1, 191, 512, 0, 148, 0, 0, 0, 0, 0, 0)
        msg = wait(companion, "COMMAND_LONG", timeout=5)
        assert msg.target_component == 191
        assert msg.get_srcSystem() == 255
    finally:
        companion.close()
        gcs.close()
