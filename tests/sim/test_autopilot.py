"""Sans-I/O tests of mavlink_sim.autopilot with a fake clock (no sockets)."""

from __future__ import annotations

import math

import pytest

from mavlink_sim.codec import Parser, mavlink
from mavlink_sim.plan import read_plan
from tests.sim.helpers import PLAN, Bench, ack_result, from_peer, of_type, texts

M = mavlink


def test_identity_ardupilot_boat():
    bench = Bench()
    (hb,) = of_type(bench.out, "HEARTBEAT")
    assert (hb.type, hb.autopilot, hb.custom_mode) == (M.MAV_TYPE_SURFACE_BOAT, M.MAV_AUTOPILOT_ARDUPILOTMEGA, 0)
    assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
    assert hb.system_status == M.MAV_STATE_STANDBY
    assert hb.get_srcSystem() == 1
    assert hb.get_srcComponent() == 1


def test_identity_px4():
    bench = Bench(px4=True)
    (hb,) = of_type(bench.out, "HEARTBEAT")
    assert hb.autopilot == M.MAV_AUTOPILOT_PX4
    assert ((hb.custom_mode >> 16) & 0xFF, hb.custom_mode >> 24) == (4, 3)  # AUTO.LOITER = hold
    got = bench.command(M.MAV_CMD_DO_SET_MODE, 1, 4, 4)  # mission, but none loaded
    assert ack_result(got, M.MAV_CMD_DO_SET_MODE) == M.MAV_RESULT_FAILED
    assert ack_result(bench.command(M.MAV_CMD_DO_SET_MODE, 1, 1, 0), M.MAV_CMD_DO_SET_MODE) == M.MAV_RESULT_ACCEPTED
    bench.advance(1.0)
    assert (of_type(bench.out, "HEARTBEAT")[-1].custom_mode >> 16) & 0xFF == 1


def test_default_stream_rates_over_ten_seconds():
    bench = Bench()
    got = bench.advance(10.0)
    counts = {
        name: len(of_type(got, name))
        for name in (
            "HEARTBEAT",
            "GPS_RAW_INT",
            "GLOBAL_POSITION_INT",
            "LOCAL_POSITION_NED",
            "ATTITUDE",
            "SYS_STATUS",
            "VFR_HUD",
            "BATTERY_STATUS",
            "EXTENDED_SYS_STATE",
            "SERVO_OUTPUT_RAW",
            "MISSION_CURRENT",
            "HOME_POSITION",
        )
    }
    assert counts["HEARTBEAT"] == 10
    assert counts["GPS_RAW_INT"] == 10  # the world's 1 Hz receiver
    assert counts["GLOBAL_POSITION_INT"] == counts["LOCAL_POSITION_NED"] == 100
    assert 318 <= counts["ATTITUDE"] <= 322  # 32 Hz compass
    assert counts["HOME_POSITION"] == 2
    assert all(counts.values()), counts


def test_position_telemetry_tracks_truth_within_noise():
    bench = Bench()
    got = bench.advance(3.0)
    gpi = of_type(got, "GLOBAL_POSITION_INT")[-1]
    north, east = bench.ap.frame.to_local(gpi.lat * 1e-7, gpi.lon * 1e-7)
    truth = bench.boat.truth
    assert math.hypot(north - truth.north_m, east - truth.east_m) < 3.0
    att = of_type(got, "ATTITUDE")[-1]
    assert abs(math.remainder(att.yaw - truth.heading_rad, math.tau)) < math.radians(10)


def test_request_message_and_intervals():
    bench = Bench()
    got = bench.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert ack_result(got, M.MAV_CMD_REQUEST_MESSAGE) == M.MAV_RESULT_ACCEPTED
    (version,) = of_type(got, "AUTOPILOT_VERSION")
    assert version.capabilities == 188876  # with Rover's SET_* target bits (GCS_MAVLINK_Rover::capabilities)
    assert (
        ack_result(bench.command(M.MAV_CMD_REQUEST_MESSAGE, 397), M.MAV_CMD_REQUEST_MESSAGE) == M.MAV_RESULT_UNSUPPORTED
    )
    got = bench.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION)
    assert of_type(got, "HOME_POSITION")
    got = bench.command(M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1)
    assert of_type(got, "AUTOPILOT_VERSION")
    got = bench.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_VFR_HUD, 100_000)
    assert ack_result(got, M.MAV_CMD_SET_MESSAGE_INTERVAL) == M.MAV_RESULT_ACCEPTED
    assert len(of_type(bench.advance(1.0), "VFR_HUD")) in (10, 11)  # one at once, then 10 Hz
    got = bench.command(M.MAV_CMD_GET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_VFR_HUD)
    assert of_type(got, "MESSAGE_INTERVAL")[0].interval_us == 100_000
    bench.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_VFR_HUD, -1)
    assert not of_type(bench.advance(1.0), "VFR_HUD")
    got = bench.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, 9999, 100_000)
    assert ack_result(got, M.MAV_CMD_SET_MESSAGE_INTERVAL) == M.MAV_RESULT_DENIED
    # legacy stream request (no ACK): EXTRA1 = ATTITUDE at 5 Hz
    got = bench.send(M.MAVLink_request_data_stream_message(1, 1, M.MAV_DATA_STREAM_EXTRA1, 5, 1))
    assert not of_type(got, "COMMAND_ACK")
    assert 4 <= len(of_type(bench.advance(1.0), "ATTITUDE")) <= 6
    # GPS never faster than the receiver
    bench.send(M.MAVLink_request_data_stream_message(1, 1, M.MAV_DATA_STREAM_EXTENDED_STATUS, 10, 1))
    assert len(of_type(bench.advance(2.0), "GPS_RAW_INT")) <= 3


