"""The python-fcl engine: the numba kernels' fallback (shapes they do not take natively) and their reference.

:func:`check_fcl` (``check(..., backend="fcl")``) checks every (plan, actor mode) pair with python-fcl:

- **discrete** (``times`` given): the shapes at exactly those instants, one ``fcl.distance`` per pair and
  instant whose bounding discs meet (contact iff the distance is <= ``2 margin``; fcl's -1 for an overlap
  counts as contact, touching counts);
- **continuous** (``times=None``), by conservative advancement: at ``t`` the shapes are ``d`` apart (fcl
  distance minus ``2 margin``); no two points of them move relative to each other faster than ``V`` over
  ``[t, t + h]`` (see below), so the distance cannot reach 0 before ``t + d / V`` and the search advances
  there. ``fcl.continuousCollide`` is never used (FACTS.md: unreliable with rotation).

**Speed bound.** Over a dyadic interval ``[i w, (i + 1) w]`` of the horizon, a polynomial trajectory's
reference-point velocity lies in the convex hull of the Bernstein control points of its velocity
polynomials, a waypoint trajectory's in the hull of its segment velocities; its heading rate is bounded by
``max |N| / min Q`` over the Bernstein points of ``N = c s' - s c'`` and ``Q = s^2 + c^2``, on pieces of the
interval split until ``min Q >= max Q / 4`` (so the bound is finite wherever the heading is defined, within
4x of the true rate; unbounded only where Q nearly vanishes; waypoints: the segments' yaw rates). A body
point ``q`` moves at most ``|omega| |q|`` faster than the reference point, so two shapes' points approach
at most at ``V = max_{i,j} |v_e,i - v_s,j| + |omega_e| rho_e + |omega_s| rho_s (+ the confidence growth
rate)``, the maximum over the two velocity hulls' vertices (the norm is convex); a disc's core radius is 0,
so its heading rate never enters (whatever it is). The bounding discs (radius ``rho`` around the reference
points) approach at most at ``V_t = max |v_e,i - v_s,j|`` (+ growth) whatever the headings; the step is the
larger of ``d / V`` and ``d_disc / V_t``.

**Guarantee** (``tol`` s), the same as the numba kernels' for the inputs :func:`polycheck.check` accepts
(headings above its floor): everything before the reported ``first_time`` is certified free; a contact
within ``tol`` after an instant ends the search there (a probe at ``t + tol`` once the steps fall below
``tol / 8``), so for a true first contact ``t*``: ``first_time ∈ [t* - tol, t*]``. Where the steps fall below
``tol · 2^-14`` without contact (a graze), the instant is reported as a near miss: its true distance is below
``V · tol · 2^-14`` (4 µm at 60 m/s with the default ``tol``). fcl's GJK distances are not exact (seen up to
28 % too large between prisms of convex polygons), so the steps use half the distance (and at least
:data:`GJK_MARGIN`, 0.2 mm, less) and a pair closer than that margin without a contact within ``tol`` is
reported as a graze: the fcl backend's grazes are below 0.2 mm, the numba kernels' below ``V · tol · 2^-20``;
its first contacts are late only where fcl's distance errs by more than half. Only where the heading rate
is unbounded and the discs touch (a disc's heading never matters; other shapes' headings are kept above
the floor) is an instant reported with the circumscribed-disc semantics.

**Clearance** (continuous): branch and bound over dyadic intervals — an interval's lower bound is
``d(mid) - V w / 2`` (or the disc bound), pruned once it cannot beat the best exact value by 1 cm; so the
result is within 1 cm of the minimum, computed below ``clearance_cap`` only (+inf beyond), 0 on contact.

**Geometry.** Every shape is a prism of height :data:`PRISM_HEIGHT` m centred on z = 0 (the ego's is
:data:`EGO_HEIGHT`): the ego and box
pieces ``fcl.Box``, convex polygons (actor pieces, static pieces, confidence octagons) ``fcl.Convex``
prisms (never BVH meshes, which miss containment), circles ``fcl.Sphere`` at z = 0 — the sphere meets a
z-extruded prism exactly where its equator disc meets the prism's section, and fcl's sphere–box distance is
exact, while ``fcl.Cylinder`` distances carry GJK errors of ~1.5e-4 m here. Distances are read *in the
plane* from fcl's nearest points: on parallel prism faces fcl's GJK sometimes returns nearest points on
opposite caps (3-D distance ``sqrt(d^2 + h^2)``, seen with Box–Convex and many-vertex Convex pairs); their
horizontal separation is the planar distance (measured: < 4e-15 m from shapely).
"""

from __future__ import annotations

import bisect
import math
import time as _time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Final

import numpy as np

from polycheck._typing import ArrayLike, NDArrayBool, NDArrayFloat, NDArrayInt
from polycheck.checking.numba_run import check_native
from polycheck.checking.request import require_scales, validate
from polycheck.checking.result import CheckResult
from polycheck.deadline import Deadline
from polycheck.plans import EgoPlans
from polycheck.predictions import WAYPOINTS, Predictions
from polycheck.shapes import (
    MAX_NATIVE_VERTICES,
    Box,
    Circle,
    Compound,
    Polygon,
    Shape,
    bounding_radius,
    convex_hull_ccw,
    is_native,
)
from polycheck.static import StaticObstacles
from polycheck.trajectory import HEADING_NORM_MIN

#: z extent (m) of the prisms the planar shapes are extruded into (any value works: distances are planar).
PRISM_HEIGHT: Final = 2.0
#: The ego's prism is far taller than every other: each vertical line through both shapes then meets the
#: ego across the other's whole height, and GJK's nearest points come out at a common z (with equal heights
#: it returned points on opposite caps for 1 Box–Convex pair in 400: planar error 4e-4 m).
EGO_HEIGHT: Final = 100.0 * PRISM_HEIGHT
#: A continuous search step below ``tol * NEAR_MISS_FRACTION`` without contact reports a near miss.
NEAR_MISS_FRACTION: Final = 2.0**-14
#: Safety cap on conservative-advancement steps per pair (reaching it reports a near miss).
MAX_STEPS: Final = 200_000
#: Initial width (s) of the intervals the speed bounds are taken over.
INITIAL_WIDTH: Final = 0.5
#: Clearance accuracy (m) of the continuous branch and bound.
CLEARANCE_ACCURACY: Final = 0.01
#: fcl's GJK distances between prisms (Convex pieces, confidence-grown shapes) were seen above the exact
#: planar distance, by up to 28 % of it (8 mm at 2.8 cm): the continuous search steps on the distance minus
#: the larger of GJK_MARGIN and GJK_RELATIVE times it, and reports a pair that comes within GJK_MARGIN as a
#: contact (a graze below this margin, where the numba kernel's is V tol 2^-20).
GJK_MARGIN: Final = 2e-4
GJK_RELATIVE: Final = 0.5
#: The heading-rate bound of a piece is accepted where min Q >= RATE_RATIO max Q (as the numba kernels).
RATE_RATIO: Final = 0.25
#: Most pieces / levels of that refinement before the rate counts as unbounded.
RATE_PIECES: Final = 512
RATE_DEPTH: Final = 40

