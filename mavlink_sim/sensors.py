"""Sensors of the boat as a flight controller sees them (u-blox-class GPS, MEMS compass and gyro).

Figures from VESSEL.md:

* GPS (default 1 Hz): a slowly varying position error per axis (Gauss-Markov, sigma 1.6 m, time constant
  90 s, passed through a 10 s smoother so it has no step-to-step roughness) plus 0.4 m white noise per
  axis (about 2 m CEP); velocity noise 0.07 m/s per axis (about 0.1 m/s on the speed over ground);
  course over ground from the noisy velocity (meaningless below about 0.3 m/s, as on a real receiver).
* Compass (default 32 Hz): 0.5 deg white noise, a constant bias of 1 deg (sign from the seed) and a
  heading-dependent deviation of 1.5 deg amplitude (one cycle per turn, phase from the seed). The sensor
  measures magnetic heading (true minus the declination, 12 deg east at Echo Park Lake); the published value
  is corrected back to *true* heading, as ArduPilot does with its declination parameter.
* Rate gyro (default 120 Hz): white noise of 0.05 deg/s/sqrt(Hz) over the sensor's bandwidth (rate / 2)
  and a turn-on bias of a few tenths of a deg/s (normal, sigma 0.3 deg/s).
* Fused estimate (what GLOBAL_POSITION_INT / LOCAL_POSITION_NED / ATTITUDE carry): truth plus the *same*
  slowly varying GPS error (clipped to 3 sigma, so bounded), smooth; velocity with a small slowly varying
  error; heading with the compass's bias and deviation and a little slow noise; yaw rate with a small
  residual gyro bias (the estimator removes most of the turn-on bias).

The figures are a :class:`~mavlink_sim.world.NoiseFigures` (re-exported here): the defaults above are the
``"standard"`` GPS profile; ``world.toml`` ``[sensors]`` picks a profile (``gps = "rtk"``: 0.02 m slow error,
time constant 60 s, 0.01 m white noise, 0.014 m/s velocity noise per axis, fused velocity error 0.01 m/s, fix
type 6 = RTK fixed) and overrides single figures (see :mod:`mavlink_sim.world`); a world's figures are
``world.sensor_noise``.
Only the readings change: the truth is untouched, and the random draws are the same for any figures.

A reading is a function of the simulated time and the seed alone, not of how often or when the sensors were
read before (issue 11 item 7: which telemetry the simulator builds depends on a ground station's wall-timed
requests). Each noise source has its own generator (``numpy.random.SeedSequence(seed).spawn``): white noise
is sampled at the sensor's rate, sample ``k = floor(t * rate)`` drawn in order of ``k`` (skipped ones drawn
and discarded) and held over its period; every Gauss-Markov process steps on a fixed grid
(:data:`MARKOV_GRID_S`) from ``t = 0``, read by linear interpolation. Readings at non-decreasing times, in
any pattern, are the same at the same times. The slowly varying position error is shared by
:meth:`Sensors.gps` and :meth:`Sensors.fused`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mavlink_sim.boat import Truth, wrap_to_pi
from mavlink_sim.world import NoiseFigures, SensorRates

__all__ = [
    "DECLINATION_ECHO_PARK_RAD",
    "Estimate",
    "GpsFix",
    "NoiseFigures",
    "Sensors",
]

DECLINATION_ECHO_PARK_RAD = math.radians(12.0)


@dataclass(frozen=True, slots=True)
class GpsFix:
    """One GPS reading in the local frame (``fix_type`` as GPS_FIX_TYPE: 3 = 3D fix)."""

    north_m: float
    east_m: float
    velocity_north_m_s: float
    velocity_east_m_s: float
    speed_m_s: float
    course_rad: float
    fix_type: int
    eph_m: float
    satellites: int


@dataclass(frozen=True, slots=True)
class Estimate:
    """The flight controller's fused estimate (heading true, (-pi, pi])."""

    north_m: float
    east_m: float
    velocity_north_m_s: float
    velocity_east_m_s: float
    heading_rad: float
    yaw_rate_rad_s: float


_BLOCK = 1024
"""Standard normals drawn per block: sample ``k`` of a stream is element ``k`` whatever the calls."""

MARKOV_GRID_S = 0.05
"""Fixed time step of every Gauss-Markov process (linear interpolation between its grid points).

Small against the shortest time constant (the fused velocity error's 2 s: the interpolation lowers the
deviation between grid points by under 1 %), and the same for any figures, so the draws are too.
"""

_INDEX_SLACK = 1e-6
"""Sample ``k`` starts at ``k / rate``: slack of a time computed as ``k / rate`` a rounding error short."""


class _Normals:
    """An endless sequence of standard normals, element ``k`` a function of the generator and ``k`` only."""

    def __init__(self, rng: np.random.Generator, size: int = 1) -> None:
        self._rng = rng
        self._size = size
        self._base = 0
        self._block: list[list[float]] = rng.standard_normal((_BLOCK, size)).tolist()

    def sample(self, k: int) -> list[float]:
        """Element ``k`` (``size`` normals); ``k`` never below the start of the block last read."""
        while k >= self._base + _BLOCK:
            self._base += _BLOCK
            self._block = self._rng.standard_normal((_BLOCK, self._size)).tolist()
        return self._block[max(0, k - self._base)]


