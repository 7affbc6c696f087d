"""Slow, obvious references for the collision kernel: test oracles and benchmark baselines.

Nothing here shares code with the numba kernels (:mod:`polycheck.kernels`): poses come from the public
``EgoPlans.box_pose`` / ``Predictions`` evaluators, geometry from plain numpy and shapely.

- **Corners** of plan and slot boxes at given instants (counter-clockwise from front-left).
- **Separating axes** (vectorised numpy): :func:`sat_separation` (largest projection gap over the edge
  normals of both polygons: > 0 separated, <= 0 overlapping, 0 touching), :func:`sat_overlap`, and the exact
  :func:`signed_distance` (Euclidean distance when apart, minus the penetration depth when overlapping).
- :func:`separation`: the signed separation of a plan's box and an actor slot's shape (or a static polygon)
  at given instants, minus ``2 margin`` (<= 0 means contact; touching counts).
- :func:`dense_check`: first contact per plan / pair / (pair, mode) at the given instants, clearance at the
  instants, and which verdicts are *ambiguous* (the exact separation within :data:`AMBIGUITY_M` of zero, where
  SAT, fcl and shapely may legitimately disagree).
- :func:`true_first_contact`: the first contact of one pair by sampling the separation and bisecting the
  first sign change to ``1e-7`` s; :func:`true_min_distance`: the minimum separation over an interval
  (10 kHz sampling plus zoomed refinement).
- :func:`random_scene` / :func:`touching_scene`: random and adversarial scenes for property tests and
  benchmarks.

Conventions: times in seconds on the prediction clock (t = 0 = the prediction's reference time;
``plan_time_offset`` = plan clock − prediction clock), positions in metres, angles in radians CCW from +x.
A plan is checked on ``[max(0, start), min(T, end)]``, an actor slot on the part of its validity interval
inside ``[0, T]``, ``T = pred.horizon``. Where a polynomial slot's heading is undefined
(``|(s, c)| < 1e-9``) its shape is replaced by its circumscribed disc, as the kernel does.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Final

import numpy as np

from polycheck._typing import ArrayLike, NDArrayBool, NDArrayFloat, NDArrayInt
from polycheck.plans import EgoPlans
from polycheck.predictions import WAYPOINTS, Predictions
from polycheck.shapes import Box, Circle, Compound, Polygon, Shape, bounding_radius
from polycheck.trajectory import HEADING_NORM_MIN

#: Separations within this many metres of zero are ambiguous: touching, where SAT/fcl/shapely may disagree.
AMBIGUITY_M: Final = 1e-9
#: Default sampling rate (Hz) of :func:`true_first_contact` and :func:`true_min_distance`.
REFERENCE_RATE_HZ: Final = 10_000.0
#: Default resolution (s) of the bisection in :func:`true_first_contact`.
BISECTION_S: Final = 1e-7

#: Body-frame corner signs of a box, counter-clockwise from front-left.
_CORNER_SIGNS: Final = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])


# -- geometry -------------------------------------------------------------------------------------------
def box_corners(pose: ArrayLike, extent: ArrayLike, offset: float = 0.0) -> NDArrayFloat:
    """World corners of boxes, counter-clockwise from front-left.

    Args:
        pose: ``(..., 3)`` [x, y, yaw] (metres, radians) of the point the box is attached to.
        extent: ``(2,)`` or ``(..., 2)`` [length, width] in metres.
        offset: metres from that point forward (along the yaw) to the box centre.

    Returns:
        ``(..., 4, 2)`` corners in metres.
    """
    p = np.asarray(pose, dtype=np.float64)
    ext = np.asarray(extent, dtype=np.float64)
    cos, sin = np.cos(p[..., 2]), np.sin(p[..., 2])
    half = np.broadcast_to(ext, (*p.shape[:-1], 2)) / 2.0
    bx = _CORNER_SIGNS[:, 0] * half[..., 0, None] + offset  # (..., 4)
    by = _CORNER_SIGNS[:, 1] * half[..., 1, None]
    x = p[..., 0, None] + cos[..., None] * bx - sin[..., None] * by
    y = p[..., 1, None] + sin[..., None] * bx + cos[..., None] * by
    return np.stack([x, y], axis=-1)


def _broadcast_pair(a: ArrayLike, b: ArrayLike) -> tuple[NDArrayFloat, NDArrayFloat]:
    pa = np.asarray(a, dtype=np.float64)
    pb = np.asarray(b, dtype=np.float64)
    lead = np.broadcast_shapes(pa.shape[:-2], pb.shape[:-2])
    return np.broadcast_to(pa, (*lead, *pa.shape[-2:])), np.broadcast_to(pb, (*lead, *pb.shape[-2:]))


def _edge_normals(poly: NDArrayFloat) -> tuple[NDArrayFloat, NDArrayBool]:
    """``(..., k, 2)`` unit edge normals of polygons (either orientation) and which edges have length."""
    edges = np.roll(poly, -1, axis=-2) - poly
    normal = np.stack([edges[..., 1], -edges[..., 0]], axis=-1)
    length = np.hypot(normal[..., 0], normal[..., 1])
    valid = length > 0.0
    return normal / np.where(valid, length, 1.0)[..., None], valid


def sat_separation(corners_a: ArrayLike, corners_b: ArrayLike) -> NDArrayFloat:
    """Separating-axis separation of convex polygons: the largest projection gap over both edge normals.

    Args:
        corners_a: ``(..., na, 2)`` vertices (metres) of convex polygons, in order (either orientation),
            na >= 3 (boxes: ``(..., 4, 2)``).
        corners_b: ``(..., nb, 2)``, leading dimensions broadcast against ``corners_a``.

    Returns:
        ``(...)`` metres: > 0 separated (a lower bound on the distance), 0 touching, < 0 overlapping (then
        minus the penetration depth: for convex polygons the minimum translation is along an edge normal).
    """
    a, b = _broadcast_pair(corners_a, corners_b)
    na, va = _edge_normals(a)
    nb, vb = _edge_normals(b)
    axes = np.concatenate([na, nb], axis=-2)  # (..., m, 2)
    valid = np.concatenate([va, vb], axis=-1)
    pa = np.einsum("...mk,...vk->...mv", axes, a)
    pb = np.einsum("...mk,...vk->...mv", axes, b)
    gap = np.maximum(pb.min(axis=-1) - pa.max(axis=-1), pa.min(axis=-1) - pb.max(axis=-1))
    result: NDArrayFloat = np.where(valid, gap, -np.inf).max(axis=-1)
    return result


def sat_overlap(corners_a: ArrayLike, corners_b: ArrayLike) -> NDArrayBool:
    """``(...)`` whether convex polygons ``(..., na, 2)`` and ``(..., nb, 2)`` overlap (touching counts)."""
    return np.asarray(sat_separation(corners_a, corners_b) <= 0.0)


def _point_segment_distance(points: NDArrayFloat, s0: NDArrayFloat, s1: NDArrayFloat) -> NDArrayFloat:
    """``(..., n, 2)`` points, ``(..., m, 2)`` segments -> ``(..., n, m)`` distances."""
    d = s1 - s0
    w = points[..., :, None, :] - s0[..., None, :, :]
    length2 = np.einsum("...mk,...mk->...m", d, d)[..., None, :]
    f = np.einsum("...nmk,...mk->...nm", w, d) / np.where(length2 > 0, length2, 1.0)
    f = np.clip(np.where(length2 > 0, f, 0.0), 0.0, 1.0)
    r = w - f[..., None] * d[..., None, :, :]
    return np.asarray(np.hypot(r[..., 0], r[..., 1]))


def polygon_distance(corners_a: ArrayLike, corners_b: ArrayLike) -> NDArrayFloat:
    """``(...)`` Euclidean distance (m) between *disjoint* convex polygons ``(..., na, 2)``, ``(..., nb, 2)``.

    The closest pair of disjoint convex polygons always involves a vertex: the minimum over vertex–edge
    distances both ways. (For overlapping polygons the value is meaningless; see :func:`signed_distance`.)
    """
    a, b = _broadcast_pair(corners_a, corners_b)
    d_ab = _point_segment_distance(a, b, np.roll(b, -1, axis=-2)).min(axis=(-2, -1))
    d_ba = _point_segment_distance(b, a, np.roll(a, -1, axis=-2)).min(axis=(-2, -1))
    return np.asarray(np.minimum(d_ab, d_ba))


def signed_distance(corners_a: ArrayLike, corners_b: ArrayLike) -> NDArrayFloat:
    """``(...)`` exact signed distance (m) of convex polygons: the distance when apart, else ``-depth``."""
    sep = sat_separation(corners_a, corners_b)
    apart = sep > 0.0
    out = np.array(sep, dtype=np.float64, copy=True)
    if apart.any():
        a, b = _broadcast_pair(corners_a, corners_b)
        out[apart] = polygon_distance(a[apart], b[apart])
    return out


def point_polygon_signed_distance(point: ArrayLike, corners: ArrayLike) -> NDArrayFloat:
    """``(...)`` signed distance (m) of points ``(..., 2)`` to convex polygons ``(..., k, 2)``, k >= 3.

    Positive outside (the distance), negative inside (minus the distance to the boundary), 0 on it.
    """
    p = np.asarray(point, dtype=np.float64)
    poly = np.asarray(corners, dtype=np.float64)
    lead = np.broadcast_shapes(p.shape[:-1], poly.shape[:-2])
    p = np.broadcast_to(p, (*lead, 2))
    poly = np.broadcast_to(poly, (*lead, *poly.shape[-2:]))
    dist = _point_segment_distance(p[..., None, :], poly, np.roll(poly, -1, axis=-2))[..., 0, :].min(axis=-1)
    normals, valid = _edge_normals(poly)
    proj = np.einsum("...mk,...vk->...mv", normals, poly)
    pp = np.einsum("...mk,...k->...m", normals, p)
    gap = np.where(valid, np.maximum(pp - proj.max(axis=-1), proj.min(axis=-1) - pp), -np.inf).max(axis=-1)
    return np.asarray(np.where(gap > 0.0, dist, -dist))


# -- poses and intervals --------------------------------------------------------------------------------
def plan_interval(
    pred: Predictions, plans: EgoPlans, plan: int, plan_time_offset: float = 0.0
) -> tuple[float, float]:
    """``(start, end)`` s on the prediction clock: where plan ``plan`` is checked (empty if start > end)."""
    start = max(0.0, float(plans.start_time[plan]) + plan_time_offset)
    end = min(float(pred.horizon), float(plans.end_time[plan]) + plan_time_offset)
    return start, end


def slot_interval(pred: Predictions, actor: int, mode: int) -> tuple[float, float]:
    """``(start, end)`` s: the part of slot (actor, mode)'s validity inside ``[0, T]``."""
    return max(0.0, float(pred.start_time[actor, mode])), min(
        float(pred.horizon), float(pred.end_time[actor, mode])
    )


