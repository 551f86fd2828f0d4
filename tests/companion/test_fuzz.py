"""Fuzzing the companion's core while it drives: every message of the dialect, with extreme field values.

Bounded for CI (10^4 frames, about 10 s); the long run per endpoint is ``scripts/bench_fuzz.py``.
The frames (:mod:`tests.fuzzing`) are real MAVLink frames of every message id the dialect has, their
fields drawn from NaN, inf, huge, negative, zero and random values, addressed to the autopilot (1/1), the
companion (1/191), another system or everyone, v1, v2 and signed by a stranger, mixed with random bytes
and cut-off frames, fired at the companion's two sides and at the simulator's own port. The boat flies the
small scenario meanwhile. Nothing may escape the core, nothing may reach its supervisor (a fault there is a
missing check at the boundary), no NaN may reach an actuator frame, and afterwards (the FC restarted with
the operator's plan: what the fuzzer sent it was acted on, as a real FC would) the mission completes.
"""

from __future__ import annotations

import os
import random

import pytest

from tests import fuzzing
from tests.companion.pairing import AUTO, Pair

FRAMES = int(os.environ.get("FUZZ_FRAMES", "10000"))


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_fuzzed_frames_from_both_sides_never_stop_or_misdrive_the_core():
    rng = random.Random(2009)
    pair = Pair()
    pair.start(AUTO)
    pair.run(3.0)
    stations = fuzzing.stations()
    sent = 0
    crashes: list[str] = []
    while sent < FRAMES:
        endpoint = rng.choice(fuzzing.ENDPOINTS)
        # what the FC side carries comes from the FC; the others from a station, sometimes signing
        mav = stations[1] if endpoint == "companion-fc" else stations[2 if rng.random() < 0.1 else 0]
        data = fuzzing.frame(rng, mav)
        if data is None:
            continue
        sent += 1
        crash = fuzzing.fire(pair, endpoint, data)
        if crash is not None:
            crashes.append(f"{endpoint} {data.hex()}\n{crash}")
        if sent % 200 == 0:
            pair.run(0.3)  # the boat goes on between bursts
    assert crashes == [], crashes[:3]
    assert pair.core.faults == {}, pair.core.faults
    commands = fuzzing.own_commands(pair.fc_received)  # nothing but sane values in what the companion commanded
    assert len(commands) > 20  # the fuzzer stops the boat often (modes, disarm); it drove in between
    assert not any(fuzzing.insane(c) for c in commands)
    # What reached the flight controller through the router was acted on, as a real FC would (disarm, mode
    # changes, new plans): an attacker on the link, which signing keeps out. The companion must come out
    # of it whole: the FC restarts with the operator's plan, and the mission is flown to its end.
    pair.reboot_fc()
    pair.run(3.0)
    pair.start(AUTO)
    assert pair.run(600.0, until=lambda: "Restore reached" in pair.texts() or pair.boat.contact is not None)
    assert pair.boat.contact is None
    assert pair.core.faults == {}
