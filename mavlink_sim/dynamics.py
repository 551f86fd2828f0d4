"""3-DOF manoeuvring model of a surface vessel (surge, sway, yaw), in plain Python floats.

Notation (Fossen)
-----------------
``eta = (north_m, east_m, psi_rad)``
    Position of the body axes' origin (the centre of gravity, or the point ``cg_x_m`` aft of it) in the
    local NED frame and heading ``psi`` (0 = north, positive
    clockwise seen from above, i.e. bow to starboard).
``nu = (u, v, r)``
    Body-frame surge and sway speed of the hull *relative to the water* (m/s) and yaw rate (rad/s).
    Over ground the hull moves with ``nu + R(psi)^T v_c`` where ``v_c`` is the (uniform, constant) current.
``tau``
    Forces and moment of the thrusters, the rudder and the wind in body axes (N, N, N m).

Model
-----
``eta_dot = R(psi) nu + v_c`` and ``M nu_dot + C(nu) nu + D(nu) nu = tau`` with

* ``M = [[m - X_udot, 0, 0], [0, m - Y_vdot, m x_g], [0, m x_g, I_z - N_rdot]]``: rigid body plus added
  mass, with the centre of gravity ``x_g`` forward of the axes (0 for a hull whose axes are at its CG,
  making ``M`` diagonal; ``I_z`` is about the axes);
* ``C(nu) nu`` = rigid-body Coriolis-centripetal ``(-m (v + x_g r) r, m u r, m x_g u r)`` (Fossen 2011,
  (6.43) in 3 DOF) plus the added-mass terms ``(Y_vdot v r, -X_udot u r, (X_udot - Y_vdot) u v)``; the
  last one is the destabilising Munk moment.
  Writing the model in the water-relative ``nu`` is exact for an irrotational constant current because the
  rigid-body Coriolis matrix is parametrised independently of the linear velocity (Fossen 2011, Prop. 8.1);
* ``D(nu) nu``: linear plus quadratic damping, sway and yaw linear terms grow with ``|u|``
  (see :class:`params.vessels.VesselProfile`);
* strip-theory cross-flow drag (Fossen's ``crossFlowDrag``, MSS ``GNC/crossFlowDrag.m``): each strip at
  ``x`` of the hull (``-L/2 .. L/2``) feels the drag ``-k |v + x r| (v + x r)`` of its local sideways
  flow; integrated, it gives a sway force and a yaw moment that couple ``v`` and ``r`` in a turn (the bow
  and the stern see different flows), which separate ``|v| v`` and ``|r| r`` terms miss. Integrated in
  closed form by :func:`crossflow_drag`; zero for a profile with ``k = 0``;
* thrusters: ``X = T_l + T_r``, ``N = (b / 2) (T_l - T_r)`` (more left thrust: bow to starboard);
* rudder at ``x_R`` (aft, negative) sees the local flow ``(u, v + x_R r)``; the flat-plate normal force
  ``0.5 rho A_R C_L U_R^2 sin(alpha_e)`` with ``alpha_e`` the angle between the flow and the rudder (rudder
  angle minus inflow angle) is split into surge drag, sway force and yaw moment ``x_R Y_R``. A positive
  rudder angle (trailing edge to starboard) pushes the stern to port: bow to starboard. For small angles and
  no sideslip this is the seed paper's ``alpha u^2 sin(delta) cos(delta)`` term;
* wind (Fossen's simplified loads): with ``a`` the air velocity relative to the hull in body axes,
  ``X = 0.5 rho_a c_x A_F |a| a_x``, ``Y = 0.5 rho_a c_y A_L |a| a_y``,
  ``N = -rho_a c_n A_L L a_x a_y`` (``c_n sin(2 gamma)`` written without trigonometry).

The input vector ``u`` of :func:`derivatives` is
``(thrust_left_n, thrust_right_n, rudder_rad, wind_north_m_s, wind_east_m_s, current_north_m_s,
current_east_m_s)``: wind is the velocity of the air (towards where it blows), current that of the water.
"""

