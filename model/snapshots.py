"""Predictions for every actor of a :class:`polycheck.snapshot.Snapshot`, as a planning cycle needs them.

:func:`predict_snapshot` runs the shipped (or any) :class:`polycheck_model.inference.Predictor` on every
vehicle of the snapshot that has the model's full history (every actor of the scene, the ego included, is a
neighbour candidate, as in training), and a constant-velocity polynomial with stated Laplace scales for the
rest (other agent types, and vehicles seen for less than the model's history; an actor seen at ``t0`` only
stands still). Shapes are the snapshot's (boxes; discs for pedestrians). The service's ``/v1/predict``
makes the same choice per agent type.

:func:`predict_snapshots` does it for many snapshots in one forward pass, and :func:`predict_table` goes
from a track table and a list of ``t0`` straight to the predictions of every actor present at each (the
batched evaluation of a predictor on recorded traffic).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Final

import numpy as np
from polycheck_model.inference import ActorHistory, Predictor, constant_velocity_predictions

from polycheck.predictions import WAYPOINTS, Actor, PolyMode, Predictions, WaypointMode
from polycheck.snapshot import ActorState, Snapshot, take_snapshot
from polycheck.tracks import TrackTable

#: Laplace scales (m) of the constant-velocity fallback: at t = 0 and at the horizon.
FALLBACK_SCALES: Final = (0.3, 2.0)


def _history(actor: ActorState) -> ActorHistory:
    times, poses = actor.times, actor.poses
    if times.shape[0] < 2:  # seen at t0 only: a history of standing still
        times = np.array([-0.1, 0.0])
        poses = np.repeat(poses[-1:], 2, axis=0)
    return ActorHistory(actor.id, times, poses, actor.extent, actor.agent_type)


def predict_snapshot(
    snapshot: Snapshot,
    predictor: Predictor | None,
    *,
    types: Sequence[str] = ("vehicle",),
    ego_as_neighbour: bool = True,
    lanes: Sequence[Any] | None = None,
) -> tuple[Predictions, dict[str, str]]:
    """Predictions for every actor of ``snapshot`` (ids kept) and the model that predicted each.

    Args:
        snapshot: the scene at t0.
        predictor: the model (None: constant velocity for everyone).
        types: agent types the model predicts.
        ego_as_neighbour: give the model the ego's history as a neighbour (it is never predicted).
        lanes: lane centre lines ``[(k, 2)]`` (map frame, m) for a model with a lane encoder, or None.
    """
    return predict_snapshots(
        [snapshot], predictor, types=types, ego_as_neighbour=ego_as_neighbour, lanes=[lanes]
    )[0]


def predict_snapshots(
    snapshots: Sequence[Snapshot],
    predictor: Predictor | None,
    *,
    types: Sequence[str] = ("vehicle",),
    ego_as_neighbour: bool = True,
    lanes: Sequence[Sequence[Any] | None] | None = None,
) -> list[tuple[Predictions, dict[str, str]]]:
    """:func:`predict_snapshot` for many snapshots (e.g. every ``t0`` of a scene) in one forward pass.

    Args:
        snapshots: the scenes at their t0.
        predictor, types, ego_as_neighbour: as in :func:`predict_snapshot`.
        lanes: per snapshot, its lane centre lines (or None), or None for no lanes anywhere.

    Raises:
        ValueError: a snapshot without actors (named by its index), ``lanes`` not one per snapshot.
        polycheck_model.inference.SceneError: a model input or output of ``snapshots[k]`` cannot be used.
    """
    if lanes is not None and len(lanes) != len(snapshots):
        raise ValueError(f"lanes: expected one entry per snapshot ({len(snapshots)}), got {len(lanes)}")
    plans = []
    for k, snapshot in enumerate(snapshots):
        actors = list(snapshot.actors)
        if not actors:
            raise ValueError(f"snapshots[{k}]: the snapshot has no actors")
        histories = [_history(a) for a in actors]
        need = predictor.history_s if predictor is not None else 0.0
        modelled = [
            i
            for i, a in enumerate(actors)
            if predictor is not None and a.agent_type in types and a.times[0] <= -need + 1e-6
        ]
        neighbours = histories + ([_history(snapshot.ego)] if ego_as_neighbour and snapshot.ego else [])
        plans.append((actors, histories, modelled, neighbours))
    batched: dict[int, Predictions] = {}
    chosen = [k for k, plan in enumerate(plans) if plan[2]]
    if chosen:
        assert predictor is not None
        results = predictor.predict_many(
            [plans[k][3] for k in chosen],
            targets=[plans[k][2] for k in chosen],
            lanes=None if lanes is None else [lanes[k] for k in chosen],
        )
        batched = dict(zip(chosen, results, strict=True))
    out = []
    for k, (actors, histories, modelled, _) in enumerate(plans):
        horizon = predictor.horizon_s if predictor is not None else snapshots[k].horizon_s
        per_actor: dict[int, tuple[Predictions, int]] = {}
        models: dict[str, str] = {}
        if modelled:
            assert predictor is not None
            for j, i in enumerate(modelled):
                per_actor[i] = (batched[k], j)
                models[actors[i].id] = f"{predictor.label} ({actors[i].agent_type})"
        rest = [i for i in range(len(actors)) if i not in set(modelled)]
        if rest:
            cv = constant_velocity_predictions(
                [histories[i] for i in rest], horizon, min_history_s=0.1, scales=FALLBACK_SCALES
            )
            for j, i in enumerate(rest):
                per_actor[i] = (cv, j)
                models[actors[i].id] = "CV (fallback)"
        out.append((_combine(actors, per_actor, horizon), models))
    return out


def predict_table(
    table: TrackTable,
    scene_id: str,
    t0s: Sequence[float],
    predictor: Predictor | None,
    *,
    lanes: Sequence[Any] | None = None,
    types: Sequence[str] = ("vehicle",),
) -> list[tuple[Predictions, dict[str, str]]]:
    """Predictions of every actor present at each ``t0`` of ``scene_id`` in ``table``, in one forward pass.

    What a planner's evaluation needs from recorded traffic: each ``t0`` is cut with
    :func:`polycheck.snapshot.take_snapshot` (the model's history, its horizon; no ego), and predicted as
    :func:`predict_snapshots` does.

    Args:
        table: the tracks (any :func:`polycheck.io.load_tracks` source).
        scene_id: the scene.
        t0s: instants on the scene's clock (s).
        predictor: the model (None: constant velocity for everyone).
        lanes: the scene's lane centre lines ``[(k, 2)]`` (map frame, m), or None.
        types: agent types the model predicts (others: the constant-velocity fallback).

    Returns:
        Per ``t0``: the predictions (ids = track ids) and the model of each actor.

    Raises:
        ValueError: an unknown scene, a ``t0`` outside its recording or with nobody present (named).
    """
    history = predictor.history_s if predictor is not None else 1.0
    horizon = predictor.horizon_s if predictor is not None else 4.0
    snapshots = []
    for k, t0 in enumerate(t0s):
        try:
            snapshots.append(take_snapshot(table, scene_id, float(t0), history_s=history, horizon_s=horizon))
        except ValueError as exc:
            raise ValueError(f"t0s[{k}]: {exc}") from None
    return predict_snapshots(snapshots, predictor, types=types, lanes=[lanes] * len(snapshots))


def _combine(
    actors: Sequence[ActorState], per_actor: dict[int, tuple[Predictions, int]], horizon: float
) -> Predictions:
    """One :class:`Predictions` of ``actors`` from the sets (and rows) that predicted each."""
    pieces = {id(p): p for p, _ in per_actor.values()}
    if all(bool(np.all(np.asarray(p.kind) == 0)) for p in pieces.values()):
        return _stack_polynomials(actors, per_actor, horizon)
    out = []
    for i, a in enumerate(actors):
        pred, j = per_actor[i]
        modes: list[PolyMode | WaypointMode] = []
        for m in range(pred.n_modes):
            prob = float(pred.prob[j, m])
            if prob <= 0:
                continue
            if pred.kind[j, m] == WAYPOINTS:  # a waypoint head
                traj = pred.trajectory(j, m)
                modes.append(WaypointMode(traj.times, traj.poses, prob, pred.waypoint_scales(j, m)))
            else:
                scale = None if pred.log_scale is None else pred.log_scale[j, m]
                modes.append(PolyMode(pred.mean[j, m], prob, scale))
        out.append(Actor(a.id, a.shape, modes, float(pred.scale_frame[j])))
    return Predictions.from_actors(out, horizon=horizon)


def _stack_polynomials(
    actors: Sequence[ActorState], per_actor: dict[int, tuple[Predictions, int]], horizon: float
) -> Predictions:
    """One :class:`Predictions` of every actor's polynomial modes, stacked as arrays (padding: zero
    high-order coefficients and probability-0 modes, both exact)."""
    n = len(actors)
    sources = [per_actor[i] for i in range(n)]
    n_modes = max(p.n_modes for p, _ in sources)
    size = max(p.mean.shape[-1] for p, _ in sources)
    k = max((p.log_scale.shape[-1] for p, _ in sources if p.log_scale is not None), default=1)
    mean = np.zeros((n, n_modes, 4, size))
    mean[:, :, 3, 0] = 1.0  # padding modes: a defined heading
    prob = np.zeros((n, n_modes))
    log_scale = np.zeros((n, n_modes, 2, k))
    frame = np.zeros(n)
    by_source: dict[int, list[tuple[int, int]]] = {}
    for i, (p, j) in enumerate(sources):
        by_source.setdefault(id(p), []).append((i, j))
    for rows in by_source.values():
        p = per_actor[rows[0][0]][0]
        dst = np.array([i for i, _ in rows])
        src = np.array([j for _, j in rows])
        m, d = p.n_modes, p.mean.shape[-1]
        mean[dst, :m] = 0.0
        mean[dst, :m, :, :d] = np.asarray(p.mean)[src]
        prob[dst, :m] = np.asarray(p.prob)[src]
        if p.log_scale is not None:
            ls = np.asarray(p.log_scale)[src][:, :, :2]
            log_scale[dst, :m, :, : ls.shape[-1]] = ls
        frame[dst] = np.asarray(p.scale_frame)[src]
    extent = np.array([a.extent for a in actors])
    return Predictions(
        mean,
        prob,
        extent,
        horizon,
        log_scale=log_scale,
        scale_frame=frame,
        ids=[a.id for a in actors],
        shapes=[a.shape for a in actors],
    )
