"""control_step: the contract of INTERFACES section A (invalid input, directives, memory helpers)."""

from __future__ import annotations

import math
import types
import typing

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from guidance import (
    NEUTRAL,
    CircleZone,
    Directive,
    EventKind,
    Mission,
    Phase,
    PolygonZone,
    Target,
    VesselState,
    control_step,
    initial_memory,
    pause_memory,
    restore_memory,
    skip_target,
)
from guidance.heading import maneuver
from guidance.nsb import compose
from guidance.supervisor import GoalMode, StationState, SupervisorMemory, station_keep, supervise
from guidance.tasks import tasks_for_zones

from .conftest import guidance_params

PARAMS = guidance_params()
MISSION = Mission(
    (Target(1, 30.0, 0.0), Target(2, 0.0, 30.0)),
    (
        CircleZone(15.0, 0.0, 5.0, name="rock"),
        PolygonZone(((-60.0, -60.0), (-60.0, 60.0), (60.0, 60.0), (60.0, -60.0)), True, "shore"),
    ),
    -10.0,
    0.0,
    mission_id=7,
)


def _state(t=0.0, n=0.0, e=0.0, *, vn=0.5, ve=0.0, psi=0.0, r=0.0):
    return VesselState(t, n, e, vn, ve, psi, r)


def test_none_and_nan_give_neutral_and_one_invalid_event():
    out = control_step(None, MISSION, PARAMS, initial_memory())
    assert out.command == NEUTRAL
    assert [e.kind for e in out.events] == [EventKind.INVALID_STATE]
    again = control_step(_state(n=math.nan), MISSION, PARAMS, out.memory)
    assert again.command == NEUTRAL
    assert again.events == ()  # the same episode: reported once
    valid = control_step(_state(t=1.0), MISSION, PARAMS, again.memory)
    assert valid.command != NEUTRAL
    bad = control_step(_state(t=2.0, r=math.inf), MISSION, PARAMS, valid.memory)
    assert [e.kind for e in bad.events] == [EventKind.INVALID_STATE]
    assert bad.memory.surge_integral_n == 0.0


def test_first_step_selects_nearest_and_moves_towards_it():
    out = control_step(_state(n=2.0, e=25.0), MISSION, PARAMS, initial_memory())
    assert out.memory.target_seq == 2
    assert [e.kind for e in out.events] == [EventKind.TARGET_SELECTED]
    assert out.internals.phase is Phase.TRANSIT
    assert out.internals.active_tasks == ("target",)
    assert out.internals.tasks_mask == 2
    assert out.internals.speed_desired_m_s == pytest.approx(math.hypot(0.2, 0.5))
    assert out.internals.distance_to_target_m == pytest.approx(math.hypot(2.0, 5.0))
    assert out.memory.surge_integral_n == 0.0  # dt = 0 on the first call


def test_dt_from_consecutive_states():
    params = guidance_params(NSB_BARRIER_K=0.0, NSB_LOOKAHEAD=0.0)  # dead ahead, no barrier shaping the course
    first = control_step(_state(t=10.0), MISSION, params, initial_memory())
    second = control_step(_state(t=10.5), MISSION, params, first.memory)
    error = second.internals.speed_error_m_s
    assert second.memory.surge_integral_n == pytest.approx(params.maneuvering.ki_surge * error * 0.5)


def test_stop_is_neutral_and_resets_integrators():
    memory = control_step(_state(t=0.0), MISSION, PARAMS, initial_memory()).memory
    memory = control_step(_state(t=1.0), MISSION, PARAMS, memory).memory
    assert memory.surge_integral_n != 0.0
    out = control_step(_state(t=2.0), MISSION, PARAMS, memory, Directive.STOP)
    assert out.command == NEUTRAL
    assert out.internals.phase is Phase.IDLE
    assert out.memory.surge_integral_n == 0.0
    assert out.memory.target_seq == memory.target_seq


