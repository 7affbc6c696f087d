"""Autoware ``PredictedObjects`` and ``Trajectory`` in (``polycheck.io.autoware``).

The samples are written from the message definitions of ``autowarefoundation/autoware_msgs``
(``autoware_perception_msgs/msg/{PredictedObjects, PredictedObject, PredictedObjectKinematics,
PredictedPath, ObjectClassification, Shape}.msg``, ``autoware_planning_msgs/msg/{Trajectory,
TrajectoryPoint}.msg``) and ``geometry_msgs`` / ``builtin_interfaces``, in the YAML layout ``ros2 topic
echo`` prints; ``tests/data/autoware/*.yaml`` are these builders' output, committed so that the converter is
also tested on files.
"""

from __future__ import annotations

import copy
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from polycheck import check
from polycheck.io.autoware import predicted_objects, trajectory_plans
from polycheck.io.messages import MessageError
from polycheck.plans import EgoPlans
from polycheck.predictions import Actor, Predictions, WaypointMode
from polycheck.shapes import Box, Circle, Polygon

DATA = Path(__file__).resolve().parent / "data" / "autoware"
STAMP = {"sec": 1765533600, "nanosec": 100_000_000}  # builtin_interfaces/Time


def quaternion(yaw: float) -> dict[str, float]:
    """geometry_msgs/Quaternion of a rotation about z."""
    return {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2), "w": math.cos(yaw / 2)}


def pose(x: float, y: float, yaw: float) -> dict[str, Any]:
    """geometry_msgs/Pose."""
    return {"position": {"x": float(x), "y": float(y), "z": 0.0}, "orientation": quaternion(float(yaw))}


def covariance(var_x: float, var_y: float, cov_xy: float = 0.0) -> list[float]:
    """The 6 x 6 row-major covariance of geometry_msgs/PoseWithCovariance (x, y, z, roll, pitch, yaw)."""
    c = np.diag([var_x, var_y, 0.01, 0.01, 0.01, 0.05])
    c[0, 1] = c[1, 0] = cov_xy
    return [float(v) for v in c.reshape(-1)]


def path(points: list[tuple[float, float, float]], step: float, confidence: float) -> dict[str, Any]:
    """PredictedPath: geometry_msgs/Pose[100] path, builtin_interfaces/Duration time_step, confidence."""
    sec = int(step)
    return {
        "path": [pose(*p) for p in points],
        "time_step": {"sec": sec, "nanosec": round((step - sec) * 1e9)},
        "confidence": confidence,
    }


