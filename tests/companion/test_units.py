"""Pure parts of the companion: outputs, routing, STATUSTEXT, failsafe, timing, mission conversion, endpoints."""

from __future__ import annotations

import itertools
import math
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion import codec
from companion.control import Controller
from companion.errors import LinkError
from companion.failsafe import ModeMeaning, Situation, decide, mode_meaning
from companion.link import parse_endpoint
from companion.mission_sync import build_mission
from companion.outputs import (
    ActuatorDemand,
    OutputProfile,
    RefusalReporter,
    demand_from_command,
    normalised_thrust,
    pwm_from_normalised,
)
from companion.paramserver import COMPONENT_SPECS, CompanionParams
from companion.persistence import FileStore
from companion.router import Router
from companion.statustext import StatusTextQueue, chunk_text
from guidance import ActuatorCommand, Directive, GuidanceParams
from params import OutputParams, ParamValues, read_parm
from params.definitions import PARAMS

VALUES = ParamValues(COMPONENT_SPECS)
OUT = ParamValues(COMPONENT_SPECS, {"OUT_PROFILE": 0, "OUT_NOSTOP_OK": 1}).build(OutputParams)  # the servo profile


# --- outputs ------------------------------------------------------------------------------------
@pytest.mark.parametrize(("thrust_n", "expected"), [(10.0, 1.0), (2.5, 0.5), (-5.0, -1.0), (-1.25, -0.5), (0.0, 0.0)])
def test_thrust_curve_inverse_known_answers(thrust_n, expected):
    assert normalised_thrust(thrust_n, OUT) == pytest.approx(expected)


@given(st.floats(min_value=-5.0, max_value=10.0))
@settings(max_examples=200, derandomize=True)
def test_thrust_curve_round_trip(thrust_n):
    c = normalised_thrust(thrust_n, OUT)
    back = 10.0 * c * abs(c) if c >= 0 else 5.0 * c * abs(c)
    if abs(c) > 0:
        assert back == pytest.approx(thrust_n, rel=1e-9, abs=1e-9)
    else:
        assert abs(thrust_n) < 10.0 * 0.02**2 + 1e-12


@given(st.floats(allow_nan=True, allow_infinity=True), st.floats(allow_nan=True, allow_infinity=True),
       st.floats(allow_nan=True, allow_infinity=True))  # fmt: skip
@settings(max_examples=300, derandomize=True)
def test_no_nan_or_out_of_range_reaches_an_output(left, right, rudder):
    demand = demand_from_command(ActuatorCommand(left, right, rudder), OUT)
    for c in (demand.left, demand.rudder, demand.right):
        assert math.isfinite(c)
        assert -1.0 <= c <= 1.0
        assert 1100 <= pwm_from_normalised(c, OUT) <= 1900


def test_pwm_mapping():
    assert pwm_from_normalised(0.0, OUT) == 1500
    assert pwm_from_normalised(1.0, OUT) == 1900
    assert pwm_from_normalised(-1.0, OUT) == 1100
    assert pwm_from_normalised(-0.5, OUT) == 1300
    assert pwm_from_normalised(math.nan, OUT) == 1500


def test_servo_profile_frames_decode_as_three_do_set_servo():
    enc, rc = codec.Encoder(1, 191), codec.Encoder(255, 190)
    frames = OutputProfile(OUT, enc, rc, 1).frames(ActuatorDemand(1.0, -1.0, 0.5))
    decoded = [f for data in frames for f in codec.Decoder().feed(data)]
    assert [(f.message.params[0], f.message.params[1]) for f in decoded if isinstance(f.message, codec.Command)] == [
        (1.0, 1900.0),
        (2.0, 1100.0),
        (3.0, 1700.0),
    ]
    assert all((f.target_system, f.target_component, f.src_component) == (1, 1, 191) for f in decoded)


