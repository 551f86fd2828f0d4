"""Report computation: known answers on a small synthetic track in the small test world."""

from __future__ import annotations

import functools
import math
from pathlib import Path

from mavlink_sim.runner.events import EventKind, RunEvent, parse_statustext
from mavlink_sim.runner.report import REPORT_KEYS, ExitReason, RunFacts, build_report
from mavlink_sim.runner.track import parse_track
from mavlink_sim.world import clearance_m, load_world

from .synth import track_text

WORLD = Path(__file__).parent / "data" / "small" / "world.toml"
TARGETS = ((1, 15.0, 0.0), (2, 15.0, 12.0), (3, 0.0, 12.0))


def _facts(events: list[RunEvent], stop: str = ExitReason.RESTORE_REACHED) -> RunFacts:
    return RunFacts(
        scenario="small",
        stop_reason=stop,
        detail="",
        targets=TARGETS,
        events=tuple(events),
        mission_start_s=2.0,
        wall_time_s=2.0,
        sim_elapsed_s=100.0,
        extras={"seed": 7},
    )


def _square_track():
    # (0,0) -> (15,0) -> (15,12) -> (0,12): 15 + 12 + 15 = 42 m; nearest approach to the rock (r=2 at 10,25):
    # from (15,12): hypot(5, 13) - 2 = 11.928; to the shore (east 40, north 40, -30): from (0,12) west edge 30 m...
    points = [(0.0, 0.0, 0.0), (2.0, 0.0, 0.0), (17.0, 15.0, 0.0), (29.0, 15.0, 12.0), (44.0, 0.0, 12.0)]
    return parse_track(track_text(points), "square.csv")


def _events() -> list[RunEvent]:
    return [
        parse_statustext("Target 1/3 reached (seq 1)", 17.0),
        RunEvent(EventKind.ITEM_REACHED, "", 1, 17.0),
        parse_statustext("Target 2/3 reached (seq 2)", 29.0),
        parse_statustext("Target 3/3 reached (seq 3)", 44.0),
        parse_statustext("All targets done, restoring", 44.0),
        parse_statustext("Restore reached", 80.0),
    ]


def test_completed_run_known_answers() -> None:
    world = load_world(WORLD)
    report = build_report(_facts(_events()), _square_track(), functools.partial(clearance_m, world))
    assert list(report)[: len(REPORT_KEYS)] == list(REPORT_KEYS)
    assert report["completed"] is True
    assert report["exit_reason"] == "restore_reached"
    assert report["targets_total"] == 3
    assert report["targets_reached"] == 3
    assert report["targets_skipped"] == 0
    assert report["visit_order"] == [1, 2, 3]
    assert report["collisions"] == 0
    assert report["path_length_m"] == 42.0
    assert report["mission_time_s"] == 42.0  # 44 - 2
    assert report["restore_reached"] is True
    assert report["realtime_factor"] == 50.0
    # The nearest true shape over the track's vertices: the rock from (15, 12) -> hypot(5, 13) - 2.
    assert report["min_clearance_m"] == round(math.hypot(5.0, 13.0) - 2.0, 3)
    assert report["target_min_distance_m"] == {"1": 0.0, "2": 0.0, "3": 0.0}
    assert report["seed"] == 7


def test_skip_and_contact_fail_the_run() -> None:
    world = load_world(WORLD)
    events = [*_events()[:3], parse_statustext("Target seq 3 skipped: stalled"), parse_statustext("Restore reached")]
    report = build_report(_facts(events), _square_track(), functools.partial(clearance_m, world))
    assert report["completed"] is False
    assert report["exit_reason"] == "targets_missed"
    assert report["targets_skipped"] == 1
    assert report["skipped_seqs"] == [3]
    assert report["visit_order"] == [1, 2]

    points = [(0.0, 0.0, 0.0), (1.0, 5.0, 22.0), (2.0, 9.0, 24.0), (3.0, 9.0, 24.0)]
    track = parse_track(track_text(points, contact_from=2), "hit.csv")
    report = build_report(_facts([], ExitReason.CONTACT), track, functools.partial(clearance_m, world))
    assert report["completed"] is False
    assert report["exit_reason"] == "contact"
    assert report["collisions"] == 1
    assert report["contacts"] == ["rock"]
    clearance = report["min_clearance_m"]
    assert isinstance(clearance, float)
    assert clearance < 0.0  # (9, 24) is inside the rock
    assert report["mission_time_s"] is None
