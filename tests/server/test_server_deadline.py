"""Bounded work in the service: the request deadline, a disconnecting client, slow bodies, encodings.

A real uvicorn process with one worker slot (``POLYCHECK_MAX_INFLIGHT=1``), so a slot that stayed busy
would hold up the next request. The heavy request is the S1 benchmark payload with 10x its plans and the
collision probability: seconds of work on one core. Bounds are hang detectors, never timings.
"""

from __future__ import annotations

import json
import math
import re
import socket
import time
from collections.abc import Iterator
from typing import Any

import httpx
import pytest
from server_support import JSON_HEADERS, PAYLOADS, LiveServer, mixed_request


@pytest.fixture(scope="module")
def one_slot_server() -> Iterator[LiveServer]:
    server = LiveServer(
        workers=1,
        POLYCHECK_MAX_INFLIGHT="1",
        POLYCHECK_MAX_QUEUE="4",
        POLYCHECK_REQUEST_TIMEOUT_S="120",
        POLYCHECK_MAX_WORK="1000000000",
    )
    try:
        server.wait_ready()
        yield server
    finally:
        server.stop()


def heavy_request() -> bytes:
    """The S1 actors (with scales) against 5,000 straight polynomial plans, with the probability."""
    body = json.loads((PAYLOADS / "s1.json").read_bytes())
    body["plans"] = [
        {
            "id": f"p{k}",
            "horizon": 8.0,
            "mean": [[0.0, 8.0 * (k % 31)], [-10.0 + 0.001 * k, 0.0], [0.0, 0.0], [1.0, 0.0]],
        }
        for k in range(5_000)
    ]
    for actor in body["actors"]:
        for mode in actor["modes"]:
            mode["log_scale"] = [[math.log(0.5), 0.5], [math.log(0.5), 0.5]]
    body["options"] = {"probability": True}
    return json.dumps(body).encode()


def metric(server: LiveServer, name: str, **labels: str) -> float:
    """The sum of a metric's samples over every label set that has ``labels``."""
    text = httpx.get(f"{server.url}/metrics", timeout=10.0).text
    total = 0.0
    for match in re.finditer(rf"^{re.escape(name)}(\{{[^}}]*\}})? (\S+)$", text, re.M):
        found = dict(re.findall(r'(\w+)="([^"]*)"', match.group(1) or ""))
        if all(found.get(k) == v for k, v in labels.items()):
            total += float(match.group(2))
    return total


def post(server: LiveServer, body: bytes, timeout: float = 120.0, **headers: str) -> httpx.Response:
    return httpx.post(
        f"{server.url}/v1/check", content=body, headers={**JSON_HEADERS, **headers}, timeout=timeout
    )


def small() -> bytes:
    return json.dumps(mixed_request()).encode()


@pytest.fixture(scope="module")
def heavy(one_slot_server: LiveServer) -> tuple[bytes, float]:
    """The heavy body and how long the server takes to answer it in full (s)."""
    body = heavy_request()
    started = time.perf_counter()
    full = post(one_slot_server, body)
    assert full.status_code == 200, full.text[:500]
    return body, time.perf_counter() - started


def test_the_deadline_stops_the_work_and_frees_the_slot(
    one_slot_server: LiveServer, heavy: tuple[bytes, float]
) -> None:
    heavy, full_s = heavy
    stops = metric(one_slot_server, "polycheck_deadline_stops_total")
    response = post(one_slot_server, heavy, **{"X-Request-Timeout": str(full_s / 20)})
    assert response.status_code == 503, response.text[:500]
    payload = response.json()
    assert (
        payload["error"] == "deadline_exceeded" and payload["request_id"] == response.headers["x-request-id"]
    )
    assert "X-Request-Timeout" in payload["message"] and payload["detail"][0]["loc"] == ["body"]
    assert metric(one_slot_server, "polycheck_deadline_stops_total") == stops + 1
    after = post(one_slot_server, small())
    assert after.status_code == 200
    # the slot was free at once: the next request did not wait for the stopped work
    queue_ms = float(re.search(r"queue;dur=([\d.]+)", after.headers["server-timing"]).group(1))  # type: ignore[union-attr]
    assert queue_ms < 1e3 * full_s / 2


def test_a_disconnected_client_cancels_its_work(
    one_slot_server: LiveServer, heavy: tuple[bytes, float]
) -> None:
    heavy, full_s = heavy
    disconnects = metric(one_slot_server, "polycheck_disconnects_total")
    errors = metric(one_slot_server, "polycheck_requests_total", route="/v1/check", status="500")
    with socket.create_connection(("127.0.0.1", one_slot_server.port)) as sock:
        head = (
            f"POST /v1/check HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
            f"Content-Length: {len(heavy)}\r\n\r\n"
        ).encode()
        sock.sendall(head + heavy)
        bound = time.monotonic() + 30.0
        while metric(one_slot_server, "polycheck_checks_running") < 1:  # the work has started
            assert time.monotonic() < bound, "the request never started"
            time.sleep(0.01)
    # the next request gets the slot long before the abandoned work would have ended
    sent = time.perf_counter()
    after = post(one_slot_server, small())
    waited = time.perf_counter() - sent
    assert after.status_code == 200
    assert waited < full_s / 2, (waited, full_s)
    bound = time.monotonic() + 30.0
    while metric(one_slot_server, "polycheck_disconnects_total") < disconnects + 1:
        assert time.monotonic() < bound, "the disconnect was never counted"
        time.sleep(0.05)
    assert metric(one_slot_server, "polycheck_checks_running") == 0
    assert metric(one_slot_server, "polycheck_requests_total", route="/v1/check", status="500") == errors
    assert "unhandled error" not in one_slot_server.output()


def test_a_body_that_never_arrives_is_408(one_slot_server: LiveServer) -> None:
    with socket.create_connection(("127.0.0.1", one_slot_server.port), timeout=30.0) as sock:
        sock.sendall(
            b"POST /v1/check HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
            b'X-Request-Timeout: 0.5\r\nContent-Length: 1000\r\n\r\n{"horizon": 8'
        )
        answer = b""
        while b"\r\n\r\n" not in answer:
            chunk = sock.recv(65536)
            assert chunk, "connection closed without an answer"
            answer += chunk
    assert answer.startswith(b"HTTP/1.1 408"), answer[:200]


@pytest.mark.parametrize(
    "headers, status, loc",
    [
        ({"Content-Encoding": "gzip"}, 415, ["header", "content-encoding"]),
        ({"X-Request-Timeout": "soon"}, 422, ["header", "x-request-timeout"]),
        ({"X-Request-Timeout": "-1"}, 422, ["header", "x-request-timeout"]),
        ({"X-Request-Timeout": "nan"}, 422, ["header", "x-request-timeout"]),
    ],
)
def test_bad_headers_are_named(
    one_slot_server: LiveServer, headers: dict[str, str], status: int, loc: list[Any]
) -> None:
    response = post(one_slot_server, small(), **headers)
    assert response.status_code == status, response.text
    assert response.json()["detail"][0]["loc"] == loc


def test_identity_encoding_and_a_generous_timeout_are_fine(one_slot_server: LiveServer) -> None:
    response = post(one_slot_server, small(), **{"Content-Encoding": "identity", "X-Request-Timeout": "1e9"})
    assert response.status_code == 200, response.text
