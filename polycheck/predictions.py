"""``Predictions``: every predicted actor, its modes (polynomial or waypoint), probabilities and shape.

A prediction set has A actors × M modes ("slots"). A slot is either

- *polynomial*: a :class:`~polycheck.trajectory.PolyTrajectory` row (mean ``(4, d + 1)`` over
  ``tau = t / horizon``, optional log-scales), valid on ``[0, horizon]``; or
- *waypoints*: times ``(K,)`` and poses ``(K, 3)`` [x, y, yaw], checked as linear segments (position linear,
  heading linear along the shortest arc) exactly like waypoint ego plans, valid on ``[times[0],
  times[-1]]``; optional per-waypoint Laplace scales ``(K, 2)`` (linear in between).

A slot with probability 0 is padding: its numbers must be finite but it never takes part. Probabilities
are not renormalised (an actor's sum may be below 1, never above 1 + 1e-6). Times are seconds from the
prediction's reference time (t = 0, the last observed instant); positions metres; angles radians CCW
from +x.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from polycheck import basis
from polycheck._typing import ArrayLike, NDArrayBool, NDArrayFloat, NDArrayInt
from polycheck._validation import (
    as_float_array,
    as_positive_float,
    as_scalar,
    first_true_index,
    format_index,
    readonly,
)
from polycheck.errors import ArgumentError, ArgumentTypeError, located
from polycheck.movers import POLY as POLY
from polycheck.movers import WAYPOINTS as WAYPOINTS
from polycheck.movers import Derived, Movers
from polycheck.movers import WaypointTrajectory as WaypointTrajectory
from polycheck.shapes import Box, Shape, as_shape, extent_of
from polycheck.trajectory import PolyTrajectory

PROBABILITY_SUM_SLACK = 1e-6
#: Laplace scales must lie in [SCALE_MIN, SCALE_MAX] metres (log-scale polynomials: their Bernstein control
#: points over the horizon): beyond, ``exp`` and the probability integrals overflow or underflow.
SCALE_MIN = 1e-30
SCALE_MAX = 1e6


def _bernstein_rows(coef: NDArrayFloat) -> NDArrayFloat:
    """``(..., k + 1)`` Bernstein control points on tau in [0, 1] of power coefficients ``(..., k + 1)``:
    the polynomial lies between their minimum and maximum there."""
    k = coef.shape[-1] - 1
    if k == 0:
        return coef
    import math

    m = np.zeros((k + 1, k + 1))
    for i in range(k + 1):
        for j in range(i + 1):
            m[i, j] = math.comb(i, j) / math.comb(k, j)
    return np.asarray(coef @ m.T)


def check_log_scale(name: str, log_scale: NDArrayFloat) -> None:
    """Raise ``ValueError`` naming the entry if a log-scale row ``(..., C, k + 1)`` lets ``b = exp(...)``
    leave ``[SCALE_MIN, SCALE_MAX]`` over tau in [0, 1] (bounded by its Bernstein control points)."""
    if log_scale.size == 0:
        return
    points = _bernstein_rows(log_scale)
    lo, hi = float(np.log(SCALE_MIN)), float(np.log(SCALE_MAX))
    for bad, word, limit in (
        (points.max(axis=-1) > hi, "above", SCALE_MAX),
        (points.min(axis=-1) < lo, "below", SCALE_MIN),
    ):
        if bad.any():
            index = first_true_index(bad)
            value = float(points[index].max() if word == "above" else points[index].min())
            size = f"{np.exp(value):.3g} m" if abs(value) < 700 else f"exp({value:.4g}) m"
            raise ValueError(
                f"{name}{format_index(index)}: the scale b = exp(log_scale) reaches about {size}, "
                f"{word} the {'largest' if word == 'above' else 'smallest'} scale {limit:g} m"
            )


def check_scales(name: str, scales: NDArrayFloat) -> None:
    """Raise ``ValueError`` naming the entry if a Laplace scale is not within ``[SCALE_MIN, SCALE_MAX]``."""
    bad = ~((scales >= SCALE_MIN) & (scales <= SCALE_MAX))
    if bad.any():
        index = first_true_index(bad)
        raise ValueError(
            f"{name}{format_index(index)} = {float(scales[index])!r}: expected a scale in "
            f"[{SCALE_MIN:g}, {SCALE_MAX:g}] metres"
        )


@dataclass(frozen=True, eq=False)
class PolyMode:
    """One polynomial mode for :meth:`Predictions.from_actors`.

    Attributes:
        mean: ``(4, d + 1)`` coefficients over tau for [c_x, c_y, s, c].
        probability: in [0, 1]; 0 marks padding.
        log_scale: optional ``(C, k + 1)``, C = 2 or 4.
    """

    mean: ArrayLike
    probability: float
    log_scale: ArrayLike | None = None


@dataclass(frozen=True, eq=False)
class WaypointMode:
    """One waypoint mode for :meth:`Predictions.from_actors`.

    Attributes:
        times: ``(K,)`` seconds, strictly increasing.
        poses: ``(K, 3)`` [x, y, yaw].
        probability: in [0, 1].
        scales: optional ``(K, 2)`` Laplace scales of c_x, c_y along the scale frame (m).
    """

    times: ArrayLike
    poses: ArrayLike
    probability: float
    scales: ArrayLike | None = None


@dataclass(frozen=True, eq=False)
class Actor:
    """One actor for :meth:`Predictions.from_actors`: an id, a shape, its modes and scale frame (rad)."""

    id: str
    shape: Shape
    modes: Sequence[PolyMode | WaypointMode]
    scale_frame: float = 0.0


def _check_probabilities(prob: NDArrayFloat, name: str = "prob") -> None:
    bad = (prob < 0) | (prob > 1)
    if bad.any():
        index = first_true_index(bad)
        raise ValueError(
            f"{name}{format_index(index)} = {float(prob[index])!r}: expected a probability in [0, 1]"
        )
    sums = prob.sum(axis=1)
    over = sums > 1 + PROBABILITY_SUM_SLACK
    if over.any():
        a = int(np.flatnonzero(over)[0])
        raise ValueError(f"{name}[{a}]: mode probabilities sum to {float(sums[a])!r} > 1 (+1e-6)")


def _unwrap_waypoints(name: str, times: NDArrayFloat, poses: NDArrayFloat) -> NDArrayFloat:
    """Check ``times (K,)`` increasing and return ``poses`` with yaw unwrapped (shortest arc per segment)."""
    steps = np.diff(times)
    if (steps <= 0).any():
        i = int(np.flatnonzero(steps <= 0)[0]) + 1
        raise ValueError(f"{name}: times[{i}] = {float(times[i])!r} s: expected strictly increasing times")
    out = np.array(poses, dtype=np.float64, copy=True)
    out[..., 2] = np.unwrap(out[..., 2], axis=-1)
    return out


class Predictions:
    """Predicted actors: A actors × M modes, polynomial or waypoint slots, probabilities, shapes.

    Args:
        mean: ``(A, M, 4, d + 1)`` polynomial coefficients over ``tau = t / horizon`` for
            [c_x, c_y, s, c] (lowest order first); degree 0..8.
        prob: ``(A, M)`` mode probabilities in [0, 1] (0 = padding); per actor the sum is <= 1 + 1e-6.
        extent: ``(A, 2)`` [length, width] m of each actor's box (> 0); ignored where ``shapes`` names a
            shape.
        horizon: T in seconds.
        log_scale: optional ``(A, M, C, k + 1)`` log-scale coefficients (C = 2 or 4).
        scale_frame: optional ``(A,)`` radians: the axes of the independent c_x, c_y scales (0 = world).
        ids: optional A actor ids (strings); default "0", "1", ...
        shapes: optional A entries, each a :mod:`polycheck.shapes` shape or None (= the box of ``extent``).

    Raises:
        ValueError / TypeError: shapes, NaN/inf, probabilities outside [0, 1] or summing above 1, M = 0,
            non-positive extents; the message names the field and index.
    """

    def __init__(
        self,
        mean: ArrayLike,
        prob: ArrayLike,
        extent: ArrayLike,
        horizon: float,
        log_scale: ArrayLike | None = None,
        scale_frame: ArrayLike | None = None,
        ids: Sequence[Any] | None = None,
        shapes: Sequence[Shape | None] | None = None,
    ) -> None:
        mean_arr = as_float_array("mean", mean, min_ndim=4, trailing=(4, None), copy=True)
        if mean_arr.ndim != 4:
            raise ValueError(f"mean: expected shape (A, M, 4, d + 1), got {mean_arr.shape}")
        n_actors, n_modes = mean_arr.shape[:2]
        T = as_positive_float("horizon", horizon)
        size = mean_arr.shape[-1]
        if not 1 <= size <= basis.MAX_DEGREE + 1:
            raise ValueError(f"mean: degree must be in 0..{basis.MAX_DEGREE}, got shape {mean_arr.shape}")
        ls = None
        if log_scale is not None:
            ls = as_float_array("log_scale", log_scale, copy=True)
            if ls.ndim != 4 or ls.shape[:2] != (n_actors, n_modes) or ls.shape[2] not in (2, 4):
                raise ValueError(
                    f"log_scale: expected shape ({n_actors}, {n_modes}, C, k + 1) with C in (2, 4), "
                    f"got {ls.shape}"
                )
            if not 1 <= ls.shape[-1] <= basis.MAX_DEGREE + 1:
                raise ValueError(f"log_scale: degree must be in 0..{basis.MAX_DEGREE}, got shape {ls.shape}")
            check_log_scale("log_scale", ls[:, :, :2])
        self._init_common(prob, extent, scale_frame, ids, shapes, n_actors, n_modes)
        self.movers = Movers.polynomials(mean_arr, np.full((n_actors, n_modes), T))
        self._log_scale = ls
        self._has_scale = np.full((n_actors, n_modes), ls is not None)
        self._wp_scales: NDArrayFloat | None = None
        self._horizon = T

    def _init_common(
        self,
        prob: ArrayLike,
        extent: ArrayLike,
        scale_frame: ArrayLike | None,
        ids: Sequence[Any] | None,
        shapes: Sequence[Shape | None] | None,
        n_actors: int,
        n_modes: int,
    ) -> None:
        if n_modes == 0:
            raise ValueError("prob: expected at least one mode per actor (M >= 1), got M = 0")
        prob_arr = as_float_array("prob", prob, shape=(n_actors, n_modes), copy=True)
        _check_probabilities(prob_arr)
        if shapes is not None and len(shapes) != n_actors:
            raise ValueError(f"shapes: expected {n_actors} entries, got {len(shapes)}")
        ext = as_float_array("extent", extent, shape=(n_actors, 2), copy=True)
        shape_list: list[Shape] | None = None  # None: every actor is the box of its extent (built lazily)
        if shapes is None or all(given is None for given in shapes):
            bad = ~(ext > 0)
            if bad.any():
                a, j = first_true_index(bad)
                raise ValueError(f"extent[{a}, {j}] = {float(ext[a, j])!r}: expected > 0 (metres)")
        else:
            shape_list = []
            for a in range(n_actors):
                given = shapes[a]
                if given is None:
                    if not (ext[a] > 0).all():
                        j = int(np.flatnonzero(~(ext[a] > 0))[0])
                        raise ValueError(f"extent[{a}, {j}] = {float(ext[a, j])!r}: expected > 0 (metres)")
                    shape_list.append(Box(float(ext[a, 0]), float(ext[a, 1])))
                else:
                    shape_list.append(as_shape(f"shapes[{a}]", given))
                    ext[a] = extent_of(shape_list[-1])
        frame = (
            np.zeros(n_actors)
            if scale_frame is None
            else as_float_array("scale_frame", scale_frame, copy=True)
        )
        if frame.shape != (n_actors,):
            try:
                frame = np.array(np.broadcast_to(frame, (n_actors,)), dtype=np.float64)
            except ValueError as exc:
                raise ValueError(f"scale_frame: expected shape ({n_actors},), got {frame.shape}") from exc
        id_list = [str(i) for i in range(n_actors)] if ids is None else [str(i) for i in ids]
        if len(id_list) != n_actors:
            raise ValueError(f"ids: expected {n_actors} entries, got {len(id_list)}")
        if len(set(id_list)) != len(id_list):
            raise ValueError("ids: expected unique actor ids")
        self._prob = prob_arr
        self._extent = ext
        self._shapes: tuple[Shape, ...] | None = None if shape_list is None else tuple(shape_list)
        self._scale_frame = frame
        self._ids = tuple(id_list)
        self.derived = Derived()

    # -- alternative constructors ----------------------------------------------------------------------
    @classmethod
    def from_waypoints(
        cls,
        times: ArrayLike,
        poses: ArrayLike,
        prob: ArrayLike,
        extent: ArrayLike,
        scales: ArrayLike | None = None,
        scale_frame: ArrayLike | None = None,
        ids: Sequence[Any] | None = None,
        shapes: Sequence[Shape | None] | None = None,
    ) -> Predictions:
        """Waypoint actors, checked as linear segments (no refitting, no approximation).

        Args:
            times: ``(K,)`` seconds, strictly increasing (shared by every slot).
            poses: ``(A, M, K, 3)`` [x, y, yaw]; metres, radians.
            prob: ``(A, M)``; extent: ``(A, 2)``; scale_frame, ids, shapes: as in the constructor.
            scales: optional ``(A, M, K, 2)`` Laplace scales b > 0 of c_x, c_y along the scale frame (m),
                linear between waypoints.
        """
        t = as_float_array("times", times)
        if t.ndim != 1 or t.shape[0] == 0:
            raise ValueError(f"times: expected shape (K,) with K >= 1, got {t.shape}")
        pose_arr = as_float_array("poses", poses, trailing=(t.shape[0], 3))
        if pose_arr.ndim != 4:
            raise ValueError(f"poses: expected shape (A, M, {t.shape[0]}, 3), got {pose_arr.shape}")
        n_actors, n_modes = pose_arr.shape[:2]
        self = cls.__new__(cls)
        self._init_common(prob, extent, scale_frame, ids, shapes, n_actors, n_modes)
        unwrapped = _unwrap_waypoints("times", t, pose_arr)
        sc = None
        if scales is not None:
            sc = as_float_array("scales", scales, shape=(n_actors, n_modes, t.shape[0], 2), copy=True)
            check_scales("scales", sc)
        self.movers = Movers.waypoints(
            np.ascontiguousarray(np.broadcast_to(t, (n_actors, n_modes, t.shape[0]))),
            unwrapped,
            np.full((n_actors, n_modes), t.shape[0], dtype=np.int64),
        )
        self._log_scale = None
        self._has_scale = np.full((n_actors, n_modes), sc is not None)
        self._wp_scales = sc
        self._horizon = float(t[-1])
        return self

    @classmethod
    def from_actors(cls, actors: Sequence[Actor], horizon: float | None = None) -> Predictions:
        """Ragged input: actors with different numbers of modes, degrees and kinds.

        Means are padded to the largest degree with zero high-order coefficients (exact), log-scales to the
        largest scale degree (exact), modes with ``probability = 0`` slots, waypoint modes to the longest
        waypoint list (the extra entries are never read). Where modes give log-scales for C = 2 and C = 4
        components, only the position components (c_x, c_y) are kept: they are all the kernel reads.

        Args:
            actors: the actors (:class:`Actor`).
            horizon: T in seconds: the polynomial modes' horizon (required if any) and the prediction's
                (default: the longest waypoint list).
        """
        n_actors = len(actors)
        for a, actor in enumerate(actors):
            if not isinstance(actor, Actor):
                raise ArgumentTypeError(
                    f"actors[{a}]: expected polycheck.predictions.Actor, got {type(actor).__name__}",
                    "actors",
                    (a,),
                )
            if len(actor.modes) == 0:
                raise ArgumentError(
                    f"actors[{a}].modes: expected at least one mode", "actors", (a,), ("actors", a, "modes")
                )
        n_modes = max((len(actor.modes) for actor in actors), default=1)
        poly_modes = [
            (a, m, mode)
            for a, actor in enumerate(actors)
            for m, mode in enumerate(actor.modes)
            if isinstance(mode, PolyMode)
        ]
        wp_modes = [
            (a, m, mode)
            for a, actor in enumerate(actors)
            for m, mode in enumerate(actor.modes)
            if isinstance(mode, WaypointMode)
        ]
        for a, actor in enumerate(actors):
            for m, mode in enumerate(actor.modes):
                if not isinstance(mode, (PolyMode, WaypointMode)):
                    raise ArgumentTypeError(
                        f"actors[{a}].modes[{m}]: expected PolyMode or WaypointMode",
                        "actors",
                        (a, m),
                        ("actors", a, "modes", m),
                    )
        T = None
        if poly_modes and horizon is None:
            raise ArgumentError("horizon: required when any mode is polynomial", "horizon")
        if horizon is not None:
            with located("horizon"):
                T = as_positive_float("horizon", horizon)
        means, log_scales = {}, {}
        size, ls_size, ls_components = 1, 1, set()
        for a, m, mode in poly_modes:
            with located("actors", (a, m), ("actors", a, "modes", m, "mean")):
                arr = as_float_array(f"actors[{a}].modes[{m}].mean", mode.mean, trailing=(4, None))
                if arr.ndim != 2 or not 1 <= arr.shape[1] <= basis.MAX_DEGREE + 1:
                    raise ValueError(
                        f"actors[{a}].modes[{m}].mean: expected shape (4, d + 1), d in 0..8, got {arr.shape}"
                    )
            means[(a, m)] = arr
            size = max(size, arr.shape[1])
            if mode.log_scale is not None:
                with located("actors", (a, m), ("actors", a, "modes", m, "log_scale")):
                    ls = as_float_array(f"actors[{a}].modes[{m}].log_scale", mode.log_scale)
                    if (
                        ls.ndim != 2
                        or ls.shape[0] not in (2, 4)
                        or not 1 <= ls.shape[1] <= basis.MAX_DEGREE + 1
                    ):
                        raise ValueError(
                            f"actors[{a}].modes[{m}].log_scale: expected shape (C, k + 1), C in (2, 4), "
                            f"got {ls.shape}"
                        )
                    check_log_scale(f"actors[{a}].modes[{m}].log_scale", ls[:2])
                log_scales[(a, m)] = ls
                ls_size = max(ls_size, ls.shape[1])
                ls_components.add(ls.shape[0])
        wp = {}
        n_points = 0
        for a, m, mode in wp_modes:
            name = f"actors[{a}].modes[{m}]"
            with located("actors", (a, m), ("actors", a, "modes", m, "times")):
                t = as_float_array(f"{name}.times", mode.times)
                if t.ndim != 1 or t.shape[0] == 0:
                    raise ValueError(f"{name}.times: expected shape (K,) with K >= 1, got {t.shape}")
            with located("actors", (a, m), ("actors", a, "modes", m, "poses")):
                poses = as_float_array(f"{name}.poses", mode.poses, shape=(t.shape[0], 3))
            with located("actors", (a, m), ("actors", a, "modes", m, "times")):
                unwrapped = _unwrap_waypoints(name, t, poses)
            sc = None
            if mode.scales is not None:
                with located("actors", (a, m), ("actors", a, "modes", m, "scales")):
                    sc = as_float_array(f"{name}.scales", mode.scales, shape=(t.shape[0], 2))
                    check_scales(f"{name}.scales", sc)
            wp[(a, m)] = (t, unwrapped, sc)
            n_points = max(n_points, t.shape[0])

        prob = np.zeros((n_actors, n_modes))
        for a, actor in enumerate(actors):
            for m, mode in enumerate(actor.modes):
                with located("actors", (a, m), ("actors", a, "modes", m, "probability")):
                    prob[a, m] = as_scalar(f"actors[{a}].modes[{m}].probability", mode.probability)
                    if not 0.0 <= prob[a, m] <= 1.0:
                        raise ValueError(
                            f"actors[{a}].modes[{m}].probability = {float(prob[a, m])!r}: expected a "
                            "probability in [0, 1]"
                        )
            total = float(prob[a].sum())
            if total > 1.0 + PROBABILITY_SUM_SLACK:
                raise ArgumentError(
                    f"actors[{a}].modes: mode probabilities sum to {total!r} > 1 (+1e-6)",
                    "actors",
                    (a,),
                    ("actors", a, "modes"),
                )
        frames = []
        for a, actor in enumerate(actors):
            with located("actors", (a,), ("actors", a, "scale_frame")):
                frames.append(as_scalar(f"actors[{a}].scale_frame", actor.scale_frame))
        self = cls.__new__(cls)
        with located("actors"):  # probabilities, shapes, ids: the messages name the actor
            self._init_common(
                prob,
                np.ones((n_actors, 2)),
                frames,
                [actor.id for actor in actors],
                [actor.shape for actor in actors],
                n_actors,
                n_modes,
            )
        components = 4 if ls_components == {4} else 2
        mean = np.zeros((n_actors, n_modes, 4, size))
        mean[..., 3, 0] = 1.0  # padding slots: a valid heading
        mv = Movers.polynomials(
            mean, np.full((n_actors, n_modes), 1.0 if T is None else T), n_points, end=0.0 if T is None else T
        )
        self.movers = mv
        self._log_scale = np.zeros((n_actors, n_modes, components, ls_size)) if log_scales else None
        self._has_scale = np.zeros((n_actors, n_modes), dtype=bool)
        self._wp_scales = (
            np.ones((n_actors, n_modes, n_points, 2)) if any(v[2] is not None for v in wp.values()) else None
        )
        for (a, m), arr in means.items():
            mv.mean[a, m] = 0.0
            mv.mean[a, m, :, : arr.shape[1]] = arr
        for (a, m), ls in log_scales.items():
            assert self._log_scale is not None
            self._log_scale[a, m, :, : ls.shape[1]] = ls[:components]
            self._has_scale[a, m] = True
        for (a, m), (t, poses, sc) in wp.items():
            k = t.shape[0]
            mv.kind[a, m] = WAYPOINTS
            mv.wp_times[a, m, :k] = t
            mv.wp_times[a, m, k:] = t[-1]
            mv.wp_poses[a, m, :k] = poses
            mv.wp_poses[a, m, k:] = poses[-1]
            mv.wp_count[a, m] = k
            mv.start[a, m] = t[0]
            mv.end[a, m] = t[-1]
            if sc is not None:
                assert self._wp_scales is not None
                self._wp_scales[a, m, :k] = sc
                self._wp_scales[a, m, k:] = sc[-1]
                self._has_scale[a, m] = True
        # the given horizon is the prediction's (static obstacles are checked up to it even when every
        # mode is a shorter waypoint list); without one, the longest waypoint list sets it
        ends = [float(v[0][-1]) for v in wp.values()]
        self._horizon = T if T is not None else (max(ends) if ends else 1.0)
        return self

    @classmethod
    def concat(cls, *sets: Predictions) -> Predictions:
        """Stack the actors of several prediction sets (any kinds); modes, degrees and waypoint lists are
        padded exactly as in :meth:`from_actors`. Actor ids must stay unique."""
        if not sets:
            raise ValueError("concat: expected at least one Predictions")
        for i, p in enumerate(sets):
            if not isinstance(p, Predictions):
                raise TypeError(f"concat: argument {i} is {type(p).__name__}, expected Predictions")
        n_modes = max(p.n_modes for p in sets)
        n_points = max(p.movers.n_points for p in sets)
        scaled = [p for p in sets if p._log_scale is not None]
        ls_size = max((p._log_scale.shape[-1] for p in scaled if p._log_scale is not None), default=1)
        components = (
            4
            if scaled and all(p._log_scale is not None and p._log_scale.shape[2] == 4 for p in scaled)
            else 2
        )
        log_scales, has_scale, wp_scales, prob = [], [], [], []
        for p in sets:
            a = p.n_actors
            ls = np.zeros((a, n_modes, components, ls_size))
            if p._log_scale is not None:
                ls[:, : p.n_modes, :, : p._log_scale.shape[-1]] = p._log_scale[:, :, :components]
            log_scales.append(ls)
            has = np.zeros((a, n_modes), dtype=bool)
            has[:, : p.n_modes] = p._has_scale
            has_scale.append(has)
            ws = np.ones((a, n_modes, n_points, 2))
            if p._wp_scales is not None:
                ws[:, : p.n_modes, : p._wp_scales.shape[2]] = p._wp_scales
            wp_scales.append(ws)
            pr = np.zeros((a, n_modes))
            pr[:, : p.n_modes] = p._prob
            prob.append(pr)
        self = cls.__new__(cls)
        self._init_common(
            np.concatenate(prob),
            np.concatenate([p._extent for p in sets]),
            np.concatenate([p._scale_frame for p in sets]),
            [i for p in sets for i in p._ids],
            None if all(p._shapes is None for p in sets) else [s for p in sets for s in p.shapes],
            sum(p.n_actors for p in sets),
            n_modes,
        )
        self.movers = Movers.stack([p.movers for p in sets], (n_modes,))
        self._log_scale = np.concatenate(log_scales) if scaled else None
        self._has_scale = np.concatenate(has_scale)
        self._wp_scales = np.concatenate(wp_scales) if any(p._wp_scales is not None for p in sets) else None
        self._horizon = max(p._horizon for p in sets)
        return self

    # -- attributes -------------------------------------------------------------------------------------
    @property
    def n_actors(self) -> int:
        """A."""
        return int(self._prob.shape[0])

    @property
    def n_modes(self) -> int:
        """M."""
        return int(self._prob.shape[1])

    def __len__(self) -> int:
        return self.n_actors

    def __repr__(self) -> str:
        n_wp = int((self.movers.kind == WAYPOINTS).sum())
        return (
            f"Predictions(actors={self.n_actors}, modes={self.n_modes}, degree={self.movers.size - 1}, "
            f"waypoint_slots={n_wp}, horizon={self._horizon})"
        )

    @property
    def horizon(self) -> float:
        """Seconds: the latest instant any slot covers (the polynomial horizon T for polynomial sets)."""
        return self._horizon

    @property
    def mean(self) -> NDArrayFloat:
        """``(A, M, 4, d + 1)`` polynomial coefficients (waypoint slots: a constant placeholder)."""
        return readonly(self.movers.mean)

    @property
    def prob(self) -> NDArrayFloat:
        """``(A, M)`` mode probabilities."""
        return readonly(self._prob)

    @property
    def extent(self) -> NDArrayFloat:
        """``(A, 2)`` [length, width] m (of the body-frame bounding box for non-box shapes)."""
        return readonly(self._extent)

    @property
    def log_scale(self) -> NDArrayFloat | None:
        """``(A, M, C, k + 1)`` or None."""
        return None if self._log_scale is None else readonly(self._log_scale)

    @property
    def scale_frame(self) -> NDArrayFloat:
        """``(A,)`` radians."""
        return readonly(self._scale_frame)

    @property
    def ids(self) -> tuple[str, ...]:
        """The A actor ids."""
        return self._ids

    @property
    def shapes(self) -> tuple[Shape, ...]:
        """The A body-frame shapes."""
        if self._shapes is None:  # boxes of the extents, made on first use (a check does not need them)
            self._shapes = tuple(Box(float(length), float(width)) for length, width in self._extent)
        return self._shapes

    @property
    def boxes_only(self) -> bool:
        """Whether every actor is the centred box of its ``extent`` (no shape was given)."""
        return self._shapes is None or all(type(shape) is Box for shape in self._shapes)

    @property
    def kind(self) -> NDArrayInt:
        """``(A, M)`` 0 = polynomial slot, 1 = waypoint slot."""
        view: NDArrayInt = self.movers.kind.view()
        view.flags.writeable = False
        return view

    @property
    def start_time(self) -> NDArrayFloat:
        """``(A, M)`` first instant each slot covers (s)."""
        return readonly(self.movers.start)

    @property
    def end_time(self) -> NDArrayFloat:
        """``(A, M)`` last instant each slot covers (s)."""
        return readonly(self.movers.end)

    def trajectory(self, actor: int, mode: int) -> Any:
        """The slot's motion as an object with ``pose(t)`` ``(n, 3)`` (a PolyTrajectory, with the slot's
        log-scales where it has them, or a :class:`~polycheck.movers.WaypointTrajectory`)."""
        mv = self.movers
        if mv.kind[actor, mode] != POLY:
            return mv.trajectory((actor, mode))
        ls = None
        if self._log_scale is not None and self._has_scale[actor, mode]:
            ls = self._log_scale[actor, mode]
        return PolyTrajectory(
            mv.mean[actor, mode], float(mv.poly_horizon[actor, mode]), ls, self._scale_frame[actor]
        )

    @property
    def has_scale(self) -> NDArrayBool:
        """``(A, M)`` bool: slots with Laplace scales (log-scales or waypoint scales)."""
        view: NDArrayBool = self._has_scale.view()
        view.flags.writeable = False
        return view

    @property
    def waypoint_scale_table(self) -> NDArrayFloat | None:
        """``(A, M, K, 2)`` Laplace scales (m) of the waypoint slots' c_x, c_y at each waypoint (entries
        past a slot's ``wp_count`` and of slots without scales are placeholders), or None."""
        return None if self._wp_scales is None else readonly(self._wp_scales)

    def waypoint_scales(self, actor: int, mode: int) -> NDArrayFloat | None:
        """``(K, 2)`` Laplace scales (m) of a waypoint slot's c_x, c_y at its waypoints, or None."""
        if (
            self.movers.kind[actor, mode] != WAYPOINTS
            or self._wp_scales is None
            or not self._has_scale[actor, mode]
        ):
            return None
        return readonly(self._wp_scales[actor, mode, : int(self.movers.wp_count[actor, mode])])

    def pose(self, actor: int, mode: int, t: ArrayLike) -> NDArrayFloat:
        """``(n, 3)`` [x, y, yaw] of one slot at times ``t`` (s) inside its validity interval."""
        return np.asarray(self.trajectory(actor, mode).pose(t), dtype=np.float64)

    def select(self, actors: Sequence[int] | NDArrayInt) -> Predictions:
        """A prediction set with only the given actors (indices into this one), in that order."""
        idx = np.asarray(actors, dtype=np.int64).reshape(-1)
        if idx.size and (idx.min() < -self.n_actors or idx.max() >= self.n_actors):
            raise ValueError(f"actors: indices must be in [0, {self.n_actors}), got {idx.tolist()}")
        out = Predictions.__new__(Predictions)
        out._init_common(
            self._prob[idx],
            self._extent[idx],
            self._scale_frame[idx],
            [self._ids[i] for i in idx],
            None if self._shapes is None else [self._shapes[i] for i in idx],
            len(idx),
            self.n_modes,
        )
        out.movers = self.movers.take(idx)
        out._log_scale = None if self._log_scale is None else self._log_scale[idx]
        out._has_scale = self._has_scale[idx]
        out._wp_scales = None if self._wp_scales is None else self._wp_scales[idx]
        out._horizon = self._horizon
        return out

    def with_shapes(self, shapes: Sequence[Shape | None]) -> Predictions:
        """The same actors and modes with other body shapes (A entries; None = the box of the current
        extent); extents are those of the new shapes."""
        out = self.select(np.arange(self.n_actors))
        out._init_common(
            self._prob, self._extent, self._scale_frame, self._ids, shapes, self.n_actors, self.n_modes
        )
        return out

    def participating(self, min_probability: float = 0.0) -> NDArrayFloat:
        """``(A, M)`` bool: slots that take part (prob > 0 and prob >= ``min_probability``)."""
        return np.asarray((self._prob > 0) & (self._prob >= min_probability))
