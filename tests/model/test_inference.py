"""Inference features equal training features; world-frame Predictions equal the actor-frame heads."""

from __future__ import annotations

import dataclasses
import math
import threading
from pathlib import Path
from typing import Any
from unittest import mock

import numpy as np
import pytest
import torch
from hypothesis import example, given, settings
from hypothesis import strategies as st
from model_helpers import straight_track
from polycheck_model import inference
from polycheck_model.checkpoint import load_checkpoint
from polycheck_model.convert import mode_probabilities, polynomial_predictions, waypoint_predictions
from polycheck_model.data import MOVE_MIN_M, STEP_S, WindowConfig, make_windows
from polycheck_model.inference import (
    NEIGHBOUR_RADIUS_M,
    ActorHistory,
    HistoryError,
    PredictionError,
    Predictor,
    constant_velocity_predictions,
)
from polycheck_model.network import Batch, ModelConfig, PredictorNetwork, batch_from_windows

from polycheck.predictions import Predictions
from polycheck.tracks import AGENT_TYPES, TrackTable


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


# -- the neighbour search: the grid against the dense A x A reference --------------------------------------
def _dense_build_batch(
    grid_poses: np.ndarray, extents: np.ndarray, types: list[str], neighbours: int
) -> tuple[Batch, np.ndarray]:
    """``build_batch`` as it was with the dense A x A neighbour search (the reference: the grid search must
    give identical tensors)."""
    n_actors, h = grid_poses.shape[:2]
    has_yaw = np.isfinite(grid_poses[:, -1, 2])
    disp = np.nan_to_num(grid_poses[:, -1, :2] - grid_poses[:, max(0, h - 6), :2])
    moved = np.hypot(disp[:, 0], disp[:, 1]) > MOVE_MIN_M
    yaw0 = np.where(
        has_yaw, np.nan_to_num(grid_poses[:, -1, 2]), np.where(moved, np.arctan2(disp[:, 1], disp[:, 0]), 0.0)
    )
    origin = np.stack([grid_poses[:, -1, 0], grid_poses[:, -1, 1], yaw0], axis=1)
    cos0, sin0 = np.cos(yaw0), np.sin(yaw0)

    def local(poses: np.ndarray, yaw_known: np.ndarray) -> np.ndarray:
        dx = poses[..., 0] - origin[:, None, None, 0]
        dy = poses[..., 1] - origin[:, None, None, 1]
        c, s_ = cos0[:, None, None], sin0[:, None, None]
        out = np.empty((*poses.shape[:-1], 4))
        out[..., 0] = c * dx + s_ * dy
        out[..., 1] = -s_ * dx + c * dy
        ang = np.nan_to_num(poses[..., 2] - yaw0[:, None, None])
        out[..., 2] = np.where(yaw_known, np.sin(ang), 0.0)
        out[..., 3] = np.where(yaw_known, np.cos(ang), 1.0)
        return out

    history = np.nan_to_num(local(grid_poses[:, None], has_yaw[:, None, None])[:, 0])
    k = neighbours
    nb = np.zeros((n_actors, k, h, 4), dtype=np.float32)
    nbm = np.zeros((n_actors, k, h), dtype=np.float32)
    nbe = np.zeros((n_actors, k, 2), dtype=np.float32)
    if k and n_actors > 1:
        pos0 = grid_poses[:, -1, :2]
        dist = np.hypot(pos0[:, None, 0] - pos0[None, :, 0], pos0[:, None, 1] - pos0[None, :, 1])
        np.fill_diagonal(dist, np.inf)
        order = np.argsort(dist, axis=1, kind="stable")[:, :k]
        near = np.take_along_axis(dist, order, axis=1) <= NEIGHBOUR_RADIUS_M
        rel = local(grid_poses[order], has_yaw[order][..., None])
        seen = np.isfinite(rel[..., 0]) & near[..., None]
        kk = order.shape[1]
        nb[:, :kk] = np.where(seen[..., None], np.nan_to_num(rel), 0.0)
        nbm[:, :kk] = seen
        nbe[:, :kk] = np.where(near[..., None], extents[order], 0.0)
    speed = np.hypot(*(history[:, -1, :2] - history[:, -3, :2]).T) / (2 * STEP_S)
    type_index = np.array([AGENT_TYPES.index(t) for t in types], dtype=np.int64)
    batch = Batch(
        history=torch.from_numpy(history.astype(np.float32)),
        neighbours=torch.from_numpy(nb),
        neighbour_mask=torch.from_numpy(nbm),
        neighbour_extent=torch.from_numpy(nbe),
        extent=torch.from_numpy(np.asarray(extents, dtype=np.float32)),
        agent_type=torch.from_numpy(type_index),
        speed0=torch.from_numpy(speed.astype(np.float32)),
    )
    return batch, origin


