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

import msgpack
import numpy as np
import pytest

pytest.importorskip("polycheck_server.app")

with warnings.catch_warnings():  # starlette 1.x prefers httpx2 for its TestClient; httpx still works
    warnings.filterwarnings("ignore", message="Using `httpx` with `starlette.testclient` is deprecated")
    from fastapi.testclient import TestClient

from polycheck_server.app import create_app
from polycheck_server.settings import Settings

PREDICTION_TIME = 1765533600.0
HEADERS = {"content-type": "application/json"}
#: The budget of the test service (small, so that requests over it stay cheap).
MAX_ACTORS = 40
MAX_SAMPLES = 1500


@pytest.fixture(scope="module")
def client(tiny_checkpoint: Path) -> Iterator[TestClient]:
    mp = pytest.MonkeyPatch()
    mp.setenv("POLYCHECK_MODEL_CHECKPOINT", str(tiny_checkpoint))
    mp.setenv("POLYCHECK_MODEL_PEDESTRIAN_CHECKPOINT", "")
    mp.setenv("POLYCHECK_MODEL_MAX_ACTORS", str(MAX_ACTORS))
    mp.setenv("POLYCHECK_MODEL_MAX_HISTORY_SAMPLES", str(MAX_SAMPLES))
    # warm-up off: the first /v1/check loads the kernels inside the request, past the default deadline
    app = create_app(Settings(plugins="predict", warmup=False, log_json=True, request_timeout_s=300))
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


def test_a_tiny_time_step_is_422_at_the_times(client: TestClient) -> None:
    # the last two samples 1.4e-17 s apart, extrapolated over 0.05 s: coefficients of 2e24 m before
    body = _request()
    for actor in body["actors"]:
        actor["times"] = [t + 0.05 for t in actor["times"]]
    car = body["actors"][1]
    car["times"][-1] = 0.0
    car["times"][-2] = -1.4e-17
    response = _post(client, "/v1/predict", body)
    assert response.status_code == 422, response.text
    detail = response.json()["detail"][0]
    assert detail["loc"] == ["body", "actors", 1, "times"]
    assert "times[15]" in detail["msg"] and "at least 0.001 s" in detail["msg"]
    car["times"] = [round(-0.001 * (len(car["times"]) - 1 - k), 6) for k in range(len(car["times"]))]
    car["times"] = [-1.0, *car["times"][1:]]  # a 1 kHz clock's rounded steps (0.000999...) are fine
    assert _post(client, "/v1/predict", body).status_code == 200


