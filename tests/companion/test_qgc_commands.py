"""QGroundControl's everyday commands through the companion, against the simulated flight controller.

The frames are the ones QGroundControl sends (``APMFirmwarePlugin::guidedModeGotoLocation``: COMMAND_INT
MAV_CMD_DO_REPOSITION to the autopilot component, frame GLOBAL, param1 -1, param2
MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, x/y degE7; ``guidedModeChangeGroundSpeedMetersSecond``: COMMAND_LONG
MAV_CMD_DO_CHANGE_SPEED 1, m/s, -1; *Start Mission*: MAV_CMD_MISSION_START). The simulator answers them as
Rover's ``GCS_MAVLink_Rover.cpp`` and PX4's ``Commander::handle_command`` do (tests/sim/test_sequencing.py);
the companion adopts what its FC accepted (:mod:`companion.guided_commands`).
"""

from __future__ import annotations

import math
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion import codec
from companion.guided_commands import FollowedCommands, SpeedAnswer, check_speed, reposition_point
from companion.nav_output import Leg, nav_fields, next_leg
from guidance import Internals, Phase, VesselState
from tests.companion.pairing import AUTO, GUIDED, HOLD, Pair

#: The go-to point, east of the rock (zone: circle of 5 m at 10 N 25 E): the straight line from the
#: targets crosses the zone, so the NSB avoidance (and the route layer) has to take the boat round it.
GOTO_NE = (10.0, 34.0)
ROCK_NE, ROCK_ZONE_M = (10.0, 25.0), 5.0


def _reposition(
    pair: Pair,
    north_m: float,
    east_m: float,
    *,
    frame: int = mavlink.MAV_FRAME_GLOBAL,
    target: tuple[int, int] = (1, 1),
    flags: float = 1.0,
) -> None:
    lat, lon = pair.autopilot.frame.to_geodetic(north_m, east_m)
    x, y = round(lat * 1e7), round(lon * 1e7)
    reposition = mavlink.MAV_CMD_DO_REPOSITION
    pair.gcs_send(
        mavlink.MAVLink_command_int_message(*target, frame, reposition, 0, 0, -1.0, flags, 0, math.nan, x, y, 12)
    )


def _acks(pair: Pair, command: int, since: int = 0) -> list[int]:
    return [m.result for m in pair.gcs_received[since:] if m.get_type() == "COMMAND_ACK" and m.command == command]


def _kept_m(pair: Pair) -> float:
    """Station keeping holds the estimate within SUP_HOLD_RAD: the truth is that plus the GPS error now."""
    estimate = pair.core.tracker.latest
    assert estimate is not None
    truth = pair.boat.truth
    gps_error_m = math.hypot(estimate.north_m - truth.north_m, estimate.east_m - truth.east_m)
    return pair.core.controller.params.supervisor.hold_radius_m + 0.5 + gps_error_m


def _reached(pair: Pair) -> list[str]:
    return [t for t in pair.texts() if "reached (seq" in t]


def test_go_to_location_flies_round_the_zone_holds_and_start_mission_resumes():
    """QGC's Go to location mid-mission: the FC takes GUIDED and the point; the companion flies there with the
    NSB avoidance keeping the rock's zone, keeps station there, visits no target meanwhile; Start Mission
    (MISSION_START -> AUTO) ends it and the mission completes."""
    pair = Pair()
    pair.start(AUTO)
    assert pair.run(120.0, until=lambda: len(_reached(pair)) >= 1), pair.texts()
    visited = set(pair.core.controller.memory.visited)
    mark = len(pair.gcs_received)
    _reposition(pair, *GOTO_NE)
    assert _acks(pair, mavlink.MAV_CMD_DO_REPOSITION, mark) == [mavlink.MAV_RESULT_ACCEPTED]  # the FC's own answer
    assert pair.autopilot.mode == GUIDED
    assert pair.core.controller.memory.supervisor.goto_ne is not None
    closest = math.inf

    def held() -> bool:
        nonlocal closest
        truth = pair.boat.truth
        closest = min(closest, math.hypot(truth.north_m - ROCK_NE[0], truth.east_m - ROCK_NE[1]))
        return "Go-to point reached" in pair.texts(mark)

    assert pair.run(240.0, until=held), pair.texts(mark)
    texts = pair.texts(mark)
    assert any(t.startswith("Go-to: ") and t.endswith("m away, holding there") for t in texts), texts
    assert closest > ROCK_ZONE_M, closest  # never inside the zone on the way
    assert pair.distance_to(*GOTO_NE) < _kept_m(pair)
    assert set(pair.core.controller.memory.visited) == visited  # the targets waited
    assert pair.boat.contact is None
    pair.run(20.0)
    assert pair.distance_to(*GOTO_NE) < _kept_m(pair)  # kept there: no time-out ends a go-to
    # Start Mission: the FC goes to AUTO, the go-to ends, the companion takes GUIDED and goes on
    mark = len(pair.gcs_received)
    pair.gcs_command(mavlink.MAV_CMD_MISSION_START, 0, 0)
    assert pair.run(5.0, until=lambda: "Go-to ended: mission resumes" in pair.texts(mark)), pair.texts(mark)
    assert pair.run(400.0, until=lambda: "Restore reached" in pair.texts(mark)), pair.texts(mark)
    assert len(_reached(pair)) == 3
    assert pair.autopilot.mode == GUIDED