#: Positions the scenes draw from: a few spots (duplicates, hence ties), and offsets of exactly the radius
#: and just inside/outside it (the boundary of ``dist <= radius``).
_SPOTS = (
    0.0,
    3.0,
    NEIGHBOUR_RADIUS_M,
    NEIGHBOUR_RADIUS_M * (1 - 1e-15),
    NEIGHBOUR_RADIUS_M * (1 + 1e-15),
    79.9,
)


@st.composite
def _scenes(draw: st.DrawFn) -> tuple[np.ndarray, np.ndarray, list[str], int]:
    """``(grid_poses (A, 11, 3), extents, types, K)``: clustered actors, exact duplicates, partial histories
    (NaN rows), unknown yaws, A from 1, K often larger than A."""
    n = draw(st.integers(1, 40))
    k = draw(st.integers(0, 12))
    centre = draw(st.sampled_from([0.0, -2.5e3, 1e6, 9.9e6]))
    clusters = draw(st.integers(1, 4))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    centres = centre + rng.uniform(-120, 120, (clusters, 2))
    spot = draw(st.lists(st.sampled_from(_SPOTS), min_size=2 * n, max_size=2 * n))
    jitter = draw(st.sampled_from([0.0, 1e-9, 5.0, 60.0]))
    pos0 = (
        centres[rng.integers(0, clusters, n)]
        + np.reshape(spot, (n, 2))
        + jitter * rng.standard_normal((n, 2)) * (rng.random((n, 1)) < 0.5)
    )
    t = STEP_S * np.arange(-10, 1)
    velocity = rng.normal(0, 8, (n, 2))
    grid = np.empty((n, t.size, 3))
    grid[..., :2] = pos0[:, None, :] + velocity[:, None, :] * t[None, :, None]
    grid[..., 2] = rng.uniform(-4, 4, n)[:, None] + 0.1 * t
    grid[rng.random(n) < 0.3, :, 2] = np.nan  # unknown yaw (pedestrians)
    for a in np.flatnonzero(rng.random(n) < 0.3):  # partial histories: not seen before some step
        grid[a, : rng.integers(1, t.size), :] = np.nan
    extents = rng.uniform(0.5, 6, (n, 2))
    types = [AGENT_TYPES[int(i)] for i in rng.integers(0, len(AGENT_TYPES), n)]
    return grid, extents, types, k


@settings(max_examples=150, deadline=None)
@given(
    scene=_scenes(),
    chunk=st.sampled_from([1, 7, 64, inference.PAIR_CHUNK]),
    block=st.sampled_from([1, 3, 2048]),
    dense_max=st.sampled_from([0, 0, inference.DENSE_MAX]),
)
@example(scene=(np.zeros((1, 11, 3)), np.ones((1, 2)), ["vehicle"], 8), chunk=7, block=2048, dense_max=0)
@example(scene=(np.zeros((2, 11, 3)), np.ones((2, 2)), ["vehicle"] * 2, 8), chunk=1, block=1, dense_max=0)
@example(scene=(np.zeros((5, 11, 3)), np.ones((5, 2)), ["pedestrian"] * 5, 3), chunk=7, block=2, dense_max=0)
@example(
    scene=(np.zeros((5, 11, 3)), np.ones((5, 2)), ["pedestrian"] * 5, 3), chunk=7, block=2, dense_max=256
)
def test_grid_neighbours_give_the_dense_reference_tensors(
    scene: tuple[np.ndarray, np.ndarray, list[str], int], chunk: int, block: int, dense_max: int
) -> None:
    # dense_max 0: the grid search; otherwise the small-scene path (a sort of the dense matrix)
    grid, extents, types, k = scene
    expected, expected_origin = _dense_build_batch(grid, extents, types, k)
    with (
        mock.patch.object(inference, "PAIR_CHUNK", chunk),
        mock.patch.object(inference, "TARGET_BLOCK", block),
        mock.patch.object(inference, "DENSE_MAX", dense_max),
    ):
        batch, origin = inference.build_batch(grid, extents, types, k)
    for f in dataclasses.fields(Batch):
        got, want = getattr(batch, f.name), getattr(expected, f.name)
        if isinstance(want, torch.Tensor):
            assert got.dtype == want.dtype and torch.equal(got, want), f.name
        else:
            assert got == want, f.name
    np.testing.assert_array_equal(origin, expected_origin)


