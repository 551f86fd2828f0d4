"""The companion's frame splitter (``codec.Decoder``) against pymavlink's own parser (issue 11).

The differential tests feed seeded random traffic (``tests/framer_streams.py``: MAVLink 1, 2 and
signed frames of random messages packed by pymavlink, random payloads with the right CRC, unknown
ids, truncated and corrupted frames, unknown incompat flags, garbage, frames split across datagrams)
to the decoder as datagrams and, re-split at random points, as a stream, and require the same frames,
in the same order (bytes, message id, header and target ids), as pymavlink's
``MAVLink.parse_buffer`` with ``robust_parsing=True`` -- where the decoder differs from pymavlink on
purpose, under the decoder's rule. Those differences, each asserted below against what pymavlink
itself returns (:func:`test_each_deliberate_difference_from_pymavlink`):

1. Resynchronisation. pymavlink skips the whole length a rejected frame claims (a corrupt length
   byte swallows up to 280 bytes of good frames); the decoder skips only its start byte.
2. Datagrams. pymavlink keeps an incomplete frame waiting for the next datagram (``FD C8 00`` held
   back five position reports, then came out as a 212-byte "unknown message"); in datagram mode the
   decoder rejects a frame that does not end inside its datagram, and carries nothing over.
3. Unknown message ids. pymavlink returns them whatever follows; the decoder only when a start byte
   follows or the datagram ends there (a stream waits for the next byte to decide).
4. Incompat flags other than SIGNED: rejected by both (no difference; pymavlink says "invalid
   incompat_flags"), then resynchronised as in 1.

Clean traffic (whole frames only) must come out exactly as plain pymavlink returns it. The suite runs
a slice (``SEEDS`` x ``FRAMES``); ``scripts/framer_diff.py --frames 1000000`` runs the full count.
"""

from __future__ import annotations

from typing import Any

import pytest

from companion import codec, link
from tests import framer_streams as fs

pytestmark = [pytest.mark.timeout(300)]

SEEDS = (1101, 1102, 1103, 1104)
FRAMES = 12_500  # per seed: 50 000 generated frames in all, in both modes


class CompanionFramer(fs.Framer):
    """``codec.Decoder`` for the comparison in ``tests/framer_streams.py``."""

    def new(self, datagrams: bool) -> codec.Decoder:
        return codec.Decoder(datagrams=datagrams)

    def key(self, item: Any) -> tuple[Any, ...]:
        frame: codec.Frame = item
        return (
            frame.raw,
            frame.msg_id,
            frame.src_system,
            frame.src_component,
            frame.target_system,
            frame.target_component,
        )

    def ref_key(self, frame: fs.RefFrame) -> tuple[Any, ...]:
        return frame[1:7]


def test_datagram_fragment_holds_back_no_position_report_issue_11():
    """Regression, issue 11: a datagram of only ``FD C8 00``, then five of one GLOBAL_POSITION_INT each."""
    decoder = codec.Decoder(datagrams=True)
    assert decoder.feed(b"\xfd\xc8\x00") == []
    assert decoder.bad_frames == 1
    assert decoder.dropped_bytes == 3
    for seq in range(1, 6):
        report = fs.position(seq)
        (frame,) = decoder.feed(report)  # each one as its own datagram is fed
        assert frame.raw == report
        assert isinstance(frame.message, codec.GlobalPosition)
        assert frame.message.time_s == pytest.approx(seq)
    assert decoder.buffered_bytes == 0
    assert decoder.bad_frames == 1


def test_a_stream_waits_for_the_rest_of_a_frame_and_resynchronises():
    """The same bytes as a stream: the fragment may be the start of a frame, so only 212 bytes tell."""
    decoder = codec.Decoder()
    assert not decoder.datagrams
    assert decoder.feed(b"\xfd\xc8\x00") == []
    got = []
    for seq in range(1, 7):
        got += decoder.feed(fs.position(seq))
    assert [f.raw for f in got] == [fs.position(seq) for seq in range(1, 7)]
    assert decoder.bad_frames == 1
    assert decoder.dropped_bytes == 3


@pytest.mark.parametrize(
    ("endpoint", "datagrams"),
    [
        ("udpin:127.0.0.1:0", True),
        ("udpout:127.0.0.1:14550", True),
        ("tcp:127.0.0.1:5760", False),
        ("tcpin:127.0.0.1:0", False),
        ("/dev/ttyUSB0:57600", False),
    ],
)
def test_a_link_says_whether_it_carries_datagrams(endpoint: str, datagrams: bool):
    endpoint_link = link.open_link(endpoint, "fc")  # not opened: nothing is bound or connected
    assert endpoint_link.datagrams is datagrams
    assert codec.Decoder(datagrams=endpoint_link.datagrams).datagrams is datagrams
    with pytest.raises(AttributeError):
        endpoint_link.datagrams = not datagrams  # type: ignore[misc]


@pytest.mark.parametrize("scenario", fs.scenarios(), ids=lambda s: s.name)
def test_each_deliberate_difference_from_pymavlink(scenario: fs.Scenario):
    assert fs.pymavlink_per_read(scenario.reads) == scenario.pymavlink
    decoder = codec.Decoder(datagrams=scenario.datagrams)
    assert tuple(tuple(f.raw for f in decoder.feed(data)) for data in scenario.reads) == scenario.framers


def test_frames_report_their_incompat_flags():
    decoder = codec.Decoder(datagrams=True)
    signed, plain = decoder.feed(fs.signed_heartbeat() + fs.heartbeat())
    assert (signed.incompat_flags, signed.is_signed) == (1, True)
    assert (plain.incompat_flags, plain.is_signed) == (0, False)
    assert signed.message == plain.message == codec.Heartbeat(11, 3, 129, 10, 4)


def test_clean_traffic_comes_out_exactly_as_pymavlink_returns_it():
    data = fs.case(1100, 5000, fs.CLEAN)
    assert not any(o.mismatches for o in fs.compare(CompanionFramer(), data))
    whole = [raw for inside in data.traffic.whole for _, raw in inside]
    datagram_plain = fs.plain_pymavlink(data.traffic.datagrams, reset_between=True)
    stream_plain = fs.plain_pymavlink(data.reads, reset_between=False)
    assert [bytes(m.get_msgbuf()) for *_, m in datagram_plain] == whole
    assert [bytes(m.get_msgbuf()) for *_, m in stream_plain] == whole
    assert [f[1] for f in data.stream] == whole


@pytest.mark.slow
@pytest.mark.parametrize("seed", SEEDS)
def test_same_frames_as_pymavlink_in_random_traffic(seed: int):
    data = fs.case(seed, FRAMES)
    assert all(n > 0 for n in data.traffic.counts.values()), data.traffic.counts  # every kind of piece
    outcomes = fs.compare(CompanionFramer(), data)
    assert [o.mismatches for o in outcomes] == [[], []]
    assert all(o.frames_out > FRAMES / 2 for o in outcomes)


@pytest.mark.slow
def test_the_rule_finds_more_whole_frames_than_plain_pymavlink():
    """Ground truth, the point of differences 1-3 (a property of the rule, so of both framers)."""
    found = fs.recovered(fs.case(SEEDS[0], FRAMES))
    for mode in ("datagrams", "stream"):
        ours, whole = found[f"framers, {mode}"]
        theirs, _ = found[f"pymavlink, {mode}"]
        assert ours > 0.98 * whole, found
        assert theirs < 0.9 * whole, found
