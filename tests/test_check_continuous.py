"""Certified continuous mode ``check(times=None)`` against the sampled-and-bisected truth.

For every true first contact t* (first sampled sign change of the exact separation, bisected to 1e-7 s)
``first_time ∈ [t* - tol, t*]``; every reported contact is a real overlap or a near miss whose true minimum
distance near ``first_time`` (10 kHz sampling plus refinement) is below the contract's bound: 10 cm at
60 m/s relative speed with the default tol, scaled by the pair's relative speed and tol. Contacts that
only touch (the separation never below -1e-9 m) are counted, not asserted.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import event, given, note, settings
from hypothesis import strategies as st

from polycheck.checking import CheckResult, check
from polycheck.plans import EgoPlans
from polycheck.predictions import Predictions
from polycheck.shapes import Box, Circle
from polycheck.testing import reference as R

DATA = Path(__file__).resolve().parents[1] / "data" / "scenes"

#: S1: the continuous check reports the 1 kHz reference's 311 pairs plus these near-miss extras
#: (plan, actor) -> true minimum distance (m). None today.
S1_EXTRAS: dict[tuple[int, int], float] = {}

FLAVOURS: dict[str, dict[str, object]] = {
    "boxes": {},
    "waypoint actors": {"actor_kind": "waypoints"},
    "mixed actors": {"actor_kind": "mixed"},
    "polynomial plans": {"plan_kind": "poly"},
    "mixed plans": {"plan_kind": "mixed"},
    "circles": {"shapes": "circle"},
    "polygons": {"shapes": "polygon"},
    "compound": {"shapes": "compound"},
    "mixed shapes": {"shapes": "mixed"},
    "tiny": {"sizes": "tiny"},
    "huge": {"sizes": "huge"},
    "mixed sizes": {"sizes": "mixed", "shapes": "mixed"},
    "fast spin": {"heading": "fast_spin"},
    "fast spin waypoints": {"heading": "fast_spin", "actor_kind": "waypoints"},
    "near origin": {"heading": "near_origin"},
    "short plans": {"short_plans": True},
    "single waypoint": {"single_waypoint": True, "plan_kind": "mixed"},
}


def near_miss_bound(speed: float, tol: float) -> float:
    return R.near_miss_bound(speed, tol)


def assert_against_truth(
    pred: Predictions,
    plans: EgoPlans,
    res: CheckResult,
    *,
    margin: float = 0.0,
    offset: float = 0.0,
    tol: float = 1e-3,
    static: Any = None,
) -> dict[str, int]:
    """The continuous guarantee, pair by pair (:func:`polycheck.testing.reference.audit_continuous`)."""
    audit = R.audit_continuous(
        pred, plans, res, margin=margin, plan_time_offset=offset, tol=tol, static=static
    )
    assert not audit.violations, "\n".join(audit.violations)
    return audit.counts


def assert_plan_level(res: CheckResult) -> None:
    """first_time / actor / mode are the earliest (plan, actor, mode) contact, ties to the lowest indices."""
    assert res.pair_mode_first_time is not None
    for p in range(res.collides.shape[0]):
        row = res.pair_mode_first_time[p]
        finite = np.isfinite(row)
        statics = res.static_first_time[p]
        if not finite.any() and not np.isfinite(statics).any():
            assert not res.collides[p] and res.actor[p] == -1 and res.mode[p] == -1
            continue
        assert res.collides[p]
        best = min(
            float(np.nanmin(row)) if finite.any() else math.inf,
            float(np.nanmin(statics)) if np.isfinite(statics).any() else math.inf,
        )
        assert res.first_time[p] == best
        if finite.any() and float(np.nanmin(row)) == best:
            a, m = (int(i) for i in np.argwhere(row == best)[0])
            assert (res.actor[p], res.mode[p], res.static[p]) == (a, m, -1)
        else:
            assert res.actor[p] == -1 and res.static[p] == int(np.flatnonzero(statics == best)[0])
        np.testing.assert_array_equal(
            np.nanmin(np.where(finite, row, np.inf), axis=1),
            np.nan_to_num(res.pair_first_time[p], nan=np.inf),
        )


# -- random and adversarial scenes ---------------------------------------------------------------------------
@settings(max_examples=45, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    flavour=st.sampled_from(sorted(FLAVOURS)),
    margin=st.sampled_from([0.0, 0.0, 0.25]),
    offset=st.sampled_from([0.0, 0.0, -0.4, 0.7]),
    tol=st.sampled_from([1e-3, 1e-3, 1e-2]),
)
def test_continuous_first_contact_window_and_near_misses(
    seed: int, flavour: str, margin: float, offset: float, tol: float
) -> None:
    note(f"seed={seed!r} flavour={flavour!r} margin={margin!r} offset={offset!r} tol={tol!r}")
    pred, plans = R.random_scene(seed, **FLAVOURS[flavour])  # type: ignore[arg-type]
    if plans.n_plans and float(plans.start_time.max()) + offset > pred.horizon:
        offset = 0.0
    res = check(pred, plans, margin=margin, plan_time_offset=offset, tol=tol, detail=True, clearance=False)
    assert isinstance(res.degenerate_heading_intervals, int) and res.degenerate_heading_intervals >= 0
    event(f"degenerate heading intervals > 0: {res.degenerate_heading_intervals > 0}")
    counts = assert_against_truth(pred, plans, res, margin=margin, offset=offset, tol=tol)
    for key, value in counts.items():
        event(f"{key}: {min(value, 3)}{'+' if value >= 3 else ''}")
    assert_plan_level(res)


def test_circle_tangent_past_a_corner_is_no_contact() -> None:
    """A disc sliding past the ego's corner 5 cm away: no contact, clearance 5 cm (kernel bug reproducer)."""
    plans = EgoPlans.from_waypoints([0.0, 1.0], np.zeros((1, 2, 3)), [4.0, 2.0])
    for degrees in (10, 45, 60, 80):
        u = np.array([math.cos(math.radians(degrees)), math.sin(math.radians(degrees))])
        v = np.array([-u[1], u[0]])
        closest = np.array([2.0, 1.0]) + 1.05 * u  # radius 1 disc 5 cm from the corner at t = 0.5 s
        mean = np.zeros((1, 1, 4, 2))
        mean[0, 0, 0:2, 0] = closest - v
        mean[0, 0, 0:2, 1] = 2.0 * v  # 2 m/s tangentially
        mean[0, 0, 3, 0] = 1.0
        pred = Predictions(mean, [[1.0]], [[2.0, 2.0]], 1.0, shapes=[Circle(1.0)])
        res = check(pred, plans)
        assert not res.collides[0], (degrees, res.first_time[0])
        assert res.clearance[0] == pytest.approx(0.05, abs=0.01)