_BINOM_CACHE: dict[int, tuple[NDArrayFloat, NDArrayFloat]] = {}


# -- polynomial bounds ----------------------------------------------------------------------------------
def _binomials(n: int) -> tuple[NDArrayFloat, NDArrayFloat]:
    """``(C (n, n), E (n, n))``: binomials ``C[k, j]`` and the power-to-Bernstein matrix ``E[i, j]``."""
    if n not in _BINOM_CACHE:
        c = np.zeros((n, n))
        for k in range(n):
            for j in range(k + 1):
                c[k, j] = math.comb(k, j)
        d = n - 1
        e = np.zeros((n, n))
        for i in range(n):
            for j in range(i + 1):
                e[i, j] = math.comb(i, j) / math.comb(d, j)
        _BINOM_CACHE[n] = (c, e)
    return _BINOM_CACHE[n]


def bernstein_points(coef: NDArrayFloat, tau0: float, tau1: float) -> NDArrayFloat:
    """Bernstein control points on ``[tau0, tau1]`` of power-basis polynomials ``coef (..., n)``.

    On that interval each polynomial lies in the convex hull of its control points.
    """
    n = coef.shape[-1]
    c, e = _binomials(n)
    k = np.arange(n)
    powers = np.where(k[:, None] >= k[None, :], float(tau0) ** np.maximum(k[:, None] - k[None, :], 0), 0.0)
    shifted = (coef @ (c * powers)) * (tau1 - tau0) ** np.arange(n)
    result: NDArrayFloat = shifted @ e.T
    return result


# -- trajectories ---------------------------------------------------------------------------------------
class _Motion:
    """One trajectory on the prediction clock: poses and certified motion bounds over dyadic intervals.

    Args:
        coef: ``(4, D)`` [x, y, s, c] power coefficients over ``tau = (t - t0) / T`` (polynomial), or None.
        T, t0: seconds.
        times, poses: ``(K,)`` s and ``(K, 3)`` [x, y, yaw unwrapped] (waypoints), or None.
        horizon: the dyadic grid spans ``[0, horizon]`` s.
    """

    def __init__(
        self,
        coef: NDArrayFloat | None,
        T: float,
        t0: float,
        times: NDArrayFloat | None,
        poses: NDArrayFloat | None,
        horizon: float,
    ) -> None:
        self.horizon = horizon
        self.cache: dict[tuple[int, int], tuple[NDArrayFloat, float]] = {}
        self.poly = coef is not None
        if coef is not None:
            self.coef = np.ascontiguousarray(coef, dtype=np.float64)
            self.T = T
            self.t0 = t0
            size = self.coef.shape[1]
            self.rev = self.coef[:, ::-1].copy()
            self.rows = [[float(v) for v in row] for row in self.rev]
            if size > 1:
                k = np.arange(1, size)
                self.vel = self.coef[:2, 1:] * k / T  # d/dt of x, y as polynomials in tau
                ds = self.coef[2, 1:] * k / T
                dc = self.coef[3, 1:] * k / T
                self.num = np.convolve(self.coef[3], ds) - np.convolve(self.coef[2], dc)
                self.den = np.convolve(self.coef[2], self.coef[2]) + np.convolve(self.coef[3], self.coef[3])
            else:
                self.vel = np.zeros((2, 1))
                self.num = np.zeros(1)
                self.den = np.array([self.coef[2, 0] ** 2 + self.coef[3, 0] ** 2])
        else:
            assert times is not None and poses is not None
            self.times = np.asarray(times, dtype=np.float64)
            self.poses = np.asarray(poses, dtype=np.float64)
            self.times_list = [float(v) for v in self.times]
            self.poses_list = [tuple(float(v) for v in row) for row in self.poses]
            if self.times.shape[0] > 1:
                dt = np.diff(self.times)
                self.seg_vel = np.diff(self.poses[:, :2], axis=0) / dt[:, None]
                self.seg_rate = np.abs(np.diff(self.poses[:, 2])) / dt

    def pose1(self, t: float) -> tuple[float, float, float, float, bool]:
        """:meth:`pose` at one instant, in plain floats (the hot path of the searches)."""
        if self.poly:
            tau = (t - self.t0) / self.T
            vals = [0.0, 0.0, 0.0, 0.0]
            for c, row in enumerate(self.rows):
                acc = 0.0
                for v in row:
                    acc = acc * tau + v
                vals[c] = acc
            x, y, s, c_ = vals
            norm = math.hypot(s, c_)
            if norm < HEADING_NORM_MIN:
                return x, y, 1.0, 0.0, False
            return x, y, c_ / norm, s / norm, True
        times = self.times_list
        k = len(times)
        if k == 1 or t <= times[0]:
            x, y, yaw = self.poses_list[0]
        elif t >= times[-1]:
            x, y, yaw = self.poses_list[-1]
        else:
            i = bisect.bisect_right(times, t) - 1
            f = (t - times[i]) / (times[i + 1] - times[i])
            p0, p1 = self.poses_list[i], self.poses_list[i + 1]
            x, y, yaw = (
                p0[0] + f * (p1[0] - p0[0]),
                p0[1] + f * (p1[1] - p0[1]),
                p0[2] + f * (p1[2] - p0[2]),
            )
        return x, y, math.cos(yaw), math.sin(yaw), True

    def pose(
        self, t: NDArrayFloat
    ) -> tuple[NDArrayFloat, NDArrayFloat, NDArrayFloat, NDArrayFloat, NDArrayBool]:
        """``(x, y, cos, sin, defined)`` at ``t (n,)`` s (heading 0 where ``|(s, c)| < 1e-9``)."""
        if self.poly:
            tau = (t - self.t0) / self.T
            x = np.polyval(self.rev[0], tau)
            y = np.polyval(self.rev[1], tau)
            s = np.polyval(self.rev[2], tau)
            c = np.polyval(self.rev[3], tau)
            norm = np.hypot(s, c)
            defined = norm >= HEADING_NORM_MIN
            safe = np.where(defined, norm, 1.0)
            return x, y, np.where(defined, c / safe, 1.0), np.where(defined, s / safe, 0.0), defined
        if self.times.shape[0] == 1:
            n = t.shape[0]
            x0, y0, yaw = self.poses[0]
            return (
                np.full(n, x0),
                np.full(n, y0),
                np.full(n, math.cos(yaw)),
                np.full(n, math.sin(yaw)),
                np.ones(n, dtype=bool),
            )
        x = np.interp(t, self.times, self.poses[:, 0])
        y = np.interp(t, self.times, self.poses[:, 1])
        yaw = np.interp(t, self.times, self.poses[:, 2])
        return x, y, np.cos(yaw), np.sin(yaw), np.ones(t.shape[0], dtype=bool)

    def bound(self, level: int, index: int) -> tuple[NDArrayFloat, float]:
        """Bound over dyadic interval ``index`` of ``level``: ``(velocity hull (k, 2) m/s, |omega|)``."""
        key = (level, index)
        hit = self.cache.get(key)
        if hit is not None:
            return hit
        width = self.horizon / 2.0**level
        lo, hi = index * width, (index + 1) * width
        result = self._bound(lo, hi)
        self.cache[key] = result
        return result

    def _rate(self, tau0: float, tau1: float) -> float:
        """Bound on ``|omega|`` (rad/s) over ``[tau0, tau1]``: ``max |N| / min Q`` over the Bernstein points,
        on pieces split until ``min Q >= RATE_RATIO max Q`` (inf if :data:`RATE_PIECES` do not suffice,
        i.e. ``Q`` vanishes or nearly so: the heading is undefined there)."""
        best = 0.0
        pieces = 0
        stack = [(tau0, tau1, 0)]
        while stack:
            a, b, level = stack.pop()
            pieces += 1
            num = bernstein_points(self.num, a, b)
            den = bernstein_points(self.den, a, b)
            qmin, qmax = float(den.min()), float(den.max())
            if qmin > 0.0 and (qmin >= RATE_RATIO * qmax or level >= RATE_DEPTH):
                best = max(best, float(np.abs(num).max()) / qmin)
                continue
            if level >= RATE_DEPTH or pieces + len(stack) >= RATE_PIECES:
                return math.inf
            m = 0.5 * (a + b)
            stack.append((m, b, level + 1))
            stack.append((a, m, level + 1))
        return best

    def _bound(self, lo: float, hi: float) -> tuple[NDArrayFloat, float]:
        if self.poly:
            tau0, tau1 = (lo - self.t0) / self.T, (hi - self.t0) / self.T
            vel = bernstein_points(self.vel, tau0, tau1).T  # (k, 2)
            if not np.any(self.num):
                return vel, 0.0
            return vel, self._rate(tau0, tau1)
        if self.times.shape[0] == 1:
            return np.zeros((1, 2)), 0.0
        k = self.times.shape[0]
        i0 = int(np.clip(np.searchsorted(self.times, lo, side="right") - 1, 0, k - 2))
        i1 = int(np.clip(np.searchsorted(self.times, hi, side="left") - 1, 0, k - 2))
        if hi <= self.times[0] or lo >= self.times[-1]:  # clamped: at rest
            return np.zeros((1, 2)), 0.0
        return self.seg_vel[i0 : i1 + 1], float(self.seg_rate[i0 : i1 + 1].max())


