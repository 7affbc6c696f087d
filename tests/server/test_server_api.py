"""The API surface in-process (TestClient): probes, formats, auth, request ids, logs, metrics, OpenAPI,
fitting, plug-ins."""

from __future__ import annotations

import json
import logging
import sys
import textwrap
from pathlib import Path

import msgpack
import numpy as np
import pytest
from polycheck_server.api_error import ApiError
from polycheck_server.app import create_app
from polycheck_server.logs import RequestIdFilter
from server_support import TestClient, make_settings, mixed_request, post_json, straight_poses, wait_ready

from polycheck.trajectory import PolyTrajectory


def test_probes(client: TestClient) -> None:
    assert client.get("/livez").json() == {"status": "ok", "failing": []}
    ready = client.get("/readyz")
    assert ready.status_code == 200 and ready.json()["status"] == "ready"


def test_readyz_names_failing_checks() -> None:
    with TestClient(create_app(make_settings(warmup=False))) as c:

        def model_loaded() -> bool:
            return False

        c.app.state.readiness_checks.append(model_loaded)  # type: ignore[attr-defined]
        response = c.get("/readyz")
        assert response.status_code == 503
        assert response.json() == {"status": "not_ready", "failing": ["model_loaded"]}
        assert c.get("/livez").status_code == 200


def test_readyz_is_503_until_kernels_are_compiled() -> None:
    app = create_app(make_settings())
    with TestClient(app) as c:
        # Let the start-up warm-up finish first, or its thread sets the event again under our feet.
        assert app.state.warmup.done.wait(timeout=120), "the kernel warm-up did not finish"
        app.state.warmup.done.clear()  # as if the warm-up were still compiling
        assert c.get("/readyz").json()["failing"] == ["kernels_compiled"]
        app.state.warmup.done.set()
        assert c.get("/readyz").status_code == 200


def test_msgpack_in_json_out_and_accept(client: TestClient) -> None:
    body = msgpack.packb(mixed_request())
    for accept, media in [
        (None, "application/json"),
        ("*/*", "application/json"),
        ("application/msgpack", "application/msgpack"),
        ("application/json;q=0.5, application/msgpack", "application/msgpack"),
        ("application/*", "application/json"),
        ("text/html, */*;q=0.1", "application/json"),
    ]:
        headers = {"content-type": "application/msgpack"} | ({} if accept is None else {"accept": accept})
        response = client.post("/v1/check", content=body, headers=headers)
        assert response.status_code == 200, (accept, response.text)
        assert response.headers["content-type"] == media, accept
    response = client.post(
        "/v1/check",
        content=b"\xc1",
        headers={"content-type": "application/x-msgpack", "accept": "application/msgpack"},
    )
    assert response.status_code == 400 and response.headers["content-type"] == "application/msgpack"
    assert msgpack.unpackb(response.content)["error"] == "invalid_body"


def test_request_id_is_echoed_and_logged(client: TestClient, caplog: pytest.LogCaptureFixture) -> None:
    with caplog.at_level(logging.INFO, logger="polycheck_server.access"):
        response = post_json(client, "/v1/check", mixed_request(), **{"x-request-id": "cycle-42.a"})
    assert response.headers["x-request-id"] == "cycle-42.a"
    records = [r for r in caplog.records if r.name == "polycheck_server.access"]
    assert records and records[-1].request_id == "cycle-42.a"  # type: ignore[attr-defined]
    assert records[-1].status == 200 and records[-1].plans == 8  # type: ignore[attr-defined]
    fresh = post_json(client, "/v1/check", "{", **{"x-request-id": "bad id with spaces"})
    assert fresh.headers["x-request-id"] != "bad id with spaces"
    assert fresh.json()["request_id"] == fresh.headers["x-request-id"]


def test_json_log_lines() -> None:
    from polycheck_server.logs import JsonFormatter, RequestIdFilter, reset_request_id, set_request_id

    token = set_request_id("abc")
    try:
        record = logging.LogRecord(
            "polycheck_server.access", logging.INFO, __file__, 1, "request", None, None
        )
        record.status = 200
        RequestIdFilter().filter(record)
        line = json.loads(JsonFormatter().format(record))
    finally:
        reset_request_id(token)
    assert line["request_id"] == "abc" and line["status"] == 200 and line["msg"] == "request"