def test_static_pair_at_zero_relative_speed() -> None:
    """Nothing moves, the disc 5 cm from the corner: no contact and no ZeroDivisionError (kernel bug)."""
    plans = EgoPlans.from_waypoints([0.0, 1.0], np.zeros((1, 2, 3)), [4.0, 2.0])
    mean = np.zeros((1, 1, 4, 1))
    mean[0, 0, 0, 0] = 2.0 + 1.05 * math.cos(math.radians(60))
    mean[0, 0, 1, 0] = 1.0 + 1.05 * math.sin(math.radians(60))
    mean[0, 0, 3, 0] = 1.0
    pred = Predictions(mean, [[1.0]], [[2.0, 2.0]], 1.0, shapes=[Circle(1.0)])
    res = check(pred, plans)
    assert not res.collides[0]
    assert res.clearance[0] == pytest.approx(0.05, abs=0.01)


def test_rounded_boxes_with_margin_past_a_corner() -> None:
    """Margin grows boxes into rounded boxes: corner-to-corner passes 1 cm beyond 2 margin are no contact."""
    plans = EgoPlans.from_waypoints([0.0, 1.0], np.zeros((1, 2, 3)), [4.0, 2.0])
    margin = 0.3
    for degrees in (20, 45, 70):
        u = np.array([math.cos(math.radians(degrees)), math.sin(math.radians(degrees))])
        v = np.array([-u[1], u[0]])
        corner = np.array([2.0, 1.0]) + (2 * margin + 0.01) * u  # the actor's back-right corner at t = 0.5
        centre = corner + np.array([0.5, 0.5])  # a 1 x 1 m box, axis aligned
        mean = np.zeros((1, 1, 4, 2))
        mean[0, 0, 0:2, 0] = centre - 0.5 * v
        mean[0, 0, 0:2, 1] = v
        mean[0, 0, 3, 0] = 1.0
        pred = Predictions(mean, [[1.0]], [[1.0, 1.0]], 1.0)
        truth, _ = R.true_min_distance(pred, plans, 0, 0, 0, t_from=0.0, t_to=1.0, margin=margin)
        assert truth > 0.009
        res = check(pred, plans, margin=margin)
        assert not res.collides[0], (degrees, res.first_time[0], truth)


