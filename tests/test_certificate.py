"""The continuous-time certificate where headings turn fast, against an independent oracle.

``check(times=None)`` promises no missed contact and ``first_time ∈ [t* − tol, t*]`` (a graze below
``V · tol · 2^-20`` excepted) for every input above the heading floor. The families of
:mod:`polycheck.testing.certificate` aim at what broke it: (s, c) means passing close to the origin inside a
slab or on its edge, for discs, boxes, thin polygons, compounds, waypoint actors and polynomial egos; fast
and slow egos; with margin, confidence, pairs, detail and 1 or 2 threads. The oracle (dense sampling of
numpy/shapely geometry from the coefficients, bisected) shares no code with the kernels.

``data/certificate_regressions.json`` lists the cases that failed before the fix (found by the families on
the previous kernels); each is replayed here, so they stay fixed.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import example, given, note, settings
from hypothesis import strategies as st

from polycheck.checking import HEADING_FLOOR, check
from polycheck.plans import EgoPlans
from polycheck.predictions import Predictions
from polycheck.shapes import Box, Circle
from polycheck.testing import certificate as C
from polycheck.testing import reference as R
from polycheck.testing.bounds import bounded

REGRESSIONS = json.loads((Path(__file__).parent / "data" / "certificate_regressions.json").read_text())
#: Cases per family in the bulk audit below (the longer run: benchmarks/certificate_audit.py).
AUDIT_CASES = 150


@pytest.fixture(scope="module", autouse=True)
def _compiled() -> None:
    """Compile (or load) every kernel variant the families use before any bound is timed: a cold numba
    cache takes minutes, which is not a hang."""
    for family in C.FAMILIES:
        for seed in range(6):
            case = C.make_case(family, seed)
            C.run_case(dataclasses.replace(case, clearance=True), fcl=seed == 0)
    plans = _ego()
    for shape in (Circle(0.5), Box(1.0, 1.0)):
        check(_flipping(shape, 0.5, y=1.3), plans, detail=True, clearance=True)


# -- the reported cases -------------------------------------------------------------------------------------
def _ego(speed: float = 25.0, horizon: float = 4.0) -> EgoPlans:
    times = np.linspace(0.0, horizon, 41)
    poses = np.stack([speed * times - 40.0, 0.0 * times, 0.0 * times], axis=-1)[None]
    return EgoPlans.from_waypoints(times, poses, [4.5, 2.0])


def _flipping(
    shape: Any, eps: float, y: float, x: float = 25.0 * 1.72 - 40.0, t_flip: float = 1.7
) -> Predictions:
    """One actor at rest at (x, y) whose (s, c) = i eps + (1 + 0.3 i)(tau - t_flip / T): it turns by about
    pi around t_flip."""
    T = 4.0
    mean = np.zeros((1, 1, 4, 2))
    mean[0, 0, 0, 0], mean[0, 0, 1, 0] = x, y
    tau0 = t_flip / T
    z0, z1 = 1j * eps - (1 + 0.3j) * tau0, 1 + 0.3j
    mean[0, 0, 2] = [z0.imag, z1.imag]
    mean[0, 0, 3] = [z0.real, z1.real]
    return Predictions(mean, [[1.0]], [[1.0, 1.0]], T, shapes=[shape])


@pytest.mark.parametrize("eps", [0.0, 0.01, 0.03, 0.3])
def test_disc_whose_heading_flips_inside_a_slab_is_found(eps: float) -> None:
    """The reported miss: a 0.5 m disc 0.2 m deep into the ego's side over about 1.60-1.84 s, inside the
    slab [1.5, 2.0] s, while its (s, c) passes eps from the origin (the circle's bounds used 0 * inf)."""
    plans = _ego()
    pred = _flipping(Circle(0.5), eps, y=1.3)
    res = bounded(lambda: check(pred, plans, detail=True), 60.0)
    ts = R.true_first_contact(pred, plans, 0, 0, rate_hz=20_000)
    assert 1.59 < ts < 1.62
    assert res.collides[0] and ts - 1e-3 - 1e-7 <= res.first_time[0] <= ts + 1e-7
    fcl = bounded(lambda: check(pred, plans, backend="fcl", clearance=False), 60.0)
    assert fcl.collides[0] and ts - 1e-3 - 1e-7 <= fcl.first_time[0] <= ts + 1e-7
    dense = check(pred, plans, times=np.arange(1, 4001) * 1e-3)
    assert dense.collides[0] and abs(dense.first_time[0] - ts) < 1e-3 + 1e-9


def test_disc_on_the_lane_is_not_reported_at_the_slab_end() -> None:
    """The reported late case: the same disc on the ego's lane; its first contact was reported at the slab's
    end (2.000 s) instead of about 1.6 s."""
    plans = _ego()
    pred = _flipping(Circle(0.5), 0.02, y=0.0, x=25.0 * 1.82 - 40.0)
    res = bounded(lambda: check(pred, plans), 60.0)
    ts = R.true_first_contact(pred, plans, 0, 0, rate_hz=20_000)
    assert 1.5 < ts < 2.0
    assert ts - 1e-3 - 1e-7 <= res.first_time[0] <= ts + 1e-7


@pytest.mark.parametrize(
    "shape,eps,y", [(Circle(0.5), 0.005, 3.0), (Box(4.5, 1.9), 0.0055, 3.5), (Box(4.5, 1.9), 0.03, 5.5)]
)
def test_fast_turning_actor_clearance_returns_and_is_within_1cm(shape: Any, eps: float, y: float) -> None:
    """The reported hang: the default clearance against an actor whose (s, c) passes close to the origin
    did not return (the disc: over 30 s here before the fix, a 0 * inf speed left the branch and bound
    without pruning). It returns, and agrees with the oracle to 1 cm."""
    plans = _ego(speed=10.0)
    pred = _flipping(shape, eps, y=y, x=10.0 * 1.7 - 40.0)
    res = bounded(lambda: check(pred, plans, clearance=True), 60.0)
    truth, _ = R.true_min_distance(pred, plans, 0, 0, t_from=0.0, t_to=4.0)
    assert not res.collides[0]
    assert res.clearance[0] == pytest.approx(truth, abs=0.01 + 1e-6)


def test_heading_floor_is_the_documented_one() -> None:
    """The guarantee's domain: |(s, c)| >= HEADING_FLOOR; just above is checked, just below refused."""
    plans = _ego()
    for eps, ok in ((1.05 * HEADING_FLOOR, True), (0.9 * HEADING_FLOOR, False)):
        pred = _flipping(Box(1.0, 1.0), eps, y=1.3)
        if ok:
            res = check(pred, plans, clearance=False)
            ts = R.true_first_contact(pred, plans, 0, 0, rate_hz=20_000)
            assert res.collides[0] and ts - 1e-3 - 1e-7 <= res.first_time[0] <= ts + 1e-7
        else:
            with pytest.raises(
                ValueError, match=r"pred: actor 0 \('0'\) mode 0: \|\(s, c\)\| = .* heading floor"
            ):
                check(pred, plans)


# -- the families -------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "family,seed",
    [(r["family"], r["seed"]) for r in REGRESSIONS],
    ids=[f"{r['family']}#{r['seed']}" for r in REGRESSIONS],
)
def test_certificate_regressions_stay_fixed(family: str, seed: int) -> None:
    case = C.make_case(family, seed)
    out = bounded(lambda: C.run_case(case, fcl=True), 120.0)
    assert out.violations == 0, "\n".join(out.problems)


