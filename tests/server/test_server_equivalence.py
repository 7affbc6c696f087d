"""The service answers exactly what ``polycheck.check`` answers in-process on the same data."""

from __future__ import annotations

import json
import math
from typing import Any

import msgpack
import numpy as np
import pytest
import shapely
from server_support import PREDICTION_TIME, mixed_request, post_json, variant

from polycheck.checking import CheckResult, check
from polycheck.plans import EgoPlans
from polycheck.predictions import Actor, PolyMode, Predictions, WaypointMode
from polycheck.shapes import Box, Circle, Polygon
from polycheck.static import StaticObstacles


def in_process(body: dict[str, Any]) -> tuple[CheckResult, list[str]]:
    """Build the library objects from the request by hand (not through the service's converter)."""
    actors = []
    for a in body["actors"]:
        shape = a["shape"]
        if shape["type"] == "box":
            lib_shape: Any = Box(shape["length"], shape["width"])
        elif shape["type"] == "circle":
            lib_shape = Circle(shape["radius"])
        else:
            lib_shape = Polygon(np.array(shape["points"]))
        modes: list[Any] = []
        for m in a["modes"]:
            if "mean" in m:
                modes.append(
                    PolyMode(
                        np.array(m["mean"]),
                        m["probability"],
                        None if "log_scale" not in m else np.array(m["log_scale"]),
                    )
                )
            else:
                times = np.array(m["times"]) if "times" in m else np.arange(len(m["poses"])) * m["time_step"]
                modes.append(
                    WaypointMode(
                        times,
                        np.array(m["poses"]),
                        m["probability"],
                        None if "scales" not in m else np.array(m["scales"]),
                    )
                )
        actors.append(Actor(a["id"], lib_shape, modes, a.get("scale_frame", 0.0)))
    pred = Predictions.from_actors(actors, horizon=body["horizon"])
    ego = body["ego"]
    batches = []
    for p in body["plans"]:
        if "mean" in p:
            batches.append(
                EgoPlans.from_polynomials(
                    np.array([p["mean"]]), p["horizon"], [ego["length"], ego["width"]], ego["ref_offset"]
                )
            )
        else:
            times = np.array(p["times"]) if "times" in p else np.arange(len(p["poses"])) * p["time_step"]
            batches.append(
                EgoPlans.from_waypoints(
                    times, np.array([p["poses"]]), [ego["length"], ego["width"]], ego["ref_offset"]
                )
            )
    plans = EgoPlans.concat(*batches)
    static = None
    if body.get("static_obstacles"):
        static = StaticObstacles(
            [shapely.Polygon(o["polygon"]) for o in body["static_obstacles"]],
            [o["id"] for o in body["static_obstacles"]],
        )
    opts = body.get("options", {})
    result = check(
        pred,
        plans,
        times=opts.get("times"),
        plan_time_offset=body["plan_start_time"] - body["prediction_time"],
        margin=opts.get("margin", 0.0),
        confidence=opts.get("confidence"),
        min_probability=opts.get("min_probability", 0.0),
        probability=opts.get("probability", False),
        clearance=opts.get("clearance", True),
        detail=opts.get("detail", False),
        static=static,
        clearance_cap=opts.get("clearance_cap", 10.0),
        threads=1,
    )
    return result, [o["id"] for o in body.get("static_obstacles", [])]


