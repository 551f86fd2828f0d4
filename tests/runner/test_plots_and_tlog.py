"""The tlog reader, the figures and nsb-plot on a synthetic flight log written with pymavlink."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from mavlink_sim.runner import plot_cli
from mavlink_sim.runner.events import EventKind
from mavlink_sim.runner.figures import FigureJob, FigureWorker, draw_here
from mavlink_sim.runner.plots import FIGURES, MapLayers, PathData
from mavlink_sim.runner.tlog_read import TlogError, TlogReader, read_tlog

from .synth import write_flight

DATA = Path(__file__).parent / "data" / "small"
PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def flight(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("tlog") / "flight.tlog"
    write_flight(path, duration_s=400.0, start_s=10.0)
    return path


def test_tlog_reader_known_answers(flight: Path) -> None:
    log = read_tlog(flight)
    assert set(log.named) == {"U_NSB", "U", "CHI_NSB", "CHI", "E_CHI"}
    assert log.named["U"].value[0] == pytest.approx(0.95)
    assert log.named["U"].t_s[0] == pytest.approx(10.0)
    assert len(log.lat_deg) == 4001  # 0..400 s at 10 Hz
    assert log.mission_start_s == pytest.approx(10.0)
    assert log.home == pytest.approx((34.0727, -118.2606))
    assert [seq for seq, _, _ in log.targets] == [1, 2]  # home (seq 0) is not a target
    assert len(log.fence_circles) == 1
    assert log.fence_circles[0][2:] == (4.0, False)
    kinds = [(e.kind, e.seq) for e in log.events]
    assert kinds == [(EventKind.REACHED, 1), (EventKind.ITEM_REACHED, 1)]
    assert log.events[0].sim_time_s == pytest.approx(50.0)  # stamped with the latest FC time


def test_tlog_reader_survives_garbage_and_truncation(flight: Path, tmp_path: Path) -> None:
    data = flight.read_bytes()
    damaged = tmp_path / "damaged.tlog"
    damaged.write_bytes(b"\x00garbage\xfd\x05" + data[:-7])
    log = read_tlog(damaged)
    assert len(log.lat_deg) >= 4000
    junk = tmp_path / "junk.tlog"
    junk.write_bytes(b"not a tlog at all" * 10)
    with pytest.raises(TlogError, match=r"junk\.tlog: no MAVLink messages"):
        read_tlog(junk)


def test_nsb_plot_writes_non_empty_pngs(flight: Path, tmp_path: Path) -> None:
    out = tmp_path / "plots"
    status = plot_cli.main([str(flight), "--world", str(DATA / "world.toml"), "--out", str(out)])
    assert status == 0
    names = sorted(p.name for p in out.glob("*.png"))
    expected = [
        f"{kind}_{span}.png" for kind in ("heading", "heading_error", "path", "speed") for span in ("300s", "full")
    ]
    assert names == sorted(expected)
    for png in out.glob("*.png"):
        data = png.read_bytes()
        assert data.startswith(PNG)
        assert len(data) > 5000


def test_nsb_plot_without_world_or_plan_uses_the_log(flight: Path, tmp_path: Path) -> None:
    out = tmp_path / "plots"
    assert plot_cli.main([str(flight), "--plan", str(DATA / "mission.plan"), "--out", str(out)]) == 0
    assert (out / "path_full.png").stat().st_size > 5000


def test_nsb_plot_bad_input_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    missing = tmp_path / "nope.tlog"
    assert plot_cli.main([str(missing)]) == 2
    assert f"{missing}: not found" in capsys.readouterr().err


def _job(flight: Path, out: Path, names: tuple[str, ...]) -> FigureJob:
    log = read_tlog(flight)
    t = log.position_t_s
    path = PathData(t, np.linspace(0.0, 30.0, len(t)), np.linspace(0.0, 10.0, len(t)), "logged position")
    return FigureJob(out, MapLayers(targets=((1, 10.0, 5.0),)), path, log.named, 10.0, "synthetic", names)


def test_figure_process_draws_what_the_runner_would(flight: Path, tmp_path: Path) -> None:
    """The worker (two processes per job) writes the same files, in FIGURES order, as drawing in-process."""
    worker = FigureWorker()
    worker.submit(_job(flight, tmp_path / "worker", tuple(n for n in FIGURES if not n.startswith("path_"))))
    worker.submit(_job(flight, tmp_path / "worker", ("path_300s", "path_full")))
    written = worker.results()
    assert [p.stem for p in written] == list(FIGURES)
    here = draw_here(_job(flight, tmp_path / "here", FIGURES))
    assert [p.name for p in here] == [p.name for p in written]
    for mine, theirs in zip(here, written, strict=True):
        assert theirs.read_bytes().startswith(PNG)
        assert abs(len(theirs.read_bytes()) - len(mine.read_bytes())) < 0.02 * len(mine.read_bytes())


def test_figure_process_gone_the_runner_draws(flight: Path, tmp_path: Path) -> None:
    worker = FigureWorker()
    process = worker._process
    assert process is not None
    process.kill()
    process.wait()
    worker.submit(_job(flight, tmp_path, ("speed_full",)))
    assert [p.name for p in worker.results()] == ["speed_full.png"]


def test_tlog_reader_polled_as_the_file_grows_reads_the_same(flight: Path, tmp_path: Path) -> None:
    """The runner reads the companion's tlog during the mission: any cut into polls gives the same log."""
    data = flight.read_bytes()
    whole = read_tlog(flight)
    growing = tmp_path / "growing.tlog"
    reader = TlogReader(growing)
    reader.poll()  # not there yet: nothing
    with growing.open("wb") as out:
        for start in range(0, len(data), 997):
            out.write(data[start : start + 997])
            out.flush()
            reader.poll()
    log = reader.result()
    assert list(log.named) == list(whole.named)
    for name, series in whole.named.items():
        np.testing.assert_array_equal(log.named[name].value, series.value)
        np.testing.assert_array_equal(log.named[name].t_s, series.t_s)
    np.testing.assert_array_equal(log.lat_deg, whole.lat_deg)
    assert log.events == whole.events
    assert (log.mission_start_s, log.home, log.targets, log.frames) == (
        whole.mission_start_s,
        whole.home,
        whole.targets,
        whole.frames,
    )


