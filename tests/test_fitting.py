"""fit / max_corner_error: round trips, the split objective, refinement, weights, scales, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from polycheck.fitting import corner_errors, fit, max_corner_error
from polycheck.trajectory import PolyTrajectory


def smooth_trajectory(rng: np.random.Generator, degree: int, horizon: float, batch=()) -> PolyTrajectory:
    mean = rng.normal(size=(*batch, 4, degree + 1))
    mean[..., :2, :] *= 30.0
    mean[..., :2, 0] += rng.uniform(-500, 500, size=(*batch, 2))  # map coordinates are far from 0
    mean[..., 3, 0] += 3.0
    return PolyTrajectory(mean, horizon)


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**31),
    degree=st.integers(0, 8),
    extra=st.integers(0, 3),
    horizon=st.sampled_from([4.0, 8.0, 2.5]),
)
def test_polynomial_data_is_reproduced(seed: int, degree: int, extra: int, horizon: float) -> None:
    rng = np.random.default_rng(seed)
    truth = smooth_trajectory(rng, degree, horizon)
    times = np.linspace(0, horizon, int(horizon * 10) + 1)
    poses = truth.pose(times)
    fitted = fit(times, poses, min(degree + extra, 8))
    assert max_corner_error(fitted, times, poses, [4.5, 2.0]) < 1e-9


def test_batched_fit_equals_single_fits() -> None:
    rng = np.random.default_rng(7)
    times = np.linspace(0, 8, 81)
    poses = smooth_trajectory(rng, 4, 8.0, (3,)).pose(times) + rng.normal(scale=0.1, size=(3, 81, 3))
    batched = fit(times, poses, 2)
    for i in range(3):
        np.testing.assert_allclose(batched.mean[i], fit(times, poses[i], 2).mean, atol=1e-10)


def corner_objective(traj, times, poses, extent, weights=None):
    err = corner_errors(traj, times, poses, extent)
    w = np.ones(len(times)) if weights is None else weights
    return np.sum(w[:, None] * err**2, axis=(-1, -2))


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31), degree=st.integers(1, 4), noise=st.floats(0.01, 1.0))
def test_objective_splits_and_refinement_never_worse(seed: int, degree: int, noise: float) -> None:
    rng = np.random.default_rng(seed)
    times = np.linspace(0, 8, 81)
    truth = smooth_trajectory(rng, 5, 8.0)
    poses = truth.pose(times)
    poses[:, :2] += rng.normal(scale=noise, size=(81, 2))
    poses[:, 2] += rng.normal(scale=noise * 0.2, size=81)
    extent = np.array([4.7, 1.9])
    weights = rng.uniform(0.5, 2.0, size=81)
    traj, info = fit(times, poses, degree, extent=extent, weights=weights, return_info=True)
    direct = corner_objective(traj, times, poses, extent, weights)
    assert info.objective(extent) == pytest.approx(direct, rel=1e-9)
    assert corner_objective(info.linear, times, poses, extent, weights) == pytest.approx(
        info.objective(extent, refined=False), rel=1e-9
    )
    assert info.heading_refined <= info.heading_linear
    # the centroid part is the exact weighted least-squares optimum: no perturbation of it helps
    for _ in range(5):
        mean = np.array(traj.mean)
        mean[:2] += rng.normal(scale=1e-3, size=mean[:2].shape)
        assert corner_objective(PolyTrajectory(mean, 8.0), times, poses, extent, weights) >= direct
    # the box size does not change the minimiser
    np.testing.assert_allclose(
        fit(times, poses, degree, extent=[1.0, 1.0], weights=weights).mean, traj.mean, atol=1e-12
    )


def test_refined_heading_is_a_local_minimum() -> None:
    rng = np.random.default_rng(11)
    times = np.linspace(0, 8, 81)
    yaw = 0.8 * np.sin(times / 2.0) + rng.normal(scale=0.05, size=81)
    poses = np.stack([times * 10, np.zeros(81), yaw], axis=1)
    traj, info = fit(times, poses, 2, return_info=True)
    base = info.heading_refined
    for _ in range(20):
        mean = np.array(traj.mean)
        mean[2:] += rng.normal(scale=1e-4, size=mean[2:].shape)
        th = PolyTrajectory(mean, 8.0).pose(times)[:, 2]
        assert np.sum(np.sin((th - yaw) / 2) ** 2) >= base - 1e-15
    assert info.heading_refined < info.heading_linear


def test_heading_unwrapping_across_pi() -> None:
    times = np.linspace(0, 4, 41)
    theta = np.pi - 0.2 + 0.1 * times  # crosses +pi: recorded yaw jumps to -pi
    recorded = (theta + np.pi) % (2 * np.pi) - np.pi
    poses = np.stack([3.0 * times, -times, recorded], axis=1)
    traj = fit(times, poses, 2)
    assert max_corner_error(traj, times, poses, [4.0, 2.0]) < 1e-3


def test_weights_zero_out_samples() -> None:
    rng = np.random.default_rng(3)
    times = np.linspace(0, 4, 41)
    poses = smooth_trajectory(rng, 2, 4.0).pose(times)
    corrupted = poses.copy()
    corrupted[10] += [50.0, -50.0, 2.0]
    weights = np.ones(41)
    weights[10] = 0.0
    traj = fit(times, corrupted, 2, weights=weights)
    assert max_corner_error(traj, times, poses, [4.0, 2.0]) < 1e-9


def test_scales_round_trip_and_nan_yaw() -> None:
    times = np.linspace(0, 8, 81)
    b = np.stack([0.2 * np.exp(0.3 * times), 0.1 + 0 * times], axis=1)
    poses = np.stack([times, 0.5 * times, np.full(81, np.nan)], axis=1)
    traj = fit(times, poses, 1, scales=b, scale_degree=1)
    np.testing.assert_allclose(traj.scale(times), b, rtol=1e-10)
    np.testing.assert_allclose(traj.pose(times)[:, 2], 0.0)  # no heading information
    assert max_corner_error(traj, times, poses, [0.7, 0.7]) < 1e-12  # centroid distance for NaN yaw
    partly = poses.copy()
    partly[::2, 2] = 0.25
    np.testing.assert_allclose(fit(times, partly, 1).pose(times)[:, 2], 0.25, atol=1e-9)


def test_horizon_and_times_not_starting_at_zero() -> None:
    times = np.linspace(1.0, 5.0, 41)
    truth = smooth_trajectory(np.random.default_rng(5), 3, 8.0)
    poses = truth.pose(times)
    traj = fit(times, poses, 3, horizon=8.0)
    assert traj.horizon == 8.0
    np.testing.assert_allclose(traj.pose([0.0, 8.0]), truth.pose([0.0, 8.0]), atol=1e-6)


@pytest.mark.parametrize(
    ("args", "kwargs", "error", "match"),
    [
        (
            ([0, 1, 1, 2], np.zeros((4, 3)), 1),
            {},
            ValueError,
            r"times\[2\] = 1.0 s: expected strictly increasing",
        ),
        (([-1, 0, 1], np.zeros((3, 3)), 1), {}, ValueError, r"times\[0\] = -1.0 s"),
        (([0, 1, 2], np.zeros((3, 2)), 1), {}, ValueError, r"poses: expected shape \(\.\.\., 3, 3\)"),
        (([0, 1, 2], np.zeros((4, 3)), 1), {}, ValueError, r"poses: expected shape"),
        (([0, 1, 2], [[0, 0, 0], [np.nan, 0, 0], [0, 0, 0]], 1), {}, ValueError, r"poses\[1, 0\]"),
        (([0, 1, 2], [[0, 0, 0], [0, 0, np.inf], [0, 0, 0]], 1), {}, ValueError, r"poses\[1, 2\]"),
        (([0, 1, 2], np.zeros((3, 3)), 3), {}, ValueError, "degree 3 needs at least 4 samples"),
        (([0, 1, 2], np.zeros((3, 3)), 9), {}, ValueError, "degree = 9"),
        (([0, 1, 2], np.zeros((3, 3)), 1.0), {}, TypeError, "degree"),
        (([0, 1, 2], np.zeros((3, 3)), 1), {"weights": [1, -1, 1]}, ValueError, r"weights\[1\] = -1.0"),
        (([0, 1, 2], np.zeros((3, 3)), 1), {"weights": [0, 0, 1]}, ValueError, "weight > 0"),
        (([0, 1, 2], np.zeros((3, 3)), 1), {"weights": [1, 1]}, ValueError, r"weights: expected shape \(3\)"),
        (([0, 1, 2], np.zeros((3, 3)), 1), {"extent": [4, 0]}, ValueError, r"extent\[1\] = 0.0"),
        (([0, 1, 2], np.zeros((3, 3)), 1), {"scales": np.zeros((3, 2))}, ValueError, r"scales\[0, 0\] = 0.0"),
        (([0, 1, 2], np.zeros((3, 3)), 1), {"scales": np.ones((3, 3))}, ValueError, "C in \\(2, 4\\)"),
        (
            ([0, 1, 2], np.zeros((3, 3)), 1),
            {"horizon": 1.5},
            ValueError,
            r"times\[-1\] = 2.0 s: expected <= horizon",
        ),
        (([0.0], np.zeros((1, 3)), 0), {}, ValueError, "horizon= explicitly"),
    ],
)
def test_bad_input(args, kwargs, error, match) -> None:
    with pytest.raises(error, match=match):
        fit(*args, **kwargs)
