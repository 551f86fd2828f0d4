"""The simulated boat: actuators, environment and dynamics advanced together, with contact checks.

:class:`Boat` is the façade the autopilot side uses (INTERFACES section B): ``set_inputs`` with normalised
commands, ``advance(dt_s)`` integrates at the fixed physics step (RK4, default 0.01 s), ``truth`` is a frozen
snapshot. Contact: after every physics step the hull footprint (``length x beam`` rectangle, rotated with the
heading) is checked against the true shapes of the world; the first contact latches ``contact`` (the name of
what was hit, ``"shore"`` for grounding), stops the boat (velocities zero) and keeps it where it touched; time
still advances and the actuators still follow their commands. The exact footprint check runs only when the
boat may have closed the gap measured at the previous check, so open water costs almost nothing.

The wind (gusts, direction wander) is updated every ``ENVIRONMENT_DT_S`` (0.1 s) and held in between.
Random processes (gusts, wind direction) come from ``numpy.random.default_rng(seed)``: the same world, seed
and sequence of inputs and ``advance`` calls give the same truth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from mavlink_sim.actuators import Actuators
from mavlink_sim.dynamics import State, make_stepper, model_params
from mavlink_sim.environment import Environment
from mavlink_sim.world import World, clearance_m, hull_gap
from params.vessels import VesselProfile

__all__ = ["DEFAULT_PHYSICS_DT_S", "Boat", "Truth", "wrap_to_pi"]

DEFAULT_PHYSICS_DT_S = 0.01
ENVIRONMENT_DT_S = 0.1
"""Step of the wind's random processes (gusts have a 5 s time constant; the wind is held in between)."""


def wrap_to_pi(angle_rad: float) -> float:
    """``angle_rad`` wrapped to (-pi, pi]."""
    wrapped = math.remainder(angle_rad, math.tau)
    return math.pi if wrapped == -math.pi else wrapped


@dataclass(frozen=True, slots=True)
class Truth:
    """The true state of the boat at time ``t_s`` (SI units, NED, angles wrapped to (-pi, pi]).

    ``u_m_s``/``v_m_s`` are body-frame velocities over ground; ``course_rad`` is the direction of the
    velocity over ground (equal to the heading when the boat is still); ``clearance_m`` is the signed
    distance of the centre of gravity to the nearest true shape (``math.inf`` without shapes); in the
    snapshots of :attr:`Boat.truth` it is computed only when first read.
    """

    t_s: float
    north_m: float
    east_m: float
    heading_rad: float
    u_m_s: float
    v_m_s: float
    r_rad_s: float
    velocity_north_m_s: float
    velocity_east_m_s: float
    speed_m_s: float
    course_rad: float
    thrust_left_n: float
    thrust_right_n: float
    rudder_rad: float
    wind_speed_m_s: float
    wind_from_rad: float
    contact: str | None
    clearance_m: float


_CLEARANCE_SLOT: Any = Truth.__dict__["clearance_m"]  # the dataclass's slot descriptor


class _LazyTruth(Truth):
    """A :class:`Truth` whose ``clearance_m`` is computed on first read (the simulator itself never reads it).

    Constructed with ``clearance_m=None``; reads compute and keep it. Everything else is a :class:`Truth`.
    """

    __slots__ = ("_world",)
    _world: World

    @property
    def clearance_m(self) -> float:
        value = _CLEARANCE_SLOT.__get__(self)
        if value is None:
            value = clearance_m(self._world, self.north_m, self.east_m)
            _CLEARANCE_SLOT.__set__(self, value)
        return float(value)

    @clearance_m.setter
    def clearance_m(self, value: float | None) -> None:  # used once, by the dataclass __init__
        _CLEARANCE_SLOT.__set__(self, value)


