"""Every frame that ever crashed or misled part of the stack, fired again into a driving boat.

The corpus is ``tests/data/fuzz_corpus/`` (its README says what each frame broke and where it was fixed);
``scripts/bench_fuzz.py`` adds to it. Each frame goes into its endpoint (the companion's FC side, its
ground-station side, or the simulator's own port) while the boat flies the small scenario: nothing may
raise out of either side, nothing may reach the core's supervisor, and what the companion then commands
stays finite.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from tests import fuzzing
from tests.companion.pairing import AUTO, Pair

CASES = fuzzing.corpus()


def test_the_corpus_is_there_and_named_for_its_endpoints():
    assert len(CASES) >= 10
    readme = (fuzzing.CORPUS / "README.md").read_text()
    assert all(path.name in readme for _, path in CASES), "every corpus frame is described in its README"


@pytest.mark.parametrize(("endpoint", "path"), CASES, ids=[path.stem for _, path in CASES])
def test_a_corpus_frame_neither_stops_nor_misdrives_the_boat(endpoint: str, path: Path):
    pair = Pair()
    pair.start(AUTO)
    pair.run(5.0)
    mark = len(pair.fc_received)
    assert fuzzing.fire(pair, endpoint, path.read_bytes()) is None
    pair.run(3.0)
    assert pair.core.faults == {}
    commands = fuzzing.own_commands(pair.fc_received[mark:])
    assert commands, "the companion still commands the outputs"
    assert not any(fuzzing.insane(c) for c in commands)
