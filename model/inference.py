"""Inference: raw actor histories in, world-frame :class:`polycheck.predictions.Predictions` out.

:class:`Predictor` wraps one checkpoint. :meth:`Predictor.predict` takes the histories of every actor of
a scene (times in seconds relative to the prediction time, t = 0 the last history instant), resamples each
to the model's 10 Hz history grid ``-history_s .. 0``, builds each target's actor frame and its nearest
neighbours exactly as :mod:`polycheck_model.data` does for training, runs the network once for all actors
and converts the output (:mod:`polycheck_model.convert`). Everything is vectorised over actors: 100 actors
cost one forward pass.
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np
import torch
from polycheck_model.checkpoint import load_checkpoint
from polycheck_model.convert import mode_probabilities, polynomial_predictions, waypoint_predictions
from polycheck_model.data import MOVE_MIN_M, STEP_S, NDArrayF64
from polycheck_model.heads import PolynomialHead
from polycheck_model.network import Batch, PredictorNetwork

from polycheck.predictions import Predictions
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


def build_batch(
    grid_poses: NDArrayF64, extents: NDArrayF64, types: Sequence[str], neighbours: int
) -> tuple[Batch, NDArrayF64]:
    """Network inputs for every actor as a target, and the actor frames.

    Rows of actors with a partial history (NaN positions) are only valid as neighbours.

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

    def local(poses: NDArrayF64, yaw_known: NDArrayF64) -> NDArrayF64:
        """Map ``(A, J, H, 3)`` world poses to ``(A, J, H, 4)`` in each target's frame (NaN stays NaN)."""
        dx = poses[..., 0] - origin[:, None, None, 0]
        dy = poses[..., 1] - origin[:, None, None, 1]
        c, s_ = cos0[:, None, None], sin0[:, None, None]
        out = np.empty((*poses.shape[:-1], 4))
        out[..., 0] = c * dx + s_ * dy
        out[..., 1] = -s_ * dx + c * dy
        ang = np.nan_to_num(poses[..., 2] - yaw0[:, None, None])
        out[..., 2] = np.where(yaw_known, np.sin(ang), 0.0)
        out[..., 3] = np.where(yaw_known, np.cos(ang), 1.0)
        return out

    history = np.nan_to_num(local(grid_poses[:, None], has_yaw[:, None, None])[:, 0])
    k = neighbours
    nb = np.zeros((n_actors, k, h, 4), dtype=np.float32)
    nbm = np.zeros((n_actors, k, h), dtype=np.float32)
    nbe = np.zeros((n_actors, k, 2), dtype=np.float32)
    if k and n_actors > 1:
        # nearest by distance at t0 (stable order, as in training), then only those K are transformed
        pos0 = grid_poses[:, -1, :2]
        dist = np.hypot(pos0[:, None, 0] - pos0[None, :, 0], pos0[:, None, 1] - pos0[None, :, 1])
        np.fill_diagonal(dist, np.inf)
        order = np.argsort(dist, axis=1, kind="stable")[:, :k]  # (A, k')
        near = np.take_along_axis(dist, order, axis=1) <= NEIGHBOUR_RADIUS_M
        rel = local(grid_poses[order], has_yaw[order][..., None])  # (A, k', H, 4)
        seen = np.isfinite(rel[..., 0]) & near[..., None]
        kk = order.shape[1]
        nb[:, :kk] = np.where(seen[..., None], np.nan_to_num(rel), 0.0)
        nbm[:, :kk] = seen
        nbe[:, :kk] = np.where(near[..., None], extents[order], 0.0)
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

    def predict(self, actors: Sequence[ActorHistory], targets: Sequence[int] | None = None) -> Predictions:
        """World-frame predictions (one slot per mode; ids kept) for ``actors[targets]`` (default: all).

        Every actor of ``actors`` is a neighbour candidate of every target; only targets need the whole
        ``history_s`` of history.

        Raises:
            HistoryError: a history too short or malformed (``index`` into ``actors``).
            ValueError: no actors.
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
        return self.predict_batch(batch, origin, extents, ids)

    def predict_batch(
        self, batch: Batch, origin: NDArrayF64, extents: NDArrayF64, ids: Sequence[str] | None = None
    ) -> Predictions:
        """World-frame predictions for a prepared batch with actor frames ``origin (A, 3)``."""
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
        prob = mode_probabilities(arrays[2])
        if isinstance(head, PolynomialHead):
            return polynomial_predictions(arrays[0], arrays[1], prob, origin, extents, config.horizon_s, ids)
        times_np = np.asarray(STEP_S * np.arange(round(config.horizon_s / STEP_S) + 1), dtype=np.float64)
        return waypoint_predictions(times_np, arrays[0], arrays[1], prob, origin, extents, ids)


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
