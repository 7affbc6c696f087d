"""The array-native body (``application/vnd.polycheck.arrays+msgpack``): the JSON body's answers, the JSON
body's 4xx semantics, never a 500.

Every answer is held to the JSON body's on the same library objects (``polycheck.wire.check_request`` /
``arrays_check_request``), and to in-process ``check``.
"""

from __future__ import annotations

import copy
import json
import math
import time
from typing import Any

import httpx
import msgpack
import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from polycheck_server import convert, schema
from server_support import PAYLOADS, TestClient

from polycheck import wire
from polycheck.checking import check
from polycheck.plans import EgoPlans
from polycheck.predictions import Predictions
from polycheck.shapes import Circle, Polygon
from polycheck.static import StaticObstacles

ARRAYS = wire.ARRAYS_MEDIA_TYPE


def post_arrays(client: Any, body: dict[str, Any] | bytes, path: str = "/v1/check") -> httpx.Response:
    data = body if isinstance(body, bytes) else msgpack.packb(body, use_bin_type=True)
    return client.post(path, content=data, headers={"content-type": ARRAYS, "accept": "application/json"})


def post_json(client: Any, body: dict[str, Any]) -> httpx.Response:
    return client.post("/v1/check", content=json.dumps(body), headers={"content-type": "application/json"})


@pytest.fixture(scope="module")
def s1_objects() -> tuple[dict[str, Any], Predictions, EgoPlans]:
    """The S1 benchmark payload and the library objects the service builds from it."""
    body = json.loads((PAYLOADS / "s1.json").read_bytes())
    inputs = convert.check_inputs(schema.CheckRequest.model_validate(body))
    return body, inputs.predictions, inputs.plans


def s1_arrays(s1: tuple[dict[str, Any], Predictions, EgoPlans], **options: Any) -> dict[str, Any]:
    body, pred, plans = s1
    return wire.arrays_check_request(
        pred,
        plans,
        prediction_time=body["prediction_time"],
        plan_ids=[p["id"] for p in body["plans"]],
        **{**body.get("options", {}), **options},
    )


def test_s1_arrays_answer_equals_json(client: TestClient, s1_objects: Any) -> None:
    body = s1_objects[0]
    for options in ({}, {"detail": True, "clearance": True}, {"times": list(np.arange(1, 81) / 10)}):
        as_json = post_json(client, {**body, "options": {**body.get("options", {}), **options}})
        as_arrays = post_arrays(client, s1_arrays(s1_objects, **options))
        assert as_json.status_code == as_arrays.status_code == 200, as_arrays.text
        assert as_arrays.json()["results"] == as_json.json()["results"]
        assert sum(r["collides"] for r in as_arrays.json()["results"]) > 0  # the payload has contacts


def test_s1_over_a_live_server_equals_in_process(live_server: Any, s1_objects: Any) -> None:
    body, pred, plans = s1_objects
    with httpx.Client(base_url=live_server.url, timeout=60.0) as http:
        response = post_arrays(http, s1_arrays(s1_objects))
    assert response.status_code == 200, response.text
    local = check(pred, plans, **body.get("options", {}))
    got = wire.result_from_response(response.json(), pred.ids)
    np.testing.assert_array_equal(got.collides, local.collides)
    np.testing.assert_array_equal(got.first_time, local.first_time)
    np.testing.assert_array_equal(got.actor, local.actor)
    np.testing.assert_array_equal(
        got.clearance, np.where(np.isfinite(local.clearance), local.clearance, np.inf)
    )


def waypoint_scene() -> tuple[Predictions, EgoPlans, StaticObstacles]:
    """Waypoint actors with scales (a disc, a polygon, a box) and waypoint plans of three lengths."""
    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 6.0, 13)
    poses = np.zeros((3, 2, 13, 3))
    for a in range(3):
        for m in range(2):
            poses[a, m, :, 0] = 10.0 + 4 * a + (2.0 + m) * t
            poses[a, m, :, 1] = rng.uniform(-1.0, 1.0) + 0.3 * m * t
            poses[a, m, :, 2] = 0.05 * m
    scales = np.full((3, 2, 13, 2), 0.3) + 0.05 * t[None, None, :, None]
    shapes = [Circle(0.5), Polygon(np.array([[1.0, 0.0], [-1.0, 0.8], [-1.0, -0.8]])), None]
    pred = Predictions.from_waypoints(
        t,
        poses,
        [[0.6, 0.4], [0.5, 0.5], [1.0, 0.0]],
        [[1.0, 1.0], [2.0, 1.6], [4.0, 1.8]],
        scales,
        ids=["disc", "tri", "car"],
        shapes=shapes,
    )
    ego_t = np.linspace(0.0, 5.0, 11)
    ego = np.full((4, 11, 3), np.nan)
    for p, (n, v) in enumerate(((11, 6.0), (7, 9.0), (11, 0.0), (4, 3.0))):
        ego[p, :n, 0] = v * ego_t[:n]
        ego[p, :n, 1] = 0.2 * p
        ego[p, :n, 2] = 0.0
    plans = EgoPlans.from_waypoints(ego_t, ego, [4.5, 1.9], 1.2)
    static = StaticObstacles([shapely.box(30.0, -2.0, 31.0, 2.0)], ["wall"])
    return pred, plans, static