def pair_interval(
    pred: Predictions,
    plans: EgoPlans,
    plan: int,
    actor: int | None,
    mode: int = 0,
    plan_time_offset: float = 0.0,
) -> tuple[float, float] | None:
    """``(start, end)`` s where plan and slot are both checked (``actor=None``: static); None if never."""
    a, b = plan_interval(pred, plans, plan, plan_time_offset)
    if actor is not None:
        c, d = slot_interval(pred, actor, mode)
        a, b = max(a, c), min(b, d)
    return (a, b) if a <= b else None


def plan_box_corners(plans: EgoPlans, plan: int, t: ArrayLike, plan_time_offset: float = 0.0) -> NDArrayFloat:
    """``(n, 4, 2)`` world corners (m) of plan ``plan``'s ego box at ``t (n,)`` s on the prediction clock.

    Via :meth:`EgoPlans.box_pose` at plan-clock times ``t - plan_time_offset``; counter-clockwise from
    front-left.
    """
    times = np.atleast_1d(np.asarray(t, dtype=np.float64)) - plan_time_offset
    return box_corners(plans.box_pose(plan, times), plans.extent[plan])


def slot_pose(pred: Predictions, actor: int, mode: int, t: ArrayLike) -> tuple[NDArrayFloat, NDArrayBool]:
    """Pose of an actor slot: ``(n, 3)`` [x, y, yaw] and ``(n,)`` whether the heading is defined.

    Polynomial slots evaluate ``[c_x, c_y, s, c]`` and take ``atan2(s, c)`` (yaw 0 where ``|(s, c)| < 1e-9``);
    waypoint slots use :meth:`Predictions.pose`. ``t`` in seconds inside the slot's validity interval.
    """
    times = np.atleast_1d(np.asarray(t, dtype=np.float64))
    traj = pred.trajectory(actor, mode)
    if pred.kind[actor, mode] == WAYPOINTS:
        return np.asarray(traj.pose(times), dtype=np.float64), np.ones(times.shape[0], dtype=bool)
    vals = traj.values(times)
    norm = np.hypot(vals[:, 2], vals[:, 3])
    defined = norm >= HEADING_NORM_MIN
    yaw = np.where(defined, np.arctan2(vals[:, 2], vals[:, 3]), 0.0)
    return np.stack([vals[:, 0], vals[:, 1], yaw], axis=-1), np.asarray(defined)


def slot_box_corners(pred: Predictions, actor: int, mode: int, t: ArrayLike) -> NDArrayFloat:
    """``(n, 4, 2)`` world corners (m) of the box ``pred.extent[actor]`` at the slot pose (see slot_pose)."""
    pose, _ = slot_pose(pred, actor, mode, t)
    return box_corners(pose, pred.extent[actor])


def _pieces(shape: Shape) -> list[tuple[NDArrayFloat, float]]:
    return [(np.asarray(core, dtype=np.float64), float(radius)) for core, radius in shape.pieces()]


def _place(core: NDArrayFloat, pose: NDArrayFloat) -> NDArrayFloat:
    """Body-frame vertices ``(k, 2)`` at poses ``(n, 3)`` -> ``(n, k, 2)``."""
    cos, sin = np.cos(pose[:, 2])[:, None], np.sin(pose[:, 2])[:, None]
    x = pose[:, 0, None] + cos * core[:, 0] - sin * core[:, 1]
    y = pose[:, 1, None] + sin * core[:, 0] + cos * core[:, 1]
    return np.stack([x, y], axis=-1)


def _rect_corners(centre: NDArrayFloat, rect: NDArrayFloat) -> NDArrayFloat:
    """``(n, 4, 2)`` corners of rectangles ``rect (n, 4) = (qx, qy, cos, sin)`` (half sides along the frame)
    centred at ``centre (n, 2)``, counter-clockwise."""
    qx, qy, c, s = rect[:, 0, None], rect[:, 1, None], rect[:, 2, None], rect[:, 3, None]
    sx, sy = _CORNER_SIGNS[:, 0], _CORNER_SIGNS[:, 1]
    x = centre[:, 0, None] + sx * qx * c - sy * qy * s
    y = centre[:, 1, None] + sx * qx * s + sy * qy * c
    return np.stack([x, y], axis=-1)


def _grown_separation(
    ego: NDArrayFloat, core: NDArrayFloat, radius: float, rect: NDArrayFloat
) -> NDArrayFloat:
    """Signed separation of ego boxes ``(n, 4, 2)`` and ``(placed core ⊕ rect) ⊕ disc(radius)``.

    ``core (n, k, 2)`` is the placed convex core (k = 1: a point). The Minkowski sum's edge normals are
    those of the core and of the rectangle, and its projection on any axis is the sum of theirs, so a
    separating-axis test over the normals of the ego, the core and the rectangle decides overlap exactly
    (the largest gap, minus the penetration depth when negative); a positive separation is the shapely
    distance to the convex hull of the sums.
    """
    import shapely

    n, k = core.shape[:2]
    sums = (core[:, :, None, :] + (_rect_corners(np.zeros((n, 2)), rect))[:, None, :, :]).reshape(n, 4 * k, 2)
    axes = [_edge_normals(ego)[0], _edge_normals(_rect_corners(np.zeros((n, 2)), rect))[0]]
    if k >= 3:
        axes.append(_edge_normals(core)[0])
    normals = np.concatenate(axes, axis=1)  # (n, m, 2)
    pe = np.einsum("nmk,nvk->nmv", normals, ego)
    ps = np.einsum("nmk,nvk->nmv", normals, sums)
    gap = np.maximum(ps.min(axis=-1) - pe.max(axis=-1), pe.min(axis=-1) - ps.max(axis=-1)).max(axis=-1)
    out = gap - radius
    apart = gap > 0.0
    if apart.any():
        hulls = shapely.convex_hull(shapely.multipoints(sums[apart]))
        out[apart] = shapely.distance(shapely.polygons(ego[apart]), hulls) - radius
    return np.asarray(out)


def _shape_separation(
    ego: NDArrayFloat,
    shape: Shape,
    pose: NDArrayFloat,
    defined: NDArrayBool,
    rect: NDArrayFloat | None = None,
) -> NDArrayFloat:
    """Exact signed separation (numpy) of ego boxes ``(n, 4, 2)`` and a shape at poses ``(n, 3)``, grown by
    the confidence rectangles ``rect (n, 4)`` when given (see :func:`_grown_separation`)."""
    if rect is not None:
        sep = np.full(ego.shape[0], np.inf)
        for core, radius in _pieces(shape):
            sep = np.minimum(sep, _grown_separation(ego, _place(core, pose), radius, rect))
        if not defined.all():
            disc = _grown_separation(ego, pose[:, None, :2], bounding_radius(shape), rect)
            sep = np.where(defined, sep, disc)
        return sep
    sep = np.full(ego.shape[0], np.inf)
    for core, radius in _pieces(shape):
        verts = _place(core, pose)
        if core.shape[0] == 1:
            d = point_polygon_signed_distance(verts[:, 0], ego) - radius
        elif core.shape[0] >= 3:
            d = signed_distance(ego, verts) - radius
        else:  # pragma: no cover - shapes never make 2-vertex pieces
            raise ValueError("two-vertex pieces are not supported")
        sep = np.minimum(sep, d)
    if not defined.all():
        disc = point_polygon_signed_distance(pose[:, :2], ego) - bounding_radius(shape)
        sep = np.where(defined, sep, disc)
    return sep