def test_refusal_reported_once_per_command_and_result():
    reporter = RefusalReporter()
    texts = [reporter.on_ack(codec.CommandAck(183, 4)) for _ in range(50)]
    assert [t for t in texts if t] == ["DO_SET_SERVO refused: FAILED"]
    assert reporter.on_ack(codec.CommandAck(183, 0)) is None
    assert reporter.on_ack(codec.CommandAck(400, 4)) is None  # not an output command
    assert reporter.on_ack(codec.CommandAck(183, 2)) == "DO_SET_SERVO refused: DENIED"


# --- routing ------------------------------------------------------------------------------------
def test_router_rules():
    r = Router(["fc", "gcs0", "gcs1", "companion"])
    assert r.destinations("fc", 0, 0) == ("gcs0", "gcs1", "companion")
    r.learn("fc", 1, 1)
    r.learn("gcs0", 255, 190)
    assert r.destinations("gcs0", 1, 1) == ("fc",)
    assert r.destinations("fc", 255, 190) == ("gcs0",)
    assert r.destinations("fc", 255, 0) == ("gcs0",)
    assert r.destinations("fc", 245, 190) == ("gcs0", "gcs1", "companion")  # unknown target: everyone
    assert r.destinations("gcs0", 255, 190) == ()  # known only on the source link: never sent back
    assert Router.is_for_component(1, 191, 1, 191)
    assert not Router.is_for_component(1, 1, 1, 191)


# --- statustext -----------------------------------------------------------------------------------
def test_statustext_chunks_and_rate_limit():
    assert chunk_text(6, "short", 1)[0].chunk_id == 0
    long = "x" * 120
    chunks = chunk_text(6, long, 7)
    assert [len(c.text) for c in chunks] == [50, 50, 20]
    assert {c.chunk_id for c in chunks} == {7}
    assert [c.chunk_seq for c in chunks] == [0, 1, 2]
    assert [len(c.text) for c in chunk_text(6, "y" * 100, 3)] == [50, 50, 0]  # terminating empty chunk
    q = StatusTextQueue(rate_per_s=2.0, burst=3)
    for i in range(10):
        q.push(6, f"t{i}")
    assert len(q.take(0.0)) == 3
    assert q.take(0.1) == []
    assert len(q.take(1.1)) == 2


# --- failsafe decision ----------------------------------------------------------------------------
def _situation(**kw: object) -> Situation:
    base: dict[str, Any] = {"fc_link_ok": True, "armed": True, "mode": ModeMeaning.DRIVE,
            "position_fresh": True, "gcs_link_lost": False, "gcs_loss_action": 0}  # fmt: skip
    return Situation(**(base | kw))


@pytest.mark.parametrize(
    ("changes", "expected"),
    [
        ({}, Directive.RUN),
        ({"armed": False}, None),
        ({"fc_link_ok": False}, None),
        ({"mode": ModeMeaning.OTHER}, None),
        ({"mode": ModeMeaning.GO_TO_ONLY}, None),  # PX4 Hold: hands off...
        ({"mode": ModeMeaning.GO_TO_ONLY, "go_to": True}, Directive.RUN),  # ...but a go-to the FC took is flown
        ({"mode": ModeMeaning.OTHER, "go_to": True}, None),
        ({"position_fresh": False}, Directive.STOP),
        ({"mode": ModeMeaning.HOLD}, Directive.HOLD),
        ({"mode": ModeMeaning.RETURN}, Directive.RETURN),
        ({"mode": ModeMeaning.TAKE_OVER}, Directive.RUN),  # ArduPilot AUTO: drive (and take GUIDED)
        ({"gcs_link_lost": True}, Directive.RUN),
        ({"gcs_link_lost": True, "gcs_loss_action": 1}, Directive.HOLD),
        ({"gcs_link_lost": True, "gcs_loss_action": 2}, Directive.RETURN),
    ],
)
def test_decide(changes, expected):
    assert decide(_situation(**changes)) is expected