def test_metrics(client: TestClient) -> None:
    post_json(client, "/v1/check", mixed_request())
    post_json(client, "/v1/check", "{")
    text = client.get("/metrics").text
    assert 'polycheck_requests_total{method="POST",route="/v1/check",status="200"}' in text
    assert 'polycheck_requests_total{method="POST",route="/v1/check",status="400"}' in text
    assert "polycheck_request_duration_seconds_bucket" in text
    assert 'polycheck_kernel_seconds_count{route="/v1/check"}' in text
    assert 'polycheck_stage_seconds_count{stage="parse"}' in text
    assert "polycheck_rejected_total" in text and "polycheck_checks_running" in text


def test_openapi_documents_raw_body_routes(client: TestClient) -> None:
    spec = client.get("/openapi.json").json()
    check = spec["paths"]["/v1/check"]["post"]
    for media in ("application/json", "application/msgpack"):
        assert check["requestBody"]["content"][media]["schema"] == {
            "$ref": "#/components/schemas/CheckRequest"
        }
    assert {"200", "400", "413", "415", "422", "503"} <= set(check["responses"])
    schemas = spec["components"]["schemas"]
    for name in (
        "CheckRequest",
        "CheckResponse",
        "FitRequest",
        "FitResponse",
        "ErrorResponse",
        "WaypointMode",
        "PolynomialMode",
        "CheckOptions",
    ):
        assert name in schemas, name
    assert "$defs" not in json.dumps(spec)
    docs = client.get("/docs")
    assert docs.status_code == 200
    # works offline: no CDN, the assets come from the service
    assert "cdn" not in docs.text.lower() and "/docs-static/swagger-ui-bundle.js" in docs.text
    for asset in ("swagger-ui-bundle.js", "swagger-ui.css"):
        assert client.get(f"/docs-static/{asset}").status_code == 200


def test_auth() -> None:
    with TestClient(create_app(make_settings(api_token="s3cret", warmup=False))) as c:
        for path in ("/livez", "/readyz"):
            assert c.get(path).status_code == 200
        for path in ("/metrics", "/openapi.json", "/docs"):
            response = c.get(path)
            assert response.status_code == 401, path
            assert response.headers["www-authenticate"] == "Bearer"
        assert post_json(c, "/v1/check", mixed_request()).status_code == 401
        wrong = post_json(c, "/v1/check", mixed_request(), authorization="Bearer nope")
        assert wrong.status_code == 401 and wrong.json()["error"] == "unauthorized"
        assert c.get("/metrics", headers={"authorization": "Bearer s3cret"}).status_code == 200
        ok = post_json(c, "/v1/check", mixed_request(), authorization="Bearer s3cret")
        assert ok.status_code == 200, ok.text


def _cubic_waypoints() -> tuple[list[list[float]], PolyTrajectory]:
    traj = PolyTrajectory(
        np.array(
            [[5.0, 12.0, 3.0, -1.0], [-2.0, 1.0, 2.0, 0.5], [0.1, 0.4, 0.0, 0.0], [1.0, 0.1, -0.2, 0.0]]
        ),
        8.0,
    )
    times = np.arange(81) * 0.1
    return traj.pose(times).tolist(), traj


def test_fit_picks_a_degree_and_feeds_check(client: TestClient) -> None:
    poses, _ = _cubic_waypoints()
    body = {
        "max_error": 0.01,
        "actors": [
            {
                "id": "car",
                "type": "vehicle",
                "shape": {"type": "box", "length": 4.5, "width": 2.0},
                "modes": [{"probability": 1.0, "time_step": 0.1, "poses": poses}],
            }
        ],
    }
    response = post_json(client, "/v1/fit", body)
    assert response.status_code == 200, response.text
    fitted = response.json()
    assert fitted["horizon"] == pytest.approx(8.0)
    assert fitted["fits"][0]["degree"] <= 3 and fitted["fits"][0]["max_corner_error"] < 0.01
    mode = fitted["actors"][0]["modes"][0]
    assert len(mode["mean"]) == 4 and mode["log_scale"] is None
    explicit = post_json(client, "/v1/fit", {**body, "degree": 5}).json()
    assert explicit["fits"][0]["degree"] == 5
    check = {
        "prediction_time": 0.0,
        "horizon": fitted["horizon"],
        "actors": fitted["actors"],
        "ego": {"length": 4.8, "width": 1.9},
        "plans": [{"id": "p", "time_step": 0.1, "poses": straight_poses(0.0, 0.0, 0.0, 1.0, 81, 0.1)}],
    }
    assert post_json(client, "/v1/check", check).status_code == 200


