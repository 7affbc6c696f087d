"""Request examples of the OpenAPI page (``/docs``): one small, valid body per route and format.

Each is answered 200 by the service (``tests/server/test_server_formats.py`` posts every one), so the
page never shows an example that would be refused.
"""

from __future__ import annotations

import math
from typing import Any

_Q_PI = {"x": 0.0, "y": 0.0, "z": 1.0, "w": 0.0}  # a quaternion of yaw pi
_Q_0 = {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}


def _ros_pose(x: float, y: float, q: dict[str, float]) -> dict[str, Any]:
    return {"position": {"x": x, "y": y, "z": 0.0}, "orientation": q}


CHECK = {
    "prediction_time": 1765533600.0,
    "horizon": 4.0,
    "actors": [
        {
            "id": "17",
            "type": "vehicle",
            "shape": {"type": "box", "length": 4.8, "width": 1.9},
            "modes": [{"probability": 1.0, "mean": [[30.0, -24.0], [0.0, 0.0], [0.0, 0.0], [-1.0, 0.0]]}],
        }
    ],
    "ego": {"length": 4.9, "width": 1.95, "ref_offset": 1.4},
    "plans": [
        {"id": "keep", "time_step": 1.0, "poses": [[0, 0, 0], [5, 0, 0], [10, 0, 0], [15, 0, 0], [20, 0, 0]]}
    ],
}

AUTOWARE = {
    "predicted_objects": {
        "header": {"stamp": {"sec": 1765533600, "nanosec": 0}, "frame_id": "map"},
        "objects": [
            {
                "object_id": {"uuid": [1] * 16},
                "classification": [{"label": 1, "probability": 1.0}],
                "kinematics": {
                    "initial_pose_with_covariance": {
                        "pose": _ros_pose(30.0, 0.0, _Q_PI),
                        "covariance": [0.0] * 36,
                    },
                    "predicted_paths": [
                        {
                            "path": [_ros_pose(30.0 - 6.0 * k, 0.0, _Q_PI) for k in range(5)],
                            "time_step": {"sec": 1, "nanosec": 0},
                            "confidence": 1.0,
                        }
                    ],
                },
                "shape": {
                    "type": 0,
                    "footprint": {"points": []},
                    "dimensions": {"x": 4.6, "y": 1.9, "z": 1.5},
                },
            }
        ],
    },
    "trajectories": [
        {
            "header": {"stamp": {"sec": 1765533600, "nanosec": 0}, "frame_id": "map"},
            "points": [
                {"time_from_start": {"sec": k, "nanosec": 0}, "pose": _ros_pose(4.0 * k, 0.0, _Q_0)}
                for k in range(5)
            ],
        }
    ],
    "ego": {"length": 4.9, "width": 1.9, "ref_offset": 1.4},
}


def _apollo_point(x: float, theta: float, t: float) -> dict[str, Any]:
    return {"pathPoint": {"x": x, "y": 0.0, "theta": theta}, "relativeTime": t}


APOLLO = {
    "prediction_obstacles": {
        "header": {"timestampSec": 1765533600.0},
        "predictionObstacle": [
            {
                "perceptionObstacle": {
                    "id": 7,
                    "position": {"x": 30.0, "y": 0.0, "z": 0.0},
                    "theta": math.pi,
                    "length": 4.6,
                    "width": 1.9,
                    "type": 5,
                },
                "trajectory": [
                    {
                        "probability": 1.0,
                        "trajectoryPoint": [_apollo_point(30.0 - 6.0 * k, math.pi, k) for k in range(5)],
                    }
                ],
            }
        ],
    },
    "trajectories": [
        {
            "header": {"timestampSec": 1765533600.0},
            "trajectoryPoint": [_apollo_point(4.0 * k, 0.0, k) for k in range(5)],
        }
    ],
    "ego": {"length": 4.9, "width": 1.9, "ref_offset": 1.4},
}

NUPLAN = {
    "agents": [
        {
            "tracked_object_type": "VEHICLE",
            "box": {
                "center": {"x": 30.0, "y": 0.0, "heading": math.pi},
                "length": 4.6,
                "width": 1.9,
                "height": 1.5,
            },
            "metadata": {"timestamp_us": 1630000000000000, "token": "t", "track_id": 3, "track_token": "car"},
            "predictions": [
                {
                    "probability": 1.0,
                    "waypoints": [
                        {
                            "time_point": {"time_us": 1630000000000000 + 1_000_000 * k},
                            "oriented_box": {
                                "center": {"x": 30.0 - 6.0 * k, "y": 0.0, "heading": math.pi},
                                "length": 4.6,
                                "width": 1.9,
                                "height": 1.5,
                            },
                        }
                        for k in range(5)
                    ]
                    + [None],
                }
            ],
        }
    ],
    "ego": {"length": 4.9, "width": 1.9, "ref_offset": 1.4},
    "plans": [{"id": "keep", "time_step": 1.0, "poses": [[4.0 * k, 0.0, 0.0] for k in range(5)]}],
}

COMMONROAD = {
    "scenario_xml": (
        '<commonRoad commonRoadVersion="2020a" benchmarkID="EXAMPLE" timeStepSize="0.1">'
        '<dynamicObstacle id="8"><type>car</type><shape><rectangle><length>4.6</length><width>1.9</width>'
        "</rectangle></shape>"
        "<initialState><position><point><x>30</x><y>0</y></point></position><orientation><exact>3.1416"
        "</exact></orientation><time><exact>0</exact></time></initialState><trajectory>"
        + "".join(
            f"<state><position><point><x>{30 - 0.6 * k:.1f}</x><y>0</y></point></position><orientation>"
            f"<exact>3.1416</exact></orientation><time><exact>{k}</exact></time></state>"
            for k in range(1, 41)
        )
        + "</trajectory></dynamicObstacle></commonRoad>"
    ),
    "ego": {"length": 4.9, "width": 1.9, "ref_offset": 1.4},
    "plans": [{"id": "keep", "time_step": 1.0, "poses": [[4.0 * k, 0.0, 0.0] for k in range(5)]}],
}

#: route -> (summary, body)
EXAMPLES: dict[str, tuple[str, dict[str, Any]]] = {
    "/v1/check": ("an oncoming car, one plan", CHECK),
    "/v1/check/autoware": ("PredictedObjects and a Trajectory", AUTOWARE),
    "/v1/check/apollo": ("PredictionObstacles and an ADCTrajectory", APOLLO),
    "/v1/check/nuplan": ("an Agent with a PredictedTrajectory", NUPLAN),
    "/v1/check/commonroad": ("a scenario with a TrajectoryPrediction", COMMONROAD),
}

__all__ = ["EXAMPLES"]