class _White:
    """White noise sampled at ``rate_hz``: sample ``k = floor(t * rate_hz)`` holds over ``[k, k + 1) / rate_hz``.

    Samples are drawn in order of ``k`` from the stream's own generator (skipped ones drawn and discarded), so
    a reading depends on its time alone, not on how often or when the sensor was read before.
    """

    def __init__(self, rate_hz: float, rng: np.random.Generator, size: int) -> None:
        if not (math.isfinite(rate_hz) and rate_hz > 0.0):
            msg = f"sensor rate must be positive and finite, got {rate_hz!r}"
            raise ValueError(msg)
        self._rate_hz = rate_hz
        self._normals = _Normals(rng, size)

    def at(self, t_s: float) -> list[float]:
        return self._normals.sample(math.floor(max(0.0, t_s) * self._rate_hz + _INDEX_SLACK))


class _Markov:
    """A first-order Gauss-Markov process, optionally through a first-order smoother, on a fixed time grid.

    The process starts stationary at ``t = 0`` and steps every :data:`MARKOV_GRID_S`; a reading at ``t`` is the
    linear interpolation between the grid points around ``t``, so it depends on ``t`` alone. Times before the
    grid point the process has reached read that point (the simulator's times never go back).

    Parameters
    ----------
    sigma : float
        Stationary standard deviation (of the smoothed output when ``smoothing_s`` > 0).
    tau_s : float
        Time constant of the Gauss-Markov process.
    smoothing_s : float
        Time constant of the smoother (0: none), which removes the step-to-step roughness of a first-order
        process.
    rng : numpy.random.Generator
        This process's own generator.
    """

    def __init__(self, sigma: float, tau_s: float, smoothing_s: float, rng: np.random.Generator) -> None:
        drive_sigma = sigma * math.sqrt((tau_s + smoothing_s) / tau_s)
        a = math.exp(-MARKOV_GRID_S / tau_s)
        self._a = a
        self._q = drive_sigma * math.sqrt(1.0 - a * a)
        self._b = 1.0 - math.exp(-MARKOV_GRID_S / smoothing_s) if smoothing_s > 0.0 else 1.0
        self._normals = _Normals(rng)
        self._k = 0
        self._drive = drive_sigma * self._normals.sample(0)[0]
        self._value = self._drive
        self._next_drive, self._next_value = self._step(1)

    def _step(self, k: int) -> tuple[float, float]:
        """Drive and output at grid point ``k`` from those at ``k - 1`` (held in ``_drive``, ``_value``)."""
        drive = self._a * self._drive + self._q * self._normals.sample(k)[0]
        return drive, self._value + self._b * (drive - self._value)

    def at(self, t_s: float) -> float:
        u = max(0.0, t_s) / MARKOV_GRID_S
        k = math.floor(u)
        while self._k < k:
            self._k += 1
            self._drive, self._value = self._next_drive, self._next_value
            self._next_drive, self._next_value = self._step(self._k + 1)
        w = min(1.0, max(0.0, u - self._k))
        return self._value + w * (self._next_value - self._value)


