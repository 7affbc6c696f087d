"""The motion table of ``Predictions`` and ``EgoPlans``, and what a check derives from them once.

Both value objects describe moving boxes the same way, one *row* per prediction slot (batch ``(A, M)``) or
per plan (batch ``(P,)``). A row is either

- *polynomial* (``kind`` 0): ``mean (4, D)`` power coefficients of [c_x, c_y, s, c] over
  ``tau = t / poly_horizon``; or
- *waypoints* (``kind`` 1): the first ``wp_count`` entries of ``wp_times (K,)`` s and ``wp_poses (K, 3)``
  [x, y, yaw unwrapped], linear in between; the entries after them repeat the last one and are never read.

Either way the row is valid on ``[start, end]`` seconds (its own clock: the prediction's for slots, the
plan's for plans). Placeholders keep every row well formed: waypoint rows carry the constant heading
``mean[..., 3, 0] = 1`` and ``poly_horizon = 1``; polynomial rows carry zero waypoints.

:class:`Movers` is the one definition of this layout: the constructors of both classes fill it and
:mod:`polycheck.scene`, :mod:`polycheck.checking` and :mod:`polycheck.testing` read it (``.movers``).
:class:`Derived` holds the tables a check derives from an (immutable) value object, so that the next
check on the same object reuses them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from polycheck._typing import ArrayLike, NDArrayFloat, NDArrayInt
from polycheck._validation import as_float_array
from polycheck.trajectory import PolyTrajectory

POLY, WAYPOINTS = 0, 1


@dataclass(frozen=True, eq=False)
class Movers:
    """Rows of moving boxes (see the module docstring); every array leads with the batch shape ``B``.

    Attributes:
        kind: ``B`` int64, 0 polynomial, 1 waypoints.
        mean: ``(*B, 4, D)`` power coefficients over tau of [c_x, c_y, s, c] (waypoint rows: a constant).
        poly_horizon: ``B`` s, the T of ``tau = t / T`` (waypoint rows: 1).
        wp_times: ``(*B, K)`` s; wp_poses: ``(*B, K, 3)`` [x, y, yaw unwrapped] m, rad; wp_count: ``B``
            int64 waypoints in use (polynomial rows: 0).
        start, end: ``B`` s, the interval the row covers.
    """

    kind: NDArrayInt
    mean: NDArrayFloat
    poly_horizon: NDArrayFloat
    wp_times: NDArrayFloat
    wp_poses: NDArrayFloat
    wp_count: NDArrayInt
    start: NDArrayFloat
    end: NDArrayFloat

    @classmethod
    def polynomials(
        cls, mean: NDArrayFloat, horizon: ArrayLike, n_points: int = 0, end: ArrayLike | None = None
    ) -> Movers:
        """Polynomial rows ``mean (*B, 4, D)`` with horizons ``horizon`` (``B``, or broadcast to it), valid
        on ``[0, end]`` (default ``[0, horizon]``); ``n_points`` zero waypoints each (for stacking)."""
        batch = mean.shape[:-2]
        T = np.empty(batch)
        T[...] = horizon
        stop = T.copy()
        if end is not None:
            stop[...] = end
        return cls(
            np.full(batch, POLY, dtype=np.int64),
            mean,
            T,
            np.zeros((*batch, n_points)),
            np.zeros((*batch, n_points, 3)),
            np.zeros(batch, dtype=np.int64),
            np.zeros(batch),
            stop,
        )

    @classmethod
    def waypoints(
        cls, times: NDArrayFloat, poses: NDArrayFloat, count: NDArrayInt, end: NDArrayFloat | None = None
    ) -> Movers:
        """Waypoint rows from validated, padded, unwrapped tables ``times (*B, K)``, ``poses (*B, K, 3)``
        with ``count`` (``B``) waypoints in use; valid from the first waypoint to the last in use, or to
        ``end`` (``B``) when given."""
        batch = count.shape
        mean = np.zeros((*batch, 4, 1))
        mean[..., 3, 0] = 1.0
        if end is None:  # the last waypoint in use (fancy indexing: take_along_axis costs ~10 us more)
            rows = times.reshape(-1, times.shape[-1])
            end = rows[np.arange(rows.shape[0]), count.reshape(-1) - 1].reshape(batch)
        return cls(
            np.full(batch, WAYPOINTS, dtype=np.int64),
            mean,
            np.ones(batch),
            times,
            poses,
            count,
            times[..., 0].copy(),
            end,
        )

    @property
    def size(self) -> int:
        """D, the number of polynomial coefficients per component."""
        return int(self.mean.shape[-1])

    @property
    def n_points(self) -> int:
        """K, the waypoint table's length."""
        return int(self.wp_times.shape[-1])

    def take(self, index: Any) -> Movers:
        """The rows ``index`` selects on the first batch axis (numpy indexing)."""
        return Movers(**{f.name: getattr(self, f.name)[index] for f in fields(self)})

    def flat(self) -> Movers:
        """The same rows with the batch flattened to ``(N,)`` (views where numpy can)."""
        n, k, d = self.kind.size, self.wp_times.shape[-1], self.mean.shape[-1]
        return Movers(
            self.kind.reshape(n),
            self.mean.reshape(n, 4, d),
            self.poly_horizon.reshape(n),
            self.wp_times.reshape(n, k),
            self.wp_poses.reshape(n, k, 3),
            self.wp_count.reshape(n),
            self.start.reshape(n),
            self.end.reshape(n),
        )

    def padded(self, batch: tuple[int, ...], size: int, n_points: int) -> Movers:
        """The rows in a larger table: batch ``batch`` (each axis >= this one's), ``size`` coefficients and
        ``n_points`` waypoints. Exact: higher coefficients are zero, extra waypoints repeat the last one
        (never read), extra rows are empty polynomial rows (constant heading, valid on ``[0, 0]``)."""
        here = tuple(slice(0, n) for n in self.kind.shape)
        k = self.n_points

        def grow(arr: Any, trailing: tuple[int, ...], fill: float = 0.0) -> Any:
            out = np.full((*batch, *trailing), fill, dtype=arr.dtype)
            out[here + tuple(slice(0, n) for n in arr.shape[len(here) :])] = arr
            return out

        mean = grow(self.mean, (4, size))
        extra = np.ones(batch, dtype=bool)
        extra[here] = False
        mean[extra, 3, 0] = 1.0
        wp_times = grow(self.wp_times, (n_points,))
        wp_poses = grow(self.wp_poses, (n_points, 3))
        if k and n_points > k:
            wp_times[here + (slice(k, None),)] = self.wp_times[..., -1:]  # noqa: RUF005 (3.10)
            wp_poses[here + (slice(k, None),)] = self.wp_poses[..., -1:, :]  # noqa: RUF005 (3.10)
        return Movers(
            kind=grow(self.kind, ()),
            mean=mean,
            poly_horizon=grow(self.poly_horizon, (), 1.0),
            wp_times=wp_times,
            wp_poses=wp_poses,
            wp_count=grow(self.wp_count, ()),
            start=grow(self.start, ()),
            end=grow(self.end, ()),
        )

    @staticmethod
    def stack(tables: Sequence[Movers], inner: tuple[int, ...] = ()) -> Movers:
        """The rows of several tables, one after the other on the first axis; the other batch axes are
        padded to ``inner``, coefficients and waypoints to the largest table's (:meth:`padded`)."""
        size = max(t.size for t in tables)
        n_points = max(t.n_points for t in tables)
        grown = [t.padded((t.kind.shape[0], *inner), size, n_points) for t in tables]
        return Movers(**{f.name: np.concatenate([getattr(t, f.name) for t in grown]) for f in fields(Movers)})

    def trajectory(self, index: tuple[int, ...]) -> Any:
        """Row ``index``'s motion: a :class:`~polycheck.trajectory.PolyTrajectory` (without scales) or a
        :class:`WaypointTrajectory`; either has ``pose(t) -> (n, 3)``."""
        if self.kind[index] == POLY:
            return PolyTrajectory(self.mean[index], float(self.poly_horizon[index]))
        k = int(self.wp_count[index])
        return WaypointTrajectory(self.wp_times[index][:k], self.wp_poses[index][:k])


