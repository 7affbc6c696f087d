"""Power and Bernstein polynomial bases over normalised time.

Coefficients are stored lowest order first along the last axis: ``a[..., n]`` multiplies ``tau**n``.
A polynomial of degree ``d`` on ``tau in [0, 1]`` restricted to a sub-interval ``[tau0, tau1]`` and written in
the Bernstein basis ``B_i(u) = C(d, i) u^i (1 - u)^(d - i)`` has control points whose convex hull contains the
curve on that interval (the Bernstein basis is a non-negative partition of unity); the collision kernel
bounds motion with them.
"""

from __future__ import annotations

from math import comb

import numpy as np

from polycheck._typing import NDArrayFloat

MAX_DEGREE = 8


def vandermonde(tau: NDArrayFloat, degree: int) -> NDArrayFloat:
    """``(n,) -> (n, degree + 1)`` matrix of ``tau**j``, lowest order first."""
    return np.asarray(tau, dtype=np.float64)[:, None] ** np.arange(degree + 1, dtype=np.float64)


def derivative(coeffs: NDArrayFloat, order: int = 1, horizon: float = 1.0) -> NDArrayFloat:
    """Coefficients of the ``order``-th derivative with respect to ``t = tau * horizon``.

    Args:
        coeffs: ``(..., d + 1)`` power-basis coefficients over ``tau``.
        order: derivative order >= 0.
        horizon: the time scale T in seconds (chain rule: a factor ``1 / T`` per derivative).

    Returns:
        ``(..., d + 1)``: same length as the input, the top ``order`` coefficients zero, so batches of
        derivatives keep one shape.
    """
    if order < 0:
        raise ValueError(f"order = {order}: expected >= 0")
    out = np.array(coeffs, dtype=np.float64, copy=True)
    size = out.shape[-1]
    for _ in range(order):
        n = np.arange(1, size, dtype=np.float64)
        out[..., :-1] = out[..., 1:] * n / horizon
        out[..., -1] = 0.0
    return out


def reparametrise(coeffs: NDArrayFloat, tau0: float, tau1: float) -> NDArrayFloat:
    """Coefficients in ``u in [0, 1]`` of ``p(tau0 + (tau1 - tau0) u)``.

    ``b_j = h^j * sum_{n >= j} C(n, j) a_n tau0^(n - j)`` with ``h = tau1 - tau0``.
    """
    a = np.asarray(coeffs, dtype=np.float64)
    size = a.shape[-1]
    h = tau1 - tau0
    out = np.zeros_like(a)
    for j in range(size):
        acc = np.zeros(a.shape[:-1], dtype=np.float64)
        for n in range(j, size):
            acc = acc + comb(n, j) * a[..., n] * tau0 ** (n - j)
        out[..., j] = acc * h**j
    return out


def power_to_bernstein(coeffs: NDArrayFloat) -> NDArrayFloat:
    """Bernstein control points of a power-basis polynomial on ``[0, 1]``.

    ``b_i = sum_{j <= i} C(i, j) / C(d, j) a_j``.
    """
    a = np.asarray(coeffs, dtype=np.float64)
    d = a.shape[-1] - 1
    matrix = np.zeros((d + 1, d + 1))
    for i in range(d + 1):
        for j in range(i + 1):
            matrix[i, j] = comb(i, j) / comb(d, j)
    return np.asarray(np.einsum("ij,...j->...i", matrix, a), dtype=np.float64)


def bernstein_to_power(control: NDArrayFloat) -> NDArrayFloat:
    """Inverse of :func:`power_to_bernstein`: ``a_j = C(d, j) sum_{i <= j} (-1)^(j - i) C(j, i) b_i``."""
    b = np.asarray(control, dtype=np.float64)
    d = b.shape[-1] - 1
    matrix = np.zeros((d + 1, d + 1))
    for j in range(d + 1):
        for i in range(j + 1):
            matrix[j, i] = comb(d, j) * comb(j, i) * (-1.0) ** (j - i)
    return np.asarray(np.einsum("ji,...i->...j", matrix, b), dtype=np.float64)


def bernstein_on_interval(coeffs: NDArrayFloat, tau0: float, tau1: float) -> NDArrayFloat:
    """Bernstein control points of the power-basis polynomial restricted to ``[tau0, tau1]``."""
    return power_to_bernstein(reparametrise(coeffs, tau0, tau1))
