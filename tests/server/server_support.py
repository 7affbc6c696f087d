"""Helpers of the service tests: in-process apps, a real uvicorn process, request builders."""

from __future__ import annotations

import copy
import json
import os
import socket
import subprocess
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import httpx

with warnings.catch_warnings():  # starlette 1.x prefers httpx2 for its TestClient; httpx still works
    warnings.filterwarnings("ignore", message="Using `httpx` with `starlette.testclient` is deprecated")
    from fastapi.testclient import TestClient

from polycheck_server.settings import Settings

REPO = Path(__file__).resolve().parents[2]
PAYLOADS = REPO / "benchmarks" / "payloads"
JSON_HEADERS = {"content-type": "application/json"}
PREDICTION_TIME = 1765533600.0


def make_settings(**overrides: Any) -> Settings:
    """Settings for an in-process app: no plug-ins (another team's may be installed), plain logging."""
    # a generous deadline: with warm-up off, a test's first check loads (or compiles) the kernels inside
    # the request; the deadline itself is tested against a live server (test_server_deadline.py)
    base: dict[str, Any] = {"plugins": "", "log_json": True, "log_level": "info", "request_timeout_s": 600}
    base.update(overrides)
    return Settings(**base)


def wait_ready(client: TestClient, timeout: float = 240.0) -> None:
    """Poll /readyz until the kernels are compiled (loaded from numba's cache: about a second)."""
    deadline = time.monotonic() + timeout
    while client.get("/readyz").status_code != 200:
        assert time.monotonic() < deadline, "the service did not become ready"
        time.sleep(0.05)


def post_json(client: Any, path: str, body: Any, **headers: str) -> httpx.Response:
    """POST ``body`` (an object, or str/bytes sent verbatim) as JSON."""
    content = body if isinstance(body, (str, bytes)) else json.dumps(body)
    response: httpx.Response = client.post(path, content=content, headers={**JSON_HEADERS, **headers})
    return response


def straight_poses(x0: float, y0: float, yaw: float, speed: float, n: int, step: float) -> list[list[float]]:
    """``n`` poses of a constant-velocity motion, ``step`` s apart."""
    import math

    return [
        [x0 + speed * step * k * math.cos(yaw), y0 + speed * step * k * math.sin(yaw), yaw] for k in range(n)
    ]


def mixed_request() -> dict[str, Any]:
    """Polynomial + waypoint actors (one with both kinds of modes, of different degrees and lengths),
    ragged plans (waypoints with time_step and with times, polynomial plans of two degrees), a circle, a
    convex polygon and a static polygon; plan clock 0.08 s after the prediction clock."""
    return {
        "prediction_time": PREDICTION_TIME,
        "plan_start_time": PREDICTION_TIME + 0.08,
        "horizon": 8.0,
        "actors": [
            {
                "id": "17",
                "type": "vehicle",
                "scale_frame": 0.31,
                "shape": {"type": "box", "length": 4.8, "width": 1.9},
                "modes": [
                    {
                        "probability": 0.7,
                        "mean": [
                            [40.0, -48.0, 0.0, 0.0],
                            [0.5, 0.0, 0.0, 0.0],
                            [0.0, 0.0, 0.0, 0.0],
                            [-1.0, 0.0, 0.0, 0.0],
                        ],
                        "log_scale": [[-1.0, 0.8], [-1.2, 0.6]],
                    },
                    {
                        "probability": 0.3,
                        "time_step": 0.1,
                        "poses": straight_poses(40.0, 3.5, 3.1416, 5.0, 61, 0.1),
                        "scales": [[0.3 + 0.01 * k, 0.3] for k in range(61)],
                    },
                ],
            },
            {
                "id": "ped",
                "type": "pedestrian",
                "shape": {"type": "circle", "radius": 0.35},
                "modes": [
                    {
                        "probability": 1.0,
                        "times": [0.0, 1.0, 2.5, 4.0, 6.0],
                        "poses": [
                            [20.0, -6.0, 1.57],
                            [20.0, -4.6, 1.57],
                            [20.0, -2.5, 1.57],
                            [20.0, -0.4, 1.57],
                            [20.0, 2.4, 1.57],
                        ],
                    }
                ],
            },
            {
                "id": "cart",
                "type": "other",
                "shape": {
                    "type": "polygon",
                    "points": [[1.5, 0.0], [0.5, 0.9], [-1.2, 0.8], [-1.2, -0.8], [0.5, -0.9]],
                },
                "modes": [
                    {"probability": 0.5, "mean": [[60.0, -20.0], [-2.0, 4.0], [0.0, 0.3], [1.0, 0.0]]},
                    {
                        "probability": 0.4,
                        "mean": [[60.0, -10.0, -5.0], [-2.0, 0.0, 0.0], [0.0, 0.0, 0.0], [-1.0, 0.0, 0.0]],
                    },
                ],
            },
        ],
        "ego": {"length": 4.9, "width": 1.95, "ref_offset": 1.4},
        "plans": [
            {"id": "fast", "time_step": 0.1, "poses": straight_poses(0.0, 0.0, 0.0, 10.0, 81, 0.1)},
            {"id": "slow", "time_step": 0.1, "poses": straight_poses(0.0, 0.0, 0.0, 3.0, 81, 0.1)},
            {"id": "short", "time_step": 0.2, "poses": straight_poses(0.0, 0.0, 0.05, 6.0, 21, 0.2)},
            {
                "id": "timed",
                "times": [0.0, 0.5, 1.5, 3.0, 5.0],
                "poses": [
                    [0.0, 0.0, 0.0],
                    [4.0, 0.1, 0.02],
                    [12.0, 0.5, 0.05],
                    [24.0, 1.2, 0.06],
                    [40.0, 2.4, 0.06],
                ],
            },
            {"id": "poly-linear", "mean": [[0.0, 64.0], [0.0, 0.0], [0.0, 0.0], [1.0, 0.0]], "horizon": 8.0},
            {
                "id": "poly-cubic",
                "mean": [
                    [0.0, 30.0, 5.0, -1.0],
                    [0.0, -8.0, 0.0, 0.0],
                    [0.0, -0.6, 0.0, 0.0],
                    [1.0, 0.0, -0.1, 0.0],
                ],
                "horizon": 6.0,
            },
            {"id": "left", "time_step": 0.1, "poses": straight_poses(0.0, 0.0, 1.2, 4.0, 81, 0.1)},
            {"id": "right", "time_step": 0.1, "poses": straight_poses(0.0, 0.0, -0.08, 8.0, 81, 0.1)},
        ],
        "static_obstacles": [
            {"id": "kerb", "polygon": [[30.0, -3.0], [36.0, -3.0], [36.0, -2.2], [33.0, -1.9], [30.0, -2.2]]}
        ],
        "options": {"detail": True},
    }


