"""Apollo ``PredictionObstacles`` and ``ADCTrajectory`` in (``polycheck.io.apollo``).

The samples are written from ``ApolloAuto/apollo`` ``modules/common_msgs``: ``prediction_msgs/
prediction_obstacle.proto`` (PredictionObstacles: header, prediction_obstacle[]; PredictionObstacle:
perception_obstacle, timestamp, predicted_period, trajectory[]), ``perception_msgs/perception_obstacle.proto``
(PerceptionObstacle: id, position, theta, velocity, length, width, height, polygon_point[], type;
Trajectory: probability, trajectory_point[]), ``basic_msgs/pnc_point.proto`` (TrajectoryPoint: path_point
{x, y, z, theta, kappa, s}, v, a, relative_time, gaussian_info {sigma_x, sigma_y, correlation}),
``basic_msgs/header.proto`` (timestamp_sec) and ``planning_msgs/planning.proto`` (ADCTrajectory: header,
trajectory_point[]), in protobuf's JSON mapping (lowerCamelCase names, as ``MessageToJson`` writes them).
``tests/data/apollo/*.json`` are these builders' output.
"""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from polycheck import check
from polycheck.io.apollo import adc_trajectory_plans, prediction_obstacles, snake_keys
from polycheck.io.messages import MessageError
from polycheck.predictions import Actor, Predictions, WaypointMode
from polycheck.shapes import Box, Polygon
from polycheck.testing.reference import monte_carlo_probability

DATA = Path(__file__).resolve().parent / "data" / "apollo"
STAMP = 1765533600.25


def point(
    x: float, y: float, theta: float, t: float, sigma: tuple[float, float] | None = None
) -> dict[str, Any]:
    """apollo.common.TrajectoryPoint (protobuf JSON names)."""
    out: dict[str, Any] = {
        "pathPoint": {"x": float(x), "y": float(y), "z": 0.0, "theta": float(theta), "kappa": 0.0, "s": 0.0},
        "v": 5.0,
        "a": 0.0,
        "relativeTime": float(t),
    }
    if sigma is not None:
        out["gaussianInfo"] = {"sigmaX": sigma[0], "sigmaY": sigma[1], "correlation": 0.2}
    return out


def prediction_obstacles_sample() -> dict[str, Any]:
    """A vehicle with a polygon and two trajectories with Gaussian info, a pedestrian (a box of its
    length x width), and a static cone without trajectories."""
    t = np.arange(0.0, 6.01, 0.5)
    theta = math.pi
    c, s = math.cos(theta), math.sin(theta)
    corners = [(2.3, 0.95), (-2.3, 0.95), (-2.3, -0.95), (2.3, -0.95)]
    polygon = [{"x": 30.0 + c * x - s * y, "y": 3.5 + s * x + c * y, "z": 0.0} for x, y in corners]
    keep = [point(30.0 - 8.0 * k, 3.5, theta, k, (0.3 + 0.1 * k, 0.2 + 0.05 * k)) for k in t]
    brake = [point(30.0 - 8.0 * k + 0.5 * k * k, 3.5, theta, k, (0.3 + 0.1 * k, 0.2 + 0.05 * k)) for k in t]
    walker = [point(14.0, -5.0 + 1.3 * k, math.pi / 2, k, (0.2, 0.2)) for k in t]
    return {
        "header": {"timestampSec": STAMP, "moduleName": "prediction", "sequenceNum": 42},
        "predictionObstacle": [
            {
                "perceptionObstacle": {
                    "id": 17,
                    "position": {"x": 30.0, "y": 3.5, "z": 0.0},
                    "theta": theta,
                    "velocity": {"x": -8.0, "y": 0.0, "z": 0.0},
                    "length": 4.6,
                    "width": 1.9,
                    "height": 1.5,
                    "polygonPoint": polygon,
                    "type": 5,
                },
                "timestamp": STAMP,
                "predictedPeriod": 6.0,
                "trajectory": [
                    {"probability": 0.7, "trajectoryPoint": keep},
                    {"probability": 0.3, "trajectoryPoint": brake},
                ],
            },
            {
                "perceptionObstacle": {
                    "id": 21,
                    "position": {"x": 14.0, "y": -5.0, "z": 0.0},
                    "theta": math.pi / 2,
                    "length": 0.6,
                    "width": 0.6,
                    "height": 1.7,
                    "type": 3,
                },
                "timestamp": STAMP,
                "predictedPeriod": 6.0,
                "trajectory": [{"probability": 1.0, "trajectoryPoint": walker}],
            },
            {
                "perceptionObstacle": {
                    "id": 30,
                    "position": {"x": 50.0, "y": -2.0, "z": 0.0},
                    "theta": 0.0,
                    "length": 0.4,
                    "width": 0.4,
                    "type": 2,
                },
                "timestamp": STAMP,
                "isStatic": True,
            },
        ],
    }


