"""Heads: polynomial values equal PolyTrajectory's, the KM unroll against hand computation, WP knots."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from polycheck_model.heads import (
    ACCEL_LIMIT,
    CURVATURE_LIMIT,
    KinematicHead,
    PolynomialHead,
    WaypointHead,
    interpolate,
    kinematic_unroll,
    supervised_times,
)

from polycheck.trajectory import PolyTrajectory


@pytest.mark.parametrize(
    ("degree", "scale_degree", "components"), [(1, 0, 4), (2, 1, 4), (3, 2, 4), (4, 1, 2)]
)
def test_polynomial_head_matches_polytrajectory(degree: int, scale_degree: int, components: int) -> None:
    torch.manual_seed(degree)
    head = PolynomialHead(16, 3, components, 4.0, degree, scale_degree).double()
    for p in head.parameters():
        torch.nn.init.normal_(p, std=0.5)
    embedding = torch.randn(5, 16, dtype=torch.float64)
    speed0 = torch.rand(5, dtype=torch.float64) * 10
    times = torch.tensor([0.0, 0.1, 0.75, 2.0, 3.3, 4.0], dtype=torch.float64)
    out = head(embedding, speed0, times)
    mean_c, log_scale_c = head.coefficients(embedding, speed0)
    mean = mean_c.detach().numpy()
    if components == 2:
        full = np.zeros((*mean.shape[:2], 4, degree + 1))
        full[:, :, :2] = mean
        full[:, :, 3, 0] = 1.0
        mean = full
    traj = PolyTrajectory(mean, 4.0, log_scale_c.detach().numpy())
    expected = traj.values(times.numpy())  # (5, 3, n, 4)
    np.testing.assert_allclose(out.mean.detach().numpy(), expected[..., :components], rtol=1e-12, atol=1e-10)
    np.testing.assert_allclose(out.scale.detach().numpy(), traj.scale(times.numpy()), rtol=1e-12)


def test_polynomial_head_starts_at_constant_velocity() -> None:
    head = PolynomialHead(8, 2, 4, 4.0, 2, 1)
    for p in head.parameters():
        torch.nn.init.zeros_(p)
    out = head(torch.zeros(2, 8), torch.tensor([0.0, 5.0]), torch.tensor([0.0, 2.0, 4.0]))
    np.testing.assert_allclose(out.mean[1, 0, :, 0].detach().numpy(), [0.0, 10.0, 20.0], atol=1e-6)
    np.testing.assert_allclose(out.mean[:, :, :, 3].detach().numpy(), 1.0)


def test_kinematic_unroll_hand_computed() -> None:
    # straight, v0 = 10 m/s, a = 1 m/s²: x1 = 1.0, v1 = 10.1, x2 = 1.0 + 1.01 = 2.01, x3 = 2.01 + 1.02 = 3.03
    states = kinematic_unroll(torch.tensor([10.0]), torch.full((1, 1, 3), 1.0), torch.zeros(1, 1, 3))
    np.testing.assert_allclose(states[0, 0, :, 0].numpy(), [0.0, 1.0, 2.01, 3.03], rtol=1e-6)
    np.testing.assert_allclose(states[0, 0, :, 1:].numpy(), 0.0, atol=1e-7)
    # turning, v = 10 m/s, kappa = 0.1 1/m: theta1 = 0.1, (x2, y2) = (1 + cos 0.1, sin 0.1)
    states = kinematic_unroll(torch.tensor([10.0]), torch.zeros(1, 1, 2), torch.full((1, 1, 2), 0.1))
    np.testing.assert_allclose(states[0, 0, 2].numpy(), [1 + math.cos(0.1), math.sin(0.1), 0.2], rtol=1e-6)
    # braking below zero stops: v never negative
    states = kinematic_unroll(torch.tensor([0.5]), torch.full((1, 1, 4), -8.0), torch.zeros(1, 1, 4))
    np.testing.assert_allclose(states[0, 0, :, 0].numpy(), [0.0, 0.05, 0.05, 0.05, 0.05], atol=1e-7)


def test_kinematic_head_clips_and_penalises() -> None:
    head = KinematicHead(4, 1, 0.3, [0.0, 0.3], penalty=0.1)
    torch.nn.init.zeros_(head.control_layer.weight)
    with torch.no_grad():
        head.control_layer.bias.copy_(torch.tensor([100.0, 100.0] * 3))  # far beyond the limits
    with torch.no_grad():
        out = head(torch.zeros(1, 4), torch.tensor([10.0]), torch.tensor([0.0, 0.1, 0.2, 0.3]))
    # first step: a = +8 (clipped), kappa = +0.2 (clipped): x1 = 1, v1 = 10.8, theta1 = 10 * 0.2 * 0.1 = 0.2
    x = out.mean[0, 0, :, 0].detach().numpy()
    assert x[1] == pytest.approx(1.0)
    theta1 = math.atan2(float(out.mean[0, 0, 1, 2]), float(out.mean[0, 0, 1, 3]))
    assert theta1 == pytest.approx(10.0 * CURVATURE_LIMIT * 0.1, rel=1e-5)
    assert float(out.regulariser) == pytest.approx(
        0.1 * (100.0**2 + (100.0 * CURVATURE_LIMIT) ** 2), rel=1e-5
    )
    assert ACCEL_LIMIT == 8.0


def test_waypoint_head_interpolates_between_knots() -> None:
    head = WaypointHead(4, 2, 4, 4.0, [0.0, 2.0, 4.0])
    embedding = torch.randn(3, 4)
    speed0 = torch.tensor([1.0, 2.0, 3.0])
    knots_out = head(embedding, speed0, torch.tensor([0.0, 2.0, 4.0]))
    mid = head(embedding, speed0, torch.tensor([1.0, 3.0]))
    expected = 0.5 * (knots_out.mean[:, :, :-1] + knots_out.mean[:, :, 1:])
    torch.testing.assert_close(mid.mean, expected)


def test_interpolate_clamps() -> None:
    values = torch.arange(6.0).view(1, 1, 3, 2)
    out = interpolate(values, torch.tensor([0.0, 1.0, 2.0]), torch.tensor([-1.0, 0.5, 5.0]))
    torch.testing.assert_close(out[0, 0], torch.tensor([[0.0, 1.0], [1.0, 2.0], [4.0, 5.0]]))


def test_supervised_times() -> None:
    assert supervised_times(4.0, 0.1)[:3] == [0.0, 0.1, 0.2]
    assert len(supervised_times(4.0, 0.1)) == 41
    assert supervised_times(4.0, times=[0, 2, 4]) == [0.0, 2.0, 4.0]
    with pytest.raises(ValueError, match="exactly one"):
        supervised_times(4.0)
    with pytest.raises(ValueError, match="divisor"):
        supervised_times(4.0, 0.3)
    with pytest.raises(ValueError, match="within"):
        supervised_times(4.0, times=[0, 5])
    with pytest.raises(ValueError, match="increasing"):
        supervised_times(4.0, times=[2, 0])
