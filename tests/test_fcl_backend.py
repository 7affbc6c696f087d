"""python-fcl backend: the reference (``check(..., backend="fcl")``) and the fallback (``check_mixed``)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import fcl
import numpy as np
import pytest
import shapely
from hypothesis import event, given, note, settings
from hypothesis import strategies as st

from polycheck.checking import check
from polycheck.checking.fcl import (
    EGO_HEIGHT,
    PRISM_HEIGHT,
    _prism,
    _transform,
    check_fcl,
    native_predictions,
    planar_distance,
)
from polycheck.checking.native import check_mixed
from polycheck.plans import EgoPlans
from polycheck.predictions import Predictions
from polycheck.shapes import Box, Circle, Polygon, convex_hull_ccw, is_native
from polycheck.testing import reference as R

DATA = Path(__file__).resolve().parents[1] / "data" / "scenes"


def ellipse(n: int, length: float, width: float, phase: float = 0.1) -> Polygon:
    angles = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False) + phase
    return Polygon(np.stack([0.5 * length * np.cos(angles), 0.5 * width * np.sin(angles)], axis=-1))


# -- fcl geometry: planar distances are exact ---------------------------------------------------------------
@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_planar_distance_is_exact(seed: int) -> None:
    """Ego box (the taller prism, as the backend builds it) against Box, Convex (up to 60 vertices) and
    Sphere: fcl's planar distance equals shapely's."""
    note(f"seed={seed!r}")
    rng = np.random.default_rng(seed)
    for _ in range(20):
        length, width = rng.uniform(0.1, 6.0, 2)
        yaw = rng.uniform(-np.pi, np.pi)
        ego = fcl.CollisionObject(
            fcl.Box(length, width, EGO_HEIGHT), _transform(0.0, 0.0, math.cos(yaw), math.sin(yaw))
        )
        ego_poly = shapely.polygons(R.box_corners([0.0, 0.0, yaw], [length, width]))
        x, y = rng.uniform(-8, 8, 2)
        box = rng.uniform(0.1, 6.0, 2)
        byaw = rng.uniform(-np.pi, np.pi)
        other = fcl.CollisionObject(
            fcl.Box(box[0], box[1], PRISM_HEIGHT), _transform(x, y, math.cos(byaw), math.sin(byaw))
        )
        truth = shapely.distance(ego_poly, shapely.polygons(R.box_corners([x, y, byaw], box)))
        assert planar_distance(ego, other) == pytest.approx(truth, abs=1e-9)
        pts = convex_hull_ccw(rng.normal(size=(int(rng.integers(3, 80)), 2)) * rng.uniform(0.2, 3.0) + [x, y])
        if pts.shape[0] >= 3:
            convex = fcl.CollisionObject(_prism(pts), fcl.Transform())
            truth = shapely.distance(ego_poly, shapely.Polygon(pts))
            assert planar_distance(ego, convex) == pytest.approx(truth, abs=1e-9)
        r = float(rng.uniform(0.05, 2.0))
        sphere = fcl.CollisionObject(fcl.Sphere(r), _transform(x, y, 1.0, 0.0))
        truth = max(shapely.distance(ego_poly, shapely.Point(x, y)) - r, 0.0)
        assert planar_distance(ego, sphere) == pytest.approx(truth, abs=1e-9)


def test_never_continuous_collide(monkeypatch: pytest.MonkeyPatch) -> None:
    def forbidden(*args: Any, **kwargs: Any) -> None:
        raise AssertionError("fcl.continuousCollide must not be used (FACTS.md)")

    monkeypatch.setattr(fcl, "continuousCollide", forbidden)
    pred, plans = R.random_scene(3)
    check_fcl(pred, plans)
    check_fcl(pred, plans, times=[0.5, 1.0])


# -- discrete: the fcl reference against numpy SAT / shapely -------------------------------------------------
@settings(max_examples=30, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    flavour=st.sampled_from(["boxes", "circles", "polygons", "large", "mixed", "waypoints", "spin"]),
    margin=st.sampled_from([0.0, 0.25]),
)
def test_fcl_discrete_matches_references(seed: int, flavour: str, margin: float) -> None:
    note(f"seed={seed!r} flavour={flavour!r} margin={margin!r}")
    kwargs = {
        "boxes": {},
        "circles": {"shapes": "circle"},
        "polygons": {"shapes": "polygon"},
        "large": {"shapes": "large_polygon"},
        "mixed": {"shapes": "mixed", "sizes": "mixed"},
        "waypoints": {"actor_kind": "mixed", "plan_kind": "mixed"},
        "spin": {"heading": "fast_spin"},
    }[flavour]
    pred, plans = R.random_scene(seed, **kwargs)  # type: ignore[arg-type]
    times = np.unique(np.random.default_rng(seed).uniform(0.0, pred.horizon, 15))
    ref = R.dense_check(pred, plans, times, margin=margin)
    res = check_fcl(pred, plans, times=times, margin=margin, detail=True)
    assert R.compare_discrete(res, ref) == []
    ok = ~ref.plan_ambiguous & (ref.clearance < 10.0)
    np.testing.assert_allclose(res.clearance[ok], ref.clearance[ok], rtol=0, atol=1e-4)
    event(f"ambiguous pairs: {int(ref.pair_mode_ambiguous.sum())}")


# -- continuous: conservative advancement against the truth --------------------------------------------------
@settings(max_examples=15, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    flavour=st.sampled_from(["boxes", "circles", "polygons", "large", "waypoints", "spin", "near origin"]),
    margin=st.sampled_from([0.0, 0.25]),
)
def test_fcl_continuous_window_and_near_misses(seed: int, flavour: str, margin: float) -> None:
    note(f"seed={seed!r} flavour={flavour!r} margin={margin!r}")
    kwargs = {
        "boxes": {},
        "circles": {"shapes": "circle"},
        "polygons": {"shapes": "polygon"},
        "large": {"shapes": "large_polygon"},
        "waypoints": {"actor_kind": "mixed", "plan_kind": "mixed"},
        "spin": {"heading": "fast_spin"},
        "near origin": {"heading": "near_origin"},
    }[flavour]
    pred, plans = R.random_scene(seed, n_plans=2, n_actors=3, **kwargs)  # type: ignore[arg-type]
    res = check_fcl(pred, plans, margin=margin, detail=True, clearance=False)
    audit = R.audit_continuous(pred, plans, res, margin=margin)
    assert not audit.violations, "\n".join(audit.violations)
    for key, value in audit.counts.items():
        event(f"{key}: {min(value, 3)}")


def test_fcl_continuous_clearance_and_routing() -> None:
    plans = EgoPlans.from_waypoints([0.0, 2.0], [[[0.0, 0.0, 0.0], [10.0, 0.0, 0.0]]], [4.0, 2.0])
    mean = np.zeros((2, 1, 4, 2))
    mean[:, 0, 3, 0] = 1.0
    mean[0, 0, 0] = [0.0, 10.0]  # 3 m beside the ego's centre, keeping pace: a 1 m gap throughout
    mean[0, 0, 1, 0] = 3.0
    mean[1, 0, 0] = [30.0, 0.0]  # far
    pred = Predictions(mean, np.ones((2, 1)), [[2.0, 2.0], [2.0, 2.0]], 2.0)
    res = check_fcl(pred, plans)
    assert not res.collides[0]
    assert res.clearance[0] == pytest.approx(1.0, abs=0.01)
    routed = check(pred, plans, backend="fcl")
    assert routed.clearance[0] == res.clearance[0]
    assert check_fcl(pred, plans, clearance_cap=0.5).clearance[0] == math.inf
    assert math.isnan(check_fcl(pred, plans, clearance=False).clearance[0])
    with pytest.raises(ValueError, match="backend"):
        check(pred, plans, backend="gpu")


def test_fcl_continuous_s1_subset_matches_reference_and_kernel() -> None:
    z = np.load(DATA / "s1.npz")
    pred = Predictions(z["mean"], z["prob"], z["extent"], float(z["horizon"]))
    plans = EgoPlans.from_waypoints(z["ego_times"], z["ego_poses"], z["ego_extent"], float(z["ref_offset"]))
    ref = np.array(
        [
            np.nan if v is None else v
            for v in json.loads((DATA / "s1_reference.json").read_text())["first_time_1khz"]
        ]
    )
    subset = np.arange(0, 200, 5)
    res = check_fcl(pred, plans.select(subset), clearance=False)
    np.testing.assert_array_equal(res.collides, np.isfinite(ref[subset]))
    hit = res.collides
    # first_time <= the 1 kHz sample, and within tol + 1 ms before it
    assert (res.first_time[hit] <= ref[subset][hit] + 1e-7).all()
    assert (res.first_time[hit] >= ref[subset][hit] - 2e-3 - 1e-7).all()
    kernel = check(pred, plans.select(subset), clearance=False)
    both = np.isfinite(kernel.pair_first_time) & np.isfinite(res.pair_first_time)
    np.testing.assert_array_equal(np.isfinite(kernel.pair_first_time), np.isfinite(res.pair_first_time))
    assert np.abs(kernel.pair_first_time[both] - res.pair_first_time[both]).max() <= 1e-3


def test_fcl_semantics_pairs_ties_and_static() -> None:
    plans = EgoPlans.from_waypoints([0.0, 10.0], np.zeros((1, 2, 3)), [4.0, 2.0])
    mean = np.zeros((3, 2, 4, 2))
    mean[..., 3, 0] = 1.0
    mean[..., 0, 0] = -3.0 - 4.0 * 2.05  # every slot touches the ego at 2.05 s
    mean[..., 0, 1] = 40.0
    pred = Predictions(mean, np.full((3, 2), 0.5), np.full((3, 2), 2.0), 10.0)
    for times in (None, np.arange(101) * 0.1):
        res = check_fcl(pred, plans, times=times, detail=True)
        assert (res.actor[0], res.mode[0]) == (0, 0)
        single = check_fcl(pred, plans, times=times, pairs=False, detail=True)
        assert single.first_time[0] == res.first_time[0]
        assert np.isfinite(single.pair_first_time[0]).tolist() == [True, False, False]
        wall = shapely.Polygon([(-1.0, -5.0), (1.0, -5.0), (1.0, 5.0), (-1.0, 5.0)])  # overlaps from t = 0
        static = check_fcl(pred, plans, times=times, static=[wall])
        assert static.first_time[0] == 0.0 and static.actor[0] == -1 and static.static[0] == 0
        assert static.static_first_time[0, 0] == 0.0


# -- the fallback: check_mixed ------------------------------------------------------------------------------
def mixed_scene(seed: int, scales: bool = False) -> tuple[Predictions, EgoPlans]:
    """Four polynomial actors: a box, a 24-gon, a circle and a 40-gon (the polygons are not native)."""
    pred, plans = R.random_scene(seed, n_plans=3, n_actors=4, n_modes=2, scales=scales)
    shapes = [Box(4.5, 2.0), ellipse(24, 4.5, 2.0), Circle(1.0), ellipse(40, 3.0, 3.0, 0.3)]
    out = Predictions(
        pred.mean,
        pred.prob,
        np.ones((4, 2)),
        pred.horizon,
        log_scale=pred.log_scale,
        scale_frame=pred.scale_frame,
        shapes=shapes,
    )
    return out, plans


def test_check_mixed_direct_call_equals_check() -> None:
    pred, plans = mixed_scene(8)
    direct = check_mixed(pred, plans, [1, 3], times=None, detail=True)
    routed = check(pred, plans, detail=True)
    assert direct.pair_mode_first_time is not None and routed.pair_mode_first_time is not None
    np.testing.assert_array_equal(direct.pair_mode_first_time, routed.pair_mode_first_time)
    np.testing.assert_array_equal(direct.clearance, routed.clearance)
    with pytest.raises(ValueError, match="non_native"):
        check_mixed(pred, plans, [7])


@pytest.mark.parametrize("seed", [1, 2, 3, 4, 5, 6])
@pytest.mark.parametrize("times", [None, "grid"])
def test_check_mixed_matches_fcl_everywhere(seed: int, times: str | None) -> None:
    pred, plans = mixed_scene(seed)
    assert [is_native(s) for s in pred.shapes] == [True, False, True, False]
    instants = None if times is None else np.arange(1, 50) * 0.1
    mixed = check(pred, plans, times=instants, detail=True)
    reference = check_fcl(pred, plans, times=instants, detail=True)
    assert mixed.pair_mode_first_time is not None and reference.pair_mode_first_time is not None
    np.testing.assert_array_equal(
        np.isfinite(mixed.pair_mode_first_time), np.isfinite(reference.pair_mode_first_time)
    )
    tol = 0.0 if instants is not None else 1e-3
    both = np.isfinite(mixed.pair_mode_first_time)
    assert (
        np.abs(mixed.pair_mode_first_time[both] - reference.pair_mode_first_time[both]).max(initial=0) <= tol
    )
    np.testing.assert_array_equal(mixed.collides, reference.collides)
    if instants is not None:
        np.testing.assert_array_equal(mixed.actor, reference.actor)
        np.testing.assert_array_equal(mixed.mode, reference.mode)
        np.testing.assert_allclose(mixed.clearance, reference.clearance, rtol=0, atol=1e-4)
    else:
        np.testing.assert_allclose(mixed.clearance, reference.clearance, rtol=0, atol=0.02)
    assert mixed.actor_ids == pred.ids


def test_check_mixed_tie_breaking_and_pairs() -> None:
    """Every actor overlaps the ego from t = 0: the lowest actor wins whichever side checks it."""
    plans = EgoPlans.from_waypoints([0.0, 2.0], np.zeros((1, 2, 3)), [4.0, 2.0])
    mean = np.zeros((3, 2, 4, 1))
    mean[..., 3, 0] = 1.0
    for order in (
        [ellipse(30, 2.0, 2.0), Box(2.0, 2.0), ellipse(20, 1.0, 1.0)],
        [Box(2.0, 2.0), ellipse(30, 2.0, 2.0), Circle(1.0)],
    ):
        pred = Predictions(mean, np.full((3, 2), 0.5), np.full((3, 2), 2.0), 2.0, shapes=order)
        for times in (None, [0.0, 1.0]):
            res = check(pred, plans, times=times, detail=True)
            assert (res.actor[0], res.mode[0], res.first_time[0]) == (0, 0, 0.0)
            np.testing.assert_array_equal(res.pair_first_time[0], [0.0, 0.0, 0.0])
            single = check(pred, plans, times=times, pairs=False, detail=True)
            assert np.isfinite(single.pair_first_time[0]).tolist() == [True, False, False]
            assert single.pair_mode_first_time is not None
            assert int(np.isfinite(single.pair_mode_first_time[0]).sum()) == 1
        wall = shapely.Polygon([(-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5)])
        res = check(pred, plans, static=[wall])
        assert res.actor[0] == 0 and res.static[0] == -1  # actors win ties against static obstacles
        assert res.static_first_time[0, 0] == 0.0


def test_check_mixed_static_only_fcl_side() -> None:
    """A static obstacle hit first while only non-native actors exist: static index and actor -1."""
    plans = EgoPlans.from_waypoints([0.0, 2.0], [[[0.0, 0.0, 0.0], [10.0, 0.0, 0.0]]], [4.0, 2.0])
    mean = np.zeros((1, 1, 4, 1))
    mean[0, 0, 3, 0] = 1.0
    mean[0, 0, 0, 0] = 9.0  # reached at ~1.3 s
    pred = Predictions(mean, [[1.0]], [[2.0, 2.0]], 2.0, shapes=[ellipse(20, 2.0, 2.0)])
    wall = shapely.Polygon(
        [(4.0, -3.0), (4.5, -3.0), (4.5, 3.0), (4.0, 3.0)]
    )  # front 2 + 5 t: reached at 0.4 s
    res = check(pred, plans, static=[wall], detail=True)
    assert res.static[0] == 0 and res.actor[0] == -1 and res.mode[0] == -1
    assert 0.4 - 1e-3 <= res.first_time[0] <= 0.4 + 1e-9
    assert np.isfinite(res.pair_first_time[0, 0])


# -- confidence regions ----------------------------------------------------------------------------------
def confidence_distance(
    pred: Predictions, plans: EgoPlans, p: int, a: int, m: int, t: float, alpha: float
) -> float:
    """Shapely distance of the ego box and the actor's box ⊕ [±q_x] × [±q_y] (scale frame) at t."""
    pose, _ = R.slot_pose(pred, a, m, [t])
    if pred.kind[a, m] == 0:
        b = pred.trajectory(a, m).scale([t])[0, :2]
    else:
        sc = pred.waypoint_scales(a, m)
        assert sc is not None
        b = np.array([np.interp(t, pred.trajectory(a, m).times, sc[:, c]) for c in range(2)])
    q = -math.log1p(-alpha) * b
    phi = float(pred.scale_frame[a])
    u, v = np.array([math.cos(phi), math.sin(phi)]), np.array([-math.sin(phi), math.cos(phi)])
    rect = np.array([sx * q[0] * u + sy * q[1] * v for sx, sy in ((1, 1), (-1, 1), (-1, -1), (1, -1))])
    box = R.box_corners(pose[0], pred.extent[a])
    grown = shapely.MultiPoint((box[:, None, :] + rect[None, :, :]).reshape(-1, 2)).convex_hull
    ego = shapely.Polygon(R.plan_box_corners(plans, p, [t])[0])
    return float(ego.distance(grown))


