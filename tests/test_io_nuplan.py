"""nuPlan agents in (``polycheck.io.nuplan``), without nuplan-devkit.

The stand-ins below have the names and fields of nuplan-devkit's classes (``nuplan/common/actor_state``:
``state_representation.TimePoint`` (time_us) and ``StateSE2`` (x, y, heading), ``oriented_box.OrientedBox``
(center, length, width, height), ``waypoint.Waypoint`` (time_point, oriented_box, velocity),
``scene_object.SceneObjectMetadata`` (timestamp_us, token, track_id, track_token), ``agent.Agent``
(tracked_object_type, oriented_box, velocity, metadata, predictions), ``tracked_objects_types
.TrackedObjectType``; ``nuplan/planning/simulation/trajectory/predicted_trajectory.PredictedTrajectory``
(probability, waypoints: List[Optional[Waypoint]])); the converter reads only those fields.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest

from polycheck import EgoPlans, check
from polycheck.io.messages import MessageError
from polycheck.io.nuplan import nuplan_agents
from polycheck.predictions import Actor, Predictions, WaypointMode
from polycheck.shapes import Box

T0_US = 1_630_000_000_000_000


class TrackedObjectType(enum.Enum):
    VEHICLE = 0
    PEDESTRIAN = 1
    BICYCLE = 2


@dataclass
class TimePoint:
    time_us: int


@dataclass
class StateSE2:
    x: float
    y: float
    heading: float


@dataclass
class OrientedBox:
    center: StateSE2
    length: float
    width: float
    height: float


@dataclass
class Waypoint:
    time_point: TimePoint
    oriented_box: OrientedBox
    velocity: Any = None


@dataclass
class PredictedTrajectory:
    probability: float
    waypoints: list[Waypoint | None]


@dataclass
class SceneObjectMetadata:
    timestamp_us: int
    token: str
    track_id: int | None
    track_token: str | None


@dataclass
class Agent:
    tracked_object_type: TrackedObjectType
    oriented_box: OrientedBox
    velocity: Any
    metadata: SceneObjectMetadata
    predictions: list[PredictedTrajectory] | None = None


def trajectory(
    probability: float, xs: np.ndarray, y: float, heading: float, length: float, width: float, pad: int = 0
) -> PredictedTrajectory:
    t = np.arange(xs.size) * 0.5
    waypoints: list[Waypoint | None] = [
        Waypoint(
            TimePoint(T0_US + round(1e6 * float(s))),
            OrientedBox(StateSE2(float(x), y, heading), length, width, 1.5),
        )
        for s, x in zip(t, xs, strict=True)
    ]
    return PredictedTrajectory(probability, waypoints + [None] * pad)


def sample() -> list[Agent]:
    """An oncoming car with two predictions (one padded with None), a pedestrian, a parked car without
    predictions."""
    t = np.arange(13) * 0.5
    car = Agent(
        TrackedObjectType.VEHICLE,
        OrientedBox(StateSE2(30.0, 3.5, math.pi), 4.6, 1.9, 1.5),
        None,
        SceneObjectMetadata(T0_US, "tok-a", 7, "track-car"),
        [
            trajectory(0.7, 30.0 - 8.0 * t, 3.5, math.pi, 4.6, 1.9),
            trajectory(0.5, 30.0 - 4.0 * t[:9], 3.5, math.pi, 4.6, 1.9, pad=4),
        ],
    )
    walker_waypoints = [
        Waypoint(
            TimePoint(T0_US + 500_000 * k),
            OrientedBox(StateSE2(14.0, -5.0 + 0.65 * k, math.pi / 2), 0.6, 0.6, 1.7),
        )
        for k in range(13)
    ]
    walker = Agent(
        TrackedObjectType.PEDESTRIAN,
        walker_waypoints[0].oriented_box,
        None,
        SceneObjectMetadata(T0_US, "tok-b", 8, "track-walker"),
        [PredictedTrajectory(1.0, walker_waypoints)],
    )
    parked = Agent(
        TrackedObjectType.VEHICLE,
        OrientedBox(StateSE2(60.0, -3.0, 0.0), 4.5, 1.9, 1.5),
        None,
        SceneObjectMetadata(T0_US, "tok-c", 9, "track-parked"),
        None,
    )
    return [car, walker, parked]


def test_agents_equal_the_hand_built_predictions_and_check_alike() -> None:
    converted = nuplan_agents(sample())
    assert converted.types == ("VEHICLE", "PEDESTRIAN") and converted.skipped == ("track-parked",)
    assert converted.reference_us == T0_US and converted.agent_types == ("vehicle", "pedestrian")
    t = np.arange(13) * 0.5
    keep = np.stack([30.0 - 8.0 * t, np.full_like(t, 3.5), np.full_like(t, math.pi)], axis=-1)
    slow = np.stack([30.0 - 4.0 * t[:9], np.full(9, 3.5), np.full(9, math.pi)], axis=-1)
    walk = np.stack([np.full_like(t, 14.0), -5.0 + 1.3 * t, np.full_like(t, math.pi / 2)], axis=-1)
    want = Predictions.from_actors(
        [
            Actor(
                "track-car",
                Box(4.6, 1.9),
                [WaypointMode(t, keep, 0.7 / 1.2), WaypointMode(t[:9], slow, 0.5 / 1.2)],
            ),
            Actor("track-walker", Box(0.6, 0.6), [WaypointMode(t, walk, 1.0)]),
        ]
    )
    pred = converted.predictions
    assert pred.ids == want.ids and pred.shapes == want.shapes
    np.testing.assert_allclose(pred.prob, want.prob, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(pred.end_time, want.end_time)  # the None padding is not a waypoint
    poses = np.zeros((3, 13, 3))
    for p, v in enumerate((3.0, 8.0, 1.0)):
        poses[p, :, 0] = v * t
    plans = EgoPlans.from_waypoints(t, poses, [4.9, 1.9], 1.4)
    got, ref = check(pred, plans), check(want, plans)
    np.testing.assert_array_equal(got.collides, ref.collides)
    np.testing.assert_allclose(got.first_time, ref.first_time, rtol=0, atol=1e-12)
    assert got.collides.any() and not got.collides.all()


def test_dicts_with_the_same_fields_are_taken() -> None:
    as_dicts = [dataclasses.asdict(a) for a in sample()]
    for agent in as_dicts:
        agent["tracked_object_type"] = agent["tracked_object_type"].name
    a, b = nuplan_agents(sample()).predictions, nuplan_agents(as_dicts).predictions
    np.testing.assert_array_equal(a.prob, b.prob)
    np.testing.assert_array_equal(a.pose(0, 1, [0.0, 4.0]), b.pose(0, 1, [0.0, 4.0]))
    later = nuplan_agents(
        sample(), reference_time_us=T0_US - 2_000_000
    ).predictions  # t = 0 two seconds before
    np.testing.assert_allclose(later.start_time[0, 0], 2.0)


def _edited(edit: Any) -> list[Agent]:
    agents = sample()
    edit(agents)
    return agents


@pytest.mark.parametrize(
    ("edit", "where"),
    [
        (
            lambda a: a[0].predictions[1].waypoints.__setitem__(slice(1, None), [None] * 12),
            "agents[0].predictions[1].waypoints",
        ),
        (
            lambda a: setattr(a[1].predictions[0].waypoints[4].oriented_box.center, "heading", float("nan")),
            "agents[1].predictions[0].waypoints[4].oriented_box.center.heading",
        ),
        (lambda a: setattr(a[1].metadata, "track_token", "track-car"), "agents[1].metadata"),
        (lambda a: setattr(a[0].predictions[0], "probability", 1.2), "agents[0].predictions[0].probability"),
        (lambda a: setattr(a[0].oriented_box, "width", 0.0), "agents[0].box"),
        (
            lambda a: setattr(a[1].predictions[0].waypoints[3].time_point, "time_us", T0_US),
            "agents[1].predictions[0].waypoints",
        ),
    ],
)
def test_bad_agents_name_the_field(edit: Any, where: str) -> None:
    with pytest.raises(MessageError) as err:
        nuplan_agents(_edited(edit))
    assert err.value.where == where, str(err.value)
