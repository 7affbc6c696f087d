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
    scene_groups,
    shifted_copies,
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
    groups = scene_groups(ngsim)
    per_location = Counter(
        (group.partition("/")[0], splits[group]) for group in set(groups.values())
    )  # fractions are of groups of shifted copies
    assert per_location == {
        ("Lankershim", "train"): 17,
        ("Lankershim", "val"): 4,
        ("Lankershim", "test"): 3,
        ("US101", "train"): 11,
        ("US101", "val"): 3,
        ("US101", "test"): 2,
        ("Peachtree", "train"): 5,
        ("Peachtree", "val"): 1,
        ("Peachtree", "test"): 1,
    }
    assert all(splits[scene] == splits[group] for scene, group in groups.items())


def test_shifted_copies_of_the_sample(ngsim: TrackTable) -> None:
    """The copies the predictor's first splits leaked across (train/test) are found, with their offsets."""
    pairs = {(a, b): (offset, n) for a, b, offset, n in shifted_copies(ngsim)}
    offset, n = pairs[("US101/USA_US101-20_1", "US101/USA_US101-25_1")]
    assert offset == (8.5, -11.82) and n >= 20
    for a, b in [
        ("US101/USA_US101-28_1", "US101/USA_US101-9_1"),
        ("US101/USA_US101-18_1", "US101/USA_US101-27_1"),
        ("Peachtree/USA_Peach-4_1", "Peachtree/USA_Peach-4_2"),
    ]:
        assert (a, b) in pairs
    groups = scene_groups(ngsim)
    assert groups["US101/USA_US101-25_1"] == groups["US101/USA_US101-20_1"]
    splits = split_scenes(ngsim)
    for a, b, _, _ in shifted_copies(ngsim):
        assert splits[a] == splits[b]


def _drive(
    scene: str, tid: str, t0: float, start: tuple[float, float], n: int = 60, accel: float = 0.0
) -> Track:
    t = t0 + 0.1 * np.arange(n)
    x = start[0] + 12.0 * 0.1 * np.arange(n) + 0.3 * np.sin(np.arange(n) / 7.0) + accel * np.arange(n) ** 1.5
    y = start[1] + 0.2 * np.cos(np.arange(n) / 5.0)
    return Track(scene, tid, "vehicle", t, np.column_stack([x, y, np.zeros(n)]), 4.5, 1.8)


def test_shifted_copy_rule_synthetic() -> None:
    # scene b replays a's cars 2.0 s later on its own clock and 3 m / -40 m away; scene c has the same ids
    # and boxes but other motion; scene d has the same cars standing (no travel): not evidence.
    a = [_drive("L/a", "7", 0.0, (0.0, 0.0)), _drive("L/a", "8", 0.0, (5.0, 3.5))]
    b = [
        Track(
            "L/b",
            tr.track_id,
            "vehicle",
            tr.t[20:] - 2.0,
            tr.poses[20:] + np.array([3.0, -40.0, 0.0]),
            4.5,
            1.8,
        )
        for tr in a
    ]
    c = [_drive("L/c", "7", 0.0, (0.0, 0.0), 40, 5e-3), _drive("L/c", "8", 0.0, (0.0, 0.0), 40, 5e-3)]
    stand = np.zeros((30, 3))
    d = [Track("L/d", tid, "vehicle", 0.1 * np.arange(30), stand.copy(), 4.5, 1.8) for tid in ("7", "8")]
    e = [
        Track("L/e", tid, "vehicle", 0.1 * np.arange(30), stand + np.array([9.0, 9.0, 0.0]), 4.5, 1.8)
        for tid in ("7", "8")
    ]
    table = TrackTable.from_tracks([*a, *b, *c, *d, *e])
    pairs = shifted_copies(table)
    assert [(p[0], p[1], p[2], p[3]) for p in pairs] == [("L/a", "L/b", (-3.0, 40.0), 2)]
    groups = scene_groups(table)
    assert groups == {"L/a": "L/a", "L/b": "L/a", "L/c": "L/c", "L/d": "L/d", "L/e": "L/e"}
    # one matching car is not enough
    one = TrackTable.from_tracks([a[0], b[0], *c])
    assert shifted_copies(one) == []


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