@pytest.mark.parametrize("seed", [21, 22, 23, 24])
def test_confidence_octagons_discrete(seed: int) -> None:
    pred, plans = R.random_scene(
        seed, n_plans=3, n_actors=3, n_modes=2, scales=True, actor_kind="mixed" if seed % 2 else "poly"
    )
    times = np.unique(np.random.default_rng(seed).uniform(0.0, pred.horizon, 8))
    alpha = 0.9
    kernel = check(pred, plans, times=times, confidence=alpha, detail=True)
    reference = check_fcl(pred, plans, times=times, confidence=alpha, detail=True)
    part = pred.participating()
    for p in range(plans.n_plans):
        for a in range(pred.n_actors):
            for m in range(pred.n_modes):
                if not part[a, m]:
                    continue
                interval = R.pair_interval(pred, plans, p, a, m)
                hits = [
                    t
                    for t in times
                    if interval
                    and interval[0] <= t <= interval[1]
                    and confidence_distance(pred, plans, p, a, m, t, alpha) <= 0.0
                ]
                expected = hits[0] if hits else math.nan
                for res in (kernel, reference):
                    assert res.pair_mode_first_time is not None
                    got = res.pair_mode_first_time[p, a, m]
                    assert (math.isnan(got) and math.isnan(expected)) or got == expected, (
                        p,
                        a,
                        m,
                        got,
                        expected,
                    )


