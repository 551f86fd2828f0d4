"""The malformed-file corpus (issue 9): every bad file is refused with exit 2 and one line naming it.

``tests/data/malformed/<kind>/`` holds, for each kind of file a program reads - QGroundControl ``.plan``
(``nsb-sim --plan``, ``nsb-run --plan``), ``world.toml`` (``nsb-sim --world``, ``nsb-run --world``), ``.parm``
(``nsb-companion --params``) and the companion's TOML configuration (``nsb-companion --config``) - a good
file and many copies of it with one defect each: truncated, wrong types, non-UTF-8 bytes, NaN/inf,
duplicates, empty, out-of-range values, self-intersecting polygons, zero/negative radii, missing fields,
typos of known keys. Files too big to commit (a 1001-vertex polygon, 65536 items) are written by the small
helpers below.

Each case runs in-process through the code path the program's ``main`` takes before it opens anything
(``nsb-sim``'s own ``main`` with ``--duration 0``; the loaders ``nsb-run`` and ``nsb-companion`` call first,
with the exception classes their ``main`` turns into exit 2) and must give one line
``<file><sep><field>: <reason>``. One subprocess per program and kind then shows the real program exits 2
with that line on stderr and no traceback. An empty ``.parm`` or companion configuration is valid (all
defaults; the companion's own files are written whole and atomically, so an empty one is not a torn save).
Last, hypothesis puts arbitrary values in place of one value of the good plan, world and configuration:
each must load or be refused with the loader's own error, never another exception.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.__main__ import build_config, parse_args
from companion.errors import CompanionError
from companion.persistence import load_progress
from mavlink_sim.app import main as sim_main
from mavlink_sim.plan import MAX_ITEMS, PlanFileError, parse_plan, read_plan
from mavlink_sim.polygons import MAX_POLYGON_VERTICES
from mavlink_sim.runner.config import default_plan, default_world
from mavlink_sim.runner.scenario import ScenarioError, load_scenario
from mavlink_sim.world import WorldError, load_world
from params import ParamError

ROOT = Path(__file__).resolve().parent.parent.parent
DATA = ROOT / "tests" / "data" / "malformed"
SCENARIOS = ROOT / "mavlink_sim" / "scenarios"
LISTEN = ["--listen", "udpin:127.0.0.1:0"]

# file name -> (field, a fragment of the reason); the line is "<file>: <field>: <reason>"
PLAN_CASES: dict[str, tuple[str, str]] = {
    "empty.plan": ("json", "line 1: Expecting value"),
    "truncated.plan": ("json", "Expecting value"),
    "not_utf8.plan": ("file", "line 43: not UTF-8 text (byte 0xff)"),
    "top_level_list.plan": ("fileType", "not a QGroundControl plan"),
    "nan_radius.plan": ("geoFence.circles[0].circle.radius", "NaN is not a finite number"),
    "infinity_param.plan": ("mission.items[0].params[1]", "Infinity is not a finite number"),
    "number_beyond_double.plan": ("mission.items[0].params[4]", "34e400 is not a finite number"),
    "param_beyond_float32.plan": ("mission.items[0].params[2]", "does not fit a float32"),
    "command_is_a_string.plan": ("mission.items[0].command", "'16' is not a number"),
    "command_fractional.plan": ("mission.items[0].command", "16.5 is not a whole number in 0..65535"),
    "command_out_of_range.plan": ("mission.items[0].command", "70000 is not a whole number in 0..65535"),
    "frame_negative.plan": ("mission.items[0].frame", "-3 is not a whole number in 0..255"),
    "autocontinue_not_bool.plan": ("mission.items[0].autoContinue", "'yes' is not true or false"),
    "params_six_values.plan": ("mission.items[0].params", "expected 7 values"),
    "params_missing.plan": ("mission.items[0].params", "missing"),
    "polygons_not_a_list.plan": ("geoFence.polygons", "not a list (got a number)"),
    "circles_not_a_list.plan": ("geoFence.circles", "not a list (got an object)"),
    "rally_points_not_a_list.plan": ("rallyPoints.points", "not a list (got a number)"),
    "inclusion_not_bool.plan": ("geoFence.polygons[0].inclusion", "'no' is not true or false"),
    "duplicate_key.plan": ("geoFence.circles[0].circle.radius", "duplicate key"),
    "duplicate_jump_id.plan": ("mission.items[1].doJumpId", "1 is also mission.items[0]'s"),
    "duplicate_waypoint.plan": ("mission.items[1].params", "the same position as mission.items[0]"),
    "zero_radius.plan": ("geoFence.circles[0].circle.radius", "0.0 must be > 0"),
    "negative_radius.plan": ("geoFence.circles[0].circle.radius", "-5.0 must be > 0"),
    "negative_acceptance_radius.plan": ("mission.items[0].params[1]", "acceptance radius -2.0 < 0"),
    "latitude_out_of_range.plan": ("mission.items[0].params[4]", "latitude 94.0722 out of range"),
    "home_longitude_out_of_range.plan": ("mission.plannedHomePosition[1]", "longitude -418.261 out of range"),
    "waypoint_without_position.plan": ("mission.items[0].params", "a waypoint needs a latitude and a longitude"),
    "self_intersecting_fence.plan": ("geoFence.polygons[0].polygon", "self-intersecting polygon (edges 1 and 3"),
    "fence_collinear.plan": ("geoFence.polygons[0].polygon", "degenerate polygon (zero area)"),
    "fence_repeated_vertex.plan": ("geoFence.polygons[0].polygon", "vertex 1 repeats vertex 0"),
    "fence_two_vertices.plan": ("geoFence.polygons[0].polygon", "needs at least 3 vertices"),
    "missing_mission.plan": ("mission", "missing"),
    "missing_home.plan": ("mission.plannedHomePosition", "missing"),
    "missing_command.plan": ("mission.items[0].command", "missing"),
    "wrong_version.plan": ("mission.version", "expected 2, got 3"),
    "complex_item.plan": ("mission.items[0].type", "'ComplexItem' items are not supported"),
    "typo_inclusion.plan": ("geoFence.polygons[0].inclusoin", "unknown key (did you mean 'inclusion'?)"),
    "typo_breach_return.plan": ("geoFence.breachreturn", "unknown key (did you mean 'breachReturn'?)"),
    "typo_radius.plan": ("geoFence.circles[0].circle.raduis", "unknown key (did you mean 'radius'?)"),
    # what the simulated vehicle would refuse on upload (mavlink_sim.missions.validate_items), named at load
    "unsupported_command.plan": ("mission.items[0]", "command 999 not supported (the vehicle refuses it)"),
    "unsupported_frame.plan": ("mission.items[0]", "frame 10 not supported"),
    "negative_hold_time.plan": ("mission.items[0]", "hold time must be >= 0"),
}

WORLD_CASES: dict[str, tuple[str, str]] = {
    "empty.toml": ("origin", "missing key"),
    "truncated.toml": ("(toml)", "Invalid value"),
    "not_utf8.toml": ("(file)", "line 14: not UTF-8 text (byte 0xe4)"),
    "nan_latitude.toml": ("origin.lat", "expected a finite number, got nan"),
    "inf_radius.toml": ("obstacle[0].radius", "expected a finite number, got inf"),
    "latitude_is_a_string.toml": ("origin.lat", "expected a number, got str '34.0727'"),
    "points_not_a_list.toml": ("shore.points", "expected a list of [north, east] pairs, got str"),
    "point_not_a_pair.toml": ("obstacle[1].points[1]", "expected a [north, east] pair of finite numbers"),
    "duplicate_key.toml": ("(toml)", "Cannot overwrite a value (at line 5"),
    "duplicate_obstacle_name.toml": ("obstacle[1].name", "duplicate obstacle name 'island'"),
    "self_intersecting_shore.toml": ("shore.points", "self-intersecting polygon (edges 1 and 3 cross)"),
    "self_intersecting_dock.toml": ("obstacle[1].points", "self-intersecting polygon (edges 1 and 3 cross)"),
    "collinear_dock.toml": ("obstacle[1].points", "degenerate polygon (zero area)"),
    "repeated_vertex_shore.toml": ("shore.points", "vertex 2 repeats vertex 1 (a zero-length edge)"),
    "zero_radius.toml": ("obstacle[0].radius", "must be positive, got 0"),
    "negative_radius.toml": ("obstacle[0].radius", "must be positive, got -7"),
    "latitude_out_of_range.toml": ("origin.lat", "134.073 is above the maximum 90"),
    "obstacle_far_away.toml": ("obstacle[0].north", "7e+08 is above the maximum 100000"),
    "heading_out_of_range.toml": ("vessel.start.heading_deg", "1e+300 is above the maximum 360"),
    "gyro_rate_out_of_range.toml": ("sensors.gyro_rate_hz", "1e+09 Hz is above the maximum 1000 Hz"),
    "compass_rate_zero.toml": ("sensors.compass_rate_hz", "must be positive, got 0"),
    "gps_noise_out_of_range.toml": ("sensors.gps_white_noise_m", "1e+12 is above the maximum 100"),
    "gust_below_mean.toml": ("wind.gust_speed", "below the mean speed"),
    "negative_seed.toml": ("run.seed", "must be >= 0, got -1"),
    "seed_is_a_float.toml": ("run.seed", "expected an integer, got 1.5"),
    "missing_origin_lon.toml": ("origin.lon", "missing key"),
    "missing_vessel.toml": ("vessel.profile", "missing key"),
    "unknown_profile.toml": ("vessel.profile", "unknown vessel profile 'qboat_ii'"),
    "start_outside_shore.toml": ("vessel.start", "the hull at the start pose is outside the shore"),
    "start_on_island.toml": ("vessel.start", "touching obstacle 'island'"),
    "typo_radius.toml": ("obstacle[0].raduis", "unknown key (did you mean 'radius'?)"),
    "typo_table.toml": ("curent", "unknown key (did you mean 'current'?)"),
    "typo_start_key.toml": ("vessel.start.heading", "unknown key (did you mean 'heading_deg'?)"),
}

# the line is "<file>:<line>: <name>: <reason>"; the field here is "<line>: <name>" (or just the line)
PARM_CASES: dict[str, tuple[str, str]] = {
    "truncated.parm": ("3", "expected 'NAME VALUE', got 'NSB_LAMB'"),
    "not_utf8.parm": ("1", "not UTF-8 text (byte 0xb0"),
    "nan_value.parm": ("2: NSB_VMAX", "'nan' is not a finite number"),
    "inf_value.parm": ("2: NSB_VMAX", "'inf' is not a finite number"),
    "value_not_a_number.parm": ("2: NSB_VMAX", "'fast' is not a number"),
    "three_fields.parm": ("2", "expected 'NAME VALUE'"),
    "duplicate_param.parm": ("5: NSB_VMAX", "set again (first on line 2)"),
    "out_of_range.parm": ("2: NSB_VMAX", "50.0 is outside the allowed range [0.05, 5]"),
    "fractional_integer.parm": ("4: SUP_ORDER", "1.5 must be a whole number"),
    "typo_name.parm": ("2", "'NSB_VMAXX' is not a known parameter (did you mean 'NSB_VMAX'?)"),
    "unknown_name.parm": ("2", "'FOO_BAR' is not a known parameter"),
}

CONFIG_CASES: dict[str, tuple[str, str]] = {
    "truncated.toml": ("toml", "Unterminated string"),
    "not_utf8.toml": ("file", "line 7: not UTF-8 text (byte 0xf6)"),
    "nan_param.toml": ("params.NSB_VMAX", "nan is not a finite number"),
    "inf_param.toml": ("params.NSB_VMAX", "-inf is not a finite number"),
    "param_is_a_string.toml": ("params.NSB_VMAX", "'1.2' is not a number"),
    "param_out_of_range.toml": ("params.NSB_VMAX", "99 is outside the allowed range"),
    "param_typo.toml": ("params.NSB_VMAXX", "not a known parameter (did you mean 'NSB_VMAX'?)"),
    "fc_is_a_number.toml": ("companion.fc", "expected a string, got int 14560"),
    "fc_bad_endpoint.toml": ("companion.fc", "port '99999' is not a number"),
    "gcs_list_of_numbers.toml": ("companion.gcs", "expected a string or a list of strings"),
    "state_dir_is_a_number.toml": ("companion.state_dir", "expected a string, got int 7"),
    "params_path_is_a_table.toml": ("companion.params", "expected a string, got dict"),
    "log_level_unknown.toml": ("companion.log_level", "'LOUD' is not DEBUG, INFO, WARNING or ERROR"),
    "mqtt_bad_url.toml": ("companion.mqtt", "port '18830000' is not a number in 1..65535"),
    "mqtt_prefix_wildcard.toml": ("companion.mqtt", "topic_prefix 'nsb/#': needs non-empty levels"),
    "companion_not_a_table.toml": ("companion", "expected a table ([companion]), got str"),
    "params_not_a_table.toml": ("params", "expected a table ([params]), got int"),
    "duplicate_key.toml": ("toml", "Cannot overwrite a value (at line 8"),
    "typo_key.toml": ("companion.vesel_id", "unknown key (did you mean 'vessel_id'?)"),
    "unknown_table.toml": ("parameters", "unknown table"),
}

_CASES = {"plan": PLAN_CASES, "world": WORLD_CASES, "parm": PARM_CASES, "config": CONFIG_CASES}


def _assert_one_line(message: str, path: Path, field: str, reason: str, sep: str = ": ") -> None:
    """``message`` is one line, ``<path><sep><field>: <reason...>``, without a traceback."""
    assert "\n" not in message.strip(), message
    assert "Traceback" not in message
    assert message.startswith(f"{path}{sep}{field}: "), message
    assert reason in message, message


def _sim_error(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    """``nsb-sim``'s own ``main`` (in-process; ``--duration 0`` ends an accepted run at once): exit 2, one line."""
    status = sim_main([*argv, "--duration", "0", *LISTEN])
    err = capsys.readouterr().err
    assert status == 2, err
    assert err.startswith("nsb-sim: "), err
    assert err.count("\n") == 1, err
    assert err.endswith("\n"), err
    return err[len("nsb-sim: ") : -1]


