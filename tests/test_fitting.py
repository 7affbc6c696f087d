"""fit / max_corner_error: round trips, the split objective, refinement, weights, scales, bad input; the
batched refinement against the per-series reference it replaced; bounded work."""

from __future__ import annotations

import threading

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from polycheck import basis, fitting
from polycheck.fitting import HEADING_NORM_FLOOR, corner_errors, fit, max_corner_error
from polycheck.tracks import read_tracks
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


# -- the reference: the per-series refinement that fit() ran before it was batched, kept verbatim (apart from
# names) as the slow, obvious implementation the batched one is checked against. One series at a time, a
# pure-Python loop of damped Gauss–Newton steps, 9 trial steps per iteration from an SVD of the Jacobian.


def _reference_wrap(angle):
    return (angle + np.pi) % (2.0 * np.pi) - np.pi


def _reference_cost(params, design, theta, w):
    size = design.shape[1]
    s = design @ params[:size]
    c = design @ params[size:]
    half = 0.5 * _reference_wrap(np.arctan2(s, c) - theta)
    return float(np.sum(w * np.sin(half) ** 2))


def _reference_gauge(params, design):
    size = design.shape[1]
    norm2 = np.mean((design @ params[:size]) ** 2 + (design @ params[size:]) ** 2)
    return params / np.sqrt(norm2) if norm2 > 0 else params


def _reference_lstsq(design, target, weights):
    root = np.sqrt(weights)[:, None]
    solution, *_ = np.linalg.lstsq(design * root, target * root, rcond=None)
    return solution


def _reference_cross_product_start(design, theta, w):
    root = np.sqrt(w)[:, None]
    system = (
        np.concatenate([np.cos(theta)[:, None] * design, -np.sin(theta)[:, None] * design], axis=1) * root
    )
    _, sigma, vt = np.linalg.svd(system, full_matrices=True)
    sigma = np.concatenate([sigma, np.zeros(vt.shape[0] - sigma.shape[0])])
    null = vt[sigma <= max(sigma[0] * 1e-10, sigma[-1])].T
    size = design.shape[1]
    align = np.concatenate([(w * np.sin(theta)) @ design, (w * np.cos(theta)) @ design])
    direction = null @ (null.T @ align)
    norm = np.linalg.norm(direction)
    params = direction / norm if norm > 0 else null[:, 0]
    if np.sum(w * (np.sin(theta) * (design @ params[:size]) + np.cos(theta) * (design @ params[size:]))) < 0:
        params = -params
    return _reference_gauge(params, design)


def _reference_min_norm(params, dense):
    size = dense.shape[1]
    return float(np.min(np.hypot(dense @ params[:size], dense @ params[size:])))


def _reference_refine(params, design, theta, w, max_iterations, dense):
    floor = min(HEADING_NORM_FLOOR, 0.5 * _reference_min_norm(params, dense))
    size = design.shape[1]
    root = np.sqrt(w)
    cost = _reference_cost(params, design, theta, w)
    truncations = (1e-14, 1e-10)
    dampings = (1e-16, 1e-12, 1e-8, 1e-4, 1e-2, 1.0, 1e2)
    accepted = 0
    for _ in range(max_iterations):
        if cost <= 1e-30:
            break
        s = design @ params[:size]
        c = design @ params[size:]
        norm2 = s * s + c * c
        half = 0.5 * _reference_wrap(np.arctan2(s, c) - theta)
        dtheta = np.concatenate([(c / norm2)[:, None] * design, (-s / norm2)[:, None] * design], axis=1)
        jac = np.vstack(
            [
                (root * 0.5 * np.cos(half))[:, None] * dtheta,
                (2.0 / len(s)) * np.concatenate([s @ design, c @ design])[None, :],
            ]
        )
        residual = np.concatenate([root * np.sin(half), [np.mean(norm2) - 1.0]])
        u, sigma, vt = np.linalg.svd(jac, full_matrices=False)
        projected = u.T @ residual
        safe = np.where(sigma > 0, sigma, 1.0)
        gains = [np.where(sigma > sigma[0] * k, 1.0 / safe, 0.0) for k in truncations]
        gains += [sigma / (sigma**2 + mu * sigma[0] ** 2) for mu in dampings]
        trials = params[None, :] - (np.array(gains) * projected[None, :]) @ vt
        ts, tc = trials[:, :size] @ design.T, trials[:, size:] @ design.T
        scale = np.sqrt(np.mean(ts**2 + tc**2, axis=1))[:, None]
        trials, ts, tc = trials / scale, ts / scale, tc / scale
        half_t = 0.5 * _reference_wrap(np.arctan2(ts, tc) - theta[None, :])
        costs = (np.sin(half_t) ** 2) @ w
        norms = np.min(np.hypot(trials[:, :size] @ dense.T, trials[:, size:] @ dense.T), axis=1)
        costs = np.where(norms >= floor, costs, np.inf)
        pick = int(np.argmin(costs))
        best_cost = float(costs[pick])
        if not best_cost < cost:
            break
        converged = cost - best_cost <= 1e-10 * cost
        params, cost = trials[pick], best_cost
        accepted += 1
        if converged:
            break
    return params, cost, accepted