def test_undefined_heading_is_refused_unless_the_shape_is_a_disc() -> None:
    """(s, c) through the origin at t = 1 s: a box's heading is undefined there, so the check refuses it
    (naming the actor and mode); a disc needs no heading and is checked, its contact found."""
    plans = EgoPlans.from_waypoints([0.0, 2.0], [[[-10.0, 0.0, 0.0], [10.0, 0.0, 0.0]]], [4.0, 2.0])
    mean = np.zeros((1, 1, 4, 2))
    mean[0, 0, 0] = [-5.0, 10.0]  # crossing x = 0 at t = 1 s, the ego's centre passing there too
    mean[0, 0, 2] = [-0.5 * 0.3, 0.3]  # s = 0.3 (tau - 1/2)
    mean[0, 0, 3] = [-0.5, 1.0]  # c = tau - 1/2: both vanish at t = 1 s
    box = Predictions(mean, [[1.0]], [[4.5, 2.0]], 2.0)
    with pytest.raises(ValueError, match=r"pred: actor 0 \('0'\) mode 0: \|\(s, c\)\| = .* heading floor"):
        check(box, plans)
    with pytest.raises(ValueError, match="heading floor"):
        check(box, plans, times=[0.5, 1.0])  # discrete mode takes the same inputs
    disc = Predictions(mean, [[1.0]], [[1.0, 1.0]], 2.0, shapes=[Circle(0.5)])
    res = check(disc, plans, detail=True)
    counts = assert_against_truth(disc, plans, res)
    assert res.collides[0] and counts["contacts"] == 1


def test_polynomial_plan_below_the_heading_floor_is_refused() -> None:
    mean = np.zeros((2, 4, 2))
    mean[:, 0, 1] = 10.0
    mean[:, 3, 0] = 1.0
    mean[1, 3] = [-0.5, 1.0]  # plan 1: c = tau - 1/2 and s = 0: heading undefined at tau = 1/2
    plans = EgoPlans.from_polynomials(mean, 2.0, [4.0, 2.0])
    still = np.zeros((1, 1, 4, 1))
    still[0, 0, :, 0] = [50.0, 0.0, 0.0, 1.0]
    pred = Predictions(still, [[1.0]], [[4.0, 2.0]], 2.0)
    with pytest.raises(ValueError, match=r"plans: plan 1: \|\(s, c\)\| = .* at t = 1 s .*heading floor"):
        check(pred, plans)


# -- S1 ---------------------------------------------------------------------------------------------------
def load_s1() -> tuple[Predictions, EgoPlans, dict[str, list[float | None]]]:
    z = np.load(DATA / "s1.npz")
    pred = Predictions(z["mean"], z["prob"], z["extent"], float(z["horizon"]))
    plans = EgoPlans.from_waypoints(z["ego_times"], z["ego_poses"], z["ego_extent"], float(z["ref_offset"]))
    return pred, plans, json.loads((DATA / "s1_reference.json").read_text())


def as_array(values: list[float | None]) -> np.ndarray:
    return np.array([np.nan if v is None else v for v in values])


