"""Lane context: the featuriser in the actor frame, the shipped lane file, lanes through Predictor."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from polycheck_model.data import WindowConfig, make_windows
from polycheck_model.lanes import (
    LANE_AHEAD_M,
    LANE_BACK_M,
    LANE_FILE,
    LANE_RADIUS_M,
    LaneIndex,
    attach_lanes,
    read_lane_file,
    write_lane_file,
)

from polycheck.tracks import Track, TrackTable, read_tracks

REPO = Path(__file__).resolve().parents[2]


def test_features_are_in_the_actor_frame_nearest_first() -> None:
    straight = np.column_stack([np.linspace(-200.0, 200.0, 41), np.full(41, 3.5)])  # 3.5 m to the left
    far = np.column_stack([np.linspace(-50.0, 50.0, 11), np.full(11, LANE_RADIUS_M + 5.0)])
    right = np.column_stack([np.linspace(200.0, -200.0, 41), np.full(41, -3.5)])  # opposite direction
    index = LaneIndex([straight, far, right])
    feats, mask = index.features(np.array([10.0, 0.0, 0.0]), lanes=3, points=11)
    assert mask.tolist() == [True, True, False]  # the far line is outside the radius
    # slot 0 and 1 are the two lines 3.5 m away (equal distance: file order), cut around the actor
    np.testing.assert_allclose(feats[0, :, 1], 3.5, atol=1e-5)
    np.testing.assert_allclose(feats[0, [0, -1], 0], [-LANE_BACK_M, LANE_AHEAD_M], atol=1e-4)
    np.testing.assert_allclose(feats[1, :, 1], -3.5, atol=1e-5)
    np.testing.assert_allclose(feats[1, [0, -1], 0], [LANE_BACK_M, -LANE_AHEAD_M], atol=1e-4)  # its direction
    assert not feats[2].any()
    # the same lane seen by an actor facing +y at (0, 3.5): along its x axis is the map's +y
    turned, _ = index.features(np.array([0.0, 0.0, math.pi / 2]), lanes=1, points=5)
    np.testing.assert_allclose(turned[0, :, 0], 3.5, atol=1e-5)  # the lane is ahead at x = 3.5 m ...
    assert turned[0, 0, 1] > turned[0, -1, 1]  # ... running to the actor's right (map +x)


def test_degenerate_and_empty_lanes() -> None:
    index = LaneIndex([np.zeros((5, 2)), np.array([[0.0, 0.0]]), np.zeros((0, 2))])
    assert len(index) == 0  # no line with two distinct points
    feats, mask = index.features(np.zeros(3), 4, 6)
    assert feats.shape == (4, 6, 2) and not mask.any() and not feats.any()
    huge = LaneIndex([np.column_stack([np.linspace(0, 1e6, 5000), np.zeros(5000)])])
    feats, mask = huge.features(np.array([5e5, 1.0, 0.3]), 2, 8)
    assert mask.tolist() == [True, False] and np.isfinite(feats).all()


def test_the_shipped_lane_file_covers_every_scene() -> None:
    lines = read_lane_file(LANE_FILE)
    table = read_tracks(REPO / "data" / "sample" / "ngsim_tracks.csv.gz")
    assert set(table.scene_ids) <= set(lines)
    # vehicles drive on the lanes: most t0 positions are within 3 m of a centre line of their scene
    scene = "US101/USA_US101-11_1"
    sub = table.select(scene_ids=[scene])
    windows = make_windows(sub, WindowConfig(stride_s=2.0), "vehicle")
    with_lanes = attach_lanes(windows, lines, 4, 10)
    assert with_lanes.lane_mask is not None and with_lanes.lanes is not None
    nearest = np.abs(with_lanes.lanes[:, 0, :, 1]).min(axis=1)
    assert np.median(nearest) < 3.0


def test_lane_file_round_trip_and_errors(tmp_path: Path) -> None:
    lines = {"A/x": [np.array([[0.0, 0.0], [1.0, 2.0]])], "B/y": []}
    path = write_lane_file(lines, tmp_path / "lanes.npz")
    back = read_lane_file(path)
    assert list(back) == ["A/x", "B/y"] and back["B/y"] == []
    np.testing.assert_allclose(back["A/x"][0], lines["A/x"][0])
    np.savez(tmp_path / "other.npz", x=np.zeros(2))
    with pytest.raises(ValueError, match="not a polycheck lane file"):
        read_lane_file(tmp_path / "other.npz")
    with pytest.raises(FileNotFoundError):
        read_lane_file(tmp_path / "missing.npz")


def test_windows_keep_lanes_through_subset() -> None:
    t = 0.1 * np.arange(60)
    track = Track("S/a", "1", "vehicle", t, np.column_stack([10 * t, 0 * t, 0 * t]), 4.5, 1.8)
    windows = make_windows(TrackTable.from_tracks([track]), WindowConfig(stride_s=0.5), "vehicle")
    lanes = attach_lanes(windows, {"S/a": [np.array([[-100.0, 0.0], [200.0, 0.0]])]}, 2, 5)
    sub = lanes.subset(np.array([0, 1]))
    assert sub.lanes is not None and sub.lanes.shape == (2, 2, 5, 2)
    assert sub.lane_mask is not None and sub.lane_mask[:, 0].all() and not sub.lane_mask[:, 1].any()


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 100_000), n_lines=st.integers(0, 12), lanes=st.integers(1, 6))
def test_vectorised_features_equal_the_reference(seed: int, n_lines: int, lanes: int) -> None:
    rng = np.random.default_rng(seed)
    lines = []
    for _ in range(n_lines):
        k = int(rng.integers(2, 30))
        start = rng.uniform(-80, 80, 2)
        steps = rng.normal(0, 1, (k - 1, 2)) * rng.choice([0.5, 5.0, 60.0]) + rng.normal(0, 3, 2)
        lines.append(np.vstack([start, start + np.cumsum(steps, axis=0)]))
    if lines and rng.random() < 0.3:
        lines.append(lines[0].copy())  # equal distances: the tie-break must agree
    index = LaneIndex(lines)
    origins = np.column_stack([rng.uniform(-60, 60, (9, 2)), rng.uniform(-np.pi, np.pi, 9)])
    fast, fast_mask = index.features_many(origins, lanes, 7, chunk=4)
    whole, whole_mask = index.features_many(origins, lanes, 7)  # one chunk
    np.testing.assert_array_equal(whole_mask, fast_mask)
    np.testing.assert_allclose(whole, fast, atol=1e-9)
    for n, origin in enumerate(origins):
        ref, ref_mask = index.features(origin, lanes, 7)
        assert fast_mask[n].tolist() == ref_mask.tolist()
        np.testing.assert_allclose(fast[n], ref, atol=2e-3)


def test_bad_lanes_name_the_line() -> None:
    with pytest.raises(ValueError, match=r"lanes\[1\]: expected shape \(k, 2\)"):
        LaneIndex([np.zeros((3, 2)), np.zeros((4, 3))])
    with pytest.raises(ValueError, match=r"lanes\[0\]: expected finite"):
        LaneIndex([np.array([[0.0, 0.0], [np.nan, 1.0]])])


def test_a_lane_tangle_at_the_service_limits_is_bounded() -> None:
    """The worst lanes /v1/predict admits (50,000 points of a random walk, all near every actor, at the
    work limit actors x points = 2e7) are indexed and featurised in bounded time and memory."""
    from polycheck_model.serving import DEFAULT_MAX_LANE_POINTS, DEFAULT_MAX_LANE_WORK

    from polycheck.testing.bounds import bounded

    rng = np.random.default_rng(0)
    walk = np.cumsum(rng.normal(0.0, 1.0, (DEFAULT_MAX_LANE_POINTS, 2)), axis=0)
    n = DEFAULT_MAX_LANE_WORK // DEFAULT_MAX_LANE_POINTS
    origins = np.column_stack([walk[rng.integers(0, len(walk), n)], rng.uniform(-3, 3, n)])

    def run() -> tuple[np.ndarray, np.ndarray]:
        return LaneIndex([walk]).features_many(origins, 8, 10)

    feats, mask = bounded(run, 60.0)
    assert mask[:, 0].all() and np.isfinite(feats).all()
