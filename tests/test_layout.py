"""The kernels' scene tuple has one layout (polycheck.kernels._layout), and nothing indexes it by number."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from polycheck import EgoPlans, Predictions
from polycheck.kernels import _layout as L
from polycheck.scene import build_scene

KERNELS = Path(__file__).resolve().parents[1] / "polycheck" / "kernels"


def test_names_cover_the_tuple_once() -> None:
    values = [getattr(L, name) for name in L.NAMES]
    assert values == list(range(L.SIZE))


def test_no_kernel_indexes_the_scene_by_number() -> None:
    literal = re.compile(r"\bscene\[\d+\]")
    hits = [
        f"{path.name}:{i + 1}"
        for path in sorted(KERNELS.glob("*.py"))
        for i, line in enumerate(path.read_text().splitlines())
        if literal.search(line)
    ]
    assert not hits, hits


def test_build_scene_fills_every_slot_by_name() -> None:
    mean = np.zeros((3, 2, 4, 2))
    mean[..., 3, 0] = 1.0
    pred = Predictions(mean, np.full((3, 2), 0.5), np.tile([4.0, 2.0], (3, 1)), 4.0)
    plans = EgoPlans.from_waypoints([0.0, 4.0], np.zeros((5, 2, 3)), [4.8, 1.9], 1.2)
    arrays = build_scene(pred, plans, 0.0, 0.0, [], 0.7).arrays
    assert len(arrays) == L.SIZE
    assert arrays[L.ECORE].shape == (5, 4, 2) and arrays[L.ERHO].shape == (5,)
    assert arrays[L.SACT].tolist() == [0, 0, 1, 1, 2, 2]
    assert arrays[L.KAPPA] == 0.7 and isinstance(arrays[L.KAPPA], float)
    assert arrays[L.ABOX][:3].tolist() == [[2.0, 1.0]] * 3
    assert all(isinstance(a, np.ndarray) for i, a in enumerate(arrays) if i != L.KAPPA)
