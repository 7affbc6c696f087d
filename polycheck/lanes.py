"""Lane maps: lanelets (CommonRoad's lane model) with centre lines and Frenet coordinates.

A :class:`Lanelet` is a stretch of one lane between a left and a right bound (polylines, metres in the map
frame, both in the direction of travel); its centre line is the mean of the two bounds point by point.
Lanelets link to their predecessors and successors (the same lane before and after) and to their
adjacent lanelets on the left and right, with whether those run the same way.

:class:`LaneMap` is an immutable set of lanelets with the queries a planner and a predictor need:

- :meth:`LaneMap.nearest` / :meth:`LaneMap.project`: the lanelet a point is on, its arc length ``s`` along
  that lanelet's centre line and its lateral offset ``d`` (positive to the left of the direction of
  travel), optionally preferring lanelets aligned with a heading;
- :meth:`LaneMap.centerlines`: centre-line pieces within a radius of a point (lane context);
- :meth:`LaneMap.route`: a centre line followed along successors (a reference path), as a
  :class:`CentreLine` that maps Frenet coordinates to the map frame and back.

:func:`read_lanelets` reads the ``<lanelet>`` elements of a CommonRoad XML file (standard library only).
"""

from __future__ import annotations

import gzip
import math
import xml.etree.ElementTree as ET
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Final

import numpy as np

from polycheck._typing import ArrayLike, NDArrayFloat, NDArrayInt
from polycheck._validation import readonly
from polycheck.errors import DataError

#: Points of a centre line closer than this (m) are merged (CommonRoad bounds repeat points).
MIN_SEGMENT_M: Final = 1e-6


@dataclass(frozen=True, eq=False)
class Lanelet:
    """One lanelet. Arrays are read-only, metres in the map frame, in the direction of travel.

    Attributes:
        id: the lanelet id.
        left, right: ``(n, 2)`` bounds.
        centre: ``(n, 2)`` centre line (mean of the bounds; repeated points merged).
        predecessors, successors: lanelet ids.
        adjacent_left, adjacent_right: the adjacent lanelet's id, or None.
        left_same_direction, right_same_direction: whether that neighbour runs the same way (None if
            there is none).
        types: the ``laneletType`` values given in the file (e.g. ``("urban",)``).
    """

    id: int
    left: NDArrayFloat
    right: NDArrayFloat
    centre: NDArrayFloat
    predecessors: tuple[int, ...] = ()
    successors: tuple[int, ...] = ()
    adjacent_left: int | None = None
    left_same_direction: bool | None = None
    adjacent_right: int | None = None
    right_same_direction: bool | None = None
    types: tuple[str, ...] = ()

    @property
    def length(self) -> float:
        """Centre-line length (m)."""
        seg = np.diff(self.centre, axis=0)
        return float(np.hypot(seg[:, 0], seg[:, 1]).sum())

    @property
    def width(self) -> NDArrayFloat:
        """``(n,)`` distance between the bounds at the bound points (m)."""
        diff = self.left - self.right
        return np.asarray(np.hypot(diff[:, 0], diff[:, 1]))

    def __repr__(self) -> str:
        return f"Lanelet(id={self.id}, points={len(self.centre)}, length={self.length:.1f} m)"


@dataclass(frozen=True)
class LanePoint:
    """A point in Frenet coordinates of one lanelet's centre line.

    Attributes:
        lanelet: lanelet id.
        s: arc length (m) of the foot point from the centre line's start (clamped to the line).
        d: signed lateral offset (m), positive to the left of the direction of travel.
        heading: centre-line direction at the foot point (rad, CCW from +x).
        distance: Euclidean distance (m) from the point to the centre line.
        inside: whether the point lies between the lanelet's bounds.
    """

    lanelet: int
    s: float
    d: float
    heading: float
    distance: float
    inside: bool


def _clean(points: NDArrayFloat) -> NDArrayFloat:
    """Drop points closer than MIN_SEGMENT_M to the previous one (keeps the first)."""
    if points.ndim != 2 or points.shape[0] < 2:
        return np.ascontiguousarray(points)
    step = np.hypot(*np.diff(points, axis=0).T)
    keep = np.concatenate([[True], step > MIN_SEGMENT_M])
    return np.ascontiguousarray(points[keep])


