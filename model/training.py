"""Training loop: AdamW, shuffled mini-batches, early stopping on the validation loss.

The best state (lowest validation loss) is kept and restored at the end. Validation is the only data
used for stopping and selection; the test split never enters here.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import torch
from polycheck_model.data import Windows
from polycheck_model.losses import prediction_loss
from polycheck_model.network import ModelConfig, PredictorNetwork, batch_from_windows


@dataclass(frozen=True)
class TrainConfig:
    """Optimisation settings.

    Attributes:
        epochs: maximum epochs.
        batch_size: windows per step.
        lr: AdamW learning rate (cosine-decayed to 5 % over ``epochs``).
        weight_decay: AdamW weight decay.
        patience: stop after this many epochs without a lower validation loss.
        seed: torch / numpy seed (initialisation and batch order).
        threads: torch intra-op threads (<= 2 on the shared machines).
        max_minutes: wall-clock cap (the best state so far is kept).
    """

    epochs: int = 40
    batch_size: int = 128
    lr: float = 2e-3
    weight_decay: float = 1e-4
    patience: int = 6
    seed: int = 0
    threads: int = 1
    max_minutes: float = 10.0

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return asdict(self)


@dataclass
class TrainResult:
    """What a training run returns: the network (best validation state) and its log."""

    network: PredictorNetwork
    history: list[dict[str, float]]
    best_epoch: int
    best_val_loss: float
    seconds: float


def evaluate_loss(network: PredictorNetwork, windows: Windows, batch_size: int = 512) -> float:
    """Mean training loss over ``windows`` (no gradient)."""
    knots = torch.tensor(network.config.knots(), dtype=torch.float32)
    idx = _knot_indices(network.config)
    total, count = 0.0, 0
    network.eval()
    with torch.no_grad():
        for start in range(0, len(windows), batch_size):
            rows = np.arange(start, min(start + batch_size, len(windows)))
            batch = batch_from_windows(windows, rows)
            assert batch.future is not None
            out = network(batch, knots)
            parts = prediction_loss(out, batch.future[:, idx], network.config.loss, network.config.relax)
            total += float(parts.total) * rows.size
            count += rows.size
    return total / max(count, 1)


def _knot_indices(config: ModelConfig) -> torch.Tensor:
    """Rows of ``Windows.future`` (0.1 s grid) at the supervised times."""
    return torch.tensor([round(t / 0.1) for t in config.knots()], dtype=torch.int64)


def train(
    config: ModelConfig,
    train_windows: Windows,
    val_windows: Windows,
    settings: TrainConfig,
    progress: bool = True,
    description: str = "train",
) -> TrainResult:
    """Train a network for ``config`` on ``train_windows``, stopping early on ``val_windows``.

    Args:
        config: the network.
        train_windows: training windows (horizon >= ``config.horizon_s``, same history).
        val_windows: validation windows (early stopping and the kept state).
        settings: optimisation settings.
        progress: show a tqdm bar (per epoch).
        description: the bar's label.

    Raises:
        ValueError: empty windows, or windows shorter than the horizon / history.
    """
    for name, w in (("train", train_windows), ("val", val_windows)):
        if len(w) == 0:
            raise ValueError(f"{name} windows: none (is the data long enough for {config.horizon_s} s?)")
        if w.config.horizon_s + 1e-9 < config.horizon_s or w.config.history_steps != config.history_steps:
            raise ValueError(
                f"{name} windows: horizon {w.config.horizon_s} s / history {w.config.history_s} s "
                "do not match "
                f"the model's {config.horizon_s} s / {config.history_s} s"
            )
    from tqdm.auto import tqdm  # type: ignore[import-untyped]

    torch.set_num_threads(max(1, min(int(settings.threads), 2)))
    torch.manual_seed(settings.seed)
    rng = np.random.default_rng(settings.seed)
    network = PredictorNetwork(config)
    optimiser = torch.optim.AdamW(network.parameters(), lr=settings.lr, weight_decay=settings.weight_decay)
    steps_per_epoch = math.ceil(len(train_windows) / settings.batch_size)
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(
        optimiser, T_max=max(1, settings.epochs * steps_per_epoch), eta_min=settings.lr * 0.05
    )
    knots = torch.tensor(config.knots(), dtype=torch.float32)
    idx = _knot_indices(config)
    best_state = {k: v.detach().clone() for k, v in network.state_dict().items()}
    best_loss, best_epoch, stale = math.inf, -1, 0
    history: list[dict[str, float]] = []
    start = time.perf_counter()
    bar = tqdm(range(settings.epochs), desc=description, disable=not progress, leave=False, unit="epoch")
    for epoch in bar:
        network.train()
        order = rng.permutation(len(train_windows))
        running = 0.0
        for s in range(steps_per_epoch):
            rows = np.sort(order[s * settings.batch_size : (s + 1) * settings.batch_size])
            batch = batch_from_windows(train_windows, rows)
            assert batch.future is not None
            out = network(batch, knots)
            parts = prediction_loss(out, batch.future[:, idx], config.loss, config.relax)
            optimiser.zero_grad(set_to_none=True)
            parts.total.backward()  # type: ignore[no-untyped-call]
            torch.nn.utils.clip_grad_norm_(network.parameters(), 5.0)
            optimiser.step()
            schedule.step()
            running += float(parts.total.detach())
        val_loss = evaluate_loss(network, val_windows)
        train_loss = running / steps_per_epoch
        history.append({"epoch": epoch, "train_loss": train_loss, "val_loss": val_loss})
        bar.set_postfix(train=f"{train_loss:.3f}", val=f"{val_loss:.3f}")
        if val_loss < best_loss - 1e-4:
            best_loss, best_epoch, stale = val_loss, epoch, 0
            best_state = {k: v.detach().clone() for k, v in network.state_dict().items()}
        else:
            stale += 1
        if stale >= settings.patience or (time.perf_counter() - start) / 60.0 > settings.max_minutes:
            break
    bar.close()
    network.load_state_dict(best_state)
    network.eval()
    return TrainResult(network, history, best_epoch, best_loss, time.perf_counter() - start)
