"""Plan checks that keep a bad plan from moving the boat: absurd item positions, a bad home.

The service-level safety cases (idle periods, failed downloads, lost heading, empty plans, FC reboot,
control faults) run in memory against the simulator's autopilot in ``test_core.py``.
"""

from __future__ import annotations

import pytest

from companion.codec import MissionItem
from companion.errors import MissionSyncError
from companion.mission_sync import build_mission
from tests.companion.harness import HOME, geo


def _mi(seq: int, lat: float, lon: float, *, command: int = 16, p1: float = 0.0, mission_type: int = 0) -> MissionItem:
    frame = 0 if seq == 0 and mission_type == 0 else 6
    return MissionItem(seq, frame, command, p1, 0.0, 0.0, 0.0, round(lat * 1e7), round(lon * 1e7), 0.0, mission_type)


def test_absurd_item_positions_are_ignored_with_a_warning_naming_the_item():
    home = _mi(0, *HOME)
    good = _mi(5, *geo(30.0, 0.0))
    mission = [home, _mi(1, 0.0, 0.0), _mi(2, 95.0, 8.0), _mi(3, 47.0, 200.0), _mi(4, 47.5, 8.0), good]
    fence = [
        _mi(0, 0.0, 0.0, command=5004, p1=5.0, mission_type=1),
        _mi(1, *geo(10.0, 10.0), command=5004, p1=5.0, mission_type=1),
    ]
    rally = [_mi(0, -91.0, 8.0, command=5100, mission_type=2)]
    synced = build_mission(mission, fence, rally)
    assert synced is not None
    assert [t.seq for t in synced.mission.targets] == [5]
    assert len(synced.mission.zones) == 1
    assert (synced.mission.restore_north_m, synced.mission.restore_east_m) == (0.0, 0.0)
    warnings = synced.warnings
    assert "Item 1: bad position, ignored" in warnings
    assert "Item 2: bad position, ignored" in warnings
    assert "Item 3: bad position, ignored" in warnings
    assert "Item 4: 56 km away, ignored" in warnings
    assert "Fence item 0: bad position, ignored" in warnings
    assert "Rally item 0: bad position, ignored" in warnings
    assert all(len(w) <= 50 for w in warnings)


@pytest.mark.parametrize("home", [(95.0, 8.0), (0.0, 0.0), (47.0, 181.0)])
def test_bad_home_is_a_sync_error_naming_home(home):
    with pytest.raises(MissionSyncError, match="home"):
        build_mission([], [], [], home_in_mission=False, home_lat_lon_deg=home)
    if home != (0.0, 0.0):  # an ArduPilot home item at 0/0 means "not set": the plan waits for HOME_POSITION
        with pytest.raises(MissionSyncError, match="home"):
            build_mission([_mi(0, *home), _mi(1, 47.0001, 8.0)], [], [])


@pytest.mark.parametrize("count", [0.0, 1.0, 2.0, 3.5, float("nan"), float("inf"), -4.0])
def test_a_polygon_vertex_count_that_is_no_count_is_ignored_and_never_hangs(count):
    """A vertex count of 0 once made the polygon reader step 0 items forward, forever."""
    fence = [
        _mi(i, *geo(n, e), command=5002, p1=count if i == 1 else 4.0, mission_type=1)
        for i, (n, e) in enumerate([(0.0, 30.0), (0.0, 35.0), (5.0, 35.0), (5.0, 30.0)])
    ]
    synced = build_mission([_mi(0, *HOME)], fence, [])
    assert synced is not None
    assert synced.mission.zones == ()
    assert any("incomplete polygon ignored" in w for w in synced.warnings)
