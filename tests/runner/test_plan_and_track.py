"""The runner's plan reader and truth-track reader: known answers and clear errors."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from mavlink_sim.runner.plan import PlanError, load_plan, parse_plan
from mavlink_sim.runner.scenario import default_plan
from mavlink_sim.runner.track import TrackError, TrackTail, parse_track

from .synth import HEADER, track_text

DATA = Path(__file__).parent / "data"


def test_echo_park_plan_has_22_targets_after_home() -> None:
    plan = load_plan(default_plan())
    assert len(plan.targets) == 22
    assert [t.seq for t in plan.targets] == list(range(1, 23))  # ArduPilot: home is seq 0
    assert plan.mission_count == 23
    assert len(plan.circles) == 3
    assert all(not c.inclusion for c in plan.circles)
    assert [p.inclusion for p in plan.polygons] == [True, False]
    assert len(plan.rally) == 1
    assert plan.targets[0].acceptance_radius_m == 1.5


def _small() -> Any:
    return json.loads((DATA / "small" / "mission.plan").read_text())


@pytest.mark.parametrize(
    ("edit", "expected"),
    [
        (lambda d: d.pop("geoFence"), "geoFence: missing"),
        (lambda d: d.pop("rallyPoints"), "rallyPoints: missing"),
        (lambda d: d.update(version=2), "version: expected 1"),
        (lambda d: d["mission"].update(version=1), "mission.version: expected 2"),
        (lambda d: d["mission"]["items"][1].pop("frame"), "mission.items[1].frame: missing"),
        (lambda d: d["mission"]["items"][0]["params"].pop(), "mission.items[0].params: expected 7 values"),
        (
            lambda d: d["mission"]["items"][2]["params"].__setitem__(4, 91.0),
            "mission.items[2].params[4]: latitude 91.0",
        ),
        (lambda d: d["geoFence"]["circles"][0]["circle"].update(radius=-1), "circle.radius: -1.0 must be > 0"),
    ],
)
def test_bad_plan_names_file_key_and_reason(edit, expected: str) -> None:
    doc = _small()
    edit(doc)
    with pytest.raises(PlanError, match=r"^my\.plan: ") as info:
        parse_plan(json.dumps(doc), "my.plan")
    assert expected in str(info.value)


def test_plan_not_json_or_missing() -> None:
    with pytest.raises(PlanError, match=r"^x\.plan: json: "):
        parse_plan("{nope", "x.plan")
    with pytest.raises(PlanError, match="not found"):
        load_plan(DATA / "does-not-exist.plan")


def test_track_columns_and_truncated_last_line() -> None:
    text = track_text([(0.0, 0.0, 0.0), (0.1, 1.0, 0.5), (0.2, 2.0, 1.0)], contact_from=2)
    track = parse_track(text + "0.3,34.0", "t.csv")  # a killed writer leaves half a line
    assert len(track) == 3
    assert track["north_m"].tolist() == [0.0, 1.0, 2.0]
    assert track.contact == ("", "", "rock")


def test_track_bad_header_and_bad_row() -> None:
    with pytest.raises(TrackError, match=r"^t\.csv: line 1: header"):
        parse_track("t,lat\n", "t.csv")
    with pytest.raises(TrackError, match=r"^t\.csv: line 2: 3 fields"):
        parse_track(HEADER + "\n1,2,3\n", "t.csv")


def test_track_tail_follows_appends_across_partial_lines(tmp_path: Path) -> None:
    path = tmp_path / "track.csv"
    tail = TrackTail(path)
    tail.poll()  # not there yet
    assert (tail.time_s, tail.contact) == (None, None)
    text = track_text([(0.0, 0.0, 0.0), (0.1, 1.0, 0.0), (0.2, 2.0, 0.0)], contact_from=2)
    cut = len(text) - 10
    path.write_text(text[:cut])
    tail.poll()
    assert (tail.time_s, tail.contact) == (0.1, None)
    with path.open("a") as handle:
        handle.write(text[cut:])
    tail.poll()
    assert (tail.time_s, tail.contact) == (0.2, "rock")
