"""NSB core: closed-form pseudo-inverses and projectors (np.linalg.pinv is the oracle), composition,
saturation, and the composition against the general form (``oracle.compose_general``)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from guidance.geometry import GuidanceDimensionError
from guidance.nsb import compose, damped_pinv, null_space_projector, saturate
from guidance.tasks import (
    ExclusionCircleTask,
    ExclusionPolygonTask,
    KeepInsidePolygonTask,
    MoveToTargetTask,
    ZoneTask,
)

from .oracle import compose_general

# a Jacobian of squared norm below 1e-12 counts as zero (damped_pinv returns zeros), so tiny entries are left out
entries = st.floats(min_value=-10.0, max_value=10.0, allow_nan=False).filter(lambda x: x == 0.0 or abs(x) > 1e-3)
coords = st.floats(min_value=-30.0, max_value=30.0, allow_nan=False)


def test_pinv_known_answers():
    np.testing.assert_allclose(damped_pinv(np.array([[0.6, 0.8]])), [[0.6], [0.8]])
    np.testing.assert_allclose(damped_pinv(np.array([[3.0, 4.0]])), [[3.0 / 25], [4.0 / 25]])
    np.testing.assert_allclose(damped_pinv(np.eye(2)), np.eye(2))
    np.testing.assert_allclose(damped_pinv(np.array([[2.0, 0.0], [0.0, 4.0]])), [[0.5, 0.0], [0.0, 0.25]])
    np.testing.assert_allclose(damped_pinv(np.array([[1.0, 0.0]]), damping=1.0), [[0.5], [0.0]])
    np.testing.assert_allclose(null_space_projector(np.array([[1.0, 0.0]])), [[0.0, 0.0], [0.0, 1.0]])
    np.testing.assert_allclose(null_space_projector(np.eye(2)), np.zeros((2, 2)), atol=1e-15)
    np.testing.assert_allclose(damped_pinv(np.zeros((1, 2))), np.zeros((2, 1)))


def test_pinv_rejects_other_shapes():
    with pytest.raises(GuidanceDimensionError, match=r"\(3, 2\)"):
        damped_pinv(np.zeros((3, 2)))


@settings(derandomize=True, max_examples=200)
@given(st.lists(entries, min_size=2, max_size=2), st.lists(entries, min_size=4, max_size=4), st.booleans())
def test_pinv_matches_numpy_oracle(row, square, rank_one):
    j1 = np.array([row])
    np.testing.assert_allclose(damped_pinv(j1), np.linalg.pinv(j1), atol=1e-9)
    j2 = np.array(square).reshape(2, 2)
    if rank_one:
        j2[1] = 0.5 * j2[0]  # rank deficient
    if abs(np.linalg.det(j2)) > 1e-6 or rank_one:
        np.testing.assert_allclose(damped_pinv(j2), np.linalg.pinv(j2), atol=1e-7)


@settings(derandomize=True, max_examples=200)
@given(st.lists(entries, min_size=2, max_size=2), st.lists(entries, min_size=4, max_size=4))
def test_projector_idempotent_symmetric_and_annihilated(row, square):
    for jac in (np.array([row]), np.array(square).reshape(2, 2)):
        if np.linalg.norm(jac) < 1e-3 or (jac.shape == (2, 2) and np.linalg.cond(jac) > 1e3):
            continue  # (ill-conditioned 2x2: rounding grows with the condition number)
        n = null_space_projector(jac)
        np.testing.assert_allclose(n @ n, n, atol=1e-9)
        np.testing.assert_allclose(n, n.T, atol=1e-9)
        np.testing.assert_allclose(jac @ n, np.zeros_like(jac), atol=1e-8)


def _compose(zones, target, north, east, max_speed_m_s):
    """The public composition at (north, east): the zones' constraints deepest first over the target velocity."""
    constraints = sorted((z.constraint(north, east) for z in zones), key=lambda c: -c.error_m)
    vn, ve = target.velocity_ne(north, east)
    return compose(constraints, vn, ve, max_speed_m_s)


