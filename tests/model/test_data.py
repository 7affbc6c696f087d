"""Windows (actor frame, neighbours), baselines on exact motions, split files, bad data."""

from __future__ import annotations

import gzip
import math
from pathlib import Path

import numpy as np
import pytest
from model_helpers import straight_track
from polycheck_model.baselines import baseline
from polycheck_model.data import WindowConfig, load_or_make_splits, load_table, make_windows, splits_path

from polycheck.errors import DataError
from polycheck.tracks import TrackTable


def test_windows_in_actor_frame() -> None:
    target = straight_track(speed=10.0, yaw=0.3)
    other = straight_track(
        speed=10.0, yaw=0.3, track_id="2", x0=5.0 + 20 * math.cos(0.3), y0=-3.0 + 20 * math.sin(0.3)
    )
    windows = make_windows(TrackTable.from_tracks([target, other]), WindowConfig(horizon_s=4.0, stride_s=0.5))
    # 6 s tracks: t0 in {1.0, 1.5, 2.0} per track
    assert len(windows) == 6
    first = windows.subset(np.array([0]))
    np.testing.assert_allclose(first.history[0, :, 0], np.arange(-10, 1) * 1.0, atol=1e-5)
    np.testing.assert_allclose(first.history[0, :, 1:3], 0.0, atol=1e-5)
    np.testing.assert_allclose(first.future[0, :, 0], np.arange(41) * 1.0, atol=1e-4)
    np.testing.assert_allclose(first.future[0, 0], [0, 0, 0, 1], atol=1e-6)
    # the other car is 20 m ahead in the same lane; its history is in the target's frame at t0
    assert first.neighbour_mask[0, 0].all() and not first.neighbour_mask[0, 1:].any()
    np.testing.assert_allclose(first.neighbours[0, 0, :, 0], 20.0 + np.arange(-10, 1), atol=1e-4)
    np.testing.assert_allclose(first.neighbours[0, 0, :, 1], 0.0, atol=1e-4)
    np.testing.assert_allclose(
        first.origin[0], [5.0 + 10 * math.cos(0.3), -3.0 + 10 * math.sin(0.3), 0.3], atol=1e-9
    )
    assert windows.n_tracks == 2


def test_short_tracks_give_no_windows() -> None:
    windows = make_windows(
        TrackTable.from_tracks([straight_track(duration=4.9)]), WindowConfig(horizon_s=4.0)
    )
    assert len(windows) == 0


def test_unknown_agent_type() -> None:
    with pytest.raises(ValueError, match="agent_type"):
        make_windows(TrackTable.from_tracks([straight_track()]), WindowConfig(), agent_type="truck")


def test_window_config_validation() -> None:
    with pytest.raises(ValueError, match=r"multiple of 0\.1"):
        WindowConfig(horizon_s=4.05)


@pytest.mark.parametrize("name", ["CV", "CA", "CTR"])
def test_baselines_exact_on_constant_velocity(name: str) -> None:
    windows = make_windows(TrackTable.from_tracks([straight_track()]), WindowConfig(horizon_s=4.0))
    times = np.arange(41) * 0.1
    pred = baseline(name, windows, times)
    np.testing.assert_allclose(pred[:, 0, :, :2], windows.future[:, :, :2], atol=1e-3)


def test_constant_turn_rate_on_a_circle() -> None:
    radius, speed = 50.0, 10.0
    omega = speed / radius
    t = 0.1 * np.arange(61)
    poses = np.stack([radius * np.sin(omega * t), radius * (1 - np.cos(omega * t)), omega * t], axis=1)
    from polycheck.tracks import Track

    track = Track("Test/circle", "c", "vehicle", t, poses, 4.5, 1.8)
    windows = make_windows(TrackTable.from_tracks([track]), WindowConfig(horizon_s=4.0))
    pred = baseline("CTR", windows, np.arange(41) * 0.1)
    np.testing.assert_allclose(pred[:, 0, :, :2], windows.future[:, :, :2], atol=0.05)
    cv = baseline("CV", windows, np.arange(41) * 0.1)
    assert np.abs(cv[:, 0, -1, 1] - windows.future[:, -1, 1]).min() > 1.0


def test_committed_split_covers_the_sample(sample_table: TrackTable) -> None:
    path = splits_path("vehicle")
    assert path.is_file()
    splits = load_or_make_splits(sample_table, None, "vehicle")
    assert set(splits.scenes) == set(sample_table.scene_ids)
    counts = {name: sum(1 for v in splits.scenes.values() if v == name) for name in ("train", "val", "test")}
    assert counts["train"] > counts["val"] > 0 and counts["test"] > 0
    assert splits.seed == 0 and splits.fractions == (0.7, 0.15, 0.15)


def test_bad_data_errors(tmp_path: Path) -> None:
    corrupt = tmp_path / "broken.csv.gz"
    corrupt.write_bytes(b"not gzip at all")
    with pytest.raises(DataError, match=r"broken\.csv\.gz"):
        load_table(corrupt, "vehicle")
    bad = tmp_path / "bad.csv.gz"
    with gzip.open(bad, "wt") as f:
        f.write("scene_id,track_id,agent_type,t,x,y,yaw,length,width\nA/b,1,vehicle,0.0,nan,0,0,4,2\n")
    with pytest.raises(DataError, match="row 1"):
        load_table(bad, "vehicle")
    peds = tmp_path / "peds.csv"
    peds.write_text(
        "scene_id,track_id,agent_type,t,x,y,yaw,length,width\nA/b,1,pedestrian,0.0,0,0,nan,0.7,0.7\n"
    )
    with pytest.raises(ValueError, match="no vehicle tracks"):
        load_table(peds, "vehicle")
    with pytest.raises(FileNotFoundError):
        load_table(tmp_path / "missing.csv", "vehicle")


def test_windows_concat_keeps_every_window_and_its_track(tiny_windows: dict) -> None:
    from polycheck_model.data import Windows

    a, b = tiny_windows["train"], tiny_windows["val"]
    both = Windows.concat([a, b])
    assert len(both) == len(a) + len(b)
    np.testing.assert_array_equal(both.history[len(a) :], b.history)
    assert [both.keys[int(t)] for t in both.track[len(a) :]] == [b.keys[int(t)] for t in b.track]
    assert both.n_tracks == a.n_tracks + b.n_tracks
    with pytest.raises(ValueError, match="expected at least one"):
        Windows.concat([])