def _run_error(world: Path, plan: Path) -> str:
    """What ``nsb-run``'s ``main`` prints after ``nsb-run: `` (it exits 2 on a ScenarioError)."""
    with pytest.raises(ScenarioError) as info:
        load_scenario(world, plan)
    return str(info.value)


def _companion_error(argv: list[str]) -> str:
    """What ``nsb-companion``'s ``main`` prints after ``nsb-companion: `` (exit 2 on these two classes)."""
    with pytest.raises((CompanionError, ParamError)) as info:
        build_config(parse_args(argv))
    return str(info.value)


# ------------------------------------------------------------------------------------- in-process cases


@pytest.mark.parametrize("name", sorted(PLAN_CASES))
def test_nsb_sim_and_nsb_run_refuse_each_malformed_plan(name: str, capsys: pytest.CaptureFixture[str]) -> None:
    path = DATA / "plan" / name
    field, reason = PLAN_CASES[name]
    _assert_one_line(_sim_error(["--plan", str(path)], capsys), path, field, reason)
    _assert_one_line(_run_error(default_world(), path), path, field, reason)


@pytest.mark.parametrize("name", sorted(WORLD_CASES))
def test_nsb_sim_and_nsb_run_refuse_each_malformed_world(name: str, capsys: pytest.CaptureFixture[str]) -> None:
    path = DATA / "world" / name
    field, reason = WORLD_CASES[name]
    _assert_one_line(_sim_error(["--world", str(path)], capsys), path, field, reason)
    _assert_one_line(_run_error(path, default_plan()), path, field, reason)


