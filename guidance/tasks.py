"""NSB tasks: task function sigma(p), Jacobian J(p) and CLIK velocity, for a point p = (north_m, east_m).

Each task is a frozen, slotted dataclass that holds only its configuration; its methods are pure.

Symbols
-------
p : (2,) array, vessel position (north_m, east_m).
sigma, sigma_d : task value and desired value. J : task Jacobian (d sigma / d p).
v_i = J^+ (sigma_dot_d + lambda_i (sigma_d - sigma)) : the task's closed-loop inverse kinematics
(CLIK) velocity, with sigma_dot_d = 0 for every task here.

Tasks
-----
* :class:`ExclusionCircleTask`: sigma = |p - c|, sigma_d = R (the fence radius: the zone *is* the
  safety region, as in the paper), J = r^T with r the unit vector from the centre to the vessel.
* :class:`ExclusionPolygonTask`: sigma = signed distance to the polygon (positive outside),
  sigma_d = 0 (the edge), J = n^T with n the outward normal.
* :class:`KeepInsidePolygonTask` / :class:`KeepInsideCircleTask` (an inclusion fence, the shore):
  sigma = distance inside the boundary, sigma_d = the shore margin, J = inward normal^T.
* :class:`MoveToTargetTask`: sigma = p, J = I, v = lambda (p_g - p).

The 1-D (zone) tasks are *set-based* with a barrier ahead of the edge (issue 8: an under-actuated
boat that starts avoiding at the edge enters the zone by a turning radius). With h the signed
distance outside the zone (or inside the shore), d_b the buffer kept (``NSB_ZONE_BUF`` for exclusion
zones, ``NSB_SHORE_MARGIN`` for the shore) and e = d_b - h the depth inside the *buffered* region:

* the desired outward speed along J is a = lambda_1 e inside (e > 0: the paper's CLIK push back) and
  a = k_b e outside (e <= 0: an *allowed* closing speed k_b (h - d_b), ``NSB_BARRIER_K``), continuous
  at the buffered edge; so the composed velocity never closes on the buffered edge faster than k_b
  times the distance to it (a control-barrier condition h_dot >= -k_b (h - d_b));
* the closing speed the boat already has (-J v_boat > 0), carried ``NSB_LOOKAHEAD`` seconds ahead,
  is added to e before a is computed: the hull cannot change its course at once;
* :meth:`Constraint.is_active` is true when the lower-priority velocity breaks that condition
  (J v_lower < a); then v = a J^T + (I - J^T J) v_lower, the paper's composition with the task
  velocity a J^T. Far outside (beyond the band where a < -v_max) the task can never bind and is
  not evaluated. With k_b = 0, d_b = 0 and no lookahead this is the paper's rule: active inside the
  zone while J v_lower < 0.

Their J is a unit row, so J^+ = J^T and the null-space projector is I - J^T J, the tangent. The hot
path evaluates them with :meth:`ZoneTask.constraint`, which returns plain floats.

References
----------
F. Arrichiello, S. Chiaverini, T. I. Fossen, "Formation control of marine surface vessels using the
null-space-based behavioral control", and F. Arrichiello et al., "Experiments of the NSB approach
on a QBoat-I at Echo Park Lake", AIM 2009. G. Antonelli, F. Arrichiello, S. Chiaverini, "The
null-space-based behavioral control for autonomous robotic systems", Intel. Serv. Robotics 2008.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Iterable
from dataclasses import dataclass, field, replace
from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np

from guidance._arrays import FloatArray
from guidance._records import new_record
from guidance.geometry import GuidanceDimensionError, Nearest, circle_nearest, polygon_nearest
from guidance.types import CircleZone, PolygonZone, Zone
from params import NsbParams

__all__ = [
    "TASK_ESCAPE",
    "TASK_HOLD",
    "TASK_KEEP_INSIDE",
    "TASK_OBSTACLE",
    "TASK_TARGET",
    "Constraint",
    "ConstraintKind",
    "ExclusionCircleTask",
    "ExclusionPolygonTask",
    "KeepInsideCircleTask",
    "KeepInsidePolygonTask",
    "MoveToTargetTask",
    "Task",
    "ZoneTask",
    "barrier_band_m",
    "barrier_speed",
    "tasks_for_zones",
    "with_buffer",
]


def _point(p: FloatArray) -> tuple[float, float]:
    if p.shape != (2,):
        msg = f"p: expected shape (2,) (north_m, east_m), got {p.shape}"
        raise GuidanceDimensionError(msg)
    return float(p[0]), float(p[1])


@runtime_checkable
class Task(Protocol):
    """What :func:`guidance.nsb.compose` needs from a task."""

    @property
    def name(self) -> str:
        """Short label for telemetry (``target``, ``obstacle:<zone>``, ``keep_inside:<zone>``)."""
        ...

    def value(self, p: FloatArray) -> FloatArray:
        """sigma(p), shape (m,)."""
        ...

    def jacobian(self, p: FloatArray) -> FloatArray:
        """J(p), shape (m, 2)."""
        ...

    def velocity(self, p: FloatArray) -> FloatArray:
        """The CLIK velocity J^+ lambda (sigma_d - sigma), shape (2,), m/s."""
        ...

    def error(self, p: FloatArray) -> FloatArray:
        """sigma_d - sigma, shape (m,)."""
        ...

    def is_active(self, p: FloatArray, lower_velocity: FloatArray) -> bool:
        """Whether the task takes part, given the velocity composed from the lower-priority tasks."""
        ...


class ConstraintKind(enum.Enum):
    """Which family a 1-D task belongs to; with the zone's index it identifies the task."""

    OBSTACLE = "obstacle"
    KEEP_INSIDE = "keep_inside"


