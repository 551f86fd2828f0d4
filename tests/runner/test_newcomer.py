"""Issue 11 item 8: what a newcomer trips over, one test each.

The parameter file the companion accepts, the live time of the progress line, chunked STATUSTEXT joined as
QGroundControl does (live and in the tlog), ``nsb-plot`` without ``--world`` (beside the log, the fence, the
keep-in fence and the restore point, an unwrapped course), and exit 2 instead of a traceback or a silently
ignored option.
"""

from __future__ import annotations

import contextlib
import io
import math
import os
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion import __main__ as companion_main
from mavlink_sim.app import SimConfig, Simulation
from mavlink_sim.geodesy import LocalFrame
from mavlink_sim.runner import plot_cli
from mavlink_sim.runner.__main__ import main as nsb_run
from mavlink_sim.runner.events import EventKind, StatusTextAssembler, parse_statustext
from mavlink_sim.runner.plots import unwrapped_deg
from mavlink_sim.runner.progress import ProgressBar
from mavlink_sim.runner.run import RunConfig, RunOutcome, _Follower
from mavlink_sim.runner.tlog_read import read_tlog
from params import __main__ as params_main

from .synth import ORIGIN, TlogWriter

DATA = Path(__file__).parent / "data" / "small"
SKIP_TEXT = "Target seq 4 skipped: no route to (40.0, 0.0) through the zones"


# --- python -m params companion -------------------------------------------------------------------------


def _params_output(*argv: str) -> str:
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert params_main.main(list(argv)) == 0
    return out.getvalue()


def test_params_companion_file_is_accepted_by_nsb_companion(tmp_path: Path) -> None:
    parm = tmp_path / "boat.parm"
    parm.write_text(_params_output("companion"))
    assert "SIM_PHYS_DT" not in parm.read_text()
    config, _ = companion_main.build_config(companion_main.parse_args(["--params", str(parm)]))
    assert config.values is not None
    assert config.values["NSB_LAMBDA2"] == pytest.approx(0.1)
    everything = _params_output()  # every section, each headed by who reads it
    assert "SIM_PHYS_DT" in everything
    assert "python -m params companion" in everything


def test_params_sim_names_are_what_nsb_sim_accepts() -> None:
    values = {}
    for line in _params_output("sim").splitlines():
        if line and not line.startswith("#"):
            name, value = line.split()[:2]
            values[name] = float(value)
    assert "SIM_PHYS_DT" in values
    assert "SERVO1_FUNCTION" in values
    world = str(Path(__file__).parents[2] / "mavlink_sim" / "scenarios" / "echo_park" / "world.toml")
    Simulation(SimConfig(world_path=world, params=tuple(values.items()))).close()  # unknown names would raise


# --- the progress line's t= ------------------------------------------------------------------------------


def test_progress_time_is_the_live_simulated_time_not_the_track_tail(tmp_path: Path) -> None:
    config = RunConfig(
        world_path=DATA / "world.toml",
        plan_path=DATA / "mission.plan",
        out_dir=tmp_path,
        report_path=tmp_path / "report.json",
        track_path=tmp_path / "track.csv",
        tlog_path=tmp_path / "companion.tlog",
        plots_dir=None,
    )
    (tmp_path / "track.csv").write_text("t_s\n")  # the tail has nothing yet (written in blocks)
    stream = io.StringIO()
    live = {"t": 123.4}
    follower = _Follower(config, 3, ProgressBar(stream, force_bar=True), RunOutcome(), lambda: live["t"])
    assert follower.on_tick() is None
    assert "t=123.4 s" in stream.getvalue()
    event = parse_statustext("Target 1/3 reached (seq 2)")
    follower.on_event(event)
    assert follower.outcome.events[-1].sim_time_s == pytest.approx(123.4)


# --- chunked STATUSTEXT ----------------------------------------------------------------------------------


def _chunks(text: str, size: int = 50) -> list[str]:
    pieces = [text[i : i + size] for i in range(0, len(text), size)]
    return [*pieces, ""] if len(pieces[-1]) == size else pieces


def test_chunked_statustext_is_joined_by_id_as_qgc_does() -> None:
    texts = StatusTextAssembler()
    first, second = _chunks(SKIP_TEXT)
    assert texts.feed((1, 191), first, 7, 0) is None
    assert texts.feed((1, 191), "Avoidance off", 0, 0) == "Avoidance off"  # a whole text in between
    whole = texts.feed((1, 191), second, 7, 1)
    assert whole == SKIP_TEXT
    event = parse_statustext(whole)
    assert event.kind is EventKind.SKIPPED
    assert event.seq == 4
    assert "(40.0, 0.0)" in event.text
    exact = "x" * 50  # a last chunk of exactly 50 bytes is followed by an empty one
    assert texts.feed((1, 191), exact, 9, 0) is None
    assert texts.feed((1, 191), "", 9, 1) == exact
    assert texts.feed((1, 191), "tail", 11, 1) == "...tail"  # chunk 0 lost


def test_chunked_statustext_in_a_tlog_is_one_event(tmp_path: Path) -> None:
    path = tmp_path / "chunks.tlog"
    w = TlogWriter(path)
    w.autopilot(mavlink.MAVLink_global_position_int_message(42_000, 0, 0, 0, 0, 0, 0, 0, 0))
    for seq, piece in enumerate(_chunks(SKIP_TEXT)):
        w.companion(mavlink.MAVLink_statustext_message(4, piece.encode(), 3, seq))
    w.close()
    (event,) = read_tlog(path).events
    assert event.kind is EventKind.SKIPPED
    assert event.seq == 4
    assert event.text == "no route to (40.0, 0.0) through the zones"
    assert event.sim_time_s == pytest.approx(42.0)


