"""Maneuvering: eqs. 10-12 known answers, allocation limits, anti-windup, course fallback, no NaN, and
``maneuver`` against the written-out form (``oracle.maneuver_reference``)."""

from __future__ import annotations

import math

import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from guidance import ActuatorCommand
from guidance.heading import allocate, allocate_surge_first, course_over_ground, maneuver
from params import ManeuveringParams

from .oracle import maneuver_reference

GAINS = ManeuveringParams(
    kp_diff=1.2,
    kd_diff=0.6,
    kp_rudder=1.0,
    kd_rudder=0.4,
    kp_surge=20.0,
    ki_surge=4.0,
    integrator_limit_n=15.0,
    course_min_speed_m_s=0.3,
    rudder_max_rad=math.radians(35.0),
    thrust_forward_max_n=10.0,
    thrust_reverse_max_n=5.0,
    thruster_spacing_m=0.4,
)


finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False)


def _step(integral=0.0, *, vn=1.0, ve=0.0, psi=0.0, r=0.0, u_d=1.0, chi_d=0.0, dt=0.1, **kw):
    return maneuver(
        integral,
        velocity_n_m_s=vn,
        velocity_e_m_s=ve,
        heading_rad=psi,
        yaw_rate_rad_s=r,
        speed_desired_m_s=u_d,
        course_desired_rad=chi_d,
        gains=GAINS,
        dt_s=dt,
        **kw,
    )


def test_known_answer_small_course_error():
    # e = 0.1 rad, r = 0.05: N = 1.2*0.1 - 0.6*0.05 = 0.09 N m -> t_l - t_r = 2*0.09/0.4 = 0.45 N
    # rudder = 0.1 - 0.4*0.05 = 0.08 rad; e_U = 0.2, c = cos(0.05)^4: I = 4*0.2*c*0.1 = 0.08 c;
    # S = (20*0.2 + 0.08 c) c
    out = _step(vn=0.8, r=0.05, u_d=1.0, chi_d=0.1)
    c = math.cos(0.05) ** 4
    total = (4.0 + 0.08 * c) * c
    assert out.heading_error_rad == pytest.approx(0.1)
    assert out.command.rudder_rad == pytest.approx(0.08)
    assert out.command.thrust_left_n - out.command.thrust_right_n == pytest.approx(0.45)
    assert out.command.thrust_left_n + out.command.thrust_right_n == pytest.approx(total)
    assert out.surge_integral_n == pytest.approx(0.08 * c)
    assert out.speed_error_m_s == pytest.approx(0.2)


def test_turning_to_starboard_puts_more_thrust_on_the_left():
    out = _step(chi_d=0.5)
    assert out.command.thrust_left_n > out.command.thrust_right_n
    assert out.command.rudder_rad > 0.0


def test_cos4_scaling_cuts_surge_when_pointing_away():
    aligned = _step(u_d=1.0, vn=0.5, chi_d=0.0)
    off = _step(u_d=1.0, vn=0.5, chi_d=1.0)  # D = 6 N leaves S free in [-4, 14]
    assert aligned.surge_n == pytest.approx(20.0 * 0.5 + 4.0 * 0.5 * 0.1)
    # the integrand is shaped too (no wind-up while turning): S = (Kp e_U + Ki e_U c dt) c
    c = math.cos(0.5) ** 4
    assert off.surge_n == pytest.approx((20.0 * 0.5 + 4.0 * 0.5 * c * 0.1) * c)
    assert off.surge_integral_n == pytest.approx(4.0 * 0.5 * c * 0.1)
    # pointing backwards the surge demand vanishes; what is left is what the full turn forces
    # (t_l = T_fwd, t_r = -T_rev -> S = T_fwd - T_rev)
    back = _step(u_d=1.0, vn=0.5, chi_d=math.pi - 1e-6)
    assert (back.command.thrust_left_n, back.command.thrust_right_n) == pytest.approx((10.0, -5.0))


def test_course_falls_back_to_heading_below_min_speed():
    assert course_over_ground(0.0, 0.1, 1.0, 0.3) == pytest.approx(1.0)
    assert course_over_ground(0.0, 1.0, 0.0, 0.3) == pytest.approx(math.pi / 2)
    slow = _step(vn=0.0, ve=0.1, psi=1.0, chi_d=1.0)
    assert slow.course_rad == pytest.approx(1.0)
    assert slow.heading_error_rad == pytest.approx(0.0)


def test_anti_windup_freezes_integrator_while_saturated_and_clamps_it():
    integral = 0.0
    for _ in range(500):  # far too slow for ever: S saturates at 2*T_fwd = 20 N
        integral = _step(integral, vn=0.0, psi=0.0, u_d=5.0, dt=0.1).surge_integral_n
    assert integral == pytest.approx(0.0)  # P alone saturates: never integrated
    for _ in range(1000):  # small error (I grows 0.02 N a step), not saturated: integrates up to the clamp
        integral = _step(integral, vn=0.95, u_d=1.0, dt=0.1).surge_integral_n
    assert integral == pytest.approx(GAINS.integrator_limit_n)


