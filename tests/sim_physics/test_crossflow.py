"""The Otter's strip-theory cross-flow drag and CG offset, against Fossen's Otter reduced to 3 DOF (issue 10).

Fossen's Otter (MSS ``VESSELS/otter.m``; the cross-flow integrals of ``GNC/crossFlowDrag.m``) puts the drag
``-0.5 rho T C_d |v + x r| (v + x r)`` on every strip ``x`` of the hull, integrated for the sway force and
the yaw moment, and has its CG 0.1375 m forward of the axes (``CRB = H' CRB_CG H``). Before issue 10 the
simulator kept only the ``r = 0`` and ``v = 0`` parts of the integral (``Y_vv |v| v`` and ``N_rr |r| r``)
and put the axes at the CG: in a turn, where the bow and the stern see different sideways flows, that made
the Otter turn on 7.14 m instead of 9.16 m at 110.8 N / 70.9 N, while its straight speed and its spin rate,
where ``v`` or ``r`` is zero, matched.

The oracle below is written independently of ``mavlink_sim.dynamics``: numpy, the mass matrix and the
Coriolis and damping terms of Fossen's 3-DOF model with the CG at ``x_g`` (Fossen 2011, (6.43)), and the
cross-flow integral as a 2000-strip midpoint sum (the simulator integrates it in closed form).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from mavlink_sim.dynamics import crossflow_drag
from mavlink_sim.response import simulate, spin_rate_rad_s, straight_run
from params.vessels import OTTER, QBOAT_I, VesselProfile

TURN_THRUST_N = (110.8, 70.9)  # left, right: the issue's turn
MSS_CG_X_M = 55.0 * 0.2 / 80.0  # otter.m: hull CG 0.2 m forward of the origin, 25 kg payload at the origin
STRIPS = 2000


def _strip_sums(v: float, r: float, k: float, length_m: float) -> tuple[float, float]:
    dx = length_m / STRIPS
    xs = -0.5 * length_m + dx * (np.arange(STRIPS) + 0.5)
    flow = v + xs * r
    drag = -k * np.abs(flow) * flow * dx
    return float(drag.sum()), float((xs * drag).sum())


def _fossen_3dof_steady(thrust_left_n: float, thrust_right_n: float, *, cg_x_m: float = 0.0) -> tuple[float, float]:
    """Steady ``(speed over ground, yaw rate)`` of Fossen's Otter in 3 DOF with the thrusts held for 60 s."""
    p = OTTER
    m = p.mass_kg
    xud, yvd, nrd = p.added_mass_surge_kg, p.added_mass_sway_kg, p.added_mass_yaw_kg_m2
    mass = np.array([[m - xud, 0.0, 0.0], [0.0, m - yvd, m * cg_x_m], [0.0, m * cg_x_m, p.yaw_inertia_kg_m2 - nrd]])
    inverse = np.linalg.inv(mass)
    k = 0.5 * p.water_density_kg_m3 * (m / p.water_density_kg_m3) / (2.0 * 0.4 * 0.25 * p.length_m) * 1.3

    def rate(nu: np.ndarray) -> np.ndarray:
        u, v, r = nu
        y_cf, n_cf = _strip_sums(v, r, k, p.length_m)
        rigid = np.array([-m * (cg_x_m * r + v) * r, m * u * r, m * cg_x_m * r * u])  # Fossen (6.43), CG at x_g
        added = np.array([yvd * v * r, -xud * u * r, (xud - yvd) * u * v])  # m2c(MA, nu), Munk moment included
        damping = np.array(
            [
                p.surge_damping_n_s_m * u,
                p.sway_damping_n_s_m * v + y_cf,
                p.yaw_damping_n_m_s * (1.0 + 10.0 * abs(r)) * r + n_cf,  # otter.m: Nr (1 + 10 |r|) r
            ]
        )
        yaw_moment = 0.5 * p.thruster_spacing_m * (thrust_left_n - thrust_right_n)
        tau = np.array([thrust_left_n + thrust_right_n, 0.0, yaw_moment])
        result: np.ndarray = inverse @ (tau + damping - rigid - added)
        return result

    nu = np.zeros(3)
    dt = 0.02
    for _ in range(3000):
        k1 = rate(nu)
        k2 = rate(nu + 0.5 * dt * k1)
        k3 = rate(nu + 0.5 * dt * k2)
        k4 = rate(nu + dt * k3)
        nu = nu + dt / 6.0 * (k1 + 2.0 * (k2 + k3) + k4)
    return math.hypot(nu[0], nu[1]), float(nu[2])


def _simulator_steady(profile: VesselProfile, thrust_left_n: float, thrust_right_n: float) -> tuple[float, float]:
    tail = simulate(profile, thrust_left_n, thrust_right_n, 0.0, 80.0)[-100:]
    return sum(t.speed_m_s for t in tail) / len(tail), sum(t.r_rad_s for t in tail) / len(tail)


