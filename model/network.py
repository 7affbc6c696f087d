"""The predictor network: an actor/neighbour encoder and one head (:mod:`polycheck_model.heads`).

Encoders (chosen by :attr:`ModelConfig.encoder`; see ``results/model/README.md`` for the measurements
behind the default):

- ``mlp``: the target's flattened history, box and type through a 2-layer MLP; each neighbour's flattened
  history (with its validity mask) and box through a shared MLP and a masked max-pool; both concatenated
  and fused by one more layer.
- ``gru``: the same with a GRU over the history steps instead of flattening.
- ``attention``: the MLP embeddings, with the target attending over its neighbours (one multi-head
  attention layer) instead of max-pooling.

Inputs are the tensors of :class:`Batch` (actor frame, see :mod:`polycheck_model.data`). Positions are
divided by :data:`INPUT_SCALE_M` on the way in.
"""

from __future__ import annotations

import itertools
from dataclasses import asdict, dataclass, field
from typing import Any, Final

import numpy as np
import torch
from polycheck_model.data import STEP_S, Windows
from polycheck_model.heads import (
    Head,
    HeadOutput,
    KinematicHead,
    PolynomialHead,
    WaypointHead,
    supervised_times,
)
from polycheck_model.losses import SCALE_FLOOR
from torch import Tensor, nn

INPUT_SCALE_M: Final = 10.0
"""Input positions are divided by this (m)."""
ENCODERS: Final = ("mlp", "gru", "attention")
HEADS: Final = ("wp", "poly", "km")
LOSSES: Final = ("wta_l1", "nll", "smooth_l1")
ANCHORS: Final = ("kmeans", "cv")
#: What a checkpoint written before the v2 recipe meant by the keys it does not have.
LEGACY_DEFAULTS: Final[dict[str, Any]] = {
    "anchors": "cv",
    "classifier_hidden": 0,
    "scale_lift": False,
    "soft_temperature_m": 1.0,
    "lanes": 0,
    "lane_points": 10,
}


