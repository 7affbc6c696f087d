"""``EgoPlans``: a batch of candidate ego trajectories (waypoints or polynomials) with the ego's box.

Poses are those of the plan's *reference point* (e.g. the rear axle); the box centre lies ``ref_offset``
metres ahead of it along the heading. Waypoint plans are linear between waypoints (position linear,
heading linear along the shortest arc); polynomial plans are :class:`~polycheck.trajectory.PolyTrajectory`
rows, each with its own horizon. Plan times are on the *plan's* clock; ``check(plan_time_offset=...)``
maps them onto the prediction's.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from polycheck import basis
from polycheck._typing import ArrayLike, NDArrayFloat, NDArrayInt
from polycheck._validation import as_float_array, first_true_index, format_index, readonly
from polycheck.kernels.tables import scan_waypoints
from polycheck.movers import POLY, WAYPOINTS, Derived, Movers


def _per_plan(name: str, value: ArrayLike, n_plans: int, trailing: tuple[int, ...] = ()) -> NDArrayFloat:
    arr = as_float_array(name, value)
    try:
        return np.array(np.broadcast_to(arr, (n_plans, *trailing)), dtype=np.float64)
    except ValueError as exc:
        raise ValueError(
            f"{name}: expected shape {trailing or '()'} or {(n_plans, *trailing)}, got {arr.shape}"
        ) from exc


def _scan(times: ArrayLike, poses: ArrayLike) -> tuple[NDArrayFloat, NDArrayFloat, NDArrayInt] | None:
    """:func:`~polycheck.kernels.tables.scan_waypoints` of plans without ``end_time``: their padded,
    unwrapped tables, or None for anything the checked path must look at (and name)."""
    try:
        p, t = np.asarray(poses), np.asarray(times)
    except (ValueError, TypeError):
        return None
    if p.dtype.kind not in "iuf" or t.dtype.kind not in "iuf" or p.ndim != 3 or p.shape[-1] != 3:
        return None
    n_plans, n_points = p.shape[:2]
    if n_plans == 0 or n_points == 0:
        return None
    if t.shape == (n_points,):
        t = t.reshape(1, n_points)
    elif t.shape != (n_plans, n_points):
        return None
    out_t, out_p = np.empty((n_plans, n_points)), np.empty((n_plans, n_points, 3))
    count = np.empty(n_plans, dtype=np.int64)
    ok = scan_waypoints(
        np.ascontiguousarray(t, dtype=np.float64),
        np.ascontiguousarray(p, dtype=np.float64),
        out_t,
        out_p,
        count,
    )
    return (out_t, out_p, count) if ok else None


class EgoPlans:
    """Candidate ego plans. Build with :meth:`from_waypoints`, :meth:`from_polynomials` or :meth:`concat`.

    Attributes (read-only):
        kind: ``(P,)`` 0 = polynomial, 1 = waypoints.
        extent: ``(P, 2)`` [length, width] m of the ego box.
        ref_offset: ``(P,)`` m from the reference point forward to the box centre.
        start_time, end_time: ``(P,)`` s on the plan clock.
    """

    def __init__(self, movers: Movers, extent: NDArrayFloat, ref_offset: NDArrayFloat) -> None:
        """Internal: use the constructors below (they validate; this does not)."""
        self.movers = movers  # (P,) rows on the plan clock
        self._extent = extent
        self._ref_offset = ref_offset
        self.derived = Derived()

    @staticmethod
    def _common(extent: ArrayLike, ref_offset: ArrayLike, n_plans: int) -> tuple[NDArrayFloat, NDArrayFloat]:
        ext = _per_plan("extent", extent, n_plans, (2,))
        bad = ~(ext > 0)
        if bad.any():
            index = first_true_index(bad)
            raise ValueError(f"extent{format_index(index)} = {float(ext[index])!r}: expected > 0 (metres)")
        return ext, _per_plan("ref_offset", ref_offset, n_plans)

    @classmethod
    def from_waypoints(
        cls,
        times: ArrayLike,
        poses: ArrayLike,
        extent: ArrayLike,
        ref_offset: ArrayLike = 0.0,
        end_time: ArrayLike | None = None,
    ) -> EgoPlans:
        """Waypoint plans.

        Args:
            times: ``(K,)`` or ``(P, K)`` seconds on the plan clock, strictly increasing (up to each plan's
                end).
            poses: ``(P, K, 3)`` [x, y, yaw] of the reference point; metres, radians.
            extent: ``(2,)`` or ``(P, 2)`` [length, width] m.
            ref_offset: scalar or ``(P,)`` m.
            end_time: optional ``(P,)`` s: plans shorter than K end there; waypoints after it may be NaN
                (padding). Without it, trailing all-NaN waypoints mark the end.
        """
        if end_time is None:  # the planner's cycle: one compiled pass when the input is valid
            fast = _scan(times, poses)
            if fast is not None:
                wp_times, wp_poses, count = fast
                ext, offset = cls._common(extent, ref_offset, count.shape[0])
                return cls._waypoint_batch(wp_times, wp_poses, count, ext, offset, None)
        pose_arr = as_float_array("poses", poses, finite=True, allow_nan=True)
        if pose_arr.ndim != 3 or pose_arr.shape[-1] != 3:
            raise ValueError(f"poses: expected shape (P, K, 3), got {pose_arr.shape}")
        n_plans, n_points = pose_arr.shape[:2]
        if n_points == 0:
            raise ValueError("poses: expected at least one waypoint per plan (K >= 1), got K = 0")
        t = as_float_array("times", times, finite=True, allow_nan=True)
        if t.ndim == 1:
            t = np.broadcast_to(t, (n_plans, t.shape[0]))
        if t.shape != (n_plans, n_points):
            raise ValueError(f"times: expected shape ({n_points},) or ({n_plans}, {n_points}), got {t.shape}")
        nan_rows = np.isnan(pose_arr).any(axis=-1)
        index = np.arange(n_points)
        if end_time is None:
            count = np.where(np.any(nan_rows, axis=1), np.argmax(nan_rows, axis=1), n_points).astype(np.int64)
        else:
            ends = _per_plan("end_time", end_time, n_plans)
            valid = np.isfinite(t) & (t <= ends[:, None] + 1e-9)
            count = np.where(valid.all(axis=1), n_points, np.argmin(valid, axis=1)).astype(np.int64)
            # an end between two waypoints keeps the segment it cuts (the next waypoint must be finite)
            rows = np.arange(n_plans)
            nxt = np.minimum(count, n_points - 1)
            cut = (count < n_points) & (count > 0)
            cut &= np.isfinite(t[rows, nxt]) & np.isfinite(pose_arr[rows, nxt]).all(axis=1)
            cut &= ends > t[rows, np.maximum(count - 1, 0)] + 1e-9
            count = np.where(cut, count + 1, count)
        ext, offset = cls._common(extent, ref_offset, n_plans)
        if (count == 0).any():
            p = int(np.flatnonzero(count == 0)[0])
            raise ValueError(f"poses[{p}]: plan {p} has no waypoint (K >= 1 needed before its end)")
        inside = index[None, :] < count[:, None]  # (P, K) waypoints that belong to the plan
        full = bool((count == n_points).all())
        bad_t = ~np.isfinite(t) if full else inside & ~np.isfinite(t)
        if bad_t.any():
            p, i = first_true_index(bad_t)
            raise ValueError(f"times[{p}, {i}] = {float(t[p, i])!r}: expected a finite time")
        bad_p = ~np.isfinite(pose_arr) if full else inside[:, :, None] & ~np.isfinite(pose_arr)
        if bad_p.any():
            p, i, c = first_true_index(bad_p)
            raise ValueError(
                f"poses[{p}, {i}, {c}] = {float(pose_arr[p, i, c])!r}: expected a finite number "
                "(NaN only as padding after the plan's end)"
            )
        if end_time is None:
            after = ~inside & np.isfinite(pose_arr).any(axis=-1)
            if after.any():
                p, i = first_true_index(after)
                raise ValueError(f"poses[{p}, {i}]: a finite waypoint after NaN padding (pass end_time=)")
        steps_ok = np.diff(t, axis=1) > 0
        if not full:
            steps_ok |= ~inside[:, 1:]
        if not steps_ok.all():
            p, i = first_true_index(~steps_ok)
            raise ValueError(
                f"times[{p}, {i + 1}] = {float(t[p, i + 1])!r} s: expected strictly increasing times"
            )
        last = count - 1
        if (count == n_points).all():  # the common case: no padding
            wp_times = np.array(t, dtype=np.float64)
            wp_poses = np.array(pose_arr, dtype=np.float64)
        else:  # padding repeats each plan's last waypoint (never read past the plan's end)
            gather = np.minimum(index[None, :], last[:, None])
            wp_times = np.take_along_axis(np.where(inside, t, 0.0), gather, axis=1)
            wp_poses = np.take_along_axis(
                np.where(inside[:, :, None], pose_arr, 0.0), gather[:, :, None], axis=1
            )
        wp_poses[:, :, 2] = np.unwrap(wp_poses[:, :, 2], axis=1)  # shortest arc between waypoints
        return cls._waypoint_batch(wp_times, wp_poses, count, ext, offset, None if end_time is None else ends)

    @classmethod
    def _waypoint_batch(
        cls,
        wp_times: NDArrayFloat,
        wp_poses: NDArrayFloat,
        count: NDArrayInt,
        ext: NDArrayFloat,
        offset: NDArrayFloat,
        ends: NDArrayFloat | None,
    ) -> EgoPlans:
        """The plans of validated, padded, unwrapped waypoint tables (``count`` waypoints each)."""
        end = None
        if ends is not None:
            start = wp_times[:, 0]
            end = wp_times[np.arange(count.shape[0]), count - 1]
            early = ends < start
            if early.any():
                p = int(np.flatnonzero(early)[0])
                raise ValueError(f"end_time[{p}] = {float(ends[p])!r} s: before the plan's first waypoint")
            end = np.minimum(ends, end)
        return cls(Movers.waypoints(wp_times, wp_poses, count, end), ext, offset)

    @classmethod
    def from_polynomials(
        cls, mean: ArrayLike, horizon: ArrayLike, extent: ArrayLike, ref_offset: ArrayLike = 0.0
    ) -> EgoPlans:
        """Polynomial plans: ``mean (P, 4, d + 1)`` over ``tau = t / horizon`` of the reference point.

        Args:
            mean: ``(P, 4, d + 1)`` [c_x, c_y, s, c] coefficients, degree 0..8.
            horizon: scalar or ``(P,)`` seconds (> 0); plan p covers ``[0, horizon[p]]`` on the plan clock.
            extent, ref_offset: as in :meth:`from_waypoints`.
        """
        mean_arr = as_float_array("mean", mean, trailing=(4, None), copy=True)
        if mean_arr.ndim != 3 or not 1 <= mean_arr.shape[-1] <= basis.MAX_DEGREE + 1:
            raise ValueError(f"mean: expected shape (P, 4, d + 1) with d in 0..8, got {mean_arr.shape}")
        n_plans = mean_arr.shape[0]
        T = _per_plan("horizon", horizon, n_plans)
        if (T <= 0).any():
            i = int(np.flatnonzero(T <= 0)[0])
            raise ValueError(f"horizon[{i}] = {float(T[i])!r}: expected > 0 seconds")
        ext, offset = cls._common(extent, ref_offset, n_plans)
        return cls(Movers.polynomials(mean_arr, T, n_points=1), ext, offset)

    @classmethod
    def concat(cls, *batches: EgoPlans) -> EgoPlans:
        """Stack plan batches of any kinds; each polynomial plan keeps its own horizon."""
        if not batches:
            raise ValueError("concat: expected at least one EgoPlans")
        for i, b in enumerate(batches):
            if not isinstance(b, EgoPlans):
                raise TypeError(f"concat: argument {i} is {type(b).__name__}, expected EgoPlans")
        return cls(
            Movers.stack([b.movers for b in batches]),
            np.concatenate([b._extent for b in batches]),
            np.concatenate([b._ref_offset for b in batches]),
        )

    # -- attributes -------------------------------------------------------------------------------------
    @property
    def n_plans(self) -> int:
        """P."""
        return int(self.movers.kind.shape[0])

    def __len__(self) -> int:
        return self.n_plans

    def __repr__(self) -> str:
        return f"EgoPlans(plans={self.n_plans}, waypoint_plans={int((self.movers.kind == WAYPOINTS).sum())})"

    @property
    def kind(self) -> NDArrayInt:
        """``(P,)`` 0 = polynomial, 1 = waypoints."""
        view: NDArrayInt = self.movers.kind.view()
        view.flags.writeable = False
        return view

    @property
    def extent(self) -> NDArrayFloat:
        """``(P, 2)`` [length, width] m."""
        return readonly(self._extent)

    @property
    def ref_offset(self) -> NDArrayFloat:
        """``(P,)`` m."""
        return readonly(self._ref_offset)

    @property
    def start_time(self) -> NDArrayFloat:
        """``(P,)`` s on the plan clock."""
        return readonly(self.movers.start)

    @property
    def end_time(self) -> NDArrayFloat:
        """``(P,)`` s on the plan clock."""
        return readonly(self.movers.end)

    def pose(self, plan: int, t: ArrayLike) -> NDArrayFloat:
        """``(n, 3)`` [x, y, yaw] of the reference point of one plan at plan-clock times ``t``."""
        return np.asarray(self.movers.trajectory((plan,)).pose(t), dtype=np.float64)

    def box_pose(self, plan: int, t: ArrayLike) -> NDArrayFloat:
        """``(n, 3)`` [x, y, yaw] of the ego box centre (``ref_offset`` ahead of the reference point)."""
        pose = self.pose(plan, t)
        off = float(self._ref_offset[plan])
        pose[:, 0] += off * np.cos(pose[:, 2])
        pose[:, 1] += off * np.sin(pose[:, 2])
        return pose

    def waypoints(self, plan: int) -> tuple[NDArrayFloat, NDArrayFloat]:
        """``(times (K,), poses (K, 3))`` of a waypoint plan (plan clock; yaw unwrapped)."""
        mv = self.movers
        if mv.kind[plan] != WAYPOINTS:
            raise ValueError(f"plan {plan} is a polynomial plan (see polynomial())")
        k = int(mv.wp_count[plan])
        return readonly(mv.wp_times[plan, :k]), readonly(mv.wp_poses[plan, :k])

    def polynomial(self, plan: int) -> tuple[NDArrayFloat, float]:
        """``(mean (4, d + 1), horizon s)`` of a polynomial plan."""
        mv = self.movers
        if mv.kind[plan] != POLY:
            raise ValueError(f"plan {plan} is a waypoint plan (see waypoints())")
        return readonly(mv.mean[plan]), float(mv.poly_horizon[plan])

    def select(self, index: Sequence[int] | NDArrayInt | slice) -> EgoPlans:
        """A sub-batch of plans (numpy indexing on the plan axis)."""
        idx = np.arange(self.n_plans)[index]
        return EgoPlans(self.movers.take(idx), self._extent[idx], self._ref_offset[idx])