def test_nearest_neighbours_on_far_apart_and_non_finite_positions() -> None:
    # cells widen with the coordinates and the span, so any float positions work (and NaN/inf rows are out)
    pos = np.array([[0.0, 0.0], [1e300, -1e300], [30.0, 0.0], [np.nan, 0.0], [np.inf, 1.0], [-1e-300, 0.0]])
    with mock.patch.object(inference, "DENSE_MAX", 0):
        order_grid, near_grid = inference.nearest_neighbours(pos, 3, NEIGHBOUR_RADIUS_M)
    order, near = inference.nearest_neighbours(pos, 3, NEIGHBOUR_RADIUS_M)
    np.testing.assert_array_equal(order, order_grid)
    np.testing.assert_array_equal(near, near_grid)
    assert near.tolist() == [
        [True, True, False],
        [False, False, False],
        [True, True, False],
        [False, False, False],
        [False, False, False],
        [True, True, False],
    ]
    assert (
        order[0, :2].tolist() == [5, 2]
        and order[2, :2].tolist() == [0, 5]
        and order[5, :2].tolist() == [0, 2]
    )


def test_build_batch_of_20000_actors_finishes() -> None:
    """A hang or memory blow-up detector (the dense search needed 9 GB and 70 s here), not a timing test."""
    rng = np.random.default_rng(5)
    n = 20_000
    pos0 = rng.uniform(0, 15 * np.sqrt(n), (n, 2))
    grid = np.repeat(np.concatenate([pos0, rng.uniform(-3, 3, (n, 1))], axis=1)[:, None, :], 11, axis=1)
    extents = np.tile([4.5, 1.9], (n, 1))
    out: dict[str, Any] = {}

    def run() -> None:
        try:
            out["result"] = inference.build_batch(grid, extents, ["vehicle"] * n, 8)
        except BaseException as exc:  # reported by the test thread
            out["error"] = exc

    worker = threading.Thread(target=run, daemon=True)
    worker.start()
    worker.join(timeout=60)
    assert not worker.is_alive(), "build_batch of 20,000 actors did not finish within 60 s"
    assert "error" not in out, out.get("error")
    batch, _ = out["result"]
    assert batch.neighbours.shape == (n, 8, 11, 4)
    for a in rng.choice(n, 25, replace=False):  # spot checks against the brute-force distances
        dist = np.hypot(*(pos0 - pos0[a]).T)
        dist[a] = np.inf
        expect = np.argsort(dist, kind="stable")[:8]
        expect = expect[dist[expect] <= NEIGHBOUR_RADIUS_M]
        np.testing.assert_array_equal(batch.neighbour_mask[a, :, -1].numpy(), np.arange(8) < expect.size)
        np.testing.assert_allclose(
            batch.neighbour_extent[a, : expect.size].numpy(), np.tile([4.5, 1.9], (expect.size, 1))
        )


