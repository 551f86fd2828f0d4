"""The companion's core paired in memory with the simulator's autopilot: whole missions and every failsafe.

Deterministic (one simulated clock, no sockets, no sleeps): each case runs in well under a second of
wall time. The real-socket tests (``test_gcs_side``, ``test_mavsdk``, ``test_with_simulator``) keep
the transports and the outside clients covered.
"""

from __future__ import annotations

import hashlib
import itertools
import math
import struct
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from companion import codec
from companion.core import TRANSITIONS, CompanionCore, CoreConfig, Drive, Transmit, Trigger
from companion.paramserver import COMPONENT_SPECS
from companion.persistence import MemoryStore
from companion.signing import Signing
from guidance import Mission
from params import ParamValues
from tests.companion.pairing import AUTO, GUIDED, HOLD, LOITER, MANUAL, SMALL, Pair
from tests.companion.plan_upload import plan_items

TRIM = 1500


def _reached(pair: Pair) -> list[str]:
    return [t for t in pair.texts() if "reached (seq" in t]


def _state(pair: Pair) -> Drive:
    return pair.core.state  # read through a call: mypy must not narrow it across pair.run()


def _mission(pair: Pair) -> Mission:
    mission = pair.core.controller.mission
    assert mission is not None
    return mission


def _neutral(pair: Pair) -> bool:
    return all(pwm == TRIM for pwm in pair.servo_pwm()[:3])


def test_the_table_covers_every_state_and_trigger():
    assert {(s, t) for s in Drive for t in Trigger} == set(TRANSITIONS)
    assert all(TRANSITIONS[(s, Trigger.STAND_DOWN)] is Drive.IDLE for s in Drive)
    assert all(TRANSITIONS[(s, Trigger.RUN)] is Drive.DRIVING for s in Drive)


def test_whole_mission_in_memory_reaches_every_target_and_restores():
    pair = Pair()
    pair.start(AUTO)
    assert pair.run(400.0, until=lambda: "Restore reached" in pair.texts()), pair.texts()
    assert len(_reached(pair)) == 3
    assert pair.boat.contact is None
    assert _state(pair) is Drive.DRIVING
    progress = pair.store.load_progress()
    assert progress is not None
    assert progress.visited == frozenset({1, 2, 3})


def test_start_mission_after_it_is_flown_flies_it_again_as_ardupilot_restarts_a_complete_mission():
    """ArduPilot's AP_Mission::resume starts a COMPLETE mission again from its first item on the next AUTO.

    After the mission is flown the FC is switched to HOLD and back to AUTO (QGroundControl's Start Mission):
    the companion takes GUIDED again and visits every target again, and says so.
    """
    pair = Pair()
    pair.start(AUTO)
    assert pair.run(400.0, until=lambda: "Restore reached" in pair.texts()), pair.texts()
    first = len(_reached(pair))
    mark = len(pair.gcs_received)
    pair.set_mode(HOLD)
    pair.run(2.0)
    pair.set_mode(AUTO)
    assert pair.run(400.0, until=lambda: "Restore reached" in pair.texts(mark)), pair.texts(mark)
    assert "Mission restarted: 3 targets" in pair.texts(mark)
    assert len(_reached(pair)) == first + 3
    assert pair.boat.contact is None
    progress = pair.store.load_progress()
    assert progress is not None
    assert progress.visited == frozenset({1, 2, 3})


def test_same_inputs_same_run():
    tracks = []
    for _ in range(2):
        pair = Pair()
        pair.start(AUTO)
        pair.run(30.0)
        truth = pair.boat.truth
        tracks.append((truth.north_m, truth.east_m, truth.heading_rad, len(pair.fc_received)))
    assert tracks[0] == tracks[1]


def test_position_lost_goes_neutral_then_resumes():
    pair = Pair()
    pair.start(AUTO)
    pair.run(5.0)
    assert _state(pair) is Drive.DRIVING
    assert not _neutral(pair)
    pair.drop_fc = lambda m: m.get_type() == "GLOBAL_POSITION_INT"
    timeout = pair.core.failsafe.position_timeout_s
    t0 = pair.t
    assert pair.run(timeout + 1.0, until=lambda: _state(pair) is Drive.POSITION_LOST)
    assert pair.t - t0 <= timeout + 2 * 0.05 + 0.11  # the last report's age, one tick, one report period
    pair.run(0.2)
    assert _neutral(pair)
    assert pair.texts().count("Position lost: outputs neutral") == 1
    pair.run(3.0)
    assert _neutral(pair)  # kept neutral, said once
    assert pair.texts().count("Position lost: outputs neutral") == 1
    pair.drop_fc = lambda m: False
    assert pair.run(2.0, until=lambda: _state(pair) is Drive.DRIVING)
    assert "Position back: resuming" in pair.texts()


def _overrides(pair: Pair) -> int:
    return sum(1 for m in pair.fc_received if m.get_type() == "RC_CHANNELS_OVERRIDE")


def test_rc_override_refresh_follows_the_fc_clock_and_on_our_own_waits_a_second():
    """The override is refreshed on the FC's clock (ArduPilot counts RC_OVERRIDE_TIME on its own).

    While the FC's clock is not seen moving (a lockstep simulator waiting for its answer, a stalled
    machine, a telemetry outage) the companion's own clock refreshes it, but not before 1 s: a refresh
    on the wall clock reached a lockstep simulator as the answer to its next frame, which then ran on
    the previous period's command (Echo Park runs at load were not repeatable).
    """
    pair = Pair()
    pair.start(AUTO)
    pair.run(3.0)
    assert _state(pair) is Drive.DRIVING
    before = _overrides(pair)
    t = pair.core.last_output_s  # the last period's outputs
    for dt in (0.1, 0.2, 0.4, 0.6, 0.8, 0.95):  # only the core's clock moves
        pair._deliver(pair.core.tick(t + dt))
    assert _overrides(pair) == before
    pair._deliver(pair.core.tick(t + 1.05))
    assert _overrides(pair) == before + 1
    # the FC's clock moves (ATTITUDE) but no position comes, so no control period sends: refreshed at
    # OUT_RC_HZ (10 Hz) of FC time until the position time-out
    pair.drop_fc = lambda m: m.get_type() == "GLOBAL_POSITION_INT"
    before = _overrides(pair)
    pair.run(0.55)
    assert _state(pair) is Drive.DRIVING
    assert 4 <= _overrides(pair) - before <= 7


