"""What the message converters of :mod:`polycheck.io` share: the error that names a message field, reading a
message given as a mapping, JSON or YAML, and plans from waypoint rows of different lengths."""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from polycheck._typing import NDArrayFloat
from polycheck.plans import EgoPlans


class MessageError(ValueError):
    """A message field that cannot be converted; ``where`` is its path, e.g. ``objects[2].shape.type``."""

    def __init__(self, where: str, message: str) -> None:
        super().__init__(f"{where}: {message}")
        self.where = where


def load_message(message: Mapping[str, Any] | str | bytes, name: str = "message") -> Mapping[str, Any]:
    """A message as a mapping: given as one, or as JSON or YAML text (YAML needs PyYAML)."""
    if isinstance(message, Mapping):
        return message
    if not isinstance(message, (str, bytes)):
        raise TypeError(f"{name}: expected a mapping or JSON / YAML text, got {type(message).__name__}")
    text = message.decode() if isinstance(message, bytes) else message
    try:
        value = json.loads(text)
    except ValueError:
        try:
            import yaml  # type: ignore[import-untyped]
        except ImportError as exc:  # pragma: no cover - PyYAML is installed with the server extra
            raise MessageError(name, "not JSON, and reading YAML needs PyYAML (pip install pyyaml)") from exc
        try:
            value = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise MessageError(name, f"neither JSON nor YAML ({exc})") from exc
    if not isinstance(value, Mapping):
        raise MessageError(name, f"expected a mapping at the top, got {type(value).__name__}")
    return value


def waypoint_plans(
    rows: Sequence[tuple[NDArrayFloat, NDArrayFloat]], extent: Sequence[float], ref_offset: float
) -> EgoPlans:
    """Plans of ``(times (K_p,), poses (K_p, 3))`` rows of any lengths: the shorter ones end with NaN
    waypoints (``EgoPlans.from_waypoints``'s padding); its errors become a :class:`MessageError`."""
    n_points = max(len(t) for t, _ in rows)
    times = np.full((len(rows), n_points), np.nan)
    poses = np.full((len(rows), n_points, 3), np.nan)
    for p, (t, xyz) in enumerate(rows):
        times[p, : len(t)], poses[p, : len(t)] = t, xyz
    try:
        return EgoPlans.from_waypoints(times, poses, extent, ref_offset)
    except ValueError as exc:  # e.g. times not increasing: named by their index
        raise MessageError("trajectories", str(exc)) from exc


__all__ = ["MessageError", "load_message", "waypoint_plans"]
