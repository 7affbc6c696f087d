"""Static obstacles: convex decomposition, and the checks against shapely / python-fcl references."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import event, given, note, settings
from hypothesis import strategies as st
from shapely.geometry import MultiPolygon
from shapely.geometry import Polygon as ShapelyPolygon

from polycheck.checking import check
from polycheck.checking.fcl import check_fcl
from polycheck.plans import EgoPlans
from polycheck.predictions import Predictions
from polycheck.shapes import MAX_NATIVE_VERTICES
from polycheck.static import StaticObstacles, convex_pieces
from polycheck.testing import reference as R
from polycheck.testing.bounds import bounded


def star(
    rng: np.random.Generator, centre: tuple[float, float], n: int, r_in: float, r_out: float
) -> ShapelyPolygon:
    angles = np.linspace(0.0, 2.0 * np.pi, 2 * n, endpoint=False) + rng.uniform(0, 1)
    radius = np.where(np.arange(2 * n) % 2 == 0, r_out, r_in) * rng.uniform(0.8, 1.2, 2 * n)
    return ShapelyPolygon(
        np.stack([centre[0] + radius * np.cos(angles), centre[1] + radius * np.sin(angles)], -1)
    )


def random_obstacle(rng: np.random.Generator, kind: str, centre: tuple[float, float]) -> ShapelyPolygon:
    cx, cy = centre
    if kind == "convex":
        n = int(rng.integers(3, 30))
        angles = np.sort(rng.uniform(0, 2 * np.pi, n))
        return shapely.MultiPoint(
            np.stack([cx + 3 * np.cos(angles), cy + 2 * np.sin(angles)], -1)
        ).convex_hull
    if kind == "star":
        return star(rng, centre, int(rng.integers(3, 12)), rng.uniform(0.3, 1.5), rng.uniform(2.0, 4.0))
    if kind == "L":
        w = rng.uniform(0.5, 2.0)
        return ShapelyPolygon(
            [(cx, cy), (cx + 6, cy), (cx + 6, cy + w), (cx + w, cy + w), (cx + w, cy + 6), (cx, cy + 6)]
        )
    if kind == "hole":
        outer = [(cx - 4, cy - 4), (cx + 4, cy - 4), (cx + 4, cy + 4), (cx - 4, cy + 4)]
        inner = [(cx - 2, cy - 2), (cx - 2, cy + 2), (cx + 2, cy + 2), (cx + 2, cy - 2)]
        return ShapelyPolygon(outer, [inner])
    raise ValueError(kind)


# -- decomposition ----------------------------------------------------------------------------------------
@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), kind=st.sampled_from(["convex", "star", "L", "hole"]))
def test_convex_pieces_cover_the_polygon_exactly(seed: int, kind: str) -> None:
    note(f"seed={seed!r} kind={kind!r}")
    rng = np.random.default_rng(seed)
    polygon = random_obstacle(rng, kind, (0.0, 0.0))
    pieces = convex_pieces(polygon)
    assert pieces
    union = shapely.union_all([ShapelyPolygon(p) for p in pieces])
    assert union.symmetric_difference(polygon).area <= 1e-9 * polygon.area
    assert sum(ShapelyPolygon(p).area for p in pieces) == pytest.approx(polygon.area, rel=1e-9)  # no overlaps
    for piece in pieces:
        assert 3 <= len(piece) <= MAX_NATIVE_VERTICES
        shp = ShapelyPolygon(piece)
        assert shp.is_valid and shp.exterior.is_ccw
        assert shp.convex_hull.area == pytest.approx(shp.area, rel=1e-9)
    if kind == "convex" and len(polygon.exterior.coords) - 1 <= MAX_NATIVE_VERTICES:
        assert len(pieces) == 1  # kept whole
    event(f"pieces: {min(len(pieces), 5)}")


def test_static_obstacles_bad_input_named() -> None:
    good = ShapelyPolygon([(0, 0), (1, 0), (1, 1)])
    bowtie = ShapelyPolygon([(0, 0), (1, 1), (1, 0), (0, 1)])
    with pytest.raises(ValueError, match=r"static\[1\]"):
        StaticObstacles([good, bowtie])
    with pytest.raises(TypeError, match=r"static\[0\]"):
        StaticObstacles(["not a polygon"])
    multi = StaticObstacles([MultiPolygon([good, shapely.affinity.translate(good, 5, 0)])])
    assert len(multi.pieces[0]) == 2


# -- checks --------------------------------------------------------------------------------------------------
def scene_with_obstacles(
    seed: int, n_obstacles: int = 3
) -> tuple[Predictions, EgoPlans, list[ShapelyPolygon]]:
    pred, plans = R.random_scene(seed, n_plans=3, n_actors=2, n_modes=1)
    rng = np.random.default_rng(seed + 99)
    kinds = ["convex", "star", "L", "hole"]
    obstacles = [
        random_obstacle(rng, kinds[(seed + i) % 4], (float(rng.uniform(5, 60)), float(rng.uniform(-8, 8))))
        for i in range(n_obstacles)
    ]
    return pred, plans, obstacles


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), margin=st.sampled_from([0.0, 0.3]))
def test_static_discrete_matches_shapely_and_fcl(seed: int, margin: float) -> None:
    note(f"seed={seed!r} margin={margin!r}")
    pred, plans, obstacles = scene_with_obstacles(seed)
    times = np.unique(np.random.default_rng(seed).uniform(0.0, pred.horizon, 20))
    ref = R.dense_check(pred, plans, times, margin=margin, static=obstacles, geometry="shapely")
    for fn in (check, check_fcl):
        res = fn(pred, plans, times=times, margin=margin, static=obstacles, detail=True)
        assert res.static_first_time.shape == (plans.n_plans, len(obstacles))
        assert R.compare_discrete(res, ref) == []
        ok = ~ref.plan_ambiguous & (ref.clearance < 10.0)
        atol = 1e-9 if fn is check else 1e-4
        np.testing.assert_allclose(res.clearance[ok], ref.clearance[ok], rtol=0, atol=atol)
    event(f"plans hitting an obstacle first: {int((ref.static >= 0).sum())}")


@settings(max_examples=5, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), margin=st.sampled_from([0.0, 0.3]))
def test_static_continuous_window(seed: int, margin: float) -> None:
    note(f"seed={seed!r} margin={margin!r}")
    pred, plans, obstacles = scene_with_obstacles(seed, 2)
    plans = plans.select([0, 1])
    for fn in (check, check_fcl):
        res = fn(pred, plans, margin=margin, static=obstacles, detail=True, clearance=False)
        audit = R.audit_continuous(pred, plans, res, margin=margin, static=obstacles)
        assert not audit.violations, "\n".join(audit.violations)


def test_static_semantics() -> None:
    """An L-shaped wall reached at 1 s; its hole-free inside never counts; the reused decomposition."""
    plans = EgoPlans.from_waypoints([0.0, 4.0], [[[0.0, 0.0, 0.0], [20.0, 0.0, 0.0]]], [4.0, 2.0])  # 5 m/s
    wall = ShapelyPolygon([(7.0, -5.0), (12.0, -5.0), (12.0, 5.0), (11.0, 5.0), (11.0, -4.0), (7.0, -4.0)])
    ring = ShapelyPolygon(
        [(-10, -10), (40, -10), (40, 10), (-10, 10)], [[(-9, -9), (-9, 9), (39, 9), (39, -9)]]
    )
    none = Predictions(np.zeros((0, 1, 4, 1)), np.zeros((0, 1)), np.zeros((0, 2)), 4.0)
    obstacles = StaticObstacles([ring, wall], ids=["ring", "wall"])
    for times in (None, np.arange(41) * 0.1):
        res = check(none, plans, times=times, static=obstacles)
        # the ego (front at x = 2 + 5 t) reaches the wall's far arm at x = 11 at t = 1.8 s; the ring never
        expected = 1.8
        if times is None:
            assert expected - 1e-3 <= res.first_time[0] <= expected + 1e-9
        else:
            assert res.first_time[0] == pytest.approx(expected, abs=1e-9)
        assert res.static[0] == 1 and res.actor[0] == -1 and res.mode[0] == -1
        assert math.isnan(res.static_first_time[0, 0])
        ts = R.true_first_contact(none, plans, 0, None, static=wall)
        assert ts == pytest.approx(1.8, abs=1e-6)


@pytest.mark.parametrize("degrees", [20, 45, 70])
def test_static_corner_beyond_the_margin_is_no_contact(degrees: int) -> None:
    """The ego stops, its front-left corner 2 cm beyond 2 margin of a square's corner (kernel bug: 70°)."""
    none = Predictions(np.zeros((0, 1, 4, 1)), np.zeros((0, 1)), np.zeros((0, 2)), 4.0)
    plans = EgoPlans.from_waypoints(
        [0.0, 2.0, 4.0], [[[0.0, 0.0, 0.0], [8.0, 0.0, 0.0], [8.0, 0.0, 0.0]]], [4.0, 2.0]
    )
    u = np.array([math.cos(math.radians(degrees)), math.sin(math.radians(degrees))])
    corner = np.array([10.0, 1.0]) + 0.62 * u
    square = ShapelyPolygon(corner + np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]))
    truth, _ = R.true_min_distance(none, plans, 0, None, static=square, t_from=0.0, t_to=4.0, margin=0.3)
    assert truth == pytest.approx(0.02, abs=1e-9)
    for fn in (check, check_fcl):
        res = fn(none, plans, margin=0.3, static=[square])
        assert not res.collides[0], (fn.__name__, res.first_time[0])
        assert res.clearance[0] == pytest.approx(0.02, abs=0.01)