def _hypothesis_examples(fn: Callable[..., None]) -> Callable[..., None]:
    for r in REGRESSIONS[:12]:
        fn = example(family=r["family"], seed=r["seed"])(fn)
    return fn


@settings(max_examples=60, deadline=None)
@given(family=st.sampled_from(sorted(C.FAMILIES)), seed=st.integers(0, 2**32 - 1))
@_hypothesis_examples
def test_certificate_holds_on_random_cases(family: str, seed: int) -> None:
    case = C.make_case(family, seed)
    note(case.label())
    out = bounded(lambda: C.run_case(case, fcl=seed % 4 == 0), 120.0)
    assert out.violations == 0, "\n".join(out.problems)


def test_certificate_audit_counts(record_property: Any) -> None:
    """AUDIT_CASES cases of every family, two processes: counted, and every violation count is 0."""
    results = C.audit_families(list(C.FAMILIES), range(10_000, 10_000 + AUDIT_CASES), workers=2, fcl_every=10)
    table = {family: dict(out.counts) for family, out in results.items()}
    record_property("certificate_counts", table)
    problems = [line for out in results.values() for line in out.problems]
    assert not problems, "\n".join(problems[:20])
    for family, counts in table.items():
        assert counts["cases"] == AUDIT_CASES and counts["contacts"] > 0, (family, counts)
        assert not any(counts.get(k, 0) for k in C.VIOLATIONS), (family, counts)


@pytest.mark.parametrize(
    "seed,flavour,offset,plan",
    [(320, {}, -0.4, 0), (24, {"shapes": "mixed", "actor_kind": "mixed"}, 0.0, 2)],
    ids=["boxes, minimum at the start, negative offset", "mixed shapes"],
)
def test_ordinary_clearance_within_1cm(seed: int, flavour: dict[str, str], offset: float, plan: int) -> None:
    """Two of 630 ordinary plans whose clearance was 1.2 and 2.4 cm off: the bound along a fixed separating
    axis took the closing speed of one direction only, while the interval extends both ways from its mid."""
    pred, plans = R.random_scene(seed, n_plans=3, n_actors=3, n_modes=1, horizon=3.0, **flavour)  # type: ignore[arg-type]
    res = check(pred, plans, plan_time_offset=offset, clearance_cap=10.0)
    assert not res.collides[plan]
    truth = math.inf
    for a in range(pred.n_actors):
        interval = R.pair_interval(pred, plans, plan, a, 0, offset)
        if pred.participating()[a, 0] and interval is not None:
            d, _ = R.true_min_distance(
                pred, plans, plan, a, t_from=interval[0], t_to=interval[1], plan_time_offset=offset
            )
            truth = min(truth, d)
    assert res.clearance[plan] == pytest.approx(truth, abs=0.01 + 1e-6)
