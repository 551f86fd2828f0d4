"""The simulator's PX4 flavour as PX4 1.14 runs a boat: the navigator's mission, OFFBOARD and its loss.

Sources (PX4/PX4-Autopilot): src/modules/navigator/mission.cpp (``Mission::set_mission_items``: "Mission
finished, loitering.", stays in AUTO.MISSION; ``set_current_mission_index``), mission_block.cpp (acceptance
radius: the item's param2, else NAV_ACC_RAD), src/modules/mavlink/mavlink_receiver.cpp (SET_POSITION_TARGET_*
publish ``offboard_control_mode``), src/modules/commander (offboardCheck.cpp: COM_OF_LOSS_T; failsafe.cpp
``checkModeFallback`` / ``fromOffboardLossActParam``: COM_OBL_RC_ACT; framework.cpp: no delay for a fallback,
none ever for Disarm), src/lib/mixer_module/functions/FunctionActuatorSet.hpp (actuator-set values hold in
every mode; disarmed, every output is at its disarmed value).
"""

from __future__ import annotations

from mavlink_sim.codec import MissionItem, mavlink
from mavlink_sim.missions import MISSION
from mavlink_sim.modes import PX4_ENCODE, Mode
from tests.sim.helpers import Bench, ack_result, of_type, texts

M = mavlink
_POSITION_ONLY = 0b110111111000
_PX4_AUTO_MISSION = (4, 4)
_PX4_OFFBOARD = (6, 0)


def _item(bench: Bench, seq: int, north_m: float, east_m: float) -> MissionItem:
    lat, lon = bench.ap.frame.to_geodetic(bench.world.start_north_m + north_m, bench.world.start_east_m + east_m)
    return MissionItem(seq, 5, 16, 0, 1, 0.0, 0.0, 0.0, 0.0, round(lat * 1e7), round(lon * 1e7), 0.0, 0)


def _bench(*legs: tuple[float, float], **params: float) -> Bench:
    """A PX4 boat at its start pose with one waypoint per (north, east) offset (no home item), armed."""
    bench = Bench(px4=True, params={"NAV_ACC_RAD": 3.0, **params})
    bench.ap.missions.replace(MISSION, [_item(bench, k, n, e) for k, (n, e) in enumerate(legs)])
    bench.advance(1.0)
    assert ack_result(bench.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1), 400) == M.MAV_RESULT_ACCEPTED
    return bench


def _teleport(bench: Bench, north_m: float, east_m: float) -> None:
    """The boat at rest where its estimate is at this offset from the start pose (as if driven there)."""
    bench.teleport(north_m, east_m)


def _set_mode(bench: Bench, pair: tuple[int, int]) -> int:
    got = bench.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, *map(float, pair))
    return ack_result(got, M.MAV_CMD_DO_SET_MODE)


def _setpoint(bench: Bench, mask: int = _POSITION_ONLY) -> None:
    lat, lon = bench.ap.frame.to_geodetic(bench.world.start_north_m, bench.world.start_east_m)
    message = M.MAVLink_set_position_target_global_int_message(
        0, 1, 1, 6, mask, round(lat * 1e7), round(lon * 1e7), 0.0, 0, 0, 0, 0, 0, 0, 0, 0
    )
    bench.send(message, system_id=1, component_id=191)


def _actuate(bench: Bench, left: float, right: float) -> None:
    got = bench.command(M.MAV_CMD_DO_SET_ACTUATOR, left, 0.0, right, float("nan"), float("nan"), float("nan"), 0)
    assert ack_result(got, M.MAV_CMD_DO_SET_ACTUATOR) == M.MAV_RESULT_ACCEPTED


def test_the_last_item_finishes_the_mission_and_the_boat_stays_in_auto_mission():
    """Mission::set_mission_items with no item left: "Mission finished, loitering.", still AUTO.MISSION, and
    MISSION_CURRENT never names an item that does not exist. Reaching the last plan item first (nearest-first
    order) ends the mission there, as on ArduPilot, since PX4 runs the plan in its own order."""
    bench = _bench((40.0, 0.0), (40.0, 40.0))
    assert ack_result(bench.command(M.MAV_CMD_MISSION_START, 0, 0), 300) == M.MAV_RESULT_ACCEPTED
    assert bench.ap.mode == Mode.AUTO
    _teleport(bench, 40.0, 40.0)  # at item 1 while item 0 is current: nothing happens
    got = bench.advance(1.0)
    assert not of_type(got, "MISSION_ITEM_REACHED")
    _teleport(bench, 40.0, 1.0)
    got = bench.advance(0.5)
    assert [m.seq for m in of_type(got, "MISSION_ITEM_REACHED")] == [0]
    assert "Reached waypoint #0" not in texts(got)  # PX4 reports MISSION_ITEM_REACHED only
    _teleport(bench, 40.0, 40.0)
    got = bench.advance(1.0)
    assert [m.seq for m in of_type(got, "MISSION_ITEM_REACHED")] == [1]
    assert "Mission finished, loitering." in texts(got)
    assert bench.ap.mode == Mode.AUTO
    assert {m.seq for m in of_type(bench.advance(2.0), "MISSION_CURRENT")} == {1}
    heartbeat = of_type(bench.advance(1.0), "HEARTBEAT")[-1]
    assert ((heartbeat.custom_mode >> 16) & 0xFF, heartbeat.custom_mode >> 24) == _PX4_AUTO_MISSION


