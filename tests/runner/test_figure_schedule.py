"""Which figures nsb-run draws after the mission when the first 300 s were drawn during it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mavlink_sim.runner import run
from mavlink_sim.runner.figures import FigureJob
from mavlink_sim.runner.plots import FIGURES
from mavlink_sim.runner.scenario import load_scenario
from mavlink_sim.runner.track import Track

DATA = Path(__file__).parent / "data" / "small"


class _Worker:
    def __init__(self) -> None:
        self.jobs: list[FigureJob] = []

    def submit(self, job: FigureJob) -> None:
        self.jobs.append(job)


def _track(contact: str = "") -> Track:
    t = np.arange(0.0, 400.0, 0.1)
    columns = {"t_s": t, "north_m": np.zeros_like(t), "east_m": np.zeros_like(t)}
    return Track(columns=columns, contact=tuple(contact if i == 10 else "" for i in range(len(t))))


def _figures(tmp_path: Path, early_t0: float | None) -> tuple[run._Figures, _Worker]:
    scenario = load_scenario(DATA / "world.toml", DATA / "mission.plan")
    config = run.RunConfig(
        DATA / "world.toml", DATA / "mission.plan", tmp_path, tmp_path / "r.json", tmp_path / "t.csv",
        tmp_path / "c.tlog", tmp_path / "plots",
    )  # fmt: skip
    figures = run._Figures(config, scenario)
    worker = _Worker()
    figures._worker = worker  # type: ignore[assignment]
    figures._early_t0 = early_t0
    return figures, worker


@pytest.mark.parametrize(
    ("early_t0", "contact", "deepest", "expected"),
    [
        (None, "", None, set(FIGURES)),  # nothing drawn during the mission
        (0.0, "", None, {n for n in FIGURES if n.endswith("_full")}),
        (0.0, "rock", None, {n for n in FIGURES if n.endswith("_full")} | {"path_300s"}),  # the map marks it
        (0.0, "", (1.0, 2.0, "0.50 m into circle 1"), {n for n in FIGURES if n.endswith("_full")} | {"path_300s"}),
        (5.0, "", None, set(FIGURES)),  # drawn from another mission start: all again
    ],
)
def test_after_the_mission_only_what_is_missing_or_changed(
    tmp_path: Path,
    early_t0: float | None,
    contact: str,
    deepest: tuple[float, float, str] | None,
    expected: set[str],
) -> None:
    figures, worker = _figures(tmp_path, early_t0)
    figures.draw_rest(_track(contact), None, 0.0, deepest)
    assert [set(job.names) for job in worker.jobs] == [expected]