def test_waypoints_ragged_plans_static_and_probability_equal_json_and_in_process(client: TestClient) -> None:
    pred, plans, static = waypoint_scene()
    options = {"probability": True, "detail": True, "confidence": 0.9}
    wall = [{"id": "wall", "polygon": [[30.0, -2.0], [31.0, -2.0], [31.0, 2.0], [30.0, 2.0]]}]
    body_json = wire.check_request(pred, plans, **options)
    body_arrays = wire.arrays_check_request(pred, plans, **options)
    body_json["static_obstacles"] = body_arrays["static_obstacles"] = wall
    assert np.isnan(np.frombuffer(body_arrays["plans"]["poses"]["data"])).any()  # NaN padding travels
    a, j = post_arrays(client, body_arrays), post_json(client, body_json)
    assert a.status_code == j.status_code == 200, a.text
    assert a.json()["results"] == j.json()["results"]
    local = check(pred, plans, static=static, **options)
    got = wire.result_from_response(a.json(), pred.ids, pred.n_modes)
    np.testing.assert_array_equal(got.collides, local.collides)
    np.testing.assert_array_equal(got.first_time, local.first_time)
    np.testing.assert_allclose(got.probability, local.probability, rtol=0, atol=0)
    assert got.collides.any() and not got.collides.all()


def test_polynomial_plans_and_no_actors(client: TestClient) -> None:
    mean = np.zeros((2, 4, 2))
    mean[:, 0, 1] = [20.0, 40.0]
    mean[:, 3, 0] = 1.0
    plans = EgoPlans.from_polynomials(mean, [4.0, 8.0], [4.0, 2.0])
    empty = Predictions.from_actors([], horizon=8.0)
    body = wire.arrays_check_request(empty, plans, clearance=False)
    assert "actors" not in body
    body["static_obstacles"] = [
        {"id": "w", "polygon": [[30.0, -1.0], [32.0, -1.0], [32.0, 1.0], [30.0, 1.0]]}
    ]
    response = post_arrays(client, body)
    assert response.status_code == 200, response.text
    results = response.json()["results"]
    assert [r["collides"] for r in results] == [False, True] and results[1]["static_id"] == "w"


# -- bad bodies ---------------------------------------------------------------------------------------------
def _block(body: dict[str, Any], *path: str) -> dict[str, Any]:
    target: Any = body
    for key in path:
        target = target[key]
    return target  # type: ignore[no-any-return]


def _with_value(block: dict[str, Any], flat_index: int, value: float) -> None:
    arr = np.frombuffer(block["data"], dtype="<f8").copy()
    arr[flat_index] = value
    block["data"] = arr.tobytes()


def _index(block: dict[str, Any], flat_index: int) -> list[int]:
    return [int(i) for i in np.unravel_index(flat_index, block["shape"])]