def _shapely_shape_distance(
    ego: NDArrayFloat, shape: Shape, pose: NDArrayFloat, defined: NDArrayBool
) -> NDArrayFloat:
    """Shapely distance (>= -radius; 0 inside) of ego boxes ``(n, 4, 2)`` and a shape at poses ``(n, 3)``."""
    import shapely

    egos = shapely.polygons(ego)
    out = np.full(ego.shape[0], np.inf)
    for core, radius in _pieces(shape):
        verts = _place(core, pose)
        geoms = shapely.points(verts[:, 0]) if core.shape[0] == 1 else shapely.polygons(verts)
        out = np.minimum(out, shapely.distance(egos, geoms) - radius)
    if not defined.all():
        disc = shapely.distance(egos, shapely.points(pose[:, :2])) - bounding_radius(shape)
        out = np.where(defined, out, disc)
    return out


_TRIANGLES: dict[bytes, NDArrayFloat] = {}


def static_triangles(polygon: Any) -> NDArrayFloat:
    """``(T, 3, 2)`` shapely's constrained Delaunay triangles of a (Multi)Polygon: an exact partition of it.

    Independent of :func:`polycheck.static.convex_pieces` (which merges such triangles into larger pieces).
    """
    import shapely

    key = shapely.to_wkb(polygon)
    if key not in _TRIANGLES:
        parts = list(shapely.get_parts(polygon))
        tris = [
            np.asarray(t.exterior.coords, dtype=np.float64)[:3]
            for part in parts
            for t in shapely.get_parts(shapely.constrained_delaunay_triangles(part))
        ]
        _TRIANGLES[key] = np.stack(tris)
    return _TRIANGLES[key]


def _static_separation(ego: NDArrayFloat, polygon: Any) -> NDArrayFloat:
    """Signed separation (m) of ego boxes ``(n, 4, 2)`` and a shapely polygon (convex or not, holes allowed).

    The minimum over its constrained Delaunay triangles of the exact signed distance: the exact distance
    when apart (the union's distance is the least piece distance), and when overlapping minus the largest
    penetration depth into one triangle (negative exactly when the closed sets meet; its size is used only
    against :data:`AMBIGUITY_M`).
    """
    tris = static_triangles(polygon)
    out: NDArrayFloat = signed_distance(ego[:, None], tris[None]).min(axis=1)
    return out


def _static_polygons(static: Any) -> list[Any]:
    if static is None:
        return []
    polygons = getattr(static, "polygons", static)
    return list(polygons)


def separation(
    pred: Predictions,
    plans: EgoPlans,
    plan: int,
    t: ArrayLike,
    actor: int | None = None,
    mode: int = 0,
    *,
    static: Any = None,
    margin: float = 0.0,
    plan_time_offset: float = 0.0,
    confidence: float | None = None,
) -> NDArrayFloat:
    """Signed separation (m) of a plan's box and one slot's shape (or a static polygon), minus ``2 margin``.

    Args:
        pred: the predictions.
        plans: the ego plans.
        plan: plan index.
        t: ``(n,)`` seconds on the prediction clock, inside :func:`pair_interval`.
        actor: the slot's actor; None with ``static`` a shapely polygon (world frame) for a static obstacle.
        mode: the slot's mode.
        static: the static polygon when ``actor`` is None.
        margin: metres each shape is grown by.
        plan_time_offset: plan clock minus prediction clock (s).
        confidence: alpha of the confidence region the actor's footprint is grown by (None: off).

    Returns:
        ``(n,)`` metres: <= 0 means contact (touching counts). Actor shapes: exact (numpy SAT, penetration
        depth when overlapping, point–polygon distances for discs); static polygons: the same over their
        constrained Delaunay triangles (:func:`static_triangles`).
    """
    times = np.atleast_1d(np.asarray(t, dtype=np.float64))
    ego = plan_box_corners(plans, plan, times, plan_time_offset)
    if actor is None:
        if static is None:
            raise ValueError("separation: give an actor index or a static polygon")
        return _static_separation(ego, static) - 2.0 * margin
    pose, defined = slot_pose(pred, actor, mode, times)
    rect = confidence_rect(pred, actor, mode, times, confidence)
    return _shape_separation(ego, pred.shapes[actor], pose, defined, rect) - 2.0 * margin


def confidence_rect(
    pred: Predictions, actor: int, mode: int, t: ArrayLike, confidence: float | None
) -> NDArrayFloat | None:
    """``(n, 4)`` confidence rectangles ``(q_x, q_y, cos, sin)`` of a slot at ``t``: half sides
    ``q = -b(t) ln(1 - confidence)`` along the actor's scale frame; None without ``confidence``."""
    if confidence is None:
        return None
    times = np.atleast_1d(np.asarray(t, dtype=np.float64))
    kappa = -math.log1p(-float(confidence))
    if pred.kind[actor, mode] == WAYPOINTS:
        sc = pred.waypoint_scales(actor, mode)
        if sc is None:
            raise ValueError(f"slot ({actor}, {mode}) has no scales")
        wt = pred.trajectory(actor, mode).times
        b = np.stack([np.interp(times, wt, sc[:, c]) for c in range(2)], axis=-1)
    else:
        traj = pred.trajectory(actor, mode)
        if traj.log_scale is None:
            raise ValueError(f"slot ({actor}, {mode}) has no scales")
        b = np.asarray(traj.scale(times))[:, :2]
    phi = float(pred.scale_frame[actor])
    out = np.empty((times.shape[0], 4))
    out[:, :2] = kappa * b
    out[:, 2], out[:, 3] = math.cos(phi), math.sin(phi)
    return out


# -- dense sampling -------------------------------------------------------------------------------------
@dataclass
class DenseResult:
    """First contacts and clearances of :func:`dense_check` at the given instants (prediction clock, s).

    Attributes:
        times: ``(n,)`` the instants.
        collides: ``(P,)``.
        first_time: ``(P,)`` earliest contact instant (NaN if none).
        actor, mode: ``(P,)`` the pair attaining it (ties: lowest actor, then mode; -1 if none or static).
        static: ``(P,)`` static obstacle of the earliest contact (-1 otherwise; actors win ties).
        pair_first_time: ``(P, A)``; pair_mode_first_time: ``(P, A, M)``; static_first_time: ``(P, S)``.
        clearance: ``(P,)`` m, minimum over the checked instants and participating slots / obstacles of the
            distance between the margin-grown shapes; 0 on contact; +inf when nothing is checked.
        pair_mode_ambiguous: ``(P, A, M)`` an instant up to the pair's first contact (all instants if
            none) has ``|separation| <= AMBIGUITY_M``; pair_ambiguous ``(P, A)``, static_ambiguous
            ``(P, S)``, and plan_ambiguous ``(P,)`` likewise up to the pair's / plan's first contact.
        first_ambiguous_time: ``(P, A, M)`` earliest ambiguous instant (inf if none).
    """

    times: NDArrayFloat
    collides: NDArrayBool
    first_time: NDArrayFloat
    actor: NDArrayInt
    mode: NDArrayInt
    static: NDArrayInt
    pair_first_time: NDArrayFloat
    pair_mode_first_time: NDArrayFloat
    static_first_time: NDArrayFloat
    clearance: NDArrayFloat
    pair_mode_ambiguous: NDArrayBool
    pair_ambiguous: NDArrayBool
    static_ambiguous: NDArrayBool
    plan_ambiguous: NDArrayBool
    first_ambiguous_time: NDArrayFloat


def _in_interval(times: NDArrayFloat, interval: tuple[float, float] | None) -> NDArrayBool:
    if interval is None:
        return np.zeros(times.shape[0], dtype=bool)
    return np.asarray((times >= interval[0]) & (times <= interval[1]))