def _resample(points: NDArrayFloat, n: int) -> NDArrayFloat:
    """``n`` points evenly spaced in arc-length fraction along a polyline."""
    seg = np.hypot(*np.diff(points, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] <= 0.0:
        return np.repeat(points[:1], n, axis=0)
    q = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(q, s, points[:, 0]), np.interp(q, s, points[:, 1])], axis=-1)


def make_lanelet(
    lanelet_id: int,
    left: ArrayLike,
    right: ArrayLike,
    *,
    predecessors: Sequence[int] = (),
    successors: Sequence[int] = (),
    adjacent_left: int | None = None,
    left_same_direction: bool | None = None,
    adjacent_right: int | None = None,
    right_same_direction: bool | None = None,
    types: Sequence[str] = (),
) -> Lanelet:
    """Build a :class:`Lanelet` from its bounds (``(n, 2)`` and ``(m, 2)`` metres, n, m >= 2).

    Bounds with different point counts are resampled to the larger count by arc-length fraction (as
    CommonRoad pairs them) before the centre line is taken.

    Raises:
        ValueError: bounds of the wrong shape, fewer than 2 points, or not finite.
    """
    bounds = []
    for name, value in (("left", left), ("right", right)):
        arr = np.array(value, dtype=np.float64)
        if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] < 2:
            raise ValueError(
                f"lanelet {lanelet_id}: {name}: expected shape (n, 2) with n >= 2, got {arr.shape}"
            )
        if not np.isfinite(arr).all():
            raise ValueError(f"lanelet {lanelet_id}: {name}: expected finite coordinates")
        bounds.append(arr)
    lb, rb = bounds
    if lb.shape[0] != rb.shape[0]:
        n = max(lb.shape[0], rb.shape[0])
        lb, rb = _resample(lb, n), _resample(rb, n)
    centre = _clean(0.5 * (lb + rb))
    if centre.shape[0] < 2:
        raise ValueError(f"lanelet {lanelet_id}: its centre line has no length")
    return Lanelet(
        int(lanelet_id),
        readonly(lb),
        readonly(rb),
        readonly(centre),
        tuple(int(i) for i in predecessors),
        tuple(int(i) for i in successors),
        adjacent_left,
        left_same_direction,
        adjacent_right,
        right_same_direction,
        tuple(types),
    )


