"""Supervisor: nearest unvisited / mission order, acceptance, unreachable and stalled targets, restore."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from guidance.supervisor import (
    GoalMode,
    StationState,
    SupervisorMemory,
    accept_radius_m,
    select_target,
    station_keep,
    supervise,
    unreachable_reason,
)
from guidance.tasks import tasks_for_zones
from guidance.types import CircleZone, Event, EventKind, Mission, Phase, PolygonZone, Target

from .conftest import guidance_params
from .oracle import supervise_reference

PARAMS = guidance_params()
SUP = PARAMS.supervisor


def _run(memory, mission, north, east, time_s, *, params=SUP, **kw):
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
        params=params,
        **kw,
    )


def _seq(target: Target | None) -> int | None:
    return None if target is None else target.seq


def test_select_nearest_and_mission_order():
    targets = (Target(3, 10.0, 0.0), Target(1, 0.0, 5.0), Target(2, -3.0, 0.0))
    assert _seq(select_target(targets, frozenset(), 0.0, 0.0, 0)) == 2
    assert _seq(select_target(targets, frozenset({2}), 0.0, 0.0, 0)) == 1
    assert _seq(select_target(targets, frozenset(), 0.0, 0.0, 1)) == 1
    assert select_target(targets, frozenset({1, 2, 3}), 0.0, 0.0, 0) is None
    tie = (Target(5, 1.0, 0.0), Target(4, -1.0, 0.0))
    assert _seq(select_target(tie, frozenset(), 0.0, 0.0, 0)) == 4


def test_accept_radius_default_and_per_item():
    assert accept_radius_m(Target(1, 0.0, 0.0, 0.0), SUP) == SUP.reach_radius_m == 1.5
    assert accept_radius_m(Target(1, 0.0, 0.0, 4.0), SUP) == 4.0


points = st.tuples(st.floats(-50.0, 50.0), st.floats(-50.0, 50.0))


@settings(derandomize=True, max_examples=60)
@given(st.lists(points, min_size=1, max_size=8, unique=True), points)
def test_never_revisits_and_always_picks_nearest_unvisited(positions, start):
    """Teleport the boat onto each selected target: every pick is the nearest unvisited, none twice."""
    targets = tuple(Target(i, n, e) for i, (n, e) in enumerate(positions))
    mission = Mission(targets, (), 0.0, 0.0)
    memory = SupervisorMemory()
    here = start
    reached: list[int] = []
    for step in range(2 * len(targets) + 2):
        memory, goal, _, events = _run(memory, mission, here[0], here[1], float(step))
        reached.extend(e.seq for e in events if e.kind is EventKind.TARGET_REACHED)
        if goal.mode is not GoalMode.TARGET:
            break
        done = memory.visited | memory.skipped
        remaining = [t for t in targets if t.seq not in done or t.seq == goal.target.seq]
        nearest = min(math.hypot(t.north_m - here[0], t.east_m - here[1]) for t in remaining)
        assert goal.distance_m == pytest.approx(nearest)
        assert goal.target.seq not in memory.visited
        here = (goal.target.north_m, goal.target.east_m)
    assert len(reached) == len(set(reached))
    assert set(reached) | memory.skipped == {t.seq for t in targets}


def test_target_inside_exclusion_zone_is_skipped_with_reason():
    mission = Mission(
        (Target(1, 20.0, 0.0), Target(2, 0.0, 30.0), Target(3, 0.0, 99.0)),
        (
            CircleZone(20.0, 0.0, 5.0, name="rock"),
            PolygonZone(((-60.0, -60.0), (-60.0, 60.0), (60.0, 60.0), (60.0, -60.0)), True, "shore"),
        ),
        0.0,
        0.0,
    )
    _, goal, phase, events = _run(SupervisorMemory(), mission, 0.0, 0.0, 0.0)
    skipped = [e for e in events if e.kind is EventKind.TARGET_SKIPPED]
    assert [(e.seq, e.detail) for e in skipped] == [(1, "inside exclusion zone rock")]
    assert goal.target.seq == 2
    assert phase is Phase.TRANSIT
    tasks = tasks_for_zones(mission.zones, PARAMS.nsb)
    assert unreachable_reason(Target(3, 0.0, 99.0), tasks, 1.5) == "outside inclusion zone shore"
    # within the shore margin, not outside the fence: reachable (guidance shrinks the margin for it)
    assert unreachable_reason(Target(4, 0.0, 58.0), tasks, 0.5) is None
    # within an exclusion zone's buffer (NSB_ZONE_BUF) but outside the zone: reachable too
    assert unreachable_reason(Target(5, 26.0, 0.0), tasks, 0.5) is None
    assert unreachable_reason(Target(4, 0.0, 58.0), tasks, 1.5) is None


def test_stalled_target_is_skipped_after_stall_time_and_never_chased_again():
    mission = Mission((Target(1, 100.0, 0.0), Target(2, -10.0, 0.0)), (), 0.0, 0.0)
    memory, goal, _, _ = _run(SupervisorMemory(), mission, 50.0, 0.0, 0.0)
    assert goal.target.seq == 1
    t = 0.0
    events: tuple[Event, ...] = ()
    while t < SUP.stall_time_s + 1.0 and not events:
        t += 1.0
        memory, goal, _, events = _run(memory, mission, 50.5, 0.0, t)  # not getting closer
        events = tuple(e for e in events if e.kind is EventKind.TARGET_SKIPPED)
    assert [e.seq for e in events] == [1]
    assert t == pytest.approx(SUP.stall_time_s + 1.0)
    assert "no progress" in events[0].detail
    assert goal.target.seq == 2
    assert 1 in memory.skipped


def test_progress_resets_the_stall_clock():
    mission = Mission((Target(1, 1000.0, 0.0),), (), 0.0, 0.0)
    memory, *_ = _run(SupervisorMemory(), mission, 0.0, 0.0, 0.0)
    for k in range(1, 400):  # 3 m closer every 10 s: never stalled
        memory, _, _, events = _run(memory, mission, 0.3 * k, 0.0, float(k))
        assert not any(e.kind is EventKind.TARGET_SKIPPED for e in events)


def test_all_done_then_restore_and_hold_reports_once():
    mission = Mission((Target(1, 0.0, 0.0),), (), 30.0, 0.0)
    memory, goal, phase, events = _run(SupervisorMemory(), mission, 0.5, 0.0, 0.0)
    kinds = [e.kind for e in events]
    assert kinds == [EventKind.TARGET_REACHED, EventKind.ALL_TARGETS_DONE]
    assert goal.mode is GoalMode.STATION
    assert phase is Phase.RESTORE
    assert goal.min_speed_m_s == SUP.hold_speed_m_s
    reached: list[Event] = []
    for k in range(1, 400):
        memory, goal, phase, events = _run(memory, mission, 30.2, 0.0, k * 0.1)
        reached.extend(e for e in events if e.kind is EventKind.RESTORE_REACHED)
        assert not any(e.kind is EventKind.ALL_TARGETS_DONE for e in events)
    assert phase is Phase.HOLDING
    assert len(reached) == 1
    assert reached[0].time_s == pytest.approx(0.1 + SUP.hold_time_s, abs=0.11)


def test_return_goes_home_without_touching_targets():
    mission = Mission((Target(1, 50.0, 0.0),), (), -20.0, 5.0)
    memory, goal, phase, events = _run(SupervisorMemory(), mission, 0.0, 0.0, 0.0, go_home=True)
    assert (goal.north_m, goal.east_m) == (-20.0, 5.0)
    assert phase is Phase.RESTORE
    assert not events
    assert memory.target_seq is None


def test_station_keeping_drifts_bow_into_the_drift_and_drives_back():
    station = StationState(0.0, 0.0)
    station, goal = station_keep(
        station, north_m=0.1, east_m=0.0, velocity_n_m_s=0.0, velocity_e_m_s=0.0, time_s=0.0, dt_s=0.1, params=SUP
    )
    assert goal.mode is GoalMode.DRIFT
    assert goal.heading_rad is None
    for k in range(200):  # drifting east at 0.1 m/s, still inside 0.6 R
        station, goal = station_keep(
            station,
            north_m=0.1,
            east_m=0.0,
            velocity_n_m_s=0.0,
            velocity_e_m_s=0.1,
            time_s=k * 0.1,
            dt_s=0.1,
            params=SUP,
        )
    assert goal.mode is GoalMode.DRIFT
    assert goal.heading_rad == pytest.approx(-math.pi / 2)  # bow west, into a drift towards the east
    station, goal = station_keep(
        station, north_m=0.0, east_m=2.0, velocity_n_m_s=0.0, velocity_e_m_s=0.1, time_s=21.0, dt_s=0.1, params=SUP
    )
    assert goal.mode is GoalMode.STATION  # beyond 0.6 R: drive back


_coord = st.floats(-40.0, 40.0)


@settings(derandomize=True, max_examples=150, deadline=None)
@given(
    st.lists(st.tuples(_coord, _coord, st.sampled_from([0.0, 0.0, 2.0])), min_size=1, max_size=5),
    st.lists(
        st.tuples(_coord, _coord, st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), st.floats(0.0, 30.0), st.booleans()),
        min_size=1,
        max_size=25,
    ),
    st.sampled_from([0, 1]),
    st.booleans(),
)
def test_supervise_equals_the_plain_rules(targets, path, order, with_zones):
    """The fast supervisor (inlined checks, records reused) against ``oracle.supervise_reference``."""
    zones = (CircleZone(10.0, 10.0, 6.0, name="rock"), CircleZone(-20.0, 0.0, 8.0, name="isle")) if with_zones else ()
    mission = Mission(
        tuple(Target(seq, n, e, radius) for seq, (n, e, radius) in enumerate(targets, start=1)),
        zones,
        -30.0,
        -30.0,
    )
    tasks = tasks_for_zones(zones, PARAMS.nsb)
    params = guidance_params(SUP_ORDER=order, SUP_STALL_TIME=20.0, SUP_HOLD_TIME=2.0).supervisor
    fast = slow = SupervisorMemory()
    time_s = 0.0
    # the walk heads for the point now and then, so that some targets are reached and the restore point is kept
    for north, east, vn, ve, dt, home in path:
        time_s += dt
        kw = {"north_m": north, "east_m": east, "velocity_n_m_s": vn, "velocity_e_m_s": ve, "time_s": time_s}
        kw |= {"dt_s": dt, "params": params, "go_home": home and dt > 25.0}
        if dt < 10.0:  # to the target, or to the restore point once there is none
            goal_ne = (fast.target.north_m, fast.target.east_m) if fast.target is not None else (-30.0, -30.0)
            kw["north_m"], kw["east_m"] = goal_ne[0] + 0.5, goal_ne[1]
        fast, goal, phase, events = supervise(fast, mission, tasks, **kw)
        slow, goal_ref, phase_ref, events_ref = supervise_reference(slow, mission, tasks, **kw)
        assert (fast, goal, phase, events) == (slow, goal_ref, phase_ref, events_ref)