@dataclass(frozen=True)
class ModelConfig:
    """Everything that defines a network (stored in checkpoints).

    Attributes:
        agent_type: the actors it predicts ("vehicle", "pedestrian", ...).
        head: "wp", "poly" or "km".
        degree: d of the mean polynomials (poly head).
        scale_degree: k of the log-scale polynomials (poly head).
        modes: M.
        horizon_s: T (s).
        history_s: seconds of history (s).
        supervision_step_s: dense supervision step (s), or None with ``supervision_times``.
        supervision_times: explicit supervised times (s), or None.
        loss: "wta_l1" (v2: L1 of the winning mode's mean, Laplace NLL of its scales against the detached
            mean, soft-target cross-entropy of the modes), "nll" (v1: Laplace NLL of the winner + hard
            cross-entropy) or "smooth_l1" (single mode, no scales).
        encoder: "mlp", "gru" or "attention".
        hidden: embedding width D.
        neighbours: K neighbour slots.
        heading: whether sin/cos are modelled (C = 4) or not (C = 2, pedestrians).
        km_penalty: L2 weight on the KM head's outputs.
        relax: weight of the non-winning modes' NLL in the winner-takes-all loss (0 = plain WTA).
        anchors: "kmeans" (per-mode offset anchors from the training futures, poly and wp heads) or "cv";
            None: "kmeans", except "cv" for the KM head (which has no offset anchors).
        classifier_hidden: width of the mode classifier's hidden layer (0: one linear layer).
        scale_lift: lift the log-scale polynomials to the floor (poly head; see :mod:`heads`), so the
            scales served are the scales evaluated.
        soft_temperature_m: temperature (m) of the classifier's soft targets ``softmax(-ADE_m / T)``.
        lanes: L lane slots of the lane encoder (0: no lane input; :mod:`polycheck_model.lanes`).
        lane_points: P points per lane slot.
    """

    agent_type: str = "vehicle"
    head: str = "poly"
    degree: int = 2
    scale_degree: int = 1
    modes: int = 6
    horizon_s: float = 4.0
    history_s: float = 1.0
    supervision_step_s: float | None = 0.1
    supervision_times: tuple[float, ...] | None = None
    loss: str = "wta_l1"
    encoder: str = "mlp"
    hidden: int = 128
    neighbours: int = 8
    heading: bool = True
    km_penalty: float = 0.1
    relax: float = 0.0
    anchors: str | None = None
    classifier_hidden: int = 128
    scale_lift: bool = True
    soft_temperature_m: float = 1.0
    lanes: int = 0
    lane_points: int = 10

    def __post_init__(self) -> None:
        if self.head not in HEADS:
            raise ValueError(f"head = {self.head!r}: expected one of {', '.join(HEADS)}")
        if self.encoder not in ENCODERS:
            raise ValueError(f"encoder = {self.encoder!r}: expected one of {', '.join(ENCODERS)}")
        if self.loss not in LOSSES:
            raise ValueError(f"loss = {self.loss!r}: expected one of {', '.join(LOSSES)}")
        if self.anchors is None:
            object.__setattr__(self, "anchors", "cv" if self.head == "km" else "kmeans")
        if self.anchors not in ANCHORS:
            raise ValueError(f"anchors = {self.anchors!r}: expected one of {', '.join(ANCHORS)}")
        if self.anchors == "kmeans" and self.head == "km":
            raise ValueError("anchors = 'kmeans': the KM head has no offset anchors (use 'cv')")
        if self.lanes < 0 or self.lane_points < 2:
            raise ValueError(
                f"lanes = {self.lanes}, lane_points = {self.lane_points}: expected >= 0 and >= 2"
            )
        if not self.soft_temperature_m > 0:
            raise ValueError(f"soft_temperature_m = {self.soft_temperature_m!r}: expected > 0")
        if self.loss == "smooth_l1" and self.modes != 1:
            raise ValueError("loss = 'smooth_l1' is the single-mode variant: expected modes = 1")
        if self.head == "km" and not self.heading:
            raise ValueError("head = 'km' needs a heading (vehicles)")
        if self.supervision_times is not None:
            object.__setattr__(self, "supervision_times", tuple(float(t) for t in self.supervision_times))
        self.knots()  # validates the supervision

    def knots(self) -> list[float]:
        """Return the supervised times (s)."""
        times = None if self.supervision_times is None else list(self.supervision_times)
        return supervised_times(self.horizon_s, self.supervision_step_s, times)

    @property
    def components(self) -> int:
        """C: 4 with heading, 2 without."""
        return 4 if self.heading else 2

    @property
    def history_steps(self) -> int:
        """H."""
        return round(self.history_s / STEP_S) + 1

    @property
    def label(self) -> str:
        """Short name: WP, P2, P2(b0), KM, ..."""
        if self.head == "wp":
            return "WP"
        if self.head == "km":
            return "KM"
        return f"P{self.degree}"

    def to_dict(self) -> dict[str, Any]:
        """JSON/checkpoint-ready dict."""
        out = asdict(self)
        if out["supervision_times"] is not None:
            out["supervision_times"] = list(out["supervision_times"])
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ModelConfig:
        """Inverse of :meth:`to_dict`; unknown keys raise ``ValueError``; keys added by the v2 recipe take
        :data:`LEGACY_DEFAULTS` when absent (a v1 checkpoint keeps meaning what it meant)."""
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"model config: unknown keys {unknown}")
        return cls(**{**LEGACY_DEFAULTS, **data})

    @property
    def future_steps(self) -> int:
        """F: 0.1 s samples of ``0..T``."""
        return round(self.horizon_s / STEP_S) + 1


@dataclass
class Batch:
    """Network inputs for B actors (float32 tensors, actor frame).

    Attributes:
        history: ``(B, H, 4)``.
        neighbours: ``(B, K, H, 4)``.
        neighbour_mask: ``(B, K, H)`` (float 0/1).
        neighbour_extent: ``(B, K, 2)`` m.
        extent: ``(B, 2)`` m.
        agent_type: ``(B,)`` int64.
        speed0: ``(B,)`` m/s.
        future: ``(B, F, 4)`` targets at 0, 0.1, ..., T (None at inference).
        lanes: ``(B, L, P, 2)`` lane centre lines, actor frame (m), or None (no lane context).
        lane_mask: ``(B, L)`` float 0/1, or None.
    """

    history: Tensor
    neighbours: Tensor
    neighbour_mask: Tensor
    neighbour_extent: Tensor
    extent: Tensor
    agent_type: Tensor
    speed0: Tensor
    future: Tensor | None = None
    extra: dict[str, Tensor] = field(default_factory=dict)
    lanes: Tensor | None = None
    lane_mask: Tensor | None = None


def speed_from_history(history: np.ndarray) -> np.ndarray:
    """``(B,)`` m/s: speed at t0 from the last 0.2 s of ``history (B, H, 4)`` (finite difference)."""
    d = history[:, -1, :2] - history[:, -3, :2]
    return np.asarray(np.hypot(d[:, 0], d[:, 1]) / (2 * STEP_S), dtype=np.float32)


