"""Zone and target tasks: Jacobians against finite differences, CLIK velocities, activation rules."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from guidance.geometry import GuidanceDimensionError
from guidance.nsb import compose
from guidance.tasks import (
    ConstraintKind,
    ExclusionCircleTask,
    ExclusionPolygonTask,
    KeepInsideCircleTask,
    KeepInsidePolygonTask,
    MoveToTargetTask,
    Task,
    ZoneTask,
    tasks_for_zones,
)
from guidance.types import CircleZone, PolygonZone
from params import NsbParams

SQUARE = ((0.0, 0.0), (0.0, 10.0), (10.0, 10.0), (10.0, 0.0))
U_SHAPE = ((10.0, 0.0), (10.0, 10.0), (0.0, 10.0), (0.0, 6.0), (8.0, 6.0), (8.0, 4.0), (0.0, 4.0), (0.0, 0.0))
TASKS: list[ZoneTask] = [
    ExclusionCircleTask(1.0, 2.0, 4.0, 1.0, "rock"),
    ExclusionPolygonTask(SQUARE, 1.0, "dock"),
    ExclusionPolygonTask(U_SHAPE, 1.0, "pier"),
    KeepInsidePolygonTask(SQUARE, 3.0, 1.0, "shore"),
    KeepInsidePolygonTask(U_SHAPE, 1.0, 1.0, "u_lake"),
    KeepInsideCircleTask(0.0, 0.0, 20.0, 3.0, 1.0, "pond"),
]


def test_every_task_satisfies_the_protocol():
    for task in [*TASKS, MoveToTargetTask(1.0, 1.0, 0.1)]:
        assert isinstance(task, Task)


@settings(derandomize=True, max_examples=150)
@given(st.floats(-12.0, 22.0), st.floats(-12.0, 22.0))
def test_jacobian_matches_finite_differences(north, east):
    h = 1e-6
    for task in TASKS:
        p = np.array([north, east])
        sigma = task.value(p)[0]
        near = task.nearest(north, east)
        if abs(near.distance_m) < 1e-2:
            continue  # on the boundary the distance has a kink
        if isinstance(task, ExclusionCircleTask | KeepInsideCircleTask) and near.distance_m < 0.1 - task.radius_m:
            continue  # at the centre the radial direction is undefined
        dn, de = np.array([h, 0.0]), np.array([0.0, h])
        grad = np.array([(task.value(p + dn)[0] - sigma) / h, (task.value(p + de)[0] - sigma) / h])
        back = np.array([(sigma - task.value(p - dn)[0]) / h, (sigma - task.value(p - de)[0]) / h])
        if not np.allclose(grad, back, atol=1e-3):
            continue  # on a ridge of the distance function (equidistant from two edges): no gradient
        np.testing.assert_allclose(task.jacobian(p)[0], grad, atol=1e-4)
        # CLIK velocity: J^+ lambda (sigma_d - sigma) with J^+ = J^T for a unit row
        # inside the safety region: the paper's J^+ lambda (sigma_d - sigma); outside it cannot bind (k_b = 0)
        expected = task.jacobian(p)[0] * task.error(p)[0] if task.error(p)[0] > 0.0 else np.zeros(2)
        np.testing.assert_allclose(task.velocity(p), expected, atol=1e-12)


def test_circle_obstacle_known_answer_and_activation():
    task = ExclusionCircleTask(0.0, 0.0, 5.0, 2.0, "rock")
    c = task.constraint(3.0, 0.0)
    assert (c.jac_n, c.jac_e, c.error_m, c.speed_m_s) == pytest.approx((1.0, 0.0, 2.0, 4.0))
    assert c.kind is ConstraintKind.OBSTACLE
    assert c.is_active(-1.0, 0.0)  # inside and heading deeper
    assert c.is_active(1.0, 0.0)  # inside, leaving slower than lambda_1 e = 4 m/s: pushed out faster
    assert not c.is_active(5.0, 0.0)  # leaving faster than that
    assert c.is_active(0.0, 1.0)  # tangent, inside
    assert not task.constraint(6.0, 0.0).is_active(-1.0, 0.0)  # outside the safety region
    assert task.constraint_if_near(6.0, 0.0) is None
    assert task.constraint_if_near(3.0, 0.0) == c


def test_keep_inside_known_answer():
    task = KeepInsidePolygonTask(SQUARE, 3.0, 1.0, "shore")
    c = task.constraint(1.0, 5.0)  # 1 m from the west edge (north 0): 2 m into the margin
    assert (c.jac_n, c.jac_e, c.error_m) == pytest.approx((1.0, 0.0, 2.0))
    assert c.kind is ConstraintKind.KEEP_INSIDE
    assert c.is_active(-0.5, 0.0)
    assert c.is_active(0.5, 0.0)  # leaving slower than lambda_1 e = 2 m/s
    assert not c.is_active(2.5, 0.0)
    assert task.constraint_if_near(5.0, 5.0) is None  # 5 m inside every edge
    outside = task.constraint(-2.0, 5.0)
    assert outside.error_m == pytest.approx(5.0)
    assert (outside.jac_n, outside.jac_e) == pytest.approx((1.0, 0.0))
    circle = KeepInsideCircleTask(0.0, 0.0, 20.0, 3.0, 1.0, "pond").constraint(0.0, 19.0)
    assert (circle.jac_n, circle.jac_e, circle.error_m) == pytest.approx((0.0, -1.0, 2.0))


@settings(derandomize=True, max_examples=200)
@given(st.floats(-12.0, 22.0), st.floats(-12.0, 22.0))
def test_fast_rejection_agrees_with_full_constraint(north, east):
    for task in TASKS:
        full = task.constraint(north, east)
        fast = task.constraint_if_near(north, east)
        if full.error_m > 1e-9:
            assert fast is not None
            # the convex keep-inside fast path uses the edge lines: equal to rounding
            assert (fast.name, fast.kind, fast.zone_index) == (full.name, full.kind, full.zone_index)
            assert fast.error_m == pytest.approx(full.error_m, abs=1e-9)
            assert fast.speed_m_s == pytest.approx(full.speed_m_s, abs=1e-9)
            # equidistant from two edges (a ridge) either edge's normal is right; elsewhere the same one
            if (fast.jac_n, fast.jac_e) != pytest.approx((full.jac_n, full.jac_e), abs=1e-9):
                again = task.constraint(north + 1e-7 * fast.jac_n, east + 1e-7 * fast.jac_e)
                assert again.error_m == pytest.approx(full.error_m, abs=1e-6)
        elif full.error_m < -1e-9:
            assert fast is None


def test_move_to_target():
    task = MoveToTargetTask(10.0, -4.0, 0.1)
    p = np.array([0.0, 0.0])
    np.testing.assert_allclose(task.velocity(p), [1.0, -0.4])
    np.testing.assert_allclose(task.jacobian(p), np.eye(2))
    assert task.is_active(p, np.zeros(2))
    with pytest.raises(GuidanceDimensionError, match=r"p: expected shape \(2,\)"):
        task.velocity(np.zeros(3))


def test_tasks_for_zones_maps_fences_and_rejects_bad_ones():
    nsb = NsbParams(1.0, 0.1, 1.0, 3.0, 0.17, 12.0, 1.0, 3.0, 0.0, 0.0, 0.0)
    zones = (
        CircleZone(0.0, 0.0, 5.0, name="rock"),
        PolygonZone(SQUARE, inclusion=True),
        PolygonZone(U_SHAPE, name="pier"),
        CircleZone(0.0, 0.0, 50.0, inclusion=True, name="pond"),
    )
    tasks = tasks_for_zones(zones, nsb)
    assert [t.name for t in tasks] == ["obstacle:rock", "keep_inside:zone1", "obstacle:pier", "keep_inside:pond"]
    assert [t.zone_index for t in tasks] == [0, 1, 2, 3]
    with pytest.raises(GuidanceDimensionError, match=r"zone 0 \(bad\): a polygon needs at least 3"):
        tasks_for_zones((PolygonZone(((0.0, 0.0), (1.0, 1.0)), name="bad"),), nsb)
    with pytest.raises(GuidanceDimensionError, match="radius_m"):
        tasks_for_zones((CircleZone(0.0, 0.0, float("nan")),), nsb)


def test_barrier_limits_the_closing_speed_ahead_of_the_buffered_edge():
    """Outside the zone the task binds only when closing faster than k_b x the distance to the buffered edge."""
    task = ExclusionCircleTask(0.0, 0.0, 5.0, 1.0, "rock", 0, buffer_m=3.0, barrier_gain=0.25, band_m=4.0)
    c = task.constraint(12.0, 0.0)  # 7 m outside the zone, 4 m outside the buffered edge
    assert c.error_m == pytest.approx(-4.0)
    assert c.speed_m_s == pytest.approx(-1.0)  # closing at up to 1 m/s is allowed here
    assert not c.is_active(-0.9, 0.0)
    assert c.is_active(-1.1, 0.0)
    near = task.constraint(9.0, 0.0)  # 1 m outside the buffered edge: 0.25 m/s of closing allowed
    assert near.speed_m_s == pytest.approx(-0.25)
    inside_buffer = task.constraint(7.0, 0.0)  # outside the zone, 1 m inside the buffer: pushed out
    assert inside_buffer.error_m == pytest.approx(1.0)
    assert inside_buffer.speed_m_s == pytest.approx(1.0)
    # the boat's own closing speed, carried NSB_LOOKAHEAD ahead, counts
    ahead = ExclusionCircleTask(0.0, 0.0, 5.0, 1.0, "rock", 0, buffer_m=3.0, barrier_gain=0.25, lookahead_s=2.0)
    assert ahead.constraint(12.0, 0.0, -1.0, 0.0).speed_m_s == pytest.approx(0.25 * (-4.0 + 2.0))
    assert ahead.constraint(12.0, 0.0, 1.0, 0.0).speed_m_s == pytest.approx(-1.0)  # leaving: no credit
    # beyond the band the fast path does not even build the constraint
    assert task.constraint_if_near(20.0, 0.0) is None
    assert task.constraint_if_near(11.0, 0.0) is not None


def test_composition_never_closes_faster_than_the_barrier_allows():
    task = ExclusionPolygonTask(SQUARE, 1.0, "dock", 0, buffer_m=2.0, barrier_gain=0.3, band_m=10.0)
    for north in (-3.0, -5.0, -8.0):
        c = task.constraint(north, 5.0)
        out = compose([c], 1.0, 0.3, 1.0)  # heading north, into the dock
        closing = -(c.jac_n * out.velocity_n_m_s + c.jac_e * out.velocity_e_m_s)
        assert closing <= 0.3 * max(-north - 2.0, 0.0) + 1e-9
        assert out.velocity_e_m_s > 0.0  # the tangent part of the target velocity is kept


BANDED: list[ZoneTask] = [
    ExclusionCircleTask(1.0, 2.0, 4.0, 1.0, "rock", 0, buffer_m=2.0, band_m=3.0),
    ExclusionPolygonTask(SQUARE, 1.0, "dock", 1, buffer_m=2.0, band_m=3.0),
    ExclusionPolygonTask(U_SHAPE, 1.0, "pier", 2, buffer_m=1.0, band_m=2.0),
    KeepInsidePolygonTask(
        ((-30.0, -30.0), (-30.0, 40.0), (40.0, 40.0), (40.0, -30.0)), 3.0, 1.0, "shore", 3, band_m=4.0
    ),
    KeepInsidePolygonTask(U_SHAPE, 1.0, 1.0, "u_lake", 4, band_m=2.0),
    KeepInsideCircleTask(0.0, 0.0, 30.0, 3.0, 1.0, "pond", 5, band_m=4.0),
]


@settings(derandomize=True, max_examples=300)
@given(
    st.floats(-35.0, 45.0),
    st.floats(-35.0, 45.0),
    st.floats(0.0, 1.0),
    st.floats(-np.pi, np.pi),
)
def test_no_task_can_bind_within_its_clearance(north, east, fraction, angle):
    """The clear disc's premise (guidance.avoidance): closer than clearance_m, constraint_if_near is None."""
    for task in BANDED:
        clearance = task.clearance_m(north, east)
        if clearance <= 1e-6:
            continue
        reach = fraction * (clearance - 1e-6)
        qn, qe = north + reach * np.cos(angle), east + reach * np.sin(angle)
        assert task.constraint_if_near(float(qn), float(qe), 0.7, -0.3) is None, (task.name, clearance, reach)
    # and a task that can bind here has no clearance
    for task in BANDED:
        if task.constraint_if_near(north, east) is not None:
            assert task.clearance_m(north, east) <= 1e-9
