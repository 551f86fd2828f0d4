"""The simulator's frame splitter (``mavlink_sim.codec.Parser``) against pymavlink's own parser (issue 11).

The same seeded random traffic as the companion's framer test (``tests/framer_streams.py``; other
seeds), as datagrams and as a stream re-split at random points, must give the same messages in the
same order as pymavlink's ``MAVLink.parse_buffer`` with ``robust_parsing=True``: the same bytes,
type, message id, header and target ids (the messages themselves are built by pymavlink's public
``decode``). Where the parser differs from pymavlink on purpose it follows the framers' rule, and each
difference is asserted against pymavlink's own answer in
:func:`test_each_deliberate_difference_from_pymavlink`:

1. Resynchronisation: after a rejected frame the parser skips its start byte only, not the length it
   claims (pymavlink's way loses up to 280 bytes of good frames behind a corrupt length byte).
2. Datagrams: a frame that does not end inside its datagram is rejected and nothing is carried into
   the next datagram (pymavlink would wait for it across datagrams).
3. Unknown message ids are believed only when a start byte follows or the datagram ends there; a
   stream waits for the next byte (pymavlink believes them always).
4. Incompat flags other than SIGNED are rejected, as pymavlink rejects them.

The suite runs a slice (``SEEDS`` x ``FRAMES``); ``scripts/framer_diff.py --frames 1000000`` runs the
full count for both framers.
"""

from __future__ import annotations

from typing import Any

import pytest

from mavlink_sim.codec import Parser
from tests import framer_streams as fs

pytestmark = [pytest.mark.timeout(300)]

SEEDS = (2101, 2102, 2103, 2104)
FRAMES = 12_500  # per seed: 50 000 generated frames in all, in both modes


class SimFramer(fs.Framer):
    """``mavlink_sim.codec.Parser`` for the comparison in ``tests/framer_streams.py``."""

    def new(self, datagrams: bool) -> Parser:
        return Parser(datagrams=datagrams)

    def key(self, item: Any) -> tuple[Any, ...]:
        return fs.pymavlink_key(item)

    def ref_key(self, frame: fs.RefFrame) -> tuple[Any, ...]:
        return frame[1:]


def test_datagram_fragment_holds_back_nothing_issue_11():
    parser = Parser(datagrams=True)
    assert parser.feed(b"\xfd\xc8\x00") == []
    assert (parser.bad_frames, parser.dropped_bytes) == (1, 3)
    for seq in range(1, 6):
        (message,) = parser.feed(fs.position(seq))
        assert message.get_type() == "GLOBAL_POSITION_INT"
        assert message.time_boot_ms == 1000 * seq
    assert parser.buffered_bytes == 0


@pytest.mark.parametrize("scenario", fs.scenarios(), ids=lambda s: s.name)
def test_each_deliberate_difference_from_pymavlink(scenario: fs.Scenario):
    assert fs.pymavlink_per_read(scenario.reads) == scenario.pymavlink
    parser = Parser(datagrams=scenario.datagrams)
    got = tuple(tuple(bytes(m.get_msgbuf()) for m in parser.feed(data)) for data in scenario.reads)
    assert got == scenario.framers


def test_signed_frames_keep_their_flags():
    (message,) = Parser(datagrams=True).feed(fs.signed_heartbeat())
    assert message.get_header().incompat_flags == 1
    assert len(message.get_msgbuf()) == 34


def test_clean_traffic_comes_out_exactly_as_pymavlink_returns_it():
    data = fs.case(2100, 5000, fs.CLEAN)
    assert not any(o.mismatches for o in fs.compare(SimFramer(), data))
    whole = [raw for inside in data.traffic.whole for _, raw in inside]
    assert [f[1] for f in data.stream] == whole
    assert [f[1] for frames in data.per_datagram for f in frames] == whole


@pytest.mark.slow
@pytest.mark.parametrize("seed", SEEDS)
def test_same_messages_as_pymavlink_in_random_traffic(seed: int):
    data = fs.case(seed, FRAMES)
    assert all(n > 0 for n in data.traffic.counts.values()), data.traffic.counts
    outcomes = fs.compare(SimFramer(), data)
    assert [o.mismatches for o in outcomes] == [[], []]
    assert all(o.frames_out > FRAMES / 2 for o in outcomes)
