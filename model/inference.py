"""Inference: raw actor histories in, world-frame :class:`polycheck.predictions.Predictions` out.

:class:`Predictor` wraps one checkpoint. :meth:`Predictor.predict` takes the histories of every actor of
a scene (times in seconds relative to the prediction time, t = 0 the last history instant), resamples each
to the model's 10 Hz history grid ``-history_s .. 0``, builds each target's actor frame and its nearest
neighbours exactly as :mod:`polycheck_model.data` does for training, runs the network once for all actors
and converts the output (:mod:`polycheck_model.convert`). Everything is vectorised over actors: 100 actors
cost one forward pass.
"""

from __future__ import annotations

import hashlib
import math
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np
import torch
from polycheck_model.checkpoint import load_checkpoint
from polycheck_model.convert import mode_probabilities, polynomial_predictions, waypoint_predictions
from polycheck_model.data import MOVE_MIN_M, STEP_S, NDArrayBool, NDArrayF64, NDArrayI64
from polycheck_model.heads import PolynomialHead
from polycheck_model.network import Batch, PredictorNetwork

from polycheck.predictions import SCALE_MAX, SCALE_MIN, Predictions
from polycheck.tracks import AGENT_TYPES

DEFAULT_CHECKPOINT: Final = Path(__file__).resolve().parent / "checkpoints" / "default.pt"
"""The shipped checkpoint (vehicles)."""
TIME_SLACK_S: Final = 1e-3
"""A history may start up to this much after ``-history_s`` (rounding of client clocks)."""
NEIGHBOUR_RADIUS_M: Final = 40.0


class HistoryError(ValueError):
    """An actor's history cannot be used; ``index`` is the actor's position in the request."""

    def __init__(self, index: int, field: str, reason: str) -> None:
        self.index = index
        self.field = field
        self.reason = reason
        super().__init__(f"actors[{index}].{field}: {reason}")


class PredictionError(ValueError):
    """The network's output for one actor cannot be a prediction (not finite, or a Laplace scale outside
    ``[SCALE_MIN, SCALE_MAX]`` m); ``index`` is the actor's position in the request, as in
    :class:`HistoryError`. A history far outside the training data (e.g. a jump of kilometres between two
    samples) gets here rather than to an overflow in the library."""

    def __init__(self, index: int, reason: str) -> None:
        self.index = index
        self.reason = reason
        super().__init__(f"actors[{index}]: {reason}")


class SceneError(ValueError):
    """:meth:`Predictor.predict_many`: ``error`` (a :class:`HistoryError` or :class:`PredictionError`)
    happened in ``scenes[scene]``."""

    def __init__(self, scene: int, error: ValueError) -> None:
        self.scene = scene
        self.error = error
        super().__init__(f"scenes[{scene}].{error}")


@dataclass(frozen=True)
class ActorHistory:
    """One actor's recent past.

    Attributes:
        id: actor id (unique in a request).
        times: ``(K,)`` seconds relative to the prediction time, strictly increasing, ``times[-1]`` = 0.
        poses: ``(K, 3)`` [x, y, yaw] (m, rad; yaw NaN when unknown, e.g. pedestrians).
        extent: ``(2,)`` [length, width] m.
        agent_type: one of :data:`polycheck.tracks.AGENT_TYPES`.
    """

    id: str
    times: NDArrayF64
    poses: NDArrayF64
    extent: NDArrayF64
    agent_type: str = "vehicle"


