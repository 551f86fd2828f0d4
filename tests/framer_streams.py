"""Random MAVLink traffic and pymavlink's parser as the reference, for the framer differential tests.

Both framers (the companion's :class:`companion.codec.Decoder`, the simulator's
:class:`mavlink_sim.codec.Parser`) are checked against what is generated here by
``tests/companion/test_framer.py``, ``tests/sim/test_framer.py`` and ``scripts/framer_diff.py``.

Traffic
    :func:`traffic` makes a seeded, reproducible run of datagrams from *pieces*: whole frames packed
    by pymavlink's ``ardupilotmega`` dialect from messages of random types and field values
    (MAVLink 2, MAVLink 2 signed with a random key, MAVLink 1 for ids below 256), frames of known ids
    with random payload bytes and the right CRC, frames of ids the dialect does not know (MAVLink 1
    and 2), and the broken kinds: truncated frames, frames with 1-3 bytes changed (a CRC failure, a
    changed length or id, a changed start byte...), frames with an incompat flag other than SIGNED
    (right CRC), garbage (start bytes frequent), and frames split across two datagrams. The same
    bytes, re-split at random points, are the stream.

Reference
    :func:`reference` is pymavlink's own parser (``MAVLink.parse_buffer``, ``robust_parsing=True``)
    under the framing rule both framers implement on purpose where pymavlink differs (see
    :data:`DELIBERATE_DIFFERENCES`): the frames, their bytes, types and header fields are pymavlink's;
    only where parsing resumes after a rejected frame, what happens at a datagram's end and when an
    unknown id is believed are the framers' rule. :func:`plain_pymavlink` is pymavlink with none of
    that, for the assertions that state the differences.
"""

from __future__ import annotations

import random
import struct
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

__all__ = [
    "CLEAN",
    "DELIBERATE_DIFFERENCES",
    "DIRTY",
    "Case",
    "Framer",
    "Mix",
    "Outcome",
    "RefFrame",
    "Traffic",
    "case",
    "compare",
    "header_ids",
    "plain_pymavlink",
    "pymavlink_key",
    "recovered",
    "reference",
    "split_stream",
    "traffic",
]

DELIBERATE_DIFFERENCES = """
Where both framers differ from pymavlink's parser on purpose:

1. Resynchronisation. When pymavlink rejects a frame (bad CRC, unknown incompat flag) it skips the
   whole length the frame's header claims, so a corrupt length byte swallows up to 280 bytes of
   good frames behind it. The framers skip only the rejected frame's start byte and go on at the
   next start byte (which may lie inside it).
2. Datagrams. pymavlink knows no datagrams: fed one datagram at a time it keeps an incomplete frame
   waiting for the next one, so a stray ``FD C8 00`` holds back everything until 212 bytes have
   come. In datagram mode a frame that does not end inside its datagram is rejected like any bad
   frame (and parsing resumes inside it); nothing is carried into the next datagram.
3. Unknown message ids. pymavlink returns a frame of an id its dialect does not know whatever
   follows it (there is no CRC_EXTRA to check it with), so in garbage almost every 0xFD becomes an
   "unknown message". The framers believe such a frame only if a start byte follows it, or the
   datagram ends with it; a stream waits for the next byte to decide.
4. Incompat flags other than SIGNED: pymavlink rejects the frame ("invalid incompat_flags"), and so
   do the framers; rejected frames then resume as in 1.
"""

START_BYTES = (0xFD, 0xFE)
_UNKNOWN_V1_IDS = tuple(sorted(set(range(256)) - set(mavlink.mavlink_map)))
_V1_CLASSES = tuple(cls for msg_id, cls in sorted(mavlink.mavlink_map.items()) if msg_id < 256)
_ALL_CLASSES = tuple(cls for _, cls in sorted(mavlink.mavlink_map.items()))
_INT_RANGES = {
    "uint8_t": (0, 0xFF),
    "int8_t": (-0x80, 0x7F),
    "uint16_t": (0, 0xFFFF),
    "int16_t": (-0x8000, 0x7FFF),
    "uint32_t": (0, 0xFFFFFFFF),
    "int32_t": (-0x80000000, 0x7FFFFFFF),
    "uint64_t": (0, 0xFFFFFFFFFFFFFFFF),
    "int64_t": (-0x8000000000000000, 0x7FFFFFFFFFFFFFFF),
}


