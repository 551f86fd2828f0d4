"""Escape: the rule that keeps NSB obstacle avoidance from stalling the boat.

Plain NSB avoidance projects the move-to-target velocity on the tangent of the zone. Two situations
leave nothing to project:

1. **Dead behind a round zone**: the target velocity points straight at the centre, its tangent part
   is zero, the boat stops at the edge (an unstable equilibrium that GPS noise may or may not break).
2. **A concave zone** (a U-shaped pier open towards the boat, or a zone wedged against the shore):
   the tangent parts of two faces cancel in a corner, or the target lies behind the bottom of the U.

The rule (a bug-style boundary following, with a consistent side):

* **On** (ESCAPE_ON) while moving to a point, when an obstacle task is active and either
  (a) the target velocity's tangent share ``|t . v| / |v|`` at that zone is below ``NSB_ESC_TAN``
  while it points into the zone, or (b) the boat has been avoiding for ``NSB_ESC_TIME`` without
  getting ``NSB_ESC_DIST`` closer to the point. The zone is the highest-priority active obstacle.
* **Side**: +1 circulates with the tangent t = (-n_e, n_n) (n the zone's outward normal), -1 against
  it. It is the sign of the target velocity's tangent part, or when that is below 1e-3 of the
  speed, of the boat's own velocity along t, or else +1. The side is kept (hysteresis) for the
  whole escape.
* **While on**: the lowest-priority velocity is not the target velocity but boundary following,
  ``v_max * unit(side t - k n)`` with k = 0.3/m * (distance outside the zone - 1 m), which follows
  the curve 1 m outside the boundary (the obstacle task on top keeps the boat out of the zone; concave
  corners are passed because the closest-point normal turns with the boundary). Every other zone
  task still applies.
* **Blocked**: if the boat moves less than ``NSB_ESC_DIST`` in ``NSB_ESC_TIME`` (e.g. the zone meets
  the shore), the side flips.
* **Blocked passage** (two zones pushing against each other: overlapping circles, or an exclusion
  zone reaching into the shore margin). Plain NSB slides along the shared tangent with both zones
  partly entered, because the higher zone's projector removes the lower one's push. The rule: two
  zone constraints a, b at the vessel (at least one an obstacle) *block* the passage when the vessel
  is inside at least one of them, the passage they leave through the vessel is narrower than
  ``NSB_PINCH_DIST`` (``e_a + e_b > -NSB_PINCH_DIST``, e the depth inside each, negative outside),
  their normals oppose (``n_a . n_b < cos 100 deg``) and the commanded velocity v goes into the
  narrowing (``(n_a + n_b) . v < 0``, or the vessel is inside both). Then an escape starts round the
  obstacle of the pair (the deeper one if both are), on the side whose tangent leaves the other zone
  (``n_other . t > 0``); an escape in progress whose tangent heads into the other zone flips its side.
  The boat thus turns back at the pinch and goes round the far side; if that side is closed too (a
  target walled in by zones) it shuttles between the two pinches and the supervisor's stall time-out
  skips the target.
* **Off** (ESCAPE_OFF) when the target velocity no longer points into the zone (n . v >= 0) and the
  boat is closer to the point than where the escape began (Bug2's leave condition), or when the point
  changes. The supervisor's stall time-out stays the final guard: an escape that never ends makes the
  target skipped, never chased forever.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

from guidance.supervisor import Progress
from guidance.tasks import Constraint, ConstraintKind
from params import NsbParams

# Enum members read once here: on CPython 3.11 each read of a member such as ``ConstraintKind.OBSTACLE`` costs about
# 0.1 us (a plain name about 0.02 us), and the control period reads a dozen of them.
_OBSTACLE = ConstraintKind.OBSTACLE

__all__ = [
    "FOLLOW_GAIN_1_M",
    "FOLLOW_STANDOFF_M",
    "PINCH_COS",
    "EscapeDecision",
    "EscapeState",
    "blocked_pair",
    "follow_velocity",
    "pinch_escape",
    "update_escape",
]

_SIDE_EPS = 1e-3

#: Boundary following aims at the curve this far outside the followed zone.
FOLLOW_STANDOFF_M = 1.0
#: Boundary following: how fast the aim turns in (or out) per metre off the standoff curve.
FOLLOW_GAIN_1_M = 0.3

#: Two zone normals oppose (a blocked passage) when their dot product is below this (cos 100 deg).
PINCH_COS = math.cos(math.radians(100.0))


@dataclass(frozen=True, slots=True)
class EscapeState:
    """An escape in progress.

    Attributes
    ----------
    zone_index
        Index of the zone being followed in the mission's zones.
    zone_name
        Its name, for events.
    side
        +1 or -1 (see the module docstring).
    start_distance_m
        Distance to the point when the escape began.
    goal_north_m, goal_east_m
        The point the escape is for (a new point ends it).
    anchor_north_m, anchor_east_m, anchor_time_s
        Where the boat was when it last moved ``NSB_ESC_DIST`` (blocked detection).
    flips
        How many times the side flipped.
    """

    zone_index: int
    zone_name: str
    side: int
    start_distance_m: float
    goal_north_m: float
    goal_east_m: float
    anchor_north_m: float
    anchor_east_m: float
    anchor_time_s: float
    flips: int = 0

    def flipped(self, north_m: float, east_m: float, time_s: float) -> EscapeState:
        """The escape on the other side, the blocked-detection anchor moved to the vessel."""
        return replace(
            self,
            side=-self.side,
            flips=self.flips + 1,
            anchor_north_m=north_m,
            anchor_east_m=east_m,
            anchor_time_s=time_s,
        )


@dataclass(frozen=True, slots=True)
class EscapeDecision:
    """The result of :func:`update_escape`: the new state and whether it turned on or off."""

    state: EscapeState | None
    progress: Progress | None
    turned_on: bool = False
    turned_off: bool = False
    reason: str = ""


def _tangent_share(c: Constraint, vn: float, ve: float) -> tuple[float, float]:
    """(normal part, tangent part) of v at the constraint's zone (outward normal n, t = (-n_e, n_n))."""
    return c.jac_n * vn + c.jac_e * ve, -c.jac_e * vn + c.jac_n * ve