def resample_histories(
    actors: Sequence[ActorHistory], history_s: float, required: Sequence[bool] | None = None
) -> NDArrayF64:
    """Resample to ``(A, H, 3)`` poses on the grid ``-history_s, ..., 0`` (linear; yaw unwrapped first).

    Args:
        actors: the histories.
        history_s: seconds of history.
        required: per actor, whether it must cover the whole grid (targets; default all). Other actors
            (neighbours only) may be shorter: their rows are NaN before their first sample, as a
            neighbour's partial history is masked in training.

    Raises:
        HistoryError: a history that does not end at 0 or is not increasing, or a required one that does
            not cover the grid.
    """
    steps = round(history_s / STEP_S)
    grid = np.asarray(STEP_S * np.arange(-steps, 1), dtype=np.float64)
    out = np.empty((len(actors), grid.size, 3))
    fast = _on_the_grid(actors, grid)
    if fast is not None:
        return fast
    for a, actor in enumerate(actors):
        t = np.asarray(actor.times, dtype=np.float64)
        if t.ndim != 1 or t.size < 2:
            raise HistoryError(a, "times", f"expected at least 2 samples, got {t.size}")
        if not np.all(np.diff(t) > 0):
            raise HistoryError(a, "times", "expected strictly increasing times")
        if abs(t[-1]) > TIME_SLACK_S:
            raise HistoryError(a, "times", f"the last time is {t[-1]!r} s: expected 0 (the prediction time)")
        must = True if required is None else bool(required[a])
        if must and t[0] > -history_s + TIME_SLACK_S:
            raise HistoryError(
                a,
                "times",
                f"history spans {-t[0]:.3f} s: the model needs {history_s:g} s "
                f"(times from -{history_s:g} to 0)",
            )
        poses = np.asarray(actor.poses, dtype=np.float64)
        g = np.clip(grid, t[0], t[-1])
        out[a, :, 0] = np.interp(g, t, poses[:, 0])
        out[a, :, 1] = np.interp(g, t, poses[:, 1])
        out[a, :, 2] = np.interp(g, t, np.unwrap(poses[:, 2])) if np.isfinite(poses[:, 2]).all() else np.nan
        out[a, grid < t[0] - TIME_SLACK_S] = np.nan
    return out


def _on_the_grid(actors: Sequence[ActorHistory], grid: NDArrayF64) -> NDArrayF64 | None:
    """Stack the poses when every history has the same times ending with the grid (no interpolation).

    None otherwise (the general, per-actor path then interpolates and validates).
    """
    n = grid.size
    lengths = {np.shape(actor.times)[0] if np.ndim(actor.times) == 1 else -1 for actor in actors}
    if len(lengths) != 1 or min(lengths) < n:
        return None
    times = np.array([actor.times for actor in actors], dtype=np.float64)
    if not np.all(np.abs(times[:, -n:] - grid) <= 1e-9):
        return None
    poses = np.array([np.asarray(actor.poses, dtype=np.float64)[-n:] for actor in actors])
    if poses.shape != (len(actors), n, 3):
        return None
    yaw = poses[..., 2]
    known = np.isfinite(yaw).all(axis=1)
    if not (known | np.isnan(yaw).all(axis=1)).all() or not np.isfinite(poses[..., :2]).all():
        return None
    poses[known, :, 2] = np.unwrap(yaw[known], axis=1)
    return poses


#: Targets whose neighbours :func:`build_batch` transforms at once (bounds its temporaries to ~30 MB).
TARGET_BLOCK: Final = 2048
#: Candidate pairs :func:`nearest_neighbours` holds at once (bounds its temporary memory: about 100 bytes a
#: pair, so about 25 MB).
PAIR_CHUNK: Final = 1 << 18
#: Up to this many actors :func:`nearest_neighbours` sorts the dense distance matrix (the reference
#: itself): for a planner's 100 actors it is 6x faster than the grid, whose set-up then dominates.
DENSE_MAX: Final = 256


