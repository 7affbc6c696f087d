"""Predictions and EgoPlans: constructors, padding, concatenation, validation, empty batches."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from hypothesis import given, note, settings
from hypothesis import strategies as st

from polycheck.checking import check
from polycheck.plans import EgoPlans
from polycheck.predictions import Actor, PolyMode, Predictions, WaypointMode, WaypointTrajectory
from polycheck.shapes import Box, Circle
from polycheck.trajectory import PolyTrajectory


def poly_mean(rng: np.random.Generator, degree: int) -> np.ndarray:
    mean = rng.normal(size=(4, degree + 1))
    mean[:2] *= 10.0
    mean[3, 0] += 3.0  # heading well defined
    return mean


# -- Predictions.from_waypoints ---------------------------------------------------------------------------
def test_from_waypoints_linear_and_shortest_arc() -> None:
    times = np.array([0.0, 1.0, 3.0])
    poses = np.array([[[[0.0, 0.0, 3.0], [2.0, 4.0, -3.0], [2.0, 8.0, -3.0]]]])  # 3.0 -> -3.0 through pi
    pred = Predictions.from_waypoints(times, poses, [[1.0]], [[4.0, 2.0]])
    assert pred.kind[0, 0] == 1
    assert pred.horizon == 3.0
    got = pred.pose(0, 0, [0.0, 0.5, 1.0, 2.0, 3.0])
    np.testing.assert_allclose(got[:, :2], [[0, 0], [1, 2], [2, 4], [2, 6], [2, 8]], atol=1e-12)
    # heading goes the short way round: at t = 0.5 it is pi (not 0)
    assert math.isclose(math.cos(got[1, 2]), -1.0, abs_tol=1e-12)
    np.testing.assert_allclose(np.cos(got[[0, 2, 4], 2]), np.cos([3.0, -3.0, -3.0]), atol=1e-12)


def test_from_waypoints_bad_input_names_field_and_index() -> None:
    times = np.array([0.0, 1.0, 2.0])
    poses = np.zeros((2, 1, 3, 3))
    poses[1, 0, 2, 1] = np.nan
    with pytest.raises(ValueError, match=re.escape("poses[1, 0, 2, 1]")):
        Predictions.from_waypoints(times, poses, [[1.0], [1.0]], [[4, 2], [4, 2]])
    with pytest.raises(ValueError, match=re.escape("times[2]")):
        Predictions.from_waypoints([0.0, 1.0, 1.0], np.zeros((1, 1, 3, 3)), [[1.0]], [[4, 2]])
    with pytest.raises(ValueError, match=re.escape("scales[0, 0, 1, 0]")):
        scales = np.ones((1, 1, 3, 2))
        scales[0, 0, 1, 0] = -1.0
        Predictions.from_waypoints(times, np.zeros((1, 1, 3, 3)), [[1.0]], [[4, 2]], scales=scales)


# -- Predictions constructor ---------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("field", "kwargs", "pattern"),
    [
        ("mean NaN", {"mean_nan": (1, 0, 2, 1)}, "mean[1, 0, 2, 1]"),
        ("negative extent", {"extent": [[4.0, 2.0], [-1.0, 2.0]]}, "extent[1, 0]"),
        ("prob > 1", {"prob": [[0.5, 1.5], [0.5, 0.5]]}, "prob[0, 1]"),
        ("prob < 0", {"prob": [[0.5, 0.5], [-0.1, 0.5]]}, "prob[1, 0]"),
        ("prob sum", {"prob": [[0.5, 0.5], [0.6, 0.5]]}, "prob[1]"),
        ("prob shape", {"prob": [[0.5, 0.5, 0.0], [0.5, 0.5, 0.0]]}, "prob"),
        ("horizon", {"horizon": 0.0}, "horizon"),
        ("log_scale shape", {"log_scale": np.zeros((2, 2, 3, 2))}, "log_scale"),
    ],
)
def test_predictions_bad_input(field: str, kwargs: dict, pattern: str) -> None:
    rng = np.random.default_rng(0)
    mean = np.stack([np.stack([poly_mean(rng, 2) for _ in range(2)]) for _ in range(2)])
    if "mean_nan" in kwargs:
        mean[kwargs.pop("mean_nan")] = np.nan
    args = {"prob": [[0.5, 0.5], [0.5, 0.5]], "extent": [[4.0, 2.0], [4.0, 2.0]], "horizon": 5.0}
    args.update(kwargs)
    with pytest.raises(ValueError, match=re.escape(pattern)):
        Predictions(mean, args.pop("prob"), args.pop("extent"), args.pop("horizon"), **args)


def test_predictions_m_zero_and_probability_slack() -> None:
    with pytest.raises(ValueError, match="M = 0"):
        Predictions(np.zeros((2, 0, 4, 2)), np.zeros((2, 0)), [[4, 2], [4, 2]], 5.0)
    rng = np.random.default_rng(1)
    mean = np.stack([poly_mean(rng, 1), poly_mean(rng, 1)])[None]
    Predictions(mean, [[0.5, 0.5 + 5e-7]], [[4, 2]], 5.0)  # within 1 + 1e-6: accepted, not renormalised
    low = Predictions(mean, [[0.2, 0.3]], [[4, 2]], 5.0)
    np.testing.assert_array_equal(low.prob, [[0.2, 0.3]])
    with pytest.raises(ValueError, match=re.escape("prob[0]")):
        Predictions(mean, [[0.5, 0.5 + 2e-6]], [[4, 2]], 5.0)


# -- from_actors: ragged padding is exact --------------------------------------------------------------------
@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_from_actors_ragged_padding_is_exact(seed: int) -> None:
    note(f"seed={seed!r}")
    rng = np.random.default_rng(seed)
    T = float(rng.uniform(2.0, 10.0))
    actors = []
    given_modes = []
    for a in range(int(rng.integers(1, 5))):
        modes: list[PolyMode | WaypointMode] = []
        for _ in range(int(rng.integers(1, 4))):
            if rng.random() < 0.6:
                degree = int(rng.integers(0, 9))
                ls = rng.normal(size=(int(rng.choice([2, 4])), int(rng.integers(1, 4)))) * 0.3
                modes.append(PolyMode(poly_mean(rng, degree), float(rng.uniform(0.0, 0.3)), ls))
            else:
                k = int(rng.integers(1, 7))
                times = np.sort(rng.uniform(0.0, T, k)) + np.arange(k) * 1e-3
                poses = rng.normal(size=(k, 3)) * [10.0, 10.0, 2.0]
                modes.append(WaypointMode(times, poses, float(rng.uniform(0.0, 0.3))))
        shape = Box(float(rng.uniform(1, 5)), float(rng.uniform(1, 3))) if rng.random() < 0.7 else Circle(1.0)
        actors.append(Actor(f"id{a}", shape, modes, float(rng.uniform(-3, 3))))
        given_modes.append(modes)
    pred = Predictions.from_actors(actors, horizon=T)
    assert pred.n_modes == max(len(m) for m in given_modes)
    assert pred.ids == tuple(f"id{a}" for a in range(len(actors)))
    for a, modes in enumerate(given_modes):
        # padding modes: probability 0, never take part
        assert (pred.prob[a, len(modes) :] == 0).all()
        assert not pred.participating()[a, len(modes) :].any()
        for m, mode in enumerate(modes):
            assert pred.prob[a, m] == mode.probability
            if isinstance(mode, PolyMode):
                d = np.asarray(mode.mean).shape[1]
                np.testing.assert_array_equal(pred.mean[a, m, :, :d], mode.mean)
                assert (pred.mean[a, m, :, d:] == 0).all()
                t = np.linspace(0.0, T, 7)
                expected = PolyTrajectory(mode.mean, T).values(t)
                got = pred.trajectory(a, m).values(t)
                np.testing.assert_allclose(got, expected, rtol=1e-13, atol=1e-12)
                if mode.log_scale is not None and pred.log_scale is not None:
                    ls = np.asarray(mode.log_scale)
                    np.testing.assert_array_equal(pred.log_scale[a, m, :2, : ls.shape[1]], ls[:2])
                    assert (pred.log_scale[a, m, :2, ls.shape[1] :] == 0).all()
            else:
                assert pred.kind[a, m] == 1
                unwrapped = np.array(mode.poses, dtype=float)
                unwrapped[:, 2] = np.unwrap(unwrapped[:, 2])  # linear along the shortest arc
                traj = WaypointTrajectory(mode.times, unwrapped)
                tt = np.asarray(mode.times)
                t = np.linspace(tt[0], tt[-1], 9)
                got = pred.pose(a, m, t)
                expected = traj.pose(t)
                np.testing.assert_allclose(got[:, :2], expected[:, :2], atol=1e-12)
                np.testing.assert_allclose(np.cos(got[:, 2] - expected[:, 2]), 1.0, atol=1e-12)
                assert pred.start_time[a, m] == tt[0] and pred.end_time[a, m] == tt[-1]


def test_from_actors_bad_input_names_the_mode() -> None:
    good = PolyMode(poly_mean(np.random.default_rng(0), 2), 0.5)
    bad = np.full((4, 3), np.nan)
    with pytest.raises(ValueError, match=re.escape("actors[1].modes[0].mean")):
        Predictions.from_actors(
            [Actor("a", Box(4, 2), [good]), Actor("b", Box(4, 2), [PolyMode(bad, 0.5)])], 5.0
        )
    with pytest.raises(ValueError, match=re.escape("actors[0].modes")):
        Predictions.from_actors([Actor("a", Box(4, 2), [])], 5.0)
    with pytest.raises(ValueError, match=re.escape("actors[0].modes[1].probability")):
        Predictions.from_actors([Actor("a", Box(4, 2), [good, PolyMode(good.mean, math.nan)])], 5.0)
    with pytest.raises(ValueError, match="horizon"):
        Predictions.from_actors([Actor("a", Box(4, 2), [good])])


def test_concat_of_mixed_kinds() -> None:
    rng = np.random.default_rng(3)
    poly = Predictions(
        np.stack([poly_mean(rng, 3), poly_mean(rng, 3)])[None], [[0.4, 0.6]], [[4, 2]], 6.0, ids=["p"]
    )
    times = np.array([0.0, 2.0, 4.0])
    poses = rng.normal(size=(2, 1, 3, 3))
    wp = Predictions.from_waypoints(
        times, poses, [[1.0], [0.7]], [[4, 2], [1, 1]], ids=["w0", "w1"], shapes=[None, Circle(0.5)]
    )
    both = Predictions.concat(poly, wp)
    assert both.n_actors == 3 and both.n_modes == 2
    assert both.ids == ("p", "w0", "w1")
    assert both.horizon == 6.0
    np.testing.assert_array_equal(both.kind, [[0, 0], [1, 0], [1, 0]])
    np.testing.assert_array_equal(both.prob, [[0.4, 0.6], [1.0, 0.0], [0.7, 0.0]])
    assert isinstance(both.shapes[2], Circle)
    t = np.linspace(0.0, 4.0, 5)
    np.testing.assert_allclose(both.pose(0, 1, t), poly.pose(0, 1, t), atol=1e-12)
    np.testing.assert_allclose(both.pose(2, 0, t), wp.pose(1, 0, t), atol=1e-12)
    assert both.end_time[1, 0] == 4.0
    with pytest.raises(ValueError, match="unique"):
        Predictions.concat(wp, wp)


# -- EgoPlans ------------------------------------------------------------------------------------------------
def test_plans_nan_padding_and_end_time() -> None:
    times = np.array([0.0, 1.0, 2.0, 3.0])
    poses = np.zeros((3, 4, 3))
    poses[:, :, 0] = np.arange(4) * 5.0
    poses[1, 2:] = np.nan  # ends at t = 1 by padding
    plans = EgoPlans.from_waypoints(times, poses, [4.0, 2.0])
    np.testing.assert_array_equal(plans.end_time, [3.0, 1.0, 3.0])
    with pytest.raises(ValueError, match="t"):
        plans.pose(1, [1.5])
    explicit = EgoPlans.from_waypoints(
        times, np.where(np.isnan(poses), 0.0, poses), [4.0, 2.0], end_time=[3.0, 1.0, 2.0]
    )
    np.testing.assert_array_equal(explicit.end_time, [3.0, 1.0, 2.0])
    np.testing.assert_allclose(explicit.pose(2, [2.0])[0], [10.0, 0.0, 0.0])
    bad = poses.copy()
    bad[2, 1, 1] = np.nan
    with pytest.raises(ValueError, match=re.escape("poses[2, 1]")):
        EgoPlans.from_waypoints(times, bad, [4.0, 2.0])  # a NaN inside the plan, finite waypoints after it
    with pytest.raises(ValueError, match=re.escape("times[0, 2]")):
        EgoPlans.from_waypoints([0.0, 1.0, 1.0, 2.0], poses[:1] * 0, [4.0, 2.0])
    with pytest.raises(ValueError, match=re.escape("extent[1, 1]")):
        EgoPlans.from_waypoints(times, poses * 0, [[4.0, 2.0], [4.0, 0.0], [4.0, 2.0]])
    with pytest.raises(ValueError, match=re.escape("poses[0]")):
        EgoPlans.from_waypoints(times, np.full((1, 4, 3), np.nan), [4.0, 2.0])
    with pytest.raises(ValueError, match="K = 0"):
        EgoPlans.from_waypoints(np.zeros(0), np.zeros((1, 0, 3)), [4.0, 2.0])


def test_end_time_between_waypoints_is_kept() -> None:
    """``end_time`` is when the plan ends: a plan ending between two finite waypoints is checked up to it."""
    times = np.array([0.0, 1.0, 2.0, 3.0])
    poses = np.zeros((1, 4, 3))
    poses[0, :, 0] = np.arange(4) * 5.0
    plans = EgoPlans.from_waypoints(times, poses, [4.0, 2.0], end_time=[2.5])
    assert plans.end_time[0] == 2.5
    np.testing.assert_allclose(plans.pose(0, [2.5])[0], [12.5, 0.0, 0.0])


def test_single_waypoint_plan_and_ref_offset() -> None:
    plans = EgoPlans.from_waypoints([2.0], [[[1.0, 2.0, math.pi / 2]]], [4.0, 2.0], ref_offset=1.5)
    assert plans.start_time[0] == plans.end_time[0] == 2.0
    np.testing.assert_allclose(plans.box_pose(0, [2.0])[0], [1.0, 3.5, math.pi / 2], atol=1e-12)


def test_polynomial_plans_keep_their_horizons() -> None:
    rng = np.random.default_rng(4)
    a = EgoPlans.from_polynomials(np.stack([poly_mean(rng, 3)]), 4.0, [4.0, 2.0])
    b = EgoPlans.from_polynomials(
        np.stack([poly_mean(rng, 5), poly_mean(rng, 5)]), [6.0, 8.0], [4.5, 2.0], 1.0
    )
    c = EgoPlans.from_waypoints([0.0, 3.0], np.zeros((1, 2, 3)), [4.0, 2.0])
    both = EgoPlans.concat(a, b, c)
    np.testing.assert_array_equal(both.end_time, [4.0, 6.0, 8.0, 3.0])
    np.testing.assert_array_equal(both.kind, [0, 0, 0, 1])
    t = np.array([0.0, 2.0, 4.0])
    np.testing.assert_allclose(both.pose(0, t), a.pose(0, t), atol=1e-12)
    np.testing.assert_allclose(both.pose(2, t), b.pose(1, t), atol=1e-12)
    np.testing.assert_allclose(both.box_pose(2, t), b.box_pose(1, t), atol=1e-12)
    with pytest.raises(ValueError, match=re.escape("horizon[1]")):
        EgoPlans.from_polynomials(np.stack([poly_mean(rng, 1)] * 2), [1.0, -1.0], [4.0, 2.0])


# -- empty batches are legal ---------------------------------------------------------------------------------
@pytest.mark.parametrize("times", [None, [0.5, 1.0]])
def test_zero_actors_or_plans(times: list[float] | None) -> None:
    rng = np.random.default_rng(5)
    plans = EgoPlans.from_waypoints([0.0, 2.0], rng.normal(size=(3, 2, 3)), [4.0, 2.0])
    no_actors = Predictions(np.zeros((0, 2, 4, 3)), np.zeros((0, 2)), np.zeros((0, 2)), 2.0)
    res = check(no_actors, plans, times=times)
    assert res.collides.shape == (3,) and not res.collides.any()
    assert res.pair_first_time.shape == (3, 0)
    assert np.isnan(res.first_time).all() and (res.actor == -1).all()
    assert (res.clearance == np.inf).all()
    actors = Predictions(poly_mean(rng, 2)[None, None], [[1.0]], [[4.0, 2.0]], 2.0)
    no_plans = EgoPlans.from_waypoints([0.0, 2.0], np.zeros((0, 2, 3)), [4.0, 2.0])
    res = check(actors, no_plans, times=times)
    assert res.collides.shape == (0,) and res.pair_first_time.shape == (0, 1)
    res = check(no_actors, no_plans, times=times)
    assert res.collides.shape == (0,)


def test_box_sizes_beyond_float_range_or_not_numbers_are_named() -> None:
    with pytest.raises(ValueError, match="length: an integer beyond the float range"):
        Box(10**400, 1.0)
    with pytest.raises(ValueError, match=re.escape("width = nan")):
        Box(1.0, float("nan"))
    with pytest.raises(TypeError, match="length: expected a real number"):
        Box("4.5", 1.0)  # type: ignore[arg-type]
    assert Box(np.float32(4.5), np.int64(2)) == Box(4.5, 2.0)
