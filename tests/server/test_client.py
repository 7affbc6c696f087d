"""``polycheck.client`` against a real ``polycheck serve`` over loopback: the in-process answer, field by
field, in every format; errors carry the service's ``loc``; 503 retries are bounded; timeouts and
unreachable services are errors, never hangs.

The retry and timeout tests talk to a small HTTP server in a thread (real sockets) that answers what an
overloaded or stuck service answers, because the real one cannot be made overloaded deterministically.
"""

from __future__ import annotations

import asyncio
import json
import threading
import time
from collections.abc import Iterator
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import shapely
from polycheck_server import convert, schema
from server_support import PAYLOADS, free_port

from polycheck.checking import CheckResult, check
from polycheck.cli import main
from polycheck.client import AsyncClient, Client, ServiceError
from polycheck.plans import EgoPlans
from polycheck.predictions import Actor, PolyMode, Predictions, WaypointMode
from polycheck.shapes import Box, Circle
from polycheck.static import StaticObstacles


@pytest.fixture(scope="module")
def s1() -> tuple[Predictions, EgoPlans]:
    body = json.loads((PAYLOADS / "s1.json").read_bytes())
    inputs = convert.check_inputs(schema.CheckRequest.model_validate(body))
    return inputs.predictions, inputs.plans


def assert_same(got: CheckResult, want: CheckResult, detail: bool = False) -> None:
    np.testing.assert_array_equal(got.collides, want.collides)
    np.testing.assert_array_equal(got.first_time, want.first_time)
    np.testing.assert_array_equal(got.actor, want.actor)
    np.testing.assert_array_equal(got.mode, want.mode)
    np.testing.assert_array_equal(got.static, want.static)
    np.testing.assert_array_equal(got.probability, want.probability)
    np.testing.assert_array_equal(got.clearance, np.where(want.clearance > 10.0, np.inf, want.clearance))
    assert got.actor_ids == want.actor_ids
    if detail:
        np.testing.assert_array_equal(got.pair_first_time, want.pair_first_time)
        np.testing.assert_array_equal(got.static_first_time, want.static_first_time)
        assert got.pair_mode_first_time is not None and want.pair_mode_first_time is not None
        np.testing.assert_array_equal(got.pair_mode_first_time, want.pair_mode_first_time)


@pytest.mark.parametrize("format", ["binary", "msgpack", "json"])
def test_s1_equals_in_process(live_server: Any, s1: Any, format: str) -> None:
    pred, plans = s1
    with Client(live_server.url, format=format) as client:
        got = client.check(pred, plans)
        assert client.last_format == format
    assert_same(got, check(pred, plans))
    assert got.collides.any()


def mixed_scene() -> tuple[Predictions, EgoPlans, StaticObstacles]:
    """Polynomial and waypoint modes together (the array-native body cannot say it), scales on every
    mode, a disc, a static wall, plans of both kinds."""
    t = np.linspace(0.0, 6.0, 7)
    walker = np.stack([np.full_like(t, 14.0), -4.0 + 1.2 * t, np.full_like(t, np.pi / 2)], axis=-1)
    actors = [
        Actor(
            "car",
            Box(4.5, 1.9),
            [
                PolyMode(
                    np.array([[40.0, -48.0], [3.5, 0.0], [0.0, 0.0], [-1.0, 0.0]]),
                    0.7,
                    np.array([[-1.0, 0.5], [-1.2, 0.4]]),
                ),
                PolyMode(
                    np.array([[40.0, -20.0], [0.3, 0.0], [0.0, 0.0], [-1.0, 0.0]]),
                    0.3,
                    np.array([[-1.0, 0.5], [-1.2, 0.4]]),
                ),
            ],
        ),
        Actor("walker", Circle(0.4), [WaypointMode(t, walker, 1.0, np.full((t.size, 2), 0.3))]),
    ]
    pred = Predictions.from_actors(actors, horizon=6.0)
    poses = np.zeros((3, t.size, 3))
    for p, v in enumerate((2.0, 4.0, 7.0)):
        poses[p, :, 0] = v * t
    mean = np.array([[[0.0, 30.0], [0.0, 0.0], [0.0, 0.0], [1.0, 0.0]]])
    plans = EgoPlans.concat(
        EgoPlans.from_waypoints(t, poses, [4.6, 1.9], 1.3),
        EgoPlans.from_polynomials(mean, 6.0, [4.6, 1.9], 1.3),
    )
    static = StaticObstacles([shapely.box(35.0, -3.0, 36.0, 3.0)], ["gate"])
    return pred, plans, static