def batch_from_windows(
    windows: Windows, rows: np.ndarray | slice | None = None, with_future: bool = True
) -> Batch:
    """Tensors of ``windows[rows]`` (all windows when ``rows`` is None)."""
    sel = slice(None) if rows is None else rows
    history = windows.history[sel]
    return Batch(
        history=torch.from_numpy(np.ascontiguousarray(history)),
        neighbours=torch.from_numpy(np.ascontiguousarray(windows.neighbours[sel])),
        neighbour_mask=torch.from_numpy(np.ascontiguousarray(windows.neighbour_mask[sel], dtype=np.float32)),
        neighbour_extent=torch.from_numpy(np.ascontiguousarray(windows.neighbour_extent[sel])),
        extent=torch.from_numpy(np.ascontiguousarray(windows.extent[sel])),
        agent_type=torch.from_numpy(np.ascontiguousarray(windows.agent_type[sel])),
        speed0=torch.from_numpy(speed_from_history(history)),
        future=torch.from_numpy(np.ascontiguousarray(windows.future[sel])) if with_future else None,
        lanes=None if windows.lanes is None else torch.from_numpy(np.ascontiguousarray(windows.lanes[sel])),
        lane_mask=None
        if windows.lane_mask is None
        else torch.from_numpy(np.ascontiguousarray(windows.lane_mask[sel], dtype=np.float32)),
    )


def _mlp(sizes: list[int]) -> nn.Sequential:
    layers: list[nn.Module] = []
    for a, b in itertools.pairwise(sizes):
        layers += [nn.Linear(a, b), nn.ReLU()]
    return nn.Sequential(*layers)


