"""Peers of polycheck's collision kernel for ``bench_kernel.py``: the same discrete check, other libraries.

Every peer takes a :class:`PeerInput` (box-centre poses of the ego plans and of the participating actor
slots at the discrete instants, built once by :func:`peer_input` with numpy) and returns a
:class:`PeerResult` plus the milliseconds of its phases (``build``: the peer's own objects from the numpy
poses; ``query``: the collision query). What each peer computes:

- :func:`run_numpy_sat`: exact separating-axis test of every (plan, slot, instant), vectorised with numpy;
  pair matrix (first colliding instant per plan and actor).
- :func:`run_fcl`: python-fcl, one ``fcl.collide`` per (plan, slot, instant), no broad phase; each pair
  stops at its first contact; pair matrix.
- :func:`run_shapely`: shapely 2, per instant an ``STRtree`` of the actor boxes queried with every plan's
  box (``predicate="intersects"``); pair matrix.
- :func:`run_commonroad`: CommonRoad Drivability Checker, ``OBBTrajectoryBatch`` → ``to_tvobstacle`` for
  the plans and the actors, ``trajectories_collision_dynamic_obstacles(method="box2d")``; first colliding
  instant per plan only. ``swept=True`` applies ``OBBTrajectoryBatch.preprocess_`` (OBB-sum hull of two
  consecutive boxes: a swept over-approximation between samples, not a certified one).

Touching counts as collision everywhere (``<=`` in the SAT, shapely's ``intersects``, fcl, box2d).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

NO_STEP = -1


@dataclass
class PeerInput:
    """Box-centre poses at the discrete instants, as the peers consume them.

    Attributes:
        times: (n,) instants in seconds (prediction clock).
        ego: (P, n, 3) [x, y, yaw] of each plan's box centre.
        ego_half: (P, 2) half length, half width of each plan's box (m).
        slots: (S, n, 3) [x, y, yaw] of each participating actor slot's box centre (NaN where invalid).
        slot_half: (S, 2) half extents of the slots' boxes.
        slot_actor: (S,) actor index of each slot.
        n_actors: A.
    """

    times: np.ndarray
    ego: np.ndarray
    ego_half: np.ndarray
    slots: np.ndarray
    slot_half: np.ndarray
    slot_actor: np.ndarray
    n_actors: int

    @property
    def n_plans(self) -> int:
        return int(self.ego.shape[0])

    @property
    def n_slots(self) -> int:
        return int(self.slots.shape[0])

    @property
    def n_steps(self) -> int:
        return int(self.times.shape[0])


@dataclass
class PeerResult:
    """Verdicts of a discrete check: ``first_step (P,)`` index into the instants (-1 = none) and, for peers
    that compute it, ``pair_first_step (P, A)``."""

    first_step: np.ndarray
    pair_first_step: np.ndarray | None = None


# --- poses -------------------------------------------------------------------------------------------


def polynomial_poses(mean: np.ndarray, horizon: float, times: np.ndarray) -> np.ndarray:
    """(..., n, 3) [x, y, yaw] of polynomial slots ``mean (..., 4, d + 1)`` (power basis over t / horizon,
    rows c_x, c_y, s, c); yaw = atan2(s, c)."""
    tau = np.asarray(times, dtype=np.float64) / horizon
    powers = tau[None, :] ** np.arange(mean.shape[-1])[:, None]  # (d + 1, n)
    values = mean @ powers  # (..., 4, n)
    out = np.empty((*mean.shape[:-2], tau.shape[0], 3))
    out[..., 0] = values[..., 0, :]
    out[..., 1] = values[..., 1, :]
    out[..., 2] = np.arctan2(values[..., 2, :], values[..., 3, :])
    return out


def waypoint_poses(wp_times: np.ndarray, wp_poses: np.ndarray, times: np.ndarray) -> np.ndarray:
    """(R, n, 3) poses of waypoint rows ``wp_poses (R, K, 3)`` at ``times`` (shared ``wp_times (K,)``):
    position linear, heading linear along the shortest arc; NaN outside ``[wp_times[0], wp_times[-1]]``."""
    wt = np.asarray(wp_times, dtype=np.float64)
    poses = np.array(wp_poses, dtype=np.float64)
    poses[..., 2] = np.unwrap(poses[..., 2], axis=-1)
    t = np.asarray(times, dtype=np.float64)
    if wt.shape[0] == 1:
        out = np.repeat(poses[:, :1], t.shape[0], axis=1)
    else:
        k = np.clip(np.searchsorted(wt, t, side="right") - 1, 0, wt.shape[0] - 2)
        w = ((t - wt[k]) / (wt[k + 1] - wt[k]))[None, :, None]
        out = (1.0 - w) * poses[:, k] + w * poses[:, k + 1]  # exact at the waypoints (w = 0 or 1)
    outside = (t < wt[0] - 1e-9) | (t > wt[-1] + 1e-9)
    out[:, outside] = np.nan
    return out


def box_centres(poses: np.ndarray, ref_offset: np.ndarray | float) -> np.ndarray:
    """Shift reference-point poses ``(P, n, 3)`` forward by ``ref_offset`` (scalar or (P,)) to box centres."""
    off = np.asarray(ref_offset, dtype=np.float64)
    off = off.reshape(-1, 1) if off.ndim else off
    out = poses.copy()
    out[..., 0] += off * np.cos(poses[..., 2])
    out[..., 1] += off * np.sin(poses[..., 2])
    return out


def peer_input(
    times: np.ndarray,
    ego_times: np.ndarray,
    ego_poses: np.ndarray,
    ego_extent: np.ndarray,
    ref_offset: np.ndarray | float,
    extent: np.ndarray,
    prob: np.ndarray,
    mean: np.ndarray | None = None,
    horizon: float | None = None,
    wp_times: np.ndarray | None = None,
    wp_poses: np.ndarray | None = None,
) -> PeerInput:
    """Evaluate everything the peers need at ``times``: actor slots from polynomial coefficients
    (``mean (A, M, 4, d + 1)``, ``horizon``) or waypoints (``wp_times (K,)``, ``wp_poses (A, M, K, 3)``),
    ego plans from waypoints (reference point → box centre by ``ref_offset``). Only slots with prob > 0."""
    times = np.asarray(times, dtype=np.float64)
    n_actors, n_modes = prob.shape
    part = prob > 0
    slot_actor = np.repeat(np.arange(n_actors), n_modes)[part.reshape(-1)]
    if mean is not None:
        assert horizon is not None
        slot_mean = mean.reshape(n_actors * n_modes, *mean.shape[2:])[part.reshape(-1)]
        slots = polynomial_poses(slot_mean, horizon, times)
        slots[:, (times < -1e-9) | (times > horizon + 1e-9)] = np.nan
    else:
        assert wp_times is not None and wp_poses is not None
        rows = wp_poses.reshape(n_actors * n_modes, *wp_poses.shape[2:])[part.reshape(-1)]
        slots = waypoint_poses(wp_times, rows, times)
    ego = box_centres(waypoint_poses(ego_times, ego_poses, times), ref_offset)
    n_plans = ego_poses.shape[0]
    ego_half = np.broadcast_to(np.asarray(ego_extent, dtype=np.float64) / 2.0, (n_plans, 2)).copy()
    slot_half = np.asarray(extent, dtype=np.float64)[slot_actor] / 2.0
    return PeerInput(times, ego, ego_half, slots, slot_half, slot_actor, n_actors)


def subset(inp: PeerInput, plans: np.ndarray | None = None, actors: np.ndarray | None = None) -> PeerInput:
    """The same input restricted to some plans and actors (actors renumbered 0..len(actors) - 1)."""
    ego, ego_half = inp.ego, inp.ego_half
    if plans is not None:
        ego, ego_half = ego[plans], ego_half[plans]
    slots, slot_half, slot_actor, n_actors = inp.slots, inp.slot_half, inp.slot_actor, inp.n_actors
    if actors is not None:
        renumber = np.full(inp.n_actors, -1)
        renumber[actors] = np.arange(len(actors))
        keep = renumber[slot_actor] >= 0
        slots, slot_half, slot_actor = slots[keep], slot_half[keep], renumber[slot_actor[keep]]
        n_actors = len(actors)
    return PeerInput(inp.times, ego, ego_half, slots, slot_half, slot_actor, n_actors)


def _plan_first(pair_first: np.ndarray) -> np.ndarray:
    """(P,) earliest step over a (P, A) matrix of first steps (-1 = none)."""
    big = np.where(pair_first >= 0, pair_first, np.iinfo(np.int64).max)
    first = big.min(axis=1, initial=np.iinfo(np.int64).max)
    return np.where(first == np.iinfo(np.int64).max, NO_STEP, first)


def _slots_to_actors(slot_first: np.ndarray, inp: PeerInput) -> np.ndarray:
    """(P, A) per-actor first step from (P, S) per-slot first steps (-1 = none)."""
    big = np.iinfo(np.int64).max
    per_slot = np.where(slot_first >= 0, slot_first, big)
    pair = np.full((inp.n_plans, inp.n_actors), big, dtype=np.int64)
    np.minimum.at(pair.T, inp.slot_actor, per_slot.T)
    return np.where(pair == big, NO_STEP, pair)


# --- numpy SAT ---------------------------------------------------------------------------------------


def sat_overlap(ego: np.ndarray, ego_half: np.ndarray, act: np.ndarray, act_half: np.ndarray) -> np.ndarray:
    """Exact separating-axis overlap test of oriented boxes, broadcast over the leading axes.

    ``ego``/``act`` (..., 3) [x, y, yaw] box centres, ``*_half`` (..., 2) half extents. Touching overlaps.
    NaN poses never overlap."""
    ce, se = np.cos(ego[..., 2]), np.sin(ego[..., 2])
    ca, sa = np.cos(act[..., 2]), np.sin(act[..., 2])
    dx = act[..., 0] - ego[..., 0]
    dy = act[..., 1] - ego[..., 1]
    c = np.abs(ce * ca + se * sa)  # |cos(yaw_a - yaw_e)|
    s = np.abs(ce * sa - se * ca)  # |sin(yaw_a - yaw_e)|
    ea, eb = ego_half[..., 0], ego_half[..., 1]
    aa, ab = act_half[..., 0], act_half[..., 1]
    hit = np.abs(dx * ce + dy * se) <= ea + aa * c + ab * s
    hit &= np.abs(dy * ce - dx * se) <= eb + aa * s + ab * c
    hit &= np.abs(dx * ca + dy * sa) <= aa + ea * c + eb * s
    hit &= np.abs(dy * ca - dx * sa) <= ab + ea * s + eb * c
    return hit


def run_numpy_sat(inp: PeerInput, chunk_elements: int = 4_000_000) -> tuple[PeerResult, dict[str, float]]:
    """Every (plan, slot, instant) by the vectorised SAT, in chunks of instants; pair matrix."""
    t0 = time.perf_counter()
    n_plans, n_slots, n_steps = inp.n_plans, inp.n_slots, inp.n_steps
    slot_first = np.full((n_plans, n_slots), NO_STEP, dtype=np.int64)
    step_chunk = max(1, chunk_elements // max(1, n_plans * n_slots))
    ego_half = inp.ego_half[:, None, None, :]
    slot_half = inp.slot_half[None, :, None, :]
    for k0 in range(0, n_steps, step_chunk):
        k1 = min(n_steps, k0 + step_chunk)
        hit = sat_overlap(inp.ego[:, None, k0:k1], ego_half, inp.slots[None, :, k0:k1], slot_half)
        any_hit = hit.any(axis=2)
        new = any_hit & (slot_first < 0)
        if new.any():
            slot_first[new] = k0 + hit[new].argmax(axis=1)
    pair = _slots_to_actors(slot_first, inp)
    elapsed = 1e3 * (time.perf_counter() - t0)
    return PeerResult(_plan_first(pair), pair), {"query": elapsed, "total": elapsed}


# --- python-fcl --------------------------------------------------------------------------------------


def _fcl_objects(fcl: object, poses: np.ndarray, half: np.ndarray) -> list[list[object | None]]:
    """One ``fcl.CollisionObject`` per row and instant (None where the pose is NaN)."""
    out: list[list[object | None]] = []
    for r in range(poses.shape[0]):
        geom = fcl.Box(2.0 * half[r, 0], 2.0 * half[r, 1], 1.0)  # type: ignore[attr-defined]
        row: list[object | None] = []
        for k in range(poses.shape[1]):
            x, y, yaw = poses[r, k]
            if not np.isfinite(x):
                row.append(None)
                continue
            q = np.array([np.cos(0.5 * yaw), 0.0, 0.0, np.sin(0.5 * yaw)])
            tf = fcl.Transform(q, np.array([x, y, 0.0]))  # type: ignore[attr-defined]
            row.append(fcl.CollisionObject(geom, tf))  # type: ignore[attr-defined]
        out.append(row)
    return out


def run_fcl(inp: PeerInput) -> tuple[PeerResult, dict[str, float]]:
    """One ``fcl.collide`` per (plan, slot, instant), each pair until its first contact; pair matrix."""
    import fcl

    t0 = time.perf_counter()
    ego_objs = _fcl_objects(fcl, inp.ego, inp.ego_half)
    slot_objs = _fcl_objects(fcl, inp.slots, inp.slot_half)
    t1 = time.perf_counter()
    request = fcl.CollisionRequest()
    result = fcl.CollisionResult()
    collide = fcl.collide
    slot_first = np.full((inp.n_plans, inp.n_slots), NO_STEP, dtype=np.int64)
    for p, ego_row in enumerate(ego_objs):
        for s, slot_row in enumerate(slot_objs):
            for k, (e, a) in enumerate(zip(ego_row, slot_row, strict=True)):
                if e is None or a is None:
                    continue
                if collide(e, a, request, result):  # the return value is the number of contacts
                    slot_first[p, s] = k
                    break
    pair = _slots_to_actors(slot_first, inp)
    t2 = time.perf_counter()
    times = {"build": 1e3 * (t1 - t0), "query": 1e3 * (t2 - t1), "total": 1e3 * (t2 - t0)}
    return PeerResult(_plan_first(pair), pair), times


# --- shapely 2 STRtree -------------------------------------------------------------------------------


def box_corners(poses: np.ndarray, half: np.ndarray) -> np.ndarray:
    """(R, n, 4, 2) counter-clockwise corners of boxes ``poses (R, n, 3)`` with half extents ``(R, 2)``."""
    c, s = np.cos(poses[..., 2]), np.sin(poses[..., 2])
    signs = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])
    lx = signs[:, 0] * half[:, None, None, 0]  # (R, 1, 4)
    ly = signs[:, 1] * half[:, None, None, 1]
    out = np.empty((*poses.shape[:2], 4, 2))
    out[..., 0] = poses[..., 0, None] + c[..., None] * lx - s[..., None] * ly
    out[..., 1] = poses[..., 1, None] + s[..., None] * lx + c[..., None] * ly
    return out


def _polygons(poses: np.ndarray, half: np.ndarray) -> np.ndarray:
    import shapely

    corners = box_corners(poses, half)
    rings = np.concatenate([corners, corners[..., :1, :]], axis=-2)  # closed rings (R, n, 5, 2)
    polys = shapely.polygons(rings.reshape(-1, 5, 2)).reshape(poses.shape[:2])
    polys[~np.isfinite(poses[..., 0])] = None
    return polys


def run_shapely(inp: PeerInput) -> tuple[PeerResult, dict[str, float]]:
    """Per instant an STRtree of the slots' boxes, queried with every plan's box; pair matrix."""
    import shapely

    t0 = time.perf_counter()
    ego_polys = _polygons(inp.ego, inp.ego_half)
    slot_polys = _polygons(inp.slots, inp.slot_half)
    t1 = time.perf_counter()
    slot_first = np.full((inp.n_plans, inp.n_slots), NO_STEP, dtype=np.int64)
    for k in range(inp.n_steps):
        tree = shapely.STRtree(slot_polys[:, k])
        plan_idx, slot_idx = tree.query(ego_polys[:, k], predicate="intersects")
        if plan_idx.size:
            new = slot_first[plan_idx, slot_idx] < 0
            slot_first[plan_idx[new], slot_idx[new]] = k
    pair = _slots_to_actors(slot_first, inp)
    t2 = time.perf_counter()
    times = {"build": 1e3 * (t1 - t0), "query": 1e3 * (t2 - t1), "total": 1e3 * (t2 - t0)}
    return PeerResult(_plan_first(pair), pair), times


# --- CommonRoad Drivability Checker ------------------------------------------------------------------


def _commonroad_batches(pycrcc: object, poses: np.ndarray, half: np.ndarray, swept: bool) -> list[object]:
    """TimeVariantCollisionObjects of rows ``poses (R, n, 3)``, one ``OBBTrajectoryBatch`` per distinct box
    size, in row order. Time step i + 1 is instant i (start index 1)."""
    if not np.isfinite(poses).all():
        raise ValueError("commonroad peer: every slot must be valid at every instant")
    sizes, inverse = np.unique(half, axis=0, return_inverse=True)
    objects: list[object | None] = [None] * poses.shape[0]
    for j, (hl, hw) in enumerate(sizes):
        rows = np.flatnonzero(inverse.reshape(-1) == j)
        matrix = np.ascontiguousarray(poses[rows].reshape(len(rows), -1))
        start = np.ones(len(rows), dtype=np.int32)
        batch = pycrcc.OBBTrajectoryBatch(matrix, start, float(hl), float(hw))  # type: ignore[attr-defined]
        if swept:
            batch.preprocess_()
        for r, obj in zip(rows, batch.to_tvobstacle(), strict=True):
            objects[r] = obj
    return objects  # type: ignore[return-value]


def run_commonroad(inp: PeerInput, swept: bool = False) -> tuple[PeerResult, dict[str, float]]:
    """``trajectories_collision_dynamic_obstacles(method="box2d")``; first colliding instant per plan."""
    import commonroad_dc.pycrcc as pycrcc
    from commonroad_dc.collision.trajectory_queries import trajectory_queries

    t0 = time.perf_counter()
    ego_objs = _commonroad_batches(pycrcc, inp.ego, inp.ego_half, swept)
    slot_objs = _commonroad_batches(pycrcc, inp.slots, inp.slot_half, swept)
    t1 = time.perf_counter()
    steps = trajectory_queries.trajectories_collision_dynamic_obstacles(ego_objs, slot_objs, method="box2d")
    t2 = time.perf_counter()
    first = np.asarray(steps, dtype=np.int64)
    first = np.where(first >= 1, first - 1, NO_STEP)
    times = {"build": 1e3 * (t1 - t0), "query": 1e3 * (t2 - t1), "total": 1e3 * (t2 - t0)}
    return PeerResult(first), times
