"""Bad input never gives a 500 and never a dropped request: 4xx with a JSON body naming the field."""

from __future__ import annotations

import copy
import json
from collections.abc import Callable
from typing import Any

import msgpack
import pytest
from polycheck_server.app import create_app
from server_support import PREDICTION_TIME, TestClient, make_settings, mixed_request, post_json, wait_ready

Mutation = Callable[[dict[str, Any]], None]


def _set(path: list[Any], value: Any) -> Mutation:
    def mutate(body: dict[str, Any]) -> None:
        target = body
        for key in path[:-1]:
            target = target[key]
        target[path[-1]] = value

    return mutate


def _delete(path: list[Any]) -> Mutation:
    def mutate(body: dict[str, Any]) -> None:
        target = body
        for key in path[:-1]:
            target = target[key]
        del target[path[-1]]

    return mutate


_PLAN_ID = {"prediction_time": 0, "horizon": 8, "ego": {"length": 1, "width": 1}, "plans": [{"id": "X"}]}
LONE_SURROGATE = json.dumps(_PLAN_ID).replace('"X"', '"\udcff"').encode("utf-8", "surrogatepass")
MODE_WP = ["actors", 0, "modes", 1]
MODE_POLY = ["actors", 0, "modes", 0]
PLAN = ["plans", 0]

