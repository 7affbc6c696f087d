"""Flattening ``Predictions``, ``EgoPlans`` and static obstacles into the kernels' array tuples.

One place converts the validated value objects into contiguous float64/int64 arrays (numba compiles a
new specialisation for every other dtype or layout), so the kernels never see Python objects.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from polycheck._typing import NDArrayFloat, NDArrayInt
from polycheck.kernels import _layout as L
from polycheck.kernels.motion import pack_movers
from polycheck.kernels.tables import median_split_groups
from polycheck.movers import WAYPOINTS
from polycheck.plans import EgoPlans
from polycheck.predictions import Predictions
from polycheck.shapes import Box, Circle, Polygon, Shape, convex_hull_ccw

#: Box corners as multiples of the half extents, counter-clockwise from front-left.
_CORNER_SIGNS = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])

MoverTable = tuple[NDArrayInt, NDArrayFloat, NDArrayFloat, NDArrayFloat]
#: pstart, vstart, prad, verts, arho, ahull, ahull_n, ahull_r, acrho, abox (see :class:`_SlotTables`)
ShapeArrays = tuple[
    NDArrayInt,
    NDArrayInt,
    NDArrayFloat,
    NDArrayFloat,
    NDArrayFloat,
    NDArrayFloat,
    NDArrayInt,
    NDArrayFloat,
    NDArrayFloat,
    NDArrayFloat,
]


@dataclass
class Scene:
    """Everything the kernels read, plus the bookkeeping to map their outputs back."""

    arrays: tuple  # type: ignore[type-arg]  # the kernel tuple, laid out as polycheck.kernels._layout says
    n_plans: int
    n_actors: int  # dynamic actors
    n_static: int  # static obstacle pieces, appended as actors after the dynamic ones
    n_modes: int
    horizon: float  # the checked horizon (prediction clock)
    plan_start: NDArrayFloat  # (P,) on the prediction clock, clipped to [0, horizon]
    plan_end: NDArrayFloat
    poly_horizon: float  # the most common horizon of the polynomial slots (shared Bernstein matrices)


def _plan_tables(plans: EgoPlans) -> tuple[MoverTable, NDArrayFloat, NDArrayFloat]:
    """Mover table (plan clock: ``t0 = 0``), ego box corners ``(P, 4, 2)`` and their bounding radius
    ``(P,)``; computed once per plan batch (the value object is immutable) and cached on it."""
    cached = plans.derived.kernel_tables
    if cached is not None:
        return cached  # type: ignore[no-any-return]
    n = plans.n_plans
    mv = plans.movers
    table = pack_movers(mv.kind, mv.mean, mv.poly_horizon, np.zeros(n), mv.wp_times, mv.wp_poses, mv.wp_count)
    half = plans.extent / 2.0
    core = _CORNER_SIGNS[None, :, :] * half[:, None, :]
    core[:, :, 0] += plans.ref_offset[:, None]
    rho = np.max(np.hypot(core[..., 0], core[..., 1]), axis=1) if n else np.zeros(0)
    cached = (table, np.ascontiguousarray(core), rho)
    plans.derived.kernel_tables = cached
    return cached


def _shape_tables(
    shapes: tuple[Shape, ...],
) -> tuple[list[list[tuple[NDArrayFloat, float]]], list[NDArrayFloat]]:
    """Pieces and bounding hull of each shape (boxes and circles without a generic hull computation)."""
    pieces: list[list[tuple[NDArrayFloat, float]]] = []
    hulls: list[NDArrayFloat] = []
    for shape in shapes:
        plist = shape.pieces()
        pieces.append(plist)
        if isinstance(shape, (Box, Circle, Polygon)):
            hulls.append(plist[0][0])
        else:
            allv = np.concatenate([core for core, _ in plist])
            unique = np.unique(allv, axis=0)
            hulls.append(convex_hull_ccw(allv) if len(unique) >= 3 else unique)
    return pieces, hulls


@dataclass
class _SlotTables:
    """The per-slot and per-actor arrays of a prediction set plus static pieces (see build_scene)."""

    mover: MoverTable
    sact: NDArrayInt
    sstart: NDArrayFloat
    send: NDArrayFloat
    shapes: ShapeArrays
    lsc: NDArrayFloat
    lsdeg: NDArrayInt
    wsc: NDArrayFloat
    hasconf: NDArrayFloat
    aframe: NDArrayFloat
    poly_horizon: float


def _shape_arrays(
    pred: Predictions, static_pieces: list[tuple[NDArrayFloat, float]], n_all: int
) -> ShapeArrays:
    """The kernels' piece tables (see :class:`_SlotTables`) of the actors' shapes, then the static pieces."""
    cached_shapes = pred.derived.shapes
    if cached_shapes is None:
        cached_shapes = _shape_tables(pred.shapes)
        pred.derived.shapes = cached_shapes
    pieces = list(cached_shapes[0]) + [
        [(np.ascontiguousarray(core, dtype=np.float64), float(r))] for core, r in static_pieces
    ]
    hulls = list(cached_shapes[1]) + [core for core, _ in static_pieces]
    counts = np.array([len(plist) for plist in pieces], dtype=np.int64)
    pstart = np.zeros(n_all + 1, dtype=np.int64)
    pstart[1:] = np.cumsum(counts)
    flat = [piece for plist in pieces for piece in plist]
    sizes = np.array([len(core) for core, _ in flat], dtype=np.int64)
    vstart = np.zeros(len(flat) + 1, dtype=np.int64)
    vstart[1:] = np.cumsum(sizes)
    verts = np.ascontiguousarray(np.concatenate([core for core, _ in flat])) if flat else np.zeros((1, 2))
    prad = np.array([r for _, r in flat]) if flat else np.zeros(1)
    owner = np.repeat(np.repeat(np.arange(n_all), counts), sizes)
    norms = np.hypot(verts[:, 0], verts[:, 1]) if flat else np.zeros(1)
    arho = np.zeros(max(n_all, 1))
    acrho = np.zeros(max(n_all, 1))
    hull_r = np.zeros(max(n_all, 1))
    if flat:
        np.maximum.at(arho, owner, norms + np.repeat(prad, sizes))
        np.maximum.at(acrho, owner, norms)
        np.maximum.at(hull_r, np.repeat(np.arange(n_all), counts), prad)
    hmax = max((len(h) for h in hulls), default=1)
    ahull = np.zeros((max(n_all, 1), max(hmax, 1), 2))
    ahull_n = np.zeros(max(n_all, 1), dtype=np.int64)
    for a, h in enumerate(hulls):
        ahull[a, : len(h)] = h
        ahull_n[a] = len(h)
    abox = np.zeros((max(n_all, 1), 2))  # plain centred boxes take the kernels' fast path
    for a, shape in enumerate(pred.shapes):
        if isinstance(shape, Box):
            abox[a] = (shape.length / 2.0, shape.width / 2.0)
    return pstart, vstart, prad, verts, arho, ahull, ahull_n, hull_r, acrho, abox


def _box_arrays(extent: NDArrayFloat) -> ShapeArrays:
    """:func:`_shape_arrays` of actors that are all centred boxes ``extent (A, 2)`` and no static piece,
    vectorised (a planner's fresh predictions: no shape objects are made)."""
    n = extent.shape[0]
    half = extent / 2.0
    corners = _CORNER_SIGNS[None, :, :] * half[:, None, :]  # (A, 4, 2)
    rho = np.hypot(half[:, 0], half[:, 1])
    m = max(n, 1)
    ahull = np.zeros((m, 4 if n else 1, 2))
    if n:
        ahull[:n] = corners
    ahull_n = np.zeros(m, dtype=np.int64)
    ahull_n[:n] = 4
    arho, abox = np.zeros(m), np.zeros((m, 2))
    arho[:n], abox[:n] = rho, half
    verts = np.ascontiguousarray(corners.reshape(-1, 2)) if n else np.zeros((1, 2))
    return (
        np.arange(n + 1, dtype=np.int64),
        4 * np.arange(n + 1, dtype=np.int64),
        np.zeros(max(n, 1)),
        verts,
        arho,
        ahull,
        ahull_n,
        np.zeros(m),
        arho.copy(),
        abox,
    )


def _slot_tables(pred: Predictions, static_pieces: list[tuple[NDArrayFloat, float]]) -> _SlotTables:
    """Slots: every actor's modes, then one slot per static piece (mode 0, constant pose at the origin, the
    piece in world coordinates as its body). Without static pieces the result is cached on ``pred``."""
    if not static_pieces:
        cached = pred.derived.kernel_tables
        if cached is not None:
            return cached  # type: ignore[no-any-return]
    n_actors, n_modes = pred.n_actors, pred.n_modes
    n_static = len(static_pieces)
    n_all = n_actors + n_static
    horizon = float(pred.horizon)
    mv = pred.movers.flat()
    size = mv.size
    n_points = max(mv.n_points, 1)
    n_slots = n_all * n_modes
    n_dyn = n_actors * n_modes
    kind = np.zeros(n_slots, dtype=np.int64)
    coef = np.zeros((n_slots, 4, size))
    coef[:, 3, 0] = 1.0
    T = np.ones(n_slots)
    wt = np.zeros((n_slots, n_points))
    wp = np.zeros((n_slots, n_points, 3))
    wc = np.zeros(n_slots, dtype=np.int64)
    sstart = np.zeros(n_slots)
    send = np.full(n_slots, horizon)
    kind[:n_dyn] = mv.kind
    coef[:n_dyn] = mv.mean
    T[:n_dyn] = mv.poly_horizon
    if mv.n_points > 0:
        wt[:n_dyn, : mv.n_points] = mv.wp_times
        wp[:n_dyn, : mv.n_points] = mv.wp_poses
    wc[:n_dyn] = mv.wp_count
    sstart[:n_dyn] = np.maximum(mv.start, 0.0)
    send[:n_dyn] = np.minimum(mv.end, horizon)
    sact = np.repeat(np.arange(n_all, dtype=np.int64), n_modes)
    mover = pack_movers(kind, coef, T, np.zeros(n_slots), wt, wp, wc)

    shape_arrays = (
        _box_arrays(pred.extent)
        if pred.boxes_only and not static_pieces
        else _shape_arrays(pred, static_pieces, n_all)
    )

    # confidence regions and probabilities: position log-scales (polynomial slots) or waypoint scales
    log_scale, wp_scales = pred.log_scale, pred.waypoint_scale_table
    ks = log_scale.shape[-1] if log_scale is not None else 1
    lsc = np.zeros((n_slots, 4 * ks))
    lsdeg = np.zeros(n_slots, dtype=np.int64)
    wsc = np.ones((n_slots, n_points, 2))
    hasconf = np.zeros(n_slots, dtype=bool)
    if log_scale is not None:
        ls = log_scale[:, :, :2].reshape(n_dyn, 2, ks)
        lsdeg[:n_dyn] = ks - 1
        lsc[:n_dyn, : 2 * ks] = ls.reshape(n_dyn, 2 * ks)
        if ks > 1:
            dls = np.zeros((n_dyn, 2, ks))
            dls[:, :, : ks - 1] = ls[:, :, 1:] * np.arange(1, ks)
            lsc[:n_dyn, 2 * ks :] = dls.reshape(n_dyn, 2 * ks)
    if wp_scales is not None:
        wsc[:n_dyn, : wp_scales.shape[2]] = wp_scales.reshape(n_dyn, -1, 2)
    hasconf[:n_dyn] = pred.has_scale.reshape(-1)
    aframe = np.zeros((max(n_all, 1), 2))
    aframe[:, 0] = 1.0
    frame = pred.scale_frame
    aframe[:n_actors, 0] = np.cos(frame)
    aframe[:n_actors, 1] = np.sin(frame)
    poly = mv.poly_horizon[mv.kind == 0]
    values, vcounts = (
        np.unique(poly, return_counts=True) if poly.size else (np.array([horizon]), np.array([1]))
    )
    tables = _SlotTables(
        mover,
        sact,
        sstart,
        send,
        shape_arrays,
        lsc,
        lsdeg,
        wsc,
        hasconf,
        aframe,
        float(values[np.argmax(vcounts)]),
    )
    if not static_pieces:
        pred.derived.kernel_tables = tables
    return tables


def build_scene(
    pred: Predictions,
    plans: EgoPlans,
    plan_time_offset: float,
    min_probability: float,
    static_pieces: list[tuple[NDArrayFloat, float]],
    kappa: float,
) -> Scene:
    """Flatten everything for the kernels. ``static_pieces``: world-frame convex pieces ``(core, radius)``.

    The heavy tables are built once per value object and cached on it (they are immutable); per call
    only the time offset, the validity intervals and the participation mask are new.
    """
    n_actors, n_modes = pred.n_actors, pred.n_modes
    n_static = len(static_pieces)
    horizon = float(pred.horizon)
    (emi, emf, emc, emw), ecore, erho = _plan_tables(plans)
    emf = emf.copy()
    emf[:, 1] = plan_time_offset  # the plans' clock: tau = (t - offset) / T, waypoint times likewise
    estart = np.maximum(plans.movers.start + plan_time_offset, 0.0)
    eend = np.minimum(plans.movers.end + plan_time_offset, horizon)
    st = _slot_tables(pred, static_pieces)
    active = np.zeros(st.sact.shape[0], dtype=bool)
    active[: n_actors * n_modes] = pred.participating(min_probability).reshape(-1)
    for s in range(n_static):
        active[(n_actors + s) * n_modes] = True
    pstart, vstart, prad, verts, arho, ahull, ahull_n, hull_r, acrho, abox = st.shapes
    slots: list[object] = [None] * L.SIZE
    slots[L.EMI], slots[L.EMF], slots[L.EMC], slots[L.EMW] = emi, emf, emc, emw
    slots[L.ECORE], slots[L.ERHO], slots[L.ESTART], slots[L.EEND] = ecore, erho, estart, eend
    slots[L.SMI], slots[L.SMF], slots[L.SMC], slots[L.SMW] = st.mover
    slots[L.SACT], slots[L.SSTART], slots[L.SEND], slots[L.SACTIVE] = st.sact, st.sstart, st.send, active
    slots[L.PSTART], slots[L.VSTART], slots[L.PRAD], slots[L.VERTS] = pstart, vstart, prad, verts
    slots[L.ARHO], slots[L.AHULL], slots[L.AHULL_N], slots[L.AHULL_R] = arho, ahull, ahull_n, hull_r
    slots[L.KAPPA] = float(kappa)
    slots[L.LSC], slots[L.LSDEG], slots[L.WSC], slots[L.HASCONF] = st.lsc, st.lsdeg, st.wsc, st.hasconf
    slots[L.AFRAME], slots[L.ACRHO], slots[L.ABOX] = st.aframe, acrho, abox
    arrays = tuple(slots)
    return Scene(arrays, plans.n_plans, n_actors, n_static, n_modes, horizon, estart, eend, st.poly_horizon)


def plan_groups(plans: EgoPlans, offset: float, group_size: int = 16) -> tuple[NDArrayInt, NDArrayInt]:
    """Order plans into spatially close groups for the broad phase: ``(groups (G + 1,), order (P,))``.

    Recursive median splits (a k-d tree, :func:`polycheck.kernels.tables.median_split_groups`) of each
    plan's reference positions at its middle and its end, until a group holds at most ``group_size``
    plans. Any grouping is correct; close groups prune more.
    """
    cached = plans.derived.groups
    if cached is not None and cached[0] == group_size:
        return cached[1], cached[2]
    n = plans.n_plans
    if n == 0:
        return np.zeros(1, dtype=np.int64), np.zeros(0, dtype=np.int64)
    # features: reference positions half-way and at the end (vectorised: this runs on every check)
    feats = np.zeros((n, 4))
    mv = plans.movers
    wp_rows = mv.kind == WAYPOINTS
    if wp_rows.any():
        rows = np.flatnonzero(wp_rows)
        last = mv.wp_count[rows] - 1
        feats[rows, 0:2] = mv.wp_poses[rows, last // 2, :2]
        feats[rows, 2:4] = mv.wp_poses[rows, last, :2]
    if (~wp_rows).any():
        rows = np.flatnonzero(~wp_rows)
        powers = 0.5 ** np.arange(mv.size)
        feats[rows, 0:2] = mv.mean[rows, :2] @ powers
        feats[rows, 2:4] = mv.mean[rows, :2].sum(axis=-1)
    order = np.empty(n, dtype=np.int64)
    bounds = np.empty(n + 1, dtype=np.int64)
    n_groups = median_split_groups(feats, group_size, order, bounds)
    result = bounds[: n_groups + 1].copy(), order
    plans.derived.groups = (group_size, *result)
    return result
