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
from polycheck.predictions import POLY, WAYPOINTS, Predictions
from polycheck.shapes import Box, Circle, Compound, Polygon, Shape
from polycheck.static import StaticObstacles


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
    ego = _ego_body(plans)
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


def _ego_body(plans: EgoPlans) -> dict[str, Any]:
    """The ``ego`` object: the one box of every plan (a ValueError when they differ)."""
    ext, off = np.asarray(plans.extent), np.asarray(plans.ref_offset)
    if not plans.n_plans:
        return {}
    if not np.all(ext == ext[0]) or not np.all(off == off[0]):
        raise ValueError(
            "plans: the wire format has one ego box; these plans have different extents or ref_offsets"
        )
    return {"length": float(ext[0, 0]), "width": float(ext[0, 1]), "ref_offset": float(off[0])}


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
    return {
        "prediction_time": float(prediction_time),
        "plan_start_time": float(prediction_time + plan_time_offset),
        "horizon": float(pred.horizon),
        "actors": actors_body(pred, actor_types),
        "ego": ego,
        "plans": bodies,
        "options": _options_body(options),
    }


def _options_body(options: Mapping[str, Any]) -> dict[str, Any]:
    """The service's ``options`` object of ``check``'s keyword arguments (None left out)."""
    opts: dict[str, Any] = {}
    for key, value in options.items():
        if value is None:
            continue
        if key == "times":
            value = np.asarray(value, dtype=np.float64).tolist()
        elif isinstance(value, (np.floating, np.integer)):
            value = value.item()
        opts[key] = value
    return opts


#: Content-Type of the array-native body (:func:`arrays_check_request`).
ARRAYS_MEDIA_TYPE = "application/vnd.polycheck.arrays+msgpack"


def nd_block(array: Any) -> dict[str, Any]:
    """A numeric block of the array-native body: ``{"dtype": "<f8", "shape": [...], "data": bytes}``
    (little-endian float64, C order)."""
    arr = np.ascontiguousarray(np.asarray(array, dtype="<f8"))
    return {"dtype": "<f8", "shape": list(arr.shape), "data": arr.tobytes()}


def _actor_arrays(pred: Predictions, types: Mapping[str, str] | Sequence[str] | None) -> dict[str, Any]:
    mv = pred.movers
    n_actors = pred.n_actors
    body: dict[str, Any] = {
        "ids": list(pred.ids),
        "extent": nd_block(pred.extent),
        "prob": nd_block(pred.prob),
    }
    if types is not None:
        body["types"] = [
            types.get(aid, "other") if isinstance(types, Mapping) else types[a]
            for a, aid in enumerate(pred.ids)
        ]
    if not pred.boxes_only:
        body["shapes"] = [shape_body(shape) for shape in pred.shapes]
    if np.any(pred.scale_frame != 0.0):
        body["scale_frame"] = nd_block(pred.scale_frame)
    takes_part = np.asarray(pred.prob) > 0
    has = np.asarray(pred.has_scale)
    if has[takes_part].any() and not has[takes_part].all():
        raise ValueError("pred: some modes have scales and some do not (send the JSON body)")
    if (mv.kind == POLY).all():
        if not np.allclose(mv.poly_horizon, pred.horizon, rtol=0, atol=1e-9):
            raise ValueError("pred: modes with their own horizons (the wire format has one)")
        body["mean"] = nd_block(mv.mean)
        if pred.log_scale is not None and has[takes_part].any():
            body["log_scale"] = nd_block(pred.log_scale)
        return body
    if not (mv.kind == WAYPOINTS).all():
        raise ValueError("pred: polynomial and waypoint modes together (send the JSON body)")
    k = mv.n_points
    if n_actors and (not (mv.wp_count == k).all() or not (mv.wp_times == mv.wp_times[0, 0]).all()):
        raise ValueError("pred: waypoint modes on different times (send the JSON body)")
    body["times"] = nd_block(mv.wp_times[0, 0] if n_actors else np.zeros(0))
    body["poses"] = nd_block(mv.wp_poses)
    scales = pred.waypoint_scale_table
    if scales is not None and has[takes_part].any():
        body["scales"] = nd_block(scales)
    return body


def _plan_arrays(plans: EgoPlans, ids: Sequence[str] | None) -> dict[str, Any]:
    mv = plans.movers
    body: dict[str, Any] = {} if ids is None else {"ids": [str(i) for i in ids]}
    if (mv.kind == POLY).all():
        body["mean"] = nd_block(mv.mean)
        body["horizon"] = nd_block(mv.poly_horizon)
        return body
    if not (mv.kind == WAYPOINTS).all():
        raise ValueError("plans: polynomial and waypoint plans together (send the JSON body)")
    k = mv.n_points
    full = bool((mv.wp_count == k).all())
    if full and (mv.wp_times == mv.wp_times[:1]).all():
        body["times"] = nd_block(mv.wp_times[0])
        body["poses"] = nd_block(mv.wp_poses)
        return body
    after = np.arange(k)[None, :] >= mv.wp_count[:, None]  # padding: NaN waypoints mark each plan's end
    times = np.where(after, np.nan, mv.wp_times)
    poses = np.where(after[:, :, None], np.nan, mv.wp_poses)
    body["times"], body["poses"] = nd_block(times), nd_block(poses)
    ends = np.asarray(plans.end_time)
    if not np.array_equal(ends, mv.wp_times[np.arange(plans.n_plans), mv.wp_count - 1]):
        body["end_time"] = nd_block(ends)
    return body


