"""Checkpoints: weights + the network's config + a format version, loaded with ``weights_only=True``.

A checkpoint is a ``torch.save`` of a plain dict (only tensors, strings, numbers, lists, dicts)::

    {"format": "polycheck-model", "version": 1, "config": ModelConfig.to_dict(),
     "state_dict": {...}, "meta": {...}}

``meta`` is free JSON-like information (training settings, window settings, validation metrics, ...).
Loading never unpickles arbitrary objects (``torch.load(..., weights_only=True)``); every failure is a
:class:`CheckpointError` naming the file and what is wrong.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Final

import torch
from polycheck_model.network import ModelConfig, PredictorNetwork

FORMAT: Final = "polycheck-model"
VERSION: Final = 1


class CheckpointError(ValueError):
    """A checkpoint cannot be used: names the file and the reason."""


def save_checkpoint(path: str | Path, network: PredictorNetwork, meta: dict[str, Any] | None = None) -> Path:
    """Write ``network`` (its config and weights) and ``meta`` to ``path`` (parents created).

    Returns:
        The path written.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    document = {
        "format": FORMAT,
        "version": VERSION,
        "config": network.config.to_dict(),
        "state_dict": {k: v.detach().cpu().clone() for k, v in network.state_dict().items()},
        "meta": dict(meta or {}),
    }
    torch.save(document, target)
    return target


def read_checkpoint(path: str | Path) -> dict[str, Any]:
    """Read the raw checkpoint dict, validated for format and version.

    Raises:
        FileNotFoundError: no such file.
        CheckpointError: not a torch file / corrupt, not a polycheck model checkpoint, or another version.
    """
    source = Path(path)
    if not source.is_file():
        raise FileNotFoundError(f"{source}: no such checkpoint file")
    try:
        document = torch.load(source, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types for corrupt files (pickle, zip, runtime errors)
        raise CheckpointError(
            f"{source}: not a readable checkpoint (corrupt or not a torch file): {exc}"
        ) from exc
    if not isinstance(document, dict) or document.get("format") != FORMAT:
        raise CheckpointError(f"{source}: not a polycheck model checkpoint (expected format {FORMAT!r})")
    version = document.get("version")
    if version != VERSION:
        raise CheckpointError(
            f"{source}: checkpoint format version {version!r}, but this polycheck_model reads version "
            f"{VERSION}; "
            "retrain it with `polycheck train` (or use the polycheck version that wrote it)"
        )
    for key in ("config", "state_dict"):
        if not isinstance(document.get(key), dict):
            raise CheckpointError(f"{source}: checkpoint has no {key!r} dict")
    return document


def load_checkpoint(path: str | Path) -> tuple[PredictorNetwork, dict[str, Any]]:
    """Load the network (eval mode) and the ``meta`` dict of a checkpoint.

    Raises:
        FileNotFoundError, CheckpointError: see :func:`read_checkpoint`; also a config that does not
            validate or weights that do not fit it.
    """
    document = read_checkpoint(path)
    try:
        config = ModelConfig.from_dict(dict(document["config"]))
    except (TypeError, ValueError) as exc:
        raise CheckpointError(f"{path}: bad model config in checkpoint: {exc}") from exc
    network = PredictorNetwork(config)
    try:
        network.load_state_dict(document["state_dict"], strict=True)
    except (RuntimeError, KeyError) as exc:
        raise CheckpointError(f"{path}: weights do not match the config: {exc}") from exc
    network.eval()
    meta = document.get("meta")
    return network, dict(meta) if isinstance(meta, dict) else {}
