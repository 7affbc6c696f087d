"""``POST /v1/predict`` (the polycheck.routers plug-in) in the real service app; its output is accepted by
``POST /v1/check``."""

from __future__ import annotations

import json
import math
import time
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("polycheck_server.app")

with warnings.catch_warnings():  # starlette 1.x prefers httpx2 for its TestClient; httpx still works
    warnings.filterwarnings("ignore", message="Using `httpx` with `starlette.testclient` is deprecated")
    from fastapi.testclient import TestClient

from polycheck_server.app import create_app
from polycheck_server.settings import Settings

PREDICTION_TIME = 1765533600.0
HEADERS = {"content-type": "application/json"}


@pytest.fixture(scope="module")
def client(tiny_checkpoint: Path) -> Iterator[TestClient]:
    mp = pytest.MonkeyPatch()
    mp.setenv("POLYCHECK_MODEL_CHECKPOINT", str(tiny_checkpoint))
    mp.setenv("POLYCHECK_MODEL_PEDESTRIAN_CHECKPOINT", "")
    app = create_app(Settings(plugins="predict", warmup=False, log_json=True))
    assert "predict" in app.state.plugins
    with TestClient(app) as c:
        deadline = time.monotonic() + 120
        while c.get("/readyz").status_code != 200:
            assert time.monotonic() < deadline, c.get("/readyz").json()
            time.sleep(0.05)
        yield c
    mp.undo()


def _history(
    x0: float, y0: float, yaw: float, speed: float, n: int = 11, step: float = 0.1
) -> dict[str, Any]:
    times = [round(-step * (n - 1 - k), 6) for k in range(n)]
    poses = [[x0 + speed * t * math.cos(yaw), y0 + speed * t * math.sin(yaw), yaw] for t in times]
    return {"times": times, "poses": poses}


def _request() -> dict[str, Any]:
    return {
        "prediction_time": PREDICTION_TIME,
        "actors": [
            {
                "id": "car-1",
                "type": "vehicle",
                "shape": {"type": "box", "length": 4.5, "width": 1.9},
                **_history(30.0, 0.0, math.pi, 8.0),
            },
            {
                "id": "car-2",
                "type": "vehicle",
                "shape": {"type": "box", "length": 4.8, "width": 2.0},
                **_history(10.0, 3.5, 0.0, 10.0, n=16),
            },
            {
                "id": "ped",
                "type": "pedestrian",
                "shape": {"type": "circle", "radius": 0.35},
                **_history(15.0, -6.0, 1.57, 1.3),
            },
            {
                "id": "bike",
                "type": "bicyclist",
                "shape": {"type": "box", "length": 1.8, "width": 0.6},
                **_history(0.0, -3.0, 0.0, 4.0, n=4),
            },
        ],
        "lanes": [[[0.0, 0.0], [100.0, 0.0]]],
    }


def _post(client: TestClient, path: str, body: Any) -> Any:
    content = body if isinstance(body, (str, bytes)) else json.dumps(body)
    return client.post(path, content=content, headers=HEADERS)


def test_readiness_waits_for_the_model(client: TestClient) -> None:
    checks = [getattr(c, "__name__", "") for c in client.app.state.readiness_checks]  # type: ignore[attr-defined]
    assert "model_loaded" in checks
    assert client.get("/readyz").json()["status"] == "ready"