@pytest.mark.parametrize("name", sorted(PARM_CASES))
def test_nsb_companion_refuses_each_malformed_parm(name: str) -> None:
    path = DATA / "parm" / name
    field, reason = PARM_CASES[name]
    _assert_one_line(_companion_error(["--params", str(path)]), path, field, reason, sep=":")


@pytest.mark.parametrize("name", sorted(CONFIG_CASES))
def test_nsb_companion_refuses_each_malformed_config(name: str) -> None:
    path = DATA / "config" / name
    field, reason = CONFIG_CASES[name]
    _assert_one_line(_companion_error(["--config", str(path)]), path, field, reason)


def test_every_corpus_file_has_a_case() -> None:
    """A file added to the corpus without an expectation would never be checked."""
    for kind, cases in _CASES.items():
        files = {p.name for p in (DATA / kind).iterdir()} - {f"good.{'toml' if kind in ('world', 'config') else kind}"}
        assert files == set(cases), kind


# ------------------------------------------------------------------------- generated (too big to commit)


def _good_plan() -> dict[str, object]:
    doc: dict[str, object] = json.loads((DATA / "plan" / "good.plan").read_text(encoding="utf-8"))
    return doc


def test_a_fence_polygon_of_more_vertices_than_accepted_is_refused(tmp_path: Path) -> None:
    doc = _good_plan()
    n = MAX_POLYGON_VERTICES + 1
    ring = [
        [34.0727 + 0.001 * math.cos(math.tau * k / n), -118.2606 + 0.001 * math.sin(math.tau * k / n)] for k in range(n)
    ]
    doc["geoFence"]["polygons"][0]["polygon"] = ring  # type: ignore[index]
    path = tmp_path / "big_fence.plan"
    path.write_text(json.dumps(doc))
    with pytest.raises(PlanFileError) as info:
        read_plan(path)
    _assert_one_line(str(info.value), path, "geoFence.polygons[0].polygon", f"{n} vertices, at most")
    ring.pop()
    path.write_text(json.dumps(doc))
    assert len(read_plan(path).fence) == MAX_POLYGON_VERTICES + 1  # the largest accepted ring, and the circle