class CentreLine:
    """A reference path with arc length, continuous heading and curvature, and Frenet maps.

    A polyline's kinks would make a path that follows it turn in jumps (infinite curvature at each
    vertex; CommonRoad's lanelet joints make such kinks, some over centimetres). So the path is the
    polyline resampled every ``resolution`` m and smoothed by a moving average over ``window`` m (the
    ends extended straight), and its heading and curvature are those of the smoothed points: positions,
    headings and curvatures agree with each other. The smoothing moves the path off a kink by
    millimetres to centimetres; straight stretches are unchanged.

    Args:
        points: ``(n, 2)`` metres, n >= 2, consecutive points distinct.
        resolution: arc-length step (m) of the smoothed path.
        window: length (m) of the moving average.
    """

    def __init__(self, points: ArrayLike, resolution: float = 0.5, window: float = 6.0) -> None:
        pts = _clean(np.array(points, dtype=np.float64))
        if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] < 2:
            raise ValueError(f"points: expected shape (n, 2) with n >= 2 distinct points, got {pts.shape}")
        seg = np.diff(pts, axis=0)
        s_vertex = np.concatenate([[0.0], np.cumsum(np.hypot(seg[:, 0], seg[:, 1]))])
        total = float(s_vertex[-1])
        n = max(2, math.ceil(total / resolution) + 1)
        step_in = total / (n - 1)  # uniform spacing that ends exactly at both ends
        half = max(1, round(0.5 * window / step_in))
        fine = np.concatenate(
            [
                -step_in * np.arange(half, 0, -1),
                np.linspace(0.0, total, n),
                total + step_in * np.arange(1, half + 1),
            ]
        )
        x = np.interp(fine, s_vertex, pts[:, 0])
        y = np.interp(fine, s_vertex, pts[:, 1])
        for end, sign in ((0, -1.0), (-1, 1.0)):  # straight extensions beyond the ends
            beyond = fine < 0.0 if sign < 0 else fine > s_vertex[-1]
            h = math.atan2(seg[end, 1], seg[end, 0])
            extra = fine[beyond] - s_vertex[end]
            x[beyond] = pts[end, 0] + extra * math.cos(h)
            y[beyond] = pts[end, 1] + extra * math.sin(h)
        kernel = np.ones(2 * half + 1) / (2 * half + 1)
        xs = np.convolve(x, kernel, mode="valid")
        ys = np.convolve(y, kernel, mode="valid")
        smooth = _clean(np.stack([xs, ys], axis=-1))
        step = np.diff(smooth, axis=0)
        length = np.hypot(step[:, 0], step[:, 1])
        s_smooth = np.concatenate([[0.0], np.cumsum(length)])
        seg_heading = np.unwrap(np.arctan2(step[:, 1], step[:, 0]))
        heading = np.empty(smooth.shape[0])
        heading[0], heading[-1] = seg_heading[0], seg_heading[-1]
        heading[1:-1] = 0.5 * (seg_heading[:-1] + seg_heading[1:])
        self.points = readonly(smooth)
        self.s = readonly(s_smooth)
        self.heading_at_points = readonly(heading)
        self.vertices = readonly(pts)

    @property
    def length(self) -> float:
        """Total length (m)."""
        return float(self.s[-1])

    def frame(self, s: ArrayLike) -> tuple[NDArrayFloat, NDArrayFloat, NDArrayFloat]:
        """``(x, y, heading)`` at arc lengths ``s`` (m; extrapolated linearly beyond the ends)."""
        q = np.asarray(s, dtype=np.float64)
        heading = np.interp(q, self.s, self.heading_at_points)
        x = np.interp(q, self.s, self.points[:, 0])
        y = np.interp(q, self.s, self.points[:, 1])
        for end, sign in ((0, -1.0), (-1, 1.0)):  # straight extrapolation along the end segments
            beyond = q < self.s[0] if sign < 0 else q > self.s[-1]
            if np.any(beyond):
                h = self.heading_at_points[end]
                extra = q - self.s[end]
                x = np.where(beyond, self.points[end, 0] + extra * math.cos(h), x)
                y = np.where(beyond, self.points[end, 1] + extra * math.sin(h), y)
        return x, y, heading

    def curvature(self, s: ArrayLike) -> NDArrayFloat:
        """Curvature (1/m, positive turning left) at arc lengths ``s``: the heading's rate along the path."""
        q = np.asarray(s, dtype=np.float64)
        rate = np.diff(self.heading_at_points) / np.maximum(np.diff(self.s), 1e-12)
        mid = 0.5 * (self.s[1:] + self.s[:-1])
        return np.asarray(np.interp(q, mid, rate, left=0.0, right=0.0)) if mid.size else np.zeros_like(q)

    def to_world(self, s: ArrayLike, d: ArrayLike) -> tuple[NDArrayFloat, NDArrayFloat, NDArrayFloat]:
        """Map Frenet ``(s, d)`` (m; d positive to the left) to ``(x, y, path heading)`` in the map frame."""
        x, y, h = self.frame(s)
        off = np.asarray(d, dtype=np.float64)
        return x - off * np.sin(h), y + off * np.cos(h), h

    def project(self, xy: ArrayLike) -> tuple[NDArrayFloat, NDArrayFloat, NDArrayFloat]:
        """Frenet coordinates of points ``(n, 2)``: ``(s, d, distance)`` to the nearest point of the line."""
        return _project_polyline(np.atleast_2d(np.asarray(xy, dtype=np.float64)), self.points, self.s)


def _project_polyline(
    q: NDArrayFloat, pts: NDArrayFloat, s: NDArrayFloat
) -> tuple[NDArrayFloat, NDArrayFloat, NDArrayFloat]:
    """``(s, d, distance)`` of points ``q (n, 2)`` on the polyline ``pts (k, 2)`` with arc lengths ``s``."""
    a = pts[:-1]
    seg = pts[1:] - a
    length2 = np.maximum((seg * seg).sum(axis=1), 1e-300)
    w = q[:, None, :] - a[None, :, :]  # (n, k-1, 2)
    f = np.clip((w * seg[None]).sum(axis=-1) / length2[None], 0.0, 1.0)
    foot = a[None] + f[..., None] * seg[None]
    diff = q[:, None, :] - foot
    dist2 = (diff * diff).sum(axis=-1)
    i = np.argmin(dist2, axis=1)
    rows = np.arange(q.shape[0])
    seg_i = seg[i]
    cross = seg_i[:, 0] * diff[rows, i, 1] - seg_i[:, 1] * diff[rows, i, 0]
    dist = np.sqrt(dist2[rows, i])
    arc = s[i] + f[rows, i] * np.sqrt(length2[i])
    return arc, np.where(cross >= 0.0, dist, -dist), dist