def test_mixed_scene_falls_back_and_equals_in_process(live_server: Any) -> None:
    pred, plans, static = mixed_scene()
    options = {"probability": True, "detail": True, "margin": 0.1}
    want = check(pred, plans, static=static, **options)
    assert want.collides.any() and not want.collides.all()
    with Client(live_server.url) as client:
        got = client.check(pred, plans, static=static, plan_time_offset=0.0, **options)
        assert client.last_format == "msgpack"  # mixed mode kinds: the array-native body cannot say it
    assert_same(got, want, detail=True)


def test_async_client_equals_the_sync_one(live_server: Any, s1: Any) -> None:
    pred, plans = s1

    async def run() -> list[CheckResult]:
        async with AsyncClient(live_server.url) as client:
            return list(await asyncio.gather(*(client.check(pred, plans, clearance=False) for _ in range(3))))

    want = check(pred, plans, clearance=False)
    for got in asyncio.run(run()):
        assert_same(got, want)


def test_rejections_carry_the_services_loc(live_server: Any, s1: Any) -> None:
    pred, plans = s1
    with Client(live_server.url) as client:
        with pytest.raises(ServiceError) as late:
            client.check(pred, plans, plan_time_offset=100.0)
        assert late.value.status == 422 and ("body", "plan_start_time") in late.value.locs
        with pytest.raises(ServiceError) as bad:
            client.check_raw(b"\x93\x01", media="application/vnd.polycheck.arrays+msgpack")
        assert bad.value.status in (400, 422) and bad.value.request_id
        with pytest.raises(ValueError, match="pairs"):
            client.check(pred, plans, pairs=False)


def test_the_demo_checks_through_the_service(live_server: Any, tmp_path: Path) -> None:
    local, remote = tmp_path / "local", tmp_path / "remote"
    common = ["--plans", "60", "--cycles", "1", "--no-pictures"]
    assert main(["demo", *common, "--out", str(local)]) == 0
    assert main(["demo", *common, "--url", live_server.url, "--out", str(remote)]) == 0
    a, b = (json.loads((d / "summary.json").read_text()) for d in (local, remote))
    assert b["checked_by"] == live_server.url
    keys = ("id", "collides", "first_time", "actor", "probability", "clearance")
    assert [{k: r.get(k) for k in keys} for r in a["plans"]] == [
        {k: r.get(k) for k in keys} for r in b["plans"]
    ]


