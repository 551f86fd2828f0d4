"""Wind statistics over long seeded runs: the mean and the gust level the scenario asks for."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mavlink_sim.environment import Environment, GaussMarkov
from mavlink_sim.world import Current, Wind

DT = 0.1


def wind_series(mean: float, gust: float, hours: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    env = Environment(Wind(mean, gust, math.radians(240.0)), Current(), DT, np.random.default_rng(seed))
    n = round(hours * 3600.0 / DT)
    speed = np.empty(n)
    direction = np.empty(n)
    for k in range(n):
        env.step()
        speed[k] = env.wind_speed_m_s
        direction[k] = env.wind_from_rad
    return speed, direction


def ten_minute_gusts(speed: np.ndarray) -> np.ndarray:
    """Maximum 3-s running mean in each 10-minute window."""
    window = round(3.0 / DT)
    running = np.convolve(speed, np.ones(window) / window, mode="valid")
    per = round(600.0 / DT)
    blocks = len(running) // per
    result: np.ndarray = running[: blocks * per].reshape(blocks, per).max(axis=1)
    return result


def test_echo_park_wind_mean_and_gusts():
    speed, direction = wind_series(1.39, 3.06, hours=10.0, seed=2009)
    assert speed.mean() == pytest.approx(1.39, abs=0.08)
    assert speed.min() >= 0.0
    gusts = ten_minute_gusts(speed)
    assert np.median(gusts) == pytest.approx(3.06, rel=0.12)
    # direction wanders around 240 deg by about 10-15 deg
    deviation = np.degrees(np.angle(np.exp(1j * (direction - math.radians(240.0)))))
    assert abs(deviation.mean()) < 6.0
    assert 3.0 < deviation.std() < 12.0
    assert np.abs(deviation).max() < 40.0


def test_gust_level_scales_with_the_scenario():
    speed, _ = wind_series(5.0, 9.0, hours=10.0, seed=1)
    assert speed.mean() == pytest.approx(5.0, abs=0.25)
    assert np.median(ten_minute_gusts(speed)) == pytest.approx(9.0, rel=0.12)


def test_calm_is_calm():
    env = Environment(Wind(), Current(0.5, 0.0), DT, np.random.default_rng(0))
    for _ in range(100):
        env.step()
    assert (env.wind_north_m_s, env.wind_east_m_s, env.wind_speed_m_s) == (0.0, 0.0, 0.0)
    assert env.current_north_m_s == pytest.approx(0.5)


def test_wind_blows_from_its_direction():
    env = Environment(Wind(2.0, 2.0, math.radians(270.0)), Current(), DT, np.random.default_rng(0))
    # from the west: the air moves east
    assert env.wind_east_m_s > 1.9
    assert abs(env.wind_north_m_s) < 0.6


def test_gauss_markov_stationary_statistics():
    process = GaussMarkov(2.0, 5.0, 0.1, np.random.default_rng(3))
    values = np.array([process.step() for _ in range(200_000)])
    assert values.std() == pytest.approx(2.0, rel=0.08)
    lag = round(5.0 / 0.1)
    correlation = np.corrcoef(values[:-lag], values[lag:])[0, 1]
    assert correlation == pytest.approx(math.exp(-1.0), abs=0.06)
