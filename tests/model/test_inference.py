"""Inference features equal training features; world-frame Predictions equal the actor-frame heads."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch
from model_helpers import straight_track
from polycheck_model.checkpoint import load_checkpoint
from polycheck_model.convert import mode_probabilities, polynomial_predictions, waypoint_predictions
from polycheck_model.data import WindowConfig, make_windows
from polycheck_model.inference import ActorHistory, HistoryError, Predictor, constant_velocity_predictions
from polycheck_model.network import ModelConfig, PredictorNetwork, batch_from_windows

from polycheck.predictions import Predictions
from polycheck.tracks import TrackTable


def _scene() -> TrackTable:
    return TrackTable.from_tracks(
        [
            straight_track(speed=10.0, yaw=0.3, track_id="a"),
            straight_track(speed=8.0, yaw=0.35, track_id="b", x0=25.0, y0=4.0),
            straight_track(speed=0.0, yaw=-2.0, track_id="c", x0=-10.0, y0=-12.0),
        ]
    )


def _histories(table: TrackTable, t0: float) -> list[ActorHistory]:
    out = []
    for track in table.iter_tracks():
        w = track.window(t0 - 1.0, 1.0)
        out.append(
            ActorHistory(track.track_id, np.asarray(w.t) - t0, np.asarray(w.poses), track.extent, "vehicle")
        )
    return out


def test_inference_features_equal_training_features() -> None:
    table = _scene()
    windows = make_windows(table, WindowConfig(horizon_s=4.0, stride_s=0.5))
    t0 = 1.5
    rows = np.flatnonzero(np.isclose(windows.t0, t0))
    assert rows.size == 3
    network = PredictorNetwork(ModelConfig(hidden=16))
    predictor = Predictor(network)
    from polycheck_model.inference import build_batch, resample_histories

    histories = _histories(table, t0)
    grid = resample_histories(histories, 1.0)
    batch, origin = build_batch(grid, np.array([h.extent for h in histories]), ["vehicle"] * 3, 8)
    expected = batch_from_windows(windows, rows, with_future=False)
    torch.testing.assert_close(batch.history, expected.history, atol=1e-5, rtol=0)
    torch.testing.assert_close(batch.neighbours, expected.neighbours, atol=1e-5, rtol=0)
    torch.testing.assert_close(batch.neighbour_mask, expected.neighbour_mask)
    torch.testing.assert_close(batch.speed0, expected.speed0, atol=1e-5, rtol=0)
    np.testing.assert_allclose(origin, windows.origin[rows], atol=1e-9)
    pred = predictor.predict(histories)
    assert isinstance(pred, Predictions) and pred.n_actors == 3 and pred.n_modes == 6
    assert pred.ids == ("a", "b", "c")
    np.testing.assert_allclose(pred.prob.sum(axis=1), 1.0, atol=1e-12)


def test_world_frame_predictions_match_the_heads(tiny_checkpoint: Path, tiny_windows: dict) -> None:
    network, _ = load_checkpoint(tiny_checkpoint)
    windows = tiny_windows["val"]
    rows = np.arange(5)
    batch = batch_from_windows(windows, rows, with_future=False)
    origin = windows.origin[rows]
    pred = Predictor(network).predict_batch(batch, origin, windows.extent[rows].astype(np.float64))
    times = np.array([0.0, 1.3, 4.0])
    with torch.no_grad():
        local = network(batch, torch.tensor(times, dtype=torch.float32))
    for a in range(5):
        x0, y0, yaw0 = origin[a]
        c, s = math.cos(yaw0), math.sin(yaw0)
        for m in range(pred.n_modes):
            loc = local.mean[a, m].double().numpy()
            world = pred.trajectory(a, m).values(times)
            np.testing.assert_allclose(world[:, 0], x0 + c * loc[:, 0] - s * loc[:, 1], atol=1e-3)
            np.testing.assert_allclose(world[:, 1], y0 + s * loc[:, 0] + c * loc[:, 1], atol=1e-3)
            heading_local = np.arctan2(loc[:, 2], loc[:, 3])
            heading_world = np.arctan2(world[:, 2], world[:, 3])
            np.testing.assert_allclose(
                np.angle(np.exp(1j * (heading_world - heading_local - yaw0))), 0.0, atol=1e-4
            )
            np.testing.assert_allclose(
                pred.trajectory(a, m).scale(times), local.scale[a, m].double().numpy(), rtol=1e-4
            )
    np.testing.assert_allclose(pred.scale_frame, origin[:, 2])
    np.testing.assert_allclose(pred.prob, torch.softmax(local.logits.double(), 1).numpy(), rtol=1e-6)


def test_position_only_and_waypoint_conversion() -> None:
    mean = np.zeros((1, 1, 2, 3))
    mean[0, 0, 0, 1] = 4.0  # x(tau) = 4 tau in the actor frame
    pred = polynomial_predictions(
        mean,
        np.zeros((1, 1, 2, 1)),
        np.ones((1, 1)),
        np.array([[1.0, 2.0, math.pi / 2]]),
        np.array([[0.7, 0.7]]),
        4.0,
        ["p"],
    )
    pose = pred.pose(0, 0, [0.0, 4.0])
    np.testing.assert_allclose(pose, [[1.0, 2.0, math.pi / 2], [1.0, 6.0, math.pi / 2]], atol=1e-12)
    values = np.zeros((1, 1, 3, 4))
    values[..., 3] = 1.0
    values[0, 0, :, 0] = [0.0, 1.0, 2.0]
    wp = waypoint_predictions(
        np.array([0.0, 0.1, 0.2]),
        values,
        np.full((1, 1, 3, 4), 0.5),
        np.ones((1, 1)),
        np.array([[0.0, 0.0, math.pi]]),
        np.array([[4.0, 2.0]]),
    )
    np.testing.assert_allclose(wp.pose(0, 0, [0.2])[0, :2], [-2.0, 0.0], atol=1e-12)
    assert mode_probabilities(np.array([[1000.0, 0.0]])).sum() <= 1.0


def test_short_history_is_a_clear_error() -> None:
    predictor = Predictor(PredictorNetwork(ModelConfig(hidden=16)))
    short = ActorHistory("x", np.array([-0.5, -0.2, 0.0]), np.zeros((3, 3)), np.array([4.0, 2.0]))
    long = _histories(_scene(), 1.5)[0]
    with pytest.raises(HistoryError, match=r"actors\[1\]\.times: history spans 0.500 s: the model needs 1 s"):
        predictor.predict([long, short])
    stale = ActorHistory("y", np.array([-1.2, -0.6, -0.3]), np.zeros((3, 3)), np.array([4.0, 2.0]))
    with pytest.raises(HistoryError, match="expected 0"):
        predictor.predict([stale])


def test_constant_velocity_fallback() -> None:
    h = _histories(_scene(), 1.5)
    pred = constant_velocity_predictions(h, 4.0)
    np.testing.assert_allclose(
        pred.pose(0, 0, [4.0])[0, :2],
        h[0].poses[-1, :2] + 40.0 * np.array([math.cos(0.3), math.sin(0.3)]),
        atol=1e-6,
    )