def _parser() -> Any:
    mav = mavlink.MAVLink(None)
    mav.robust_parsing = True
    return mav


# --- generation -------------------------------------------------------------------------------------
def _random_value(rng: random.Random, type_name: str, length: int) -> object:
    if type_name == "char":
        return rng.randbytes(rng.randint(0, length))
    if type_name in ("float", "double"):
        roll = rng.random()
        if roll < 0.02:
            return rng.choice((float("nan"), float("inf"), -float("inf")))
        return rng.uniform(-1e6, 1e6) if roll < 0.5 else rng.uniform(-1.0, 1.0)
    low, high = _INT_RANGES[type_name]
    if rng.random() < 0.3:  # zeros often: MAVLink 2 trims a payload's trailing zeros
        return 0
    return rng.randint(low, high)


def _random_message(rng: random.Random, cls: Any) -> Any:
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
    args: list[object] = []
    for name, type_name in zip(cls.fieldnames, cls.fieldtypes, strict=True):
        count = lengths[name]
        if type_name != "char" and count:
            args.append([_random_value(rng, type_name, 0) for _ in range(count)])
        else:
            args.append(_random_value(rng, type_name, max(1, count)))
    return cls(*args)


def _x25(data: bytes, crc_extra: int) -> bytes:
    crc = mavlink.x25crc(bytearray(data))
    crc.accumulate(bytes((crc_extra,)))
    return struct.pack("<H", crc.crc)


def _reframe_v2(frame: bytes, flags: int) -> bytes:
    """An unsigned MAVLink 2 frame of a known id with other incompat flags (its CRC made right again)."""
    end = 10 + frame[1]
    msg_id = frame[7] | (frame[8] << 8) | (frame[9] << 16)
    body = frame[1:2] + bytes((flags,)) + frame[3:end]
    signature = bytes(13) if flags & 1 else b""
    return b"\xfd" + body + _x25(body, mavlink.mavlink_map[msg_id].crc_extra) + signature


@dataclass(frozen=True, slots=True)
class Mix:
    """Relative weights of the pieces (whole frames first, then the broken kinds) and the datagram shape."""

    v2: float = 40.0
    v2_signed: float = 10.0
    v1: float = 10.0
    random_payload: float = 8.0
    unknown_v2: float = 4.0
    unknown_v1: float = 2.0
    truncated: float = 0.0
    corrupted: float = 0.0
    bad_flags: float = 0.0
    garbage: float = 0.0
    split: float = 0.0  # chance that a datagram ends inside a frame, the rest starting the next one
    pieces_per_datagram: int = 8

    def kinds(self) -> tuple[tuple[str, ...], tuple[float, ...]]:
        """Piece names and their weights, for ``random.choices``."""
        names = (
            "v2",
            "v2_signed",
            "v1",
            "random_payload",
            "unknown_v2",
            "unknown_v1",
            "truncated",
            "corrupted",
            "bad_flags",
            "garbage",
        )
        return names, tuple(float(getattr(self, n)) for n in names)


#: Whole frames only, no datagram splits: pymavlink and the framers must agree byte for byte.
CLEAN = Mix()
#: Everything, broken pieces about a third of the frames.
DIRTY = Mix(truncated=8.0, corrupted=10.0, bad_flags=3.0, garbage=10.0, split=0.1)

WHOLE_KINDS = frozenset({"v2", "v2_signed", "v1", "random_payload", "unknown_v2", "unknown_v1"})


@dataclass
class Traffic:
    """One generated run: its datagrams and what was put in them."""

    datagrams: list[bytes]
    #: Per datagram: (offset, bytes) of every whole frame generated inside it.
    whole: list[list[tuple[int, bytes]]]
    #: How many pieces of each kind (``split`` counts frames cut by a datagram's end).
    counts: dict[str, int] = field(default_factory=dict)

    @property
    def frames(self) -> int:
        """Generated frames, whole or broken (garbage runs not counted)."""
        return sum(n for kind, n in self.counts.items() if kind not in ("garbage", "split"))

    @property
    def stream(self) -> bytes:
        """The datagrams one after another."""
        return b"".join(self.datagrams)