def test_requests_over_the_budget_are_413_before_any_work(
    client: TestClient, monkeypatch: pytest.MonkeyPatch
) -> None:
    from polycheck_model import serving

    def _no_work(*args: Any) -> Any:
        raise AssertionError("the budget is checked before the histories are converted")

    template = _request()["actors"][0]
    too_many = {
        "prediction_time": PREDICTION_TIME,
        "actors": [{**template, "id": f"car-{i}"} for i in range(MAX_ACTORS + 1)],
    }
    long = dict(template, **_history(30.0, 0.0, math.pi, 8.0, n=MAX_SAMPLES // 30 + 1))
    too_long = {"prediction_time": PREDICTION_TIME, "actors": [{**long, "id": f"car-{i}"} for i in range(30)]}
    with monkeypatch.context() as mp:
        mp.setattr(serving, "_history", _no_work)
        for body, term in ((too_many, "POLYCHECK_MODEL_MAX_ACTORS"), (too_long, "MAX_HISTORY_SAMPLES")):
            response = _post(client, "/v1/predict", body)
            assert response.status_code == 413, response.text
            out = response.json()
            assert out["error"] == "predict_budget_exceeded" and term in out["message"]
            assert (
                out["detail"][0]["loc"] == ["body", "actors"] and out["detail"][0]["type"] == "predict_budget"
            )
    too_many["actors"] = too_many["actors"][:MAX_ACTORS]  # at the limit
    assert _post(client, "/v1/predict", too_many).status_code == 200


@pytest.mark.parametrize("index", [1, 3])  # the model (car-2) and the constant-velocity fallback (bike)
def test_a_prediction_check_would_refuse_is_422_naming_the_actor(client: TestClient, index: int) -> None:
    # a 1e6 m jump in the last 1 ms, extrapolated over 0.1 s: valid fields, an absurd history
    body = _request()
    actor = body["actors"][index]
    actor["times"] = [round(t - 0.1, 6) for t in actor["times"]] + [round(actor["times"][-1] - 0.099, 6)]
    actor["poses"].append([actor["poses"][-1][0] + 1e6, actor["poses"][-1][1], actor["poses"][-1][2]])
    response = _post(client, "/v1/predict", body)
    assert response.status_code == 422, response.text
    detail = response.json()["detail"][0]
    assert detail["loc"] == ["body", "actors", index] and detail["type"] == "prediction_out_of_range"


def _random_actor(rng: np.random.Generator, i: int, wild: bool) -> dict[str, Any]:
    """A valid history: 2-40 samples, steps from 1 ms to 0.3 s, ends up to 0.15 s early, anywhere in the
    schema's range, any heading (turning, crossing +-pi); ``wild``: may jump up to 1e6 m between samples."""
    kind = str(rng.choice(["vehicle", "vehicle", "pedestrian", "bicyclist", "other"]))
    shape = [
        {"type": "box", "length": float(rng.uniform(0.5, 12)), "width": float(rng.uniform(0.3, 3))},
        {"type": "circle", "radius": float(rng.uniform(0.2, 2))},
        {"type": "polygon", "points": [[1.0, 0.0], [-1.0, 0.8], [-1.0, -0.8]]},
    ][int(rng.integers(0, 3))]
    n = int(rng.integers(2, 41))
    span = float(rng.uniform(1.02, 2.5))  # >= the model's 1 s (the fallback needs 0.2 s)
    steps = rng.uniform(0.001, 1.0, n - 1)
    times = np.concatenate([[0.0], np.cumsum(np.maximum(steps / steps.sum() * span, 0.00101))])
    times = times - times[-1] - float(rng.uniform(0, 0.15)) * (rng.random() < 0.4)
    centre = rng.choice([0.0, 5e3, -9.9e6, 9.9e6]) + rng.uniform(-200, 200, 2)
    heading = rng.uniform(-np.pi, np.pi) + rng.choice([0.0, 9.9e3, -9.9e3]) * (rng.random() < 0.1)
    turn, speed = rng.normal(0, 0.5), rng.uniform(0, 40)
    yaw = heading + turn * times
    xy = centre + speed * times[:, None] * np.stack([np.cos(yaw), np.sin(yaw)], axis=1)
    xy += rng.normal(0, 0.05, xy.shape)
    if wild and rng.random() < 0.5:
        xy[int(rng.integers(1, n)) :] += rng.uniform(-1e6, 1e6, 2)
        xy = np.clip(xy, -9.999e6, 9.999e6)  # still within the schema's coordinates
    poses = np.concatenate([xy, yaw[:, None]], axis=1)
    return {"id": f"a{i}", "type": kind, "shape": shape, "times": times.tolist(), "poses": poses.tolist()}


def test_random_valid_histories_predict_what_check_accepts(client: TestClient) -> None:
    from polycheck_server import convert, schema

    rng = np.random.default_rng(2026)
    answered = 0
    for trial in range(40):
        wild = trial % 4 == 3
        actors = [_random_actor(rng, i, wild) for i in range(int(rng.integers(1, 13)))]
        body = {"prediction_time": PREDICTION_TIME, "actors": actors}
        response = _post(client, "/v1/predict", body)
        if wild and response.status_code == 422:  # allowed: naming the actor whose history it cannot use
            detail = response.json()["detail"][0]
            assert detail["type"] == "prediction_out_of_range", response.text
            assert detail["loc"][:2] == ["body", "actors"] and isinstance(detail["loc"][2], int)
            continue
        assert response.status_code == 200, response.text
        answered += 1
        out = response.json()
        check = schema.CheckRequest.model_validate_json(
            json.dumps(
                {
                    "prediction_time": out["prediction_time"],
                    "horizon": out["horizon"],
                    "actors": out["actors"],
                    "ego": {"length": 4.5, "width": 1.9},
                    "plans": [{"id": "p", "time_step": 0.5, "poses": [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]}],
                }
            )
        )
        pred = convert.predictions(check, [])  # what /v1/check builds (raises where it would 422)
        assert pred.n_actors == len(actors) and pred.ids == tuple(a["id"] for a in actors)
        if trial == 0:  # msgpack carries the same answer
            packed = client.post(
                "/v1/predict", content=json.dumps(body), headers={**HEADERS, "accept": "application/msgpack"}
            )
            assert msgpack.unpackb(packed.content)["actors"] == out["actors"]
    assert answered >= 30  # every tame scene is answered (the wild ones may be refused)


def test_every_openapi_reference_resolves(client: TestClient) -> None:
    """With the plug-in loaded: ``PredictRequest`` (a raw body) was referenced but never defined."""
    spec = client.get("/openapi.json").json()
    components = spec["components"]["schemas"]
    refs: set[str] = set()

    def walk(node: Any) -> None:
        if isinstance(node, dict):
            ref = node.get("$ref")
            if isinstance(ref, str):
                refs.add(ref)
            for value in node.values():
                walk(value)
        elif isinstance(node, list):
            for value in node:
                walk(value)

    walk(spec)
    assert "#/components/schemas/PredictRequest" in refs
    missing = sorted(r for r in refs if r.removeprefix("#/components/schemas/") not in components)
    assert missing == []


def test_a_lane_model_reads_the_lanes_and_says_when_it_has_none(tiny_lane_checkpoint: Path) -> None:
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("POLYCHECK_MODEL_CHECKPOINT", str(tiny_lane_checkpoint))
        mp.setenv("POLYCHECK_MODEL_PEDESTRIAN_CHECKPOINT", "")
        mp.setenv("POLYCHECK_MODEL_MAX_LANE_POINTS", "50")
        mp.setenv("POLYCHECK_MODEL_MAX_LANE_WORK", "100")
        app = create_app(Settings(plugins="predict", warmup=False, request_timeout_s=300))
        with TestClient(app) as lane_client:
            deadline = time.monotonic() + 120
            while lane_client.get("/readyz").status_code != 200:
                assert time.monotonic() < deadline
                time.sleep(0.05)
            body = _request()
            body["lanes"] = [[[-100.0, 3.5], [100.0, 3.5]], [[100.0, 0.0], [-100.0, 0.0]]]
            with_lanes = _post(lane_client, "/v1/predict", body).json()
            assert not any("lanes" in w for w in with_lanes["warnings"]), with_lanes["warnings"]
            body.pop("lanes")
            without = _post(lane_client, "/v1/predict", body).json()
            assert any("no lanes were given" in w for w in without["warnings"])
            a = np.array(with_lanes["actors"][0]["modes"][0]["mean"])
            b = np.array(without["actors"][0]["modes"][0]["mean"])
            assert np.abs(a - b).max() > 1e-6  # the lanes reach the network
            for count, term in ((51, "MAX_LANE_POINTS"), (26, "MAX_LANE_WORK")):  # 4 actors x 26 > 100
                body["lanes"] = [[[float(k), 0.0] for k in range(count)]]
                over = _post(lane_client, "/v1/predict", body)
                assert over.status_code == 413 and term in over.json()["message"]
                assert over.json()["detail"][0]["loc"] == ["body", "lanes"]
