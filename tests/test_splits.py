from __future__ import annotations

import json
import math
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from polycheck.io.sind import load_sind_pedestrians
from polycheck.splits import (
    SPLIT_NAMES,
    Splits,
    _allocate,
    make_splits,
    read_splits,
    split_scenes,
    write_splits,
)
from polycheck.tracks import Track, TrackTable, read_tracks


@pytest.fixture(scope="module")
def ngsim(SAMPLE_DIR: Path) -> TrackTable:
    return read_tracks(SAMPLE_DIR / "ngsim_tracks.csv.gz")


def test_split_scenes_by_location(ngsim: TrackTable) -> None:
    splits = split_scenes(ngsim)
    assert set(splits) == set(ngsim.scene_ids)
    per_location = Counter((scene.partition("/")[0], name) for scene, name in splits.items())
    assert per_location == {
        ("Lankershim", "train"): 20,
        ("Lankershim", "val"): 4,
        ("Lankershim", "test"): 4,
        ("US101", "train"): 20,
        ("US101", "val"): 4,
        ("US101", "test"): 4,
        ("Peachtree", "train"): 6,
        ("Peachtree", "val"): 1,
        ("Peachtree", "test"): 1,
    }


def test_split_is_deterministic_and_seeded(ngsim: TrackTable) -> None:
    assert split_scenes(ngsim, seed=3) == split_scenes(ngsim, seed=3)
    assert split_scenes(ngsim, seed=3) != split_scenes(ngsim, seed=4)
    # one location's split does not depend on the other locations
    alone = split_scenes(ngsim.select(locations="US101"), seed=3)
    together = split_scenes(ngsim, seed=3)
    assert alone == {s: n for s, n in together.items() if s.startswith("US101/")}


def test_partition_keeps_scenes_whole(ngsim: TrackTable) -> None:
    splits = make_splits(ngsim, (0.6, 0.2, 0.2), seed=1)
    parts = splits.partition(ngsim)
    assert sum(part.n_tracks for part in parts.values()) == ngsim.n_tracks
    scenes = {name: set(part.scene_ids) for name, part in parts.items()}
    assert not (
        scenes["train"] & scenes["val"] or scenes["train"] & scenes["test"] or scenes["val"] & scenes["test"]
    )
    for name, part in parts.items():
        assert all(splits.scenes[s] == name for s in part.scene_ids)


def test_small_locations_are_split_by_time_blocks(SAMPLE_DIR: Path, ngsim: TrackTable) -> None:
    pedestrians = load_sind_pedestrians(SAMPLE_DIR / "sind")  # one recording: fewer scenes than splits
    table = TrackTable.concat([ngsim.select(locations="Peachtree"), pedestrians])
    splits = make_splits(table, (0.6, 0.2, 0.2))
    assert "SinD-Xian/Xian_412_m1" not in splits.scenes
    assert "SinD-Xian/Xian_412_m1" not in split_scenes(table, (0.6, 0.2, 0.2))
    cut_a, cut_b = splits.time_cuts["SinD-Xian/Xian_412_m1"]
    parts = splits.partition(table)
    starts = {
        name: sorted(float(tr.t[0]) for tr in part.tracks() if tr.location == "SinD-Xian")
        for name, part in parts.items()
    }
    assert [len(starts[n]) for n in SPLIT_NAMES] == [3, 1, 1]  # 5 tracks, 60/20/20
    assert max(starts["train"]) < cut_a <= min(starts["val"])
    assert max(starts["val"]) < cut_b <= min(starts["test"])
    # a track is never cut: every track is in exactly one part
    assert sum(p.n_tracks for p in parts.values()) == table.n_tracks


def test_round_trip_json(tmp_path: Path, ngsim: TrackTable, SAMPLE_DIR: Path) -> None:
    table = TrackTable.concat(
        [ngsim.select(locations="Peachtree"), load_sind_pedestrians(SAMPLE_DIR / "sind")]
    )
    splits = make_splits(table, (0.8, 0.2, 0.0), seed=5)
    assert math.isinf(splits.time_cuts["SinD-Xian/Xian_412_m1"][1])  # no test block
    write_splits(splits, tmp_path / "splits.json")
    again = read_splits(tmp_path / "splits.json")
    assert again == splits
    document = json.loads((tmp_path / "splits.json").read_text())
    assert document["time_cuts"]["SinD-Xian/Xian_412_m1"][1] is None
    # a plain mapping from split_scenes can be stored too
    plain = split_scenes(ngsim)
    write_splits(plain, tmp_path / "plain.json")
    loaded = read_splits(tmp_path / "plain.json")
    assert dict(loaded.scenes) == plain and loaded.fractions is None and loaded.seed is None
    assert loaded.partition(ngsim)["train"].n_tracks > 0


def test_unknown_scene_and_bad_arguments(tmp_path: Path, ngsim: TrackTable) -> None:
    splits = make_splits(ngsim.select(locations="Peachtree"))
    with pytest.raises(KeyError, match="Lankershim"):
        splits.partition(ngsim)
    with pytest.raises(ValueError, match="sum"):
        split_scenes(ngsim, (0.5, 0.2, 0.2))
    with pytest.raises(ValueError, match="3 values"):
        split_scenes(ngsim, (0.5, 0.5))
    with pytest.raises(ValueError, match=">= 0"):
        split_scenes(ngsim, (1.2, -0.2, 0.0))
    with pytest.raises(ValueError, match="seed"):
        split_scenes(ngsim, seed=-1)
    with pytest.raises(ValueError, match="expected one of"):
        Splits(scenes={"a/b": "training"})
    (tmp_path / "x.json").write_text("{}")
    with pytest.raises(ValueError, match="not a polycheck split file"):
        read_splits(tmp_path / "x.json")


@settings(max_examples=200, deadline=None)
@given(
    n=st.integers(0, 60),
    weights=st.tuples(st.integers(0, 10), st.integers(0, 10), st.integers(0, 10)).filter(
        lambda w: sum(w) > 0
    ),
)
def test_allocation(n: int, weights: tuple[int, int, int]) -> None:
    fractions = [w / sum(weights) for w in weights]
    counts = _allocate(n, fractions)
    assert sum(counts) == n and min(counts) >= 0
    nonzero = [i for i, f in enumerate(fractions) if f > 0]
    if n >= len(nonzero):
        assert all(counts[i] >= 1 for i in nonzero)
    assert all(counts[i] == 0 for i, f in enumerate(fractions) if f == 0)
    assert all(
        abs(c - n * f) <= 1.0 + (1 if n >= len(nonzero) else 0)
        for c, f in zip(counts, fractions, strict=True)
    )


def test_many_scenes_fractions_are_close() -> None:
    tracks = [
        Track(f"L/s{i:03d}", "1", "vehicle", np.array([0.0, 0.1]), np.zeros((2, 3)), 4.0, 2.0)
        for i in range(200)
    ]
    splits = split_scenes(TrackTable.from_tracks(tracks), (0.7, 0.15, 0.15), seed=11)
    assert Counter(splits.values()) == {"train": 140, "val": 30, "test": 30}