class _Scales:
    """Confidence rectangle ``q(t) = kappa b(t)`` of one slot: half sides along its scale frame (m)."""

    def __init__(
        self,
        kappa: float,
        frame: float,
        log_scale: NDArrayFloat | None,
        T: float,
        times: NDArrayFloat | None,
        scales: NDArrayFloat | None,
        horizon: float,
    ) -> None:
        self.kappa = kappa
        self.axis = (math.cos(frame), math.sin(frame))
        self.horizon = horizon
        self.cache: dict[tuple[int, int], tuple[float, float]] = {}
        self.poly = log_scale is not None
        if log_scale is not None:
            self.ls = np.ascontiguousarray(log_scale[:2], dtype=np.float64)
            self.T = T
            size = self.ls.shape[1]
            self.dls = self.ls[:, 1:] * np.arange(1, size) if size > 1 else np.zeros((2, 1))
        else:
            assert times is not None and scales is not None
            self.times = np.asarray(times, dtype=np.float64)
            self.scales = np.asarray(scales, dtype=np.float64)

    def at(self, t: NDArrayFloat) -> NDArrayFloat:
        """``(n, 2)`` half sides (m) at ``t (n,)``."""
        if self.poly:
            tau = t / self.T
            logs = np.stack([np.polyval(self.ls[c, ::-1], tau) for c in range(2)], axis=-1)
            result: NDArrayFloat = self.kappa * np.exp(logs)
            return result
        if self.times.shape[0] == 1:
            const: NDArrayFloat = np.broadcast_to(self.kappa * self.scales[0], (t.shape[0], 2)).copy()
            return const
        lin: NDArrayFloat = self.kappa * np.stack(
            [np.interp(t, self.times, self.scales[:, c]) for c in range(2)], axis=-1
        )
        return lin

    def bound(self, level: int, index: int) -> tuple[float, float]:
        """Bound over a dyadic interval: ``(boundary growth rate m/s, largest half diagonal m)``."""
        key = (level, index)
        hit = self.cache.get(key)
        if hit is not None:
            return hit
        width = self.horizon / 2.0**level
        lo, hi = index * width, (index + 1) * width
        if self.poly:
            hi_log = bernstein_points(self.ls, lo / self.T, hi / self.T).max(axis=1)
            slope = np.abs(bernstein_points(self.dls, lo / self.T, hi / self.T)).max(axis=1)
            qmax = self.kappa * np.exp(hi_log)
            rate = float(np.hypot(*(qmax * slope / self.T)))
            result = (rate, float(np.hypot(*qmax)))
        elif self.times.shape[0] == 1:
            result = (0.0, float(np.hypot(*(self.kappa * self.scales[0]))))
        else:
            inside = (self.times > lo) & (self.times < hi)
            ends = np.stack([np.interp([lo, hi], self.times, self.scales[:, c]) for c in range(2)], axis=-1)
            qmax = self.kappa * np.vstack([ends, self.scales[inside]]).max(axis=0)
            k = self.times.shape[0]
            i0 = int(np.clip(np.searchsorted(self.times, lo, side="right") - 1, 0, k - 2))
            i1 = int(np.clip(np.searchsorted(self.times, hi, side="left") - 1, 0, k - 2))
            slope = np.abs(np.diff(self.scales, axis=0) / np.diff(self.times)[:, None])[i0 : i1 + 1].max(
                axis=0
            )
            result = (float(np.hypot(*(self.kappa * slope))), float(np.hypot(*qmax)))
        self.cache[key] = result
        return result