def nearest_neighbours(positions: NDArrayF64, k: int, radius: float) -> tuple[NDArrayI64, NDArrayBool]:
    """Each actor's ``k`` nearest other actors within ``radius`` (m), nearest first, ties by index.

    Exactly what a stable argsort of the dense ``A x A`` distance matrix (``np.hypot`` of the coordinate
    differences, infinite diagonal) keeps, without building it: actors are binned in a uniform grid of
    cells at least ``radius`` wide, so an actor's candidates are the actors of its 3 x 3 block of cells, and
    time and memory grow with the candidate pairs (A x actors nearby), not with A squared. Targets are
    taken a bounded number of pairs at a time, and each target's ``k`` best are selected by partitioning
    (linear), not by sorting all its candidates.

    Args:
        positions: ``(A, 2)`` [x, y] m; a non-finite row is nobody's neighbour and has none.
        k: neighbour slots.
        radius: m (inclusive, like ``dist <= radius``).

    Returns:
        ``order`` ``(A, min(k, A))`` actor indices and ``near`` ``(A, min(k, A))``: whether the slot holds
        a neighbour. Neighbours fill each row from the left; empty slots hold the row's own index.
    """
    pos = np.asarray(positions, dtype=np.float64)
    n = pos.shape[0]
    kk = min(int(k), n)
    order = np.repeat(np.arange(n, dtype=np.int64)[:, None], kk, axis=1)
    near = np.zeros((n, kk), dtype=np.bool_)
    valid = np.flatnonzero(np.isfinite(pos).all(axis=1))
    if kk == 0 or valid.size < 2 or not radius >= 0:
        return order, near
    p = pos[valid]
    if valid.size <= DENSE_MAX:
        with np.errstate(over="ignore", invalid="ignore"):  # far-apart huge coordinates: inf, too far
            d = np.hypot(p[:, None, 0] - p[None, :, 0], p[:, None, 1] - p[None, :, 1])
        np.fill_diagonal(d, np.inf)
        d[~(d <= radius)] = np.inf
        best = np.argsort(d, axis=1, kind="stable")[:, :kk]  # ties: the lower index first
        found = np.isfinite(np.take_along_axis(d, best, axis=1))
        m = best.shape[1]
        order[valid, :m] = np.where(found, valid[best], valid[:, None])
        near[valid, :m] = found
        return order, near
    # Cells a little wider than the radius: floor(x / cell) is rounded, and the margin (relative, plus a
    # term for the rounding of large coordinates) keeps every pair with dist <= radius in adjacent cells;
    # and wide enough that the key (x cell * width + y cell) fits in int64 whatever the coordinates.
    scale = float(np.abs(p).max())
    span = float((p.max(axis=0) - p.min(axis=0)).max())
    cell = max(radius * (1.0 + 1e-9) + 1e-15 * scale, span / 2.0**30, 1e-300)
    ij = np.floor(p / cell).astype(np.int64)
    ij -= ij.min(axis=0) - 1  # >= 1, so that the neighbouring cells -1 .. +1 stay >= 0
    width = int(ij[:, 1].max()) + 2
    key = ij[:, 0] * width + ij[:, 1]
    by_cell = np.argsort(key, kind="stable")  # the actors of one cell are contiguous
    cells, starts, counts = np.unique(key[by_cell], return_index=True, return_counts=True)
    offsets = np.array([dx * width + dy for dx in (-1, 0, 1) for dy in (-1, 0, 1)], dtype=np.int64)
    # per (valid actor, neighbouring cell): where that cell's members start in by_cell, and how many
    wanted = key[:, None] + offsets[None, :]  # (V, 9)
    slot = np.clip(np.searchsorted(cells, wanted), 0, cells.size - 1)
    hit = cells[slot] == wanted
    first = np.where(hit, starts[slot], 0)
    count = np.where(hit, counts[slot], 0)
    per_actor = count.sum(axis=1)
    # Chunks of targets with similar candidate counts, each padded to a (targets, longest) matrix of at
    # most PAIR_CHUNK entries (one target at least).
    targets = np.argsort(per_actor, kind="stable")
    sizes = per_actor[targets]
    none = n  # an index after every actor: padding, sorts last
    s = 0
    while s < targets.size:
        rows_cost = np.arange(1, targets.size - s + 1) * sizes[s:]  # increasing: sizes are sorted
        e = s + max(1, int(np.searchsorted(rows_cost, PAIR_CHUNK, side="right")))
        chunk, width_l = targets[s:e], int(sizes[e - 1])
        s = e
        nt = chunk.size
        c = count[chunk].ravel()
        total = int(c.sum())
        row = np.repeat(np.repeat(np.arange(nt), 9), c)
        run_start = np.repeat(np.cumsum(c) - c, c)  # each cell run's start in the flattened pairs
        member = by_cell[np.arange(total) - run_start + np.repeat(first[chunk].ravel(), c)]
        row_size = per_actor[chunk]
        col = np.arange(total) - np.repeat(np.cumsum(row_size) - row_size, row_size)
        me = chunk[row]
        d = np.hypot(p[me, 0] - p[member, 0], p[me, 1] - p[member, 1])
        d[(member == me) | ~(d <= radius)] = np.inf  # not a neighbour: itself, or too far
        dist = np.full((nt, width_l), np.inf)
        dist[row, col] = d
        index = np.full((nt, width_l), none, dtype=np.int64)
        index[row, col] = valid[member]
        if width_l > kk:
            # keep each row's kk best (distance, index) pairs: those closer than the kk-th distance, and
            # of those at exactly that distance the lowest indices (a second partition, on the index)
            kth = np.partition(dist, kk - 1, axis=1)[:, kk - 1 : kk]
            closer = dist < kth
            tied = (dist == kth) & np.isfinite(dist)
            need = kk - closer.sum(axis=1)
            lowest = np.sort(np.partition(np.where(tied, index, none), kk - 1, axis=1)[:, :kk], axis=1)
            cut = np.where(need > 0, lowest[np.arange(nt), np.clip(need - 1, 0, kk - 1)], -1)
            keep = closer | (tied & (index <= cut[:, None]))
            pick = np.argsort(~keep, axis=1, kind="stable")[:, :kk]  # the kept ones first (at most kk)
            dist = np.where(np.take_along_axis(keep, pick, axis=1), np.take_along_axis(dist, pick, 1), np.inf)
            index = np.take_along_axis(index, pick, axis=1)
        ranked = np.lexsort((index, dist), axis=1)  # by distance, then index
        dist = np.take_along_axis(dist, ranked, axis=1)
        index = np.take_along_axis(index, ranked, axis=1)
        found = np.isfinite(dist)
        me_global = valid[chunk]
        m = dist.shape[1]
        order[me_global, :m] = np.where(found, index, me_global[:, None])
        near[me_global, :m] = found
    return order, near