def test_mode_meanings():
    assert mode_meaning(3, 10) is ModeMeaning.TAKE_OVER  # ArduPilot AUTO: drive, and take GUIDED
    assert mode_meaning(3, 15) is ModeMeaning.DRIVE
    assert mode_meaning(3, 4) is ModeMeaning.OTHER  # HOLD stops a Rover's motors: hands off
    assert mode_meaning(3, 5) is ModeMeaning.HOLD  # LOITER holds position: station keeping
    assert mode_meaning(3, 11) is ModeMeaning.RETURN
    assert mode_meaning(3, 0) is ModeMeaning.OTHER
    # PX4 AUTO.MISSION finishes at the plan's last item (mission.cpp): drive, and take OFFBOARD
    assert mode_meaning(12, (4 << 16) | (4 << 24)) is ModeMeaning.TAKE_OVER
    assert mode_meaning(12, 6 << 16) is ModeMeaning.DRIVE  # OFFBOARD
    # Hold: a PX4 rover stops there (hands off), unless Commander switched to it for the operator's go-to
    assert mode_meaning(12, (4 << 16) | (3 << 24)) is ModeMeaning.GO_TO_ONLY
    assert mode_meaning(12, (4 << 16) | (5 << 24)) is ModeMeaning.RETURN


# --- timing in FC time ----------------------------------------------------------------------------
def test_controller_steps_at_control_rate_in_fc_time():
    c = Controller(GuidanceParams.from_values(VALUES), 10.0)
    times = [round(0.02 * i, 3) for i in range(100)]  # 50 Hz telemetry for 2 s
    steps = [t for t in times if c.due(t)]
    assert len(steps) == 20
    assert all(b - a == pytest.approx(0.1, abs=0.021) for a, b in itertools.pairwise(steps))
    assert c.due(0.5)  # FC reboot: clock went back, step at once


# --- mission conversion ---------------------------------------------------------------------------
def _item(seq, command, lat, lon, *, p1=0.0, p2=0.0, mission_type=0, frame=3):
    return codec.MissionItem(
        seq, frame, command, p1, p2, 0.0, 0.0, round(lat * 1e7), round(lon * 1e7), 0.0, mission_type
    )


def test_build_mission_targets_zones_restore_and_warnings():
    home = (47.0, 8.0)
    mission = [_item(0, 16, *home, frame=0), _item(1, 178, 0, 0, frame=2), _item(2, 16, 47.0002, 8.0, p2=3.0),
               _item(3, 20, 0, 0, frame=2), _item(4, 17, 47.0001, 8.0001)]  # fmt: skip
    corners = [(0.0001, 0.0001), (0.0001, 0.0002), (0.0002, 0.0002), (0.0002, 0.0001)]
    poly = [_item(i, 5002, 47.0 + a, 8.0 + b, p1=4, mission_type=1, frame=0) for i, (a, b) in enumerate(corners)]
    fence = [*poly, _item(4, 5004, 47.0001, 8.0, p1=5.0, mission_type=1, frame=0),
             _item(5, 5002, 47.0, 8.0, p1=3, mission_type=1, frame=0)]  # fmt: skip
    rally = [_item(0, 5100, 46.9999, 8.0, mission_type=2)]
    synced = build_mission(mission, fence, rally)
    assert synced is not None
    m = synced.mission
    assert [t.seq for t in m.targets] == [2, 4]  # LOITER_UNLIM is a target held for good
    assert m.targets[0].north_m == pytest.approx(22.24, abs=0.05)
    assert m.targets[0].accept_radius_m == 3.0
    assert (m.targets[0].hold_s, m.targets[1].hold_s) == (0.0, math.inf)
    assert len(m.zones) == 2
    assert m.restore_north_m == pytest.approx(-11.12, abs=0.05)
    assert any("DO_CHANGE_SPEED 0 m/s ignored" in w for w in synced.warnings)
    assert synced.speed_changes == ()
    assert any("incomplete polygon" in w for w in synced.warnings)
    assert not any("Item 3" in w for w in synced.warnings)  # RTL agrees with restore
    assert all(len(w) <= 50 for w in synced.warnings)
    assert m.mission_id != 0
    assert build_mission(mission, fence, []).mission.mission_id != m.mission_id  # type: ignore[union-attr]