def test_gps_fix_lost_is_a_stale_position():
    pair = Pair()
    pair.start(AUTO)
    pair.run(3.0)

    def no_fix(m):
        if m.get_type() == "GPS_RAW_INT":
            m.fix_type = 1
        return m

    pair.alter_fc = no_fix
    assert pair.run(3.0, until=lambda: _state(pair) is Drive.POSITION_LOST)
    pair.run(0.3)
    assert _neutral(pair)


def test_a_10_s_gps_dropout_mid_mission_is_sat_out_neutral_and_the_mission_completes():
    """Issue 9's fault list: GPS gone for 10 s while driving (GPS_RAW_INT without a fix; the FC's estimate goes
    on dead-reckoning, as ArduPilot's EKF does for a while). The companion is neutral for the whole dropout,
    says so once, resumes when the fix is back and flies the mission to its end without contact."""
    pair = Pair()
    pair.start(AUTO)
    pair.run(20.0)
    assert _state(pair) is Drive.DRIVING
    dropout = {"on": True}

    def no_fix(m):
        if dropout["on"] and m.get_type() == "GPS_RAW_INT":
            m.fix_type = 1
        return m

    pair.alter_fc = no_fix
    t0 = pair.t
    assert pair.run(3.0, until=lambda: _state(pair) is Drive.POSITION_LOST)
    neutral_from = pair.t
    while pair.t < t0 + 10.0:
        pair.run(0.5)
        assert _state(pair) is Drive.POSITION_LOST
        assert _neutral(pair)
    dropout["on"] = False
    assert pair.run(3.0, until=lambda: _state(pair) is Drive.DRIVING)
    assert pair.t - neutral_from >= 10.0 - (neutral_from - t0) - 1e-6
    assert pair.texts().count("Position lost: outputs neutral") == 1
    assert pair.run(400.0, until=lambda: "Restore reached" in pair.texts()), pair.texts()
    assert len(_reached(pair)) == 3
    assert pair.boat.contact is None


def test_heading_falls_back_to_hdg_then_heading_lost_goes_neutral():
    pair = Pair()
    pair.start(AUTO)
    pair.run(3.0)
    pair.drop_fc = lambda m: m.get_type() == "ATTITUDE"
    pair.run(3.0)  # ATTITUDE stale: the heading comes from GLOBAL_POSITION_INT.hdg
    assert _state(pair) is Drive.DRIVING
    assert pair.core.tracker.latest is not None
    assert pair.core.tracker.latest.yaw_rate_rad_s == 0.0

    def no_hdg(m):
        if m.get_type() == "GLOBAL_POSITION_INT":
            m.hdg = 65535
        return m

    pair.alter_fc = no_hdg
    assert pair.run(1.0, until=lambda: _state(pair) is Drive.HEADING_LOST)
    pair.run(0.3)
    assert _neutral(pair)
    assert "Position lost: outputs neutral" not in pair.texts()  # the position itself is fresh
    pair.drop_fc = lambda m: False
    pair.alter_fc = lambda m: m
    assert pair.run(2.0, until=lambda: _state(pair) is Drive.DRIVING)
    assert pair.texts().count("Heading lost: outputs neutral") == 1
    assert "Heading back: resuming" in pair.texts()


def test_fc_link_lost_goes_idle_and_a_reconnect_syncs_again():
    pair = Pair()
    pair.start(AUTO)
    pair.run(3.0)
    pair.drop_fc = lambda m: True
    assert pair.run(pair.core.failsafe.fc_timeout_s + 1.5, until=lambda: not pair.core.fc_ok)
    assert _state(pair) is Drive.IDLE
    assert "FC link lost: outputs neutral" in pair.texts()
    (override,) = pair.of_type("RC_CHANNELS_OVERRIDE")[-1:]  # the default profile: RC override
    assert override.chan1_raw == 0  # released at the transition (the FC's RC input again)
    syncs = pair.texts().count("Mission: 3 targets, 1 zones")
    pair.drop_fc = lambda m: False
    assert pair.run(5.0, until=lambda: pair.texts().count("Mission: 3 targets, 1 zones") > syncs)
    assert pair.run(2.0, until=lambda: _state(pair) is Drive.DRIVING)


def test_link_flapping_during_the_stream_requests_never_stops_the_core():
    """The FC link goes and comes back while the set-up commands are still being retried."""
    pair = Pair(params={"COMP_FC_TMO": 0.5})
    drop = {"on": False}
    pair.drop_fc = lambda m: drop["on"]
    for _ in range(12):
        drop["on"] = not drop["on"]
        pair.run(0.7)
    drop["on"] = False
    pair.start(AUTO)
    assert pair.run(3.0, until=lambda: _state(pair) is Drive.DRIVING)


def test_manual_mode_hands_the_outputs_back_and_loiter_holds_where_it_begins():
    pair = Pair()
    pair.start(LOITER)
    pair.run(3.0)
    station = pair.core.controller.memory.hold_station
    assert station is not None
    pair.set_mode(MANUAL)
    pair.run(1.5)  # the next FC heartbeat tells
    assert _state(pair) is Drive.IDLE
    assert pair.core.controller.memory.hold_station is None
    pair.set_mode(LOITER)
    pair.run(1.5)
    assert _state(pair) is Drive.DRIVING
    assert pair.core.controller.memory.hold_station is not None


def test_disarm_goes_idle_and_outputs_neutral():
    pair = Pair()
    pair.start(AUTO)
    pair.run(5.0)
    pair.gcs_command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0.0)
    pair.run(1.5)
    assert _state(pair) is Drive.IDLE
    assert _neutral(pair)


def test_gcs_loss_action_hold_holds_and_the_return_of_the_gcs_continues():
    pair = Pair(params={"COMP_GCS_TMO": 2.0, "COMP_GCS_ACTION": 1})
    pair.start(AUTO)
    pair.run(3.0)
    pair.gcs_alive = False
    assert pair.run(4.0, until=lambda: pair.core.gcs_lost)
    assert "GCS link lost: hold" in pair.texts()
    pair.run(1.0)
    assert pair.core.controller.memory.hold_station is not None
    pair.gcs_alive = True
    assert pair.run(2.0, until=lambda: not pair.core.gcs_lost)
    assert "GCS link back" in pair.texts()


def test_a_failing_control_step_goes_neutral_reports_once_and_recovers(monkeypatch):
    pair = Pair()
    pair.start(AUTO)
    pair.run(3.0)
    real_step = pair.core.controller.step

    def broken(state, directive):
        raise ZeroDivisionError("boom")

    monkeypatch.setattr(pair.core.controller, "step", broken)
    pair.run(2.0)
    assert _state(pair) is Drive.FAULT
    assert _neutral(pair)
    assert pair.texts().count("Control error: ZeroDivisionError; neutral") == 1
    monkeypatch.setattr(pair.core.controller, "step", real_step)
    assert pair.run(1.0, until=lambda: _state(pair) is Drive.DRIVING)
    assert "Control back: resuming" in pair.texts()


