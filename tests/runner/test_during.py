"""What the runner does while the mission flies (``run._During``), read against the files it follows."""

from __future__ import annotations

import functools
from pathlib import Path

from mavlink_sim.runner import run
from mavlink_sim.runner.report import min_clearance, min_hull_clearance
from mavlink_sim.runner.scenario import load_scenario
from mavlink_sim.runner.tlog_read import TlogReader
from mavlink_sim.runner.track import TrackTail, load_track
from mavlink_sim.world import clearance_m

from .synth import track_text

DATA = Path(__file__).parent / "data" / "small"


def test_clearance_of_the_rows_written_during_the_mission_is_known_before_the_report(tmp_path: Path) -> None:
    """Each tick asks the report's clearance cache for the track's new rows; the report then finds them all.

    The rows reach the file in pieces (one cut mid-line); the cache answers as a fresh clearance would.
    """
    scenario = load_scenario(DATA / "world.toml", DATA / "mission.plan")
    config = run.RunConfig(
        DATA / "world.toml", DATA / "mission.plan", tmp_path, tmp_path / "r.json", tmp_path / "track.csv",
        tmp_path / "c.tlog", None,
    )  # fmt: skip
    clearance = functools.cache(functools.partial(clearance_m, scenario.world))
    during = run._During(TlogReader(config.tlog_path), run._Figures(config, scenario), clearance)
    points = [(0.1 * i, -20.0 + 0.37 * i, 5.0 - 0.11 * i) for i in range(300)]
    text = track_text(points)
    tail = TrackTail(config.track_path)
    with config.track_path.open("w", encoding="utf-8") as out:
        for cut in (0, 1000, 7777, 15000, len(text)):
            out.write(text[out.tell() : cut])
            out.flush()
            tail.poll()
            during.tick(tail)
            assert clearance.cache_info().currsize == len(tail.north_m)
    assert len(tail.north_m) == len(points)
    track = load_track(config.track_path)
    fresh = functools.partial(clearance_m, scenario.world)
    hits = clearance.cache_info().hits
    assert min_clearance(track, clearance) == min_clearance(track, fresh)
    assert clearance.cache_info().hits == hits + len(points)  # every row of the report known already
    judge = run.judge_inputs(scenario)
    assert judge.hull_gap is not None
    assert min_hull_clearance(track, judge.hull_gap, clearance, judge.reach_m) == min_hull_clearance(
        track, judge.hull_gap, fresh, judge.reach_m
    )
