"""Longitudinal motion profiles for the plan sampler (:mod:`polycheck.planning`)."""

from __future__ import annotations

import math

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


@njit(cache=True, nogil=True)
def frenet_candidates(  # pragma: no cover - compiled
    xr: NDArrayFloat,
    yr: NDArrayFloat,
    hr: NDArrayFloat,
    kr: NDArrayFloat,
    v: NDArrayFloat,
    a: NDArrayFloat,
    jerk: NDArrayFloat,
    d: NDArrayFloat,
    dv: NDArrayFloat,
    da: NDArrayFloat,
    limits: NDArrayFloat,
    shift_x: float,
    shift_y: float,
    out: NDArrayFloat,
    reason: NDArrayFloat,
) -> None:
    """Every (lateral ``i``, longitudinal ``j``) Frenet candidate at ``K`` instants, and why it is dropped.

    Path look-ups per longitudinal profile ``(L, K)``: ``xr, yr`` (m), heading ``hr``, curvature ``kr``;
    longitudinal rates ``v, a, jerk (L, K)``; lateral offset and rates ``d, dv, da (N, K)``. ``limits`` =
    (max accel, max decel, max jerk, max |curvature|, max |lateral accel|, curvature min speed), inf to
    disable. Writes ``out (N * L, 6, K)`` = x, y, yaw, speed, curvature, lateral acceleration (kinematics
    as in :func:`polycheck.planning._kinematics`) and ``reason (N * L,)``: 0 kept, else the first limit
    broken in this order (1 reverses, 2 accel, 3 decel, 4 jerk, 5 curvature, 6 lateral acceleration).
    """
    n_lat, k_len = d.shape
    n_lon = v.shape[0]
    max_accel, max_decel, max_jerk, max_curv, max_lat, min_speed = (
        limits[0],
        limits[1],
        limits[2],
        limits[3],
        limits[4],
        limits[5],
    )
    lon_reason = np.zeros(n_lon)
    for j in range(n_lon):  # the first limit in this order that any instant breaks
        for code in range(1, 5):
            for k in range(k_len):
                if (
                    (code == 1 and v[j, k] < -0.05)
                    or (code == 2 and a[j, k] > max_accel + 1e-9)
                    or (code == 3 and a[j, k] < -max_decel - 1e-9)
                    or (code == 4 and abs(jerk[j, k]) > max_jerk + 1e-9)
                ):
                    lon_reason[j] = code
                    break
            if lon_reason[j] > 0.0:
                break
    for i in range(n_lat):
        for j in range(n_lon):
            row = i * n_lon + j
            why = lon_reason[j]
            bad_curv = False
            bad_lat = False
            for k in range(k_len):
                h = hr[j, k]
                c = math.cos(h)
                s = math.sin(h)
                curv = kr[j, k]
                dd = d[i, k]
                vt = v[j, k] * (1.0 - curv * dd)
                vn = dv[i, k]
                speed = math.hypot(vt, vn)
                dvt = a[j, k] * (1.0 - curv * dd) - v[j, k] * curv * vn
                turn = curv * v[j, k]
                kappa = 0.0
                if speed > 1e-6:
                    turn += (vt * da[i, k] - vn * dvt) / (speed * speed)
                    kappa = turn / speed
                lat = turn * speed
                out[row, 0, k] = xr[j, k] - dd * s + shift_x
                out[row, 1, k] = yr[j, k] + dd * c + shift_y
                out[row, 2, k] = h + math.atan2(vn, vt)
                out[row, 3, k] = speed
                out[row, 4, k] = kappa
                out[row, 5, k] = lat
                if speed > min_speed:
                    bad_curv = bad_curv or abs(kappa) > max_curv
                    bad_lat = bad_lat or abs(lat) > max_lat
            if why == 0.0 and bad_curv:
                why = 5.0
            elif why == 0.0 and bad_lat:
                why = 6.0
            reason[row] = why
