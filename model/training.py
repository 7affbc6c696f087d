"""Training loop: AdamW, shuffled mini-batches, early stopping and selection on validation.

``TrainConfig.select`` says what "best" means: ``"de"`` (the v2 recipe) keeps the state with the lowest
validation displacement error at T of the most probable mode (minFDE breaks ties and is logged), ``"loss"``
the lowest validation loss (v1). The best state is restored at the end. Validation is the only data used
for stopping and selection; the test split never enters here.

With ``mirror`` every training batch reflects a random half of its windows left/right in the actor frame
(y, sin of the target, its neighbours and its future change sign): traffic is not symmetric (drivers keep
right, turns differ), so it is an option measured on validation, not a default.
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import torch
from polycheck_model.data import Windows
from polycheck_model.losses import prediction_loss
from polycheck_model.network import Batch, ModelConfig, PredictorNetwork, batch_from_windows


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
        select: "de" (validation DE at T of the most probable mode) or "loss" (validation loss).
        mirror: left/right mirror augmentation of the training batches.
        ema: decay of an exponential moving average of the weights, updated every step; validation,
            selection and the returned network use the average (0: the raw weights).
        lane_dropout: fraction of training windows whose whole lane context is hidden (every slot
            masked), so a lane model still predicts sensibly when a user sends no lanes.
    """

    epochs: int = 40
    batch_size: int = 128
    lr: float = 2e-3
    weight_decay: float = 1e-4
    patience: int = 6
    seed: int = 0
    threads: int = 1
    max_minutes: float = 10.0
    select: str = "de"
    mirror: bool = False
    ema: float = 0.0
    lane_dropout: float = 0.0

    def __post_init__(self) -> None:
        if self.select not in ("de", "loss"):
            raise ValueError(f"select = {self.select!r}: expected 'de' or 'loss'")
        if not 0.0 <= self.lane_dropout <= 1.0:
            raise ValueError(f"lane_dropout = {self.lane_dropout!r}: expected 0 <= lane_dropout <= 1")
        if not 0.0 <= self.ema < 1.0:
            raise ValueError(f"ema = {self.ema!r}: expected 0 <= ema < 1")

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
            parts = _loss(network.config, out, batch.future[:, idx])
            total += float(parts.total) * rows.size
            count += rows.size
    return total / max(count, 1)


def _loss(config: ModelConfig, out: Any, future: torch.Tensor) -> Any:
    return prediction_loss(out, future, config.loss, config.relax, config.soft_temperature_m)


def validation_scores(
    network: PredictorNetwork, windows: Windows, batch_size: int = 1024
) -> tuple[float, float]:
    """Mean DE at T of the most probable mode and mean minFDE over ``windows`` (m)."""
    horizon = network.config.horizon_s
    t = torch.tensor([horizon], dtype=torch.float32)
    f = round(horizon / 0.1)
    de_sum, fde_sum = 0.0, 0.0
    network.eval()
    with torch.no_grad():
        for start in range(0, len(windows), batch_size):
            rows = np.arange(start, min(start + batch_size, len(windows)))
            batch = batch_from_windows(windows, rows, with_future=False)
            out = network(batch, t)
            truth = torch.from_numpy(windows.future[rows, f, :2].astype(np.float32))
            err = torch.linalg.vector_norm(out.mean[:, :, 0, :2] - truth[:, None], dim=-1)  # (B, M)
            top = out.logits.argmax(dim=1)
            de_sum += float(err.gather(1, top[:, None]).sum())
            fde_sum += float(err.min(dim=1).values.sum())
    n = max(len(windows), 1)
    return de_sum / n, fde_sum / n


def mirrored(batch: Batch, flip: torch.Tensor) -> Batch:
    """``batch`` with the rows where ``flip (B,)`` is True reflected across the actor frame's x axis."""
    sign = torch.ones(flip.shape[0], 1, 4)
    sign[flip, :, 1] = -1.0
    sign[flip, :, 2] = -1.0
    return Batch(
        history=batch.history * sign,
        neighbours=batch.neighbours * sign[:, None],
        neighbour_mask=batch.neighbour_mask,
        neighbour_extent=batch.neighbour_extent,
        extent=batch.extent,
        agent_type=batch.agent_type,
        speed0=batch.speed0,
        future=None if batch.future is None else batch.future * sign,
        lanes=None if batch.lanes is None else batch.lanes * sign[:, None, :, :2],
        lane_mask=batch.lane_mask,
    )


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
    anchors = None
    if config.anchors == "kmeans":
        from polycheck_model.anchors import kmeans_anchors

        anchors = kmeans_anchors(train_windows, config.modes, config.horizon_s, seed=settings.seed)
    network = PredictorNetwork(config, anchors)
    optimiser = torch.optim.AdamW(network.parameters(), lr=settings.lr, weight_decay=settings.weight_decay)
    steps_per_epoch = math.ceil(len(train_windows) / settings.batch_size)
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(
        optimiser, T_max=max(1, settings.epochs * steps_per_epoch), eta_min=settings.lr * 0.05
    )
    knots = torch.tensor(config.knots(), dtype=torch.float32)
    idx = _knot_indices(config)
    averaged = copy.deepcopy(network) if settings.ema > 0 else network
    best_state = {k: v.detach().clone() for k, v in network.state_dict().items()}
    best_loss, best_epoch, stale = math.inf, -1, 0
    best_score = (math.inf, math.inf)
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
            if settings.mirror:
                batch = mirrored(batch, torch.from_numpy(rng.random(rows.size) < 0.5))
            if settings.lane_dropout > 0 and batch.lane_mask is not None:
                hide = torch.from_numpy(rng.random(rows.size) < settings.lane_dropout)
                batch.lane_mask = batch.lane_mask * (~hide)[:, None].to(batch.lane_mask.dtype)
            assert batch.future is not None
            out = network(batch, knots)
            parts = _loss(config, out, batch.future[:, idx])
            optimiser.zero_grad(set_to_none=True)
            parts.total.backward()  # type: ignore[no-untyped-call]
            torch.nn.utils.clip_grad_norm_(network.parameters(), 5.0)
            optimiser.step()
            schedule.step()
            if averaged is not network:
                with torch.no_grad():
                    for target, source in zip(averaged.parameters(), network.parameters(), strict=True):
                        target.mul_(settings.ema).add_(source.detach(), alpha=1.0 - settings.ema)
            running += float(parts.total.detach())
        val_loss = evaluate_loss(averaged, val_windows)
        val_de, val_fde = validation_scores(averaged, val_windows)
        train_loss = running / steps_per_epoch
        history.append(
            {
                "epoch": epoch,
                "train_loss": train_loss,
                "val_loss": val_loss,
                "val_de": val_de,
                "val_min_fde": val_fde,
            }
        )
        bar.set_postfix(train=f"{train_loss:.3f}", val=f"{val_loss:.3f}", de=f"{val_de:.3f}")
        score = (val_de, val_fde) if settings.select == "de" else (val_loss, 0.0)
        if score[0] < best_score[0] - 1e-4 or (
            abs(score[0] - best_score[0]) <= 1e-4 and score[1] < best_score[1]
        ):
            best_score = score
            best_loss, best_epoch, stale = val_loss, epoch, 0
            best_state = {k: v.detach().clone() for k, v in averaged.state_dict().items()}
        else:
            stale += 1
        if stale >= settings.patience or (time.perf_counter() - start) / 60.0 > settings.max_minutes:
            break
    bar.close()
    network.load_state_dict(best_state)
    network.eval()
    return TrainResult(network, history, best_epoch, best_loss, time.perf_counter() - start)