# -- bounded work (the polygons: the old greedy merge took 46 s on the 123-vertex comb) -------------
def comb(teeth: int) -> ShapelyPolygon:
    """A comb: a spine along x with ``teeth`` thin teeth pointing +y (4 teeth + 3 vertices)."""
    ring = [(0.0, 0.0), (2.0 * teeth, 0.0)]
    for k in reversed(range(teeth)):
        x = 2.0 * k
        ring += [(x + 1.0, 1.0), (x + 1.0, 6.0), (x + 0.5, 6.0), (x + 0.5, 1.0)] if k else [(x + 1.0, 6.0)]
    ring.append((0.0, 6.0))
    return ShapelyPolygon(ring)


def assert_exact_cover(polygon: ShapelyPolygon, pieces: list[np.ndarray]) -> None:
    union = shapely.union_all([ShapelyPolygon(p) for p in pieces])
    assert union.symmetric_difference(polygon).area <= 1e-9 * polygon.area
    assert sum(ShapelyPolygon(p).area for p in pieces) == pytest.approx(polygon.area, rel=1e-9)
    for piece in pieces:
        assert 3 <= len(piece) <= MAX_NATIVE_VERTICES
        shp = ShapelyPolygon(piece)
        assert shp.is_valid and shp.exterior.is_ccw
        assert shp.convex_hull.area == pytest.approx(shp.area, rel=1e-9)