def test_a_mission_beyond_a_uint16_count_is_refused(tmp_path: Path) -> None:
    doc = _good_plan()
    doc["mission"]["items"] = [0] * MAX_ITEMS  # type: ignore[index]  # home makes it 65536; counted before items
    path = tmp_path / "long.plan"
    path.write_text(json.dumps(doc))
    with pytest.raises(PlanFileError) as info:
        read_plan(path)
    _assert_one_line(str(info.value), path, "mission.items", "more than 65535 items")


def test_deeply_nested_json_is_refused_not_a_recursion_traceback(tmp_path: Path) -> None:
    path = tmp_path / "deep.plan"
    path.write_text("[" * 100_000)
    with pytest.raises(PlanFileError) as info:
        read_plan(path)
    _assert_one_line(str(info.value), path, "json", "nested too deeply")


def test_a_shore_of_more_vertices_than_accepted_is_refused(tmp_path: Path) -> None:
    text = (DATA / "world" / "good.toml").read_text(encoding="utf-8")
    n = MAX_POLYGON_VERTICES + 1
    ring = ", ".join(
        f"[{200 * math.cos(math.tau * k / n):.3f}, {200 * math.sin(math.tau * k / n):.3f}]" for k in range(n)
    )
    old = "points = [[-125.0, -55.0], [-125.0, 55.0], [125.0, 55.0], [125.0, -55.0]]"
    path = tmp_path / "world.toml"
    path.write_text(text.replace(old, f"points = [{ring}]"))
    with pytest.raises(WorldError) as info:
        load_world(path)
    _assert_one_line(str(info.value), path, "shore.points", f"{n} vertices, at most {MAX_POLYGON_VERTICES}")


