"""The parallel kernels (``threads`` > 1) give exactly the serial kernels' answers.

Problems below ``PARALLEL_MIN_PAIRS`` run serially whatever ``threads`` says, so these tests lower it to 0:
every parallel twin (bounds, lazy bounds, contact, clearance, discrete, probability) then runs on the same
scenes as its serial twin, and every output must agree bit for bit (the work is split differently, the
arithmetic per pair is the same).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import shapely

from polycheck.checking import CheckResult, check, numba_run
from polycheck.plans import EgoPlans
from polycheck.predictions import Predictions
from polycheck.testing import reference as R

DATA = Path(__file__).resolve().parents[1] / "data" / "scenes"

FIELDS = (
    "collides",
    "first_time",
    "actor",
    "mode",
    "static",
    "probability",
    "clearance",
    "pair_first_time",
    "static_first_time",
    "pair_mode_first_time",
    "pair_mode_probability",
)


@pytest.fixture(autouse=True)
def always_parallel(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(numba_run, "PARALLEL_MIN_PAIRS", 0)


def assert_same(serial: CheckResult, parallel: CheckResult, what: str) -> None:
    for name in FIELDS:
        a, b = getattr(serial, name), getattr(parallel, name)
        if a is None or b is None:
            assert a is None and b is None, (what, name)
            continue
        np.testing.assert_array_equal(a, b, err_msg=f"{what}: {name}")
    assert serial.degenerate_heading_intervals == parallel.degenerate_heading_intervals, what
    assert serial.integrals == parallel.integrals, what


def both(pred: Predictions, plans: EgoPlans, **options: Any) -> tuple[CheckResult, CheckResult]:
    return check(pred, plans, threads=1, **options), check(pred, plans, threads=2, **options)


def test_s1_parallel_equals_serial() -> None:
    z = np.load(DATA / "s1.npz")
    pred = Predictions(z["mean"], z["prob"], z["extent"], float(z["horizon"]))
    plans = EgoPlans.from_waypoints(z["ego_times"], z["ego_poses"], z["ego_extent"], float(z["ref_offset"]))
    reference = json.loads((DATA / "s1_reference.json").read_text())
    times = np.arange(1, 81) * 0.1
    for options in (
        {"clearance": False},
        {"clearance": False, "pairs": False},
        {"clearance": True},
        {"times": times, "clearance": False},
        {"times": times, "clearance": True, "pairs": False},
    ):
        serial, parallel = both(pred, plans, **options)
        assert_same(serial, parallel, f"S1 {options}")
    continuous, _ = both(pred, plans, clearance=False)
    assert int(continuous.collides.sum()) == sum(v is not None for v in reference["first_time_1khz"]) == 156


@pytest.mark.parametrize(
    ("seed", "flavour"),
    [
        (1, {}),
        (2, {"actor_kind": "mixed", "plan_kind": "mixed"}),
        (3, {"shapes": "mixed", "sizes": "mixed"}),
        (4, {"heading": "fast_spin", "actor_kind": "waypoints"}),
        (5, {"heading": "near_origin", "short_plans": True}),
    ],
)
def test_random_scenes_parallel_equals_serial(seed: int, flavour: dict[str, Any]) -> None:
    pred, plans = R.random_scene(seed, n_plans=40, n_actors=12, n_modes=3, scales=True, **flavour)
    wall = shapely.Polygon([(20, -30), (24, -30), (24, 30), (21, 30), (21, 0), (20, 0)])  # non-convex
    times = np.linspace(0.0, pred.horizon, 41)
    for options in (
        {"detail": True},
        {"pairs": False, "margin": 0.2},
        {"confidence": 0.9, "clearance": True},
        {"probability": True, "detail": True, "clearance": False},
        {"static": [wall], "detail": True},
        {"times": times, "detail": True},
        {"times": times, "probability": True, "confidence": 0.5},
    ):
        serial, parallel = both(pred, plans, **options)
        assert_same(serial, parallel, f"seed {seed} {flavour} {options}")