def reference_headings(times, poses, degree, weights=None, max_iterations=100):
    """``(heading_linear, heading_refined)`` of every series, batch-shaped, the way fit() computed them."""
    times = np.asarray(times, dtype=float)
    poses = np.asarray(poses, dtype=float)
    n_samples = len(times)
    design = basis.vandermonde(times / times[-1], degree)
    w = np.ones(n_samples) if weights is None else np.asarray(weights, dtype=float)
    flat = poses.reshape(-1, n_samples, 3)
    linear, refined = np.zeros(len(flat)), np.zeros(len(flat))
    for b in range(len(flat)):
        yaw = flat[b, :, 2]
        known = np.isfinite(yaw)
        wb = np.where(known, w, 0.0)
        if np.count_nonzero(wb) == 0:
            continue
        theta = np.zeros(n_samples)
        theta[known] = np.unwrap(yaw[known])
        q, r = np.linalg.qr(design[known])
        th, wk = theta[known], wb[known]
        tau_k = times[known] / times[-1]
        fine = np.concatenate(
            [tau_k, (tau_k[:-1, None] + np.diff(tau_k)[:, None] * np.array([0.25, 0.5, 0.75])).ravel()]
        )
        dense = np.linalg.solve(r.T, basis.vandermonde(fine, degree).T).T
        sol = _reference_lstsq(q, np.stack([np.sin(th), np.cos(th)], axis=1), wk)
        params = _reference_gauge(np.concatenate([sol[:, 0], sol[:, 1]]), q)
        linear[b] = _reference_cost(params, q, th, wk)
        mean_dir = np.arctan2(np.sum(wk * np.sin(th)), np.sum(wk * np.cos(th)))
        ones = q.T @ np.ones(q.shape[0])
        starts = [
            params,
            _reference_cross_product_start(q, th, wk),
            _reference_gauge(np.concatenate([np.sin(mean_dir) * ones, np.cos(mean_dir) * ones]), q),
        ]
        best_cost = np.inf
        for start in starts:
            if _reference_min_norm(start, dense) < HEADING_NORM_FLOOR:
                continue
            _, cand_cost, _ = _reference_refine(start, q, th, wk, max_iterations, dense)
            best_cost = min(best_cost, cand_cost)
        refined[b] = best_cost
    return linear.reshape(poses.shape[:-2]), refined.reshape(poses.shape[:-2])


def not_worse(objective, reference):
    """The batched refinement's objective is at most the reference's, to rounding."""
    return np.all(objective <= reference + 1e-12 + 1e-9 * reference)


def _at_most(coef, bound):
    """Scale polynomials ``coef (..., 2, k)`` over [0, 1] so that each pair's norm stays below ``bound``."""
    grid = np.linspace(0.0, 1.0, 201)[:, None] ** np.arange(coef.shape[-1])
    largest = np.max(np.hypot(coef[..., 0, :] @ grid.T, coef[..., 1, :] @ grid.T), axis=-1)
    return coef * np.minimum(1.0, bound / np.maximum(largest, 1e-300))[..., None, None]