def build_batch(
    grid_poses: NDArrayF64, extents: NDArrayF64, types: Sequence[str], neighbours: int
) -> tuple[Batch, NDArrayF64]:
    """Network inputs for every actor as a target, and the actor frames.

    Rows of actors with a partial history (NaN positions) are only valid as neighbours. Neighbours come from
    :func:`nearest_neighbours` (a uniform grid: time and memory grow with the actors nearby, not with A
    squared; 20,000 actors took 0.35 s and 70 MB here, against 71 s and 9.2 GB for the dense A x A search).

    Args:
        grid_poses: ``(A, H, 3)`` from :func:`resample_histories` (yaw NaN = unknown; x NaN = not seen).
        extents: ``(A, 2)`` m.
        types: A agent types.
        neighbours: K.

    Returns:
        The batch and ``(A, 3)`` origins [x0, y0, yaw0].
    """
    n_actors, h = grid_poses.shape[:2]
    has_yaw = np.isfinite(grid_poses[:, -1, 2])
    disp = np.nan_to_num(grid_poses[:, -1, :2] - grid_poses[:, max(0, h - 6), :2])
    moved = np.hypot(disp[:, 0], disp[:, 1]) > MOVE_MIN_M
    yaw0 = np.where(
        has_yaw, np.nan_to_num(grid_poses[:, -1, 2]), np.where(moved, np.arctan2(disp[:, 1], disp[:, 0]), 0.0)
    )
    origin = np.stack([grid_poses[:, -1, 0], grid_poses[:, -1, 1], yaw0], axis=1)
    cos0, sin0 = np.cos(yaw0), np.sin(yaw0)

    def local(poses: NDArrayF64, yaw_known: NDArrayF64, rows: slice = slice(None)) -> NDArrayF64:
        """Map ``(A, J, H, 3)`` world poses to ``(A, J, H, 4)`` in the frames of targets ``rows`` (NaN stays
        NaN)."""
        dx = poses[..., 0] - origin[rows, None, None, 0]
        dy = poses[..., 1] - origin[rows, None, None, 1]
        c, s_ = cos0[rows, None, None], sin0[rows, None, None]
        out = np.empty((*poses.shape[:-1], 4))
        out[..., 0] = c * dx + s_ * dy
        out[..., 1] = -s_ * dx + c * dy
        ang = np.nan_to_num(poses[..., 2] - yaw0[rows, None, None])
        out[..., 2] = np.where(yaw_known, np.sin(ang), 0.0)
        out[..., 3] = np.where(yaw_known, np.cos(ang), 1.0)
        return out

    history = np.nan_to_num(local(grid_poses[:, None], has_yaw[:, None, None])[:, 0])
    k = neighbours
    nb = np.zeros((n_actors, k, h, 4), dtype=np.float32)
    nbm = np.zeros((n_actors, k, h), dtype=np.float32)
    nbe = np.zeros((n_actors, k, 2), dtype=np.float32)
    if k and n_actors > 1:
        # the K nearest by distance at t0 within the radius (ties by actor index, as in training); only
        # those are transformed
        order, near = nearest_neighbours(grid_poses[:, -1, :2], k, NEIGHBOUR_RADIUS_M)  # (A, k')
        kk = order.shape[1]
        # a block of targets at a time: the float64 temporaries are ~10x the float32 output
        for start in range(0, n_actors, TARGET_BLOCK):
            rows = slice(start, start + TARGET_BLOCK)
            o, found = order[rows], near[rows]
            rel = local(grid_poses[o], has_yaw[o][..., None], rows)  # (B, k', H, 4)
            seen = np.isfinite(rel[..., 0]) & found[..., None]
            nb[rows, :kk] = np.where(seen[..., None], np.nan_to_num(rel), 0.0)
            nbm[rows, :kk] = seen
            nbe[rows, :kk] = np.where(found[..., None], extents[o], 0.0)
    speed = np.hypot(*(history[:, -1, :2] - history[:, -3, :2]).T) / (2 * STEP_S)
    type_index = np.array([AGENT_TYPES.index(t) for t in types], dtype=np.int64)
    batch = Batch(
        history=torch.from_numpy(history.astype(np.float32)),
        neighbours=torch.from_numpy(nb),
        neighbour_mask=torch.from_numpy(nbm),
        neighbour_extent=torch.from_numpy(nbe),
        extent=torch.from_numpy(np.asarray(extents, dtype=np.float32)),
        agent_type=torch.from_numpy(type_index),
        speed0=torch.from_numpy(speed.astype(np.float32)),
    )
    return batch, origin