# Enum members read once here: on CPython 3.11 each read of a member such as ``ConstraintKind.OBSTACLE`` costs about
# 0.1 us (a plain name about 0.02 us), and the control period reads a dozen of them.
_OBSTACLE, _KEEP_INSIDE = ConstraintKind.OBSTACLE, ConstraintKind.KEEP_INSIDE

#: The companion's TASKS bitmask (INTERFACES D): one bit per kind of task taking part.
TASK_OBSTACLE = 1
TASK_TARGET = 2
TASK_KEEP_INSIDE = 4
TASK_HOLD = 8
TASK_ESCAPE = 16


class Constraint(NamedTuple):
    """A zone task evaluated at the vessel, in plain floats.

    A NamedTuple rather than a frozen dataclass (the house default): several are built every control
    period near the zones, and a 7-field frozen dataclass costs about four times as much to build
    (``scripts/bench_guidance.py``). Immutable all the same; read it by attribute name.

    The task is identified by ``kind`` and ``zone_index``; ``zone_name`` is for the operator's texts.

    Attributes
    ----------
    kind
        Obstacle or keep-inside.
    zone_index
        Index of the zone in the mission's zone list.
    zone_name
        The zone's name (``zone<index>`` when the plan gives none).
    jac_n, jac_e
        The unit Jacobian row J (obstacle: outward normal; keep-inside: inward normal).
    error_m
        sigma_d - sigma: how deep the vessel is inside the buffered safety region (> 0 inside; the
        buffer ``NSB_ZONE_BUF`` / ``NSB_SHORE_MARGIN`` included, the lookahead not).
    speed_m_s
        The desired speed along J (the task velocity is ``speed_m_s * J``): lambda_1 e inside the
        buffered region, k_b e (an allowed closing speed, <= 0) outside it, e with the lookahead;
        -inf outside when there is no barrier (k_b = 0: the task cannot bind there).
    """

    kind: ConstraintKind
    zone_index: int
    zone_name: str
    jac_n: float
    jac_e: float
    error_m: float
    speed_m_s: float

    @property
    def name(self) -> str:
        """The task's label for telemetry: ``obstacle:<zone>`` or ``keep_inside:<zone>``."""
        return ("obstacle:" if self.kind is _OBSTACLE else "keep_inside:") + self.zone_name

    @property
    def bit(self) -> int:
        """The task's bit in the TASKS bitmask."""
        return TASK_OBSTACLE if self.kind is _OBSTACLE else TASK_KEEP_INSIDE

    def is_active(self, lower_n_m_s: float, lower_e_m_s: float) -> bool:
        """The lower-priority velocity breaks the barrier: J v < the desired speed along J."""
        return self.jac_n * lower_n_m_s + self.jac_e * lower_e_m_s < self.speed_m_s


def barrier_speed(error_m: float, closing_m_s: float, gain: float, barrier_gain: float, lookahead_s: float) -> float:
    """The desired speed along J: lambda_1 e inside the buffered region, k_b e outside (module notes)."""
    if closing_m_s > 0.0:
        error_m += lookahead_s * closing_m_s
    if error_m > 0.0:
        return gain * error_m
    # outside: the allowed closing speed; without a barrier (the paper's rule) the task never binds here
    return barrier_gain * error_m if barrier_gain > 0.0 else -math.inf