# -- fcl geometry ---------------------------------------------------------------------------------------
def _prism(points: NDArrayFloat, height: float = PRISM_HEIGHT) -> Any:
    """Build the ``fcl.Convex`` prism over a CCW convex polygon ``points (k, 2)`` (m), |z| <= height / 2."""
    import fcl

    n = points.shape[0]
    verts = np.vstack([np.c_[points, np.full(n, -height / 2)], np.c_[points, np.full(n, height / 2)]])
    faces: list[int] = [n, *range(n - 1, -1, -1), n, *range(n, 2 * n)]
    for i in range(n):
        j = (i + 1) % n
        faces += [4, i, j, n + j, n + i]
    return fcl.Convex(verts, n + 2, np.array(faces, dtype=np.int64))


def _transform(x: float, y: float, cos: float, sin: float) -> Any:
    import fcl

    rot = np.array([[cos, -sin, 0.0], [sin, cos, 0.0], [0.0, 0.0, 1.0]])
    return fcl.Transform(rot, np.array([x, y, 0.0]))


_REQUEST: Any = None


def planar_distance(o1: Any, o2: Any) -> float:
    """Planar distance (m) of two fcl objects extruded along z.

    0 if they meet (fcl's -1), else the horizontal separation of fcl's nearest points.
    """
    import fcl

    global _REQUEST
    if _REQUEST is None:
        _REQUEST = fcl.DistanceRequest(enable_nearest_points=True)
    result = fcl.DistanceResult()
    d = fcl.distance(o1, o2, _REQUEST, result)
    if d <= 0.0:
        return 0.0
    p, q = result.nearest_points
    return float(math.hypot(p[0] - q[0], p[1] - q[1]))


@dataclass
class _Piece:
    """One convex piece of an actor shape: body-frame core ``(k, 2)`` (k = 1: a disc centre) and radius."""

    core: NDArrayFloat
    radius: float
    obj: Any = None  # fcl object of the piece (without confidence growth)
    box: bool = False


def _shape_pieces(shape: Shape) -> list[_Piece]:
    import fcl

    parts: Sequence[Box | Circle | Polygon] = shape.parts if isinstance(shape, Compound) else [shape]
    out: list[_Piece] = []
    for part in parts:
        ((core, radius),) = part.pieces()
        core = np.asarray(core, dtype=np.float64)
        if isinstance(part, Box):
            geom = fcl.Box(part.length, part.width, PRISM_HEIGHT)
            out.append(_Piece(core, 0.0, fcl.CollisionObject(geom, fcl.Transform()), box=True))
        elif isinstance(part, Circle):
            out.append(
                _Piece(core, float(radius), fcl.CollisionObject(fcl.Sphere(float(radius)), fcl.Transform()))
            )
        else:
            out.append(_Piece(core, 0.0, fcl.CollisionObject(_prism(core), fcl.Transform())))
    return out


def _core_radius(shape: Shape) -> float:
    """Largest distance (m) of a piece's core vertex from the reference point.

    Rotation moves no point of the shape (as a set) faster than ``|omega|`` times it (discs turn into
    themselves).
    """
    return max(float(np.hypot(core[:, 0], core[:, 1]).max()) for core, _ in shape.pieces())


# -- the pair search ------------------------------------------------------------------------------------
@dataclass
class _Slot:
    """An actor slot (or a static piece): motion, geometry, confidence, validity."""

    actor: int  # column: actor index, or n_actors + static piece index
    mode: int
    start: float
    end: float
    motion: _Motion | None  # None: static (world-fixed pieces)
    pieces: list[_Piece]
    rho: float  # bounding radius about the reference point (static: about ``centre``)
    spin_radius: float
    disc: Any = None  # fcl Sphere of radius rho (undefined headings)
    scales: _Scales | None = None
    centre: tuple[float, float] = (0.0, 0.0)


@dataclass
class _Ego:
    motion: _Motion
    obj: Any
    extent: tuple[float, float]
    offset: float
    rho: float
    start: float
    end: float


@dataclass
class _Stats:
    degenerate: int = 0
    near_misses: int = 0
    distance_calls: int = 0
    steps: int = 0