def test_fc_reboot_restarts_guidance_and_resyncs():
    pair = Pair()
    pair.start(AUTO)
    pair.run(5.0)
    pair.reboot_fc()  # a new autopilot: disarmed, time_boot_ms from zero
    assert pair.run(3.0, until=lambda: "FC rebooted: guidance restarts" in pair.texts())
    assert _state(pair) is Drive.IDLE
    pair.start(AUTO)
    assert pair.run(3.0, until=lambda: _state(pair) is Drive.DRIVING)


def test_restart_resumes_from_the_store_and_revisits_nothing():
    pair = Pair()
    pair.start(AUTO)
    assert pair.run(300.0, until=lambda: len(_reached(pair)) >= 1)
    saved = pair.store.load_progress()
    assert saved is not None
    assert len(saved.visited) >= 1
    again = Pair(store=MemoryStore(saved))
    again.start(AUTO)
    assert any(t.startswith("Resumed:") for t in again.texts())
    assert again.core.controller.memory.visited == saved.visited


def test_lossy_mission_download_rerequests_and_syncs():
    lost = {"n": 0}

    def lossy(m):  # every third mission item from the FC is lost once
        if m.get_type() == "MISSION_ITEM_INT":
            lost["n"] += 1
            return lost["n"] % 3 == 0
        return False

    pair = Pair()
    pair.drop_fc = lossy
    assert pair.run(20.0, until=lambda: pair.core.controller.mission is not None)
    assert pair.core.sync_rerequests >= 1
    assert len(_mission(pair).targets) == 3


def test_mission_download_that_never_completes_retries_and_keeps_no_plan():
    pair = Pair()
    pair.drop_fc = lambda m: m.get_type() == "MISSION_COUNT"
    pair.run(12.0)
    assert pair.core.controller.mission is None
    failed = [t for t in pair.texts() if t.startswith("Mission sync failed")]
    assert failed
    assert "no plan: idle" in failed[0]
    pair.drop_fc = lambda m: False
    assert pair.run(10.0, until=lambda: pair.core.controller.mission is not None)


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, 1e12])
def test_bad_numbers_from_a_gcs_are_answered_not_raised(value):
    pair = Pair()
    pair.start(AUTO)
    pair.run(2.0)
    mark = len(pair.gcs_received)
    pair.gcs_command(mavlink.MAV_CMD_REQUEST_MESSAGE, value, target=(1, 191))
    acks = [m for m in pair.gcs_received[mark:] if m.get_type() == "COMMAND_ACK"]
    assert [a.result for a in acks] == [mavlink.MAV_RESULT_UNSUPPORTED]
    before = pair.core.controller.memory.target_seq
    pair.gcs_command(mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, value)
    pair.run(1.0)
    assert pair.core.controller.memory.target_seq == before
    assert _state(pair) is Drive.DRIVING


def test_non_finite_attitude_from_the_fc_is_ignored_and_counted():
    pair = Pair()
    pair.start(AUTO)
    pair.run(2.0)

    def bad_yaw(m):
        if m.get_type() == "ATTITUDE":
            m.yaw = math.inf
        return m

    pair.alter_fc = bad_yaw
    pair.run(2.0)
    assert pair.core.tracker.invalid > 0
    assert _state(pair) is Drive.DRIVING  # the hdg of GLOBAL_POSITION_INT still gives a heading


def test_set_current_for_another_system_is_not_acted_on():
    pair = Pair()
    pair.start(AUTO)
    pair.run(2.0)
    current = pair.core.controller.memory.target_seq
    other = next(t.seq for t in _mission(pair).targets if t.seq != current)
    pair.gcs_send(mavlink.MAVLink_mission_set_current_message(7, 1, other))
    pair.gcs_command(mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, float(other), target=(7, 1))
    pair.run(0.5)
    assert pair.core.controller.memory.target_seq == current
    pair.gcs_send(mavlink.MAVLink_mission_set_current_message(1, 1, other))  # ours: followed
    pair.run(0.5)
    assert pair.core.controller.memory.target_seq == other


def test_param_set_is_persisted_through_the_store():
    pair = Pair()
    pair.run(1.0)
    pair.gcs_send(mavlink.MAVLink_param_set_message(1, 191, b"SUP_REACH_RAD", 3.5, 9))
    assert pair.store.params is not None
    assert pair.store.params["SUP_REACH_RAD"] == 3.5
    values = [m for m in pair.gcs_received if m.get_type() == "PARAM_VALUE" and m.param_id == "SUP_REACH_RAD"]
    assert values[-1].param_value == 3.5


def test_a_long_disarmed_pause_does_not_skip_the_target():
    pair = Pair(params={"SUP_STALL_TIME": 5.0})
    pair.start(AUTO)
    pair.run(3.0)
    target = pair.core.controller.memory.target_seq
    assert target is not None
    pair.gcs_command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0.0)
    pair.run(100.0)  # far longer than SUP_STALL_TIME
    assert _state(pair) is Drive.IDLE
    pair.gcs_command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
    pair.run(5.0)
    assert pair.core.controller.memory.target_seq == target
    assert pair.core.controller.memory.skipped == frozenset()
    assert not any("skipped" in text for text in pair.texts())


def _refuse_fence(m):
    """The FC answers a fence list request with MISSION_ACK ERROR."""
    if m.get_type() == "MISSION_COUNT" and m.mission_type == 1:
        return mavlink.MAVLink_mission_ack_message(m.target_system, m.target_component, 1, 1)
    return m


def test_failed_fence_download_without_a_plan_stays_idle_and_retries():
    pair = Pair()
    pair.alter_fc = _refuse_fence
    pair.run(3.0)
    assert any(t.startswith("Mission sync failed: fence download") and "no plan: idle" in t for t in pair.texts())
    pair.set_mode(AUTO)
    pair.gcs_command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
    pair.run(1.5)
    assert pair.core.controller.mission is None
    assert _state(pair) is Drive.IDLE
    assert pair.of_type("COMMAND_LONG") == [c for c in pair.of_type("COMMAND_LONG") if c.command != 183]
    pair.alter_fc = lambda m: m  # the retry gets the whole plan
    assert pair.run(5.0, until=lambda: pair.core.controller.mission is not None)
    assert "Mission: 3 targets, 1 zones" in pair.texts()


