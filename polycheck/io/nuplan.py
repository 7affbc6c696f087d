"""nuPlan agents in: ``Agent`` objects with ``predictions`` (``PredictedTrajectory``) to
:class:`~polycheck.Predictions`, without nuplan-devkit: its objects, or dicts with the same field names.

Fields, from nuplan-devkit (``nuplan/common/actor_state``):

- ``Agent``: ``tracked_object_type`` (``TrackedObjectType``: VEHICLE, PEDESTRIAN, BICYCLE, ...),
  ``box`` / ``oriented_box`` (``OrientedBox``: ``center`` ``StateSE2(x, y, heading)``, ``length``,
  ``width``), ``metadata`` (``SceneObjectMetadata``: ``timestamp_us``, ``track_token``, ``track_id``,
  ``token``), ``predictions`` (list of ``PredictedTrajectory``).
- ``PredictedTrajectory``: ``probability``, ``waypoints`` (list of ``Waypoint`` or None: nuPlan pads a
  short prediction with None to the desired length).
- ``Waypoint``: ``time_point`` (``TimePoint``: ``time_us``, microseconds), ``oriented_box`` (its centre
  and heading: the pose), ``velocity`` (not read).

Each agent with predictions becomes an actor (id: ``metadata.track_token``, else ``track_id``, else
``token``; shape: the box of its ``length`` x ``width``), each predicted trajectory a waypoint mode: the
waypoints that are not None, at ``(time_us - reference_us) / 1e6`` seconds. The reference is
``reference_time_us`` or, by default, the first agent's ``metadata.timestamp_us``. Probabilities are the
trajectories' ``probability``, divided by their sum where it exceeds 1.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from polycheck.io.messages import MessageError
from polycheck.predictions import Actor, Predictions, WaypointMode
from polycheck.shapes import Box

AGENT_TYPES = {"VEHICLE": "vehicle", "PEDESTRIAN": "pedestrian", "BICYCLE": "bicyclist"}
_MISSING = object()


def _get(obj: Any, name: str, where: str, default: Any = _MISSING) -> Any:
    """``obj.name`` or ``obj[name]`` (nuplan-devkit objects or dicts)."""
    if isinstance(obj, Mapping):
        value = obj.get(name, default)
    else:
        value = getattr(obj, name, default)
    if value is _MISSING:
        raise MessageError(f"{where}.{name}", "missing")
    return value


def _number(obj: Any, name: str, where: str) -> float:
    value = _get(obj, name, where)
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise MessageError(f"{where}.{name}", f"expected a number, got {value!r}")
    if not math.isfinite(float(value)):
        raise MessageError(f"{where}.{name}", f"{value!r}: expected a finite number")
    return float(value)


def _pose(box: Any, where: str) -> tuple[float, float, float]:
    centre = _get(box, "center", where)
    return tuple(_number(centre, c, f"{where}.center") for c in ("x", "y", "heading"))  # type: ignore[return-value]


def _type_name(agent: Any, where: str) -> str:
    kind = _get(agent, "tracked_object_type", where, "UNKNOWN")
    name = getattr(kind, "name", kind)  # an enum member or its name
    return str(name).upper()


def _track(agent: Any, where: str) -> str:
    metadata = _get(agent, "metadata", where)
    for key in ("track_token", "track_id", "token"):
        value = _get(metadata, key, f"{where}.metadata", None)
        if value is not None:
            return str(value)
    raise MessageError(f"{where}.metadata", "no track_token, track_id or token to name the agent by")


@dataclass(frozen=True)
class NuplanAgents:
    """Converted nuPlan agents.

    Attributes:
        predictions: one actor per agent with predictions (waypoint modes).
        types: ``(A,)`` ``TrackedObjectType`` names; agent_types: the service's agent types.
        reference_us: the microsecond time t = 0 is.
        skipped: ids of agents without predictions (not checked).
    """

    predictions: Predictions
    types: tuple[str, ...]
    agent_types: tuple[str, ...]
    reference_us: int
    skipped: tuple[str, ...]


def nuplan_agents(agents: Sequence[Any], reference_time_us: int | None = None) -> NuplanAgents:
    """NuPlan ``Agent`` s (objects or dicts) as :class:`NuplanAgents` (see the module docstring).

    Raises:
        MessageError: the first field that cannot be converted, by its path (``agents[2].predictions[0]
            .waypoints``: fewer than 2 waypoints that are not None; a NaN; a repeated track; times not
            increasing; ...).
    """
    items = list(agents)
    if reference_time_us is None:
        if not items:
            raise MessageError("agents", "empty, and no reference_time_us to put t = 0 at")
        reference_time_us = int(
            _number(_get(items[0], "metadata", "agents[0]"), "timestamp_us", "agents[0].metadata")
        )
    actors: list[Actor] = []
    types: list[str] = []
    skipped: list[str] = []
    seen: dict[str, int] = {}
    for i, agent in enumerate(items):
        where = f"agents[{i}]"
        track = _track(agent, where)
        if track in seen:
            raise MessageError(f"{where}.metadata", f"track {track!r} repeats agents[{seen[track]}]")
        seen[track] = i
        box = _get(agent, "box", where, None) or _get(agent, "oriented_box", where)
        length, width = _number(box, "length", f"{where}.box"), _number(box, "width", f"{where}.box")
        if not (length > 0 and width > 0):
            raise MessageError(f"{where}.box", f"length = {length}, width = {width}: expected > 0")
        predictions = _get(agent, "predictions", where, None) or []
        if not predictions:
            skipped.append(track)
            continue
        probabilities, modes = [], []
        for j, trajectory in enumerate(predictions):
            at = f"{where}.predictions[{j}]"
            waypoints = _get(trajectory, "waypoints", at)
            times, poses = [], []
            for k, waypoint in enumerate(waypoints):
                if waypoint is None:  # nuPlan's padding
                    continue
                wk = f"{at}.waypoints[{k}]"
                time_us = _number(_get(waypoint, "time_point", wk), "time_us", f"{wk}.time_point")
                times.append((time_us - reference_time_us) / 1e6)
                poses.append(_pose(_get(waypoint, "oriented_box", wk), f"{wk}.oriented_box"))
            if len(times) < 2:
                raise MessageError(
                    f"{at}.waypoints",
                    f"{len(times)} waypoint(s) that are not None: a trajectory needs at least 2",
                )
            t = np.array(times)
            if (np.diff(t) <= 0).any():
                k = int(np.flatnonzero(np.diff(t) <= 0)[0]) + 1
                raise MessageError(
                    f"{at}.waypoints", f"the time of waypoint {k} (not None) is not after the one before"
                )
            p = _number(trajectory, "probability", at)
            if not 0.0 <= p <= 1.0:
                raise MessageError(f"{at}.probability", f"{p!r}: expected a probability in [0, 1]")
            probabilities.append(p)
            modes.append((t, np.array(poses)))
        total = sum(probabilities)
        divide = total if total > 1.0 else 1.0
        lib_modes = [
            WaypointMode(t, xyz, p / divide) for (t, xyz), p in zip(modes, probabilities, strict=True)
        ]
        actors.append(Actor(track, Box(length, width), lib_modes))
        types.append(_type_name(agent, where))
    try:
        pred = Predictions.from_actors(actors) if actors else Predictions.from_actors([], horizon=1.0)
    except ValueError as exc:  # e.g. a heading that jumps by pi between two waypoints
        raise MessageError("agents", str(exc)) from exc
    agent_types = tuple(AGENT_TYPES.get(t, "other") for t in types)
    return NuplanAgents(pred, tuple(types), agent_types, int(reference_time_us), tuple(skipped))


__all__ = ["AGENT_TYPES", "NuplanAgents", "nuplan_agents"]