def follow_velocity(c: Constraint, side: int, max_speed_m_s: float) -> tuple[float, float]:
    """Boundary-following velocity around the zone of ``c`` (an obstacle constraint).

    ``v_max * unit(side t - k n)`` with ``k = FOLLOW_GAIN_1_M * (d - FOLLOW_STANDOFF_M)``, d the
    distance outside the zone (negative inside): a vector field whose integral curves converge to the
    curve ``FOLLOW_STANDOFF_M`` outside the boundary, turning in when further out and out when
    closer. Aiming just outside the zone instead of into it keeps the set-based obstacle task
    (which pushes out at ``NSB_LAMBDA1`` times the depth) from switching on and off every few
    metres: on the vessel dynamics that relay made the boat zig-zag across the edge.
    """
    outside_m = -c.error_m
    k = FOLLOW_GAIN_1_M * (outside_m - FOLLOW_STANDOFF_M)
    tn, te = -c.jac_e * side, c.jac_n * side
    vn, ve = tn - k * c.jac_n, te - k * c.jac_e
    norm = math.hypot(vn, ve)
    return max_speed_m_s * vn / norm, max_speed_m_s * ve / norm


def update_escape(
    state: EscapeState | None,
    progress: Progress | None,
    *,
    escape_constraint: Constraint | None,
    active: Sequence[Constraint],
    goal_velocity_ne: tuple[float, float],
    goal_ne: tuple[float, float],
    position_ne: tuple[float, float],
    velocity_ne: tuple[float, float],
    time_s: float,
    params: NsbParams,
) -> EscapeDecision:
    """One period of the escape rule.

    Parameters
    ----------
    state
        The escape in progress, or None.
    progress
        Progress towards the point since avoidance first began (trigger (b)), or None. It resets
        only on progress (``NSB_ESC_DIST`` closer) or a new point: set-based tasks chatter on and
        off at an edge, and the clock must survive that.
    escape_constraint
        While escaping: the followed zone's constraint at the vessel (wherever the vessel is).
    active
        The zone constraints active in the nominal composition (target velocity at the bottom),
        highest first.
    goal_velocity_ne
        The move-to-target velocity (north, east), m/s.
    goal_ne
        The point moved to.
    position_ne, velocity_ne
        The vessel.
    time_s
        Flight-controller time.
    params
        ``NSB_`` parameters.

    Returns
    -------
    EscapeDecision
    """
    distance = math.hypot(goal_ne[0] - position_ne[0], goal_ne[1] - position_ne[1])
    if state is not None:
        if escape_constraint is None:
            return EscapeDecision(None, None, turned_off=True, reason="zone gone")
        return _continue(
            state,
            escape_constraint,
            goal_velocity_ne=goal_velocity_ne,
            goal_ne=goal_ne,
            position_ne=position_ne,
            distance_m=distance,
            time_s=time_s,
            params=params,
        )
    if not active:
        # chattering at the edge leaves the zone every other period: keep the clock (the caller
        # drops it once avoidance has been off for a while)
        return EscapeDecision(None, progress)
    progress = (
        Progress(distance, time_s) if progress is None else progress.update(distance, time_s, params.escape_progress_m)
    )
    chosen, reason = _trigger(active, goal_velocity_ne, progress, time_s=time_s, params=params)
    if chosen is None:
        return EscapeDecision(None, progress)
    gn, ge = goal_velocity_ne
    _, tangent_part = _tangent_share(chosen, gn, ge)
    if abs(tangent_part) > _SIDE_EPS * math.hypot(gn, ge):
        side = 1 if tangent_part > 0.0 else -1
    else:
        _, own = _tangent_share(chosen, *velocity_ne)
        side = -1 if own < -_SIDE_EPS else 1
    new = EscapeState(
        chosen.zone_index,
        chosen.zone_name,
        side,
        distance,
        goal_ne[0],
        goal_ne[1],
        position_ne[0],
        position_ne[1],
        time_s,
    )
    return EscapeDecision(new, None, turned_on=True, reason=reason)