def test_check_with_fit_degree_reports_corner_errors(client: TestClient) -> None:
    poses, _ = _cubic_waypoints()
    body = {
        "prediction_time": 0.0,
        "horizon": 8.0,
        "actors": [
            {
                "id": "car",
                "shape": {"type": "box", "length": 4.5, "width": 2.0},
                "modes": [{"probability": 1.0, "time_step": 0.1, "poses": poses}],
            }
        ],
        "ego": {"length": 4.8, "width": 1.9},
        "plans": [{"id": "p", "time_step": 0.1, "poses": straight_poses(0.0, 8.0, 0.0, 1.0, 81, 0.1)}],
        "options": {"fit_degree": 3},
    }
    response = post_json(client, "/v1/check", body)
    assert response.status_code == 200, response.text
    warnings = response.json()["warnings"]
    assert any("fitted with degree 3, max corner error" in w for w in warnings)
    assert any("shape grown by" in w for w in warnings)


def test_unknown_route_is_json_404(client: TestClient) -> None:
    response = client.get("/v2/nothing")
    assert response.status_code == 404 and response.json()["error"] == "not_found"
    assert client.get("/v1/check").status_code == 405


def test_plugin_router_and_readiness(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A real entry point of the group polycheck.routers, installed as a dist-info on sys.path."""
    (tmp_path / "polycheck_test_plugin.py").write_text(
        textwrap.dedent("""
        from fastapi import APIRouter

        router = APIRouter()
        STATE = {"ready": False}

        @router.get("/v1/echo")
        async def echo() -> dict:
            return {"plugin": "echo"}

        def register(app, settings):
            app.include_router(router)

            def echo_model_loaded() -> bool:
                return STATE["ready"]

            app.state.readiness_checks.append(echo_model_loaded)
    """)
    )
    dist = tmp_path / "polycheck_test_plugin-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: polycheck-test-plugin\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[polycheck.routers]\necho = polycheck_test_plugin:register\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, "polycheck_test_plugin", raising=False)
    app = create_app(make_settings(plugins="echo", api_token="t"))
    assert app.state.plugins == ["echo"]
    with TestClient(app) as c:
        wait_ready_except = c.get("/readyz")
        assert (
            wait_ready_except.status_code == 503
            and "echo_model_loaded" in wait_ready_except.json()["failing"]
        )
        assert c.get("/v1/echo").status_code == 401  # auth covers plug-in routes
        assert c.get("/v1/echo", headers={"authorization": "Bearer t"}).json() == {"plugin": "echo"}
        sys.modules["polycheck_test_plugin"].STATE["ready"] = True
        wait_ready(c)
    assert create_app(make_settings(plugins="")).state.plugins == []

    (tmp_path / "polycheck_test_plugin.py").write_text(
        "def register(app, settings):\n    raise ImportError('no torch')\n"
    )
    monkeypatch.delitem(sys.modules, "polycheck_test_plugin", raising=False)
    with pytest.raises(RuntimeError, match=r"plug-in 'echo'.*no torch"):
        create_app(make_settings(plugins="*"))


def test_settings_sizing(monkeypatch: pytest.MonkeyPatch) -> None:
    from polycheck_server.settings import Settings, available_cores

    cores = available_cores()
    s = Settings()
    assert s.inflight == max(1, cores) and s.queue >= 8
    assert Settings(kernel_threads=2).inflight == max(1, cores // 2)
    monkeypatch.setenv("POLYCHECK_MAX_INFLIGHT", "3")
    monkeypatch.setenv("POLYCHECK_API_TOKEN", "")
    s = Settings()
    assert s.inflight == 3 and s.queue == 12 and s.api_token is None


def test_serve_is_a_polycheck_command(capsys: pytest.CaptureFixture[str]) -> None:
    from polycheck.cli import main

    with pytest.raises(SystemExit) as exit_info:
        main(["serve", "--help"])
    assert exit_info.value.code == 0
    assert "--workers" in capsys.readouterr().out
    assert main(["--help"]) == 0
    assert "serve" in capsys.readouterr().out


def test_negotiation_rules() -> None:
    from polycheck_server import codec

    assert codec.negotiate(None) == codec.JSON
    assert codec.negotiate("application/msgpack;q=0.9, application/json;q=0.8") == codec.MSGPACK
    assert codec.negotiate("application/vnd.msgpack") == codec.MSGPACK
    assert codec.negotiate("application/json, application/msgpack") == codec.JSON
    for refused in ("*/*;q=0", "application/json;q=0, application/msgpack;q=0", "text/html"):
        with pytest.raises(ApiError) as info:
            codec.negotiate(refused)
        assert info.value.status == 406


def test_clean_loc_drops_union_tags() -> None:
    from polycheck_server.errors import clean_loc

    assert clean_loc(("body", "actors", 2, "modes", 0, "waypoints", "poses", 3, 1)) == [
        "body",
        "actors",
        2,
        "modes",
        0,
        "poses",
        3,
        1,
    ]
    assert clean_loc(("body", "actors", 0, "shape", "box", "length")) == [
        "body",
        "actors",
        0,
        "shape",
        "length",
    ]
    assert clean_loc(("body", "actors", 0, "modes", 1, "polynomial", "mean")) == [
        "body",
        "actors",
        0,
        "modes",
        1,
        "mean",
    ]
    assert clean_loc(("body", "options", "waypoints")) == ["body", "options", "waypoints"]  # a real key stays


def test_an_unexpected_error_is_a_500_with_the_request_id(caplog: pytest.LogCaptureFixture) -> None:
    """The bounded-work issue saw ``request_id: "-"`` in 500 bodies and in the "unhandled error" line."""
    app = create_app(make_settings(warmup=False))

    async def boom() -> None:
        raise RuntimeError("a bug")

    app.add_api_route("/boom", boom, methods=["GET"])
    seen: list[str] = []

    class Collect(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            if record.getMessage() == "unhandled error":
                seen.append(str(getattr(record, "request_id", "?")))

    handler = Collect()
    handler.addFilter(RequestIdFilter())
    logging.getLogger("polycheck_server").addHandler(handler)
    try:
        with TestClient(app) as client, caplog.at_level("ERROR", logger="polycheck_server"):
            response = client.get("/boom", headers={"X-Request-ID": "req-123"})
    finally:
        logging.getLogger("polycheck_server").removeHandler(handler)
    assert seen == ["req-123"]  # the log line carries the request id too
    assert response.status_code == 500
    assert response.json() == {
        "error": "internal_error",
        "message": "internal error (logged with this request id)",
        "detail": [],
        "request_id": "req-123",
    }
    assert response.headers["x-request-id"] == "req-123"
    records = [r for r in caplog.records if r.getMessage() == "unhandled error"]
    assert records and records[0].exc_info is not None


def test_admission_knows_when_every_slot_is_stuck() -> None:
    """``/readyz`` turns 503 (``slots_not_stuck``) while every slot has run one job past the deadline: a
    job that ignores its deadline must not leave the service looking ready."""
    import asyncio
    import threading

    from polycheck_server.admission import Admission

    release = threading.Event()

    async def scenario() -> list[bool]:
        admission = Admission(max_inflight=1, max_queue=1)
        seen = [admission.stuck(0.05)]  # idle
        job = asyncio.ensure_future(admission.run(release.wait, 30.0))
        await asyncio.sleep(0.01)
        seen.append(admission.stuck(10.0))  # busy, but not for long
        await asyncio.sleep(0.2)
        seen.append(admission.stuck(0.05))  # busy past the deadline
        release.set()
        await job
        await asyncio.sleep(0.01)
        seen.append(admission.stuck(0.05))  # free again
        admission.shutdown()
        return seen

    assert asyncio.run(scenario()) == [False, False, True, False]
