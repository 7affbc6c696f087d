"""One-pass kernels that turn fresh input arrays into the tables the checking kernels read.

A planner builds new ``EgoPlans`` / ``Predictions`` every cycle, so these run on every check, not once per
object: each replaces a chain of numpy passes (NaN scans, ``np.unwrap``, ``cos``/``sin`` of strided
views, a recursive median split in Python) by one compiled loop. Each has a numpy reference that defines
its result bit for bit (``tests/test_fresh_tables.py``); the validation kernels only *accept* — on anything
unusual they return a failure and the caller's numpy path raises the named error.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from polycheck._typing import NDArrayFloat, NDArrayInt


@njit(cache=True, nogil=True, inline="always")
def _np_mod(a: float, b: float) -> float:  # pragma: no cover - compiled
    """``np.mod`` of two floats (numpy's ``npy_divmod``: fmod, then the divisor's sign)."""
    mod = np.fmod(a, b)
    if mod != 0.0:
        if (b < 0.0) != (mod < 0.0):
            mod += b
    else:
        mod = math.copysign(0.0, b)
    return mod


@njit(cache=True, nogil=True)
def scan_waypoints(
    times: NDArrayFloat, poses: NDArrayFloat, out_t: NDArrayFloat, out_p: NDArrayFloat, count: NDArrayInt
) -> bool:  # pragma: no cover - compiled
    """Validate waypoint plans without an explicit end and fill their tables; False on anything unusual.

    Args:
        times: ``(1, K)`` shared or ``(P, K)`` per plan, seconds on the plan clock.
        poses: ``(P, K, 3)`` [x, y, yaw]; a waypoint with a NaN component ends its plan (padding).
        out_t, out_p: ``(P, K)``, ``(P, K, 3)`` written: padding repeats the plan's last waypoint, yaw
            unwrapped exactly as ``np.unwrap`` does along the plan.
        count: ``(P,)`` written: waypoints per plan.

    Returns:
        True when every plan has >= 1 waypoint, finite times strictly increasing over its waypoints, no
        +-inf anywhere, no finite component after its padding starts; False otherwise (the caller's checked
        path names the problem).
    """
    n_plans, n_points = poses.shape[0], poses.shape[1]
    shared = times.shape[0] == 1
    for r in range(times.shape[0]):
        for i in range(n_points):
            if math.isinf(times[r, i]):
                return False
    for p in range(n_plans):
        r = 0 if shared else p
        n = n_points
        for i in range(n_points):
            x, y, h = poses[p, i, 0], poses[p, i, 1], poses[p, i, 2]
            if math.isinf(x) or math.isinf(y) or math.isinf(h):
                return False
            if n == n_points:
                if math.isnan(x) or math.isnan(y) or math.isnan(h):
                    n = i
                elif math.isnan(times[r, i]) or (i > 0 and not times[r, i] > times[r, i - 1]):
                    return False
            elif not (math.isnan(x) and math.isnan(y) and math.isnan(h)):
                return False  # a finite component after the padding began
        if n == 0:
            return False
        count[p] = n
        for i in range(n_points):
            j = i if i < n else n - 1
            out_t[p, i] = times[r, j]
            out_p[p, i, 0] = poses[p, j, 0]
            out_p[p, i, 1] = poses[p, j, 1]
        # np.unwrap(yaw, axis=1) with period 2 pi, operation for operation (same bits)
        correction = 0.0
        previous = poses[p, 0, 2]
        out_p[p, 0, 2] = previous
        for i in range(1, n_points):
            current = poses[p, i if i < n else n - 1, 2]
            dd = current - previous
            if not abs(dd) < math.pi:  # np.unwrap's correction is 0 below the half period
                ddmod = _np_mod(dd + math.pi, 2.0 * math.pi) - math.pi
                if ddmod == -math.pi and dd > 0.0:
                    ddmod = math.pi
                correction += ddmod - dd
            else:
                correction += 0.0  # numpy's cumsum adds the zeros too (-0.0 + 0.0 is +0.0)
            out_p[p, i, 2] = current + correction
            previous = current
    return True


@njit(cache=True, nogil=True)
def fill_waypoint_rows(
    wp_times: NDArrayFloat, wp_poses: NDArrayFloat, mw: NDArrayFloat
) -> None:  # pragma: no cover - compiled
    """``mw (N, K, 6)`` = [t, x, y, yaw, cos yaw, sin yaw] of ``wp_times (N, K)``, ``wp_poses (N, K, 3)``."""
    for r in range(wp_times.shape[0]):
        for i in range(wp_times.shape[1]):
            yaw = wp_poses[r, i, 2]
            mw[r, i, 0] = wp_times[r, i]
            mw[r, i, 1] = wp_poses[r, i, 0]
            mw[r, i, 2] = wp_poses[r, i, 1]
            mw[r, i, 3] = yaw
            mw[r, i, 4] = math.cos(yaw)
            mw[r, i, 5] = math.sin(yaw)


@njit(cache=True, nogil=True)
def median_split_groups(
    feats: NDArrayFloat, group_size: int, order: NDArrayInt, bounds: NDArrayInt
) -> int:  # pragma: no cover - compiled
    """Recursive median splits (a k-d tree) of ``feats (P, F)`` into groups of at most ``group_size`` rows.

    A range splits along the feature of widest spread (the first on ties), rows ranked by a stable sort,
    the left part rounded up to whole groups; ranges are visited depth first, left first — the
    order of :func:`polycheck.testing.tables.median_split_reference`.

    Args:
        order: ``(P,)`` written: the rows, group by group.
        bounds: ``(P + 1,)`` written: ``bounds[:G + 1]`` are the groups' offsets into ``order``.

    Returns:
        G, the number of groups (0 when P = 0).
    """
    n, n_feat = feats.shape
    bounds[0] = 0
    if n == 0:
        return 0
    for i in range(n):
        order[i] = i
    stack_lo = np.empty(2 * n + 2, dtype=np.int64)
    stack_hi = np.empty(2 * n + 2, dtype=np.int64)
    top = 0
    stack_lo[0], stack_hi[0] = 0, n
    top = 1
    n_groups = 0
    bounds[0] = 0
    column = np.empty(n)
    while top > 0:
        top -= 1
        lo, hi = stack_lo[top], stack_hi[top]
        size = hi - lo
        if size <= group_size:
            n_groups += 1
            bounds[n_groups] = hi
            continue
        axis, widest = 0, -1.0
        for f in range(n_feat):
            fmin, fmax = feats[order[lo], f], feats[order[lo], f]
            for i in range(lo + 1, hi):
                v = feats[order[i], f]
                fmin = min(fmin, v)
                fmax = max(fmax, v)
            if fmax - fmin > widest:
                widest, axis = fmax - fmin, f
        for i in range(size):
            column[i] = feats[order[lo + i], axis]
        ranked = np.argsort(column[:size], kind="mergesort")
        rows = order[lo:hi].copy()
        for i in range(size):
            order[lo + i] = rows[ranked[i]]
        half = math.ceil(size / 2 / group_size) * group_size
        stack_lo[top], stack_hi[top] = lo + half, hi  # the right part, visited after the left
        stack_lo[top + 1], stack_hi[top + 1] = lo, lo + half
        top += 2
    return n_groups
