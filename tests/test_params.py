"""params/: the one table, typed groups, .parm files and the PARAM protocol server."""

from __future__ import annotations

import dataclasses
import struct
import subprocess
import sys
from pathlib import Path

import pytest

import params
from params import (
    GROUP_PREFIXES,
    PARAMS,
    NsbParams,
    ParamError,
    ParamServer,
    ParamSpec,
    ParamType,
    ParamValues,
    UnknownParamError,
    read_parm,
    write_parm,
)
from params.definitions import FOREIGN_NAMED_SPECS
from params.files import ParamFileError


def test_paper_defaults() -> None:
    values = ParamValues(PARAMS)
    assert values["NSB_LAMBDA1"] == 1.0
    assert values["NSB_LAMBDA2"] == 0.1
    assert values["NSB_VMAX"] == 1.0
    assert values["SUP_REACH_RAD"] == 1.5


@pytest.mark.parametrize("spec", PARAMS, ids=lambda s: s.name)
def test_every_spec_is_documented_and_in_range(spec: ParamSpec) -> None:
    assert spec.description.strip(), spec.name
    assert spec.minimum <= spec.default <= spec.maximum
    assert len(spec.name) <= 16
    if spec not in FOREIGN_NAMED_SPECS:
        assert spec.name.startswith(GROUP_PREFIXES), f"{spec.name} lacks a group prefix"
        assert spec.units or spec.type.is_integer or spec.description, spec.name


def test_names_are_unique() -> None:
    names = [s.name for s in PARAMS]
    assert len(names) == len(set(names))


def test_every_group_field_names_a_declared_parameter() -> None:
    declared = {s.name for s in PARAMS}
    groups = [getattr(params, n) for n in params.__all__]
    for group in groups:
        if isinstance(group, type) and dataclasses.is_dataclass(group) and params.param_names(group):
            for name in params.param_names(group):
                assert name in declared, f"{group.__name__} reads undeclared {name}"


def test_build_typed_group_and_replace_is_immutable() -> None:
    values = ParamValues(PARAMS)
    nsb = values.build(NsbParams)
    assert nsb.obstacle_gain == 1.0
    changed = values.replace({"NSB_LAMBDA1": 2.5})
    assert changed.build(NsbParams).obstacle_gain == 2.5
    assert values["NSB_LAMBDA1"] == 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        nsb.obstacle_gain = 3.0  # type: ignore[misc]


def test_integer_group_fields_are_ints() -> None:
    values = ParamValues(PARAMS)
    sup = values.build(params.SupervisorParams)
    assert isinstance(sup.order, int)


@pytest.mark.parametrize(
    ("overrides", "fragment"),
    [
        ({"NSB_VMAX": 99.0}, "NSB_VMAX: 99.0 is outside the allowed range [0.05, 5] m/s"),
        ({"NSB_VMAX": float("nan")}, "NSB_VMAX: nan is not a finite number"),
        ({"SUP_ORDER": 0.5}, "SUP_ORDER: 0.5 must be a whole number"),
        ({"SUP_ORDER": 1.0, "NSB_LAMBDA1": "1"}, "NSB_LAMBDA1: '1' is not a number"),
    ],
)
def test_bad_values_are_refused_with_a_clear_message(overrides: dict[str, float], fragment: str) -> None:
    with pytest.raises(ParamError) as info:
        ParamValues(PARAMS, overrides)
    assert fragment in str(info.value)


def test_unknown_name_is_refused() -> None:
    with pytest.raises(UnknownParamError, match="'NSB_NOPE' is not a known parameter"):
        ParamValues(PARAMS, {"NSB_NOPE": 1.0})


def test_spec_rejects_long_or_malformed_names() -> None:
    with pytest.raises(ParamError, match="1 to 16 characters"):
        ParamSpec("NSB_THIS_IS_TOO_LONG", 1.0, 0.0, 2.0, "m", "x")
    with pytest.raises(ParamError, match="1 to 16 characters"):
        ParamSpec("nsb_lower", 1.0, 0.0, 2.0, "m", "x")


def test_enum_choices_are_enforced() -> None:
    spec = ParamSpec("SUP_TEST", 0, 0, 5, "enum", "x", ParamType.INT8, {0: "a", 1: "b"})
    with pytest.raises(ParamError, match="not one of 0 \\(a\\), 1 \\(b\\)"):
        spec.validate(3)


def test_parm_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "boat.parm"
    values = ParamValues(PARAMS).replace({"NSB_LAMBDA2": 0.2, "SUP_ORDER": 1})
    write_parm(path, values, PARAMS)
    loaded = read_parm(path, PARAMS)
    assert ParamValues(PARAMS, loaded) == values
    assert "SUP_ORDER        1" in path.read_text()


def test_parm_accepts_comments_and_commas(tmp_path: Path) -> None:
    path = tmp_path / "a.parm"
    path.write_text("# header\n\nNSB_LAMBDA1,0.5  # trailing\nNSB_VMAX 1.2\n")
    assert read_parm(path, PARAMS) == {"NSB_LAMBDA1": 0.5, "NSB_VMAX": 1.2}


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("NSB_LAMBDA1\n", "a.parm:1: expected 'NAME VALUE'"),
        ("# c\nNSB_LAMBDA1 abc\n", "a.parm:2: NSB_LAMBDA1: 'abc' is not a number"),
        ("NSB_FOO 1\n", "a.parm:1: 'NSB_FOO' is not a known parameter"),
        ("NSB_VMAX 50\n", "a.parm:1: NSB_VMAX: 50.0 is outside the allowed range"),
    ],
)
def test_bad_parm_file_names_file_line_and_reason(tmp_path: Path, text: str, fragment: str) -> None:
    path = tmp_path / "a.parm"
    path.write_text(text)
    with pytest.raises(ParamFileError) as info:
        read_parm(path, PARAMS)
    assert fragment in str(info.value)