def test_prearm_failure_and_force_arm():
    bench = Bench(params={"SIM_GPS_DISABLE": 1})
    bench.advance(1.0)
    got = bench.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert ack_result(got, M.MAV_CMD_COMPONENT_ARM_DISARM) == M.MAV_RESULT_FAILED
    (text,) = [m for m in got if m.get_type() == "STATUSTEXT"]
    assert text.text.startswith("PreArm: ")
    assert text.severity == M.MAV_SEVERITY_CRITICAL
    got = bench.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, 21196)
    assert ack_result(got, M.MAV_CMD_COMPONENT_ARM_DISARM) == M.MAV_RESULT_ACCEPTED
    assert bench.ap.armed


def test_modes_mission_start_pause_and_retry_dedup():
    bench = Bench()
    bench.advance(1.0)
    assert ack_result(bench.command(M.MAV_CMD_DO_SET_MODE, 1, 10), M.MAV_CMD_DO_SET_MODE) == M.MAV_RESULT_FAILED
    assert ack_result(bench.command(M.MAV_CMD_MISSION_START, 0, 0), M.MAV_CMD_MISSION_START) == M.MAV_RESULT_FAILED
    assert ack_result(bench.command(M.MAV_CMD_DO_SET_MODE, 1, 99), M.MAV_CMD_DO_SET_MODE) == M.MAV_RESULT_DENIED
    assert ack_result(bench.command(M.MAV_CMD_DO_SET_MODE, 1, 4), M.MAV_CMD_DO_SET_MODE) == M.MAV_RESULT_ACCEPTED
    bench.ap.missions.replace(0, read_plan(PLAN).mission)
    assert ack_result(bench.command(M.MAV_CMD_MISSION_START, 1, 3), M.MAV_CMD_MISSION_START) == M.MAV_RESULT_DENIED
    got = bench.command(M.MAV_CMD_MISSION_START, 0, 0)
    assert ack_result(got, M.MAV_CMD_MISSION_START) == M.MAV_RESULT_ACCEPTED
    (current,) = of_type(got, "MISSION_CURRENT")
    assert (current.seq, current.total, current.mission_state) == (1, 22, M.MISSION_STATE_ACTIVE)
    assert bench.ap.mode == 10
    got = bench.command(M.MAV_CMD_DO_PAUSE_CONTINUE, 0)  # ArduPilot never reports PAUSED: stopped
    assert of_type(got, "MISSION_CURRENT")[-1].mission_state == M.MISSION_STATE_NOT_STARTED
    got = bench.command(M.MAV_CMD_DO_PAUSE_CONTINUE, 1)
    assert of_type(got, "MISSION_CURRENT")[-1].mission_state == M.MISSION_STATE_ACTIVE
    # set current from anyone (the companion); reached reports from others change nothing
    got = bench.send(M.MAVLink_mission_set_current_message(1, 1, 7), system_id=1, component_id=191)
    assert of_type(got, "MISSION_CURRENT")[-1].seq == 7
    for seq in range(1, 23):
        got = bench.send(M.MAVLink_mission_item_reached_message(seq), system_id=1, component_id=191)
    assert got == []
    # a retried arm (confirmation 1, same params) is acknowledged, not executed twice
    first = bench.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    again = bench.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, confirmation=1)
    assert texts(first) == ["Arming motors"]
    assert texts(again) == []
    assert ack_result(again, M.MAV_CMD_COMPONENT_ARM_DISARM) == M.MAV_RESULT_ACCEPTED


def _armed_bench(**params: float) -> Bench:
    bench = Bench(params=params or None)
    bench.advance(1.0)
    bench.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    return bench


def test_do_set_servo_passthrough_and_refusal_on_motor_function():
    bench = _armed_bench(SERVO3_FUNCTION=74)
    got = bench.command(M.MAV_CMD_DO_SET_SERVO, 1, 1900)
    assert ack_result(got, M.MAV_CMD_DO_SET_SERVO) == M.MAV_RESULT_ACCEPTED
    assert bench.ap.outputs.pwm_us[0] == 1900
    assert bench.ap.outputs.actuators()[0] == pytest.approx(1.0)
    got = bench.command(M.MAV_CMD_DO_SET_SERVO, 3, 1900)
    assert ack_result(got, M.MAV_CMD_DO_SET_SERVO) == M.MAV_RESULT_FAILED
    assert texts(got) == ["ServoRelayEvent: Channel 3 is already in use"]
    assert bench.ap.outputs.pwm_us[2] == 1500