def test_failed_fence_download_keeps_the_previous_plan_and_progress():
    pair = Pair()
    pair.start(AUTO)
    assert pair.run(300.0, until=lambda: len(_reached(pair)) >= 1)
    previous = pair.core.controller.mission
    visited = pair.core.controller.memory.visited
    pair.alter_fc = _refuse_fence
    fence = [
        pair.item(0, 5004, 10.0, 25.0, p1=5.0, mission_type=1),
        pair.item(1, 5004, 30.0, -20.0, p1=3.0, mission_type=1),
    ]
    assert pair.upload(1, fence) == 0  # the upload itself is accepted; the companion's download is refused
    assert pair.run(3.0, until=lambda: any("keeping the previous plan" in t for t in pair.texts()))
    assert pair.core.controller.mission is previous
    assert pair.core.controller.memory.visited == visited
    assert _state(pair) is Drive.DRIVING
    pair.alter_fc = lambda m: m  # the retry downloads the new fence: same targets, progress kept
    assert pair.run(5.0, until=lambda: pair.core.controller.mission is not previous)
    assert len(_mission(pair).zones) == 2
    assert pair.core.controller.memory.visited == visited


def test_mission_cleared_but_fence_kept_goes_idle_and_stays_idle():
    pair = Pair()
    pair.start(AUTO)
    pair.run(3.0)
    assert _state(pair) is Drive.DRIVING
    pair.gcs_send(mavlink.MAVLink_mission_clear_all_message(1, 1, 0))
    assert pair.run(3.0, until=lambda: "Mission empty: idle" in pair.texts())
    assert _state(pair) is Drive.IDLE
    assert _neutral(pair)
    mark = len(pair.fc_received)
    pair.run(3.0)  # armed in AUTO: still nothing to drive to
    assert [c for c in pair.of_type("COMMAND_LONG", mark) if c.command == 183] == []
    assert pair.texts().count("Mission empty: idle") == 1


def test_bad_home_keeps_the_previous_plan_and_the_core_running():
    pair = Pair()
    pair.start(AUTO)
    pair.run(2.0)
    previous = pair.core.controller.mission

    def bad_home(m):
        if m.get_type() == "MISSION_ITEM_INT" and m.mission_type == 0 and m.seq == 0:
            m.x = 95 * 10**7
        return m

    pair.alter_fc = bad_home
    targets = [pair.item(0, 16, 0.0, 0.0)] + [pair.item(i, 16, 10.0 * i, 0.0) for i in (1, 2)]
    pair.upload(0, targets)
    wanted = "Mission sync failed: home 95,-118.2606 is not a position; keeping the previous plan"
    assert pair.run(3.0, until=lambda: wanted in pair.texts()), pair.texts()
    assert pair.core.controller.mission is previous
    pair.run(1.0)
    assert _state(pair) is Drive.DRIVING


def test_a_fence_vertex_with_nan_from_the_fc_is_no_polygon_and_no_crash():
    pair = Pair()
    square = [(0.0, 30.0), (0.0, 35.0), (5.0, 35.0), (5.0, 30.0)]
    fence = [pair.item(i, 5002, n, e, p1=4.0, mission_type=1) for i, (n, e) in enumerate(square)]
    pair.start(AUTO)
    assert pair.upload(1, fence) == 0

    def nan_count(m):
        if m.get_type() == "MISSION_ITEM_INT" and m.mission_type == 1 and m.seq == 2:
            m.param1 = math.nan
        return m

    pair.alter_fc = nan_count
    assert pair.run(3.0, until=lambda: any("incomplete polygon ignored" in t for t in pair.texts())), pair.texts()
    assert pair.core.faults == {}
    pair.run(2.0)  # the FC's next heartbeat says armed
    assert _state(pair) is Drive.DRIVING, pair.texts()


def test_an_unexpected_exception_is_caught_told_once_counted_and_the_core_goes_on(monkeypatch):
    pair = Pair()
    pair.start(AUTO)
    pair.run(2.0)

    def broken(*_args):
        raise KeyError("injected")

    monkeypatch.setattr(pair.core.tracker, "on_attitude", broken)  # an FC message handler
    pair.core._tick_jobs = tuple(  # the job tuple holds bound methods: rebuild it
        broken if job.__name__ == "_check_gcs" else job for job in pair.core._tick_jobs
    )
    pair.run(3.0)
    assert pair.core.faults["Attitude: KeyError"] > 10
    assert pair.core.faults["broken: KeyError"] > 10
    assert pair.texts().count("Internal error: Attitude: KeyError") == 1
    assert _state(pair) is Drive.DRIVING  # the position reports and the other jobs go on
    assert any(m.get_type() == "ATTITUDE" for m in pair.gcs_received[-40:])  # and frames are still forwarded


# --- who may command: signing and the GCS system id ----------------------------------------------
KEY = hashlib.sha256(b"a passphrase only the operator knows").digest()


def _signed_pair(**kwargs: object) -> Pair:
    from tests.companion.pairing import UNIX_OFFSET_S  # noqa: PLC0415

    return Pair(signing=Signing(KEY, unix_s=UNIX_OFFSET_S), **kwargs)  # type: ignore[arg-type]


def test_a_signed_ground_station_commands_normally_and_our_frames_are_signed():
    pair = _signed_pair(gcs_key=KEY)
    pair.start(AUTO)  # arm and mode, signed, through the companion
    assert pair.run(3.0, until=lambda: _state(pair) is Drive.DRIVING)
    own = [m for m in pair.gcs_received if m.get_srcComponent() == 191]
    assert own
    assert all(m.get_signed() for m in own)
    assert pair.gcs_parser.signing.badsig_count == 0
    pair.gcs_send(mavlink.MAVLink_param_set_message(1, 191, b"SUP_REACH_RAD", 3.5, 9))
    assert pair.store.params is not None
    assert pair.store.params["SUP_REACH_RAD"] == 3.5
    assert pair.core.refused == {}


@pytest.mark.parametrize("station_key", [None, b"\x07" * 32])
def test_unsigned_and_wrongly_signed_commands_are_dropped_and_counted(station_key):
    pair = _signed_pair(gcs_key=station_key)
    assert pair.run(5.0, until=lambda: pair.core.controller.mission is not None)
    pair.set_mode(AUTO)
    pair.gcs_command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
    pair.gcs_send(mavlink.MAVLink_param_set_message(1, 191, b"SUP_REACH_RAD", 3.5, 9))
    pair.gcs_send(mavlink.MAVLink_mission_clear_all_message(1, 1, 0))
    pair.run(2.0)
    assert not pair.autopilot.armed
    assert pair.autopilot.mode != AUTO
    assert pair.store.params is None
    assert pair.core.controller.mission is not None
    reason = "unsigned" if station_key is None else "bad signature"
    assert pair.core.refused[reason] >= 4  # (plus the station's heartbeats)