def test_a_go_to_the_fc_refuses_or_meant_for_another_system_is_not_adopted():
    """Rover DENIES a reposition in a local frame, and one outside GUIDED without the change-mode flag; a
    reposition addressed to another system never reaches our FC: none of them moves the companion's goal."""
    pair = Pair()
    pair.start(HOLD)  # HOLD: Rover denies a reposition without the change-mode flag
    mark = len(pair.gcs_received)
    _reposition(pair, *GOTO_NE, flags=0.0)
    _reposition(pair, *GOTO_NE, frame=mavlink.MAV_FRAME_LOCAL_NED)
    _reposition(pair, *GOTO_NE, target=(7, 1))
    pair.run(2.0)
    assert _acks(pair, mavlink.MAV_CMD_DO_REPOSITION, mark) == [mavlink.MAV_RESULT_DENIED] * 2
    assert pair.core.controller.memory.supervisor.goto_ne is None
    assert pair.autopilot.mode == HOLD
    assert not any("Go-to" in t for t in pair.texts(mark))


def test_go_to_location_on_px4_is_flown_in_auto_loiter():
    """PX4 takes a reposition as AUTO.LOITER (Commander::handle_command): the companion flies the point there
    instead of holding where the loiter began."""
    pair = Pair(px4=True, params={"OUT_PROFILE": 2, "OUT_NOSTOP_OK": 1})
    pair.start(AUTO)
    pair.run(10.0)
    _reposition(pair, 0.0, 20.0)
    assert pair.autopilot.mode == HOLD  # the PX4 flavour's AUTO.LOITER
    assert pair.run(200.0, until=lambda: "Go-to point reached" in pair.texts()), pair.texts()
    assert pair.distance_to(0.0, 20.0) < _kept_m(pair)


