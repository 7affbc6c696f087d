"""Body-frame shapes of actors and obstacles.

Every shape is a union of *pieces*; a piece is a convex polygon ("core", 1..16 vertices, counter-clockwise)
grown by a radius: a box is a 4-vertex core with radius 0, a circle a 1-vertex core with radius r. The
collision kernel checks pieces natively; larger convex polygons go to the python-fcl fallback.

Body frame: x forward along the heading, y to the left, origin at the trajectory's reference point (the
actor's centroid for predictions). Metres.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from polycheck._typing import ArrayLike, NDArrayFloat
from polycheck._validation import as_float_array, as_scalar, readonly

#: Convex polygons with more vertices than this are checked by the python-fcl fallback.
MAX_NATIVE_VERTICES = 16


def _positive(name: str, value: object) -> float:
    result = as_scalar(name, value)
    if not result > 0:
        raise ValueError(f"{name} = {result!r}: expected > 0 (metres)")
    return result


def convex_hull_ccw(points: NDArrayFloat) -> NDArrayFloat:
    """``(n, 2) -> (h, 2)`` convex hull, counter-clockwise, collinear points dropped (monotone chain)."""
    pts = np.unique(points, axis=0)
    if len(pts) <= 2:
        return pts
    pts = pts[np.lexsort((pts[:, 1], pts[:, 0]))]

    def cross(o: NDArrayFloat, a: NDArrayFloat, b: NDArrayFloat) -> float:
        return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))

    lower: list[NDArrayFloat] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list[NDArrayFloat] = []
    for p in pts[::-1]:
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


@dataclass(frozen=True)
class Box:
    """A rectangle centred on the reference point: ``length`` along body x, ``width`` along body y (m)."""

    length: float
    width: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "length", _positive("length", self.length))
        object.__setattr__(self, "width", _positive("width", self.width))

    def pieces(self) -> list[tuple[NDArrayFloat, float]]:
        """``[(core (4, 2), radius)]``: corners counter-clockwise from front-left."""
        a, b = self.length / 2, self.width / 2
        return [(np.array([[a, b], [-a, b], [-a, -b], [a, -b]]), 0.0)]


@dataclass(frozen=True)
class Circle:
    """A disc of ``radius`` metres centred on the reference point."""

    radius: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "radius", _positive("radius", self.radius))

    def pieces(self) -> list[tuple[NDArrayFloat, float]]:
        """``[(core (1, 2) at the origin, radius)]``."""
        return [(np.zeros((1, 2)), self.radius)]


@dataclass(frozen=True, eq=False)
class Polygon:
    """A convex polygon, body frame: ``points (n, 2)`` in metres (any order; stored counter-clockwise).

    Raises ``ValueError`` if the points are not the vertices of a convex polygon with positive area
    (pass a non-convex outline as :class:`Compound` of convex pieces).
    """

    points: NDArrayFloat = field()

    def __post_init__(self) -> None:
        pts = as_float_array("points", self.points, trailing=(2,), copy=True)
        if pts.ndim != 2 or len(pts) < 3:
            raise ValueError(f"points: expected shape (n, 2) with n >= 3, got {pts.shape}")
        hull = convex_hull_ccw(pts)
        if len(hull) < 3:
            raise ValueError("points: the polygon has zero area")
        if len(hull) != len(np.unique(pts, axis=0)):
            raise ValueError(
                f"points: expected a convex polygon; {len(np.unique(pts, axis=0)) - len(hull)} of the points "
                "are not hull vertices (pass convex pieces as Compound)"
            )
        object.__setattr__(self, "points", readonly(np.ascontiguousarray(hull)))

    def pieces(self) -> list[tuple[NDArrayFloat, float]]:
        """``[(core (n, 2) counter-clockwise, 0.0)]``."""
        return [(np.array(self.points), 0.0)]


@dataclass(frozen=True, eq=False)
class Compound:
    """A union of convex shapes (e.g. a non-convex outline split into convex pieces)."""

    parts: Sequence[Box | Circle | Polygon]

    def __post_init__(self) -> None:
        if len(self.parts) == 0:
            raise ValueError("parts: expected at least one shape")
        for i, part in enumerate(self.parts):
            if not isinstance(part, (Box, Circle, Polygon)):
                raise TypeError(f"parts[{i}]: expected Box, Circle or Polygon, got {type(part).__name__}")
        object.__setattr__(self, "parts", tuple(self.parts))

    def pieces(self) -> list[tuple[NDArrayFloat, float]]:
        """The pieces of every part."""
        return [piece for part in self.parts for piece in part.pieces()]


Shape = Box | Circle | Polygon | Compound


def as_shape(name: str, value: object) -> Shape:
    """Accept a shape object; raise ``TypeError`` naming ``name`` otherwise."""
    if isinstance(value, (Box, Circle, Polygon, Compound)):
        return value
    raise TypeError(f"{name}: expected Box, Circle, Polygon or Compound, got {type(value).__name__}")


def bounding_radius(shape: Shape) -> float:
    """Largest distance of any point of the shape from the reference point (m)."""
    return max(float(np.max(np.hypot(core[:, 0], core[:, 1]))) + radius for core, radius in shape.pieces())


def extent_of(shape: Shape) -> NDArrayFloat:
    """``(2,)`` [length, width] of the body-frame bounding box (m), e.g. for display and fitting."""
    pts = np.concatenate([core for core, _ in shape.pieces()])
    radius = max(r for _, r in shape.pieces())
    return np.array([np.ptp(pts[:, 0]) + 2 * radius, np.ptp(pts[:, 1]) + 2 * radius])


def is_rotation_invariant(shape: Shape) -> bool:
    """Whether turning the shape about its reference point leaves it unchanged (discs centred on it):
    its heading then never matters."""
    return all(len(core) == 1 and not np.any(core) for core, _ in shape.pieces())


def is_native(shape: Shape) -> bool:
    """Whether the numba kernel checks this shape itself (every piece has <= 16 vertices)."""
    return all(len(core) <= MAX_NATIVE_VERTICES for core, _ in shape.pieces())


def box_vertices(extent: ArrayLike, offset: float = 0.0) -> NDArrayFloat:
    """``(4, 2)`` body-frame corners of a ``[length, width]`` box whose centre is ``offset`` m ahead."""
    length, width = (float(v) for v in np.asarray(extent, dtype=np.float64))
    a, b = length / 2, width / 2
    return np.array([[offset + a, b], [offset - a, b], [offset - a, -b], [offset + a, -b]])