def test_a_replayed_signed_command_is_dropped():
    pair = _signed_pair(gcs_key=KEY)
    assert pair.run(5.0, until=lambda: pair.core.controller.mission is not None)
    disarm = bytes(mavlink.MAVLink_command_long_message(1, 1, 400, 0, 0, 0, 0, 0, 0, 0, 0).pack(pair.gcs_mav))
    pair.start(AUTO)
    for frame in pair.decoder.feed(disarm):  # an attacker replays a disarm recorded earlier
        pair._deliver(pair.core.receive("gcs0", frame, pair.t))
    assert pair.autopilot.armed
    assert pair.core.refused["replayed"] == 1


def test_only_the_configured_gcs_system_may_command():
    pair = Pair(params={"COMP_GCS_SYSID": 200})
    assert pair.run(5.0, until=lambda: pair.core.controller.mission is not None)
    pair.set_mode(AUTO)  # from system 255: mode and arm refused
    pair.gcs_command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
    pair.run(1.0)
    assert not pair.autopilot.armed
    assert pair.core.refused["GCS sysid"] >= 2
    pair.gcs_mav.srcSystem = 200
    pair.start(AUTO)
    assert pair.autopilot.armed


def test_setup_signing_is_never_forwarded_nor_acted_on():
    pair = Pair()
    pair.run(1.0)
    mark = len(pair.fc_received)
    pair.gcs_send(mavlink.MAVLink_setup_signing_message(1, 1, [1] * 32, 1))
    pair.run(0.5)
    assert [m for m in pair.fc_received[mark:] if m.get_type() == "SETUP_SIGNING"] == []
    assert pair.core.refused["SETUP_SIGNING"] == 1


def test_the_signing_timestamp_is_persisted_ahead_of_use():
    pair = _signed_pair(gcs_key=KEY)
    pair.start(AUTO)
    pair.run(40.0)
    assert pair.store.signing_timestamp is not None
    assert pair.core.signing is not None
    assert pair.store.signing_timestamp > pair.core.signing.timestamp


def test_a_parameter_list_goes_only_to_the_station_that_asked():
    core = CompanionCore(CoreConfig(ParamValues(COMPONENT_SPECS), ("gcs0", "gcs1")))
    request = mavlink.MAVLink_param_request_list_message(1, 191).pack(mavlink.MAVLink(None, 255, 190))
    (frame,) = codec.Decoder().feed(bytes(request))
    out = core.receive("gcs1", frame, 0.0)
    values = [t for t in out if t.data[7] == 22]  # PARAM_VALUE
    assert len(values) == len(COMPONENT_SPECS)
    assert {t.links for t in values} == {("gcs1",)}


def test_texts_are_paced_on_the_fc_clock_while_its_link_is_up():
    """STATUSTEXT pacing (8 at once, then 4 a second) follows the FC's position clock while the link is up:
    wall time passing between two position reports refills nothing (in lockstep, when a text leaves never
    depends on the wall clock), and every text still leaves, none lost. (With the link lost, ``now`` paces.)"""
    pair = Pair()
    pair.start(AUTO)
    pair.run(20.0)
    core = pair.core
    mark = len(pair.gcs_received)
    for i in range(30):
        core.say(6, f"burst {i}")
    for k in range(100):  # 2.5 s of wall time (under COMP_FC_TMO), the FC clock standing still
        pair._deliver(core.tick(pair.t + 0.025 * k))
    first = [t for t in pair.texts(mark) if t.startswith("burst")]
    assert len(first) <= 8
    pair.run(2.0)  # two seconds of FC time: about eight more
    second = [t for t in pair.texts(mark) if t.startswith("burst")]
    assert len(first) < len(second) <= len(first) + 9
    pair.run(10.0)
    assert [t for t in pair.texts(mark) if t.startswith("burst")] == [f"burst {i}" for i in range(30)]


def test_auto_on_ardupilot_is_taken_over_in_guided_and_the_whole_mission_flies_there():
    """ArduPilot's AUTO sequences the plan by its own WP_RADIUS check and ends it at the last item
    (MIS_DONE_BEHAVE): the companion switches the FC to GUIDED and flies its nearest-first order there."""
    pair = Pair()
    pair.start(AUTO)
    assert pair.run(3.0, until=lambda: pair.autopilot.mode == GUIDED)
    assert "AUTO: companion takes GUIDED" in pair.texts()
    assert pair.run(2.0, until=lambda: _state(pair) is Drive.DRIVING)
    assert pair.run(400.0, until=lambda: "Restore reached" in pair.texts())
    assert pair.autopilot.mode == GUIDED
    assert len(_reached(pair)) == 3


def test_hold_on_ardupilot_stops_the_motors_and_the_boat_drifts():
    """A Rover in HOLD stops its motors: the companion lets go (neutral, outputs released) too."""
    pair = Pair()
    pair.start(AUTO)
    pair.run(5.0)
    pair.set_mode(HOLD)
    pair.run(1.5)
    assert _state(pair) is Drive.IDLE
    assert _neutral(pair)
    assert pair.core.controller.memory.hold_station is None


#: DO_SET_ACTUATOR, acknowledged: the simulator's PX4 has its default COM_OBL_RC_ACT 0 (no FC-side stop).
_PX4_PROFILE = {"OUT_PROFILE": 2, "OUT_NOSTOP_OK": 1}


def _setpoints(pair: Pair, since: int = 0) -> list[float]:
    """When (FC time, s) the companion's SET_POSITION_TARGET_GLOBAL_INT frames reached the FC."""
    return [m.time_boot_ms * 1e-3 for m in pair.of_type("SET_POSITION_TARGET_GLOBAL_INT", since)]