def dense_check(
    pred: Predictions,
    plans: EgoPlans,
    times: ArrayLike,
    margin: float = 0.0,
    min_probability: float = 0.0,
    plan_time_offset: float = 0.0,
    static: Any = None,
    geometry: str = "auto",
    clearance: bool = True,
) -> DenseResult:
    """Brute-force discrete check at exactly the given instants.

    Every participating (plan, slot) pair is evaluated at every instant where both are checked and their
    bounding discs meet (elsewhere there can be no contact); the clearance of a plan without contact then
    evaluates the remaining instants in order of their disc lower bound until none can beat the best.
    Verdicts and distances: boxes by the exact numpy SAT / polygon distance, circles, polygons and compound
    shapes by shapely distances, static obstacles by shapely (``geometry="auto"``); ``"shapely"`` uses
    shapely for boxes too, ``"exact"`` numpy for every actor shape. Ambiguity is flagged from both the numpy
    and the shapely value.

    Args:
        pred: the predictions.
        plans: the ego plans.
        times: ``(n,)`` seconds on the prediction clock.
        margin: metres each shape is grown by (contact iff distance <= 2 margin).
        min_probability: modes take part iff prob > 0 and prob >= it.
        plan_time_offset: plan clock minus prediction clock (s).
        static: shapely polygons (world frame) or a :class:`polycheck.static.StaticObstacles`.
        geometry: "auto", "shapely" or "exact".
        clearance: compute the clearance of plans without contact (NaN otherwise).

    Returns:
        :class:`DenseResult`.
    """
    import shapely

    if geometry not in ("auto", "shapely", "exact"):
        raise ValueError(f"geometry = {geometry!r}: expected 'auto', 'shapely' or 'exact'")
    t = np.atleast_1d(np.asarray(times, dtype=np.float64))
    n_times = t.shape[0]
    n_plans, n_actors, n_modes = plans.n_plans, pred.n_actors, pred.n_modes
    polygons = _static_polygons(static)
    n_static = len(polygons)
    part = np.asarray(pred.participating(min_probability))
    inf = np.inf
    pm_first = np.full((n_plans, n_actors, n_modes), inf)
    pm_amb_t = np.full((n_plans, n_actors, n_modes), inf)
    st_first = np.full((n_plans, n_static), inf)
    st_amb_t = np.full((n_plans, n_static), inf)
    clear = np.full(n_plans, inf)

    # slots: poses at every instant they are checked
    keys = [(a, m) for a in range(n_actors) for m in range(n_modes) if part[a, m]]
    n_slots = len(keys)
    smask = np.zeros((n_slots, n_times), dtype=bool)
    spose = np.zeros((n_slots, n_times, 3))
    sdefined = np.ones((n_slots, n_times), dtype=bool)
    srho = np.array([bounding_radius(pred.shapes[a]) for a, _ in keys])
    for j, (a, m) in enumerate(keys):
        smask[j] = _in_interval(t, slot_interval(pred, a, m))
        if smask[j].any():
            spose[j, smask[j]], sdefined[j, smask[j]] = slot_pose(pred, a, m, t[smask[j]])

    def evaluate(j: int, ego: NDArrayFloat, idx: NDArrayInt) -> tuple[NDArrayFloat, NDArrayBool]:
        a = keys[j][0]
        shape = pred.shapes[a]
        exact = _shape_separation(ego, shape, spose[j, idx], sdefined[j, idx]) - 2.0 * margin
        if geometry == "shapely" or (geometry == "auto" and not isinstance(shape, Box)):
            dist = _shapely_shape_distance(ego, shape, spose[j, idx], sdefined[j, idx]) - 2.0 * margin
            sep = np.where(dist > 0.0, dist, np.minimum(exact, 0.0))
            return sep, (np.abs(exact) <= AMBIGUITY_M) | (np.abs(dist) <= AMBIGUITY_M)
        return exact, np.abs(exact) <= AMBIGUITY_M

    for p in range(n_plans):
        pmask = _in_interval(t, plan_interval(pred, plans, p, plan_time_offset))
        if not pmask.any():
            continue
        ego_all = np.zeros((n_times, 4, 2))
        ego_all[pmask] = plan_box_corners(plans, p, t[pmask], plan_time_offset)
        centre = ego_all.mean(axis=1)
        rho_e = 0.5 * float(np.hypot(*plans.extent[p]))
        best = inf
        for i, polygon in enumerate(polygons):
            idx = np.flatnonzero(pmask)
            exact = _static_separation(ego_all[idx], polygon) - 2.0 * margin
            dist = np.asarray(shapely.distance(shapely.polygons(ego_all[idx]), polygon)) - 2.0 * margin
            sep = np.where(dist > 0.0, dist, np.minimum(exact, 0.0))
            amb = (np.abs(exact) <= AMBIGUITY_M) | (np.abs(dist) <= AMBIGUITY_M)
            _record(sep, t[idx], st_first, st_amb_t, (p, i), amb)
            best = min(best, max(float(sep.min()), 0.0))
        mask = smask & pmask
        dx = centre[None, :, 0] - spose[..., 0]
        dy = centre[None, :, 1] - spose[..., 1]
        reach = np.maximum(rho_e + srho + 2.0 * margin + 2.0 * AMBIGUITY_M, 0.0)[:, None]
        near = mask & (dx * dx + dy * dy <= reach * reach)
        for row in np.flatnonzero(near.any(axis=1)):
            idx = np.flatnonzero(near[row])
            sep, amb = evaluate(int(row), ego_all[idx], idx)
            a, m = keys[row]
            _record(sep, t[idx], pm_first, pm_amb_t, (p, a, m), amb)
            best = min(best, max(float(sep.min()), 0.0))
        if np.isfinite(pm_first[p]).any() or np.isfinite(st_first[p]).any():
            clear[p] = 0.0
            continue
        if not clearance:
            clear[p] = np.nan
            continue
        # clearance: the other instants in order of their lower bound, while one can beat the best
        lb = np.where(mask, np.hypot(dx, dy) - rho_e - srho[:, None] - 2.0 * margin, inf)
        rest = np.flatnonzero((~near & np.isfinite(lb)).ravel())
        order = rest[np.argsort(lb.ravel()[rest])]
        pos = 0
        while pos < order.size and lb.ravel()[order[pos]] < best:
            chunk = order[pos : pos + 256]
            chunk = chunk[lb.ravel()[chunk] < best]
            pos += 256
            slot_of, time_of = np.divmod(chunk, n_times)
            for j in np.unique(slot_of):
                idx = time_of[slot_of == j]
                sep, _ = evaluate(int(j), ego_all[idx], idx)
                best = min(best, max(float(sep.min()), 0.0))
        clear[p] = best

    def nan_inf(x: NDArrayFloat) -> NDArrayFloat:
        return np.where(np.isfinite(x), x, np.nan)

    pair_first = pm_first.min(axis=2, initial=inf)
    first = np.full(n_plans, inf)
    actor = np.full(n_plans, -1, dtype=np.int64)
    mode = np.full(n_plans, -1, dtype=np.int64)
    static_idx = np.full(n_plans, -1, dtype=np.int64)
    for p in range(n_plans):
        for a in range(n_actors):
            for m in range(n_modes):
                if pm_first[p, a, m] < first[p]:
                    first[p], actor[p], mode[p] = pm_first[p, a, m], a, m
        for i in range(n_static):
            if st_first[p, i] < first[p]:
                first[p], actor[p], mode[p], static_idx[p] = st_first[p, i], -1, -1, i
    collides = np.isfinite(first)
    pm_amb = np.where(np.isfinite(pm_first), pm_amb_t <= pm_first, np.isfinite(pm_amb_t))
    pair_amb_t = pm_amb_t.min(axis=2, initial=inf)
    pair_amb = np.where(np.isfinite(pair_first), pair_amb_t <= pair_first, np.isfinite(pair_amb_t))
    st_amb = np.where(np.isfinite(st_first), st_amb_t <= st_first, np.isfinite(st_amb_t))
    plan_amb_t = np.minimum(
        pm_amb_t.reshape(n_plans, -1).min(axis=1, initial=inf), st_amb_t.min(axis=1, initial=inf)
    )
    plan_amb = np.where(collides, plan_amb_t <= first, np.isfinite(plan_amb_t))
    return DenseResult(
        times=t,
        collides=collides,
        first_time=nan_inf(first),
        actor=actor,
        mode=mode,
        static=static_idx,
        pair_first_time=nan_inf(pair_first),
        pair_mode_first_time=nan_inf(pm_first),
        static_first_time=nan_inf(st_first),
        clearance=clear,
        pair_mode_ambiguous=np.asarray(pm_amb),
        pair_ambiguous=np.asarray(pair_amb),
        static_ambiguous=np.asarray(st_amb),
        plan_ambiguous=np.asarray(plan_amb),
        first_ambiguous_time=pm_amb_t,
    )


def _record(
    sep: NDArrayFloat,
    times: NDArrayFloat,
    first: NDArrayFloat,
    amb_t: NDArrayFloat,
    index: tuple[int, ...],
    ambiguous: NDArrayBool | None = None,
) -> None:
    """Fold one pair's separations at ``times`` into the first-contact and ambiguity tables."""
    if sep.size == 0:
        return
    hits = np.flatnonzero(sep <= 0.0)
    if hits.size:
        first[index] = min(first[index], float(times[hits[0]]))
    amb = np.abs(sep) <= AMBIGUITY_M if ambiguous is None else ambiguous
    if amb.any():
        amb_t[index] = min(amb_t[index], float(times[np.flatnonzero(amb)[0]]))


# -- continuous-time truth ------------------------------------------------------------------------------
def _grid(a: float, b: float, rate_hz: float) -> NDArrayFloat:
    n = max(2, math.ceil((b - a) * rate_hz) + 1)
    return np.asarray(np.linspace(a, b, n)) if b > a else np.array([a])