@dataclass
class _Pair:
    """Distance and speed bounds of one (plan, slot) pair."""

    ego: _Ego
    slot: _Slot
    margin: float
    horizon: float
    stats: _Stats
    cache_t: float = math.nan
    cache_d: tuple[float, bool] = (math.inf, True)

    def discs(self, t: float) -> float:
        """Lower bound (m, minus 2 margin) of the distance at ``t`` from the bounding discs."""
        ex, ey, _, _, _ = self.ego.motion.pose1(t)
        if self.slot.motion is None:
            sx, sy = self.slot.centre
            extra = 0.0
        else:
            sx, sy, _, _, _ = self.slot.motion.pose1(t)
            extra = (
                0.0 if self.slot.scales is None else float(np.hypot(*self.slot.scales.at(np.array([t]))[0]))
            )
        return math.hypot(ex - sx, ey - sy) - self.ego.rho - self.slot.rho - extra - 2.0 * self.margin

    def distance(self, t: float) -> tuple[float, bool]:
        """``(distance minus 2 margin, heading defined)`` at ``t``: <= 0 is contact."""
        if t == self.cache_t:
            return self.cache_d
        self.stats.distance_calls += 1
        ex, ey, ec, es, _ = self.ego.motion.pose1(t)
        off = self.ego.offset
        self.ego.obj.setTransform(_transform(ex + off * ec, ey + off * es, ec, es))
        slot = self.slot
        defined = True
        if slot.motion is None:
            best = min(planar_distance(self.ego.obj, piece.obj) for piece in slot.pieces)
        else:
            px, py, pc, ps, defined = slot.motion.pose1(t)
            if slot.scales is not None:
                best = self._grown_distance(t, px, py, pc, ps, defined)
            elif not defined:
                slot.disc.setTransform(_transform(px, py, 1.0, 0.0))
                best = planar_distance(self.ego.obj, slot.disc)
            else:
                tf = _transform(px, py, pc, ps)
                best = math.inf
                for piece in slot.pieces:
                    piece.obj.setTransform(tf)
                    best = min(best, planar_distance(self.ego.obj, piece.obj))
        value = best - 2.0 * self.margin
        self.cache_t, self.cache_d = t, (value, defined)
        return value, defined

    def _grown_distance(self, t: float, px: float, py: float, pc: float, ps: float, defined: bool) -> float:
        """Distance to the shape grown by the confidence rectangle at ``t`` (built as fcl Convex prisms)."""
        import fcl

        slot = self.slot
        assert slot.scales is not None
        qx, qy = (float(v) for v in slot.scales.at(np.array([t]))[0])
        fx, fy = slot.scales.axis
        rect = np.array(
            [
                [sx * qx * fx - sy * qy * fy, sx * qx * fy + sy * qy * fx]
                for sx, sy in ((1, 1), (-1, 1), (-1, -1), (1, -1))
            ]
        )
        pieces = slot.pieces if defined else [_Piece(np.zeros((1, 2)), slot.rho)]
        best = math.inf
        for piece in pieces:
            world = (
                piece.core @ np.array([[pc, ps], [-ps, pc]]) + np.array([px, py])
                if defined
                else np.array([[px, py]])
            )
            pts = (world[:, None, :] + rect[None, :, :]).reshape(-1, 2)
            hull = convex_hull_ccw(pts)
            if hull.shape[0] < 3:  # a zero rectangle around a point: the disc itself
                sphere = fcl.CollisionObject(
                    fcl.Sphere(max(piece.radius, 1e-12)), _transform(px, py, 1.0, 0.0)
                )
                best = min(best, planar_distance(self.ego.obj, sphere))
                continue
            obj = fcl.CollisionObject(_prism(hull), fcl.Transform())
            best = min(best, max(planar_distance(self.ego.obj, obj) - piece.radius, 0.0))
        return best

    def speed(self, t: float, width: float) -> tuple[float, float, float, bool]:
        """Bounds valid from ``t`` to ``end``: ``(end, V all points, V discs, heading bounded)`` (m/s).

        Taken over the dyadic interval of width about ``width`` that contains ``t`` (the next one if ``t``
        is its end).
        """
        level = int(min(50, max(0, math.ceil(math.log2(self.horizon / max(width, 1e-300))))))
        w = self.horizon / 2.0**level
        index = math.floor(t / w)
        if (index + 1) * w - t <= 1e-12 * self.horizon:
            index += 1
        return ((index + 1) * w, *self.bounds(level, index))

    def bounds(self, level: int, index: int) -> tuple[float, float, bool]:
        """Over dyadic interval ``index`` of ``level``: ``(V all points, V discs, heading bounded)`` (m/s)."""
        ve, we = self.ego.motion.bound(level, index)
        slot = self.slot
        if slot.motion is None:
            vs, ws = np.zeros((1, 2)), 0.0
        else:
            vs, ws = slot.motion.bound(level, index)
        diff = ve[:, None, :] - vs[None, :, :]
        dv = float(np.sqrt((diff * diff).sum(axis=-1).max()))
        rate = 0.0
        if slot.scales is not None:
            rate, _ = slot.scales.bound(level, index)
        # rotation moves no point of a shape faster than |omega| times its core radius: nothing for a disc
        # (spin radius 0), whatever the rate; never 0 * inf
        spin_e = 0.0 if self.ego.rho == 0.0 or we == 0.0 else we * self.ego.rho
        spin_s = 0.0 if slot.spin_radius == 0.0 or ws == 0.0 else ws * slot.spin_radius
        v_all = dv + spin_e + spin_s + rate
        bounded = math.isfinite(v_all)
        if not bounded:
            v_all = math.inf
        # the discs turn into themselves: only the reference points (and the confidence growth) move them
        v_disc = dv + rate
        return v_all, v_disc, bounded

    def first_contact(self, a: float, b: float, tol: float) -> float:
        """Earliest contact in ``[a, b]`` (s; inf if none) by conservative advancement (module docstring)."""
        if a == b or b - a <= 0.0:
            d, _ = self.distance(a)
            return a if d <= 0.0 else math.inf
        tol_min = tol * NEAR_MISS_FRACTION
        t = a
        width = min(INITIAL_WIDTH, b - a)
        probed = -math.inf
        for _ in range(MAX_STEPS):
            self.stats.steps += 1
            end, v_all, v_disc, bounded = self.speed(t, width)
            end = min(end, b)
            lb = self.discs(t)
            if lb > 0.0 and (v_disc <= 0.0 or lb / v_disc > end - t):  # the discs alone clear the interval
                if end >= b:
                    return math.inf
                t, width = end, min(2.0 * width, INITIAL_WIDTH)
                continue
            d, _defined = self.distance(t)
            if d <= 0.0:
                return t
            # fcl's GJK distance between prisms can exceed the true one (by 28 % of it, 8 mm, measured):
            # step on a margin below it so that no step jumps over a contact
            safe = d - max(GJK_MARGIN, GJK_RELATIVE * d)
            step = 0.0
            if bounded and safe > 0.0:
                step = safe / v_all if v_all > 0.0 else math.inf
            if lb > 0.0:
                step = max(step, lb / v_disc if v_disc > 0.0 else math.inf)
            if not bounded:
                self.stats.degenerate += 1
            if step <= 0.0 and safe <= 0.0 and bounded:  # within the GJK margin: probe, else a graze
                probe = min(t + tol, b)
                if self.distance(probe)[0] <= 0.0:
                    return t
                self.stats.near_misses += 1
                return t
            if step <= 0.0:  # heading unbounded and the discs meet: refine, else report (disc semantics)
                if width > tol_min:
                    width = width / 8.0
                    continue
                return t
            if step >= end - t:  # the speed bound holds until `end` only: certified free up to there
                if end >= b:
                    return math.inf
                t, width = end, min(2.0 * width, INITIAL_WIDTH)
                continue
            if step < 0.125 * tol and t >= probed:
                probed = min(t + tol, b)
                if self.distance(probed)[0] <= 0.0:
                    return t
            if step < tol_min:
                self.stats.near_misses += 1
                return t
            t += step
            width = max(min(width, 4.0 * step), tol_min)
        self.stats.near_misses += 1
        return t

    def min_distance(self, a: float, b: float, best: float) -> float:
        """Minimum distance (>= 0, minus 2 margin) over ``[a, b]`` to ``CLEARANCE_ACCURACY`` if < ``best``."""
        level = int(max(0, math.ceil(math.log2(self.horizon / INITIAL_WIDTH))))
        w = self.horizon / 2.0**level
        stack = [(level, i) for i in range(math.floor(a / w), math.floor(b / w) + 1)][::-1]
        while stack:
            level, index = stack.pop()
            w = self.horizon / 2.0**level
            lo, hi = max(a, index * w), min(b, (index + 1) * w)
            if lo > hi:
                continue
            mid = 0.5 * (lo + hi)
            half = 0.5 * (hi - lo)
            v_all, v_disc, bounded = self.bounds(level, index)
            lb = self.discs(mid)
            if lb - v_disc * half >= best - CLEARANCE_ACCURACY:
                continue
            d, _ = self.distance(mid)
            best = min(best, max(d, 0.0))
            lower = lb - v_disc * half
            if bounded:
                lower = max(lower, d - v_all * half)
            if lower >= best - CLEARANCE_ACCURACY or hi - lo < 1e-9 or best <= 0.0:
                continue
            stack.append((level + 1, 2 * index + 1))
            stack.append((level + 1, 2 * index))
        return best


