"""Vessel profiles: the physical constants of a hull, by name.

Frame and signs
---------------
NED, body axes at the centre of gravity (x forward, y to starboard, z down), so the rigid-body inertia
matrix is diagonal, unless the profile puts them elsewhere on the centre line (``cg_x_m``: the CG that far
forward of the axes, Fossen's coupled 3-DOF rigid body). Hydrodynamic derivatives use Fossen's sign
convention: added masses ``X_udot``, ``Y_vdot``, ``N_rdot`` and damping derivatives are negative numbers.
The yaw moment of the thrusters is ``N = (b / 2) (T_left - T_right)``: more thrust on the left thruster
turns the bow to starboard (positive yaw rate ``r``). A positive rudder angle also turns the bow to starboard.

Profiles
--------
``qboat_i`` (default)
    OceanScience QBoat-I, the seed paper's boat: 2.13 m, 0.71 m, 48 kg, two bidirectional thrusters and a
    rudder. Everything except length, beam and mass is the engineering estimate of the project's vessel
    notes (VESSEL.md), used unchanged. Thrust: ``T = T_max c |c|``, +10 N forward, -5 N reverse per thruster.

``otter``
    Maritime Robotics Otter USV as published by Fossen (MSS ``otter.m`` / Python Vehicle Simulator,
    payload 25 kg at the origin): L 2.0 m, B 1.08 m, 55 + 25 kg, pontoons 0.395 m either side of the centre
    line, bollard thrust 24.4 kg forward / 13.6 kg reverse for both propellers together, ``X_u`` from the
    6-knot top speed, ``Y_v`` and ``N_r`` from 1 s time constants in sway and yaw, nonlinear yaw damping
    ``N_r 10 |r| r``, added masses by Fossen's best-practice rules. As MSS, the axes are at the coordinate
    origin midships with the CG 0.1375 m forward of it (hull CG 0.2 m, payload at the origin). Changes
    needed to fit this 3-DOF model (documented): the heave/roll/pitch dynamics and the CG height are left
    out; the strip-theory cross-flow drag (MSS ``crossFlowDrag``: one integral over the 2 m length with the draft
    0.195 m of the pontoons, Hoerner C_d about 1.3) is integrated exactly in closed form instead of MSS's
    21-strip sum; the propeller-speed time constant (0.1 s) is used as the thrust
    lag; the Otter has no rudder (area 0). Wind areas and coefficients are estimates (not published).

Measured open-loop numbers
--------------------------
From rest, RK4 at 0.01 s, no wind or current; ``scripts/bench_physics.py --responses`` reprints them and
``tests/sim_physics/test_known_answers.py`` asserts them.

===========================================  ===========  ==========  ====================
quantity                                     qboat_i      otter       VESSEL.md (qboat_i)
===========================================  ===========  ==========  ====================
top speed, both thrusters full forward       1.81 m/s     3.09 m/s    about 1.8 m/s
time to 63 % of top speed                    4.0 s        1.2 s       about 4 s
thrust per thruster for 1 m/s                3.5 N (35 %) 38.8 N      about 35 % of full
spin rate, +T_rev / -T_rev                   11.4 deg/s   16.7 deg/s  about 11 deg/s
turning radius at 1 m/s, 10 deg rudder       9.97 m       no rudder   about 10 m
turning radius at 1 m/s, 20 deg rudder       5.37 m       no rudder   about 5.4 m
turning radius at 1 m/s, 35 deg rudder       3.31 m       no rudder   about 3.3 m
turning radius at 1 m/s, thrust +-10 N       --           9.18 m
turning radius at 1 m/s, thrust +-20 N       --           6.25 m
turning radius, 110.8 N / 70.9 N             --           9.16 m
===========================================  ===========  ==========  ====================

The last row is issue 10's comparison with Fossen's Otter reduced to 3 DOF (``tests/sim_physics/
test_crossflow.py``): 9.16 m at 2.26 m/s, equal to that model. Before the full strip integral (only its
``|v| v`` and ``|r| r`` parts, folded into ``Y_vv`` and ``N_rr``) and with the axes at the CG, the Otter
turned on 7.14 m at 2.20 m/s there; the strip coupling makes it 8.24 m, the CG offset the rest.

The turning radii are steady radii (speed over ground / yaw rate) with the thrust that gives 1 m/s on a
straight course held constant, so the boat slows in the turn (QBoat-I: 0.94, 0.84, 0.68 m/s). The Otter's
turns use a thrust difference (``+d`` left, ``-d`` right) on top of its cruise thrust. Functions:
``mavlink_sim.response.straight_run``, ``spin_rate_rad_s``, ``cruise_thrust_n``, ``turning_radius_m``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["DEFAULT_VESSEL", "OTTER", "QBOAT_I", "VESSELS", "VesselProfile", "vessel"]


@dataclass(frozen=True, slots=True)
class VesselProfile:
    """Physical constants of one hull (SI units, body axes at the centre of gravity, Fossen's signs).

    Attributes
    ----------
    name : str
        Profile name used in ``world.toml`` (``[vessel] profile``) and on the command line.
    length_m, beam_m : float
        Hull length and beam; the hull footprint for contact checks is this rectangle.
    mass_kg : float
        Mass with batteries and payload.
    thruster_spacing_m : float
        Distance ``b`` between the two thrusters (each at ``b / 2`` from the centre line).
    thrust_forward_max_n, thrust_reverse_max_n : float
        Thrust of one thruster at full forward and at full reverse (magnitude).
    rudder_max_rad : float
        Rudder angle limit (0 for a hull without a rudder).
    yaw_inertia_kg_m2 : float
        Rigid-body yaw moment of inertia ``I_z`` about the body axes.
    cg_x_m : float
        Centre of gravity forward of the body axes' origin (0: the axes are at the CG).
    added_mass_surge_kg, added_mass_sway_kg, added_mass_yaw_kg_m2 : float
        ``X_udot``, ``Y_vdot``, ``N_rdot`` (negative).
    surge_damping_n_s_m, surge_damping_quadratic_n_s2_m2 : float
        ``X_u`` and ``X_uu`` (negative): surge force ``X_u u + X_uu |u| u``.
    sway_damping_n_s_m, sway_damping_per_speed_n_s2_m2, sway_damping_quadratic_n_s2_m2 : float
        Sway force ``(Y_v + Y_vu |u|) v + Y_vv |v| v`` (all negative).
    yaw_damping_n_m_s, yaw_damping_per_speed_n_s2, yaw_damping_quadratic_n_m_s2 : float
        Yaw moment ``(N_r + N_ru |u|) r + N_rr |r| r`` (all negative).
    crossflow_drag_n_s2_m3 : float
        Strip-theory cross-flow drag per metre of hull, ``k = 0.5 rho T C_d`` (positive; 0 for none): every
        strip at ``x`` along the ``length_m`` hull feels ``-k |v + x r| (v + x r)`` in sway, integrated for
        the sway force and the yaw moment (Fossen's ``crossFlowDrag``; see
        :func:`mavlink_sim.dynamics.crossflow_drag`). It couples sway and yaw in a turn, which the separate
        ``Y_vv |v| v`` and ``N_rr |r| r`` terms cannot.
    thruster_time_constant_s : float
        First-order lag of the thrust.
    thrust_deadband : float
        Normalised commands with ``|c|`` below this give no thrust.
    rudder_rate_max_rad_s : float
        Rudder slew-rate limit.
    rudder_x_m : float
        Longitudinal position of the rudder (negative: aft of the centre of gravity).
    rudder_area_m2, rudder_lift_slope_per_rad : float
        Rudder area and normal-force coefficient (``0.5 rho A C_L U_R^2 sin(alpha_e)``).
    wind_area_frontal_m2, wind_area_lateral_m2 : float
        Projected areas above the water line.
    wind_cx, wind_cy, wind_cn : float
        Fossen's simplified wind-load coefficients.
    water_density_kg_m3, air_density_kg_m3 : float
        Fluid densities.
    """

    name: str
    length_m: float
    beam_m: float
    mass_kg: float
    thruster_spacing_m: float
    thrust_forward_max_n: float
    thrust_reverse_max_n: float
    rudder_max_rad: float
    yaw_inertia_kg_m2: float
    cg_x_m: float
    added_mass_surge_kg: float
    added_mass_sway_kg: float
    added_mass_yaw_kg_m2: float
    surge_damping_n_s_m: float
    surge_damping_quadratic_n_s2_m2: float
    sway_damping_n_s_m: float
    sway_damping_per_speed_n_s2_m2: float
    sway_damping_quadratic_n_s2_m2: float
    yaw_damping_n_m_s: float
    yaw_damping_per_speed_n_s2: float
    yaw_damping_quadratic_n_m_s2: float
    thruster_time_constant_s: float
    thrust_deadband: float
    rudder_rate_max_rad_s: float
    rudder_x_m: float
    rudder_area_m2: float
    rudder_lift_slope_per_rad: float
    wind_area_frontal_m2: float
    wind_area_lateral_m2: float
    wind_cx: float
    wind_cy: float
    wind_cn: float
    crossflow_drag_n_s2_m3: float
    water_density_kg_m3: float = 1000.0
    air_density_kg_m3: float = 1.225


QBOAT_I = VesselProfile(
    name="qboat_i",
    length_m=2.13,
    beam_m=0.71,
    mass_kg=48.0,
    thruster_spacing_m=0.40,
    thrust_forward_max_n=10.0,
    thrust_reverse_max_n=5.0,
    rudder_max_rad=math.radians(35.0),
    yaw_inertia_kg_m2=13.6,
    cg_x_m=0.0,
    added_mass_surge_kg=-4.8,
    added_mass_sway_kg=-30.0,
    added_mass_yaw_kg_m2=-6.0,
    surge_damping_n_s_m=-2.0,
    surge_damping_quadratic_n_s2_m2=-5.0,
    sway_damping_n_s_m=-3.0,
    sway_damping_per_speed_n_s2_m2=-28.0,
    sway_damping_quadratic_n_s2_m2=-55.0,
    yaw_damping_n_m_s=-2.0,
    yaw_damping_per_speed_n_s2=-19.0,
    yaw_damping_quadratic_n_m_s2=-20.0,
    thruster_time_constant_s=0.2,
    thrust_deadband=0.02,
    rudder_rate_max_rad_s=math.radians(60.0),
    rudder_x_m=-1.0,
    rudder_area_m2=0.015,
    rudder_lift_slope_per_rad=2.1,
    wind_area_frontal_m2=0.25,
    wind_area_lateral_m2=0.55,
    wind_cx=0.6,
    wind_cy=0.8,
    wind_cn=0.10,
    # No strip-theory term: VESSEL.md's Y_vv and N_rr are whole-hull estimates calibrated, with the
    # speed-scaled linear terms, to its turning radii (10 / 5.4 / 3.3 m); a strip integral on top would
    # count the quadratic drag twice and move every calibrated figure.
    crossflow_drag_n_s2_m3=0.0,
    water_density_kg_m3=1000.0,
)


def _otter() -> VesselProfile:
    """The Otter USV from Fossen's published model (see the module docstring for what was adapted)."""
    g = 9.81
    rho = 1025.0
    length = 2.0
    hull_kg = 55.0
    payload_kg = 25.0
    mass = hull_kg + payload_kg
    cg_x_hull = 0.2  # hull CG 0.2 m forward of the origin; payload at the origin
    cg_x = hull_kg * cg_x_hull / mass
    inertia_origin = hull_kg * (0.25 * length) ** 2 + hull_kg * cg_x**2  # MSS Ig(3,3), hull + payload at CO
    inertia_rigid = inertia_origin + mass * cg_x**2  # MSS MRB(6,6) after the CG -> CO transform
    nabla_hull = hull_kg / rho
    surge_added = -2.7 * rho * nabla_hull ** (5.0 / 3.0) / length**2  # Fossen's addedMassSurge (Soeding)
    sway_added = -1.5 * hull_kg
    yaw_added = -1.7 * inertia_origin
    u_max = 6.0 * 0.5144  # 6 knots
    thrust_both_n = 24.4 * g  # bollard pull of both propellers
    draft = (mass / rho) / (2.0 * 0.4 * 0.25 * length)  # two pontoons, Cb 0.4, beam 0.25 m
    cd_2d = 1.3  # Hoerner, B / 2T = 0.64
    crossflow = 0.5 * rho * draft * cd_2d  # per metre of hull, one strip-theory integral for the hull
    yaw_m66 = inertia_rigid - yaw_added
    return VesselProfile(
        name="otter",
        length_m=length,
        beam_m=1.08,
        mass_kg=mass,
        thruster_spacing_m=2.0 * 0.395,
        thrust_forward_max_n=0.5 * thrust_both_n,
        thrust_reverse_max_n=0.5 * 13.6 * g,
        rudder_max_rad=0.0,
        yaw_inertia_kg_m2=inertia_rigid,
        cg_x_m=cg_x,
        added_mass_surge_kg=surge_added,
        added_mass_sway_kg=sway_added,
        added_mass_yaw_kg_m2=yaw_added,
        surge_damping_n_s_m=-thrust_both_n / u_max,
        surge_damping_quadratic_n_s2_m2=0.0,
        sway_damping_n_s_m=-(mass - sway_added) / 1.0,  # T_sway = 1 s
        sway_damping_per_speed_n_s2_m2=0.0,
        sway_damping_quadratic_n_s2_m2=0.0,  # the cross-flow drag is the strip integral below
        yaw_damping_n_m_s=-yaw_m66 / 1.0,  # T_yaw = 1 s
        yaw_damping_per_speed_n_s2=0.0,
        yaw_damping_quadratic_n_m_s2=-10.0 * yaw_m66 / 1.0,  # MSS: N_r (1 + 10 |r|) r
        thruster_time_constant_s=0.1,
        thrust_deadband=0.02,
        rudder_rate_max_rad_s=0.0,
        rudder_x_m=-1.0,
        rudder_area_m2=0.0,
        rudder_lift_slope_per_rad=0.0,
        wind_area_frontal_m2=0.35,
        wind_area_lateral_m2=0.70,
        wind_cx=0.6,
        wind_cy=0.8,
        wind_cn=0.10,
        crossflow_drag_n_s2_m3=crossflow,
        water_density_kg_m3=rho,
    )


OTTER = _otter()

VESSELS: dict[str, VesselProfile] = {QBOAT_I.name: QBOAT_I, OTTER.name: OTTER}
DEFAULT_VESSEL = QBOAT_I.name


def vessel(name: str) -> VesselProfile:
    """The profile called ``name``; ``KeyError`` naming the known profiles otherwise."""
    try:
        return VESSELS[name]
    except KeyError:
        msg = f"unknown vessel profile {name!r}; known: {', '.join(sorted(VESSELS))}"
        raise KeyError(msg) from None