class LaneMap:
    """An immutable set of lanelets (see the module docstring).

    Args:
        lanelets: the lanelets; ids must be unique. References to lanelets not in the set (CommonRoad
            files that were cut out of a larger map) are kept as ids and skipped by :meth:`route`.

    Raises:
        ValueError: duplicate ids.
    """

    def __init__(self, lanelets: Sequence[Lanelet]) -> None:
        self._lanelets = tuple(lanelets)
        self._by_id = {ll.id: ll for ll in self._lanelets}
        self._routes: dict[tuple[int, int, int, float], tuple[CentreLine, float]] = {}
        if len(self._by_id) != len(self._lanelets):
            seen: set[int] = set()
            dup = next(ll.id for ll in self._lanelets if ll.id in seen or seen.add(ll.id))  # type: ignore[func-returns-value]
            raise ValueError(f"lanelets: id {dup} appears more than once")
        # every centre-line segment of the map, for vectorised projection
        starts, ends, owner, s0 = [], [], [], []
        for k, ll in enumerate(self._lanelets):
            c = ll.centre
            seg_len = np.hypot(*np.diff(c, axis=0).T)
            starts.append(c[:-1])
            ends.append(c[1:])
            owner.append(np.full(c.shape[0] - 1, k))
            s0.append(np.concatenate([[0.0], np.cumsum(seg_len)[:-1]]))
        self._a = np.concatenate(starts) if starts else np.zeros((0, 2))
        self._b = np.concatenate(ends) if ends else np.zeros((0, 2))
        self._owner: NDArrayInt = np.concatenate(owner) if owner else np.zeros(0, dtype=np.int64)
        self._s0 = np.concatenate(s0) if s0 else np.zeros(0)

    @classmethod
    def from_commonroad(cls, path: str | Path) -> LaneMap:
        """The lanelet network of a CommonRoad XML file (see :func:`read_lanelets`)."""
        return cls(read_lanelets(path))

    # -- container -----------------------------------------------------------------------------------------
    @property
    def lanelets(self) -> tuple[Lanelet, ...]:
        """The lanelets, in file order."""
        return self._lanelets

    @property
    def ids(self) -> tuple[int, ...]:
        """Lanelet ids, in file order."""
        return tuple(ll.id for ll in self._lanelets)

    def __len__(self) -> int:
        return len(self._lanelets)

    def __iter__(self) -> Iterator[Lanelet]:
        return iter(self._lanelets)

    def __contains__(self, lanelet_id: object) -> bool:
        return lanelet_id in self._by_id

    def __getitem__(self, lanelet_id: int) -> Lanelet:
        try:
            return self._by_id[int(lanelet_id)]
        except KeyError:
            raise KeyError(f"no lanelet {lanelet_id} in this map") from None

    def __repr__(self) -> str:
        return f"LaneMap(lanelets={len(self)})"

    def bounds(self) -> tuple[float, float, float, float]:
        """``(xmin, xmax, ymin, ymax)`` of every bound point (m)."""
        pts = np.concatenate([np.concatenate([ll.left, ll.right]) for ll in self._lanelets])
        return float(pts[:, 0].min()), float(pts[:, 0].max()), float(pts[:, 1].min()), float(pts[:, 1].max())

    # -- queries -------------------------------------------------------------------------------------------
    def project(self, xy: ArrayLike, yaw: ArrayLike | None = None) -> list[LanePoint | None]:
        """:meth:`nearest` for many points: ``xy (n, 2)`` metres, optional ``yaw (n,)`` radians."""
        q = np.atleast_2d(np.asarray(xy, dtype=np.float64))
        if q.ndim != 2 or q.shape[1] != 2:
            raise ValueError(f"xy: expected shape (n, 2), got {q.shape}")
        if not np.isfinite(q).all():
            raise ValueError("xy: expected finite coordinates")
        headings = None
        if yaw is not None:
            headings = np.broadcast_to(np.asarray(yaw, dtype=np.float64), (q.shape[0],))
        if not self._lanelets:
            return [None] * q.shape[0]
        seg = self._b - self._a
        length2 = np.maximum((seg * seg).sum(axis=1), 1e-300)
        out: list[LanePoint | None] = []
        for i in range(q.shape[0]):
            w = q[i] - self._a
            f = np.clip((w * seg).sum(axis=1) / length2, 0.0, 1.0)
            diff = w - f[:, None] * seg
            dist = np.hypot(diff[:, 0], diff[:, 1])
            cross = seg[:, 0] * diff[:, 1] - seg[:, 1] * diff[:, 0]
            # per lanelet: its nearest segment
            best_seg = np.full(len(self._lanelets), -1)
            order = np.lexsort((dist, self._owner))
            first = np.ones(order.shape[0], dtype=bool)
            first[1:] = self._owner[order][1:] != self._owner[order][:-1]
            best_seg[self._owner[order][first]] = order[first]
            choice = self._choose(q[i], best_seg, dist, cross, seg, None if headings is None else headings[i])
            k = int(self._owner[choice])
            ll = self._lanelets[k]
            heading = float(math.atan2(seg[choice, 1], seg[choice, 0]))
            s = float(self._s0[choice] + f[choice] * math.sqrt(length2[choice]))
            d = float(dist[choice] if cross[choice] >= 0 else -dist[choice])
            out.append(LanePoint(ll.id, s, d, heading, float(dist[choice]), self._inside(ll, q[i])))
        return out

    def _choose(
        self,
        point: NDArrayFloat,
        best_seg: NDArrayInt,
        dist: NDArrayFloat,
        cross: NDArrayFloat,
        seg: NDArrayFloat,
        yaw: float | None,
    ) -> int:
        """The segment of the lanelet the point belongs to: among lanelets whose bounds contain it, the
        best aligned with ``yaw`` (or the nearest centre line); else the nearest centre line overall."""
        candidates = [int(j) for j in best_seg if j >= 0]
        # only lanelets whose centre line passes within a lane width or so can contain the point
        near = [j for j in candidates if dist[j] <= 10.0]
        inside = [j for j in near if self._inside(self._lanelets[int(self._owner[j])], point)]
        pool = inside or candidates
        if yaw is not None and len(pool) > 1:

            def misalignment(j: int) -> float:
                h = math.atan2(seg[j, 1], seg[j, 0])
                return abs(math.remainder(h - yaw, 2 * math.pi))

            return min(pool, key=lambda j: (round(misalignment(j), 3), dist[j]))
        return min(pool, key=lambda j: dist[j])

    @staticmethod
    def _inside(ll: Lanelet, point: NDArrayFloat) -> bool:
        """Whether ``point`` lies in the lanelet's polygon (left bound, then the right bound reversed):
        an odd number of its edges cross the ray from the point towards +x."""
        poly = np.concatenate([ll.left, ll.right[::-1]])
        x, y = float(point[0]), float(point[1])
        x1, y1 = poly[:, 0], poly[:, 1]
        x2, y2 = np.roll(x1, -1), np.roll(y1, -1)
        straddle = (y1 > y) != (y2 > y)
        with np.errstate(divide="ignore", invalid="ignore"):
            xc = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
        return bool(np.count_nonzero(straddle & (xc > x)) % 2)

    def nearest(self, x: float, y: float, yaw: float | None = None) -> LanePoint | None:
        """The lanelet ``(x, y)`` (m) is on and its Frenet coordinates there; None for an empty map.

        Among lanelets whose bounds contain the point, the one whose direction is closest to ``yaw``
        (radians; where lanelets overlap, e.g. in an intersection), else the one with the nearest centre
        line; a point outside every lanelet goes to the nearest centre line (``inside`` False).
        """
        return self.project([[x, y]], None if yaw is None else [yaw])[0]

    def centerlines(self, x: float, y: float, radius: float) -> list[tuple[int, NDArrayFloat]]:
        """Centre-line pieces within ``radius`` m of ``(x, y)``: ``[(lanelet id, (k, 2) points)]``.

        Each lanelet's centre line is clipped to the disc (segments crossing the circle are cut at it);
        a lanelet whose centre line enters the disc several times gives one piece per entry.
        """
        if not radius > 0:
            raise ValueError(f"radius = {radius!r}: expected > 0 metres")
        centre = np.array([x, y], dtype=np.float64)
        out: list[tuple[int, NDArrayFloat]] = []
        for ll in self._lanelets:
            out.extend((ll.id, piece) for piece in _clip_polyline(ll.centre, centre, float(radius)))
        return out

    def route(
        self, lanelet_id: int, length: float, backward: float = 0.0, window: float = 6.0
    ) -> tuple[CentreLine, float]:
        """A reference path through ``lanelet_id``: its centre line extended along successors until
        ``length`` m after its start (and along predecessors by ``backward`` m), taking the first
        successor (predecessor) in the map at each fork, smoothed over ``window`` m (:class:`CentreLine`).
        Returns the path and the arc length (m) on it of the lanelet's own start.
        """
        key = (int(lanelet_id), math.ceil(length / 50.0), math.ceil(backward / 10.0), round(window, 1))
        cached = self._routes.get(key)
        if cached is not None:
            return cached
        # cached per map: a planner asks for the same lane every cycle (lengths rounded up to 50 m)
        length = 50.0 * key[1]
        backward = 10.0 * key[2]
        ll = self[lanelet_id]
        pieces = [ll.centre]
        total = ll.length
        current = ll
        visited = {ll.id}
        while total < length:
            nxt = next((i for i in current.successors if i in self._by_id and i not in visited), None)
            if nxt is None:
                break
            current = self._by_id[nxt]
            visited.add(nxt)
            pieces.append(current.centre)
            total += current.length
        start_offset = 0.0
        current = ll
        while start_offset < backward:
            prev = next((i for i in current.predecessors if i in self._by_id and i not in visited), None)
            if prev is None:
                break
            current = self._by_id[prev]
            visited.add(prev)
            pieces.insert(0, current.centre)
            start_offset += current.length
        result = (CentreLine(np.concatenate(pieces), window=window), start_offset)
        if len(self._routes) > 256:
            self._routes.clear()
        self._routes[key] = result
        return result


