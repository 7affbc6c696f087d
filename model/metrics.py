"""Per-window evaluation metrics, bootstrap intervals and distribution distances.

Per window (all in the actor frame, times on the 0.1 s grid ``0..T``):

- ``de``: ``(N, n)`` m, centroid displacement error of the most probable mode at every time;
- ``dtheta``: ``(N, n)`` degrees, absolute wrapped heading error of that mode (NaN without heading);
- ``min_ade`` / ``min_fde``: ``(N,)`` m, over the modes (ADE over ``t > 0``, FDE at ``T``);
- ``pit``: ``(N, len(CALIBRATION_TIMES))`` the mixture CDF of the cross-track (actor-frame y) truth, for
  reliability diagrams (a calibrated model has uniform PIT values);
- ``pit_path``: the same on each mode's *path* cross-track axis, the normal of the mode's mean path at
  that time (where a path turns, the actor frame's y is no longer across it): the truth's offset from the
  mode's mean projected on that normal, under the distribution of ``n_x X + n_y Y`` for the mode's
  independent Laplace X, Y (:func:`projected_laplace_cdf`);
- ``realism``: ``(N, 4)`` max and min longitudinal acceleration, max |lateral acceleration| (m/s²) and
  max lateral speed (m/s) of the most probable mode, by 0.1 s finite differences (paper Fig. 3).

:func:`bootstrap_interval` resamples whole tracks (clusters), so windows of one track count once.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Final

import numpy as np
from polycheck_model.data import STEP_S, NDArrayF64, NDArrayI64

CALIBRATION_TIMES: Final = (1.0, 2.0, 4.0)
"""Times (s) of the reliability diagrams. Not 0 s: at t = 0 the truth is the observed position, the origin
of the actor frame, and every mode's mean starts there, so every PIT value is 0.5 whatever the scales (the
v1 tables' "0 s" column measured nothing but that)."""
REALISM_NAMES: Final = ("max_long_accel", "min_long_accel", "max_lat_accel", "max_lat_speed")
#: Below this speed (m/s) the direction of motion is undefined; lateral quantities count 0 there.
REALISM_MIN_SPEED: Final = 0.5


@dataclass
class WindowMetrics:
    """Per-window metrics of one model on one set of windows (see the module docstring)."""

    times: NDArrayF64
    de: NDArrayF64
    dtheta: NDArrayF64
    min_ade: NDArrayF64
    min_fde: NDArrayF64
    pit: NDArrayF64
    realism: NDArrayF64
    pit_path: NDArrayF64 | None = None

    def to_arrays(self) -> dict[str, NDArrayF64]:
        """Return the fields as a dict of arrays (for ``np.savez``)."""
        return {
            k: np.asarray(getattr(self, k)) for k in self.__dataclass_fields__ if getattr(self, k) is not None
        }

    @classmethod
    def from_arrays(cls, arrays: dict[str, NDArrayF64]) -> WindowMetrics:
        """Inverse of :meth:`to_arrays` (files written before ``pit_path`` existed load without it)."""
        return cls(**{k: np.asarray(arrays[k]) for k in cls.__dataclass_fields__ if k in arrays})

    def at(self, name: str, t: float) -> NDArrayF64:
        """``(N,)`` column of ``de`` or ``dtheta`` at ``t`` seconds (must be on the grid)."""
        j = int(np.argmin(np.abs(self.times - t)))
        if abs(self.times[j] - t) > 1e-6:
            raise ValueError(f"t = {t} s is not an evaluation time")
        return np.asarray(getattr(self, name)[:, j])


def _wrap_deg(angle: NDArrayF64) -> NDArrayF64:
    return np.asarray(np.abs(np.degrees((angle + np.pi) % (2.0 * np.pi) - np.pi)))