def barrier_band_m(params: NsbParams) -> float:
    """How far outside the buffered edge the barrier can still bind (a < -v_max beyond; inf if k_b = 0).

    With k_b = 0 the band is 0: the task is evaluated only inside the buffered region. The boat's
    own closing speed may exceed v_max in a gust, so the lookahead counts 1.5 v_max.
    """
    vmax = params.max_speed_m_s
    if params.barrier_gain <= 0.0:
        return 1.5 * vmax * params.lookahead_s
    return vmax / params.barrier_gain + 1.5 * vmax * params.lookahead_s


class _RowTask:
    """Shared numpy face of the 1-D zone tasks (J a unit row, sigma_dot_d = 0)."""

    __slots__ = ()
    _name: str

    @property
    def name(self) -> str:
        """``obstacle:<zone name>`` or ``keep_inside:<zone name>`` (built once, in ``__post_init__``)."""
        return self._name

    band_m: float

    def constraint(
        self, north_m: float, east_m: float, velocity_n_m_s: float = 0.0, velocity_e_m_s: float = 0.0
    ) -> Constraint:  # pragma: no cover - abstract
        raise NotImplementedError

    def constraint_if_near(
        self, north_m: float, east_m: float, velocity_n_m_s: float = 0.0, velocity_e_m_s: float = 0.0
    ) -> Constraint | None:
        """:meth:`constraint` if the barrier can bind here (within ``band_m`` of the buffered edge), else None.

        The hot path: zones the vessel is clearly outside of are rejected before any closest-point
        search (bounding box for exclusion polygons, edge lines for convex inclusion polygons).
        """
        c = self.constraint(north_m, east_m, velocity_n_m_s, velocity_e_m_s)
        return c if c.error_m > -self.band_m else None

    def clearance_m(self, north_m: float, east_m: float) -> float:
        """How far the vessel can move from here before the barrier can bind (<= 0: it can bind here).

        The task can bind only within ``band_m`` of the buffered edge (``error_m > -band_m``, which
        :meth:`constraint_if_near` tests). ``error_m`` is the buffer minus a signed distance to the
        boundary, and a signed distance changes by at most the distance moved, so anywhere closer
        to here than the clearance the task is still out of reach.
        """
        return -self.band_m - self.constraint(north_m, east_m).error_m

    def _sigma(self, north_m: float, east_m: float) -> float:  # pragma: no cover - abstract
        raise NotImplementedError

    def value(self, p: FloatArray) -> FloatArray:
        """sigma(p), shape (1,), metres."""
        return np.array([self._sigma(*_point(p))])

    def jacobian(self, p: FloatArray) -> FloatArray:
        """J(p), shape (1, 2): the unit row of :meth:`constraint`."""
        c = self.constraint(*_point(p))
        return np.array([[c.jac_n, c.jac_e]])

    def velocity(self, p: FloatArray) -> FloatArray:
        """J^T a, shape (2,), m/s (J^+ = J^T for a unit row; a the desired speed along J, 0 where it cannot bind)."""
        c = self.constraint(*_point(p))
        speed = c.speed_m_s if math.isfinite(c.speed_m_s) else 0.0
        return np.array([speed * c.jac_n, speed * c.jac_e])

    def error(self, p: FloatArray) -> FloatArray:
        """sigma_d - sigma, shape (1,), metres (> 0 inside the safety region)."""
        return np.array([self.constraint(*_point(p)).error_m])

    def is_active(self, p: FloatArray, lower_velocity: FloatArray) -> bool:
        """Inside the safety region and ``lower_velocity`` goes deeper."""
        vn, ve = _point(lower_velocity)
        return self.constraint(*_point(p)).is_active(vn, ve)