def _mutations(base: dict[str, Any]) -> list[tuple[str, Any, int, list[Any]]]:
    """(name, mutated body, status, detail[0].loc) on the S1 arrays body."""
    cases: list[tuple[str, Any, int, list[Any]]] = []

    def case(name: str, status: int, loc: list[Any], edit: Any) -> None:
        body = copy.deepcopy(base)
        edit(body)
        cases.append((name, body, status, loc))

    poses = _block(base, "plans", "poses")
    mean = _block(base, "actors", "mean")
    case(
        "truncated",
        422,
        ["body", "plans", "poses", "data"],
        lambda b: _block(b, "plans", "poses").update(data=poses["data"][:-3]),
    )
    case(
        "f4-tag",
        422,
        ["body", "plans", "poses", "dtype"],
        lambda b: _block(b, "plans", "poses").update(dtype="<f4"),
    )
    case(
        "big-endian-tag",
        422,
        ["body", "actors", "mean", "dtype"],
        lambda b: _block(b, "actors", "mean").update(dtype=">f8"),
    )
    case(
        "shape-length-mismatch",
        422,
        ["body", "plans", "poses", "data"],
        lambda b: _block(b, "plans", "poses").update(shape=[poses["shape"][0] - 1, *poses["shape"][1:]]),
    )
    case(
        "wrong-rank",
        422,
        ["body", "plans", "poses", "shape"],
        lambda b: _block(b, "plans", "poses").update(shape=[poses["shape"][0] * poses["shape"][1], 3]),
    )
    case(
        "modes-disagree",
        422,
        ["body", "actors", "mean", "shape"],
        lambda b: _block(b, "actors", "mean").update(
            shape=[mean["shape"][0], mean["shape"][1] + 1, 4, 1],
            data=bytes(8 * mean["shape"][0] * (mean["shape"][1] + 1) * 4),
        ),
    )
    k = 4 * mean["shape"][-1] + 1  # actor 0, mode 0, row 1 (c_y), coefficient 1 (or the next row)
    case(
        "nan-in-mean",
        422,
        ["body", "actors", "mean", *_index(mean, k)],
        lambda b: _with_value(_block(b, "actors", "mean"), k, math.nan),
    )
    case(
        "inf-in-poses",
        422,
        ["body", "plans", "poses", *_index(poses, 100)],
        lambda b: _with_value(_block(b, "plans", "poses"), 100, math.inf),
    )
    case(
        "huge-coordinate",
        422,
        ["body", "plans", "poses", *_index(poses, 99)],
        lambda b: _with_value(_block(b, "plans", "poses"), 99, 1e9),
    )
    case(
        "negative-extent",
        422,
        ["body", "actors", "extent", 1, 0],
        lambda b: _with_value(_block(b, "actors", "extent"), 2, -1.0),
    )
    case(
        "probability-sum",
        422,
        ["body", "actors", "prob", 0],
        lambda b: _block(b, "actors").update(prob=wire.nd_block(np.full((len(b["actors"]["ids"]), 2), 0.6))),
    )
    case(
        "data-as-string",
        422,
        ["body", "actors", "extent", "data"],
        lambda b: _block(b, "actors", "extent").update(data="AAAA"),
    )
    case(
        "missing-data",
        422,
        ["body", "actors", "extent", "data"],
        lambda b: _block(b, "actors", "extent").pop("data"),
    )
    case(
        "duplicate-actor-id",
        422,
        ["body", "actors", "ids", 1],
        lambda b: _block(b, "actors", "ids").__setitem__(1, b["actors"]["ids"][0]),
    )
    case("plan-ids-count", 422, ["body", "plans", "ids"], lambda b: _block(b, "plans", "ids").pop())
    case("fit-degree", 422, ["body", "options", "fit_degree"], lambda b: b["options"].update(fit_degree=3))
    case(
        "both-kinds",
        422,
        ["body", "actors"],
        lambda b: _block(b, "actors").update(
            times=wire.nd_block([0.0]), poses=wire.nd_block(np.zeros((1, 1, 1, 3)))
        ),
    )
    case(
        "shapes-count",
        422,
        ["body", "actors", "shapes"],
        lambda b: _block(b, "actors").update(shapes=[{"type": "circle", "radius": 1.0}]),
    )
    case(
        "too-many-dims",
        422,
        ["body", "plans", "poses", "shape"],
        lambda b: _block(b, "plans", "poses").update(shape=[1, 1, 1, 1, 3]),
    )
    return cases


@pytest.fixture(scope="module")
def s1_arrays_body(s1_objects: Any) -> dict[str, Any]:
    return s1_arrays(s1_objects)


def test_bad_blocks_get_422_naming_the_field(client: TestClient, s1_arrays_body: dict[str, Any]) -> None:
    failures = []
    for name, body, status, loc in _mutations(s1_arrays_body):
        response = post_arrays(client, body)
        got = response.json()
        if response.status_code != status or got["detail"][0]["loc"][: len(loc)] != loc:
            failures.append((name, response.status_code, got["detail"][0]["loc"], got["message"][:200]))
    assert not failures, failures


def test_malformed_msgpack_and_the_wrong_route(client: TestClient, s1_arrays_body: dict[str, Any]) -> None:
    packed = msgpack.packb(s1_arrays_body, use_bin_type=True)
    for data in (packed[: len(packed) // 2], b"\xc1", b""):
        response = post_arrays(client, data)
        assert response.status_code == 400, response.text
    fit = post_arrays(client, s1_arrays_body, path="/v1/fit")
    assert fit.status_code == 415 and fit.json()["detail"][0]["loc"] == ["header", "content-type"]


def test_the_openapi_document_names_the_arrays_body(client: TestClient) -> None:
    doc = client.get("/openapi.json").json()
    content = doc["paths"]["/v1/check"]["post"]["requestBody"]["content"]
    assert content[ARRAYS]["schema"]["$ref"].endswith("/ArraysCheckRequest")
    assert {"NDArray", "ArrayActors", "ArrayPlans"} <= set(doc["components"]["schemas"])


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.data())
def test_damaged_bodies_never_500_and_answer_quickly(
    client: TestClient, s1_arrays_body: Any, data: Any
) -> None:
    packed = bytearray(msgpack.packb(s1_arrays_body, use_bin_type=True))
    for _ in range(data.draw(st.integers(1, 4))):
        kind = data.draw(st.sampled_from(["flip", "cut", "insert"]))
        at = data.draw(st.integers(0, len(packed) - 1))
        if kind == "flip":
            packed[at] ^= 1 << data.draw(st.integers(0, 7))
        elif kind == "cut":
            del packed[at : at + data.draw(st.integers(1, 64))]
        else:
            packed[at:at] = data.draw(st.binary(min_size=1, max_size=16))
    started = time.perf_counter()
    response = post_arrays(client, bytes(packed))
    assert response.status_code < 500, response.text
    assert time.perf_counter() - started < 10.0
    if response.status_code != 200:
        assert response.json()["detail"][0]["loc"]
