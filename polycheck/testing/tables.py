"""numpy references of :mod:`polycheck.kernels.tables` (the fresh-cycle tables), written for clarity.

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


__all__ = ["median_split_reference"]