# --- nsb-plot without --world ----------------------------------------------------------------------------


def _write_tlog_with_plan(path: Path) -> None:
    frame = LocalFrame(*ORIGIN)
    w = TlogWriter(path)

    def item(seq: int, mission_type: int, command: int, n: float, e: float, p1: float = 0.0) -> None:  # noqa: PLR0917
        lat, lon = frame.to_geodetic(n, e)
        w.companion(
            mavlink.MAVLink_mission_item_int_message(
                1, 1, seq, 0, command, 0, 0, p1, 0, 0, 0, int(lat * 1e7), int(lon * 1e7), 0, mission_type
            )
        )

    item(0, 0, 16, 0.0, 0.0)
    item(1, 0, 16, 20.0, 10.0)
    for seq, (n, e) in enumerate([(-30, -30), (-30, 40), (40, 40), (40, -30)]):
        item(seq, 1, 5001, n, e, 4.0)  # the keep-in fence (the operator's shore line)
    item(4, 1, 5004, 10.0, 25.0, 5.0)  # an exclusion circle
    item(0, 2, 5100, -5.0, 5.0)  # the rally point: the restore point
    for k in range(600):
        t = 0.1 * k
        course = math.radians(170.0 + 20.0 * math.sin(t / 5.0))  # through south, wrapping at +-180
        lat, lon = frame.to_geodetic(0.5 * t * math.cos(course), 0.5 * t * math.sin(course))
        ms = int(t * 1000)
        w.autopilot(mavlink.MAVLink_global_position_int_message(ms, int(lat * 1e7), int(lon * 1e7), 0, 0, 0, 0, 0, 0))
        wrapped = math.remainder(course, math.tau)
        for name, value in (("U_NSB", 0.5), ("U", 0.5), ("CHI_NSB", wrapped), ("CHI", wrapped), ("E_CHI", 0.0)):
            w.companion(mavlink.MAVLink_named_value_float_message(ms, name.encode(), value))
    w.close()


def test_nsb_plot_without_world_writes_beside_the_log_with_the_logged_plan(tmp_path: Path) -> None:
    log_path = tmp_path / "logs" / "trip.tlog"
    log_path.parent.mkdir()
    _write_tlog_with_plan(log_path)
    log = read_tlog(log_path)
    assert len(log.fence_polygons) == 1
    assert log.fence_polygons[0][1] is True  # inclusion
    assert len(log.fence_circles) == 1
    assert len(log.rally) == 1
    layers = plot_cli._log_layers(log, LocalFrame(*ORIGIN))
    assert layers.restore == pytest.approx((-5.0, 5.0), abs=0.01)
    cwd = Path.cwd()
    os.chdir(tmp_path)
    try:
        assert plot_cli.main([str(log_path)]) == 0
    finally:
        os.chdir(cwd)
    assert not (tmp_path / "plots").exists()  # not into the current folder
    assert (tmp_path / "logs" / "trip_plots" / "heading_full.png").stat().st_size > 1000


def test_course_is_unwrapped_and_the_desired_course_follows_the_measured_turn() -> None:
    t = np.linspace(0.0, 60.0, 601)
    course = np.radians(170.0 + 20.0 * np.sin(t / 5.0))
    wrapped = np.remainder(course + math.pi, 2 * math.pi) - math.pi
    measured = unwrapped_deg(wrapped, t, None)
    assert np.max(np.abs(np.diff(measured))) < 5.0  # no jump at +-180
    desired = unwrapped_deg(wrapped + 0.1, t, (measured, t))
    np.testing.assert_allclose(desired - measured, math.degrees(0.1), atol=1e-6)


# --- exit 2, not a traceback or an ignored option ---------------------------------------------------------


@pytest.mark.parametrize(
    ("extra", "named"),
    [
        (["--campaign", "2", "--track", "t.csv"], "--track"),
        (["--campaign", "2", "--plots", "p"], "--plots"),
        (["--no-plots", "--plots", "p"], "--no-plots"),
        (["--jobs", "0"], "--jobs"),
        (["--jobs", "2"], "--jobs"),
        (["--scheduler", "tcp://127.0.0.1:8786"], "--scheduler"),
        (["--suite", "--track", "t.csv"], "--track"),
    ],
)
def test_options_that_would_be_ignored_exit_2_naming_them(
    extra: list[str], named: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert nsb_run(["--out", str(tmp_path), *extra]) == 2
    assert named in capsys.readouterr().err


def test_unwritable_out_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    assert nsb_run(["--out", str(blocker / "out")]) == 2
    assert f"--out {blocker / 'out'}" in capsys.readouterr().err
    assert nsb_run(["--out", str(tmp_path), "--report", str(blocker / "r.json")]) == 2
    assert "--report" in capsys.readouterr().err


def test_companion_unwritable_tlog_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    status = companion_main.main(["--tlog", str(blocker / "x.tlog"), "--state-dir", str(tmp_path / "state")])
    assert status == 2
    assert f"--tlog {blocker / 'x.tlog'}" in capsys.readouterr().err