def test_figure_process_background_job_then_the_rest(flight: Path, tmp_path: Path) -> None:
    """A background job (the first 300 s, during the mission) and then the rest: every figure, once.

    The rest comes at once here, so the background drawing has most likely not finished: it is ended and
    the rest draws its figures too; had it finished, its files would count. The same files either way.
    """
    worker = FigureWorker()
    first = tuple(n for n in FIGURES if n.endswith("_300s"))
    worker.submit(dataclasses.replace(_job(flight, tmp_path, first), background=True))
    worker.submit(_job(flight, tmp_path, tuple(n for n in FIGURES if n.endswith("_full"))))
    written = worker.results(timeout_s=60.0)
    assert [p.stem for p in written] == list(FIGURES)
    for path in written:
        assert path.read_bytes().startswith(PNG)


def test_best_legend_searched_once_per_layout_gives_the_same_files(
    flight: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Remembering each ``loc="best"`` legend's place (plots._remember_best_legend) writes byte-identical PNGs.

    With it matplotlib's search runs once per layout (twice per figure: the layout, then the save at its
    own dpi), without it five times; the search's answer depends on the axes' place in pixels, which the
    layout changes, so a place remembered across it would move the legend and change the files.
    """
    from matplotlib.legend import Legend  # noqa: PLC0415 - matplotlib only where something is drawn

    from mavlink_sim.runner import plots  # noqa: PLC0415

    searches = 0
    search = getattr(Legend, "_find_best_position")  # noqa: B009 - private: not in the stubs

    def counted(self: Legend, width: float, height: float, renderer: object) -> tuple[float, float]:
        nonlocal searches
        searches += 1
        return search(self, width, height, renderer)  # type: ignore[no-any-return]

    monkeypatch.setattr(Legend, "_find_best_position", counted)
    files: dict[bool, list[bytes]] = {}
    counts: dict[bool, int] = {}
    for remember in (False, True):
        monkeypatch.setattr(plots, "_REMEMBER_BEST_LEGEND", remember)
        searches = 0
        written = draw_here(_job(flight, tmp_path / str(remember), FIGURES))
        assert [p.stem for p in written] == list(FIGURES)
        files[remember] = [p.read_bytes() for p in written]
        counts[remember] = searches
    assert files[True] == files[False]
    assert counts[True] == 2 * len(FIGURES)
    assert counts[False] > counts[True]