class Predictor:
    """One trained network, ready to predict (thread-safe: one forward pass at a time).

    Args:
        network: the network (eval mode).
        meta: the checkpoint's meta dict.
        threads: torch intra-op threads for inference (1 is fastest for small batches on shared cores).
    """

    def __init__(
        self, network: PredictorNetwork, meta: dict[str, Any] | None = None, threads: int = 1
    ) -> None:
        self.network = network.eval()
        self.meta = dict(meta or {})
        self.threads = int(threads)
        self._lock = threading.Lock()
        # the last lane map's digest and index: a planner sends the same map cycle after cycle, and
        # indexing it (validation, simplification, segments) is a tenth of a 100-actor prediction
        self._lane_index: tuple[bytes, Any] | None = None

    def lane_index(self, lanes: Sequence[NDArrayF64]) -> Any:
        """The :class:`polycheck_model.lanes.LaneIndex` of ``lanes``, reused while the same map is sent.

        The key is a BLAKE2 digest of every line's shape and float64 bytes, so any change of a
        coordinate builds a new index.

        Raises:
            ValueError: a line that is not ``(k, 2)`` or not finite (see ``LaneIndex``).
        """
        from polycheck_model.lanes import LaneIndex

        digest = hashlib.blake2b(digest_size=16)
        arrays = []
        for i, line in enumerate(lanes):
            try:
                a = np.ascontiguousarray(line, dtype=np.float64)
            except (TypeError, ValueError):
                raise ValueError(f"lanes[{i}]: expected a (k, 2) array of numbers [x, y] in metres") from None
            digest.update(np.asarray(a.shape, dtype=np.int64).tobytes())
            digest.update(a.tobytes())
            arrays.append(a)
        key = digest.digest()
        cached = self._lane_index
        if cached is not None and cached[0] == key:
            return cached[1]
        index = LaneIndex(arrays)
        self._lane_index = (key, index)
        return index

    @classmethod
    def from_checkpoint(cls, path: str | Path = DEFAULT_CHECKPOINT, threads: int = 1) -> Predictor:
        """Load a checkpoint (see :func:`polycheck_model.checkpoint.load_checkpoint` for the errors)."""
        network, meta = load_checkpoint(path)
        return cls(network, meta, threads)

    @property
    def history_s(self) -> float:
        """Seconds of history the model needs."""
        return float(self.network.config.history_s)

    @property
    def horizon_s(self) -> float:
        """The prediction horizon T (s)."""
        return float(self.network.config.horizon_s)

    @property
    def label(self) -> str:
        """The head's short name (e.g. "P2")."""
        return self.network.config.label

    @property
    def uses_lanes(self) -> bool:
        """Whether the network has a lane encoder (it then predicts best with ``lanes``)."""
        return self.network.config.lanes > 0

    def predict(
        self,
        actors: Sequence[ActorHistory],
        targets: Sequence[int] | None = None,
        lanes: Sequence[NDArrayF64] | None = None,
    ) -> Predictions:
        """World-frame predictions (one slot per mode; ids kept) for ``actors[targets]`` (default: all).

        Every actor of ``actors`` is a neighbour candidate of every target; only targets need the whole
        ``history_s`` of history. ``lanes``: lane centre lines ``[(k, 2)]`` in the map frame (m), in their
        direction of travel, used by a model with a lane encoder (:mod:`polycheck_model.lanes`; ignored
        otherwise; None: no lane context, every lane slot masked).

        Raises:
            HistoryError: a history too short or malformed (``index`` into ``actors``).
            ValueError: no actors.
        """
        batch, origin, extents, ids = self._prepare(actors, targets, lanes)
        try:
            return self.predict_batch(batch, origin, extents, ids)
        except PredictionError as exc:
            index = exc.index if targets is None else int(targets[exc.index])
            raise PredictionError(index, exc.reason) from None

    def predict_many(
        self,
        scenes: Sequence[Sequence[ActorHistory]],
        targets: Sequence[Sequence[int] | None] | None = None,
        lanes: Sequence[Sequence[NDArrayF64] | None] | None = None,
    ) -> list[Predictions]:
        """:meth:`predict` for many scenes (or many instants of one) in one forward pass.

        Each scene's actors are only each other's neighbours; the result ``k`` is what
        ``predict(scenes[k], targets[k], lanes[k])`` gives (to float32 rounding of the batched matrix
        products). It saves little time (40 scenes of 30 actors: 1.0–1.3x a call per scene, on a busy
        machine; the inputs are still prepared scene by scene): it is for evaluation code that wants one
        call.

        Args:
            scenes: per scene, its actors (histories ending at that scene's prediction time).
            targets: per scene, the actors to predict (None: all), or None for all of every scene.
            lanes: per scene, its lane centre lines (map frame, m) or None; None for no lanes anywhere.

        Raises:
            SceneError: a history or an output of ``scenes[k]`` cannot be used (``.scene``, ``.error``).
            ValueError: ``targets`` / ``lanes`` not one per scene, or a scene without actors.
        """
        n = len(scenes)
        for name, per_scene in (("targets", targets), ("lanes", lanes)):
            if per_scene is not None and len(per_scene) != n:
                raise ValueError(f"{name}: expected one entry per scene ({n}), got {len(per_scene)}")
        parts = []
        for k, actors in enumerate(scenes):
            try:
                parts.append(
                    self._prepare(
                        actors,
                        None if targets is None else targets[k],
                        None if lanes is None else lanes[k],
                        empty_lanes=True,
                    )
                )
            except HistoryError as exc:
                raise SceneError(k, exc) from None
            except ValueError as exc:
                raise ValueError(f"scenes[{k}]: {exc}") from None
        if not parts:
            return []
        fields = ("history", "neighbours", "neighbour_mask", "neighbour_extent", "extent", "agent_type")
        joined = Batch(
            *(torch.cat([getattr(b, f) for b, *_ in parts]) for f in fields),
            speed0=torch.cat([b.speed0 for b, *_ in parts]),
        )
        if self.network.config.lanes > 0:
            joined.lanes = torch.cat([b.lanes for b, *_ in parts])  # type: ignore[misc]
            joined.lane_mask = torch.cat([b.lane_mask for b, *_ in parts])  # type: ignore[misc]
        bounds = np.concatenate([[0], np.cumsum([len(p[3]) for p in parts])])
        arrays = self._forward(joined)
        problem = output_problem(*arrays, polynomial=isinstance(self.network.head, PolynomialHead))
        if problem is not None:
            k = int(np.searchsorted(bounds, problem[0], side="right") - 1)
            row = problem[0] - int(bounds[k])
            picked = None if targets is None else targets[k]
            index = row if picked is None else int(picked[row])
            raise SceneError(k, PredictionError(index, problem[1]))
        out = []
        for k, (_, origin, extents, ids) in enumerate(parts):
            rows = slice(int(bounds[k]), int(bounds[k + 1]))
            piece = (arrays[0][rows], None if arrays[1] is None else arrays[1][rows], arrays[2][rows])
            out.append(self._assemble(piece, origin, extents, ids))
        return out

    def _prepare(
        self,
        actors: Sequence[ActorHistory],
        targets: Sequence[int] | None,
        lanes: Sequence[NDArrayF64] | None,
        empty_lanes: bool = False,
    ) -> tuple[Batch, NDArrayF64, NDArrayF64, list[str]]:
        """The batch, frames ``(A, 3)``, extents ``(A, 2)`` and ids of one scene's targets (``empty_lanes``:
        a lane model gets explicit all-masked lane tensors when there are no lanes, so batches concatenate).
        """
        if not actors:
            raise ValueError("actors: expected at least one actor")
        wanted = set(range(len(actors)) if targets is None else (int(i) for i in targets))
        grid = resample_histories(actors, self.history_s, [i in wanted for i in range(len(actors))])
        extents = np.array([np.asarray(a.extent, dtype=np.float64) for a in actors])
        batch, origin = build_batch(
            grid, extents, [a.agent_type for a in actors], self.network.config.neighbours
        )
        ids = [a.id for a in actors]
        if targets is not None:
            rows = np.asarray(targets, dtype=np.int64)
            picked = torch.from_numpy(rows)
            batch = Batch(
                batch.history[picked],
                batch.neighbours[picked],
                batch.neighbour_mask[picked],
                batch.neighbour_extent[picked],
                batch.extent[picked],
                batch.agent_type[picked],
                batch.speed0[picked],
            )
            origin, extents, ids = origin[rows], extents[rows], [ids[i] for i in rows.tolist()]
        config = self.network.config
        if config.lanes > 0 and lanes:
            from polycheck_model.lanes import lane_arrays

            feats, masks = lane_arrays(self.lane_index(lanes), origin, config.lanes, config.lane_points)
            batch.lanes = torch.from_numpy(feats)
            batch.lane_mask = torch.from_numpy(masks.astype(np.float32))
        elif config.lanes > 0 and empty_lanes:
            batch.lanes = torch.zeros((len(ids), config.lanes, config.lane_points, 2))
            batch.lane_mask = torch.zeros((len(ids), config.lanes))
        return batch, origin, extents, ids

    def predict_batch(
        self, batch: Batch, origin: NDArrayF64, extents: NDArrayF64, ids: Sequence[str] | None = None
    ) -> Predictions:
        """World-frame predictions for a prepared batch with actor frames ``origin (A, 3)``.

        Raises:
            PredictionError: an output row that :class:`Predictions` would refuse (``index`` = the row).
        """
        arrays = self._forward(batch)
        problem = output_problem(*arrays, polynomial=isinstance(self.network.head, PolynomialHead))
        if problem is not None:
            raise PredictionError(*problem)
        return self._assemble(arrays, origin, extents, ids)

    def _forward(self, batch: Batch) -> tuple[NDArrayF64, NDArrayF64 | None, NDArrayF64]:
        """The head's raw outputs (float64): polynomial mean / log-scale coefficients and logits, or the
        waypoint head's values / scales and logits."""
        config = self.network.config
        head = self.network.head
        with self._lock, torch.inference_mode():
            previous = torch.get_num_threads()
            torch.set_num_threads(self.threads)
            try:
                embedding = self.network.encoder(batch)
                if isinstance(head, PolynomialHead):
                    mean, log_scale = head.coefficients(embedding, batch.speed0)
                    logits = head.mode_logits(embedding)
                    arrays = (
                        mean.double().numpy(),
                        None if log_scale is None else log_scale.double().numpy(),
                        logits.double().numpy(),
                    )
                else:
                    times = torch.arange(round(config.horizon_s / STEP_S) + 1, dtype=torch.float32) * STEP_S
                    out = head(embedding, batch.speed0, times)
                    arrays = (
                        out.mean.double().numpy(),
                        out.scale.double().numpy(),
                        out.logits.double().numpy(),
                    )
            finally:
                torch.set_num_threads(previous)
        return arrays

    def _assemble(
        self,
        arrays: tuple[NDArrayF64, NDArrayF64 | None, NDArrayF64],
        origin: NDArrayF64,
        extents: NDArrayF64,
        ids: Sequence[str] | None,
    ) -> Predictions:
        config = self.network.config
        prob = mode_probabilities(arrays[2])
        if isinstance(self.network.head, PolynomialHead):
            return polynomial_predictions(arrays[0], arrays[1], prob, origin, extents, config.horizon_s, ids)
        times_np = np.asarray(STEP_S * np.arange(round(config.horizon_s / STEP_S) + 1), dtype=np.float64)
        return waypoint_predictions(times_np, arrays[0], arrays[1], prob, origin, extents, ids)