def realism_stats(xy: NDArrayF64, heading: NDArrayF64 | None, dt: float = STEP_S) -> NDArrayF64:
    """``(N, 4)`` per-trajectory extremes by finite differences (paper Fig. 3).

    Args:
        xy: ``(N, n, 2)`` positions at ``dt`` steps (m).
        heading: ``(N, n)`` radians, or None (lateral speed is then NaN).
        dt: step (s).

    Returns:
        ``(N, 4)`` [max longitudinal accel, min longitudinal accel, max |lateral accel|] in m/s² and max
        lateral speed ``|v x h|`` in m/s; accelerations from second differences, with the direction of
        motion at the middle sample.
    """
    v = np.diff(xy, axis=1) / dt  # (N, n-1, 2) at midpoints
    a = np.diff(v, axis=1) / dt  # (N, n-2, 2) at the inner samples
    v_mid = 0.5 * (v[:, 1:] + v[:, :-1])
    speed = np.hypot(v_mid[..., 0], v_mid[..., 1])
    moving = speed > REALISM_MIN_SPEED
    with np.errstate(divide="ignore", invalid="ignore"):
        unit = np.where(moving[..., None], v_mid / speed[..., None], 0.0)
    long_acc = np.where(moving, np.einsum("nki,nki->nk", a, unit), np.einsum("nki,nki->nk", a, a) ** 0.5 * 0)
    long_acc = np.where(moving, long_acc, np.nan)
    lat_acc = np.where(moving, np.abs(unit[..., 0] * a[..., 1] - unit[..., 1] * a[..., 0]), np.nan)
    out = np.full((xy.shape[0], 4), np.nan)
    any_moving = moving.any(axis=1)
    with np.errstate(all="ignore"):
        out[any_moving, 0] = np.nanmax(long_acc[any_moving], axis=1)
        out[any_moving, 1] = np.nanmin(long_acc[any_moving], axis=1)
        out[any_moving, 2] = np.nanmax(lat_acc[any_moving], axis=1)
        if heading is not None:
            h_mid = 0.5 * (heading[:, 1:] + heading[:, :-1])
            lat_speed = np.abs(v[..., 0] * np.sin(h_mid) - v[..., 1] * np.cos(h_mid))
            out[:, 3] = lat_speed.max(axis=1)
    return out


def laplace_cdf(y: NDArrayF64, mean: NDArrayF64, scale: NDArrayF64) -> NDArrayF64:
    """Laplace CDF, elementwise."""
    z = (y - mean) / scale
    return np.asarray(np.where(z < 0, 0.5 * np.exp(np.minimum(z, 0)), 1.0 - 0.5 * np.exp(-np.maximum(z, 0))))


def projected_laplace_cdf(z: NDArrayF64, a: NDArrayF64, b: NDArrayF64) -> NDArrayF64:
    """CDF at ``z`` of ``X + Y`` for independent X ~ Laplace(0, a), Y ~ Laplace(0, b), elementwise (``a``,
    ``b >= 0``: the projected scales ``|n_x| b_x``, ``|n_y| b_y`` of ``n_x X' + n_y Y'``).

    ``P(Z > z) = (a^2 e^{-z/a} - b^2 e^{-z/b}) / (2 (a^2 - b^2))`` for ``z >= 0`` (symmetric), and
    ``e^{-z/a} (1 + z / (2a)) / 2`` when ``a = b`` (used within a relative 1e-4, where the first form
    cancels); a zero scale leaves the other Laplace.
    """
    z = np.asarray(z, dtype=np.float64)
    a = np.maximum(np.asarray(a, dtype=np.float64), 1e-300)
    b = np.maximum(np.asarray(b, dtype=np.float64), 1e-300)
    hi, lo = np.maximum(a, b), np.minimum(a, b)
    x = np.abs(z)
    close = (hi - lo) <= 1e-4 * hi
    m = 0.5 * (hi + lo)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore", under="ignore"):
        same = 0.5 * np.exp(-x / m) * (1.0 + x / (2.0 * m))
        r = lo / hi
        # divided through by hi^2, so that tiny scales do not underflow
        # (the tail is (e^{-x/hi} - r^2 e^{-x/lo}) / (2 (1 - r^2)))
        differ = (np.exp(-x / hi) - r**2 * np.exp(-x / lo)) / (2.0 * (1.0 - r**2))
    tail = np.where(close, same, differ)
    tail = np.clip(np.nan_to_num(tail, nan=0.0), 0.0, 0.5)
    return np.asarray(np.where(z >= 0, 1.0 - tail, tail))


