"""Exact probability that a bivariate Laplace position falls in a convex (rounded) polygon.

Conventions
-----------
``X ~ Laplace(0, bx)`` and ``Y ~ Laplace(0, by)`` are independent, with density
``f(x, y) = exp(-|x| / bx - |y| / by) / (4 bx by)``. A region is given in the distribution's own frame
(coordinates relative to the mean, along its axes, in metres like ``bx`` and ``by``) as vertex arrays
``px, py`` with an explicit count ``n`` (arrays may be longer than ``n``), counter-clockwise. ``radius``
grows the polygon by a disc: the region is ``K ⊕ disc(radius)``, which is what a body with a rounding
radius sweeps. Arguments must be finite, with ``bx, by > 0`` and ``radius >= 0``.

Derivation
----------
Everything is computed in the scaled coordinates ``u = x / bx``, ``v = y / by`` (the map is diagonal, so
convexity and orientation survive), where the density is ``exp(-|u| - |v|) / 4`` and the exponent
``l(u, v) = -|u| - |v| <= 0``; nothing can overflow.

*Polygons* (exact). Sutherland–Hodgman clipping against ``u >= 0``, ``u <= 0`` and then ``v >= 0``,
``v <= 0`` cuts the polygon into at most four convex pieces, one per quadrant. On a piece ``l`` is affine,
so a fan triangulation and the Hermite–Genocchi formula give the exact integral of each triangle ``T``
with vertex exponents ``l1, l2, l3``::

    ∫_T exp(l) dA = 2 |T| · exp[l1, l2, l3]

where ``exp[.]`` is the second divided difference of ``exp``. It is positive, so the pieces add up without
cancellation. It is evaluated after factoring out ``exp(max l)``: with the shifted, sorted points
``0 >= h >= k`` it is ``(e^h φ1(k - h) - φ1(h)) / k`` (``φ1(z) = expm1(z) / z``) when ``k <= -1``, and the
power series ``Σ_j h_j(0, h, k) / (j + 2)!`` (complete homogeneous polynomials) otherwise, which covers
equal exponents (edges along a level line of ``l``, such as axis-aligned edges) without division by a
difference. Relative accuracy is a few ulps per triangle.

*Rounded polygons*. For convex ``K``, ``K ⊕ disc(r)`` is the disjoint union of ``K``, one rectangle per
edge (the edge pushed out by ``r`` along its outer normal) and one circular sector per vertex (between the
normals of its two edges). ``K`` and the rectangles are polygons (above). For a sector ``S`` Green's
theorem with an antiderivative in ``u`` of the scaled density, ``G(u, v) = ∫_c^u e^(-|s| - |v|) / 4 ds``,
turns the area integral into ``∮_∂S G dv``. ``G`` is continuous and piecewise ``a e^(-|v|) + b e^(-|u| -
|v|)``; the lower limit ``c`` is ``+∞``, ``-∞`` or ``0`` when the disc lies in ``u >= 0``, in ``u <= 0``
or across the axis, which keeps ``|G|`` of the order of the density on ``S`` (the boundary terms do not
cancel from far above the result). On the two radii the integral is closed-form (split where they cross
an axis, then divided differences); on the arc it is Gauss–Legendre over the angle, split where the arc
crosses an axis (so the integrand is an entire function of the angle on each piece) and into pieces short
enough for the exponent's variation (4 to 16 nodes, relative error ~1e-15 per piece). The usual polar form
(closed-form radial integral, quadrature over the angle) is avoided on purpose: for a vertex at distance
``d << r`` from an axis its angular integrand has a pole ``d / r`` away from the integration interval, and
Gauss–Legendre converges slowly. The disc (``n = 1``) and the stadium (``n = 2``) are the same
construction with no polygon area.

*Tail bound*. The region lies in its bounding box ``[x0, x1] × [y0, y1]`` (vertices ± radius), whose
probability factorises: ``P <= P[x0 <= X <= x1] P[y0 <= Y <= y1]``. It is never above the half-plane bounds
``½ exp(-g / bx)`` for a region in ``x >= g > 0`` (and the three other sides), nor above 1.

Accuracy (against a 30-digit mpmath reference, and in ``tests/test_laplace.py``): polygons within a few
1e-16 absolute (and ~1e-15 relative, also far in the tails); rounded polygons within a few 1e-16 for
``r / min(bx, by)`` of order 1, the rounding error growing like ``1e-16 r / min(bx, by)`` (1e-13 at 1e3),
which is the conditioning of the problem in the input coordinates. A slightly non-convex input (from
rounding) errs by about the probability of the overlap of its rectangles.

Cost (warm, one thread, 8 vertices straddling the mean): polygon ~0.6 µs, rounded ~5 µs, tail bound ~50 ns.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from polycheck._typing import NDArrayFloat, NDArrayInt

_TWO_PI = 2.0 * math.pi
_SERIES_TERMS = 18  # exp[0, h, k] series for k > -1: truncation < 1e-17 relative
_INV_FACTORIAL = np.array([1.0 / math.factorial(j + 2) for j in range(_SERIES_TERMS + 1)])
# Gauss–Legendre rules of 4, 6, 8, 12, 16 nodes (positive nodes only; offsets in _GL_START) and their
# reach: the largest (half-width x rate) of an arc piece each integrates to ~1e-15 relative (measured on
# 12,000 random arcs against pieces of reach 1 with 16 nodes).
_GL_ORDERS = (4, 6, 8, 12, 16)
_GL_REACH = np.array([0.1, 0.35, 0.8, 2.0, 4.0])


def _gauss_legendre_rules(orders: tuple[int, ...]) -> tuple[NDArrayFloat, NDArrayFloat, NDArrayInt]:
    """Positive nodes and weights of the (even-order) Gauss–Legendre rules, concatenated, and offsets."""
    nodes = []
    weights = []
    start = [0]
    for order in orders:
        x, w = np.polynomial.legendre.leggauss(order)
        nodes.append(x[order // 2 :])
        weights.append(w[order // 2 :])
        start.append(start[-1] + order // 2)
    return np.concatenate(nodes), np.concatenate(weights), np.array(start, dtype=np.int64)


_GL_X, _GL_W, _GL_START = _gauss_legendre_rules(_GL_ORDERS)
_BOUND_SLACK = 1e-9  # relative inflation of the tail bound, far above the rounding of either side
_UNDERFLOW = 746.0  # exp(-746) is 0 in double precision
#: Above this ``r |(1/bx, 1/by)|`` (scales tiny next to a rounding radius) a sector's quadrature would need
#: about that many pieces; its mass is then bounded from below by its inscribed polygon (closed form).
_SECTOR_RATE_CAP = 4096.0
_SECTOR_CHORDS = 32  # chords per half turn of that inscribed polygon
_MERGE_TOL = 1e-13  # vertices closer than this (relative to the coordinates' size) are merged


# -- divided differences of exp --------------------------------------------------------------------------
@njit(cache=True, nogil=True)
def _phi1(z: float) -> float:  # pragma: no cover - compiled
    """``(e^z - 1) / z``, 1 at 0, accurate for all finite z."""
    if z == 0.0:
        return 1.0
    return math.expm1(z) / z


@njit(cache=True, nogil=True)
def _exp_dd2(a: float, b: float) -> float:  # pragma: no cover - compiled
    """First divided difference ``exp[a, b] = (e^b - e^a) / (b - a)`` (``e^a`` if equal), no cancellation."""
    if a >= b:
        return math.exp(a) * _phi1(b - a)
    return math.exp(b) * _phi1(a - b)


@njit(cache=True, nogil=True)
def _exp_dd3(a: float, b: float, c: float) -> float:  # pragma: no cover - compiled
    """Second divided difference ``exp[a, b, c]`` (symmetric, positive), to a few ulps relative.

    Shifted by the largest point and sorted to ``0 >= h >= k``: the difference quotient of
    ``φ1`` for ``k <= -1`` (where it cannot cancel by more than a factor ~4), the power series
    ``Σ_j h_j(h, k) / (j + 2)!`` otherwise (``h_j(h, k) = Σ_i h^i k^(j-i)``, |terms| <= (j+1) / (j+2)!).
    """
    if a < b:
        a, b = b, a
    if b < c:
        b, c = c, b
    if a < b:
        a, b = b, a
    h = b - a
    k = c - a
    if k > -1.0:
        power = 1.0
        homogeneous = 1.0
        total = 0.5  # h_0 / 2!
        for j in range(1, _SERIES_TERMS + 1):
            power *= h
            homogeneous = k * homogeneous + power
            total += homogeneous * _INV_FACTORIAL[j]
    else:
        total = (math.exp(h) * _phi1(k - h) - _phi1(h)) / k
    return math.exp(a) * total


# -- polygons: quadrant clipping and exact triangles -----------------------------------------------------
# Polygons live in rows of one 2-D scratch array ``w``: u in row ``k``, v in row ``k + 1`` (no array views,
# whose reference counting costs more than the arithmetic here).
@njit(cache=True, nogil=True)
def _clip_axis(
    w: NDArrayFloat, src: int, m: int, axis: int, side: float, dst: int
) -> int:  # pragma: no cover - compiled
    """Sutherland–Hodgman: the part of polygon ``w[src:src + 2, :m]`` where ``side * coordinate >= 0``.

    ``axis`` 0 clips against ``u = 0``, 1 against ``v = 0``; crossing points lie exactly on the line. The
    output (rows ``dst, dst + 1``, count returned) has at most ``m + 1`` vertices for a convex input and at
    most ``2 m`` for any input, which bounds the scratch sizes.
    """
    count = 0
    for i in range(m):
        j = i + 1 if i + 1 < m else 0
        ui = w[src, i]
        vi = w[src + 1, i]
        ci = side * (ui if axis == 0 else vi)
        cj = side * (w[src, j] if axis == 0 else w[src + 1, j])
        if ci >= 0.0:
            w[dst, count] = ui
            w[dst + 1, count] = vi
            count += 1
        if (ci > 0.0 and cj < 0.0) or (ci < 0.0 and cj > 0.0):
            t = ci / (ci - cj)
            if axis == 0:
                w[dst, count] = 0.0
                w[dst + 1, count] = vi + t * (w[src + 1, j] - vi)
            else:
                w[dst, count] = ui + t * (w[src, j] - ui)
                w[dst + 1, count] = 0.0
            count += 1
    return count


@njit(cache=True, nogil=True)
def _piece_mass(w: NDArrayFloat, row: int, m: int) -> float:  # pragma: no cover - compiled
    """Signed ``∫ exp(-|u| - |v|) / 4`` over a polygon ``w[row:row + 2, :m]`` inside one closed quadrant.

    Fan triangulation from vertex 0, each triangle exactly ``2 |T| exp[l1, l2, l3] / 4``.
    """
    u0 = w[row, 0]
    v0 = w[row + 1, 0]
    l0 = -abs(u0) - abs(v0)
    u_prev = w[row, 1]
    v_prev = w[row + 1, 1]
    l_prev = -abs(u_prev) - abs(v_prev)
    total = 0.0
    for i in range(2, m):
        u_next = w[row, i]
        v_next = w[row + 1, i]
        l_next = -abs(u_next) - abs(v_next)
        area2 = (u_prev - u0) * (v_next - v0) - (u_next - u0) * (v_prev - v0)
        if area2 != 0.0:
            total += area2 * _exp_dd3(l0, l_prev, l_next)
        u_prev = u_next
        v_prev = v_next
        l_prev = l_next
    return 0.25 * total


@njit(cache=True, nogil=True)
def _polygon_mass(w: NDArrayFloat, row: int, m: int) -> float:  # pragma: no cover - compiled
    """Signed standard-Laplace mass (``+`` for counter-clockwise) of the polygon ``w[row:row + 2, :m]``.

    Rows 0-1 of ``w`` (``>= 4 m`` columns) take the half-plane piece and rows 2-3 the quadrant piece
    (``row >= 4``); a polygon that already lies in a half-plane or quadrant is not clipped.
    """
    if m < 3:
        return 0.0
    umin = math.inf
    umax = -math.inf
    vmin = math.inf
    vmax = -math.inf
    for i in range(m):
        umin = min(umin, w[row, i])
        umax = max(umax, w[row, i])
        vmin = min(vmin, w[row + 1, i])
        vmax = max(vmax, w[row + 1, i])
    total = 0.0
    for side_u in (1.0, -1.0):
        if (umax if side_u > 0.0 else -umin) <= 0.0:
            continue  # nothing (of positive area) on this side
        if (umin if side_u > 0.0 else -umax) >= 0.0:
            half = row
            m_half = m
        else:
            half = 0
            m_half = _clip_axis(w, row, m, 0, side_u, half)
            if m_half < 3:
                continue
        for side_v in (1.0, -1.0):
            if (vmax if side_v > 0.0 else -vmin) <= 0.0:
                continue
            if (vmin if side_v > 0.0 else -vmax) >= 0.0:
                total += _piece_mass(w, half, m_half)
            else:
                m_quad = _clip_axis(w, half, m_half, 1, side_v, 2)
                if m_quad >= 3:
                    total += _piece_mass(w, 2, m_quad)
    return total


@njit(cache=True, nogil=True)
def laplace_polygon_probability(
    px: NDArrayFloat, py: NDArrayFloat, n: int, bx: float, by: float
) -> float:  # pragma: no cover - compiled
    """Exact ``P[(X, Y) ∈ K]`` for independent ``X ~ Laplace(0, bx)``, ``Y ~ Laplace(0, by)``.

    Args:
        px: ``(>= n,)`` x of the vertices of the convex polygon K, relative to the mean, in the
            distribution's axes (metres).
        py: ``(>= n,)`` y of the vertices.
        n: vertex count (``n < 3`` has no area: 0). Counter-clockwise; clockwise gives the same value.
        bx: Laplace scale along x (metres, > 0): density ``exp(-|x| / bx - |y| / by) / (4 bx by)``.
        by: Laplace scale along y (metres, > 0).

    Returns:
        The probability in ``[0, 1]``, exact up to a few ulps per quadrant piece and triangle.
    """
    if n < 3:
        return 0.0
    work = np.empty((6, 4 * n + 8))
    for i in range(n):
        work[4, i] = px[i] / bx
        work[5, i] = py[i] / by
    return min(1.0, abs(_polygon_mass(work, 4, n)))


# -- sectors: Green's theorem with a piecewise-exponential antiderivative --------------------------------
@njit(cache=True, nogil=True)
def _segment_green(
    u0: float, v0: float, u1: float, v1: float, mode: int
) -> float:  # pragma: no cover - compiled
    """``∫ G dv`` along the segment from ``(u0, v0)`` to ``(u1, v1)``, exactly.

    ``G(u, v) = ¼ [(s - mode) e^(-|v|) - s e^(-|u| - |v|)]`` with ``s = sign(u)`` is the antiderivative in
    ``u`` of the standard density that vanishes at ``u = mode · ∞`` (``mode`` ±1) or at ``u = 0`` (0). The
    segment is split where it crosses an axis; on each part both exponents are affine and
    ``∫ e^l dt`` is the divided difference ``exp[l_start, l_end]`` times the parameter length.
    """
    if v1 == v0:
        return 0.0
    # parameters of the axis crossings (2.0 = none)
    tu = 2.0
    tv = 2.0
    if (u0 < 0.0 < u1) or (u1 < 0.0 < u0):
        tu = u0 / (u0 - u1)
    if (v0 < 0.0 < v1) or (v1 < 0.0 < v0):
        tv = v0 / (v0 - v1)
    total = 0.0
    ua = u0
    va = v0
    for step in range(3):
        if step == 0:
            t = min(tu, tv)
        elif step == 1:
            t = max(tu, tv)
        else:
            t = 1.0
        if t > 1.0:
            continue
        if step == 2:
            ub = u1
            vb = v1
        else:
            ub = 0.0 if t == tu else u0 + t * (u1 - u0)
            vb = 0.0 if t == tv else v0 + t * (v1 - v0)
        s = 1.0 if ua + ub >= 0.0 else -1.0
        part = -s * _exp_dd2(-abs(ua) - abs(va), -abs(ub) - abs(vb))
        if s != mode:
            part += (s - mode) * _exp_dd2(-abs(va), -abs(vb))
        total += 0.25 * (vb - va) * part
        ua = ub
        va = vb
    return total


@njit(cache=True, nogil=True)
def _arc_integrand(
    cx: float, cy: float, r: float, c: float, s: float, bx: float, by: float, mode: int
) -> float:  # pragma: no cover - compiled
    """``G(u, v) dv/dθ`` at the point ``(cx, cy) + r (c, s)`` (original units, ``c, s = cos θ, sin θ``)."""
    u = (cx + r * c) / bx
    v = (cy + r * s) / by
    au = abs(u)
    ev = math.exp(-abs(v))
    sign = 1.0 if u >= 0.0 else -1.0
    if mode == 0:
        g = -sign * math.expm1(-au)
    else:
        g = (sign - mode) - sign * math.exp(-au)
    return 0.25 * ev * g * (r * c / by)


@njit(cache=True, nogil=True)
def _arc_piece(
    cx: float, cy: float, r: float, mid: float, half: float, rule: int, bx: float, by: float, mode: int
) -> float:  # pragma: no cover - compiled
    """Gauss–Legendre rule ``rule`` (index into ``_GL_*``) for ``∫ G dv`` over ``θ ∈ mid ± half``.

    The nodes come in pairs ``mid ± half x``; their cosines and sines are rotations of ``(cos, sin)(mid)``
    by one ``(cos, sin)(half x)``, one trigonometric pair per two nodes.
    """
    cm = math.cos(mid)
    sm = math.sin(mid)
    acc = 0.0
    for q in range(_GL_START[rule], _GL_START[rule + 1]):
        delta = half * _GL_X[q]
        cd = math.cos(delta)
        sd = math.sin(delta)
        plus = _arc_integrand(cx, cy, r, cm * cd - sm * sd, sm * cd + cm * sd, bx, by, mode)
        minus = _arc_integrand(cx, cy, r, cm * cd + sm * sd, sm * cd - cm * sd, bx, by, mode)
        acc += _GL_W[q] * (plus + minus)
    return half * acc


@njit(cache=True, nogil=True)
def _arc_green(
    cx: float,
    cy: float,
    r: float,
    theta0: float,
    theta1: float,
    bx: float,
    by: float,
    mode: int,
    breaks: NDArrayFloat,
) -> float:  # pragma: no cover - compiled
    """``∫ G dv`` along the arc ``(cx, cy) + r (cos θ, sin θ)``, ``θ`` from ``theta0`` to ``theta1``.

    ``theta1 - theta0`` in ``[0, 2π]``. Split at the angles where the circle crosses ``x = 0`` or ``y = 0``
    (G has a kink there, and is entire in θ in between). Each smooth part of half-width h gets the
    smallest Gauss–Legendre rule whose reach covers ``h · rate`` (``rate = r |(1/bx, 1/by)| + 1`` bounds
    how fast the integrand's exponent turns), or is cut into 16-node pieces of reach <= 4; pieces on which
    the integrand underflows to 0 are skipped (far-reaching arcs when ``r >> bx, by``). ``breaks`` is
    scratch of >= 12 floats.
    """
    count = 0
    breaks[count] = theta0
    count += 1
    for family in range(4):
        if family < 2:
            if not abs(cx) < r:
                continue
            base = math.acos(-cx / r)
            phi = base if family == 0 else -base
        else:
            if not abs(cy) < r:
                continue
            base = math.asin(-cy / r)
            phi = base if family == 2 else math.pi - base
        theta = phi + _TWO_PI * math.ceil((theta0 - phi) / _TWO_PI)
        while theta < theta1:
            if theta > theta0:
                breaks[count] = theta
                count += 1
            theta += _TWO_PI
    breaks[count] = theta1
    count += 1
    # insertion sort (at most 10 entries)
    for i in range(1, count):
        key = breaks[i]
        j = i - 1
        while j >= 0 and breaks[j] > key:
            breaks[j + 1] = breaks[j]
            j -= 1
        breaks[j + 1] = key
    rate = r * math.hypot(1.0 / bx, 1.0 / by) + 1.0
    last = _GL_REACH.shape[0] - 1
    total = 0.0
    for i in range(count - 1):
        a = breaks[i]
        b = breaks[i + 1]
        if b <= a:
            continue
        reach = 0.5 * (b - a) * rate
        if reach <= _GL_REACH[last]:
            rule = 0
            while reach > _GL_REACH[rule]:
                rule += 1
            total += _arc_piece(cx, cy, r, 0.5 * (a + b), 0.5 * (b - a), rule, bx, by, mode)
            continue
        pieces = math.ceil(reach / _GL_REACH[last])
        width = (b - a) / pieces
        half = 0.5 * width
        spread = r * half
        for p in range(pieces):
            mid = a + (p + 0.5) * width
            # skip pieces whose integrand underflows: every point is within r * half of the middle one
            low_u = max(0.0, abs(cx + r * math.cos(mid)) - spread) / bx
            low_v = max(0.0, abs(cy + r * math.sin(mid)) - spread) / by
            if low_v + (low_u if mode != 0 else 0.0) > _UNDERFLOW:
                continue
            total += _arc_piece(cx, cy, r, mid, half, last, bx, by, mode)
    return total


@njit(cache=True, nogil=True)
def _inscribed_sector_mass(
    cx: float, cy: float, r: float, theta0: float, turn: float, bx: float, by: float
) -> float:  # pragma: no cover - compiled
    """A lower bound on a sector's mass: the polygons inscribed in it (the centre and chords of at most
    ``pi / _SECTOR_CHORDS`` each, one convex fan per half turn), each exact in closed form. Bounded work
    for any scale; the loss is the mass between the chords and the arc (their sagitta is ``r (1 - cos(pi /
    64))``, 0.12 % of r), which for the tiny scales that take this path is 0 unless the mean lies within
    a few scales of the arc."""
    parts = max(1, math.ceil(turn / math.pi - 1e-12))
    span = turn / parts
    k = _SECTOR_CHORDS
    w = np.empty((6, 4 * (k + 2) + 8))
    total = 0.0
    for part in range(parts):
        start = theta0 + part * span
        w[4, 0] = cx / bx
        w[5, 0] = cy / by
        for i in range(k + 1):
            angle = start + span * i / k
            w[4, i + 1] = (cx + r * math.cos(angle)) / bx
            w[5, i + 1] = (cy + r * math.sin(angle)) / by
        total += abs(_polygon_mass(w, 4, k + 2))
    return total


@njit(cache=True, nogil=True)
def _sector_mass(
    cx: float,
    cy: float,
    r: float,
    n0x: float,
    n0y: float,
    n1x: float,
    n1y: float,
    turn: float,
    bx: float,
    by: float,
    breaks: NDArrayFloat,
) -> float:  # pragma: no cover - compiled
    """Probability of a circular sector (a full disc when ``turn`` is 2π).

    Centre ``(cx, cy)`` (original units), radius r, from the unit direction ``(n0x, n0y)``
    counter-clockwise through ``turn`` radians to ``(n1x, n1y)``. ``∮ G dv`` over its boundary: the radius
    out along ``n0``, the arc, the radius back along ``n1`` (whose ends are the neighbouring rectangles'
    corners). ``breaks`` is scratch for :func:`_arc_green`.
    """
    if turn <= 0.0:
        return 0.0
    if r * math.hypot(1.0 / bx, 1.0 / by) > _SECTOR_RATE_CAP:
        return _inscribed_sector_mass(cx, cy, r, math.atan2(n0y, n0x), turn, bx, by)
    if (cx - r) / bx >= 0.0:
        mode = 1
    elif (cx + r) / bx <= 0.0:
        mode = -1
    else:
        mode = 0
    theta0 = math.atan2(n0y, n0x)
    theta1 = theta0 + turn
    total = _arc_green(cx, cy, r, theta0, theta1, bx, by, mode, breaks)
    if turn < _TWO_PI:
        uc = cx / bx
        vc = cy / by
        total += _segment_green(uc, vc, (cx + r * n0x) / bx, (cy + r * n0y) / by, mode)
        total += _segment_green((cx + r * n1x) / bx, (cy + r * n1y) / by, uc, vc, mode)
    return total


@njit(cache=True, nogil=True)
def laplace_rounded_polygon_probability(
    px: NDArrayFloat, py: NDArrayFloat, n: int, radius: float, bx: float, by: float
) -> float:  # pragma: no cover - compiled
    """``P[(X, Y) ∈ K ⊕ disc(radius)]``: exact on K and the edge rectangles, quadrature on the sectors.

    Args:
        px: ``(>= n,)`` x of the vertices of the convex core K, relative to the mean, in the distribution's
            axes (metres); counter-clockwise (clockwise is detected and reversed).
        py: ``(>= n,)`` y of the vertices.
        n: vertex count >= 1: 1 is a disc, 2 a stadium (a segment grown by the radius).
        radius: rounding radius (metres, >= 0); 0 gives :func:`laplace_polygon_probability`.
        bx: Laplace scale along x (metres, > 0).
        by: Laplace scale along y (metres, > 0).

    Returns:
        The probability in ``[0, 1]``: a few 1e-16 absolute for ``radius / min(bx, by)`` of order 1,
        ~1e-16 ``radius / min(bx, by)`` beyond (see the module docstring). Vertices closer together than
        1e-13 of the coordinates' magnitude are merged (all of them: a disc).
    """
    if not radius > 0.0:
        return laplace_polygon_probability(px, py, n, bx, by)
    width = 4 * max(n, 4) + 8
    work = np.empty((10, width))
    breaks = np.empty(16)
    total = 0.0
    if n >= 3:
        for i in range(n):
            work[4, i] = px[i] / bx
            work[5, i] = py[i] / by
        total = abs(_polygon_mass(work, 4, n))
    # distinct vertices (rows 6, 7), merging neighbours closer than the tolerance
    size = radius
    for i in range(n):
        size = max(size, abs(px[i]), abs(py[i]))
    tol = _MERGE_TOL * size
    m = 0
    for i in range(n):
        if m > 0 and math.hypot(px[i] - work[6, m - 1], py[i] - work[7, m - 1]) <= tol:
            continue
        work[6, m] = px[i]
        work[7, m] = py[i]
        m += 1
    while m > 1 and math.hypot(work[6, m - 1] - work[6, 0], work[7, m - 1] - work[7, 0]) <= tol:
        m -= 1
    if m == 1:
        disc = _sector_mass(work[6, 0], work[7, 0], radius, 1.0, 0.0, 1.0, 0.0, _TWO_PI, bx, by, breaks)
        return min(1.0, max(0.0, disc))
    if m >= 3:
        area2 = 0.0
        for i in range(m):
            j = i + 1 if i + 1 < m else 0
            area2 += work[6, i] * work[7, j] - work[6, j] * work[7, i]
        if area2 < 0.0:  # clockwise: reverse
            for i in range(m // 2):
                j = m - 1 - i
                work[6, i], work[6, j] = work[6, j], work[6, i]
                work[7, i], work[7, j] = work[7, j], work[7, i]
    # outward unit normals of the edges i -> i + 1 (rows 8, 9); for m = 2 the two sides of the segment
    for i in range(m):
        j = i + 1 if i + 1 < m else 0
        ex = work[6, j] - work[6, i]
        ey = work[7, j] - work[7, i]
        length = math.hypot(ex, ey)
        work[8, i] = ey / length
        work[9, i] = -ex / length
    for i in range(m):
        j = i + 1 if i + 1 < m else 0
        nx = work[8, i]
        ny = work[9, i]
        # edge rectangle [P_i, P_i + r n, P_j + r n, P_j] (counter-clockwise), rows 4, 5
        work[4, 0] = work[6, i] / bx
        work[5, 0] = work[7, i] / by
        work[4, 1] = (work[6, i] + radius * nx) / bx
        work[5, 1] = (work[7, i] + radius * ny) / by
        work[4, 2] = (work[6, j] + radius * nx) / bx
        work[5, 2] = (work[7, j] + radius * ny) / by
        work[4, 3] = work[6, j] / bx
        work[5, 3] = work[7, j] / by
        total += abs(_polygon_mass(work, 4, 4))
        # sector at P_j from this edge's normal to the next edge's
        mx = work[8, j]
        my = work[9, j]
        if m == 2:
            turn = math.pi
        else:
            turn = math.atan2(nx * my - ny * mx, nx * mx + ny * my)
            if turn < 0.0:  # rounding at a (nearly) straight or folded-back vertex
                turn = 0.0 if turn > -0.5 * math.pi else turn + _TWO_PI
        total += _sector_mass(work[6, j], work[7, j], radius, nx, ny, mx, my, turn, bx, by, breaks)
    return min(1.0, max(0.0, total))


# -- cheap upper bound ------------------------------------------------------------------------------------
@njit(cache=True, nogil=True)
def _interval_mass(a: float, b: float) -> float:  # pragma: no cover - compiled
    """``P[a <= Z <= b]`` for a standard Laplace Z (scale 1), ``a <= b``, without cancellation."""
    if a >= 0.0:
        return -0.5 * math.exp(-a) * math.expm1(a - b)
    if b <= 0.0:
        return -0.5 * math.exp(b) * math.expm1(a - b)
    return -0.5 * (math.expm1(a) + math.expm1(-b))


@njit(cache=True, nogil=True)
def laplace_tail_bound(
    px: NDArrayFloat, py: NDArrayFloat, n: int, radius: float, bx: float, by: float
) -> float:  # pragma: no cover - compiled
    """Cheap provable upper bound of :func:`laplace_rounded_polygon_probability` (same arguments).

    The region lies in its bounding box ``[min px - r, max px + r] × [min py - r, max py + r]``, and by
    independence the box's probability is ``P[x0 <= X <= x1] · P[y0 <= Y <= y1]``. That is at most
    ``½ exp(-g / bx)`` when the region lies in ``x >= g > 0`` (likewise ``x <= -g``, ``y >= g``,
    ``y <= -g``) and at most 1. The result is inflated by 1e-9 relative so that rounding can never put it
    below the computed exact value; O(n) and four exponentials. Use it to skip instants whose mass is
    provably below a threshold (1e-6) before computing the exact value.
    """
    if n < 1:
        return 0.0
    x0 = math.inf
    x1 = -math.inf
    y0 = math.inf
    y1 = -math.inf
    for i in range(n):
        x0 = min(x0, px[i])
        x1 = max(x1, px[i])
        y0 = min(y0, py[i])
        y1 = max(y1, py[i])
    r = max(radius, 0.0)
    return laplace_box_bound(x0 - r, x1 + r, y0 - r, y1 + r, bx, by)


@njit(cache=True, nogil=True, inline="always")
def laplace_box_bound(
    x0: float, x1: float, y0: float, y1: float, bx: float, by: float
) -> float:  # pragma: no cover
    """:func:`laplace_tail_bound` of the box ``[x0, x1] × [y0, y1]`` (metres, relative to the mean, in the
    distribution's axes): its probability, inflated by 1e-9 relative."""
    mass = _interval_mass(x0 / bx, x1 / bx) * _interval_mass(y0 / by, y1 / by)
    return min(1.0, mass * (1.0 + _BOUND_SLACK))
