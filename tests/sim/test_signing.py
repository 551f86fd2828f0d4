"""MAVLink 2 signing in the simulator, as ArduPilot does it, checked against pymavlink's own signing.

ArduPilot/ardupilot: libraries/GCS_MAVLink/GCS_Signing.cpp (``handle_setup_signing``, ``load_signing_key``:
an all-zero key and timestamp switch signing off; ``accept_unsigned_callback``: RADIO_STATUS and RADIO, and
channel 0) and the MAVLink C library's ``mavlink_signature_check`` (per-stream timestamps, a new stream at
most one minute old). The key file holds a passphrase whose SHA-256 is the key (ArduPilot/MAVProxy:
MAVProxy/modules/mavproxy_signing.py).
"""

from __future__ import annotations

import hashlib
import os
import socket
import time
from typing import Any

import pytest

from mavlink_sim.app import main
from mavlink_sim.signing import SimSigning, Verdict, key_from_file, timestamp_of

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import ardupilotmega as mavlink

M = mavlink
PASSPHRASE = "correct horse battery staple"
KEY = hashlib.sha256(PASSPHRASE.encode()).digest()
OTHER_KEY = hashlib.sha256(b"another passphrase").digest()


def _station(key: bytes | None, system_id: int = 255, link_id: int = 1) -> Any:
    mav = M.MAVLink(None, srcSystem=system_id, srcComponent=190)
    mav.robust_parsing = True
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.sign_outgoing = True
        mav.signing.link_id = link_id
        mav.signing.timestamp = timestamp_of(time.time())
    return mav


def _frame(mav: Any, message) -> bytes:
    return bytes(message.pack(mav))


def _request(mav: Any) -> bytes:
    return _frame(mav, mav.command_long_encode(1, 1, M.MAV_CMD_GET_MESSAGE_INTERVAL, 0, 30, 0, 0, 0, 0, 0, 0))


# --- sans-I/O ------------------------------------------------------------------------------------------


def test_check_signed_unsigned_wrong_key_replay_and_radio_status():
    signing = SimSigning()
    signing.setup(KEY, timestamp_of(time.time()))
    good = _station(KEY)
    frame = _request(good)
    assert signing.check(frame, 76) is Verdict.SIGNED
    assert signing.check(frame, 76) is Verdict.REPLAYED  # the same frame again
    assert signing.check(_request(good), 76) is Verdict.SIGNED  # its next one
    assert signing.check(_request(_station(None)), 76) is Verdict.UNSIGNED
    assert signing.check(_request(_station(OTHER_KEY, system_id=254)), 76) is Verdict.BAD_SIGNATURE
    radio = _station(None, system_id=51)
    assert signing.check(_frame(radio, radio.radio_status_encode(200, 190, 100, 0, 0, 0, 0)), 109) is Verdict.ALLOWED
    assert signing.check(_request(_station(None)), 76, allow_unsigned=True) is Verdict.ALLOWED
    stale = _station(KEY, system_id=253)
    stale.signing.timestamp = signing.timestamp - 7_000_000  # a new stream more than a minute behind
    assert signing.check(_request(stale), 76) is Verdict.REPLAYED
    assert signing.refused == {Verdict.REPLAYED: 2, Verdict.UNSIGNED: 1, Verdict.BAD_SIGNATURE: 1}


def test_our_frames_are_signed_and_verify_with_pymavlink():
    signing = SimSigning(link_id=3)
    signing.setup(KEY, timestamp_of(time.time()))
    from mavlink_sim.codec import Packer  # noqa: PLC0415 - the simulator's own framer

    packer = Packer(1, 1)
    packer.signer = signing
    frames = packer.pack(M.MAVLink_heartbeat_message(11, 3, 1, 0, 3, 3)) + packer.pack(
        M.MAVLink_statustext_message(6, b"hello")
    )
    reader = _station(KEY)
    reader.signing.sign_outgoing = False
    got = reader.parse_buffer(frames)
    assert [m.get_type() for m in got] == ["HEARTBEAT", "STATUSTEXT"]
    assert all(m.get_signed() and m.get_link_id() == 3 for m in got)
    assert reader.signing.badsig_count == 0
    wrong = _station(OTHER_KEY)
    assert [m.get_type() for m in wrong.parse_buffer(frames) or []] == ["BAD_DATA", "BAD_DATA"]


def test_setup_with_all_zero_switches_signing_off():
    signing = SimSigning()
    assert signing.setup(KEY, 123)
    assert signing.active
    assert not signing.setup(bytes(32), 0)
    assert signing.check(_request(_station(None)), 76) is Verdict.OFF


def test_key_file_is_the_sha256_of_its_passphrase(tmp_path):
    path = tmp_path / "key"
    path.write_text(PASSPHRASE + "\n")
    assert key_from_file(path) == KEY
    path.write_text("  \n")
    with pytest.raises(ValueError, match="no passphrase"):
        key_from_file(path)


