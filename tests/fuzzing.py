"""Fuzzed MAVLink frames, and the endpoints they are fired at: shared by the CI fuzz test and the long benchmark.

A frame is a real MAVLink frame of a random message id (every message the dialect has), its fields drawn from
NaN, inf, huge, negative, zero and random values, addressed to the autopilot (1/1), the companion (1/191),
another system or everyone; v1 and v2, some signed with a key nobody holds, some cut off, some garbage.

The endpoints (:data:`ENDPOINTS`) are the three ways into the paired stack of
:class:`tests.companion.pairing.Pair`: the companion's FC link, its ground-station link, and the
simulator's own receive path (its parser and its autopilot), each through that side's own framer.

:func:`fire` sends one frame in and reports whether anything raised; a frame that did is a crash for the
corpus (``tests/data/fuzz_corpus/``, replayed by ``tests/companion/test_fuzz_corpus.py``).
"""

from __future__ import annotations

import math
import random
import traceback
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion.core import FC
from tests.companion.pairing import GCS, Pair

CORPUS = Path(__file__).resolve().parent / "data" / "fuzz_corpus"
#: companion-fc: as if from the flight controller; companion-gcs: as if from a ground station;
#: sim: straight into the simulator's parser and autopilot (a station on the simulator's own port).
ENDPOINTS = ("companion-fc", "companion-gcs", "sim")

_FLOATS = (math.nan, math.inf, -math.inf, 3.0e38, -3.0e38, 0.0, -0.0, 1e-45, 1.0, -1.0)
_INT_RANGES = {
    "int8_t": (-128, 127),
    "uint8_t": (0, 255),
    "int16_t": (-32768, 32767),
    "uint16_t": (0, 65535),
    "int32_t": (-(2**31), 2**31 - 1),
    "uint32_t": (0, 2**32 - 1),
    "int64_t": (-(2**63), 2**63 - 1),
    "uint64_t": (0, 2**64 - 1),
    "uint8_t_mavlink_version": (0, 255),
}
_CLASSES = sorted(mavlink.mavlink_map.values(), key=lambda cls: cls.id)


def _value(rng: random.Random, kind: str) -> Any:
    if kind in ("float", "double"):
        return rng.choice(_FLOATS) if rng.random() < 0.7 else rng.uniform(-1e6, 1e6)
    if kind == "char":
        return bytes(rng.randrange(256) for _ in range(rng.randrange(0, 20)))
    low, high = _INT_RANGES[kind]
    return rng.choice((low, high, 0, 1, rng.randint(low, high)))


def _message(rng: random.Random, cls: Any) -> Any:
    values: list[Any] = []
    for name, kind, length in zip(cls.fieldnames, cls.fieldtypes, cls.array_lengths, strict=True):
        if name == "target_system":
            values.append(rng.choice((1, 1, 1, 0, 7)))
        elif name == "target_component":
            values.append(rng.choice((1, 191, 191, 0, 5)))
        elif length and kind != "char":
            values.append([_value(rng, kind) for _ in range(length)])
        else:
            values.append(_value(rng, kind))
    return cls(*values)


def stations() -> tuple[Any, Any, Any]:
    """The fuzzer's senders: a ground station, a flight controller (1/1), a signing stranger.

    The ground station is 254/190 and the stranger 253/190, not QGroundControl's 255: the companion sends
    its own RC overrides as 255/190 (``OUT_RC_SYSID``, the FC's SYSID_MYGCS), and what the FC receives from
    the companion must stay told apart from what the fuzzer sent through it (:func:`own_commands`).
    """
    stranger = mavlink.MAVLink(None, srcSystem=253, srcComponent=190)
    stranger.signing.secret_key = bytes(range(32))  # a key nobody on the boat holds
    stranger.signing.link_id = 7
    stranger.signing.timestamp = 1
    stranger.signing.sign_outgoing = True
    return (
        mavlink.MAVLink(None, srcSystem=254, srcComponent=190),
        mavlink.MAVLink(None, srcSystem=1, srcComponent=1),
        stranger,
    )


def own_commands(received: list[Any]) -> list[Any]:
    """The actuator commands the companion itself sent the FC: its COMMAND_LONGs (1/191), its RC overrides (255/190)."""
    return [
        m
        for m in received
        if (m.get_type() == "COMMAND_LONG" and (m.get_srcSystem(), m.get_srcComponent()) == (1, 191))
        or (m.get_type() == "RC_CHANNELS_OVERRIDE" and (m.get_srcSystem(), m.get_srcComponent()) == (255, 190))
    ]


def insane(command: Any) -> bool:
    """Whether one of :func:`own_commands` carries a value no thruster should get (NaN, inf, PWM out of 1000-2000)."""
    if command.get_type() == "COMMAND_LONG":
        return not all(math.isfinite(v) for v in command.to_dict().values() if isinstance(v, float))
    channels = [getattr(command, f"chan{n}_raw") for n in range(1, 9)]
    return not all(c in (0, 65535) or 1000 <= c <= 2000 for c in channels)


def frame(rng: random.Random, mav: Any) -> bytes | None:
    """One fuzzed frame packed by ``mav`` (None when pymavlink itself cannot pack the values drawn)."""
    cls = rng.choice(_CLASSES)
    try:
        data = bytes(_message(rng, cls).pack(mav, force_mavlink1=rng.random() < 0.1))
    except Exception:  # a value pymavlink itself cannot pack (e.g. a char array too long): draw again
        return None
    roll = rng.random()
    if roll < 0.05:
        return data[: rng.randrange(1, len(data))]  # cut off
    if roll < 0.08:
        return bytes(rng.randrange(256) for _ in range(rng.randrange(1, 40)))  # garbage
    return data


def fire(pair: Pair, endpoint: str, data: bytes) -> str | None:
    """Send ``data`` (one datagram) into ``endpoint`` of ``pair``; the traceback if anything raised."""
    try:
        if endpoint == "sim":
            for message in pair.sim_parser.feed(data):
                pair._from_fc(pair.autopilot.receive(message, pair.fc_time))
        else:
            link = FC if endpoint == "companion-fc" else GCS
            for framed in pair.decoder.feed(data):
                pair._deliver(pair.core.receive(link, framed, pair.t))
    except Exception:
        return traceback.format_exc()
    return None


def corpus() -> list[tuple[str, Path]]:
    """Every kept crash frame: (endpoint, file); the endpoint is the file name's prefix."""
    out: list[tuple[str, Path]] = []
    for path in sorted(CORPUS.glob("*.bin")):
        endpoint = next((e for e in ENDPOINTS if path.name.startswith(e + "-")), None)
        if endpoint is None:
            raise ValueError(f"{path}: the name must start with one of {ENDPOINTS} and '-'")
        out.append((endpoint, path))
    return out
