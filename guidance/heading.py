"""Maneuvering: heading autopilot (differential thrust and rudder), surge PI, thrust allocation.

Symbols
-------
chi : course, the direction of the velocity over ground (``atan2(v_e, v_n)``); below
``MAN_COG_MIN_SPD`` the course is meaningless and the heading psi stands in for it.
e_chi = wrap(chi_NSB - chi) : course error. r : yaw rate (+ bow to starboard, NED).
U : speed over ground, e_U = U_NSB - U. t_l, t_r : left / right thrust (N, + forward). b : thruster
spacing. delta : rudder angle (+ bow to starboard).

Notes
-----
Sign convention (NED, the simulator's): more thrust on the left thruster turns the bow to starboard,
so the thrusters' yaw moment is N = (t_l - t_r) b / 2. The paper writes eq. 10 as
(t_r - t_l) b / 2 = Kp1 e + Kd1 r with its own axes; here the same PD reads

* eq. 10: N_d = Kp1 e_chi - Kd1 r, i.e. t_l - t_r = 2 N_d / b (the D term damps the turn);
* eq. 11: delta = Kp2 e_chi - Kd2 r, clipped to +-``MAN_RUD_MAX``;
* eq. 12: t_l + t_r = (Kp3 e_U + I) cos(e_chi / 2)^4 with I = integral of Ki3 e_U cos(e_chi / 2)^4 dt,
  clamped to +-``MAN_I_MAX`` and frozen while the allocation saturates in the direction e_U pushes
  (conditional integration: anti-windup). The cos^4 factor gives full surge only when the course error
  is small; applying it to the integrand as well keeps the integrator from winding up during a turn
  (the speed error is large then, but the demand is cut), which on the QBoat-I dynamics made the
  speed overshoot U_NSB by 20 % after every target.
* station keeping (``hold_heading``): the heading is steered with differential thrust and the surge
  brakes the velocity along the bow, t_l + t_r = -Kp3 (v . bow): without it the hull, whose surge
  damping is only about 2 N s/m at low speed, glides several metres past the point.

Allocation keeps turning authority first: the differential D = t_l - t_r is clipped to what the pair
can give (|D| <= T_fwd + T_rev), then the sum S = t_l + t_r to the interval that leaves both thrusters
inside [-T_rev, T_fwd] for that D.

:func:`maneuver` is pure: it returns the demand and the *new* surge integrator; nothing is hidden in
an object, so a trajectory can be replayed exactly.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from guidance._records import new_record
from guidance.geometry import wrap_angle, wrap_to_pi
from guidance.types import ActuatorCommand
from params import ManeuveringParams

_HALF_PI = 0.5 * math.pi

__all__ = [
    "ManeuverOutput",
    "allocate",
    "allocate_surge_first",
    "course_over_ground",
    "maneuver",
]


class ManeuverOutput(NamedTuple):
    """One maneuvering step.

    A NamedTuple rather than a frozen dataclass (the house default): one is built every control
    period. Immutable all the same; read it by attribute name.

    Attributes
    ----------
    thrust_left_n, thrust_right_n, rudder_rad
        The command: thrusts (N) and rudder (rad), within the limits.
    surge_integral_n
        The surge integrator I for the next step (the controller's only memory).
    course_rad
        chi used (course over ground, or the heading below ``MAN_COG_MIN_SPD``).
    heading_error_rad
        e_chi = wrap(chi_NSB - chi) (or the long way round, see ``turn_sign``).
    speed_m_s, speed_error_m_s
        U and e_U = U_NSB - U.
    moment_n_m, surge_n
        The PD yaw-moment demand (eq. 10) and the total thrust after allocation.
    """

    thrust_left_n: float
    thrust_right_n: float
    rudder_rad: float
    surge_integral_n: float
    course_rad: float
    heading_error_rad: float
    speed_m_s: float
    speed_error_m_s: float
    moment_n_m: float
    surge_n: float

    @property
    def command(self) -> ActuatorCommand:
        """The thrusts and the rudder as an :class:`~guidance.types.ActuatorCommand`."""
        return ActuatorCommand(self.thrust_left_n, self.thrust_right_n, self.rudder_rad)


def course_over_ground(velocity_n_m_s: float, velocity_e_m_s: float, heading_rad: float, min_speed_m_s: float) -> float:
    """Course chi = atan2(v_e, v_n), or the heading when the speed is below ``min_speed_m_s``."""
    if math.hypot(velocity_n_m_s, velocity_e_m_s) < min_speed_m_s:
        return wrap_to_pi(heading_rad)
    return math.atan2(velocity_e_m_s, velocity_n_m_s)


def allocate(surge_n: float, moment_n_m: float, gains: ManeuveringParams) -> tuple[float, float, float]:
    """Split a total thrust and a yaw moment over the two thrusters, turning first.

    Parameters
    ----------
    surge_n
        Wanted t_l + t_r (N).
    moment_n_m
        Wanted yaw moment N (N m, + bow to starboard).
    gains
        Thruster limits ``MAN_THR_FWD`` / ``MAN_THR_REV`` and spacing ``MAN_THR_SPACING``.

    Returns
    -------
    tuple
        (t_l, t_r, S): each thrust in [-T_rev, T_fwd]; S the total actually allocated.
    """
    fwd = gains.thrust_forward_max_n
    rev = gains.thrust_reverse_max_n
    diff_max = fwd + rev
    diff = _clamp(2.0 * moment_n_m / gains.thruster_spacing_m, -diff_max, diff_max)
    magnitude = abs(diff)
    total = _clamp(surge_n, -2.0 * rev + magnitude, 2.0 * fwd - magnitude)
    # guard the last ulp so that the limits hold exactly
    left = _clamp(0.5 * (total + diff), -rev, fwd)
    right = _clamp(0.5 * (total - diff), -rev, fwd)
    return left, right, total


def allocate_surge_first(surge_n: float, moment_n_m: float, gains: ManeuveringParams) -> tuple[float, float, float]:
    """Split a total thrust and a yaw moment over the two thrusters, the total first (station keeping).

    The total S is clipped to [-2 T_rev, 2 T_fwd], then the differential D to what keeps both thrusters
    within their limits for that S, ``|D| <= min(2 T_fwd - S, 2 T_rev + S)``. Turning first would let a
    full spin (t_l = T_fwd, t_r = -T_rev) push the hull forward with T_fwd - T_rev, since reverse thrust
    is weaker; this keeps a braking or zero total whatever the turn asks.

    Returns
    -------
    tuple
        (t_l, t_r, S), as :func:`allocate`.
    """
    fwd = gains.thrust_forward_max_n
    rev = gains.thrust_reverse_max_n
    total = _clamp(surge_n, -2.0 * rev, 2.0 * fwd)
    # max(min(2 T_fwd - S, 2 T_rev + S), 0) with comparisons (see _clamp)
    room = 2.0 * fwd - total
    if 2.0 * rev + total < room:  # noqa: PLR1730
        room = 2.0 * rev + total
    if room < 0.0:  # noqa: PLR1730
        room = 0.0
    diff = _clamp(2.0 * moment_n_m / gains.thruster_spacing_m, -room, room)
    left = _clamp(0.5 * (total + diff), -rev, fwd)
    right = _clamp(0.5 * (total - diff), -rev, fwd)
    return left, right, total


def maneuver(  # noqa: PLR0917 - the control step calls it positionally (the hot path)
    surge_integral_n: float,
    velocity_n_m_s: float,
    velocity_e_m_s: float,
    heading_rad: float,
    yaw_rate_rad_s: float,
    speed_desired_m_s: float,
    course_desired_rad: float,
    gains: ManeuveringParams,
    dt_s: float,
    hold_heading: bool = False,
    turn_sign: float = 0.0,
) -> ManeuverOutput:
    """One period of the heading autopilot and surge PI (eqs. 10-12) plus allocation.

    Parameters
    ----------
    surge_integral_n
        The surge integrator I from the previous period (0 at the start).
    velocity_n_m_s, velocity_e_m_s
        Velocity over ground.
    heading_rad, yaw_rate_rad_s
        psi and r.
    speed_desired_m_s, course_desired_rad
        U_NSB and chi_NSB.
    gains
        The ``MAN_`` parameters.
    dt_s
        Time since the previous period (>= 0; 0 on the first call: no integration).
    hold_heading
        Station keeping: steer the *heading* to ``course_desired_rad`` with differential thrust, the
        surge braking the velocity along the bow, the integrator reset.
    turn_sign
        +1 starboard, -1 port, 0 the shorter way: forces the direction of a turn of more than 90 deg
        (near a zone the shorter way round can sweep the bow, and the hull's drift, through it).

    Returns
    -------
    ManeuverOutput
        The command, the new integrator and the quantities worth plotting.
    """
    speed = math.hypot(velocity_n_m_s, velocity_e_m_s)
    if hold_heading or speed < gains.course_min_speed_m_s:
        chi = wrap_angle(heading_rad)
    else:
        chi = math.atan2(velocity_e_m_s, velocity_n_m_s)
    error = wrap_angle(course_desired_rad - chi)
    if turn_sign != 0.0 and error * turn_sign < 0.0 and abs(error) > _HALF_PI:
        error += math.tau if turn_sign > 0.0 else -math.tau  # the long way round, away from the zone
    moment = gains.kp_diff * error - gains.kd_diff * yaw_rate_rad_s  # eq. 10
    rudder_max = gains.rudder_max_rad
    rudder = _clamp(gains.kp_rudder * error - gains.kd_rudder * yaw_rate_rad_s, -rudder_max, rudder_max)  # eq. 11
    speed_error = speed_desired_m_s - speed
    if hold_heading:
        # brake: the surge P term on the velocity along the bow (a coasting 48 kg hull would
        # otherwise glide metres past the point; against the drift it holds the boat)
        along = velocity_n_m_s * math.cos(heading_rad) + velocity_e_m_s * math.sin(heading_rad)
        left, right, total = allocate_surge_first(-gains.kp_surge * along, moment, gains)
        return new_record(ManeuverOutput, (left, right, rudder, 0.0, chi, error, speed, speed_error, moment, total))
    # eq. 12; the integrator sees the same cos^4 shaping as the demand: no wind-up while turning
    scale = math.cos(0.5 * error) ** 4
    limit = gains.integrator_limit_n
    integral = surge_integral_n + gains.ki_surge * speed_error * scale * (dt_s if dt_s > 0.0 else 0.0)
    integral = _clamp(integral, -limit, limit)
    wanted = (gains.kp_surge * speed_error + integral) * scale
    left, right, total = allocate(wanted, moment, gains)
    if (total < wanted and speed_error > 0.0) or (total > wanted and speed_error < 0.0):
        # saturated in the direction e_U pushes: do not wind up (but respect a lowered MAN_I_MAX)
        integral = _clamp(surge_integral_n, -limit, limit)
    return new_record(ManeuverOutput, (left, right, rudder, integral, chi, error, speed, speed_error, moment, total))


def _clamp(value: float, low: float, high: float) -> float:
    """``min(max(value, low), high)`` to the last bit (a NaN stays NaN), without the builtins' cost.

    The builtin ``min``/``max`` cost about 0.13 us per call here, a comparison 0.02 us; allocation and
    the controller clamp a dozen values a period.
    """
    if value < low:  # noqa: PLR1730 - the point is not to call max
        value = low
    return high if high < value else value
