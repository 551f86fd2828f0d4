"""The companion's own frame splitter and encoder, against pymavlink as the reference on both sides."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion import codec

pytestmark = [pytest.mark.timeout(60)]


def _frames() -> list[bytes]:
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    messages = [
        mavlink.MAVLink_global_position_int_message(1500, 340123456, -1181234567, 0, 0, 120, -45, 0, 9000),
        mavlink.MAVLink_attitude_message(1500, 0.0, 0.0, -1.25, 0.0, 0.0, 0.125),
        mavlink.MAVLink_heartbeat_message(11, 3, 129, 10, 4, 3),
        mavlink.MAVLink_command_ack_message(183, 4, 0, 0, 1, 191),
        mavlink.MAVLink_mission_current_message(3, 22, 3, 1),
        mavlink.MAVLink_gps_raw_int_message(1, 3, 1, 2, 3, 4, 5, 6, 7, 12),
        mavlink.MAVLink_vfr_hud_message(1.0, 1.0, 90, 30, 0.0, 0.0),  # forwarded only, never decoded
        mavlink.MAVLink_param_set_message(1, 191, b"OUT_RC_HZ", 5.0, 9),
        mavlink.MAVLink_mission_item_int_message(1, 191, 4, 3, 16, 0, 1, 0, 0, 0, 0, 340000000, -1180000000, 2, 0),
    ]
    return [bytes(m.pack(mav)) for m in messages]


def test_decoder_reads_what_pymavlink_reads():
    frames = _frames()
    got = codec.Decoder().feed(b"".join(frames))
    assert [f.raw for f in got] == frames
    assert [f.msg_id for f in got] == [33, 30, 0, 77, 42, 24, 74, 23, 73]
    assert [(f.target_system, f.target_component) for f in got[3:4] + got[7:]] == [(1, 191)] * 3
    gpos, att, hb, ack, current, gps, hud, pset, item = (f.message for f in got)
    assert isinstance(gpos, codec.GlobalPosition)
    assert gpos.time_s == pytest.approx(1.5)
    assert gpos.lat_deg == pytest.approx(34.0123456)
    assert gpos.lon_deg == pytest.approx(-118.1234567)
    assert (gpos.velocity_north_m_s, gpos.velocity_east_m_s) == pytest.approx((1.2, -0.45))
    assert gpos.heading_rad == pytest.approx(math.radians(90.0))
    assert isinstance(att, codec.Attitude)
    assert (att.time_s, att.yaw_rad, att.yaw_rate_rad_s) == pytest.approx((1.5, -1.25, 0.125))
    assert hb == codec.Heartbeat(11, 3, 129, 10, 4)
    assert ack == codec.CommandAck(183, 4)
    assert current == codec.MissionCurrent(3, 22, 3)
    assert gps == codec.GpsRaw(3)
    assert hud is None
    assert pset == codec.ParamSet("OUT_RC_HZ", 5.0, 9)
    assert isinstance(item, codec.MissionItem)
    assert (item.seq, item.x, item.y, item.z) == (4, 340000000, -1180000000, 2.0)


def test_decoder_survives_garbage_bad_crc_mavlink1_and_any_split():
    frames = _frames()
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    v1 = bytes(mavlink.MAVLink_heartbeat_message(11, 3, 129, 10, 4, 3).pack(mav, force_mavlink1=True))
    corrupt = bytearray(frames[0])
    corrupt[-1] ^= 0xFF
    stream = b"xx" + frames[0] + bytes(corrupt) + b"\x00" + v1 + frames[1]
    for chunk in (1, 3, 7, len(stream)):
        decoder = codec.Decoder()
        got = []
        for k in range(0, len(stream), chunk):
            got += decoder.feed(stream[k : k + chunk])
        assert [f.msg_id for f in got] == [33, 0, 30], chunk
        assert got[1].message == codec.Heartbeat(11, 3, 129, 10, 4)
        assert decoder.bad_frames >= 1  # the corrupt frame
        assert decoder.dropped_bytes == 2 + len(corrupt) + 1  # and the garbage around it
    # A stray start byte whose "frame" claims an unknown id and does not end where a frame starts.
    decoder = codec.Decoder()
    got = decoder.feed(b"\xfd\x01" + frames[0] + frames[1])
    assert [f.msg_id for f in got] == [33, 30]


@given(st.floats(allow_nan=False, width=32), st.integers(0, 0xFFFFFFFF // 1000), st.sampled_from(["U_NSB", "E_CHI"]))
def test_encoder_matches_pymavlink_byte_for_byte(value, time_ms, name):
    encoder = codec.Encoder(1, 191)
    reference = mavlink.MAVLink(None, srcSystem=1, srcComponent=191)
    for _ in range(3):  # sequence numbers count up alike
        reference.seq = encoder._mav.seq
        ours = encoder.named_value_float(time_ms / 1000.0, name, value)
        expected = mavlink.MAVLink_named_value_float_message(int(time_ms / 1000.0 * 1000.0), name.encode(), value)
        assert ours == bytes(expected.pack(reference))
    reference.seq = encoder._mav.seq
    ours = encoder.command_long(1, 1, 183, (3, 1650.0))
    assert ours == bytes(mavlink.MAVLink_command_long_message(1, 1, 183, 0, 3, 1650, 0, 0, 0, 0, 0).pack(reference))
    reference.seq = encoder._mav.seq
    channels = [1500, 1600, 1700, *([65535] * 5), *([0] * 10)]
    ours = encoder.rc_channels_override(1, 1, channels)
    assert ours == bytes(mavlink.MAVLink_rc_channels_override_message(1, 1, *channels).pack(reference))


@pytest.mark.parametrize("name", ["", "A", "TASKS", "ABCDEFGHIJ", "ABCDEFGHIJKLM", "X\0", "Ü_NSB"])
@pytest.mark.parametrize("value", [0.0, 1.25, -0.0])
def test_encoder_named_value_float_any_name_matches_pymavlink(name: str, value: float) -> None:
    """The precomputed-header path and the trimming one give pymavlink's bytes, also after a system id change."""
    encoder = codec.Encoder(1, 191)
    reference = mavlink.MAVLink(None, srcSystem=1, srcComponent=191)
    for system_id in (1, 7):
        encoder.system_id = system_id
        reference.srcSystem = system_id
        for _ in range(2):
            reference.seq = encoder._mav.seq
            ours = encoder.named_value_float(4.321, name, value)
            raw_name = name.encode("utf-8")[:10]
            assert ours == bytes(mavlink.MAVLink_named_value_float_message(4321, raw_name, value).pack(reference))


def test_encoder_command_long_any_param_count_matches_pymavlink() -> None:
    encoder = codec.Encoder(1, 191)
    reference = mavlink.MAVLink(None, srcSystem=1, srcComponent=191)
    for params in [(), (3,), (3, 1650), (1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0)]:
        reference.seq = encoder._mav.seq
        ours = encoder.command_long(1, 1, 187, params, confirmation=2)
        full = [float(p) for p in params] + [0.0] * (7 - len(params))
        expected = mavlink.MAVLink_command_long_message(1, 1, 187, 2, *full)
        assert ours == bytes(expected.pack(reference))
