"""``POST /v1/check/autoware``: Autoware's messages in, the in-process answer out, 422s at the message
field the conversion refuses (``tests/data/autoware`` holds the samples; ``tests/test_io_autoware.py``
says where each field comes from)."""

from __future__ import annotations

import copy
import json
import math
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


# -- POST /v1/check/nuplan and /v1/check/commonroad ----------------------------------------------------------
SAMPLE = Path(__file__).resolve().parents[2] / "data" / "sample" / "commonroad" / "ngsim" / "US101"


def _plans_body(x0: float, y0: float, speeds: list[float]) -> list[dict[str, Any]]:
    t = np.linspace(0.0, 1.2, 13)
    return [
        {"id": f"v{v:g}", "times": t.tolist(), "poses": [[x0 + v * s, y0, 0.0] for s in t]} for v in speeds
    ]


def test_commonroad_scenarios_get_the_in_process_answer(client: TestClient) -> None:
    import gzip

    from polycheck import EgoPlans
    from polycheck.io.commonroad_predictions import commonroad_predictions

    path = SAMPLE / "USA_US101-1_1_S-1.xml.gz"
    plans = _plans_body(-5.0, 2.8, [30.0]) + _plans_body(-5.0, 60.0, [5.0])  # behind it, fast; far away
    body = {
        "scenario_xml": gzip.open(path).read().decode(),
        "ego": {"length": 4.5, "width": 1.8},
        "plans": plans,
    }
    response = client.post(
        "/v1/check/commonroad", content=json.dumps(body), headers={"content-type": "application/json"}
    )
    assert response.status_code == 200, response.text
    t = np.linspace(0.0, 1.2, 13)
    poses = np.array([p["poses"] for p in plans])
    want = check(commonroad_predictions(path).predictions, EgoPlans.from_waypoints(t, poses, [4.5, 1.8]))
    results = response.json()["results"]
    assert [r["plan_id"] for r in results] == ["v30", "v5"]
    assert [r["collides"] for r in results] == want.collides.tolist() == [True, False]
    text = body["scenario_xml"]
    at = text.index("<x>", text.index("<occupancy>"))  # the first point of the first occupancy
    bad = dict(body, scenario_xml=text[:at] + "<x>oops" + text[text.index("</x>", at) :])
    refused = client.post(
        "/v1/check/commonroad", content=json.dumps(bad), headers={"content-type": "application/json"}
    )
    assert refused.status_code == 422 and refused.json()["detail"][0]["loc"] == ["body", "scenario_xml"]
    assert "occupancy[0].shape.polygon[0].point[0].x" in refused.json()["detail"][0]["msg"]


def test_nuplan_agents_get_the_in_process_answer(client: TestClient) -> None:
    from polycheck import EgoPlans
    from polycheck.io.nuplan import nuplan_agents

    t0 = 1_630_000_000_000_000
    waypoints = [
        {
            "time_point": {"time_us": t0 + 100_000 * k},
            "oriented_box": {
                "center": {"x": 20.0 - 5.0 * 0.1 * k, "y": 0.0, "heading": math.pi},
                "length": 4.6,
                "width": 1.9,
                "height": 1.5,
            },
        }
        for k in range(13)
    ]
    agent = {
        "tracked_object_type": "VEHICLE",
        "box": {
            "center": {"x": 20.0, "y": 0.0, "heading": math.pi},
            "length": 4.6,
            "width": 1.9,
            "height": 1.5,
        },
        "metadata": {"timestamp_us": t0, "token": "a", "track_id": 1, "track_token": "car"},
        "predictions": [{"probability": 1.0, "waypoints": [*waypoints, None, None]}],
    }
    plans = _plans_body(0.0, 0.0, [8.0, 0.0]) + _plans_body(0.0, 6.0, [8.0])
    plans[2]["id"] = "beside"
    body = {
        "agents": [agent],
        "ego": {"length": 4.5, "width": 1.8},
        "plans": plans,
        "options": {"detail": True},
    }
    response = client.post(
        "/v1/check/nuplan", content=json.dumps(body), headers={"content-type": "application/json"}
    )
    assert response.status_code == 200, response.text
    t = np.linspace(0.0, 1.2, 13)
    want = check(
        nuplan_agents([agent]).predictions,
        EgoPlans.from_waypoints(t, np.array([p["poses"] for p in plans]), [4.5, 1.8]),
    )
    results = response.json()["results"]
    assert [r["collides"] for r in results] == want.collides.tolist() == [True, False, False]
    assert results[0]["actor_id"] == "car" and results[0]["hits"][0]["mode"] == 0
    agent["predictions"][0]["waypoints"] = [waypoints[0], None]
    refused = client.post(
        "/v1/check/nuplan", content=json.dumps(body), headers={"content-type": "application/json"}
    )
    assert refused.status_code == 422
    assert refused.json()["detail"][0]["loc"] == ["body", "agents", 0, "predictions", 0, "waypoints"]


def test_every_openapi_example_is_answered(client: TestClient) -> None:
    """The examples the /docs page shows (polycheck_server.examples) are valid bodies: each gets a 200
    with a verdict per plan, the first plan colliding with the oncoming car."""
    from polycheck_server.examples import EXAMPLES

    doc = client.get("/openapi.json").json()
    for route, (_, body) in EXAMPLES.items():
        shown = doc["paths"][route]["post"]["requestBody"]["content"]["application/json"]["examples"]
        assert shown["example"]["value"] == json.loads(json.dumps(body))
        response = client.post(route, content=json.dumps(body), headers={"content-type": "application/json"})
        assert response.status_code == 200, (route, response.text)
        assert response.json()["results"][0]["collides"], route
