"""Fuzzing the companion's core while it drives: every message of the dialect, with extreme field values.

Bounded for CI (10^4 frames, about 10 s); ``FUZZ_FRAMES=1000000 .venv/bin/python -m pytest
tests/companion/test_fuzz.py`` is the long run. Each frame is a real
MAVLink 2 frame of a random message id (every message the dialect has), its fields drawn from NaN, inf,
huge, negative, zero and random values, addressed to the autopilot (1/1), the companion (1/191), another
system or everyone, sent from either side, mixed with random bytes and cut-off frames. The boat flies the
small scenario meanwhile. Nothing may escape the core, nothing may reach its supervisor (a fault there is a
missing check at the boundary), no NaN may reach an actuator frame, and afterwards (the FC restarted with
the operator's plan: what the fuzzer sent it was acted on, as a real FC would) the mission completes.
"""

from __future__ import annotations

import math
import os
import random
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion.core import FC
from tests.companion.pairing import AUTO, GCS, Pair

FRAMES = int(os.environ.get("FUZZ_FRAMES", "10000"))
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


def _frame(rng: random.Random, mav: mavlink.MAVLink) -> bytes | None:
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


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_fuzzed_frames_from_both_sides_never_stop_or_misdrive_the_core():
    rng = random.Random(2009)
    pair = Pair()
    pair.start(AUTO)
    pair.run(3.0)
    stations = (
        mavlink.MAVLink(None, srcSystem=255, srcComponent=190),
        mavlink.MAVLink(None, srcSystem=1, srcComponent=1),
    )
    sent = 0
    while sent < FRAMES:
        side = rng.random() < 0.5
        data = _frame(rng, stations[side])
        if data is None:
            continue
        sent += 1
        for frame in pair.decoder.feed(data):
            pair._deliver(pair.core.receive(FC if side else GCS, frame, pair.t))
        if sent % 200 == 0:
            pair.run(0.3)  # the boat goes on between bursts
    assert pair.core.faults == {}, pair.core.faults
    for message in pair.fc_received:  # nothing but finite values in the actuator commands the FC got
        if message.get_type() in ("COMMAND_LONG", "RC_CHANNELS_OVERRIDE") and message.get_srcComponent() == 191:
            assert all(math.isfinite(v) for v in message.to_dict().values() if isinstance(v, float))
    # What reached the flight controller through the router was acted on, as a real FC would (disarm, mode
    # changes, new plans): an attacker on the link, which signing keeps out. The companion must come out
    # of it whole: the FC restarts with the operator's plan, and the mission is flown to its end.
    pair.reboot_fc()
    pair.run(3.0)
    pair.start(AUTO)
    assert pair.run(600.0, until=lambda: "Restore reached" in pair.texts() or pair.boat.contact is not None)
    assert pair.boat.contact is None
    assert pair.core.faults == {}