@pytest.mark.parametrize(
    "name, polygon",
    [
        ("comb, 123 vertices", comb(30)),
        ("comb, 203 vertices", comb(50)),
        (
            "convex 128-gon",
            ShapelyPolygon(
                np.c_[np.cos(np.arange(128) / 128 * 2 * np.pi), np.sin(np.arange(128) / 128 * 2 * np.pi)]
                * 20.0
            ),
        ),
        ("star, 4,000 vertices", star(np.random.default_rng(3), (5.0, -2.0), 2000, 20.0, 30.0)),
        (
            "circle with a hole, 2 x 2,000 vertices",
            shapely.Point(0, 0).buffer(30.0, 500).difference(shapely.Point(3, 1).buffer(10.0, 500)),
        ),
    ],
)
def test_convex_pieces_bounded_on_large_polygons(name: str, polygon: ShapelyPolygon) -> None:
    assert polygon.is_valid, name
    pieces = bounded(lambda: convex_pieces(polygon), 20.0)
    assert_exact_cover(polygon, pieces)
    # Hertel–Mehlhorn keeps at most 4x the optimal number of pieces; a convex polygon needs
    # ceil((n - 2) / (MAX - 2)) pieces of at most MAX vertices
    n = len(polygon.exterior.coords) - 1
    if name.startswith("convex"):
        assert len(pieces) <= 4 * math.ceil((n - 2) / (MAX_NATIVE_VERTICES - 2))


def test_a_10k_vertex_obstacle_is_checked_in_bounded_time() -> None:
    polygon = star(np.random.default_rng(4), (40.0, 0.0), 5000, 1.0, 3.0)
    obstacles = bounded(lambda: StaticObstacles([polygon]), 20.0)
    times = np.linspace(0.0, 4.0, 41)
    poses = np.stack(
        [
            np.stack([12.0 * times, 0.0 * times, 0.0 * times], -1),
            np.stack([12.0 * times, 0.0 * times + 10.0, 0.0 * times], -1),
        ]
    )
    plans = EgoPlans.from_waypoints(times, poses, [4.5, 2.0])
    pred = Predictions(np.zeros((0, 1, 4, 1)), np.zeros((0, 1)), np.zeros((0, 2)), horizon=4.0)
    res = bounded(lambda: check(pred, plans, static=obstacles), 60.0)
    assert res.collides.tolist() == [True, False]
    # the reference: shapely boxes every 0.1 ms (the SAT oracle's arrays would be samples x 10k vertices)
    grid = np.arange(2.0, 3.5, 1e-4)
    boxes = shapely.box(12.0 * grid - 2.25, -1.0, 12.0 * grid + 2.25, 1.0)
    shapely.prepare(polygon)
    truth = float(grid[np.argmax(shapely.intersects(polygon, boxes))])
    assert truth - 1e-3 - 1e-4 <= res.first_time[0] <= truth + 1e-9
