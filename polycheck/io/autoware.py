"""Autoware messages in: ``PredictedObjects`` to :class:`~polycheck.Predictions`, ``Trajectory`` to
:class:`~polycheck.EgoPlans`. No ROS needed: the messages' dict forms, as ``ros2 topic echo`` (YAML) or a
rosbridge (JSON) gives them.

Fields, from the message definitions of ``autowarefoundation/autoware_msgs``:

- ``autoware_perception_msgs/PredictedObjects``: ``header`` (``stamp``: the prediction's t = 0),
  ``objects[]``.
- ``PredictedObject``: ``object_id.uuid`` (16 bytes; older releases call it ``id``) -> the actor id as hex;
  ``classification[]`` (``label``, ``probability``; the most probable label names the agent type; a single
  object is taken too); ``kinematics``; ``shape``.
- ``PredictedObjectKinematics``: ``initial_pose_with_covariance`` (``pose``, 6 × 6 row-major
  ``covariance`` over x, y, z, roll, pitch, yaw: its x-y block gives the t0 scales when asked for),
  ``predicted_paths[]`` (up to 100).
- ``PredictedPath``: ``path[]`` (``geometry_msgs/Pose``, up to 100; pose k is at ``k × time_step`` after
  the stamp), ``time_step`` (``builtin_interfaces/Duration``: ``sec`` + ``nanosec``; ROS 1's ``secs`` /
  ``nsecs`` too), ``confidence``.
- ``Shape``: ``type`` BOUNDING_BOX = 0 (``dimensions.x`` length, ``.y`` width), CYLINDER = 1
  (``dimensions.x`` the diameter), POLYGON = 2 (``footprint.points[]`` in the object frame, >= 3).
- ``autoware_planning_msgs/Trajectory``: ``header``, ``points[]`` of ``TrajectoryPoint``
  (``time_from_start``, ``pose``; the velocities are not read: the poses and times define the motion).

Mode probabilities: Autoware's path ``confidence`` need not sum to 1 per object. Confidences that sum to at
most 1 are taken as the probabilities (the rest of the mass is futures nobody predicted); above 1 they are
divided by their sum. Headings come from the quaternions: yaw = atan2(2 (w z + x y), w² + x² - y² - z²),
the unit quaternion's atan2(2 (w z + x y), 1 - 2 (y² + z²)) without normalising.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from polycheck._typing import NDArrayFloat
from polycheck.io.messages import MessageError, load_message, waypoint_plans
from polycheck.plans import EgoPlans
from polycheck.predictions import SCALE_MIN, Actor, Predictions, WaypointMode
from polycheck.shapes import Box, Circle, Polygon, Shape

#: ``ObjectClassification`` labels.
LABELS = {
    0: "UNKNOWN",
    1: "CAR",
    2: "TRUCK",
    3: "BUS",
    4: "TRAILER",
    5: "MOTORCYCLE",
    6: "BICYCLE",
    7: "PEDESTRIAN",
    8: "ANIMAL",
    9: "HAZARD",
    10: "OVER_DRIVABLE",
    11: "UNDER_DRIVABLE",
}
#: The service's agent type of each label (``/v1/check`` ``actors[].type``).
AGENT_TYPES = {
    "CAR": "vehicle",
    "TRUCK": "vehicle",
    "BUS": "vehicle",
    "TRAILER": "vehicle",
    "MOTORCYCLE": "bicyclist",
    "BICYCLE": "bicyclist",
    "PEDESTRIAN": "pedestrian",
}
BOUNDING_BOX, CYLINDER, POLYGON = 0, 1, 2


@dataclass(frozen=True)
class AutowareObjects:
    """A converted ``PredictedObjects``: the predictions and what else the message says per actor.

    Attributes:
        predictions: one actor per object (waypoint modes, one per predicted path), ids the uuids in hex.
        labels: ``(A,)`` the most probable classification label of each object (``"CAR"``, ...).
        agent_types: ``(A,)`` the service's agent type of each label (``"vehicle"``, ...).
        stamp: ``header.stamp`` in seconds (the predictions' t = 0), or None without a header.
    """

    predictions: Predictions
    labels: tuple[str, ...]
    agent_types: tuple[str, ...]
    stamp: float | None


def _field(obj: Any, key: str, where: str) -> Any:
    if not isinstance(obj, Mapping):
        raise MessageError(where, f"expected a mapping, got {type(obj).__name__}")
    if key not in obj:
        raise MessageError(f"{where}.{key}", "missing")
    return obj[key]


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise MessageError(where, f"expected a number, got {value!r}")
    if not math.isfinite(value):
        raise MessageError(where, f"{value!r}: expected a finite number")
    return float(value)


def _list(value: Any, where: str) -> list[Any]:
    if not isinstance(value, (list, tuple)):
        raise MessageError(where, f"expected a list, got {type(value).__name__}")
    return list(value)


def duration_s(value: Any, where: str) -> float:
    """Seconds of a ``builtin_interfaces/Duration`` or ``Time`` (``sec`` + ``nanosec``; ROS 1's
    ``secs`` + ``nsecs``); a plain number is taken as seconds."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return _number(value, where)
    if not isinstance(value, Mapping):
        raise MessageError(where, f"expected a Duration (sec, nanosec), got {value!r}")
    sec_key, nsec_key = ("sec", "nanosec") if "sec" in value else ("secs", "nsecs")
    return _number(_field(value, sec_key, where), f"{where}.{sec_key}") + 1e-9 * _number(
        value.get(nsec_key, 0), f"{where}.{nsec_key}"
    )


def pose_xy_yaw(pose: Any, where: str) -> tuple[float, float, float]:
    """``(x, y, yaw)`` of a ``geometry_msgs/Pose`` (metres, radians CCW from +x)."""
    position = _field(pose, "position", where)
    q = _field(pose, "orientation", where)
    x = _number(_field(position, "x", f"{where}.position"), f"{where}.position.x")
    y = _number(_field(position, "y", f"{where}.position"), f"{where}.position.y")
    qx, qy, qz, qw = (
        _number(_field(q, k, f"{where}.orientation"), f"{where}.orientation.{k}") for k in "xyzw"
    )
    if qx * qx + qy * qy + qz * qz + qw * qw < 1e-18:
        raise MessageError(f"{where}.orientation", "a zero quaternion has no heading")
    # the unit quaternion's atan2(2 (w z + x y), 1 - 2 (y² + z²)), in a form that needs no normalising
    yaw = math.atan2(2.0 * (qw * qz + qx * qy), qw * qw + qx * qx - qy * qy - qz * qz)
    return x, y, yaw


def _uuid(obj: Mapping[str, Any], where: str) -> str:
    holder = obj.get("object_id", obj.get("id"))
    if holder is None:
        raise MessageError(f"{where}.object_id", "missing")
    raw = holder.get("uuid") if isinstance(holder, Mapping) else holder
    if isinstance(raw, str):
        return raw
    values = _list(raw, f"{where}.object_id.uuid")
    if not all(isinstance(v, int) and not isinstance(v, bool) and 0 <= v <= 255 for v in values):
        raise MessageError(f"{where}.object_id.uuid", "expected 16 bytes (integers 0..255)")
    return bytes(values).hex()


def _label(obj: Mapping[str, Any], where: str) -> str:
    classes = obj.get("classification", [])
    items = [classes] if isinstance(classes, Mapping) else _list(classes, f"{where}.classification")
    best, best_p = "UNKNOWN", -1.0
    for i, item in enumerate(items):
        label = _field(item, "label", f"{where}.classification[{i}]")
        p = _number(item.get("probability", 1.0), f"{where}.classification[{i}].probability")
        if p > best_p:
            best, best_p = LABELS.get(int(label), "UNKNOWN"), p
    return best


def shape_of(shape: Any, where: str) -> Shape:
    """The body-frame :mod:`polycheck.shapes` shape of an Autoware ``Shape``."""
    kind = _field(shape, "type", where)
    if kind == BOUNDING_BOX or kind == CYLINDER:
        dims = _field(shape, "dimensions", where)
        length = _number(_field(dims, "x", f"{where}.dimensions"), f"{where}.dimensions.x")
        width = _number(_field(dims, "y", f"{where}.dimensions"), f"{where}.dimensions.y")
        if not length > 0 or (kind == BOUNDING_BOX and not width > 0):
            raise MessageError(
                f"{where}.dimensions", f"expected positive sizes, got x = {length}, y = {width}"
            )
        return Box(length, width) if kind == BOUNDING_BOX else Circle(length / 2.0)
    if kind == POLYGON:
        points = _list(_field(_field(shape, "footprint", where), "points", f"{where}.footprint"), where)
        if len(points) < 3:
            raise MessageError(
                f"{where}.footprint.points", f"{len(points)} points: a polygon needs at least 3"
            )
        xy = np.array(
            [
                [
                    _number(
                        _field(p, "x", f"{where}.footprint.points[{i}]"), f"{where}.footprint.points[{i}].x"
                    ),
                    _number(
                        _field(p, "y", f"{where}.footprint.points[{i}]"), f"{where}.footprint.points[{i}].y"
                    ),
                ]
                for i, p in enumerate(points)
            ]
        )
        try:
            return Polygon(xy)
        except ValueError as exc:
            raise MessageError(f"{where}.footprint.points", str(exc)) from exc
    raise MessageError(f"{where}.type", f"{kind!r}: expected BOUNDING_BOX (0), CYLINDER (1) or POLYGON (2)")


def _initial_scales(kinematics: Mapping[str, Any], where: str) -> tuple[NDArrayFloat, float]:
    """``(b (2,), frame rad)``: Laplace scales with the variances of the x-y block of the initial pose's
    covariance along its principal axes (a Laplace variable of scale b has variance 2 b²)."""
    holder = _field(kinematics, "initial_pose_with_covariance", where)
    cov = _list(_field(holder, "covariance", f"{where}.initial_pose_with_covariance"), where)
    at = f"{where}.initial_pose_with_covariance.covariance"
    if len(cov) != 36:
        raise MessageError(at, f"expected 36 numbers (6 × 6, row-major), got {len(cov)}")
    block = np.array([[cov[0], cov[1]], [cov[6], cov[7]]], dtype=object)
    values = np.array(
        [[_number(v, f"{at}[{6 * i + j}]") for j, v in enumerate(row)] for i, row in enumerate(block)]
    )
    values = 0.5 * (values + values.T)
    eigenvalues, vectors = np.linalg.eigh(values)
    if eigenvalues[0] < -1e-9 * max(1.0, abs(eigenvalues[1])):
        raise MessageError(at, f"the x-y block {values.tolist()} is not a covariance (negative eigenvalue)")
    b = np.sqrt(np.maximum(eigenvalues, 0.0) / 2.0)
    return np.maximum(b, SCALE_MIN), float(math.atan2(vectors[1, 0], vectors[0, 0]))


def predicted_objects(
    message: Mapping[str, Any] | str | bytes, *, initial_scales: bool = False
) -> AutowareObjects:
    """An Autoware ``PredictedObjects`` as :class:`AutowareObjects` (see the module docstring).

    Args:
        message: the message (mapping, JSON or YAML).
        initial_scales: give every waypoint of an object the Laplace scales of its
            ``initial_pose_with_covariance`` (constant along the paths: Autoware carries no later
            uncertainty), so that ``confidence`` / ``probability`` checks can use them.

    Raises:
        MessageError: the first field that cannot be converted, by its path (an object without paths,
            a path of fewer than 2 poses, a non-positive ``time_step``, a negative or NaN confidence, a NaN
            covariance, a polygon of fewer than 3 points, an unknown shape type, repeated uuids, ...).
    """
    msg = load_message(message)
    objects = _list(_field(msg, "objects", "message"), "objects")
    header = msg.get("header")
    stamp = (
        None
        if not isinstance(header, Mapping) or "stamp" not in header
        else duration_s(header["stamp"], "header.stamp")
    )
    actors: list[Actor] = []
    labels: list[str] = []
    seen: dict[str, int] = {}
    for i, obj in enumerate(objects):
        where = f"objects[{i}]"
        if not isinstance(obj, Mapping):
            raise MessageError(where, f"expected a mapping, got {type(obj).__name__}")
        uid = _uuid(obj, where)
        if uid in seen:
            raise MessageError(f"{where}.object_id", f"uuid {uid} repeats objects[{seen[uid]}]")
        seen[uid] = i
        shape = shape_of(_field(obj, "shape", where), f"{where}.shape")
        kinematics = _field(obj, "kinematics", where)
        paths = _list(
            _field(kinematics, "predicted_paths", f"{where}.kinematics"),
            f"{where}.kinematics.predicted_paths",
        )
        if not paths:
            raise MessageError(
                f"{where}.kinematics.predicted_paths",
                "empty: an object needs at least one predicted path (a standing object: its pose repeated)",
            )
        scales, frame = (None, 0.0)
        if initial_scales:
            scales, frame = _initial_scales(kinematics, f"{where}.kinematics")
        confidences, modes = [], []
        for j, path in enumerate(paths):
            at = f"{where}.kinematics.predicted_paths[{j}]"
            poses = _list(_field(path, "path", at), f"{at}.path")
            if len(poses) < 2:
                raise MessageError(
                    f"{at}.path",
                    f"{len(poses)} pose(s): a predicted path needs at least 2 (a motion over time)",
                )
            step = duration_s(_field(path, "time_step", at), f"{at}.time_step")
            if not step > 0:
                raise MessageError(f"{at}.time_step", f"{step!r} s: expected a positive time step")
            confidence = _number(_field(path, "confidence", at), f"{at}.confidence")
            if confidence < 0:
                raise MessageError(f"{at}.confidence", f"{confidence!r}: expected >= 0")
            xyz = np.array([pose_xy_yaw(p, f"{at}.path[{k}]") for k, p in enumerate(poses)])
            times = step * np.arange(len(poses))
            mode_scales = None if scales is None else np.tile(scales, (len(poses), 1))
            confidences.append(confidence)
            modes.append((times, xyz, mode_scales))
        total = sum(confidences)
        divide = total if total > 1.0 else 1.0
        lib_modes = [
            WaypointMode(times, xyz, c / divide, mode_scales)
            for (times, xyz, mode_scales), c in zip(modes, confidences, strict=True)
        ]
        actors.append(Actor(uid, shape, lib_modes, frame))
        labels.append(_label(obj, where))
    try:
        pred = Predictions.from_actors(actors) if actors else Predictions.from_actors([], horizon=1.0)
    except ValueError as exc:  # e.g. a heading that jumps by pi between two poses
        raise MessageError("objects", str(exc)) from exc
    types = tuple(AGENT_TYPES.get(label, "other") for label in labels)
    return AutowareObjects(pred, tuple(labels), types, stamp)


def trajectory_plans(
    trajectories: Mapping[str, Any] | str | bytes | Sequence[Mapping[str, Any] | str | bytes],
    extent: Sequence[float],
    ref_offset: float = 0.0,
) -> tuple[EgoPlans, list[float | None]]:
    """Autoware ``Trajectory`` messages as waypoint plans (one plan per message; shorter ones padded).

    Args:
        trajectories: one message or a list of them (mapping, JSON or YAML each).
        extent: ``[length, width]`` m of the ego's box; ref_offset: m from the pose (Autoware: the rear
            axle) forward to the box centre.

    Returns:
        ``(plans, stamps)``: plan times are each message's ``time_from_start``; ``stamps`` its
        ``header.stamp`` (s, or None), so ``check(plan_time_offset=stamp - objects.stamp)`` puts them on
        the prediction's clock.
    """
    items = [trajectories] if isinstance(trajectories, (Mapping, str, bytes)) else list(trajectories)
    if not items:
        raise MessageError("trajectories", "expected at least one Trajectory")
    rows, stamps = [], []
    for p, item in enumerate(items):
        msg = load_message(item, f"trajectories[{p}]")
        points = _list(_field(msg, "points", f"trajectories[{p}]"), f"trajectories[{p}].points")
        if not points:
            raise MessageError(f"trajectories[{p}].points", "empty: a plan needs at least one point")
        header = msg.get("header")
        stamps.append(
            None
            if not isinstance(header, Mapping) or "stamp" not in header
            else duration_s(header["stamp"], f"trajectories[{p}].header.stamp")
        )
        row_t = [
            duration_s(
                _field(pt, "time_from_start", f"trajectories[{p}].points[{k}]"),
                f"trajectories[{p}].points[{k}].time_from_start",
            )
            for k, pt in enumerate(points)
        ]
        row_p = [
            pose_xy_yaw(
                _field(pt, "pose", f"trajectories[{p}].points[{k}]"), f"trajectories[{p}].points[{k}].pose"
            )
            for k, pt in enumerate(points)
        ]
        rows.append((np.array(row_t), np.array(row_p)))
    return waypoint_plans(rows, extent, ref_offset), stamps


__all__ = [
    "AGENT_TYPES",
    "LABELS",
    "AutowareObjects",
    "duration_s",
    "pose_xy_yaw",
    "predicted_objects",
    "shape_of",
    "trajectory_plans",
]
