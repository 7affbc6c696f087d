"""The service's wire format as plain Python dicts: :class:`Predictions` / :class:`EgoPlans` to a
``POST /v1/check`` body, and the service's response back to a :class:`polycheck.CheckResult`.

No pydantic, no HTTP: the demo writes the exact body of its planning cycle with :func:`check_request` (so
anyone can replay it against the service), and a client turns the answer into the same object an
in-process :func:`polycheck.check` returns with :func:`result_from_response`. The format is defined by the
service (``polycheck_server.schema``); the round trip is tested against it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from polycheck.checking import CheckResult
from polycheck.plans import EgoPlans
from polycheck.predictions import WAYPOINTS, Predictions
from polycheck.shapes import Box, Circle, Compound, Polygon, Shape


def shape_body(shape: Shape) -> dict[str, Any]:
    """A shape as the service's ``shape`` object."""
    if isinstance(shape, Box):
        return {"type": "box", "length": float(shape.length), "width": float(shape.width)}
    if isinstance(shape, Circle):
        return {"type": "circle", "radius": float(shape.radius)}
    if isinstance(shape, Polygon):
        return {"type": "polygon", "points": np.asarray(shape.points, dtype=np.float64).tolist()}
    if isinstance(shape, Compound):
        return {"type": "compound", "parts": [shape_body(part) for part in shape.parts]}
    raise TypeError(f"shape: expected Box, Circle, Polygon or Compound, got {type(shape).__name__}")


def actors_body(
    pred: Predictions, types: Mapping[str, str] | Sequence[str] | None = None
) -> list[dict[str, Any]]:
    """The ``actors`` list of a ``/v1/check`` body; padding modes (probability 0) are left out.

    Args:
        pred: the predictions (times relative to their reference time).
        types: agent type per actor ("vehicle", "bicyclist", "pedestrian", "other"), by id or in order.
    """
    out = []
    for a in range(pred.n_actors):
        aid = pred.ids[a]
        if types is None:
            kind = "other"
        elif isinstance(types, Mapping):
            kind = types.get(aid, "other")
        else:
            kind = types[a]
        modes: list[dict[str, Any]] = []
        for m in range(pred.n_modes):
            prob = float(pred.prob[a, m])
            if prob <= 0.0:
                continue
            if pred.kind[a, m] == WAYPOINTS:
                traj = pred.trajectory(a, m)
                mode: dict[str, Any] = {
                    "probability": prob,
                    "times": np.asarray(traj.times).tolist(),
                    "poses": np.asarray(traj.poses).tolist(),
                }
                scales = pred.waypoint_scales(a, m)
                if scales is not None:
                    mode["scales"] = np.asarray(scales).tolist()
            else:
                mean = np.asarray(pred.mean[a, m])
                if abs(float(pred.trajectory(a, m).horizon) - pred.horizon) > 1e-9:
                    raise ValueError(
                        f"pred: actor {a} mode {m} has its own horizon (the wire format has one)"
                    )
                mode = {"probability": prob, "mean": mean.tolist()}
                traj = pred.trajectory(a, m)
                if traj.log_scale is not None:
                    mode["log_scale"] = np.asarray(traj.log_scale)[:2].tolist()
            modes.append(mode)
        if not modes:
            continue
        out.append(
            {
                "id": aid,
                "type": kind,
                "scale_frame": float(pred.scale_frame[a]),
                "shape": shape_body(pred.shapes[a]),
                "modes": modes,
            }
        )
    return out


def plans_body(
    plans: EgoPlans, ids: Sequence[str] | None = None
) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """``(ego, plans)`` of a ``/v1/check`` body. The wire format has one ego box for every plan.

    Raises:
        ValueError: plans with different boxes or reference offsets, or ``ids`` of the wrong length.
    """
    n = plans.n_plans
    names = [str(i) for i in range(n)] if ids is None else [str(i) for i in ids]
    if len(names) != n:
        raise ValueError(f"ids: expected {n} plan ids, got {len(names)}")
    ext, off = np.asarray(plans.extent), np.asarray(plans.ref_offset)
    if n and (not np.all(ext == ext[0]) or not np.all(off == off[0])):
        raise ValueError(
            "plans: the wire format has one ego box; these plans have different extents or ref_offsets"
        )
    ego = {"length": float(ext[0, 0]), "width": float(ext[0, 1]), "ref_offset": float(off[0])} if n else {}
    bodies = []
    for p in range(n):
        if plans.kind[p] == WAYPOINTS:
            times, poses = plans.waypoints(p)
            bodies.append(
                {"id": names[p], "times": np.asarray(times).tolist(), "poses": np.asarray(poses).tolist()}
            )
        else:
            mean, horizon = plans.polynomial(p)
            bodies.append({"id": names[p], "mean": np.asarray(mean).tolist(), "horizon": horizon})
    return ego, bodies


