"""From network outputs in each actor's frame to world-frame :class:`polycheck.predictions.Predictions`.

Polynomial heads map exactly: the actor-frame :class:`polycheck.trajectory.PolyTrajectory` is moved to the
world with :meth:`~polycheck.trajectory.PolyTrajectory.transformed` ``(x0, y0, yaw0)``, which rotates and
shifts the coefficients and sets ``scale_frame`` to the actor's heading at t0, so the ``c_x, c_y`` scales
stay along-track / cross-track. Models without heading (pedestrians) get the constant ``(s, c) = (0, 1)``
in the actor frame, i.e. the box keeps the frame's heading.

Waypoint and kinematic heads become waypoint slots (:meth:`Predictions.from_waypoints`), checked as linear
segments.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from polycheck_model.data import NDArrayF64

from polycheck.predictions import Predictions
from polycheck.trajectory import PolyTrajectory


def mode_probabilities(logits: NDArrayF64) -> NDArrayF64:
    """Softmax ``(A, M)`` in float64, each row summing to 1 within rounding (never above 1 + 1e-12)."""
    z = np.asarray(logits, dtype=np.float64)
    z = z - z.max(axis=1, keepdims=True)
    p = np.exp(z)
    p /= p.sum(axis=1, keepdims=True)
    return np.asarray(p / np.maximum(p.sum(axis=1, keepdims=True), 1.0))


def full_components(mean: NDArrayF64) -> NDArrayF64:
    """Add ``(s, c) = (0, 1)`` to position-only coefficients: ``(A, M, 2, d + 1)`` -> ``(A, M, 4, d + 1)``."""
    if mean.shape[2] == 4:
        return np.asarray(mean, dtype=np.float64)
    out = np.zeros((*mean.shape[:2], 4, mean.shape[3]))
    out[:, :, :2] = mean
    out[:, :, 3, 0] = 1.0
    return out


def polynomial_predictions(
    mean: NDArrayF64,
    log_scale: NDArrayF64 | None,
    prob: NDArrayF64,
    origin: NDArrayF64,
    extent: NDArrayF64,
    horizon_s: float,
    ids: Sequence[str] | None = None,
) -> Predictions:
    """World-frame predictions from actor-frame polynomial coefficients.

    Args:
        mean: ``(A, M, C, d + 1)`` coefficients over ``tau = t / T``, C = 4 [x, y, s, c] or 2 [x, y].
        log_scale: ``(A, M, C, k + 1)`` log-scale coefficients, or None.
        prob: ``(A, M)`` mode probabilities.
        origin: ``(A, 3)`` [x0, y0, yaw0] of each actor frame in the world (m, rad).
        extent: ``(A, 2)`` [length, width] m.
        horizon_s: T (s).
        ids: actor ids (default "0", "1", ...).
    """
    o = np.asarray(origin, dtype=np.float64)
    local = PolyTrajectory(
        full_components(np.asarray(mean, dtype=np.float64)),
        horizon_s,
        None if log_scale is None else np.asarray(log_scale, dtype=np.float64),
    )
    world = local.transformed(o[:, 0:1], o[:, 1:2], o[:, 2:3])
    return Predictions(
        world.mean, prob, extent, horizon_s, log_scale=world.log_scale, scale_frame=o[:, 2], ids=ids
    )


def waypoint_predictions(
    times: NDArrayF64,
    values: NDArrayF64,
    scale: NDArrayF64 | None,
    prob: NDArrayF64,
    origin: NDArrayF64,
    extent: NDArrayF64,
    ids: Sequence[str] | None = None,
) -> Predictions:
    """World-frame waypoint predictions from actor-frame values.

    Args:
        times: ``(K,)`` seconds.
        values: ``(A, M, K, C)`` [x, y, (sin, cos)] in the actor frame.
        scale: ``(A, M, K, C)`` Laplace scales (the first two are used), or None.
        prob: ``(A, M)`` mode probabilities.
        origin: ``(A, 3)`` [x0, y0, yaw0] of each actor frame (m, rad).
        extent: ``(A, 2)`` [length, width] m.
        ids: actor ids (default "0", "1", ...).
    """
    o = np.asarray(origin, dtype=np.float64)
    v = np.asarray(values, dtype=np.float64)
    cos, sin = np.cos(o[:, 2])[:, None, None], np.sin(o[:, 2])[:, None, None]
    poses = np.empty((*v.shape[:3], 3))
    poses[..., 0] = cos * v[..., 0] - sin * v[..., 1] + o[:, 0, None, None]
    poses[..., 1] = sin * v[..., 0] + cos * v[..., 1] + o[:, 1, None, None]
    local_yaw = np.arctan2(v[..., 2], v[..., 3]) if v.shape[-1] == 4 else np.zeros(v.shape[:3])
    poses[..., 2] = local_yaw + o[:, 2, None, None]
    scales = None if scale is None else np.asarray(scale, dtype=np.float64)[..., :2]
    return Predictions.from_waypoints(times, poses, prob, extent, scales=scales, scale_frame=o[:, 2], ids=ids)