def test_compose_known_answer_obstacle_and_target():
    # boat at (0, 0), 1 m deep in a circle of radius 6 centred at (0, 5): r = (0, -1), v1 = lambda1 * 1 * r
    # target at (10, 5): v2 = 0.1 * (10, 5) = (1, 0.5) points into the circle (r . v2 = -0.5 < 0) -> active;
    # tangent of the circle is north: N1 v2 = (1, 0). Unsaturated v = (1, -1); saturated to 1 m/s keeping v1:
    # v1 = (0, -1) already has |v1| = 1, so nothing of the tangent part is left.
    obstacle = ExclusionCircleTask(0.0, 5.0, 6.0, 1.0, "rock")
    target = MoveToTargetTask(10.0, 5.0, 0.1)
    for out in (_compose([obstacle], target, 0.0, 0.0, 1.0), compose_general([obstacle, target], np.zeros(2), 1.0)):
        assert (out.unsaturated_n_m_s, out.unsaturated_e_m_s) == pytest.approx((1.0, -1.0))
        assert (out.velocity_n_m_s, out.velocity_e_m_s) == pytest.approx((0.0, -1.0))
        assert out.saturated
    assert [c.name for c in _compose([obstacle], target, 0.0, 0.0, 1.0).active] == ["obstacle:rock"]
    assert compose_general([obstacle, target], np.zeros(2), 1.0).active == ("obstacle:rock", "target")
    # with a 2 m/s limit: |v1 + s t| = 2 -> s = sqrt(3); v = (sqrt(3)... capped by s <= 1 -> (1, -1)
    out2 = _compose([obstacle], target, 0.0, 0.0, 2.0)
    assert (out2.velocity_n_m_s, out2.velocity_e_m_s) == pytest.approx((1.0, -1.0))
    assert not out2.saturated
    # half a metre deep: v1 = (0, -0.5); room for the tangent part: s^2 + 0.25 = 1 -> s = sqrt(0.75)
    shallow = _compose([obstacle], target, 0.0, -0.5, 1.0)
    assert shallow.velocity_e_m_s == pytest.approx(-0.5)
    assert shallow.velocity_n_m_s == pytest.approx(math.sqrt(0.75))


def test_obstacle_inactive_when_target_velocity_leaves_the_zone():
    obstacle = ExclusionCircleTask(0.0, 5.0, 6.0, 1.0, "rock")
    target = MoveToTargetTask(0.0, -10.0, 0.1)  # away from the centre
    out = _compose([obstacle], target, 0.0, 0.0, 1.0)
    assert out.active == ()
    assert (out.velocity_n_m_s, out.velocity_e_m_s) == pytest.approx((0.0, -1.0))


def test_compose_with_nothing_to_avoid_saturates_the_lowest_velocity():
    out = compose([], 3.0, 4.0, 1.0)
    assert (out.velocity_n_m_s, out.velocity_e_m_s, out.saturated) == pytest.approx((0.6, 0.8, True))
    assert (out.unsaturated_n_m_s, out.unsaturated_e_m_s) == (3.0, 4.0)
    assert out.speed_m_s == pytest.approx(1.0)
    assert out.course_rad == pytest.approx(math.atan2(0.8, 0.6))


def test_saturation_scales_only_the_first_level_that_exceeds():
    assert saturate([(0.3, 0.0), (0.0, 3.0), (5.0, 5.0)], 0.5) == pytest.approx((0.3, 0.4, True))
    assert saturate([(2.0, 0.0), (0.0, 1.0)], 1.0) == pytest.approx((1.0, 0.0, True))
    assert saturate([(0.2, 0.0), (0.0, 0.2)], 1.0) == pytest.approx((0.2, 0.2, False))