def heading_case(seed, degree, truth_degree, noise, kind, batch, n_samples, gaps):
    """``(times, poses, degree)``: yaw from a polynomial (s, c) of ``truth_degree`` (see heading_cases).

    The truth keeps ``|(s, c)|`` at least 3x the floor (for the gauge ``mean(s^2 + c^2) = 1``): the optimum
    is the truth, not a point on the floor.
    """
    rng = np.random.default_rng(seed)
    horizon = 4.0
    times = np.linspace(0.0, horizon, n_samples)
    tau = times / horizon
    coef = rng.normal(size=(*batch, 2, truth_degree + 1))
    if kind == "reversing" and truth_degree >= 1:
        # (s, c) = (s0, 2 (tau - centre)) plus a little: c changes sign while |s| >= s0 / 2, and the heading
        # turns by about pi
        s0 = rng.uniform(0.15, 0.4, size=(*batch, 1)) * rng.choice([-1.0, 1.0], size=(*batch, 1))
        coef = _at_most(coef, 0.5 * np.abs(s0[..., 0]))
        coef[..., 0, :1] += s0
        coef[..., 1, 0] -= 2.0 * rng.uniform(0.2, 0.8, size=batch)
        coef[..., 1, 1] += 2.0
    elif kind == "stop-and-go" and truth_degree >= 2:
        # (s, c) = (tau - centre)^2 along + dip across, plus a little: |(s, c)| comes down to dip / 2 or so
        centre = rng.uniform(0.2, 0.8, size=(*batch, 1))
        dip = rng.uniform(0.08, 0.2, size=(*batch, 1))
        phi = rng.uniform(-np.pi, np.pi, size=batch)
        along = np.stack([np.sin(phi), np.cos(phi)], axis=-1)
        across = np.stack([np.cos(phi), -np.sin(phi)], axis=-1)
        coef = _at_most(coef, 0.5 * dip[..., 0])
        coef[..., :, 0] += along * centre**2 + dip * across
        coef[..., :, 1] += -2.0 * along * centre
        coef[..., :, 2] += along
    else:  # driving on: (s, c) = (0, 3) plus a polynomial of norm at most 2
        coef = _at_most(coef, 2.0)
        coef[..., 1, 0] += 3.0
    powers = tau[:, None] ** np.arange(truth_degree + 1)
    s = np.einsum("...k,tk->...t", coef[..., 0, :], powers)
    c = np.einsum("...k,tk->...t", coef[..., 1, :], powers)
    poses = np.zeros((*batch, n_samples, 3))
    poses[..., 0] = 5.0 * times
    poses[..., 2] = _reference_wrap(np.arctan2(s, c) + rng.normal(scale=noise, size=s.shape))
    if gaps:  # a different set of missing yaws per series, degree + 2 known at least
        missing = rng.random(size=(*batch, n_samples)) < 0.3
        for row in missing.reshape(-1, n_samples):
            row[rng.choice(n_samples, size=degree + 2, replace=False)] = False
        poses[..., 2] = np.where(missing, np.nan, poses[..., 2])
    return times, poses, degree


@st.composite
def heading_cases(draw):
    """Noise-free yaw series of every kind: the objective's minimum is zero, at the truth (or close to it).

    The truth is a polynomial (s, c) of the fitted degree or lower (then a multiple of it by any positive
    polynomial fits too, and the cross-product start may pick one that crosses the floor): driving on,
    reversing ((s, c) crosses near the origin: the heading turns by about pi) or stop-and-go (|(s, c)|
    dips close to 0 and the heading swings round and back); some series miss yaw at random samples, a
    different set per series. A reversing truth may come closer to the origin than the floor allows; the
    optimum then sits on the floor, a little above zero. Noisy yaw
    is left to test_no_worse_than_the_reference_on_recorded_tracks: there the objective has many local
    minima (the fit bends (s, c) towards the floor to follow the noise), which one a local method ends in
    depends on its path, and at 100 iterations it has often not settled; even the reference run in a
    rotated basis (the same algorithm, other rounding) ends up to a few percent higher on 1 series in 10.
    """
    degree = draw(st.integers(0, 8))
    return heading_case(
        draw(st.integers(0, 2**32 - 1)),
        degree,
        draw(st.integers(0, degree)),
        0.0,
        draw(st.sampled_from(["driving", "reversing", "stop-and-go"])),
        draw(st.sampled_from([(), (3,), (2, 2)])),
        draw(st.integers(degree + 3, 40)),
        draw(st.booleans()),
    )


@settings(max_examples=60, deadline=None)
@given(case=heading_cases())
def test_refinement_reaches_the_reference_optimum(case) -> None:
    times, poses, degree = case
    traj, info = fit(times, poses, degree, return_info=True)
    linear, refined = reference_headings(times, poses, degree)
    np.testing.assert_allclose(info.heading_linear, linear, rtol=1e-9, atol=1e-12)
    assert not_worse(info.heading_refined, refined), (info.heading_refined, refined)
    assert np.all(info.iterations <= 100)
    assert np.all(np.isfinite(traj.mean))