def test_auto_mission_on_px4_is_taken_over_in_offboard_and_the_whole_mission_flies_there():
    """PX4's navigator runs AUTO.MISSION in plan order and finishes at the plan's last item ("Mission finished,
    loitering.", mission.cpp): the companion switches to OFFBOARD, which PX4 grants and keeps only with a
    setpoint stream younger than COM_OF_LOSS_T (offboardCheck.cpp). The stream runs with every control period,
    the FC's current item follows the companion's target (MISSION_SET_CURRENT), and the whole mission flies
    in OFFBOARD without a failsafe."""
    pair = Pair(px4=True, params=_PX4_PROFILE)
    pair.start(AUTO)
    assert pair.run(3.0, until=lambda: pair.autopilot.mode == GUIDED), pair.texts()
    assert "AUTO: companion takes OFFBOARD" in pair.texts()
    assert "OFFBOARD refused" not in " ".join(pair.texts())
    assert pair.run(2.0, until=lambda: _state(pair) is Drive.DRIVING)
    targets = set()
    for _ in range(400):
        if "Restore reached" in pair.texts():
            break
        pair.run(1.0)
        targets.add(pair.autopilot.missions.sequencer.current_seq)
    assert "Restore reached" in pair.texts()
    assert pair.autopilot.mode == GUIDED
    assert pair.autopilot.armed
    assert len(_reached(pair)) == 3
    assert "Failsafe activated" not in pair.texts()
    assert targets >= {t.seq for t in _mission(pair).targets}  # QGC's current item was each target in turn
    times = _setpoints(pair)
    assert max(b - a for a, b in itertools.pairwise(times)) < 0.5  # far inside COM_OF_LOSS_T


def test_hold_on_px4_lets_go_and_the_setpoint_stream_stops():
    """A PX4 rover in Hold (AUTO.LOITER) stops at its loiter point: the companion lets go (neutral once) and
    stops its OFFBOARD stream."""
    pair = Pair(px4=True, params=_PX4_PROFILE)
    pair.start(AUTO)
    assert pair.run(5.0, until=lambda: pair.autopilot.mode == GUIDED)
    pair.run(2.0)
    pair.set_mode(HOLD)
    pair.run(1.0)
    assert _state(pair) is Drive.IDLE
    assert _neutral(pair)
    mark = len(pair.fc_received)
    pair.run(3.0)
    assert not _setpoints(pair, mark)
    assert pair.autopilot.mode == HOLD


# --- PX4: the companion reads COM_OBL_RC_ACT before it drives OUT_PROFILE 2 -------------------------
_OBL_TEXT = "PX4 COM_OBL_RC_ACT 0: offboard loss leaves the thrust on; set it to 7 (Disarm) or OUT_NOSTOP_OK 1"


def _obl_reads(pair: Pair, since: int = 0) -> int:
    """PARAM_REQUEST_READ COM_OBL_RC_ACT frames that reached the FC."""
    return sum(1 for m in pair.of_type("PARAM_REQUEST_READ", since) if m.param_id == "COM_OBL_RC_ACT")


def _bytewise(value: int) -> float:
    """An INT32 parameter value as PX4 puts it in PARAM_SET/PARAM_VALUE's float (mavlink_parameters.cpp)."""
    return float(struct.unpack("<f", struct.pack("<i", value))[0])


def test_px4_with_offboard_loss_disarm_flies_the_whole_mission_without_the_acknowledgement():
    """PX4 holds actuator-set values in every mode; with COM_OBL_RC_ACT 7 a lost setpoint stream disarms it
    (commander failsafe: the offboard-loss action). The companion reads the parameter (PARAM_REQUEST_READ by
    name; PX4 answers INT32 bytewise) and drives OUT_PROFILE 2 without OUT_NOSTOP_OK."""
    pair = Pair(px4=True, params={"OUT_PROFILE": 2}, sim_params={"COM_OBL_RC_ACT": 7})
    pair.start(AUTO)
    assert pair.core.fc_offboard_loss == 7
    assert _obl_reads(pair) == 1  # answered at once: no retries
    assert "PX4 COM_OBL_RC_ACT 7: offboard loss disarms" in pair.texts()
    assert pair.run(5.0, until=lambda: pair.autopilot.mode == GUIDED), pair.texts()
    for _ in range(400):
        if "Restore reached" in pair.texts():
            break
        pair.run(1.0)
    assert "Restore reached" in pair.texts()
    assert len(_reached(pair)) == 3
    assert pair.autopilot.mode == GUIDED
    assert "Failsafe activated" not in pair.texts()


def test_px4_without_offboard_loss_disarm_does_not_drive_and_says_so_once_until_a_gcs_sets_it():
    """COM_OBL_RC_ACT 0 (PX4's default: Position mode, Hold without RC) leaves the last actuator-set thrust on
    if the companion dies: it does not take OFFBOARD, the outputs stay neutral, the operator is told once.
    A ground station's PARAM_SET through the companion changes it: PX4's PARAM_VALUE passes by, and the
    companion drives."""
    pair = Pair(px4=True, params={"OUT_PROFILE": 2}, sim_params={"COM_OBL_RC_ACT": 0})
    pair.start(AUTO)
    pair.run(8.0)
    assert pair.core.fc_offboard_loss == 0
    assert pair.texts().count(_OBL_TEXT) == 1
    assert pair.autopilot.mode == AUTO
    assert _state(pair) is Drive.IDLE
    assert _neutral(pair)
    assert not _setpoints(pair)
    reads = _obl_reads(pair)
    pair.gcs_send(mavlink.MAVLink_param_set_message(1, 1, b"COM_OBL_RC_ACT", _bytewise(7), 6))
    assert pair.run(5.0, until=lambda: pair.autopilot.mode == GUIDED), pair.texts()
    assert pair.run(2.0, until=lambda: _state(pair) is Drive.DRIVING)
    assert pair.core.fc_offboard_loss == 7
    assert _obl_reads(pair) == reads  # told by the PARAM_VALUE passing by, not asked again
    assert pair.texts().count(_OBL_TEXT) == 1


def test_px4_offboard_loss_is_read_again_after_an_fc_reboot():
    """A rebooted FC may hold another COM_OBL_RC_ACT (a parameter file changed): the companion reads it again
    and does not drive with 0."""
    pair = Pair(px4=True, params={"OUT_PROFILE": 2}, sim_params={"COM_OBL_RC_ACT": 7})
    pair.start(AUTO)
    assert pair.run(5.0, until=lambda: _state(pair) is Drive.DRIVING)
    mark = len(pair.fc_received)
    pair.reboot_fc()
    pair.autopilot.params.set("COM_OBL_RC_ACT", 0)
    pair.run(3.0)
    assert _obl_reads(pair, mark) >= 1
    assert pair.core.fc_offboard_loss == 0
    assert _OBL_TEXT in pair.texts()
    pair.start(AUTO)
    pair.run(5.0)
    assert _state(pair) is Drive.IDLE
    assert pair.autopilot.mode == AUTO


