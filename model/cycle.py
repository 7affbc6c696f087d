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

import json
import time
import urllib.error
import urllib.request
from dataclasses import dataclass, field
from typing import Any

from polycheck_model.inference import Predictor
from polycheck_model.snapshots import predict_snapshot

from polycheck.checking import CheckResult, check
from polycheck.lanes import LaneMap
from polycheck.planning import Choice, Cost, EgoState, PlanSet, Sampling, choose, sample_plans
from polycheck.predictions import Predictions
from polycheck.snapshot import Snapshot
from polycheck.wire import check_request, result_from_response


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


class ServiceError(RuntimeError):
    """The service answered with an error (status and body) or could not be reached."""


def post_check(
    url: str, body: dict[str, Any], token: str | None = None, timeout: float = 30.0
) -> dict[str, Any]:
    """``POST url/v1/check`` with a JSON body; the decoded JSON answer (raises :class:`ServiceError`)."""
    data = json.dumps(body).encode()
    headers = {"Content-Type": "application/json", "Accept": "application/json"}
    if token:
        headers["Authorization"] = f"Bearer {token}"
    request = urllib.request.Request(url.rstrip("/") + "/v1/check", data=data, headers=headers, method="POST")
    try:
        with urllib.request.urlopen(request, timeout=timeout) as response:
            answer: dict[str, Any] = json.loads(response.read())
            return answer
    except urllib.error.HTTPError as exc:
        raise ServiceError(f"{url}: HTTP {exc.code}: {exc.read().decode(errors='replace')[:500]}") from None
    except (urllib.error.URLError, OSError) as exc:
        raise ServiceError(f"{url}: cannot reach the service ({exc})") from None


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
    url: str | None = None,
    token: str | None = None,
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
        url, token: check by ``POST /v1/check`` to this service instead of in process.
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
    if url is None:
        result = check(pred, plans.plans, threads=threads, **options)
    else:
        body = check_request(pred, plans.plans, actor_types=types, plan_ids=plan_ids, **options)
        answer = post_check(url, body, token)
        result = result_from_response(answer, pred.ids, pred.n_modes, clearance=clearance)
    t3 = time.perf_counter()
    timing["check"] = 1e3 * (t3 - t2)
    chosen = choose(result, plans, cost, max_probability)
    t4 = time.perf_counter()
    timing["choose"] = 1e3 * (t4 - t3)
    timing["total"] = 1e3 * (t4 - started)
    if keep_request and not body:
        body = check_request(pred, plans.plans, actor_types=types, plan_ids=plan_ids, **options)
    return Cycle(snapshot, ego, pred, models, plans, result, chosen, body, timing)
