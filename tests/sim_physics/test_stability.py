"""No blow-up, decay to rest, passivity, determinism."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from mavlink_sim.boat import Boat
from mavlink_sim.response import open_water
from mavlink_sim.world import Current, Wind
from params.vessels import OTTER, QBOAT_I, VesselProfile


@pytest.mark.parametrize("profile", [QBOAT_I, OTTER], ids=lambda p: p.name)
def test_random_inputs_for_an_hour_stay_bounded(profile: VesselProfile):
    rng = np.random.default_rng(7)
    boat = Boat(open_water(profile.name, wind=Wind(3.0, 6.0, 1.0)), profile, 3)
    top = 0.0
    for _ in range(360):  # new random command every 10 s, 1 h
        left, right, rudder = rng.uniform(-1.0, 1.0, 3)
        boat.set_inputs(float(left), float(right), float(rudder))
        boat.advance(10.0)
        t = boat.truth
        assert all(math.isfinite(v) for v in (t.north_m, t.east_m, t.heading_rad, t.u_m_s, t.v_m_s, t.r_rad_s))
        top = max(top, t.speed_m_s)
        assert abs(t.r_rad_s) < math.radians(90.0)
    assert top < 4.0


def test_zero_input_decays_to_rest_without_wind():
    boat = Boat(open_water("qboat_i"), QBOAT_I, 0)
    boat.set_inputs(1.0, 0.3, 0.5)
    boat.advance(20.0)
    assert boat.truth.speed_m_s > 0.5
    boat.set_inputs(0.0, 0.0, 0.0)
    boat.advance(300.0)
    assert boat.truth.speed_m_s < 0.01
    assert abs(boat.truth.r_rad_s) < 1e-3


def test_kinetic_energy_never_grows_without_input():
    # Coriolis terms do no work and damping and the rudder only dissipate: 0.5 nu^T M nu is non-increasing.
    p = QBOAT_I
    m = (
        p.mass_kg - p.added_mass_surge_kg,
        p.mass_kg - p.added_mass_sway_kg,
        p.yaw_inertia_kg_m2 - p.added_mass_yaw_kg_m2,
    )
    boat = Boat(open_water("qboat_i"), p, 0)
    boat.set_inputs(1.0, -1.0, 1.0)
    boat.advance(8.0)
    boat.set_inputs(0.0, 0.0, 0.0)
    boat.advance(1.0)  # let the thrust lag die out
    energies = []
    for _ in range(300):
        t = boat.truth
        energies.append(0.5 * (m[0] * t.u_m_s**2 + m[1] * t.v_m_s**2 + m[2] * t.r_rad_s**2))
        boat.advance(0.1)
    assert energies[0] > 1.0
    assert all(b <= a + 1e-12 for a, b in itertools.pairwise(energies))


def test_current_carries_a_stopped_boat():
    boat = Boat(open_water("qboat_i", current=Current(0.3, math.radians(90.0))), QBOAT_I, 0)
    boat.advance(10.0)
    t = boat.truth
    assert t.east_m == pytest.approx(3.0, abs=1e-6)
    assert t.velocity_east_m_s == pytest.approx(0.3, abs=1e-9)
    assert t.north_m == pytest.approx(0.0, abs=1e-9)


def test_beam_wind_drifts_a_stopped_boat_at_a_few_percent_of_the_wind():
    # Wind from the west (270 deg) on a boat heading north: drift to the east, 4-6 % of the wind speed.
    boat = Boat(open_water("qboat_i", wind=Wind(1.39, 1.39, math.radians(270.0))), QBOAT_I, 0)
    boat.advance(120.0)
    t = boat.truth
    assert t.velocity_east_m_s / 1.39 == pytest.approx(0.05, abs=0.012)


def _track(seed: int) -> list[tuple[float, float, float, float]]:
    boat = Boat(open_water("qboat_i", wind=Wind(1.39, 3.06, 1.0)), QBOAT_I, seed)
    rows = []
    boat.set_inputs(0.5, 0.4, 0.3)
    for _ in range(300):
        boat.advance(0.1)
        t = boat.truth
        rows.append((t.north_m, t.east_m, t.heading_rad, t.wind_speed_m_s))
    return rows


def test_same_seed_same_track_and_other_seed_other_track():
    assert _track(5) == _track(5)
    assert _track(5) != _track(6)


def test_nan_and_out_of_range_commands_are_neutral_or_clipped():
    boat = Boat(open_water("qboat_i"), QBOAT_I, 0)
    boat.set_inputs(math.nan, 7.0, -math.inf)
    boat.advance(5.0)
    t = boat.truth
    assert t.thrust_left_n == 0.0
    assert t.thrust_right_n == pytest.approx(10.0, rel=1e-3)
    assert t.rudder_rad == pytest.approx(-QBOAT_I.rudder_max_rad)


def test_deadband_and_reverse_is_weaker():
    boat = Boat(open_water("qboat_i"), QBOAT_I, 0)
    boat.set_inputs(0.015, -1.0, 0.0)
    boat.advance(3.0)
    assert boat.truth.thrust_left_n == 0.0
    assert boat.truth.thrust_right_n == pytest.approx(-5.0, rel=1e-3)


def test_rudder_rate_limit():
    boat = Boat(open_water("qboat_i"), QBOAT_I, 0)
    boat.set_inputs(0.0, 0.0, 1.0)
    boat.advance(0.3)
    assert boat.truth.rudder_rad == pytest.approx(math.radians(18.0), abs=1e-9)  # 60 deg/s for 0.3 s
