"""Fixtures of the model tests: the repo's sample, tiny window sets and a tiny trained checkpoint.

Everything here reads only files in the repository (``data/sample``), never ``../shared``.
"""

from __future__ import annotations

from pathlib import Path

import pytest

torch = pytest.importorskip("torch")

from polycheck_model.data import WindowConfig, Windows, load_or_make_splits, make_windows, split_table  # noqa: E402

from polycheck.tracks import TrackTable, read_tracks  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
SAMPLE_TABLE = REPO / "data" / "sample" / "ngsim_tracks.csv.gz"
#: Scenes of the sample used for the tiny runs (a few scenes keep window building under a second).
TINY_SCENES = 2


@pytest.fixture(autouse=True)
def _one_thread() -> None:
    torch.set_num_threads(1)


@pytest.fixture(scope="session")
def sample_table() -> TrackTable:
    """The repo's NGSIM table (all 2,369 tracks)."""
    return read_tracks(SAMPLE_TABLE)


@pytest.fixture(scope="session")
def tiny_table(sample_table: TrackTable) -> TrackTable:
    """A few scenes of each split of the committed NGSIM split."""
    splits = load_or_make_splits(sample_table, None, "vehicle")
    long_tracks: dict[str, int] = {}
    for track in sample_table.iter_tracks():
        long_tracks[track.scene_id] = long_tracks.get(track.scene_id, 0) + int(track.duration >= 5.0)
    keep = []
    for name in ("train", "val", "test"):
        scenes = sorted(
            (s for s, split in splits.scenes.items() if split == name), key=lambda s: (-long_tracks[s], s)
        )
        keep += scenes[: TINY_SCENES if name == "train" else 1]
    return sample_table.select(scene_ids=keep)


@pytest.fixture(scope="session")
def tiny_windows(tiny_table: TrackTable, sample_table: TrackTable) -> dict[str, Windows]:
    """4 s windows of the tiny table, per split."""
    parts = split_table(tiny_table, load_or_make_splits(sample_table, None, "vehicle"))
    return {k: make_windows(v, WindowConfig(horizon_s=4.0), "vehicle") for k, v in parts.items()}


def _tiny_model(
    factory: pytest.TempPathFactory, config: object, sets: dict[str, Windows], name: str, note: str
) -> Path:
    """Train ``config`` for 2 epochs on ``sets`` and save it as ``name`` in a fresh temporary folder."""
    from polycheck_model.checkpoint import save_checkpoint
    from polycheck_model.training import TrainConfig, train

    result = train(
        config,  # type: ignore[arg-type]
        sets["train"],
        sets["val"],
        TrainConfig(epochs=2, batch_size=64, patience=5),
        progress=False,
    )
    path = factory.mktemp("ckpt") / name
    save_checkpoint(path, result.network, {"note": note})
    return path


@pytest.fixture(scope="session")
def tiny_checkpoint(tmp_path_factory: pytest.TempPathFactory, tiny_windows: dict[str, Windows]) -> Path:
    """A P2 model (6 modes, 4 s) trained for 2 epochs on the tiny windows."""
    from polycheck_model.network import ModelConfig

    return _tiny_model(tmp_path_factory, ModelConfig(hidden=32), tiny_windows, "tiny.pt", "tiny test model")


@pytest.fixture(scope="session")
def tiny_lane_checkpoint(tmp_path_factory: pytest.TempPathFactory, tiny_windows: dict[str, Windows]) -> Path:
    """A P2 model with a lane encoder (4 slots of 6 points), trained 2 epochs on the tiny windows + lanes."""
    from polycheck_model.lanes import LANE_FILE, attach_lanes, read_lane_file
    from polycheck_model.network import ModelConfig

    lines = read_lane_file(LANE_FILE)
    sets = {k: attach_lanes(w, lines, 4, 6) for k, w in tiny_windows.items()}
    config = ModelConfig(hidden=16, modes=3, lanes=4, lane_points=6)
    return _tiny_model(tmp_path_factory, config, sets, "tiny_lanes.pt", "tiny test model with lanes")