def test_a_progress_file_with_infinity_is_ignored_not_a_crash_at_start(tmp_path: Path) -> None:
    """The companion's own state file (not hand-written, but a disk can corrupt it): logged and ignored."""
    (tmp_path / "progress.json").write_text('{"mission_id": Infinity, "visited": [], "skipped": []}')
    assert load_progress(tmp_path) is None


# ------------------------------------------------------------------------------- valid files still load


def test_the_good_files_and_every_shipped_scenario_load() -> None:
    assert read_plan(DATA / "plan" / "good.plan").fence
    load_scenario(DATA / "world" / "good.toml", DATA / "plan" / "good.plan")
    load_scenario(default_world(), SCENARIOS / "mavlink-example.plan")
    worlds = sorted(SCENARIOS.rglob("world.toml"))
    assert len(worlds) >= 11
    for world in worlds:
        load_scenario(world, world.parent / "mission.plan")
    config, _ = build_config(parse_args(["--config", str(DATA / "config" / "good.toml")]))
    assert config.values is not None
    assert config.values["NSB_VMAX"] == pytest.approx(1.2)
    config, _ = build_config(parse_args(["--params", str(DATA / "parm" / "good.parm")]))
    assert config.values is not None
    assert config.values["SUP_ORDER"] == 1


def test_an_empty_parm_or_config_is_all_defaults(tmp_path: Path) -> None:
    (tmp_path / "empty.parm").write_text("")
    (tmp_path / "empty.toml").write_text("")
    defaults, _ = build_config(parse_args([]))
    for argv in (["--params", str(tmp_path / "empty.parm")], ["--config", str(tmp_path / "empty.toml")]):
        config, _ = build_config(parse_args(argv))
        assert config.values is not None
        assert defaults.values is not None
        assert dict(config.values) == dict(defaults.values)