class Sensors:
    """Noisy readings of the truth.

    Parameters
    ----------
    rates : SensorRates
        Rates of the GPS, compass and gyro (the gyro's bandwidth sets its per-sample noise).
    seed : int
        Seed of every noise process.
    declination_rad : float
        Magnetic declination (east positive) applied to the compass.
    noise : NoiseFigures, optional
        Noise levels (default: VESSEL.md's, the ``"standard"`` profile; a world's are ``world.sensor_noise``).
    """

    def __init__(
        self,
        rates: SensorRates,
        seed: int,
        declination_rad: float = DECLINATION_ECHO_PARK_RAD,
        noise: NoiseFigures | None = None,
    ) -> None:
        self.rates = rates
        self.declination_rad = declination_rad
        self.noise = noise or NoiseFigures()
        n = self.noise
        # One generator per noise source, so no source's draws depend on how often another one is read.
        streams = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(9))
        constants = next(streams)
        slow = n.gps_slow_sigma_m, n.gps_slow_tau_s, n.gps_slow_smoothing_s
        self._slow_north = _Markov(*slow, next(streams))
        self._slow_east = _Markov(*slow, next(streams))
        self._fused_vn = _Markov(n.fused_velocity_sigma_m_s, n.fused_velocity_tau_s, 0.0, next(streams))
        self._fused_ve = _Markov(n.fused_velocity_sigma_m_s, n.fused_velocity_tau_s, 0.0, next(streams))
        self._fused_heading = _Markov(n.fused_heading_sigma_rad, n.fused_heading_tau_s, 0.0, next(streams))
        self._gps_white = _White(rates.gps_hz, next(streams), 4)  # north, east, v_north, v_east
        self._compass_white = _White(rates.compass_hz, next(streams), 1)
        self._gyro_white = _White(rates.gyro_hz, next(streams), 1)
        self.compass_bias_rad = n.compass_bias_rad * (1.0 if constants.random() < 0.5 else -1.0)
        self.compass_deviation_phase_rad = float(constants.uniform(0.0, math.tau))
        self.gyro_bias_rad_s = n.gyro_bias_sigma_rad_s * float(constants.standard_normal())
        self.fused_yaw_rate_bias_rad_s = n.fused_yaw_rate_bias_rad_s * (1.0 if constants.random() < 0.5 else -1.0)
        self._gyro_sigma = n.gyro_density_rad_s_sqrt_hz * math.sqrt(0.5 * rates.gyro_hz)

    def slow_position_error_m(self, t_s: float) -> tuple[float, float]:
        """The shared slowly varying position error (north, east) at ``t_s``, bounded."""
        bound = self.noise.fused_error_bound_sigmas * self.noise.gps_slow_sigma_m
        en = max(-bound, min(bound, self._slow_north.at(t_s)))
        ee = max(-bound, min(bound, self._slow_east.at(t_s)))
        return en, ee

    def gps(self, truth: Truth) -> GpsFix:
        """One GPS fix of ``truth``."""
        n = self.noise
        en, ee = self.slow_position_error_m(truth.t_s)
        white = self._gps_white.at(truth.t_s)
        vn = truth.velocity_north_m_s + n.gps_velocity_sigma_m_s * white[2]
        ve = truth.velocity_east_m_s + n.gps_velocity_sigma_m_s * white[3]
        return GpsFix(
            north_m=truth.north_m + en + n.gps_white_sigma_m * white[0],
            east_m=truth.east_m + ee + n.gps_white_sigma_m * white[1],
            velocity_north_m_s=vn,
            velocity_east_m_s=ve,
            speed_m_s=math.hypot(vn, ve),
            course_rad=math.atan2(ve, vn),
            fix_type=n.gps_fix_type,
            eph_m=math.hypot(n.gps_slow_sigma_m, n.gps_white_sigma_m) * math.sqrt(2.0),
            satellites=12,
        )

    def _deviation(self, magnetic_rad: float) -> float:
        return self.noise.compass_deviation_rad * math.sin(magnetic_rad + self.compass_deviation_phase_rad)

    def compass(self, truth: Truth) -> float:
        """Heading (true, (-pi, pi]) from the magnetometer: noise, bias and deviation, declination applied."""
        return self.compass_of(truth.heading_rad, truth.t_s)

    def compass_of(self, heading_rad: float, t_s: float) -> float:
        """:meth:`compass` of a true heading at time ``t_s`` alone (no :class:`Truth` snapshot needed)."""
        magnetic = heading_rad - self.declination_rad
        reading = (
            magnetic
            + self.compass_bias_rad
            + self._deviation(magnetic)
            + self.noise.compass_white_sigma_rad * self._compass_white.at(t_s)[0]
        )
        return wrap_to_pi(reading + self.declination_rad)

    def gyro(self, truth: Truth) -> float:
        """Yaw rate (rad/s, + bow to starboard) from the rate gyro: turn-on bias plus white noise."""
        return self.gyro_of(truth.r_rad_s, truth.t_s)

    def gyro_of(self, yaw_rate_rad_s: float, t_s: float) -> float:
        """:meth:`gyro` of a true yaw rate at time ``t_s`` alone (no :class:`Truth` snapshot needed)."""
        return yaw_rate_rad_s + self.gyro_bias_rad_s + self._gyro_sigma * self._gyro_white.at(t_s)[0]

    def fc_state(self, truth: Truth) -> tuple[float, float, float, float, float, float, float]:
        """What a flight controller reports of ``truth``: (t_s, north_m, east_m, v_n, v_e, heading_rad, yaw_rate).

        The fused position and velocity (GLOBAL_POSITION_INT), the compass heading and the gyro rate
        (ATTITUDE), in the order of ``guidance.VesselState``, each as :meth:`fused`, :meth:`compass` and
        :meth:`gyro` read it.
        """
        est = self.fused(truth)
        return (
            truth.t_s,
            est.north_m,
            est.east_m,
            est.velocity_north_m_s,
            est.velocity_east_m_s,
            self.compass(truth),
            self.gyro(truth),
        )

    def fused(self, truth: Truth) -> Estimate:
        """The flight controller's fused estimate of ``truth`` (smooth, bounded slowly varying error)."""
        en, ee = self.slow_position_error_m(truth.t_s)
        magnetic = truth.heading_rad - self.declination_rad
        heading = (
            truth.heading_rad + self.compass_bias_rad + self._deviation(magnetic) + self._fused_heading.at(truth.t_s)
        )
        return Estimate(
            north_m=truth.north_m + en,
            east_m=truth.east_m + ee,
            velocity_north_m_s=truth.velocity_north_m_s + self._fused_vn.at(truth.t_s),
            velocity_east_m_s=truth.velocity_east_m_s + self._fused_ve.at(truth.t_s),
            heading_rad=wrap_to_pi(heading),
            yaw_rate_rad_s=truth.r_rad_s + self.fused_yaw_rate_bias_rad_s,
        )