class _Pool:
    """Frames packed by pymavlink (random types and fields), reused at random by the generator."""

    def __init__(self, rng: random.Random, size: int) -> None:
        key = rng.randbytes(32)
        self.v2: list[bytes] = []
        self.v2_signed: list[bytes] = []
        self.v1: list[bytes] = []
        for k in range(size):
            mav = mavlink.MAVLink(None, srcSystem=rng.randint(0, 255), srcComponent=rng.randint(0, 255))
            mav.seq = rng.randint(0, 255)
            kind = k % 4
            if kind == 0:
                self.v1.append(bytes(_random_message(rng, rng.choice(_V1_CLASSES)).pack(mav, force_mavlink1=True)))
                continue
            if kind == 1:
                mav.signing.secret_key = key
                mav.signing.sign_outgoing = True
                mav.signing.link_id = rng.randint(0, 255)
                mav.signing.timestamp = rng.randint(0, 1 << 47)
            frame = bytes(_random_message(rng, rng.choice(_ALL_CLASSES)).pack(mav))
            (self.v2_signed if kind == 1 else self.v2).append(frame)


def _header_v2(rng: random.Random, length: int, msg_id: int) -> bytes:
    """Start byte, length, no flags, random seq/system/component, the id (little-endian, 3 bytes)."""
    return bytes((0xFD, length, 0, 0)) + rng.randbytes(3) + msg_id.to_bytes(3, "little")


def _unknown_v2(rng: random.Random) -> bytes:
    while (msg_id := rng.randint(0, 0xFFFFFF)) in mavlink.mavlink_map:
        pass
    payload = rng.randbytes(rng.randint(1, 255))
    frame = _header_v2(rng, len(payload), msg_id) + payload
    return frame + _x25(frame[1:], rng.randint(0, 255))


def _unknown_v1(rng: random.Random) -> bytes:
    payload = rng.randbytes(rng.randint(0, 255))
    header = bytes((0xFE, len(payload))) + rng.randbytes(3) + bytes((rng.choice(_UNKNOWN_V1_IDS),))
    frame = header + payload
    return frame + _x25(frame[1:], rng.randint(0, 255))


def _random_payload(rng: random.Random) -> bytes:
    cls = rng.choice(_ALL_CLASSES)
    payload = rng.randbytes(rng.randint(1, 255))
    frame = _header_v2(rng, len(payload), cls.id) + payload
    return frame + _x25(frame[1:], cls.crc_extra)


def _garbage(rng: random.Random) -> bytes:
    return bytes(
        rng.choice(START_BYTES) if rng.random() < 0.1 else rng.randint(0, 255) for _ in range(rng.randint(1, 40))
    )


def _corrupted(rng: random.Random, frame: bytes) -> bytes:
    out = bytearray(frame)
    for _ in range(rng.randint(1, 3)):
        at = rng.randrange(len(out))
        out[at] = (out[at] + rng.randint(1, 255)) & 0xFF
    return bytes(out)