def path_normals(mean_xy: NDArrayF64) -> NDArrayF64:
    """``(..., n, 2)`` unit normals (left of travel) of mean paths ``(..., n, 2)`` on a time grid; where a
    path has not moved 1 cm between neighbouring samples, the actor frame's y axis ``(0, 1)``."""
    d = np.gradient(mean_xy, axis=-2)
    norm = np.hypot(d[..., 0], d[..., 1])
    moving = norm > 1e-2
    safe = np.where(moving, norm, 1.0)
    nx = np.where(moving, -d[..., 1] / safe, 0.0)
    ny = np.where(moving, d[..., 0] / safe, 1.0)
    return np.stack([nx, ny], axis=-1)


def window_metrics(
    mean: NDArrayF64,
    scale: NDArrayF64,
    prob: NDArrayF64,
    future: NDArrayF64,
    times: NDArrayF64,
    heading: bool,
) -> WindowMetrics:
    """Metrics of a prediction against the truth.

    Args:
        mean: ``(N, M, n, C)`` predicted [x, y, (sin, cos)] at ``times`` (actor frame).
        scale: ``(N, M, n, C)`` Laplace scales (floored), or ones without scales.
        prob: ``(N, M)`` mode probabilities.
        future: ``(N, n, 4)`` truth at ``times``.
        times: ``(n,)`` seconds, the 0.1 s grid ``0..T``.
        heading: whether the heading is evaluated.
    """
    n_windows = mean.shape[0]
    top = np.argmax(prob, axis=1)
    rows = np.arange(n_windows)
    best = mean[rows, top]  # (N, n, C)
    err = np.linalg.norm(mean[..., :2] - future[:, None, :, :2], axis=-1)  # (N, M, n)
    de = err[rows, top]
    later = times > 1e-9
    min_ade = err[:, :, later].mean(axis=2).min(axis=1)
    min_fde = err[:, :, -1].min(axis=1)
    if heading and mean.shape[-1] == 4:
        pred_h = np.arctan2(best[..., 2], best[..., 3])
        true_h = np.arctan2(future[..., 2], future[..., 3])
        dtheta = _wrap_deg(pred_h - true_h)
        pred_heading: NDArrayF64 | None = pred_h
    else:
        dtheta = np.full(de.shape, np.nan)
        pred_heading = None
    cols = [int(np.argmin(np.abs(times - t))) for t in CALIBRATION_TIMES if t <= times[-1] + 1e-9]
    pit = np.full((n_windows, len(CALIBRATION_TIMES)), np.nan)
    pit_path = np.full((n_windows, len(CALIBRATION_TIMES)), np.nan)
    normals = path_normals(mean[..., :2])  # (N, M, n, 2)
    for j, c in enumerate(cols):
        cdf = laplace_cdf(future[:, None, c, 1], mean[:, :, c, 1], scale[:, :, c, 1])  # (N, M)
        pit[:, j] = (prob * cdf).sum(axis=1) / prob.sum(axis=1)
        nrm = normals[:, :, c]
        offset = ((future[:, None, c, :2] - mean[:, :, c, :2]) * nrm).sum(axis=-1)
        cdf_path = projected_laplace_cdf(
            offset, np.abs(nrm[..., 0]) * scale[:, :, c, 0], np.abs(nrm[..., 1]) * scale[:, :, c, 1]
        )
        pit_path[:, j] = (prob * cdf_path).sum(axis=1) / prob.sum(axis=1)
    realism = realism_stats(best[..., :2], pred_heading)
    return WindowMetrics(times, de, dtheta, min_ade, min_fde, pit, realism, pit_path)


