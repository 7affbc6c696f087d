"""Instantaneous 2-D convex geometry kernels: separating axes, exact distances, Minkowski sums.

Polygons are passed as ``(n, 2)`` float64 vertex arrays, counter-clockwise, with an explicit count ``n``
(scratch buffers are reused, so arrays may be longer than ``n``). ``n = 1`` is a point, ``n = 2`` a segment.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from polycheck._typing import NDArrayFloat


@njit(cache=True, nogil=True, inline="always")
def _axis_gap(ax: float, ay: float, pa: NDArrayFloat, na: int, pb: NDArrayFloat, nb: int) -> float:
    """Gap between the projections of two vertex sets onto the (unit) axis; > 0 means separated."""
    amin = math.inf
    amax = -math.inf
    for i in range(na):
        d = pa[i, 0] * ax + pa[i, 1] * ay
        amin = min(amin, d)
        amax = max(amax, d)
    bmin = math.inf
    bmax = -math.inf
    for i in range(nb):
        d = pb[i, 0] * ax + pb[i, 1] * ay
        bmin = min(bmin, d)
        bmax = max(bmax, d)
    return max(bmin - amax, amin - bmax)


@njit(cache=True, nogil=True)
def sat_gap(pa: NDArrayFloat, na: int, pb: NDArrayFloat, nb: int) -> float:  # pragma: no cover - compiled
    """Largest projection gap over the edge normals of both polygons (and the centre axis).

    A lower bound on the Euclidean distance between the two convex sets; for two polygons with n >= 3 a
    value <= 0 means they overlap (the separating-axis theorem), and ``-value`` is then a lower bound on
    the penetration along the best axis. Touching gives 0.
    """
    best = -math.inf
    for k in range(2):
        p = pa if k == 0 else pb
        n = na if k == 0 else nb
        if n < 2:
            continue
        edges = n if n > 2 else 1
        for i in range(edges):
            j = i + 1 if i + 1 < n else 0
            ex = p[j, 0] - p[i, 0]
            ey = p[j, 1] - p[i, 1]
            length = math.hypot(ex, ey)
            if length <= 0.0:
                continue
            gap = _axis_gap(ey / length, -ex / length, pa, na, pb, nb)
            if gap > best:
                best = gap
    # the axis joining the vertex means separates points and discs that have no edges
    cax = 0.0
    cay = 0.0
    for i in range(na):
        cax += pa[i, 0] / na
        cay += pa[i, 1] / na
    cbx = 0.0
    cby = 0.0
    for i in range(nb):
        cbx += pb[i, 0] / nb
        cby += pb[i, 1] / nb
    dx = cbx - cax
    dy = cby - cay
    length = math.hypot(dx, dy)
    if length > 0.0:
        gap = _axis_gap(dx / length, dy / length, pa, na, pb, nb)
        if gap > best:
            best = gap
    return best


@njit(cache=True, nogil=True)
def sat_best_axis(
    pa: NDArrayFloat, na: int, pb: NDArrayFloat, nb: int
) -> tuple[float, float, float]:  # pragma: no cover - compiled
    """Like :func:`sat_gap`, also returning the best axis ``(ex, ey)``, oriented from the first polygon
    towards the second (the gap is ``min_b (q . e) - max_a (q . e)``)."""
    best = -math.inf
    bx = 1.0
    by = 0.0
    for k in range(3):
        p = pa if k == 0 else pb
        n = na if k == 0 else nb
        if k < 2 and n < 2:
            continue
        edges = 1 if k == 2 else (n if n > 2 else 1)
        for i in range(edges):
            if k == 2:
                cax = 0.0
                cay = 0.0
                for m in range(na):
                    cax += pa[m, 0] / na
                    cay += pa[m, 1] / na
                cbx = 0.0
                cby = 0.0
                for m in range(nb):
                    cbx += pb[m, 0] / nb
                    cby += pb[m, 1] / nb
                ex = cbx - cax
                ey = cby - cay
            else:
                j = i + 1 if i + 1 < n else 0
                ex = p[j, 1] - p[i, 1]
                ey = -(p[j, 0] - p[i, 0])
            length = math.hypot(ex, ey)
            if length <= 0.0:
                continue
            ex /= length
            ey /= length
            amin = math.inf
            amax = -math.inf
            for m in range(na):
                d = pa[m, 0] * ex + pa[m, 1] * ey
                amin = min(amin, d)
                amax = max(amax, d)
            bmin = math.inf
            bmax = -math.inf
            for m in range(nb):
                d = pb[m, 0] * ex + pb[m, 1] * ey
                bmin = min(bmin, d)
                bmax = max(bmax, d)
            if bmin - amax >= amin - bmax:
                gap = bmin - amax
                sx, sy = ex, ey
            else:
                gap = amin - bmax
                sx, sy = -ex, -ey
            if gap > best:
                best = gap
                bx, by = sx, sy
    return best, bx, by


@njit(cache=True, nogil=True, inline="always")
def _point_segment_distance(px: float, py: float, ax: float, ay: float, bx: float, by: float) -> float:
    ex = bx - ax
    ey = by - ay
    length2 = ex * ex + ey * ey
    f = 0.0
    if length2 > 0.0:
        f = ((px - ax) * ex + (py - ay) * ey) / length2
        f = min(1.0, max(0.0, f))
    return math.hypot(px - (ax + f * ex), py - (ay + f * ey))


@njit(cache=True, nogil=True)
def _contains_point(p: NDArrayFloat, n: int, x: float, y: float) -> bool:  # pragma: no cover - compiled
    """Point in (or on) a counter-clockwise convex polygon with n >= 3."""
    for i in range(n):
        j = i + 1 if i + 1 < n else 0
        if (p[j, 0] - p[i, 0]) * (y - p[i, 1]) - (p[j, 1] - p[i, 1]) * (x - p[i, 0]) < 0.0:
            return False
    return True


@njit(cache=True, nogil=True, inline="always")
def _segments_intersect(
    ax: float, ay: float, bx: float, by: float, cx: float, cy: float, dx: float, dy: float
) -> bool:
    d1 = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
    d2 = (bx - ax) * (dy - ay) - (by - ay) * (dx - ax)
    d3 = (dx - cx) * (ay - cy) - (dy - cy) * (ax - cx)
    d4 = (dx - cx) * (by - cy) - (dy - cy) * (bx - cx)
    return d1 * d2 <= 0.0 and d3 * d4 <= 0.0 and (d1 != 0.0 or d2 != 0.0 or d3 != 0.0 or d4 != 0.0)


@njit(cache=True, nogil=True)
def polygon_distance(
    pa: NDArrayFloat, na: int, pb: NDArrayFloat, nb: int
) -> float:  # pragma: no cover - compiled
    """Exact Euclidean distance between two convex polygons (points and segments allowed); 0 if they meet."""
    if na >= 3 and nb >= 3:
        if sat_gap(pa, na, pb, nb) <= 0.0:
            return 0.0
    elif na >= 3:
        for i in range(nb):
            if _contains_point(pa, na, pb[i, 0], pb[i, 1]):
                return 0.0
    elif nb >= 3:
        for i in range(na):
            if _contains_point(pb, nb, pa[i, 0], pa[i, 1]):
                return 0.0
    # edges cross (segments, or polygons whose vertices are all outside the other)
    ea = na if na > 2 else na - 1
    eb = nb if nb > 2 else nb - 1
    for i in range(ea):
        i2 = i + 1 if i + 1 < na else 0
        for j in range(eb):
            j2 = j + 1 if j + 1 < nb else 0
            if _segments_intersect(
                pa[i, 0], pa[i, 1], pa[i2, 0], pa[i2, 1], pb[j, 0], pb[j, 1], pb[j2, 0], pb[j2, 1]
            ):
                return 0.0
    best = math.inf
    for k in range(2):
        p = pa if k == 0 else pb
        n = na if k == 0 else nb
        q = pb if k == 0 else pa
        m = nb if k == 0 else na
        edges = m if m > 2 else m - 1
        for i in range(n):
            if edges <= 0:
                best = min(best, math.hypot(p[i, 0] - q[0, 0], p[i, 1] - q[0, 1]))
                continue
            for j in range(edges):
                j2 = j + 1 if j + 1 < m else 0
                best = min(
                    best, _point_segment_distance(p[i, 0], p[i, 1], q[j, 0], q[j, 1], q[j2, 0], q[j2, 1])
                )
    return best


@njit(cache=True, nogil=True)
def place(
    core: NDArrayFloat, n: int, x: float, y: float, cos: float, sin: float, out: NDArrayFloat
) -> None:  # pragma: no cover - compiled
    """World vertices of a body-frame polygon at pose (x, y, heading with cos/sin)."""
    for i in range(n):
        out[i, 0] = x + cos * core[i, 0] - sin * core[i, 1]
        out[i, 1] = y + sin * core[i, 0] + cos * core[i, 1]


@njit(cache=True, nogil=True)
def minkowski_rect(
    p: NDArrayFloat, n: int, qx: float, qy: float, cos: float, sin: float, out: NDArrayFloat
) -> int:  # pragma: no cover - compiled
    """Vertices of ``polygon ⊕ rectangle`` (half sides qx, qy, axes at angle (cos, sin)), counter-clockwise.

    Built as the convex hull of all vertex sums (<= 4 n points, gift wrapping), so degenerate inputs
    (points, segments, zero-size rectangles) are fine. Returns the vertex count.
    """
    m = 0
    pts = np.empty((4 * n, 2))
    for i in range(n):
        for sx, sy in ((1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)):
            pts[m, 0] = p[i, 0] + cos * sx * qx - sin * sy * qy
            pts[m, 1] = p[i, 1] + sin * sx * qx + cos * sy * qy
            m += 1
    return convex_hull(pts, m, out)


@njit(cache=True, nogil=True)
def convex_hull(pts: NDArrayFloat, m: int, out: NDArrayFloat) -> int:  # pragma: no cover - compiled
    """Gift-wrapping convex hull of ``pts[:m]`` into ``out`` (counter-clockwise); returns the count."""
    start = 0
    for i in range(1, m):
        if pts[i, 0] < pts[start, 0] or (pts[i, 0] == pts[start, 0] and pts[i, 1] < pts[start, 1]):
            start = i
    count = 0
    current = start
    while True:
        out[count, 0] = pts[current, 0]
        out[count, 1] = pts[current, 1]
        count += 1
        candidate = 0 if current != 0 else 1
        for i in range(m):
            if i == current:
                continue
            cross = (pts[candidate, 0] - pts[current, 0]) * (pts[i, 1] - pts[current, 1]) - (
                pts[candidate, 1] - pts[current, 1]
            ) * (pts[i, 0] - pts[current, 0])
            if cross < 0.0:
                candidate = i
            elif cross == 0.0:
                d_c = (pts[candidate, 0] - pts[current, 0]) ** 2 + (pts[candidate, 1] - pts[current, 1]) ** 2
                d_i = (pts[i, 0] - pts[current, 0]) ** 2 + (pts[i, 1] - pts[current, 1]) ** 2
                if d_i > d_c:
                    candidate = i
        current = candidate
        if current == start or count >= m or count >= out.shape[0]:
            break
        # stop when the next vertex coincides with the start (duplicates)
        if pts[current, 0] == pts[start, 0] and pts[current, 1] == pts[start, 1]:
            break
    return count


@njit(cache=True, nogil=True, inline="always")
def box_gap(
    ax: float,
    ay: float,
    ac: float,
    as_: float,
    ah: float,
    aw: float,
    bx: float,
    by: float,
    bc: float,
    bs: float,
    bh: float,
    bw: float,
) -> tuple[float, float, float]:  # pragma: no cover - compiled
    """Separating-axis gap of two rectangles and its axis, oriented from a towards b.

    Each rectangle: centre (x, y), axes ``u = (c, s)``, ``v = (-s, c)``, half sizes h (along u) and w (along
    v). Exact for rectangles: > 0 separated (and a lower bound on their distance), <= 0 overlapping.
    """
    dx = bx - ax
    dy = by - ay
    cuu = abs(ac * bc + as_ * bs)
    cuv = abs(as_ * bc - ac * bs)
    best = -math.inf
    ex = 1.0
    ey = 0.0
    d = dx * ac + dy * as_
    gap = abs(d) - (ah + bh * cuu + bw * cuv)
    if gap > best:
        best = gap
        sign = 1.0 if d >= 0.0 else -1.0
        ex = sign * ac
        ey = sign * as_
    d = -dx * as_ + dy * ac
    gap = abs(d) - (aw + bh * cuv + bw * cuu)
    if gap > best:
        best = gap
        sign = 1.0 if d >= 0.0 else -1.0
        ex = -sign * as_
        ey = sign * ac
    d = dx * bc + dy * bs
    gap = abs(d) - (bh + ah * cuu + aw * cuv)
    if gap > best:
        best = gap
        sign = 1.0 if d >= 0.0 else -1.0
        ex = sign * bc
        ey = sign * bs
    d = -dx * bs + dy * bc
    gap = abs(d) - (bw + ah * cuv + aw * cuu)
    if gap > best:
        best = gap
        sign = 1.0 if d >= 0.0 else -1.0
        ex = -sign * bs
        ey = sign * bc
    return best, ex, ey


@njit(cache=True, nogil=True, inline="always")
def _point_rect_distance(
    px: float, py: float, cx: float, cy: float, c: float, s: float, h: float, w: float
) -> float:
    dx = px - cx
    dy = py - cy
    u = abs(dx * c + dy * s) - h
    v = abs(-dx * s + dy * c) - w
    return math.hypot(max(u, 0.0), max(v, 0.0))


@njit(cache=True, nogil=True)
def box_distance(
    ax: float,
    ay: float,
    ac: float,
    as_: float,
    ah: float,
    aw: float,
    bx: float,
    by: float,
    bc: float,
    bs: float,
    bh: float,
    bw: float,
) -> float:  # pragma: no cover - compiled
    """Exact Euclidean distance between two rectangles (0 if they overlap); arguments as in :func:`box_gap`.

    Disjoint convex polygons are closest at a vertex of one of them, so the distance is the smallest
    corner-to-rectangle distance over the eight corners.
    """
    gap, _, _ = box_gap(ax, ay, ac, as_, ah, aw, bx, by, bc, bs, bh, bw)
    if gap <= 0.0:
        return 0.0
    best = math.inf
    for k in range(4):
        su = 1.0 if k == 0 or k == 3 else -1.0
        sv = 1.0 if k < 2 else -1.0
        px = ax + su * ah * ac - sv * aw * as_
        py = ay + su * ah * as_ + sv * aw * ac
        best = min(best, _point_rect_distance(px, py, bx, by, bc, bs, bh, bw))
        px = bx + su * bh * bc - sv * bw * bs
        py = by + su * bh * bs + sv * bw * bc
        best = min(best, _point_rect_distance(px, py, ax, ay, ac, as_, ah, aw))
    return best