class LaneEncoder(nn.Module):
    """Polyline encoder: per point ``[x, y, unit direction]`` through a shared MLP, max over the points,
    one more layer per lane, masked max over the lanes → ``(B, D)`` (zeros where no lane is present)."""

    def __init__(self, hidden: int, width: int = 32) -> None:
        super().__init__()
        # narrow per point (L x P points per actor): at 64 wide this encoder took 4 of the 12 ms that
        # 100 actors cost end to end (benchmarks/bench_model.py), at 32 about 1.5
        self.point_mlp = _mlp([4, width // 2, width])
        self.lane_mlp = _mlp([width, hidden])

    def forward(self, lanes: Tensor, mask: Tensor) -> Tensor:
        """``lanes (B, L, P, 2)`` m, ``mask (B, L)`` 0/1 → ``(B, D)``."""
        step = lanes[:, :, 1:] - lanes[:, :, :-1]
        step = torch.cat([step, step[:, :, -1:]], dim=2)
        direction = step / torch.linalg.vector_norm(step, dim=-1, keepdim=True).clamp(min=1e-3)
        points = torch.cat([lanes / INPUT_SCALE_M, direction], dim=-1)
        per_lane = self.lane_mlp(self.point_mlp(points).amax(dim=2))  # (B, L, D)
        neg = torch.finfo(per_lane.dtype).min
        pooled = torch.where(mask[..., None] > 0, per_lane, torch.full_like(per_lane, neg)).amax(dim=1)
        any_lane = mask.amax(dim=1, keepdim=True) > 0
        return torch.where(any_lane, pooled, torch.zeros_like(pooled))


class Encoder(nn.Module):
    """Target + neighbour (+ lane) encoder → ``(B, D)`` embedding (see the module docstring)."""

    def __init__(
        self, kind: str, history_steps: int, hidden: int, lanes: int = 0, lane_points: int = 10
    ) -> None:
        super().__init__()
        self.kind = kind
        self.lanes = lanes
        self.lane_points = lane_points
        self.lane_encoder = LaneEncoder(hidden) if lanes > 0 else None
        h = history_steps
        static = 2 + 4 + 1  # extent, type one-hot, speed
        if kind == "gru":
            self.target_rnn = nn.GRU(4, hidden, batch_first=True)
            self.neighbour_rnn = nn.GRU(5, hidden, batch_first=True)
            self.target_out = _mlp([hidden + static, hidden])
            self.neighbour_out = _mlp([hidden + 2, hidden])
        else:
            self.target_mlp = _mlp([h * 4 + static, hidden, hidden])
            self.neighbour_mlp = _mlp([h * 5 + 2, hidden, hidden])
        if kind == "attention":
            self.attention = nn.MultiheadAttention(hidden, num_heads=4, batch_first=True)
        self.fuse = _mlp([(3 if lanes > 0 else 2) * hidden, hidden])

    def forward(self, batch: Batch) -> Tensor:
        """``(B, D)`` embedding of the batch."""
        b = batch.history.shape[0]
        hist = batch.history.clone()
        hist[..., :2] = hist[..., :2] / INPUT_SCALE_M
        onehot = torch.nn.functional.one_hot(batch.agent_type.clamp(0, 3), 4).to(hist.dtype)
        static = torch.cat([batch.extent / 5.0, onehot, (batch.speed0 / 10.0)[:, None]], dim=-1)
        nb = batch.neighbours.clone()
        nb[..., :2] = nb[..., :2] / INPUT_SCALE_M
        mask = batch.neighbour_mask
        nb = torch.cat([nb * mask[..., None], mask[..., None]], dim=-1)  # (B, K, H, 5)
        k = nb.shape[1]
        present = mask.amax(dim=-1)  # (B, K)
        if self.kind == "gru":
            _, target_h = self.target_rnn(hist)
            target = self.target_out(torch.cat([target_h[0], static], dim=-1))
            if k:
                _, nb_h = self.neighbour_rnn(nb.reshape(b * k, nb.shape[2], 5))
                neigh = self.neighbour_out(
                    torch.cat([nb_h[0].view(b, k, -1), batch.neighbour_extent / 5.0], dim=-1)
                )
        else:
            target = self.target_mlp(torch.cat([hist.reshape(b, -1), static], dim=-1))
            if k:
                flat = torch.cat([nb.reshape(b, k, -1), batch.neighbour_extent / 5.0], dim=-1)
                neigh = self.neighbour_mlp(flat)
        if k == 0:
            pooled = torch.zeros_like(target)
        elif self.kind == "attention":
            keep = present > 0
            none = ~keep.any(dim=1)
            pad_mask = ~keep
            pad_mask[none, 0] = False  # attention needs one key; its output is zeroed below
            attended, _ = self.attention(target[:, None, :], neigh, neigh, key_padding_mask=pad_mask)
            pooled = attended[:, 0] * (~none)[:, None].to(target.dtype)
        else:
            neg = torch.finfo(neigh.dtype).min
            pooled = torch.where(present[..., None] > 0, neigh, torch.full_like(neigh, neg)).amax(dim=1)
            pooled = torch.where(present.amax(dim=1, keepdim=True) > 0, pooled, torch.zeros_like(pooled))
        parts = [target, pooled]
        if self.lane_encoder is not None:
            if batch.lanes is None or batch.lane_mask is None:
                lanes = hist.new_zeros(b, self.lanes, self.lane_points, 2)
                lane_mask = hist.new_zeros(b, self.lanes)
            else:
                lanes, lane_mask = batch.lanes, batch.lane_mask
                if tuple(lanes.shape[1:]) != (self.lanes, self.lane_points, 2):
                    raise ValueError(
                        f"batch.lanes: expected (B, {self.lanes}, {self.lane_points}, 2), "
                        f"got {tuple(lanes.shape)}"
                    )
            parts.append(self.lane_encoder(lanes, lane_mask))
        fused: Tensor = self.fuse(torch.cat(parts, dim=-1))
        return fused


class PredictorNetwork(nn.Module):
    """Encoder + head for one :class:`ModelConfig`."""

    def __init__(self, config: ModelConfig, anchors: np.ndarray | None = None) -> None:
        """Build the network; ``anchors (M, F, 2)`` m (k-means offsets) when ``config.anchors`` is
        "kmeans" (zeros if None: a checkpoint's state dict then carries the real values)."""
        super().__init__()
        self.config = config
        self.encoder = Encoder(
            config.encoder, config.history_steps, config.hidden, config.lanes, config.lane_points
        )
        knots = config.knots()
        scales = config.loss != "smooth_l1"
        anchor_tensor = None
        if config.anchors == "kmeans":
            shape = (config.modes, config.future_steps, 2)
            values = np.zeros(shape) if anchors is None else np.asarray(anchors, dtype=np.float64)
            if values.shape != shape:
                raise ValueError(f"anchors: expected shape {shape}, got {values.shape}")
            anchor_tensor = torch.from_numpy(values).float()
        head: Head
        if config.head == "poly":
            head = PolynomialHead(
                config.hidden,
                config.modes,
                config.components,
                config.horizon_s,
                config.degree,
                config.scale_degree if scales else None,
                anchors=anchor_tensor,
                scale_floor=SCALE_FLOOR if config.scale_lift else None,
            )
        elif config.head == "wp":
            head = WaypointHead(
                config.hidden,
                config.modes,
                config.components,
                config.horizon_s,
                knots,
                scales,
                anchors=anchor_tensor,
            )
        else:
            head = KinematicHead(config.hidden, config.modes, config.horizon_s, knots, config.km_penalty)
        if config.classifier_hidden > 0:
            head.use_classifier(config.hidden, config.classifier_hidden)
        self.head = head

    def forward(self, batch: Batch, times: Tensor) -> HeadOutput:
        """Evaluate the head at ``times (n,)`` seconds for the batch."""
        output: HeadOutput = self.head(self.encoder(batch), batch.speed0, times)
        return output


def parameter_count(module: nn.Module) -> int:
    """Count the trainable parameters."""
    return int(sum(p.numel() for p in module.parameters() if p.requires_grad))