# --- over UDP against nsb-sim --------------------------------------------------------------------------


class _Udp:
    def __init__(self, port: int, mav: Any) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.settimeout(0.1)
        self.address = ("127.0.0.1", port)
        self.mav = mav
        self.reader = _station(None)
        if mav.signing.secret_key is not None:
            self.reader.signing.secret_key = mav.signing.secret_key
            self.reader.signing.allow_unsigned_callback = lambda _mav, _msg_id: True

    def send(self, data: bytes) -> None:
        self.sock.sendto(data, self.address)

    def acks(self, timeout_s: float = 1.0) -> list[Any]:
        out = []
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                data = self.sock.recv(65536)
            except TimeoutError:
                continue
            out += [m for m in self.reader.parse_buffer(data) or [] if m.get_type() == "COMMAND_ACK"]
        return out

    def close(self) -> None:
        self.sock.close()


@pytest.mark.integration
@pytest.mark.timeout(60)
def test_signed_station_accepted_unsigned_wrong_key_and_replay_refused(nsb_sim_factory, tmp_path):
    key_file = tmp_path / "signing.key"
    key_file.write_text(PASSPHRASE + "\n")
    sim = nsb_sim_factory(extra_args=("--signing-key", str(key_file)))
    signed = _Udp(sim.port, _station(KEY))
    unsigned = _Udp(sim.port, _station(None, system_id=254))
    wrong = _Udp(sim.port, _station(OTHER_KEY, system_id=253))
    try:
        frame = _request(signed.mav)
        signed.send(frame)
        acks = signed.acks()
        assert acks, "a signed command is answered"
        assert all(m.get_signed() for m in acks)  # and the answer is signed
        signed.send(frame)  # a replay of the same bytes
        assert signed.acks() == []
        signed.send(_request(signed.mav))
        assert signed.acks()
        unsigned.send(_request(unsigned.mav))
        assert unsigned.acks() == []
        wrong.send(_request(wrong.mav))
        assert wrong.acks() == []
    finally:
        for station in (signed, unsigned, wrong):
            station.close()


@pytest.mark.integration
@pytest.mark.timeout(60)
def test_setup_signing_at_run_time_and_an_unsigned_link(nsb_sim_factory):
    """SETUP_SIGNING (unsigned, while signing is off) switches signing on; all zero (signed) switches it off."""
    sim = nsb_sim_factory()
    first = sim.port
    station = _Udp(first, _station(None))
    try:
        station.send(_request(station.mav))
        assert station.acks(), "no signing yet: unsigned is fine"
        ts = timestamp_of(time.time())
        station.send(_frame(station.mav, station.mav.setup_signing_encode(1, 1, list(KEY), ts)))
        time.sleep(0.3)
        station.send(_request(station.mav))
        assert station.acks() == []
        signed = _Udp(first, _station(KEY, system_id=252))
        signed.send(_request(signed.mav))
        assert signed.acks()
        signed.send(_frame(signed.mav, signed.mav.setup_signing_encode(1, 1, [0] * 32, 0)))
        time.sleep(0.3)
        station.send(_request(station.mav))
        assert station.acks(), "all-zero SETUP_SIGNING switched it off"
        signed.close()
    finally:
        station.close()
    sim.stop()


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


@pytest.mark.integration
@pytest.mark.timeout(60)
def test_an_allow_unsigned_link_accepts_what_the_others_refuse(nsb_sim_factory, tmp_path):
    """``--allow-unsigned EP``: that endpoint takes unsigned frames (ArduPilot's channel 0; MAVSDK)."""
    key_file = tmp_path / "signing.key"
    key_file.write_text(PASSPHRASE)
    open_ep, closed_ep = f"udpin:127.0.0.1:{_free_port()}", f"udpin:127.0.0.1:{_free_port()}"
    nsb_sim_factory(
        listen=(open_ep, closed_ep), extra_args=("--signing-key", str(key_file), "--allow-unsigned", open_ep)
    )
    allowed = _Udp(int(open_ep.rsplit(":", 1)[1]), _station(None))
    refused = _Udp(int(closed_ep.rsplit(":", 1)[1]), _station(None, system_id=254))
    try:
        allowed.send(_request(allowed.mav))
        refused.send(_request(refused.mav))
        assert allowed.acks()
        assert refused.acks() == []
    finally:
        allowed.close()
        refused.close()


def test_cli_refuses_a_bad_key_file_and_an_unknown_unsigned_endpoint(tmp_path, capsys):
    assert main(["--signing-key", str(tmp_path / "missing"), "--duration", "0.1"]) == 2
    assert "missing" in capsys.readouterr().err
    assert main(["--allow-unsigned", "udpin:127.0.0.1:9", "--duration", "0.1"]) == 2
    assert "--allow-unsigned" in capsys.readouterr().err