def label_realism(future: NDArrayF64, heading: bool) -> NDArrayF64:
    """``(N, 4)`` the realism statistics of the recorded futures ``(N, n, 4)``."""
    h = np.arctan2(future[..., 2], future[..., 3]) if heading else None
    return realism_stats(future[..., :2], h)


def bootstrap_interval(
    values: NDArrayF64,
    clusters: NDArrayI64,
    statistic: Callable[[NDArrayF64, NDArrayF64], float] | None = None,
    n_boot: int = 1000,
    seed: int = 0,
    level: float = 0.95,
) -> tuple[float, float, float]:
    """Point estimate and percentile bootstrap interval, resampling clusters (tracks) with replacement.

    Args:
        values: ``(N,)`` per-window values (NaN rows are dropped).
        clusters: ``(N,)`` cluster id of each window.
        statistic: ``f(values, weights) -> float``; default the weighted mean.
        n_boot: replicates.
        seed: RNG seed.
        level: central coverage of the interval.

    Returns:
        ``(estimate, low, high)``.
    """
    v = np.asarray(values, dtype=np.float64)
    keep = np.isfinite(v)
    v, c = v[keep], np.asarray(clusters)[keep]
    if v.size == 0:
        return (float("nan"),) * 3
    _, inverse = np.unique(c, return_inverse=True)
    n_clusters = int(inverse.max()) + 1
    rng = np.random.default_rng(seed)
    draws = rng.integers(0, n_clusters, size=(n_boot, n_clusters))
    counts = np.zeros((n_boot, n_clusters))
    np.add.at(counts, (np.repeat(np.arange(n_boot), n_clusters), draws.ravel()), 1.0)
    weights = counts[:, inverse]  # (n_boot, N) window weights
    if statistic is None:
        estimate = float(v.mean())
        reps = (weights @ v) / weights.sum(axis=1)
    else:
        estimate = float(statistic(v, np.ones_like(v)))
        reps = np.array([statistic(v, w) for w in weights])
    alpha = (1.0 - level) / 2.0
    low, high = np.quantile(reps, [alpha, 1.0 - alpha])
    return estimate, float(low), float(high)


def wasserstein1(
    a: NDArrayF64, b: NDArrayF64, wa: NDArrayF64 | None = None, wb: NDArrayF64 | None = None
) -> float:
    """1-D Wasserstein-1 distance between two weighted empirical distributions (``∫ |F_a - F_b|``)."""
    wa = np.ones_like(a) if wa is None else wa
    wb = np.ones_like(b) if wb is None else wb
    values = np.concatenate([a, b])
    order = np.argsort(values, kind="stable")
    sorted_values = values[order]
    cdf_a = np.cumsum(np.concatenate([wa / wa.sum(), np.zeros_like(b)])[order])
    cdf_b = np.cumsum(np.concatenate([np.zeros_like(a), wb / wb.sum()])[order])
    gaps = np.diff(sorted_values)
    return float(np.sum(np.abs(cdf_a[:-1] - cdf_b[:-1]) * gaps))


def reliability(pit: NDArrayF64, levels: NDArrayF64 | None = None) -> tuple[NDArrayF64, NDArrayF64, float]:
    """Observed coverage of central intervals from PIT values.

    Args:
        pit: ``(N,)`` PIT values in [0, 1] (NaN dropped).
        levels: ``(L,)`` nominal coverages p; default 0.05, 0.10, ..., 0.95.

    Returns:
        ``(levels, observed, calibration_error)`` with the error the mean ``|observed - p|``.
    """
    p = np.arange(0.05, 0.951, 0.05) if levels is None else np.asarray(levels)
    u = pit[np.isfinite(pit)]
    observed = (
        np.array([np.mean(np.abs(u - 0.5) <= q / 2.0) for q in p]) if u.size else np.full(p.shape, np.nan)
    )
    return p, observed, float(np.mean(np.abs(observed - p)))