def _disc_bounds(
    pred: Predictions,
    plans: EgoPlans,
    plan: int,
    actor: int | None,
    mode: int,
    t: NDArrayFloat,
    margin: float,
    plan_time_offset: float,
    static: Any = None,
    confidence: float | None = None,
) -> tuple[NDArrayFloat, NDArrayFloat]:
    """``(lower, upper)`` bounds ``(n,)`` on :func:`separation` from the bounding discs of the two shapes
    (the actor's grown by its confidence rectangle's half diagonal)."""
    ego = plan_box_corners(plans, plan, t, plan_time_offset).mean(axis=1)
    if actor is None:
        tris = static_triangles(static)
        points = tris.reshape(-1, 2)
        centre_xy = 0.5 * (points.min(axis=0) + points.max(axis=0))
        radius = float(np.hypot(*(points - centre_xy).T).max())
        centre = np.hypot(ego[:, 0] - centre_xy[0], ego[:, 1] - centre_xy[1])
        reach = 0.5 * float(np.hypot(*plans.extent[plan])) + radius
        # the upper bound must hold for a point of the polygon: the farthest vertex is within the disc
        return centre - reach - 2.0 * margin, centre + reach - 2.0 * margin
    pose, _ = slot_pose(pred, actor, mode, t)
    centre = np.hypot(ego[:, 0] - pose[:, 0], ego[:, 1] - pose[:, 1])
    grow: NDArrayFloat = np.full(centre.shape, 0.5 * float(np.hypot(*plans.extent[plan])))
    grow += bounding_radius(pred.shapes[actor])
    rect = confidence_rect(pred, actor, mode, t, confidence)
    if rect is not None:
        grow += np.hypot(rect[:, 0], rect[:, 1])
    return centre - grow - 2.0 * margin, centre + grow - 2.0 * margin


def _separation_function(
    pred: Predictions,
    plans: EgoPlans,
    plan: int,
    actor: int | None,
    mode: int,
    static: Any,
    margin: float,
    plan_time_offset: float,
    confidence: float | None = None,
) -> Callable[[NDArrayFloat], NDArrayFloat]:
    def f(t: NDArrayFloat) -> NDArrayFloat:
        return separation(
            pred,
            plans,
            plan,
            t,
            actor,
            mode,
            static=static,
            margin=margin,
            plan_time_offset=plan_time_offset,
            confidence=confidence,
        )

    return f


def true_first_contact(
    pred: Predictions,
    plans: EgoPlans,
    plan: int,
    actor: int | None,
    mode: int = 0,
    *,
    static: Any = None,
    margin: float = 0.0,
    plan_time_offset: float = 0.0,
    t_from: float | None = None,
    t_to: float | None = None,
    rate_hz: float = REFERENCE_RATE_HZ,
    resolution: float = BISECTION_S,
    confidence: float | None = None,
) -> float:
    """First contact (s) of one pair: the first sampled sign change of :func:`separation`, bisected.

    The pair's checked interval (optionally clipped to ``[t_from, t_to]``) is sampled at ``rate_hz``; the
    first sample with separation <= 0 is located, and the sign change between it and the previous sample
    narrowed (31 samples a round) until the bracket is shorter than ``resolution``. Returns the bracket's
    right end (a contact instant), the interval start if the pair is in contact there, NaN if no sample is
    in contact (a contact shorter than the sampling step can be missed: the sampling, not the bisection,
    limits the reference).

    Args:
        pred: the predictions.
        plans: the ego plans.
        plan: plan index.
        actor: the slot's actor (None: the static polygon ``static``).
        mode: the slot's mode.
        static: a shapely polygon when ``actor`` is None.
        margin: metres each shape is grown by.
        plan_time_offset: plan clock minus prediction clock (s).
        t_from: optional start (s) clipping the interval.
        t_to: optional end (s) clipping the interval.
        rate_hz: sampling rate.
        resolution: bisection bracket (s).
        confidence: grow the actor by its confidence region (alpha; None: off).
    """
    interval = pair_interval(pred, plans, plan, actor, mode, plan_time_offset)
    if interval is None:
        return math.nan
    a, b = interval
    if t_from is not None:
        a = max(a, t_from)
    if t_to is not None:
        b = min(b, t_to)
    if a > b:
        return math.nan
    f = _separation_function(pred, plans, plan, actor, mode, static, margin, plan_time_offset, confidence)
    grid = _grid(a, b, rate_hz)
    candidates = np.arange(grid.shape[0])
    if actor is not None or static is not None:  # bounding discs first: a contact needs them to meet
        lb, _ = _disc_bounds(
            pred, plans, plan, actor, mode, grid, margin, plan_time_offset, static, confidence
        )
        candidates = np.flatnonzero(lb <= 0.0)
    if candidates.size == 0:
        return math.nan
    sep = np.full(grid.shape[0], np.inf)
    sep[candidates] = f(grid[candidates])
    hits = np.flatnonzero(sep <= 0.0)
    if hits.size == 0:
        return math.nan
    i = int(hits[0])
    if i == 0:
        return float(grid[0])
    lo, hi = float(grid[i - 1]), float(grid[i])
    while hi - lo > resolution:  # 31 samples per round: the first in contact ends the new bracket
        pts = np.linspace(lo, hi, 33)
        inside = np.flatnonzero(f(pts[1:-1]) <= 0.0)
        if inside.size:
            k = int(inside[0]) + 1
            lo, hi = float(pts[k - 1]), float(pts[k])
        else:
            lo = float(pts[-2])
    return hi


def true_min_distance(
    pred: Predictions,
    plans: EgoPlans,
    plan: int,
    actor: int | None,
    mode: int = 0,
    *,
    t_from: float,
    t_to: float,
    static: Any = None,
    margin: float = 0.0,
    plan_time_offset: float = 0.0,
    rate_hz: float = REFERENCE_RATE_HZ,
    confidence: float | None = None,
) -> tuple[float, float]:
    """Minimum of :func:`separation` over ``[t_from, t_to]`` ∩ the pair's interval: ``(value m, at s)``.

    Sampled at ``rate_hz`` (at least 3 samples), then refined by zooming: four rounds of 201 samples on the
    bracket around the best sample. Negative values are overlaps (minus the penetration depth). Returns
    ``(inf, nan)`` if the interval is empty.
    """
    interval = pair_interval(pred, plans, plan, actor, mode, plan_time_offset)
    if interval is None:
        return math.inf, math.nan
    a, b = max(interval[0], t_from), min(interval[1], t_to)
    if a > b:
        return math.inf, math.nan
    f = _separation_function(pred, plans, plan, actor, mode, static, margin, plan_time_offset, confidence)
    grid = _grid(a, b, rate_hz)
    if grid.shape[0] < 3 and b > a:
        grid = np.linspace(a, b, 3)
    if actor is None and static is None:
        values = f(grid)
    else:  # exact separations only where the bounding discs could beat the best upper bound
        lb, ub = _disc_bounds(
            pred, plans, plan, actor, mode, grid, margin, plan_time_offset, static, confidence
        )
        values = lb.copy()
        idx = np.flatnonzero(lb <= float(ub.min()))
        values[idx] = f(grid[idx])
    k = int(np.argmin(values))
    best, at = float(values[k]), float(grid[k])
    step = float(grid[1] - grid[0]) if grid.shape[0] > 1 else 0.0
    for _ in range(4):
        if step <= 0.0:
            break
        lo, hi = max(a, at - step), min(b, at + step)
        fine = np.linspace(lo, hi, 201)
        vals = f(fine)
        k = int(np.argmin(vals))
        if float(vals[k]) < best:
            best, at = float(vals[k]), float(fine[k])
        step = float(fine[1] - fine[0])
    return best, at


def relative_speed(
    pred: Predictions,
    plans: EgoPlans,
    plan: int,
    actor: int | None,
    mode: int = 0,
    *,
    t_from: float,
    t_to: float,
    plan_time_offset: float = 0.0,
    rate_hz: float = REFERENCE_RATE_HZ,
) -> float:
    """Estimate (m/s) the largest relative speed of any two points of the plan's box and the slot's shape.

    Over ``[t_from, t_to]``: ``|v_e - v_s| + |omega_e| rho_e + |omega_s| rho_s`` by finite differences of the
    reference-point poses (``rho``: distance of the farthest shape point from the reference point).
    """
    interval = pair_interval(pred, plans, plan, actor, mode, plan_time_offset)
    if interval is None:
        return 0.0
    a, b = max(interval[0], t_from), min(interval[1], t_to)
    if not b > a:
        return 0.0
    grid = np.linspace(a, b, max(3, math.ceil((b - a) * rate_hz) + 1))
    ego = plans.pose(plan, grid - plan_time_offset)
    ego[:, 2] = np.unwrap(ego[:, 2])
    off = float(plans.ref_offset[plan])
    half_l, half_w = (float(v) / 2 for v in plans.extent[plan])
    rho_e = math.hypot(abs(off) + half_l, half_w)
    dt = np.diff(grid)
    v_e = np.diff(ego, axis=0) / dt[:, None]
    if actor is None:
        v_s = np.zeros_like(v_e)
        rho_s = 0.0
    else:
        pose, _ = slot_pose(pred, actor, mode, grid)
        pose[:, 2] = np.unwrap(pose[:, 2])
        v_s = np.diff(pose, axis=0) / dt[:, None]
        rho_s = bounding_radius(pred.shapes[actor])
    speed = (
        np.hypot(v_e[:, 0] - v_s[:, 0], v_e[:, 1] - v_s[:, 1])
        + np.abs(v_e[:, 2]) * rho_e
        + np.abs(v_s[:, 2]) * rho_s
    )
    return float(speed.max())


