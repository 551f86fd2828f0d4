"""Closed loop on the simulator's vessel dynamics: guidance at 10 Hz on the QBoat-I, Echo Park wind and noisy sensors.

The loop is ``scripts/dynamic_echo_park.py`` (no MAVLink): the flight controller's fused estimate, compass and
gyro in, ``Boat.set_thrust`` out. A short part of the mission runs in every test pass; the whole mission is
marked slow.
"""

from __future__ import annotations

import math

import pytest

from guidance import EventKind

from .conftest import guidance_params, load_script

dyn = load_script("dynamic_echo_park")


@pytest.fixture(scope="module")
def echo_park() -> tuple[object, object, object]:
    world, layout, mission = dyn.echo_park()
    return world, layout, mission


@pytest.mark.parametrize("seed", [2009, 7])
def test_first_targets_on_the_dynamics_no_contact_good_tracking(echo_park, seed):
    world, _layout, mission = echo_park
    params = guidance_params()
    run = dyn.run_dynamic(world, mission, params, seed, max_time_s=400.0, stop_after_reached=5)
    assert len(run.memory.visited) == 5, [(e.kind, e.seq, e.detail) for e in run.events]
    assert not run.memory.skipped
    assert run.contact is None
    assert run.min_clearance_m > 0.0
    assert not run.nan_command
    track = run.tracking()
    # no limit cycle and small overshoot: a course error of a few degrees in gusts and sensor noise
    # (7 deg: the barrier ahead of each zone and the route's corners step chi_NSB more often than the
    # paper's straight legs did; the paper's set-up measures 5.7 deg on this stretch, the full one 6.3)
    assert track["course_err_rms_deg"] < 7.0, track
    assert track["overshoot_deg"] < 20.0, track
    # the surge PI holds U_NSB (the cos^4-shaped integrator does not wind up in the turns); measured 0.932 and
    # 0.944 for seeds 2009 and 7 with the sensor noise drawn per call, 0.920 and 0.929 with the noise drawn
    # per sample time (the same statistics, another realization): the bound leaves room for the gusts
    assert 0.90 < track["speed_ratio"] < 1.05, track
    assert all(abs(s.rudder_rad) <= params.maneuvering.rudder_max_rad + 1e-12 for s in run.samples)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [2009, 1, 2])
def test_whole_echo_park_mission_on_the_dynamics(echo_park, seed):
    world, _layout, mission = echo_park
    params = guidance_params()
    run = dyn.run_dynamic(world, mission, params, seed)
    assert len(run.memory.visited) == 22, [(e.kind, e.seq, e.detail) for e in run.events]
    assert len(run.kinds(EventKind.TARGET_REACHED)) == 22
    assert run.contact is None
    assert run.min_clearance_m > 0.0
    assert run.restore_reached
    # held within the station-keeping radius (by the flight controller's estimate) for a minute
    assert run.max_hold_distance_m <= params.supervisor.hold_radius_m
    assert math.isfinite(run.mission_time_s)
    # the blocked-passage rule: no squeezing between the fountain zone and the east shore margin
    # (plain NSB went 4-6 m into both there); what is left is the turning radius at a zone's edge
    assert run.max_est_penetration_m < 3.5, (run.max_est_penetration_m, run.max_est_penetration_zone)


@pytest.mark.parametrize(
    ("current", "wind"), [((0.3, 90.0), (0.0, 0.0, 0.0)), ((0.0, 0.0), (2.5, 4.5, 90.0))], ids=["current", "wind"]
)
def test_course_over_ground_is_made_good_with_the_crab_angle_in_beam_current_and_wind(echo_park, current, wind):
    """The heading autopilot steers the course over ground, so the bow takes the crab angle drift asks for.

    A 500 m leg north with a 0.3 m/s current (or 2.5 m/s wind gusting 4.5) from the beam: after the start,
    the course made good stays on chi_NSB (no steady error), while the heading is offset from it by the
    crab angle (in current about asin(0.3 / 1.0), 17 deg).
    """
    from dataclasses import replace  # noqa: PLC0415 - this test's own names

    from guidance import Mission, Target, VesselState, control_step, initial_memory  # noqa: PLC0415
    from mavlink_sim.boat import Boat  # noqa: PLC0415
    from mavlink_sim.sensors import Sensors  # noqa: PLC0415
    from mavlink_sim.world import Current, Wind  # noqa: PLC0415
    from params.vessels import vessel  # noqa: PLC0415

    world, _layout, _mission = echo_park
    big = ((-600.0, -600.0), (-600.0, 600.0), (600.0, 600.0), (600.0, -600.0))
    world = replace(
        world,
        obstacles=(),
        shore=big,
        start_north_m=-200.0,
        start_east_m=0.0,
        start_heading_rad=0.0,
        current=Current(current[0], math.radians(current[1])),
        wind=Wind(wind[0], wind[1], math.radians(wind[2])),
    )
    mission = Mission((Target(1, 300.0, 0.0),), (), -200.0, 0.0, 1)
    params = guidance_params()
    boat = Boat(world, vessel(world.vessel_profile), 5)
    sensors = Sensors(world.sensors, 5)
    memory = initial_memory()
    errors, crabs = [], []
    while boat.t_s < 300.0:
        truth = boat.truth
        state = VesselState(*sensors.fc_state(truth))
        out = control_step(state, mission, params, memory)
        memory = out.memory
        boat.set_thrust(out.command.thrust_left_n, out.command.thrust_right_n, out.command.rudder_rad)
        if truth.t_s > 60.0:
            errors.append(out.internals.heading_error_rad)
            course = math.atan2(truth.velocity_east_m_s, truth.velocity_north_m_s)
            crabs.append(math.remainder(course - truth.heading_rad, math.tau))
        boat.advance(0.1)
    mean_error = math.degrees(sum(errors) / len(errors))
    mean_crab = math.degrees(sum(crabs) / len(crabs))
    assert abs(mean_error) < 1.0, mean_error
    if current[0] > 0.0:
        assert 10.0 < abs(mean_crab) < 25.0, mean_crab
    assert abs(boat.truth.east_m) < 4.0  # pushed sideways by no more than the start's transient