def recorded_windows(sample_dir, count, horizon=8.0):
    """``(times, poses (count, K, 3))``: the first ``horizon`` s of NGSIM tracks sampled at exactly 10 Hz."""
    times = np.linspace(0.0, horizon, round(horizon * 10) + 1)
    windows = []
    for track in read_tracks(sample_dir / "ngsim_tracks.csv.gz").iter_tracks():
        t = track.t - track.t[0]
        at = np.searchsorted(t, times - 1e-6)
        if at[-1] < len(t) and np.abs(t[np.minimum(at, len(t) - 1)] - times).max() < 1e-3:
            windows.append(np.concatenate([track.xy[at], track.yaw[at, None]], axis=1))
        if len(windows) == count:
            break
    return times, np.array(windows)


def test_no_worse_than_the_reference_on_recorded_tracks(SAMPLE_DIR) -> None:
    # Recorded yaw is noisy and the degree cannot follow every turn: the regime where the objective has
    # many local minima and 100 iterations often do not settle (see heading_cases). There the batched
    # refinement must do at least as well as the reference on the whole: a lower total, and a higher
    # objective (another local minimum) on few windows. Measured on these 24: 15 lower, 8 equal, 1 higher
    # by 1e-5 relative; total 0.3435 against the reference's 0.3626.
    times, poses = recorded_windows(SAMPLE_DIR, 24)
    _, info = fit(times, poses, 3, return_info=True)
    _, refined = reference_headings(times, poses, 3)
    assert info.heading_refined.sum() < refined.sum()
    higher = ~(info.heading_refined <= refined + 1e-12 + 1e-9 * refined)
    assert np.count_nonzero(higher) <= 3, (info.heading_refined[higher], refined[higher])


def test_a_fit_does_not_depend_on_its_batch(monkeypatch) -> None:
    # Batched steps are computed per series (stacked products): the heading of a series fitted alone, in
    # a batch with other gap patterns, or in a chunk of two, is the same to the last bit.
    times, poses, degree = heading_case(5, 3, 3, 0.05, "driving", (7,), 30, True)
    poses[2, :, 2] = poses[1, :, 2]  # two series with the same known-yaw pattern: one group
    alone = np.stack([fit(times, poses[i], degree).mean[2:] for i in range(len(poses))])
    np.testing.assert_array_equal(fit(times, poses, degree).mean[:, 2:], alone)
    monkeypatch.setattr(fitting, "_CHUNK_SAMPLES", 3 * 2 * len(times))
    np.testing.assert_array_equal(fit(times, poses, degree).mean[:, 2:], alone)


def test_max_iterations_bounds_the_refinement() -> None:
    times, poses, degree = heading_case(11, 4, 4, 0.05, "stop-and-go", (4,), 40, False)
    previous = None
    for cap in (0, 1, 3, 10, 100):
        _, info = fit(times, poses, degree, max_iterations=cap, return_info=True)
        assert np.all(info.iterations <= cap)
        assert np.all(info.heading_refined <= info.heading_linear)
        if previous is not None:  # the same path, cut later
            assert np.all(info.heading_refined <= previous)
        previous = info.heading_refined


def test_ten_thousand_waypoints_fit_in_bounded_time() -> None:
    # A hang detector, not a timing test: one 10,000-waypoint series at degree 8 (the service's large
    # modes) once took minutes (an n x n SVD); now it is linear in the samples.
    rng = np.random.default_rng(3)
    times = np.linspace(0.0, 1000.0, 10_000)
    poses = smooth_trajectory(rng, 5, 1000.0).pose(times)
    poses[:, 2] += rng.normal(scale=0.02, size=len(times))
    result = []
    worker = threading.Thread(
        target=lambda: result.append(fit(times, poses, 8, return_info=True)), daemon=True
    )
    worker.start()
    worker.join(timeout=20.0)
    assert not worker.is_alive(), "fit of 10,000 waypoints did not return within 20 s"
    traj, info = result[0]
    assert traj.degree == 8 and np.isfinite(traj.mean).all()
    assert info.heading_refined <= info.heading_linear