@settings(derandomize=True, max_examples=300)
@given(coords, coords, coords, coords, st.floats(min_value=0.05, max_value=3.0))
def test_obstacle_normal_component_is_the_obstacles_own(north, east, goal_n, goal_e, vmax):
    """Whatever the lower-priority velocity, an active obstacle's normal component is its own CLIK part."""
    obstacle = ExclusionCircleTask(0.0, 0.0, 10.0, 1.0, "rock")
    polygon = ExclusionPolygonTask(((5.0, 5.0), (5.0, 20.0), (20.0, 20.0), (20.0, 5.0)), 1.0, "dock")
    target = MoveToTargetTask(goal_n, goal_e, 0.1)
    for zone in (obstacle, polygon):
        out = _compose([zone], target, north, east, vmax)
        assert math.hypot(out.velocity_n_m_s, out.velocity_e_m_s) <= vmax + 1e-9
        if out.active:
            c = zone.constraint(north, east)
            own = c.speed_m_s
            normal = c.jac_n * out.velocity_n_m_s + c.jac_e * out.velocity_e_m_s
            assert normal == pytest.approx(min(own, vmax), abs=1e-9)
            # unsaturated, the final velocity's normal part is exactly the obstacle task's own
            unsat = c.jac_n * out.unsaturated_n_m_s + c.jac_e * out.unsaturated_e_m_s
            assert unsat == pytest.approx(own, abs=1e-9)


@settings(derandomize=True, max_examples=300)
@given(coords, coords, coords, coords, st.floats(min_value=0.05, max_value=3.0))
def test_compose_equals_the_general_form(north, east, goal_n, goal_e, vmax):
    zones: list[ZoneTask] = [
        ExclusionCircleTask(0.0, 0.0, 10.0, 1.0, "rock", 0),
        ExclusionCircleTask(8.0, 8.0, 6.0, 1.0, "islet", 1),
        ExclusionPolygonTask(((5.0, -20.0), (5.0, -5.0), (20.0, -5.0), (20.0, -20.0)), 1.0, "dock", 2),
        KeepInsidePolygonTask(((-25.0, -25.0), (-25.0, 25.0), (25.0, 25.0), (25.0, -25.0)), 3.0, 1.0, "shore", 3),
    ]
    constraints = sorted((z.constraint(north, east) for z in zones), key=lambda c: -c.error_m)
    order = [zones[c.zone_index] for c in constraints]
    target = MoveToTargetTask(goal_n, goal_e, 0.1)
    general = compose_general([*order, target], np.array([north, east]), vmax)
    vn, ve = target.velocity_ne(north, east)
    fast = compose(constraints, vn, ve, vmax)
    assert (fast.velocity_n_m_s, fast.velocity_e_m_s) == pytest.approx(
        (general.velocity_n_m_s, general.velocity_e_m_s), abs=1e-9
    )
    assert (fast.unsaturated_n_m_s, fast.unsaturated_e_m_s) == pytest.approx(
        (general.unsaturated_n_m_s, general.unsaturated_e_m_s), abs=1e-9
    )
    assert fast.saturated == general.saturated
    if vn or ve:
        assert (*(c.name for c in fast.active), "target") == general.active
    assert math.hypot(fast.velocity_n_m_s, fast.velocity_e_m_s) <= vmax + 1e-9


@settings(derandomize=True, max_examples=200)
@given(st.floats(-math.pi, math.pi), st.floats(0.0, 1.0))
def test_unit_row_closed_form_is_the_pseudo_inverse(angle, damping):
    """compose's J^+ = J^T and N = I - J^T J for a unit row are damped_pinv's closed form at mu = 0."""
    row = np.array([[math.cos(angle), math.sin(angle)]])
    np.testing.assert_allclose(damped_pinv(row), row.T, atol=1e-12)
    np.testing.assert_allclose(null_space_projector(row), np.eye(2) - row.T @ row, atol=1e-12)
    # damped: J^T / (1 + mu^2)
    np.testing.assert_allclose(damped_pinv(row, damping), row.T / (1.0 + damping * damping), atol=1e-12)