def traffic(seed: int, frames: int, mix: Mix = DIRTY, pool_size: int = 2000) -> Traffic:
    """A reproducible run of about ``frames`` generated frames (whole and broken) in datagrams.

    Every run ends with a whole HEARTBEAT, so that nothing generated is left waiting at the end.
    """
    rng = random.Random(seed)
    pool = _Pool(rng, pool_size)
    names, weights = mix.kinds()
    makers: dict[str, Callable[[], bytes]] = {
        "v2": lambda: rng.choice(pool.v2),
        "v2_signed": lambda: rng.choice(pool.v2_signed),
        "v1": lambda: rng.choice(pool.v1),
        "random_payload": lambda: _random_payload(rng),
        "unknown_v2": lambda: _unknown_v2(rng),
        "unknown_v1": lambda: _unknown_v1(rng),
        "garbage": lambda: _garbage(rng),
    }
    counts = dict.fromkeys((*names, "split"), 0)
    datagrams: list[bytes] = []
    whole: list[list[tuple[int, bytes]]] = []
    current = bytearray()
    inside: list[tuple[int, bytes]] = []
    made = 0
    kinds: list[str] = []
    while made < frames:
        if not kinds:
            kinds = rng.choices(names, weights, k=1024)
        kind = kinds.pop()
        counts[kind] += 1
        made += kind != "garbage"
        if kind == "truncated":
            frame = rng.choice(pool.v2 if rng.random() < 0.7 else pool.v1)
            piece = frame[: rng.randint(1, len(frame) - 1)]
        elif kind == "corrupted":
            piece = _corrupted(rng, rng.choice(rng.choice((pool.v2, pool.v2, pool.v2_signed, pool.v1))))
        elif kind == "bad_flags":
            piece = _reframe_v2(rng.choice(pool.v2), rng.choice((2, 4, 8, 16, 32, 64, 128, 3, 0xFF, 0x81)))
        else:
            piece = makers[kind]()
        if kind in WHOLE_KINDS and mix.split and rng.random() < mix.split:
            counts["split"] += 1
            cut = rng.randint(1, len(piece) - 1)
            current += piece[:cut]
            datagrams.append(bytes(current))
            whole.append(inside)
            current, inside = bytearray(piece[cut:]), []
            continue
        if kind in WHOLE_KINDS:
            inside.append((len(current), piece))
        current += piece
        if len(inside) >= mix.pieces_per_datagram or rng.random() < 1.0 / mix.pieces_per_datagram:
            datagrams.append(bytes(current))
            whole.append(inside)
            current, inside = bytearray(), []
    heartbeat = bytes(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(mavlink.MAVLink(None, 255, 190)))
    inside.append((len(current), heartbeat))
    datagrams.append(bytes(current + heartbeat))
    whole.append(inside)
    return Traffic(datagrams, whole, counts)


def split_stream(rng: random.Random, data: bytes) -> list[bytes]:
    """``data`` cut at random points into reads of 1 to ~600 bytes (single bytes often)."""
    reads = []
    at = 0
    while at < len(data):
        size = 1 if rng.random() < 0.1 else rng.randint(1, 600)
        reads.append(data[at : at + size])
        at += size
    return reads


# --- the reference ----------------------------------------------------------------------------------
_WINDOW = 128  # bytes handed to pymavlink per call: what a restart may have to parse again


def reference(data: bytes, datagram: bool) -> list[tuple[int, Any]]:
    """pymavlink's messages in ``data`` (a datagram, or a whole stream) under the framers' rule.

    Returns (offset in ``data``, pymavlink message) of every frame pymavlink returns (good or of an
    unknown id), where parsing resumes one byte after the start of every frame pymavlink rejects,
    and a frame that is incomplete at the end of a datagram counts as rejected. An unknown id counts
    only if a start byte follows it or the datagram ends with it (a stream's last unknown frame
    waits, so it is not returned).
    """
    out: list[tuple[int, Any]] = []
    n = len(data)
    pos = 0
    while pos < n:
        mav = _parser()
        consumed = fed = pos
        restart = -1
        while restart < 0 and fed < n:
            chunk = data[fed : fed + _WINDOW]
            fed += len(chunk)
            for message in mav.parse_buffer(chunk) or ():
                size = len(message.get_msgbuf())
                if isinstance(message, mavlink.MAVLink_bad_data):
                    if message.reason == "Bad prefix":  # bytes before a start byte
                        consumed += size
                        continue
                    restart = consumed + 1
                    break
                if isinstance(message, mavlink.MAVLink_unknown):
                    after = consumed + size
                    if after == n and not datagram:
                        return out
                    if after < n and data[after] not in START_BYTES:
                        restart = consumed + 1
                        break
                out.append((consumed, message))
                consumed += size
        if restart < 0:
            if not (datagram and consumed < n):
                break
            restart = consumed + 1  # cut off by the end of the datagram
        pos = restart
    return out


def plain_pymavlink(reads: Sequence[bytes], reset_between: bool) -> list[tuple[int, int, Any]]:
    """pymavlink as it is: (read index, offset in the stream, message) of its good and unknown messages.

    ``reset_between``: a fresh parser for every read (datagrams with pymavlink's buffer reset).
    """
    out: list[tuple[int, int, Any]] = []
    mav = _parser()
    consumed = offset = 0
    for index, data in enumerate(reads):
        if reset_between:
            mav = _parser()
            consumed = offset
        for message in mav.parse_buffer(data) or ():
            if not isinstance(message, mavlink.MAVLink_bad_data):
                out.append((index, consumed, message))
            consumed += len(message.get_msgbuf())
        offset += len(data)
    return out