def test_s1_continuous_reports_the_reference_pairs(record_property: Any) -> None:
    pred, plans, reference = load_s1()
    tol = 1e-3
    res = check(pred, plans, clearance=False, tol=tol)
    ref_1khz = as_array(reference["first_time_1khz"])
    ref_10hz = as_array(reference["first_time_10hz"])
    dense = R.dense_check(pred, plans, np.linspace(0.0, 8.0, 8001), clearance=False)
    np.testing.assert_array_equal(dense.collides, np.isfinite(ref_1khz))
    reference_pairs = np.isfinite(dense.pair_first_time)
    assert int(dense.collides.sum()) == 156 and int(reference_pairs.sum()) == 311
    # every reference plan and pair is reported; the 4 plans that 10 Hz misses among them
    reported = np.isfinite(res.pair_first_time)
    assert not (reference_pairs & ~reported).any()
    missed_by_10hz = np.isfinite(ref_1khz) & np.isnan(ref_10hz)
    assert int(missed_by_10hz.sum()) == 4 and res.collides[missed_by_10hz].all()
    # extras beyond the reference: listed, each a near miss (or a contact shorter than 1 ms)
    extras = {}
    for p, a in np.argwhere(reported & ~reference_pairs):
        ft = float(res.pair_first_time[p, a])
        dmin, _ = R.true_min_distance(pred, plans, int(p), int(a), t_from=ft - tol, t_to=ft + 2 * tol)
        speed = R.relative_speed(pred, plans, int(p), int(a), t_from=ft - tol, t_to=ft + 2 * tol)
        assert dmin <= near_miss_bound(speed, tol), (p, a, ft, dmin)
        extras[(int(p), int(a))] = dmin
    record_property("s1_extras", extras)
    assert set(extras) == set(S1_EXTRAS), extras
    assert int(res.collides.sum()) == 156 + len({p for p, _ in extras if not dense.collides[p]})
    # first contact windows: t* bisected inside the 1 ms before the reference's first contact sample
    for p, a in np.argwhere(reference_pairs):
        t_ref = float(dense.pair_first_time[p, a])
        ts = R.true_first_contact(pred, plans, int(p), int(a), t_from=max(0.0, t_ref - 1e-3), t_to=t_ref)
        ft = float(res.pair_first_time[p, a])
        assert ts - tol - 1e-7 <= ft <= ts + 1e-7, (p, a, ft, ts)
    np.testing.assert_array_equal(res.first_time[dense.collides] <= ref_1khz[dense.collides] + 1e-7, True)


# -- clearance -----------------------------------------------------------------------------------------------
@settings(max_examples=12, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    flavour=st.sampled_from(["boxes", "polygons", "circles", "mixed plans"]),
    margin=st.sampled_from([0.0, 0.2]),
)
def test_continuous_clearance_within_1cm(seed: int, flavour: str, margin: float) -> None:
    note(f"seed={seed!r} flavour={flavour!r} margin={margin!r}")
    pred, plans = R.random_scene(seed, n_plans=2, n_actors=3, n_modes=1, horizon=3.0, **FLAVOURS[flavour])  # type: ignore[arg-type]
    res = check(pred, plans, margin=margin, clearance_cap=10.0)
    for p in range(plans.n_plans):
        if res.collides[p]:
            assert res.clearance[p] == 0.0
            continue
        truth = math.inf
        for a in range(pred.n_actors):
            if not pred.participating()[a, 0] or R.pair_interval(pred, plans, p, a) is None:
                continue
            lo, hi = R.pair_interval(pred, plans, p, a)  # type: ignore[misc]
            dmin, _ = R.true_min_distance(pred, plans, p, a, t_from=lo, t_to=hi, margin=margin)
            truth = min(truth, dmin)
        if truth >= 10.0 - 0.02:
            assert res.clearance[p] == math.inf or res.clearance[p] >= 10.0 - 0.03
            continue
        assert truth > -R.AMBIGUITY_M  # the kernel found no contact: neither does the truth
        assert res.clearance[p] == pytest.approx(max(truth, 0.0), abs=0.01 + 1e-6)


def test_clearance_cap_and_switch() -> None:
    plans = EgoPlans.from_waypoints([0.0, 2.0], np.zeros((1, 2, 3)), [4.0, 2.0])
    mean = np.zeros((1, 1, 4, 1))
    mean[0, 0, 0, 0] = 8.0  # 5 m gap (4 m ego, 2 m actor)
    mean[0, 0, 3, 0] = 1.0
    pred = Predictions(mean, [[1.0]], [[2.0, 2.0]], 2.0)
    assert check(pred, plans).clearance[0] == pytest.approx(5.0, abs=0.01)
    assert check(pred, plans, clearance_cap=4.0).clearance[0] == math.inf
    assert math.isnan(check(pred, plans, clearance=False).clearance[0])
    assert check(pred, plans, margin=1.0).clearance[0] == pytest.approx(3.0, abs=0.01)


