"""Flattening ``Predictions``, ``EgoPlans`` and static obstacles into the kernels' array tuples.

One place converts the validated value objects into contiguous float64/int64 arrays (numba compiles a
new specialisation for every other dtype or layout), so the kernels never see Python objects.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from polycheck._typing import NDArrayFloat, NDArrayInt
from polycheck.kernels.motion import effective_degree, heading_rate_polynomials
from polycheck.plans import EgoPlans
from polycheck.predictions import Predictions
from polycheck.shapes import box_vertices, convex_hull_ccw

MoverTable = tuple[
    NDArrayInt, NDArrayFloat, NDArrayInt, NDArrayFloat, NDArrayFloat, NDArrayFloat, NDArrayFloat,
    NDArrayFloat, NDArrayInt, NDArrayFloat, NDArrayFloat, NDArrayInt,
]


def mover_table(
    kind: NDArrayInt,
    coef: NDArrayFloat,
    horizon: NDArrayFloat,
    t0: NDArrayFloat,
    wp_times: NDArrayFloat,
    wp_poses: NDArrayFloat,
    wp_count: NDArrayInt,
) -> MoverTable:
    """The mover tuple of :mod:`polycheck.kernels.motion` for N rows of either kind."""
    c = np.ascontiguousarray(coef, dtype=np.float64)
    n_rows, _, size = c.shape
    deg = effective_degree(c)
    vcoef = np.zeros((n_rows, 2, size))
    if size > 1:
        vcoef[:, :, : size - 1] = c[:, :2, 1:] * np.arange(1, size)
    wnum, wden, wdeg = heading_rate_polynomials(c, deg)
    wt = wp_times if wp_times.shape[-1] > 0 else np.zeros((n_rows, 1))
    wpp = wp_poses if wp_poses.shape[-2] > 0 else np.zeros((n_rows, 1, 3))
    return (
        np.ascontiguousarray(kind, dtype=np.int64),
        c,
        deg,
        np.ascontiguousarray(horizon, dtype=np.float64),
        np.ascontiguousarray(t0, dtype=np.float64),
        vcoef,
        wnum,
        wden,
        wdeg,
        np.ascontiguousarray(wt, dtype=np.float64),
        np.ascontiguousarray(wpp, dtype=np.float64),
        np.ascontiguousarray(wp_count, dtype=np.int64),
    )


@dataclass
class Scene:
    """Everything the kernels read, plus the bookkeeping to map their outputs back."""

    arrays: tuple  # type: ignore[type-arg]  # the kernel tuple, see polycheck.kernels.collide
    n_plans: int
    n_actors: int  # dynamic actors
    n_static: int  # static obstacle pieces, appended as actors after the dynamic ones
    n_modes: int
    horizon: float  # the checked horizon (prediction clock)
    plan_start: NDArrayFloat  # (P,) on the prediction clock, clipped to [0, horizon]
    plan_end: NDArrayFloat


def _ego_arrays(plans: EgoPlans, offset: float) -> tuple[MoverTable, NDArrayFloat, NDArrayFloat]:
    n = plans.n_plans
    wp_times = np.array(plans._wp_times, dtype=np.float64) + offset
    table = mover_table(
        plans._kind, plans._mean, plans._poly_horizon, np.full(n, offset), wp_times, plans._wp_poses, plans._wp_count
    )
    core = np.zeros((n, 4, 2))
    for p in range(n):
        core[p] = box_vertices(plans._extent[p], float(plans._ref_offset[p]))
    rho = np.max(np.hypot(core[..., 0], core[..., 1]), axis=1)
    return table, core, rho


def build_scene(
    pred: Predictions,
    plans: EgoPlans,
    plan_time_offset: float,
    min_probability: float,
    static_pieces: list[tuple[NDArrayFloat, float]],
    kappa: float,
) -> Scene:
    """Flatten everything for the kernels. ``static_pieces``: world-frame convex pieces ``(core, radius)``."""
    n_actors, n_modes = pred.n_actors, pred.n_modes
    n_static = len(static_pieces)
    n_all = n_actors + n_static
    n_plans = plans.n_plans
    horizon = float(pred.horizon)

    etable, ecore, erho = _ego_arrays(plans, plan_time_offset)
    estart = np.maximum(plans._start + plan_time_offset, 0.0)
    eend = np.minimum(plans._end + plan_time_offset, horizon)

    # slots: dynamic actors' modes, then one slot per static piece (mode 0, constant pose at the origin)
    size = pred._mean.shape[-1]
    n_points = max(pred._wp_times.shape[-1], 1)
    n_slots = n_all * n_modes
    kind = np.zeros(n_slots, dtype=np.int64)
    coef = np.zeros((n_slots, 4, size))
    coef[:, 3, 0] = 1.0
    T = np.ones(n_slots)
    wt = np.zeros((n_slots, n_points))
    wp = np.zeros((n_slots, n_points, 3))
    wc = np.zeros(n_slots, dtype=np.int64)
    sstart = np.zeros(n_slots)
    send = np.full(n_slots, horizon)
    active = np.zeros(n_slots, dtype=bool)
    dyn = slice(0, n_actors * n_modes)
    kind[dyn] = pred._kind.reshape(-1)
    coef[dyn] = pred._mean.reshape(-1, 4, size)
    T[dyn] = pred._poly_horizon.reshape(-1)
    if pred._wp_times.shape[-1] > 0:
        wt[dyn, : pred._wp_times.shape[-1]] = pred._wp_times.reshape(n_actors * n_modes, -1)
        wp[dyn, : pred._wp_times.shape[-1]] = pred._wp_poses.reshape(n_actors * n_modes, -1, 3)
    wc[dyn] = pred._wp_count.reshape(-1)
    sstart[dyn] = np.maximum(pred._start.reshape(-1), 0.0)
    send[dyn] = np.minimum(pred._end.reshape(-1), horizon)
    active[dyn] = pred.participating(min_probability).reshape(-1)
    for s in range(n_static):
        active[(n_actors + s) * n_modes] = True
    sact = np.repeat(np.arange(n_all, dtype=np.int64), n_modes)
    stable = mover_table(kind, coef, T, np.zeros(n_slots), wt, wp, wc)

    # shapes as pieces
    pieces: list[list[tuple[NDArrayFloat, float]]] = [shape.pieces() for shape in pred.shapes]
    pieces += [[(np.ascontiguousarray(core, dtype=np.float64), float(r))] for core, r in static_pieces]
    pstart = np.zeros(n_all + 1, dtype=np.int64)
    vstart_list = [0]
    prad_list: list[float] = []
    vert_list: list[NDArrayFloat] = []
    arho = np.zeros(n_all)
    acrho = np.zeros(n_all)
    hulls = []
    hull_r = np.zeros(n_all)
    for a, plist in enumerate(pieces):
        pstart[a + 1] = pstart[a] + len(plist)
        for core, radius in plist:
            vert_list.append(core)
            vstart_list.append(vstart_list[-1] + len(core))
            prad_list.append(radius)
        allv = np.concatenate([core for core, _ in plist])
        norms = [np.hypot(core[:, 0], core[:, 1]).max() + r for core, r in plist]
        arho[a] = max(norms)
        acrho[a] = float(np.hypot(allv[:, 0], allv[:, 1]).max())
        hull_r[a] = max(r for _, r in plist)
        hulls.append(convex_hull_ccw(allv) if len(np.unique(allv, axis=0)) >= 3 else np.unique(allv, axis=0))
    hmax = max((len(h) for h in hulls), default=1)
    ahull = np.zeros((max(n_all, 1), max(hmax, 1), 2))
    ahull_n = np.zeros(max(n_all, 1), dtype=np.int64)
    for a, h in enumerate(hulls):
        ahull[a, : len(h)] = h
        ahull_n[a] = len(h)
    verts = np.concatenate(vert_list) if vert_list else np.zeros((1, 2))
    vstart = np.array(vstart_list, dtype=np.int64)
    prad = np.array(prad_list if prad_list else [0.0])

    # confidence regions: position log-scales (polynomial slots) or waypoint scales
    ks = 1
    if pred._log_scale is not None:
        ks = pred._log_scale.shape[-1]
    ls = np.zeros((n_slots, 2, ks))
    lsdeg = np.zeros(n_slots, dtype=np.int64)
    wsc = np.ones((n_slots, n_points, 2))
    hasconf = np.zeros(n_slots, dtype=bool)
    if pred._log_scale is not None:
        ls[dyn] = pred._log_scale[:, :, :2].reshape(n_actors * n_modes, 2, ks)
        lsdeg[dyn] = ks - 1
    if pred._wp_scales is not None:
        wsc[dyn, : pred._wp_scales.shape[2]] = pred._wp_scales.reshape(n_actors * n_modes, -1, 2)
    hasconf[dyn] = pred._has_scale.reshape(-1)
    aframe = np.zeros((max(n_all, 1), 2))
    aframe[:, 0] = 1.0
    aframe[:n_actors, 0] = np.cos(pred._scale_frame)
    aframe[:n_actors, 1] = np.sin(pred._scale_frame)

    arrays = (
        etable, ecore, erho, estart, eend,
        stable, sact, sstart, send, active,
        pstart, vstart, prad, np.ascontiguousarray(verts), arho if n_all else np.zeros(1),
        ahull, ahull_n, hull_r if n_all else np.zeros(1),
        float(kappa), ls, lsdeg, wsc, hasconf, aframe, acrho if n_all else np.zeros(1),
    )
    return Scene(arrays, n_plans, n_actors, n_static, n_modes, horizon, estart, eend)


def plan_groups(plans: EgoPlans, offset: float, group_size: int = 16) -> tuple[NDArrayInt, NDArrayInt]:
    """Order plans into spatially close groups for the broad phase: ``(groups (G + 1,), order (P,))``.

    Recursive median splits (a k-d tree) of each plan's reference positions at its middle and its end,
    until a group holds at most ``group_size`` plans. Any grouping is correct; close groups prune more.
    """
    n = plans.n_plans
    if n == 0:
        return np.zeros(1, dtype=np.int64), np.zeros(0, dtype=np.int64)
    # features: reference positions half-way and at the end (vectorised: this runs on every check)
    feats = np.zeros((n, 4))
    wp_rows = plans._kind == 1
    if wp_rows.any():
        rows = np.flatnonzero(wp_rows)
        last = plans._wp_count[rows] - 1
        feats[rows, 0:2] = plans._wp_poses[rows, last // 2, :2]
        feats[rows, 2:4] = plans._wp_poses[rows, last, :2]
    if (~wp_rows).any():
        rows = np.flatnonzero(~wp_rows)
        size = plans._mean.shape[-1]
        powers = 0.5 ** np.arange(size)
        feats[rows, 0:2] = plans._mean[rows, :2] @ powers
        feats[rows, 2:4] = plans._mean[rows, :2].sum(axis=-1)
    bounds: list[int] = [0]
    order: list[int] = []

    def split(idx: NDArrayInt) -> None:
        if len(idx) <= group_size:
            order.extend(int(i) for i in idx)
            bounds.append(len(order))
            return
        f = feats[idx]
        axis = int(np.argmax(f.max(axis=0) - f.min(axis=0)))
        ranked = idx[np.argsort(f[:, axis], kind="stable")]
        half = int(math.ceil(len(ranked) / 2 / group_size)) * group_size  # keep groups full
        split(ranked[:half])
        split(ranked[half:])

    split(np.arange(n))
    return np.array(bounds, dtype=np.int64), np.array(order, dtype=np.int64)