def header_ids(raw: bytes) -> tuple[int, int, int, int]:
    """(msg id, src system, src component, seq) read from a frame's header."""
    if raw[0] == 0xFD:
        return raw[7] | (raw[8] << 8) | (raw[9] << 16), raw[5], raw[6], raw[4]
    return raw[5], raw[3], raw[4], raw[2]


# --- the comparison ---------------------------------------------------------------------------------
#: A frame as pymavlink returns it: (offset, raw bytes, msg id, src system, src component, target system,
#: target component, pymavlink's type name). For an unknown id the ids come from the header (pymavlink's
#: MAVLink_unknown has none) and the targets are 0.
RefFrame = tuple[int, bytes, int, int, int, int, int, str]


def pymavlink_key(message: Any) -> tuple[bytes, int, int, int, int, int, str]:
    """What is compared of one pymavlink message: its bytes, ids, targets and type."""
    raw = bytes(message.get_msgbuf())
    if isinstance(message, mavlink.MAVLink_unknown):
        msg_id, system, component, _ = header_ids(raw)
        return raw, msg_id, system, component, 0, 0, message.get_type()
    return (
        raw,
        message.get_msgId(),
        message.get_srcSystem(),
        message.get_srcComponent(),
        getattr(message, "target_system", 0),
        getattr(message, "target_component", 0),
        message.get_type(),
    )


@dataclass(frozen=True)
class Case:
    """Generated traffic with pymavlink's answer for it, as datagrams and as a stream."""

    traffic: Traffic
    reads: list[bytes]  # the stream, re-split at random points
    per_datagram: list[list[RefFrame]]  # offsets within each datagram
    stream: list[RefFrame]  # offsets within the stream


def case(seed: int, frames: int, mix: Mix = DIRTY) -> Case:
    """The traffic of ``seed`` and the reference answers (reproducible)."""
    run = traffic(seed, frames, mix)
    per_datagram = [[(at, *pymavlink_key(m)) for at, m in reference(d, True)] for d in run.datagrams]
    stream = [(at, *pymavlink_key(m)) for at, m in reference(run.stream, False)]
    return Case(run, split_stream(random.Random(seed ^ 0x5EED), run.stream), per_datagram, stream)


@dataclass
class Outcome:
    """How one framer did on one :class:`Case`, in one mode."""

    mode: str
    frames_out: int
    mismatches: list[str]
    seconds: float


class Framer:
    """What the comparison needs of a framer: one per side (see the two ``test_framer.py``)."""

    def new(self, datagrams: bool) -> Any:
        """A fresh framer (``feed``, ``dropped_bytes``, ``buffered_bytes``)."""
        raise NotImplementedError

    def key(self, item: Any) -> tuple[Any, ...]:
        """What is compared of one frame it returned."""
        raise NotImplementedError

    def ref_key(self, frame: RefFrame) -> tuple[Any, ...]:
        """The same of pymavlink's frame."""
        raise NotImplementedError


def _first_mismatch(where: str, got: list[tuple[Any, ...]], want: list[tuple[Any, ...]]) -> str | None:
    if got == want:
        return None
    for k, (a, b) in enumerate(zip(got, want, strict=False)):
        if a != b:
            return f"{where}: frame {k} is {a!r}, pymavlink's {b!r}"
    return f"{where}: {len(got)} frames, pymavlink {len(want)}"


