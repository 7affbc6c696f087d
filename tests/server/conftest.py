"""Fixtures of the service tests; the helpers live in server_support.py (a module name of its own, so
the test modules never import the repository's other conftest by mistake)."""

from __future__ import annotations

import os
import shutil
from collections.abc import Iterator

import pytest
from polycheck_server.app import create_app
from server_support import PAYLOADS, REPO, LiveServer, TestClient, make_settings, wait_ready


@pytest.fixture(scope="session")
def client() -> Iterator[TestClient]:
    """One ready in-process app with the default settings, shared by the session."""
    with TestClient(create_app(make_settings())) as c:
        wait_ready(c)
        yield c


@pytest.fixture(scope="session")
def s1_json() -> bytes:
    """The benchmark payload (benchmarks/make_payloads.py)."""
    return (PAYLOADS / "s1.json").read_bytes()


@pytest.fixture(scope="session")
def s1_msgpack() -> bytes:
    """The benchmark payload in msgpack."""
    return (PAYLOADS / "s1.msgpack").read_bytes()


@pytest.fixture(scope="session")
def live_server() -> Iterator[LiveServer]:
    """A real uvicorn service with two spawned workers (multiprocess metrics)."""
    metrics_dir = REPO / "results" / "tmp" / f"prometheus-{os.getpid()}"
    shutil.rmtree(metrics_dir, ignore_errors=True)
    metrics_dir.mkdir(parents=True)
    server = LiveServer(workers=2, PROMETHEUS_MULTIPROC_DIR=str(metrics_dir))
    server.metrics_dir = metrics_dir
    try:
        server.wait_ready()
        yield server
    finally:
        server.stop()
