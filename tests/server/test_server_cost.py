"""The cost model (polycheck_server.cost): every term refuses with a 413 naming it, oversized bodies are
refused before validation, and the raw count never exceeds the exact one."""

from __future__ import annotations

import copy
import json
import math
from typing import Any

import pytest
from polycheck_server import cost, schema
from polycheck_server.app import create_app
from server_support import PAYLOADS, TestClient, make_settings, mixed_request, post_json, wait_ready


@pytest.fixture(scope="module")
def app_client() -> Any:
    with TestClient(create_app(make_settings())) as c:
        wait_ready(c)
        yield c


def polygon(n: int, radius: float, x: float = 0.0) -> list[list[float]]:
    return [
        [x + radius * math.cos(2 * math.pi * k / n), radius * math.sin(2 * math.pi * k / n)] for k in range(n)
    ]


def test_heavy_shapes_are_a_term(app_client: TestClient) -> None:
    """The issue's case: one actor of 16 convex 256-gons against 2,000 polynomial plans took 21.7 s."""
    body = mixed_request()
    parts = [{"type": "polygon", "points": polygon(256, 1.0)} for _ in range(16)]
    body["actors"][0]["shape"] = {"type": "compound", "parts": parts}
    plan = {"id": "p", "horizon": 8.0, "mean": [[0.0, 40.0], [0.0, 0.0], [0.0, 0.0], [1.0, 0.0]]}
    body["plans"] = [{**plan, "id": f"p{k}"} for k in range(2000)]
    response = post_json(app_client, "/v1/check", body)
    assert response.status_code == 413, response.text[:300]
    payload = response.json()
    assert payload["detail"][0]["type"] == "shape_work_budget"
    assert payload["detail"][0]["loc"] == ["body", "actors"]
    assert "POLYCHECK_MAX_SHAPE_WORK" in payload["message"]


def test_static_vertices_are_a_term(app_client: TestClient) -> None:
    body = mixed_request()
    body["static_obstacles"] = [{"id": f"s{k}", "polygon": polygon(9000, 5.0, 100.0 * k)} for k in range(3)]
    response = post_json(app_client, "/v1/check", body)
    assert response.status_code == 413, response.text[:300]
    detail = response.json()["detail"]
    assert [d["type"] for d in detail] == ["work_budget", "static_vertices_budget"] or detail[0]["type"] == (
        "static_vertices_budget"
    )
    assert any(d["loc"] == ["body", "static_obstacles"] for d in detail)


def big_body(invalid_last_plan: bool) -> dict[str, Any]:
    """Over 1 MiB: 3,000 waypoint plans of 40 poses against 30 actors."""
    body = mixed_request()
    poses = [[0.5 * k, 0.0, 0.0] for k in range(40)]
    body["plans"] = [{"id": f"p{k}", "time_step": 0.2, "poses": poses} for k in range(3000)]
    body["actors"] = [copy.deepcopy(body["actors"][0]) | {"id": f"a{k}"} for k in range(30)]
    if invalid_last_plan:
        bad = copy.deepcopy(poses)
        bad[5][1] = "not a number"
        body["plans"][-1]["poses"] = bad
    return body


def test_oversized_bodies_are_refused_before_validation() -> None:
    body = json.dumps(big_body(invalid_last_plan=True)).encode()
    assert len(body) > cost.PRECHECK_BYTES
    with TestClient(create_app(make_settings(max_work=1_000_000, warmup=False))) as small:
        response = post_json(small, "/v1/check", body)
        # over budget *and* invalid: the 413 shows the count ran before the validation
        assert response.status_code == 413, response.text[:300]
        assert response.json()["detail"][0]["type"] == "work_budget"
    with TestClient(create_app(make_settings(warmup=False))) as roomy:
        response = post_json(roomy, "/v1/check", body)
        assert response.status_code == 422, response.text[:300]  # validated all the same
        assert response.json()["detail"][0]["loc"][:3] == ["body", "plans", 2999]


@pytest.mark.parametrize("name", ["mixed", "s1", "big", "fitted"])
def test_the_raw_count_equals_the_exact_count_on_valid_bodies(name: str) -> None:
    settings = make_settings()
    if name == "mixed":
        body = mixed_request()
    elif name == "s1":
        body = json.loads((PAYLOADS / "s1.json").read_bytes())
    elif name == "big":
        body = big_body(invalid_last_plan=False)
    else:
        body = mixed_request()
        body["options"] = {"fit_degree": 2}
    request = schema.CheckRequest.model_validate_json(json.dumps(body))
    exact = {t.name: t.value for t in cost.check_terms(request, settings)}
    raw = {t.name: t.value for t in cost.raw_check_terms(body, settings)}
    assert raw.keys() == exact.keys()
    for key in exact:
        assert raw[key] <= exact[key], key
    # equal but for waypoint actors reaching past the horizon (the raw count reads only `horizon`)
    assert raw["shape_work"] == exact["shape_work"] and raw["static_vertices"] == exact["static_vertices"]
    assert raw["fit_work"] == exact["fit_work"]
    if name == "fitted":
        assert exact["fit_work"] > 0


@pytest.mark.parametrize("garbage", [None, 3, "x", [], {"plans": 5, "actors": {"a": 1}}, {"horizon": "8"}])
def test_the_raw_count_tolerates_anything(garbage: Any) -> None:
    terms = cost.raw_check_terms(garbage, make_settings())
    assert all(t.value >= 0 for t in terms)
    assert cost.raw_fit_work(garbage) >= 0
