"""Closed loop on the simulator's vessel dynamics: guidance at 10 Hz on the QBoat-I, Echo Park wind and noisy sensors.

The loop is ``scripts/dynamic_echo_park.py`` (no MAVLink): the flight controller's fused estimate, compass and
gyro in, ``Boat.set_thrust`` out. A short part of the mission runs in every test pass; the whole mission is
marked slow.
"""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path
from types import ModuleType

import pytest

from guidance import EventKind

from .conftest import guidance_params

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "dynamic_echo_park.py"


def _load_script() -> ModuleType:
    spec = importlib.util.spec_from_file_location("dynamic_echo_park", SCRIPT)
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up by name
    spec.loader.exec_module(module)
    return module


dyn = _load_script()


@pytest.fixture(scope="module")
def echo_park() -> tuple[object, object, object]:
    world, layout, mission = dyn.echo_park()
    return world, layout, mission


@pytest.mark.parametrize("seed", [2009, 7])
def test_first_targets_on_the_dynamics_no_contact_good_tracking(echo_park, seed):
    world, _layout, mission = echo_park
    params = guidance_params()
    run = dyn.run_dynamic(world, mission, params, seed, max_time_s=400.0, stop_after_reached=5)
    assert len(run.memory.visited) == 5, [(e.kind, e.seq, e.detail) for e in run.events]
    assert not run.memory.skipped
    assert run.contact is None
    assert run.min_clearance_m > 0.0
    assert not run.nan_command
    track = run.tracking()
    # no limit cycle and small overshoot: a course error of a few degrees in gusts and sensor noise
    # (7 deg: the barrier ahead of each zone and the route's corners step chi_NSB more often than the
    # paper's straight legs did; the paper's set-up measures 5.7 deg on this stretch, the full one 6.3)
    assert track["course_err_rms_deg"] < 7.0, track
    assert track["overshoot_deg"] < 20.0, track
    # the surge PI holds U_NSB (the cos^4-shaped integrator does not wind up in the turns)
    assert 0.93 < track["speed_ratio"] < 1.05, track
    assert all(abs(s.rudder_rad) <= params.maneuvering.rudder_max_rad + 1e-12 for s in run.samples)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [2009, 1, 2])
def test_whole_echo_park_mission_on_the_dynamics(echo_park, seed):
    world, _layout, mission = echo_park
    params = guidance_params()
    run = dyn.run_dynamic(world, mission, params, seed)
    assert len(run.memory.visited) == 22, [(e.kind, e.seq, e.detail) for e in run.events]
    assert len(run.kinds(EventKind.TARGET_REACHED)) == 22
    assert run.contact is None
    assert run.min_clearance_m > 0.0
    assert run.restore_reached
    # held within the station-keeping radius (by the flight controller's estimate) for a minute
    assert run.max_hold_distance_m <= params.supervisor.hold_radius_m
    assert math.isfinite(run.mission_time_s)
    # the blocked-passage rule: no squeezing between the fountain zone and the east shore margin
    # (plain NSB went 4-6 m into both there); what is left is the turning radius at a zone's edge
    assert run.max_est_penetration_m < 3.5, (run.max_est_penetration_m, run.max_est_penetration_zone)
