"""Motion kernels: poses at an instant and conservative bounds of motion over a time interval.

A *mover table* describes N trajectories of either kind in four arrays (built by :func:`pack_movers`):

- ``mi (N, 4)`` int64: kind (0 polynomial, 1 waypoints), effective degree ``deg``, heading-rate degree
  ``wdeg`` (``2 deg - 1``; -1 when constant), waypoint count;
- ``mf (N, 2)`` float64: horizon ``T`` and time shift ``t0``: the row's own clock reads ``t - t0``
  (polynomials: ``tau = (t - t0) / T``; waypoint times are on the row's clock);
- ``mc (N, 10 D)`` float64 polynomial data, D = coefficients per component: at ``c D`` (c < 4) the power
  coefficients of [x, y, s, c] over tau; at ``4 D + c D`` (c < 2) d/dtau of x, y; at ``6 D`` the
  heading-rate numerator ``c s' - s c'`` and at ``8 D`` the denominator ``s^2 + c^2`` (2 D each);
- ``mw (N, K, 6)`` float64 waypoints [t (the row's clock), x, y, yaw unwrapped, cos yaw, sin yaw], linear
  in between (the stored cos/sin save the trigonometry at the waypoints themselves).

(Kernels take these arrays one by one: numba increfs every array of a nested tuple it unpacks, which
costs tens of nanoseconds per call in the hot loops.)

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
its vertices); a body point ``q`` then lies within ``2 |q| sin(h / 2)`` of ``R(theta_ref) q``. Velocities
and the heading rate ``(c s' - s c') / (s^2 + c^2)`` are bounded by the Bernstein control points of their
polynomials (the numerator's largest magnitude over the denominator's smallest value).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from polycheck._typing import NDArrayFloat, NDArrayInt
from polycheck.kernels.tables import fill_waypoint_rows

BOUND_SIZE = 13
_MAX_BINOM = 20
#: A heading-rate bound is accepted on a piece where min Q >= RATE_RATIO max Q (Q = s^2 + c^2's points).
RATE_RATIO = 0.25
#: Most pieces and levels the heading-rate refinement may use before it gives up (inf).
RATE_PIECES = 512
RATE_DEPTH = 40


def _binomials() -> NDArrayFloat:
    table = np.zeros((_MAX_BINOM, _MAX_BINOM))
    for n in range(_MAX_BINOM):
        for k in range(n + 1):
            table[n, k] = math.comb(n, k)
    return table


BINOM = _binomials()


@njit(cache=True, nogil=True)
def to_bernstein(
    src: NDArrayFloat, j: int, off: int, deg: int, ta: float, tb: float, work: NDArrayFloat, row: int
) -> None:  # pragma: no cover - compiled
    """Bernstein control points on ``[ta, tb]`` (normalised time) of ``sum_n src[j, off + n] tau^n``.

    Degree ``deg``; the result goes to ``work[row, :deg + 1]``; ``work[7]`` is scratch.
    """
    h = tb - ta
    hj = 1.0
    for k in range(deg + 1):
        acc = 0.0
        p = 1.0
        for n in range(k, deg + 1):
            acc += BINOM[n, k] * src[j, off + n] * p
            p *= ta
        work[7, k] = acc * hj
        hj *= h
    for i in range(deg + 1):
        acc = 0.0
        for k in range(i + 1):
            acc += BINOM[i, k] / BINOM[deg, k] * work[7, k]
        work[row, i] = acc


@njit(cache=True, nogil=True, inline="always")
def _bernstein(
    src: NDArrayFloat,
    j: int,
    off: int,
    deg: int,
    ta: float,
    tb: float,
    work: NDArrayFloat,
    row: int,
    mats: NDArrayFloat,
    k: int,
) -> None:
    """:func:`to_bernstein`, or a product with the precomputed matrix ``mats[k, deg]`` when ``k >= 0``."""
    if k < 0:
        to_bernstein(src, j, off, deg, ta, tb, work, row)
        return
    for i in range(deg + 1):
        acc = 0.0
        for n in range(deg + 1):
            acc += mats[k, deg, i, n] * src[j, off + n]
        work[row, i] = acc


@njit(cache=True, nogil=True)
def bernstein_matrices(
    edges: NDArrayFloat, horizon: float, size: int
) -> NDArrayFloat:  # pragma: no cover - compiled
    """``(S, 2 size, 2 size, 2 size)``: per slab ``[edges[k], edges[k + 1]]`` (seconds, tau = t / horizon)
    and degree d, the matrix taking power coefficients to Bernstein control points on the slab."""
    n_slabs = edges.shape[0] - 1
    width = 2 * size
    mats = np.zeros((n_slabs, width, width, width))
    work = np.zeros((8, width + 2))
    unit = np.zeros((1, width))
    for k in range(n_slabs):
        ta = edges[k] / horizon
        tb = edges[k + 1] / horizon
        for d in range(width):
            for n in range(d + 1):
                unit[0, :] = 0.0
                unit[0, n] = 1.0
                to_bernstein(unit, 0, 0, d, ta, tb, work, 0)
                for i in range(d + 1):
                    mats[k, d, i, n] = work[0, i]
    return mats


@njit(cache=True, nogil=True, inline="always")
def _rate_points(work: NDArrayFloat, wd: int) -> tuple[float, float, float]:
    """``(max |N|, min Q, max Q)`` over the Bernstein points of the heading-rate numerator (``work[4]``,
    degree ``wd``) and denominator (``work[5]``, degree ``wd + 1``)."""
    nmax = 0.0
    for i in range(wd + 1):
        nmax = max(nmax, abs(work[4, i]))
    qmin = math.inf
    qmax = -math.inf
    for i in range(wd + 2):
        qmin = min(qmin, work[5, i])
        qmax = max(qmax, work[5, i])
    return nmax, qmin, qmax


@njit(cache=True, nogil=True)
def heading_rate_refined(  # pragma: no cover - compiled
    mc: NDArrayFloat, j: int, wd: int, ta: float, tb: float, work: NDArrayFloat
) -> float:
    """Bound on ``|N / Q|`` (per unit tau) over ``[ta, tb]`` by adaptive bisection (``inf`` if unresolved).

    ``N = c s' - s c'`` and ``Q = s^2 + c^2`` (mover j's rows at ``6 D`` and ``8 D``). On each piece the
    bound is ``max |N| / min Q`` over its Bernstein points; a piece is split while ``min Q`` is not positive
    or below ``RATE_RATIO`` times its ``max Q`` (the points converge to the values as the piece shrinks,
    so wherever ``Q > 0`` a fine enough piece is accepted, with a bound within ``1 / RATE_RATIO`` of the
    true maximum of ``|N| / Q`` on it). The depth-first walk over dyadic pieces needs no stack: after a
    piece, climb while it was a right child, then step to the right sibling. At most ``RATE_PIECES``
    pieces and ``RATE_DEPTH`` levels: beyond, inf (the heading rate is unbounded for this method; the
    callers then bound the shape by its circumscribed disc).
    """
    size = mc.shape[1] // 10
    level = 0
    pos = 0
    best = 0.0
    pieces = 0
    while True:
        scale = (tb - ta) / 2.0**level
        a = ta + pos * scale
        b = a + scale
        to_bernstein(mc, j, 6 * size, wd, a, b, work, 4)
        to_bernstein(mc, j, 8 * size, wd + 1, a, b, work, 5)
        nmax, qmin, qmax = _rate_points(work, wd)
        pieces += 1
        positive = qmin > 0.0
        if positive and (qmin >= RATE_RATIO * qmax or level >= RATE_DEPTH):
            best = max(best, nmax / qmin)
        elif level >= RATE_DEPTH or pieces >= RATE_PIECES:
            return math.inf
        else:
            level += 1
            pos *= 2
            continue
        while level > 0 and pos % 2 == 1:
            level -= 1
            pos //= 2
        if level == 0:
            return best
        pos += 1


@njit(cache=True, nogil=True)
def heading_floor_witness(  # pragma: no cover - compiled
    coef: NDArrayFloat,
    lo: NDArrayFloat,
    hi: NDArrayFloat,
    floor: float,
    tau_out: NDArrayFloat,
    norm_out: NDArrayFloat,
) -> None:
    """Per row of ``coef (N, 4, D)``: an instant ``tau`` in ``[lo, hi]`` where ``|(s, c)| < floor`` (into
    ``tau_out``, NaN if there is none; the norm found there into ``norm_out``).

    ``Q = s^2 + c^2`` is certified above ``floor^2`` on dyadic pieces whose Bernstein points all exceed it;
    a piece that cannot be certified is searched for a witness (its ends and middle) and split. Pieces
    narrower than 2^-50 of the interval, or more than 20,000 of them, are accepted (Q is then within
    rounding of the threshold there).
    """
    n_rows, _, size = coef.shape
    width = 2 * size - 1
    q = np.zeros((1, width))
    work = np.zeros((8, width + 2))
    thr = floor * floor
    for j in range(n_rows):
        tau_out[j] = math.nan
        norm_out[j] = math.nan
        q[0, :] = 0.0
        for a in range(size):
            for b in range(size):
                q[0, a + b] += coef[j, 2, a] * coef[j, 2, b] + coef[j, 3, a] * coef[j, 3, b]
        deg = width - 1
        while deg > 0 and q[0, deg] == 0.0:
            deg -= 1
        ta = lo[j]
        tb = hi[j]
        level = 0
        pos = 0
        pieces = 0
        while True:
            scale = (tb - ta) / 2.0**level
            a = ta + pos * scale
            b = a + scale
            to_bernstein(q, 0, 0, deg, a, b, work, 0)
            cmin = math.inf
            for i in range(deg + 1):
                cmin = min(cmin, work[0, i])
            pieces += 1
            if not cmin >= thr:
                found = False
                for k in range(3):
                    tau = a if k == 0 else (b if k == 1 else 0.5 * (a + b))
                    value = _horner(q, 0, 0, deg, tau)
                    if not value >= thr:
                        tau_out[j] = tau
                        norm_out[j] = math.sqrt(max(value, 0.0))
                        found = True
                        break
                if found:
                    break
                if level < 50 and pieces < 20_000:
                    level += 1
                    pos *= 2
                    continue
            while level > 0 and pos % 2 == 1:
                level -= 1
                pos //= 2
            if level == 0:
                break
            pos += 1


@njit(cache=True, nogil=True, inline="always")
def _horner(mc: NDArrayFloat, j: int, off: int, deg: int, tau: float) -> float:
    acc = 0.0
    for n in range(deg, -1, -1):
        acc = acc * tau + mc[j, off + n]
    return acc


@njit(cache=True, nogil=True)
def waypoint_segment(mw: NDArrayFloat, j: int, count: int, t: float) -> int:  # pragma: no cover - compiled
    """Index i of the segment [t_i, t_{i+1}] of mover j that contains t (clamped to the valid range)."""
    if count <= 1:
        return 0
    lo = 0
    hi = count - 2
    while lo < hi:
        mid = (lo + hi + 1) // 2
        if mw[j, mid, 0] <= t:
            lo = mid
        else:
            hi = mid - 1
    return lo


@njit(cache=True, nogil=True)
def mover_pose(mi, mf, mc, mw, j: int, t: float, out: NDArrayFloat) -> bool:  # type: ignore[no-untyped-def]  # pragma: no cover
    """Pose of mover ``j`` at ``t`` into ``out[:4] = (x, y, cos, sin)``; False if the heading is undefined
    (``|(s, c)| < 1e-9``; out then holds heading 0)."""
    if mi[j, 0] == 0:
        size = mc.shape[1] // 10
        tau = (t - mf[j, 1]) / mf[j, 0]
        d = mi[j, 1]
        x = _horner(mc, j, 0, d, tau)
        y = _horner(mc, j, size, d, tau)
        s = _horner(mc, j, 2 * size, d, tau)
        c = _horner(mc, j, 3 * size, d, tau)
        norm = math.sqrt(s * s + c * c)
        out[0] = x
        out[1] = y
        if norm < 1e-9:
            out[2] = 1.0
            out[3] = 0.0
            return False
        out[2] = c / norm
        out[3] = s / norm
        return True
    count = mi[j, 3]
    if count == 1:
        out[0] = mw[j, 0, 1]
        out[1] = mw[j, 0, 2]
        out[2] = mw[j, 0, 4]
        out[3] = mw[j, 0, 5]
        return True
    tq = t - mf[j, 1]  # waypoint times are on the mover's own clock
    return waypoint_pose(mw, j, waypoint_segment(mw, j, count, tq), tq, out)


@njit(cache=True, nogil=True, inline="always")
def waypoint_pose(mw: NDArrayFloat, j: int, i: int, t: float, out: NDArrayFloat) -> bool:
    """Pose of waypoint mover j at t on segment i (linear position and heading) into ``out``."""
    f = (t - mw[j, i, 0]) / (mw[j, i + 1, 0] - mw[j, i, 0])
    if f <= 0.0:
        out[0] = mw[j, i, 1]
        out[1] = mw[j, i, 2]
        out[2] = mw[j, i, 4]
        out[3] = mw[j, i, 5]
        return True
    if f >= 1.0:
        out[0] = mw[j, i + 1, 1]
        out[1] = mw[j, i + 1, 2]
        out[2] = mw[j, i + 1, 4]
        out[3] = mw[j, i + 1, 5]
        return True
    out[0] = mw[j, i, 1] + f * (mw[j, i + 1, 1] - mw[j, i, 1])
    out[1] = mw[j, i, 2] + f * (mw[j, i + 1, 2] - mw[j, i, 2])
    theta = mw[j, i, 3] + f * (mw[j, i + 1, 3] - mw[j, i, 3])
    out[2] = math.cos(theta)
    out[3] = math.sin(theta)
    return True


@njit(cache=True, nogil=True)
def mover_bound(  # type: ignore[no-untyped-def]  # pragma: no cover
    mi,
    mf,
    mc,
    mw,
    j: int,
    a: float,
    b: float,
    work: NDArrayFloat,
    out: NDArrayFloat,
    mats: NDArrayFloat,
    k: int = -1,
) -> bool:
    """Bound of mover ``j`` over ``[a, b]`` into ``out`` (see the module docstring).

    ``work`` is scratch of shape ``(8, >= 2 D + 2)``. With ``k >= 0``, ``[a, b]`` is slab k of ``mats``
    (:func:`bernstein_matrices`, same horizon and ``t0 = 0``) and its matrices replace the conversions.
    Returns False when the heading is undefined somewhere in the interval (the Bernstein hull of (s, c)
    contains the origin).
    """
    if mi[j, 0] == 0:
        size = mc.shape[1] // 10
        Tj = mf[j, 0]
        ta = (a - mf[j, 1]) / Tj
        tb = (b - mf[j, 1]) / Tj
        d = mi[j, 1]
        _bernstein(mc, j, 0, d, ta, tb, work, 0, mats, k)
        _bernstein(mc, j, size, d, ta, tb, work, 1, mats, k)
        _bernstein(mc, j, 2 * size, d, ta, tb, work, 2, mats, k)
        _bernstein(mc, j, 3 * size, d, ta, tb, work, 3, mats, k)
        sx = 0.0
        cx = 0.0
        for i in range(d + 1):
            sx += work[2, i]
            cx += work[3, i]
        norm = math.hypot(sx, cx)  # sqrt(sx^2 + cx^2) underflows for |(s, c)| below 1e-154
        defined = norm > 0.0 and norm < math.inf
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
                zero = False
                for i in range(d + 1):
                    if work[2, i] == 0.0 and work[3, i] == 0.0:
                        zero = True
                    ang = math.atan2(cr * work[2, i] - sr * work[3, i], cr * work[3, i] + sr * work[2, i])
                    lo = min(lo, ang)
                    hi = max(hi, ang)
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
        vxmin = 0.0
        vxmax = 0.0
        vymin = 0.0
        vymax = 0.0
        if d >= 1:
            _bernstein(mc, j, 4 * size, d - 1, ta, tb, work, 4, mats, k)
            _bernstein(mc, j, 5 * size, d - 1, ta, tb, work, 5, mats, k)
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
        wd = mi[j, 2]
        if wd >= 0 and d >= 1:
            _bernstein(mc, j, 6 * size, wd, ta, tb, work, 4, mats, k)
            _bernstein(mc, j, 8 * size, wd + 1, ta, tb, work, 5, mats, k)
            nmax, qmin, qmax = _rate_points(work, wd)
            if qmin > 0.0 and qmin >= RATE_RATIO * qmax:
                omega = nmax / qmin / Tj  # never qmin * Tj underflowing to 0
            else:  # the control points of s^2 + c^2 are loose (or reach 0): refine the interval
                omega = heading_rate_refined(mc, j, wd, ta, tb, work) / Tj
            if not omega >= 0.0:  # NaN (from extreme coefficients): unbounded
                omega = math.inf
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
    a = a - mf[j, 1]  # waypoint times are on the mover's own clock
    b = b - mf[j, 1]
    count = mi[j, 3]
    if count == 1:
        out[0] = mw[j, 0, 1]
        out[1] = mw[j, 0, 2]
        out[2] = 0.0
        out[3] = 0.0
        out[4] = mw[j, 0, 4]
        out[5] = mw[j, 0, 5]
        for k in range(6, 13):
            out[k] = 0.0
        return True
    i0 = waypoint_segment(mw, j, count, a)
    i1 = waypoint_segment(mw, j, count, b)
    fa = min(1.0, max(0.0, (a - mw[j, i0, 0]) / (mw[j, i0 + 1, 0] - mw[j, i0, 0])))
    fb = min(1.0, max(0.0, (b - mw[j, i1, 0]) / (mw[j, i1 + 1, 0] - mw[j, i1, 0])))
    tha = mw[j, i0, 3] + fa * (mw[j, i0 + 1, 3] - mw[j, i0, 3])
    thb = mw[j, i1, 3] + fb * (mw[j, i1 + 1, 3] - mw[j, i1, 3])
    lo = min(tha, thb)
    hi = max(tha, thb)
    for i in range(i0 + 1, i1 + 1):
        lo = min(lo, mw[j, i, 3])
        hi = max(hi, mw[j, i, 3])
    mid = 0.5 * (lo + hi)
    cr = math.cos(mid)
    sr = math.sin(mid)
    half = 0.5 * (hi - lo)
    s2 = math.sin(0.5 * min(half, math.pi))
    xa = mw[j, i0, 1] + fa * (mw[j, i0 + 1, 1] - mw[j, i0, 1])
    ya = mw[j, i0, 2] + fa * (mw[j, i0 + 1, 2] - mw[j, i0, 2])
    xb = mw[j, i1, 1] + fb * (mw[j, i1 + 1, 1] - mw[j, i1, 1])
    yb = mw[j, i1, 2] + fb * (mw[j, i1 + 1, 2] - mw[j, i1, 2])
    umin = min(xa * cr + ya * sr, xb * cr + yb * sr)
    umax = max(xa * cr + ya * sr, xb * cr + yb * sr)
    vmin = min(-xa * sr + ya * cr, -xb * sr + yb * cr)
    vmax = max(-xa * sr + ya * cr, -xb * sr + yb * cr)
    for i in range(i0 + 1, i1 + 1):
        pu = mw[j, i, 1] * cr + mw[j, i, 2] * sr
        pv = -mw[j, i, 1] * sr + mw[j, i, 2] * cr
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
        dt = mw[j, i + 1, 0] - mw[j, i, 0]
        vx = (mw[j, i + 1, 1] - mw[j, i, 1]) / dt
        vy = (mw[j, i + 1, 2] - mw[j, i, 2]) / dt
        vxmin = min(vxmin, vx)
        vxmax = max(vxmax, vx)
        vymin = min(vymin, vy)
        vymax = max(vymax, vy)
        omega = max(omega, abs(mw[j, i + 1, 3] - mw[j, i, 3]) / dt)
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
def path_box(  # type: ignore[no-untyped-def]  # pragma: no cover
    mi,
    mf,
    mc,
    mw,
    j: int,
    a: float,
    b: float,
    work: NDArrayFloat,
    out: NDArrayFloat,
    mats: NDArrayFloat,
    k: int,
) -> None:
    """World AABB ``(xmin, xmax, ymin, ymax)`` of mover j's reference point over ``[a, b]``: the box of the
    Bernstein control points of (x, y) (waypoints: of the polyline's points). Cheaper than a bound.
    ``mats``/``k`` as in :func:`mover_bound`."""
    if mi[j, 0] == 0:
        size = mc.shape[1] // 10
        ta = (a - mf[j, 1]) / mf[j, 0]
        tb = (b - mf[j, 1]) / mf[j, 0]
        d = mi[j, 1]
        _bernstein(mc, j, 0, d, ta, tb, work, 0, mats, k)
        _bernstein(mc, j, size, d, ta, tb, work, 1, mats, k)
        out[0] = math.inf
        out[1] = -math.inf
        out[2] = math.inf
        out[3] = -math.inf
        for i in range(d + 1):
            out[0] = min(out[0], work[0, i])
            out[1] = max(out[1], work[0, i])
            out[2] = min(out[2], work[1, i])
            out[3] = max(out[3], work[1, i])
        return
    count = mi[j, 3]
    if count == 1:
        out[0] = out[1] = mw[j, 0, 1]
        out[2] = out[3] = mw[j, 0, 2]
        return
    a = a - mf[j, 1]
    b = b - mf[j, 1]
    i0 = waypoint_segment(mw, j, count, a)
    i1 = waypoint_segment(mw, j, count, b)
    fa = min(1.0, max(0.0, (a - mw[j, i0, 0]) / (mw[j, i0 + 1, 0] - mw[j, i0, 0])))
    fb = min(1.0, max(0.0, (b - mw[j, i1, 0]) / (mw[j, i1 + 1, 0] - mw[j, i1, 0])))
    xa = mw[j, i0, 1] + fa * (mw[j, i0 + 1, 1] - mw[j, i0, 1])
    ya = mw[j, i0, 2] + fa * (mw[j, i0 + 1, 2] - mw[j, i0, 2])
    xb = mw[j, i1, 1] + fb * (mw[j, i1 + 1, 1] - mw[j, i1, 1])
    yb = mw[j, i1, 2] + fb * (mw[j, i1 + 1, 2] - mw[j, i1, 2])
    out[0] = min(xa, xb)
    out[1] = max(xa, xb)
    out[2] = min(ya, yb)
    out[3] = max(ya, yb)
    for i in range(i0 + 1, i1 + 1):
        out[0] = min(out[0], mw[j, i, 1])
        out[1] = max(out[1], mw[j, i, 1])
        out[2] = min(out[2], mw[j, i, 2])
        out[3] = max(out[3], mw[j, i, 2])


@njit(cache=True, nogil=True)
def project_bound(
    bound: NDArrayFloat,
    core: NDArrayFloat,
    n: int,
    radius: float,
    rho: float,
    rect: NDArrayFloat,
    ex: float,
    ey: float,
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
    ba: NDArrayFloat,
    core_a: NDArrayFloat,
    na: int,
    ra: float,
    rho_a: float,
    rect_a: NDArrayFloat,
    bb: NDArrayFloat,
    core_b: NDArrayFloat,
    nb: int,
    rb: float,
    rho_b: float,
    rect_b: NDArrayFloat,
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
    bound: NDArrayFloat,
    core: NDArrayFloat,
    n: int,
    radius: float,
    rho: float,
    rect: NDArrayFloat,
    out: NDArrayFloat,
) -> None:  # pragma: no cover - compiled
    """World AABB ``(xmin, xmax, ymin, ymax)`` of a swept region."""
    out[0], out[1] = project_bound(bound, core, n, radius, rho, rect, 1.0, 0.0)
    out[2], out[3] = project_bound(bound, core, n, radius, rho, rect, 0.0, 1.0)


@njit(cache=True, nogil=True, inline="always")
def spin_speed(omega: float, rho: float) -> float:
    """Speed bound (m/s) rotation adds to a shape point within ``rho`` m of the reference point, turning at
    most ``omega`` rad/s: 0 when ``rho`` is 0 whatever ``omega`` (a disc turns into itself; never
    ``0 * inf``), inf when ``omega`` is unbounded and ``rho > 0``."""
    if rho == 0.0 or omega == 0.0:
        return 0.0
    if not omega < math.inf:  # inf, or NaN from extreme inputs: unbounded
        return math.inf
    return omega * rho


@njit(cache=True, nogil=True, inline="always")
def safe_step(distance: float, speed: float) -> float:
    """Time (s) a clearance lower bound ``distance > 0`` lasts at closing speed at most ``speed``: inf at
    speed 0 (nothing moves closer), 0 when the speed is unbounded or not a number (no progress is
    certified: the caller must stall and refine, never skip)."""
    if speed == 0.0:
        return math.inf
    if speed > 0.0 and speed < math.inf:
        return distance / speed
    return 0.0


@njit(cache=True, nogil=True)
def relative_speed_bound(ba: NDArrayFloat, bb: NDArrayFloat) -> float:  # pragma: no cover - compiled
    """Upper bound of ``|v_a - v_b|`` from the two velocity boxes."""
    dx = max(abs(ba[9] - bb[8]), abs(ba[8] - bb[9]))
    dy = max(abs(ba[11] - bb[10]), abs(ba[10] - bb[11]))
    return math.hypot(dx, dy)


def pack_movers(
    kind: NDArrayInt,
    coef: NDArrayFloat,
    horizon: NDArrayFloat,
    t0: NDArrayFloat,
    wp_times: NDArrayFloat,
    wp_poses: NDArrayFloat,
    wp_count: NDArrayInt,
) -> tuple[NDArrayInt, NDArrayFloat, NDArrayFloat, NDArrayFloat]:
    """The ``(mi, mf, mc, mw)`` mover table of N rows (see the module docstring).

    Args:
        kind: ``(N,)`` 0 polynomial, 1 waypoints.
        coef: ``(N, 4, D)`` power coefficients over tau of [x, y, s, c] (polynomial rows).
        horizon, t0: ``(N,)`` seconds: ``tau = (t - t0) / horizon``.
        wp_times: ``(N, K)`` prediction-clock seconds; wp_poses: ``(N, K, 3)`` [x, y, yaw unwrapped];
            wp_count: ``(N,)`` valid waypoints per row (waypoint rows).
    """
    c = np.ascontiguousarray(coef, dtype=np.float64)
    n_rows, _, size = c.shape
    deg = effective_degree(c)
    wnum, wden, wdeg = heading_rate_polynomials(c, deg)
    mc = np.zeros((n_rows, 10 * size))
    mc[:, : 4 * size] = c.reshape(n_rows, 4 * size)
    if size > 1:
        vel = np.zeros((n_rows, 2, size))
        vel[:, :, : size - 1] = c[:, :2, 1:] * np.arange(1, size)
        mc[:, 4 * size : 6 * size] = vel.reshape(n_rows, 2 * size)
    mc[:, 6 * size : 8 * size] = wnum
    mc[:, 8 * size : 10 * size] = wden
    mi = np.zeros((n_rows, 4), dtype=np.int64)
    mi[:, 0] = kind
    mi[:, 1] = deg
    mi[:, 2] = wdeg
    mi[:, 3] = wp_count
    mf = np.zeros((n_rows, 2))
    mf[:, 0] = horizon
    mf[:, 1] = t0
    n_points = max(wp_times.shape[-1], 1)
    if not wp_times.shape[-1]:
        mw = np.zeros((n_rows, n_points, 6))
        mw[:, :, 4] = 1.0
    else:  # every entry is written
        mw = np.empty((n_rows, n_points, 6))
        fill_waypoint_rows(
            np.ascontiguousarray(wp_times, dtype=np.float64),
            np.ascontiguousarray(wp_poses, dtype=np.float64),
            mw,
        )
    return mi, mf, mc, mw


def effective_degree(coef: NDArrayFloat) -> NDArrayInt:
    """``(N,)`` highest power with a non-zero coefficient in any component (padding trimmed)."""
    nonzero = np.abs(coef).max(axis=1) > 0  # (N, D)
    size = coef.shape[-1]
    last = size - 1 - np.argmax(nonzero[:, ::-1], axis=1)
    return np.where(nonzero.any(axis=1), last, 0).astype(np.int64)


@njit(cache=True, nogil=True)
def _heading_rate_rows(coef: NDArrayFloat, num: NDArrayFloat, den: NDArrayFloat) -> None:  # pragma: no cover
    """Fill ``num`` / ``den`` ``(N, 2 D)`` (zeroed) from ``coef (N, 4, D)``: products accumulated in the
    order of :func:`polycheck.testing.tables.heading_rate_reference` (same bits)."""
    n_rows, size = coef.shape[0], coef.shape[2]
    width = 2 * size - 1
    p1 = np.zeros(width)
    p2 = np.zeros(width)
    for r in range(n_rows):
        if size > 1:
            p1[:] = 0.0
            p2[:] = 0.0
            for i in range(size):
                for j in range(size - 1):
                    p1[i + j] += coef[r, 3, i] * (coef[r, 2, j + 1] * (j + 1))  # c s'
                    p2[i + j] += coef[r, 2, i] * (coef[r, 3, j + 1] * (j + 1))  # s c'
            for k in range(2 * size - 2):
                num[r, k] = p1[k] - p2[k]
        p1[:] = 0.0
        p2[:] = 0.0
        for i in range(size):
            for j in range(size):
                p1[i + j] += coef[r, 2, i] * coef[r, 2, j]
                p2[i + j] += coef[r, 3, i] * coef[r, 3, j]
        for k in range(width):
            den[r, k] = p1[k] + p2[k]


def heading_rate_polynomials(
    coef: NDArrayFloat, deg: NDArrayInt
) -> tuple[NDArrayFloat, NDArrayFloat, NDArrayInt]:
    """Numerator ``c s' - s c'`` and denominator ``s^2 + c^2`` (d/dtau) as ``(N, 2 D)`` power coefficients.

    Rows are padded with zero high-order coefficients, so the products are exact for every row; the
    degrees (``wdeg = 2 deg - 1``, -1 for constant headings) let the kernel skip the padding.
    """
    n_rows, _, size = coef.shape
    num = np.zeros((n_rows, 2 * size))
    den = np.zeros((n_rows, 2 * size))
    _heading_rate_rows(np.ascontiguousarray(coef, dtype=np.float64), num, den)
    wdeg = np.where(deg > 0, 2 * deg - 1, -1).astype(np.int64)
    return num, den, wdeg