def test_hold_keeps_the_point_where_it_began_and_return_goes_home():
    memory = control_step(_state(t=0.0, n=5.0, e=5.0), MISSION, PARAMS, initial_memory()).memory
    hold = control_step(_state(t=1.0, n=5.0, e=5.0), MISSION, PARAMS, memory, Directive.HOLD)
    assert hold.internals.phase is Phase.HOLDING
    assert "hold" in hold.internals.active_tasks
    moved = control_step(_state(t=2.0, n=5.0, e=9.0), MISSION, PARAMS, hold.memory, Directive.HOLD)
    assert moved.internals.course_desired_rad == pytest.approx(-math.pi / 2)  # back west to (5, 5)
    home = control_step(_state(t=3.0, n=5.0, e=9.0), MISSION, PARAMS, moved.memory, Directive.RETURN)
    assert home.internals.phase is Phase.RESTORE
    assert home.internals.distance_to_target_m == pytest.approx(math.hypot(15.0, 9.0))
    assert home.memory.visited == frozenset()


def test_skip_target_and_set_current_and_restore_memory():
    memory = control_step(_state(), MISSION, PARAMS, initial_memory()).memory
    assert memory.target_seq == 1
    skipped = skip_target(memory)
    out = control_step(_state(t=1.0), MISSION, PARAMS, skipped)
    assert next((e.kind, e.seq, e.detail) for e in out.events) == (EventKind.TARGET_SKIPPED, 1, "operator")
    assert out.memory.target_seq == 2
    assert out.memory.skipped == {1}
    back = control_step(_state(t=2.0), MISSION, PARAMS, skip_target(out.memory, 1))
    assert back.memory.target_seq == 1
    assert 1 not in back.memory.skipped
    restored = restore_memory([1], [])
    out = control_step(_state(t=3.0), MISSION, PARAMS, restored)
    assert out.memory.target_seq == 2
    assert out.memory.visited == {1}


def test_new_mission_id_starts_fresh():
    memory = control_step(_state(), MISSION, PARAMS, restore_memory([1])).memory
    assert memory.visited == {1}
    other = Mission(MISSION.targets, MISSION.zones, 0.0, 0.0, mission_id=8)
    assert control_step(_state(t=1.0), other, PARAMS, memory).memory.visited == frozenset()


def test_avoidance_events_with_hysteresis():
    # inside the rock's safety circle heading for target 1 behind it: avoidance (and escape) on
    memory = initial_memory()
    kinds: list[EventKind] = []
    for k in range(5):
        out = control_step(_state(t=k * 0.1, n=10.5, e=0.5), MISSION, PARAMS, memory)
        memory = out.memory
        kinds.extend(e.kind for e in out.events)
    assert EventKind.AVOIDANCE_ON in kinds
    assert kinds.count(EventKind.AVOIDANCE_ON) == 1
    # escaping round the rock (boundary following aims 1 m outside it, so the obstacle task itself
    # stays off while the boat leaves the zone): the escape counts as avoidance of that zone
    assert EventKind.ESCAPE_ON in kinds
    assert out.internals.tasks_mask & 16
    # out of the zone: AVOIDANCE_OFF only after the delay
    out = control_step(_state(t=1.0, n=0.0, e=20.0), MISSION, PARAMS, memory)
    assert EventKind.AVOIDANCE_OFF not in [e.kind for e in out.events]
    out = control_step(_state(t=3.0, n=0.0, e=20.0), MISSION, PARAMS, out.memory)
    assert EventKind.AVOIDANCE_OFF in [e.kind for e in out.events]