def test_build_mission_hold_times_and_speed_items():
    """NAV_WAYPOINT / LOITER_TIME param1: hold times (checked); DO_CHANGE_SPEED items go with the target before."""
    home = (47.0, 8.0)
    mission = [
        _item(0, 16, *home, frame=0),
        _item(1, 178, 0, 0, p1=1.0, p2=1.5, frame=2),  # before any target: from the start
        _item(2, 16, 47.0002, 8.0, p1=12.0),
        _item(3, 19, 47.0003, 8.0, p1=30.0),  # LOITER_TIME 30 s
        _item(4, 178, 0, 0, p1=1.0, p2=0.6, frame=2),  # after seq 3
        _item(5, 16, 47.0004, 8.0, p1=math.nan),
        _item(6, 16, 47.0005, 8.0, p1=-3.0),
        _item(7, 178, 0, 0, p1=2.0, p2=1.0, frame=2),  # climb speed: not for a boat
        _item(8, 178, 0, 0, p1=1.0, p2=math.inf, frame=2),
        _item(9, 178, 0, 0, p1=1.0, p2=-1.0, frame=2),  # "no change": nothing, silently
        _item(10, 17, 47.0006, 8.0),
        _item(11, 17, 47.0007, 8.0),
    ]
    synced = build_mission(mission, [], [])
    assert synced is not None
    holds = {t.seq: t.hold_s for t in synced.mission.targets}
    assert holds == {2: 12.0, 3: 30.0, 5: 0.0, 6: 0.0, 10: math.inf}
    assert synced.speed_changes == ((None, 1.5), (3, 0.6))
    text = " | ".join(synced.warnings)
    for expected in ("Item 5: hold time nan ignored", "Item 6: hold time -3 ignored", "Item 7: DO_CHANGE_SPEED type 2",
                     "Item 8: DO_CHANGE_SPEED inf m/s ignored", "Item 11: LOITER_UNLIM after 10 ignored"):  # fmt: skip
        assert expected in text
    assert "Item 9" not in text
    assert all(len(w) <= 50 for w in synced.warnings)


def test_build_mission_without_home_waits():
    assert build_mission([], [], [], home_in_mission=False) is None


# --- endpoints ------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("text", "kind"),
    [("udpin:0.0.0.0:14550", "udpin"), ("udpout:127.0.0.1:14560", "udpout"), ("tcp:localhost:5760", "tcp"),
     ("tcpin:127.0.0.1:5760", "tcpin"), ("/dev/ttyUSB0:921600", "serial"), ("serial:/dev/ttyACM0:57600", "serial")],
)  # fmt: skip
def test_parse_endpoint(text, kind):
    assert parse_endpoint(text).kind == kind


@pytest.mark.parametrize(
    "text", ["udp:1.2.3.4:5", "udpin:14550", "udpout:host:port", "/dev/ttyS0:12345x", "tcp:h:70000"]
)
def test_parse_endpoint_errors_name_the_endpoint(text):
    with pytest.raises(LinkError, match="endpoint"):
        parse_endpoint(text)


# --- parameters -----------------------------------------------------------------------------------
def test_param_set_range_checked_and_persisted(tmp_path):
    path = tmp_path / "c.parm"
    p = CompanionParams(VALUES, FileStore(tmp_path, path).save_params)
    refused = p.set("COMP_CTRL_HZ", 500.0)
    assert refused.error is not None
    assert "COMP_CTRL_HZ" in refused.error
    assert refused.reports[0].value == 10.0
    assert not path.exists()
    ok = p.set("COMP_CTRL_HZ", 20.0)
    assert ok.broadcast
    assert ok.changed
    assert read_parm(path, COMPONENT_SPECS)["COMP_CTRL_HZ"] == 20.0
    assert p.set("NOPE", 1.0).error == "Param NOPE unknown"
    assert len(p.request_list().reports) == len(COMPONENT_SPECS)