# -- building the pairs ---------------------------------------------------------------------------------
def _egos(plans: EgoPlans, offset: float, horizon: float) -> list[_Ego]:
    import fcl

    out = []
    mv = plans.movers
    for p in range(plans.n_plans):
        if mv.kind[p] == WAYPOINTS:
            k = int(mv.wp_count[p])
            motion = _Motion(None, 1.0, 0.0, mv.wp_times[p, :k] + offset, mv.wp_poses[p, :k], horizon)
        else:
            motion = _Motion(mv.mean[p], float(mv.poly_horizon[p]), offset, None, None, horizon)
        length, width = (float(v) for v in plans.extent[p])
        off = float(plans.ref_offset[p])
        obj = fcl.CollisionObject(fcl.Box(length, width, EGO_HEIGHT), fcl.Transform())
        rho = math.hypot(abs(off) + length / 2, width / 2)
        start = max(0.0, float(mv.start[p]) + offset)
        end = min(horizon, float(mv.end[p]) + offset)
        out.append(_Ego(motion, obj, (length, width), off, rho, start, end))
    return out


def _slots(
    pred: Predictions, participating: NDArrayBool, kappa: float, pieces: list[tuple[NDArrayFloat, float]]
) -> list[_Slot]:
    import fcl

    horizon = float(pred.horizon)
    out: list[_Slot] = []
    for a in range(pred.n_actors):
        shape = pred.shapes[a]
        rho = bounding_radius(shape)
        spin = _core_radius(shape)
        for m in range(pred.n_modes):
            if not participating[a, m]:
                continue
            traj = pred.trajectory(a, m)
            scales = None
            if pred.kind[a, m] == WAYPOINTS:
                motion = _Motion(None, 1.0, 0.0, traj.times, traj.poses, horizon)
                wp_scales = pred.waypoint_scales(a, m)
                if kappa > 0.0 and wp_scales is not None:
                    scales = _Scales(
                        kappa,
                        float(pred.scale_frame[a]),
                        None,
                        1.0,
                        traj.times,
                        wp_scales,
                        horizon,
                    )
            else:
                motion = _Motion(np.asarray(traj.mean), float(traj.horizon), 0.0, None, None, horizon)
                if kappa > 0.0 and traj.log_scale is not None:
                    scales = _Scales(
                        kappa,
                        float(pred.scale_frame[a]),
                        np.asarray(traj.log_scale),
                        float(traj.horizon),
                        None,
                        None,
                        horizon,
                    )
            disc = fcl.CollisionObject(fcl.Sphere(rho), fcl.Transform())
            start = max(0.0, float(pred.start_time[a, m]))
            end = min(horizon, float(pred.end_time[a, m]))
            out.append(_Slot(a, m, start, end, motion, _shape_pieces(shape), rho, spin, disc, scales))
    for i, (core, _) in enumerate(pieces):
        centre = core.mean(axis=0)
        rho = float(np.hypot(*(core - centre).T).max())
        obj = fcl.CollisionObject(_prism(convex_hull_ccw(core)), fcl.Transform())
        out.append(
            _Slot(
                pred.n_actors + i,
                0,
                0.0,
                horizon,
                None,
                [_Piece(core, 0.0, obj)],
                rho,
                0.0,
                centre=(float(centre[0]), float(centre[1])),
            )
        )
    return out


def _positions(slot: _Slot, t: NDArrayFloat) -> tuple[NDArrayFloat, NDArrayFloat, NDArrayFloat]:
    """Return the reference point ``(x, y)`` and disc radius ``(n,)`` of a slot at instants ``t``."""
    if slot.motion is None:
        n = t.shape[0]
        return np.full(n, slot.centre[0]), np.full(n, slot.centre[1]), np.full(n, slot.rho)
    x, y, _, _, _ = slot.motion.pose(t)
    rho = np.full(t.shape[0], slot.rho)
    if slot.scales is not None:
        rho = rho + np.hypot(*slot.scales.at(t).T)
    return x, y, rho