class _ExclusionRow(_RowTask):
    """An exclusion zone's constraint: J = the outward normal at the closest boundary point, error = -distance.

    For a circle the normal is r, the unit vector centre-to-vessel, and the error R - |p - c|; for a polygon
    the error is minus the signed distance to the boundary. Both are > 0 inside the safety region.
    """

    __slots__ = ()
    zone_name: str
    zone_index: int
    gain: float
    buffer_m: float
    barrier_gain: float
    lookahead_s: float

    def nearest(self, north_m: float, east_m: float) -> Nearest:  # pragma: no cover - abstract
        raise NotImplementedError

    @property
    def kept_m(self) -> float:
        """The water kept between the vessel and the zone (``NSB_ZONE_BUF``)."""
        return self.buffer_m

    def constraint(
        self, north_m: float, east_m: float, velocity_n_m_s: float = 0.0, velocity_e_m_s: float = 0.0
    ) -> Constraint:
        """J = outward normal, error = buffer - signed distance, speed from the barrier (module notes)."""
        near = self.nearest(north_m, east_m)
        nn, ne = near.normal_north, near.normal_east
        error = self.buffer_m - near.distance_m
        closing = -(nn * velocity_n_m_s + ne * velocity_e_m_s)
        speed = barrier_speed(error, closing, self.gain, self.barrier_gain, self.lookahead_s)
        return new_record(Constraint, (_OBSTACLE, self.zone_index, self.zone_name, nn, ne, error, speed))


@dataclass(frozen=True, slots=True)
class ExclusionCircleTask(_ExclusionRow):
    """Obstacle avoidance for an exclusion circle: sigma = |p - c|, sigma_d = radius, J = r^T."""

    center_n_m: float
    center_e_m: float
    radius_m: float
    gain: float
    zone_name: str = ""
    zone_index: int = 0
    buffer_m: float = 0.0
    barrier_gain: float = 0.0
    lookahead_s: float = 0.0
    band_m: float = 0.0
    _name: str = field(init=False, repr=False, compare=False, default="")

    def __post_init__(self) -> None:
        object.__setattr__(self, "_name", f"obstacle:{self.zone_name}")

    @property
    def reach_m(self) -> float:
        """Radius beyond which the task can never bind (zone + buffer + band)."""
        return self.radius_m + self.buffer_m + self.band_m

    def nearest(self, north_m: float, east_m: float) -> Nearest:
        """Closest point and outward normal of the circle."""
        return circle_nearest(self.center_n_m, self.center_e_m, self.radius_m, north_m, east_m)

    def _sigma(self, north_m: float, east_m: float) -> float:
        return self.nearest(north_m, east_m).distance_m + self.radius_m

    def constraint_if_near(
        self, north_m: float, east_m: float, velocity_n_m_s: float = 0.0, velocity_e_m_s: float = 0.0
    ) -> Constraint | None:
        """The constraint within :attr:`reach_m` of the centre and binding-capable, else None."""
        dn, de = north_m - self.center_n_m, east_m - self.center_e_m
        reach = self.reach_m
        if dn * dn + de * de >= reach * reach:
            return None
        c = self.constraint(north_m, east_m, velocity_n_m_s, velocity_e_m_s)
        return c if c.error_m > -self.band_m else None

    def clearance_m(self, north_m: float, east_m: float) -> float:
        """:meth:`_RowTask.clearance_m`: the distance from the centre less :attr:`reach_m`."""
        return math.hypot(north_m - self.center_n_m, east_m - self.center_e_m) - self.reach_m


@dataclass(frozen=True, slots=True)
class ExclusionPolygonTask(_ExclusionRow):
    """Obstacle avoidance for an exclusion polygon: sigma = signed distance, sigma_d = 0, J = n^T."""

    vertices_ne_m: tuple[tuple[float, float], ...]
    gain: float
    zone_name: str = ""
    zone_index: int = 0
    buffer_m: float = 0.0
    barrier_gain: float = 0.0
    lookahead_s: float = 0.0
    band_m: float = 0.0
    _bbox: tuple[float, float, float, float] = field(init=False, repr=False, compare=False)
    _name: str = field(init=False, repr=False, compare=False, default="")

    def __post_init__(self) -> None:
        object.__setattr__(self, "_name", f"obstacle:{self.zone_name}")
        norths = [v[0] for v in self.vertices_ne_m] or [0.0]
        easts = [v[1] for v in self.vertices_ne_m] or [0.0]
        grow = self.buffer_m + self.band_m
        object.__setattr__(
            self, "_bbox", (min(norths) - grow, max(norths) + grow, min(easts) - grow, max(easts) + grow)
        )

    def constraint_if_near(
        self, north_m: float, east_m: float, velocity_n_m_s: float = 0.0, velocity_e_m_s: float = 0.0
    ) -> Constraint | None:
        """The constraint where the barrier can bind, else None (grown bounding box first)."""
        n0, n1, e0, e1 = self._bbox
        if not (n0 < north_m < n1 and e0 < east_m < e1):
            return None
        c = self.constraint(north_m, east_m, velocity_n_m_s, velocity_e_m_s)
        return c if c.error_m > -self.band_m else None

    def clearance_m(self, north_m: float, east_m: float) -> float:
        """:meth:`_RowTask.clearance_m`; outside the grown bounding box, the distance to the box."""
        n0, n1, e0, e1 = self._bbox
        dn = n0 - north_m if north_m < n0 else north_m - n1
        de = e0 - east_m if east_m < e0 else east_m - e1
        if dn > 0.0 or de > 0.0:  # outside the box, where constraint_if_near rejects
            return math.hypot(dn if dn > 0.0 else 0.0, de if de > 0.0 else 0.0)
        return super(ExclusionPolygonTask, self).clearance_m(north_m, east_m)

    def nearest(self, north_m: float, east_m: float) -> Nearest:
        """Closest boundary point and outward normal of the polygon."""
        return polygon_nearest(self.vertices_ne_m, north_m, east_m)

    def _sigma(self, north_m: float, east_m: float) -> float:
        return self.nearest(north_m, east_m).distance_m


