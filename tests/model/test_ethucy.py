"""The ETH/UCY protocol (polycheck_model.ethucy) on a synthetic table in the Social-GAN layout.

The real table is not shipped; these tests write one with the same files, frame step and columns, where
the answers are known: straight walkers at constant speed (constant velocity is exact), and the window
count of a track of L frames is L - 19 (8 observed + 12 predicted, every frame).
"""

from __future__ import annotations

import csv
import gzip
from pathlib import Path

import numpy as np
import pytest
from polycheck_model.ethucy import (
    FOLDS,
    displacement_errors,
    fold_windows,
    frame_times,
    read_ethucy,
)

from polycheck.errors import DataError

STEMS = (
    "biwi_eth",
    "biwi_hotel",
    "students001",
    "students003",
    "uni_examples",
    "crowds_zara01",
    "crowds_zara02",
    "crowds_zara03",
)
FRAMES = 40  # per track: 21 windows each


def _write(path: Path, tracks_per_file: int = 8) -> Path:
    rng = np.random.default_rng(0)
    with gzip.open(path, "wt", newline="") as handle:
        out = csv.writer(handle)
        out.writerow(["scene_id", "track_id", "agent_type", "t", "x", "y", "yaw", "length", "width"])
        for stem in STEMS:
            for k in range(tracks_per_file):
                start = 0.4 * (10 * k)  # later tracks start later: the time cut has something to cut
                p0, v = rng.uniform(-20, 20, 2), rng.uniform(-1.5, 1.5, 2)
                for j in range(FRAMES):
                    x, y = p0 + v * 0.4 * j
                    out.writerow([stem, k + 1, "pedestrian", f"{start + 0.4 * j:.4f}", x, y, "NaN", 0.7, 0.7])
    return path


def test_folds_follow_the_protocol(tmp_path: Path) -> None:
    table = read_ethucy(_write(tmp_path / "ethucy.csv.gz"))
    for fold, stems in FOLDS.items():
        sets = fold_windows(table, fold)
        test_scenes = {key[0] for key in sets["test"].keys}
        assert test_scenes == {f"{s}/{s}" for s in stems}
        # the test group never reaches training or validation
        for name in ("train", "val"):
            assert not {key[0] for key in sets[name].keys} & test_scenes
        assert len(sets["test"]) == len(stems) * 8 * (FRAMES - 19)
        assert sets["test"].history.shape[1] == 29 and sets["test"].future.shape[1] == 49
        assert len(sets["val"]) > 0 and len(sets["train"]) > len(sets["val"])


def test_constant_velocity_is_exact_on_straight_walkers(tmp_path: Path) -> None:
    from polycheck_model.baselines import baseline

    table = read_ethucy(_write(tmp_path / "ethucy.csv.gz"))
    test = fold_windows(table, "zara1")["test"]
    idx = np.rint(frame_times() / 0.1).astype(int)
    truth = test.future[:, idx, :2].astype(np.float64)
    cv = baseline("CV", test, frame_times())[..., :2]
    errors = displacement_errors(cv, np.ones((len(test), 1)), truth)
    assert max(float(np.max(v)) for v in errors.values()) < 1e-4


def test_displacement_errors_by_hand() -> None:
    truth = np.zeros((1, 12, 2))
    mean = np.zeros((1, 2, 12, 2))
    mean[0, 0, :, 0] = 1.0  # mode 0: 1 m off everywhere
    mean[0, 1, -1, 1] = 3.0  # mode 1: exact but 3 m off at the end
    errors = displacement_errors(mean, np.array([[0.7, 0.3]]), truth)
    assert errors["ade"][0] == pytest.approx(1.0) and errors["fde"][0] == pytest.approx(1.0)
    assert errors["min_ade"][0] == pytest.approx(0.25) and errors["min_fde"][0] == pytest.approx(1.0)


def test_bad_files_are_named(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="ETH/UCY"):
        read_ethucy(tmp_path / "missing.csv.gz")
    bad = tmp_path / "bad.csv"
    bad.write_text("frame,ped,x,y\n1,2,3,4\n")
    with pytest.raises(DataError, match=r"bad\.csv"):
        read_ethucy(bad)
    with pytest.raises(ValueError, match="fold 'nowhere'"):
        fold_windows(read_ethucy(_write(tmp_path / "ok.csv.gz", 2)), "nowhere")
