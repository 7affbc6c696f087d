"""The planner's toolkit: snapshots of a track table, the plan sampler's profiles and limits, the choice."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from polycheck import check
from polycheck.io.commonroad import load_commonroad
from polycheck.kernels.profiles import frenet_candidates
from polycheck.lanes import LaneMap
from polycheck.planning import (
    Cost,
    EgoState,
    Limits,
    Sampling,
    _evaluate,
    _kinematics,
    _quartics,
    _quintics,
    choose,
    sample_plans,
)
from polycheck.snapshot import take_snapshot

SCENE = (
    Path(__file__).resolve().parents[1]
    / "data"
    / "sample"
    / "commonroad"
    / "ngsim"
    / "US101"
    / "USA_US101-11_1_T-1.xml.gz"
)


_LANES = LaneMap.from_commonroad(SCENE)


@pytest.fixture(scope="module")
def table():  # type: ignore[no-untyped-def]
    return load_commonroad(SCENE)


@pytest.fixture(scope="module")
def lanes() -> LaneMap:
    return LaneMap.from_commonroad(SCENE)


def test_profiles_meet_their_boundary_conditions() -> None:
    c = _quintics(
        1.0,
        2.0,
        0.5,
        np.array([7.0, -3.0]),
        np.array([1.0, 0.0]),
        np.array([-0.2, 0.0]),
        np.array([3.0, 5.0]),
    )
    x, v, a, _ = _evaluate(c, np.array([3.0, 5.0]), np.array([0.0, 3.0, 5.0, 6.0]))
    np.testing.assert_allclose(x[:, 0], 1.0)
    np.testing.assert_allclose([x[0, 1], v[0, 1], a[0, 1]], [7.0, 1.0, -0.2], atol=1e-12)
    np.testing.assert_allclose([x[1, 2], v[1, 2], a[1, 2]], [-3.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(x[0, 3], 10.0)  # 1 m/s for the 3 s after T
    c = _quartics(5.0, 1.0, np.array([2.0]), np.array([4.0]))
    _, v, a, _ = _evaluate(c, np.array([4.0]), np.array([0.0, 4.0]))
    np.testing.assert_allclose([v[0, 0], a[0, 0], v[0, 1], a[0, 1]], [5.0, 1.0, 2.0, 0.0], atol=1e-12)


def test_snapshot_cuts_histories_and_futures(table) -> None:  # type: ignore[no-untyped-def]
    snap = take_snapshot(table, table.scene_ids[0], 1.0, ego="128", history_s=1.0, horizon_s=4.0)
    assert snap.ego is not None and snap.ego.id == "128"
    assert all(a.id != "128" for a in snap.actors)
    for actor in snap.actors:
        assert actor.times[-1] == 0.0 and actor.times[0] >= -1.0 - 1e-9
        np.testing.assert_allclose(np.diff(actor.times), 0.1, atol=1e-9)
        assert actor.future_times[0] == 0.0 and actor.future_times[-1] <= 4.0 + 1e-9
        np.testing.assert_allclose(actor.future[0, :2], actor.poses[-1, :2])
    track = next(tr for tr in table.tracks() if tr.track_id == snap.actors[0].id)
    k = int(np.searchsorted(track.t, 2.0))
    a0 = snap.actors[0]
    j = round(1.0 / 0.1)
    np.testing.assert_allclose(a0.future[j, :2], track.xy[k], atol=1e-9)  # t0 + 1 s on the recording
    futures = snap.futures()
    assert futures.n_actors == len(snap.actors) and futures.horizon == 4.0
    state = snap.ego_state()
    assert 15.0 < state.speed < 20.0 and state.length > 3.0


@pytest.mark.parametrize(
    "kwargs,pattern",
    [
        ({"scene_id": "nowhere/x", "t0": 2.0}, "scene 'nowhere/x' is not in the table"),
        ({"t0": 99.0}, r"t0 = 99.0 s is outside scene .*'s recording \[0, 7.2\] s"),
        ({"t0": 2.0, "ego": "no-such-car"}, "ego 'no-such-car' is not a track of scene"),
        ({"t0": 2.0, "ego": "128", "horizon_s": -1.0}, "horizon_s = -1.0: expected a positive number"),
    ],
)
def test_snapshot_bad_inputs(table, kwargs, pattern) -> None:  # type: ignore[no-untyped-def]
    args = {"scene_id": table.scene_ids[0], **kwargs}
    with pytest.raises(ValueError, match=pattern):
        take_snapshot(table, args.pop("scene_id"), args.pop("t0"), **args)


@settings(max_examples=25, deadline=None)
@given(
    speed=st.floats(0.0, 30.0),
    accel=st.floats(-3.0, 2.5),
    yaw=st.floats(-math.pi, math.pi),
    lanes=st.booleans(),
)
def test_sampled_plans_respect_the_limits(speed: float, accel: float, yaw: float, lanes: bool) -> None:
    """Whatever the ego's state: every kept plan stays within the kinematic limits (checked here on the
    plans' own waypoints, by finite differences), starts at the ego's pose, and the counts add up."""
    limits = Limits()
    lane_map = _LANES if lanes else None
    x, y = (18.88, -21.87) if lanes else (0.0, 0.0)
    heading = -0.706 if lanes else yaw
    state = EgoState(x, y, heading, speed, accel)
    try:
        plans = sample_plans(state, lane_map, limits=limits)
    except ValueError as exc:
        assert "breaks a limit" in str(exc)
        return
    n = len(plans)
    assert n + sum(plans.dropped.values()) == plans.candidates
    np.testing.assert_allclose(plans.poses[:, 0, :2], [[x, y]] * n, atol=1e-6)
    # the reported kinematics describe the waypoints (finite differences of the poses agree)...
    dt = float(plans.times[1] - plans.times[0])
    vel = np.gradient(plans.poses[..., :2], dt, axis=1)
    fd_speed = np.hypot(vel[..., 0], vel[..., 1])
    assert np.abs(fd_speed - plans.speed)[:, 1:-1].max() < 0.3
    moving = fd_speed > 2.0
    heading_error = np.angle(np.exp(1j * (np.arctan2(vel[..., 1], vel[..., 0]) - plans.poses[..., 2])))
    assert np.abs(heading_error[moving]).max() < 0.05
    # ... and stay within the limits
    fast = plans.speed > limits.curvature_min_speed
    assert np.all(np.abs(plans.curvature[fast]) <= limits.max_curvature + 1e-9)  # type: ignore[operator]
    assert np.all(np.abs(plans.lateral_accel[fast]) <= limits.max_lateral_accel + 1e-9)  # type: ignore[operator]
    assert np.all(plans.accel <= limits.max_accel + 1e-9) and np.all(plans.accel >= -limits.max_decel - 1e-9)  # type: ignore[operator]
    assert np.all(np.abs(plans.jerk) <= limits.max_jerk + 1e-9)  # type: ignore[operator]
    assert np.all(plans.speed >= -1e-6)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), tight=st.booleans())
def test_frenet_kernel_matches_the_numpy_reference(seed: int, tight: bool) -> None:
    """The compiled candidate pass equals the broadcast numpy kinematics (``_kinematics``), and its drop
    reason is the first limit, in the documented order, that any instant breaks."""
    rng = np.random.default_rng(seed)
    n_lat, n_lon, k_len = 3, 4, 9
    xr, yr = rng.normal(0, 50, (2, n_lon, k_len))
    hr = rng.uniform(-math.pi, math.pi, (n_lon, k_len))
    kr = rng.normal(0, 0.05, (n_lon, k_len))
    v = rng.uniform(-0.2, 30.0, (n_lon, k_len))
    v[0, :3] = 0.0  # standing still: curvature 0 by convention
    a, jerk = rng.normal(0, 3, (2, n_lon, k_len))
    d, dv, da = rng.normal(0, [[[2.0]], [[1.0]], [[1.0]]], (3, n_lat, k_len))
    limits = np.array([2.0, 4.0, 5.0, 0.2, 3.0, 1.0]) if tight else np.array([np.inf] * 5 + [1.0])
    out = np.empty((n_lat * n_lon, 6, k_len))
    reason = np.empty(n_lat * n_lon)
    frenet_candidates(xr, yr, hr, kr, v, a, jerk, d, dv, da, limits, 1.5, -2.5, out, reason)

    yaw, curv, speed, lat = (
        q.reshape(n_lat * n_lon, k_len)
        for q in _kinematics(hr[None], kr[None], v[None], a[None], d[:, None], dv[:, None], da[:, None])
    )
    x = (xr[None] - d[:, None] * np.sin(hr)[None]).reshape(-1, k_len) + 1.5
    y = (yr[None] + d[:, None] * np.cos(hr)[None]).reshape(-1, k_len) - 2.5
    for got, want in zip(out.transpose(1, 0, 2), (x, y, yaw, speed, curv, lat), strict=True):
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-9)

    lon = lambda q: np.repeat(q[None], n_lat, axis=0).reshape(-1, k_len)  # noqa: E731
    moving = speed > limits[5]
    broken = [
        (lon(v) < -0.05).any(axis=1),
        (lon(a) > limits[0] + 1e-9).any(axis=1),
        (lon(a) < -limits[1] - 1e-9).any(axis=1),
        (np.abs(lon(jerk)) > limits[2] + 1e-9).any(axis=1),
    ]
    broken += [
        (moving & (np.abs(curv) > limits[3])).any(axis=1),
        (moving & (np.abs(lat) > limits[4])).any(axis=1),
    ]
    want_reason = np.zeros(n_lat * n_lon)
    for row in range(n_lat * n_lon):
        codes = [c + 1 for c in range(6) if broken[c][row]]
        want_reason[row] = codes[0] if codes else 0
    np.testing.assert_array_equal(reason, want_reason)


def test_limits_drop_and_count(lanes: LaneMap) -> None:
    state = EgoState(18.88, -21.87, -0.706, 17.4, 0.0)
    loose = sample_plans(state, lanes, limits=Limits(None, None, None, None, None))
    tight = sample_plans(state, lanes, limits=Limits(max_lateral_accel=2.0))
    assert len(loose) == loose.candidates and not loose.dropped
    assert tight.dropped["|lateral acceleration| > 2 m/s²"] > 0 and len(tight) < len(loose)
    capped = sample_plans(state, lanes, max_plans=100)
    assert len(capped) == 100 and capped.dropped["over max_plans"] > 0
    assert set(capped.lane) <= {"current", "left", "right"}
    assert capped.lane_centres["left"] > 3.0 and capped.lane_centres["right"] < -3.0  # US101: 3.5 m lanes
    with pytest.raises(ValueError, match="sampling: expected 0 < dt <= horizon"):
        sample_plans(state, lanes, sampling=Sampling(dt=0.0))


def test_choose_the_cheapest_passing_plan(table, lanes: LaneMap) -> None:  # type: ignore[no-untyped-def]
    snap = take_snapshot(table, table.scene_ids[0], 1.0, ego="128", horizon_s=4.0)
    plans = sample_plans(snap.ego_state(), lanes, sampling=Sampling(horizon=4.0), max_plans=200)
    res = check(snap.futures(), plans.plans, clearance=True)
    pick = choose(res, plans)
    assert pick.passes and not res.collides[pick.index]
    free = np.flatnonzero(~res.collides)
    assert pick.cost == pytest.approx(float(pick.costs[free].min()))
    # nothing passes: the latest first contact
    everything = np.ones(len(plans), dtype=bool)
    res.collides = everything
    res.first_time = np.linspace(0.5, 3.5, len(plans))
    pick = choose(res, plans, Cost())
    assert not pick.passes and pick.index == len(plans) - 1
    with pytest.raises(ValueError, match="max_probability: the result has no probabilities"):
        choose(res, plans, max_probability=0.1)