@dataclass(frozen=True, slots=True)
class KeepInsidePolygonTask(_RowTask):
    """Keep inside an inclusion polygon: sigma = distance inside, sigma_d = margin, J = inward normal."""

    vertices_ne_m: tuple[tuple[float, float], ...]
    margin_m: float
    gain: float
    zone_name: str = ""
    zone_index: int = 0
    barrier_gain: float = 0.0
    lookahead_s: float = 0.0
    band_m: float = 0.0
    _lines: tuple[tuple[float, float, float, float], ...] = field(init=False, repr=False, compare=False)
    _name: str = field(init=False, repr=False, compare=False, default="")

    def __post_init__(self) -> None:
        object.__setattr__(self, "_name", f"keep_inside:{self.zone_name}")
        object.__setattr__(self, "_lines", _inward_lines(self.vertices_ne_m))

    def constraint_if_near(
        self, north_m: float, east_m: float, velocity_n_m_s: float = 0.0, velocity_e_m_s: float = 0.0
    ) -> Constraint | None:
        """The constraint within the margin plus the band (or outside), else None.

        For a convex polygon the distance inside is the least distance to the edge lines, so a point
        at least the margin plus the band inside every edge line is rejected without a closest-point
        search.
        """
        lines = self._lines
        if lines:
            # convex: inside the polygon the distance to the boundary is the least distance to an edge
            # line, and that edge's inward normal is J (exact; no closest-point search)
            least, jn, je = math.inf, 0.0, 0.0
            for an, ae, inn, ine in lines:
                d = (north_m - an) * inn + (east_m - ae) * ine
                if d < least:
                    least, jn, je = d, inn, ine
            error = self.margin_m - least
            if error <= -self.band_m:
                return None
            if least >= 0.0:
                closing = -(jn * velocity_n_m_s + je * velocity_e_m_s)
                speed = barrier_speed(error, closing, self.gain, self.barrier_gain, self.lookahead_s)
                return new_record(Constraint, (_KEEP_INSIDE, self.zone_index, self.zone_name, jn, je, error, speed))
        c = self.constraint(north_m, east_m, velocity_n_m_s, velocity_e_m_s)
        return c if c.error_m > -self.band_m else None

    def clearance_m(self, north_m: float, east_m: float) -> float:
        """:meth:`_RowTask.clearance_m`; for a convex polygon from the edge lines, as :meth:`constraint_if_near`."""
        lines = self._lines
        if not lines:
            return super(KeepInsidePolygonTask, self).clearance_m(north_m, east_m)
        least = math.inf  # the least distance inside the edge lines (1-Lipschitz as well)
        for an, ae, inn, ine in lines:
            d = (north_m - an) * inn + (east_m - ae) * ine
            if d < least:  # noqa: PLR1730 - as in constraint_if_near
                least = d
        return least - self.margin_m - self.band_m

    @property
    def kept_m(self) -> float:
        """The water kept between the vessel and the fence (the shore margin)."""
        return self.margin_m

    def nearest(self, north_m: float, east_m: float) -> Nearest:
        """Closest boundary point and outward normal of the polygon."""
        return polygon_nearest(self.vertices_ne_m, north_m, east_m)

    def _sigma(self, north_m: float, east_m: float) -> float:
        return -self.nearest(north_m, east_m).distance_m

    def constraint(
        self, north_m: float, east_m: float, velocity_n_m_s: float = 0.0, velocity_e_m_s: float = 0.0
    ) -> Constraint:
        """J = -outward normal, error = margin - distance inside, speed from the barrier."""
        return _keep_inside(self, self.nearest(north_m, east_m), velocity_n_m_s, velocity_e_m_s)