def test_px4_with_the_acknowledgement_drives_whatever_the_offboard_loss_action():
    """OUT_NOSTOP_OK 1 accepts the held thrust: COM_OBL_RC_ACT 0 is read but does not stop the companion."""
    pair = Pair(px4=True, params={"OUT_PROFILE": 2, "OUT_NOSTOP_OK": 1}, sim_params={"COM_OBL_RC_ACT": 0})
    pair.start(AUTO)
    assert pair.run(5.0, until=lambda: pair.autopilot.mode == GUIDED), pair.texts()
    assert pair.run(2.0, until=lambda: _state(pair) is Drive.DRIVING)
    assert not [t for t in pair.texts() if "COM_OBL_RC_ACT" in t]


def test_actuator_profile_on_an_ardupilot_fc_does_not_drive_without_the_acknowledgement():
    """ArduPilot has no COM_OBL_RC_ACT: OUT_PROFILE 2 without OUT_NOSTOP_OK does not drive there, and says so."""
    pair = Pair(params={"OUT_PROFILE": 2})
    pair.start(AUTO)
    pair.run(5.0)
    assert _state(pair) is Drive.IDLE
    assert pair.texts().count("OUT_PROFILE 2 needs a PX4 FC (or OUT_NOSTOP_OK 1): not driving") == 1
    assert not pair.of_type("PARAM_REQUEST_READ")


def test_px4_offboard_loss_values_are_decoded_bytewise_and_nonsense_is_unknown():
    """PX4 sends INT32 parameters with the int's bytes in the float field; a REAL32 is the float itself."""
    assert codec.param_int(codec.ParamValue("COM_OBL_RC_ACT", _bytewise(7), 6), bytewise=True) == 7
    assert codec.param_int(codec.ParamValue("COM_OBL_RC_ACT", 7.0, 9), bytewise=True) == 7
    assert codec.param_int(codec.ParamValue("COM_OBL_RC_ACT", math.nan, 9), bytewise=True) is None
    assert codec.param_int(codec.ParamValue("COM_OBL_RC_ACT", math.inf, 6), bytewise=False) is None
    assert codec.param_int(codec.ParamValue("COM_OBL_RC_ACT", 6.5, 6), bytewise=False) is None


def test_px4_offboard_loss_read_is_retried_a_bounded_number_of_times():
    """An FC that never answers: a few reads, one second apart, then "unknown" said once and no driving."""
    pair = Pair(px4=True, params={"OUT_PROFILE": 2}, sim_params={"COM_OBL_RC_ACT": 7})
    pair.drop_fc = lambda m: m.get_type() == "PARAM_VALUE"
    pair.run(15.0)
    assert _obl_reads(pair) == 5
    assert pair.core.fc_offboard_loss is None
    unknown = "PX4 COM_OBL_RC_ACT unknown: offboard loss leaves the thrust on; set it to 7 (Disarm) or OUT_NOSTOP_OK 1"
    assert pair.texts().count(unknown) == 1
    assert not pair.core.fc_stop_ok


# --- the companion keeps its own telemetry rates ---------------------------------------------------
def _gps_per_s(pair: Pair, seconds: float) -> tuple[float, float]:
    """GLOBAL_POSITION_INT per second reaching the companion, and reaching the ground station."""
    gcs_mark = len(pair.gcs_received)
    steps = pair.core.controller.steps
    pair.run(seconds)
    at_gcs = sum(1 for m in pair.gcs_received[gcs_mark:] if m.get_type() == "GLOBAL_POSITION_INT")
    return (pair.core.controller.steps - steps) / seconds, at_gcs / seconds


def test_a_slow_stream_request_from_a_gcs_keeps_the_control_rate_and_is_served_slower():
    """MAVProxy asks REQUEST_DATA_STREAM ALL at 4 Hz every 15 s; ArduPilot would apply it to the link the
    companion's telemetry comes on (per-link rates) and slow its control loop to 4 Hz."""
    pair = Pair(params={"COMP_CTRL_HZ": 10.0})
    pair.start(AUTO)
    pair.run(3.0)
    pair.gcs_send(mavlink.MAVLink_request_data_stream_message(1, 0, 0, 4, 1))
    pair.gcs_command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 33.0, 500_000.0)  # 2 Hz
    mark = len(pair.fc_received)
    control_hz, gcs_hz = _gps_per_s(pair, 10.0)
    assert not [m for m in pair.fc_received[mark:] if m.get_type() == "REQUEST_DATA_STREAM"]
    assert not [m for m in pair.of_type("COMMAND_LONG", mark) if m.command == 511 and m.param1 == 33.0]
    assert control_hz == pytest.approx(10.0, abs=0.5)
    assert gcs_hz == pytest.approx(2.0, abs=0.3)  # what that station asked for
    assert pair.core.control_rate_hz == pytest.approx(10.0, abs=0.5)
    values = [m for m in pair.gcs_received if m.get_type() == "NAMED_VALUE_FLOAT" and m.name == "CTRL_HZ"]
    assert values
    assert values[-1].value == pytest.approx(10.0, abs=0.5)


def test_a_faster_stream_request_passes_to_the_fc():
    pair = Pair(params={"COMP_CTRL_HZ": 10.0})
    pair.start(AUTO)
    pair.run(2.0)
    mark = len(pair.fc_received)
    pair.gcs_command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 33.0, 50_000.0)  # 20 Hz
    assert [m for m in pair.of_type("COMMAND_LONG", mark) if m.command == 511 and m.param1 == 33.0]


def test_a_control_rate_below_the_parameter_is_told():
    pair = Pair(params={"COMP_CTRL_HZ": 10.0})
    pair.start(AUTO)
    pair.run(3.0)
    count = {"n": 0}

    def three_of_four_lost(m):
        if m.get_type() != "GLOBAL_POSITION_INT":
            return False
        count["n"] += 1
        return count["n"] % 4 != 0

    pair.drop_fc = three_of_four_lost
    pair.run(4.0)
    assert pair.core.control_rate_hz < 5.0
    assert any(t.startswith("Control rate ") and t.endswith("< COMP_CTRL_HZ 10") for t in pair.texts())


def test_ftp_to_the_companion_is_refused_at_once():
    """MAVProxy fetches parameters by FTP first (OpenFileRO @PARAM/param.pck) and waits 11 s for an answer."""
    pair = Pair()
    pair.run(1.0)
    mark = len(pair.gcs_received)
    request = bytes((7, 0, 0, 4, 16, 0, 0, 0, 0, 0, 0, 0)) + b"@PARAM/param.pck"  # seq 7, OpenFileRO
    pair.gcs_send(mavlink.MAVLink_file_transfer_protocol_message(0, 1, 191, list(request) + [0] * (251 - len(request))))
    (reply,) = [m for m in pair.gcs_received[mark:] if m.get_type() == "FILE_TRANSFER_PROTOCOL"]
    payload = bytes(reply.payload)
    assert reply.get_srcComponent() == 191
    assert (payload[0] | payload[1] << 8, payload[3], payload[4], payload[5], payload[12]) == (8, 129, 1, 4, 10)