def test_missing_parm_file_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(ParamFileError, match="cannot read"):
        read_parm(tmp_path / "missing.parm")


def test_write_is_atomic_and_leaves_no_temporary(tmp_path: Path) -> None:
    path = tmp_path / "p.parm"
    write_parm(path, {"NSB_VMAX": 1.0})
    write_parm(path, {"NSB_VMAX": 2.0})
    assert [p.name for p in tmp_path.iterdir()] == ["p.parm"]
    assert read_parm(path) == {"NSB_VMAX": 2.0}


def test_param_server_list_read_set() -> None:
    server = ParamServer(ParamValues(PARAMS))
    reports = server.list_all()
    assert [r.index for r in reports] == list(range(len(PARAMS)))
    assert {r.count for r in reports} == {len(PARAMS)}
    first = server.read("", 0)
    assert first is not None
    assert first.name == PARAMS[0].name
    assert server.read("NSB_NOPE") is None
    assert server.read("", len(PARAMS)) is None

    ok = server.set("NSB_LAMBDA2", 0.3)
    assert ok.accepted
    assert ok.changed
    assert ok.report is not None
    assert ok.report.value == pytest.approx(0.3)
    assert server.values["NSB_LAMBDA2"] == pytest.approx(0.3)

    refused = server.set("NSB_VMAX", 100.0)
    assert not refused.accepted
    assert refused.report is not None
    assert refused.report.value == 1.0  # the unchanged value goes back
    assert refused.error is not None
    assert "outside the allowed range" in refused.error

    unknown = server.set("NSB_NOPE", 1.0)
    assert unknown.report is None
    assert not unknown.accepted

    same = server.set("NSB_LAMBDA2", 0.3)
    assert same.accepted
    assert not same.changed


def test_python_m_params_prints_a_loadable_parm(tmp_path: Path) -> None:
    out = subprocess.run([sys.executable, "-m", "params"], check=True, capture_output=True, text=True).stdout
    path = tmp_path / "defaults.parm"
    path.write_text(out)
    assert ParamValues(PARAMS, read_parm(path, PARAMS)) == ParamValues(PARAMS)


@pytest.mark.parametrize(
    ("changes", "fragment"),
    [
        ({"OUT_PWM_TRIM": 1000, "OUT_PWM_MIN": 1100}, "OUT_PWM_MIN < OUT_PWM_TRIM < OUT_PWM_MAX"),
        ({"OUT_PWM_TRIM": 1950}, "(got OUT_PWM_MIN=1100, OUT_PWM_TRIM=1950, OUT_PWM_MAX=1900)"),
        ({"OUT_CH_RIGHT": 1}, "three different outputs"),
    ],
)
def test_values_breaking_a_rule_between_parameters_are_refused(changes: dict[str, float], fragment: str) -> None:
    """An inverted PWM range reverses a thruster; two actuators on one output drive one with the other's command."""
    with pytest.raises(ParamError) as info:
        ParamValues(PARAMS, changes)
    assert fragment in str(info.value)
    with pytest.raises(ParamError):
        ParamValues(PARAMS).replace(changes)


def test_param_set_breaking_a_rule_is_refused_and_the_value_kept() -> None:
    server = ParamServer(ParamValues(PARAMS))
    outcome = server.set("OUT_PWM_TRIM", 1950)
    assert not outcome.accepted
    assert outcome.report is not None
    assert outcome.report.value == 1500
    assert outcome.error is not None
    assert "OUT_PWM_MIN < OUT_PWM_TRIM < OUT_PWM_MAX" in outcome.error
    assert server.values["OUT_PWM_TRIM"] == 1500


@pytest.mark.parametrize("bound", [0.01, 10.0])
def test_param_set_of_a_documented_bound_as_float32_is_accepted_as_the_bound(bound: float) -> None:
    """PARAM_SET carries float32: 0.01 arrives as 0.009999999776 and must not be refused as below 0.01."""
    wire = struct.unpack("<f", struct.pack("<f", bound))[0]
    outcome = ParamServer(ParamValues(PARAMS)).set("MAN_THR_SPACING", wire)
    assert outcome.accepted, outcome.error
    assert outcome.report is not None
    assert outcome.report.value == bound


def test_param_set_just_outside_a_bound_is_still_refused() -> None:
    values = ParamValues(PARAMS)
    outcome = ParamServer(values).set("MAN_THR_SPACING", 0.0099)
    assert not outcome.accepted


def test_non_utf8_parm_file_is_a_clear_error_naming_file_and_line(tmp_path: Path) -> None:
    path = tmp_path / "boat.parm"
    path.write_bytes(b"SUP_REACH_RAD 2.0\nNSB_ZONE_BUF 4\xff.5\n")
    with pytest.raises(ParamFileError, match=r"boat\.parm:2: not UTF-8"):
        read_parm(path)


def test_nsb_companion_exits_2_on_a_non_utf8_parm_file(tmp_path: Path) -> None:
    path = tmp_path / "boat.parm"
    path.write_bytes(b"SUP_REACH_RAD \xe9\n")
    done = subprocess.run(
        [sys.executable, "-m", "companion", "--params", str(path)],
        check=False,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 2
    assert "boat.parm:1: not UTF-8" in done.stderr
    assert "Traceback" not in done.stderr