def test_change_speed_sets_the_nsb_saturation_checked_and_shown():
    """QGC's Change speed goes to the FC; the companion adopts the speed the FC accepted (range-checked here:
    Rover accepts NaN) as the NSB saturation for the rest of the mission, says it and plots it (VMAX)."""
    pair = Pair()
    pair.start(AUTO)
    pair.run(5.0)
    mark = len(pair.gcs_received)
    pair.gcs_command(mavlink.MAV_CMD_DO_CHANGE_SPEED, 1.0, 0.5, -1.0)
    pair.run(20.0)
    assert _acks(pair, mavlink.MAV_CMD_DO_CHANGE_SPEED, mark) == [mavlink.MAV_RESULT_ACCEPTED]
    assert "Speed 0.50 m/s (FC accepted)" in pair.texts(mark)
    assert pair.core.controller.params.nsb.max_speed_m_s == 0.5
    vmax = [m.value for m in pair.gcs_received[mark:] if m.get_type() == "NAMED_VALUE_FLOAT" and m.name == "VMAX"]
    assert vmax
    assert vmax[-1] == 0.5
    u_nsb = [m.value for m in pair.gcs_received[-200:] if m.get_type() == "NAMED_VALUE_FLOAT" and m.name == "U_NSB"]
    assert max(u_nsb) <= 0.5 + 1e-6
    # NaN: Rover ACCEPTS it, the companion refuses it and keeps 0.5; negative: Rover FAILS it
    mark = len(pair.gcs_received)
    pair.gcs_command(mavlink.MAV_CMD_DO_CHANGE_SPEED, 1.0, math.nan, -1.0)
    pair.gcs_command(mavlink.MAV_CMD_DO_CHANGE_SPEED, 1.0, -3.0, -1.0)
    pair.run(1.0)
    assert _acks(pair, mavlink.MAV_CMD_DO_CHANGE_SPEED, mark) == [
        mavlink.MAV_RESULT_ACCEPTED,
        mavlink.MAV_RESULT_FAILED,
    ]
    assert any(t.startswith("Speed refused: nan m/s") for t in pair.texts(mark)), pair.texts(mark)
    assert pair.core.controller.params.nsb.max_speed_m_s == 0.5
    # a PARAM_SET of another guidance parameter keeps the operator's speed
    pair.gcs_send(mavlink.MAVLink_param_set_message(1, 191, b"SUP_HOLD_SPD", 0.25, 9))
    pair.run(0.5)
    assert pair.core.controller.params.nsb.max_speed_m_s == 0.5


def test_change_speed_to_the_companion_itself_is_answered_with_the_right_result():
    """A DO_CHANGE_SPEED addressed to component 191: DENIED for a NaN, infinite, negative or too high speed and
    for a climb/descent type (the command protocol: supported, invalid parameters); -2 restores NSB_VMAX."""
    pair = Pair()
    pair.start(AUTO)
    mark = len(pair.gcs_received)
    for speed_type, speed in ((1, math.nan), (1, math.inf), (1, -1.5), (1, 99.0), (2, 1.0), (0, 0.8)):
        pair.gcs_command(mavlink.MAV_CMD_DO_CHANGE_SPEED, speed_type, speed, -1, target=(1, 191))
    denied, accepted = mavlink.MAV_RESULT_DENIED, mavlink.MAV_RESULT_ACCEPTED
    assert _acks(pair, mavlink.MAV_CMD_DO_CHANGE_SPEED, mark) == [denied] * 5 + [accepted]
    assert pair.core.controller.params.nsb.max_speed_m_s == pytest.approx(0.8)  # a float32 on the wire
    assert pair.autopilot.speed_m_s != pytest.approx(0.8)  # answered by the companion, not forwarded to the FC
    pair.gcs_command(mavlink.MAV_CMD_DO_CHANGE_SPEED, 1, -2.0, -1, target=(1, 191))
    assert pair.core.controller.params.nsb.max_speed_m_s == 1.0  # NSB_VMAX's default


def _nco(pair: Pair, since: int = 0) -> list[Any]:
    return [m for m in pair.gcs_received[since:] if m.get_type() == "NAV_CONTROLLER_OUTPUT"]


def test_nav_controller_output_is_the_companions_alone_while_it_drives():
    """QGC shows the last NAV_CONTROLLER_OUTPUT of the vehicle's system from any component
    (``VehicleFactGroup::_handleNavControllerOutput``); Rover sends its own in GUIDED about its guided
    destination (``send_nav_controller_output``). While the companion drives, the ground station gets only the
    companion's (component 191): course, distance to the current target, cross-track; idle, the FC's again."""
    pair = Pair()
    pair.start(AUTO)
    pair.run(20.0)
    mark = len(pair.gcs_received)
    pair.run(10.0)
    ours = _nco(pair, mark)
    assert ours
    assert {m.get_srcComponent() for m in ours} == {191}  # the FC's (component 1, GUIDED) are kept back
    assert len(ours) == pytest.approx(10.0 * 2, abs=2)  # COMP_NCO_HZ 2 of FC time
    last = ours[-1]
    memory = pair.core.controller.memory
    mission = pair.core.controller.mission
    assert mission is not None
    target = next(t for t in mission.targets if t.seq == memory.target_seq)
    here = pair.core.tracker.latest
    assert here is not None
    assert last.wp_dist == pytest.approx(
        math.hypot(target.north_m - here.north_m, target.east_m - here.east_m), abs=1.5
    )
    bearing = math.degrees(math.atan2(target.east_m - here.east_m, target.north_m - here.north_m)) % 360
    assert abs((last.target_bearing - bearing + 180) % 360 - 180) <= 5
    chi_nsb = [m.value for m in pair.gcs_received[mark:] if m.get_type() == "NAMED_VALUE_FLOAT" and m.name == "CHI_NSB"]
    assert abs((last.nav_bearing - math.degrees(chi_nsb[-1]) + 180) % 360 - 180) <= 10
    assert abs(last.xtrack_error) < 5.0  # calm water, a straight leg
    # idle (disarmed in GUIDED): the FC's own reaches the ground station again
    pair.gcs_command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0.0)
    pair.run(2.0)  # the companion stands down at the FC's next heartbeat
    mark = len(pair.gcs_received)
    pair.run(5.0)
    assert {m.get_srcComponent() for m in _nco(pair, mark)} == {1}


