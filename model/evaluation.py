"""Evaluate a trained network or a baseline on windows: per-window metrics, summaries and plots.

Used by ``polycheck evaluate`` and by the experiments. Predictions are made in batches at the 0.1 s grid
``0..T`` (the heads' own evaluation: polynomials at any instant, WP interpolated between its supervised
times, KM unrolled), with scales floored as in the loss.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
from polycheck_model.baselines import baseline
from polycheck_model.data import STEP_S, NDArrayF64, Windows
from polycheck_model.losses import floored
from polycheck_model.metrics import (
    CALIBRATION_TIMES,
    REALISM_NAMES,
    WindowMetrics,
    bootstrap_interval,
    label_realism,
    reliability,
    window_metrics,
)
from polycheck_model.network import PredictorNetwork, batch_from_windows


def evaluation_times(horizon_s: float) -> NDArrayF64:
    """``(n,)`` the 0.1 s grid ``0..T`` (s)."""
    return np.asarray(STEP_S * np.arange(round(horizon_s / STEP_S) + 1))


def predict_arrays(
    network: PredictorNetwork, windows: Windows, times: NDArrayF64, batch_size: int = 512
) -> tuple[NDArrayF64, NDArrayF64, NDArrayF64]:
    """Mean ``(N, M, n, C)``, floored scale ``(N, M, n, C)`` and probabilities ``(N, M)`` at ``times`` (s)."""
    t = torch.tensor(times, dtype=torch.float32)
    means, scales, probs = [], [], []
    network.eval()
    with torch.inference_mode():
        for start in range(0, len(windows), batch_size):
            rows = np.arange(start, min(start + batch_size, len(windows)))
            out = network(batch_from_windows(windows, rows, with_future=False), t)
            means.append(out.mean.double().numpy())
            scales.append(floored(out.scale).double().numpy())
            probs.append(torch.softmax(out.logits.double(), dim=1).numpy())
    return np.concatenate(means), np.concatenate(scales), np.concatenate(probs)


def evaluate_network(network: PredictorNetwork, windows: Windows) -> WindowMetrics:
    """Per-window metrics of ``network`` on ``windows`` over its horizon."""
    times = evaluation_times(network.config.horizon_s)
    mean, scale, prob = predict_arrays(network, windows, times)
    future = windows.future[:, : times.size].astype(np.float64)
    return window_metrics(mean, scale, prob, future, times, heading=network.config.heading)


def evaluate_baseline(name: str, windows: Windows, horizon_s: float, heading: bool) -> WindowMetrics:
    """Per-window metrics of a baseline ("CV", "CA", "CTR"); scales are 1 m (no calibration meaning)."""
    times = evaluation_times(horizon_s)
    mean = baseline(name, windows, times)
    if not heading:
        mean = mean[..., :2]
    future = windows.future[:, : times.size].astype(np.float64)
    return window_metrics(mean, np.ones_like(mean), np.ones((len(windows), 1)), future, times, heading)


def window_extras(windows: Windows, horizon_s: float, heading: bool) -> dict[str, NDArrayF64]:
    """Arrays stored beside the metrics: track and scene clusters, speed at t0, label realism (figures)."""
    times = evaluation_times(horizon_s)
    names = [windows.keys[int(t)][0] for t in windows.track]
    _, scene = np.unique(np.asarray(names, dtype=str), return_inverse=True)
    return {
        "track": windows.track.astype(np.float64),
        "scene": scene.astype(np.float64).reshape(-1),
        "speed0": windows.speed0(),
        "label_realism": label_realism(windows.future[:, : times.size].astype(np.float64), heading),
        "label_travel": np.hypot(*windows.future[:, times.size - 1, :2].T.astype(np.float64)),
    }


def summarise(metrics: WindowMetrics, track: NDArrayF64, n_boot: int = 1000) -> dict[str, Any]:
    """JSON summary: DE / heading error at 1, 2, 3, 4, (8) s, minADE/minFDE, calibration, with intervals."""
    clusters = track.astype(np.int64)
    out: dict[str, Any] = {"windows": int(metrics.de.shape[0]), "tracks": int(np.unique(clusters).size)}
    horizon = float(metrics.times[-1])
    for t in (1.0, 2.0, 3.0, 4.0, 8.0):
        if t <= horizon + 1e-9:
            out[f"de_{t:g}s"] = bootstrap_interval(metrics.at("de", t), clusters, n_boot=n_boot)
            if np.isfinite(metrics.dtheta).any():
                out[f"dtheta_{t:g}s"] = bootstrap_interval(metrics.at("dtheta", t), clusters, n_boot=n_boot)
    out["min_ade"] = bootstrap_interval(metrics.min_ade, clusters, n_boot=n_boot)
    out["min_fde"] = bootstrap_interval(metrics.min_fde, clusters, n_boot=n_boot)
    for j, t in enumerate(CALIBRATION_TIMES):
        if t <= horizon + 1e-9:
            _, _, error = reliability(metrics.pit[:, j])
            out[f"calibration_error_{t:g}s"] = error
            if metrics.pit_path is not None:
                _, _, error = reliability(metrics.pit_path[:, j])
                out[f"calibration_error_path_{t:g}s"] = error
    return out


def plot_metrics(metrics: WindowMetrics, realism_labels: NDArrayF64 | None, path: Path, title: str) -> None:
    """Plot a two-panel PNG: mean DE against time, and the cross-track reliability diagram."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    axes[0].plot(metrics.times, metrics.de.mean(axis=0), label="most probable mode")
    axes[0].set_xlabel("t (s)")
    axes[0].set_ylabel("mean displacement error (m)")
    axes[0].grid(alpha=0.3)
    axes[0].legend()
    for j, t in enumerate(CALIBRATION_TIMES):
        if t <= metrics.times[-1] + 1e-9:
            p, observed, error = reliability(metrics.pit[:, j])
            axes[1].plot(p, observed, marker="o", ms=3, label=f"t = {t:g} s (error {error:.3f})")
    axes[1].plot([0, 1], [0, 1], "k--", lw=0.8)
    axes[1].set_xlabel("nominal coverage")
    axes[1].set_ylabel("observed coverage (cross-track)")
    axes[1].legend(fontsize=8)
    axes[1].grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


__all__ = [
    "REALISM_NAMES",
    "evaluate_baseline",
    "evaluate_network",
    "evaluation_times",
    "plot_metrics",
    "predict_arrays",
    "summarise",
    "window_extras",
]
