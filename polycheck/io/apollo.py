"""Apollo messages in: ``PredictionObstacles`` to :class:`~polycheck.Predictions`, ``ADCTrajectory`` to
:class:`~polycheck.EgoPlans`, from their protobuf-as-JSON forms (``MessageToJson`` / ``MessageToDict``:
lowerCamelCase keys, or the proto field names with ``preserving_proto_field_name``; both are read).

Fields, from ``ApolloAuto/apollo`` ``modules/common_msgs``:

- ``prediction_msgs/prediction_obstacle.proto``: ``PredictionObstacles.header`` (``timestamp_sec``: the
  prediction's t = 0), ``prediction_obstacle[]``; ``PredictionObstacle.perception_obstacle``,
  ``trajectory[]`` (``perception_msgs/perception_obstacle.proto`` ``Trajectory``: ``probability``,
  ``trajectory_point[]``).
- ``perception_msgs/perception_obstacle.proto`` ``PerceptionObstacle``: ``id`` -> the actor id,
  ``position`` and ``theta`` (world frame) with ``polygon_point[]`` (the obstacle's corners in the world
  frame, at that pose: brought into the body frame) or, without them, ``length`` x ``width`` (a box);
  ``type`` (UNKNOWN 0, UNKNOWN_MOVABLE 1, UNKNOWN_UNMOVABLE 2, PEDESTRIAN 3, BICYCLE 4, VEHICLE 5).
- ``basic_msgs/pnc_point.proto`` ``TrajectoryPoint``: ``path_point.{x, y, theta}``, ``relative_time`` (s
  after the header's time), ``gaussian_info.{sigma_x, sigma_y, correlation}``.
- ``planning_msgs/planning.proto`` ``ADCTrajectory``: ``header``, ``trajectory_point[]`` (the same
  ``TrajectoryPoint``; ``relative_time`` after its header's time).

Uncertainty: where every point of a trajectory carries ``gaussian_info``, its waypoints get Laplace scales
``b = sigma / sqrt(2)`` along the world axes (the same variance per axis as the Gaussian; the correlation,
which one actor-wide scale frame cannot follow point by point, is not used), so ``confidence`` and
``probability`` checks use them. Probabilities are the trajectories' ``probability``, divided by their sum
where it exceeds 1.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from polycheck._typing import NDArrayFloat
from polycheck.io.messages import MessageError, load_message, waypoint_plans
from polycheck.plans import EgoPlans
from polycheck.predictions import SCALE_MIN, Actor, Predictions, WaypointMode
from polycheck.shapes import Box, Polygon, Shape

#: ``PerceptionObstacle.Type``.
TYPES = {
    0: "UNKNOWN",
    1: "UNKNOWN_MOVABLE",
    2: "UNKNOWN_UNMOVABLE",
    3: "PEDESTRIAN",
    4: "BICYCLE",
    5: "VEHICLE",
}
AGENT_TYPES = {"PEDESTRIAN": "pedestrian", "BICYCLE": "bicyclist", "VEHICLE": "vehicle"}
_CAMEL = re.compile(r"(?<=[a-z0-9])([A-Z])")


def snake_keys(value: Any) -> Any:
    """The message with every lowerCamelCase key in snake_case (protobuf's JSON names to field names)."""
    if isinstance(value, Mapping):
        return {
            _CAMEL.sub(r"_\1", k).lower() if isinstance(k, str) else k: snake_keys(v)
            for k, v in value.items()
        }
    if isinstance(value, list):
        return [snake_keys(v) for v in value]
    return value


@dataclass(frozen=True)
class ApolloObstacles:
    """A converted ``PredictionObstacles``.

    Attributes:
        predictions: one actor per obstacle with trajectories (waypoint modes), ids the obstacle ids.
        types: ``(A,)`` each obstacle's ``PerceptionObstacle.Type`` name.
        agent_types: ``(A,)`` the service's agent type of each (``"vehicle"``, ...).
        stamp: ``header.timestamp_sec`` (the predictions' t = 0), or None without one.
        skipped: ids of obstacles without any trajectory (Apollo sends static obstacles so; they are not
            predicted, so not checked: give them a trajectory of their pose to check them).
    """

    predictions: Predictions
    types: tuple[str, ...]
    agent_types: tuple[str, ...]
    stamp: float | None
    skipped: tuple[str, ...]


def _number(obj: Any, key: str, where: str, default: float | None = None) -> float:
    if not isinstance(obj, Mapping):
        raise MessageError(where, f"expected a mapping, got {type(obj).__name__}")
    value = obj.get(key, default)
    if value is None:
        raise MessageError(f"{where}.{key}", "missing")
    if isinstance(value, str):  # protobuf JSON writes NaN / Infinity as strings
        raise MessageError(f"{where}.{key}", f"{value!r}: expected a finite number")
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise MessageError(f"{where}.{key}", f"{value!r}: expected a finite number")
    return float(value)


def _list(obj: Mapping[str, Any], key: str, where: str) -> list[Any]:
    value = obj.get(key, [])
    if not isinstance(value, list):
        raise MessageError(f"{where}.{key}", f"expected a list, got {type(value).__name__}")
    return value


def _stamp(msg: Mapping[str, Any], where: str) -> float | None:
    header = msg.get("header")
    if not isinstance(header, Mapping) or "timestamp_sec" not in header:
        return None
    return _number(header, "timestamp_sec", f"{where}.header")


def _points(points: list[Any], where: str) -> tuple[NDArrayFloat, NDArrayFloat, NDArrayFloat | None]:
    """``(times (K,), poses (K, 3), scales (K, 2) or None)`` of ``TrajectoryPoint`` s."""
    times, poses, sigmas = [], [], []
    for k, point in enumerate(points):
        at = f"{where}[{k}]"
        if not isinstance(point, Mapping):
            raise MessageError(at, f"expected a mapping, got {type(point).__name__}")
        path = point.get("path_point")
        if not isinstance(path, Mapping):
            raise MessageError(f"{at}.path_point", "missing")
        poses.append([_number(path, c, f"{at}.path_point") for c in ("x", "y", "theta")])
        times.append(_number(point, "relative_time", at))
        info = point.get("gaussian_info")
        if isinstance(info, Mapping):
            sx, sy = (_number(info, c, f"{at}.gaussian_info") for c in ("sigma_x", "sigma_y"))
            if not (sx > 0 and sy > 0):
                raise MessageError(f"{at}.gaussian_info", f"sigma_x = {sx}, sigma_y = {sy}: expected > 0")
            sigmas.append((sx, sy))
    scales = None
    if sigmas and len(sigmas) == len(points):
        scales = np.maximum(np.array(sigmas) / math.sqrt(2.0), SCALE_MIN)
    elif sigmas:
        raise MessageError(
            where, f"gaussian_info on {len(sigmas)} of {len(points)} points: give it on all or none"
        )
    return np.array(times), np.array(poses), scales


def _shape(obstacle: Mapping[str, Any], where: str) -> Shape:
    corners = _list(obstacle, "polygon_point", where)
    if corners:
        if len(corners) < 3:
            raise MessageError(f"{where}.polygon_point", f"{len(corners)} points: a polygon needs at least 3")
        position = obstacle.get("position")
        if not isinstance(position, Mapping):
            raise MessageError(
                f"{where}.position", "missing (the polygon is in the world frame, at this pose)"
            )
        x0, y0 = _number(position, "x", f"{where}.position"), _number(position, "y", f"{where}.position")
        theta = _number(obstacle, "theta", where)
        world = np.array(
            [
                [_number(p, c, f"{where}.polygon_point[{i}]") for c in ("x", "y")]
                for i, p in enumerate(corners)
            ]
        )
        c, s = math.cos(theta), math.sin(theta)
        body = (world - [x0, y0]) @ np.array([[c, -s], [s, c]])  # rotate by -theta
        try:
            return Polygon(body)
        except ValueError as exc:
            raise MessageError(f"{where}.polygon_point", str(exc)) from exc
    length, width = _number(obstacle, "length", where), _number(obstacle, "width", where)
    if not (length > 0 and width > 0):
        raise MessageError(where, f"length = {length}, width = {width}: expected > 0 (or polygon_point)")
    return Box(length, width)


def prediction_obstacles(message: Mapping[str, Any] | str | bytes) -> ApolloObstacles:
    """An Apollo ``PredictionObstacles`` as :class:`ApolloObstacles` (see the module docstring).

    Raises:
        MessageError: the first field that cannot be converted, by its path (a trajectory of fewer than 2
            points, times not increasing, a NaN, ``gaussian_info`` on some points only, a polygon of fewer
            than 3 points, a repeated id, ...).
    """
    msg = snake_keys(load_message(message))
    stamp = _stamp(msg, "message")
    actors: list[Actor] = []
    types: list[str] = []
    skipped: list[str] = []
    seen: dict[str, int] = {}
    for i, item in enumerate(_list(msg, "prediction_obstacle", "message")):
        where = f"prediction_obstacle[{i}]"
        if not isinstance(item, Mapping):
            raise MessageError(where, f"expected a mapping, got {type(item).__name__}")
        obstacle = item.get("perception_obstacle")
        if not isinstance(obstacle, Mapping):
            raise MessageError(f"{where}.perception_obstacle", "missing")
        at = f"{where}.perception_obstacle"
        if "id" not in obstacle:
            raise MessageError(f"{at}.id", "missing")
        oid = str(obstacle["id"])
        if oid in seen:
            raise MessageError(f"{at}.id", f"id {oid} repeats prediction_obstacle[{seen[oid]}]")
        seen[oid] = i
        trajectories = _list(item, "trajectory", where)
        if not trajectories:
            skipped.append(oid)
            continue
        shape = _shape(obstacle, at)
        probabilities, modes = [], []
        for j, trajectory in enumerate(trajectories):
            tw = f"{where}.trajectory[{j}]"
            if not isinstance(trajectory, Mapping):
                raise MessageError(tw, f"expected a mapping, got {type(trajectory).__name__}")
            points = _list(trajectory, "trajectory_point", tw)
            if len(points) < 2:
                raise MessageError(
                    f"{tw}.trajectory_point", f"{len(points)} point(s): a trajectory needs at least 2"
                )
            times, poses, scales = _points(points, f"{tw}.trajectory_point")
            steps = np.diff(times)
            if (steps <= 0).any():
                k = int(np.flatnonzero(steps <= 0)[0]) + 1
                raise MessageError(
                    f"{tw}.trajectory_point[{k}].relative_time",
                    f"{times[k]!r} s is not after the previous point's {times[k - 1]!r} s",
                )
            p = _number(trajectory, "probability", tw, default=1.0 / len(trajectories))
            if not 0.0 <= p <= 1.0:
                raise MessageError(f"{tw}.probability", f"{p!r}: expected a probability in [0, 1]")
            probabilities.append(p)
            modes.append((times, poses, scales))
        if len({s is None for _, _, s in modes}) > 1:
            raise MessageError(
                f"{where}.trajectory", "gaussian_info on some trajectories only: on all or none"
            )
        total = sum(probabilities)
        divide = total if total > 1.0 else 1.0
        lib_modes = [
            WaypointMode(times, poses, p / divide, scales)
            for (times, poses, scales), p in zip(modes, probabilities, strict=True)
        ]
        actors.append(Actor(oid, shape, lib_modes, 0.0))
        kind = obstacle.get("type", 0)
        types.append(TYPES.get(kind, str(kind)) if isinstance(kind, int) else str(kind))
    try:
        pred = Predictions.from_actors(actors) if actors else Predictions.from_actors([], horizon=1.0)
    except ValueError as exc:  # e.g. a heading that jumps by pi between two points
        raise MessageError("prediction_obstacle", str(exc)) from exc
    agent = tuple(AGENT_TYPES.get(t, "other") for t in types)
    return ApolloObstacles(pred, tuple(types), agent, stamp, tuple(skipped))


def adc_trajectory_plans(
    trajectories: Mapping[str, Any] | str | bytes | Sequence[Mapping[str, Any] | str | bytes],
    extent: Sequence[float],
    ref_offset: float = 0.0,
) -> tuple[EgoPlans, list[float | None]]:
    """Apollo ``ADCTrajectory`` messages as waypoint plans (one per message; shorter ones padded).

    Returns ``(plans, stamps)``: plan times are the points' ``relative_time``; ``stamps`` each message's
    ``header.timestamp_sec`` (or None), so ``check(plan_time_offset=stamp - obstacles.stamp)`` puts the
    plans on the prediction's clock.
    """
    items = [trajectories] if isinstance(trajectories, (Mapping, str, bytes)) else list(trajectories)
    if not items:
        raise MessageError("trajectories", "expected at least one ADCTrajectory")
    rows, stamps = [], []
    for p, item in enumerate(items):
        msg = snake_keys(load_message(item, f"trajectories[{p}]"))
        points = _list(msg, "trajectory_point", f"trajectories[{p}]")
        if not points:
            raise MessageError(
                f"trajectories[{p}].trajectory_point", "empty: a plan needs at least one point"
            )
        times, poses, _ = _points(points, f"trajectories[{p}].trajectory_point")
        rows.append((times, poses))
        stamps.append(_stamp(msg, f"trajectories[{p}]"))
    return waypoint_plans(rows, extent, ref_offset), stamps


__all__ = [
    "AGENT_TYPES",
    "TYPES",
    "ApolloObstacles",
    "adc_trajectory_plans",
    "prediction_obstacles",
    "snake_keys",
]