# -- collision probability -------------------------------------------------------------------------------
def slot_scales(pred: Predictions, actor: int, mode: int, t: float) -> NDArrayFloat:
    """``(2,)`` Laplace scales (m) of the slot's c_x, c_y along its scale frame at ``t`` (s)."""
    if pred.kind[actor, mode] == WAYPOINTS:
        sc = pred.waypoint_scales(actor, mode)
        if sc is None:
            raise ValueError(f"slot ({actor}, {mode}) has no scales")
        times = pred.trajectory(actor, mode).times
        return np.array([np.interp(t, times, sc[:, c]) for c in range(2)])
    traj = pred.trajectory(actor, mode)
    if traj.log_scale is None:
        raise ValueError(f"slot ({actor}, {mode}) has no scales")
    return np.asarray(traj.scale([t])[0, :2], dtype=np.float64)


def monte_carlo_probability(
    pred: Predictions,
    plans: EgoPlans,
    plan: int,
    actor: int,
    mode: int,
    t: float,
    *,
    margin: float = 0.0,
    plan_time_offset: float = 0.0,
    samples: int = 200_000,
    rng: np.random.Generator | None = None,
) -> float:
    """Monte Carlo P(contact at ``t``) of a plan and a slot whose centre is Laplace-distributed.

    The actor's centre is ``mu + X u + Y v`` with independent ``X ~ Laplace(0, b_x)``, ``Y ~ Laplace(0, b_y)``
    along its scale frame ``(u, v)``, heading at its mean; contact iff the centre lies in the Minkowski region
    of the ego box and the actor's convex pieces (each grown by its radius) within ``2 margin``, i.e. the
    union over pieces (the kernel integrates each piece and keeps the largest: equal for one-piece shapes).
    """
    generator = np.random.default_rng() if rng is None else rng
    pose, _ = slot_pose(pred, actor, mode, [t])
    b = slot_scales(pred, actor, mode, t)
    phi = float(pred.scale_frame[actor])
    u = np.array([math.cos(phi), math.sin(phi)])
    v = np.array([-math.sin(phi), math.cos(phi)])
    centre = pose[0, :2] + generator.laplace(0.0, b[0], samples)[:, None] * u
    centre = centre + generator.laplace(0.0, b[1], samples)[:, None] * v
    ego = plan_box_corners(plans, plan, [t], plan_time_offset)[0]
    cos, sin = math.cos(pose[0, 2]), math.sin(pose[0, 2])
    rot = np.array([[cos, -sin], [sin, cos]])
    hit = np.zeros(samples, dtype=bool)
    from polycheck.shapes import convex_hull_ccw

    for core, radius in _pieces(pred.shapes[actor]):
        body = core @ rot.T
        region = convex_hull_ccw((ego[:, None, :] - body[None, :, :]).reshape(-1, 2))
        normals, valid = _edge_normals(region)
        normals = normals[valid]
        gap = (centre @ normals.T - (region @ normals.T).max(axis=0)).max(axis=1)  # <= distance; > 0 outside
        reach = radius + 2.0 * margin
        near = (gap > 0.0) & (gap <= reach)
        hit |= gap <= 0.0
        if near.any():
            hit[near] |= point_polygon_signed_distance(centre[near], region) <= reach
    return float(hit.mean())


# -- audits: the kernel's contract, checked against the references --------------------------------------
#: The contract's near-miss bound: 10 cm at 60 m/s relative speed with tol = 1 ms, scaled linearly in both.
NEAR_MISS_M: Final = 0.10


def near_miss_bound(speed: float, tol: float) -> float:
    """Largest true distance (m) of a reported near miss at relative speed ``speed`` (m/s) and ``tol`` (s)."""
    return NEAR_MISS_M * (speed / 60.0) * (tol / 1e-3)


def _nan_equal(a: NDArrayFloat, b: NDArrayFloat) -> bool:
    return bool(np.array_equal(np.nan_to_num(a, nan=-1.0), np.nan_to_num(b, nan=-1.0)))


def compare_discrete(result: Any, ref: DenseResult) -> list[str]:
    """Differences between a discrete :class:`~polycheck.checking.CheckResult` and :func:`dense_check`.

    Only unambiguous entries are compared (``ref.*_ambiguous`` False): per (plan, actor, mode) first
    contact (when ``result.pair_mode_first_time`` is given), per (plan, actor), and per plan ``collides``,
    ``first_time``, ``actor``, ``mode`` and ``static``. Returns human-readable mismatches (empty: identical).
    """
    out: list[str] = []

    def diff(name: str, got: NDArrayFloat, want: NDArrayFloat, ok: NDArrayBool) -> None:
        bad = ok & ~((got == want) | (np.isnan(got) & np.isnan(want)))
        for index in np.argwhere(bad)[:5]:
            key = tuple(int(i) for i in index)
            out.append(f"{name}{list(key)}: got {got[key]}, reference {want[key]}")

    if result.pair_mode_first_time is not None:
        diff(
            "pair_mode_first_time",
            result.pair_mode_first_time,
            ref.pair_mode_first_time,
            ~ref.pair_mode_ambiguous,
        )
    diff("pair_first_time", result.pair_first_time, ref.pair_first_time, ~ref.pair_ambiguous)
    ok = ~ref.plan_ambiguous
    for name in ("collides", "first_time", "actor", "mode", "static"):
        got = np.asarray(getattr(result, name), dtype=np.float64)
        want = np.asarray(getattr(ref, name), dtype=np.float64)
        diff(name, got, want, ok)
    if ref.static_first_time.size:
        diff("static_first_time", result.static_first_time, ref.static_first_time, ~ref.static_ambiguous)
    return out


def heading_norm_min(pred: Predictions, actor: int, mode: int, t_from: float, t_to: float) -> float:
    """Smallest ``|(s, c)|`` of a polynomial slot over ``[t_from, t_to]`` (2001 samples; inf: waypoints)."""
    if pred.kind[actor, mode] == WAYPOINTS:
        return math.inf
    lo, hi = max(t_from, 0.0), min(t_to, float(pred.end_time[actor, mode]))
    if lo > hi:
        return math.inf
    vals = pred.trajectory(actor, mode).values(np.linspace(lo, hi, 2001))
    return float(np.hypot(vals[:, 2], vals[:, 3]).min())


@dataclass
class ContinuousAudit:
    """Outcome of :func:`audit_continuous`: contract violations (empty: none) and counts of special cases.

    ``counts``: "contacts" (true first contacts checked), "touch only" (contacts whose deepest separation
    stays within :data:`AMBIGUITY_M`: not asserted), "near miss" (reported contacts explained by a near miss
    below :func:`near_miss_bound`), "undefined heading" (reported where ``|(s, c)| < 1e-8``: the
    circumscribed-disc semantics), "missed by sampling" (reported contacts the sampler missed, confirmed by
    a dense local search).
    """

    violations: list[str]
    counts: dict[str, int]


