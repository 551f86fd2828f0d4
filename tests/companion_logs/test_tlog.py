"""TlogWriter output read back by pymavlink's own tlog reader and by ``mavlogdump.py``."""

from __future__ import annotations

import json
import logging
import os
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest

os.environ["MAVLINK20"] = "1"

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion.tlog import TlogWriter

pytestmark = pytest.mark.timeout(30)

T0_US = 1_760_000_000_123_456  # an arbitrary instant in 2025, to the microsecond


def _frames() -> list[tuple[str, bytes, int]]:
    """(type, frame bytes, unix time us) for a small mixed stream from two components."""
    fc = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    companion = mavlink.MAVLink(None, srcSystem=1, srcComponent=191)
    messages = [
        (fc, mavlink.MAVLink_heartbeat_message(10, 3, 129, 10, 4, 3)),
        (fc, mavlink.MAVLink_attitude_message(1000, 0.01, -0.02, 1.5, 0.0, 0.0, 0.1)),
        (companion, mavlink.MAVLink_statustext_message(6, b"Target 5/22 reached (seq 7)")),
        (companion, mavlink.MAVLink_named_value_float_message(1100, b"U_NSB", 1.25)),
        (fc, mavlink.MAVLink_global_position_int_message(1200, 340_000_000, -1_180_000_000, 0, 0, 10, 20, 0, 9000)),
    ]
    out = []
    for i, (mav, msg) in enumerate(messages * 20):
        out.append((msg.get_type(), bytes(msg.pack(mav)), T0_US + 100_000 * i + i))
    return out


def _read_back(path: Path) -> list[tuple[str, float, int, int]]:
    conn = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    got = []
    try:
        while (msg := conn.recv_match()) is not None:
            if msg.get_type() != "BAD_DATA":
                got.append((msg.get_type(), msg._timestamp, msg.get_srcSystem(), msg.get_srcComponent()))
    finally:
        conn.close()
    return got


def test_pymavlink_reads_every_frame_with_its_time(tmp_path: Path) -> None:
    path = tmp_path / "run.tlog"
    frames = _frames()
    with TlogWriter(path, buffer_bytes=256) as tlog:  # small buffer: several real writes
        for _, frame, t_us in frames:
            tlog.write(frame, t_us)
    assert tlog.records_written == len(frames)
    got = _read_back(path)
    assert [g[0] for g in got] == [f[0] for f in frames]
    for (_, t_s, _, _), (_, _, t_us) in zip(got, frames, strict=True):
        assert t_s == pytest.approx(t_us * 1e-6, abs=2e-6)
    assert {(g[2], g[3]) for g in got} == {(1, 1), (1, 191)}


def test_file_layout_is_big_endian_stamp_then_frame(tmp_path: Path) -> None:
    path = tmp_path / "one.tlog"
    _, frame, _ = _frames()[0]
    with TlogWriter(path) as tlog:
        tlog.write(frame, 0x0102030405060708)
    data = path.read_bytes()
    assert data[:8] == bytes([1, 2, 3, 4, 5, 6, 7, 8])
    assert data[8:] == frame
    assert data[8] == 0xFD  # MAVLink 2 start byte


def test_default_stamp_is_now(tmp_path: Path) -> None:
    path = tmp_path / "now.tlog"
    before_us = time.time_ns() // 1000
    with TlogWriter(path) as tlog:
        tlog.write(_frames()[0][1])
    after_us = time.time_ns() // 1000
    (stamp,) = struct.unpack(">Q", path.read_bytes()[:8])
    assert before_us <= stamp <= after_us