@dataclass(frozen=True, slots=True)
class KeepInsideCircleTask(_RowTask):
    """Keep inside an inclusion circle: sigma = R - |p - c|, sigma_d = margin, J = -r^T."""

    center_n_m: float
    center_e_m: float
    radius_m: float
    margin_m: float
    gain: float
    zone_name: str = ""
    zone_index: int = 0
    barrier_gain: float = 0.0
    lookahead_s: float = 0.0
    band_m: float = 0.0
    _name: str = field(init=False, repr=False, compare=False, default="")

    def __post_init__(self) -> None:
        object.__setattr__(self, "_name", f"keep_inside:{self.zone_name}")

    @property
    def kept_m(self) -> float:
        """The water kept between the vessel and the fence (the shore margin)."""
        return self.margin_m

    def nearest(self, north_m: float, east_m: float) -> Nearest:
        """Closest point and outward normal of the circle."""
        return circle_nearest(self.center_n_m, self.center_e_m, self.radius_m, north_m, east_m)

    def _sigma(self, north_m: float, east_m: float) -> float:
        return -self.nearest(north_m, east_m).distance_m

    def constraint_if_near(
        self, north_m: float, east_m: float, velocity_n_m_s: float = 0.0, velocity_e_m_s: float = 0.0
    ) -> Constraint | None:
        """The constraint within the margin plus the band (or outside), else None."""
        inner = self.radius_m - self.margin_m - self.band_m
        dn, de = north_m - self.center_n_m, east_m - self.center_e_m
        if inner > 0.0 and dn * dn + de * de <= inner * inner:
            return None
        c = self.constraint(north_m, east_m, velocity_n_m_s, velocity_e_m_s)
        return c if c.error_m > -self.band_m else None

    def constraint(
        self, north_m: float, east_m: float, velocity_n_m_s: float = 0.0, velocity_e_m_s: float = 0.0
    ) -> Constraint:
        """J = -r^T, error = margin - (R - |p - c|), speed from the barrier."""
        return _keep_inside(self, self.nearest(north_m, east_m), velocity_n_m_s, velocity_e_m_s)


def _keep_inside(
    task: KeepInsidePolygonTask | KeepInsideCircleTask, near: Nearest, velocity_n_m_s: float, velocity_e_m_s: float
) -> Constraint:
    """A keep-inside constraint: J = the inward normal, error = margin - distance inside."""
    jn, je = -near.normal_north, -near.normal_east
    error = task.margin_m + near.distance_m
    closing = -(jn * velocity_n_m_s + je * velocity_e_m_s)
    speed = barrier_speed(error, closing, task.gain, task.barrier_gain, task.lookahead_s)
    return new_record(Constraint, (_KEEP_INSIDE, task.zone_index, task.zone_name, jn, je, error, speed))


def _inward_lines(vertices: tuple[tuple[float, float], ...]) -> tuple[tuple[float, float, float, float], ...]:
    """(a_n, a_e, inward unit normal) of each edge of a convex polygon; () if it is not convex."""
    count = len(vertices)
    if count < 3:
        return ()
    signs = set()
    for i in range(count):
        an, ae = vertices[i - 1]
        bn, be = vertices[i]
        cn, ce = vertices[(i + 1) % count]
        cross = (bn - an) * (ce - be) - (be - ae) * (cn - bn)
        if cross != 0.0:
            signs.add(cross > 0.0)
    if len(signs) != 1:
        return ()
    centre_n = sum(v[0] for v in vertices) / count
    centre_e = sum(v[1] for v in vertices) / count
    lines = []
    for i in range(count):
        an, ae = vertices[i - 1]
        bn, be = vertices[i]
        length = math.hypot(bn - an, be - ae)
        if length == 0.0:
            continue
        inn, ine = -(be - ae) / length, (bn - an) / length
        if (centre_n - an) * inn + (centre_e - ae) * ine < 0.0:
            inn, ine = -inn, -ine
        lines.append((an, ae, inn, ine))
    return tuple(lines)