def variant(base: dict[str, Any], **options: Any) -> dict[str, Any]:
    """A deep copy of ``base`` with ``options`` merged in."""
    out = copy.deepcopy(base)
    out["options"] = {**out.get("options", {}), **options}
    return out


def free_port() -> int:
    """A free TCP port on the loopback interface."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class LiveServer:
    """``polycheck serve`` in a subprocess on a free loopback port."""

    def __init__(self, workers: int = 1, **env: str) -> None:
        self.workers = workers
        self.metrics_dir: Path | None = None
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        environment = {k: v for k, v in os.environ.items() if not k.startswith(("POLYCHECK_", "PROMETHEUS_"))}
        environment.update({"POLYCHECK_PLUGINS": "", "POLYCHECK_LOG_LEVEL": "warning", **env})
        self.log = REPO / "results" / "tmp"
        self.log.mkdir(parents=True, exist_ok=True)
        self.log_file = (self.log / f"server-{self.port}.log").open("wb")
        polycheck = Path(sys.executable).with_name("polycheck")
        self.process = subprocess.Popen(
            [
                str(polycheck),
                "serve",
                "--host",
                "127.0.0.1",
                "--port",
                str(self.port),
                "--workers",
                str(workers),
            ],
            env=environment,
            stdout=self.log_file,
            stderr=subprocess.STDOUT,
        )

    def wait_ready(self, timeout: float = 240.0) -> None:
        """Poll /readyz (a new connection each time, so every worker gets asked) until it has answered 200
        many times in a row; fail with the server's log if it dies or times out."""
        deadline = time.monotonic() + timeout
        streak = 0
        while True:
            assert self.process.poll() is None, f"server exited: {self.output()}"
            try:
                streak = streak + 1 if httpx.get(f"{self.url}/readyz", timeout=2.0).status_code == 200 else 0
            except httpx.TransportError:
                streak = 0
            if streak >= 1 + 15 * (self.workers - 1):
                return
            assert time.monotonic() < deadline, f"server not ready: {self.output()}"
            time.sleep(0.1 if streak == 0 else 0.01)

    def output(self) -> str:
        """What the server printed so far."""
        self.log_file.flush()
        return (self.log / f"server-{self.port}.log").read_text(errors="replace")[-4000:]

    def stop(self) -> None:
        """SIGTERM (graceful), then SIGKILL if it hangs."""
        self.process.terminate()
        try:
            self.process.wait(timeout=20)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait(timeout=10)
        self.log_file.close()
