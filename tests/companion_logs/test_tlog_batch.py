"""TlogWriter.write_batch: the same file as one write per frame with the same stamp."""

from __future__ import annotations

import pytest

from companion.tlog import TlogWriter

pytestmark = [pytest.mark.timeout(30)]

FRAMES = [b"\xfd\x01\x00\x00\x00\x01\x01\x00\x00\x00\x07\xaa\xbb", b"\xfe\x00\x01\x01\x01\x00\x11\x22"]


def test_write_batch_equals_single_writes(tmp_path):
    with TlogWriter(tmp_path / "a.tlog") as single:
        for frame in FRAMES:
            single.write(frame, unix_time_us=1_700_000_000_000_000)
    with TlogWriter(tmp_path / "b.tlog") as batch:
        batch.write_batch(FRAMES, unix_time_us=1_700_000_000_000_000)
    data = (tmp_path / "a.tlog").read_bytes()
    assert data == (tmp_path / "b.tlog").read_bytes()
    assert data.startswith((1_700_000_000_000_000).to_bytes(8, "big") + FRAMES[0])


def test_write_batch_checks_frames_and_counts_after_close(tmp_path):
    writer = TlogWriter(tmp_path / "c.tlog")
    with pytest.raises(ValueError, match="empty"):
        writer.write_batch([FRAMES[0], b""])
    with pytest.raises(TypeError, match="bytes"):
        writer.write_batch(["text"])  # type: ignore[list-item]
    writer.close()
    writer.write_batch(FRAMES)
    assert writer.records_dropped == 2


def test_write_batch_of_nothing_writes_nothing(tmp_path):
    with TlogWriter(tmp_path / "d.tlog") as writer:
        writer.write_batch([])
        writer.write_batch([FRAMES[1]], unix_time_us=5)
    assert (tmp_path / "d.tlog").read_bytes() == (5).to_bytes(8, "big") + FRAMES[1]