def test_tasks_mask_comes_from_the_tasks_kinds_not_their_names():
    # zones named like other tasks: the bitmask follows what each task is
    zones = (
        CircleZone(15.0, 0.0, 5.0, name="target"),
        PolygonZone(((-60.0, -60.0), (-60.0, 60.0), (60.0, 60.0), (60.0, -60.0)), True, "obstacle:x"),
    )
    mission = Mission((Target(1, 30.0, 0.0),), zones, -10.0, 0.0, mission_id=3)
    params = guidance_params(SUP_ROUTE=0)
    inside_rock = control_step(_state(n=11.0, e=0.5), mission, params, initial_memory())
    assert inside_rock.internals.active_tasks[0] == "obstacle:target"
    assert inside_rock.internals.tasks_mask & 1
    near_shore = control_step(_state(n=0.0, e=57.0, vn=0.0, ve=0.5), mission, params, initial_memory())
    assert "keep_inside:obstacle:x" in near_shore.internals.active_tasks
    assert near_shore.internals.tasks_mask == 4 | 2
    open_water = control_step(_state(n=-20.0, e=-20.0), mission, params, initial_memory())
    assert open_water.internals.tasks_mask == 2


@settings(derandomize=True, max_examples=200)
@given(
    st.lists(
        st.tuples(
            st.floats(allow_nan=True, allow_infinity=True, width=32),
            st.floats(-80.0, 80.0),
            st.floats(-80.0, 80.0),
            st.floats(-3.0, 3.0),
            st.floats(-3.0, 3.0),
            st.floats(-10.0, 10.0),
            st.floats(allow_nan=True, allow_infinity=True, width=32),
        ),
        min_size=1,
        max_size=6,
    ),
    st.sampled_from(list(Directive)),
)
def test_never_a_nan_command(states, directive):
    memory = initial_memory()
    for t, n, e, vn, ve, psi, r in states:
        out = control_step(VesselState(t, n, e, vn, ve, psi, r), MISSION, PARAMS, memory, directive)
        memory = out.memory
        cmd = out.command
        assert all(math.isfinite(x) for x in (cmd.thrust_left_n, cmd.thrust_right_n, cmd.rudder_rad))
        assert -PARAMS.maneuvering.thrust_reverse_max_n <= cmd.thrust_left_n <= PARAMS.maneuvering.thrust_forward_max_n
        assert abs(cmd.rudder_rad) <= PARAMS.maneuvering.rudder_max_rad
        assert out.internals.speed_desired_m_s <= PARAMS.nsb.max_speed_m_s + 1e-9
        assert math.isfinite(out.internals.distance_to_target_m)


def test_pause_memory_forgets_the_hold_point_and_the_clocks_but_keeps_the_progress():
    mission = Mission((Target(1, 50.0, 0.0), Target(2, 80.0, 0.0)), (), 0.0, 0.0, mission_id=9)
    memory = restore_memory({5})
    for k in range(5):  # HOLD at the origin
        memory = control_step(_state(k * 0.1, vn=0.0), mission, PARAMS, memory, Directive.HOLD).memory
    assert memory.hold_station is not None
    for k in range(5):  # RUN: a target, a stall clock, an integrator
        memory = control_step(_state(1.0 + k * 0.1), mission, PARAMS, memory, Directive.RUN).memory
    assert memory.supervisor.progress is not None
    assert memory.surge_integral_n != 0.0
    paused = pause_memory(memory)
    assert paused.hold_station is None
    assert paused.supervisor.progress is None
    assert paused.surge_integral_n == 0.0
    assert paused.last_time_s is None
    assert paused.escape is None
    assert (paused.visited, paused.skipped, paused.target_seq) == (frozenset({5}), frozenset(), 1)
    assert paused.mission_id == 9


def test_hold_after_a_pause_holds_where_the_new_hold_begins():
    mission = Mission((Target(1, 50.0, 0.0),), (), 0.0, 0.0, mission_id=7)
    memory = initial_memory()
    for k in range(5):
        memory = control_step(_state(k * 0.1, vn=0.0), mission, PARAMS, memory, Directive.HOLD).memory
    # idle (MANUAL) for two minutes while the operator drives the boat 200 m east, then HOLD again
    out = control_step(_state(120.0, 0.0, 200.0, vn=0.0), mission, PARAMS, pause_memory(memory), Directive.HOLD)
    assert out.memory.hold_station is not None
    assert (out.memory.hold_station.north_m, out.memory.hold_station.east_m) == (0.0, 200.0)
    assert out.internals.distance_to_target_m == pytest.approx(0.0)