def test_unusable_network_output_names_the_actor() -> None:
    histories = _histories(_scene(), 1.5)
    network = PredictorNetwork(ModelConfig(hidden=16))
    with torch.no_grad():
        for p in network.parameters():
            p.fill_(1e30)  # every output overflows
    predictor = Predictor(network)
    with pytest.raises(
        PredictionError, match=r"actors\[2\]: the model's output for this actor is not finite"
    ):
        predictor.predict(histories, targets=[2, 0])
    mean = np.zeros((3, 2, 4, 3))
    log_scale = np.zeros((3, 2, 4, 2))
    logits = np.zeros((3, 2))
    assert inference.output_problem(mean, log_scale, logits, polynomial=True) is None
    log_scale[1, 1, 0] = [0.0, 20.0]  # b grows to exp(20) = 4.9e8 m > SCALE_MAX
    row, reason = inference.output_problem(mean, log_scale, logits, polynomial=True) or (None, "")
    assert row == 1 and "leaves [1e-30, 1e+06] m" in reason
    log_scale[1, 1, 0] = [0.0, 10.0]
    log_scale[2, 0, 2] = [0.0, 200.0]  # only the position rows count (as in the library)
    assert inference.output_problem(mean, log_scale, logits, polynomial=True) is None
    logits[0, 1] = np.nan
    assert inference.output_problem(mean, log_scale, logits, polynomial=True) == (
        0,
        "the model's output for this actor is not finite",
    )
    scales = np.ones((3, 2, 5, 2))
    scales[2, 0, 4, 1] = 0.0
    assert inference.output_problem(mean, scales, np.zeros((3, 2)), polynomial=False)[0] == 2  # type: ignore[index]


def test_the_lane_index_is_reused_only_for_the_same_map() -> None:
    lanes = [np.column_stack([np.arange(0.0, 100.0, 2.0), np.full(50, 3.5 * k)]) for k in range(3)]
    network = PredictorNetwork(ModelConfig(hidden=16, lanes=4, lane_points=5)).eval()
    predictor = Predictor(network)
    first = predictor.lane_index(lanes)
    assert predictor.lane_index([line.copy() for line in lanes]) is first  # same values, new arrays
    moved = [line.copy() for line in lanes]
    moved[1][7, 1] += 1e-9  # any coordinate change builds a new index
    assert predictor.lane_index(moved) is not first
    histories = [
        ActorHistory(
            str(i),
            np.round(0.1 * np.arange(-10, 1), 6),
            np.column_stack(
                [10.0 * i + 8.0 * np.round(0.1 * np.arange(-10, 1), 6), np.full(11, 3.5), np.zeros(11)]
            ),
            np.array([4.5, 1.9]),
            "vehicle",
        )
        for i in range(4)
    ]
    again = predictor.predict(histories, lanes=moved)
    fresh = Predictor(network).predict(histories, lanes=moved)
    np.testing.assert_array_equal(again.mean, fresh.mean)
    with pytest.raises(ValueError, match=r"lanes\[1\]: expected a \(k, 2\) array"):
        predictor.lane_index([lanes[0], [[0.0, 1.0], [2.0]]])


@pytest.mark.parametrize("shift", [(5e5, 4e6), (-3e6, 9e6)])
def test_predictions_do_not_depend_on_the_map_origin(shift: tuple[float, float]) -> None:
    # other cities' data come in UTM-sized coordinates: the frames are built in float64 before the
    # float32 network, so moving the whole scene (and its lanes) moves the predictions and nothing else
    predictor = Predictor.from_checkpoint()
    t = np.round(0.1 * np.arange(-10, 1), 6)
    rng = np.random.default_rng(5)
    actors = []
    for i in range(30):
        v, rate = rng.uniform(0.0, 15.0), rng.uniform(-0.05, 0.05)
        poses = np.column_stack([12.0 * (i % 10) + v * t, 3.5 * (i // 10) + 0.5 * v * rate * t**2, rate * t])
        actors.append(ActorHistory(str(i), t, poses, np.array([4.5, 1.9]), "vehicle"))
    lanes = [np.column_stack([np.arange(-50.0, 250.0, 2.0), np.full(150, 3.5 * k)]) for k in range(3)]
    here = predictor.predict(actors, lanes=lanes)
    offset = np.array([shift[0], shift[1], 0.0])
    moved = [ActorHistory(a.id, a.times, a.poses + offset, a.extent, a.agent_type) for a in actors]
    there = predictor.predict(moved, lanes=[line + offset[:2] for line in lanes])
    mean = np.array(there.mean)
    mean[:, :, 0, 0] -= shift[0]  # the constant coefficients carry the translation
    mean[:, :, 1, 0] -= shift[1]
    np.testing.assert_allclose(mean, here.mean, atol=1e-5)
    np.testing.assert_allclose(there.prob, here.prob, atol=1e-6)
    np.testing.assert_allclose(there.log_scale, here.log_scale, atol=1e-5)