def obj(
    uuid: int, label: int, shape: dict[str, Any], x: float, y: float, yaw: float, paths: list[Any]
) -> dict[str, Any]:
    """PredictedObject: object_id (unique_identifier_msgs/UUID, 16 bytes), existence_probability,
    classification[] (label, probability), kinematics, shape."""
    zero_twist = {"linear": {"x": 0.0, "y": 0.0, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": 0.0}}
    return {
        "object_id": {"uuid": [uuid] * 16},
        "existence_probability": 1.0,
        "classification": [{"label": label, "probability": 0.9}, {"label": 0, "probability": 0.1}],
        "kinematics": {
            "initial_pose_with_covariance": {
                "pose": pose(x, y, yaw),
                "covariance": covariance(0.18, 0.08, 0.02),
            },
            "initial_twist_with_covariance": {"twist": zero_twist, "covariance": [0.0] * 36},
            "initial_acceleration_with_covariance": {"accel": zero_twist, "covariance": [0.0] * 36},
            "predicted_paths": paths,
        },
        "shape": shape,
    }


def box(length: float, width: float) -> dict[str, Any]:
    """Shape: type BOUNDING_BOX (0), footprint (geometry_msgs/Polygon), dimensions (Vector3)."""
    return {"type": 0, "footprint": {"points": []}, "dimensions": {"x": length, "y": width, "z": 1.5}}


def predicted_objects_sample() -> dict[str, Any]:
    """A car with two paths (keep lane, turn left), a pedestrian (CYLINDER), a bus (POLYGON footprint)."""
    t = np.arange(0.0, 6.01, 0.5)
    car_keep = [(30.0 - 8.0 * s, 3.5, math.pi) for s in t]
    car_turn = [(30.0 - 6.0 * s, 3.5 - 0.15 * s * s, math.pi + 0.08 * s) for s in t]
    walker = [(14.0, -5.0 + 1.3 * s, math.pi / 2) for s in t]
    bus = [(-20.0 + 5.0 * s, 0.0, 0.0) for s in t]
    footprint = {
        "points": [
            {"x": x, "y": y, "z": 0.0}
            for x, y in ((6.0, 1.3), (-6.0, 1.3), (-6.0, -1.3), (6.0, -1.3), (6.5, 0.0))
        ]
    }
    return {
        "header": {"stamp": STAMP, "frame_id": "map"},
        "objects": [
            obj(
                1, 1, box(4.6, 1.9), 30.0, 3.5, math.pi, [path(car_keep, 0.5, 0.8), path(car_turn, 0.5, 0.4)]
            ),
            obj(
                2,
                7,
                {"type": 1, "footprint": {"points": []}, "dimensions": {"x": 0.8, "y": 0.8, "z": 1.7}},
                14.0,
                -5.0,
                math.pi / 2,
                [path(walker, 0.5, 1.0)],
            ),
            obj(
                3,
                3,
                {"type": 2, "footprint": footprint, "dimensions": {"x": 13.0, "y": 2.6, "z": 3.2}},
                -20.0,
                0.0,
                0.0,
                [path(bus, 0.5, 0.6)],
            ),
        ],
    }


def trajectory_sample(speed: float, stamp: dict[str, int] = STAMP) -> dict[str, Any]:
    """autoware_planning_msgs/Trajectory: header, points[] (time_from_start, pose, velocities)."""
    points = []
    for k in range(41):
        s = 0.1 * k
        points.append(
            {
                "time_from_start": {"sec": int(s), "nanosec": round((s - int(s)) * 1e9)},
                "pose": pose(speed * s, 0.0, 0.0),
                "longitudinal_velocity_mps": speed,
                "lateral_velocity_mps": 0.0,
                "acceleration_mps2": 0.0,
                "heading_rate_rps": 0.0,
                "front_wheel_angle_rad": 0.0,
                "rear_wheel_angle_rad": 0.0,
            }
        )
    return {"header": {"stamp": stamp, "frame_id": "map"}, "points": points}


def test_committed_samples_are_the_builders_output() -> None:
    assert yaml.safe_load((DATA / "predicted_objects.yaml").read_text()) == predicted_objects_sample()
    assert yaml.safe_load((DATA / "trajectory.yaml").read_text()) == trajectory_sample(3.0)


def hand_built() -> Predictions:
    """The sample's predictions, written directly with the library (the reference of the converter)."""
    t = np.arange(0.0, 6.01, 0.5)
    keep = np.stack([30.0 - 8.0 * t, np.full_like(t, 3.5), np.full_like(t, math.pi)], axis=-1)
    turn = np.stack([30.0 - 6.0 * t, 3.5 - 0.15 * t * t, math.pi + 0.08 * t], axis=-1)
    walker = np.stack([np.full_like(t, 14.0), -5.0 + 1.3 * t, np.full_like(t, math.pi / 2)], axis=-1)
    bus = np.stack([-20.0 + 5.0 * t, np.zeros_like(t), np.zeros_like(t)], axis=-1)
    footprint = np.array([(6.0, 1.3), (-6.0, 1.3), (-6.0, -1.3), (6.0, -1.3), (6.5, 0.0)])
    return Predictions.from_actors(
        [
            Actor(
                "01" * 16, Box(4.6, 1.9), [WaypointMode(t, keep, 0.8 / 1.2), WaypointMode(t, turn, 0.4 / 1.2)]
            ),
            Actor("02" * 16, Circle(0.4), [WaypointMode(t, walker, 1.0)]),
            Actor("03" * 16, Polygon(footprint), [WaypointMode(t, bus, 0.6)]),
        ]
    )


def test_predicted_objects_equal_the_hand_built_predictions_and_check_alike() -> None:
    converted = predicted_objects((DATA / "predicted_objects.yaml").read_text())
    assert converted.labels == ("CAR", "PEDESTRIAN", "BUS")
    assert converted.agent_types == ("vehicle", "pedestrian", "vehicle")
    assert converted.stamp == pytest.approx(1765533600.1)
    pred, want = converted.predictions, hand_built()
    assert pred.ids == want.ids and pred.shapes[:2] == want.shapes[:2]
    np.testing.assert_array_equal(pred.shapes[2].points, want.shapes[2].points)  # type: ignore[attr-defined]
    np.testing.assert_allclose(pred.prob, want.prob, rtol=0, atol=1e-15)  # 0.8 + 0.4 > 1: divided by 1.2
    for a in range(3):
        for m in range(pred.n_modes):
            if want.prob[a, m] > 0:
                tt = np.linspace(0.0, 6.0, 25)
                np.testing.assert_allclose(pred.pose(a, m, tt), want.pose(a, m, tt), rtol=0, atol=1e-12)
    plans, stamps = trajectory_plans(
        [(DATA / "trajectory.yaml").read_text(), trajectory_sample(8.0), trajectory_sample(1.0)],
        [4.9, 1.9],
        1.4,
    )
    assert stamps == [pytest.approx(1765533600.1)] * 3 and plans.n_plans == 3
    got, ref = check(pred, plans, clearance=False), check(want, plans, clearance=False)
    np.testing.assert_array_equal(got.collides, ref.collides)
    # the headings went through quaternions: equal to a few ulps, so the contact instants too
    np.testing.assert_allclose(got.first_time, ref.first_time, rtol=0, atol=1e-9)
    assert got.collides.any() and not got.collides.all()


def test_json_text_and_ros1_durations_are_taken() -> None:
    import json

    msg = predicted_objects_sample()
    for p in msg["objects"][0]["kinematics"]["predicted_paths"]:
        p["time_step"] = {"secs": 0, "nsecs": 500_000_000}
    converted = predicted_objects(json.dumps(msg))
    np.testing.assert_allclose(converted.predictions.trajectory(0, 0).times[:3], [0.0, 0.5, 1.0])


def test_initial_scales_follow_the_covariance_and_its_principal_axes() -> None:
    converted = predicted_objects(predicted_objects_sample(), initial_scales=True)
    pred = converted.predictions
    cov = np.array([[0.18, 0.02], [0.02, 0.08]])
    eigenvalues, vectors = np.linalg.eigh(cov)
    scales = pred.waypoint_scales(0, 0)
    assert scales is not None
    np.testing.assert_allclose(scales, np.tile(np.sqrt(eigenvalues / 2), (13, 1)), rtol=1e-12)
    assert math.isclose(math.tan(pred.scale_frame[0]), vectors[1, 0] / vectors[0, 0], rel_tol=1e-9)
    # a Laplace variable of scale b has variance 2 b²: the scales reproduce the covariance's variances
    rng = np.random.default_rng(0)
    samples = rng.laplace(scale=scales[0], size=(200_000, 2))
    c, s = math.cos(pred.scale_frame[0]), math.sin(pred.scale_frame[0])
    world = samples @ np.array([[c, s], [-s, c]])
    np.testing.assert_allclose(np.cov(world.T), cov, atol=4e-3)
    result = check(pred, trajectory_plans(trajectory_sample(3.0), [4.9, 1.9], 1.4)[0], probability=True)
    assert np.isfinite(result.probability).all()


def _broken(edit: Any) -> dict[str, Any]:
    msg = copy.deepcopy(predicted_objects_sample())
    edit(msg)
    return msg


@pytest.mark.parametrize(
    ("name", "edit", "where"),
    [
        (
            "single-pose path",
            lambda m: m["objects"][0]["kinematics"]["predicted_paths"][0].update(path=[pose(0, 0, 0)]),
            "objects[0].kinematics.predicted_paths[0].path",
        ),
        (
            "empty path",
            lambda m: m["objects"][1]["kinematics"]["predicted_paths"][0].update(path=[]),
            "objects[1].kinematics.predicted_paths[0].path",
        ),
        (
            "no paths",
            lambda m: m["objects"][2]["kinematics"].update(predicted_paths=[]),
            "objects[2].kinematics.predicted_paths",
        ),
        (
            "zero time step",
            lambda m: m["objects"][0]["kinematics"]["predicted_paths"][1].update(
                time_step={"sec": 0, "nanosec": 0}
            ),
            "objects[0].kinematics.predicted_paths[1].time_step",
        ),
        (
            "negative confidence",
            lambda m: m["objects"][0]["kinematics"]["predicted_paths"][1].update(confidence=-0.1),
            "objects[0].kinematics.predicted_paths[1].confidence",
        ),
        (
            "nan confidence",
            lambda m: m["objects"][0]["kinematics"]["predicted_paths"][1].update(confidence=float("nan")),
            "objects[0].kinematics.predicted_paths[1].confidence",
        ),
        (
            "two-point polygon",
            lambda m: m["objects"][2]["shape"]["footprint"].update(
                points=[{"x": 0, "y": 0, "z": 0}, {"x": 1, "y": 0, "z": 0}]
            ),
            "objects[2].shape.footprint.points",
        ),
        ("unknown shape type", lambda m: m["objects"][0]["shape"].update(type=7), "objects[0].shape.type"),
        (
            "zero box",
            lambda m: m["objects"][0]["shape"]["dimensions"].update(x=0.0),
            "objects[0].shape.dimensions",
        ),
        (
            "repeated uuid",
            lambda m: m["objects"][1].update(object_id={"uuid": [1] * 16}),
            "objects[1].object_id",
        ),
        (
            "nan position",
            lambda m: m["objects"][1]["kinematics"]["predicted_paths"][0]["path"][3]["position"].update(
                y=float("nan")
            ),
            "objects[1].kinematics.predicted_paths[0].path[3].position.y",
        ),
        (
            "zero quaternion",
            lambda m: m["objects"][1]["kinematics"]["predicted_paths"][0]["path"][2].update(
                orientation={"x": 0, "y": 0, "z": 0, "w": 0}
            ),
            "objects[1].kinematics.predicted_paths[0].path[2].orientation",
        ),
        (
            "string number",
            lambda m: m["objects"][0]["kinematics"]["predicted_paths"][0]["path"][0]["position"].update(
                x="3.0"
            ),
            "objects[0].kinematics.predicted_paths[0].path[0].position.x",
        ),
    ],
)
def test_bad_messages_name_the_field(name: str, edit: Any, where: str) -> None:
    with pytest.raises(MessageError) as err:
        predicted_objects(_broken(edit))
    assert err.value.where == where, (name, str(err.value))


def test_nan_covariance_is_refused_where_scales_are_asked_for() -> None:
    msg = _broken(
        lambda m: m["objects"][0]["kinematics"]["initial_pose_with_covariance"]["covariance"].__setitem__(
            7, float("nan")
        )
    )
    predicted_objects(msg)  # not read without initial_scales
    with pytest.raises(
        MessageError, match=r"objects\[0\]\.kinematics\.initial_pose_with_covariance\.covariance\[7\]"
    ):
        predicted_objects(msg, initial_scales=True)
    bad = _broken(
        lambda m: m["objects"][0]["kinematics"]["initial_pose_with_covariance"].update(
            covariance=covariance(0.1, 0.1, 0.5)
        )
    )
    with pytest.raises(MessageError, match="not a covariance"):
        predicted_objects(bad, initial_scales=True)


def test_bad_trajectories_and_texts_name_the_problem() -> None:
    backwards = trajectory_sample(3.0)
    backwards["points"][5]["time_from_start"] = {"sec": 0, "nanosec": 100_000_000}
    with pytest.raises(MessageError, match=r"times\[0, 5\]"):
        trajectory_plans(backwards, [4.9, 1.9])
    with pytest.raises(MessageError, match=r"trajectories\[0\]\.points"):
        trajectory_plans({"header": {}, "points": []}, [4.9, 1.9])
    with pytest.raises(MessageError, match="neither JSON nor YAML"):
        predicted_objects("objects: [unclosed")
    with pytest.raises(MessageError, match="expected a mapping at the top"):
        predicted_objects("- 1\n- 2\n")


def test_a_full_message_converts_quickly() -> None:
    """100 objects x 10 paths x 100 poses (the messages' bounds), within a time bound."""
    t = np.arange(100) * 0.1
    many = {
        "objects": [
            obj(
                i % 256,
                1,
                box(4.5, 1.9),
                0.0,
                0.0,
                0.0,
                [path([(5.0 * s + i, 3.0 * j, 0.0) for s in t], 0.1, 0.1) for j in range(10)],
            )
            for i in range(100)
        ]
    }
    for i, o in enumerate(many["objects"]):
        o["object_id"] = {"uuid": [i // 256, i % 256] + [0] * 14}
    started = time.perf_counter()
    pred = predicted_objects(many).predictions
    assert pred.n_actors == 100 and pred.n_modes == 10
    assert time.perf_counter() - started < 30.0


def test_plans_of_different_lengths_end_where_their_points_end() -> None:
    short = trajectory_sample(3.0)
    short["points"] = short["points"][:11]
    plans, _ = trajectory_plans([trajectory_sample(3.0), short], [4.9, 1.9])
    np.testing.assert_allclose(plans.end_time, [4.0, 1.0])
    assert isinstance(plans, EgoPlans)


def test_the_committed_route_body_is_the_samples() -> None:
    """tests/data/autoware/check_request.json (the README's curl example) carries the two samples."""
    import json

    body = json.loads((DATA / "check_request.json").read_text())
    assert body["predicted_objects"] == predicted_objects_sample()
    assert body["trajectories"] == [trajectory_sample(3.0)]
