"""Mission sequencing as ArduPilot Rover runs it: the autopilot's own position check, in AUTO only.

Sources: ArduPilot/ardupilot Rover/mode_auto.cpp (``verify_nav_wp``, ``verify_command_callback``,
``exit_mission``, ``_enter``/``_exit``), libraries/AP_Mission/AP_Mission.cpp (``update``,
``set_current_cmd``, ``complete``), libraries/AR_WPNav (WP_RADIUS, ``past_interval_finish_line``),
libraries/GCS_MAVLink/GCS_Common.cpp (``send_mission_current``, ``mission_state``,
``handle_mission_set_current``), Rover/GCS_MAVLink_Rover.cpp (MISSION_START, DO_REPOSITION,
SET_POSITION_TARGET_GLOBAL_INT).
"""

from __future__ import annotations

import math

import pytest

from mavlink_sim.codec import MissionItem, mavlink
from mavlink_sim.missions import MISSION
from mavlink_sim.modes import Mode
from tests.sim.helpers import Bench, ack_result, of_type, texts

M = mavlink
_SET_POSITION_MASK = 0b110111111000  # position only: velocity, acceleration, yaw, yaw rate ignored


def _item(bench: Bench, seq: int, north_m: float, east_m: float, *, command: int = 16, p1: float = 0.0) -> MissionItem:
    lat, lon = bench.ap.frame.to_geodetic(bench.world.start_north_m + north_m, bench.world.start_east_m + east_m)
    return MissionItem(seq, 5, command, 0, 1, p1, 0.0, 0.0, 0.0, round(lat * 1e7), round(lon * 1e7), 0.0, 0)


def _bench(*legs: tuple[float, float], **params: float) -> Bench:
    """A boat at its start pose with a mission home + one waypoint per (north, east) offset, armed."""
    bench = Bench(params={"WP_RADIUS": 3.0, **params})
    items = [_item(bench, 0, 0.0, 0.0)] + [_item(bench, k + 1, n, e) for k, (n, e) in enumerate(legs)]
    bench.ap.missions.replace(MISSION, items)
    bench.advance(1.0)
    bench.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    return bench


def _teleport(bench: Bench, north_m: float, east_m: float) -> None:
    """The boat at rest where its estimate is at this offset from the start pose (as if driven there)."""
    bench.teleport(north_m, east_m)


def _current(messages) -> tuple[int, int, int]:
    msg = of_type(messages, "MISSION_CURRENT")[-1]
    return msg.seq, msg.mission_state, msg.mission_mode


def test_auto_advances_on_its_own_position_and_ignores_others_reports():
    """The companion's MISSION_ITEM_REACHED changes nothing; arriving within WP_RADIUS does.

    ArduPilot has no handler for an incoming MISSION_ITEM_REACHED; ModeAuto::verify_nav_wp completes the
    item when AR_WPNav reports the destination reached, and verify_command_callback sends the autopilot's
    own MISSION_ITEM_REACHED with "Reached waypoint #n".
    """
    bench = _bench((40.0, 0.0), (40.0, 40.0))
    got = bench.command(M.MAV_CMD_MISSION_START, 0, 0)
    assert ack_result(got, M.MAV_CMD_MISSION_START) == M.MAV_RESULT_ACCEPTED
    assert _current(bench.advance(1.0)) == (1, M.MISSION_STATE_ACTIVE, 1)
    bench.send(M.MAVLink_mission_item_reached_message(1), system_id=1, component_id=191)
    got = bench.advance(1.0)
    assert _current(got) == (1, M.MISSION_STATE_ACTIVE, 1)
    assert not of_type(got, "MISSION_ITEM_REACHED")
    _teleport(bench, 39.0, 1.0)
    got = bench.advance(0.5)
    (reached,) = of_type(got, "MISSION_ITEM_REACHED")
    assert (reached.seq, reached.get_srcComponent()) == (1, 1)
    assert "Reached waypoint #1" in texts(got)
    assert _current(got)[0] == 2