from __future__ import annotations

from collections.abc import Callable
from math import cos, sin, sqrt
from typing import NamedTuple

from params.vessels import VesselProfile

__all__ = [
    "ModelParams",
    "State",
    "Stepper",
    "crossflow_drag",
    "derivatives",
    "make_stepper",
    "model_params",
    "step_rk4",
]

State = tuple[float, float, float, float, float, float]
"""``(north_m, east_m, psi_rad, u_m_s, v_m_s, r_rad_s)``; ``u`` and ``v`` relative to the water."""

Inputs = tuple[float, float, float, float, float, float, float]


class ModelParams(NamedTuple):
    """Precomputed constants of :func:`derivatives` (a tuple, so the hot path unpacks it in one go)."""

    m11_kg: float
    m22_kg: float
    m33_kg_m2: float
    coriolis_vr_kg: float  # m - Y_vdot
    coriolis_ur_kg: float  # m - X_udot
    munk_kg: float  # X_udot - Y_vdot
    x_u: float
    x_uu: float
    y_v: float
    y_vu: float
    y_vv: float
    n_r: float
    n_ru: float
    n_rr: float
    half_spacing_m: float
    rudder_x_m: float
    rudder_gain: float  # 0.5 rho A_R C_L
    wind_x_gain: float  # 0.5 rho_a c_x A_F
    wind_y_gain: float  # 0.5 rho_a c_y A_L
    wind_n_gain: float  # rho_a c_n A_L L
    crossflow_k: float  # 0.5 rho T C_d, per metre of hull
    half_length_m: float
    m_xg_kg_m: float  # m x_g: the rigid body's sway-yaw coupling, CG x_g forward of the axes


def model_params(profile: VesselProfile) -> ModelParams:
    """The constants of the model for ``profile``."""
    p = profile
    return ModelParams(
        m11_kg=p.mass_kg - p.added_mass_surge_kg,
        m22_kg=p.mass_kg - p.added_mass_sway_kg,
        m33_kg_m2=p.yaw_inertia_kg_m2 - p.added_mass_yaw_kg_m2,
        coriolis_vr_kg=p.mass_kg - p.added_mass_sway_kg,
        coriolis_ur_kg=p.mass_kg - p.added_mass_surge_kg,
        munk_kg=p.added_mass_surge_kg - p.added_mass_sway_kg,
        x_u=p.surge_damping_n_s_m,
        x_uu=p.surge_damping_quadratic_n_s2_m2,
        y_v=p.sway_damping_n_s_m,
        y_vu=p.sway_damping_per_speed_n_s2_m2,
        y_vv=p.sway_damping_quadratic_n_s2_m2,
        n_r=p.yaw_damping_n_m_s,
        n_ru=p.yaw_damping_per_speed_n_s2,
        n_rr=p.yaw_damping_quadratic_n_m_s2,
        half_spacing_m=0.5 * p.thruster_spacing_m,
        rudder_x_m=p.rudder_x_m,
        rudder_gain=0.5 * p.water_density_kg_m3 * p.rudder_area_m2 * p.rudder_lift_slope_per_rad,
        wind_x_gain=0.5 * p.air_density_kg_m3 * p.wind_cx * p.wind_area_frontal_m2,
        wind_y_gain=0.5 * p.air_density_kg_m3 * p.wind_cy * p.wind_area_lateral_m2,
        wind_n_gain=p.air_density_kg_m3 * p.wind_cn * p.wind_area_lateral_m2 * p.length_m,
        crossflow_k=p.crossflow_drag_n_s2_m3,
        half_length_m=0.5 * p.length_m,
        m_xg_kg_m=p.mass_kg * p.cg_x_m,
    )