def audit_continuous(
    pred: Predictions,
    plans: EgoPlans,
    result: Any,
    *,
    margin: float = 0.0,
    plan_time_offset: float = 0.0,
    tol: float = 1e-3,
    static: Sequence[Any] | None = None,
    rate_hz: float = 2000.0,
) -> ContinuousAudit:
    """Check a continuous :class:`~polycheck.checking.CheckResult` (``detail=True``) pair by pair.

    For each participating (plan, actor, mode) (and static polygon): the true first contact ``t*``
    (:func:`true_first_contact` at ``rate_hz``) must be reported with ``first_time ∈ [t* - tol, t*]``
    (1e-7 s slack for the bisection); a reported contact without a sampled ``t*``, or earlier than
    ``t* - tol``, must be a contact the sampling missed (a search of ``[ft - tol, ft + 2 tol]`` at 200
    samples per ``tol`` finds one within ``tol`` after ``ft`` and none before it) or a near miss whose true
    minimum distance there (:func:`true_min_distance`) is below :func:`near_miss_bound` at the sampled
    relative speed.
    """
    violations: list[str] = []
    counts = {"contacts": 0, "touch only": 0, "near miss": 0, "undefined heading": 0, "missed by sampling": 0}
    if result.pair_mode_first_time is None:
        raise ValueError("audit_continuous: run check(..., detail=True)")
    part = np.asarray(pred.participating())
    polygons = list(static) if static is not None else []
    items: list[tuple[int, int | None, int, float]] = []
    for p in range(plans.n_plans):
        for actor in range(pred.n_actors):
            for m in range(pred.n_modes):
                ft = float(result.pair_mode_first_time[p, actor, m])
                if part[actor, m]:
                    items.append((p, actor, m, ft))
                elif not math.isnan(ft):
                    violations.append(f"non-participating slot {(p, actor, m)} reported at {ft}")
        for i in range(len(polygons)):
            items.append((p, None, i, float(result.static_first_time[p, i])))
    for p, slot_actor, m, ft in items:
        a = slot_actor
        polygon = None if a is not None else polygons[m]
        mode = m if a is not None else 0
        label = (p, a, m) if a is not None else (p, f"static {m}")
        kw: dict[str, Any] = {"static": polygon, "margin": margin, "plan_time_offset": plan_time_offset}
        if pair_interval(pred, plans, p, a, mode, plan_time_offset) is None:
            if not math.isnan(ft):
                violations.append(f"{label} reported at {ft} outside its checked interval")
            continue
        ts = true_first_contact(pred, plans, p, a, mode, rate_hz=rate_hz, **kw)
        if not math.isnan(ts):
            deepest, _ = true_min_distance(pred, plans, p, a, mode, t_from=ts, t_to=ts + 2e-3, **kw)
            if deepest > -AMBIGUITY_M:
                counts["touch only"] += 1
                continue
            counts["contacts"] += 1
            if math.isnan(ft):
                violations.append(f"{label}: missed the contact at t* = {ts!r}")
                continue
            if ft > ts + 1e-7:
                violations.append(f"{label}: first_time {ft!r} after the true first contact {ts!r}")
                continue
            if ft >= ts - tol - 1e-7:
                continue
        if math.isnan(ft):
            continue
        local = true_first_contact(
            pred, plans, p, a, mode, t_from=ft - tol, t_to=ft + 2 * tol, rate_hz=200.0 / tol, **kw
        )
        if not math.isnan(local) and local < ft - 1e-7:
            violations.append(f"{label}: a contact at {local!r} before the reported {ft!r}")
            continue
        if not math.isnan(local) and local <= ft + tol + 1e-7:
            counts["missed by sampling"] += 1
            continue
        if a is not None and heading_norm_min(pred, a, mode, ft - tol, ft + 2 * tol) < 1e-8:
            counts["undefined heading"] += 1
            continue
        dmin, at = true_min_distance(pred, plans, p, a, mode, t_from=ft - tol, t_to=ft + 2 * tol, **kw)
        speed = relative_speed(
            pred, plans, p, a, mode, t_from=ft - tol, t_to=ft + 2 * tol, plan_time_offset=plan_time_offset
        )
        bound = near_miss_bound(speed, tol)
        if dmin <= bound:
            counts["near miss"] += 1
            continue
        violations.append(
            f"{label}: reported at {ft!r} but the true minimum distance near it is {dmin!r} m (at {at!r} s; "
            f"relative speed {speed:.3g} m/s, bound {bound:.3g} m); first sampled contact {ts!r}"
        )
    return ContinuousAudit(violations, counts)


# -- scenes ---------------------------------------------------------------------------------------------
_SIZES: Final = {"normal": (1.0, 5.0), "tiny": (0.01, 0.2), "huge": (10.0, 40.0)}


def _size(rng: np.random.Generator, sizes: str) -> float:
    key = str(rng.choice(list(_SIZES))) if sizes == "mixed" else sizes
    lo, hi = _SIZES[key]
    return float(rng.uniform(lo, hi))


def _random_shape(rng: np.random.Generator, kind: str, sizes: str) -> Shape:
    if kind == "mixed":
        kind = str(rng.choice(["box", "circle", "polygon", "compound"]))
    length, width = _size(rng, sizes), _size(rng, sizes)
    if kind == "box":
        return Box(length, width)
    if kind == "circle":
        return Circle(0.5 * width)
    if kind in ("polygon", "large_polygon"):
        n = int(rng.integers(3, 17)) if kind == "polygon" else int(rng.integers(17, 41))
        angles = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False) + rng.uniform(0.0, np.pi / n, n)
        pts = np.stack([0.5 * length * np.cos(angles), 0.5 * width * np.sin(angles)], axis=-1)
        pts[:, 0] += rng.uniform(-0.2, 0.2) * length
        return Polygon(pts)
    if kind == "compound":
        body = Box(length, width)
        nose = Polygon(
            np.array([[0.5 * length, -0.5 * width], [0.8 * length, 0.0], [0.5 * length, 0.5 * width]])
        )
        return Compound([body, nose, Circle(0.3 * width)])
    raise ValueError(f"shape kind {kind!r}")


def _heading_poly(rng: np.random.Generator, heading: str, degree: int) -> NDArrayFloat:
    """``(2, degree + 1)`` [s, c] coefficients over tau."""
    theta0 = rng.uniform(-np.pi, np.pi)
    rot = complex(math.cos(theta0), math.sin(theta0))
    coef = np.zeros(degree + 1, dtype=np.complex128)
    if heading == "fast_spin":
        n = degree
        k = rng.uniform(1.0, 4.0) * rng.choice([-1.0, 1.0])
        for j in range(n + 1):  # (1 + i k tau)^n
            coef[j] = math.comb(n, j) * (1j * k) ** j
    elif heading == "near_origin":
        eps = float(rng.choice([6e-3, 1e-2, 2e-2, 0.05]))  # above the check's heading floor
        tau0 = rng.uniform(0.1, 0.9)
        beta = rng.uniform(-1.0, 1.0)
        # z(tau) = i eps sqrt(1 + beta^2) + (1 + i beta)(tau - tau0): |z| >= eps (the line's distance from 0)
        coef[0] = 1j * eps * math.hypot(1.0, beta) - (1 + 1j * beta) * tau0
        coef[1] = 1 + 1j * beta
    else:
        omega = rng.uniform(-1.5, 1.5)
        coef[0] = 1.0
        coef[1] = 1j * omega
        if degree >= 2:
            coef[2] = rng.normal(scale=0.1) + 1j * rng.normal(scale=0.1)
    z = rot * coef
    return np.stack([z.imag, z.real])


def random_scene(
    seed: int,
    *,
    n_plans: int = 3,
    n_actors: int = 3,
    n_modes: int = 2,
    horizon: float = 5.0,
    actor_kind: str = "poly",
    plan_kind: str = "waypoints",
    shapes: str = "box",
    sizes: str = "normal",
    heading: str = "smooth",
    short_plans: bool = False,
    single_waypoint: bool = False,
    scales: bool = False,
) -> tuple[Predictions, EgoPlans]:
    """Build a random scene where plans and actors meet often.

    Plans leave the origin region heading roughly +x at 3–15 m/s; actors start within ~50 m ahead and
    cross in random directions at 0–20 m/s.

    Args:
        seed: numpy seed.
        n_plans: number of plans (may be 0).
        n_actors: number of actors (may be 0).
        n_modes: modes per actor.
        horizon: T in seconds.
        actor_kind: "poly", "waypoints" or "mixed" (a concatenation of both kinds).
        plan_kind: "waypoints", "poly" or "mixed".
        shapes: "box", "circle", "polygon", "large_polygon" (> 16 vertices), "compound" or "mixed".
        sizes: "normal", "tiny", "huge" or "mixed".
        heading: "smooth", "fast_spin" (polynomial (s, c) turning up to ~4 rad/s·T) or "near_origin" ((s, c)
            passing within 6e-3..0.05 of the origin, above the check's heading floor; heading flipping by pi).
        short_plans: waypoint plans ending before the horizon (NaN padding and ``end_time``).
        single_waypoint: the first waypoint plan has one waypoint.
        scales: give Laplace scales (for confidence / probability).
    """
    rng = np.random.default_rng(seed)
    T = float(horizon)
    if actor_kind == "mixed" and n_actors >= 2:
        first = n_actors // 2
        poly = _random_actors(rng, first, n_modes, T, "poly", shapes, sizes, heading, scales, "p")
        wp = _random_actors(
            rng,
            n_actors - first,
            max(1, n_modes - 1),
            T * 0.8,
            "waypoints",
            shapes,
            sizes,
            heading,
            scales,
            "w",
        )
        pred = Predictions.concat(poly, wp)
    else:
        pred = _random_actors(
            rng,
            n_actors,
            n_modes,
            T,
            "waypoints" if actor_kind == "waypoints" else "poly",
            shapes,
            sizes,
            heading,
            scales,
            "a",
        )
    plans = _random_plans(rng, n_plans, T, plan_kind, short_plans, single_waypoint)
    return pred, plans