@pytest.mark.parametrize(
    ("v", "r"),
    [(0.3, 0.0), (0.0, 0.5), (-0.2, 0.25), (0.2, 0.25), (0.5, -0.1), (-1.0, -0.3), (1e-9, 0.4), (0.0, 0.0)],
)
def test_closed_form_integral_equals_a_fine_strip_sum(v, r):
    """Both branches (flow of one sign along the hull, and a sign change) against 2000 midpoint strips."""
    y, n = crossflow_drag(v, r, 100.0, 1.0)
    y_sum, n_sum = _strip_sums(v, r, 100.0, 2.0)
    assert y == pytest.approx(y_sum, rel=1e-5, abs=1e-9)
    assert n == pytest.approx(n_sum, rel=1e-5, abs=1e-9)


def test_closed_form_is_continuous_where_the_flow_changes_sign_at_the_bow():
    """At ``|v| = |r| h`` the two branches meet: no jump in force or moment for the integrator to trip on."""
    below = crossflow_drag(0.5 - 1e-12, 0.5, 80.0, 1.0)
    above = crossflow_drag(0.5 + 1e-12, 0.5, 80.0, 1.0)
    np.testing.assert_allclose(below, above, rtol=1e-9)


def _folded_model() -> VesselProfile:
    """The Otter as the simulator had it before issue 10: the strip integral's ``|v| v`` and ``|r| r`` parts
    folded into ``Y_vv`` and ``N_rr``, and the axes at the CG (the 0.14 m offset neglected)."""
    k, length = OTTER.crossflow_drag_n_s2_m3, OTTER.length_m
    return replace(
        OTTER,
        crossflow_drag_n_s2_m3=0.0,
        cg_x_m=0.0,
        sway_damping_quadratic_n_s2_m2=-k * length,
        yaw_damping_quadratic_n_m_s2=OTTER.yaw_damping_quadratic_n_m_s2 - k * length**4 / 32.0,
    )


def test_simulated_otter_turns_like_fossens_3dof_otter():
    """Turn at 110.8 N / 70.9 N: radius and speed; straight speed; spin rate, all within 1 % of the oracle.

    The oracle (MSS's CG 0.1375 m forward of the axes) turns on 9.16 m at 2.26 m/s: "about 9 m at 2.25 m/s".
    """
    ref_speed, ref_rate = _fossen_3dof_steady(*TURN_THRUST_N, cg_x_m=MSS_CG_X_M)
    assert ref_speed / ref_rate == pytest.approx(9.16, abs=0.05)  # the oracle itself: the README's figure
    assert ref_speed == pytest.approx(2.26, abs=0.01)
    speed, rate = _simulator_steady(OTTER, *TURN_THRUST_N)
    assert speed / rate == pytest.approx(ref_speed / ref_rate, rel=0.01)
    assert speed == pytest.approx(ref_speed, rel=0.01)

    top, _ = straight_run(OTTER)
    ref_top, ref_top_rate = _fossen_3dof_steady(OTTER.thrust_forward_max_n, OTTER.thrust_forward_max_n)
    assert ref_top_rate == pytest.approx(0.0, abs=1e-9)
    assert top == pytest.approx(ref_top, rel=0.01)

    t = OTTER.thrust_reverse_max_n
    _, ref_spin = _fossen_3dof_steady(t, -t, cg_x_m=MSS_CG_X_M)
    assert spin_rate_rad_s(OTTER) == pytest.approx(ref_spin, rel=0.01)


def test_the_model_before_issue_10_turned_too_tight_and_each_term_s_share():
    """The folded model turns on the issue's 7.1 m (2.2 m/s); the strip coupling alone makes it 8.24 m (the
    oracle with the axes at the CG, within 1 %), the CG offset the rest; straight run and spin were right.
    """
    folded = _folded_model()
    speed, rate = _simulator_steady(folded, *TURN_THRUST_N)
    assert speed / rate == pytest.approx(7.14, abs=0.05)
    assert speed == pytest.approx(2.20, abs=0.01)
    ref_speed, ref_rate = _fossen_3dof_steady(*TURN_THRUST_N)
    assert ref_speed / ref_rate == pytest.approx(8.24, abs=0.05)
    strip_speed, strip_rate = _simulator_steady(replace(OTTER, cg_x_m=0.0), *TURN_THRUST_N)
    assert strip_speed / strip_rate == pytest.approx(ref_speed / ref_rate, rel=0.01)
    assert straight_run(folded)[0] == pytest.approx(straight_run(OTTER)[0], rel=1e-3)
    assert spin_rate_rad_s(folded) == pytest.approx(spin_rate_rad_s(OTTER), rel=0.01)


def test_qboat_has_no_strip_integral():
    """QBoat-I keeps VESSEL.md's calibrated ``Y_vv`` / ``N_rr`` (the strip term would count them twice)."""
    assert QBOAT_I.crossflow_drag_n_s2_m3 == 0.0
    assert OTTER.crossflow_drag_n_s2_m3 > 0.0
    assert OTTER.sway_damping_quadratic_n_s2_m2 == 0.0
