"""Guidance parameters: NSB tasks (``NSB_``), supervisor (``SUP_``) and maneuvering (``MAN_``).

Paper values (Arrichiello et al., 2009): lambda1 = 1, lambda2 = 0.1, speed saturated to 1 m/s,
a target counts as reached within 1.5 m. The other defaults are tuned on the QBoat-I profile so that
the kinematic and the dynamic Echo Park runs succeed; the reason for each is in its description.

Maneuvering gains (``MAN_KP1`` .. ``MAN_I_MAX``) were chosen with ``scripts/dynamic_echo_park.py``:
the full Echo Park mission on the simulator's QBoat-I dynamics with the scenario's wind and gusts and
the noisy flight-controller estimate, over several seeds, comparing course-error RMS in steady transit,
the overshoot after turns of more than 45 deg, the time to turn, U / U_NSB and rudder reversals (a
limit-cycle indicator). The heading loop is a PD on the course error, so the rudder (about 16 N m/rad
at 1 m/s) with Kp2 = 1 and the hull's own yaw damping (about 21 N m s at 1 m/s) plus Kd2 = 1 give a
heading mode near 0.9 rad/s with damping above 0.8; overshoot after large turns stays near 10 deg,
most of it the sideslip that the course carries after the heading has arrived. Raising Kp2 only made
the rudder chatter on the course-over-ground noise; raising Kd2 above 1 slowed turns. The
differential-thrust PD matters at low speed (after each target, station keeping) where the rudder
has little authority. The surge PI integrates ``e_U cos(e_chi/2)^4`` (see guidance/heading.py), which
removed a 20 % speed overshoot after each turn.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from params.spec import ParamSpec, ParamType
from params.values import param

__all__ = ["GUIDANCE_SPECS", "ManeuveringParams", "NsbParams", "SupervisorParams"]

_DEG = math.pi / 180.0

GUIDANCE_SPECS: tuple[ParamSpec, ...] = (
    # --- NSB tasks -------------------------------------------------------------------------------
    ParamSpec("NSB_LAMBDA1", 1.0, 0.0, 10.0, "1/s", "Obstacle-avoidance task gain (paper: 1)"),
    ParamSpec("NSB_LAMBDA2", 0.1, 0.0, 5.0, "1/s", "Move-to-target task gain (paper: 0.1)"),
    ParamSpec("NSB_VMAX", 1.0, 0.05, 5.0, "m/s", "Commanded speed saturation (paper: 1)"),
    ParamSpec(
        "NSB_SHORE_MARGIN",
        4.5,
        0.0,
        50.0,
        "m",
        "Keep-inside margin from an inclusion fence (as NSB_ZONE_BUF: the GPS error and the turn)",
    ),
    ParamSpec(
        "NSB_ESC_TAN", 0.17, 0.0, 1.0, "", "Escape when the target's tangent share at a zone is below this (sin 10 deg)"
    ),
    ParamSpec("NSB_ESC_TIME", 12.0, 1.0, 600.0, "s", "Escape when avoiding this long without getting closer"),
    ParamSpec("NSB_ESC_DIST", 1.0, 0.1, 50.0, "m", "Getting this much closer (or moving this far) counts as progress"),
    ParamSpec(
        "NSB_PINCH_DIST",
        3.0,
        0.0,
        50.0,
        "m",
        "Two opposing zones leaving a passage narrower than this block it: escape round the far side",
    ),
    # --- keeping the zones (issue 8) ---------------------------------------------------------------
    # The zone is the operator's margin: guidance keeps the boat NSB_ZONE_BUF outside it (by the
    # estimate), and limits the speed of closing on that buffered edge to NSB_BARRIER_K times the
    # distance to it (a barrier on the closing speed, composed as the same set-based task). The
    # closing speed the boat already has, carried NSB_LOOKAHEAD ahead, counts too: the hull turns on
    # a 3-5 m circle and its course lags the guidance by about a second.
    ParamSpec(
        "NSB_ZONE_BUF",
        4.5,
        0.0,
        50.0,
        "m",
        "Keep this far outside every exclusion zone: 2.8 sigma of a standard GPS's slow error (1.6 m) plus the"
        " turn; shrinks for a target nearer the zone",
    ),
    ParamSpec(
        "NSB_BARRIER_K",
        0.25,
        0.0,
        10.0,
        "1/s",
        "Closing speed on a zone's buffered edge at most this x the distance to it (0: act only inside)",
    ),
    ParamSpec(
        "NSB_LOOKAHEAD",
        1.5,
        0.0,
        30.0,
        "s",
        "The boat's own closing speed, carried this far ahead, counts in the barrier (course lag)",
    ),
    # --- supervisor ------------------------------------------------------------------------------
    ParamSpec("SUP_REACH_RAD", 1.5, 0.1, 50.0, "m", "Target reached within this distance (paper: 1.5)"),
    ParamSpec(
        "SUP_ORDER",
        0,
        0,
        1,
        "enum",
        "Target order: nearest unvisited (paper) or mission order",
        ParamType.INT8,
        {0: "nearest", 1: "mission"},
    ),
    ParamSpec(
        "SUP_STALL_TIME",
        300.0,
        1.0,
        3600.0,
        "s",
        "Skip a target after this long without progress; a detour round the Echo Park fountain zone takes 150 s",
    ),
    ParamSpec("SUP_STALL_DIST", 2.0, 0.1, 100.0, "m", "Progress: getting this much closer resets the stall timer"),
    ParamSpec(
        "SUP_HOLD_RAD",
        2.0,
        0.5,
        100.0,
        "m",
        "Station-keeping radius around the restore point (drive back beyond 0.6 of it: 1.2 m, RTK holds 1.5 m)",
    ),
    ParamSpec("SUP_HOLD_TIME", 30.0, 0.0, 3600.0, "s", "Restore counts as reached after holding this long"),
    ParamSpec("SUP_HOLD_SPD", 0.3, 0.0, 5.0, "m/s", "Least speed asked for when station keeping drives back"),
    # --- route layer (issue 8) ---------------------------------------------------------------------
    ParamSpec(
        "SUP_ROUTE",
        1,
        0,
        1,
        "enum",
        "Route round the zones (visibility graph, shortest path) or straight to the target (paper)",
        ParamType.INT8,
        {0: "straight", 1: "route"},
    ),
    ParamSpec(
        "SUP_ROUTE_MARGIN",
        0.5,
        0.0,
        50.0,
        "m",
        "The route keeps this much beyond NSB_ZONE_BUF / NSB_SHORE_MARGIN (room to turn at its corners)",
    ),
    ParamSpec("SUP_ROUTE_PERIOD", 1.0, 0.1, 60.0, "s", "Re-plan from where the boat is this often"),
    ParamSpec(
        "SUP_VIA_RAD",
        6.0,
        0.5,
        50.0,
        "m",
        "A route corner counts as passed within this distance (about a turning circle)",
    ),
    ParamSpec(
        "SUP_ZONE_WARN",
        1.0,
        0.0,
        50.0,
        "m",
        "Warn the operator once the estimate is this deep in a zone (or outside the fence); again after leaving",
    ),
    # --- maneuvering -----------------------------------------------------------------------------
    # Gains tuned on the QBoat-I dynamics (mavlink_sim Boat, Echo Park wind and gusts, noisy fused
    # estimate, compass and gyro at 10 Hz: scripts/dynamic_echo_park.py). At 1 m/s the rudder gives
    # about 9 N m at 35 deg, the thrusters at most 3 N m, so the rudder steers at cruise and the
    # differential thrust turns the boat at the low speeds after each target and when holding.
    ParamSpec(
        "MAN_KP1",
        2.0,
        0.0,
        100.0,
        "N m/rad",
        "Heading P gain on differential thrust (eq. 10); 2 (was 1.2) turns 10 % faster at low speed",
    ),
    ParamSpec(
        "MAN_KD1",
        1.5,
        0.0,
        100.0,
        "N m s/rad",
        "Yaw-rate D gain on differential thrust (eq. 10); 1.5 damps the stronger P (no added overshoot)",
    ),
    ParamSpec(
        "MAN_KP2",
        1.0,
        0.0,
        10.0,
        "rad/rad",
        "Heading P gain on rudder angle (eq. 11); higher raises rudder chatter from course noise",
    ),
    ParamSpec(
        "MAN_KD2",
        1.0,
        0.0,
        10.0,
        "rad s/rad",
        "Yaw-rate D gain on rudder angle (eq. 11); 1 (was 0.4): course error rms 4.2 -> 3.6 deg in gusts",
    ),
    ParamSpec(
        "MAN_KP3",
        30.0,
        0.0,
        500.0,
        "N s/m",
        "Surge P gain on total thrust (eq. 12); 30 with KI3 4 keeps U within 6 % of U_NSB (p95)",
    ),
    ParamSpec(
        "MAN_KI3",
        4.0,
        0.0,
        500.0,
        "N/m",
        "Surge I gain on total thrust (eq. 12); about critical damping for the 53 kg surge mass",
    ),
    ParamSpec(
        "MAN_I_MAX",
        15.0,
        0.0,
        100.0,
        "N",
        "Surge integrator limit (anti-windup); the drag at 1 m/s is about 7 N plus wind",
    ),
    ParamSpec("MAN_COG_MIN_SPD", 0.3, 0.0, 5.0, "m/s", "Below this speed the course is the heading"),
    ParamSpec("MAN_RUD_MAX", 35.0 * _DEG, 0.0, 1.2, "rad", "Rudder angle limit"),
    ParamSpec("MAN_THR_FWD", 10.0, 0.0, 1000.0, "N", "Forward thrust limit of one thruster"),
    ParamSpec("MAN_THR_REV", 5.0, 0.0, 1000.0, "N", "Reverse thrust limit of one thruster (magnitude)"),
    ParamSpec("MAN_THR_SPACING", 0.40, 0.01, 10.0, "m", "Distance between the two thrusters (b)"),
)


@dataclass(frozen=True, slots=True)
class NsbParams:
    """NSB task gains and saturation."""

    obstacle_gain: float = param("NSB_LAMBDA1")
    target_gain: float = param("NSB_LAMBDA2")
    max_speed_m_s: float = param("NSB_VMAX")
    shore_margin_m: float = param("NSB_SHORE_MARGIN")
    escape_tangent_ratio: float = param("NSB_ESC_TAN")
    escape_time_s: float = param("NSB_ESC_TIME")
    escape_progress_m: float = param("NSB_ESC_DIST")
    pinch_m: float = param("NSB_PINCH_DIST")
    zone_buffer_m: float = param("NSB_ZONE_BUF")
    barrier_gain: float = param("NSB_BARRIER_K")
    lookahead_s: float = param("NSB_LOOKAHEAD")


@dataclass(frozen=True, slots=True)
class SupervisorParams:
    """Target selection, acceptance, skipping and station keeping."""

    reach_radius_m: float = param("SUP_REACH_RAD")
    order: int = param("SUP_ORDER")
    stall_time_s: float = param("SUP_STALL_TIME")
    stall_progress_m: float = param("SUP_STALL_DIST")
    hold_radius_m: float = param("SUP_HOLD_RAD")
    hold_time_s: float = param("SUP_HOLD_TIME")
    hold_speed_m_s: float = param("SUP_HOLD_SPD")
    route: int = param("SUP_ROUTE")
    route_margin_m: float = param("SUP_ROUTE_MARGIN")
    route_period_s: float = param("SUP_ROUTE_PERIOD")
    via_radius_m: float = param("SUP_VIA_RAD")
    zone_warn_m: float = param("SUP_ZONE_WARN")


@dataclass(frozen=True, slots=True)
class ManeuveringParams:
    """Heading autopilot (differential thrust and rudder), surge PI, actuator limits."""

    kp_diff: float = param("MAN_KP1")
    kd_diff: float = param("MAN_KD1")
    kp_rudder: float = param("MAN_KP2")
    kd_rudder: float = param("MAN_KD2")
    kp_surge: float = param("MAN_KP3")
    ki_surge: float = param("MAN_KI3")
    integrator_limit_n: float = param("MAN_I_MAX")
    course_min_speed_m_s: float = param("MAN_COG_MIN_SPD")
    rudder_max_rad: float = param("MAN_RUD_MAX")
    thrust_forward_max_n: float = param("MAN_THR_FWD")
    thrust_reverse_max_n: float = param("MAN_THR_REV")
    thruster_spacing_m: float = param("MAN_THR_SPACING")
