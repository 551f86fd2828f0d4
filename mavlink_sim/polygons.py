"""Plane polygons as files give them: is this ring a usable simple polygon, and do two segments cross.

Used by the file loaders (``world.toml`` shores and docks, the fence polygons of a ``.plan``) and by the
contact test of :mod:`mavlink_sim.world`. Points are ``(north, east)`` metres (the plan loader projects its
latitudes and longitudes first). Pure functions.
"""

from __future__ import annotations

from collections.abc import Sequence

__all__ = ["MAX_POLYGON_VERTICES", "open_ring", "polygon_problem", "segments_cross"]

Point = tuple[float, float]

MAX_POLYGON_VERTICES = 1000
"""More vertices than this are refused: the self-intersection check compares every pair of edges (0.04 s for
a 1000-vertex circle, 0.24 s for a 1000-vertex star whose edges' boxes all overlap, on a loaded 2-core
machine), and the simulator's contact test walks every edge each physics step. A lake traced from a map is
well within it; simplify a survey polygon before using it."""


def _orient(a: Point, b: Point, c: Point) -> float:
    return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])


def _on_segment(p: Point, q: Point, r: Point) -> bool:
    return min(p[0], q[0]) <= r[0] <= max(p[0], q[0]) and min(p[1], q[1]) <= r[1] <= max(p[1], q[1])


def segments_cross(a: Point, b: Point, c: Point, d: Point) -> bool:
    """Whether the closed segments ab and cd intersect (touching counts)."""
    o1 = _orient(a, b, c)
    o2 = _orient(a, b, d)
    o3 = _orient(c, d, a)
    o4 = _orient(c, d, b)
    if o1 * o2 < 0.0 and o3 * o4 < 0.0:
        return True
    return (
        (o1 == 0.0 and _on_segment(a, b, c))
        or (o2 == 0.0 and _on_segment(a, b, d))
        or (o3 == 0.0 and _on_segment(c, d, a))
        or (o4 == 0.0 and _on_segment(c, d, b))
    )


def open_ring(points: Sequence[Point]) -> tuple[Point, ...]:
    """The ring without a closing vertex (a file may repeat the first vertex at the end)."""
    if len(points) > 1 and points[0] == points[-1]:
        return tuple(points[:-1])
    return tuple(points)


def polygon_problem(points: Sequence[Point], min_area: float = 1e-9) -> str | None:
    """Why ``points`` (an open ring, see :func:`open_ring`) is not a simple polygon, or ``None`` if it is.

    Refused: fewer than 3 vertices, more than :data:`MAX_POLYGON_VERTICES`, a vertex repeating the previous
    one (a zero-length edge), two edges that cross or touch other than at their shared vertex, an area below
    ``min_area`` (all vertices on a line).
    """
    n = len(points)
    if n < 3:
        return f"a polygon needs at least 3 distinct points, got {n}"
    if n > MAX_POLYGON_VERTICES:
        return f"{n} vertices, at most {MAX_POLYGON_VERTICES} are accepted (simplify the polygon)"
    for i in range(n):
        if points[i] == points[i - 1]:
            return f"vertex {i} repeats vertex {(i - 1) % n} (a zero-length edge)"
    # Edge i runs from vertex i-1 to vertex i; adjacent edges share a vertex and are not compared.
    boxes = [
        (
            min(points[i - 1][0], points[i][0]),
            max(points[i - 1][0], points[i][0]),
            min(points[i - 1][1], points[i][1]),
            max(points[i - 1][1], points[i][1]),
        )
        for i in range(n)
    ]
    for i in range(n):
        lo_n, hi_n, lo_e, hi_e = boxes[i]
        for j in range(i + 2, n if i > 0 else n - 1):
            b = boxes[j]
            if b[0] > hi_n or b[1] < lo_n or b[2] > hi_e or b[3] < lo_e:
                continue  # the bounding boxes are apart: no crossing
            if segments_cross(points[i - 1], points[i], points[j - 1], points[j]):
                return f"self-intersecting polygon (edges {i} and {j} cross)"
    area = 0.0
    for i in range(n):
        an, ae = points[i - 1]
        bn, be = points[i]
        area += an * be - bn * ae
    if abs(area) < min_area:
        return "degenerate polygon (zero area)"
    return None