def crossflow_drag(v: float, r: float, k: float, half_length_m: float) -> tuple[float, float]:
    """Strip-theory cross-flow drag ``(Y, N)`` of a hull from ``-h`` to ``h`` (``h = half_length_m``).

    ``Y = -k int |v + x r| (v + x r) dx`` and ``N = -k int x |v + x r| (v + x r) dx`` over ``[-h, h]``,
    the integrals of Fossen's ``crossFlowDrag`` (MSS sums 21 strips; this is the exact integral). With
    ``s = v + x r``: ``int |s| s dx = [|s|^3 / 3] / r`` and ``int x |s| s dx = [s^3 |s| / 4 - v |s|^3 / 3] / r^2``.
    When the flow has one sign along the whole hull (``|v| >= |r| h``) ``|s| s = sign(v) s^2`` and the
    polynomial forms below are used (no division by a small ``r``). ``r = 0`` gives ``Y = -2 k h |v| v``,
    ``v = 0`` gives ``N = -k h^4 |r| r / 2``.
    """
    h = half_length_m
    if abs(v) >= abs(r) * h:
        sign = k if v >= 0.0 else -k
        h3 = h * h * h / 3.0
        return -sign * 2.0 * (v * v * h + r * r * h3), -sign * 4.0 * v * r * h3
    bow = v + r * h
    stern = v - r * h
    bow_abs = abs(bow)
    stern_abs = abs(stern)
    cube_diff = bow_abs * bow_abs * bow_abs - stern_abs * stern_abs * stern_abs
    fourth_diff = bow * bow * bow * bow_abs - stern * stern * stern * stern_abs
    return -k * cube_diff / (3.0 * r), -k * (0.25 * fourth_diff - v * cube_diff / 3.0) / (r * r)


def derivatives(t: float, x: State, u: Inputs, params: ModelParams) -> State:
    """Time derivative of the state (python-control ``updfcn`` shape).

    Parameters
    ----------
    t : float
        Time in seconds (unused: the model is time invariant; kept for the standard signature).
    x : State
        ``(north_m, east_m, psi_rad, u_m_s, v_m_s, r_rad_s)``, ``u`` and ``v`` relative to the water.
    u : tuple of float
        ``(thrust_left_n, thrust_right_n, rudder_rad, wind_north_m_s, wind_east_m_s, current_north_m_s,
        current_east_m_s)``.
    params : ModelParams
        From :func:`model_params`.

    Returns
    -------
    State
        ``(north_dot, east_dot, psi_dot, u_dot, v_dot, r_dot)``.
    """
    del t
    _, _, psi, ur, vr, r = x
    thrust_l, thrust_r, delta, wind_n, wind_e, cur_n, cur_e = u
    (
        m11,
        m22,
        m33,
        c_vr,
        c_ur,
        munk,
        x_u,
        x_uu,
        y_v,
        y_vu,
        y_vv,
        n_r,
        n_ru,
        n_rr,
        half_b,
        x_rud,
        k_rud,
        k_wx,
        k_wy,
        k_wn,
        k_cf,
        half_l,
        m_xg,
    ) = params
    c = cos(psi)
    s = sin(psi)

    # Rudder: flat-plate normal force from the local flow at the rudder.
    fx = thrust_l + thrust_r
    fy = 0.0
    fn = half_b * (thrust_l - thrust_r)
    if k_rud != 0.0:
        v_rud = vr + x_rud * r
        sd = sin(delta)
        cd = cos(delta)
        normal = -k_rud * sqrt(ur * ur + v_rud * v_rud) * (ur * sd + v_rud * cd)
        fx += normal * sd
        y_rud = normal * cd
        fy += y_rud
        fn += x_rud * y_rud

    # Wind on the projected areas, from the air velocity relative to the moving hull.
    if wind_n != 0.0 or wind_e != 0.0:
        air_x = c * (wind_n - cur_n) + s * (wind_e - cur_e) - ur
        air_y = -s * (wind_n - cur_n) + c * (wind_e - cur_e) - vr
        air = sqrt(air_x * air_x + air_y * air_y)
        fx += k_wx * air * air_x
        fy += k_wy * air * air_y
        fn -= k_wn * air_x * air_y

    if k_cf != 0.0:
        y_cf, n_cf = crossflow_drag(vr, r, k_cf, half_l)
        fy += y_cf
        fn += n_cf

    abs_u = abs(ur)
    u_dot = (fx + c_vr * vr * r + m_xg * r * r + (x_u + x_uu * abs_u) * ur) / m11
    sway = fy - c_ur * ur * r + (y_v + y_vu * abs_u + y_vv * abs(vr)) * vr
    yaw = fn - munk * ur * vr - m_xg * ur * r + (n_r + n_ru * abs_u + n_rr * abs(r)) * r
    det = m22 * m33 - m_xg * m_xg
    v_dot = (m33 * sway - m_xg * yaw) / det
    r_dot = (m22 * yaw - m_xg * sway) / det
    return (c * ur - s * vr + cur_n, s * ur + c * vr + cur_e, r, u_dot, v_dot, r_dot)