#: (name, mutation of the mixed request, expected status, expected loc (prefix of detail[0].loc))
CASES: list[tuple[str, Mutation, int, list[Any]]] = [
    ("bool-as-number", _set([*PLAN, "poses", 3, 1], True), 422, ["body", *PLAN, "poses", 3, 1]),
    ("string-as-number", _set([*MODE_POLY, "mean", 0, 1], "1.5"), 422, ["body", *MODE_POLY, "mean", 0, 1]),
    ("bool-probability", _set([*MODE_POLY, "probability"], False), 422, ["body", *MODE_POLY, "probability"]),
    ("ragged-mean", _set([*MODE_POLY, "mean", 2], [0.0, 0.0]), 422, ["body", *MODE_POLY, "mean"]),
    (
        "degree-9",
        _set([*MODE_POLY, "mean"], [[0.0] * 10] * 3 + [[1.0] + [0.0] * 9]),
        422,
        ["body", *MODE_POLY, "mean", 0],
    ),
    ("three-mean-rows", _set([*MODE_POLY, "mean"], [[0.0], [0.0], [1.0]]), 422, ["body", *MODE_POLY, "mean"]),
    (
        "three-log-scale-rows",
        _set([*MODE_POLY, "log_scale"], [[0.0], [0.0], [0.0]]),
        422,
        ["body", *MODE_POLY, "log_scale"],
    ),
    (
        "scale-above-1e6-m",  # b = exp(30) m: the probability integrals would overflow (bounded-work issue)
        _set([*MODE_POLY, "log_scale"], [[30.0], [0.0]]),
        422,
        ["body", *MODE_POLY, "log_scale"],
    ),
    (
        "scale-below-1e-30-m",
        _set([*MODE_POLY, "log_scale"], [[0.0, 0.0], [-49.0, -40.0]]),
        422,
        ["body", *MODE_POLY, "log_scale"],
    ),
    (
        "times-all-after-the-horizon",  # nothing checked: not a "collides: false" (bounded-work issue)
        _set(["options", "times"], [8.5, 9.0]),
        422,
        ["body", "options", "times"],
    ),
    ("plan-ends-before-t0", _set(["plan_start_time"], PREDICTION_TIME - 100.0), 422, ["body", "plans", 0]),
    ("probability-above-1", _set([*MODE_POLY, "probability"], 1.5), 422, ["body", *MODE_POLY, "probability"]),
    ("probability-below-0", _set([*MODE_WP, "probability"], -0.1), 422, ["body", *MODE_WP, "probability"]),
    ("probabilities-sum-above-1", _set([*MODE_WP, "probability"], 0.9), 422, ["body", "actors", 0, "modes"]),
    (
        "times-poses-mismatch",
        _set(["actors", 1, "modes", 0, "times"], [0.0, 1.0, 2.0]),
        422,
        ["body", "actors", 1, "modes", 0, "times"],
    ),
    (
        "scales-poses-mismatch",
        _set([*MODE_WP, "scales"], [[0.3, 0.3]] * 5),
        422,
        ["body", *MODE_WP, "scales"],
    ),
    ("pose-of-two", _set([*PLAN, "poses", 0], [0.0, 0.0]), 422, ["body", *PLAN, "poses", 0, 2]),
    (
        "non-increasing-plan-times",
        _set(["plans", 3, "times"], [0.0, 0.5, 0.5, 3.0, 5.0]),
        422,
        ["body", "plans", 3, "times"],
    ),
    (
        "non-increasing-mode-times",
        _set(["actors", 1, "modes", 0, "times"], [0.0, 2.0, 1.0, 4.0, 6.0]),
        422,
        ["body", "actors", 1, "modes", 0, "times"],
    ),
    (
        "non-increasing-options-times",
        _set(["options", "times"], [0.1, 0.3, 0.2]),
        422,
        ["body", "options", "times"],
    ),
    ("time-step-and-times", _set([*PLAN, "times"], [0.1 * k for k in range(81)]), 422, ["body", *PLAN]),
    ("no-clock", _delete([*PLAN, "time_step"]), 422, ["body", *PLAN]),
    ("zero-time-step", _set([*PLAN, "time_step"], 0.0), 422, ["body", *PLAN, "time_step"]),
    (
        "negative-length",
        _set(["actors", 0, "shape", "length"], -4.8),
        422,
        ["body", "actors", 0, "shape", "length"],
    ),
    ("unknown-shape", _set(["actors", 0, "shape", "type"], "blob"), 422, ["body", "actors", 0, "shape"]),
    (
        "non-convex-polygon",
        _set(["actors", 2, "shape", "points"], [[0, 0], [2, 0], [1, 0.2], [2, 2], [0, 2]]),
        422,
        ["body", "actors", 2, "shape", "points"],
    ),
    (
        "self-intersecting-static",
        _set(["static_obstacles", 0, "polygon"], [[0, 0], [2, 2], [2, 0], [0, 2]]),
        422,
        ["body", "static_obstacles", 0, "polygon"],
    ),
    (
        "unknown-field",
        _set([*MODE_POLY, "log_scales"], [[0.0], [0.0]]),
        422,
        ["body", *MODE_POLY, "log_scales"],
    ),
    ("missing-ego", _delete(["ego"]), 422, ["body", "ego"]),
    ("no-plans", _set(["plans"], []), 422, ["body", "plans"]),
    ("duplicate-plan-id", _set(["plans", 1, "id"], "fast"), 422, ["body", "plans", 1, "id"]),
    ("duplicate-actor-id", _set(["actors", 1, "id"], "17"), 422, ["body", "actors", 1, "id"]),
    ("numeric-id", _set(["actors", 0, "id"], 17), 422, ["body", "actors", 0, "id"]),
    ("horizon-too-long", _set(["horizon"], 1e6), 422, ["body", "horizon"]),
    ("coordinate-too-large", _set([*PLAN, "poses", 0, 0], 1e300), 422, ["body", *PLAN, "poses", 0, 0]),
    ("plan-after-horizon", _set(["plan_start_time"], 1765533600.0 + 9.0), 422, ["body", "plan_start_time"]),
    ("confidence-above-1", _set(["options", "confidence"], 1.0), 422, ["body", "options", "confidence"]),
    (
        "confidence-without-scales",
        _set(["options", "confidence"], 0.9),
        422,
        ["body", "options", "confidence"],
    ),
    ("fit-degree-9", _set(["options", "fit_degree"], 9), 422, ["body", "options", "fit_degree"]),
    ("fit-degree-float", _set(["options", "fit_degree"], 2.0), 422, ["body", "options", "fit_degree"]),
    ("fit-would-extrapolate", _set(["options", "fit_degree"], 3), 422, ["body", *MODE_WP, "poses"]),
    ("detail-as-int", _set(["options", "detail"], 1), 422, ["body", "options", "detail"]),
    (
        "heading-below-the-floor",  # (s, c) = (0, 1 - 2 tau): a box's heading undefined at t = 4 s
        _set([*MODE_POLY, "mean"], [[40.0, -48.0], [0.5, 0.0], [0.0, 0.0], [1.0, -2.0]]),
        422,
        ["body", *MODE_POLY, "mean"],
    ),
]