# ---------------------------------------------------------------------- the real programs, one per kind

_PROGRAMS = {
    "nsb-sim": [sys.executable, "-m", "mavlink_sim", *LISTEN, "--duration", "0"],
    "nsb-run": [sys.executable, "-m", "mavlink_sim.runner", "--quiet", "--no-plots"],
    "nsb-companion": [sys.executable, "-m", "companion"],
}
_GOOD_PLAN = str(DATA / "plan" / "good.plan")
_GOOD_WORLD = str(DATA / "world" / "good.toml")


@pytest.mark.parametrize(
    ("program", "option", "kind", "name"),
    [
        ("nsb-sim", "--plan", "plan", "self_intersecting_fence.plan"),
        ("nsb-sim", "--world", "world", "not_utf8.toml"),
        ("nsb-run", "--plan", "plan", "not_utf8.plan"),
        ("nsb-run", "--world", "world", "self_intersecting_shore.toml"),
        ("nsb-companion", "--params", "parm", "duplicate_param.parm"),
        ("nsb-companion", "--config", "config", "not_utf8.toml"),
    ],
)
def test_the_real_program_exits_2_with_one_line(
    program: str, option: str, kind: str, name: str, tmp_path: Path
) -> None:
    path = DATA / kind / name
    argv = [*_PROGRAMS[program], option, str(path)]
    if program == "nsb-run":  # the other file good, outputs in the test's folder
        argv += ["--out", str(tmp_path), "--world" if option == "--plan" else "--plan"]
        argv.append(_GOOD_WORLD if option == "--plan" else _GOOD_PLAN)
    done = subprocess.run(argv, capture_output=True, text=True, timeout=60, check=False, cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    prefix = f"{program}: "
    assert done.stderr.startswith(prefix), done.stderr
    _assert_one_line(done.stderr[len(prefix) :], path, *_CASES[kind][name], sep=":" if kind == "parm" else ": ")


def test_the_real_simulator_takes_the_good_world_and_plan(tmp_path: Path) -> None:
    argv = [*_PROGRAMS["nsb-sim"], "--world", _GOOD_WORLD, "--plan", _GOOD_PLAN]
    done = subprocess.run(argv, capture_output=True, text=True, timeout=60, check=False, cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("nsb-sim: ready ")


# ------------------------------------------------------------------------------ mutations of the good files

_JSON_VALUES = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(2**70), 2**70)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=5),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=5), inner, max_size=4),
    max_leaves=8,
)