def test_nav_fields_course_distance_and_cross_track_sign():
    """Pure: the leg starts where the boat was when the point changed; right of the track is positive."""
    state = VesselState(0.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0)
    internals = Internals(0.8, math.radians(10.0), 0.5, 0.0, 0.0, 0.3, (), Phase.TRANSIT, 1, 40.0, False,
                          goal_north_m=40.0, goal_east_m=0.0)  # fmt: skip
    leg = next_leg(None, internals, state)
    assert leg == Leg(0.0, 0.0, 40.0, 0.0)
    starboard = VesselState(1.0, 10.0, 3.0, 0.5, 0.0, 0.0, 0.0)
    assert next_leg(leg, internals, starboard) is leg  # same point: same leg
    fields = nav_fields(leg, internals, starboard)
    assert fields[:3] == (10, 354, 30)
    assert fields.speed_error_m_s == pytest.approx(-0.3)  # U - U_NSB
    assert fields.xtrack_m == pytest.approx(3.0)
    port = VesselState(1.0, 10.0, -3.0, 0.5, 0.0, 0.0, 0.0)
    assert nav_fields(leg, internals, port).xtrack_m == pytest.approx(-3.0)
    far = internals._replace(goal_north_m=1e6)
    far_leg = next_leg(leg, far, state)
    assert far_leg is not None
    assert nav_fields(far_leg, far, state).wp_dist_m == 0xFFFF  # clamped to uint16
    drifting = internals._replace(goal_north_m=math.nan, goal_east_m=math.nan)
    assert next_leg(leg, drifting, starboard) is leg  # no point this period: the leg stays
    assert next_leg(None, drifting, starboard) is None


def _speed_item(pair: Pair, seq: int, speed: float):
    return mavlink.MAVLink_mission_item_int_message(
        1, 1, seq, 2, mavlink.MAV_CMD_DO_CHANGE_SPEED, 0, 1, 1.0, speed, -1.0, 0.0, 0, 0, 0.0, 0
    )


