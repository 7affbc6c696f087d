"""The fresh-cycle tables (:mod:`polycheck.kernels.tables`) against their numpy references, bit for bit.

A planner builds new ``EgoPlans`` / ``Predictions`` every cycle; the compiled passes that validate and
tabulate them must give exactly what the checked numpy paths give, accept nothing those reject, and leave
every error message to them.
"""

from __future__ import annotations

import math
import re
import time
from collections.abc import Callable
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, note, settings
from hypothesis import strategies as st

import polycheck.plans as plans_module
from polycheck.checking import check
from polycheck.kernels.motion import effective_degree, heading_rate_polynomials, pack_movers
from polycheck.kernels.tables import median_split_groups
from polycheck.movers import Movers
from polycheck.plans import EgoPlans
from polycheck.predictions import Predictions
from polycheck.scene import _box_arrays, _shape_arrays, plan_groups
from polycheck.shapes import Box
from polycheck.testing.tables import heading_rate_reference, median_split_reference

SCENES = Path(__file__).resolve().parents[1] / "data" / "scenes"


def checked_plans(monkeypatch: pytest.MonkeyPatch, *args: object) -> EgoPlans:
    """``EgoPlans.from_waypoints`` through its numpy path (the compiled scan switched off)."""
    with monkeypatch.context() as m:
        m.setattr(plans_module, "_scan", lambda times, poses: None)
        return EgoPlans.from_waypoints(*args)  # type: ignore[arg-type]


def assert_same_plans(a: EgoPlans, b: EgoPlans) -> None:
    pairs = [(f.name, getattr(a.movers, f.name), getattr(b.movers, f.name)) for f in fields(Movers)]
    pairs += [("extent", a.extent, b.extent), ("ref_offset", a.ref_offset, b.ref_offset)]
    for name, x, y in pairs:
        assert x.dtype == y.dtype and x.shape == y.shape, name
        np.testing.assert_array_equal(x, y, err_msg=name)
        assert np.array_equal(np.signbit(x), np.signbit(y)), name  # the same bits, zeros' signs included