def test_nearest_first_order_ends_the_mission_early_and_holds_in_auto():
    """Visiting the last target first passes every earlier finish line: the mission completes at once.

    AR_WPNav counts a destination reached once the vehicle is past the line through it square to the leg;
    AP_Mission::complete, ModeAuto::exit_mission ("Mission Complete", MIS_DONE_BEHAVE 0: stop, still in
    AUTO). MISSION_CURRENT stays on the last item (never a sequence that does not exist).
    """
    bench = _bench((20.0, 0.0), (40.0, 0.0), (60.0, 0.0))
    bench.command(M.MAV_CMD_DO_SET_MODE, 1, Mode.AUTO)
    bench.advance(0.5)
    _teleport(bench, 60.0, 0.5)  # the companion drove to the nearest target, which is the plan's last
    got = bench.advance(1.0)
    assert [m.seq for m in of_type(got, "MISSION_ITEM_REACHED")] == [1, 2, 3]
    assert "Mission Complete" in texts(got)
    assert _current(got) == (3, M.MISSION_STATE_COMPLETE, 1)
    assert all(m.seq <= 3 for m in of_type(got, "MISSION_CURRENT"))
    assert of_type(got, "HEARTBEAT")[-1].custom_mode == Mode.AUTO


@pytest.mark.parametrize(("behave", "mode"), [(0, Mode.AUTO), (1, Mode.AUTO), (2, Mode.ACRO), (3, Mode.MANUAL)])
def test_mis_done_behave(behave: int, mode: int):
    """MIS_DONE_BEHAVE: 0 HOLD / 1 LOITER stay in AUTO, 2 ACRO, 3 MANUAL change mode (exit_mission)."""
    bench = _bench((20.0, 0.0), MIS_DONE_BEHAVE=behave)
    bench.command(M.MAV_CMD_DO_SET_MODE, 1, Mode.AUTO)
    _teleport(bench, 20.0, 0.0)
    got = bench.advance(1.5)
    assert "Mission Complete" in texts(got)
    assert of_type(got, "HEARTBEAT")[-1].custom_mode == mode


def test_waypoint_hold_time_delays_the_next_item():
    """NAV_WAYPOINT p1 = 3 s: reached, then the item completes 3 s later (verify_nav_wp, loiter_duration)."""
    bench = Bench(params={"WP_RADIUS": 3.0})
    items = [_item(bench, 0, 0, 0), _item(bench, 1, 20.0, 0.0, p1=3.0), _item(bench, 2, 40.0, 0.0)]
    bench.ap.missions.replace(MISSION, items)
    bench.advance(0.5)
    bench.command(M.MAV_CMD_DO_SET_MODE, 1, Mode.AUTO)
    _teleport(bench, 20.0, 0.0)
    got = bench.advance(1.0)
    assert "Reached waypoint #1. Loiter for 3 seconds" in texts(got)
    assert not of_type(got, "MISSION_ITEM_REACHED")
    got = bench.advance(3.0)
    assert [m.seq for m in of_type(got, "MISSION_ITEM_REACHED")] == [1]
    assert _current(got)[0] == 2


def test_guided_takes_over_from_auto_and_the_current_item_stays():
    """AUTO -> GUIDED (the companion's path after MISSION_START): ACK, custom_mode 15, no sequencing.

    ModeAuto::_exit stops the mission (MISSION_STATE NOT_STARTED, mission_mode 0 outside AUTO); the
    current item is kept; MISSION_CURRENT goes on at its rate.
    """
    bench = _bench((20.0, 0.0), (40.0, 0.0))
    bench.command(M.MAV_CMD_MISSION_START, 0, 0)
    bench.advance(0.5)
    got = bench.command(M.MAV_CMD_DO_SET_MODE, 1, Mode.GUIDED, system_id=1, component_id=191)
    assert ack_result(got, M.MAV_CMD_DO_SET_MODE) == M.MAV_RESULT_ACCEPTED
    _teleport(bench, 40.0, 0.0)
    got = bench.advance(3.0)
    assert of_type(got, "HEARTBEAT")[-1].custom_mode == Mode.GUIDED
    assert len(of_type(got, "MISSION_CURRENT")) >= 2
    assert _current(got) == (1, M.MISSION_STATE_NOT_STARTED, 0)
    assert not of_type(got, "MISSION_ITEM_REACHED")
    # back in AUTO the mission resumes at item 1 (MIS_RESTART 0), its leg starting where the boat is now
    # (AR_WPNav: the origin of a new leg is the stopping point), so item 1 must be driven to again
    bench.command(M.MAV_CMD_DO_SET_MODE, 1, Mode.AUTO)
    assert _current(bench.advance(0.5)) == (1, M.MISSION_STATE_ACTIVE, 1)
    _teleport(bench, 20.0, 0.0)
    got = bench.advance(0.5)
    assert [m.seq for m in of_type(got, "MISSION_ITEM_REACHED")] == [1]


