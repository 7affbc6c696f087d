"""Mode anchors: k-means centroids of the training futures' offsets from constant velocity.

In the actor frame a window's future positions ``(F, 2)`` minus the constant-velocity extrapolation
``(speed0 * t, 0)`` is its *offset* (braking is negative x, a lane change to the left positive y). The M
centroids of the training offsets (Lloyd's algorithm from a k-means++ start, a fixed seed, float64) are
the heads' per-mode anchors (:mod:`polycheck_model.heads`): mode m starts at "CV plus centroid m" and
learns a correction, so winner-takes-all has M different manoeuvres to assign instead of M copies of CV.
"""

from __future__ import annotations

import numpy as np
from polycheck_model.data import STEP_S, NDArrayF64, Windows


def cv_offsets(windows: Windows, steps: int) -> NDArrayF64:
    """``(N, steps, 2)`` future positions minus the CV extrapolation at ``t = 0, 0.1, ...`` (m, actor
    frame)."""
    if windows.future.shape[1] < steps:
        raise ValueError(f"windows: {windows.future.shape[1]} future steps, expected >= {steps}")
    t = STEP_S * np.arange(steps)
    out = windows.future[:, :steps, :2].astype(np.float64).copy()
    out[..., 0] -= windows.speed0()[:, None] * t[None, :]
    return out


def kmeans(points: NDArrayF64, k: int, seed: int = 0, iterations: int = 100) -> NDArrayF64:
    """``(k, D)`` centroids of ``points (N, D)`` (k-means++ start, Lloyd iterations until stable).

    Raises:
        ValueError: fewer points than clusters, or non-finite points.
    """
    x = np.asarray(points, dtype=np.float64)
    if x.ndim != 2 or x.shape[0] < k or k < 1:
        raise ValueError(f"points: expected (N >= {k}, D), got {x.shape}")
    if not np.isfinite(x).all():
        raise ValueError("points: expected finite values")
    rng = np.random.default_rng(seed)
    centres = [x[rng.integers(x.shape[0])]]
    d2 = ((x - centres[0]) ** 2).sum(axis=1)
    for _ in range(1, k):
        total = d2.sum()
        pick = rng.integers(x.shape[0]) if total <= 0 else rng.choice(x.shape[0], p=d2 / total)
        centres.append(x[pick])
        d2 = np.minimum(d2, ((x - x[pick]) ** 2).sum(axis=1))
    c = np.array(centres)
    labels = np.full(x.shape[0], -1)
    for _ in range(iterations):
        dist = ((x[:, None, :] - c[None, :, :]) ** 2).sum(axis=2)
        new = dist.argmin(axis=1)
        if np.array_equal(new, labels):
            break
        labels = new
        for j in range(k):
            members = x[labels == j]
            if members.shape[0]:
                c[j] = members.mean(axis=0)
    order = np.lexsort((c[:, 1], c[:, 0]))  # a stable mode order across runs
    return np.asarray(c[order])


def kmeans_anchors(windows: Windows, modes: int, horizon_s: float, seed: int = 0) -> NDArrayF64:
    """``(M, F, 2)`` anchors: centroids of the offsets over ``0..horizon_s`` at 0.1 s, mode order by x then y.

    Row 0 of every anchor is (0, 0) (the offset at t = 0 is 0 for every window up to rounding).
    """
    steps = round(horizon_s / STEP_S) + 1
    offsets = cv_offsets(windows, steps)
    centres = kmeans(offsets.reshape(len(windows), -1), modes, seed=seed)
    return np.asarray(centres.reshape(modes, steps, 2))


__all__ = ["cv_offsets", "kmeans", "kmeans_anchors"]