def _paths(value: object, path: tuple[object, ...] = ()) -> list[tuple[object, ...]]:
    """Every place in a decoded JSON document (a path of keys and indices)."""
    found = [path]
    if isinstance(value, dict):
        for key, item in value.items():
            found += _paths(item, (*path, key))
    elif isinstance(value, list):
        for i, item in enumerate(value):
            found += _paths(item, (*path, i))
    return found


_PLAN_PLACES = _paths(json.loads((DATA / "plan" / "good.plan").read_text(encoding="utf-8")))[1:]


@settings(max_examples=300, deadline=None, derandomize=True)
@given(place=st.sampled_from(_PLAN_PLACES), value=_JSON_VALUES)
def test_any_value_anywhere_in_a_plan_is_loaded_or_refused_with_a_plan_file_error(
    place: tuple[object, ...], value: object
) -> None:
    """Replace one value of the good plan by an arbitrary JSON value: never another exception."""
    doc: Any = json.loads((DATA / "plan" / "good.plan").read_text(encoding="utf-8"))
    target = doc
    for key in place[:-1]:
        target = target[key]
    target[place[-1]] = value
    message = None
    try:
        parse_plan(json.dumps(doc), "m.plan")  # json.dumps writes NaN / Infinity for non-finite floats
    except PlanFileError as exc:
        message = str(exc)
    if message is not None:
        assert message.startswith("m.plan: "), message
        assert "\n" not in message


_TOML_VALUES = st.sampled_from(
    [
        "nan",
        "-inf",
        "1e400",
        "-1",
        "0",
        "1e300",
        '"x"',
        '""',
        "true",
        "[]",
        "[1, 2]",
        "[[1, 2, 3]]",
        "{a = 1}",
        "9" * 30,
    ]
)


@settings(max_examples=300, deadline=None, derandomize=True)
@given(line=st.integers(0, 60), value=_TOML_VALUES)
def test_any_value_for_any_key_of_a_world_is_loaded_or_refused_with_a_world_error(line: int, value: str) -> None:
    """Replace the value of one ``key = value`` line of the good world: never another exception."""
    lines = (DATA / "world" / "good.toml").read_text(encoding="utf-8").splitlines()
    assignments = [i for i, text in enumerate(lines) if " = " in text and not text.startswith("#")]
    i = assignments[line % len(assignments)]
    lines[i] = f"{lines[i].split(' = ', 1)[0]} = {value}"
    path = Path(tempfile.gettempdir()) / f"nsb-world-mutant-{os.getpid()}.toml"  # no tmp_path: hypothesis
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    message = None
    try:
        load_world(path)
    except WorldError as exc:
        message = str(exc)
    finally:
        path.unlink(missing_ok=True)
    if message is not None:
        assert message.startswith(f"{path}: "), message


@settings(max_examples=150, deadline=None, derandomize=True)
@given(line=st.integers(0, 20), value=_TOML_VALUES)
def test_any_value_for_any_key_of_a_companion_config_is_taken_or_refused_with_exit_2(line: int, value: str) -> None:
    """The same for the companion's TOML: ``build_config`` raises only what ``main`` turns into exit 2."""
    lines = (DATA / "config" / "good.toml").read_text(encoding="utf-8").splitlines()
    assignments = [i for i, text in enumerate(lines) if " = " in text and not text.startswith("#")]
    i = assignments[line % len(assignments)]
    lines[i] = f"{lines[i].split(' = ', 1)[0]} = {value}"
    path = Path(tempfile.gettempdir()) / f"nsb-config-mutant-{os.getpid()}.toml"  # no tmp_path: hypothesis
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    message = None
    try:
        build_config(parse_args(["--config", str(path)]))
    except (CompanionError, ParamError) as exc:
        message = str(exc)
    finally:
        path.unlink(missing_ok=True)
    if message is not None:
        assert message.startswith(f"{path}: "), message