def test_guided_targets_and_reposition_as_rover_takes_them():
    """SET_POSITION_TARGET_GLOBAL_INT only in GUIDED and only with ACC_IGNORE; DO_REPOSITION's mode flag.

    GCS_MAVLink_Rover.cpp ``handle_set_position_target_global_int`` (silently ignored outside GUIDED, "Ignoring
    SET_POSITION_TARGET_GLOBAL_INT; set ACC_IGNORE in mask") and ``handle_command_int_do_reposition``
    (DENIED outside GUIDED without MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, DENIED at 0/0).
    """
    bench = _bench((20.0, 0.0))
    lat, lon = round(34.0727 * 1e7), round(-118.2606 * 1e7)
    target = M.MAVLink_set_position_target_global_int_message(
        0, 1, 1, 6, _SET_POSITION_MASK, lat, lon, 0, 0, 0, 0, 0, 0, 0, 0, 0
    )
    assert bench.send(target) == []
    assert bench.ap.guided_target is None
    bench.command(M.MAV_CMD_DO_SET_MODE, 1, Mode.GUIDED)
    assert texts(bench.send(target)) == []
    assert bench.ap.guided_target == pytest.approx((34.0727, -118.2606))
    bad = M.MAVLink_set_position_target_global_int_message(0, 1, 1, 6, 0b000111000, lat, lon, 0, 0, 0, 0, 0, 0, 0, 0, 0)
    (text,) = texts(bench.send(bad))
    assert text.startswith("Ignoring SET_POSITION_TARGET_GLOBAL_INT; set ACC_")  # cut at STATUSTEXT's 50
    bench.command(M.MAV_CMD_DO_SET_MODE, 1, Mode.HOLD)

    def reposition(flags: float, x: int, y: int) -> int:
        got = bench.send(
            M.MAVLink_command_int_message(1, 1, 6, M.MAV_CMD_DO_REPOSITION, 0, 0, -1, flags, 0, 0, x, y, 0)
        )
        return ack_result(got, M.MAV_CMD_DO_REPOSITION)

    assert reposition(0, lat, lon) == M.MAV_RESULT_DENIED
    assert reposition(1, 0, 0) == M.MAV_RESULT_DENIED
    assert reposition(1, lat, lon) == M.MAV_RESULT_ACCEPTED
    assert bench.ap.mode == Mode.GUIDED


def test_reposition_frame_and_px4_reposition():
    """DO_REPOSITION's frame on Rover, and PX4's answer.

    Rover: ``location_from_command_t`` (GCS_Common.cpp) maps the COMMAND_INT frame to a Location altitude
    frame, and ``handle_command_int_do_reposition`` DENIES what it cannot map (a local frame). PX4:
    ``Commander::handle_command`` answers VEHICLE_CMD_DO_REPOSITION UNSUPPORTED without the change-mode
    flag (or with any other bit), else switches to AUTO.LOITER (the navigator flies the point).
    """
    bench = _bench((20.0, 0.0))
    lat, lon = round(34.0727 * 1e7), round(-118.2606 * 1e7)

    def reposition(b: Bench, frame: int, flags: float) -> int:
        message = M.MAVLink_command_int_message(
            1, 1, frame, M.MAV_CMD_DO_REPOSITION, 0, 0, -1, flags, 0, 0, lat, lon, 0
        )
        return ack_result(b.send(message), M.MAV_CMD_DO_REPOSITION)

    assert reposition(bench, M.MAV_FRAME_LOCAL_NED, 1) == M.MAV_RESULT_DENIED
    assert bench.ap.mode != Mode.GUIDED
    assert reposition(bench, M.MAV_FRAME_GLOBAL, 1) == M.MAV_RESULT_ACCEPTED
    assert bench.ap.mode == Mode.GUIDED
    px4 = Bench(px4=True)
    px4.advance(1.0)
    assert reposition(px4, M.MAV_FRAME_GLOBAL, 0) == M.MAV_RESULT_UNSUPPORTED
    assert reposition(px4, M.MAV_FRAME_GLOBAL, 3) == M.MAV_RESULT_UNSUPPORTED
    assert reposition(px4, M.MAV_FRAME_GLOBAL, 1) == M.MAV_RESULT_ACCEPTED
    assert px4.ap.mode == Mode.HOLD  # AUTO.LOITER in the PX4 flavour's mode table
    assert px4.ap.guided_target == pytest.approx((34.0727, -118.2606))


