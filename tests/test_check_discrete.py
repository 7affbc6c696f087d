"""Discrete mode ``check(times=...)``: the kernel against the numpy SAT / shapely references and python-fcl.

Verdicts must be identical except where the exact separation is within ``AMBIGUITY_M`` (1e-9 m) of zero:
those are counted (hypothesis ``event``), not asserted. Clearance: 1e-9 m of shapely for boxes and
polygons, 1e-4 m of python-fcl for circles. Probability: within 0.005 of a 200k-sample Monte Carlo.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import shapely
from hypothesis import event, given, note, settings
from hypothesis import strategies as st

from polycheck.checking import CheckResult, check
from polycheck.checking.fcl import check_fcl
from polycheck.plans import EgoPlans
from polycheck.predictions import Predictions
from polycheck.shapes import Circle
from polycheck.testing import reference as R

DATA = Path(__file__).resolve().parents[1] / "data" / "scenes"
CAP = 10.0

#: random_scene flavours (see polycheck.testing.reference.random_scene)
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


def nan_equal(a: np.ndarray, b: np.ndarray) -> bool:
    return bool(np.array_equal(np.nan_to_num(a, nan=-1.0), np.nan_to_num(b, nan=-1.0)))


def assert_same_verdicts(res: CheckResult, ref: R.DenseResult, label: str) -> None:
    """Identical first contacts wherever the reference is unambiguous."""
    ok = ~ref.pair_mode_ambiguous
    assert res.pair_mode_first_time is not None
    assert nan_equal(res.pair_mode_first_time[ok], ref.pair_mode_first_time[ok]), label
    ok = ~ref.pair_ambiguous
    assert nan_equal(res.pair_first_time[ok], ref.pair_first_time[ok]), label
    ok = ~ref.plan_ambiguous
    np.testing.assert_array_equal(res.collides[ok], ref.collides[ok], err_msg=label)
    assert nan_equal(res.first_time[ok], ref.first_time[ok]), label
    np.testing.assert_array_equal(res.actor[ok], ref.actor[ok], err_msg=label)
    np.testing.assert_array_equal(res.mode[ok], ref.mode[ok], err_msg=label)
    np.testing.assert_array_equal(res.static[ok], ref.static[ok], err_msg=label)


def capped(clearance: np.ndarray) -> np.ndarray:
    return np.where(clearance < CAP, clearance, np.inf)


def assert_clearance(res: CheckResult, ref: R.DenseResult, atol: float, label: str) -> None:
    ok = ~ref.plan_ambiguous & (np.abs(ref.clearance - CAP) > 1e-6)
    expected = capped(ref.clearance)[ok]
    got = res.clearance[ok]
    finite = np.isfinite(expected)
    np.testing.assert_array_equal(np.isfinite(got), finite, err_msg=label)
    np.testing.assert_allclose(got[finite], expected[finite], rtol=0, atol=atol, err_msg=label)


def sample_times(seed: int, horizon: float, n: int = 20) -> np.ndarray:
    rng = np.random.default_rng(seed + 12345)
    return np.unique(np.concatenate([rng.uniform(0.0, horizon, n), [0.0, horizon]]))


# -- the references themselves ------------------------------------------------------------------------------
@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), scale=st.sampled_from([1e-2, 1.0, 30.0]))
def test_reference_sat_agrees_with_shapely(seed: int, scale: float) -> None:
    note(f"seed={seed!r} scale={scale!r}")
    rng = np.random.default_rng(seed)
    n = 400
    pose_a = np.c_[rng.uniform(-3, 3, (n, 2)) * scale, rng.uniform(-4, 4, n)]
    pose_b = np.c_[rng.uniform(-3, 3, (n, 2)) * scale, rng.uniform(-4, 4, n)]
    a = R.box_corners(pose_a, rng.uniform(0.05, 4, (n, 2)) * scale)
    b = R.box_corners(pose_b, rng.uniform(0.05, 4, (n, 2)) * scale)
    sd = R.signed_distance(a, b)
    dist = shapely.distance(shapely.polygons(a), shapely.polygons(b))
    clear = np.abs(sd) > 1e-9 * scale
    np.testing.assert_array_equal(R.sat_overlap(a, b)[clear], (dist <= 0)[clear])
    np.testing.assert_allclose(np.maximum(sd, 0.0), dist, rtol=0, atol=1e-12 * scale)
    # penetration depth: the smallest translation along the best axis separates them
    inside = sd < -1e-9 * scale
    assert (R.sat_separation(a, b)[inside] == sd[inside]).all()
    p = rng.uniform(-3, 3, (n, 2)) * scale
    spd = R.point_polygon_signed_distance(p, a)
    np.testing.assert_allclose(
        np.maximum(spd, 0.0),
        shapely.distance(shapely.polygons(a), shapely.points(p)),
        rtol=0,
        atol=1e-12 * scale,
    )


def test_reference_corners_counter_clockwise_from_front_left() -> None:
    c = R.box_corners([1.0, 2.0, math.pi / 2], [4.0, 2.0], offset=1.0)
    np.testing.assert_allclose(c, [[0.0, 5.0], [0.0, 1.0], [2.0, 1.0], [2.0, 5.0]], atol=1e-12)
    plans = EgoPlans.from_waypoints([0.0, 1.0], [[[0, 0, 0], [10, 0, 0]]], [4.0, 2.0], ref_offset=1.0)
    np.testing.assert_allclose(
        R.plan_box_corners(plans, 0, [1.5], plan_time_offset=1.0)[0],
        [[8.0, 1.0], [4.0, 1.0], [4.0, -1.0], [8.0, -1.0]],
        atol=1e-12,
    )


# -- random and adversarial scenes ---------------------------------------------------------------------------
@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    flavour=st.sampled_from(sorted(FLAVOURS)),
    margin=st.sampled_from([0.0, 0.0, 0.25]),
    offset=st.sampled_from([0.0, 0.0, -0.4, 0.7]),
)
def test_discrete_matches_sat_shapely_and_fcl(seed: int, flavour: str, margin: float, offset: float) -> None:
    note(f"seed={seed!r} flavour={flavour!r} margin={margin!r} offset={offset!r}")
    pred, plans = R.random_scene(seed, **FLAVOURS[flavour])  # type: ignore[arg-type]
    if plans.n_plans and float(plans.start_time.max()) + offset > pred.horizon:
        offset = 0.0  # a plan starting after the horizon is an error (tested elsewhere)
    times = sample_times(seed, pred.horizon)
    ref = R.dense_check(pred, plans, times, margin=margin, plan_time_offset=offset)
    event(f"ambiguous (plan, actor, mode) pairs: {int(ref.pair_mode_ambiguous.sum())}")
    kwargs = {"times": times, "margin": margin, "plan_time_offset": offset, "detail": True}
    res = check(pred, plans, **kwargs)
    assert_same_verdicts(res, ref, "kernel vs reference")
    ref_fcl = check_fcl(pred, plans, **kwargs)
    assert_same_verdicts(ref_fcl, ref, "python-fcl vs reference")
    if flavour in ("circles", "mixed shapes", "compound", "mixed sizes"):
        assert_clearance(res, ref, 1e-4, "kernel clearance vs fcl-level accuracy")
        ok = ~ref.plan_ambiguous & np.isfinite(res.clearance) & np.isfinite(ref_fcl.clearance)
        np.testing.assert_allclose(res.clearance[ok], ref_fcl.clearance[ok], rtol=0, atol=1e-4)
    else:
        shapely_ref = R.dense_check(
            pred, plans, times, margin=margin, plan_time_offset=offset, geometry="shapely"
        )
        assert_clearance(res, shapely_ref, 1e-9, "kernel clearance vs shapely")


@pytest.mark.parametrize("shape", ["box", "polygon", "circle", "compound"])
@pytest.mark.parametrize("gap", [-1e-3, -1e-6, -1e-12, 0.0, 1e-12, 1e-6, 1e-3])
def test_near_touching_shapes(shape: str, gap: float, record_property: Any) -> None:
    """Separation ``gap`` (m) at one instant: beyond 1e-9 m every checker agrees with the sign."""
    ambiguous = 0
    for seed in range(6):
        pred, plans, times, k = R.touching_scene(
            seed, gap, shape=shape, sizes="mixed" if seed % 2 else "normal"
        )
        instant = times[k : k + 1]
        truth = float(R.separation(pred, plans, 0, instant, 0, 0)[0])
        assert abs(truth - gap) < 1e-9 * max(1.0, abs(gap)) + 1e-13
        if abs(gap) <= R.AMBIGUITY_M:
            ambiguous += 1
            continue
        for name, fn in (("kernel", check), ("fcl", check_fcl)):
            res = fn(pred, plans, times=instant)
            assert bool(res.collides[0]) == (gap <= 0.0), (name, seed)
            if gap > 0:
                assert res.clearance[0] == pytest.approx(gap, abs=1e-9 if name == "kernel" else 1e-4)
    record_property("ambiguous_touching_instants", ambiguous)  # counted, not asserted


def test_margin_grows_both_shapes() -> None:
    """Contact iff the distance is <= 2 margin (each shape grown by margin)."""
    for gap in (0.3, 0.5 - 1e-6, 0.5 + 1e-6, 0.7):
        pred, plans, times, k = R.touching_scene(3, gap)
        res = check(pred, plans, times=times[k : k + 1], margin=0.25)
        assert bool(res.collides[0]) == (gap <= 0.5)
        if gap > 0.5:
            assert res.clearance[0] == pytest.approx(gap - 0.5, abs=1e-9)


# -- S1 ------------------------------------------------------------------------------------------------------
def load_s1() -> tuple[Predictions, EgoPlans, dict[str, list[float | None]]]:
    z = np.load(DATA / "s1.npz")
    pred = Predictions(z["mean"], z["prob"], z["extent"], float(z["horizon"]))
    plans = EgoPlans.from_waypoints(z["ego_times"], z["ego_poses"], z["ego_extent"], float(z["ref_offset"]))
    return pred, plans, json.loads((DATA / "s1_reference.json").read_text())


def as_array(values: list[float | None]) -> np.ndarray:
    return np.array([np.nan if v is None else v for v in values])


def test_s1_discrete_10hz_matches_reference() -> None:
    pred, plans, reference = load_s1()
    times = np.arange(1, 81) * 0.1
    expected = as_array(reference["first_time_10hz"])
    ref = R.dense_check(pred, plans, times, clearance=False)
    assert int(ref.collides.sum()) == 152 and int(np.isfinite(ref.pair_first_time).sum()) == 291
    assert not ref.plan_ambiguous.any()
    for name, fn in (("kernel", check), ("fcl", check_fcl)):
        res = fn(pred, plans, times=times, clearance=False)
        assert int(res.collides.sum()) == 152, name
        assert int(np.isfinite(res.pair_first_time).sum()) == 291, name
        np.testing.assert_allclose(res.first_time, expected, rtol=0, atol=1e-9, err_msg=name)
        assert nan_equal(res.pair_first_time, ref.pair_first_time), name


# -- semantics -----------------------------------------------------------------------------------------------
def crossing_scene(n_actors: int = 3, n_modes: int = 2) -> tuple[Predictions, EgoPlans]:
    """A stationary ego at the origin; actors cross it along +x, actor a mode m entering at 1.05 + a + m/2."""
    plans = EgoPlans.from_waypoints([0.0, 10.0], np.zeros((1, 2, 3)), [4.0, 2.0])
    mean = np.zeros((n_actors, n_modes, 4, 2))
    for a in range(n_actors):
        for m in range(n_modes):
            enter = 1.05 + a + 0.5 * m
            speed = 4.0
            # front of the 2 m actor touches the ego's back (x = -2) at t = enter
            x0 = -2.0 - 1.0 - speed * enter
            mean[a, m, 0] = [x0, speed * 10.0]
            mean[a, m, 3, 0] = 1.0
    pred = Predictions(mean, np.full((n_actors, n_modes), 1.0 / n_modes), np.full((n_actors, 2), 2.0), 10.0)
    return pred, plans


def test_discrete_pairs_detail_and_ties() -> None:
    pred, plans = crossing_scene()
    times = np.arange(0, 101) * 0.1
    full = check(pred, plans, times=times, detail=True)
    assert full.pair_mode_first_time is not None
    np.testing.assert_allclose(full.pair_mode_first_time[0], [[1.1, 1.6], [2.1, 2.6], [3.1, 3.6]], atol=1e-9)
    np.testing.assert_allclose(full.pair_first_time[0], [1.1, 2.1, 3.1], atol=1e-9)
    assert full.actor[0] == 0 and full.mode[0] == 0 and full.first_time[0] == pytest.approx(1.1)
    single = check(pred, plans, times=times, pairs=False, detail=True)
    assert single.first_time[0] == full.first_time[0]
    assert np.isfinite(single.pair_first_time[0]).tolist() == [True, False, False]
    assert single.pair_mode_first_time is not None
    assert int(np.isfinite(single.pair_mode_first_time[0]).sum()) == 1
    # ties: identical actors and identical modes -> lowest actor, then lowest mode
    mean = np.repeat(pred.mean[1:2, :1], 3, axis=0).repeat(2, axis=1)
    twins = Predictions(mean, np.full((3, 2), 0.5), np.full((3, 2), 2.0), 10.0)
    res = check(twins, plans, times=times)
    assert res.actor[0] == 0 and res.mode[0] == 0
    np.testing.assert_allclose(res.pair_first_time[0], [2.1, 2.1, 2.1], atol=1e-9)


def test_discrete_participation_and_offset() -> None:
    pred, plans = crossing_scene()
    times = np.arange(0, 101) * 0.1
    prob = np.array([[0.0, 0.5], [0.1, 0.5], [0.5, 0.5]])
    gated = Predictions(pred.mean, prob, pred.extent, pred.horizon)
    res = check(gated, plans, times=times, min_probability=0.2, detail=True)
    assert res.pair_mode_first_time is not None
    # prob 0 (padding) and prob 0.1 < min_probability never take part; first contact from the rest
    assert np.isnan(res.pair_mode_first_time[0, 0, 0]) and np.isnan(res.pair_mode_first_time[0, 1, 0])
    assert res.actor[0] == 0 and res.mode[0] == 1 and res.first_time[0] == pytest.approx(1.6)
    # plan clock = prediction clock + 2: the same plan given 2 s later on its own clock
    shifted = EgoPlans.from_waypoints([2.0, 12.0], np.zeros((1, 2, 3)), [4.0, 2.0])
    a = check(pred, plans, times=times, detail=True)
    b = check(pred, shifted, times=times, plan_time_offset=-2.0, detail=True)
    assert nan_equal(a.pair_mode_first_time, b.pair_mode_first_time)  # type: ignore[arg-type]


def test_discrete_interval_rules() -> None:
    pred, _ = crossing_scene(1, 1)  # contact from t = 1.05 to t = 2.55 (2 m actor, 4 m ego, 4 m/s)
    short = EgoPlans.from_waypoints([0.0, 10.0], np.zeros((1, 2, 3)), [4.0, 2.0], end_time=[0.5])
    assert not check(pred, short, times=[0.2, 0.5, 1.2, 2.0]).collides[0]  # the plan ended before contact
    single = EgoPlans.from_waypoints([1.5], np.zeros((1, 1, 3)), [4.0, 2.0])
    assert check(pred, single, times=[1.0, 1.5, 2.0]).first_time[0] == 1.5  # checked at its instant only
    assert not check(pred, single, times=[1.0, 2.0]).collides[0]
    late = EgoPlans.from_waypoints([11.0, 12.0], np.zeros((1, 2, 3)), [4.0, 2.0])
    with pytest.raises(ValueError, match="after the horizon"):
        check(pred, late, times=[1.0])
    for bad in ([], [1.0, 1.0], [2.0, 1.0], [np.nan]):
        with pytest.raises(ValueError, match="times"):
            check(pred, single, times=bad)


# -- probability -------------------------------------------------------------------------------------------
def monte_carlo(
    pred: Predictions,
    plans: EgoPlans,
    plan: int,
    actor: int,
    mode: int,
    t: float,
    margin: float,
    rng: np.random.Generator,
    n: int = 200_000,
) -> float:
    return R.monte_carlo_probability(pred, plans, plan, actor, mode, t, margin=margin, samples=n, rng=rng)


@pytest.mark.parametrize("seed", [11, 12, 13])
def test_discrete_probability_matches_monte_carlo(seed: int) -> None:
    pred, plans = R.random_scene(
        seed, n_plans=2, n_actors=2, n_modes=2, scales=True, actor_kind="mixed" if seed == 13 else "poly"
    )
    times = np.sort(np.random.default_rng(seed).uniform(0.5, pred.horizon, 4))
    margin = 0.2 if seed == 12 else 0.0
    res = check(pred, plans, times=times, margin=margin, probability=True, detail=True)
    plain = check(pred, plans, times=times, margin=margin, detail=True)
    np.testing.assert_array_equal(res.collides, plain.collides)  # probability never changes collides
    assert nan_equal(res.first_time, plain.first_time)
    assert res.pair_mode_probability is not None
    rng = np.random.default_rng(seed)
    part = pred.participating()
    for p in range(plans.n_plans):
        lo, hi = R.plan_interval(pred, plans, p)
        actor_p = np.zeros(pred.n_actors)
        for a in range(pred.n_actors):
            for m in range(pred.n_modes):
                if not part[a, m]:
                    continue
                interval = R.pair_interval(pred, plans, p, a, m)
                checked = [t for t in times if interval is not None and interval[0] <= t <= interval[1]]
                mc = max((monte_carlo(pred, plans, p, a, m, t, margin, rng) for t in checked), default=0.0)
                assert res.pair_mode_probability[p, a, m] == pytest.approx(mc, abs=0.005), (p, a, m)
                actor_p[a] += pred.prob[a, m] * res.pair_mode_probability[p, a, m]
        assert res.probability[p] == pytest.approx(1.0 - np.prod(1.0 - actor_p), abs=1e-9)
        del lo, hi


def test_probability_tail_counts_as_zero() -> None:
    """A far actor (tail mass far below 1e-6) has probability exactly 0; a near one is not zeroed."""
    plans = EgoPlans.from_waypoints([0.0, 4.0], np.zeros((1, 2, 3)), [4.0, 2.0])
    mean = np.zeros((2, 1, 4, 1))
    mean[:, 0, 3, 0] = 1.0
    mean[0, 0, 0, 0] = 60.0  # 57 m from the ego with b = 0.5 m: exp(-114) tail
    mean[1, 0, 0, 0] = 4.0  # 1 m gap with b = 0.5 m: P ~ 0.1
    log_scale = np.full((2, 1, 2, 1), math.log(0.5))
    pred = Predictions(mean, np.ones((2, 1)), np.full((2, 2), 2.0), 4.0, log_scale=log_scale)
    res = check(pred, plans, times=[1.0, 2.0], probability=True, detail=True)
    assert res.pair_mode_probability is not None
    assert res.pair_mode_probability[0, 0, 0] == 0.0
    mc = monte_carlo(pred, plans, 0, 1, 0, 1.0, 0.0, np.random.default_rng(0))
    assert mc > 0.01
    assert res.pair_mode_probability[0, 1, 0] == pytest.approx(mc, abs=0.005)


def test_probability_is_deterministic() -> None:
    """The same call gives the same probability (kernel bug: alternately 0 with integrals = 0)."""
    plans = EgoPlans.from_waypoints([0.0, 4.0], np.zeros((1, 2, 3)), [4.0, 2.0])
    mean = np.zeros((1, 1, 4, 1))
    mean[0, 0, 0, 0] = 3.5  # a 2 x 2 m box 0.5 m ahead of the 4 x 2 m ego, b = 0.5 m
    mean[0, 0, 3, 0] = 1.0
    pred = Predictions(mean, [[1.0]], [[2.0, 2.0]], 4.0, log_scale=np.full((1, 1, 2, 1), math.log(0.5)))
    mc = monte_carlo(pred, plans, 0, 0, 0, 1.0, 0.0, np.random.default_rng(5))
    assert mc == pytest.approx(0.182, abs=0.005)
    for threads in (None, 1, None, 1, None, None):
        res = check(pred, plans, times=[1.0], probability=True, threads=threads)
        assert res.probability[0] == pytest.approx(mc, abs=0.005)
        assert res.integrals >= 1


def test_probability_needs_scales() -> None:
    pred, plans = crossing_scene(1, 1)
    with pytest.raises(ValueError, match="scales"):
        check(pred, plans, times=[1.0], probability=True)
    with pytest.raises(ValueError, match="scales"):
        check(pred, plans, times=[1.0], confidence=0.9)


def test_circle_clearance_matches_fcl() -> None:
    """Circles: the kernel's clearance within 1e-4 m of python-fcl at the instants."""
    for seed in range(8):
        pred, plans = R.random_scene(seed, shapes="circle", n_plans=3, n_actors=3)
        times = sample_times(seed, pred.horizon, 10)
        a = check(pred, plans, times=times)
        b = check_fcl(pred, plans, times=times)
        both = np.isfinite(a.clearance) & np.isfinite(b.clearance)
        np.testing.assert_array_equal(np.isfinite(a.clearance), np.isfinite(b.clearance))
        np.testing.assert_allclose(a.clearance[both], b.clearance[both], rtol=0, atol=1e-4)
        assert isinstance(pred.shapes[0], Circle)