def _trigger(
    active: Sequence[Constraint],
    goal_velocity_ne: tuple[float, float],
    progress: Progress,
    *,
    time_s: float,
    params: NsbParams,
) -> tuple[Constraint | None, str]:
    """The obstacle to escape round and why, or (None, "")."""
    gn, ge = goal_velocity_ne
    speed = math.hypot(gn, ge)
    obstacles = [c for c in active if c.kind is _OBSTACLE]
    if not obstacles or speed <= 0.0:
        return None, ""
    for c in obstacles:
        normal_part, tangent_part = _tangent_share(c, gn, ge)
        if normal_part < 0.0 and abs(tangent_part) < params.escape_tangent_ratio * speed:
            return c, f"target behind {c.zone_name}"
    if progress.stalled_for_s(time_s) > params.escape_time_s:
        chosen = max(obstacles, key=lambda c: c.error_m)
        return chosen, f"no progress at {chosen.zone_name}"
    return None, ""


def _continue(
    state: EscapeState,
    followed: Constraint,
    *,
    goal_velocity_ne: tuple[float, float],
    goal_ne: tuple[float, float],
    position_ne: tuple[float, float],
    distance_m: float,
    time_s: float,
    params: NsbParams,
) -> EscapeDecision:
    """An escape in progress: end it, flip its side when blocked, or keep it."""
    if (state.goal_north_m, state.goal_east_m) != goal_ne:
        return EscapeDecision(None, None, turned_off=True, reason="new goal")
    normal_part, _ = _tangent_share(followed, *goal_velocity_ne)
    if normal_part >= 0.0 and distance_m < state.start_distance_m:
        return EscapeDecision(None, None, turned_off=True, reason=f"clear of {state.zone_name}")
    north_m, east_m = position_ne
    moved = math.hypot(north_m - state.anchor_north_m, east_m - state.anchor_east_m)
    if moved >= params.escape_progress_m:
        state = EscapeState(
            state.zone_index,
            state.zone_name,
            state.side,
            state.start_distance_m,
            state.goal_north_m,
            state.goal_east_m,
            north_m,
            east_m,
            time_s,
            state.flips,
        )
    elif time_s - state.anchor_time_s > params.escape_time_s:
        state = state.flipped(north_m, east_m, time_s)
    return EscapeDecision(state, None)