@pytest.mark.timeout(60)
def test_mavlogdump_reads_it(tmp_path: Path) -> None:
    tool = Path(sys.executable).parent / "mavlogdump.py"
    if not tool.exists():
        pytest.skip(f"{tool} not installed")
    path = tmp_path / "dump.tlog"
    frames = _frames()
    with TlogWriter(path) as tlog:
        for _, frame, t_us in frames:
            tlog.write(frame, t_us)
    result = subprocess.run(
        [sys.executable, str(tool), "--format", "json", str(path)],
        capture_output=True,
        text=True,
        check=True,
        timeout=50,
        env={**os.environ, "MAVLINK20": "1"},
    )
    records = [json.loads(line) for line in result.stdout.splitlines() if line.startswith("{")]
    assert [r["meta"]["type"] for r in records] == [f[0] for f in frames]
    for record, (_, _, t_us) in zip(records, frames, strict=True):
        assert record["meta"]["timestamp"] == pytest.approx(t_us * 1e-6, abs=2e-6)
    statustexts = [r["data"]["text"] for r in records if r["meta"]["type"] == "STATUSTEXT"]
    assert statustexts[0] == "Target 5/22 reached (seq 7)"


def test_buffered_until_flush_then_on_disk(tmp_path: Path) -> None:
    path = tmp_path / "buf.tlog"
    _, frame, t_us = _frames()[0]
    tlog = TlogWriter(path, flush_interval_s=3600.0)
    try:
        tlog.write(frame, t_us)
        assert path.stat().st_size == 0
        assert tlog.records_written == 0
        tlog.flush()
        assert path.stat().st_size == 8 + len(frame)
        assert tlog.records_written == 1
    finally:
        tlog.close()


def test_append_keeps_existing_records(tmp_path: Path) -> None:
    path = tmp_path / "app.tlog"
    frames = _frames()[:4]
    with TlogWriter(path) as tlog:
        for _, frame, t_us in frames[:2]:
            tlog.write(frame, t_us)
    with TlogWriter(path, append=True) as tlog:
        for _, frame, t_us in frames[2:]:
            tlog.write(frame, t_us)
    assert [g[0] for g in _read_back(path)] == [f[0] for f in frames]


def test_disk_full_never_raises_and_reports_once(caplog: pytest.LogCaptureFixture) -> None:
    if not Path("/dev/full").exists():
        pytest.skip("/dev/full is Linux only")
    _, frame, t_us = _frames()[0]
    caplog.set_level(logging.WARNING, logger="companion.tlog")
    tlog = TlogWriter("/dev/full", buffer_bytes=1)  # every write goes to the device and fails (ENOSPC)
    for i in range(5):
        tlog.write(frame, t_us + i)
    tlog.flush()
    tlog.close()
    assert tlog.records_written == 0
    assert tlog.records_dropped == 5
    assert tlog.write_errors == 5
    warnings = [r for r in caplog.records if r.name == "companion.tlog"]
    assert len(warnings) == 2  # the first failure, then the totals at close
    assert "/dev/full" in warnings[0].getMessage()
    assert "No space left" in warnings[0].getMessage()
    assert "5 dropped" in warnings[1].getMessage()


def test_write_after_close_is_counted_not_raised(tmp_path: Path) -> None:
    tlog = TlogWriter(tmp_path / "c.tlog")
    tlog.close()
    tlog.close()  # idempotent
    tlog.write(_frames()[0][1], T0_US)
    assert tlog.records_dropped == 1


def test_bad_arguments_are_named(tmp_path: Path) -> None:
    with pytest.raises(OSError, match="no-such-dir"):
        TlogWriter(tmp_path / "no-such-dir" / "x.tlog")
    with pytest.raises(ValueError, match="buffer_bytes"):
        TlogWriter(tmp_path / "x.tlog", buffer_bytes=0)
    with TlogWriter(tmp_path / "y.tlog") as tlog:
        with pytest.raises(ValueError, match="empty"):
            tlog.write(b"")
        with pytest.raises(ValueError, match="unix_time_us"):
            tlog.write(b"\xfd", -1)
        with pytest.raises(TypeError, match="frame must be bytes"):
            tlog.write("text")  # type: ignore[arg-type]
        with pytest.raises(TypeError, match="unix_time_us"):
            tlog.write(b"\xfd", 1.5)  # type: ignore[arg-type]