def _bernstein_bounds(coef: NDArrayF64) -> tuple[NDArrayF64, NDArrayF64]:
    """Min and max over tau in [0, 1] of power-basis polynomials ``(..., k + 1)``, bounded by their Bernstein
    control points (what :func:`polycheck.predictions.check_log_scale` bounds)."""
    k = coef.shape[-1] - 1
    m = np.zeros((k + 1, k + 1))
    for i in range(k + 1):
        for j in range(i + 1):
            m[i, j] = math.comb(i, j) / math.comb(k, j)
    points = coef @ m.T
    return points.min(axis=-1), points.max(axis=-1)


def output_problem(
    mean: NDArrayF64, scale: NDArrayF64 | None, logits: NDArrayF64, polynomial: bool
) -> tuple[int, str] | None:
    """The first row (and why) of network outputs that :class:`Predictions` would refuse, or None.

    ``mean`` / ``scale``: the polynomial head's mean and log-scale coefficients ``(A, M, C, k + 1)``, or the
    waypoint head's values and scales ``(A, M, K, C)``; ``logits`` ``(A, M)``. Checked: everything finite,
    and the position scales (log-scale control points, or waypoint scales) within ``[SCALE_MIN, SCALE_MAX]``
    m, as the library checks them.
    """
    rows = mean.shape[0]

    def finite(x: NDArrayF64) -> NDArrayBool:
        return np.asarray(np.isfinite(x.reshape(rows, -1)).all(axis=1))

    not_finite = ~(finite(mean) & finite(logits) & (True if scale is None else finite(scale)))
    out_of_range: NDArrayBool = np.zeros(rows, dtype=np.bool_)
    if scale is not None:
        with np.errstate(invalid="ignore", over="ignore"):
            if polynomial:
                lo, hi = _bernstein_bounds(scale[:, :, :2])
                outside = (lo < math.log(SCALE_MIN)) | (hi > math.log(SCALE_MAX))
            else:
                position = scale[..., :2]
                outside = ~((position >= SCALE_MIN) & (position <= SCALE_MAX))
        out_of_range = np.asarray(outside.reshape(rows, -1).any(axis=1), dtype=np.bool_)
    bad = np.flatnonzero(not_finite | out_of_range)
    if bad.size == 0:
        return None
    row = int(bad[0])
    if not_finite[row]:
        return row, "the model's output for this actor is not finite"
    return row, f"the model's Laplace scale for this actor leaves [{SCALE_MIN:g}, {SCALE_MAX:g}] m"