Stepper = Callable[[State, float, float, float, float, float, float, float], State]
"""``step(x, thrust_left_n, thrust_right_n, rudder_rad, wind_north, wind_east, current_north, current_east)``."""


def make_stepper(params: ModelParams, dt: float) -> Stepper:  # noqa: PLR0915 -- the written-out RK4 stages
    """A fast fixed-step RK4 integrator of :func:`derivatives` for one hull and one step ``dt``.

    The same model as ``step_rk4`` with the constants bound once in a closure, the rudder's trigonometry
    evaluated once per step (the rudder angle is held over the step) and the wind load evaluated once per
    step from the state at its start (held over the step like the inputs; it changes on the time scale of
    the gusts, not of 0.01 s). Without wind it gives the same numbers as ``step_rk4``; it is about twice as
    cheap, and it is the simulator's hot path. The cross-flow integral (a call per stage) is evaluated only
    for a profile that has one.
    """
    (
        m11,
        m22,
        m33,
        c_vr,
        c_ur,
        munk,
        x_u,
        x_uu,
        y_v,
        y_vu,
        y_vv,
        n_r,
        n_ru,
        n_rr,
        half_b,
        x_rud,
        k_rud,
        k_wx,
        k_wy,
        k_wn,
        k_cf,
        half_l,
        m_xg,
    ) = params
    i11 = 1.0 / m11
    # sway and yaw are coupled through m x_g (CG forward of the axes): the inverse of [[m22, m x_g], [m x_g, m33]]
    det = m22 * m33 - m_xg * m_xg
    a22 = m33 / det
    a23 = -m_xg / det
    a33 = m22 / det
    neg_k_rud = -k_rud
    h = 0.5 * dt
    w6 = dt / 6.0

    def step(  # noqa: PLR0917, PLR0915 -- hot path: positional floats, stages written out
        x: State,
        thrust_l: float,
        thrust_r: float,
        delta: float,
        wind_n: float,
        wind_e: float,
        cur_n: float,
        cur_e: float,
    ) -> State:
        # The four RK4 stages are written out in full: a Python call per stage would cost a third more.
        north, east, psi, ur, vr, r = x
        fx0 = thrust_l + thrust_r
        fy0 = 0.0
        fn0 = half_b * (thrust_l - thrust_r)
        c = cos(psi)
        s = sin(psi)
        if wind_n != 0.0 or wind_e != 0.0:
            # Wind load from the state at the start of the step, held over the step like the inputs.
            air_n = wind_n - cur_n
            air_e = wind_e - cur_e
            air_x = c * air_n + s * air_e - ur
            air_y = c * air_e - s * air_n - vr
            air = sqrt(air_x * air_x + air_y * air_y)
            fx0 += k_wx * air * air_x
            fy0 = k_wy * air * air_y
            fn0 -= k_wn * air_x * air_y
        sd = sin(delta)
        cd = cos(delta)
        # stage 1 (c, s of psi from above)
        ur_ = ur
        vr_ = vr
        r_ = r
        v_rud = vr_ + x_rud * r_
        normal = neg_k_rud * sqrt(ur_ * ur_ + v_rud * v_rud) * (ur_ * sd + v_rud * cd)
        fy = normal * cd
        fn = x_rud * fy
        if k_cf != 0.0:
            y_cf, n_cf = crossflow_drag(vr_, r_, k_cf, half_l)
            fy += y_cf
            fn += n_cf
        abs_u = ur_ if ur_ >= 0.0 else -ur_
        n1 = c * ur_ - s * vr_
        e1 = s * ur_ + c * vr_
        u1 = (fx0 + normal * sd + c_vr * vr_ * r_ + m_xg * r_ * r_ + (x_u + x_uu * abs_u) * ur_) * i11
        sway = fy0 + fy - c_ur * ur_ * r_ + (y_v + y_vu * abs_u + y_vv * (vr_ if vr_ >= 0.0 else -vr_)) * vr_
        yaw = fn0 + fn - (munk * vr_ + m_xg * r_) * ur_ + (n_r + n_ru * abs_u + n_rr * (r_ if r_ >= 0.0 else -r_)) * r_
        v1 = a22 * sway + a23 * yaw
        r1 = a23 * sway + a33 * yaw
        q2 = r + h * r1
        # stage 2
        c = cos(psi + h * r)
        s = sin(psi + h * r)
        ur_ = ur + h * u1
        vr_ = vr + h * v1
        r_ = q2
        v_rud = vr_ + x_rud * r_
        normal = neg_k_rud * sqrt(ur_ * ur_ + v_rud * v_rud) * (ur_ * sd + v_rud * cd)
        fy = normal * cd
        fn = x_rud * fy
        if k_cf != 0.0:
            y_cf, n_cf = crossflow_drag(vr_, r_, k_cf, half_l)
            fy += y_cf
            fn += n_cf
        abs_u = ur_ if ur_ >= 0.0 else -ur_
        n2 = c * ur_ - s * vr_
        e2 = s * ur_ + c * vr_
        u2 = (fx0 + normal * sd + c_vr * vr_ * r_ + m_xg * r_ * r_ + (x_u + x_uu * abs_u) * ur_) * i11
        sway = fy0 + fy - c_ur * ur_ * r_ + (y_v + y_vu * abs_u + y_vv * (vr_ if vr_ >= 0.0 else -vr_)) * vr_
        yaw = fn0 + fn - (munk * vr_ + m_xg * r_) * ur_ + (n_r + n_ru * abs_u + n_rr * (r_ if r_ >= 0.0 else -r_)) * r_
        v2 = a22 * sway + a23 * yaw
        r2 = a23 * sway + a33 * yaw
        q3 = r + h * r2
        # stage 3
        c = cos(psi + h * q2)
        s = sin(psi + h * q2)
        ur_ = ur + h * u2
        vr_ = vr + h * v2
        r_ = q3
        v_rud = vr_ + x_rud * r_
        normal = neg_k_rud * sqrt(ur_ * ur_ + v_rud * v_rud) * (ur_ * sd + v_rud * cd)
        fy = normal * cd
        fn = x_rud * fy
        if k_cf != 0.0:
            y_cf, n_cf = crossflow_drag(vr_, r_, k_cf, half_l)
            fy += y_cf
            fn += n_cf
        abs_u = ur_ if ur_ >= 0.0 else -ur_
        n3 = c * ur_ - s * vr_
        e3 = s * ur_ + c * vr_
        u3 = (fx0 + normal * sd + c_vr * vr_ * r_ + m_xg * r_ * r_ + (x_u + x_uu * abs_u) * ur_) * i11
        sway = fy0 + fy - c_ur * ur_ * r_ + (y_v + y_vu * abs_u + y_vv * (vr_ if vr_ >= 0.0 else -vr_)) * vr_
        yaw = fn0 + fn - (munk * vr_ + m_xg * r_) * ur_ + (n_r + n_ru * abs_u + n_rr * (r_ if r_ >= 0.0 else -r_)) * r_
        v3 = a22 * sway + a23 * yaw
        r3 = a23 * sway + a33 * yaw
        q4 = r + dt * r3
        # stage 4
        c = cos(psi + dt * q3)
        s = sin(psi + dt * q3)
        ur_ = ur + dt * u3
        vr_ = vr + dt * v3
        r_ = q4
        v_rud = vr_ + x_rud * r_
        normal = neg_k_rud * sqrt(ur_ * ur_ + v_rud * v_rud) * (ur_ * sd + v_rud * cd)
        fy = normal * cd
        fn = x_rud * fy
        if k_cf != 0.0:
            y_cf, n_cf = crossflow_drag(vr_, r_, k_cf, half_l)
            fy += y_cf
            fn += n_cf
        abs_u = ur_ if ur_ >= 0.0 else -ur_
        n4 = c * ur_ - s * vr_
        e4 = s * ur_ + c * vr_
        u4 = (fx0 + normal * sd + c_vr * vr_ * r_ + m_xg * r_ * r_ + (x_u + x_uu * abs_u) * ur_) * i11
        sway = fy0 + fy - c_ur * ur_ * r_ + (y_v + y_vu * abs_u + y_vv * (vr_ if vr_ >= 0.0 else -vr_)) * vr_
        yaw = fn0 + fn - (munk * vr_ + m_xg * r_) * ur_ + (n_r + n_ru * abs_u + n_rr * (r_ if r_ >= 0.0 else -r_)) * r_
        v4 = a22 * sway + a23 * yaw
        r4 = a23 * sway + a33 * yaw
        return (
            north + w6 * (n1 + 2.0 * (n2 + n3) + n4) + dt * cur_n,
            east + w6 * (e1 + 2.0 * (e2 + e3) + e4) + dt * cur_e,
            psi + w6 * (r + 2.0 * (q2 + q3) + q4),
            ur + w6 * (u1 + 2.0 * (u2 + u3) + u4),
            vr + w6 * (v1 + 2.0 * (v2 + v3) + v4),
            r + w6 * (r1 + 2.0 * (r2 + r3) + r4),
        )

    return step


