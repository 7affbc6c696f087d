"""Longitudinal motion profiles for the plan sampler (:mod:`polycheck.planning`)."""

from __future__ import annotations

import numpy as np
from numba import njit

from polycheck._typing import NDArrayFloat


@njit(cache=True, nogil=True)
def deceleration_profile(
    v0: float, a0: float, b: float, jerk: float, t: NDArrayFloat, step: float
) -> NDArrayFloat:  # pragma: no cover - compiled
    """``(4, n)`` [s, v, a, jerk] at the instants ``t (n,)`` (increasing, from 0) of a stop at constant
    deceleration ``b`` (m/s²) reached and left at ``jerk`` (m/s³): the acceleration ramps from ``a0`` to
    ``-b``, holds, and ramps back to 0 as the speed reaches 0 (it starts the last ramp when the speed left
    is ``b^2 / (2 jerk)``, what that ramp sheds). Integrated with the trapezoid rule at ``step`` s and
    interpolated linearly at ``t``."""
    out = np.zeros((4, t.shape[0]))
    a = a0
    v = v0
    x = 0.0
    j = 0.0
    stopping = False
    k = 0
    time = 0.0
    while k < t.shape[0]:
        while k < t.shape[0] and t[k] <= time + 1e-12:
            out[0, k] = x
            out[1, k] = v
            out[2, k] = a
            out[3, k] = j
            k += 1
        if v <= 0.0:
            v = 0.0
            a = 0.0
            j = 0.0
        else:
            if not stopping and a <= -b + 1e-9 and v <= b * b / (2.0 * jerk):
                stopping = True
            target = 0.0 if stopping else -b
            da = min(max(target - a, -jerk * step), jerk * step)
            j = da / step
            a_new = a + da
            v_new = max(0.0, v + 0.5 * (a + a_new) * step)
            x += 0.5 * (v + v_new) * step
            v = v_new
            a = 0.0 if v_new == 0.0 else a_new
        time += step
    return out
