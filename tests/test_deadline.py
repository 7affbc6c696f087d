"""``check(..., deadline=)``: work stops when its deadline passes or is cancelled, and never returns a
partial result; without a deadline (or with one that does not pass) the results are unchanged.

"Stops" is shown without a timing threshold: the deadline is a twentieth of the same call's own run time,
so the full work cannot have finished (bounds are hang detectors).
"""

from __future__ import annotations

import threading
import time
from typing import Any

import numpy as np
import pytest

import polycheck
from polycheck.deadline import Deadline
from polycheck.errors import Cancelled, DeadlineExceeded, Stopped
from polycheck.shapes import Polygon
from polycheck.testing import reference as R
from polycheck.testing.bounds import bounded


def heavy(kind: str) -> tuple[polycheck.Predictions, polycheck.EgoPlans, dict[str, Any]]:
    """A check of a second or so: many plans against many actor modes."""
    pred, plans = R.random_scene(7, n_plans=1500, n_actors=40, n_modes=3, horizon=8.0)
    if kind == "continuous":
        return pred, plans, {}
    if kind == "discrete":
        return pred, plans, {"times": np.linspace(0.0, 8.0, 801)}
    if kind == "fcl":  # an actor beyond the native shapes goes through python-fcl
        ring = np.c_[
            np.cos(np.linspace(0, 2 * np.pi, 40, endpoint=False)),
            np.sin(np.linspace(0, 2 * np.pi, 40, endpoint=False)),
        ]
        shapes = [Polygon(2.0 * ring), *pred.shapes[1:]]
        pred = polycheck.Predictions(pred.mean, pred.prob, pred.extent, pred.horizon, shapes=shapes)
        return pred, plans.select(np.arange(60)), {}
    raise ValueError(kind)


def timed(fn: Any) -> float:
    started = time.perf_counter()
    fn()
    return time.perf_counter() - started


@pytest.mark.parametrize(
    "kind, threads", [("continuous", 1), ("continuous", 2), ("discrete", 1), ("discrete", 2), ("fcl", 1)]
)
def test_a_deadline_stops_the_check(kind: str, threads: int) -> None:
    pred, plans, options = heavy(kind)
    reference = bounded(lambda: polycheck.check(pred, plans, threads=threads, **options), 300.0)
    full = timed(lambda: polycheck.check(pred, plans, threads=threads, **options))
    with Deadline(full / 20) as deadline:
        with pytest.raises(DeadlineExceeded, match="stopped after") as caught:
            bounded(
                lambda: polycheck.check(pred, plans, threads=threads, deadline=deadline, **options), 300.0
            )
    assert isinstance(caught.value, TimeoutError) and caught.value.reason == "deadline"
    # a deadline that does not pass changes nothing
    with Deadline(3600.0) as generous:
        again = polycheck.check(pred, plans, threads=threads, deadline=generous, **options)
    np.testing.assert_array_equal(again.collides, reference.collides)
    np.testing.assert_array_equal(again.first_time, reference.first_time)
    np.testing.assert_array_equal(again.clearance, reference.clearance)


def test_probability_stops_too_and_cancel_works_from_another_thread() -> None:
    pred, plans = R.random_scene(8, n_plans=1000, n_actors=30, n_modes=3, horizon=8.0)
    log_scale = np.zeros((pred.n_actors, pred.n_modes, 2, 2))
    log_scale[..., 0], log_scale[..., 1] = np.log(0.5), 0.8
    pred = polycheck.Predictions(pred.mean, pred.prob, pred.extent, pred.horizon, log_scale=log_scale)
    full = timed(lambda: polycheck.check(pred, plans, probability=True, clearance=False, threads=1))
    deadline = Deadline()  # no time limit: only cancel() stops it
    threading.Timer(full / 20, deadline.cancel, args=("the caller changed its mind",)).start()
    with pytest.raises(Cancelled, match="the caller changed its mind"):
        bounded(
            lambda: polycheck.check(
                pred, plans, probability=True, clearance=False, threads=1, deadline=deadline
            ),
            300.0,
        )
    with pytest.raises(Stopped):  # a stopped deadline stops every later call at once
        polycheck.check(pred, plans.select([0]), deadline=deadline)


def test_deadline_arguments_are_checked() -> None:
    for bad in (0, -1.0, float("nan"), "1"):
        with pytest.raises(ValueError, match="seconds"):
            Deadline(bad)  # type: ignore[arg-type]
    pred, plans = R.random_scene(1, n_plans=2, n_actors=2, n_modes=1)
    with pytest.raises(TypeError, match="deadline"):
        polycheck.check(pred, plans, deadline=5.0)  # type: ignore[arg-type]
    with Deadline(10.0) as deadline:
        assert 0.0 < deadline.remaining() <= 10.0 and not deadline.stopped
        deadline.expire()
        assert deadline.stopped and deadline.remaining() == 0.0
        with pytest.raises(DeadlineExceeded):
            deadline.check()


def test_a_deadline_stops_a_long_fit() -> None:
    """One 4,000-waypoint mode at degree 8 (the service's /v1/fit ran past its deadline inside one fit)."""
    times = np.linspace(0.0, 8.0, 4000)
    rng = np.random.default_rng(3)
    poses = np.stack([10.0 * times, np.sin(times), 0.3 * np.sin(2.0 * times) + rng.normal(0, 0.05, 4000)], -1)
    full = timed(lambda: polycheck.fit(times, poses, 8))
    with Deadline(full / 20) as deadline:
        with pytest.raises(DeadlineExceeded, match="the fit"):
            bounded(lambda: polycheck.fit(times, poses, 8, deadline=deadline), 300.0)
    with Deadline(3600.0) as generous:
        same = polycheck.fit(times, poses, 8, deadline=generous)
    np.testing.assert_array_equal(same.mean, polycheck.fit(times, poses, 8).mean)
