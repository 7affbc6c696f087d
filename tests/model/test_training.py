"""Losses, a training step, checkpoints (round trip and clear errors)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from polycheck_model.checkpoint import (
    VERSION,
    CheckpointError,
    load_checkpoint,
    read_checkpoint,
    save_checkpoint,
)
from polycheck_model.data import Windows
from polycheck_model.losses import SCALE_FLOOR, laplace_nll, prediction_loss
from polycheck_model.network import ModelConfig, PredictorNetwork, batch_from_windows
from polycheck_model.training import TrainConfig, evaluate_loss, train


def test_laplace_nll_and_floor() -> None:
    y, mu = torch.tensor([1.0]), torch.tensor([0.5])
    b = torch.tensor([0.25])
    np.testing.assert_allclose(laplace_nll(y, mu, b).numpy(), [np.log(0.5) + 2.0], rtol=1e-6)
    tiny = laplace_nll(y, mu, torch.tensor([1e-6]))  # floored at 0.05 m
    np.testing.assert_allclose(tiny.numpy(), [np.log(2 * SCALE_FLOOR[0]) + 0.5 / SCALE_FLOOR[0]], rtol=1e-6)


@pytest.mark.parametrize("head", ["wp", "poly", "km"])
def test_a_training_step_lowers_the_loss(head: str, tiny_windows: dict[str, Windows]) -> None:
    torch.manual_seed(0)
    config = ModelConfig(head=head, hidden=32, modes=3)
    network = PredictorNetwork(config)
    batch = batch_from_windows(tiny_windows["train"], np.arange(64))
    knots = torch.tensor(config.knots())
    rows = torch.tensor([round(t / 0.1) for t in config.knots()])
    optimiser = torch.optim.Adam(network.parameters(), lr=3e-3)
    assert batch.future is not None
    losses = []
    for _ in range(8):
        parts = prediction_loss(network(batch, knots), batch.future[:, rows], config.loss)
        optimiser.zero_grad()
        parts.total.backward()
        optimiser.step()
        losses.append(float(parts.total.detach()))
    assert losses[-1] < losses[0]


def test_smooth_l1_is_single_mode() -> None:
    with pytest.raises(ValueError, match="single-mode"):
        ModelConfig(loss="smooth_l1", modes=6)
    config = ModelConfig(loss="smooth_l1", modes=1, head="poly")
    assert PredictorNetwork(config).head.scale_layer is None  # type: ignore[union-attr]


def test_train_early_stops_and_keeps_the_best(tiny_windows: dict[str, Windows]) -> None:
    config = ModelConfig(hidden=16, modes=2)
    result = train(
        config,
        tiny_windows["train"],
        tiny_windows["val"],
        TrainConfig(epochs=3, patience=1, batch_size=128),
        progress=False,
    )
    assert 1 <= len(result.history) <= 3
    assert evaluate_loss(result.network, tiny_windows["val"]) == pytest.approx(result.best_val_loss, rel=1e-4)


def test_train_rejects_mismatched_windows(tiny_windows: dict[str, Windows]) -> None:
    with pytest.raises(ValueError, match=r"horizon 4\.0 s / history 1\.0 s do not match the model's 8\.0 s"):
        train(
            ModelConfig(horizon_s=8.0),
            tiny_windows["train"],
            tiny_windows["val"],
            TrainConfig(epochs=1),
            progress=False,
        )


def test_checkpoint_round_trip(tmp_path: Path, tiny_windows: dict[str, Windows]) -> None:
    network = PredictorNetwork(
        ModelConfig(head="wp", hidden=16, supervision_step_s=None, supervision_times=(0, 2, 4))
    )
    path = save_checkpoint(tmp_path / "sub" / "m.pt", network, {"val_loss": 1.5})
    loaded, meta = load_checkpoint(path)
    assert loaded.config == network.config and meta == {"val_loss": 1.5}
    batch = batch_from_windows(tiny_windows["val"], np.arange(8))
    times = torch.tensor([0.0, 1.0, 4.0])
    with torch.no_grad():
        torch.testing.assert_close(loaded(batch, times).mean, network.eval()(batch, times).mean)


def test_bad_checkpoints_fail_clearly(tmp_path: Path) -> None:
    network = PredictorNetwork(ModelConfig(hidden=16))
    good = save_checkpoint(tmp_path / "good.pt", network)
    document = torch.load(good, weights_only=True)

    with pytest.raises(FileNotFoundError, match="no such checkpoint"):
        load_checkpoint(tmp_path / "missing.pt")

    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(good.read_bytes()[:200])
    with pytest.raises(CheckpointError, match="corrupt or not a torch file"):
        load_checkpoint(corrupt)

    garbage = tmp_path / "garbage.pt"
    garbage.write_text("hello")
    with pytest.raises(CheckpointError, match="corrupt or not a torch file"):
        load_checkpoint(garbage)

    other = tmp_path / "other.pt"
    torch.save({"weights": torch.zeros(3)}, other)
    with pytest.raises(CheckpointError, match="not a polycheck model checkpoint"):
        load_checkpoint(other)

    newer = tmp_path / "newer.pt"
    torch.save({**document, "version": VERSION + 1}, newer)
    with pytest.raises(CheckpointError, match=f"format version {VERSION + 1}.*reads version {VERSION}"):
        read_checkpoint(newer)

    bad_config = tmp_path / "bad_config.pt"
    torch.save({**document, "config": {**document["config"], "head": "transformer"}}, bad_config)
    with pytest.raises(CheckpointError, match=r"bad model config.*head"):
        load_checkpoint(bad_config)

    mismatch = tmp_path / "mismatch.pt"
    torch.save({**document, "config": {**document["config"], "hidden": 32}}, mismatch)
    with pytest.raises(CheckpointError, match="weights do not match"):
        load_checkpoint(mismatch)

    pickled = tmp_path / "pickled.pt"
    torch.save({**document, "meta": {"object": Path("x")}}, pickled)  # not loadable with weights_only
    with pytest.raises(CheckpointError, match="corrupt or not a torch file"):
        load_checkpoint(pickled)