def test_hold_heading_turns_in_place_and_brakes():
    # coasting ahead at 0.05 m/s: S = -Kp3 * 0.05 = -1 N brakes, D = 2 * 1.2 / 0.4 = 6 N turns to starboard
    out = _step(vn=0.05, psi=0.0, chi_d=1.0, u_d=0.0, hold_heading=True, integral=7.0)
    assert out.command.thrust_left_n + out.command.thrust_right_n == pytest.approx(-1.0)
    assert out.command.thrust_left_n - out.command.thrust_right_n == pytest.approx(6.0)
    assert out.surge_integral_n == 0.0
    # still, sideways velocity does not brake
    side = _step(vn=0.0, ve=0.05, psi=0.0, chi_d=1.0, u_d=0.0, hold_heading=True)
    assert side.command.thrust_left_n + side.command.thrust_right_n == pytest.approx(0.0)


def test_hold_heading_full_spin_does_not_push_forward():
    # turning first would give t_l = T_fwd, t_r = -T_rev: 5 N forward. Surge first keeps S = 0:
    # |D| <= 2 T_rev = 10 N
    out = _step(vn=0.0, psi=0.0, chi_d=3.0, u_d=0.0, hold_heading=True)
    assert out.command.thrust_left_n + out.command.thrust_right_n == pytest.approx(0.0)
    assert (out.command.thrust_left_n, out.command.thrust_right_n) == pytest.approx((5.0, -5.0))


@settings(derandomize=True, max_examples=300)
@given(finite, finite)
def test_surge_first_allocation_never_exceeds_limits_and_keeps_the_total(surge, moment):
    left, right, total = allocate_surge_first(surge, moment, GAINS)
    for thrust in (left, right):
        assert -GAINS.thrust_reverse_max_n <= thrust <= GAINS.thrust_forward_max_n
    assert left + right == pytest.approx(min(max(surge, -10.0), 20.0), abs=1e-9)
    assert total == pytest.approx(left + right, abs=1e-9)


def test_allocation_turning_first_known_answer():
    # a huge moment demand takes the whole differential range: t_l = T_fwd, t_r = -T_rev
    left, right, total = allocate(20.0, 100.0, GAINS)
    assert (left, right) == pytest.approx((10.0, -5.0))
    assert total == pytest.approx(5.0)
    left, right, total = allocate(20.0, 0.4, GAINS)  # D = 2 N: S limited to 2*10 - 2 = 18
    assert (left, right, total) == pytest.approx((10.0, 8.0, 18.0))


@settings(derandomize=True, max_examples=300)
@given(finite, finite)
def test_allocation_never_exceeds_limits(surge, moment):
    left, right, _ = allocate(surge, moment, GAINS)
    for thrust in (left, right):
        assert -GAINS.thrust_reverse_max_n <= thrust <= GAINS.thrust_forward_max_n


# (vn, ve, psi, r, u_d, chi_d, dt, integral) for the maneuvering step
STEP_INPUTS = (
    st.floats(-5.0, 5.0),
    st.floats(-5.0, 5.0),
    st.floats(-20.0, 20.0),
    st.floats(-3.0, 3.0),
    st.floats(0.0, 3.0),
    st.floats(-20.0, 20.0),
    st.floats(0.0, 1.0),
    st.floats(-50.0, 50.0),
)


@settings(derandomize=True, max_examples=300)
@given(*STEP_INPUTS)
def test_step_output_within_limits_and_finite(vn, ve, psi, r, u_d, chi_d, dt, integral):  # noqa: PLR0917 - Hypothesis
    out = _step(integral, vn=vn, ve=ve, psi=psi, r=r, u_d=u_d, chi_d=chi_d, dt=dt)
    cmd = out.command
    assert all(math.isfinite(x) for x in (cmd.thrust_left_n, cmd.thrust_right_n, cmd.rudder_rad))
    assert -5.0 <= cmd.thrust_left_n <= 10.0
    assert -5.0 <= cmd.thrust_right_n <= 10.0
    assert abs(cmd.rudder_rad) <= GAINS.rudder_max_rad
    assert -math.pi <= out.heading_error_rad < math.pi
    assert abs(out.surge_integral_n) <= GAINS.integrator_limit_n


@settings(derandomize=True, max_examples=500)
@given(*STEP_INPUTS, st.booleans(), st.sampled_from([0.0, 1.0, -1.0]))
def test_maneuver_equals_the_written_out_equations(  # noqa: PLR0917 - Hypothesis
    vn, ve, psi, r, u_d, chi_d, dt, integral, hold, turn
):
    kw = {
        "velocity_n_m_s": vn,
        "velocity_e_m_s": ve,
        "heading_rad": psi,
        "yaw_rate_rad_s": r,
        "speed_desired_m_s": u_d,
        "course_desired_rad": chi_d,
        "gains": GAINS,
        "dt_s": dt,
        "hold_heading": hold,
        "turn_sign": turn,
    }
    fast = maneuver(integral, **kw)
    reference = maneuver_reference(integral, **kw)
    error = reference.heading_error_rad
    # at a wrap (e = -pi) or the forced-turn threshold (|e| = pi/2) rounding may pick either side
    assume(min(abs(abs(error) - math.pi), abs(abs(error) - math.pi / 2)) > 1e-9)
    assert tuple(fast) == pytest.approx(tuple(reference), abs=1e-9)
    assert fast.command == ActuatorCommand(fast.thrust_left_n, fast.thrust_right_n, fast.rudder_rad)
