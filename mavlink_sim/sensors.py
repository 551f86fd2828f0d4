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

Every call advances that sensor's own noise process to ``truth.t_s``; the slowly varying position error is
shared by :meth:`Sensors.gps` and :meth:`Sensors.fused`. Random numbers come from
``numpy.random.default_rng(seed)``: the same seed and call sequence give the same readings.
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


class _Markov:
    """A first-order Gauss-Markov process advanced to an absolute time (variable step)."""

    def __init__(self, sigma: float, tau_s: float, rng: np.random.Generator) -> None:
        self.sigma = sigma
        self.tau_s = tau_s
        self.rng = rng
        self.value = sigma * float(rng.standard_normal())
        self.t_s: float | None = None

    def at(self, t_s: float) -> float:
        if self.t_s is None:
            self.t_s = t_s
        elif t_s > self.t_s:
            a = math.exp(-(t_s - self.t_s) / self.tau_s)
            self.value = a * self.value + self.sigma * math.sqrt(1.0 - a * a) * float(self.rng.standard_normal())
            self.t_s = t_s
        return self.value


class _SmoothMarkov:
    """A Gauss-Markov process passed through a first-order smoother (stationary deviation ``sigma``).

    A slowly varying error without the step-to-step roughness of a first-order process.
    """

    def __init__(self, sigma: float, tau_s: float, smoothing_s: float, rng: np.random.Generator) -> None:
        self._driver = _Markov(sigma * math.sqrt((tau_s + smoothing_s) / tau_s), tau_s, rng)
        self._smoothing_s = smoothing_s
        self.value = self._driver.value
        self.t_s: float | None = None

    def at(self, t_s: float) -> float:
        if self.t_s is None or t_s > self.t_s:
            previous = self.t_s
            drive = self._driver.at(t_s)
            if previous is not None:
                self.value += (1.0 - math.exp(-(t_s - previous) / self._smoothing_s)) * (drive - self.value)
            self.t_s = t_s
        return self.value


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
        root = np.random.SeedSequence(seed)
        gps_rng, fused_rng, compass_rng, gyro_rng, slow_rng = (np.random.default_rng(s) for s in root.spawn(5))
        self._gps_rng = gps_rng
        self._compass_rng = compass_rng
        self._gyro_rng = gyro_rng
        self._slow_north = _SmoothMarkov(n.gps_slow_sigma_m, n.gps_slow_tau_s, n.gps_slow_smoothing_s, slow_rng)
        self._slow_east = _SmoothMarkov(n.gps_slow_sigma_m, n.gps_slow_tau_s, n.gps_slow_smoothing_s, slow_rng)
        self._fused_vn = _Markov(n.fused_velocity_sigma_m_s, n.fused_velocity_tau_s, fused_rng)
        self._fused_ve = _Markov(n.fused_velocity_sigma_m_s, n.fused_velocity_tau_s, fused_rng)
        self._fused_heading = _Markov(n.fused_heading_sigma_rad, n.fused_heading_tau_s, fused_rng)
        self.compass_bias_rad = n.compass_bias_rad * (1.0 if compass_rng.random() < 0.5 else -1.0)
        self.compass_deviation_phase_rad = float(compass_rng.uniform(0.0, math.tau))
        self.gyro_bias_rad_s = n.gyro_bias_sigma_rad_s * float(gyro_rng.standard_normal())
        self.fused_yaw_rate_bias_rad_s = n.fused_yaw_rate_bias_rad_s * (1.0 if gyro_rng.random() < 0.5 else -1.0)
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
        rng = self._gps_rng
        en, ee = self.slow_position_error_m(truth.t_s)
        white = rng.standard_normal(4).tolist()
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
        return self.compass_of(truth.heading_rad)

    def compass_of(self, heading_rad: float) -> float:
        """:meth:`compass` of a true heading alone (no :class:`Truth` snapshot needed)."""
        magnetic = heading_rad - self.declination_rad
        reading = (
            magnetic
            + self.compass_bias_rad
            + self._deviation(magnetic)
            + self.noise.compass_white_sigma_rad * float(self._compass_rng.standard_normal())
        )
        return wrap_to_pi(reading + self.declination_rad)

    def gyro(self, truth: Truth) -> float:
        """Yaw rate (rad/s, + bow to starboard) from the rate gyro: turn-on bias plus white noise."""
        return self.gyro_of(truth.r_rad_s)

    def gyro_of(self, yaw_rate_rad_s: float) -> float:
        """:meth:`gyro` of a true yaw rate alone (no :class:`Truth` snapshot needed)."""
        return yaw_rate_rad_s + self.gyro_bias_rad_s + self._gyro_sigma * float(self._gyro_rng.standard_normal())

    def fc_state(self, truth: Truth) -> tuple[float, float, float, float, float, float, float]:
        """What a flight controller reports of ``truth``: (t_s, north_m, east_m, v_n, v_e, heading_rad, yaw_rate).

        The fused position and velocity (GLOBAL_POSITION_INT), the compass heading and the gyro rate
        (ATTITUDE), in the order of ``guidance.VesselState``; the noise processes advance as
        :meth:`fused`, :meth:`compass` and :meth:`gyro` called in that order.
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
