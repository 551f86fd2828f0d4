"""Sensor noise statistics against the figures of VESSEL.md."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from mavlink_sim.boat import Truth
from mavlink_sim.sensors import Sensors
from mavlink_sim.world import SensorRates

BASE = Truth(
    t_s=0.0,
    north_m=10.0,
    east_m=-5.0,
    heading_rad=0.5,
    u_m_s=1.0,
    v_m_s=0.0,
    r_rad_s=0.1,
    velocity_north_m_s=math.cos(0.5),
    velocity_east_m_s=math.sin(0.5),
    speed_m_s=1.0,
    course_rad=0.5,
    thrust_left_n=3.0,
    thrust_right_n=3.0,
    rudder_rad=0.0,
    wind_speed_m_s=0.0,
    wind_from_rad=0.0,
    contact=None,
    clearance_m=math.inf,
)


def at(t_s: float, heading_rad: float = BASE.heading_rad) -> Truth:
    return replace(BASE, t_s=t_s, heading_rad=heading_rad)


def test_gps_error_statistics():
    sensors = Sensors(SensorRates(), seed=4)
    fixes = [sensors.gps(at(float(k))) for k in range(40_000)]  # 1 Hz for 11 h
    north = np.array([f.north_m for f in fixes]) - BASE.north_m
    east = np.array([f.east_m for f in fixes]) - BASE.east_m
    total = math.hypot(1.6, 0.4)
    assert north.std() == pytest.approx(total, rel=0.2)
    assert east.std() == pytest.approx(total, rel=0.2)
    assert abs(north.mean()) < 0.5
    # fix-to-fix jumps are the white noise, not the slow error
    assert np.diff(north).std() == pytest.approx(0.4 * math.sqrt(2.0), rel=0.15)
    # slowly varying: correlated over a minute
    assert np.corrcoef(north[:-60], north[60:])[0, 1] > 0.4
    speed_error = np.array([f.speed_m_s for f in fixes]) - 1.0
    assert speed_error.std() == pytest.approx(0.07, rel=0.15)
    assert fixes[0].fix_type == 3


def test_fused_estimate_is_smooth_and_bounded_and_shares_the_gps_error():
    sensors = Sensors(SensorRates(), seed=9)
    gps_north = []
    fused_north = []
    for k in range(36_000):  # 10 Hz for 1 h
        t = 0.1 * k
        estimate = sensors.fused(at(t))
        fused_north.append(estimate.north_m - BASE.north_m)
        if k % 10 == 0:
            gps_north.append(sensors.gps(at(t)).north_m - BASE.north_m)
    fused = np.array(fused_north)
    assert np.abs(fused).max() <= 3.0 * 1.6 + 1e-9
    assert np.abs(np.diff(fused)).max() < 0.15  # no jumps at 10 Hz
    # GPS = the same slow error + 0.4 m white noise
    residual = np.array(gps_north) - fused[::10]
    assert residual.std() == pytest.approx(0.4, rel=0.15)


def test_compass_noise_bias_and_deviation():
    sensors = Sensors(SensorRates(), seed=2)
    headings = np.linspace(-math.pi, math.pi, 73)[:-1]
    errors = []
    for i in range(72 * 280):
        h = float(headings[i % len(headings)])
        reading = sensors.compass(at(i / 32.0, heading_rad=h))
        errors.append(math.remainder(reading - h, math.tau))
    e = np.degrees(np.array(errors))
    assert abs(e.mean()) == pytest.approx(1.0, abs=0.1)  # the constant bias
    by_heading = e.reshape(-1, len(headings)).mean(axis=0)  # deviation curve
    assert (by_heading.max() - by_heading.min()) / 2.0 == pytest.approx(1.5, abs=0.15)
    white = e.reshape(-1, len(headings)) - by_heading
    assert white.std() == pytest.approx(0.5, rel=0.1)


def test_gyro_noise_density_and_bias():
    sensors = Sensors(SensorRates(gyro_hz=120.0), seed=5)
    rates = np.array([sensors.gyro(at(k / 120.0)) for k in range(50_000)])
    error = np.degrees(rates - BASE.r_rad_s)
    assert error.std() == pytest.approx(0.05 * math.sqrt(60.0), rel=0.1)
    assert abs(error.mean() - math.degrees(sensors.gyro_bias_rad_s)) < 0.02
    assert abs(math.degrees(sensors.gyro_bias_rad_s)) < 1.5


def test_same_seed_same_readings():
    a = Sensors(SensorRates(), seed=1)
    b = Sensors(SensorRates(), seed=1)
    for k in range(50):
        assert a.gps(at(float(k))) == b.gps(at(float(k)))
        assert a.compass(at(float(k))) == b.compass(at(float(k)))


def readings(sensors: Sensors, truth: Truth) -> tuple[object, ...]:
    """Every kind of reading of ``truth``, each from its own call."""
    return (
        sensors.gps(truth),
        sensors.compass(truth),
        sensors.gyro(truth),
        sensors.fused(truth),
        sensors.fc_state(truth),
        sensors.slow_position_error_m(truth.t_s),
    )


def test_a_reading_depends_on_the_time_not_on_the_calls_before_it():
    """Issue 11 item 7: same seed, same readings at the same times, however often the sensors were read.

    One set of sensors is read at every 0.01 s, the other at an irregular tenth of those times, with extra
    reads of random kinds in between (as a ground station's wall-timed stream requests make the simulator
    build more or fewer GPS_RAW_INT / ATTITUDE / GLOBAL_POSITION_INT): identical readings at the common times.
    """
    every = Sensors(SensorRates(), seed=11)
    sparse = Sensors(SensorRates(), seed=11)
    pick = np.random.default_rng(0)
    kinds = (sparse.gps, sparse.compass, sparse.gyro, sparse.fused, sparse.fc_state)
    common = 0
    for k in range(30_000):  # 300 s
        t = 0.01 * k
        truth = at(t, heading_rad=math.remainder(0.5 + 0.01 * t, math.tau))
        reference = readings(every, truth)
        if pick.random() < 0.1:
            assert readings(sparse, truth) == reference, f"t = {t}"
            common += 1
        for _ in range(int(pick.integers(0, 3))):  # extra reads between this time and the next
            extra = t + 0.01 * float(pick.random())
            kinds[int(pick.integers(len(kinds)))](at(extra, heading_rad=0.5 + 0.01 * extra))
    assert common > 2500
    # and a sensor first read late reads what one read all along does
    late = Sensors(SensorRates(), seed=11)
    final = at(0.01 * 30_000)
    assert readings(late, final) == readings(every, final)


def test_fused_velocity_and_heading_errors_keep_their_sigma_and_time_constant():
    """The fixed-grid Gauss-Markov processes: 0.03 m/s over 2 s and 0.3 deg over 20 s (VESSEL.md defaults)."""
    sensors = Sensors(SensorRates(), seed=6)
    velocity = []
    heading = []
    for k in range(60_000):  # 10 Hz for 1.7 h
        estimate = sensors.fused(at(0.1 * k))
        velocity.append(estimate.velocity_north_m_s - BASE.velocity_north_m_s)
        heading.append(math.remainder(estimate.heading_rad - BASE.heading_rad - sensors.compass_bias_rad, math.tau))
    v = np.array(velocity)
    assert v.std() == pytest.approx(0.03, rel=0.05)
    assert np.corrcoef(v[:-20], v[20:])[0, 1] == pytest.approx(math.exp(-1.0), abs=0.05)  # lag 2 s = tau
    h = np.array(heading)
    h -= h.mean()  # the deviation at the constant heading is a constant
    assert math.degrees(h.std()) == pytest.approx(0.3, rel=0.15)
    assert np.corrcoef(h[:-200], h[200:])[0, 1] == pytest.approx(math.exp(-1.0), abs=0.15)  # lag 20 s = tau
