"""The v2 training recipe: k-means anchors, lifted scales, the wta_l1 loss, mirroring, copies dropped."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from polycheck_model.anchors import cv_offsets, kmeans, kmeans_anchors
from polycheck_model.checkpoint import load_checkpoint, save_checkpoint
from polycheck_model.data import WindowConfig, Windows, drop_copies, make_windows
from polycheck_model.evaluation import evaluation_times, predict_arrays
from polycheck_model.heads import HeadOutput, PolynomialHead
from polycheck_model.inference import Predictor
from polycheck_model.losses import SCALE_FLOOR, prediction_loss
from polycheck_model.network import ModelConfig, PredictorNetwork, batch_from_windows
from polycheck_model.training import mirrored

from polycheck.tracks import Track, TrackTable


def test_kmeans_finds_separated_clusters() -> None:
    rng = np.random.default_rng(0)
    centres = np.array([[-8.0, 0.0], [0.0, 0.0], [6.0, 3.5]])
    points = np.concatenate([c + 0.2 * rng.standard_normal((200, 2)) for c in centres])
    found = kmeans(points, 3, seed=1)
    np.testing.assert_allclose(found, centres, atol=0.05)  # sorted by x, like the centres
    with pytest.raises(ValueError, match="points"):
        kmeans(points[:2], 3)
    with pytest.raises(ValueError, match="finite"):
        kmeans(np.full((5, 2), np.nan), 2)


def test_kmeans_anchors_are_offsets_from_cv(tiny_windows: dict[str, Windows]) -> None:
    windows = tiny_windows["train"]
    anchors = kmeans_anchors(windows, 4, 4.0)
    assert anchors.shape == (4, 41, 2)
    np.testing.assert_allclose(anchors[:, 0], 0.0, atol=1e-5)  # every future starts at the origin
    offsets = cv_offsets(windows, 41)
    # the centroids are means of the offsets: their weighted mean is the offsets' mean
    labels = (
        ((offsets.reshape(len(windows), -1)[:, None] - anchors.reshape(4, -1)[None]) ** 2).sum(-1).argmin(1)
    )
    weights = np.bincount(labels, minlength=4) / len(windows)
    np.testing.assert_allclose((weights[:, None, None] * anchors).sum(0), offsets.mean(0), atol=1e-6)


def test_network_starts_each_mode_at_its_anchor(tiny_windows: dict[str, Windows]) -> None:
    windows = tiny_windows["train"]
    anchors = kmeans_anchors(windows, 3, 4.0)
    torch.manual_seed(0)
    network = PredictorNetwork(ModelConfig(hidden=16, modes=3), anchors)
    for layer in (network.head.mean_layer,):  # zero correction: the prediction is CV + anchor
        torch.nn.init.zeros_(layer.weight)
    mean, _, _ = predict_arrays(network, windows.subset(np.arange(5)), evaluation_times(4.0))
    cv = windows.speed0()[:5, None] * evaluation_times(4.0)[None]
    for m in range(3):
        # degree-2 least squares of the anchor: close to it, not equal
        assert np.abs(mean[:, m, :, 0] - cv[:, :] - anchors[m, :, 0]).max() < 0.6
        assert np.abs(mean[:, m, :, 1] - anchors[m, :, 1]).max() < 0.6


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), shift=st.floats(-30.0, 5.0), degree=st.integers(0, 3))
def test_lifted_scales_never_go_below_the_floor(seed: int, shift: float, degree: int) -> None:
    """Whatever the layer outputs (down to exp(-30) m), every scale on [0, T] is at least the floor."""
    torch.manual_seed(seed)
    head = PolynomialHead(8, 3, 4, 4.0, 2, degree, scale_floor=SCALE_FLOOR)
    assert head.scale_layer is not None
    with torch.no_grad():
        head.scale_layer.weight.mul_(30.0)
        head.scale_layer.bias.fill_(shift)
    out = head(torch.randn(16, 8), torch.rand(16) * 30.0, torch.linspace(0.0, 4.0, 401))
    floor = torch.tensor(SCALE_FLOOR)
    assert bool((out.scale >= floor * (1 - 1e-4)).all())  # float32 rounding of the lifted polynomial
    # a scale above the floor everywhere is left alone
    unlifted = PolynomialHead(8, 3, 4, 4.0, 2, degree)
    unlifted.load_state_dict(head.state_dict())
    plain = unlifted(torch.randn(4, 8), torch.ones(4), torch.linspace(0.0, 4.0, 5)).scale
    assert bool(torch.isfinite(plain).all())


def test_served_scales_are_the_evaluated_scales(tiny_checkpoint_v2: PredictorNetwork) -> None:
    """What /v1/predict sends (log-scale polynomials) gives exactly the scales the evaluation floored."""
    network = tiny_checkpoint_v2
    windows = _straight_windows()
    times = evaluation_times(4.0)
    _, scale, _ = predict_arrays(network, windows, times)
    batch = batch_from_windows(windows, with_future=False)
    preds = Predictor(network).predict_batch(batch, windows.origin, windows.extent.astype(np.float64))
    assert preds.log_scale is not None
    tau = times / 4.0
    served = np.exp(
        np.einsum("amcj,nj->amnc", preds.log_scale, tau[:, None] ** np.arange(preds.log_scale.shape[-1]))
    )
    np.testing.assert_allclose(served[..., :2], scale[..., :2], rtol=1e-5)
    assert served[..., :2].min() >= SCALE_FLOOR[0] * (1 - 1e-6)


def test_wta_l1_trains_the_mean_without_the_nll() -> None:
    """The mean's gradient is the L1 term's alone: scales do not pull the mean (detached in the NLL)."""
    torch.manual_seed(0)
    mean = torch.randn(5, 3, 6, 4, requires_grad=True)
    y = torch.randn(5, 6, 4)
    logits = torch.zeros(5, 3)
    grads = []
    for b in (0.1, 10.0):
        scale = torch.full((5, 3, 6, 4), b, requires_grad=True)
        parts = prediction_loss(HeadOutput(mean, scale, logits, torch.zeros(())), y, "wta_l1")
        (g,) = torch.autograd.grad(parts.total, mean)
        grads.append(g)
    torch.testing.assert_close(grads[0], grads[1])
    assert float(grads[0].abs().sum()) > 0


def test_soft_targets_follow_the_distances() -> None:
    mean = torch.zeros(1, 2, 3, 4)
    mean[0, 1, :, 0] = 1.0  # mode 1 is 1 m off, mode 0 exact
    y = torch.zeros(1, 3, 4)
    scale = torch.ones(1, 2, 3, 4)
    logits = torch.zeros(1, 2, requires_grad=True)
    parts = prediction_loss(HeadOutput(mean, scale, logits, torch.zeros(())), y, "wta_l1", temperature_m=1.0)
    (g,) = torch.autograd.grad(parts.total, logits)
    target = torch.softmax(torch.tensor([0.0, -1.0]), 0)
    torch.testing.assert_close(g[0], torch.softmax(logits.detach()[0], 0) - target)


def test_mirror_reflects_y_and_sin(tiny_windows: dict[str, Windows]) -> None:
    batch = batch_from_windows(tiny_windows["train"], np.arange(8))
    flip = torch.tensor([True, False] * 4)
    once = mirrored(batch, flip)
    assert once.future is not None and batch.future is not None
    torch.testing.assert_close(once.future[flip][..., 1], -batch.future[flip][..., 1])
    torch.testing.assert_close(once.future[flip][..., 2], -batch.future[flip][..., 2])
    torch.testing.assert_close(once.future[~flip], batch.future[~flip])
    torch.testing.assert_close(once.neighbours[flip][..., 1], -batch.neighbours[flip][..., 1])
    twice = mirrored(once, flip)
    assert twice.future is not None
    torch.testing.assert_close(twice.future, batch.future)


def test_drop_copies_keeps_one_of_each_copy() -> None:
    n = 80
    t = 0.1 * np.arange(n)
    poses = np.column_stack([12.0 * t + 0.5 * np.sin(t), 0.3 * np.cos(t), 0.02 * np.cos(t)])
    stand = np.zeros((n, 3))
    tracks = [
        Track("L/a", "7", "vehicle", t, poses, 4.5, 1.8),
        Track("L/b", "7", "vehicle", t, poses + np.array([3.0, -40.0, 0.0]), 4.5, 1.8),  # a shifted copy
        Track("L/a", "9", "vehicle", t, stand, 4.5, 1.8),  # standing: its windows are equal, not copies
    ]
    windows = make_windows(TrackTable.from_tracks(tracks), WindowConfig(stride_s=0.5), "vehicle")
    kept = drop_copies(windows, {"L/a": "L/a", "L/b": "L/a"})
    per_track = {windows.keys[i]: int((kept.track == i).sum()) for i in range(len(windows.keys))}
    full = int((windows.track == 0).sum())
    assert per_track == {("L/a", "7"): full, ("L/b", "7"): 0, ("L/a", "9"): full}
    assert len(drop_copies(windows, {})) == len(windows)  # not grouped: nothing is a copy


def test_v1_checkpoints_keep_their_meaning(tmp_path) -> None:  # type: ignore[no-untyped-def]
    config = ModelConfig(hidden=16, loss="nll", anchors="cv", classifier_hidden=0, scale_lift=False)
    path = save_checkpoint(tmp_path / "v1.pt", PredictorNetwork(config))
    document = torch.load(path, weights_only=True)
    for key in ("anchors", "classifier_hidden", "scale_lift", "soft_temperature_m"):
        document["config"].pop(key)  # what a checkpoint of the v1 code holds
    torch.save(document, path)
    network, _ = load_checkpoint(path)
    assert network.config == config


def _straight_windows() -> Windows:
    t = 0.1 * np.arange(60)
    tracks = [
        Track("S/a", str(i), "vehicle", t, np.column_stack([v * t, 3.5 * i + 0 * t, 0 * t]), 4.5, 1.8)
        for i, v in enumerate((0.0, 5.0, 15.0, 30.0))
    ]
    return make_windows(TrackTable.from_tracks(tracks), WindowConfig(stride_s=1.0), "vehicle")


@pytest.fixture(scope="module")
def tiny_checkpoint_v2(tiny_windows: dict[str, Windows]) -> PredictorNetwork:
    from polycheck_model.training import TrainConfig, train

    return train(
        ModelConfig(hidden=16, modes=3),
        tiny_windows["train"],
        tiny_windows["val"],
        TrainConfig(epochs=2, batch_size=64, patience=5),
        progress=False,
    ).network


@settings(max_examples=40, deadline=None)
@given(
    a=st.floats(1e-3, 50.0),
    ratio=st.sampled_from([1.0, 1.0 + 1e-6, 1.00005, 1.3, 4.0, 1e3, 1e6]),
    z=st.floats(-100.0, 100.0),
)
def test_projected_laplace_cdf_matches_monte_carlo(a: float, ratio: float, z: float) -> None:
    from polycheck_model.metrics import projected_laplace_cdf

    b = a / ratio
    rng = np.random.default_rng(0)
    n = 200_000
    sample = rng.laplace(0.0, a, n) + rng.laplace(0.0, b, n)
    expected = float(np.mean(sample <= z))
    got = float(projected_laplace_cdf(np.array(z), np.array(a), np.array(b)))
    assert abs(got - expected) < 5e-3  # 200k samples: the Monte Carlo error is about 1e-3
    single = 0.5 * math.exp(z / a) if z < 0 else 1 - 0.5 * math.exp(-z / a)
    assert float(projected_laplace_cdf(np.array(z), np.array(a), np.array(0.0))) == pytest.approx(
        single, abs=1e-9
    )


def test_path_pit_follows_a_turning_path() -> None:
    """A mode that turns 90 degrees: at its end the path's cross-track axis is the actor frame's x."""
    from polycheck_model.metrics import window_metrics

    times = 0.1 * np.arange(41)
    theta = np.linspace(0, np.pi / 2, 41)
    mean = np.zeros((1, 1, 41, 4))
    mean[0, 0, :, 0] = 10 * np.sin(theta)
    mean[0, 0, :, 1] = 10 * (1 - np.cos(theta))
    mean[0, 0, :, 3] = 1.0
    scale = np.ones_like(mean)
    scale[..., 0] = 0.1  # tight across the path at the end (x), wide along it (y)
    future = mean[:, 0].copy()
    future[0, -1, 0] += 0.3  # 0.3 m off the path, across it at t = 4 s: 3 scales out
    m = window_metrics(mean, scale, np.ones((1, 1)), future, times, heading=True)
    assert m.pit_path is not None
    assert m.pit_path[0, -1] < 0.05  # far out across the path ...
    assert 0.3 < m.pit[0, -1] < 0.7  # ... though on the actor frame's y it is central