def constant_velocity_predictions(
    actors: Sequence[ActorHistory],
    horizon_s: float,
    min_history_s: float = 0.2,
    scales: tuple[float, float] | None = None,
) -> Predictions:
    """Predict a degree-1 polynomial per actor from its last ``min_history_s`` s (no-model fallback).

    The heading is the recorded yaw at t = 0 (or the direction of motion, or 0). Without ``scales`` the
    modes carry no Laplace scales; with ``scales = (b0, bT)`` (m) both position scales grow
    log-linearly from ``b0`` at t = 0 to ``bT`` at the horizon (a stated guess, not a learned one).

    Raises:
        HistoryError: a history shorter than ``min_history_s``.
    """
    grid = resample_histories(actors, min_history_s)
    n = len(actors)
    v = (grid[:, -1, :2] - grid[:, 0, :2]) / min_history_s
    yaw = np.where(
        np.isfinite(grid[:, -1, 2]),
        np.nan_to_num(grid[:, -1, 2]),
        np.where(np.hypot(v[:, 0], v[:, 1]) * min_history_s > MOVE_MIN_M, np.arctan2(v[:, 1], v[:, 0]), 0.0),
    )
    mean = np.zeros((n, 1, 4, 2))
    mean[:, 0, 0, 0], mean[:, 0, 0, 1] = grid[:, -1, 0], v[:, 0] * horizon_s
    mean[:, 0, 1, 0], mean[:, 0, 1, 1] = grid[:, -1, 1], v[:, 1] * horizon_s
    mean[:, 0, 2, 0], mean[:, 0, 3, 0] = np.sin(yaw), np.cos(yaw)
    extents = np.array([np.asarray(a.extent, dtype=np.float64) for a in actors])
    log_scale = None
    if scales is not None:
        log_scale = np.zeros((n, 1, 2, 2))
        log_scale[..., 0] = np.log(scales[0])
        log_scale[..., 1] = np.log(scales[1]) - np.log(scales[0])
    return Predictions(
        mean,
        np.ones((n, 1)),
        extents,
        horizon_s,
        log_scale=log_scale,
        scale_frame=yaw,
        ids=[a.id for a in actors],
    )
