"""Thrusters and rudder: normalised commands to thrust and rudder angle, with lag, limits and a deadband.

A normalised thruster command ``c`` in [-1, 1] (+1 full forward) gives the static thrust
``T = T_fwd c |c|`` for ``c >= 0`` and ``T_rev c |c|`` for ``c < 0`` (reverse weaker), zero inside the
deadband ``|c| < deadband``; the delivered thrust follows it with a first-order lag. A normalised rudder
command ``c`` asks for ``c * rudder_max`` (+ = bow to starboard); the angle follows at the slew-rate limit.
Out-of-range commands are clipped and NaN counts as 0 (neutral), so no NaN ever reaches the physics.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from params.vessels import VesselProfile

__all__ = ["ActuatorState", "Actuators", "clip_command", "thrust_from_command"]


def clip_command(value: float) -> float:
    """``value`` clipped to [-1, 1]; NaN (and anything that is not a finite or infinite float) -> 0."""
    if math.isnan(value):
        return 0.0
    return min(1.0, max(-1.0, float(value)))


def thrust_from_command(command: float, forward_max_n: float, reverse_max_n: float, deadband: float) -> float:
    """Static thrust of one thruster (N, + forward) for a normalised command (the sim's thrust curve)."""
    c = clip_command(command)
    if abs(c) < deadband:
        return 0.0
    if c >= 0.0:
        return forward_max_n * c * c
    return -reverse_max_n * c * c


class ActuatorState(NamedTuple):
    """Delivered thrusts (N, + forward) and rudder angle (rad, + bow to starboard)."""

    thrust_left_n: float
    thrust_right_n: float
    rudder_rad: float


class Actuators:
    """The two thrusters and the rudder of one hull, advanced at the physics step.

    Parameters
    ----------
    profile : VesselProfile
        Limits, thrust curve, lag and rudder rate.
    dt_s : float
        Physics step (the lag is discretised exactly for it).
    """

    def __init__(self, profile: VesselProfile, dt_s: float) -> None:
        self._profile = profile
        self._dt_s = dt_s
        tau = profile.thruster_time_constant_s
        self._alpha = 1.0 - math.exp(-dt_s / tau) if tau > 0.0 else 1.0
        self._rudder_step = profile.rudder_rate_max_rad_s * dt_s
        self._target_left_n = 0.0
        self._target_right_n = 0.0
        self._target_rudder_rad = 0.0
        self._left = 0.0
        self._right = 0.0
        self._rudder = 0.0

    def command(self, left: float, right: float, rudder: float) -> None:
        """Set the normalised commands (clipped to [-1, 1], NaN -> 0)."""
        p = self._profile
        self._target_left_n = thrust_from_command(
            left, p.thrust_forward_max_n, p.thrust_reverse_max_n, p.thrust_deadband
        )
        self._target_right_n = thrust_from_command(
            right, p.thrust_forward_max_n, p.thrust_reverse_max_n, p.thrust_deadband
        )
        self._target_rudder_rad = clip_command(rudder) * p.rudder_max_rad

    def command_thrust(self, left_n: float, right_n: float, rudder_rad: float) -> None:
        """Set the targets directly in newtons and radians (clipped to the limits; NaN -> 0)."""
        p = self._profile
        self._target_left_n = _clip(left_n, -p.thrust_reverse_max_n, p.thrust_forward_max_n)
        self._target_right_n = _clip(right_n, -p.thrust_reverse_max_n, p.thrust_forward_max_n)
        self._target_rudder_rad = _clip(rudder_rad, -p.rudder_max_rad, p.rudder_max_rad)

    def step(self) -> tuple[float, float, float]:
        """Advance one physics step and return the delivered ``(thrust_left_n, thrust_right_n, rudder_rad)``."""
        a = self._alpha
        left = self._left + a * (self._target_left_n - self._left)
        right = self._right + a * (self._target_right_n - self._right)
        rudder = self._rudder
        error = self._target_rudder_rad - rudder
        limit = self._rudder_step
        if error > limit:
            rudder += limit
        elif error < -limit:
            rudder -= limit
        else:
            rudder = self._target_rudder_rad
        self._left = left
        self._right = right
        self._rudder = rudder
        return left, right, rudder

    @property
    def state(self) -> ActuatorState:
        """The delivered thrusts and rudder angle now."""
        return ActuatorState(self._left, self._right, self._rudder)


def _clip(value: float, low: float, high: float) -> float:
    if math.isnan(value):
        return 0.0
    return min(high, max(low, float(value)))
