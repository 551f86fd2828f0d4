"""Issue 8's goals on the vessel dynamics, judged on the simulator's truth, on scenarios we did not tune to.

``scripts/navlab.py`` generates instances of every kind the issue names (random sizes, positions,
orientations, wind and current directions, seeds) and flies the shipped suite (the same files
``nsb-run --suite`` flies through MAVLink) in process: guidance at 10 Hz with the route layer on the
flight controller's fused estimate (standard GPS unless said), the QBoat-I dynamics, wind, gusts and
current. Goals: no contact, every reachable target reached and the unreachable ones skipped, the
deepest entry into a zone (or outside the fence) <= 0.5 m calm, <= 1.0 m at Echo Park's wind,
<= 1.5 m in strong wind or current; with RTK every target within its radius in truth and the restore
point held within 1.5 m.
"""

from __future__ import annotations

import pytest

from .conftest import guidance_params, load_script

lab = load_script("navlab")
# instance numbers not used while tuning (0-3 were): the goals must hold on fresh layouts
FRESH = 7


@pytest.mark.parametrize("kind", sorted(lab.KINDS))
def test_generated_scenario_of_every_kind_meets_the_goals(kind):
    result = lab.fly(lab.generate(kind, FRESH), guidance_params())
    assert result.failures() == [], (result.name, result.penetration_at)
    assert result.min_clearance_m > 0.0


@pytest.mark.parametrize("name", sorted(p.name for p in lab.SUITE.iterdir() if (p / "world.toml").exists()))
def test_shipped_suite_scenario_meets_the_goals_in_process(name):
    result = lab.fly(lab.from_files(lab.SUITE / name), guidance_params())
    assert result.failures() == [], (result.name, result.penetration_at)


@pytest.mark.parametrize("kind", ["echo_park", "calm_islands"])
def test_with_rtk_every_target_within_its_radius_and_the_restore_point_held(kind):
    result = lab.fly(lab.generate(kind, FRESH), guidance_params(), gps="rtk")
    assert result.failures() == [], result.name
    assert result.hold_max_m is not None
    assert result.hold_max_m <= lab.RTK_HOLD_M


def test_the_paper_behaviour_enters_the_zones_the_new_one_keeps():
    """SUP_ROUTE 0 and no barrier fly the paper's straight-to-target NSB: it uses the zone, ours does not."""
    scenario = lab.generate("calm_islands", FRESH)
    paper = guidance_params(SUP_ROUTE=0, NSB_BARRIER_K=0.0, NSB_ZONE_BUF=0.0, NSB_LOOKAHEAD=0.0)
    before = lab.fly(scenario, paper)
    after = lab.fly(scenario, guidance_params())
    assert before.penetration_m > 2.0
    assert after.penetration_m <= 0.5
