"""PolyTrajectory: evaluation, kinematics, corners, frames, Bernstein bounds, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from polycheck import basis
from polycheck.trajectory import PolyTrajectory

finite = st.floats(-50, 50, allow_nan=False, allow_infinity=False)


def random_trajectory(
    rng: np.random.Generator, batch=(), degree=3, horizon=8.0, scales=False
) -> PolyTrajectory:
    mean = rng.normal(size=(*batch, 4, degree + 1))
    mean[..., :2, :] *= 20.0
    mean[..., 3, 0] += 3.0  # keep (s, c) away from the origin
    log_scale = rng.normal(size=(*batch, 4, 2)) * 0.5 if scales else None
    return PolyTrajectory(mean, horizon, log_scale, rng.uniform(-3, 3, size=batch) if batch else 0.3)


# -- evaluation and derivatives -------------------------------------------------------------------------
def test_values_closed_form() -> None:
    T = 4.0
    # x = 1 + 2 tau + 3 tau^2, y = -tau^3, s = tau, c = 1
    mean = np.array([[1.0, 2.0, 3.0, 0.0], [0.0, 0.0, 0.0, -1.0], [0.0, 1.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]])
    traj = PolyTrajectory(mean, T)
    t = np.array([0.0, 1.0, 2.5, 4.0])
    tau = t / T
    np.testing.assert_allclose(traj.pose(t)[:, 0], 1 + 2 * tau + 3 * tau**2, rtol=1e-14)
    np.testing.assert_allclose(traj.pose(t)[:, 2], np.arctan(tau), rtol=1e-14)
    np.testing.assert_allclose(traj.velocity(t)[:, 0], (2 + 6 * tau) / T, rtol=1e-14)
    np.testing.assert_allclose(traj.velocity(t)[:, 1], -3 * tau**2 / T, rtol=1e-14, atol=1e-16)
    np.testing.assert_allclose(traj.acceleration(t)[:, 0], 6 / T**2 + 0 * tau, rtol=1e-14)
    np.testing.assert_allclose(traj.acceleration(t)[:, 1], -6 * tau / T**2, rtol=1e-14, atol=1e-16)
    np.testing.assert_allclose(traj.jerk(t)[:, 1], -6 / T**3 + 0 * tau, rtol=1e-14)
    np.testing.assert_allclose(traj.jerk(t)[:, 0], 0.0, atol=1e-16)
    np.testing.assert_allclose(traj.heading_rate(t), 1 / (1 + tau**2) / T, rtol=1e-14)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31), degree=st.integers(0, 8), horizon=st.floats(0.5, 20))
def test_derivatives_match_finite_differences(seed: int, degree: int, horizon: float) -> None:
    rng = np.random.default_rng(seed)
    traj = random_trajectory(rng, (2,), degree, horizon)
    t = rng.uniform(0.01 * horizon, 0.99 * horizon, size=5)
    h = 1e-5 * horizon
    for order, method in ((1, traj.velocity), (2, traj.acceleration), (3, traj.jerk)):
        lower = traj.values(t - h, order - 1)[..., :2]
        upper = traj.values(t + h, order - 1)[..., :2]
        fd = (upper - lower) / (2 * h)
        scale = np.abs(fd).max() + np.abs(traj.values(t, order - 1)[..., :2]).max() / horizon
        np.testing.assert_allclose(method(t), fd, atol=1e-5 * scale)
    theta_up = np.unwrap(np.stack([traj.pose(t - h)[..., 2], traj.pose(t + h)[..., 2]]), axis=0)
    rate_fd = (theta_up[1] - theta_up[0]) / (2 * h)
    np.testing.assert_allclose(traj.heading_rate(t), rate_fd, atol=1e-5 * (np.abs(rate_fd).max() + 1))


def chebyshev_fit(func, degree: int, T: float) -> np.ndarray:
    """Power coefficients over tau of an interpolant at Chebyshev nodes (accurate for smooth func)."""
    nodes = 0.5 - 0.5 * np.cos(np.pi * (np.arange(degree + 1) + 0.5) / (degree + 1))
    return np.linalg.solve(basis.vandermonde(nodes, degree), func(nodes * T))


def test_curvature_of_a_circle() -> None:
    R, omega, T = 25.0, 0.2, 5.0  # 1 rad of arc at 5 m/s
    x = chebyshev_fit(lambda t: R * np.sin(omega * t), 8, T)
    y = chebyshev_fit(lambda t: R * (1 - np.cos(omega * t)), 8, T)
    s = chebyshev_fit(lambda t: np.sin(omega * t), 8, T)
    c = chebyshev_fit(lambda t: np.cos(omega * t), 8, T)
    traj = PolyTrajectory(np.stack([x, y, s, c]), T)
    t = np.linspace(0, T, 11)
    np.testing.assert_allclose(traj.curvature(t), 1 / R, rtol=1e-6)
    np.testing.assert_allclose(traj.speed(t), R * omega, rtol=1e-7)
    np.testing.assert_allclose(traj.lateral_acceleration(t), R * omega**2, rtol=1e-6)
    np.testing.assert_allclose(traj.longitudinal_acceleration(t), 0.0, atol=1e-6)
    np.testing.assert_allclose(traj.lateral_speed(t), 0.0, atol=1e-6)
    np.testing.assert_allclose(traj.heading_rate(t), omega, rtol=1e-6)


def test_curvature_of_a_parabola_is_exact() -> None:
    # x = tau, y = tau^2 with T = 1: kappa = 2 / (1 + 4 x^2)^(3/2)
    traj = PolyTrajectory([[0, 1, 0], [0, 0, 1], [0, 0, 0], [1, 0, 0]], 1.0)
    t = np.linspace(0, 1, 7)
    np.testing.assert_allclose(traj.curvature(t), 2 / (1 + 4 * t**2) ** 1.5, rtol=1e-14)
    speed = np.sqrt(1 + 4 * t**2)
    np.testing.assert_allclose(traj.lateral_acceleration(t), traj.curvature(t) * speed**2, rtol=1e-13)
    np.testing.assert_allclose(traj.longitudinal_acceleration(t), 4 * t / speed, rtol=1e-13, atol=1e-15)
    # heading fixed at 0 while moving along the parabola: sideslip speed = |y'|
    np.testing.assert_allclose(traj.lateral_speed(t), 2 * t, rtol=1e-14, atol=1e-15)


def test_kinematics_at_rest_use_heading() -> None:
    # x = tau^2 (starts at rest, accelerates along +x), heading 0
    traj = PolyTrajectory([[0, 0, 1], [0, 0, 0], [0, 0, 0], [1, 0, 0]], 2.0)
    assert np.isnan(traj.curvature(0.0)).all()
    np.testing.assert_allclose(traj.longitudinal_acceleration([0.0, 1.0]), [0.5, 0.5], rtol=1e-14)
    np.testing.assert_allclose(traj.lateral_acceleration([0.0, 1.0]), [0.0, 0.0], atol=1e-15)


def test_scale() -> None:
    log_scale = np.log([[0.2, 0.2], [0.5, 0.5]]) @ np.array([[1.0, 0.0], [0.0, 0.0]])  # constant
    log_scale = np.array([[np.log(0.2), np.log(10.0)], [np.log(0.5), 0.0]])
    traj = PolyTrajectory(np.tile([1.0, 0.0], (4, 1)), 8.0, log_scale)
    t = np.array([0.0, 4.0, 8.0])
    np.testing.assert_allclose(traj.scale(t)[:, 0], 0.2 * 10.0 ** (t / 8), rtol=1e-14)
    np.testing.assert_allclose(traj.scale(t)[:, 1], 0.5, rtol=1e-14)
    with pytest.raises(ValueError, match="no log_scale"):
        PolyTrajectory(np.tile([1.0, 0.0], (4, 1)), 8.0).scale(t)


# -- corners --------------------------------------------------------------------------------------------
def test_corner_order_counter_clockwise_from_front_left() -> None:
    traj = PolyTrajectory([[10.0], [5.0], [0.0], [1.0]], 1.0)
    corners = traj.corners([0.0], [4.0, 2.0])[0]
    np.testing.assert_allclose(corners, [[12, 6], [8, 6], [8, 4], [12, 4]])
    rotated = PolyTrajectory([[0.0], [0.0], [1.0], [0.0]], 1.0).corners([0.0], [4.0, 2.0])[0]
    np.testing.assert_allclose(rotated, [[-1, 2], [-1, -2], [1, -2], [1, 2]], atol=1e-15)
    x, y = corners[:, 0], corners[:, 1]
    area = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
    assert area == pytest.approx(8.0)


def test_corners_normalise_the_rotation() -> None:
    # (s, c) = 5 * (sin 0.3, cos 0.3): the box is rotated, not scaled
    traj = PolyTrajectory([[0.0], [0.0], [5 * np.sin(0.3)], [5 * np.cos(0.3)]], 1.0)
    corners = traj.corners([0.5], [4.0, 2.0])[0]
    np.testing.assert_allclose(np.linalg.norm(corners, axis=1), np.hypot(2, 1), rtol=1e-14)
    np.testing.assert_allclose(np.arctan2(corners[0, 1], corners[0, 0]), 0.3 + np.arctan2(1, 2), rtol=1e-14)


# -- batching -------------------------------------------------------------------------------------------
def test_batching_and_broadcasting() -> None:
    rng = np.random.default_rng(1)
    traj = random_trajectory(rng, (3, 2), 4, scales=True)
    t = np.linspace(0, 8, 9)
    extent = rng.uniform(1, 5, size=(3, 2, 2))
    for name in (
        "pose",
        "velocity",
        "acceleration",
        "jerk",
        "speed",
        "heading_rate",
        "curvature",
        "longitudinal_acceleration",
        "lateral_acceleration",
        "lateral_speed",
        "scale",
    ):
        full = getattr(traj, name)(t)
        for i in range(3):
            for j in range(2):
                np.testing.assert_array_equal(full[i, j], getattr(traj[i, j], name)(t))
    corners = traj.corners(t, extent)
    assert corners.shape == (3, 2, 9, 4, 2)
    np.testing.assert_allclose(corners[2, 1], traj[2, 1].corners(t, extent[2, 1]))
    # one extent for all
    assert traj.corners(t, [4.0, 2.0]).shape == (3, 2, 9, 4, 2)
    assert traj[1].batch_shape == (2,) and traj[:, 0].batch_shape == (3,)
    assert traj.pose(2.0).shape == (3, 2, 1, 3)


def test_padded_is_exact() -> None:
    traj = random_trajectory(np.random.default_rng(2), (2,), 2)
    t = np.linspace(0, 8, 17)
    np.testing.assert_array_equal(traj.padded(6).pose(t), traj.pose(t))


# -- Bernstein ------------------------------------------------------------------------------------------
@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31), degree=st.integers(0, 8), a=st.floats(0, 1), b=st.floats(0, 1))
def test_bernstein_hull_contains_the_curve(seed: int, degree: int, a: float, b: float) -> None:
    rng = np.random.default_rng(seed)
    T = 8.0
    traj = random_trajectory(rng, (2,), degree, T)
    t0, t1 = sorted((a * T, b * T))
    control = traj.bernstein(t0, t1)
    assert control.shape == (2, 4, degree + 1)
    t = np.linspace(t0, t1, 50)
    vals = traj.values(t)  # (2, 50, 4)
    lo, hi = control.min(axis=-1), control.max(axis=-1)
    tol = 1e-9 * (np.abs(control).max() + 1)
    assert np.all(vals >= lo[:, None, :] - tol) and np.all(vals <= hi[:, None, :] + tol)
    # endpoints interpolate
    np.testing.assert_allclose(control[..., 0], traj.values([t0])[:, 0], atol=tol)
    np.testing.assert_allclose(control[..., -1], traj.values([t1])[:, 0], atol=tol)
    np.testing.assert_allclose(
        basis.bernstein_to_power(basis.power_to_bernstein(traj.mean)),
        traj.mean,
        atol=1e-9 * (np.abs(traj.mean).max() + 1),
    )


# -- frames ---------------------------------------------------------------------------------------------
@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31), dx=finite, dy=finite, dyaw=st.floats(-7, 7))
def test_transformed_is_exact(seed: int, dx: float, dy: float, dyaw: float) -> None:
    rng = np.random.default_rng(seed)
    traj = random_trajectory(rng, (3,), 3, scales=True)
    moved = traj.transformed(dx, dy, dyaw)
    t = np.linspace(0, 8, 9)
    pose, new = traj.pose(t), moved.pose(t)
    cos, sin = np.cos(dyaw), np.sin(dyaw)
    np.testing.assert_allclose(new[..., 0], cos * pose[..., 0] - sin * pose[..., 1] + dx, atol=1e-9)
    np.testing.assert_allclose(new[..., 1], sin * pose[..., 0] + cos * pose[..., 1] + dy, atol=1e-9)
    dtheta = np.angle(np.exp(1j * (new[..., 2] - pose[..., 2] - dyaw)))
    np.testing.assert_allclose(dtheta, 0.0, atol=1e-12)
    np.testing.assert_allclose(moved.scale_frame, traj.scale_frame + dyaw)
    np.testing.assert_array_equal(moved.log_scale, traj.log_scale)
    np.testing.assert_allclose(moved.speed(t), traj.speed(t), rtol=1e-9, atol=1e-9)
    # the inverse transform restores the coefficients
    back = moved.transformed(0, 0, -dyaw).transformed(-cos * dx - sin * dy + 0, sin * dx - cos * dy, 0)
    np.testing.assert_allclose(back.mean, traj.mean, atol=1e-9)


def test_transformed_per_batch_element() -> None:
    traj = random_trajectory(np.random.default_rng(3), (2,), 2)
    moved = traj.transformed([1.0, 2.0], 0.0, [0.0, np.pi])
    np.testing.assert_allclose(moved[0].pose([1.0])[..., 0], traj[0].pose([1.0])[..., 0] + 1)
    np.testing.assert_allclose(moved[1].pose([1.0])[..., 0], -traj[1].pose([1.0])[..., 0] + 2)
    np.testing.assert_allclose(moved.scale_frame, traj.scale_frame + np.array([0, np.pi]))


# -- bad input ------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"mean": np.zeros((3, 2))}, r"mean: expected shape \(\.\.\., 4, \*\)"),
        ({"mean": np.zeros((4, 10))}, "degree d in 0..8"),
        ({"mean": np.zeros(4)}, "at least 2 dimensions"),
        ({"mean": [[0, 1], [0, 1], [0, 1], [np.nan, 1]]}, r"mean\[3, 0\] = nan"),
        ({"mean": np.full((2, 4, 2), np.inf)}, r"mean\[0, 0, 0\] = inf"),
        ({"horizon": 0.0}, "horizon = 0.0: expected a finite number > 0"),
        ({"horizon": -1.0}, "horizon"),
        ({"horizon": float("nan")}, "horizon"),
        ({"log_scale": np.zeros((3, 2))}, "log_scale: expected shape"),
        ({"log_scale": np.zeros((4, 10))}, "log_scale: degree k"),
        ({"log_scale": [[0.0], [np.nan]]}, r"log_scale\[1, 0\]"),
        ({"scale_frame": [0.0, 1.0]}, "scale_frame: expected shape"),
        ({"scale_frame": np.inf}, "scale_frame"),
    ],
)
def test_bad_construction(kwargs: dict, match: str) -> None:
    args = {"mean": np.tile([1.0, 0.0], (4, 1)), "horizon": 8.0} | kwargs
    with pytest.raises(ValueError, match=match):
        PolyTrajectory(**args)


def test_bad_types() -> None:
    with pytest.raises(TypeError, match="mean"):
        PolyTrajectory(np.ones((4, 2), dtype=bool), 8.0)
    with pytest.raises(TypeError, match="horizon"):
        PolyTrajectory(np.ones((4, 2)), "8")  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="horizon"):
        PolyTrajectory(np.ones((4, 2)), True)
    with pytest.raises(ValueError, match="mean: cannot be converted"):
        PolyTrajectory([[1, 2], [1], [1, 2], [1, 2]], 8.0)


def test_bad_times() -> None:
    traj = random_trajectory(np.random.default_rng(4))
    with pytest.raises(ValueError, match=r"t\[1\] = 8.5 s: expected 0 <= t <= horizon = 8.0 s"):
        traj.pose([1.0, 8.5])
    with pytest.raises(ValueError, match=r"t\[0\] = -0.1"):
        traj.velocity([-0.1])
    with pytest.raises(ValueError, match=r"t\[2\] = nan"):
        traj.speed([0.0, 1.0, np.nan])
    with pytest.raises(ValueError, match=r"t: expected a scalar or shape \(n,\)"):
        traj.pose(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="extent"):
        traj.corners([1.0], [4.0, -2.0])
    with pytest.raises(ValueError, match="t0 <= t1"):
        traj.bernstein(3.0, 1.0)
    # rounding slack at the ends is accepted
    assert traj.pose([8.0 + 1e-12, -1e-12]).shape == (2, 3)


def test_degenerate_heading_raises_only_in_pose_and_corners() -> None:
    # s = c = 1 - 2 tau passes through the origin at tau = 0.5
    mean = np.array([[0.0, 1.0], [0.0, 0.0], [1.0, -2.0], [1.0, -2.0]])
    traj = PolyTrajectory(np.stack([mean, mean]), 2.0)
    with pytest.raises(ValueError, match=r"pose: heading undefined at batch index \[0\], t\[1\] = 1.0 s"):
        traj.pose([0.0, 1.0])
    with pytest.raises(ValueError, match="corners: heading undefined"):
        traj.corners([1.0], [4.0, 2.0])
    assert np.isnan(traj.heading_rate([1.0])).all()
    assert np.isnan(traj.lateral_speed([1.0])).all()
    assert np.isfinite(traj.speed([1.0])).all()
    assert traj.pose([0.0, 0.5]).shape == (2, 2, 3)
    assert traj.bernstein(0.0, 2.0).shape == (2, 4, 2)


def test_read_only_attributes() -> None:
    traj = random_trajectory(np.random.default_rng(5), (2,))
    with pytest.raises(ValueError):
        traj.mean[0, 0, 0] = 1.0
    source = np.tile([1.0, 0.0], (4, 1))
    copy = PolyTrajectory(source, 1.0)
    source[0, 0] = 99.0  # the trajectory holds its own copy
    assert copy.mean[0, 0] == 1.0