def _clip_polyline(points: NDArrayFloat, centre: NDArrayFloat, radius: float) -> list[NDArrayFloat]:
    """Parts of a polyline inside a disc, each as ``(k, 2)`` points (entry and exit points included)."""
    pieces: list[NDArrayFloat] = []
    current: list[NDArrayFloat] = []
    r2 = radius * radius
    for i in range(points.shape[0] - 1):
        p, q = points[i], points[i + 1]
        d = q - p
        f = p - centre
        a = float(d @ d)
        b = 2.0 * float(f @ d)
        c = float(f @ f) - r2
        if a <= 0.0:
            continue
        disc = b * b - 4 * a * c
        if disc <= 0.0:  # the segment's line misses the disc (or touches it)
            if current:
                pieces.append(np.array(current))
                current = []
            continue
        root = math.sqrt(disc)
        t0, t1 = (-b - root) / (2 * a), (-b + root) / (2 * a)
        lo, hi = max(t0, 0.0), min(t1, 1.0)
        if lo > hi:
            if current:
                pieces.append(np.array(current))
                current = []
            continue
        enter, leave = p + lo * d, p + hi * d
        if not current:
            current.append(enter)
        elif lo > 0.0:  # left and re-entered within one segment cannot happen; a gap means a new piece
            pieces.append(np.array(current))
            current = [enter]
        current.append(leave)
        if hi < 1.0:
            pieces.append(np.array(current))
            current = []
    if current:
        pieces.append(np.array(current))
    return [np.asarray(_clean(piece)) for piece in pieces if len(piece) >= 2]


