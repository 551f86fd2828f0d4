"""The model's known answers: open-loop responses of both profiles (documented in params/vessels.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mavlink_sim.boat import Boat
from mavlink_sim.dynamics import derivatives, make_stepper, model_params, step_rk4
from mavlink_sim.response import cruise_thrust_n, open_water, simulate, spin_rate_rad_s, straight_run, turning_radius_m
from params.vessels import OTTER, QBOAT_I


def test_qboat_straight_run_matches_vessel_notes():
    top, t63 = straight_run(QBOAT_I)
    # Steady state of 2 * 10 N = 2 u + 5 u^2  ->  u = (-2 + sqrt(404)) / 10
    assert top == pytest.approx((-2.0 + math.sqrt(404.0)) / 10.0, abs=2e-3)
    assert t63 == pytest.approx(4.0, abs=0.4)


def test_qboat_spin_rate_about_eleven_deg_per_s():
    assert math.degrees(spin_rate_rad_s(QBOAT_I)) == pytest.approx(11.0, abs=1.0)


def test_qboat_cruise_thrust_is_about_35_percent():
    thrust = cruise_thrust_n(QBOAT_I, 1.0)
    assert thrust / QBOAT_I.thrust_forward_max_n == pytest.approx(0.35, abs=0.01)
    samples = simulate(QBOAT_I, thrust, thrust, 0.0, 60.0)
    assert samples[-1].speed_m_s == pytest.approx(1.0, abs=0.01)


@pytest.mark.parametrize(("rudder_deg", "expected_m"), [(10.0, 10.0), (20.0, 5.4), (35.0, 3.3)])
def test_qboat_turning_radius_at_one_metre_per_second(rudder_deg, expected_m):
    radius, speed = turning_radius_m(QBOAT_I, math.radians(rudder_deg))
    assert radius == pytest.approx(expected_m, rel=0.08)
    assert 0.5 < speed < 1.0  # the turn bleeds speed


def test_otter_top_speed_is_its_published_six_knots():
    top, t63 = straight_run(OTTER)
    assert top == pytest.approx(6 * 0.5144, abs=0.01)  # X_u was chosen from U_max
    # first order: tau = (m - X_udot) / |X_u| ~ 1.1 s, plus the 0.1 s propeller lag
    assert t63 == pytest.approx((OTTER.mass_kg - OTTER.added_mass_surge_kg) / -OTTER.surge_damping_n_s_m, abs=0.25)


def test_otter_spin_rate():
    assert math.degrees(spin_rate_rad_s(OTTER)) == pytest.approx(16.7, abs=1.0)


def test_otter_turns_with_differential_thrust_only():
    radius_small, _ = turning_radius_m(OTTER, 0.0, differential_n=10.0)
    radius_large, _ = turning_radius_m(OTTER, 0.0, differential_n=20.0)
    assert radius_small == pytest.approx(9.18, rel=0.05)
    assert radius_large < radius_small


def test_more_left_thrust_turns_the_bow_to_starboard():
    samples = simulate(QBOAT_I, 6.0, 2.0, 0.0, 10.0)
    assert samples[-1].r_rad_s > 0.0
    assert samples[-1].heading_rad > 0.0


def test_positive_rudder_turns_the_bow_to_starboard():
    samples = simulate(QBOAT_I, 5.0, 5.0, math.radians(20.0), 10.0)
    assert samples[-1].r_rad_s > 0.0


@pytest.mark.parametrize("profile", [QBOAT_I, OTTER], ids=["qboat_i", "otter"])
def test_fast_stepper_equals_reference_rk4_without_wind(profile):
    """Also for the Otter: its strip integral and its CG offset (sway-yaw coupled mass matrix)."""
    params = model_params(profile)
    step = make_stepper(params, 0.01)
    x = (1.0, 2.0, 0.3, 1.2, -0.1, 0.2)
    u = (6.0, 3.0, 0.2, 0.0, 0.0, 0.3, -0.1)
    np.testing.assert_allclose(step(x, *u), step_rk4(0.0, x, u, 0.01, params), rtol=0, atol=1e-12)


def test_fast_stepper_close_to_reference_with_wind():
    params = model_params(QBOAT_I)
    step = make_stepper(params, 0.01)
    x = (1.0, 2.0, 0.3, 1.2, -0.1, 0.2)
    u = (6.0, 3.0, 0.2, 2.0, -3.0, 0.3, -0.1)
    np.testing.assert_allclose(step(x, *u), step_rk4(0.0, x, u, 0.01, params), rtol=0, atol=1e-6)


def test_derivatives_hand_computed_surge():
    # At rest heading north, 4 N per thruster: u_dot = 8 / (48 + 4.8), nothing else moves.
    d = derivatives(0.0, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0), (4.0, 4.0, 0.0, 0.0, 0.0, 0.0, 0.0), model_params(QBOAT_I))
    np.testing.assert_allclose(d, (0.0, 0.0, 0.0, 8.0 / 52.8, 0.0, 0.0), atol=1e-12)


def test_derivatives_munk_moment_is_destabilising():
    # Forward speed with sideslip to starboard: the Munk moment turns the bow further from the velocity (port).
    d = derivatives(0.0, (0.0, 0.0, 0.0, 1.0, 0.1, 0.0), (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), model_params(OTTER))
    assert d[5] < 0.0


def test_boat_advance_carries_partial_steps():
    boat = Boat(open_water("qboat_i"), QBOAT_I, 0)
    for _ in range(40):
        boat.advance(0.025)
    assert boat.truth.t_s == pytest.approx(1.0)
