"""Wind with gusts and a slowly wandering direction, and a uniform current.

Wind speed is the scenario's mean plus a first-order Gauss-Markov process
``g_{k+1} = a g_k + sigma sqrt(1 - a^2) w_k`` (``a = exp(-dt / tau)``, exact discretisation, time
constant ``tau`` 5 s), clipped at zero. Its standard deviation is scaled so that the typical maximum
3-second gust in 10 minutes reaches the scenario's gust speed: ``sigma = (gust - mean) / 2.57`` (VESSEL.md:
sigma 0.65 m/s over a 1.39 m/s mean gives about 3.06 m/s). The direction the wind blows from wanders as a
second Gauss-Markov process (sigma 7 deg, so about +-14 deg at two sigma; time constant 120 s).

Random numbers come from a seeded ``numpy.random.Generator``, drawn in blocks, so the same seed and the
same sequence of steps give the same wind.
"""

from __future__ import annotations

import math

import numpy as np

from mavlink_sim.world import Current, Wind

__all__ = [
    "GUST_PEAK_FACTOR",
    "Environment",
    "GaussMarkov",
]

GUST_PEAK_FACTOR = 2.57
"""Typical maximum 3-s gust in 10 minutes, in standard deviations of the gust process above the mean."""

GUST_TIME_CONSTANT_S = 5.0
DIRECTION_SIGMA_RAD = math.radians(7.0)
DIRECTION_TIME_CONSTANT_S = 120.0
_BLOCK = 4096


class GaussMarkov:
    """A scalar first-order Gauss-Markov process with stationary start (zero if ``start_at_zero``).

    Parameters
    ----------
    sigma : float
        Stationary standard deviation.
    tau_s : float
        Correlation time.
    dt_s : float
        Step of :meth:`step`.
    rng : numpy.random.Generator
        Source of the white noise (drawn in blocks).
    start_at_zero : bool
        Start from zero instead of a draw from the stationary distribution.
    """

    def __init__(
        self, sigma: float, tau_s: float, dt_s: float, rng: np.random.Generator, *, start_at_zero: bool = False
    ) -> None:
        self._rng = rng
        self._a = math.exp(-dt_s / tau_s) if tau_s > 0.0 else 0.0
        self._b = sigma * math.sqrt(1.0 - self._a * self._a)
        self._sigma = sigma
        self._block: list[float] = []
        self._index = 0
        self.value = 0.0 if start_at_zero else sigma * self._normal()

    def _normal(self) -> float:
        if self._index >= len(self._block):
            self._block = self._rng.standard_normal(_BLOCK).tolist()
            self._index = 0
        value = self._block[self._index]
        self._index += 1
        return value

    def step(self) -> float:
        """Advance one step and return the new value."""
        if self._sigma == 0.0:
            return self.value
        self.value = self._a * self.value + self._b * self._normal()
        return self.value


class Environment:
    """Wind and current at the physics step.

    Parameters
    ----------
    wind : Wind
        Mean speed, the typical 10-minute maximum 3-s gust and the mean direction the wind blows from.
    current : Current
        Uniform current: speed and the direction the water flows towards.
    dt_s : float
        Step of :meth:`step`.
    rng : numpy.random.Generator
        Seeded source of the gusts and the direction wander.
    """

    def __init__(self, wind: Wind, current: Current, dt_s: float, rng: np.random.Generator) -> None:
        mean_speed_m_s = wind.mean_speed_m_s
        gust_speed_m_s = wind.gust_speed_m_s
        from_rad = wind.from_rad
        current_speed_m_s = current.speed_m_s
        current_to_rad = current.to_rad
        self.mean_speed_m_s = mean_speed_m_s
        self.mean_from_rad = from_rad
        calm = mean_speed_m_s <= 0.0 and gust_speed_m_s <= 0.0
        sigma = max(0.0, gust_speed_m_s - mean_speed_m_s) / GUST_PEAK_FACTOR
        self._gust = GaussMarkov(sigma, GUST_TIME_CONSTANT_S, dt_s, rng)
        self._wander = GaussMarkov(0.0 if calm else DIRECTION_SIGMA_RAD, DIRECTION_TIME_CONSTANT_S, dt_s, rng)
        self.current_north_m_s = current_speed_m_s * math.cos(current_to_rad)
        self.current_east_m_s = current_speed_m_s * math.sin(current_to_rad)
        self.wind_speed_m_s = 0.0
        self.wind_from_rad = from_rad
        self.wind_north_m_s = 0.0
        self.wind_east_m_s = 0.0
        self._update()

    def _update(self) -> None:
        speed = self.mean_speed_m_s + self._gust.value
        self.wind_speed_m_s = speed if speed > 0.0 else 0.0
        self.wind_from_rad = (self.mean_from_rad + self._wander.value) % math.tau
        # The air moves towards from + pi.
        self.wind_north_m_s = -self.wind_speed_m_s * math.cos(self.wind_from_rad)
        self.wind_east_m_s = -self.wind_speed_m_s * math.sin(self.wind_from_rad)

    def step(self) -> None:
        """Advance the gusts and the direction wander by one step."""
        self._gust.step()
        self._wander.step()
        self._update()
