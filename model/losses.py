"""Training losses (paper Sec. III-C).

- :func:`laplace_nll`: ``log(2b) + |y - mu| / b`` per component, with ``b`` floored
  (:data:`SCALE_FLOOR`: 0.05 m for positions, 0.01 for sin/cos).
- :func:`prediction_loss` with ``loss="wta_l1"`` (the v2 recipe): the winner is the mode with the smallest
  average centroid distance to the truth; its mean is trained by L1 (summed over components, averaged over
  supervised times), its scales by the Laplace NLL against its *detached* mean (so the NLL cannot pull the
  mean toward where the scale is cheap), and the mode logits by the cross-entropy against soft targets
  ``softmax(-ADE_m / T)`` (every mode's distance counts, not only the winner's index);
- with ``loss="nll"`` (v1): multimodal winner-takes-all — the NLL (summed over
  components, averaged over supervised times) of the mode whose mean centroid is closest to the truth on
  average, plus the cross-entropy of the mode logits against that mode; with ``loss="smooth_l1"``: the
  single-mode smooth-L1 of the mean (summed over components, averaged over times; paper Table III).
  Both add the head's regulariser (the KM head's L2 penalty).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final

import torch
import torch.nn.functional as F
from polycheck_model.heads import HeadOutput
from torch import Tensor

SCALE_FLOOR: Final = (0.05, 0.05, 0.01, 0.01)
"""Laplace scale floor per component [x (m), y (m), sin, cos]."""


def floored(scale: Tensor) -> Tensor:
    """``(..., C)`` scales with the per-component floor applied (C = 2 or 4)."""
    floor = torch.tensor(SCALE_FLOOR[: scale.shape[-1]], dtype=scale.dtype)
    return torch.maximum(scale, floor)


def laplace_nll(target: Tensor, mean: Tensor, scale: Tensor) -> Tensor:
    """Elementwise Laplace negative log-likelihood with the scale floor.

    Args:
        target: ``(..., C)`` truth (C = 2 or 4).
        mean: ``(..., C)`` Laplace means, broadcastable to ``target``.
        scale: ``(..., C)`` Laplace scales b > 0 (floored here).

    Returns:
        ``(..., C)`` nats.
    """
    b = floored(scale)
    return torch.log(2.0 * b) + (target - mean).abs() / b


@dataclass
class LossParts:
    """The loss and its terms (floats for logging)."""

    total: Tensor
    regression: float
    classification: float
    regulariser: float


def prediction_loss(
    output: HeadOutput,
    target: Tensor,
    loss: str = "nll",
    relax: float = 0.0,
    temperature_m: float = 1.0,
) -> LossParts:
    """Compute the training loss of one batch.

    Args:
        output: the head's output at the supervised times: mean/scale ``(B, M, n, C)``.
        target: ``(B, n, C')`` truth at the same times, actor frame; its first C columns are used.
        loss: "wta_l1", "nll" or "smooth_l1".
        relax: weight of the mean NLL of the non-winning modes (0 = plain winner-takes-all; "nll" only).
        temperature_m: soft-target temperature of "wta_l1" (m).

    Raises:
        ValueError: an unknown loss, or smooth-L1 with more than one mode.
    """
    c = output.mean.shape[-1]
    y = target[..., :c]
    if loss == "smooth_l1":
        if output.mean.shape[1] != 1:
            raise ValueError("smooth_l1: expected a single mode")
        reg = F.smooth_l1_loss(output.mean[:, 0], y, reduction="none").sum(-1).mean()
        total = reg + output.regulariser
        return LossParts(total, float(reg.detach()), 0.0, float(output.regulariser.detach()))
    if loss == "wta_l1":
        return _wta_l1(output, y, temperature_m)
    if loss != "nll":
        raise ValueError(f"loss = {loss!r}: expected 'wta_l1', 'nll' or 'smooth_l1'")
    nll = laplace_nll(y[:, None], output.mean, output.scale).sum(-1).mean(-1)  # (B, M)
    with torch.no_grad():
        de = torch.linalg.vector_norm(output.mean[..., :2] - y[:, None, :, :2], dim=-1).mean(-1)
        best = de.argmin(dim=1)
    wta = nll.gather(1, best[:, None]).mean()
    if relax > 0 and nll.shape[1] > 1:
        others = (nll.sum(dim=1) - nll.gather(1, best[:, None])[:, 0]) / (nll.shape[1] - 1)
        wta = wta + relax * others.mean()
    ce = F.cross_entropy(output.logits, best) if output.mean.shape[1] > 1 else wta.new_zeros(())
    total = wta + ce + output.regulariser
    return LossParts(total, float(wta.detach()), float(ce.detach()), float(output.regulariser.detach()))


def _wta_l1(output: HeadOutput, y: Tensor, temperature_m: float) -> LossParts:
    """The v2 loss (see the module docstring); ``y (B, n, C)``."""
    ade = torch.linalg.vector_norm(output.mean[..., :2] - y[:, None, :, :2], dim=-1).mean(-1)  # (B, M)
    best = ade.detach().argmin(dim=1)
    pick = best[:, None, None, None].expand(-1, 1, *output.mean.shape[2:])
    mean = output.mean.gather(1, pick)[:, 0]  # (B, n, C)
    scale = output.scale.gather(1, pick)[:, 0]
    regression = (mean - y).abs().sum(-1).mean()
    nll = laplace_nll(y, mean.detach(), scale).sum(-1).mean()
    if output.mean.shape[1] > 1:
        soft = torch.softmax(-ade.detach() / temperature_m, dim=1)
        ce = -(soft * torch.log_softmax(output.logits, dim=1)).sum(dim=1).mean()
    else:
        ce = regression.new_zeros(())
    total = regression + nll + ce + output.regulariser
    return LossParts(
        total,
        float(regression.detach() + nll.detach()),
        float(ce.detach()),
        float(output.regulariser.detach()),
    )