def blocked_pair(
    constraints: Sequence[Constraint], velocity_ne: tuple[float, float], pinch_m: float
) -> tuple[Constraint, Constraint] | None:
    """The first pair of zone constraints that blocks the passage (see the module docstring), or None.

    Parameters
    ----------
    constraints
        Zone constraints at the vessel, each with ``error_m > -pinch_m`` (inside its safety region or
        within ``pinch_m`` of it).
    velocity_ne
        The commanded (composed) velocity, m/s.
    pinch_m
        ``NSB_PINCH_DIST``: a passage narrower than this between two zones counts as closed.

    Returns
    -------
    (a, b) or None
        ``a`` is the zone to escape round (an obstacle), ``b`` the other one.
    """
    count = len(constraints)
    if count < 2:
        return None
    vn, ve = velocity_ne
    for i in range(count):
        a = constraints[i]
        for j in range(i + 1, count):
            b = constraints[j]
            if a.zone_index == b.zone_index:
                continue
            if a.kind is not _OBSTACLE and b.kind is not _OBSTACLE:
                continue
            if a.error_m + b.error_m <= -pinch_m:
                continue
            if a.jac_n * b.jac_n + a.jac_e * b.jac_e >= PINCH_COS:
                continue
            inside_both = a.error_m > 0.0 and b.error_m > 0.0
            closing = (a.jac_n + b.jac_n) * vn + (a.jac_e + b.jac_e) * ve < 0.0
            if not (inside_both or closing):
                continue
            if b.kind is _OBSTACLE and (a.kind is not _OBSTACLE or b.error_m > a.error_m):
                a, b = b, a
            return a, b
    return None


def _side_away(followed: Constraint, other: Constraint) -> int:
    """+1 or -1: the side whose tangent round ``followed`` leaves ``other`` (n_other . t > 0)."""
    tn, te = -followed.jac_e, followed.jac_n
    return 1 if other.jac_n * tn + other.jac_e * te >= 0.0 else -1


def pinch_escape(
    state: EscapeState | None,
    pair: tuple[Constraint, Constraint],
    followed: Constraint | None,
    *,
    goal_ne: tuple[float, float],
    position_ne: tuple[float, float],
    time_s: float,
) -> tuple[EscapeState, bool, str]:
    """The escape after a blocked passage ``pair`` (from :func:`blocked_pair`).

    Parameters
    ----------
    state
        The escape in progress, or None.
    pair
        (zone to go round, the other zone).
    followed
        While escaping: the followed zone's constraint at the vessel.
    goal_ne, position_ne, time_s
        The point moved to, the vessel, flight-controller time.

    Returns
    -------
    tuple
        (escape state, whether it newly turned on, reason). An escape in progress keeps its zone and
        flips its side if its tangent heads into the other zone of the pair (the anchor of the
        blocked-detection clock moves with the flip); a new one follows the pair's obstacle on the
        side away from the other zone.
    """
    around, other = pair
    north_m, east_m = position_ne
    if state is not None and followed is not None:
        if other.zone_index == state.zone_index:
            other = around
        if _side_away(followed, other) == state.side:
            return state, False, ""
        return state.flipped(north_m, east_m, time_s), False, f"passage blocked by {other.zone_name}"
    distance = math.hypot(goal_ne[0] - north_m, goal_ne[1] - east_m)
    new = EscapeState(
        around.zone_index,
        around.zone_name,
        _side_away(around, other),
        distance,
        goal_ne[0],
        goal_ne[1],
        north_m,
        east_m,
        time_s,
    )
    return new, True, f"passage blocked between {around.zone_name} and {other.zone_name}"