def test_mission_hold_times_loiter_unlimited_and_a_speed_item_in_a_plan_from_the_ground_station():
    """A plan QGC uploads: a waypoint with a 15 s hold (param1), a DO_CHANGE_SPEED 0.6 m/s after it, a
    LOITER_TIME 10 s and a LOITER_UNLIM. The hold waypoint counts as reached 15 s after arrival (Rover's
    ``verify_nav_wp`` counts its loiter from arrival), the speed item applies once it is reached, the
    LOITER_UNLIM is flown last (though nearer) and held for good, as Rover ends a mission there."""
    pair = Pair()
    plan = [
        pair.item(0, 16, 0.0, 0.0),
        pair.item(1, 17, 3.0, 3.0),  # LOITER_UNLIM, nearest to the start, yet last
        pair.item(2, 16, 15.0, 0.0, p1=15.0),
        _speed_item(pair, 3, 0.6),
        pair.item(4, 19, 15.0, 12.0, p1=10.0),  # LOITER_TIME 10 s
    ]
    assert pair.upload(0, plan) == 0
    pair.start(AUTO)
    held: dict[str, float] = {}

    def watch() -> bool:
        for text in pair.texts():
            if text not in held:
                held[text] = pair.t
        return "Holding at seq 1: unlimited" in held

    assert pair.run(400.0, until=watch), pair.texts()
    order = [t for t in held if "reached (seq" in t or t.startswith(("Holding", "Speed"))]
    assert order == [
        "Holding at seq 2: 15 s",
        "Target 1/3 reached (seq 2)",
        "Speed 0.60 m/s (mission item)",
        "Holding at seq 4: 10 s",
        "Target 2/3 reached (seq 4)",
        "Holding at seq 1: unlimited",
    ], order
    assert held["Target 1/3 reached (seq 2)"] - held["Holding at seq 2: 15 s"] == pytest.approx(15.0, abs=0.3)
    assert held["Target 2/3 reached (seq 4)"] - held["Holding at seq 4: 10 s"] == pytest.approx(10.0, abs=0.3)
    reached = [m.seq for m in pair.gcs_received if m.get_type() == "MISSION_ITEM_REACHED"]
    assert reached == [2, 4]
    assert pair.core.controller.params.nsb.max_speed_m_s == pytest.approx(0.6)
    pair.run(60.0)
    assert pair.distance_to(3.0, 3.0) < _kept_m(pair)  # kept for good
    assert "All targets done, restoring" not in pair.texts()


def test_followed_commands_and_checks_pure():
    """The bookkeeping: an ACK to another station, IN_PROGRESS, a refusal or a stale wait adopts nothing."""
    nan = math.nan
    go = codec.Command(192, (-1.0, 1.0, 0.0, nan, 340727000.0, -1182606000.0, 12.0), is_int=True, frame=0)
    followed = FollowedCommands()
    followed.sent((255, 190), go, 0.0)
    assert followed.answered((254, 190), codec.CommandAck(192, 0), 0.1) is None  # another station's answer
    assert followed.answered((255, 190), codec.CommandAck(192, codec.MAV_RESULT_IN_PROGRESS), 0.1) is None
    accepted = followed.answered((255, 190), codec.CommandAck(192, 0), 0.2)
    assert accepted is not None
    assert accepted.command is go
    assert followed.answered((255, 190), codec.CommandAck(192, 0), 0.3) is None  # answered once
    followed.sent((255, 190), go, 1.0)
    assert followed.answered((255, 190), codec.CommandAck(192, codec.MAV_RESULT_DENIED), 1.1) is None
    followed.sent((255, 190), go, 2.0)
    assert followed.answered((255, 190), codec.CommandAck(192, 0), 9.0) is None  # waited too long
    for system in range(1, 201):  # a flood of stations stays bounded; the newest waits still count
        followed.sent((system, 190), go, 3.0 + system * 1e-3)
    assert len(followed._pending) <= 64
    assert followed.answered((200, 190), codec.CommandAck(192, 0), 3.5) is not None
    assert reposition_point(go) == pytest.approx((34.0727, -118.2606))
    for bad in (
        codec.Command(192, (-1.0, 1.0, 0.0, nan, 0.0, 0.0, 0.0), is_int=True),  # 0/0: no position
        codec.Command(192, (-1.0, 1.0, 0.0, nan, 340727000.0, -1182606000.0, 0.0), is_int=True, frame=1),  # local
        codec.Command(192, (-1.0, 1.0, 0.0, nan, nan, -118.26, 0.0)),  # COMMAND_LONG with a NaN latitude
        codec.Command(192, (-1.0, 1.0, 0.0, nan, 91.0, -118.26, 0.0)),
    ):
        assert reposition_point(bad) is None
    assert check_speed(1.0, 0.7, 0.05, 5.0) == SpeedAnswer(0, True, 0.7)
    assert check_speed(1.0, -1.0, 0.05, 5.0) == SpeedAnswer(0)  # no change
    assert check_speed(0.0, -2.0, 0.05, 5.0) == SpeedAnswer(0, True, None)  # back to NSB_VMAX
    for speed_type, speed in ((1.0, nan), (1.0, math.inf), (1.0, 0.0), (1.0, 5.5), (nan, 1.0), (3.0, 1.0)):
        assert check_speed(speed_type, speed, 0.05, 5.0).result == codec.MAV_RESULT_DENIED