def test_servo_function_changed_over_param_set_takes_effect():
    bench = _armed_bench()
    got = bench.send(M.MAVLink_param_set_message(1, 1, b"SERVO2_FUNCTION", 26.0, M.MAV_PARAM_TYPE_INT16))
    (value,) = of_type(got, "PARAM_VALUE")
    assert (value.param_id, value.param_value) == ("SERVO2_FUNCTION", 26.0)
    got = bench.command(M.MAV_CMD_DO_SET_SERVO, 2, 1700)
    assert ack_result(got, M.MAV_CMD_DO_SET_SERVO) == M.MAV_RESULT_FAILED
    # an out-of-range value is refused and the stored one reported back
    got = bench.send(M.MAVLink_param_set_message(1, 1, b"SERVO2_MIN", 5000.0, M.MAV_PARAM_TYPE_INT16))
    assert of_type(got, "PARAM_VALUE")[0].param_value == 1100.0
    assert texts(got)


def test_param_list_and_read_cast_encoding():
    bench = Bench()
    got = bench.send(M.MAVLink_param_request_list_message(1, 0))
    values = of_type(got, "PARAM_VALUE")
    assert len(values) == values[0].param_count
    assert sorted(v.param_index for v in values) == list(range(len(values)))
    by_name = {v.param_id: v for v in values}
    assert by_name["SERVO1_FUNCTION"].param_value == 1.0
    assert by_name["RC_OVERRIDE_TIME"].param_value == 3.0
    assert "SIM_CMD_TMO" in by_name
    got = bench.send(M.MAVLink_param_request_read_message(1, 1, b"NO_SUCH_PARAM", -1))
    assert not of_type(got, "PARAM_VALUE")
    assert texts(got)


def test_ftp_param_download_refused_with_file_not_found():
    bench = Bench()
    request = bytearray(251)
    request[0:2] = (41).to_bytes(2, "little")
    request[3] = 4  # OpenFileRO
    path = b"@PARAM/param.pck"
    request[4] = len(path)
    request[12 : 12 + len(path)] = path
    got = bench.send(M.MAVLink_file_transfer_protocol_message(0, 1, 1, list(request)))
    (reply,) = of_type(got, "FILE_TRANSFER_PROTOCOL")
    payload = bytes(reply.payload)
    assert int.from_bytes(payload[0:2], "little") == 42
    assert (payload[3], payload[4], payload[5], payload[12]) == (129, 1, 4, 10)


def test_contact_reported_once_as_critical():
    bench = Bench()
    bench.boat._contact = "fountain"  # what the physics latches on a contact
    bench.boat._truth = None
    got = bench.advance(0.5)
    contact = [m for m in got if m.get_type() == "STATUSTEXT" and m.text.startswith("Contact: ")]
    assert len(contact) == 1
    assert contact[0].text == "Contact: fountain"
    assert contact[0].severity == M.MAV_SEVERITY_CRITICAL


def test_commands_for_other_components_are_ignored_and_unknown_commands_unsupported():
    bench = Bench()
    got = bench.send(M.MAVLink_command_long_message(1, 191, 400, 0, 1, 0, 0, 0, 0, 0, 0))
    assert got == []
    assert ack_result(bench.command(31337), 31337) == M.MAV_RESULT_UNSUPPORTED


def test_garbage_and_bad_crc_never_crash_the_parser():
    parser = Parser()
    good = from_peer(M.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
    frame = bytearray(good.get_msgbuf())
    bad = bytearray(frame)
    bad[-1] ^= 0xFF
    noise = bytes(range(256)) * 3 + b"\xfd\xff\xff" + b"\xfe\x09"
    # a stream (TCP, serial) recovers once enough bytes arrived
    got = parser.feed(noise + bytes(bad) + bytes(frame) + b"\xfd" + bytes(frame))
    got += parser.feed(bytes(frame) * 30)
    assert len(got) >= 10
    # An unknown id has no CRC to check: the noise's "FE FF ..." ends right where a frame starts, so it is
    # believed (and would be routed); nothing else the noise holds passes for a message.
    assert {m.get_type() for m in got if not isinstance(m, M.MAVLink_unknown)} == {"HEARTBEAT"}
    assert parser.bad_frames >= 1
    # a UDP datagram never spans into the next one
    udp = Parser(datagrams=True)
    assert [m.get_type() for m in udp.feed(noise + bytes(bad))] == ["UNKNOWN_3"]  # as in the stream
    assert udp.bad_frames >= 1
    assert [m.get_type() for m in udp.feed(bytes(frame) * 2)] == ["HEARTBEAT", "HEARTBEAT"]


def test_reverse_thrust_is_reported_in_vfr_hud_without_crashing():
    """Regression: net reverse thrust made VFR_HUD.throttle negative, pack() raised and the sim died."""
    bench = _armed_bench()
    bench.command(M.MAV_CMD_DO_SET_SERVO, 1, 1100)
    bench.command(M.MAV_CMD_DO_SET_SERVO, 3, 1100)
    got = of_type(bench.advance(1.0), "VFR_HUD")
    assert got
    assert all(0 < m.throttle <= 100 for m in got[-3:])