# -- retries, timeouts, unreachable services ---------------------------------------------------------------
class _Scripted(BaseHTTPRequestHandler):
    """Answers every POST with the server's ``script`` (status, headers, delay s)."""

    def do_POST(self) -> None:
        server: Any = self.server
        self.rfile.read(int(self.headers.get("content-length", "0")))
        server.requests.append(time.monotonic())
        status, headers, delay = server.script
        time.sleep(delay)
        body = json.dumps(
            {
                "error": "overloaded",
                "message": "too many checks",
                "detail": [{"loc": ["body"], "msg": "x", "type": "overloaded"}],
                "request_id": "r1",
            }
        ).encode()
        try:
            self.send_response(status)
            for key, value in headers.items():
                self.send_header(key, value)
            self.send_header("content-type", "application/json")
            self.send_header("content-length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)
        except (BrokenPipeError, ConnectionResetError):  # the client gave up (its timeout)
            pass

    def log_message(self, *args: Any) -> None:
        pass


@pytest.fixture()
def scripted() -> Iterator[Any]:
    server: Any = ThreadingHTTPServer(("127.0.0.1", 0), _Scripted)
    server.requests, server.script = [], (503, {"Retry-After": "0.05"}, 0.0)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    server.url = f"http://127.0.0.1:{server.server_address[1]}"
    yield server
    server.shutdown()
    server.server_close()


def test_503_with_retry_after_is_retried_a_bounded_number_of_times(scripted: Any) -> None:
    pred, plans, _ = mixed_scene()
    scripted.script = (503, {"Retry-After": "100"}, 0.0)  # far too long: cut to max_retry_wait_s
    started = time.monotonic()
    with Client(scripted.url, retries=2, max_retry_wait_s=0.1) as client, pytest.raises(ServiceError) as err:
        client.check(pred, plans)
    assert len(scripted.requests) == 3 and time.monotonic() - started < 5.0
    assert np.diff(scripted.requests).min() >= 0.09  # it did wait between the attempts
    assert err.value.status == 503 and err.value.code == "overloaded" and err.value.locs == [("body",)]


def test_503_without_retry_after_and_4xx_are_not_retried(scripted: Any) -> None:
    pred, plans, _ = mixed_scene()
    for script in ((503, {}, 0.0), (422, {}, 0.0)):
        scripted.requests.clear()
        scripted.script = script
        with Client(scripted.url, retries=5) as client, pytest.raises(ServiceError):
            client.check(pred, plans)
        assert len(scripted.requests) == 1


def test_timeouts_and_unreachable_services_raise_quickly(scripted: Any) -> None:
    pred, plans, _ = mixed_scene()
    scripted.script = (200, {}, 3.0)
    started = time.monotonic()
    with Client(scripted.url, timeout=0.3) as client, pytest.raises(ServiceError) as slow:
        client.check(pred, plans)
    assert slow.value.status == 0 and slow.value.code == "timeout" and time.monotonic() - started < 2.5
    with (
        Client(f"http://127.0.0.1:{free_port()}", timeout=2.0) as client,
        pytest.raises(ServiceError) as gone,
    ):
        client.check(pred, plans)
    assert gone.value.status == 0 and gone.value.code == "unreachable"


def test_bad_client_arguments_are_named() -> None:
    with pytest.raises(ValueError, match="format = 'xml'"):
        Client("http://127.0.0.1:1", format="xml")
    with pytest.raises(ValueError, match="retries = -1"):
        Client("http://127.0.0.1:1", retries=-1)
    with pytest.raises(ValueError, match="max_retry_wait_s"):
        Client("http://127.0.0.1:1", max_retry_wait_s=float("nan"))


# -- polycheck check REQUEST [--url] -------------------------------------------------------------------------
def test_check_command_in_process_and_by_url_agree(live_server: Any, capsys: Any, tmp_path: Path) -> None:
    answers = []
    for args in (
        [str(PAYLOADS / "s1.json")],
        [str(PAYLOADS / "s1.arrays")],
        [str(PAYLOADS / "s1.arrays"), "--url", live_server.url],
    ):
        assert main(["check", *args, "--json"]) == 0
        answers.append(json.loads(capsys.readouterr().out)["results"])
    assert answers[0] == answers[1] == answers[2]
    assert main(["check", str(PAYLOADS / "s1.msgpack")]) == 0
    table = capsys.readouterr().out
    assert "200 plans, " in table and "p199" in table


def test_check_command_names_what_is_wrong(capsys: Any, tmp_path: Path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text(
        '{"prediction_time": 0, "horizon": 8, "ego": {"length": 1, "width": 1}, '
        '"plans": [{"id": "a", "time_step": 1.0, "poses": [[0, 0, 0], [1, 0, "x"]]}]}'
    )
    assert main(["check", str(bad)]) == 1
    assert "['body', 'plans', 0, 'poses', 1, 2]" in capsys.readouterr().err
    assert main(["check", str(tmp_path / "missing.json")]) == 2
    assert main(["check", str(tmp_path / "request.txt")]) == 2
