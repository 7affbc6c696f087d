"""``POST /v1/check/autoware``: Autoware's messages in, the in-process answer out, 422s at the message
field the conversion refuses (``tests/data/autoware`` holds the samples; ``tests/test_io_autoware.py``
says where each field comes from)."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from server_support import TestClient

from polycheck import check
from polycheck.io.autoware import predicted_objects, trajectory_plans
from polycheck.wire import result_from_response

DATA = Path(__file__).resolve().parents[1] / "data" / "autoware"


@pytest.fixture(scope="module")
def messages() -> tuple[dict[str, Any], dict[str, Any]]:
    objects = yaml.safe_load((DATA / "predicted_objects.yaml").read_text())
    trajectory = yaml.safe_load((DATA / "trajectory.yaml").read_text())
    return objects, trajectory


def faster(trajectory: dict[str, Any], factor: float) -> dict[str, Any]:
    out = copy.deepcopy(trajectory)
    for point in out["points"]:
        point["pose"]["position"]["x"] *= factor
    return out


def post(client: Any, body: dict[str, Any]) -> Any:
    return client.post(
        "/v1/check/autoware", content=json.dumps(body), headers={"content-type": "application/json"}
    )


def test_autoware_messages_get_the_in_process_answer(client: TestClient, messages: Any) -> None:
    objects, trajectory = messages
    trajectories = [trajectory, faster(trajectory, 8 / 3), faster(trajectory, 1 / 3)]
    ego = {"length": 4.9, "width": 1.9, "ref_offset": 1.4}
    for options, scales in (({}, False), ({"probability": True, "detail": True}, True)):
        body = {
            "predicted_objects": objects,
            "trajectories": trajectories,
            "ego": ego,
            "options": options,
            "initial_scales": scales,
        }
        response = post(client, body)
        assert response.status_code == 200, response.text
        pred = predicted_objects(objects, initial_scales=scales).predictions
        plans, _ = trajectory_plans(trajectories, [4.9, 1.9], 1.4)
        want = check(pred, plans, **options)
        got = result_from_response(response.json(), pred.ids, pred.n_modes)
        np.testing.assert_array_equal(got.collides, want.collides)
        np.testing.assert_array_equal(got.first_time, want.first_time)
        np.testing.assert_array_equal(got.actor, want.actor)
        assert [r["plan_id"] for r in response.json()["results"]] == ["0", "1", "2"]
        assert got.collides.any() and not got.collides.all()
        if scales:
            assert np.isfinite(got.probability[got.collides]).all()


@pytest.mark.parametrize(
    ("edit", "loc"),
    [
        (
            lambda b: b["predicted_objects"]["objects"][0]["kinematics"]["predicted_paths"][1].update(
                path=[]
            ),
            ["body", "predicted_objects", "objects", 0, "kinematics", "predicted_paths", 1, "path"],
        ),
        (
            lambda b: b["predicted_objects"]["objects"][2]["shape"].update(type=9),
            ["body", "predicted_objects", "objects", 2, "shape", "type"],
        ),
        (
            lambda b: b["trajectories"][0]["points"][3]["pose"]["orientation"].update(w=0.0, z=0.0),
            ["body", "trajectories", 0, "points", 3, "pose", "orientation"],
        ),
        (
            lambda b: b["predicted_objects"]["objects"][0]["kinematics"]["initial_pose_with_covariance"][
                "covariance"
            ].__setitem__(0, -5.0),
            [
                "body",
                "predicted_objects",
                "objects",
                0,
                "kinematics",
                "initial_pose_with_covariance",
                "covariance",
            ],
        ),
        (lambda b: b.update(trajectories=[]), ["body", "trajectories"]),
        (lambda b: b["options"].update(fit_degree=3), ["body", "options", "fit_degree"]),
    ],
)
def test_refused_fields_are_located_in_the_message(
    client: TestClient, messages: Any, edit: Any, loc: list[Any]
) -> None:
    objects, trajectory = messages
    body = copy.deepcopy(
        {
            "predicted_objects": objects,
            "trajectories": [trajectory],
            "ego": {"length": 4.9, "width": 1.9},
            "options": {},
            "initial_scales": True,
        }
    )
    edit(body)
    response = post(client, body)
    assert response.status_code == 422, response.text
    assert response.json()["detail"][0]["loc"][: len(loc)] == loc, response.json()


def test_the_route_is_documented(client: TestClient) -> None:
    doc = client.get("/openapi.json").json()
    assert "AutowareCheckRequest" in doc["components"]["schemas"]
    assert "/v1/check/autoware" in doc["paths"]


# -- POST /v1/check/apollo -------------------------------------------------------------------------------
APOLLO = Path(__file__).resolve().parents[1] / "data" / "apollo"


def test_apollo_messages_get_the_in_process_answer(client: TestClient) -> None:
    from polycheck.io.apollo import adc_trajectory_plans, prediction_obstacles

    obstacles = json.loads((APOLLO / "prediction_obstacles.json").read_text())
    trajectory = json.loads((APOLLO / "adc_trajectory.json").read_text())
    fast = copy.deepcopy(trajectory)
    for p in fast["trajectoryPoint"]:
        p["pathPoint"]["x"] *= 8 / 3
    body = {
        "prediction_obstacles": obstacles,
        "trajectories": [trajectory, fast],
        "ego": {"length": 4.9, "width": 1.9, "ref_offset": 1.4},
        "options": {"probability": True},
    }
    response = client.post(
        "/v1/check/apollo", content=json.dumps(body), headers={"content-type": "application/json"}
    )
    assert response.status_code == 200, response.text
    pred = prediction_obstacles(obstacles).predictions
    plans, _ = adc_trajectory_plans([trajectory, fast], [4.9, 1.9], 1.4)
    want = check(pred, plans, probability=True)
    got = result_from_response(response.json(), pred.ids, pred.n_modes)
    np.testing.assert_array_equal(got.collides, want.collides)
    np.testing.assert_array_equal(got.first_time, want.first_time)
    np.testing.assert_array_equal(got.probability, want.probability)
    assert response.json()["warnings"] == ["obstacles without trajectories were not checked: 30"]
    broken = copy.deepcopy(body)
    broken["prediction_obstacles"]["predictionObstacle"][0]["trajectory"][1]["trajectoryPoint"][3][
        "relativeTime"
    ] = 0.0
    refused = client.post(
        "/v1/check/apollo", content=json.dumps(broken), headers={"content-type": "application/json"}
    )
    assert refused.status_code == 422
    loc = [
        "body",
        "prediction_obstacles",
        "prediction_obstacle",
        0,
        "trajectory",
        1,
        "trajectory_point",
        3,
        "relative_time",
    ]
    assert refused.json()["detail"][0]["loc"] == loc