def test_run_after_a_long_pause_does_not_skip_the_target():
    mission = Mission((Target(1, 50.0, 0.0), Target(2, 80.0, 0.0)), (), 0.0, 0.0, mission_id=7)
    memory = initial_memory()
    for k in range(5):
        memory = control_step(_state(k * 0.1), mission, PARAMS, memory, Directive.RUN).memory
    memory = pause_memory(memory)  # idle far longer than SUP_STALL_TIME
    for k in range(3):
        out = control_step(_state(400.0 + k * 0.1, 1.0), mission, PARAMS, memory, Directive.RUN)
        memory = out.memory
        assert EventKind.TARGET_SKIPPED not in [e.kind for e in out.events]
    assert memory.target_seq == 1
    assert memory.skipped == frozenset()


def test_pause_during_an_escape_reports_escape_off():
    memory = initial_memory()
    memory = type(memory)(memory.supervisor, 1.0, 3.0, type(memory.avoidance)(escape=object()), memory.context)  # type: ignore[arg-type]
    out = control_step(_state(2.0), MISSION, PARAMS, pause_memory(memory))
    assert (EventKind.ESCAPE_OFF, "paused") in [(e.kind, e.detail) for e in out.events]


def test_zone_entered_is_reported_once_per_entry_and_rearmed_outside():
    params = guidance_params(SUP_ZONE_WARN=1.0, SUP_ROUTE=0)
    memory = initial_memory()

    def at(t, north):
        nonlocal memory
        out = control_step(VesselState(t, north, 0.0, 0.0, 0.0, 0.0, 0.0), MISSION, params, memory)
        memory = out.memory
        return [e for e in out.events if e.kind is EventKind.ZONE_ENTERED]

    assert not at(0.0, 10.5)  # 0.5 m inside the rock's 5 m zone: within SUP_ZONE_WARN
    entered = at(0.1, 12.0)  # 2 m inside
    assert len(entered) == 1
    assert entered[0].detail == "2.0 m inside rock"
    assert not at(0.2, 13.0)  # still inside: said once
    assert not at(0.3, -5.0)  # out (far): re-armed
    assert len(at(0.4, 12.5)) == 1
    outside_fence = at(0.5, 0.0)  # back out of the rock first
    assert not outside_fence
    beyond = [e for e in (at(0.6, 0.0) + at(0.7, -62.0)) if "shore" in e.detail]
    assert beyond
    assert beyond[0].detail == "2.0 m outside shore"


def test_a_big_turn_near_a_zone_goes_the_side_that_turns_away_from_it():
    """Heading south-west past a zone on its west side, asked to go north: turn east (port), not through it."""
    zone = CircleZone(0.0, -11.0, 6.0, name="rock")  # its edge 5 m west of the boat
    mission = Mission((Target(1, 40.0, 0.0),), (zone,), 0.0, 0.0, mission_id=9)
    params = guidance_params(SUP_ROUTE=0)
    v = 0.8
    chi = math.radians(-135.0)  # south-west, closing on the zone
    state = VesselState(0.0, 0.0, 0.0, v * math.cos(chi), v * math.sin(chi), chi, 0.0)
    out = control_step(state, mission, params, initial_memory())
    assert out.internals.heading_error_rad < 0.0  # turning port (anticlockwise) although starboard is shorter
    assert out.command.rudder_rad < 0.0
    # the same turn in open water goes the shorter way
    far = Mission((Target(1, 40.0, 0.0),), (), 0.0, 0.0, mission_id=9)
    assert control_step(state, far, params, initial_memory()).internals.heading_error_rad > 0.0
    # maneuver's own rule: only turns of more than 90 deg are forced
    m = params.maneuvering
    small = maneuver(0.0, 1.0, 0.0, 0.0, 0.0, 1.0, math.radians(60.0), m, 0.1, False, -1.0)
    assert small.heading_error_rad == pytest.approx(math.radians(60.0))
    big = maneuver(0.0, 1.0, 0.0, 0.0, 0.0, 1.0, math.radians(120.0), m, 0.1, False, -1.0)
    assert big.heading_error_rad == pytest.approx(math.radians(120.0) - 2.0 * math.pi)


