"""Escape rule pieces: boundary-following field and the blocked-passage (pinch) rule, known answers."""

from __future__ import annotations

import math

import pytest

from guidance.escape import FOLLOW_STANDOFF_M, blocked_pair, follow_velocity, pinch_escape
from guidance.tasks import Constraint, ConstraintKind

OBST = ConstraintKind.OBSTACLE
KEEP = ConstraintKind.KEEP_INSIDE


def _c(kind, index, zone, jn, je, error):  # noqa: PLR0917 - mirrors Constraint
    return Constraint(kind, index, zone, jn, je, error, error)


def test_follow_velocity_is_tangent_on_the_standoff_curve_and_turns_in_or_out():
    on = follow_velocity(_c(OBST, 0, "r", 1.0, 0.0, -FOLLOW_STANDOFF_M), 1, 1.0)
    assert on == pytest.approx((0.0, 1.0))  # t = (-n_e, n_n) = (0, 1)
    far = follow_velocity(_c(OBST, 0, "r", 1.0, 0.0, -5.0), 1, 1.0)
    assert far[0] < 0.0  # turns in towards the zone
    inside = follow_velocity(_c(OBST, 0, "r", 1.0, 0.0, 0.5), -1, 1.0)
    assert inside[0] > 0.0  # turns out of it
    assert inside[1] < 0.0  # the other side
    assert math.hypot(*far) == pytest.approx(1.0)


def test_opposing_zones_block_the_passage_only_when_moving_into_the_narrowing():
    # inside a rock (outward normal about north) with the shore margin 1 m to the east (inward normal west)
    rock = _c(OBST, 0, "rock", math.cos(0.2), math.sin(0.2), 0.4)  # inside the rock by 0.4 m
    shore = _c(KEEP, 1, "shore", 0.0, -1.0, -1.0)  # 1 m short of the shore margin
    # moving north (along the shared tangent, into the narrowing where the normals meet head-on)
    pair = blocked_pair([rock, shore], (0.0, 1.0), 3.0)
    assert pair == (rock, shore)
    # moving away from both: not blocked
    assert blocked_pair([rock, shore], (0.5, -1.0), 3.0) is None
    # the passage is wide: not blocked
    wide = _c(KEEP, 1, "shore", 0.0, -1.0, -4.0)
    assert blocked_pair([rock, wide], (0.0, 1.0), 3.0) is None
    # normals not opposing (a corner): not blocked
    corner = _c(KEEP, 1, "shore", -math.sin(0.2), math.cos(0.2), 0.5)  # perpendicular
    assert blocked_pair([rock, corner], (0.0, 1.0), 3.0) is None
    # two keep-inside zones: nothing to go round
    other = _c(KEEP, 2, "pond", -math.cos(0.2), -math.sin(0.2), 0.4)
    assert blocked_pair([other, shore], (0.0, 1.0), 3.0) is None


def test_pinch_escape_starts_on_the_side_away_from_the_other_zone_and_flips_a_running_one():
    rock = _c(OBST, 0, "rock", 1.0, 0.0, 0.2)  # outward normal north
    shore = _c(KEEP, 1, "shore", -0.2, -0.98, -0.5)  # shore to the east (inward normal west)
    state, on, reason = pinch_escape(None, (rock, shore), None, goal_ne=(50.0, 0.0), position_ne=(0.0, 0.0), time_s=3.0)
    assert on
    assert "passage blocked between rock and shore" in reason
    # tangent of side +1 is (-n_e, n_n) = (0, 1): east, into the shore; so the side is -1 (west)
    assert state.side == -1
    assert state.zone_index == 0
    again, on, _ = pinch_escape(state, (rock, shore), rock, goal_ne=(50.0, 0.0), position_ne=(0.0, 0.0), time_s=4.0)
    assert not on
    assert again is state  # already going away from the shore
    east = type(state)(**{**{f: getattr(state, f) for f in state.__slots__}, "side": 1})
    flipped, on, _ = pinch_escape(east, (rock, shore), rock, goal_ne=(50.0, 0.0), position_ne=(1.0, 0.0), time_s=5.0)
    assert not on
    assert flipped.side == -1
    assert flipped.flips == 1
    assert (flipped.anchor_north_m, flipped.anchor_time_s) == (1.0, 5.0)