# -- semantics -----------------------------------------------------------------------------------------------
def crossing_scene(n_actors: int = 3, n_modes: int = 2) -> tuple[Predictions, EgoPlans]:
    """A stationary ego at the origin; actor a mode m (2 m box, 4 m/s along +x) touches it at 1.05+a+m/2."""
    plans = EgoPlans.from_waypoints([0.0, 10.0], np.zeros((1, 2, 3)), [4.0, 2.0])
    mean = np.zeros((n_actors, n_modes, 4, 2))
    for a in range(n_actors):
        for m in range(n_modes):
            enter = 1.05 + a + 0.5 * m
            mean[a, m, 0] = [-3.0 - 4.0 * enter, 40.0]
            mean[a, m, 3, 0] = 1.0
    pred = Predictions(mean, np.full((n_actors, n_modes), 1.0 / n_modes), np.full((n_actors, 2), 2.0), 10.0)
    return pred, plans


def test_pairs_detail_and_ties() -> None:
    pred, plans = crossing_scene()
    tol = 1e-3
    full = check(pred, plans, detail=True)
    assert full.pair_mode_first_time is not None
    expected = np.array([[1.05, 1.55], [2.05, 2.55], [3.05, 3.55]])
    assert (
        (full.pair_mode_first_time[0] <= expected + 1e-9) & (full.pair_mode_first_time[0] >= expected - tol)
    ).all()
    assert (full.actor[0], full.mode[0]) == (0, 0)
    single = check(pred, plans, pairs=False, detail=True)
    assert single.first_time[0] == full.first_time[0]
    assert np.isfinite(single.pair_first_time[0]).tolist() == [True, False, False]
    assert single.pair_mode_first_time is not None
    assert int(np.isfinite(single.pair_mode_first_time[0]).sum()) == 1
    mean = np.repeat(pred.mean[1:2, :1], 3, axis=0).repeat(2, axis=1)
    twins = check(Predictions(mean, np.full((3, 2), 0.5), np.full((3, 2), 2.0), 10.0), plans, detail=True)
    assert (twins.actor[0], twins.mode[0]) == (0, 0)
    assert twins.pair_first_time[0, 0] == twins.first_time[0]


def test_participation_offset_and_intervals() -> None:
    pred, plans = crossing_scene(1, 1)  # contact from 1.05 s to 2.55 s
    tol = 1e-3
    gated = Predictions(pred.mean, [[0.1]], pred.extent, pred.horizon)
    assert not check(gated, plans, min_probability=0.2).collides[0]
    padding = Predictions(pred.mean, [[0.0]], pred.extent, pred.horizon)
    assert not check(padding, plans).collides[0]
    shifted = EgoPlans.from_waypoints([2.0, 12.0], np.zeros((1, 2, 3)), [4.0, 2.0])
    a = check(pred, plans)
    b = check(pred, shifted, plan_time_offset=-2.0)
    assert abs(a.first_time[0] - b.first_time[0]) <= tol
    short = EgoPlans.from_waypoints([0.0, 10.0], np.zeros((1, 2, 3)), [4.0, 2.0], end_time=[1.0])
    assert not check(pred, short).collides[0]  # ends 50 ms before the contact
    late_start = EgoPlans.from_waypoints([2.6, 10.0], np.zeros((1, 2, 3)), [4.0, 2.0])
    assert not check(pred, late_start).collides[0]  # starts after it
    for instant, hit in ((1.5, True), (0.9, False), (2.7, False)):
        single = EgoPlans.from_waypoints([instant], np.zeros((1, 1, 3)), [4.0, 2.0])
        res = check(pred, single)
        assert bool(res.collides[0]) == hit
        if hit:
            assert res.first_time[0] == instant
    waypoint_actor = Predictions.from_waypoints(
        [1.2, 2.0], [[[[0.0, 0.0, 0.0], [0.0, 0.5, 0.0]]]], [[1.0]], [[2.0, 2.0]]
    )
    res = check(waypoint_actor, plans)
    assert 1.2 - tol <= res.first_time[0] <= 1.2  # valid from 1.2 s, overlapping from its first instant
    with pytest.raises(ValueError, match="after the horizon"):
        check(pred, EgoPlans.from_waypoints([11.0, 12.0], np.zeros((1, 2, 3)), [4.0, 2.0]))


