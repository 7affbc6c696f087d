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
from polycheck.shapes import MAX_NATIVE_VERTICES, convex_hull_ccw


def _ccw_ring(coords: NDArrayFloat) -> NDArrayFloat:
    ring = np.asarray(coords, dtype=np.float64)[:, :2]
    if len(ring) > 1 and np.allclose(ring[0], ring[-1]):
        ring = ring[:-1]
    x, y = ring[:, 0], ring[:, 1]
    area = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
    return ring if area >= 0 else ring[::-1]


def _drop_collinear(ring: NDArrayFloat) -> NDArrayFloat:
    keep = []
    n = len(ring)
    for i in range(n):
        a, b, c = ring[i - 1], ring[i], ring[(i + 1) % n]
        cross = (b[0] - a[0]) * (c[1] - b[1]) - (b[1] - a[1]) * (c[0] - b[0])
        if abs(cross) > 1e-12 * max(1.0, float(np.abs(ring).max()) ** 2):
            keep.append(b)
    return np.array(keep)


def _is_convex(ring: NDArrayFloat) -> bool:
    n = len(ring)
    for i in range(n):
        a, b, c = ring[i - 1], ring[i], ring[(i + 1) % n]
        if (b[0] - a[0]) * (c[1] - b[1]) - (b[1] - a[1]) * (c[0] - b[0]) < -1e-12:
            return False
    return True


def _merge(p: NDArrayFloat, q: NDArrayFloat) -> NDArrayFloat | None:
    """Union of two CCW convex rings sharing an edge, if convex; else None."""
    keys_p = [tuple(np.round(v, 9)) for v in p]
    keys_q = [tuple(np.round(v, 9)) for v in q]
    n, m = len(p), len(q)
    for i in range(n):
        a, b = keys_p[i], keys_p[(i + 1) % n]
        for j in range(m):
            if keys_q[j] == b and keys_q[(j + 1) % m] == a:
                # walk p from b round to a, then q from a round to b (exclusive)
                ring = [p[(i + 1 + k) % n] for k in range(n)]
                ring += [q[(j + 2 + k) % m] for k in range(m - 2)]
                merged = _drop_collinear(np.array(ring))
                return merged if len(merged) >= 3 and _is_convex(merged) else None
    return None


def convex_pieces(polygon: Any) -> list[NDArrayFloat]:
    """Split a shapely ``Polygon`` / ``MultiPolygon`` into CCW convex pieces of <= 16 vertices each."""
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
    pieces = [_ccw_ring(np.asarray(t.exterior.coords)) for t in triangles.geoms]
    merged = True
    while merged:
        merged = False
        for i in range(len(pieces)):
            for j in range(i + 1, len(pieces)):
                union = _merge(pieces[i], pieces[j])
                if union is not None and len(union) <= MAX_NATIVE_VERTICES:
                    pieces[i] = union
                    del pieces[j]
                    merged = True
                    break
            if merged:
                break
    return [convex_hull_ccw(p) for p in pieces]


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