def test_a_bad_estimate_from_the_fc_goes_neutral_and_a_good_one_resumes():
    pair = Pair()
    pair.start(AUTO)
    pair.run(3.0)
    assert _state(pair) is Drive.DRIVING

    def ekf(flags: int) -> None:
        pair._from_fc([mavlink.MAVLink_ekf_status_report_message(flags, 0.1, 0.1, 0.1, 0.1, 0.1)])

    ekf(1 | 2 | 16 | 32768)  # GPS glitching
    pair.run(0.5)
    assert _state(pair) is Drive.POSITION_LOST
    assert _neutral(pair)
    assert any(t.startswith("Estimate bad (flags 0x8013)") for t in pair.texts())
    ekf(1 | 2 | 16)
    assert pair.run(1.0, until=lambda: _state(pair) is Drive.DRIVING)
    assert "Estimate good" in pair.texts()


def test_a_profile_without_an_fc_side_stop_needs_the_acknowledgement():
    """DO_SET_SERVO holds on the FC when the companion dies; RC override times out. (PX4's actuator set is
    checked at run time: the COM_OBL_RC_ACT tests above.)"""
    pair = Pair()
    assert pair.core.output_params.profile == 1  # the default: RC override, stopped by RC_OVERRIDE_TIME
    pair.run(1.0)
    mark = len(pair.gcs_received)
    pair.gcs_send(mavlink.MAVLink_param_set_message(1, 191, b"OUT_PROFILE", 0.0, 2))
    assert pair.core.output_params.profile == 1
    assert any("OUT_NOSTOP_OK" in t for t in pair.texts(mark))
    pair.gcs_send(mavlink.MAVLink_param_set_message(1, 191, b"OUT_NOSTOP_OK", 1.0, 2))
    pair.gcs_send(mavlink.MAVLink_param_set_message(1, 191, b"OUT_PROFILE", 0.0, 2))
    assert pair.core.output_params.profile == 0


def _internals_per_s(pair: Pair, seconds: float) -> tuple[float, float]:
    """U_NSB values per second of FC time: (reaching the ground station, queued for no link: the tlog's only)."""
    only_recorded: list[bytes] = []
    deliver = pair._deliver

    def spy(transmits: list[Transmit]) -> None:  # the frames no link receives, which the app records in the tlog
        only_recorded.extend(t.data for t in transmits if not t.links)
        deliver(transmits)

    pair._deliver = spy  # type: ignore[method-assign]
    mark = len(pair.gcs_received)
    pair.run(seconds)
    pair._deliver = deliver  # type: ignore[method-assign]
    parser = mavlink.MAVLink(None)
    recorded = [m for data in only_recorded for m in parser.parse_buffer(data) or []]
    at_gcs = [m for m in pair.gcs_received[mark:] if m.get_type() == "NAMED_VALUE_FLOAT" and m.name == "U_NSB"]
    tlog_only = [m for m in recorded if m.get_type() == "NAMED_VALUE_FLOAT" and m.name == "U_NSB"]
    return len(at_gcs) / seconds, len(tlog_only) / seconds


def test_internals_reach_the_ground_station_at_their_own_rate_and_the_tlog_at_every_period():
    """COMP_NVF_HZ sets the internals' rate (tlog, MQTT); COMP_NVF_GCS_HZ caps what the ground stations get."""
    pair = Pair(params={"COMP_CTRL_HZ": 10.0, "COMP_NVF_HZ": 10.0, "COMP_NVF_GCS_HZ": 2.0})
    pair.start(AUTO)
    pair.run(2.0)
    at_gcs, tlog_only = _internals_per_s(pair, 10.0)
    assert at_gcs == pytest.approx(2.0, abs=0.2)
    assert at_gcs + tlog_only == pytest.approx(10.0, abs=0.3)  # every period's internals are recorded

    pair = Pair(params={"COMP_CTRL_HZ": 10.0, "COMP_NVF_HZ": 10.0, "COMP_NVF_GCS_HZ": 0.0})
    pair.start(AUTO)
    pair.run(2.0)
    at_gcs, tlog_only = _internals_per_s(pair, 10.0)
    assert at_gcs == 0.0
    assert tlog_only == pytest.approx(10.0, abs=0.3)

    pair = Pair(params={"COMP_CTRL_HZ": 10.0, "COMP_NVF_HZ": 10.0, "COMP_NVF_GCS_HZ": 50.0})
    pair.start(AUTO)
    pair.run(2.0)
    at_gcs, tlog_only = _internals_per_s(pair, 10.0)
    assert at_gcs == pytest.approx(10.0, abs=0.3)  # never more than COMP_NVF_HZ
    assert tlog_only == 0.0


def test_an_upload_that_cancelled_the_sync_is_downloaded_when_it_ends_not_after_the_retry_wait():
    """nsb-run uploads the plan while the companion downloads the FC's (it has just connected): the FC
    cancels that download for the upload (MISSION_ACK 14). The upload's own MISSION_ACK ACCEPTED says the
    plan changed: the companion downloads it at once, without the 2 s a failed sync waits otherwise."""
    pair = Pair()

    def cancelled(m: Any) -> Any:  # the FC's answer to the first download: cancelled, as for an upload
        if m.get_type() == "MISSION_COUNT" and m.target_component == 191:
            pair.alter_fc = lambda m: m
            return mavlink.MAVLink_mission_ack_message(m.target_system, 191, 14, m.mission_type)
        return m

    pair.alter_fc = cancelled
    assert pair.run(10.0, until=lambda: any(t.startswith("Mission sync failed") for t in pair.texts()))
    assert pair.core.controller.mission is None
    mission = plan_items(SMALL / "mission.plan")[mavlink.MAV_MISSION_TYPE_MISSION]
    assert pair.upload(mavlink.MAV_MISSION_TYPE_MISSION, mission) == mavlink.MAV_MISSION_ACCEPTED
    uploaded = pair.t
    assert pair.run(1.5, until=lambda: pair.core.controller.mission is not None), pair.texts()
    assert pair.t - uploaded < 0.5  # a tick or two (TICK_S), not the retry's 2 s