def adc_trajectory_sample(speed: float) -> dict[str, Any]:
    """ADCTrajectory: header and trajectory_point[] of the ego's rear axle (points before now: negative
    relative_time, as Apollo's stitched trajectories have)."""
    return {
        "header": {"timestampSec": STAMP, "moduleName": "planning"},
        "totalPathLength": speed * 4.0,
        "totalPathTime": 4.0,
        "trajectoryPoint": [point(speed * k, 0.0, 0.0, k) for k in np.arange(-0.2, 4.01, 0.1)],
    }


def test_committed_samples_are_the_builders_output() -> None:
    assert json.loads((DATA / "prediction_obstacles.json").read_text()) == prediction_obstacles_sample()
    assert json.loads((DATA / "adc_trajectory.json").read_text()) == adc_trajectory_sample(3.0)


def test_obstacles_equal_the_hand_built_predictions_and_check_alike() -> None:
    converted = prediction_obstacles((DATA / "prediction_obstacles.json").read_text())
    assert converted.types == ("VEHICLE", "PEDESTRIAN") and converted.skipped == ("30",)
    assert converted.agent_types == ("vehicle", "pedestrian") and converted.stamp == STAMP
    pred = converted.predictions
    t = np.arange(0.0, 6.01, 0.5)
    sig = np.stack([0.3 + 0.1 * t, 0.2 + 0.05 * t], axis=-1) / math.sqrt(2)
    keep = np.stack([30.0 - 8.0 * t, np.full_like(t, 3.5), np.full_like(t, math.pi)], axis=-1)
    brake = keep.copy()
    brake[:, 0] += 0.5 * t * t
    walker = np.stack([np.full_like(t, 14.0), -5.0 + 1.3 * t, np.full_like(t, math.pi / 2)], axis=-1)
    want = Predictions.from_actors(
        [
            Actor("17", Box(4.6, 1.9), [WaypointMode(t, keep, 0.7, sig), WaypointMode(t, brake, 0.3, sig)]),
            Actor(
                "21", Box(0.6, 0.6), [WaypointMode(t, walker, 1.0, np.full((t.size, 2), 0.2 / math.sqrt(2)))]
            ),
        ]
    )
    assert pred.ids == want.ids
    assert isinstance(pred.shapes[0], Polygon) and pred.shapes[1] == Box(0.6, 0.6)
    corners = np.array([(2.3, 0.95), (-2.3, 0.95), (-2.3, -0.95), (2.3, -0.95)])  # back in the body frame
    body = np.asarray(pred.shapes[0].points)  # type: ignore[attr-defined]
    np.testing.assert_allclose(np.sort(body, axis=0), np.sort(corners, axis=0), atol=1e-12)
    np.testing.assert_allclose(pred.waypoint_scales(0, 1), sig, rtol=1e-15)
    plans, stamps = adc_trajectory_plans([adc_trajectory_sample(s) for s in (3.0, 8.0, 1.0)], [4.9, 1.9], 1.4)
    assert stamps == [STAMP] * 3
    for options in ({}, {"probability": True}):
        got, ref = (
            check(pred, plans, clearance=False, **options),
            check(want, plans, clearance=False, **options),
        )
        np.testing.assert_array_equal(got.collides, ref.collides)
        np.testing.assert_allclose(got.first_time, ref.first_time, rtol=0, atol=1e-9)
    assert got.collides.any() and not got.collides.all()


def test_gaussian_info_reaches_the_probability_checked_against_monte_carlo() -> None:
    """The scales carry each point's sigma (a Laplace of scale sigma / sqrt 2 has its variance), and the
    probability the check computes from them lies between Monte Carlo maxima of the instantaneous contact
    probability on a 0.1 s grid and a 0.025 s grid (as the library's own probability test holds it)."""
    msg = prediction_obstacles_sample()
    for trajectory in msg["predictionObstacle"][0]["trajectory"]:  # the car 0.5 m closer: a near miss
        for p in trajectory["trajectoryPoint"]:
            p["pathPoint"]["y"] = 2.4
    pred = prediction_obstacles(msg).predictions
    b = pred.waypoint_scales(0, 0)
    assert b is not None
    samples = np.random.default_rng(1).laplace(scale=b[6], size=(400_000, 2))
    np.testing.assert_allclose(samples.std(axis=0), [0.6, 0.35], rtol=0.01)  # sigma at t = 3 s
    plans, _ = adc_trajectory_plans(adc_trajectory_sample(3.0), [4.9, 1.9], 1.4)
    result = check(pred, plans, probability=True, detail=True, clearance=False)
    assert result.pair_mode_probability is not None
    rng = np.random.default_rng(0)
    for mode in (0, 1):
        got = result.pair_mode_probability[0, 0, mode]
        lower = max(
            monte_carlo_probability(pred, plans, 0, 0, mode, t, samples=100_000, rng=rng)
            for t in np.arange(41) * 0.1
        )
        upper = max(
            monte_carlo_probability(pred, plans, 0, 0, mode, t, samples=30_000, rng=rng)
            for t in np.linspace(0.0, 4.0, 161)
        )
        assert lower > 0.02
        assert lower - 0.005 <= got <= upper + 0.005, (mode, lower, got, upper)