def _random_actors(
    rng: np.random.Generator,
    n_actors: int,
    n_modes: int,
    T: float,
    kind: str,
    shapes: str,
    sizes: str,
    heading: str,
    scales: bool,
    id_prefix: str,
) -> Predictions:
    prob = rng.dirichlet(np.ones(n_modes), size=max(n_actors, 1))[:n_actors] * rng.uniform(0.6, 1.0)
    if n_modes > 1 and n_actors:
        prob[rng.random((n_actors, n_modes)) < 0.15] = 0.0  # padding slots
    shape_list: list[Shape | None] = [_random_shape(rng, shapes, sizes) for _ in range(n_actors)]
    extent = np.ones((n_actors, 2))
    frame = rng.uniform(-np.pi, np.pi, n_actors)
    start = np.stack([rng.uniform(0.0, 50.0, n_actors), rng.uniform(-15.0, 15.0, n_actors)], axis=-1)
    if kind == "waypoints":
        k = int(rng.integers(2, 12))
        times = np.linspace(0.0, T, k) if rng.random() < 0.7 else np.sort(rng.uniform(0.0, T, k))
        times = np.unique(times)
        k = times.shape[0]
        poses = np.zeros((n_actors, n_modes, k, 3))
        for a in range(n_actors):
            for m in range(n_modes):
                direction = rng.uniform(-np.pi, np.pi)
                speed = rng.uniform(0.0, 20.0)
                steps = np.diff(times, prepend=times[0])
                jitter = rng.normal(scale=1.0, size=(k, 2)) * (rng.random() < 0.5)
                path = (
                    start[a]
                    + np.cumsum(
                        steps[:, None] * speed * np.array([np.cos(direction), np.sin(direction)]), axis=0
                    )
                    + jitter
                )
                yaw = direction + np.cumsum(rng.normal(scale=0.3, size=k))
                if heading == "fast_spin":
                    yaw = direction + np.cumsum(rng.uniform(-np.pi, np.pi, size=k))
                poses[a, m, :, :2] = path
                poses[a, m, :, 2] = yaw
        sc = rng.uniform(0.1, 2.0, size=(n_actors, n_modes, k, 2)) if scales else None
        ids = [f"{id_prefix}{i}" for i in range(n_actors)]
        return Predictions.from_waypoints(
            times, poses, prob, extent, scales=sc, scale_frame=frame, ids=ids, shapes=shape_list
        )
    degree = int(rng.integers(1, 9)) if heading == "fast_spin" else int(rng.integers(1, 5))
    degree = max(degree, 1)
    mean = np.zeros((n_actors, n_modes, 4, degree + 1))
    for a in range(n_actors):
        for m in range(n_modes):
            direction = rng.uniform(-np.pi, np.pi)
            speed = rng.uniform(0.0, 20.0)
            accel = rng.normal(scale=1.5, size=2)
            mean[a, m, 0, 0], mean[a, m, 1, 0] = start[a]
            mean[a, m, 0, 1] = speed * math.cos(direction) * T
            mean[a, m, 1, 1] = speed * math.sin(direction) * T
            if degree >= 2:
                mean[a, m, 0:2, 2] = 0.5 * accel * T * T
            if degree >= 3:
                mean[a, m, 0:2, 3] = rng.normal(scale=0.5, size=2) * T
            mean[a, m, 2:4] = _heading_poly(rng, heading, degree)
    log_scale = None
    if scales:
        log_scale = np.zeros((n_actors, n_modes, 2, 2))
        log_scale[..., 0] = np.log(rng.uniform(0.1, 0.6, size=(n_actors, n_modes, 2)))
        log_scale[..., 1] = rng.uniform(0.0, 1.5, size=(n_actors, n_modes, 2))
    ids = [f"{id_prefix}{i}" for i in range(n_actors)]
    return Predictions(
        mean, prob, extent, T, log_scale=log_scale, scale_frame=frame, ids=ids, shapes=shape_list
    )


def _random_plans(
    rng: np.random.Generator, n_plans: int, T: float, plan_kind: str, short_plans: bool, single_waypoint: bool
) -> EgoPlans:
    if plan_kind == "mixed" and n_plans >= 2:
        first = n_plans // 2
        return EgoPlans.concat(
            _random_plans(rng, first, T, "waypoints", short_plans, single_waypoint),
            _random_plans(rng, n_plans - first, T, "poly", False, False),
        )
    extent = np.stack([rng.uniform(3.5, 5.5, n_plans), rng.uniform(1.5, 2.2, n_plans)], axis=-1)
    ref_offset = rng.uniform(0.0, 1.5, n_plans)
    if plan_kind == "poly":
        horizon = rng.uniform(0.6, 1.4, n_plans) * T
        mean = np.zeros((n_plans, 4, 4))
        for p in range(n_plans):
            speed = rng.uniform(3.0, 15.0)
            yaw = rng.normal(scale=0.3)
            Tp = horizon[p]
            mean[p, 0, 0], mean[p, 1, 0] = rng.normal(scale=2.0, size=2)
            mean[p, 0, 1], mean[p, 1, 1] = speed * Tp * math.cos(yaw), speed * Tp * math.sin(yaw)
            mean[p, 0:2, 2] = rng.normal(scale=1.0, size=2) * Tp * Tp * 0.5
            omega = rng.normal(scale=0.3) * Tp
            mean[p, 2, 0], mean[p, 3, 0] = math.sin(yaw), math.cos(yaw)
            mean[p, 2, 1], mean[p, 3, 1] = math.cos(yaw) * omega, -math.sin(yaw) * omega
        return EgoPlans.from_polynomials(mean, horizon, extent, ref_offset)
    k = int(rng.integers(2, 42))
    times = np.linspace(0.0, T * rng.uniform(0.8, 1.3), k)
    poses = np.zeros((n_plans, k, 3))
    for p in range(n_plans):
        speeds = rng.uniform(3.0, 15.0) + rng.normal(scale=1.0, size=k).cumsum() * 0.3
        yaws = rng.normal(scale=0.3) + np.cumsum(rng.normal(scale=0.15, size=k))
        dt = np.diff(times, prepend=times[0])
        poses[p, :, 0] = rng.normal(scale=2.0) + np.cumsum(dt * speeds * np.cos(yaws))
        poses[p, :, 1] = rng.normal(scale=2.0) + np.cumsum(dt * speeds * np.sin(yaws))
        poses[p, :, 2] = yaws
    end_time = None
    if short_plans and n_plans:
        end_time = rng.uniform(0.2, 0.9, n_plans) * T
        for p in range(n_plans):
            after = times > end_time[p] + 1e-9
            keep = max(1, int((~after).sum()))
            poses[p, keep:] = np.nan
    if single_waypoint and n_plans:
        t0 = rng.uniform(0.0, T)
        single = EgoPlans.from_waypoints(np.array([t0]), poses[:1, :1], extent[:1], ref_offset[:1])
        if n_plans == 1:
            return single
        rest = EgoPlans.from_waypoints(
            times, poses[1:], extent[1:], ref_offset[1:], end_time=None if end_time is None else end_time[1:]
        )
        return EgoPlans.concat(single, rest)
    return EgoPlans.from_waypoints(times, poses, extent, ref_offset, end_time=end_time)


def touching_scene(
    seed: int,
    gap: float,
    n_instants: int = 5,
    horizon: float = 2.0,
    shape: str = "box",
    sizes: str = "normal",
) -> tuple[Predictions, EgoPlans, NDArrayFloat, int]:
    """One plan and one actor whose exact signed separation is ``gap`` metres at one sampled instant.

    The actor moves linearly (constant heading); its position at the chosen instant is found by bisection
    along a random direction so that :func:`separation` equals ``gap`` there (to ~1e-15 m).

    Returns:
        ``(pred, plans, times (n_instants,), k)``: the scene, the sample instants (s) and the index of the
        instant where the separation is ``gap``.
    """
    rng = np.random.default_rng(seed)
    plans = _random_plans(rng, 1, horizon, "waypoints", False, False)
    times = np.linspace(0.0, min(horizon, float(plans.end_time[0])), n_instants)
    k = int(rng.integers(0, n_instants))
    ego_pose = plans.box_pose(0, times[k : k + 1])[0]
    shp = _random_shape(rng, shape, sizes)
    yaw = rng.uniform(-np.pi, np.pi)
    direction = rng.uniform(-np.pi, np.pi)
    u = np.array([math.cos(direction), math.sin(direction)])
    velocity = rng.uniform(-10.0, 10.0, 2)
    ego = box_corners(ego_pose[None], plans.extent[0])

    def sep_at(s: float) -> float:
        pose = np.array([[ego_pose[0] + s * u[0], ego_pose[1] + s * u[1], yaw]])
        return float(_shape_separation(ego, shp, pose, np.array([True]))[0])

    lo, hi = 0.0, 4.0 * (float(np.hypot(*plans.extent[0])) + bounding_radius(shp)) + abs(gap) + 1.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if sep_at(mid) < gap:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-15 * max(1.0, hi):
            break
    s = hi
    centre = ego_pose[:2] + s * u
    mean = np.zeros((1, 1, 4, 2))
    mean[0, 0, 0:2, 0] = centre - velocity * times[k]
    mean[0, 0, 0:2, 1] = velocity * horizon
    mean[0, 0, 2, 0], mean[0, 0, 3, 0] = math.sin(yaw), math.cos(yaw)
    pred = Predictions(mean, np.ones((1, 1)), np.ones((1, 2)), horizon, shapes=[shp])
    return pred, plans, times, k


def scene_seeds(count: int, base: int = 0) -> Sequence[int]:
    """``count`` deterministic seeds (for parametrised benchmarks)."""
    return [base + 7919 * i for i in range(count)]