# -- CommonRoad -----------------------------------------------------------------------------------------
def _open(path: Path) -> gzip.GzipFile | object:
    return gzip.GzipFile(path, "rb") if path.name.lower().endswith(".gz") else open(path, "rb")


def _float(name: str, where: str, elem: ET.Element, tag: str) -> float:
    child = elem.find(tag)
    if child is None or child.text is None:
        raise DataError(name, where, f"missing <{tag}>")
    try:
        value = float(child.text)
    except ValueError:
        raise DataError(name, f"{where}/{tag}", f"{child.text.strip()!r} is not a number") from None
    if not math.isfinite(value):
        raise DataError(name, f"{where}/{tag}", f"{child.text.strip()!r} is not finite")
    return value


def _bound(name: str, where: str, lanelet: ET.Element, tag: str) -> NDArrayFloat:
    elem = lanelet.find(tag)
    if elem is None:
        raise DataError(name, where, f"missing <{tag}>")
    pts = [
        (_float(name, f"{where}/{tag}/point[{i}]", p, "x"), _float(name, f"{where}/{tag}/point[{i}]", p, "y"))
        for i, p in enumerate(elem.findall("point"), start=1)
    ]
    if len(pts) < 2:
        raise DataError(name, f"{where}/{tag}", f"expected at least 2 points, got {len(pts)}")
    return np.array(pts, dtype=np.float64)