def check_request(
    pred: Predictions,
    plans: EgoPlans,
    *,
    prediction_time: float = 0.0,
    plan_time_offset: float = 0.0,
    actor_types: Mapping[str, str] | Sequence[str] | None = None,
    plan_ids: Sequence[str] | None = None,
    **options: Any,
) -> dict[str, Any]:
    """The ``POST /v1/check`` body that checks ``plans`` against ``pred`` as ``check(pred, plans,
    plan_time_offset=..., **options)`` does.

    ``options`` are the service's ``options`` (``times``, ``margin``, ``confidence``, ``min_probability``,
    ``probability``, ``clearance``, ``clearance_cap``, ``detail``, ``fit_degree``); ``times`` may be an array.
    """
    ego, bodies = plans_body(plans, plan_ids)
    opts: dict[str, Any] = {}
    for key, value in options.items():
        if value is None:
            continue
        if key == "times":
            value = np.asarray(value, dtype=np.float64).tolist()
        elif isinstance(value, (np.floating, np.integer)):
            value = value.item()
        opts[key] = value
    return {
        "prediction_time": float(prediction_time),
        "plan_start_time": float(prediction_time + plan_time_offset),
        "horizon": float(pred.horizon),
        "actors": actors_body(pred, actor_types),
        "ego": ego,
        "plans": bodies,
        "options": opts,
    }


def _nan(value: Any) -> float:
    return math.nan if value is None else float(value)


def result_from_response(
    body: Mapping[str, Any], actor_ids: Sequence[str], n_modes: int = 1, clearance: bool = True
) -> CheckResult:
    """A :class:`CheckResult` from a ``/v1/check`` response (as :func:`polycheck.check` gives it).

    Args:
        body: the decoded response.
        actor_ids: the request's actor ids, in the order of the prediction the result indexes.
        n_modes: modes per actor (the size of ``pair_mode_first_time`` when the response has ``hits``).
        clearance: whether the request asked for clearances (a null clearance is then +inf, above the
            cap; else NaN, as in-process).
    """
    results = body["results"]
    n, a = len(results), len(actor_ids)
    index = {aid: i for i, aid in enumerate(actor_ids)}
    first = np.array([_nan(r.get("first_time")) for r in results])
    actor = np.array([index.get(r["actor_id"], -1) if r.get("actor_id") is not None else -1 for r in results])
    mode = np.array([r["mode"] if r.get("mode") is not None else -1 for r in results], dtype=np.int64)
    pair = np.full((n, a), np.nan)
    detail = any("hits" in r and r["hits"] is not None for r in results)
    pair_mode = np.full((n, a, n_modes), np.nan) if detail else None
    for p, r in enumerate(results):
        for hit in r.get("hits") or []:
            if hit.get("actor_id") is None:
                continue
            j = index[hit["actor_id"]]
            t = float(hit["first_time"])
            pair[p, j] = t if math.isnan(pair[p, j]) else min(pair[p, j], t)
            if pair_mode is not None and hit.get("mode") is not None:
                pair_mode[p, j, int(hit["mode"])] = t
    return CheckResult(
        collides=np.array([bool(r["collides"]) for r in results], dtype=bool),
        first_time=first,
        actor=actor.astype(np.int64),
        mode=mode,
        static=np.full(n, -1, dtype=np.int64),
        probability=np.array([_nan(r.get("probability")) for r in results]),
        clearance=np.array(
            [
                (math.inf if clearance else math.nan) if r.get("clearance") is None else float(r["clearance"])
                for r in results
            ]
        ),
        pair_first_time=pair,
        static_first_time=np.zeros((n, 0)),
        pair_mode_first_time=pair_mode,
        actor_ids=tuple(actor_ids),
        timing_ms={k: float(v) for k, v in (body.get("timing_ms") or {}).items()},
    )
