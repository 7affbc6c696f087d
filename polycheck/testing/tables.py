"""numpy references of the fresh-cycle tables (:mod:`polycheck.kernels.tables`, the heading-rate
polynomials of :func:`polycheck.kernels.motion.heading_rate_polynomials`), written for clarity.

The compiled kernels must reproduce these exactly (``tests/test_fresh_tables.py``).
"""

from __future__ import annotations

import math

import numpy as np

from polycheck._typing import NDArrayFloat, NDArrayInt


def median_split_reference(feats: NDArrayFloat, group_size: int) -> tuple[NDArrayInt, NDArrayInt]:
    """Recursive median splits of ``feats (P, F)``: ``(bounds (G + 1,), order (P,))``.

    A range of more than ``group_size`` rows splits along the feature of widest spread (the first on ties),
    its rows ranked by a stable sort, the left part rounded up to whole groups, left before right.
    """
    bounds: list[int] = [0]
    order: list[int] = []

    def split(idx: NDArrayInt) -> None:
        if len(idx) <= group_size:
            order.extend(int(i) for i in idx)
            bounds.append(len(order))
            return
        f = feats[idx]
        axis = int(np.argmax(f.max(axis=0) - f.min(axis=0)))
        ranked = idx[np.argsort(f[:, axis], kind="stable")]
        half = math.ceil(len(ranked) / 2 / group_size) * group_size  # keep groups full
        split(ranked[:half])
        split(ranked[half:])

    split(np.arange(feats.shape[0]))
    return np.array(bounds, dtype=np.int64), np.array(order, dtype=np.int64)


def _poly_products(a: NDArrayFloat, b: NDArrayFloat) -> NDArrayFloat:
    """Row-wise products of ``(N, Da)`` and ``(N, Db)`` power coefficients: ``(N, Da + Db - 1)``."""
    out = np.zeros((a.shape[0], a.shape[1] + b.shape[1] - 1))
    for i in range(a.shape[1]):
        out[:, i : i + b.shape[1]] += a[:, i : i + 1] * b
    return out


def heading_rate_reference(coef: NDArrayFloat) -> tuple[NDArrayFloat, NDArrayFloat]:
    """Numerator ``c s' - s c'`` and denominator ``s^2 + c^2`` (d/dtau) of ``coef (N, 4, D)`` [x, y, s, c]
    power coefficients, each ``(N, 2 D)`` (zero-padded)."""
    n_rows, _, size = coef.shape
    s, c = coef[:, 2], coef[:, 3]
    num = np.zeros((n_rows, 2 * size))
    den = np.zeros((n_rows, 2 * size))
    if size > 1:
        ds = s[:, 1:] * np.arange(1, size)
        dc = c[:, 1:] * np.arange(1, size)
        nm = _poly_products(c, ds) - _poly_products(s, dc)
        num[:, : nm.shape[1]] = nm
    dn = _poly_products(s, s) + _poly_products(c, c)
    den[:, : dn.shape[1]] = dn
    return num, den


__all__ = ["heading_rate_reference", "median_split_reference"]