def _value(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def assert_same(body: dict[str, Any], response: dict[str, Any]) -> None:
    """Every field of every plan's result equals the in-process result (exactly: same kernel, same data)."""
    result, static_ids = in_process(body)
    ids = result.actor_ids
    results = response["results"]
    assert [r["plan_id"] for r in results] == [p["id"] for p in body["plans"]]
    detail = body.get("options", {}).get("detail", False)
    for p, r in enumerate(results):
        assert r["collides"] == bool(result.collides[p]), p
        assert r["first_time"] == _value(result.first_time[p]), p
        a = int(result.actor[p])
        assert r["actor_id"] == (ids[a] if a >= 0 else None), p
        assert r["mode"] == (int(result.mode[p]) if a >= 0 else None), p
        s = int(result.static[p])
        assert r["static_id"] == (static_ids[s] if s >= 0 else None), p
        assert r["probability"] == _value(result.probability[p]), p
        assert r["clearance"] == _value(result.clearance[p]), p
        if not detail:
            assert r["hits"] is None
            continue
        expected = set()
        assert result.pair_mode_first_time is not None
        for a_, m_ in np.argwhere(np.isfinite(result.pair_mode_first_time[p])):
            prob = (
                None
                if result.pair_mode_probability is None
                else _value(result.pair_mode_probability[p, a_, m_])
            )
            expected.add((ids[a_], int(m_), None, float(result.pair_mode_first_time[p, a_, m_]), prob))
        for s_ in np.flatnonzero(np.isfinite(result.static_first_time[p])):
            expected.add((None, None, static_ids[s_], float(result.static_first_time[p, s_]), None))
        got = {
            (h["actor_id"], h["mode"], h["static_id"], h["first_time"], h["probability"]) for h in r["hits"]
        }
        assert got == expected, p


def test_mixed_request_matches_in_process(client: Any) -> None:
    body = mixed_request()
    response = post_json(client, "/v1/check", body)
    assert response.status_code == 200, response.text
    payload = response.json()
    assert_same(body, payload)
    verdicts = {r["plan_id"]: r for r in payload["results"]}
    assert any(r["collides"] for r in payload["results"]) and not all(
        r["collides"] for r in payload["results"]
    )
    assert any(r["static_id"] == "kerb" for r in payload["results"]) or any(
        h["static_id"] == "kerb" for r in payload["results"] for h in r["hits"]
    )
    assert any(h["actor_id"] == "ped" for r in verdicts.values() for h in r["hits"])
    assert set(payload["timing_ms"]) >= {"parse", "convert", "check", "total"}


def test_mixed_request_msgpack_equals_json(client: Any) -> None:
    body = mixed_request()
    as_json = post_json(client, "/v1/check", body).json()
    response = client.post(
        "/v1/check",
        content=msgpack.packb(body),
        headers={"content-type": "application/msgpack", "accept": "application/msgpack"},
    )
    assert response.status_code == 200
    assert response.headers["content-type"] == "application/msgpack"
    as_msgpack = msgpack.unpackb(response.content)
    assert as_msgpack["results"] == as_json["results"]


@pytest.mark.parametrize(
    "options",
    [
        {"margin": 0.5},
        {"min_probability": 0.45, "detail": False},
        {"clearance": False},
        {"clearance_cap": 2.0, "detail": False},
        {"confidence": 0.8},
    ],
    ids=lambda o: ",".join(o),
)
def test_options_match_in_process(client: Any, options: dict[str, Any]) -> None:
    body = variant(mixed_request(), **options)
    if "confidence" in options:  # needs scales: only the actor that has them
        body["actors"] = body["actors"][:1]
    response = post_json(client, "/v1/check", body)
    assert response.status_code == 200, response.text
    assert_same(body, response.json())


def test_discrete_matches_in_process(client: Any) -> None:
    """Needs the kernel's discrete mode (``times=[...]``)."""
    body = variant(mixed_request(), times=[round(0.1 * k, 1) for k in range(1, 81)])
    response = post_json(client, "/v1/check", body)
    assert response.status_code == 200, response.text
    assert_same(body, response.json())


def test_probability_matches_in_process(client: Any) -> None:
    """Needs the kernel's probability bound (``probability=True``); modes without scales are left out."""
    body = mixed_request()
    body["actors"] = body["actors"][:1]
    body = variant(body, probability=True)
    response = post_json(client, "/v1/check", body)
    assert response.status_code == 200, response.text
    payload = response.json()
    assert_same(body, payload)
    assert all(r["probability"] is not None for r in payload["results"])


def test_s1_payload_matches_in_process(client: Any, s1_json: bytes) -> None:
    body = json.loads(s1_json)
    response = post_json(client, "/v1/check", s1_json)
    assert response.status_code == 200, response.text
    assert_same(body, response.json())
    assert sum(r["collides"] for r in response.json()["results"]) > 100


def test_times_are_relative_to_prediction_time(client: Any) -> None:
    """Shifting the plan clock shifts the plan: a plan starting 1 s later meets the same actor 1 s later."""
    body = {
        "prediction_time": PREDICTION_TIME,
        "plan_start_time": PREDICTION_TIME,
        "horizon": 8.0,
        "actors": [
            {
                "id": "wall",
                "shape": {"type": "box", "length": 1.0, "width": 10.0},
                "modes": [{"probability": 1.0, "mean": [[20.0], [0.0], [0.0], [1.0]]}],
            }
        ],
        "ego": {"length": 2.0, "width": 1.0},
        "plans": [{"id": "p", "time_step": 0.5, "poses": [[5.0 * 0.5 * k, 0.0, 0.0] for k in range(11)]}],
    }
    first = post_json(client, "/v1/check", body).json()["results"][0]["first_time"]
    later = post_json(client, "/v1/check", {**body, "plan_start_time": PREDICTION_TIME + 1.0}).json()
    assert first == pytest.approx(3.7, abs=2e-3)  # front at 1 + 5 t reaches 19.5
    assert later["results"][0]["first_time"] == pytest.approx(first + 1.0, abs=2e-3)


def test_static_only_request_covers_the_horizon(client: Any) -> None:
    """No actors at all: the static obstacle is still checked over the whole horizon."""
    body = {
        "prediction_time": 0.0,
        "horizon": 8.0,
        "ego": {"length": 4.0, "width": 2.0},
        "plans": [{"id": "p", "time_step": 0.1, "poses": [[1.0 * k, 0.0, 0.0] for k in range(81)]}],
        "static_obstacles": [
            {"id": "box", "polygon": [[60.0, -1.0], [62.0, -1.0], [62.0, 1.0], [60.0, 1.0]]}
        ],
    }
    response = post_json(client, "/v1/check", body)
    assert response.status_code == 200, response.text
    result = response.json()["results"][0]
    assert result["collides"] and result["static_id"] == "box"
    assert result["first_time"] == pytest.approx(5.8, abs=2e-3)  # front at 2 + 10 t reaches 60