def compare(framer: Framer, data: Case) -> list[Outcome]:
    """Run ``framer`` over the case's datagrams (datagram mode) and reads (stream mode); list what differs.

    Besides the frames, every byte must be accounted for: in a returned frame, in ``dropped_bytes``,
    or (a stream) in ``buffered_bytes``.
    """
    outcomes = []
    total = len(data.traffic.stream)
    started = time.perf_counter()
    parser = framer.new(True)
    mismatches = []
    frames_out = returned_bytes = 0
    for index, (datagram, want) in enumerate(zip(data.traffic.datagrams, data.per_datagram, strict=True)):
        got = [framer.key(item) for item in parser.feed(datagram)]
        frames_out += len(got)
        returned_bytes += sum(len(k[0]) for k in got)
        problem = _first_mismatch(f"datagram {index}", got, [framer.ref_key(f) for f in want])
        if problem is not None:
            mismatches.append(problem)
    if returned_bytes + parser.dropped_bytes != total or parser.buffered_bytes:
        mismatches.append(f"datagrams: {returned_bytes} + {parser.dropped_bytes} dropped bytes != {total}")
    outcomes.append(Outcome("datagram", frames_out, mismatches, time.perf_counter() - started))

    started = time.perf_counter()
    parser = framer.new(False)
    got = [framer.key(item) for read in data.reads for item in parser.feed(read)]
    mismatches = []
    problem = _first_mismatch("stream", got, [framer.ref_key(f) for f in data.stream])
    if problem is not None:
        mismatches.append(problem)
    returned_bytes = sum(len(k[0]) for k in got)
    if returned_bytes + parser.dropped_bytes + parser.buffered_bytes != total:
        mismatches.append(f"stream: {returned_bytes} + {parser.dropped_bytes} + {parser.buffered_bytes} != {total}")
    outcomes.append(Outcome("stream", len(got), mismatches, time.perf_counter() - started))
    return outcomes


def recovered(data: Case) -> dict[str, tuple[int, int]]:
    """Whole generated frames found again (count, of how many), by the framers' rule and by plain pymavlink.

    In datagram mode a whole frame is one generated inside a datagram; in stream mode the frames split
    across datagrams count too, once whole again.
    """
    run = data.traffic
    starts = [0]
    for datagram in run.datagrams:
        starts.append(starts[-1] + len(datagram))
    whole = {(starts[k] + at, raw) for k, inside in enumerate(run.whole) for at, raw in inside}
    framers_dg = {(starts[k] + f[0], f[1]) for k, frames in enumerate(data.per_datagram) for f in frames}
    framers_st = {(f[0], f[1]) for f in data.stream}
    plain_dg = {(at, bytes(m.get_msgbuf())) for _, at, m in plain_pymavlink(run.datagrams, True)}
    plain_st = {(at, bytes(m.get_msgbuf())) for _, at, m in plain_pymavlink(data.reads, False)}
    n = len(whole)
    return {
        "framers, datagrams": (len(whole & framers_dg), n),
        "pymavlink, datagrams": (len(whole & plain_dg), n),
        "framers, stream": (len(whole & framers_st), n),
        "pymavlink, stream": (len(whole & plain_st), n),
    }


# --- hand-made cases, one per deliberate difference ---------------------------------------------------
@dataclass(frozen=True)
class Scenario:
    """Input read by read (datagrams or pieces of a stream) and, per read, the frames out.

    ``framers`` is what both framers must return, ``pymavlink`` what pymavlink's parser returns when
    fed the same reads (one parser throughout: how a stream parser, or the companion before issue
    11, treated datagrams).
    """

    name: str
    datagrams: bool
    reads: tuple[bytes, ...]
    framers: tuple[tuple[bytes, ...], ...]
    pymavlink: tuple[tuple[bytes, ...], ...]


def _pack(message: Any, seq: int = 0, **options: Any) -> bytes:
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    mav.seq = seq
    return bytes(message.pack(mav, **options))


def position(seq: int) -> bytes:
    """A GLOBAL_POSITION_INT frame from 1/1 (40 bytes)."""
    message = mavlink.MAVLink_global_position_int_message(
        1000 * seq, 340000000 + seq, -1180000000, 0, 0, 50, -20, 0, 9000
    )
    return _pack(message, seq)


def heartbeat(seq: int = 0) -> bytes:
    """A HEARTBEAT frame from 1/1 (21 bytes)."""
    return _pack(mavlink.MAVLink_heartbeat_message(11, 3, 129, 10, 4, 3), seq)


