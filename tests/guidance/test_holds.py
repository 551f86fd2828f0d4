"""Hold times at targets (NAV_WAYPOINT / LOITER_TIME param1, LOITER_UNLIM) and the operator's go-to point.

The supervisor is pure: these tests teleport the boat and step the clock. What is asserted is the
behaviour a Rover user expects from the same plan in AUTO (``ModeAuto::verify_nav_wp``: the loiter time
counts from arrival at the waypoint; ``verify_loiter_unlimited`` never completes), with the targets in the
companion's own order.
"""

from __future__ import annotations

import math

from guidance.memory import goto_point, initial_memory, pause_memory, resume_mission, skip_target
from guidance.supervisor import GoalMode, SupervisorMemory, select_target, supervise
from guidance.tasks import tasks_for_zones
from guidance.types import EventKind, Mission, Phase, Target

from .conftest import guidance_params

PARAMS = guidance_params()
SUP = PARAMS.supervisor


def _run(memory, mission, north, east, time_s):
    return supervise(
        memory,
        mission,
        tasks_for_zones(mission.zones, PARAMS.nsb),
        north_m=north,
        east_m=east,
        velocity_n_m_s=0.0,
        velocity_e_m_s=0.0,
        time_s=time_s,
        dt_s=0.1,
        params=SUP,
    )


def _kinds(events):
    return [(e.kind, e.seq) for e in events]


def test_waypoint_hold_keeps_station_that_long_then_counts_as_visited():
    mission = Mission((Target(1, 10.0, 0.0, 0.0, 5.0), Target(2, 30.0, 0.0)), (), 0.0, 0.0)
    memory, goal, phase, events = _run(SupervisorMemory(), mission, 0.0, 0.0, 0.0)
    assert (goal.mode, goal.target.seq, phase) == (GoalMode.TARGET, 1, Phase.TRANSIT)
    memory, goal, phase, events = _run(memory, mission, 10.0, 0.5, 10.0)  # arrived
    assert (EventKind.HOLD_STARTED, 1) in _kinds(events)
    assert goal.mode in (GoalMode.STATION, GoalMode.DRIFT)
    assert (goal.north_m, goal.east_m) == (10.0, 0.0)
    assert phase is Phase.HOLDING
    assert 1 not in memory.visited
    # drifting 6 m off the point meanwhile does not restart the clock, nor count as visited
    memory, goal, phase, events = _run(memory, mission, 16.0, 0.0, 14.9)
    assert goal.mode is GoalMode.STATION
    assert 1 not in memory.visited
    assert not events
    memory, goal, phase, events = _run(memory, mission, 10.0, 0.0, 15.0)
    assert (EventKind.TARGET_REACHED, 1) in _kinds(events)
    assert 1 in memory.visited
    assert (goal.mode, goal.target.seq) == (GoalMode.TARGET, 2)
    assert memory.hold_since_s is None


def test_no_stall_skip_while_holding():
    mission = Mission((Target(1, 0.0, 0.0, 0.0, 10.0 * SUP.stall_time_s),), (), 50.0, 0.0)
    memory, _, _, _ = _run(SupervisorMemory(), mission, 0.0, 0.0, 0.0)
    memory, _goal, phase, events = _run(memory, mission, 0.0, 0.0, 5.0 * SUP.stall_time_s)
    assert not events
    assert phase is Phase.HOLDING
    assert not memory.skipped


def test_loiter_unlimited_is_selected_last_and_held_for_good():
    forever = Target(1, 1.0, 0.0, 0.0, math.inf)
    far = Target(2, 40.0, 0.0)
    assert select_target((forever, far), frozenset(), 0.0, 0.0, 0) is far  # nearer, yet last
    assert select_target((forever, far), frozenset(), 0.0, 0.0, 1) is far  # lower seq, yet last
    mission = Mission((forever, far), (), -20.0, 0.0)
    memory, goal, _, _ = _run(SupervisorMemory(), mission, 0.0, 0.0, 0.0)
    assert goal.target.seq == 2
    memory, goal, _, events = _run(memory, mission, 40.0, 0.0, 30.0)
    assert (EventKind.TARGET_REACHED, 2) in _kinds(events)
    assert goal.target.seq == 1
    memory, goal, phase, events = _run(memory, mission, 1.0, 0.0, 60.0)
    assert _kinds(events)[0] == (EventKind.HOLD_STARTED, 1)
    assert events[0].detail == "unlimited"
    for t in (1e3, 1e5, 1e7):
        memory, goal, phase, events = _run(memory, mission, 1.0, 0.0, t)
        assert (goal.north_m, goal.east_m, phase) == (1.0, 0.0, Phase.HOLDING)
        assert not events
        assert not memory.all_done