def test_proto_field_names_are_read_as_well() -> None:
    camel = prediction_obstacles_sample()
    snake = snake_keys(copy.deepcopy(camel))
    assert (
        "prediction_obstacle" in snake
        and "relative_time" in snake["prediction_obstacle"][0]["trajectory"][0]["trajectory_point"][0]
    )
    a, b = prediction_obstacles(camel).predictions, prediction_obstacles(snake).predictions
    np.testing.assert_array_equal(a.prob, b.prob)
    np.testing.assert_array_equal(a.pose(0, 1, [0.0, 3.0]), b.pose(0, 1, [0.0, 3.0]))


def _broken(edit: Any) -> dict[str, Any]:
    msg = copy.deepcopy(prediction_obstacles_sample())
    edit(msg)
    return msg


@pytest.mark.parametrize(
    ("name", "edit", "where"),
    [
        (
            "single-point trajectory",
            lambda m: m["predictionObstacle"][1]["trajectory"][0].update(trajectoryPoint=[point(0, 0, 0, 0)]),
            "prediction_obstacle[1].trajectory[0].trajectory_point",
        ),
        (
            "empty trajectory",
            lambda m: m["predictionObstacle"][0]["trajectory"][1].update(trajectoryPoint=[]),
            "prediction_obstacle[0].trajectory[1].trajectory_point",
        ),
        (
            "NaN sigma (JSON string)",
            lambda m: m["predictionObstacle"][0]["trajectory"][0]["trajectoryPoint"][4][
                "gaussianInfo"
            ].update(sigmaX="NaN"),
            "prediction_obstacle[0].trajectory[0].trajectory_point[4].gaussian_info.sigma_x",
        ),
        (
            "zero sigma",
            lambda m: m["predictionObstacle"][0]["trajectory"][0]["trajectoryPoint"][2][
                "gaussianInfo"
            ].update(sigmaY=0.0),
            "prediction_obstacle[0].trajectory[0].trajectory_point[2].gaussian_info",
        ),
        (
            "gaussian on some points",
            lambda m: m["predictionObstacle"][0]["trajectory"][0]["trajectoryPoint"][3].pop("gaussianInfo"),
            "prediction_obstacle[0].trajectory[0].trajectory_point",
        ),
        (
            "two-point polygon",
            lambda m: m["predictionObstacle"][0]["perceptionObstacle"].update(
                polygonPoint=m["predictionObstacle"][0]["perceptionObstacle"]["polygonPoint"][:2]
            ),
            "prediction_obstacle[0].perception_obstacle.polygon_point",
        ),
        (
            "time going back",
            lambda m: m["predictionObstacle"][1]["trajectory"][0]["trajectoryPoint"][5].update(
                relativeTime=1.0
            ),
            "prediction_obstacle[1].trajectory[0].trajectory_point[5].relative_time",
        ),
        (
            "probability above 1",
            lambda m: m["predictionObstacle"][1]["trajectory"][0].update(probability=1.5),
            "prediction_obstacle[1].trajectory[0].probability",
        ),
        (
            "repeated id",
            lambda m: m["predictionObstacle"][1]["perceptionObstacle"].update(id=17),
            "prediction_obstacle[1].perception_obstacle.id",
        ),
        (
            "no size, no polygon",
            lambda m: m["predictionObstacle"][1]["perceptionObstacle"].update(length=0.0),
            "prediction_obstacle[1].perception_obstacle",
        ),
        (
            "missing path point",
            lambda m: m["predictionObstacle"][1]["trajectory"][0]["trajectoryPoint"][0].pop("pathPoint"),
            "prediction_obstacle[1].trajectory[0].trajectory_point[0].path_point",
        ),
    ],
)
def test_bad_messages_name_the_field(name: str, edit: Any, where: str) -> None:
    with pytest.raises(MessageError) as err:
        prediction_obstacles(_broken(edit))
    assert err.value.where == where, (name, str(err.value))


def test_bad_adc_trajectories_name_the_problem() -> None:
    with pytest.raises(MessageError, match=r"trajectories\[0\]\.trajectory_point"):
        adc_trajectory_plans({"header": {"timestampSec": 1.0}, "trajectoryPoint": []}, [4.9, 1.9])
    back = adc_trajectory_sample(3.0)
    back["trajectoryPoint"][7]["relativeTime"] = 0.0
    with pytest.raises(MessageError, match=r"times\[0, 7\]"):
        adc_trajectory_plans(back, [4.9, 1.9])
