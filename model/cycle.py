"""One planning cycle on a recorded scene: predict, sample, check (certified continuous), choose.

:func:`plan_cycle` is what ``polycheck demo`` runs every cycle and what ``benchmarks/bench_cycle.py`` times:
the scene's other actors are predicted from their histories (:func:`polycheck_model.snapshots.
predict_snapshot`), candidate plans are sampled from the ego's state on the lane map
(:func:`polycheck.planning.sample_plans`), every plan is checked against every predicted mode in continuous
time (:func:`polycheck.check`, optionally with the collision-probability lower bound) — in process, or by
``POST /v1/check`` to a running service — and the cheapest passing plan is chosen
(:func:`polycheck.planning.choose`). Each stage is timed.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from polycheck_model.inference import Predictor
from polycheck_model.snapshots import predict_snapshot

from polycheck.checking import CheckResult, check
from polycheck.lanes import LaneMap
from polycheck.planning import Choice, Cost, EgoState, PlanSet, Sampling, choose, sample_plans
from polycheck.predictions import Predictions
from polycheck.snapshot import Snapshot
from polycheck.wire import check_request

if TYPE_CHECKING:  # the client (httpx) is the caller's: in-process cycles never import it
    from polycheck.client import Client


@dataclass
class Cycle:
    """What one cycle produced, and how long each stage took (``timing_ms``: predict, sample, check,
    choose, total)."""

    snapshot: Snapshot
    state: EgoState
    predictions: Predictions
    models: dict[str, str]
    plans: PlanSet
    result: CheckResult
    choice: Choice
    request: dict[str, Any]
    timing_ms: dict[str, float] = field(default_factory=dict)


def plan_cycle(
    snapshot: Snapshot,
    lanes: LaneMap | None,
    predictor: Predictor | None,
    *,
    state: EgoState | None = None,
    n_plans: int = 600,
    sampling: Sampling | None = None,
    probability: bool = True,
    clearance: bool = True,
    cost: Cost | None = None,
    max_probability: float | None = None,
    client: Client | None = None,
    keep_request: bool = False,
    threads: int | None = 1,
) -> Cycle:
    """Run one planning cycle from ``snapshot`` (see the module docstring).

    Args:
        snapshot: the scene at t0 with its ego.
        lanes: the lane map (None: straight lanes in the ego frame).
        predictor: the model for vehicles (None: constant velocity for everyone).
        state: the ego's state (default: from the snapshot's recorded ego).
        n_plans: plans to keep (of the sampled grid).
        sampling: the grid (its horizon defaults to the predictor's).
        probability: also compute the collision-probability lower bound.
        clearance: also compute each plan's clearance (the cost's clearance term needs it).
        cost, max_probability: the choice (:func:`polycheck.planning.choose`).
        client: check by the service this :class:`polycheck.client.Client` talks to instead of in process
            (its :class:`~polycheck.client.ServiceError` propagates).
        keep_request: build the ``/v1/check`` body of the cycle (``Cycle.request``) even in process (it is
            built after the timed stages).
        threads: numba threads of the in-process check (None: every core).
    """
    started = time.perf_counter()
    timing: dict[str, float] = {}
    centre_lines = None if lanes is None else [ll.centre for ll in lanes]
    pred, models = predict_snapshot(snapshot, predictor, lanes=centre_lines)
    t1 = time.perf_counter()
    timing["predict"] = 1e3 * (t1 - started)
    ego = state if state is not None else snapshot.ego_state()
    config = sampling or Sampling(horizon=pred.horizon)
    plans = sample_plans(ego, lanes, sampling=config, max_plans=n_plans)
    t2 = time.perf_counter()
    timing["sample"] = 1e3 * (t2 - t1)
    options: dict[str, Any] = {"probability": probability, "clearance": clearance}
    types = {a.id: a.agent_type for a in snapshot.actors}
    plan_ids = [f"p{i}" for i in range(len(plans))]
    body: dict[str, Any] = {}
    if client is None:
        result = check(pred, plans.plans, threads=threads, **options)
    else:
        result = client.check(pred, plans.plans, actor_types=types, plan_ids=plan_ids, **options)
    t3 = time.perf_counter()
    timing["check"] = 1e3 * (t3 - t2)
    chosen = choose(result, plans, cost, max_probability)
    t4 = time.perf_counter()
    timing["choose"] = 1e3 * (t4 - t3)
    timing["total"] = 1e3 * (t4 - started)
    if keep_request and not body:
        body = check_request(pred, plans.plans, actor_types=types, plan_ids=plan_ids, **options)
    return Cycle(snapshot, ego, pred, models, plans, result, chosen, body, timing)