@st.composite
def waypoint_plans(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    n_plans = draw(st.integers(1, 6))
    n_points = draw(st.integers(1, 12))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    steps = rng.uniform(0.01, 1.0, size=(n_plans, n_points))
    times = np.cumsum(steps, axis=1) - draw(st.sampled_from([0.0, 1.0, 1e6]))
    shared = draw(st.booleans())
    if shared:
        times = times[0]
    poses = rng.normal(scale=draw(st.sampled_from([1.0, 50.0, 1e5])), size=(n_plans, n_points, 3))
    style = draw(st.sampled_from(["normal", "wraps", "exact_pi", "huge", "zero"]))
    if style == "wraps":  # headings jumping across +-pi and by several turns
        poses[..., 2] = rng.choice([-3.1, 3.1, 0.0, 9.5, -12.7], size=(n_plans, n_points))
    elif style == "exact_pi":  # differences of exactly +-pi: numpy's boundary rule
        poses[..., 2] = np.cumsum(rng.choice([-math.pi, math.pi, 0.0], size=(n_plans, n_points)), axis=1)
    elif style == "huge":
        poses[..., 2] *= 1e12
    elif style == "zero":
        poses[..., 2] = rng.choice([0.0, -0.0], size=(n_plans, n_points))
    for p in range(n_plans):  # trailing NaN padding, at least one waypoint kept
        keep = draw(st.integers(1, n_points))
        poses[p, keep:] = np.nan
    return times, poses, rng.uniform(1.0, 5.0, size=(n_plans, 2))


@settings(max_examples=150, deadline=None)
@given(waypoint_plans())
def test_scan_equals_the_checked_path(case: tuple[np.ndarray, np.ndarray, np.ndarray]) -> None:
    times, poses, extent = case
    monkeypatch = pytest.MonkeyPatch()
    fast = EgoPlans.from_waypoints(times, poses, extent, 0.7)
    assert plans_module._scan(times, poses) is not None  # the compiled path did run
    slow = checked_plans(monkeypatch, times, poses, extent, 0.7)
    assert_same_plans(fast, slow)


def test_unwrap_matches_numpy_on_every_boundary() -> None:
    yaw = np.array([0.0, math.pi, 0.0, -math.pi, 2 * math.pi, -2 * math.pi, 1e15, -1e15, 3.0, -3.0, 7.0])
    poses = np.zeros((1, yaw.size, 3))
    poses[0, :, 2] = yaw
    plans = EgoPlans.from_waypoints(np.arange(yaw.size, dtype=float), poses, [4.0, 2.0])
    np.testing.assert_array_equal(plans.movers.wp_poses[0, :, 2], np.unwrap(yaw))


@pytest.mark.parametrize(
    ("mutate", "pattern"),
    [
        (lambda t, p: p.__setitem__((1, 2, 0), np.inf), "poses[1, 2, 0] = inf: expected a finite number"),
        (lambda t, p: p.__setitem__((0, 3, 1), -np.inf), "poses[0, 3, 1] = -inf"),
        (lambda t, p: p.__setitem__((0, 2), np.nan), "a finite waypoint after NaN padding"),
        (lambda t, p: p.__setitem__((1, 0), np.nan), "plan 1 has no waypoint"),
        (lambda t, p: t.__setitem__(3, t[2]), "times[0, 3] = 2.0 s: expected strictly increasing"),
        (lambda t, p: t.__setitem__(1, np.nan), "times[0, 1] = nan: expected a finite time"),
        (lambda t, p: t.__setitem__(4, np.inf), "times[4] = inf"),
    ],
)
def test_bad_waypoints_get_the_checked_paths_error(
    mutate: Callable[[np.ndarray, np.ndarray], object], pattern: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    times = np.arange(6, dtype=float)
    poses = np.zeros((2, 6, 3))
    poses[:, :, 0] = times
    mutate(times, poses)
    assert plans_module._scan(times, poses) is None  # nothing unusual is accepted by the compiled pass
    with pytest.raises(ValueError) as fast:
        EgoPlans.from_waypoints(times, poses, [4.0, 2.0])
    with pytest.raises(ValueError) as slow:
        checked_plans(monkeypatch, times, poses, [4.0, 2.0])
    assert str(fast.value) == str(slow.value)
    assert pattern in str(fast.value)


def test_scan_declines_what_it_does_not_handle() -> None:
    poses = np.zeros((2, 3, 3))
    assert plans_module._scan([0.0, 1.0], poses) is None  # wrong times shape: the checked path names it
    assert plans_module._scan([0.0, 1.0, 2.0], poses.astype(bool)) is None
    assert plans_module._scan(np.zeros((2, 3)), np.zeros((0, 3, 3))) is None
    assert plans_module._scan(["a", "b", "c"], poses) is None


def test_scan_of_many_waypoints_is_bounded() -> None:
    rng = np.random.default_rng(3)
    poses = rng.normal(scale=1e6, size=(2000, 1000, 3))  # 2M waypoints, huge finite values
    started = time.perf_counter()
    plans = EgoPlans.from_waypoints(np.arange(1000) * 0.01, poses, [4.0, 2.0])
    assert time.perf_counter() - started < 30.0  # a hang guard, not a speed claim
    assert plans.n_plans == 2000


def test_waypoint_rows_trigonometry() -> None:
    rng = np.random.default_rng(4)
    poses = rng.normal(scale=10.0, size=(5, 7, 3))
    times = np.cumsum(rng.uniform(0.1, 1.0, size=(5, 7)), axis=1)
    *_, mw = pack_movers(
        np.ones(5, dtype=np.int64), np.zeros((5, 4, 1)), np.ones(5), np.zeros(5), times, poses, np.full(5, 7)
    )
    np.testing.assert_array_equal(mw[..., 0], times)
    np.testing.assert_array_equal(mw[..., 1:4], poses)
    np.testing.assert_allclose(mw[..., 4], np.cos(poses[..., 2]), rtol=0, atol=4e-16)
    np.testing.assert_allclose(mw[..., 5], np.sin(poses[..., 2]), rtol=0, atol=4e-16)


# -- plan groups ---------------------------------------------------------------------------------------------
@settings(max_examples=200, deadline=None)
@given(
    st.integers(1, 300),
    st.integers(1, 20),
    st.integers(1, 4),
    st.sampled_from(["ties", "spread", "constant"]),
    st.integers(0, 2**32 - 1),
)
def test_median_split_equals_the_recursive_reference(
    n: int, group_size: int, n_feat: int, style: str, seed: int
) -> None:
    rng = np.random.default_rng(seed)
    if style == "ties":  # few distinct values: the stable order decides
        feats = rng.integers(0, 3, size=(n, n_feat)).astype(float)
    elif style == "constant":
        feats = np.full((n, n_feat), 2.5)
    else:
        feats = rng.normal(scale=100.0, size=(n, n_feat))
    order = np.empty(n, dtype=np.int64)
    bounds = np.empty(n + 1, dtype=np.int64)
    n_groups = median_split_groups(np.ascontiguousarray(feats), group_size, order, bounds)
    ref_bounds, ref_order = median_split_reference(feats, group_size)
    note(f"n={n} G={n_groups}")
    np.testing.assert_array_equal(bounds[: n_groups + 1], ref_bounds)
    np.testing.assert_array_equal(order, ref_order)


def test_plan_groups_cover_every_plan_once() -> None:
    rng = np.random.default_rng(5)
    poses = rng.normal(scale=30.0, size=(333, 9, 3))
    plans = EgoPlans.from_waypoints(np.arange(9.0), poses, [4.0, 2.0])
    groups, order = plan_groups(plans, 0.0)
    assert sorted(order.tolist()) == list(range(333))
    assert groups[0] == 0 and groups[-1] == 333
    assert (np.diff(groups) <= 16).all() and (np.diff(groups) > 0).all()


# -- box-only predictions ------------------------------------------------------------------------------------
@pytest.mark.parametrize("n_actors", [0, 1, 7])
def test_box_arrays_equal_the_shape_path(n_actors: int) -> None:
    rng = np.random.default_rng(n_actors)
    extent = rng.uniform(0.5, 6.0, size=(n_actors, 2))
    mean = np.zeros((n_actors, 1, 4, 2))
    mean[..., 3, 0] = 1.0
    lazy = Predictions(mean, np.ones((n_actors, 1)), extent, 4.0)
    explicit = Predictions(
        mean, np.ones((n_actors, 1)), extent, 4.0, shapes=[Box(float(l), float(w)) for l, w in extent]
    )
    assert lazy._shapes is None and lazy.boxes_only and explicit.boxes_only
    fast = _box_arrays(lazy.extent)
    slow = _shape_arrays(explicit, [], n_actors)
    for i, (x, y) in enumerate(zip(fast, slow, strict=True)):
        assert x.dtype == y.dtype and x.shape == y.shape, i
        np.testing.assert_array_equal(x, y, err_msg=str(i))
    assert lazy.shapes == explicit.shapes  # made on first use, the same boxes


def test_lazy_boxes_survive_select_and_concat() -> None:
    mean = np.zeros((3, 1, 4, 1))
    mean[..., 3, 0] = 1.0
    pred = Predictions(mean, np.ones((3, 1)), [[4.0, 2.0], [5.0, 2.5], [1.0, 1.0]], 2.0)
    assert pred.select([2, 0])._shapes is None
    assert pred.select([2, 0]).shapes == (Box(1.0, 1.0), Box(4.0, 2.0))
    other = Predictions(mean[:1], np.ones((1, 1)), [[5.0, 2.5]], 2.0, ids=["x"])
    both = Predictions.concat(pred, other)
    assert both._shapes is None and both.shapes[3] == Box(5.0, 2.5)
    with pytest.raises(ValueError, match=re.escape("extent[1, 1] = 0.0: expected > 0 (metres)")):
        Predictions(mean, np.ones((3, 1)), [[4.0, 2.0], [5.0, 0.0], [1.0, 1.0]], 2.0)


@pytest.mark.parametrize("times", [None, np.arange(1, 81) / 10.0])
def test_fresh_and_cached_checks_agree(times: np.ndarray | None) -> None:
    """S1 built twice: the first check on fresh objects equals a re-check of cached ones."""
    d = np.load(SCENES / "s1.npz")

    def build() -> tuple[Predictions, EgoPlans]:
        pred = Predictions(d["mean"], d["prob"], d["extent"], float(d["horizon"]))
        plans = EgoPlans.from_waypoints(
            d["ego_times"], d["ego_poses"], d["ego_extent"], float(d["ref_offset"])
        )
        return pred, plans

    cached = build()
    check(*cached, times=times)
    again = check(*cached, times=times)
    fresh = check(*build(), times=times)
    for name in ("collides", "first_time", "actor", "mode", "clearance", "pair_first_time"):
        np.testing.assert_array_equal(getattr(fresh, name), getattr(again, name), err_msg=name)
    assert again.collides.any() and not again.collides.all()


# -- heading-rate polynomials --------------------------------------------------------------------------------
@settings(max_examples=150, deadline=None)
@given(
    st.integers(0, 30),
    st.integers(1, 9),
    st.sampled_from([1e-3, 1.0, 1e6, 1e150]),
    st.integers(0, 2**32 - 1),
)
def test_heading_rate_rows_equal_the_reference(n: int, size: int, scale: float, seed: int) -> None:
    rng = np.random.default_rng(seed)
    coef = rng.normal(scale=scale, size=(n, 4, size))
    coef[rng.random((n, 4, size)) < 0.3] = 0.0  # padding and exact zeros, signs of zero included
    coef[rng.random((n, 4, size)) < 0.1] *= -0.0
    num, den, _ = heading_rate_polynomials(coef, effective_degree(coef))
    ref_num, ref_den = heading_rate_reference(coef)
    np.testing.assert_array_equal(num, ref_num)
    np.testing.assert_array_equal(den, ref_den)
    assert np.array_equal(np.signbit(num), np.signbit(ref_num))
