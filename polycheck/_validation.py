"""Boundary checks shared by the public constructors.

Every public entry point converts its array arguments here, once: to C-contiguous float64 (numba compiles
a new specialisation for every other layout or dtype), finite, with the expected shape. Errors name the
argument, the offending index and what was expected, so a caller can find the bad record.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from polycheck._typing import ArrayLike, NDArrayBool, NDArrayFloat


def format_index(index: Sequence[Any] | np.ndarray) -> str:
    """Render an array index as ``[i, j, k]``."""
    return "[" + ", ".join(str(int(i)) for i in index) + "]"


def first_true_index(mask: NDArrayBool) -> tuple[int, ...]:
    """Index of the first True element of ``mask`` in C order (mask must contain one)."""
    flat = int(np.flatnonzero(mask.ravel())[0])
    return tuple(int(i) for i in np.unravel_index(flat, mask.shape))


def as_float_array(
    name: str,
    value: ArrayLike,
    *,
    shape: Sequence[int | None] | None = None,
    min_ndim: int | None = None,
    trailing: Sequence[int | None] | None = None,
    finite: bool = True,
    allow_nan: bool = False,
    copy: bool = False,
) -> NDArrayFloat:
    """Convert ``value`` to a C-contiguous float64 array and check it.

    Args:
        name: argument name used in error messages.
        value: anything ``np.asarray`` takes; booleans, strings and objects are rejected.
        shape: exact shape; ``None`` entries match any length.
        min_ndim: minimum number of dimensions.
        trailing: required trailing dimensions (``None`` matches any length), e.g. ``(4, None)``.
        finite: reject NaN and +-inf.
        allow_nan: with ``finite``, accept NaN (e.g. padding) but still reject +-inf.
        copy: always return a new array (value objects must not share memory with the caller).

    Raises:
        TypeError: the value is not numeric.
        ValueError: wrong shape, or a non-finite element (its index is named).
    """
    try:
        raw = np.asarray(value)
    except (ValueError, TypeError) as exc:  # ragged nested lists
        raise ValueError(f"{name}: cannot be converted to an array ({exc})") from exc
    if raw.dtype == np.bool_ or not (
        np.issubdtype(raw.dtype, np.integer) or np.issubdtype(raw.dtype, np.floating)
    ):
        raise TypeError(f"{name}: expected a real numeric array, got dtype {raw.dtype}")
    array = np.array(raw, dtype=np.float64, order="C", copy=True if copy else None)
    if shape is not None:
        ok = array.ndim == len(shape) and all(
            s is None or s == n for s, n in zip(shape, array.shape, strict=True)
        )
        if not ok:
            expected = "(" + ", ".join("*" if s is None else str(s) for s in shape) + ")"
            raise ValueError(f"{name}: expected shape {expected}, got {array.shape}")
    if min_ndim is not None and array.ndim < min_ndim:
        raise ValueError(f"{name}: expected at least {min_ndim} dimensions, got shape {array.shape}")
    if trailing is not None:
        k = len(trailing)
        ok = array.ndim >= k and all(
            s is None or s == n for s, n in zip(trailing, array.shape[array.ndim - k :], strict=True)
        )
        if not ok:
            expected = "(..., " + ", ".join("*" if s is None else str(s) for s in trailing) + ")"
            raise ValueError(f"{name}: expected shape {expected}, got {array.shape}")
    if finite:
        bad = np.isinf(array) if allow_nan else ~np.isfinite(array)
        if bad.any():
            index = first_true_index(bad)
            raise ValueError(
                f"{name}{format_index(index)} = {float(array[index])!r}: expected a finite number"
            )
    return array


def as_positive_float(name: str, value: object) -> float:
    """A finite scalar > 0 (e.g. a horizon in seconds)."""
    result = as_scalar(name, value)
    if not result > 0.0:
        raise ValueError(f"{name} = {result!r}: expected a finite number > 0")
    return result


def as_scalar(name: str, value: object) -> float:
    """A finite real scalar; booleans and strings are rejected."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        if isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "iuf":
            value = value.item()
        else:
            raise TypeError(f"{name}: expected a real number, got {type(value).__name__}")
    try:
        result = float(value)  # type: ignore[arg-type, unused-ignore]  # needed by older mypy versions
    except OverflowError:  # an int beyond float range (10**400)
        raise ValueError(f"{name}: an integer beyond the float range, expected a finite number") from None
    if not math.isfinite(result):  # math, not numpy: this runs per box and per scalar argument
        raise ValueError(f"{name} = {result!r}: expected a finite number")
    return result


def readonly(array: NDArrayFloat) -> NDArrayFloat:
    """A read-only view: value objects hand these out so callers cannot bypass validation."""
    view: NDArrayFloat = array.view()
    view.flags.writeable = False
    return view
