"""nsb-sim command line: bad input exits 2 naming the file/key, help, serial endpoint over a pty."""

from __future__ import annotations

import os
import subprocess
import sys
import time
import tty

import pytest

from mavlink_sim.app import main
from mavlink_sim.codec import Packer, Parser, mavlink
from mavlink_sim.transport import EndpointError, parse_endpoint


def test_bad_world_exits_2_naming_file_and_key(tmp_path, capsys):
    world = tmp_path / "w.toml"
    world.write_text("[origin]\nlat = 95.0\nlon = 0.0\n")
    assert main(["--world", str(world), "--duration", "0.1"]) == 2
    err = capsys.readouterr().err
    assert str(world) in err
    assert "origin" in err


def test_bad_param_and_plan_and_endpoint_exit_2(tmp_path, capsys):
    assert main(["--param", "SERVO1_FUNCTION=33", "--duration", "0.1"]) == 2
    assert "SERVO1_FUNCTION" in capsys.readouterr().err
    assert main(["--param", "NOPE=1", "--duration", "0.1"]) == 2
    assert "NOPE" in capsys.readouterr().err
    bad_plan = tmp_path / "x.plan"
    bad_plan.write_text("{}")
    assert main(["--plan", str(bad_plan), "--duration", "0.1"]) == 2
    assert "x.plan: version: expected 1" in capsys.readouterr().err
    assert main(["--listen", "udpin:localhost", "--duration", "0.1"]) == 2
    assert "udpin:localhost" in capsys.readouterr().err


def test_endpoint_strings():
    assert str(parse_endpoint("udpin:127.0.0.1:14560")) == "udpin:127.0.0.1:14560"
    assert parse_endpoint("udp:0.0.0.0:1").kind == "udpin"
    assert parse_endpoint("tcp:127.0.0.1:5760").kind == "tcp"
    spec = parse_endpoint("/dev/ttyUSB0:57600")
    assert (spec.kind, spec.device, spec.baud) == ("serial", "/dev/ttyUSB0", 57600)
    assert parse_endpoint("serial:/dev/ttyACM0,115200").baud == 115200
    for bad in ("udpout:127.0.0.1:0", "udpin:h:99999", "/dev/ttyUSB0:1234", "bogus"):
        with pytest.raises(EndpointError):
            parse_endpoint(bad)


def test_help_lists_every_option():
    out = subprocess.run(
        [sys.executable, "-m", "mavlink_sim", "--help"], capture_output=True, text=True, check=True
    ).stdout
    for option in (
        "--world",
        "--plan",
        "--speedup",
        "--lockstep",
        "--track",
        "--listen",
        "--autopilot",
        "--seed",
        "--param",
    ):
        assert option in out


@pytest.mark.integration
@pytest.mark.timeout(30)
def test_serial_endpoint_over_a_pty(nsb_sim_factory):
    master, slave = os.openpty()
    tty.setraw(master)
    try:
        sim = nsb_sim_factory(listen=(f"{os.ttyname(slave)}:57600",))
        assert sim.endpoint.endswith(":57600")
        os.write(master, Packer(255, 190).pack(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)))
        parser = Parser()
        deadline = time.monotonic() + 10
        types: set[str] = set()
        os.set_blocking(master, False)
        while time.monotonic() < deadline and "HEARTBEAT" not in types:
            try:
                data = os.read(master, 4096)
            except BlockingIOError:
                time.sleep(0.05)
                continue
            types |= {m.get_type() for m in parser.feed(data)}
        assert "HEARTBEAT" in types
    finally:
        os.close(master)
        os.close(slave)