def signed_heartbeat() -> bytes:
    """A HEARTBEAT frame from 1/1 signed by pymavlink (34 bytes: flag 0x01 and a 13-byte signature)."""
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    mav.signing.secret_key = bytes(range(32))
    mav.signing.sign_outgoing = True
    mav.signing.link_id = 7
    mav.signing.timestamp = 1
    return bytes(mavlink.MAVLink_heartbeat_message(11, 3, 129, 10, 4, 3).pack(mav))


def unknown_frame(msg_id: int = 0x123456, payload: bytes = b"\x01\x02\x03") -> bytes:
    """A MAVLink 2 frame of an id the dialect does not know."""
    frame = bytes((0xFD, len(payload), 0, 0, 7, 1, 1)) + msg_id.to_bytes(3, "little") + payload
    return frame + _x25(frame[1:], 0)


def scenarios() -> list[Scenario]:
    """One case per deliberate difference (and the signed/MAVLink 1 baseline where none is expected)."""
    positions = [position(k) for k in range(1, 7)]
    corrupt = bytearray(position(0))
    corrupt[1] = 200  # the length byte: pymavlink now skips 212 bytes, the framers one
    signed_frame = signed_heartbeat()
    v1 = _pack(mavlink.MAVLink_heartbeat_message(11, 3, 129, 10, 4, 3), 4, force_mavlink1=True)
    unknown, beat = unknown_frame(), heartbeat(5)
    bad_flags = _reframe_v2(heartbeat(6), 0x02)
    cut = position(7)[:20]
    none: tuple[bytes, ...] = ()
    return [
        Scenario(  # issue 11: the 3-byte fragment held back five position reports
            "fragment datagram (issue 11)",
            True,
            (b"\xfd\xc8\x00", *positions),
            (none, *((p,) for p in positions)),
            # 3 + 5 x 40 bytes < 212: pymavlink waits for the "frame" until the sixth report, and then
            # returns its 212 bytes as a message of an unknown id (0x010101, read from the first
            # report's header), the five reports swallowed whole.
            ((none,) * 6 + ((b"".join((b"\xfd\xc8\x00", *positions))[:212],),)),
        ),
        Scenario(
            "corrupt length byte (stream)",
            False,
            (bytes(corrupt) + b"".join(positions),),
            (tuple(positions),),
            # pymavlink skips 212 bytes, then waits on a 0xFD inside the fifth report's payload: none.
            (none,),
        ),
        Scenario(
            "truncated frame inside a datagram",
            True,
            (cut + beat, beat),
            ((beat,), (beat,)),
            # pymavlink takes the heartbeat as the rest of the cut frame (a bad CRC) and loses it; it
            # finds the second one after the leftover byte.
            (none, (beat,)),
        ),
        Scenario(
            "unknown id followed by garbage",
            True,
            (unknown + b"xx" + beat,),
            ((beat,),),
            ((unknown, beat),),
        ),
        Scenario("unknown id followed by a frame", True, (unknown + beat,), ((unknown, beat),), ((unknown, beat),)),
        Scenario("unknown id ending a datagram", True, (beat + unknown,), ((beat, unknown),), ((beat, unknown),)),
        Scenario(
            "unknown id ending a read of a stream",
            False,
            (beat + unknown, beat),
            ((beat,), (unknown, beat)),  # the next byte decides
            ((beat, unknown), (beat,)),
        ),
        Scenario(
            "incompat flag other than SIGNED",
            True,
            (bad_flags + beat, bad_flags),
            ((beat,), none),
            ((beat,), none),  # pymavlink rejects these too ("invalid incompat_flags")
        ),
        Scenario(
            "signed, MAVLink 1 and 2 in one datagram",
            True,
            (signed_frame + v1 + beat,),
            ((signed_frame, v1, beat),),
            ((signed_frame, v1, beat),),
        ),
    ]


def pymavlink_per_read(reads: Sequence[bytes]) -> tuple[tuple[bytes, ...], ...]:
    """The frames (good and unknown) pymavlink's parser returns for each read, one parser throughout."""
    mav = _parser()
    out = []
    for data in reads:
        got = [m for m in mav.parse_buffer(data) or () if not isinstance(m, mavlink.MAVLink_bad_data)]
        out.append(tuple(bytes(m.get_msgbuf()) for m in got))
    return tuple(out)