# -- entry points ---------------------------------------------------------------------------------------
def check_fcl(
    pred: Predictions,
    plans: EgoPlans,
    times: ArrayLike | None = None,
    plan_time_offset: float = 0.0,
    margin: float = 0.0,
    confidence: float | None = None,
    min_probability: float = 0.0,
    probability: bool = False,
    clearance: bool = True,
    pairs: bool = True,
    detail: bool = False,
    static: Sequence[Any] | StaticObstacles | None = None,
    tol: float = 1e-3,
    clearance_cap: float = 10.0,
    dt: float = 0.1,
    deadline: Deadline | None = None,
) -> CheckResult:
    """:func:`polycheck.checking.check` with python-fcl: discrete at ``times``, else conservative advancement.

    Same arguments, semantics and result as :func:`polycheck.checking.check` (see the module docstring
    for the continuous guarantee, the geometry and the speed bounds). ``probability=True`` is delegated to
    the numba backend (the probability is defined on each actor's ``extent`` box, so non-box shapes are
    replaced by their boxes for it).

    Args:
        pred: the predictions (any shapes: box, circle and convex-polygon pieces of any vertex count).
        plans: the ego plans.
        times: optional ``(n,)`` instants (s, prediction clock) for a discrete check.
        plan_time_offset: plan clock minus prediction clock (s).
        margin: metres each shape is grown by.
        confidence: alpha in (0, 1) or None (actor footprints grown by ``[±q_x] × [±q_y]``, q = kappa b(t)).
        min_probability: modes below it do not take part.
        probability: also compute the collision-probability lower bound (numba backend).
        clearance: compute the clearance.
        pairs: every (plan, actor) first contact; False stops each plan at its earliest contact.
        detail: also per (plan, actor, mode) first contact.
        static: shapely polygons (world frame) or :class:`polycheck.static.StaticObstacles`.
        tol: continuous time tolerance (s).
        clearance_cap: metres.
        dt: probability grid step (s).
        deadline: optional :class:`polycheck.deadline.Deadline`, checked before every (plan, slot) pair.

    Returns:
        :class:`polycheck.checking.CheckResult` (``timing_ms`` also counts ``fcl_distance_calls``,
        ``steps`` and ``near_misses``).
    """
    from polycheck.static import static_pieces

    started = _time.perf_counter()
    instants, offset, m, conf, minp, tolerance, cap = validate(
        pred, plans, times, plan_time_offset, margin, confidence, min_probability, tol, clearance_cap
    )
    require_scales(pred, minp, conf is not None, probability)
    part: NDArrayBool = np.asarray(pred.participating(minp), dtype=bool)
    pieces, owner = static_pieces(static)
    kappa = 0.0 if conf is None else -math.log1p(-conf)
    horizon = float(pred.horizon)
    n_plans, n_actors, n_modes = plans.n_plans, pred.n_actors, pred.n_modes
    n_all = n_actors + len(pieces)
    egos = _egos(plans, offset, horizon)
    slots = _slots(pred, part, kappa, pieces)
    stats = _Stats()

    first = np.full(n_plans, np.inf)
    best_slot = np.full(n_plans, -1, dtype=np.int64)
    pair_first = np.full((n_plans, n_all), np.inf)
    mode_first = np.full((n_plans, n_all, n_modes), np.inf)
    clear = np.full(n_plans, np.inf)
    table = None if instants is None else _DiscreteTable(slots, instants, m)
    for p, ego in enumerate(egos):
        if ego.start > ego.end:
            continue
        lb = None if table is None else table.lower_bounds(ego)
        for j, slot in enumerate(slots):
            if deadline is not None:
                deadline.check("the python-fcl check")
            a, b = max(ego.start, slot.start), min(ego.end, slot.end)
            if a > b:
                continue
            if not pairs:
                cutoff = first[p]
            elif detail:
                cutoff = mode_first[p, slot.actor, slot.mode]
            else:
                cutoff = pair_first[p, slot.actor]
            if a > cutoff:
                continue
            pair = _Pair(ego, slot, m, horizon, stats)
            if table is None or lb is None:
                hit = pair.first_contact(a, min(b, cutoff), tolerance)
            else:
                hit = table.first_contact(pair, lb[j], a, min(b, cutoff))
            if hit > cutoff:
                hit = math.inf
            if hit < math.inf:
                mode_first[p, slot.actor, slot.mode] = min(mode_first[p, slot.actor, slot.mode], hit)
                pair_first[p, slot.actor] = min(pair_first[p, slot.actor], hit)
                if hit < first[p]:
                    first[p], best_slot[p] = hit, j
        if clearance and not first[p] < math.inf:
            if deadline is not None:
                deadline.check("the python-fcl clearance")
            if table is None or lb is None:
                clear[p] = _plan_clearance(ego, slots, m, horizon, stats, cap)
            else:
                clear[p] = table.clearance(ego, slots, lb, horizon, stats, cap)
    collides = np.isfinite(first)
    clear = np.where(collides, 0.0, clear)
    if not clearance:
        clear[:] = np.nan
    first_actor = np.array([slots[j].actor if j >= 0 else -1 for j in best_slot], dtype=np.int64)
    first_mode = np.array([slots[j].mode if j >= 0 else -1 for j in best_slot], dtype=np.int64)
    result = _assemble(
        n_actors,
        n_modes,
        owner,
        first,
        first_actor,
        first_mode,
        pair_first,
        mode_first,
        clear,
        pairs,
        detail,
    )
    result.degenerate_heading_intervals = stats.degenerate
    result.actor_ids = pred.ids
    timing = {
        "fcl": 1e3 * (_time.perf_counter() - started),
        "fcl_distance_calls": float(stats.distance_calls),
        "steps": float(stats.steps),
        "near_misses": float(stats.near_misses),
    }
    if probability:
        t0 = _time.perf_counter()
        _delegate_probability(
            result, pred, plans, instants, offset, m, minp, pairs, detail, tolerance, cap, dt, deadline
        )
        timing["probability"] = 1e3 * (_time.perf_counter() - t0)
    timing["total"] = 1e3 * (_time.perf_counter() - started)
    result.timing_ms = timing
    return result