@pytest.mark.parametrize(("mutation", "status", "loc"), [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_field(client: TestClient, mutation: Mutation, status: int, loc: list[Any]) -> None:
    body = copy.deepcopy(mixed_request())
    mutation(body)
    response = post_json(client, "/v1/check", body)
    assert response.status_code == status, response.text
    payload = response.json()
    assert payload["detail"], payload
    assert payload["detail"][0]["loc"][: len(loc)] == loc, payload
    assert set(payload) == {"error", "message", "detail", "request_id"}
    assert payload["request_id"] == response.headers["x-request-id"]


@pytest.mark.parametrize("literal", ["NaN", "Infinity", "-Infinity", "1e999"])
def test_non_finite_numbers_are_422_not_500(client: TestClient, literal: str) -> None:
    text = json.dumps(mixed_request()).replace('"horizon": 8.0', f'"horizon": {literal}', 1)
    response = post_json(client, "/v1/check", text)
    assert response.status_code == 422, response.text
    assert response.json()["detail"][0]["loc"] == ["body", "horizon"]
    nested = json.dumps(mixed_request()).replace(
        "[40.0, -48.0, 0.0, 0.0]", f"[{literal}, -48.0, 0.0, 0.0]", 1
    )
    response = post_json(client, "/v1/check", nested)
    assert response.status_code == 422, response.text
    assert response.json()["detail"][0]["loc"] == ["body", "actors", 0, "modes", 0, "mean", 0, 0]


def test_nan_in_msgpack_is_422(client: TestClient) -> None:
    body = mixed_request()
    body["plans"][0]["poses"][5][2] = float("nan")
    response = client.post(
        "/v1/check", content=msgpack.packb(body), headers={"content-type": "application/msgpack"}
    )
    assert response.status_code == 422, response.text
    assert response.json()["detail"][0]["loc"] == ["body", "plans", 0, "poses", 5, 2]


def test_many_errors_are_capped(client: TestClient) -> None:
    body = mixed_request()
    text = json.dumps(body).replace(", 0.0]", ", NaN]")
    response = post_json(client, "/v1/check", text)
    assert response.status_code == 422
    payload = response.json()
    assert len(payload["detail"]) == 20 and "more" in payload["message"]


@pytest.mark.parametrize(
    ("content", "content_type"),
    [
        (b'{"prediction_time": 1', "application/json"),
        (b"", "application/json"),
        (b"\xff\xfe\x00{}", "application/json"),
        (
            LONE_SURROGATE,
            "application/json",
        ),
        (b'{"options": ' + b"[" * 5000 + b"]" * 5000 + b"}", "application/json"),
        (b"\xc1\xc1", "application/msgpack"),
        (b"\x91" * 5000 + b"\xc0", "application/msgpack"),
        (msgpack.packb({"a": 1}) + b"\x00", "application/msgpack"),
    ],
    ids=[
        "truncated-json",
        "empty",
        "not-utf8",
        "lone-surrogate",
        "deep-json",
        "bad-msgpack",
        "deep-msgpack",
        "msgpack-trailing",
    ],
)
def test_malformed_body_is_400(client: TestClient, content: bytes, content_type: str) -> None:
    response = client.post("/v1/check", content=content, headers={"content-type": content_type})
    assert response.status_code == 400, response.text
    payload = response.json()
    assert payload["error"] == "invalid_body" and payload["detail"][0]["loc"] == ["body"]


def test_msgpack_with_non_string_keys_is_4xx(client: TestClient) -> None:
    response = client.post(
        "/v1/check",
        content=msgpack.packb({1: 2}, strict_types=False),
        headers={"content-type": "application/msgpack"},
    )
    assert response.status_code == 400, response.text
    response = client.post(
        "/v1/check", content=msgpack.packb([1, 2]), headers={"content-type": "application/msgpack"}
    )
    assert response.status_code == 422 and response.json()["detail"][0]["loc"] == ["body"]


@pytest.mark.parametrize(
    "content_type",
    [None, "text/plain", "application/xml", "application/json; charset=latin-1", "multipart/form-data"],
)
def test_unsupported_media_type_is_415(client: TestClient, content_type: str | None) -> None:
    headers = {} if content_type is None else {"content-type": content_type}
    response = client.post("/v1/check", content=json.dumps(mixed_request()), headers=headers)
    assert response.status_code == 415, response.text
    assert response.json()["error"] == "unsupported_media_type"


def test_unacceptable_accept_is_406(client: TestClient) -> None:
    response = post_json(client, "/v1/check", mixed_request(), accept="text/html")
    assert response.status_code == 406 and response.json()["error"] == "not_acceptable"


def test_body_over_limit_is_413() -> None:
    with TestClient(create_app(make_settings(max_body_bytes=4096, warmup=False))) as small:
        response = post_json(small, "/v1/check", mixed_request())
        assert response.status_code == 413, response.text
        assert response.json()["error"] == "body_too_large"

        def chunks() -> Any:  # no Content-Length: the limit applies while streaming
            data = json.dumps(mixed_request()).encode()
            for i in range(0, len(data), 1000):
                yield data[i : i + 1000]

        response = small.post("/v1/check", content=chunks(), headers={"content-type": "application/json"})
        assert response.status_code == 413, response.text


def test_work_over_budget_is_413() -> None:
    with TestClient(create_app(make_settings(max_work=1000))) as small:
        wait_ready(small)
        response = post_json(small, "/v1/check", mixed_request())
        assert response.status_code == 413, response.text
        payload = response.json()
        assert payload["error"] == "work_budget_exceeded" and "POLYCHECK_MAX_WORK" in payload["message"]
        assert "8 plans × (5 actor modes + 1 static pieces) × 80 steps" in payload["message"]


def test_fit_over_budget_is_413() -> None:
    with TestClient(create_app(make_settings(max_fit_work=50, warmup=False))) as small:
        body = {
            "actors": [
                {
                    "id": "a",
                    "shape": {"type": "box", "length": 4.0, "width": 2.0},
                    "modes": [
                        {"probability": 1.0, "time_step": 0.1, "poses": [[k, 0.0, 0.0] for k in range(30)]}
                    ],
                }
            ]
        }
        response = post_json(small, "/v1/fit", body)
        assert response.status_code == 413, response.text
        assert response.json()["error"] == "fit_budget_exceeded"


def test_fit_bad_input(client: TestClient) -> None:
    body = {
        "degree": 3,
        "actors": [
            {
                "id": "a",
                "shape": {"type": "box", "length": 4.0, "width": 2.0},
                "modes": [{"probability": 1.0, "time_step": 0.1, "poses": [[0.0, 0.0, 0.0]] * 3}],
            }
        ],
    }
    response = post_json(client, "/v1/fit", body)
    assert response.status_code == 422, response.text
    assert response.json()["detail"][0]["loc"][:5] == ["body", "actors", 0, "modes", 0]
    body["actors"][0]["modes"][0]["mean"] = [[0.0], [0.0], [0.0], [1.0]]
    assert post_json(client, "/v1/fit", body).status_code == 422
