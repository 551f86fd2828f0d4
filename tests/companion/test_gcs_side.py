"""What a ground station sees through the companion: routing, component 191's parameters and commands."""

from __future__ import annotations

import asyncio
import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion.link import open_link
from params import read_parm
from tests.companion.harness import companion_rig

pytestmark = [pytest.mark.integration, pytest.mark.timeout(30)]


async def test_fc_heartbeat_passes_untouched_and_gcs_commands_reach_the_fc(tmp_path):
    async with companion_rig(tmp_path) as rig:
        gcs, fc = rig.gcs, rig.fc
        await gcs.wait_message("HEARTBEAT", lambda m: m.get_srcComponent() == 1)
        # a GCS command addressed to the autopilot reaches it, and its ACK comes back to the GCS only
        gcs.heartbeat()
        gcs.send(mavlink.MAVLink_command_long_message(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
        await fc.wait_message("COMMAND_LONG", lambda m: m.command == 400 and m.get_srcSystem() == 255)
        ack = await gcs.wait_message("COMMAND_ACK", lambda m: m.command == 400)
        assert ack.get_srcComponent() == 1
        assert (ack.target_system, ack.target_component) == (255, 190)


async def test_forwarded_frames_are_byte_identical(tmp_path):
    async with companion_rig(tmp_path) as rig:
        await rig.gcs.wait_message("HEARTBEAT", lambda m: m.get_srcComponent() == 1)
        heartbeat = rig.fc.send(mavlink.MAVLink_heartbeat_message(11, 3, 1, 4, 3, 3))
        status = rig.fc.send(mavlink.MAVLink_sys_status_message(1, 1, 1, 500, 12000, -1, -1, 0, 0, 0, 0, 0, 0))
        await rig.gcs.wait_for(lambda: heartbeat in rig.gcs.raw and status in rig.gcs.raw)


async def test_component_191_params_and_commands(tmp_path):
    parm = tmp_path / "c.parm"
    async with companion_rig(tmp_path, params_path=parm) as rig:
        gcs = rig.gcs
        await gcs.wait_message("HEARTBEAT", lambda m: m.get_srcComponent() == 191)
        hb = next(m for m in gcs.of_type("HEARTBEAT") if m.get_srcComponent() == 191)
        assert (hb.type, hb.autopilot, hb.get_srcSystem()) == (18, 8, 1)
        gcs.heartbeat()
        # list: QGC asks component 0 of the system
        gcs.send(mavlink.MAVLink_param_request_list_message(1, 0))
        values = await gcs.wait_for(
            lambda: (
                len({m.param_id for m in gcs.of_type("PARAM_VALUE") if m.get_srcComponent() == 191}) >= 35
                and gcs.of_type("PARAM_VALUE")
            )
        )
        counts = {m.param_count for m in values}
        assert len(counts) == 1
        assert all(m.param_type in (2, 4, 9) for m in values)
        # read by name
        since = len(gcs.received)
        gcs.send(mavlink.MAVLink_param_request_read_message(1, 191, b"NSB_LAMBDA2", -1))
        v = await gcs.wait_message("PARAM_VALUE", lambda m: m.param_id == "NSB_LAMBDA2", since=since)
        assert v.param_value == pytest.approx(0.1)
        # set out of range: PARAM_VALUE with the unchanged value and a STATUSTEXT
        since = len(gcs.received)
        gcs.send(mavlink.MAVLink_param_set_message(1, 191, b"NSB_VMAX", 99.0, 9))
        v = await gcs.wait_message("PARAM_VALUE", lambda m: m.param_id == "NSB_VMAX", since=since)
        assert v.param_value == pytest.approx(1.0)
        await gcs.wait_for(lambda: any("NSB_VMAX" in t for t in gcs.texts(since)))
        # set in range: stored, persisted atomically, swapped in
        since = len(gcs.received)
        gcs.send(mavlink.MAVLink_param_set_message(1, 191, b"OUT_PROFILE", 1.0, 2))
        v = await gcs.wait_message("PARAM_VALUE", lambda m: m.param_id == "OUT_PROFILE", since=since)
        assert v.param_value == 1.0
        assert read_parm(parm)["OUT_PROFILE"] == 1
        assert rig.app.core.output_params.profile == 1
        # commands addressed to 191
        since = len(gcs.received)
        gcs.send(mavlink.MAVLink_command_long_message(1, 191, 512, 0, 148, 0, 0, 0, 0, 0, 0))
        ack = await gcs.wait_message(
            "COMMAND_ACK", lambda m: m.command == 512 and m.get_srcComponent() == 191, since=since
        )
        assert ack.result == 0
        ver = await gcs.wait_message("AUTOPILOT_VERSION", lambda m: m.get_srcComponent() == 191, since=since)
        assert ver.capabilities & 8192
        gcs.send(mavlink.MAVLink_command_long_message(1, 191, 512, 0, 395, 0, 0, 0, 0, 0, 0))
        ack = await gcs.wait_message("COMMAND_ACK", lambda m: m.command == 512 and m.result == 3, since=since)
        gcs.send(mavlink.MAVLink_command_long_message(1, 191, 400, 0, 1, 0, 0, 0, 0, 0, 0))
        await gcs.wait_message(
            "COMMAND_ACK", lambda m: m.command == 400 and m.get_srcComponent() == 191 and m.result == 3, since=since
        )
        # and none of those reached the autopilot
        assert not [m for m in rig.fc.of_type("COMMAND_LONG") if m.target_component == 191]


async def test_tcp_and_serial_links_carry_bytes(tmp_path):
    server = open_link("tcpin:127.0.0.1:0", "srv")
    async with server:
        address = server.local_address
        assert address is not None
        host, port = address
        async with open_link(f"tcp:{host}:{port}", "cli") as client:
            async with asyncio.timeout(5):
                while not client.is_connected or not server.is_connected:  # noqa: ASYNC110 - connection state has no event
                    await asyncio.sleep(0.01)
            client.send(b"hello")
            assert await asyncio.wait_for(server.receive(), 5) == b"hello"
            server.send(b"back")
            assert await asyncio.wait_for(client.receive(), 5) == b"back"
    primary, secondary = os.openpty()
    try:
        async with open_link(f"{os.ttyname(secondary)}:115200", "serial") as serial:
            os.write(primary, b"\xfd\x01\x02")
            assert await asyncio.wait_for(serial.receive(), 5) == b"\xfd\x01\x02"
            serial.send(b"out")
            await asyncio.sleep(0.05)
            assert os.read(primary, 100) == b"out"
    finally:
        os.close(primary)
        os.close(secondary)


@pytest.mark.timeout(30)
def test_cli_ready_sigterm_exit_0_and_bad_input_exit_2(tmp_path):
    env = dict(os.environ)
    bad = subprocess.run(
        [sys.executable, "-m", "companion", "--fc", "udp:nope"],
        capture_output=True,
        text=True,
        env=env,
        timeout=20,
        check=False,
    )
    assert bad.returncode == 2
    assert "udp:nope" in bad.stderr
    cfg = tmp_path / "c.toml"
    cfg.write_text('[companion]\nfc = "udpin:127.0.0.1:0"\ngcs = ["udpin:127.0.0.1:0"]\n[params]\nNSB_VMAX = 99\n')
    bad = subprocess.run(
        [sys.executable, "-m", "companion", "--config", str(cfg)],
        capture_output=True,
        text=True,
        timeout=20,
        check=False,
    )
    assert bad.returncode == 2
    assert "NSB_VMAX" in bad.stderr
    assert str(cfg) in bad.stderr
    cfg.write_text('[companion]\nfc = "udpin:127.0.0.1:0"\ngcs = ["udpin:127.0.0.1:0"]\n[params]\nNSB_VMAX = 1.5\n')
    proc = subprocess.Popen(
        [sys.executable, "-m", "companion", "--config", str(cfg), "--state-dir", str(tmp_path),
         "--tlog", str(tmp_path / "x.tlog")],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert proc.stdout is not None
        assert proc.stdout.readline().strip() == "nsb-companion: ready"
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(10) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        if proc.stdout:
            proc.stdout.close()
        if proc.stderr:
            proc.stderr.close()
    assert Path(tmp_path / "x.tlog").exists()


async def test_signed_pymavlink_station_over_udp_and_an_unsigned_one_refused(tmp_path):
    """The real service with --signing-key's key: a pymavlink station signing with the same passphrase
    sets a parameter and gets signed answers; the same PARAM_SET unsigned is dropped, not answered."""
    key = hashlib.sha256(b"harbour master").digest()
    parm = tmp_path / "c.parm"
    async with companion_rig(tmp_path, params_path=parm, signing_key=key) as rig:
        gcs = rig.gcs
        gcs.parser.signing.secret_key = key
        gcs.parser.signing.allow_unsigned_callback = lambda mav, msg_id: True  # the FC's telemetry is unsigned
        hb = await gcs.wait_message("HEARTBEAT", lambda m: m.get_srcComponent() == 191)  # and now it knows us
        assert hb.get_signed()
        since = len(gcs.received)
        gcs.send(mavlink.MAVLink_param_set_message(1, 191, b"NSB_VMAX", 0.8, 9))  # unsigned
        await asyncio.sleep(0.3)
        assert not [m for m in gcs.of_type("PARAM_VALUE", since) if m.param_id == "NSB_VMAX"]
        assert rig.app.core.refused.get("unsigned", 0) >= 1
        gcs.mav.signing.secret_key = key
        gcs.mav.signing.link_id = 1
        gcs.mav.signing.timestamp = int((time.time() - 1_420_070_400) * 100_000)
        gcs.mav.signing.sign_outgoing = True
        gcs.send(mavlink.MAVLink_param_set_message(1, 191, b"NSB_VMAX", 0.8, 9))
        v = await gcs.wait_message("PARAM_VALUE", lambda m: m.param_id == "NSB_VMAX", since=since)
        assert v.param_value == pytest.approx(0.8)
        assert v.get_signed()
        assert read_parm(parm)["NSB_VMAX"] == pytest.approx(0.8)
        assert gcs.parser.signing.badsig_count == 0
    saved = json.loads((tmp_path / "signing.json").read_text())
    assert saved["timestamp"] > int((time.time() - 1_420_070_400) * 100_000)


def test_cli_signing_key_errors_exit_2(tmp_path):
    empty = tmp_path / "key"
    empty.write_text("\n")
    for path in (empty, tmp_path / "missing"):
        done = subprocess.run(
            [sys.executable, "-m", "companion", "--signing-key", str(path)],
            check=False,
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert done.returncode == 2
        assert str(path) in done.stderr
        assert "Traceback" not in done.stderr


def test_cli_refuses_a_profile_without_an_fc_side_stop_unless_accepted(tmp_path):
    parm = tmp_path / "boat.parm"
    parm.write_text("OUT_PROFILE 0\n")
    done = subprocess.run(
        [sys.executable, "-m", "companion", "--params", str(parm)],
        check=False,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 2
    assert "OUT_NOSTOP_OK" in done.stderr
