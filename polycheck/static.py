"""Static obstacles: shapely polygons (convex or not) split once into convex pieces for the kernel.

A polygon that is convex with at most 16 vertices is kept whole. Any other is triangulated (shapely's
constrained Delaunay triangulation, holes respected) and adjacent triangles are merged greedily while the
union stays convex and within 16 vertices (Hertel–Mehlhorn), so the kernel checks a few convex pieces
instead of many triangles. The union of the pieces is exactly the polygon.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from polycheck._typing import NDArrayFloat
from polycheck.shapes import MAX_NATIVE_VERTICES


def _ccw_ring(coords: NDArrayFloat) -> NDArrayFloat:
    ring = np.asarray(coords, dtype=np.float64)[:, :2]
    if len(ring) > 1 and np.allclose(ring[0], ring[-1]):
        ring = ring[:-1]
    x, y = ring[:, 0], ring[:, 1]
    area = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
    return ring if area >= 0 else ring[::-1]


def _cross(ring: NDArrayFloat) -> NDArrayFloat:
    """``(n,)`` turn at every vertex of a ring: cross product of the incoming and outgoing edges."""
    prev, nxt = np.roll(ring, 1, axis=0), np.roll(ring, -1, axis=0)
    return np.asarray(
        (ring[:, 0] - prev[:, 0]) * (nxt[:, 1] - ring[:, 1])
        - (ring[:, 1] - prev[:, 1]) * (nxt[:, 0] - ring[:, 0])
    )


def _drop_collinear(ring: NDArrayFloat) -> NDArrayFloat:
    scale = 1e-12 * max(1.0, float(np.abs(ring).max()) ** 2)
    return np.asarray(ring[np.abs(_cross(ring)) > scale])


def _is_convex(ring: NDArrayFloat) -> bool:
    return bool(np.all(_cross(ring) >= -1e-12))


def _turns(ring: list[int], xy: list[tuple[float, float]], scale: float) -> tuple[bool, int]:
    """``(convex, corners)`` of a CCW ring of vertex indices: no right turn beyond ``scale``, and how many
    vertices are not collinear with their neighbours (plain floats: the rings are small)."""
    n = len(ring)
    corners = 0
    ax, ay = xy[ring[-2]]
    bx, by = xy[ring[-1]]
    for i in range(n):
        cx, cy = xy[ring[i]]
        cross = (bx - ax) * (cy - by) - (by - ay) * (cx - bx)
        if cross < -scale:
            return False, corners
        if cross > scale:
            corners += 1
        ax, ay, bx, by = bx, by, cx, cy
    return True, corners


def _hertel_mehlhorn(triangles: list[list[int]], pts: NDArrayFloat) -> list[list[int]]:
    """Merge a triangulation's triangles across its diagonals, one pass (Hertel–Mehlhorn): a diagonal goes
    when the union of its two pieces stays convex and within ``MAX_NATIVE_VERTICES`` corners (and, with the
    collinear vertices it keeps, within twice that many vertices). Each diagonal is looked at once and a
    merge costs at most ``2 MAX_NATIVE_VERTICES`` steps, so the work is linear in the number of triangles
    (the greedy merge that restarted after every merge was cubic)."""
    xy = [(float(x), float(y)) for x, y in pts]
    scale = 1e-12 * max(1.0, float(np.abs(pts).max()) ** 2)
    pieces: dict[int, list[int]] = {k: list(t) for k, t in enumerate(triangles)}
    owner: dict[tuple[int, int], int] = {}
    for k, ring in pieces.items():
        for i in range(3):
            owner[(ring[i], ring[(i + 1) % 3])] = k
    diagonals = [(a, b) for (a, b) in owner if (b, a) in owner and a < b]
    for a, b in diagonals:
        p, q = owner.get((a, b)), owner.get((b, a))
        if p is None or q is None or p == q:
            continue
        rp, rq = pieces[p], pieces[q]
        i, j = rp.index(b), rq.index(a)
        # walk p from b round to a, then q after a round to before b
        if len(rp) + len(rq) - 2 > 2 * MAX_NATIVE_VERTICES:  # collinear vertices count: bound the work
            continue
        ring = [rp[(i + k) % len(rp)] for k in range(len(rp))]
        ring += [rq[(j + 1 + k) % len(rq)] for k in range(len(rq) - 2)]
        convex, corners = _turns(ring, xy, scale)
        if not convex or corners > MAX_NATIVE_VERTICES:
            continue
        pieces[p] = ring
        del pieces[q]
        for k in range(len(ring)):
            owner[(ring[k], ring[(k + 1) % len(ring)])] = p
        owner.pop((a, b), None)
        owner.pop((b, a), None)
    return list(pieces.values())


def convex_pieces(polygon: Any) -> list[NDArrayFloat]:
    """Split a shapely ``Polygon`` / ``MultiPolygon`` into CCW convex pieces of <= 16 vertices each.

    shapely's constrained Delaunay triangulation (holes respected, no new vertices), then one
    Hertel–Mehlhorn pass (:func:`_hertel_mehlhorn`): O(n log n) for n vertices.
    """
    import shapely
    from shapely.geometry import MultiPolygon, Polygon

    if isinstance(polygon, MultiPolygon):
        return [piece for part in polygon.geoms for piece in convex_pieces(part)]
    if not isinstance(polygon, Polygon):
        raise TypeError(f"expected a shapely Polygon or MultiPolygon, got {type(polygon).__name__}")
    if polygon.is_empty or not polygon.is_valid or polygon.area <= 0:
        raise ValueError(
            "static obstacle: expected a valid polygon with positive area "
            f"({shapely.is_valid_reason(polygon)})"
        )
    shell = _drop_collinear(_ccw_ring(np.asarray(polygon.exterior.coords)))
    if not polygon.interiors and _is_convex(shell) and len(shell) <= MAX_NATIVE_VERTICES:
        return [shell]
    triangles = shapely.constrained_delaunay_triangles(polygon)
    coords = shapely.get_coordinates(triangles)  # (4 T, 2): each triangle's ring, closed
    rings = coords.reshape(-1, 4, 2)[:, :3]
    flat = rings.reshape(-1, 2)
    pts, index = np.unique(flat, axis=0, return_inverse=True)
    tri = index.reshape(-1, 3)
    # orient every triangle counter-clockwise
    a, b, c = pts[tri[:, 0]], pts[tri[:, 1]], pts[tri[:, 2]]
    area = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    tri = np.where((area < 0)[:, None], tri[:, ::-1], tri)
    keep = area != 0.0  # degenerate slivers carry no area
    merged = _hertel_mehlhorn([list(map(int, t)) for t in tri[keep]], pts)
    return [_drop_collinear(pts[ring]) for ring in merged]  # convex and counter-clockwise already


class StaticObstacles:
    """Static obstacles decomposed once (reuse it across checks): ``polygons`` are shapely polygons in the
    world frame (metres); ``ids`` optional names."""

    def __init__(self, polygons: Sequence[Any], ids: Sequence[str] | None = None) -> None:
        self.polygons = list(polygons)
        self.ids = [str(i) for i in (ids if ids is not None else range(len(self.polygons)))]
        if len(self.ids) != len(self.polygons):
            raise ValueError(f"ids: expected {len(self.polygons)} entries, got {len(self.ids)}")
        self.pieces: list[list[NDArrayFloat]] = []
        for i, poly in enumerate(self.polygons):
            try:
                self.pieces.append(convex_pieces(poly))
            except (TypeError, ValueError) as exc:
                raise type(exc)(f"static[{i}]: {exc}") from exc

    def __len__(self) -> int:
        return len(self.polygons)


def as_static(static: Any) -> StaticObstacles | None:
    """Accept None, a StaticObstacles, or a sequence of shapely polygons."""
    if static is None:
        return None
    if isinstance(static, StaticObstacles):
        return static
    if isinstance(static, (list, tuple)):
        return StaticObstacles(static)
    raise TypeError(
        f"static: expected a list of shapely polygons or StaticObstacles, got {type(static).__name__}"
    )


def static_pieces(static: Any) -> tuple[list[tuple[NDArrayFloat, float]], list[int]]:
    """``([(core, 0.0)], owner)``: every convex piece and the index of the obstacle it belongs to."""
    obstacles = as_static(static)
    if obstacles is None:
        return [], []
    pieces: list[tuple[NDArrayFloat, float]] = []
    owner: list[int] = []
    for i, plist in enumerate(obstacles.pieces):
        for core in plist:
            pieces.append((np.ascontiguousarray(core, dtype=np.float64), 0.0))
            owner.append(i)
    return pieces, owner
