"""The runner's plan reader and truth-track reader: known answers and clear errors."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mavlink_sim.runner.plan import PlanError, load_plan, parse_plan
from mavlink_sim.runner.scenario import default_plan
from mavlink_sim.runner.track import Track, TrackError, TrackTail, load_track, parse_track, trim_track_file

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


def _poll_in_pieces(path: Path, text: bytes, step: int) -> TrackTail:
    tail = TrackTail(path)
    path.write_bytes(b"")
    for start in range(0, len(text), step):
        with path.open("ab") as out:
            out.write(text[start : start + step])
        tail.poll()
    return tail


def _same(a: Track | None, b: Track) -> None:
    assert a is not None
    assert a.contact == b.contact
    assert list(a.columns) == list(b.columns)
    for name, values in b.columns.items():
        np.testing.assert_array_equal(a[name], values)


@pytest.mark.parametrize("crlf", [False, True])
@pytest.mark.parametrize("end_s", [None, -1.0, 0.0, 12.3, 12.3004, 29.9, 1e9])
def test_track_tail_rows_are_the_trimmed_file_as_load_track_reads_it(
    tmp_path: Path, crlf: bool, end_s: float | None
) -> None:
    """TrackTail.track(end_s) is load_track after trim_track_file(end_s): the runner's track without reading it again.

    Polled in pieces that cut lines anywhere; blank lines and an unfinished last line as load_track
    and the trim take them; a contact from row 200 on.
    """
    points = [(0.1 * i, 0.5 * i, -0.25 * i) for i in range(300)]
    text = track_text(points, contact_from=200)
    lines = text.split("\n")
    text = "\n".join([*lines[:50], "", *lines[50:-1]]) + "\n" + "29.99,34.0"  # a blank line, an unfinished one
    if crlf:
        text = text.replace("\n", "\r\n")
    data = text.encode()
    for step in (1_000_003, 4096, 777):
        path = tmp_path / f"t{step}.csv"
        tail = _poll_in_pieces(path, data, step)
        mine = tail.track(end_s)
        if end_s is not None:
            trim_track_file(path, end_s)
        _same(mine, load_track(path))


@pytest.mark.parametrize(
    "bad",
    [
        "not,the,header\n",  # the first line is not the header
        "HEADER\n1.0,x,0,0,0,0,0,0,0,0,0,0,0,0,\n",  # a field that is no number
        "HEADER\n1.0,0,0\n",  # too few fields
        "HEADER\nHEADER\n",  # the header again
        "HEADER\n1.0,0,0,0,0,0,0,0,0,0,0,0,0,0,\xff\n",  # not UTF-8 (load_track refuses the file)
        "HEADER\n1.0,0,0,0,0,0,0,0,0,0,0,0,0,0,\n2.0,\xff",  # nor in the unfinished last line
    ],
)
def test_track_tail_rows_refused_where_load_track_refuses(tmp_path: Path, bad: str) -> None:
    """Where load_track raises, TrackTail.track gives None (the runner then reads the file for its error)."""
    path = tmp_path / "bad.csv"
    data = bad.replace("HEADER", HEADER).encode("latin-1")
    tail = _poll_in_pieces(path, data, 5)
    assert tail.track() is None
    with pytest.raises(TrackError):
        load_track(path)