ZoneTask = ExclusionCircleTask | ExclusionPolygonTask | KeepInsidePolygonTask | KeepInsideCircleTask


@dataclass(frozen=True, slots=True)
class MoveToTargetTask:
    """Move to a point: sigma = p, J = I, v = lambda (p_g - p)."""

    target_n_m: float
    target_e_m: float
    gain: float

    @property
    def name(self) -> str:
        """``target``."""
        return "target"

    def value(self, p: FloatArray) -> FloatArray:
        """The value sigma = p, shape (2,)."""
        _point(p)
        return np.array(p, dtype=np.float64)

    def jacobian(self, p: FloatArray) -> FloatArray:
        """J = I (2x2)."""
        _point(p)
        return np.eye(2)

    def velocity(self, p: FloatArray) -> FloatArray:
        """The CLIK velocity lambda (p_g - p), m/s."""
        vn, ve = self.velocity_ne(*_point(p))
        return np.array([vn, ve])

    def error(self, p: FloatArray) -> FloatArray:
        """p_g - p, shape (2,), metres."""
        north_m, east_m = _point(p)
        return np.array([self.target_n_m - north_m, self.target_e_m - east_m])

    def velocity_ne(self, north_m: float, east_m: float) -> tuple[float, float]:
        """The CLIK velocity in plain floats (north, east), m/s."""
        return self.gain * (self.target_n_m - north_m), self.gain * (self.target_e_m - east_m)

    def is_active(self, p: FloatArray, lower_velocity: FloatArray) -> bool:
        """Always active."""
        return True


def tasks_for_zones(zones: Iterable[Zone], params: NsbParams) -> tuple[ZoneTask, ...]:
    """One zone task per fence: exclusion -> obstacle avoidance, inclusion -> keep inside.

    Parameters
    ----------
    zones
        The mission's fences, in order; each task remembers its index in this order.
    params
        Gains (``NSB_LAMBDA1`` for every zone task) and the shore margin (``NSB_SHORE_MARGIN``).

    Returns
    -------
    tuple of zone tasks
        Unnamed zones are called ``zone<index>``.

    Raises
    ------
    GuidanceDimensionError
        For a polygon with fewer than three vertices or a circle with a negative or non-finite radius,
        naming the zone.
    """
    tasks: list[ZoneTask] = []
    gain = params.obstacle_gain
    buf, k_b, ahead, band = params.zone_buffer_m, params.barrier_gain, params.lookahead_s, barrier_band_m(params)
    margin = params.shore_margin_m
    for index, zone in enumerate(zones):
        name = zone.name or f"zone{index}"
        if isinstance(zone, CircleZone):
            if not zone.radius_m >= 0.0 or not math.isfinite(zone.radius_m):
                msg = f"zone {index} ({name}): radius_m {zone.radius_m!r} must be a finite number >= 0"
                raise GuidanceDimensionError(msg)
            if zone.inclusion:
                tasks.append(
                    KeepInsideCircleTask(
                        zone.north_m, zone.east_m, zone.radius_m, margin, gain, name, index, k_b, ahead, band
                    )
                )
            else:
                tasks.append(
                    ExclusionCircleTask(
                        zone.north_m, zone.east_m, zone.radius_m, gain, name, index, buf, k_b, ahead, band
                    )
                )
        elif isinstance(zone, PolygonZone):
            if len(zone.vertices_ne_m) < 3:
                msg = f"zone {index} ({name}): a polygon needs at least 3 vertices, got {len(zone.vertices_ne_m)}"
                raise GuidanceDimensionError(msg)
            if zone.inclusion:
                tasks.append(KeepInsidePolygonTask(zone.vertices_ne_m, margin, gain, name, index, k_b, ahead, band))
            else:
                tasks.append(ExclusionPolygonTask(zone.vertices_ne_m, gain, name, index, buf, k_b, ahead, band))
    return tuple(tasks)


def with_buffer(task: ZoneTask, buffer_m: float) -> ZoneTask:
    """``task`` keeping ``buffer_m`` instead of its :attr:`kept_m` (the shore margin for keep-inside tasks)."""
    if task.kept_m == buffer_m:
        return task
    if isinstance(task, KeepInsidePolygonTask | KeepInsideCircleTask):
        return replace(task, margin_m=buffer_m)
    return replace(task, buffer_m=buffer_m)