def _check_record(record):
    """Every field there and of its annotated type (guidance._records.new_record does not check them)."""
    hints = typing.get_type_hints(type(record))
    assert len(record) == len(hints) == len(type(record)._fields)
    for name, value in zip(type(record)._fields, record, strict=True):
        hint = hints[name]
        allowed = typing.get_args(hint) if isinstance(hint, types.UnionType) else (hint,)
        allowed = tuple(typing.get_origin(a) or a for a in allowed)
        allowed = tuple(type(None) if a is None else a for a in allowed)
        assert isinstance(value, allowed), (type(record).__name__, name, value, hint)
        if isinstance(value, bool):
            assert bool in allowed, (type(record).__name__, name, value)


def test_the_records_built_on_the_hot_path_are_whole_and_typed():
    params = guidance_params(SUP_ROUTE=0)
    memory = initial_memory()
    outs = []
    path = [(k * 0.1, 10.5 + 0.05 * k, 0.5, Directive.RUN) for k in range(30)]  # inside the rock, escaping
    path += [(3.0 + k * 0.1, -20.0, -20.0, Directive.RUN) for k in range(5)]  # open water
    path += [(4.0 + k * 0.1, -20.0, -20.0 + 0.01 * k, Directive.HOLD) for k in range(40)]  # holding: drift
    path += [(8.0 + k * 0.1, -14.0, 0.0, Directive.RETURN) for k in range(5)]  # station keeping drive-back
    for t, n, e, directive in path:
        out = control_step(_state(t, n, e), MISSION, params, memory, directive)
        memory = out.memory
        outs.append(out)
    modes = set()
    for out in outs:
        for record in (out, out.command, out.memory, out.internals, out.memory.avoidance):
            _check_record(record)
        modes.add(out.internals.phase)
    assert modes == {Phase.TRANSIT, Phase.HOLDING, Phase.RESTORE}
    m = PARAMS.maneuvering
    for hold in (False, True):
        _check_record(maneuver(1.0, 0.5, 0.1, 0.2, 0.01, 0.8, 0.3, m, 0.1, hold, 0.0))
    zone = tasks_for_zones(MISSION.zones, PARAMS.nsb)
    for task in zone:
        _check_record(task.constraint(14.0, 30.0, 0.3, 0.1))
        near = task.constraint_if_near(55.0, 1.0, 0.3, 0.1) or task.constraint_if_near(11.0, 0.0, 0.3, 0.1)
        assert near is not None
        _check_record(near)
        _check_record(compose([near], 0.5, 0.5, 1.0))
    _check_record(compose([], 0.5, 0.5, 1.0))
    sup = params.supervisor
    _, goal, _, _ = supervise(SupervisorMemory(), MISSION, zone, 0.0, 0.0, 0.0, 0.0, 0.0, 0.1, sup)
    _check_record(goal)
    assert (goal.mode, goal.min_speed_m_s, goal.heading_rad) == (GoalMode.TARGET, 0.0, None)
    station = StationState(0.0, 0.0, drifting=True, drift_n_m_s=0.1)
    for north in (0.1, 3.0):
        _, goal = station_keep(
            station, north_m=north, east_m=0.0, velocity_n_m_s=0.1, velocity_e_m_s=0.0, time_s=1.0, dt_s=0.1, params=sup
        )
        _check_record(goal)