def test_predict_output_is_accepted_by_check(client: TestClient) -> None:
    response = _post(client, "/v1/predict", _request())
    assert response.status_code == 200, response.text
    out = response.json()
    assert out["prediction_time"] == pytest.approx(PREDICTION_TIME)
    assert out["horizon"] == 4.0
    assert [a["id"] for a in out["actors"]] == ["car-1", "car-2", "ped", "bike"]
    assert out["models"]["car-1"].startswith("P2") and out["models"]["bike"].startswith("CV")
    car = out["actors"][0]
    assert len(car["modes"]) == 6 and abs(sum(m["probability"] for m in car["modes"]) - 1) < 1e-9
    assert len(car["modes"][0]["mean"]) == 4 and len(car["modes"][0]["log_scale"]) == 4
    assert car["scale_frame"] == pytest.approx(math.pi)
    assert car["modes"][0]["mean"][0][0] == pytest.approx(30.0, abs=1.0)  # starts near its last position
    assert out["actors"][2]["shape"] == {"type": "circle", "radius": 0.35}
    assert any("lanes" in w for w in out["warnings"])
    check = {
        "prediction_time": out["prediction_time"],
        "horizon": out["horizon"],
        "actors": out["actors"],
        "ego": {"length": 4.5, "width": 1.9},
        "plans": [
            {"id": "straight", "time_step": 0.5, "poses": [[0.5 * k * 5.0, 0.0, 0.0] for k in range(9)]},
            {"id": "away", "time_step": 0.5, "poses": [[-0.5 * k * 5.0, -30.0, math.pi] for k in range(9)]},
        ],
    }
    verdict = _post(client, "/v1/check", check)
    assert verdict.status_code == 200, verdict.text
    results = verdict.json()["results"]
    assert [r["plan_id"] for r in results] == ["straight", "away"]
    assert results[0]["collides"] and not results[1]["collides"]


def test_prediction_time_is_the_latest_history_instant(client: TestClient) -> None:
    body = _request()
    for actor in body["actors"]:
        actor["times"] = [t + 0.05 for t in actor["times"]]
    body["actors"][3]["times"][-1] = 0.0  # ends 0.05 s before the others: extrapolated
    out = _post(client, "/v1/predict", body).json()
    assert out["prediction_time"] == pytest.approx(PREDICTION_TIME + 0.05)


def test_short_history_is_422_at_the_actor(client: TestClient) -> None:
    body = _request()
    body["actors"][1].update(_history(10.0, 3.5, 0.0, 10.0, n=6))
    response = _post(client, "/v1/predict", body)
    assert response.status_code == 422
    detail = response.json()["detail"][0]
    assert detail["loc"] == ["body", "actors", 1, "times"]
    assert "the model needs 1 s" in detail["msg"]


@pytest.mark.parametrize(
    ("mutate", "loc"),
    [
        (lambda b: b["actors"][0]["poses"][3].__setitem__(0, "NaN"), ["body", "actors", 0, "poses", 3, 0]),
        (lambda b: b["actors"][0]["poses"].pop(), ["body", "actors", 0, "poses"]),
        (lambda b: b["actors"][1].__setitem__("id", "car-1"), ["body", "actors"]),
        (lambda b: b["actors"][0].__setitem__("speed", 3.0), ["body", "actors", 0, "speed"]),
        (
            lambda b: b["actors"][0]["times"].__setitem__(2, b["actors"][0]["times"][1]),
            ["body", "actors", 0, "times"],
        ),
        (lambda b: b.__setitem__("prediction_time", True), ["body", "prediction_time"]),
    ],
)
def test_bad_requests_are_422_pointing_at_the_field(client: TestClient, mutate: Any, loc: list[Any]) -> None:
    body = _request()
    mutate(body)
    text = json.dumps(body).replace('"NaN"', "NaN")
    response = _post(client, "/v1/predict", text)
    assert response.status_code == 422, response.text
    assert response.json()["detail"][0]["loc"][: len(loc)] == loc


def test_stale_history_is_422(client: TestClient) -> None:
    body = _request()
    body["actors"][0]["times"] = [t - 0.5 for t in body["actors"][0]["times"]]
    response = _post(client, "/v1/predict", body)
    assert response.status_code == 422
    assert response.json()["detail"][0]["loc"] == ["body", "actors", 0, "times"]


def test_openapi_documents_predict(client: TestClient) -> None:
    spec = client.get("/openapi.json").json()
    assert "/v1/predict" in spec["paths"]