class _DiscreteTable:
    """Reference points of every slot at the instants, for the bounding-disc pre-test of the discrete mode."""

    def __init__(self, slots: list[_Slot], instants: NDArrayFloat, margin: float) -> None:
        self.t = instants
        self.margin = margin
        n = instants.shape[0]
        self.x = np.zeros((len(slots), n))
        self.y = np.zeros((len(slots), n))
        self.rho = np.zeros((len(slots), n))
        self.valid = np.zeros((len(slots), n), dtype=bool)
        for j, slot in enumerate(slots):
            self.valid[j] = (instants >= slot.start) & (instants <= slot.end)
            self.x[j], self.y[j], self.rho[j] = _positions(slot, instants)

    def lower_bounds(self, ego: _Ego) -> NDArrayFloat:
        """``(S, n)`` disc lower bounds of the distance (minus 2 margin); +inf where a pair is not checked."""
        ex, ey, _, _, _ = ego.motion.pose(self.t)
        lb = np.hypot(ex - self.x, ey - self.y) - ego.rho - self.rho - 2.0 * self.margin
        inside = self.valid & ((self.t >= ego.start) & (self.t <= ego.end))[None, :]
        result: NDArrayFloat = np.where(inside, lb, np.inf)
        return result

    def first_contact(self, pair: _Pair, lb: NDArrayFloat, a: float, b: float) -> float:
        """Earliest instant in ``[a, b]`` with contact (inf if none)."""
        for k in np.flatnonzero((lb <= 0.0) & (self.t >= a) & (self.t <= b)):
            if pair.distance(float(self.t[k]))[0] <= 0.0:
                return float(self.t[k])
        return math.inf

    def clearance(
        self, ego: _Ego, slots: list[_Slot], lb: NDArrayFloat, horizon: float, stats: _Stats, cap: float
    ) -> float:
        """Minimum distance at the instants of a contact-free plan (+inf beyond ``cap``)."""
        best = cap
        flat = lb.ravel()
        order = np.argsort(flat)
        pairs: dict[int, _Pair] = {}
        n = self.t.shape[0]
        for idx in order:
            if not flat[idx] < best:
                break
            j, k = divmod(int(idx), n)
            pair = pairs.get(j)
            if pair is None:
                pair = pairs[j] = _Pair(ego, slots[j], self.margin, horizon, stats)
            best = min(best, max(pair.distance(float(self.t[k]))[0], 0.0))
        return best if best < cap else math.inf


def _plan_clearance(
    ego: _Ego, slots: list[_Slot], margin: float, horizon: float, stats: _Stats, cap: float
) -> float:
    """Minimum distance over the checked interval of a contact-free plan to every slot (+inf beyond cap)."""
    best = cap
    for slot in slots:
        a, b = max(ego.start, slot.start), min(ego.end, slot.end)
        if a > b:
            continue
        best = min(best, _Pair(ego, slot, margin, horizon, stats).min_distance(a, b, best))
    return best if best < cap else math.inf


def _assemble(
    n_actors: int,
    n_modes: int,
    owner: list[int],
    first: NDArrayFloat,
    first_actor: NDArrayInt,
    first_mode: NDArrayInt,
    pair_first: NDArrayFloat,
    mode_first: NDArrayFloat,
    clear: NDArrayFloat,
    pairs: bool,
    detail: bool,
) -> CheckResult:
    """Build the result with the kernel's conventions (static pieces are columns after the actors)."""
    n_plans = first.shape[0]
    collides = np.isfinite(first)
    if not pairs:
        rows = np.flatnonzero(collides)
        keep = np.zeros_like(pair_first, dtype=bool)
        keep[rows, first_actor[rows]] = True
        pair_first = np.where(keep, pair_first, np.inf)
        keep3 = np.zeros_like(mode_first, dtype=bool)
        keep3[rows, first_actor[rows], first_mode[rows]] = True
        mode_first = np.where(keep3, mode_first, np.inf)
    is_static = first_actor >= n_actors
    owner_arr = np.array([*owner, -1], dtype=np.int64)
    static_idx = np.where(is_static, owner_arr[np.clip(first_actor - n_actors, 0, len(owner))], -1)
    n_obstacles = max(owner) + 1 if owner else 0
    static_first = np.full((n_plans, n_obstacles), np.inf)
    for piece, obstacle in enumerate(owner):
        static_first[:, obstacle] = np.minimum(static_first[:, obstacle], pair_first[:, n_actors + piece])

    def nan_inf(x: NDArrayFloat) -> NDArrayFloat:
        return np.where(np.isfinite(x), x, np.nan)

    return CheckResult(
        collides=collides,
        first_time=nan_inf(first),
        actor=np.where(is_static, -1, first_actor),
        mode=np.where(collides & ~is_static, first_mode, -1),
        static=static_idx,
        probability=np.full(n_plans, np.nan),
        clearance=clear,
        pair_first_time=nan_inf(pair_first[:, :n_actors]),
        static_first_time=nan_inf(static_first),
        pair_mode_first_time=nan_inf(mode_first[:, :n_actors]) if detail else None,
    )


def _inner_native(shape: Shape) -> Shape:
    """Return a native shape inside ``shape``: each convex piece of more than 16 vertices keeps 16 of them.

    Any subset of a convex polygon's vertices spans a convex polygon inside it, so a probability computed on
    the result is a lower bound of the one on ``shape``.
    """
    if is_native(shape):
        return shape
    parts: Sequence[Box | Circle | Polygon] = shape.parts if isinstance(shape, Compound) else [shape]
    out: list[Box | Circle | Polygon] = []
    for part in parts:
        if isinstance(part, Polygon) and len(part.points) > MAX_NATIVE_VERTICES:
            keep = np.unique(
                np.linspace(0, len(part.points), MAX_NATIVE_VERTICES, endpoint=False).astype(int)
            )
            out.append(Polygon(np.asarray(part.points)[keep]))
        else:
            out.append(part)
    return out[0] if len(out) == 1 else Compound(out)


def native_predictions(pred: Predictions) -> Predictions:
    """Return the predictions with each non-native shape replaced by a native one inside it.

    The collision probability is integrated by the numba backend only; this is what it integrates for
    actors whose shapes python-fcl checks (a lower bound, like the probability itself).
    """
    if all(is_native(shape) for shape in pred.shapes):
        return pred
    return pred.with_shapes([_inner_native(shape) for shape in pred.shapes])


def _delegate_probability(
    result: CheckResult,
    pred: Predictions,
    plans: EgoPlans,
    instants: NDArrayFloat | None,
    offset: float,
    margin: float,
    minp: float,
    pairs: bool,
    detail: bool,
    tol: float,
    cap: float,
    dt: float,
    deadline: Deadline | None = None,
) -> None:
    """Fill ``probability`` / ``pair_mode_probability`` / ``integrals`` from the numba backend.

    Run on :func:`native_predictions` (shapes python-fcl checks are replaced by native shapes inside them).
    """
    native = native_predictions(pred)
    other = check_native(
        native,
        plans,
        times=instants,
        plan_time_offset=offset,
        margin=margin,
        confidence=None,
        min_probability=minp,
        probability=True,
        clearance=False,
        pairs=pairs,
        detail=detail,
        static=None,
        tol=tol,
        clearance_cap=cap,
        dt=dt,
        deadline=deadline,
        threads=None,
    )
    result.probability = other.probability
    result.pair_mode_probability = other.pair_mode_probability
    result.integrals = other.integrals


__all__ = ["PRISM_HEIGHT", "bernstein_points", "check_fcl", "native_predictions", "planar_distance"]
