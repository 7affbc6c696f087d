"""Laplace collision probabilities: closed forms, Monte Carlo, scipy, adversarial shapes, properties."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import integrate

from polycheck.kernels.laplace import (
    laplace_polygon_probability,
    laplace_rounded_polygon_probability,
    laplace_tail_bound,
)
from polycheck.testing.bounds import bounded

MC_SAMPLES = 200_000


# -- helpers ---------------------------------------------------------------------------------------------
def arr(values) -> np.ndarray:
    return np.ascontiguousarray(values, dtype=np.float64)


def polygon(px, py, bx: float, by: float) -> float:
    px, py = arr(px), arr(py)
    return laplace_polygon_probability(px, py, len(px), bx, by)


def rounded(px, py, radius: float, bx: float, by: float) -> float:
    px, py = arr(px), arr(py)
    return laplace_rounded_polygon_probability(px, py, len(px), radius, bx, by)


def bound(px, py, radius: float, bx: float, by: float) -> float:
    px, py = arr(px), arr(py)
    return laplace_tail_bound(px, py, len(px), radius, bx, by)


def laplace_cdf(x: float, b: float) -> float:
    return 0.5 * math.exp(x / b) if x < 0 else 1.0 - 0.5 * math.exp(-x / b)


def interval_probability(a: float, c: float, b: float) -> float:
    """P[a <= X <= c] for X ~ Laplace(0, b), without cancellation."""
    if a >= 0:
        return -0.5 * math.exp(-a / b) * math.expm1(-(c - a) / b)
    if c <= 0:
        return -0.5 * math.exp(c / b) * math.expm1(-(c - a) / b)
    return -0.5 * (math.expm1(a / b) + math.expm1(-c / b))


def box(x0: float, x1: float, y0: float, y1: float) -> tuple[np.ndarray, np.ndarray]:
    return arr([x0, x1, x1, x0]), arr([y0, y0, y1, y1])


def hull(points: np.ndarray) -> np.ndarray:
    """Counter-clockwise convex hull (monotone chain, collinear points dropped)."""
    pts = sorted({(float(x), float(y)) for x, y in points})
    if len(pts) < 3:
        return np.array(pts)

    def cross(o, a, b) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list = []
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


def random_polygon(rng: np.random.Generator, bx: float, by: float, spread: float = 1.5) -> np.ndarray:
    """Hull of 4-12 random points around a random centre, sized like the distribution."""
    while True:
        centre = rng.normal(0.0, spread, 2) * (bx, by)
        size = rng.uniform(0.2, 2.0) * np.array([bx, by]) * rng.uniform(0.5, 2.0, 2)
        h = hull(centre + rng.normal(size=(rng.integers(4, 13), 2)) * size)
        if len(h) >= 3:
            return h


def clip_line(poly: np.ndarray, a: float, b: float, c: float) -> np.ndarray:
    """Part of a convex polygon with a x + b y <= c (Sutherland–Hodgman)."""
    out = []
    n = len(poly)
    for i in range(n):
        p, q = poly[i], poly[(i + 1) % n]
        fp, fq = a * p[0] + b * p[1] - c, a * q[0] + b * q[1] - c
        if fp <= 0:
            out.append(p)
        if (fp < 0 < fq) or (fq < 0 < fp):
            out.append(p + (q - p) * fp / (fp - fq))
    return np.array(out)


def inside_rounded(x: np.ndarray, y: np.ndarray, poly: np.ndarray, radius: float) -> np.ndarray:
    """Points within ``radius`` of the convex polygon (points and segments allowed)."""
    n = len(poly)
    result = np.zeros(x.shape, dtype=bool)
    near = (
        (x >= poly[:, 0].min() - radius)
        & (x <= poly[:, 0].max() + radius)
        & (y >= poly[:, 1].min() - radius)
        & (y <= poly[:, 1].max() + radius)
    )
    x, y = x[near], y[near]
    inside = np.full(x.shape, n >= 3)
    dist2 = np.full(x.shape, np.inf)
    for i in range(n if n >= 3 else 1):
        (ax, ay), (bx, by) = poly[i], poly[(i + 1) % n]
        ex, ey = bx - ax, by - ay
        if n >= 3:
            inside &= ex * (y - ay) - ey * (x - ax) >= 0
        if radius > 0:
            length2 = ex * ex + ey * ey
            t = np.clip(((x - ax) * ex + (y - ay) * ey) / length2, 0.0, 1.0) if length2 > 0 else 0.0
            dist2 = np.minimum(dist2, (x - ax - t * ex) ** 2 + (y - ay - t * ey) ** 2)
    result[near] = inside | (dist2 <= radius**2)
    return result


def arc_points(centre, start: float, turn: float, radius: float, step: float, outer: bool) -> list:
    """Points approximating an arc from angle ``start`` through ``turn``: on it (inscribed polygon), or the
    tangent intersections between the end points (circumscribed polygon)."""
    pieces = max(1, math.ceil(turn / step))
    delta = turn / pieces
    cx, cy = centre
    if not outer:
        angles = start + delta * np.arange(pieces + 1)
        return [(cx + radius * math.cos(t), cy + radius * math.sin(t)) for t in angles]
    far = radius / math.cos(delta / 2)
    pts = [(cx + radius * math.cos(start), cy + radius * math.sin(start))]
    pts += [
        (cx + far * math.cos(t), cy + far * math.sin(t)) for t in start + delta * (np.arange(pieces) + 0.5)
    ]
    pts.append((cx + radius * math.cos(start + turn), cy + radius * math.sin(start + turn)))
    return pts


def offset_polygon(poly: np.ndarray, radius: float, step: float, outer: bool) -> np.ndarray:
    """Inscribed (``outer`` False) or circumscribed polygonal approximation of ``poly ⊕ disc(radius)``."""
    n = len(poly)
    if n == 1:
        return np.array(arc_points(poly[0], 0.0, 2 * math.pi, radius, step, outer)[:-1])
    normals = []
    for i in range(n):
        e = poly[(i + 1) % n] - poly[i]
        normals.append(math.atan2(-e[0], e[1]))  # angle of the outward normal (ey, -ex)
    pts: list = []
    for i in range(n):
        start = normals[i - 1]
        turn = (normals[i] - start) % (2 * math.pi)
        if n == 2:
            turn = math.pi
        pts += arc_points(poly[i], start, turn, radius, step, outer)
    return np.array(pts)


def richardson_rounded(poly: np.ndarray, radius: float, bx: float, by: float, pieces: int = 3000):
    """(inscribed, circumscribed, extrapolated) probabilities of polygonal approximations of the rounded
    region; the arc errors are -r²Δ³/12 and +r²Δ³/24 per piece, so (in + 2 out) / 3 cancels them."""
    step = 2 * math.pi / pieces
    p_in = polygon(*offset_polygon(poly, radius, step, False).T, bx, by)
    p_out = polygon(*offset_polygon(poly, radius, step, True).T, bx, by)
    return p_in, p_out, (p_in + 2 * p_out) / 3


def dblquad_probability(poly: np.ndarray, bx: float, by: float) -> float:
    """scipy dblquad over vertical slabs between the vertices, x = 0 and the crossings of y = 0, each split at
    y = 0, so the integrand is smooth on every piece."""
    px, py = poly[:, 0], poly[:, 1]
    n = len(poly)
    breaks = {0.0, *px.tolist()}
    for i in range(n):
        j = (i + 1) % n
        if py[i] * py[j] < 0:
            breaks.add(px[i] + (px[j] - px[i]) * py[i] / (py[i] - py[j]))
    xs = sorted(x for x in breaks if px.min() <= x <= px.max())

    def chord(x: float) -> tuple[float, float]:
        ys = []
        for i in range(n):
            j = (i + 1) % n
            x0, x1 = px[i], px[j]
            if x0 != x1 and min(x0, x1) <= x <= max(x0, x1):
                ys.append(py[i] + (py[j] - py[i]) * (x - x0) / (x1 - x0))
        return min(ys), max(ys)

    def density(y: float, x: float) -> float:
        return math.exp(-abs(x) / bx - abs(y) / by) / (4 * bx * by)

    total = 0.0
    for a, b in itertools.pairwise(xs):
        if b <= a:
            continue
        lo_mid, hi_mid = chord(0.5 * (a + b))
        parts = []
        if lo_mid < 0 < hi_mid:
            parts = [(lambda x: chord(x)[0], lambda x: 0.0), (lambda x: 0.0, lambda x: chord(x)[1])]
        else:
            parts = [(lambda x: chord(x)[0], lambda x: chord(x)[1])]
        for lo, hi in parts:
            value, _ = integrate.dblquad(density, a, b, lo, hi, epsabs=1e-13, epsrel=1e-12)
            total += value
    return total


@pytest.fixture(scope="module")
def standard_samples() -> tuple[np.ndarray, np.ndarray]:
    """Standard Laplace (scale 1) samples, scaled per case."""
    rng = np.random.default_rng(20240611)
    return rng.laplace(size=MC_SAMPLES), rng.laplace(size=MC_SAMPLES)


def assert_monte_carlo(exact: float, hits: np.ndarray) -> None:
    estimate = float(hits.mean())
    se = math.sqrt(max(exact * (1 - exact), 0.0) / MC_SAMPLES)
    assert abs(estimate - exact) <= 0.005
    assert abs(estimate - exact) <= 5 * se + 1.0 / MC_SAMPLES, (exact, estimate, se)


# -- closed forms ----------------------------------------------------------------------------------------
def test_rectangles_match_the_product_of_cdfs() -> None:
    rng = np.random.default_rng(1)
    worst_abs = worst_rel = 0.0
    for case in range(400):
        bx, by = np.exp(rng.uniform(-7, 7, 2))  # 1e-3 .. 1e3
        x0, x1 = np.sort(rng.normal(0, 2, 2)) * bx
        y0, y1 = np.sort(rng.normal(0, 2, 2)) * by
        if case % 4 == 0:  # an edge on the axis
            x0, x1 = (0.0, x1) if x1 > 0 else (x0, 0.0)
        if case % 5 == 0:
            y0, y1 = (0.0, y1) if y1 > 0 else (y0, 0.0)
        exact = interval_probability(x0, x1, bx) * interval_probability(y0, y1, by)
        # as 4 vertices, and with extra vertices on the edges (collinear, some on the axes)
        got4 = polygon(*box(x0, x1, y0, y1), bx, by)
        xm = 0.0 if x0 < 0 < x1 else 0.5 * (x0 + x1)
        ym = 0.0 if y0 < 0 < y1 else 0.5 * (y0 + y1)
        got8 = polygon([x0, xm, x1, x1, x1, xm, x0, x0], [y0, y0, y0, ym, y1, y1, y1, ym], bx, by)
        for got in (got4, got8):
            worst_abs = max(worst_abs, abs(got - exact))
            worst_rel = max(worst_rel, abs(got - exact) / exact)
        assert laplace_rounded_polygon_probability(*box(x0, x1, y0, y1), 4, 0.0, bx, by) == got4
    assert worst_abs < 1e-15
    assert worst_rel < 1e-13


def test_diamond_with_vertices_on_the_axes() -> None:
    # |x| / bx + |y| / by <= a: every edge is a level line of the density, every vertex on an axis
    for a in (1e-6, 0.3, 1.0, 4.0, 30.0):
        for bx, by in ((1.0, 1.0), (0.01, 50.0), (1e3, 1e-3)):
            exact = -math.expm1(-a) - a * math.exp(-a)  # 1 - e^-a (1 + a)
            got = polygon([a * bx, 0, -a * bx, 0], [0, a * by, 0, -a * by], bx, by)
            assert got == pytest.approx(exact, rel=1e-12, abs=1e-16)


def test_scale_invariance_and_degenerate_counts() -> None:
    rng = np.random.default_rng(2)
    for _ in range(50):
        poly = random_polygon(rng, 1.0, 1.0)
        bx, by = np.exp(rng.uniform(-7, 7, 2))
        unit = polygon(poly[:, 0], poly[:, 1], 1.0, 1.0)
        assert polygon(poly[:, 0] * bx, poly[:, 1] * by, bx, by) == pytest.approx(unit, rel=1e-13, abs=1e-16)
        r = rng.uniform(0, 1)
        assert rounded(poly[:, 0] * bx, poly[:, 1] * bx, r * bx, bx, bx) == pytest.approx(
            rounded(poly[:, 0], poly[:, 1], r, 1.0, 1.0), rel=1e-12, abs=1e-15
        )
    assert polygon([1.0], [2.0], 1.0, 1.0) == 0.0
    assert polygon([1.0, 2.0], [2.0, 0.0], 1.0, 1.0) == 0.0
    assert rounded([1.0, 2.0], [2.0, 0.0], 0.0, 1.0, 1.0) == 0.0


# -- references: Monte Carlo and scipy -------------------------------------------------------------------
def test_polygons_vs_monte_carlo(standard_samples) -> None:
    zx, zy = standard_samples
    rng = np.random.default_rng(3)
    for _ in range(250):
        bx, by = np.exp(rng.uniform(-1, 1, 2))
        poly = random_polygon(rng, bx, by)
        exact = polygon(poly[:, 0], poly[:, 1], bx, by)
        assert_monte_carlo(exact, inside_rounded(zx * bx, zy * by, poly, 0.0))


def test_rounded_vs_monte_carlo(standard_samples) -> None:
    zx, zy = standard_samples
    rng = np.random.default_rng(4)
    for case in range(90):
        bx, by = np.exp(rng.uniform(-1, 1, 2))
        kind = case % 3
        if kind == 0:
            poly = random_polygon(rng, bx, by)
        else:  # disc (1 vertex) or stadium (2 vertices)
            poly = rng.normal(0, 1.2, (kind, 2)) * (bx, by)
        radius = rng.uniform(0.05, 1.5) * min(bx, by)
        exact = rounded(poly[:, 0], poly[:, 1], radius, bx, by)
        assert_monte_carlo(exact, inside_rounded(zx * bx, zy * by, poly, radius))


def test_polygons_vs_scipy_dblquad() -> None:
    rng = np.random.default_rng(5)
    worst = 0.0
    for _ in range(12):
        bx, by = np.exp(rng.uniform(-1, 1, 2))
        poly = random_polygon(rng, bx, by, spread=1.0)
        err = abs(polygon(poly[:, 0], poly[:, 1], bx, by) - dblquad_probability(poly, bx, by))
        worst = max(worst, err)
    assert worst < 1e-7  # the reference's own tolerance; observed ~1e-15


def test_rounded_vs_fine_polygons() -> None:
    rng = np.random.default_rng(6)
    for case in range(24):
        bx, by = np.exp(rng.uniform(-2, 2, 2))
        kind = case % 4
        poly = random_polygon(rng, bx, by) if kind >= 2 else rng.normal(0, 1.0, (kind + 1, 2)) * (bx, by)
        radius = rng.uniform(0.02, 2.0) * math.sqrt(bx * by)
        got = rounded(poly[:, 0], poly[:, 1], radius, bx, by)
        p_in, p_out, extrapolated = richardson_rounded(poly, radius, bx, by)
        assert p_in - 1e-14 <= got <= p_out + 1e-14
        assert abs(got - extrapolated) < 1e-9, (case, got - extrapolated, p_out - p_in)


# -- adversarial shapes ----------------------------------------------------------------------------------
def test_polygons_around_and_touching_the_mean() -> None:
    rng = np.random.default_rng(7)
    shapes = {
        "regular octagon around the mean": np.c_[
            np.cos(np.arange(8) * np.pi / 4), np.sin(np.arange(8) * np.pi / 4)
        ],
        "vertex at the mean": np.array([[0.0, 0.0], [1.0, 0.2], [0.4, 1.1]]),
        "edge through the mean on the x axis": np.array([[-1.0, 0.0], [1.5, 0.0], [0.3, 0.8]]),
        "edges on both axes": np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [0.0, 1.5]]),
        "vertices on both axes": np.array([[0.5, 0.0], [1.0, 0.7], [0.0, 0.9], [-0.6, 0.0], [0.0, -0.4]]),
        "straddling": np.array([[-0.3, -0.2], [1.2, 0.1], [0.8, 1.5], [-0.5, 0.9]]),
        "vertex just off an axis": np.array([[1e-12, 0.5], [2.0, -1e-13], [2.0, 2.0]]),
    }
    for name, shape in shapes.items():
        for bx, by in ((1.0, 1.0), (0.5, 2.0), (3.0, 0.7)):
            poly = shape * (bx, by) * rng.uniform(0.5, 2)
            got = polygon(poly[:, 0], poly[:, 1], bx, by)
            assert abs(got - dblquad_probability(poly, bx, by)) < 1e-9, name


def test_tiny_huge_and_far_polygons() -> None:
    tri = np.array([[0.0, 0.0], [1.0, 0.1], [0.3, 1.0]])
    for bx, by in ((1.0, 1.0), (1e-3, 1e3), (1e3, 1e-3)):
        # tiny (area ~1e-10 in scaled units) at a smooth point: density x area to O(size^2)
        cx, cy = 0.7 * bx, -0.4 * by
        poly = tri * 1.4e-5 * (bx, by) + (cx, cy)
        (ax, ay), (cx2, cy2) = poly[1] - poly[0], poly[2] - poly[0]
        area = 0.5 * abs(ax * cy2 - ay * cx2)
        centroid = poly.mean(axis=0)
        density = math.exp(-abs(centroid[0]) / bx - abs(centroid[1]) / by) / (4 * bx * by)
        assert polygon(poly[:, 0], poly[:, 1], bx, by) == pytest.approx(density * area, rel=1e-9)
        # tiny around the mean: a tiny box has a closed form
        got = polygon(*box(-3e-6 * bx, 4e-6 * bx, -2e-6 * by, 5e-6 * by), bx, by)
        exact = interval_probability(-3e-6 * bx, 4e-6 * bx, bx) * interval_probability(
            -2e-6 * by, 5e-6 * by, by
        )
        assert got == pytest.approx(exact, rel=1e-12)
        # huge: all the mass
        ring = 80.0 * np.c_[np.cos(np.arange(12) * np.pi / 6 + 0.1), np.sin(np.arange(12) * np.pi / 6 + 0.1)]
        huge = ring * (bx, by) + (3 * bx, -2 * by)
        assert abs(polygon(huge[:, 0], huge[:, 1], bx, by) - 1.0) <= 1e-12
        assert abs(rounded(huge[:, 0], huge[:, 1], 5 * min(bx, by), bx, by) - 1.0) <= 1e-12
        # far: tiny but exact, or 0 without NaN / inf
        for distance in (40.0, 600.0, 1e4, 1e8):
            poly = tri * (bx, by) + (distance * bx, 0.5 * by)
            got = polygon(poly[:, 0], poly[:, 1], bx, by)
            got_r = rounded(poly[:, 0], poly[:, 1], 0.3 * min(bx, by), bx, by)
            assert math.isfinite(got) and math.isfinite(got_r)
            assert 0.0 <= got <= got_r <= bound(poly[:, 0], poly[:, 1], 0.3 * min(bx, by), bx, by)
            far_box = box(distance * bx, (distance + 1) * bx, 0.5 * by, 1.5 * by)
            exact = interval_probability(distance * bx, (distance + 1) * bx, bx) * interval_probability(
                0.5 * by, 1.5 * by, by
            )
            assert polygon(*far_box, bx, by) == pytest.approx(exact, rel=1e-12, abs=1e-300)


def test_near_degenerate_vertices() -> None:
    rng = np.random.default_rng(8)
    for _ in range(40):
        bx, by = np.exp(rng.uniform(-3, 3, 2))
        poly = random_polygon(rng, bx, by)
        base = polygon(poly[:, 0], poly[:, 1], bx, by)
        base_r = rounded(poly[:, 0], poly[:, 1], 0.5 * bx, bx, by)
        # an extra vertex just outside the middle of an edge (still convex), and a duplicated vertex
        i = rng.integers(len(poly))
        a, b = poly[i], poly[(i + 1) % len(poly)]
        normal = np.array([b[1] - a[1], a[0] - b[0]])
        extra = 0.5 * (a + b) + 1e-13 * normal
        bumped = np.insert(poly, i + 1, extra, axis=0)
        doubled = np.insert(poly, i, poly[i], axis=0)
        length = math.hypot(*(b - a))
        grown = 1e-13 * length * (length + 2 * math.pi * 0.5 * bx) / (4 * bx * by)  # area x peak density
        assert 0.0 <= polygon(bumped[:, 0], bumped[:, 1], bx, by) - base <= grown + 1e-15
        assert -1e-15 <= rounded(bumped[:, 0], bumped[:, 1], 0.5 * bx, bx, by) - base_r <= grown + 1e-14
        assert polygon(doubled[:, 0], doubled[:, 1], bx, by) == pytest.approx(base, rel=1e-14, abs=1e-16)
        assert rounded(doubled[:, 0], doubled[:, 1], 0.5 * bx, bx, by) == pytest.approx(base_r, abs=1e-15)
        # a sliver: third vertex 1e-9 (relative) off the line through the others
        p, q = poly[0], poly[1]
        sliver = np.array([p, q, 0.5 * (p + q) + 1e-9 * np.array([p[1] - q[1], q[0] - p[0]])])
        got = polygon(sliver[:, 0], sliver[:, 1], bx, by)
        assert 0.0 <= got <= 1e-9 * np.sum((q - p) ** 2) / (4 * bx * by)
        # its rounded version is (almost) the stadium around the segment
        got_r = rounded(sliver[:, 0], sliver[:, 1], 0.3 * bx, bx, by)
        stadium = rounded([p[0], q[0]], [p[1], q[1]], 0.3 * bx, bx, by)
        assert 0.0 <= got_r - stadium <= 1e-9 * np.sum((q - p) ** 2) / (bx * by) + 1e-14


def test_rounded_special_cases() -> None:
    # radius 0 is the polygon; clockwise input and repeated vertices change nothing
    poly = np.array([[-0.5, -0.2], [1.0, 0.0], [0.7, 1.2], [-0.6, 0.8]])
    assert rounded(poly[:, 0], poly[:, 1], 0.0, 0.8, 1.3) == polygon(poly[:, 0], poly[:, 1], 0.8, 1.3)
    ccw = rounded(poly[:, 0], poly[:, 1], 0.4, 0.8, 1.3)
    assert rounded(poly[::-1, 0], poly[::-1, 1], 0.4, 0.8, 1.3) == pytest.approx(ccw, abs=1e-15)
    repeated = np.vstack([poly[:2], poly[1:], poly[:1]])
    assert rounded(repeated[:, 0], repeated[:, 1], 0.4, 0.8, 1.3) == pytest.approx(ccw, abs=1e-15)
    # a disc, a stadium and a degenerate polygon all centred on the mean, with r/b up to 1e3
    for bx, by, r in ((1.0, 1.0, 1.0), (1e-3, 1.0, 0.5), (1.0, 1e-3, 0.2), (2.0, 3.0, 1e-6)):
        for shape in ([[0.0, 0.0]], [[-0.3, 0.1], [0.2, -0.1]], [[-0.3, 0.1], [0.2, -0.1], [-0.05, 0.0]]):
            pts = np.array(shape) * (bx, by)
            got = rounded(pts[:, 0], pts[:, 1], r, bx, by)
            p_in, p_out, extrapolated = richardson_rounded(
                hull(pts) if len(pts) > 2 else pts, r, bx, by, 20000
            )
            assert p_in - 1e-14 <= got <= p_out + 1e-14
            assert abs(got - extrapolated) < 1e-9


# -- properties ------------------------------------------------------------------------------------------
def placed_polygon(seed: int) -> tuple[np.ndarray, float, float]:
    """A random hull under a random affine placement (rotation, anisotropic scale, shift) and scales."""
    rng = np.random.default_rng(seed)
    while True:
        pts = rng.normal(size=(rng.integers(3, 12), 2))
        angle = rng.uniform(0, 2 * np.pi)
        rot = np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])
        pts = pts * np.exp(rng.uniform(-2, 1, 2)) @ rot.T + rng.normal(0, 2, 2)
        bx, by = np.exp(rng.uniform(-2, 2, 2))
        h = hull(pts * (bx, by))
        if len(h) >= 3:
            return h, float(bx), float(by)


@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), r1=st.floats(0, 2), r2=st.floats(0, 2))
def test_bounded_and_monotone_in_radius(seed: int, r1: float, r2: float) -> None:
    poly, bx, by = placed_polygon(seed)
    lo, hi = sorted((r1, r2))
    p_lo = rounded(poly[:, 0], poly[:, 1], lo * bx, bx, by)
    p_hi = rounded(poly[:, 0], poly[:, 1], hi * bx, bx, by)
    p0 = polygon(poly[:, 0], poly[:, 1], bx, by)
    assert 0.0 <= p0 <= p_lo + 1e-14
    assert p_lo <= p_hi + 1e-14
    assert p_hi <= 1.0


@settings(max_examples=80, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), fraction=st.floats(0.05, 0.95), angle=st.floats(0, 2 * math.pi))
def test_additive_under_a_chord(seed: int, fraction: float, angle: float) -> None:
    poly, bx, by = placed_polygon(seed)
    whole = polygon(poly[:, 0], poly[:, 1], bx, by)
    # a chord between two vertices, and a line at a random angle through a point inside
    k = 2 + int(fraction * (len(poly) - 3)) if len(poly) > 3 else None
    if k is not None:
        first, second = poly[: k + 1], np.vstack([poly[k:], poly[:1]])
        parts = polygon(first[:, 0], first[:, 1], bx, by) + polygon(second[:, 0], second[:, 1], bx, by)
        assert parts == pytest.approx(whole, rel=1e-13, abs=1e-15)
    a, b = math.cos(angle), math.sin(angle)
    proj = poly @ np.array([a, b])
    c = proj.min() + fraction * (proj.max() - proj.min())
    left, right = clip_line(poly, a, b, c), clip_line(poly, -a, -b, -c)
    parts = polygon(left[:, 0], left[:, 1], bx, by) + polygon(right[:, 0], right[:, 1], bx, by)
    assert parts == pytest.approx(whole, rel=1e-12, abs=1e-15)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), r=st.floats(0, 1.5))
def test_mirror_symmetry(seed: int, r: float) -> None:
    poly, bx, by = placed_polygon(seed)
    radius = r * math.sqrt(bx * by)
    base = rounded(poly[:, 0], poly[:, 1], radius, bx, by)
    mirrored_x = rounded(-poly[::-1, 0], poly[::-1, 1], radius, bx, by)
    mirrored_y = rounded(poly[::-1, 0], -poly[::-1, 1], radius, bx, by)
    transposed = rounded(poly[::-1, 1], poly[::-1, 0], radius, by, bx)
    for other in (mirrored_x, mirrored_y, transposed):
        assert other == pytest.approx(base, rel=1e-12, abs=1e-14)


@settings(max_examples=100, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), r=st.floats(0, 3), shift=st.floats(0, 40))
def test_tail_bound_is_an_upper_bound(seed: int, r: float, shift: float) -> None:
    poly, bx, by = placed_polygon(seed)
    poly = poly + np.array([shift * bx, -0.3 * shift * by])
    radius = r * min(bx, by)
    exact = rounded(poly[:, 0], poly[:, 1], radius, bx, by)
    upper = bound(poly[:, 0], poly[:, 1], radius, bx, by)
    assert exact <= upper <= 1.0
    assert polygon(poly[:, 0], poly[:, 1], bx, by) <= bound(poly[:, 0], poly[:, 1], 0.0, bx, by)
    # never weaker than the half-plane bounds
    x0, x1 = poly[:, 0].min() - radius, poly[:, 0].max() + radius
    y0, y1 = poly[:, 1].min() - radius, poly[:, 1].max() + radius
    for gap, scale in ((x0, bx), (-x1, bx), (y0, by), (-y1, by)):
        if gap > 0:
            assert upper <= 0.5 * math.exp(-gap / scale) * (1 + 1e-9)


@pytest.mark.parametrize("rate", [2_000.0, 4_000.0, 5_000.0, 1e5, 1e12])
def test_rounded_with_tiny_scales_is_bounded_and_a_lower_bound(rate: float) -> None:
    """Scales tiny next to the rounding radius (``r / b`` past 4096 takes the inscribed-polygon path, whose
    work does not grow with ``r / b``; the quadrature's did, without bound): still a lower bound on the
    circumscribed polygon, 1 with the mean deep inside, 0 far outside, and quick."""
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    radius = 0.5
    b = radius / rate
    corner, direction = square[2], np.array([1.0, 1.0]) / math.sqrt(2.0)  # the arc round (1, 1)
    for k in (-50.0, -3.0, 0.0, 3.0, 50.0):
        poly = square - (corner + (radius + k * b) * direction)  # the point k scales past the arc at the mean
        got = bounded(lambda p=poly: rounded(p[:, 0], p[:, 1], radius, b, b), 10.0)
        assert 0.0 <= got <= 1.0
        if rate <= 5_000.0:  # a fine circumscribed polygon (sagitta << b) is an upper bound
            outer = offset_polygon(poly, radius, math.sqrt(0.08 / rate), True)
            assert got <= polygon(outer[:, 0], outer[:, 1], b, b) + 1e-12
        if k == 50.0:
            assert got <= 1e-12
        if k == -50.0 and rate <= 5_000.0:  # sagitta of the inscribed chords: 0.12 % of r = 6 b at 5,000
            assert got == pytest.approx(1.0, abs=1e-12)
    # deep inside the square itself the mass is all there at any rate
    inside = square - 0.5
    assert rounded(inside[:, 0], inside[:, 1], radius, b, b) == pytest.approx(1.0, abs=1e-12)
