"""Motion kernels: poses at an instant and conservative bounds of motion over a time interval.

A *mover table* describes N trajectories of either kind, as a tuple of arrays (see ``MoverTable`` in
:mod:`polycheck.checking`):

``(kind, coef, deg, T, t0, vcoef, wnum, wden, wdeg, wt, wp, wc)``

- ``kind (N,)``: 0 polynomial, 1 waypoints;
- polynomial rows: ``coef (N, 4, D)`` power coefficients over ``tau = (t - t0) / T`` of [x, y, s, c] with
  effective degree ``deg (N,)``; ``vcoef (N, 2, D)`` d/dtau of x, y; ``wnum, wden (N, 2D)`` the heading-rate
  numerator ``c s' - s c'`` and denominator ``s^2 + c^2`` (d/dtau, degree ``wdeg``);
- waypoint rows: ``wt (N, K)`` times (prediction clock), ``wp (N, K, 3)`` [x, y, yaw unwrapped], ``wc (N,)``
  counts; linear in between.

A *bound* of a mover over ``[a, b]`` (``BOUND_SIZE`` floats) is a region that contains the mover's
reference point at every instant of the interval together with the heading information needed to grow a
body shape around it:

``[0:2]`` centre of the path box, ``[2:4]`` its half sizes along ``u = (cos, sin)`` and ``v = (-sin, cos)``,
``[4:6]`` (cos, sin) of the reference heading, ``[6]`` ``sin(h / 2)`` for the largest deviation ``h`` of the
heading from it, ``[7]`` 1 when the heading is undefined somewhere (then the shape is bounded by its
circumscribed disc), ``[8:12]`` velocity box ``(vx_min, vx_max, vy_min, vy_max)`` m/s, ``[12]`` bound on
``|d theta / dt|`` rad/s (inf if unknown).

Why it is conservative: the reference point lies in the convex hull of the Bernstein control points of
(x, y) over the interval (waypoints: of the polyline's points), hence in its box along any axes; the
heading lies within ``h`` of the reference because every Bernstein control point of (s, c) does (the
curve lies in their convex hull, and the angular range of a convex set that excludes the origin is that of
its vertices); a body point ``q`` then lies within ``2 |q| sin(h / 2)`` of ``R(theta_ref) q``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from polycheck._typing import NDArrayFloat, NDArrayInt

BOUND_SIZE = 13
_MAX_BINOM = 20


def _binomials() -> NDArrayFloat:
    table = np.zeros((_MAX_BINOM, _MAX_BINOM))
    for n in range(_MAX_BINOM):
        for k in range(n + 1):
            table[n, k] = math.comb(n, k)
    return table


BINOM = _binomials()


@njit(cache=True, nogil=True)
def to_bernstein(coef: NDArrayFloat, deg: int, ta: float, tb: float, work: NDArrayFloat, out: NDArrayFloat) -> None:  # pragma: no cover - compiled
    """Bernstein control points on ``[ta, tb]`` (normalised time) of ``sum_n coef[n] tau^n``, degree ``deg``.

    ``work`` and ``out`` need ``deg + 1`` entries.
    """
    h = tb - ta
    hj = 1.0
    for j in range(deg + 1):
        acc = 0.0
        p = 1.0
        for n in range(j, deg + 1):
            acc += BINOM[n, j] * coef[n] * p
            p *= ta
        work[j] = acc * hj
        hj *= h
    for i in range(deg + 1):
        acc = 0.0
        for j in range(i + 1):
            acc += BINOM[i, j] / BINOM[deg, j] * work[j]
        out[i] = acc


@njit(cache=True, nogil=True, inline="always")
def _horner(coef: NDArrayFloat, deg: int, tau: float) -> float:
    acc = 0.0
    for n in range(deg, -1, -1):
        acc = acc * tau + coef[n]
    return acc


@njit(cache=True, nogil=True)
def _waypoint_segment(wt: NDArrayFloat, count: int, t: float) -> int:  # pragma: no cover - compiled
    """Index i of the segment [wt[i], wt[i+1]] that contains t (clamped to the valid range)."""
    if count <= 1:
        return 0
    lo = 0
    hi = count - 2
    while lo < hi:
        mid = (lo + hi + 1) // 2
        if wt[mid] <= t:
            lo = mid
        else:
            hi = mid - 1
    return lo


@njit(cache=True, nogil=True)
def mover_pose(mv, j: int, t: float, out: NDArrayFloat) -> bool:  # type: ignore[no-untyped-def]  # pragma: no cover
    """Pose of mover ``j`` at ``t`` into ``out[:4] = (x, y, cos, sin)``; False if the heading is undefined
    (``|(s, c)| < 1e-9``; out then holds heading 0)."""
    kind, coef, deg, T, t0, _, _, _, _, wt, wp, wc = mv
    if kind[j] == 0:
        tau = (t - t0[j]) / T[j]
        d = deg[j]
        x = _horner(coef[j, 0], d, tau)
        y = _horner(coef[j, 1], d, tau)
        s = _horner(coef[j, 2], d, tau)
        c = _horner(coef[j, 3], d, tau)
        norm = math.hypot(s, c)
        out[0] = x
        out[1] = y
        if norm < 1e-9:
            out[2] = 1.0
            out[3] = 0.0
            return False
        out[2] = c / norm
        out[3] = s / norm
        return True
    count = wc[j]
    i = _waypoint_segment(wt[j], count, t)
    if count == 1:
        theta = wp[j, 0, 2]
        out[0] = wp[j, 0, 0]
        out[1] = wp[j, 0, 1]
    else:
        span = wt[j, i + 1] - wt[j, i]
        f = (t - wt[j, i]) / span
        f = min(1.0, max(0.0, f))
        out[0] = wp[j, i, 0] + f * (wp[j, i + 1, 0] - wp[j, i, 0])
        out[1] = wp[j, i, 1] + f * (wp[j, i + 1, 1] - wp[j, i, 1])
        theta = wp[j, i, 2] + f * (wp[j, i + 1, 2] - wp[j, i, 2])
    out[2] = math.cos(theta)
    out[3] = math.sin(theta)
    return True


@njit(cache=True, nogil=True)
def mover_bound(mv, j: int, a: float, b: float, work: NDArrayFloat, out: NDArrayFloat) -> bool:  # type: ignore[no-untyped-def]  # pragma: no cover
    """Bound of mover ``j`` over ``[a, b]`` into ``out`` (see the module docstring).

    ``work`` is scratch of shape ``(8, >= 2 D + 2)``. Returns False when the heading is undefined somewhere
    in the interval (the Bernstein hull of (s, c) contains the origin).
    """
    kind, coef, deg, T, t0, vcoef, wnum, wden, wdeg, wt, wp, wc = mv
    if kind[j] == 0:
        Tj = T[j]
        ta = (a - t0[j]) / Tj
        tb = (b - t0[j]) / Tj
        d = deg[j]
        scratch = work[7]
        to_bernstein(coef[j, 0], d, ta, tb, scratch, work[0])
        to_bernstein(coef[j, 1], d, ta, tb, scratch, work[1])
        to_bernstein(coef[j, 2], d, ta, tb, scratch, work[2])
        to_bernstein(coef[j, 3], d, ta, tb, scratch, work[3])
        sx = 0.0
        cx = 0.0
        for i in range(d + 1):
            sx += work[2, i]
            cx += work[3, i]
        norm = math.hypot(sx, cx)
        defined = norm > 0.0
        cr = 1.0
        sr = 0.0
        s2 = 0.0
        if defined:
            cr = cx / norm
            sr = sx / norm
            tmax = 0.0
            for i in range(d + 1):
                dot = cr * work[3, i] + sr * work[2, i]
                cross = cr * work[2, i] - sr * work[3, i]
                if dot <= 0.0:
                    defined = False
                    break
                tmax = max(tmax, abs(cross) / dot)
            if defined:
                cosh = 1.0 / math.sqrt(1.0 + tmax * tmax)
                s2 = math.sqrt(max(0.0, 0.5 * (1.0 - cosh)))
            else:  # wide but possibly defined: exact angular span of the control points
                lo = math.inf
                hi = -math.inf
                for i in range(d + 1):
                    ang = math.atan2(cr * work[2, i] - sr * work[3, i], cr * work[3, i] + sr * work[2, i])
                    lo = min(lo, ang)
                    hi = max(hi, ang)
                zero = False
                for i in range(d + 1):
                    if work[2, i] == 0.0 and work[3, i] == 0.0:
                        zero = True
                if hi - lo < math.pi - 1e-9 and not zero:
                    defined = True
                    mid = 0.5 * (hi + lo)
                    cm = math.cos(mid)
                    sm = math.sin(mid)
                    cr, sr = cr * cm - sr * sm, sr * cm + cr * sm
                    s2 = math.sin(0.25 * (hi - lo))
        if not defined:
            cr = 1.0
            sr = 0.0
            s2 = 1.0
        umin = math.inf
        umax = -math.inf
        vmin = math.inf
        vmax = -math.inf
        for i in range(d + 1):
            pu = work[0, i] * cr + work[1, i] * sr
            pv = -work[0, i] * sr + work[1, i] * cr
            umin = min(umin, pu)
            umax = max(umax, pu)
            vmin = min(vmin, pv)
            vmax = max(vmax, pv)
        # velocity box and heading-rate bound (d/dt = d/dtau / T)
        vxmin = 0.0
        vxmax = 0.0
        vymin = 0.0
        vymax = 0.0
        if d >= 1:
            to_bernstein(vcoef[j, 0], d - 1, ta, tb, scratch, work[4])
            to_bernstein(vcoef[j, 1], d - 1, ta, tb, scratch, work[5])
            vxmin = math.inf
            vxmax = -math.inf
            vymin = math.inf
            vymax = -math.inf
            for i in range(d):
                vxmin = min(vxmin, work[4, i] / Tj)
                vxmax = max(vxmax, work[4, i] / Tj)
                vymin = min(vymin, work[5, i] / Tj)
                vymax = max(vymax, work[5, i] / Tj)
        omega = 0.0
        wd = wdeg[j]
        if wd >= 0 and d >= 1:
            to_bernstein(wnum[j], wd, ta, tb, scratch, work[4])
            to_bernstein(wden[j], wd + 1, ta, tb, scratch, work[5])
            nmax = 0.0
            for i in range(wd + 1):
                nmax = max(nmax, abs(work[4, i]))
            qmin = math.inf
            for i in range(wd + 2):
                qmin = min(qmin, work[5, i])
            omega = nmax / (qmin * Tj) if qmin > 0.0 else math.inf
        out[0] = 0.5 * (umin + umax) * cr - 0.5 * (vmin + vmax) * sr
        out[1] = 0.5 * (umin + umax) * sr + 0.5 * (vmin + vmax) * cr
        out[2] = 0.5 * (umax - umin)
        out[3] = 0.5 * (vmax - vmin)
        out[4] = cr
        out[5] = sr
        out[6] = s2
        out[7] = 0.0 if defined else 1.0
        out[8] = vxmin
        out[9] = vxmax
        out[10] = vymin
        out[11] = vymax
        out[12] = omega
        return defined

    # waypoints: the path is the polyline through pose(a), the waypoints inside, pose(b)
    count = wc[j]
    row_t = wt[j]
    row_p = wp[j]
    if count == 1:
        out[0] = row_p[0, 0]
        out[1] = row_p[0, 1]
        out[2] = 0.0
        out[3] = 0.0
        out[4] = math.cos(row_p[0, 2])
        out[5] = math.sin(row_p[0, 2])
        out[6] = 0.0
        out[7] = 0.0
        for k in range(8, 13):
            out[k] = 0.0
        return True
    i0 = _waypoint_segment(row_t, count, a)
    i1 = _waypoint_segment(row_t, count, b)
    fa = min(1.0, max(0.0, (a - row_t[i0]) / (row_t[i0 + 1] - row_t[i0])))
    fb = min(1.0, max(0.0, (b - row_t[i1]) / (row_t[i1 + 1] - row_t[i1])))
    tha = row_p[i0, 2] + fa * (row_p[i0 + 1, 2] - row_p[i0, 2])
    thb = row_p[i1, 2] + fb * (row_p[i1 + 1, 2] - row_p[i1, 2])
    lo = min(tha, thb)
    hi = max(tha, thb)
    for i in range(i0 + 1, i1 + 1):
        lo = min(lo, row_p[i, 2])
        hi = max(hi, row_p[i, 2])
    mid = 0.5 * (lo + hi)
    cr = math.cos(mid)
    sr = math.sin(mid)
    half = 0.5 * (hi - lo)
    s2 = math.sin(0.5 * min(half, math.pi))
    xa = row_p[i0, 0] + fa * (row_p[i0 + 1, 0] - row_p[i0, 0])
    ya = row_p[i0, 1] + fa * (row_p[i0 + 1, 1] - row_p[i0, 1])
    xb = row_p[i1, 0] + fb * (row_p[i1 + 1, 0] - row_p[i1, 0])
    yb = row_p[i1, 1] + fb * (row_p[i1 + 1, 1] - row_p[i1, 1])
    umin = min(xa * cr + ya * sr, xb * cr + yb * sr)
    umax = max(xa * cr + ya * sr, xb * cr + yb * sr)
    vmin = min(-xa * sr + ya * cr, -xb * sr + yb * cr)
    vmax = max(-xa * sr + ya * cr, -xb * sr + yb * cr)
    for i in range(i0 + 1, i1 + 1):
        pu = row_p[i, 0] * cr + row_p[i, 1] * sr
        pv = -row_p[i, 0] * sr + row_p[i, 1] * cr
        umin = min(umin, pu)
        umax = max(umax, pu)
        vmin = min(vmin, pv)
        vmax = max(vmax, pv)
    vxmin = math.inf
    vxmax = -math.inf
    vymin = math.inf
    vymax = -math.inf
    omega = 0.0
    for i in range(i0, i1 + 1):
        dt = row_t[i + 1] - row_t[i]
        vx = (row_p[i + 1, 0] - row_p[i, 0]) / dt
        vy = (row_p[i + 1, 1] - row_p[i, 1]) / dt
        vxmin = min(vxmin, vx)
        vxmax = max(vxmax, vx)
        vymin = min(vymin, vy)
        vymax = max(vymax, vy)
        omega = max(omega, abs(row_p[i + 1, 2] - row_p[i, 2]) / dt)
    out[0] = 0.5 * (umin + umax) * cr - 0.5 * (vmin + vmax) * sr
    out[1] = 0.5 * (umin + umax) * sr + 0.5 * (vmin + vmax) * cr
    out[2] = 0.5 * (umax - umin)
    out[3] = 0.5 * (vmax - vmin)
    out[4] = cr
    out[5] = sr
    out[6] = s2
    out[7] = 1.0 if half >= math.pi else 0.0
    out[8] = vxmin
    out[9] = vxmax
    out[10] = vymin
    out[11] = vymax
    out[12] = omega
    return half < math.pi


@njit(cache=True, nogil=True)
def project_bound(
    bound: NDArrayFloat, core: NDArrayFloat, n: int, radius: float, rho: float, rect: NDArrayFloat,
    ex: float, ey: float,
) -> tuple[float, float]:  # pragma: no cover - compiled
    """Projection interval onto the unit axis ``(ex, ey)`` of the region swept by a body shape (convex
    ``core[:n]`` grown by ``radius``; ``rho`` = max |core vertex|) moving within ``bound``, further grown
    by the world-fixed rectangle ``rect = (qx, qy, cos, sin)`` (half sides along its axes; zeros: none)."""
    cr = bound[4]
    sr = bound[5]
    centre = bound[0] * ex + bound[1] * ey
    extent = bound[2] * abs(cr * ex + sr * ey) + bound[3] * abs(-sr * ex + cr * ey)
    extent += rect[0] * abs(rect[2] * ex + rect[3] * ey) + rect[1] * abs(-rect[3] * ex + rect[2] * ey)
    if bound[7] > 0.5:
        grow = rho + radius
        return centre - extent - grow, centre + extent + grow
    bx = cr * ex + sr * ey
    by = -sr * ex + cr * ey
    lo = math.inf
    hi = -math.inf
    for i in range(n):
        d = core[i, 0] * bx + core[i, 1] * by
        lo = min(lo, d)
        hi = max(hi, d)
    grow = radius + 2.0 * rho * bound[6]
    return centre - extent + lo - grow, centre + extent + hi + grow


@njit(cache=True, nogil=True)
def bound_gap(
    ba: NDArrayFloat, core_a: NDArrayFloat, na: int, ra: float, rho_a: float, rect_a: NDArrayFloat,
    bb: NDArrayFloat, core_b: NDArrayFloat, nb: int, rb: float, rho_b: float, rect_b: NDArrayFloat,
) -> float:  # pragma: no cover - compiled
    """Separation of two swept regions: the largest projection gap over the axes of both reference
    frames and the axis between the path centres. > 0 proves they never meet during the interval."""
    best = -math.inf
    for k in range(5):
        if k == 0:
            ex, ey = ba[4], ba[5]
        elif k == 1:
            ex, ey = -ba[5], ba[4]
        elif k == 2:
            ex, ey = bb[4], bb[5]
        elif k == 3:
            ex, ey = -bb[5], bb[4]
        else:
            dx = bb[0] - ba[0]
            dy = bb[1] - ba[1]
            length = math.hypot(dx, dy)
            if length <= 0.0:
                continue
            ex, ey = dx / length, dy / length
        alo, ahi = project_bound(ba, core_a, na, ra, rho_a, rect_a, ex, ey)
        blo, bhi = project_bound(bb, core_b, nb, rb, rho_b, rect_b, ex, ey)
        gap = max(blo - ahi, alo - bhi)
        if gap > best:
            best = gap
    return best


@njit(cache=True, nogil=True)
def bound_aabb(
    bound: NDArrayFloat, core: NDArrayFloat, n: int, radius: float, rho: float, rect: NDArrayFloat, out: NDArrayFloat
) -> None:  # pragma: no cover - compiled
    """World AABB ``(xmin, xmax, ymin, ymax)`` of a swept region."""
    out[0], out[1] = project_bound(bound, core, n, radius, rho, rect, 1.0, 0.0)
    out[2], out[3] = project_bound(bound, core, n, radius, rho, rect, 0.0, 1.0)


@njit(cache=True, nogil=True)
def relative_speed_bound(ba: NDArrayFloat, bb: NDArrayFloat) -> float:  # pragma: no cover - compiled
    """Upper bound of ``|v_a - v_b|`` from the two velocity boxes."""
    dx = max(abs(ba[9] - bb[8]), abs(ba[8] - bb[9]))
    dy = max(abs(ba[11] - bb[10]), abs(ba[10] - bb[11]))
    return math.hypot(dx, dy)


def effective_degree(coef: NDArrayFloat) -> NDArrayInt:
    """``(N,)`` highest power with a non-zero coefficient in any component (padding trimmed)."""
    nonzero = np.abs(coef).max(axis=1) > 0  # (N, D)
    size = coef.shape[-1]
    last = size - 1 - np.argmax(nonzero[:, ::-1], axis=1)
    return np.where(nonzero.any(axis=1), last, 0).astype(np.int64)


def heading_rate_polynomials(coef: NDArrayFloat, deg: NDArrayInt) -> tuple[NDArrayFloat, NDArrayFloat, NDArrayInt]:
    """Numerator ``c s' - s c'`` and denominator ``s^2 + c^2`` (d/dtau) as ``(N, 2 D)`` power coefficients."""
    n_rows, _, size = coef.shape
    width = 2 * size
    num = np.zeros((n_rows, width))
    den = np.zeros((n_rows, width))
    wdeg = np.full(n_rows, -1, dtype=np.int64)
    for j in range(n_rows):
        d = int(deg[j])
        s = coef[j, 2, : d + 1]
        c = coef[j, 3, : d + 1]
        if d == 0:
            den[j, 0] = s[0] ** 2 + c[0] ** 2
            continue
        ds = s[1:] * np.arange(1, d + 1)
        dc = c[1:] * np.arange(1, d + 1)
        nm = np.convolve(c, ds) - np.convolve(s, dc)  # degree 2d - 1
        dn = np.convolve(s, s) + np.convolve(c, c)  # degree 2d
        num[j, : nm.shape[0]] = nm
        den[j, : dn.shape[0]] = dn
        wdeg[j] = 2 * d - 1
    return num, den, wdeg
