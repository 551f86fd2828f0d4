"""MAVLink 2 signing against pymavlink's own implementation (the reference both ways)."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion import codec
from companion.signing import EPOCH_UNIX_S, UNITS_PER_S, Signing, SigningError, Verdict, read_key_file

PASSPHRASE = "correct horse battery staple"
KEY = hashlib.sha256(PASSPHRASE.encode()).digest()
NOW = EPOCH_UNIX_S + 365 * 86400.0


def _signed_station(key: bytes = KEY, link_id: int = 3, timestamp: int | None = None) -> mavlink.MAVLink:
    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    mav.signing.secret_key = key
    mav.signing.link_id = link_id
    mav.signing.timestamp = timestamp if timestamp is not None else int((NOW - EPOCH_UNIX_S) * UNITS_PER_S)
    mav.signing.sign_outgoing = True
    return mav


def _command(mav: mavlink.MAVLink) -> bytes:
    return bytes(mavlink.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(mav))


def _check(signing: Signing, raw: bytes) -> Verdict:
    (frame,) = codec.Decoder().feed(raw)
    return signing.check(frame.raw, frame.msg_id, frame.src_system, frame.src_component)


def test_a_pymavlink_signed_frame_is_accepted_and_its_exact_replay_refused():
    signing = Signing(KEY, unix_s=NOW)
    raw = _command(_signed_station())
    assert _check(signing, raw) is Verdict.SIGNED
    assert _check(signing, raw) is Verdict.REPLAYED


def test_unsigned_wrong_key_and_stale_new_streams_are_refused():
    signing = Signing(KEY, unix_s=NOW)
    unsigned = bytes(
        mavlink.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0).pack(mavlink.MAVLink(None))
    )
    assert _check(signing, unsigned) is Verdict.UNSIGNED
    assert _check(signing, _command(_signed_station(key=b"\x01" * 32))) is Verdict.BAD_SIGNATURE
    two_minutes_old = int((NOW - 120.0 - EPOCH_UNIX_S) * UNITS_PER_S)
    assert _check(signing, _command(_signed_station(timestamp=two_minutes_old))) is Verdict.REPLAYED
    half_a_minute_old = int((NOW - 30.0 - EPOCH_UNIX_S) * UNITS_PER_S)
    assert _check(signing, _command(_signed_station(link_id=9, timestamp=half_a_minute_old))) is Verdict.SIGNED
    radio = bytes(mavlink.MAVLink_radio_status_message(200, 190, 50, 40, 30, 0, 0).pack(mavlink.MAVLink(None)))
    assert _check(signing, radio) is Verdict.UNSIGNED_ALLOWED
    assert signing.counts[Verdict.BAD_SIGNATURE] == 1


def test_a_corrupted_signed_frame_is_a_bad_signature():
    signing = Signing(KEY, unix_s=NOW)
    raw = bytearray(_command(_signed_station()))
    raw[-1] ^= 0x40
    assert signing.check(bytes(raw), 76, 255, 190) is Verdict.BAD_SIGNATURE


def test_our_signed_frames_pass_pymavlinks_check_and_timestamps_only_grow():
    signing = Signing(KEY, link_id=5, unix_s=NOW)
    encoder = codec.Encoder(1, 191)
    station = mavlink.MAVLink(None)
    station.signing.secret_key = KEY
    station.signing.timestamp = 0
    seen = []
    for text in ("one", "two", "three"):
        frame = encoder.statustext(6, text)
        signed = signing.sign(frame, mavlink.MAVLink_statustext_message.crc_extra)
        (msg,) = station.parse_buffer(signed)
        assert msg.get_type() == "STATUSTEXT"
        assert msg.get_signed()
        assert msg.get_link_id() == 5
        seen.append(station.signing.timestamp)
    assert station.signing.badsig_count == 0
    assert seen == sorted(set(seen))


def test_the_timestamp_never_goes_back_after_a_restart():
    first = Signing(KEY, unix_s=NOW)
    for _ in range(1000):
        first.sign(codec.Encoder(1, 191).heartbeat(3), mavlink.MAVLink_heartbeat_message.crc_extra)
    stored = first.persist_value()
    behind = Signing(KEY, unix_s=NOW - 3600.0, stored=stored)  # the clock is an hour behind (no RTC)
    assert behind.timestamp > first.timestamp


def test_key_file_is_the_sha256_of_its_passphrase_and_bad_files_name_themselves(tmp_path: Path):
    path = tmp_path / "key.txt"
    path.write_text(PASSPHRASE + "\n")
    assert read_key_file(path) == KEY
    path.write_text("  \n")
    with pytest.raises(SigningError, match=r"key\.txt: the signing passphrase is empty"):
        read_key_file(path)
    path.write_bytes(b"\xff\xfe")
    with pytest.raises(SigningError, match="not UTF-8"):
        read_key_file(path)
    with pytest.raises(SigningError, match="missing"):
        read_key_file(tmp_path / "missing")