def _ref(name: str, where: str, elem: ET.Element) -> int:
    text = elem.get("ref")
    try:
        return int(str(text))
    except ValueError:
        raise DataError(name, where, f"ref={text!r}: expected an integer lanelet id") from None


def _adjacent(name: str, where: str, lanelet: ET.Element, tag: str) -> tuple[int | None, bool | None]:
    elem = lanelet.find(tag)
    if elem is None:
        return None, None
    direction = elem.get("drivingDir")
    if direction not in ("same", "opposite"):
        raise DataError(name, f"{where}/{tag}", f"drivingDir={direction!r}: expected 'same' or 'opposite'")
    return _ref(name, f"{where}/{tag}", elem), direction == "same"


def read_lanelets(path: str | Path) -> list[Lanelet]:
    """The ``<lanelet>`` elements of a CommonRoad XML file (``.xml`` or ``.xml.gz``), in file order.

    Per lanelet: ``id``, ``leftBound`` / ``rightBound`` points, ``predecessor`` / ``successor`` refs,
    ``adjacentLeft`` / ``adjacentRight`` with ``drivingDir``, and ``laneletType`` values where given.

    Raises:
        DataError: the file, the element (``lanelet[id=...]/leftBound/point[3]``) and the reason (missing
            bound, fewer than 2 points, a coordinate that is not a finite number, a bad ref or drivingDir,
            malformed XML).
        FileNotFoundError: no such file.
    """
    source = Path(path)
    name = str(source)
    out: list[Lanelet] = []
    try:
        with _open(source) as handle:  # type: ignore[attr-defined]
            for _, elem in ET.iterparse(handle, events=("end",)):
                if elem.tag != "lanelet":
                    continue
                if elem.get("id") is None and elem.get("ref") is not None:
                    continue  # a reference (a planning problem's goal <lanelet ref=.../>), not a lanelet
                raw_id = elem.get("id")
                where = f"lanelet[id={raw_id}]"
                try:
                    lanelet_id = int(str(raw_id))
                except ValueError:
                    raise DataError(name, where, f"id={raw_id!r}: expected an integer") from None
                left = _bound(name, where, elem, "leftBound")
                right = _bound(name, where, elem, "rightBound")
                left_id, left_same = _adjacent(name, where, elem, "adjacentLeft")
                right_id, right_same = _adjacent(name, where, elem, "adjacentRight")
                try:
                    out.append(
                        make_lanelet(
                            lanelet_id,
                            left,
                            right,
                            predecessors=[
                                _ref(name, f"{where}/predecessor", p) for p in elem.findall("predecessor")
                            ],
                            successors=[
                                _ref(name, f"{where}/successor", p) for p in elem.findall("successor")
                            ],
                            adjacent_left=left_id,
                            left_same_direction=left_same,
                            adjacent_right=right_id,
                            right_same_direction=right_same,
                            types=[t.text.strip() for t in elem.findall("laneletType") if t.text],
                        )
                    )
                except ValueError as exc:
                    raise DataError(name, where, str(exc)) from None
                elem.clear()
    except ET.ParseError as exc:
        raise DataError(name, "commonRoad", f"malformed or truncated XML: {exc}") from None
    except (EOFError, gzip.BadGzipFile) as exc:
        raise DataError(name, "commonRoad", f"cannot read the file (truncated or corrupt?): {exc}") from None
    return out