def test_tunnelling_is_impossible() -> None:
    """A 60 m/s actor crossing a stationary ego between 10 Hz samples is found, within tol."""
    plans = EgoPlans.from_waypoints([0.0, 1.0], np.zeros((1, 2, 3)), [4.0, 2.0])
    mean = np.zeros((1, 1, 4, 2))
    # a 0.5 m wide actor crosses x in [-2.25, 2.25] during 75 ms, between 0.1 s samples (0.512 .. 0.587 s)
    mean[0, 0, 0] = [-2.25 - 60.0 * 0.512, 60.0]
    mean[0, 0, 3, 0] = 1.0
    pred = Predictions(mean, [[1.0]], [[0.5, 0.5]], 1.0)
    assert not check(pred, plans, times=np.arange(11) * 0.1).collides[0]
    res = check(pred, plans)
    ts = R.true_first_contact(pred, plans, 0, 0)
    assert abs(ts - 0.512) < 1e-6
    assert ts - 1e-3 <= res.first_time[0] <= ts + 1e-7


# -- probability ---------------------------------------------------------------------------------------------
def monte_carlo(
    pred: Predictions, plans: EgoPlans, t: float, margin: float, n: int, rng: np.random.Generator
) -> float:
    """P(contact) at t of plan 0 and slot (0, 0) (``polycheck.testing.reference.monte_carlo_probability``)."""
    return R.monte_carlo_probability(pred, plans, 0, 0, 0, t, margin=margin, samples=n, rng=rng)


@pytest.mark.parametrize("margin", [0.0, 0.2])
def test_continuous_probability_is_a_lower_bound(margin: float) -> None:
    """Continuous probability: at least the grid's Monte Carlo maximum, at most the fine-grid maximum."""
    plans = EgoPlans.from_waypoints([0.0, 2.0], [[[0.0, 0.0, 0.0], [16.0, 0.0, 0.0]]], [4.0, 2.0])
    mean = np.zeros((1, 1, 4, 2))
    mean[0, 0, 0] = [20.0, -8.0]  # oncoming, 3 m to the side
    mean[0, 0, 1, 0] = 3.0
    mean[0, 0, 2, 0], mean[0, 0, 3, 0] = 0.0, -1.0
    log_scale = np.zeros((1, 1, 2, 2))
    log_scale[0, 0, :, 0] = math.log(0.3)
    log_scale[0, 0, :, 1] = math.log(3.0)  # 0.3 m -> 0.9 m
    pred = Predictions(mean, [[1.0]], [[4.5, 2.0]], 2.0, log_scale=log_scale, scale_frame=[0.4])
    res = check(pred, plans, margin=margin, probability=True, dt=0.1, detail=True)
    assert not res.collides[0]
    rng = np.random.default_rng(1)
    grid = np.arange(0, 21) * 0.1
    lower = max(monte_carlo(pred, plans, t, margin, 200_000, rng) for t in grid)
    upper = max(monte_carlo(pred, plans, t, margin, 50_000, rng) for t in np.linspace(0.0, 2.0, 101))
    assert lower > 0.01
    assert lower - 0.005 <= res.probability[0] <= upper + 0.005
    assert res.pair_mode_probability is not None
    assert res.pair_mode_probability[0, 0, 0] == pytest.approx(res.probability[0], abs=1e-12)
    plain = check(pred, plans, margin=margin)
    np.testing.assert_array_equal(plain.collides, res.collides)


def test_box_actor_shape_kinds() -> None:
    """A Box shape given explicitly behaves like the extent box."""
    pred, plans = crossing_scene(1, 1)
    boxed = Predictions(pred.mean, pred.prob, [[9.0, 9.0]], pred.horizon, shapes=[Box(2.0, 2.0)])
    assert check(boxed, plans).first_time[0] == check(pred, plans).first_time[0]
