"""Predictions without learning: constant velocity (CV), constant acceleration (CA), constant turn rate (CTR).

All work in the actor frame on :class:`polycheck_model.data.Windows` histories (10 Hz) and return one mode
``(N, 1, n, 4)`` [x, y, sin, cos] at the requested times (s). Recorded positions are noisy (NGSIM's are
notoriously so: a 0.2 s finite difference of its positions gives a constant-acceleration baseline twice as
bad as constant velocity), so the derivatives at t0 are least-squares fits: velocity = slope of a line
through the last 0.2 s (3 samples: longer fits lag and do worse), acceleration = curvature of a parabola
through the whole history, turn rate =
slope of a line through the unwrapped heading (or, without heading, the direction of motion) over the
history.
"""

from __future__ import annotations

from typing import Final

import numpy as np
from polycheck_model.data import STEP_S, NDArrayF64, Windows

BASELINES: Final = ("CV", "CA", "CTR")
MIN_SPEED: Final = 0.5
"""Below this speed (m/s) the turn rate is 0 (directions of tiny displacements are noise)."""


def _derivatives(values: NDArrayF64, degree: int, samples: int) -> NDArrayF64:
    """``(N, degree + 1, ...)`` derivatives at t0 (value, rate, ...) of a least-squares polynomial fit.

    ``values`` is ``(N, H, ...)`` on the 0.1 s grid ending at t0; the last ``samples`` rows are fitted.
    """
    t = STEP_S * np.arange(-samples + 1, 1, dtype=np.float64)
    design = t[:, None] ** np.arange(degree + 1)
    pinv = np.linalg.pinv(design)  # (degree + 1, samples)
    coeffs = np.einsum("js,ns...->nj...", pinv, values[:, -samples:])
    factorial = np.cumprod(np.r_[1.0, np.arange(1, degree + 1)])
    return np.asarray(coeffs * factorial.reshape((1, -1) + (1,) * (values.ndim - 2)))


def baseline(name: str, windows: Windows, times: NDArrayF64) -> NDArrayF64:
    """One baseline's prediction.

    Args:
        name: "CV", "CA" or "CTR".
        windows: N windows (history of at least 0.8 s).
        times: ``(n,)`` seconds from t0.

    Returns:
        ``(N, 1, n, 4)`` [x, y, sin, cos] in the actor frame.

    Raises:
        ValueError: an unknown name or a history shorter than 0.8 s.
    """
    if name not in BASELINES:
        raise ValueError(f"baseline {name!r}: expected one of {', '.join(BASELINES)}")
    h = windows.history.astype(np.float64)
    if h.shape[1] < 8:
        raise ValueError(f"baselines need >= 0.8 s of history, got {h.shape[1]} samples")
    t = np.asarray(times, dtype=np.float64)[None, :]
    v = _derivatives(h[..., :2], 1, 3)[:, 1]
    n = h.shape[0]
    out = np.zeros((n, 1, t.shape[1], 4))
    out[..., 3] = 1.0
    heading_now = np.arctan2(h[:, -1, 2], h[:, -1, 3])
    if name == "CV":
        out[:, 0, :, 0] = v[:, :1] * t
        out[:, 0, :, 1] = v[:, 1:] * t
        return out
    if name == "CA":
        quad = _derivatives(h[..., :2], 2, h.shape[1])
        a = quad[:, 2]
        out[:, 0, :, 0] = v[:, :1] * t + 0.5 * a[:, :1] * t**2
        out[:, 0, :, 1] = v[:, 1:] * t + 0.5 * a[:, 1:] * t**2
        return out
    speed = np.hypot(v[:, 0], v[:, 1])
    direction = np.arctan2(v[:, 1], v[:, 0])
    if windows.has_heading.all():
        angle = np.unwrap(np.arctan2(h[:, :, 2], h[:, :, 3]), axis=1)
    else:
        step = np.diff(h[:, :, :2], axis=1)
        angle = np.unwrap(np.arctan2(step[..., 1], step[..., 0]), axis=1)
    rate = _derivatives(angle, 1, angle.shape[1])[:, 1]
    slow = np.hypot(*(h[:, -1, :2] - h[:, 0, :2]).T) / (STEP_S * (h.shape[1] - 1)) < MIN_SPEED
    rate = np.where(slow | (speed < MIN_SPEED), 0.0, rate)
    # exact arc: x(t) = v/w (sin(phi + w t) - sin phi), y(t) = v/w (cos phi - cos(phi + w t))
    phi = (direction + rate * STEP_S)[:, None]  # the 3-sample velocity is centred 0.1 s before t0
    w = rate[:, None]
    small = np.abs(w) < 1e-6
    w_safe = np.where(small, 1.0, w)
    s = speed[:, None]
    x = np.where(small, s * np.cos(phi) * t, s / w_safe * (np.sin(phi + w * t) - np.sin(phi)))
    y = np.where(small, s * np.sin(phi) * t, s / w_safe * (np.cos(phi) - np.cos(phi + w * t)))
    out[:, 0, :, 0] = x
    out[:, 0, :, 1] = y
    out[:, 0, :, 2] = np.sin(heading_now[:, None] + w * t)
    out[:, 0, :, 3] = np.cos(heading_now[:, None] + w * t)
    return out


def _wrap(angle: NDArrayF64) -> NDArrayF64:
    return np.asarray((angle + np.pi) % (2.0 * np.pi) - np.pi)