def arrays_check_request(
    pred: Predictions,
    plans: EgoPlans,
    *,
    prediction_time: float = 0.0,
    plan_time_offset: float = 0.0,
    actor_types: Mapping[str, str] | Sequence[str] | None = None,
    plan_ids: Sequence[str] | None = None,
    **options: Any,
) -> dict[str, Any]:
    """:func:`check_request` as the array-native body (Content-Type :data:`ARRAYS_MEDIA_TYPE`, pack it
    with ``msgpack.packb(body, use_bin_type=True)``): every numeric block one :func:`nd_block`.

    Takes predictions whose modes are all polynomial (one horizon) or all waypoints on shared times (as
    :meth:`Predictions.from_waypoints` makes), and plans all of one kind (waypoint plans may end early).

    Raises:
        ValueError: what the array-native body cannot say (mixed kinds, per-mode horizons or times, some
            modes with scales and some without, plans with different ego boxes): send the JSON body.
    """
    if plan_ids is not None and len(plan_ids) != plans.n_plans:
        raise ValueError(f"plan_ids: expected {plans.n_plans} plan ids, got {len(plan_ids)}")
    body: dict[str, Any] = {
        "prediction_time": float(prediction_time),
        "plan_start_time": float(prediction_time + plan_time_offset),
        "horizon": float(pred.horizon),
        "ego": _ego_body(plans),
        "plans": _plan_arrays(plans, plan_ids),
        "options": _options_body(options),
    }
    if pred.n_actors:
        body["actors"] = _actor_arrays(pred, actor_types)
    return body


def static_body(static: StaticObstacles | None) -> list[dict[str, Any]]:
    """The ``static_obstacles`` list of a ``/v1/check`` body (world-frame polygons without holes)."""
    if static is None:
        return []
    out = []
    for i, (polygon, sid) in enumerate(zip(static.polygons, static.ids, strict=True)):
        if len(polygon.interiors):
            raise ValueError(
                f"static: polygon {i} ({sid!r}) has holes; the wire format takes simple polygons"
            )
        points = np.asarray(polygon.exterior.coords, dtype=np.float64)[:-1]
        out.append({"id": sid, "polygon": points.tolist()})
    return out


def _nan(value: Any) -> float:
    return math.nan if value is None else float(value)


def result_from_response(
    body: Mapping[str, Any],
    actor_ids: Sequence[str],
    n_modes: int = 1,
    clearance: bool = True,
    static_ids: Sequence[str] = (),
) -> CheckResult:
    """A :class:`CheckResult` from a ``/v1/check`` response (as :func:`polycheck.check` gives it).

    Args:
        body: the decoded response.
        actor_ids: the request's actor ids, in the order of the prediction the result indexes.
        n_modes: modes per actor (the size of ``pair_mode_first_time`` when the response has ``hits``).
        clearance: whether the request asked for clearances (a null clearance is then +inf, above the
            cap; else NaN, as in-process).
        static_ids: the request's static obstacle ids, in order (``static`` and ``static_first_time``
            index them).
    """
    results = body["results"]
    n, a = len(results), len(actor_ids)
    index = {aid: i for i, aid in enumerate(actor_ids)}
    first = np.array([_nan(r.get("first_time")) for r in results])
    actor = np.array([index.get(r["actor_id"], -1) if r.get("actor_id") is not None else -1 for r in results])
    mode = np.array([r["mode"] if r.get("mode") is not None else -1 for r in results], dtype=np.int64)
    s_index = {sid: i for i, sid in enumerate(static_ids)}
    static = np.array(
        [s_index.get(r["static_id"], -1) if r.get("static_id") is not None else -1 for r in results],
        dtype=np.int64,
    )
    pair = np.full((n, a), np.nan)
    static_first = np.full((n, len(static_ids)), np.nan)
    detail = any("hits" in r and r["hits"] is not None for r in results)
    pair_mode = np.full((n, a, n_modes), np.nan) if detail else None
    for p, r in enumerate(results):
        for hit in r.get("hits") or []:
            if hit.get("actor_id") is None:
                if hit.get("static_id") in s_index:
                    static_first[p, s_index[hit["static_id"]]] = float(hit["first_time"])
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
        static=static,
        probability=np.array([_nan(r.get("probability")) for r in results]),
        clearance=np.array(
            [
                (math.inf if clearance else math.nan) if r.get("clearance") is None else float(r["clearance"])
                for r in results
            ]
        ),
        pair_first_time=pair,
        static_first_time=static_first,
        pair_mode_first_time=pair_mode,
        actor_ids=tuple(actor_ids),
        timing_ms={k: float(v) for k, v in (body.get("timing_ms") or {}).items()},
    )