class Boat:
    """One simulated hull in a world.

    Parameters
    ----------
    world : World
        Start pose, shapes, wind and current.
    profile : VesselProfile
        Physical constants.
    seed : int
        Seed of the wind's random processes.
    physics_dt_s : float
        Fixed integration step.
    """

    def __init__(
        self, world: World, profile: VesselProfile, seed: int, *, physics_dt_s: float = DEFAULT_PHYSICS_DT_S
    ) -> None:
        if not physics_dt_s > 0.0:
            msg = f"physics_dt_s must be positive, got {physics_dt_s!r}"
            raise ValueError(msg)
        self.world = world
        self.profile = profile
        self.physics_dt_s = physics_dt_s
        self._stepper = make_stepper(model_params(profile), physics_dt_s)
        self._actuators = Actuators(profile, physics_dt_s)
        self._env_every = max(1, round(ENVIRONMENT_DT_S / physics_dt_s))
        self._environment = Environment(
            world.wind, world.current, self._env_every * physics_dt_s, np.random.default_rng(seed)
        )
        self._x: State = (world.start_north_m, world.start_east_m, world.start_heading_rad, 0.0, 0.0, 0.0)
        self._steps = 0
        self._target_steps = 0.0
        self._contact: str | None = None
        self._has_shapes = bool(world.obstacles or world.shore)
        self._gap_budget_m = self._check_contact() if self._has_shapes else math.inf
        self._truth: Truth | None = None

    @property
    def t_s(self) -> float:
        """Simulated time since the start."""
        return self._steps * self.physics_dt_s

    @property
    def contact(self) -> str | None:
        """Name of what the hull touched (latched), or None."""
        return self._contact

    def set_inputs(self, left: float, right: float, rudder: float) -> None:
        """Normalised commands in [-1, 1] (+1 full forward; rudder +1 = +max angle, bow to starboard).

        Values outside are clipped and NaN counts as 0.
        """
        self._actuators.command(left, right, rudder)

    def set_thrust(self, left_n: float, right_n: float, rudder_rad: float) -> None:
        """Commands in newtons and radians, bypassing the thrust curve (clipped to the limits; NaN -> 0)."""
        self._actuators.command_thrust(left_n, right_n, rudder_rad)

    def advance(self, dt_s: float) -> None:
        """Advance the simulation by ``dt_s`` seconds (whole physics steps; remainders carry over)."""
        if not dt_s >= 0.0:  # also refuses NaN
            msg = f"dt_s must be >= 0, got {dt_s!r}"
            raise ValueError(msg)
        self._target_steps += dt_s / self.physics_dt_s
        n = math.floor(self._target_steps - self._steps + 1e-9)
        if n > 0:
            self._run(n)
            self._truth = None

    def _run(self, n: int) -> None:
        step = self._stepper
        actuators = self._actuators
        env = self._environment
        env_every = self._env_every
        x = self._x
        has_shapes = self._has_shapes
        hull_radius = 0.5 * math.hypot(self.profile.length_m, self.profile.beam_m)
        wind_n = env.wind_north_m_s
        wind_e = env.wind_east_m_s
        cur_n = env.current_north_m_s
        cur_e = env.current_east_m_s
        for _ in range(n):
            thrust_l, thrust_r, rudder = actuators.step()
            self._steps += 1
            if self._steps % env_every == 0:
                env.step()
                wind_n = env.wind_north_m_s
                wind_e = env.wind_east_m_s
            if self._contact is not None:
                continue
            x_new = step(x, thrust_l, thrust_r, rudder, wind_n, wind_e, cur_n, cur_e)
            if has_shapes:
                # An upper bound of how far any point of the hull moved in this step.
                self._gap_budget_m -= abs(x_new[0] - x[0]) + abs(x_new[1] - x[1]) + hull_radius * abs(x_new[2] - x[2])
                x = x_new
                if self._gap_budget_m <= 0.0:
                    self._x = x
                    self._gap_budget_m = self._check_contact()
                    if self._gap_budget_m <= 0.0:
                        x = (x[0], x[1], x[2], 0.0, 0.0, 0.0)
            else:
                x = x_new
        self._x = x

    def _check_contact(self) -> float:
        north, east, psi = self._x[0], self._x[1], self._x[2]
        gap, name = hull_gap(self.world, north, east, psi, length_m=self.profile.length_m, beam_m=self.profile.beam_m)
        if gap <= 0.0 and self._contact is None:
            self._contact = name
        return gap

    def heading_and_rate(self) -> tuple[float, float]:
        """``(truth.heading_rad, truth.r_rad_s)`` now, without building the :attr:`truth` snapshot."""
        x = self._x
        return wrap_to_pi(x[2]), x[5]

    @property
    def truth(self) -> Truth:
        """Snapshot of the true state now."""
        if self._truth is None:
            self._truth = self._make_truth()
        return self._truth

    def _make_truth(self) -> Truth:
        north, east, psi, ur, vr, r = self._x
        env = self._environment
        c = math.cos(psi)
        s = math.sin(psi)
        if self._contact is None:
            vel_n = c * ur - s * vr + env.current_north_m_s
            vel_e = s * ur + c * vr + env.current_east_m_s
        else:
            vel_n = vel_e = 0.0
        u_ground = c * vel_n + s * vel_e
        v_ground = -s * vel_n + c * vel_e
        speed = math.hypot(vel_n, vel_e)
        heading = wrap_to_pi(psi)
        course = math.atan2(vel_e, vel_n) if speed > 1e-9 else heading
        thrust_l, thrust_r, rudder = self._actuators.state
        truth = _LazyTruth(
            t_s=self.t_s,
            north_m=north,
            east_m=east,
            heading_rad=heading,
            u_m_s=u_ground,
            v_m_s=v_ground,
            r_rad_s=r,
            velocity_north_m_s=vel_n,
            velocity_east_m_s=vel_e,
            speed_m_s=speed,
            course_rad=course,
            thrust_left_n=thrust_l,
            thrust_right_n=thrust_r,
            rudder_rad=rudder,
            wind_speed_m_s=env.wind_speed_m_s,
            wind_from_rad=env.wind_from_rad,
            contact=self._contact,
            clearance_m=None if self._has_shapes else math.inf,  # type: ignore[arg-type]
        )
        object.__setattr__(truth, "_world", self.world)
        return truth