def test_confidence_continuous_fcl_and_kernel_agree() -> None:
    for seed in (31, 32, 33):
        pred, plans = R.random_scene(seed, n_plans=2, n_actors=3, n_modes=1, scales=True)
        a = check(pred, plans, confidence=0.8, clearance=False)
        b = check_fcl(pred, plans, confidence=0.8, clearance=False)
        np.testing.assert_array_equal(np.isfinite(a.pair_first_time), np.isfinite(b.pair_first_time))
        both = np.isfinite(a.pair_first_time)
        assert np.abs(a.pair_first_time[both] - b.pair_first_time[both]).max(initial=0.0) <= 1e-3


# -- probability: delegated to the numba backend -------------------------------------------------------------
def test_fcl_probability_is_delegated() -> None:
    pred, plans = R.random_scene(41, n_plans=2, n_actors=2, n_modes=2, scales=True)
    times = [1.0, 2.0]
    a = check(pred, plans, times=times, probability=True)
    b = check_fcl(pred, plans, times=times, probability=True)
    np.testing.assert_allclose(b.probability, a.probability, rtol=0, atol=1e-12)
    c = check(pred, plans, probability=True)
    d = check_fcl(pred, plans, probability=True)
    np.testing.assert_allclose(d.probability, c.probability, rtol=0, atol=1e-9)
    mixed, plans = mixed_scene(7, scales=True)
    res = check(mixed, plans, times=times, probability=True)
    assert ((res.probability >= 0) & (res.probability <= 1)).all()
    # the numba backend integrates the shapes fcl checks as native shapes inside them (16 of their vertices)
    inner = native_predictions(mixed)
    assert all(is_native(s) for s in inner.shapes)
    expected = check(inner, plans, times=times, probability=True).probability
    np.testing.assert_allclose(res.probability, expected, rtol=0, atol=1e-9)
    via_fcl = check_fcl(mixed, plans, times=times, probability=True).probability
    np.testing.assert_allclose(via_fcl, expected, rtol=0, atol=1e-9)
