"""Polynomial evaluation kernels (Horner), shared by the trajectory and collision kernels."""

from __future__ import annotations

import numpy as np
from numba import njit

from polycheck._typing import NDArrayFloat


@njit(cache=True, nogil=True, inline="always")
def horner(coeffs: NDArrayFloat, tau: float) -> float:  # pragma: no cover - compiled
    """Value of ``sum_n coeffs[n] tau^n`` for a 1-D coefficient array."""
    acc = 0.0
    for n in range(coeffs.shape[0] - 1, -1, -1):
        acc = acc * tau + coeffs[n]
    return acc


@njit(cache=True, nogil=True)
def horner_kernel(
    coeffs: NDArrayFloat, tau: NDArrayFloat, derivative: int, horizon: float
) -> NDArrayFloat:  # pragma: no cover - compiled
    """Evaluate a batch of polynomials and their derivatives by Horner's rule.

    Args:
        coeffs: ``(B, C, D)`` power-basis coefficients over tau, lowest order first.
        tau: ``(n,)`` normalised times.
        derivative: derivative order k >= 0 with respect to t = tau * horizon.
        horizon: T in seconds.

    Returns:
        ``(B, n, C)``: ``d^k/dt^k p(t)``.
    """
    batch, components, size = coeffs.shape
    n_times = tau.shape[0]
    out = np.zeros((batch, n_times, components))
    scale = 1.0 / horizon**derivative
    for b in range(batch):
        for j in range(n_times):
            x = tau[j]
            for c in range(components):
                acc = 0.0
                for n in range(size - 1, derivative - 1, -1):
                    falling = 1.0
                    for m in range(derivative):
                        falling *= n - m
                    acc = acc * x + coeffs[b, c, n] * falling
                out[b, j, c] = acc * scale
    return out
