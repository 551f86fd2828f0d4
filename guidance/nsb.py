"""Null-Space-based Behavioral composition: pseudo-inverses, projectors, priorities and saturation.

Symbols
-------
J : task Jacobian, (1, 2) or (2, 2) here. J^+ : its (damped) Moore-Penrose pseudo-inverse.
N = I - J^+ J : the null-space projector of a task. v_i : task i's CLIK velocity (see
:mod:`guidance.tasks`). Priority is the order of the sequence: index 0 is the highest.

Notes
-----
The composition (the paper's eq. 6, generalised to k tasks) is

    v = v_1 + N_1 (v_2 + N_2 (v_3 + ... + N_{k-1} v_k))

evaluated from the lowest priority upwards, so that each set-based task decides whether it is
active from the velocity composed *below* it (obstacle avoidance turns on only while that velocity
points into the zone). It judges that velocity saturated to ``v_max`` (what the boat would be asked
for): a move-to-target velocity lambda_2 (p_g - p) of 10 m/s towards a zone far away would otherwise
break a barrier's allowed closing speed long before the boat could. Expanded, v = c_1 + c_2 + ...
with c_i = N_1 ... N_{i-1} v_i, the part level i adds in the null space of every level above it.

Saturation (:func:`saturate`) keeps the higher-priority parts: levels are added in priority order and
the first level that would take the speed above ``v_max`` is scaled by the s in [0, 1] that lands
exactly on ``v_max``; lower levels are dropped. Because every lower level lies in the null space of
the ones above, a higher-priority task's own component (e.g. the velocity along an obstacle normal) is
never changed by the saturation of lower levels. If the top level alone is faster than ``v_max`` it is
scaled down to ``v_max``.

Closed forms: for a 1x2 row J, J^+ = J^T / (J J^T + mu^2); for a 2x2 J, J^+ = J^T (J J^T + mu^2 I)^-1
with the 2x2 inverse written out, and for a singular 2x2 with mu = 0 (rank 1) J^+ = J^T / |J|_F^2.
They are exact and about a hundred times cheaper than ``np.linalg.pinv`` (kept as the test oracle).
The composition (:func:`compose`) works on unit rows in plain floats, where N v = v - J^T (J v); the
general form over any 1x2 or 2x2 tasks is the tests' oracle (``tests/guidance/oracle.py``).

References
----------
G. Antonelli, F. Arrichiello, S. Chiaverini, "The null-space-based behavioral control for
autonomous robotic systems", Intelligent Service Robotics 1(1), 2008.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from guidance._arrays import FloatArray
from guidance._records import new_record
from guidance.geometry import GuidanceDimensionError
from guidance.tasks import Constraint

__all__ = [
    "NsbOutput",
    "compose",
    "damped_pinv",
    "null_space_projector",
    "saturate",
    "saturation_scale",
]

_RANK_TOL = 1e-12


def damped_pinv(jacobian: FloatArray, damping: float = 0.0) -> FloatArray:
    """Closed-form (damped) pseudo-inverse of a 1x2 or 2x2 Jacobian.

    Parameters
    ----------
    jacobian
        (1, 2) or (2, 2) array.
    damping
        mu >= 0; 0 gives the Moore-Penrose pseudo-inverse.

    Returns
    -------
    (2, 1) or (2, 2) array
        J^T (J J^T + mu^2 I)^-1; a zero matrix for a zero Jacobian (squared norm below 1e-12).

    Raises
    ------
    GuidanceDimensionError
        For any other shape.
    """
    shape = jacobian.shape
    mu2 = damping * damping
    if shape == (1, 2):
        a, b = float(jacobian[0, 0]), float(jacobian[0, 1])
        denom = a * a + b * b + mu2
        if denom <= _RANK_TOL:
            return np.zeros((2, 1))
        return np.array([[a / denom], [b / denom]])
    if shape == (2, 2):
        a, b = float(jacobian[0, 0]), float(jacobian[0, 1])
        c, d = float(jacobian[1, 0]), float(jacobian[1, 1])
        # G = J J^T + mu^2 I = [[p, q], [q, r]]
        p = a * a + b * b + mu2
        q = a * c + b * d
        r = c * c + d * d + mu2
        det = p * r - q * q
        frob2 = a * a + b * b + c * c + d * d
        if frob2 <= _RANK_TOL:
            return np.zeros((2, 2))
        if abs(det) <= 1e-12 * max(frob2 * frob2, 1.0):
            # rank 1 and undamped: J = s u w^T, J^+ = J^T / s^2 = J^T / |J|_F^2
            return np.array([[a, c], [b, d]]) / frob2
        gi00, gi01, gi11 = r / det, -q / det, p / det
        # J^T G^-1
        return np.array(
            [
                [a * gi00 + c * gi01, a * gi01 + c * gi11],
                [b * gi00 + d * gi01, b * gi01 + d * gi11],
            ]
        )
    msg = f"jacobian: expected shape (1, 2) or (2, 2), got {shape}"
    raise GuidanceDimensionError(msg)


def null_space_projector(jacobian: FloatArray, damping: float = 0.0) -> FloatArray:
    """N = I - J^+ J, shape (2, 2), for a 1x2 or 2x2 Jacobian (closed form, see :func:`damped_pinv`)."""
    result: FloatArray = np.eye(2) - damped_pinv(jacobian, damping) @ jacobian
    return result


def saturation_scale(base_n: float, base_e: float, part_n: float, part_e: float, max_speed_m_s: float) -> float:
    """The largest s in [0, 1] with |base + s part| <= max_speed_m_s, given |base| <= max_speed_m_s.

    Notes
    -----
    Solves |a + s c|^2 = v_max^2 for its non-negative root:
    s = (-a.c + sqrt((a.c)^2 + |c|^2 (v_max^2 - |a|^2))) / |c|^2.
    """
    c2 = part_n * part_n + part_e * part_e
    if c2 <= 0.0:
        return 1.0
    total_n, total_e = base_n + part_n, base_e + part_e
    if total_n * total_n + total_e * total_e <= max_speed_m_s * max_speed_m_s:
        return 1.0
    ac = base_n * part_n + base_e * part_e
    room = max_speed_m_s * max_speed_m_s - (base_n * base_n + base_e * base_e)
    # (comparisons rather than the builtin min/max: this runs every period, and they cost 0.1 us each)
    disc = ac * ac + c2 * (0.0 if room < 0.0 else room)
    s = (-ac + math.sqrt(disc)) / c2
    if s < 0.0:
        return 0.0
    return 1.0 if s > 1.0 else s


def saturate(parts: Sequence[tuple[float, float]], max_speed_m_s: float) -> tuple[float, float, bool]:
    """Add the priority levels' parts in order, scaling the first one that would exceed the limit.

    Parameters
    ----------
    parts
        (north, east) m/s of each level, highest priority first (c_i in the module notes).
    max_speed_m_s
        v_max > 0.

    Returns
    -------
    tuple
        (north, east, saturated): the commanded velocity, |v| <= v_max, and whether anything was cut.
    """
    vn = ve = 0.0
    for pn, pe in parts:
        s = saturation_scale(vn, ve, pn, pe, max_speed_m_s)
        vn += s * pn
        ve += s * pe
        if s < 1.0:
            return vn, ve, True
    return vn, ve, False


class NsbOutput(NamedTuple):
    """The composed NSB velocity and what went into it.

    A NamedTuple rather than a frozen dataclass (the house default): the control step composes up to
    three times a period near a zone. Immutable all the same; read it by attribute name.

    Attributes
    ----------
    velocity_n_m_s, velocity_e_m_s
        Commanded velocity after saturation, |v| <= v_max.
    active
        The zone constraints that took part, highest priority first (the lowest-priority velocity
        always takes part).
    saturated
        Whether the saturation cut anything.
    unsaturated_n_m_s, unsaturated_e_m_s
        The composition before saturation.
    """

    velocity_n_m_s: float
    velocity_e_m_s: float
    active: tuple[Constraint, ...]
    saturated: bool
    unsaturated_n_m_s: float
    unsaturated_e_m_s: float

    @property
    def velocity(self) -> FloatArray:
        """(2,) array, north and east m/s."""
        return np.array([self.velocity_n_m_s, self.velocity_e_m_s])

    @property
    def speed_m_s(self) -> float:
        """U_NSB = |v|."""
        return math.hypot(self.velocity_n_m_s, self.velocity_e_m_s)

    @property
    def course_rad(self) -> float:
        """chi_NSB = atan2(v_east, v_north), in [-pi, pi]."""
        return math.atan2(self.velocity_e_m_s, self.velocity_n_m_s)


def compose(
    constraints: Sequence[Constraint], lowest_n_m_s: float, lowest_e_m_s: float, max_speed_m_s: float
) -> NsbOutput:
    """Compose zone constraints (index 0 highest) over a lowest-priority velocity, saturated to ``max_speed_m_s``.

    Parameters
    ----------
    constraints
        Zone tasks evaluated at the vessel (:meth:`guidance.tasks.ZoneTask.constraint`), in priority
        order. Each takes part only if :meth:`~guidance.tasks.Constraint.is_active` holds for the
        velocity composed below it, saturated to ``max_speed_m_s`` (module notes).
    lowest_n_m_s, lowest_e_m_s
        The lowest-priority velocity (move to target, or boundary following while escaping), m/s:
        the CLIK velocity of a task with J = I.
    max_speed_m_s
        v_max > 0 (``NSB_VMAX``).

    Returns
    -------
    NsbOutput

    Notes
    -----
    Every zone task has a unit row J, so J^+ = J^T and N v = v - J^T (J v); the composition runs in
    plain floats. The tests check it against the general form (numpy pseudo-inverses over the
    :class:`~guidance.tasks.Task` protocol) in ``tests/guidance/oracle.py``.
    """
    if not constraints:
        s = saturation_scale(0.0, 0.0, lowest_n_m_s, lowest_e_m_s, max_speed_m_s)
        return new_record(NsbOutput, (s * lowest_n_m_s, s * lowest_e_m_s, (), s < 1.0, lowest_n_m_s, lowest_e_m_s))
    # from the lowest priority upwards: v <- a_c J_c^T + (I - J_c^T J_c) v where the barrier binds
    vn, ve = lowest_n_m_s, lowest_e_m_s
    active: list[Constraint] = []
    vmax2 = max_speed_m_s * max_speed_m_s
    for c in reversed(constraints):
        dot = c.jac_n * vn + c.jac_e * ve
        speed2 = vn * vn + ve * ve
        # the barrier binds (Constraint.is_active) on the velocity the boat would get, saturated
        seen = dot * max_speed_m_s / math.sqrt(speed2) if speed2 > vmax2 else dot
        if seen < c.speed_m_s:
            vn += (c.speed_m_s - dot) * c.jac_n
            ve += (c.speed_m_s - dot) * c.jac_e
            active.append(c)
    active.reverse()
    # the parts c_i = N_1 ... N_{i-1} v_i (the lowest velocity last), each N_j a rank-1 update
    # v - (J_j v) J_j^T applied from j = i-1 up to 1, then saturation
    parts: list[tuple[float, float]] = []
    for index in range(len(active) + 1):
        if index < len(active):
            c = active[index]
            pn, pe = c.speed_m_s * c.jac_n, c.speed_m_s * c.jac_e
        else:
            pn, pe = lowest_n_m_s, lowest_e_m_s
        for above in reversed(active[:index]):
            dot = above.jac_n * pn + above.jac_e * pe
            pn -= dot * above.jac_n
            pe -= dot * above.jac_e
        parts.append((pn, pe))
    sn, se, cut = saturate(parts, max_speed_m_s)
    return new_record(NsbOutput, (sn, se, tuple(active), cut, vn, ve))