def test_change_speed_as_rover_answers_it():
    """DO_CHANGE_SPEED: GCS_MAVLink_Rover.cpp ``handle_command_int_packet`` and Rover's ``Mode::set_desired_speed``.

    Speed type 2/3 (climb/descent) DENIED; a negative speed FAILED; anything else ACCEPTED, NaN included
    (``is_negative(NaN)`` is false): the simulator is not kinder than that, the companion checks for itself.
    """
    bench = _bench((20.0, 0.0))

    def change(speed_type: float, speed: float) -> int:
        return ack_result(bench.command(M.MAV_CMD_DO_CHANGE_SPEED, speed_type, speed, -1), M.MAV_CMD_DO_CHANGE_SPEED)

    assert change(1, 1.5) == M.MAV_RESULT_ACCEPTED
    assert bench.ap.speed_m_s == 1.5
    assert change(2, 1.0) == M.MAV_RESULT_DENIED
    assert change(3, 1.0) == M.MAV_RESULT_DENIED
    assert change(1, -1.0) == M.MAV_RESULT_FAILED
    assert change(0, math.nan) == M.MAV_RESULT_ACCEPTED
    assert bench.ap.speed_m_s != bench.ap.speed_m_s  # NaN, as Rover would hold it


def test_set_current_as_ardupilot_answers_it():
    """MISSION_SET_CURRENT: MISSION_CURRENT echoes the seq on success, nothing on failure; the command FAILs.

    GCS_Common.cpp ``handle_mission_set_current``; AP_Mission::set_current_cmd (seq 0 means the first item;
    a COMPLETE mission becomes STOPPED at the new item and runs again when AUTO is entered).
    """
    bench = _bench((20.0, 0.0), (40.0, 0.0))
    got = bench.send(M.MAVLink_mission_set_current_message(1, 1, 2))
    assert [m.seq for m in of_type(got, "MISSION_CURRENT")] == [2]
    got = bench.send(M.MAVLink_mission_set_current_message(1, 1, 7))
    assert of_type(got, "MISSION_CURRENT") == []
    assert texts(got) == []
    assert ack_result(bench.command(M.MAV_CMD_DO_SET_MISSION_CURRENT, 7), M.MAV_CMD_DO_SET_MISSION_CURRENT) == 4
    # complete it, then set item 1: stopped there, not running, until AUTO is entered again
    bench.command(M.MAV_CMD_DO_SET_MODE, 1, Mode.AUTO)
    _teleport(bench, 40.0, 0.0)
    assert _current(bench.advance(1.0))[:2] == (2, M.MISSION_STATE_COMPLETE)
    assert ack_result(bench.command(M.MAV_CMD_DO_SET_MISSION_CURRENT, 1), M.MAV_CMD_DO_SET_MISSION_CURRENT) == 0
    assert _current(bench.advance(1.0)) == (1, M.MISSION_STATE_NOT_STARTED, 1)
    got = bench.command(M.MAV_CMD_MISSION_START, 0, 0)  # already in AUTO: Rover::set_mode does nothing
    assert ack_result(got, M.MAV_CMD_MISSION_START) == M.MAV_RESULT_ACCEPTED
    assert _current(bench.advance(1.0))[1] == M.MISSION_STATE_NOT_STARTED
    bench.command(M.MAV_CMD_DO_SET_MODE, 1, Mode.HOLD)
    bench.command(M.MAV_CMD_DO_SET_MODE, 1, Mode.AUTO)
    assert _current(bench.advance(1.0))[1] == M.MISSION_STATE_ACTIVE


def test_auto_without_a_mission_is_refused_with_rovers_text():
    """ModeAuto::_enter: "No Mission. Can't set AUTO."; MISSION_START then FAILED."""
    bench = Bench()
    got = bench.command(M.MAV_CMD_MISSION_START, 0, 0)
    assert ack_result(got, M.MAV_CMD_MISSION_START) == M.MAV_RESULT_FAILED
    assert "No Mission. Can't set AUTO." in texts(got)
    assert ack_result(bench.command(M.MAV_CMD_MISSION_START, 1, 3), M.MAV_CMD_MISSION_START) == 2