def test_set_current_after_the_finish_runs_the_mission_again_from_that_item():
    """Mission::set_current_mission_index in AUTO.MISSION: set_mission_items finds an item again, "Executing
    Mission", and the navigator goes on from it (the item the companion holds as its target)."""
    bench = _bench((40.0, 0.0), (40.0, 40.0))
    bench.command(M.MAV_CMD_MISSION_START, 0, 0)
    _teleport(bench, 40.0, 1.0)
    bench.advance(0.5)
    _teleport(bench, 40.0, 40.0)
    assert "Mission finished, loitering." in texts(bench.advance(1.0))
    got = bench.send(M.MAVLink_mission_set_current_message(1, 1, 0), system_id=1, component_id=191)
    assert "Executing Mission" in texts(got)
    assert of_type(got, "MISSION_CURRENT")[-1].seq == 0
    _teleport(bench, 40.0, 1.0)
    assert [m.seq for m in of_type(bench.advance(0.5), "MISSION_ITEM_REACHED")] == [0]


def test_offboard_needs_the_setpoint_stream_and_loss_falls_back_to_hold_with_the_thrust_held():
    """Commander refuses OFFBOARD without a fresh offboard_control_mode (TEMPORARILY_REJECTED). With the stream
    it is accepted; the stream stopping for COM_OF_LOSS_T is the COM_OBL_RC_ACT fallback (default 0 Position
    mode: without RC it falls through to Hold), "Failsafe activated" - and the DO_SET_ACTUATOR thrust stays on
    (FunctionActuatorSet holds its values in every mode): a PX4 boat with the default keeps driving."""
    bench = _bench((40.0, 0.0))
    assert _set_mode(bench, _PX4_OFFBOARD) == M.MAV_RESULT_TEMPORARILY_REJECTED
    _setpoint(bench, mask=0b110111111111)  # everything ignored: no control flag, no proof of life
    assert _set_mode(bench, _PX4_OFFBOARD) == M.MAV_RESULT_TEMPORARILY_REJECTED
    _setpoint(bench)
    assert _set_mode(bench, _PX4_OFFBOARD) == M.MAV_RESULT_ACCEPTED
    assert bench.ap.mode == Mode.GUIDED
    assert PX4_ENCODE[Mode.GUIDED] == _PX4_OFFBOARD
    _actuate(bench, 0.6, 0.6)
    for _ in range(20):  # 2 s with the stream at 10 Hz: OFFBOARD stays
        _setpoint(bench)
        bench.advance(0.1)
    assert bench.ap.mode == Mode.GUIDED
    got = bench.advance(0.8)  # the last setpoint 0.9 s ago: younger than COM_OF_LOSS_T (1 s)
    assert bench.ap.mode == Mode.GUIDED
    got = bench.advance(0.2)
    assert "Failsafe activated" in texts(got)
    assert bench.ap.mode == Mode.HOLD
    assert bench.ap.armed
    bench.advance(5.0)
    left, right, _ = bench.ap.outputs.actuators()
    assert (round(left, 3), round(right, 3)) == (0.6, 0.6)


def test_offboard_loss_with_disarm_stops_the_thrusters_within_the_loss_time():
    """COM_OBL_RC_ACT 7 (Disarm): no COM_FAIL_ACT_T delay (getSelectedAction never delays Disarm); disarmed,
    every output is at its disarmed value PWM_MAIN_DISn (1500 us: stopped reversible ESCs)."""
    bench = _bench((40.0, 0.0), COM_OBL_RC_ACT=7)
    _setpoint(bench)
    assert _set_mode(bench, _PX4_OFFBOARD) == M.MAV_RESULT_ACCEPTED
    _actuate(bench, 0.8, -0.5)
    assert bench.ap.outputs.pwm_us[0] > 1600
    loss_at = bench.ap.offboard.last_s
    while bench.ap.armed and bench.t < loss_at + 5.0:
        bench.advance(0.01)
    assert not bench.ap.armed
    assert bench.t - loss_at <= 1.0 + 0.06  # COM_OF_LOSS_T and one output check
    assert bench.ap.outputs.pwm_us[:3] == [1500, 1500, 1500]
    assert bench.ap.outputs.actuators() == (0.0, 0.0, 0.0)


def test_setpoints_with_bad_numbers_are_no_proof_of_life():
    """A LOCAL_NED target with NaN everywhere it is not ignored is not a setpoint; a global one off the globe
    neither (mavlink_receiver.cpp builds no setpoint from them)."""
    bench = _bench((40.0, 0.0))
    nan = float("nan")
    local = M.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, 1, _POSITION_ONLY, nan, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0
    )
    bench.send(local, system_id=1, component_id=191)
    far = M.MAVLink_set_position_target_global_int_message(
        0, 1, 1, 6, _POSITION_ONLY, 2_000_000_000, 0, 0.0, 0, 0, 0, 0, 0, 0, 0, 0
    )
    bench.send(far, system_id=1, component_id=191)
    assert _set_mode(bench, _PX4_OFFBOARD) == M.MAV_RESULT_TEMPORARILY_REJECTED
