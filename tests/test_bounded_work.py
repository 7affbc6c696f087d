"""Bounded work on extreme finite inputs: every call returns (or refuses) within a generous bound.

The bounded-work issue's library cases: probability with tiny Laplace scales took 0.65 s at log b = -16,
20 s at -19 and did not finish at -50; ``log_scale = 800`` (b = inf) hung ``check(confidence=)``. Bounds
here are hang detectors (far above an honest run), never timings. Static polygons: tests/test_static.py;
a fast-turning actor's clearance: tests/test_certificate.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import polycheck
from polycheck.predictions import SCALE_MAX, SCALE_MIN
from polycheck.testing import reference as R
from polycheck.testing.bounds import bounded


def readme_scene(log_b: float, slope: float = 0.0) -> tuple[polycheck.Predictions, polycheck.EgoPlans]:
    """The README's example: two actors of two modes, three plans; every log-scale row ``[log_b, slope]``."""
    mean = np.zeros((2, 2, 4, 3))
    mean[0, :, 0, :2] = [10.0, 40.0]
    mean[0, 1, 0, :2] = [10.0, 20.0]
    mean[0, :, 3, 0] = 1.0
    mean[1, :, 0, 0] = 30.0
    mean[1, 0, 1, :2] = [-20.0, 40.0]
    mean[1, 1, 1, :2] = [-20.0, 24.0]
    mean[1, :, 2, 0] = 1.0
    log_scale = np.zeros((2, 2, 2, 2))
    log_scale[..., 0], log_scale[..., 1] = log_b, slope
    pred = polycheck.Predictions(
        mean, prob=[[0.6, 0.4], [0.7, 0.3]], extent=[[4.5, 1.9], [4.5, 1.9]], horizon=8.0,
        log_scale=log_scale, scale_frame=[0.0, np.pi / 2],
    )  # fmt: skip
    times = np.linspace(0.0, 8.0, 81)
    x = np.stack([5.0 * times, np.minimum(5.0 * times, 10.0), 3.0 * times])
    y = np.stack([0 * times, 0 * times, -3.5 * np.clip(times / 3.0, 0.0, 1.0)])
    poses = np.stack([x, y, np.zeros_like(x)], axis=-1)
    return pred, polycheck.EgoPlans.from_waypoints(times, poses, extent=[4.8, 1.9], ref_offset=1.3)


@pytest.mark.parametrize("log_b", [-16.0, -19.0, -20.0, -50.0, math.log(SCALE_MIN)])
def test_tiny_scales_are_a_point_mass(log_b: float) -> None:
    """With b -> 0 each mode's probability is 1 where its mean shapes touch the plan, else 0."""
    pred, plans = readme_scene(log_b)
    for times in (None, np.linspace(0.1, 8.0, 80)):
        res = bounded(
            lambda ts=times: polycheck.check(pred, plans, probability=True, detail=True, times=ts), 60.0
        )
        assert res.pair_mode_probability is not None and res.pair_mode_first_time is not None
        touches = np.isfinite(res.pair_mode_first_time)
        np.testing.assert_allclose(res.pair_mode_probability, touches.astype(float), atol=1e-9)
        per_actor = np.sum(pred.prob[None] * touches, axis=2)
        np.testing.assert_allclose(res.probability, 1.0 - np.prod(1.0 - per_actor, axis=1), atol=1e-9)
    # and Monte Carlo agrees just after a mode's first contact (plan 0 meets actor 0's slower mode)
    assert res.pair_mode_first_time is not None
    t = float(res.pair_mode_first_time[0, 0, 1]) + 0.05
    assert R.monte_carlo_probability(pred, plans, 0, 0, 1, t, samples=1000) == 1.0


@pytest.mark.parametrize("log_b", [5.0, 10.0, math.log(SCALE_MAX)])
def test_huge_scales_spread_the_mass(log_b: float) -> None:
    """b up to 1e6 m: probabilities near 0 (the mass spreads over kilometres), confidence boxes huge."""
    pred, plans = readme_scene(log_b)
    res = bounded(lambda: polycheck.check(pred, plans, probability=True), 60.0)
    assert np.all((res.probability >= 0.0) & (res.probability <= 0.01))
    rng = np.random.default_rng(0)
    mc = R.monte_carlo_probability(pred, plans, 0, 0, 0, 1.0, samples=200_000, rng=rng)
    exact = bounded(lambda: polycheck.check(pred, plans, probability=True, detail=True, times=[1.0]), 60.0)
    assert exact.pair_mode_probability is not None
    assert abs(exact.pair_mode_probability[0, 0, 0] - mc) <= 5 * math.sqrt(max(mc, 1e-6) / 200_000) + 1e-6
    conf = bounded(lambda: polycheck.check(pred, plans, confidence=0.9), 60.0)
    assert conf.collides.all()  # a 90 % box of a kilometre-wide scale covers every plan


@pytest.mark.parametrize(
    "log_b, slope, word",
    [(800.0, 0.0, "above"), (14.0, 0.0, "above"), (0.0, 20.0, "above"), (-80.0, 0.0, "below"),
     (-60.0, -20.0, "below")],
)  # fmt: skip
def test_scales_beyond_the_limits_are_refused_naming_the_field(log_b: float, slope: float, word: str) -> None:
    with pytest.raises(ValueError, match=rf"log_scale\[0, 0, 0\].*{word}"):
        readme_scene(log_b, slope)


def test_waypoint_scales_beyond_the_limits_are_refused() -> None:
    times = np.array([0.0, 1.0])
    poses = np.zeros((1, 1, 2, 3))
    for bad in (1e-31, 2e6, 0.0):
        scales = np.full((1, 1, 2, 2), 1.0)
        scales[0, 0, 1, 1] = bad
        with pytest.raises(ValueError, match=r"scales\[0, 0, 1, 1\]"):
            polycheck.Predictions.from_waypoints(times, poses, [[1.0]], [[4.0, 2.0]], scales=scales)