class WaypointTrajectory:
    """Linear interpolation of waypoints: position linear, heading linear along the shortest arc.

    Args:
        times: ``(K,)`` seconds, strictly increasing.
        poses: ``(K, 3)`` [x, y, yaw] with yaw unwrapped (consecutive differences in (-pi, pi]).
    """

    def __init__(self, times: ArrayLike, poses: ArrayLike) -> None:
        self.times = as_float_array("times", times)
        self.poses = as_float_array("poses", poses, shape=(self.times.shape[0], 3))

    def pose(self, t: ArrayLike) -> NDArrayFloat:
        """``(n, 3)`` [x, y, yaw] (yaw not wrapped); raises outside ``[times[0], times[-1]]``."""
        tt = np.atleast_1d(as_float_array("t", t))
        lo, hi = self.times[0], self.times[-1]
        bad = (tt < lo - 1e-9) | (tt > hi + 1e-9)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise ValueError(f"t[{i}] = {float(tt[i])!r} s: expected {lo} <= t <= {hi} s")
        if self.times.shape[0] == 1:
            return np.repeat(self.poses, tt.shape[0], axis=0)
        return np.stack([np.interp(tt, self.times, self.poses[:, j]) for j in range(3)], axis=-1)


@dataclass(eq=False)
class Derived:
    """Tables a check derives from one immutable ``Predictions`` / ``EgoPlans`` and keeps on it.

    Owned by :mod:`polycheck.scene` and :mod:`polycheck.checking`; a new value object starts empty (its
    constructors, ``select`` and ``concat`` included), so nothing stale is ever reused.
    """

    kernel_tables: Any = None  # scene: slot tables (predictions) or mover table + ego corners (plans)
    shapes: Any = None  # scene: the shapes' pieces and hulls (predictions)
    groups: Any = None  # scene: (group_size, bounds, order) of the broad phase (plans)
    interleave: Any = None  # numba_run: the groups dealt out to threads (plans)
    heading_floor_ok: bool = False  # request: the heading floor was checked
    non_native: Any = None  # api: actors whose shapes the kernels do not take (predictions)


__all__ = ["POLY", "WAYPOINTS", "Derived", "Movers", "WaypointTrajectory"]