def test_plans_without_holds_are_unchanged():
    """A target without a hold time is visited on arrival, as before (no HOLD_STARTED, no hold memory)."""
    mission = Mission((Target(1, 10.0, 0.0), Target(2, 20.0, 0.0)), (), 0.0, 0.0)
    memory, *_ = _run(SupervisorMemory(), mission, 0.0, 0.0, 0.0)
    memory, _goal, phase, events = _run(memory, mission, 10.0, 0.0, 5.0)
    assert _kinds(events) == [(EventKind.TARGET_REACHED, 1), (EventKind.TARGET_SELECTED, 2)]
    assert memory.hold_since_s is None
    assert phase is Phase.TRANSIT


def test_pause_restarts_a_hold_and_skip_drops_it():
    mission = Mission((Target(1, 0.0, 0.0, 0.0, 20.0), Target(2, 30.0, 0.0)), (), 0.0, 0.0)
    memory = initial_memory()
    sup, *_ = _run(memory.supervisor, mission, 0.0, 0.0, 0.0)
    assert sup.hold_since_s == 0.0
    paused = pause_memory(memory._replace(supervisor=sup))
    assert paused.supervisor.hold_since_s is None
    assert paused.supervisor.target_seq == 1
    sup2, _, _, events = _run(paused.supervisor, mission, 0.0, 0.0, 15.0)
    assert (EventKind.HOLD_STARTED, 1) in _kinds(events)
    assert sup2.hold_since_s == 15.0
    skipped = skip_target(memory._replace(supervisor=sup2))
    assert skipped.supervisor.hold_since_s is None
    assert 1 in skipped.skipped


def test_goto_point_is_flown_to_and_kept_until_the_mission_resumes():
    mission = Mission((Target(1, 10.0, 0.0), Target(2, 30.0, 0.0)), (), 0.0, 0.0)
    memory = initial_memory()
    sup, goal, _, _ = _run(memory.supervisor, mission, 0.0, 0.0, 0.0)
    assert goal.target.seq == 1
    going = goto_point(memory._replace(supervisor=sup), -25.0, 5.0)
    sup, goal, phase, events = _run(going.supervisor, mission, 0.0, 0.0, 1.0)
    assert (goal.mode, goal.north_m, goal.east_m, phase) == (GoalMode.STATION, -25.0, 5.0, Phase.GOTO)
    # passing right over target 1 on the way does not visit it: the targets wait
    sup, goal, phase, events = _run(sup, mission, 10.0, 0.0, 2.0)
    assert not events
    assert 1 not in sup.visited
    assert phase is Phase.GOTO
    t = 10.0
    reached = []
    while t < 10.0 + SUP.hold_time_s + 1.0:
        sup, goal, phase, events = _run(sup, mission, -25.0, 5.0, t)
        reached += [e.kind for e in events]
        t += 0.5
    assert reached == [EventKind.GOTO_REACHED]
    assert phase is Phase.GOTO
    assert pause_memory(going._replace(supervisor=sup)).supervisor.goto_ne == (-25.0, 5.0)  # kept over a pause
    resumed = resume_mission(going._replace(supervisor=sup))
    sup, goal, phase, events = _run(resumed.supervisor, mission, -25.0, 5.0, t)
    assert (goal.mode, goal.target.seq, phase) == (GoalMode.TARGET, 1, Phase.TRANSIT)
    # a set-current by the operator ends a go-to too
    assert skip_target(going, 2).supervisor.goto_ne is None