def test_rc_override_release_uses_65534_above_channel_8():
    """Channels 9-18 are released with UINT16_MAX - 1; 0 there means 'ignore' and would keep the override."""
    out = ParamValues(PARAMS, {"OUT_PROFILE": 1, "OUT_CH_LEFT": 1, "OUT_CH_RUDDER": 9, "OUT_CH_RIGHT": 10})
    enc, rc = codec.Encoder(1, 191), codec.Encoder(255, 190)
    (frame,) = OutputProfile(out.build(OutputParams), enc, rc, 1).release_frames()
    (msg,) = mavlink.MAVLink(None).parse_buffer(frame)
    assert msg.get_type() == "RC_CHANNELS_OVERRIDE"
    assert msg.chan1_raw == 0  # released
    assert [getattr(msg, f"chan{i}_raw") for i in range(2, 9)] == [65535] * 7  # ignored
    assert (msg.chan9_raw, msg.chan10_raw) == (65534, 65534)  # released
    assert [getattr(msg, f"chan{i}_raw") for i in range(11, 19)] == [0] * 8  # ignored


# --- the route layer in the controller --------------------------------------------------------------
def _walled_in_mission():
    from guidance import CircleZone, Mission, Target  # noqa: PLC0415 - these tests' own names

    ring = tuple(
        CircleZone(40.0 + dn, de, 5.0, False, f"rock{k}")
        for k, (dn, de) in enumerate([(6.0, 0.0), (-6.0, 0.0), (0.0, 6.0), (0.0, -6.0)])
    )
    return Mission((Target(1, 40.0, 0.0), Target(2, 0.0, 60.0)), ring, 0.0, 0.0, mission_id=3)


def test_controller_skips_a_target_with_no_route_and_says_why():
    from guidance import EventKind, VesselState  # noqa: PLC0415

    c = Controller(GuidanceParams.from_values(VALUES), 10.0)
    c.set_mission(_walled_in_mission(), None)
    texts = []
    for k in range(5):
        state = VesselState(0.1 * k, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        out = c.step(state, Directive.RUN)
        assert out is not None
        assert c.plan(state, out) is None
        texts += [event_report_text(e, c) for e in out.events if e.kind is EventKind.TARGET_SKIPPED]
    assert texts == ["Target seq 1 skipped: no route to (40.0, 0.0) through the zones"]
    assert c.memory.target_seq == 2
    assert c.router.route is not None
    assert c.router.route.goal_ne == (0.0, 60.0)


def event_report_text(event, controller):
    from companion.control import event_report  # noqa: PLC0415

    assert controller.mission is not None
    return event_report(event, controller.mission, controller.memory).text


def test_controller_planning_fault_flies_straight_and_is_said_once(monkeypatch):
    from companion import control  # noqa: PLC0415
    from guidance import VesselState  # noqa: PLC0415

    c = Controller(GuidanceParams.from_values(VALUES), 10.0)
    c.set_mission(_walled_in_mission(), None)
    state = VesselState(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    out = c.step(state, Directive.RUN)
    assert out is not None

    def broken(*_args, **_kwargs):
        raise ValueError("GEOS said no")

    monkeypatch.setattr(control, "follow_route", broken)
    assert c.plan(state, out) == "Route error: ValueError; flying straight"
    assert c.plan(state, out) is None  # once per episode
    assert c.router.route is None  # straight to the point meanwhile
    out = c.step(state, Directive.RUN)
    assert out is not None
    assert all(math.isfinite(v) for v in (out.command.thrust_left_n, out.command.thrust_right_n))
    monkeypatch.undo()
    assert c.plan(state, out) == "Route back"


def test_zone_entered_is_a_warning_for_the_operator():
    from companion.control import event_report  # noqa: PLC0415
    from guidance import Event, EventKind  # noqa: PLC0415

    report = event_report(Event(EventKind.ZONE_ENTERED, 1.0, 2, "1.4 m inside rock"), _walled_in_mission(), None)  # type: ignore[arg-type]
    assert report.severity == codec.MAV_SEVERITY_WARNING
    assert report.text == "Zone entered: 1.4 m inside rock"