def step_rk4(t: float, x: State, u: Inputs, dt: float, params: ModelParams) -> State:
    """One classical Runge-Kutta step of :func:`derivatives` with the input held over the step."""
    h = 0.5 * dt
    k1 = derivatives(t, x, u, params)
    x2 = (
        x[0] + h * k1[0],
        x[1] + h * k1[1],
        x[2] + h * k1[2],
        x[3] + h * k1[3],
        x[4] + h * k1[4],
        x[5] + h * k1[5],
    )
    k2 = derivatives(t + h, x2, u, params)
    x3 = (
        x[0] + h * k2[0],
        x[1] + h * k2[1],
        x[2] + h * k2[2],
        x[3] + h * k2[3],
        x[4] + h * k2[4],
        x[5] + h * k2[5],
    )
    k3 = derivatives(t + h, x3, u, params)
    x4 = (
        x[0] + dt * k3[0],
        x[1] + dt * k3[1],
        x[2] + dt * k3[2],
        x[3] + dt * k3[3],
        x[4] + dt * k3[4],
        x[5] + dt * k3[5],
    )
    k4 = derivatives(t + dt, x4, u, params)
    w = dt / 6.0
    return (
        x[0] + w * (k1[0] + 2.0 * (k2[0] + k3[0]) + k4[0]),
        x[1] + w * (k1[1] + 2.0 * (k2[1] + k3[1]) + k4[1]),
        x[2] + w * (k1[2] + 2.0 * (k2[2] + k3[2]) + k4[2]),
        x[3] + w * (k1[3] + 2.0 * (k2[3] + k3[3]) + k4[3]),
        x[4] + w * (k1[4] + 2.0 * (k2[4] + k3[4]) + k4[4]),
        x[5] + w * (k1[5] + 2.0 * (k2[5] + k3[5]) + k4[5]),
    )
