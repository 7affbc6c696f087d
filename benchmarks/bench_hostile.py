"""Hostile-but-valid requests against a real ``polycheck serve`` pinned to one core (the bounded-work issue).

    python benchmarks/bench_hostile.py [--out DIR] [--repeats 3] [--requests 120] [--quick]

Starts ``polycheck serve --host 127.0.0.1 --port N --workers 1`` on a free loopback port, pinned to one
core (``os.sched_setaffinity`` in the child before exec, so the service sizes its admission to 1 slot),
default settings (the request deadline POLYCHECK_REQUEST_TIMEOUT_S and every cost-model budget at their
defaults, read from ``polycheck_server.settings`` and recorded) with every plug-in loaded
(``POLYCHECK_PLUGINS`` unset, so ``/v1/predict`` is there; ``/readyz`` 200 also waits for the model). The
client pins itself to the other cores when there are any. Then:

1. **The corpus.** Every case of the issue's list, built here, is posted ``--repeats`` times (httpx,
   60 s client timeout, so a hang shows as a timeout): static polygons (combs of 203 and 403 vertices, a
   10,000-vertex star, 3 x 9,000 vertices), the README's collision-checking example with tiny Laplace
   scales and the probability, a fast-turning actor with the default clearance, ``/v1/fit`` on 10,000 and
   1,000 waypoints, ``options.fit_degree`` on 1,001, fits of 1e-30 m scales and of +-1e7 m zig-zags, a
   compound of 16 convex 256-gons against 2,000 and 200 plans, ``/v1/predict`` with 2,000 and 2,001 actors
   and a 1.4e-17 s step, a 1.87 MB body over the work budget, a request at the work budget (with and without
   the probability) and the protocol cases (a body shorter than its Content-Length on a raw socket,
   ``Content-Encoding: gzip``, duplicate JSON keys, ``options.times`` past the horizon, a plan ending
   before ``prediction_time``). Per case: HTTP status, ``error`` code, median and max wall time.
2. **Latency of a valid check.** The S1 payload (``benchmarks/payloads/s1.json``; ``make_payloads.py``
   makes it) ``--requests`` times in a row on a quiet server, then the same while a second thread posts the
   corpus in a loop: p50 / p99 of each and p99 loaded / p99 quiet.
3. **No slot held after a disconnect.** A heavy check (kernel work: the at-budget request with the
   probability; python-fcl work: the compound actor against 240 plans) on a raw socket, closed 0 s (and,
   in a full run, 0.5 s and 1 s) after ``/metrics`` shows ``polycheck_checks_running 1``; the time until
   it is back to 0, against the time the same request holds the slot when posted normally.

Targets (issue "bounded work", one core): every case answered (4xx, 503 or 200) within 2 s; the
concurrent valid check's p99 <= 3 x its quiet p99; 0 slots held after a disconnect. Writes
``DIR/hostile.json`` (machine, CPU, load average, every row, the latency figures, the targets) and
``DIR/hostile.md`` and prints the markdown. Default ``--out out/benchmarks``; the committed figures are in
``benchmarks/results`` (``python benchmarks/bench_hostile.py --out benchmarks/results``).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import re
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from importlib.metadata import version
from pathlib import Path
from typing import Any

import httpx
import numpy as np

REPO = Path(__file__).resolve().parent.parent
PAYLOADS = REPO / "benchmarks" / "payloads"
JSON = "application/json"
PREDICTION_TIME = 1765533600.0
#: Client timeout (s): a case slower than this is recorded as a hang, and the next repeats are skipped.
CLIENT_TIMEOUT_S = 60.0
#: The issue's bound on every answer (s, one core).
ANSWER_BOUND_S = 2.0
#: The issue's bound on p99 loaded / p99 quiet of the valid check.
LATENCY_RATIO_BOUND = 3.0
#: The core the server runs on.
SERVER_CORE = 0


# -- the machine ---------------------------------------------------------------------------------------------
def loadavg() -> list[float]:
    """The 1, 5 and 15 min load averages."""
    return [float(v) for v in Path("/proc/loadavg").read_text().split()[:3]]


def source_state() -> dict[str, Any]:
    """The commit and the files changed in the work tree (the server runs this tree: an editable install)."""

    def git(*args: str) -> str:
        done = subprocess.run(["git", *args], cwd=REPO, capture_output=True, text=True, check=False)
        return done.stdout

    changed = [line[3:] for line in git("status", "--porcelain", "--untracked-files=no").splitlines() if line]
    return {"commit": git("rev-parse", "--short", "HEAD").strip(), "uncommitted_changes": changed}


def service_defaults() -> dict[str, Any]:
    """The defaults of the settings this benchmark depends on (from the installed service)."""
    from polycheck_server.settings import Settings  # type: ignore[import-not-found,unused-ignore]

    names = ("request_timeout_s", "max_work", "max_shape_work", "max_static_vertices", "max_fit_work")
    return {name: Settings.model_fields[name].default for name in names}


def machine() -> dict[str, Any]:
    """CPU, cores, versions (as ``bench_server.py`` describes the machine)."""
    model = "unknown"
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            model = line.split(":", 1)[1].strip()
            break
    names = ("numpy", "numba", "fastapi", "starlette", "uvicorn", "pydantic", "httpx", "torch", "polycheck")
    versions = {}
    for name in names:
        try:
            versions[name] = version(name)
        except Exception:
            versions[name] = "not installed"
    return {
        "cpu": model,
        "cores_online": os.cpu_count(),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "versions": versions,
        "note": "shared VM: other jobs ran on the same cores during the run (see loadavg)",
    }


# -- the server ----------------------------------------------------------------------------------------------
def free_port() -> int:
    """A free TCP port on the loopback interface."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Server:
    """``polycheck serve`` in a subprocess on one core, default settings, every plug-in loaded."""

    def __init__(self, core: int) -> None:
        self.core = core
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        env = {k: v for k, v in os.environ.items() if not k.startswith(("POLYCHECK_", "PROMETHEUS_"))}
        env["POLYCHECK_LOG_LEVEL"] = "warning"
        self.log_path = Path(tempfile.mkdtemp(prefix="bench-hostile-")) / f"server-{self.port}.log"
        self.log_file = self.log_path.open("wb")
        polycheck = Path(sys.executable).with_name("polycheck")
        command = [str(polycheck), "serve", "--host", "127.0.0.1", "--port", str(self.port), "--workers", "1"]
        self.process = subprocess.Popen(
            command,
            env=env,
            stdout=self.log_file,
            stderr=subprocess.STDOUT,
            preexec_fn=lambda: os.sched_setaffinity(0, {core}),
        )
        self.command = " ".join(["taskset -c", str(core), "polycheck", *command[1:]])

    def wait_ready(self, timeout: float = 300.0) -> float:
        """Poll /readyz until 200 (kernels compiled, model loaded); the seconds it took."""
        started = time.monotonic()
        while True:
            if self.process.poll() is not None:
                raise SystemExit(f"server exited: {self.output()}")
            try:
                if httpx.get(f"{self.url}/readyz", timeout=2.0).status_code == 200:
                    return time.monotonic() - started
            except httpx.TransportError:
                pass
            if time.monotonic() - started > timeout:
                raise SystemExit(f"server not ready after {timeout:.0f} s: {self.output()}")
            time.sleep(0.2)

    def alive(self) -> bool:
        """Whether the process still runs."""
        return self.process.poll() is None

    def output(self) -> str:
        """The server's log so far."""
        if not self.log_file.closed:
            self.log_file.flush()
        return self.log_path.read_text(errors="replace")

    def stop(self) -> None:
        """SIGTERM, then SIGKILL if it hangs."""
        self.process.terminate()
        try:
            self.process.wait(timeout=20)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait(timeout=10)
        self.log_file.close()


def metrics_text(url: str) -> str:
    """The /metrics exposition."""
    return httpx.get(f"{url}/metrics", timeout=10.0).text


def metric(text: str, name: str, **labels: str) -> float:
    """The sum of a metric's samples over every label set that has ``labels``."""
    total = 0.0
    for match in re.finditer(rf"^{re.escape(name)}(\{{[^}}]*\}})? (\S+)$", text, re.M):
        found = dict(re.findall(r'(\w+)="([^"]*)"', match.group(1) or ""))
        if all(found.get(k) == v for k, v in labels.items()):
            total += float(match.group(2))
    return total


def rejections(text: str) -> dict[str, float]:
    """Refusals by cause (``polycheck_rejected_total{reason}``)."""
    out: dict[str, float] = {}
    for match in re.finditer(r'^polycheck_rejected_total\{reason="([^"]*)"\} (\S+)$', text, re.M):
        if float(match.group(2)) > 0:
            out[match.group(1)] = float(match.group(2))
    return out


def server_errors(text: str) -> dict[str, float]:
    """Requests answered with a 5xx, by status (from ``polycheck_requests_total``)."""
    out: dict[str, float] = {}
    for match in re.finditer(r"^polycheck_requests_total\{([^}]*)\} (\S+)$", text, re.M):
        labels = dict(re.findall(r'(\w+)="([^"]*)"', match.group(1)))
        status = labels.get("status", "")
        if status.startswith("5") and float(match.group(2)) > 0:
            out[status] = out.get(status, 0.0) + float(match.group(2))
    return out


# -- request bodies ------------------------------------------------------------------------------------------
def dumps(body: Any) -> bytes:
    """Compact JSON."""
    return json.dumps(body, separators=(",", ":")).encode()


def readme_http() -> dict[str, Any]:
    """The README's ``POST /v1/check`` example (HTTP service section): 2 actors, 2 plans, a kerb."""
    return {
        "prediction_time": PREDICTION_TIME,
        "plan_start_time": PREDICTION_TIME + 0.08,
        "horizon": 8.0,
        "actors": [
            {
                "id": "17",
                "type": "vehicle",
                "scale_frame": 0.0,
                "shape": {"type": "box", "length": 4.8, "width": 1.9},
                "modes": [
                    {
                        "probability": 0.7,
                        "mean": [[40, -48], [0.5, 0], [0, 0], [-1, 0]],
                        "log_scale": [[-1.0, 0.8], [-1.2, 0.6]],
                    },
                    {
                        "probability": 0.3,
                        "time_step": 1.0,
                        "poses": [[40, 3.5, 3.1416], [35, 3.5, 3.1416], [30, 3.5, 3.1416], [25, 3.5, 3.1416]],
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
                        "times": [0, 2, 4],
                        "poses": [[20, -6, 1.57], [20, -2, 1.57], [20, 2, 1.57]],
                    }
                ],
            },
        ],
        "ego": {"length": 4.9, "width": 1.95, "ref_offset": 1.4},
        "plans": [
            {
                "id": "keep",
                "time_step": 1.0,
                "poses": [[0, 0, 0], [10, 0, 0], [20, 0, 0], [30, 0, 0], [40, 0, 0]],
            },
            {"id": "crawl", "mean": [[0, 8], [0, 0], [0, 0], [1, 0]], "horizon": 8.0},
        ],
        "static_obstacles": [{"id": "kerb", "polygon": [[30, -3], [36, -3], [36, -2.2], [30, -2.2]]}],
        "options": {"margin": 0.1, "detail": True},
    }


def comb(teeth: int, x0: float = 2.0, y0: float = -10.0) -> list[list[float]]:
    """A comb of ``4 teeth + 3`` vertices: a strip along x with thin teeth pointing +y (towards the plans
    along y = 0, their tips 4 m below; the first tooth is the strip's left end), a notch in the bottom."""
    ring = [(0.0, 0.0), (float(teeth), -0.2), (2.0 * teeth, 0.0), (2.0 * teeth, 1.0)]
    for k in reversed(range(teeth)):
        x = 2.0 * k
        ring += [(x + 1.5, 1.0), (x + 1.5, 6.0)] + ([(x + 0.5, 6.0), (x + 0.5, 1.0)] if k else [(0.0, 6.0)])
    assert len(ring) == 4 * teeth + 3, len(ring)
    return [[x0 + x, y0 + y] for x, y in ring]


def star(n_vertices: int, centre: tuple[float, float], r_in: float, r_out: float, seed: int = 3) -> list[Any]:
    """A star of ``n_vertices`` vertices, radii jittered (seeded)."""
    rng = np.random.default_rng(seed)
    angles = np.linspace(0.0, 2.0 * np.pi, n_vertices, endpoint=False)
    radius = np.where(np.arange(n_vertices) % 2 == 0, r_out, r_in) * rng.uniform(0.9, 1.1, n_vertices)
    xy = np.stack([centre[0] + radius * np.cos(angles), centre[1] + radius * np.sin(angles)], -1)
    out: list[Any] = np.round(xy, 4).tolist()
    return out


def regular(n: int, radius: float, x: float = 0.0, y: float = 0.0) -> list[list[float]]:
    """A convex regular ``n``-gon."""
    return [
        [
            round(x + radius * math.cos(2 * math.pi * k / n), 6),
            round(y + radius * math.sin(2 * math.pi * k / n), 6),
        ]
        for k in range(n)
    ]


def with_static(polygons: list[list[list[float]]]) -> bytes:
    """The README request with ``polygons`` as its static obstacles."""
    body = readme_http()
    body["static_obstacles"] = [{"id": f"s{k}", "polygon": p} for k, p in enumerate(polygons)]
    return dumps(body)


def readme_check(log_b: float) -> bytes:
    """The README's collision-checking example (2 actors x 2 cubic modes, 3 waypoint plans) as a request,
    every ``log_scale`` row ``[log_b, 0]``, with the probability."""
    zero = [0.0, 0.0, 0.0, 0.0]
    lead = {"c_x": [20.0, 16.0, 0.0, 0.0], "s": zero, "c": [1.0, 0.0, 0.0, 0.0]}
    cross = {"c_x": [30.0, 0.0, 0.0, 0.0], "s": [1.0, 0.0, 0.0, 0.0], "c": zero}
    rows = [[log_b, 0.0], [log_b, 0.0]]
    actors = [
        {
            "id": "lead",
            "type": "vehicle",
            "scale_frame": 0.0,
            "shape": {"type": "box", "length": 4.5, "width": 1.9},
            "modes": [
                {"probability": p, "mean": [lead["c_x"], c_y, lead["s"], lead["c"]], "log_scale": rows}
                for p, c_y in ((0.6, zero), (0.4, [0.0, 10.5, -7.0, 0.0]))
            ],
        },
        {
            "id": "crossing",
            "type": "vehicle",
            "scale_frame": math.pi / 2,
            "shape": {"type": "box", "length": 4.5, "width": 1.9},
            "modes": [
                {"probability": p, "mean": [cross["c_x"], c_y, cross["s"], cross["c"]], "log_scale": rows}
                for p, c_y in ((0.7, [-20.0, 40.0, 0.0, 0.0]), (0.3, [-20.0, 24.0, 0.0, 0.0]))
            ],
        },
    ]
    times = np.linspace(0.0, 8.0, 81)
    xs = [5.0 * times, np.minimum(5.0 * times, 10.0), 3.0 * times]
    ys = [0.0 * times, 0.0 * times, -3.5 * np.clip(times / 3.0, 0.0, 1.0)]
    plans = [
        {"id": name, "time_step": 0.1, "poses": np.round(np.stack([x, y, 0 * x], -1), 6).tolist()}
        for name, x, y in zip(("keep", "brake", "swerve"), xs, ys, strict=True)
    ]
    return dumps(
        {
            "prediction_time": PREDICTION_TIME,
            "horizon": 8.0,
            "actors": actors,
            "ego": {"length": 4.8, "width": 1.9, "ref_offset": 1.3},
            "plans": plans,
            "options": {"probability": True},
        }
    )


def fast_turning(eps: float = 0.03) -> bytes:
    """A box actor at rest whose (s, c) = i eps + (1 + 0.3 i)(tau - 1.7 s / 4 s): its heading turns by
    about pi around t = 1.7 s, inside one 0.5 s slab, while |(s, c)| stays at about eps (>= 1e-2); the ego
    drives past at 10 m/s. Default options (clearance on): this hung before the fix."""
    horizon, t_flip = 4.0, 1.7
    tau0 = t_flip / horizon
    z0, z1 = 1j * eps - (1 + 0.3j) * tau0, 1 + 0.3j
    x = 10.0 * t_flip - 40.0
    times = np.linspace(0.0, horizon, 41)
    poses = np.stack([10.0 * times - 40.0, 0.0 * times, 0.0 * times], -1)
    return dumps(
        {
            "prediction_time": PREDICTION_TIME,
            "horizon": horizon,
            "actors": [
                {
                    "id": "turner",
                    "type": "vehicle",
                    "shape": {"type": "box", "length": 4.5, "width": 1.9},
                    "modes": [
                        {
                            "probability": 1.0,
                            "mean": [[x, 0.0], [5.5, 0.0], [z0.imag, z1.imag], [z0.real, z1.real]],
                        }
                    ],
                }
            ],
            "ego": {"length": 4.5, "width": 2.0},
            "plans": [{"id": "pass", "time_step": 0.1, "poses": np.round(poses, 6).tolist()}],
        }
    )


def curvy_poses(n: int, step: float) -> list[list[float]]:
    """``n`` poses ``step`` s apart of a weaving path at 10 m/s (x, y, yaw)."""
    t = np.arange(n) * step
    x, y = 10.0 * t, 2.0 * np.sin(0.5 * t)
    yaw = np.arctan2(np.cos(0.5 * t), 10.0)
    out: list[list[float]] = np.round(np.stack([x, y, yaw], -1), 5).tolist()
    return out


def fit_body(poses: list[list[float]], step: float, **extra: Any) -> bytes:
    """A ``/v1/fit`` body of one box actor with one waypoint mode (``extra``: mode fields, or ``degree``)."""
    mode = {"probability": 1.0, "time_step": step, "poses": poses}
    top = {k: v for k, v in extra.items() if k in ("degree", "horizon", "max_error")}
    mode.update({k: v for k, v in extra.items() if k not in top})
    actor = {
        "id": "a",
        "type": "vehicle",
        "shape": {"type": "box", "length": 4.5, "width": 1.9},
        "modes": [mode],
    }
    return dumps({**top, "actors": [actor]})


def fitted_check(n: int) -> bytes:
    """The README request with actor 17's waypoint mode of ``n`` poses over 8 s and ``fit_degree`` 8 (the
    pedestrian's waypoints extended to 8 s)."""
    body = readme_http()
    step = 8.0 / (n - 1)
    body["actors"][0]["modes"][1] = {
        "probability": 0.3,
        "time_step": round(step, 9),
        "poses": [[round(40.0 - 5.0 * k * step, 5), 3.5, 3.1416] for k in range(n)],
    }
    # the pedestrian's waypoints reach the horizon too, 9 of them (a fit may not extrapolate, and degree 8
    # needs 9 waypoints: 422 otherwise)
    body["actors"][1]["modes"][0].update(
        times=list(range(9)), poses=[[20, -6 + 2 * k, 1.57] for k in range(9)]
    )
    body["options"]["fit_degree"] = 8
    return dumps(body)


def compound_check(n_plans: int) -> bytes:
    """One actor shaped as a compound of 16 convex 256-gons (one polynomial mode) against ``n_plans``
    straight polynomial plans: shape_work = plans x 4,096."""
    parts = [
        {"type": "polygon", "points": regular(256, 1.0, 2.2 * (k % 4), 2.2 * (k // 4))} for k in range(16)
    ]
    plans = [
        {
            "id": f"p{k}",
            "horizon": 8.0,
            "mean": [[0.0, 20.0 + 0.05 * k], [0.0, 0.01 * (k % 50)], [0.0, 0.0], [1.0, 0.0]],
        }
        for k in range(n_plans)
    ]
    return dumps(
        {
            "prediction_time": PREDICTION_TIME,
            "horizon": 8.0,
            "actors": [
                {
                    "id": "odd",
                    "type": "other",
                    "shape": {"type": "compound", "parts": parts},
                    "modes": [
                        {"probability": 1.0, "mean": [[40.0, -10.0], [-4.0, 6.0], [0.0, 0.0], [1.0, 0.0]]}
                    ],
                }
            ],
            "ego": {"length": 4.8, "width": 1.9, "ref_offset": 1.3},
            "plans": plans,
        }
    )


def history(x0: float, y0: float, yaw: float, speed: float, n: int = 11, step: float = 0.1) -> dict[str, Any]:
    """A constant-velocity history of ``n`` samples ending at t = 0."""
    times = [round(-step * (n - 1 - k), 6) for k in range(n)]
    poses = [
        [round(x0 + speed * t * math.cos(yaw), 4), round(y0 + speed * t * math.sin(yaw), 4), yaw]
        for t in times
    ]
    return {"times": times, "poses": poses}


def predict_body(n_actors: int) -> dict[str, Any]:
    """``n_actors`` vehicles on a grid (50 per row, 10 m apart; rows 4 m apart), 1 s of history at 10 Hz."""
    actors = [
        {
            "id": f"car-{i}",
            "type": "vehicle",
            "shape": {"type": "box", "length": 4.5, "width": 1.9},
            **history(10.0 * (i % 50), 4.0 * (i // 50), 0.0, 8.0 + 0.001 * i),
        }
        for i in range(n_actors)
    ]
    return {"prediction_time": PREDICTION_TIME, "actors": actors}


def predict_tiny_step() -> bytes:
    """Three actors; the second's last two samples 1.4e-17 s apart (the other histories end 0.05 s later)."""
    body = predict_body(3)
    for actor in body["actors"]:
        actor["times"] = [round(t + 0.05, 6) for t in actor["times"]]
    car = body["actors"][1]
    car["times"][-1] = 0.0
    car["times"][-2] = -1.4e-17
    return dumps(body)


def s1_actors(scales: bool) -> dict[str, Any]:
    """The S1 payload (50 cubic actors, one mode each), its log-scales set when ``scales``."""
    body: dict[str, Any] = json.loads((PAYLOADS / "s1.json").read_bytes())
    if scales:
        for actor in body["actors"]:
            for mode in actor["modes"]:
                mode["log_scale"] = [[math.log(0.5), 0.5], [math.log(0.5), 0.5]]
    return body


def polynomial_plans(n: int) -> list[dict[str, Any]]:
    """``n`` straight polynomial plans over 8 s (as in ``tests/server/test_server_deadline.py``)."""
    return [
        {
            "id": f"p{k}",
            "horizon": 8.0,
            "mean": [[0.0, 8.0 * (k % 31)], [round(-10.0 + 0.001 * k, 4), 0.0], [0.0, 0.0], [1.0, 0.0]],
        }
        for k in range(n)
    ]


def over_budget_body(target_bytes: int = 1_870_000) -> bytes:
    """The S1 actors (50 modes, 8 s: 80 steps) against 13,000 waypoint plans (52,000,000 > 50,000,000),
    the plans' waypoints (0.5 s apart) padded so that the body is about ``target_bytes``."""
    body = s1_actors(scales=False)
    n_plans = 13_000

    def build(n_poses: int, longer: int) -> bytes:
        short, long = curvy_poses(n_poses, 0.5), curvy_poses(n_poses + 1, 0.5)
        body["plans"] = [
            {"id": f"p{k}", "time_step": 0.5, "poses": long if k < longer else short} for k in range(n_plans)
        ]
        return dumps(body)

    n_poses = 1
    while len(build(n_poses + 1, 0)) <= target_bytes:
        n_poses += 1
    size, per_pose = len(build(n_poses, 0)), (len(build(n_poses, n_plans)) - len(build(n_poses, 0))) / n_plans
    return build(n_poses, min(n_plans, round((target_bytes - size) / per_pose)))


def at_budget_body(probability: bool) -> bytes:
    """The S1 actors against 12,500 polynomial plans: work = 12,500 x 50 modes x 80 steps = 50,000,000,
    exactly POLYCHECK_MAX_WORK; with ``probability`` the modes get scales and the bound is computed."""
    body = s1_actors(scales=probability)
    body["plans"] = polynomial_plans(12_500)
    if probability:
        body["options"] = {"probability": True}
    return dumps(body)


def heavy_checks() -> list[tuple[str, bytes]]:
    """The disconnect probes: work in the kernels (the at-budget request with the probability, about 2 s
    on one core) and in the python-fcl path (the compound actor against 240 plans, shape_work 983,040:
    longer than the 2 s deadline)."""
    return [
        ("kernels: 12,500 plans x 50 modes, probability", at_budget_body(True)),
        ("python-fcl: compound 16 x 256-gon vs 240 plans", compound_check(240)),
    ]


def duplicate_keys() -> bytes:
    """The README request with ``plans`` twice: first [keep], then [crawl] (JSON allows it; RFC 8259 says
    the names SHOULD be unique)."""
    body = readme_http()
    keep, crawl = body.pop("plans")
    text = json.dumps(body)
    return f'{text[:-1]}, "plans": [{json.dumps(keep)}], "plans": [{json.dumps(crawl)}]}}'.encode()


def times_past_horizon() -> bytes:
    """``options.times`` all after the 8 s horizon."""
    body = readme_http()
    body["options"]["times"] = [9.0, 10.0, 11.0]
    return dumps(body)


def plan_before_prediction() -> bytes:
    """The plan clock 100 s before the prediction clock: every plan ends before ``prediction_time``."""
    body = readme_http()
    body["plan_start_time"] = PREDICTION_TIME - 100.0
    return dumps(body)


# -- the corpus ----------------------------------------------------------------------------------------------
@dataclass
class Case:
    """One hostile request: what it is, what the issue says it did, and how to send it."""

    name: str
    group: str
    route: str
    body: bytes
    was: str
    expect: str
    headers: dict[str, str] = field(default_factory=dict)
    raw_short_body: bool = False  # sent on a raw socket, shorter than its Content-Length


def corpus() -> list[Case]:
    """Every case of the issue's list (bodies built here)."""
    cases: list[Case] = []

    def add(name: str, group: str, route: str, body: bytes, was: str, expect: str, **kw: Any) -> None:
        cases.append(Case(name, group, route, body, was, expect, **kw))

    g = "1 static polygons"
    add("comb, 203 vertices", g, "/v1/check", with_static([comb(50)]), "170 s", "200")
    add("comb, 403 vertices", g, "/v1/check", with_static([comb(100)]), "-", "200")
    add(
        "star, 10,000 vertices",
        g,
        "/v1/check",
        with_static([star(10_000, (60.0, 40.0), 20.0, 30.0)]),
        "-",
        "200",
    )
    add(
        "3 x 9,000-vertex polygons",
        g,
        "/v1/check",
        with_static([regular(9000, 5.0, 60.0 + 20.0 * k, 30.0) for k in range(3)]),
        "-",
        "413 static_vertices",
    )
    g = "2 tiny Laplace scales"
    for log_b, was in ((-16.0, "0.65 s"), (-20.0, "20 s"), (-50.0, "never finished")):
        add(
            f"README example, log_scale {log_b:g}, probability",
            g,
            "/v1/check",
            readme_check(log_b),
            was,
            "200",
        )
    add("README example, log_scale 30 (b = 1e13 m)", g, "/v1/check", readme_check(30.0), "-", "422")
    g = "3 fast-turning actor"
    add("heading flips in a slab, |(s, c)| ~ 0.03, clearance", g, "/v1/check", fast_turning(), "hung", "200")
    g = "4 fitting"
    add(
        "fit: 1 mode of 10,000 waypoints",
        g,
        "/v1/fit",
        fit_body(curvy_poses(10_000, 0.01), 0.01),
        "242 s",
        "200",
    )
    add("fit: 1 mode of 1,000 waypoints", g, "/v1/fit", fit_body(curvy_poses(1_000, 0.01), 0.01), "-", "200")
    add("check: fit_degree 8 on 1,001 waypoints", g, "/v1/check", fitted_check(1_001), "-", "200")
    add(
        "fit: scales 1e-30 m",
        g,
        "/v1/fit",
        fit_body(curvy_poses(50, 0.1), 0.1, scales=[[1e-30, 1e-30]] * 50),
        "500",
        "200 or 422",
    )
    zigzag = [[1e7 * (-1) ** k, 1e7 * (-1) ** k, 0.0] for k in range(50)]
    add("fit: +-1e7 m zig-zag, degree 8", g, "/v1/fit", fit_body(zigzag, 0.1, degree=8), "500", "200 or 422")
    g = "5 shape complexity"
    add(
        "compound 16 x 256-gon vs 2,000 plans",
        g,
        "/v1/check",
        compound_check(2_000),
        "21.7 s",
        "413 shape_work",
    )
    add(
        "compound 16 x 256-gon vs 200 plans (819,200)", g, "/v1/check", compound_check(200), "-", "200 or 503"
    )
    g = "6 predict"
    add("predict: 2,000 actors (the limit)", g, "/v1/predict", dumps(predict_body(2_000)), "-", "200")
    add("predict: 2,001 actors", g, "/v1/predict", dumps(predict_body(2_001)), "-", "413")
    add("predict: last step 1.4e-17 s", g, "/v1/predict", predict_tiny_step(), "2e24 m coefficients", "422")
    g = "7 over-budget body"
    add("13,000 plans x 50 modes x 80 steps (52 M)", g, "/v1/check", over_budget_body(), "7.3 s", "413 work")
    g = "8 at the work budget"
    add("12,500 plans x 50 modes x 80 steps (50 M)", g, "/v1/check", at_budget_body(False), "-", "200 or 503")
    add("the same with scales + probability", g, "/v1/check", at_budget_body(True), "-", "200 or 503")
    g = "9 protocol"
    add(
        "body shorter than Content-Length (raw socket)",
        g,
        "/v1/check",
        b'{"horizon": 8',
        "-",
        "408 at the deadline",
        raw_short_body=True,
    )
    add(
        "Content-Encoding: gzip on a plain body",
        g,
        "/v1/check",
        dumps(readme_http()),
        "-",
        "415",
        headers={"Content-Encoding": "gzip"},
    )
    add(
        "duplicate JSON key (plans twice)",
        g,
        "/v1/check",
        duplicate_keys(),
        "accepted, the last key won",
        "400 duplicate_key since commit caec853",
    )
    add("options.times all after the horizon", g, "/v1/check", times_past_horizon(), "-", "422")
    add("plan ends before prediction_time", g, "/v1/check", plan_before_prediction(), "-", "422")
    add("baseline: the README request as is", "0 baseline", "/v1/check", dumps(readme_http()), "-", "200")
    return cases


# -- sending -------------------------------------------------------------------------------------------------
@dataclass
class Answer:
    """One reply: status (None: no answer), error code, wall time, a short note."""

    status: int | None
    error: str | None
    seconds: float
    note: str
    server_timing: str = ""


def describe(route: str, status: int, payload: Any) -> tuple[str | None, str]:
    """``(error code, note)`` of a decoded reply."""
    if not isinstance(payload, dict):
        return None, ""
    if status != 200:
        detail = payload.get("detail") or [{}]
        first = detail[0] if isinstance(detail, list) and detail else {}
        kinds = [d.get("type", "") for d in detail if isinstance(d, dict)] if isinstance(detail, list) else []
        msg = str(first.get("msg", payload.get("message", ""))) if isinstance(first, dict) else ""
        return payload.get("error"), f"detail types {kinds}: {msg[:200]}"
    if route == "/v1/check":
        results = payload.get("results", [])
        collide = sum(bool(r.get("collides")) for r in results)
        ids = [r.get("plan_id") for r in results[:3]]
        return (
            None,
            f"{len(results)} plans ({collide} collide; first ids {ids}); "
            f"warnings {len(payload.get('warnings', []))}",
        )
    if route == "/v1/fit":
        fits = payload.get("fits", [])
        return None, "; ".join(
            f"degree {f['degree']}, max corner error {f['max_corner_error']:.3g} m" for f in fits[:2]
        )
    if route == "/v1/predict":
        return None, f"{len(payload.get('actors', []))} actors predicted"
    return None, ""


def send(client: httpx.Client, url: str, case: Case) -> Answer:
    """Post ``case`` once and time it (the raw-socket case on its own socket)."""
    if case.raw_short_body:
        return send_short_body(url, case)
    headers = {"content-type": JSON, **case.headers}
    started = time.perf_counter()
    try:
        response = client.post(
            f"{url}{case.route}", content=case.body, headers=headers, timeout=CLIENT_TIMEOUT_S
        )
    except httpx.TimeoutException:
        return Answer(
            None, "client_timeout", time.perf_counter() - started, f"no answer in {CLIENT_TIMEOUT_S:g} s"
        )
    except httpx.TransportError as exc:
        return Answer(None, "transport_error", time.perf_counter() - started, repr(exc)[:200])
    elapsed = time.perf_counter() - started
    try:
        payload = response.json()
    except ValueError:
        payload = None
    error, note = describe(case.route, response.status_code, payload)
    return Answer(response.status_code, error, elapsed, note, response.headers.get("server-timing", ""))


def send_short_body(url: str, case: Case) -> Answer:
    """A POST whose body stops 1,000 - len(body) bytes short of its Content-Length; the connection stays
    open until the server answers."""
    port = int(url.rsplit(":", 1)[1])
    head = (
        f"POST {case.route} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nContent-Type: {JSON}\r\n"
        "Content-Length: 1000\r\n\r\n"
    ).encode()
    started = time.perf_counter()
    data = b""
    with socket.create_connection(("127.0.0.1", port), timeout=CLIENT_TIMEOUT_S) as sock:
        sock.sendall(head + case.body)
        try:
            while True:
                chunk = sock.recv(65536)
                if not chunk:
                    break
                data += chunk
                header, sep, rest = data.partition(b"\r\n\r\n")
                length = re.search(rb"content-length:\s*(\d+)", header, re.I)
                if sep and length and len(rest) >= int(length.group(1)):
                    break
        except TimeoutError:
            return Answer(None, "client_timeout", time.perf_counter() - started, "no answer")
    elapsed = time.perf_counter() - started
    status_line = data.split(b"\r\n", 1)[0].decode(errors="replace")
    match = re.match(r"HTTP/1\.[01] (\d{3})", status_line)
    if match is None:
        return Answer(None, "no_status_line", elapsed, status_line[:120])
    try:
        payload = json.loads(data.partition(b"\r\n\r\n")[2])
    except ValueError:
        payload = None
    error, note = describe(case.route, int(match.group(1)), payload)
    return Answer(int(match.group(1)), error, elapsed, note)


def acceptable(answer: Answer) -> bool:
    """An answer the issue accepts: 200, any 4xx, or 503."""
    return answer.status is not None and (
        answer.status == 200 or 400 <= answer.status < 500 or answer.status == 503
    )


def bad_5xx(answer: Answer) -> bool:
    """A 5xx other than 503 deadline_exceeded (503 overloaded is admission, also listed)."""
    return answer.status is not None and answer.status >= 500 and answer.error != "deadline_exceeded"


def run_case(client: httpx.Client, server: Server, case: Case, repeats: int) -> dict[str, Any]:
    """``repeats`` sends of ``case`` (fewer if one hangs): the table row."""
    answers: list[Answer] = []
    for _ in range(repeats):
        answer = send(client, server.url, case)
        answers.append(answer)
        if answer.status is None or not server.alive():
            break  # a hang (or a dead server) is the finding; do not wait for it again
    times = [a.seconds for a in answers]
    statuses = [a.status for a in answers]
    errors = sorted({a.error for a in answers if a.error})
    median = statistics.median(times)
    row = {
        "case": case.name,
        "group": case.group,
        "route": case.route,
        "body_bytes": len(case.body),
        "headers": case.headers,
        "was": case.was,
        "expected": case.expect,
        "statuses": statuses,
        "status": statuses[0] if len(set(statuses)) == 1 else "/".join(str(s) for s in statuses),
        "error": ", ".join(errors) if errors else None,
        "seconds": times,
        "median_s": median,
        "max_s": max(times),
        "note": answers[-1].note,
        "server_timing": answers[-1].server_timing,
        "answered_acceptably": all(acceptable(a) for a in answers),
        "bad_5xx": any(bad_5xx(a) for a in answers),
        "server_alive_after": server.alive(),
    }
    row["target_met"] = bool(
        row["answered_acceptably"] and median <= ANSWER_BOUND_S and row["server_alive_after"]
    )
    return row


# -- latency of the valid check ------------------------------------------------------------------------------
def timing_ms(header: str, name: str) -> float | None:
    """One stage of a Server-Timing header (ms)."""
    match = re.search(rf"{name};dur=([\d.]+)", header)
    return float(match.group(1)) if match else None


def s1_series(url: str, body: bytes, n: int) -> dict[str, Any]:
    """``n`` S1 checks in a row: p50 / p99 wall ms (every answer), statuses with their error codes, the
    server's queue ms (Server-Timing of the 200s)."""
    walls, queues, statuses = [], [], []
    with httpx.Client(timeout=CLIENT_TIMEOUT_S) as client:
        for _ in range(n):
            started = time.perf_counter()
            response = client.post(f"{url}/v1/check", content=body, headers={"content-type": JSON})
            walls.append(1e3 * (time.perf_counter() - started))
            code = "" if response.status_code == 200 else f" {response.json().get('error', '')}"
            statuses.append(f"{response.status_code}{code}")
            queue = timing_ms(response.headers.get("server-timing", ""), "queue")
            if queue is not None:
                queues.append(queue)
    counts = {str(s): statuses.count(s) for s in sorted(set(statuses))}
    return {
        "requests": n,
        "statuses": counts,
        "p50_ms": float(np.percentile(walls, 50)),
        "p99_ms": float(np.percentile(walls, 99)),
        "max_ms": max(walls),
        "server_queue_p50_ms": float(np.percentile(queues, 50)) if queues else None,
        "server_queue_p99_ms": float(np.percentile(queues, 99)) if queues else None,
    }


def loaded_series(url: str, body: bytes, n: int, cases: list[Case]) -> dict[str, Any]:
    """The S1 series while a second thread posts the corpus (every httpx case) in a loop."""
    stop = threading.Event()
    sent: list[tuple[str, int | None, float]] = []

    def background() -> None:
        with httpx.Client() as client:
            while not stop.is_set():
                for case in cases:
                    if stop.is_set():
                        return
                    if case.raw_short_body:
                        continue
                    answer = send(client, url, case)
                    sent.append((case.name, answer.status, answer.seconds))

    thread = threading.Thread(target=background, name="corpus-loop", daemon=True)
    thread.start()
    time.sleep(0.5)  # the loop is running
    try:
        series = s1_series(url, body, n)
    finally:
        stop.set()
        thread.join(timeout=2 * CLIENT_TIMEOUT_S)
    statuses = [s for _, s, _ in sent]
    series["corpus_requests_during"] = len(sent)
    series["corpus_statuses_during"] = {str(s): statuses.count(s) for s in sorted(set(statuses), key=str)}
    series["corpus_max_s_during"] = max((t for _, _, t in sent), default=0.0)
    return series


# -- disconnects ---------------------------------------------------------------------------------------------
def disconnect_probe(url: str, name: str, body: bytes, delays: list[float]) -> dict[str, Any]:
    """Post ``body`` on a raw socket, close it ``delay`` s after ``/metrics`` first shows a running check
    (0: at once, still parsing; later: inside the kernels), time until none runs. First, the same body
    posted normally: how long it holds the slot when nobody leaves."""
    port = int(url.rsplit(":", 1)[1])
    head = (
        f"POST /v1/check HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nContent-Type: {JSON}\r\n"
        f"Content-Length: {len(body)}\r\n\r\n"
    ).encode()
    with httpx.Client(timeout=CLIENT_TIMEOUT_S) as client:
        started_at = time.perf_counter()
        response = client.post(f"{url}/v1/check", content=body, headers={"content-type": JSON})
        alone = {
            "status": response.status_code,
            "error": response.json().get("error") if response.status_code != 200 else None,
            "seconds": time.perf_counter() - started_at,
            "server_timing": response.headers.get("server-timing", ""),
        }
    runs = []
    for delay in delays:
        before = metric(metrics_text(url), "polycheck_disconnects_total")
        sock = socket.create_connection(("127.0.0.1", port), timeout=CLIENT_TIMEOUT_S)
        sent = time.perf_counter()
        sock.sendall(head + body)
        bound = time.monotonic() + 30.0
        started = True
        while metric(metrics_text(url), "polycheck_checks_running") < 1:
            if time.monotonic() > bound:
                started = False
                break
            time.sleep(0.005)
        running_at = time.perf_counter()
        time.sleep(delay)
        running_at_close = metric(metrics_text(url), "polycheck_checks_running") >= 1
        sock.close()
        closed = time.perf_counter()
        bound = time.monotonic() + 30.0
        freed = False
        while time.monotonic() < bound:
            if metric(metrics_text(url), "polycheck_checks_running") == 0:
                freed = True
                break
            time.sleep(0.002)
        free_at = time.perf_counter()
        bound = time.monotonic() + 10.0
        counted = False
        while time.monotonic() < bound:
            if metric(metrics_text(url), "polycheck_disconnects_total") > before:
                counted = True
                break
            time.sleep(0.02)
        runs.append(
            {
                "close_delay_s": delay,
                "work_started": started,
                "running_at_close": running_at_close,
                "running_after_send_s": running_at - sent,
                "freed": freed,
                "freed_after_close_s": free_at - closed,
                "freed_after_send_s": free_at - sent,
                "disconnect_counted": counted,
            }
        )
        time.sleep(0.2)
    text = metrics_text(url)
    return {
        "probe": name,
        "body_bytes": len(body),
        "alone": alone,
        "runs": runs,
        "max_freed_after_close_s": max(r["freed_after_close_s"] for r in runs),
        "running_after": metric(text, "polycheck_checks_running"),
        "waiting_after": metric(text, "polycheck_checks_waiting"),
    }


# -- report --------------------------------------------------------------------------------------------------
def fmt_size(n: int) -> str:
    """Bytes as B / kB / MB."""
    if n < 1000:
        return f"{n} B"
    if n < 1_000_000:
        return f"{n / 1e3:.1f} kB"
    return f"{n / 1e6:.2f} MB"


def markdown(result: dict[str, Any]) -> str:
    """The report."""
    m, srv = result["machine"], result["server"]
    load0, load1 = result["loadavg_start"], result["loadavg_end"]
    lines = [
        f"Hostile corpus against `{srv['command']}` (1 worker, {srv['slots']} slot(s), default settings, "
        f"request deadline {srv['request_timeout_s']:g} s, /v1/predict loaded); client on cores "
        f"{result['client_cores']}; {result['repeats']} repeat(s) per case, httpx, client timeout "
        f"{CLIENT_TIMEOUT_S:g} s. {m['cpu']}, {m['cores_online']} cores, shared: load average "
        f"{load0[0]:.2f} / {load0[1]:.2f} / {load0[2]:.2f} at the start, {load1[0]:.2f} / {load1[1]:.2f} / "
        f"{load1[2]:.2f} at the end. Source: commit {result['source']['commit']}"
        + (
            f" + uncommitted changes in {', '.join(result['source']['uncommitted_changes'])}"
            if result["source"]["uncommitted_changes"]
            else ""
        )
        + f". `{result['command']}`",
        "",
        "| case | route | body size | status | error | median s | max s | target ≤ 2 s met |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for row in result["cases"]:
        met = "yes" if row["target_met"] else "**NO**"
        if row["median_s"] > ANSWER_BOUND_S:
            met += f" (+{row['median_s'] - ANSWER_BOUND_S:.3f} s)"
        if row["bad_5xx"]:
            met += " (**5xx**)"
        case = row["case"].replace("|", "\\|")  # a pipe inside a cell would split it
        lines.append(
            f"| {case} | `{row['route']}` | {fmt_size(row['body_bytes'])} | {row['status']} "
            f"| {row['error'] or '-'} | {row['median_s']:.3f} | {row['max_s']:.3f} | {met} |"
        )
    lat = result["latency"]
    quiet, loaded = lat["quiet"], lat["loaded"]
    lines += [
        "",
        f"Valid S1 check (`benchmarks/payloads/s1.json`, {fmt_size(lat['body_bytes'])}), {quiet['requests']} "
        f"requests in a row: quiet p50 {quiet['p50_ms']:.1f} ms, p99 {quiet['p99_ms']:.1f} ms; while the "
        f"corpus runs ({loaded['corpus_requests_during']} corpus requests on a second connection) p50 "
        f"{loaded['p50_ms']:.1f} ms, p99 {loaded['p99_ms']:.1f} ms (server queue p50 "
        f"{loaded['server_queue_p50_ms']:.1f} ms, p99 {loaded['server_queue_p99_ms']:.1f} ms); "
        f"p99 loaded / quiet = **{lat['ratio_p99']:.1f}** (target ≤ {LATENCY_RATIO_BOUND:g}). Statuses: "
        f"quiet {quiet['statuses']}, loaded {loaded['statuses']}.",
        "",
        "Disconnect: a heavy check on a raw socket, closed a delay after `/metrics` first showed "
        "`polycheck_checks_running 1`; the time until it was back to 0 (request deadline "
        f"{srv['request_timeout_s']:g} s):",
        "",
        "| heavy check | posted normally | close delay s | running after send s | back to 0 after close ms "
        "| back to 0 after send s | disconnect counted |",
        "|---|---|---|---|---|---|---|",
    ]
    for disc in result["disconnect"]:
        alone = disc["alone"]
        normally = f"{alone['status']} {alone['error'] or ''}".strip() + f" in {alone['seconds']:.2f} s"
        for r in disc["runs"]:
            back = f"{r['freed_after_close_s'] * 1e3:.0f}" if r["freed"] else "**never (30 s)**"
            if not r["running_at_close"]:
                back += " (the work had ended before the close)"
            lines.append(
                f"| {disc['probe']} ({fmt_size(disc['body_bytes'])}) | {normally} | {r['close_delay_s']:g} "
                f"| {r['running_after_send_s']:.2f} | {back} | {r['freed_after_send_s']:.2f} "
                f"| {'yes' if r['disconnect_counted'] else '**no**'} |"
            )
    lines.append("")
    for disc in result["disconnect"]:
        timing = disc["alone"]["server_timing"] or "- (an error answer has none)"
        lines.append(f"- {disc['probe']}, posted normally: Server-Timing `{timing}`")
    lines += [
        "",
        f"After the whole run: `polycheck_checks_running` = {result['final_running']:g}, "
        f"`polycheck_checks_waiting` = {result['final_waiting']:g}.",
        "",
        "Targets:",
        "",
    ]
    for name, target in result["targets"].items():
        lines.append(
            f"- {name}: {target['value']} (target {target['target']}): "
            + ("met" if target["met"] else "**NOT met**")
        )
    lines += [
        "",
        f"Server 5xx by status (`polycheck_requests_total`): {result['server_5xx'] or 'none'}; refusals by "
        f"reason (`polycheck_rejected_total`): {result['server_rejected_by_reason']}; "
        f"'unhandled error' lines in the server log: {result['unhandled_errors']}.",
        "",
        "Per case:",
        "",
    ]
    for row in result["cases"]:
        was = f" (before the fix: {row['was']})" if row["was"] != "-" else ""
        times = ", ".join(f"{t:.3f}" for t in row["seconds"])
        lines.append(
            f"- {row['case']}{was}: expected {row['expected']}; got {row['status']} in {times} s. "
            + row["note"]
        )
    if result["quick"]:
        lines += ["", "(a --quick run: 1 repeat, fewer latency requests; not the published figures)"]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", default="out/benchmarks", help="directory of hostile.json / hostile.md")
    parser.add_argument("--repeats", type=int, default=3, help="sends per case (median reported)")
    parser.add_argument("--requests", type=int, default=120, help="valid checks per latency series")
    parser.add_argument("--quick", action="store_true", help="1 repeat, 30 latency requests, 1 disconnect")
    args = parser.parse_args(argv)
    from polycheck.runtime import quiet_idle_threads

    quiet_idle_threads()  # what the CLI and the service do: the published figures are taken so
    if args.quick:
        args.repeats, args.requests = 1, 30
    if args.repeats < 1 or args.requests < 2:
        parser.error("--repeats >= 1 and --requests >= 2")
    s1_path = PAYLOADS / "s1.json"
    if not s1_path.is_file():
        subprocess.run([sys.executable, str(REPO / "benchmarks" / "make_payloads.py")], check=True)
    s1 = s1_path.read_bytes()

    load_start = loadavg()
    defaults = service_defaults()
    default_timeout = float(defaults["request_timeout_s"])
    source = source_state()
    print("building the corpus ...", flush=True)
    cases = corpus()
    heavy = heavy_checks()
    cores = set(os.sched_getaffinity(0))
    client_cores = sorted(cores - {SERVER_CORE}) or sorted(cores)
    os.sched_setaffinity(0, set(client_cores))
    server = Server(SERVER_CORE)
    try:
        ready_s = server.wait_ready()
        print(f"server ready in {ready_s:.1f} s on core {SERVER_CORE} ({server.url})", flush=True)
        rows = []
        with httpx.Client() as client:
            send(client, server.url, cases[-1])  # one warm request (the baseline)
            for case in cases:
                row = run_case(client, server, case, args.repeats)
                rows.append(row)
                print(
                    f"  {case.name:<52} {row['status']!s:>7} {row['error'] or '-':<24} "
                    f"{row['median_s']:7.3f} s",
                    flush=True,
                )
                if not server.alive():
                    print("  the server died: restarting it", flush=True)
                    server.stop()
                    server = Server(SERVER_CORE)
                    server.wait_ready()
        print("latency: quiet ...", flush=True)
        quiet = s1_series(server.url, s1, args.requests)
        print("latency: while the corpus runs ...", flush=True)
        loaded = loaded_series(server.url, s1, args.requests, cases)
        print("disconnect probe ...", flush=True)
        delays = [0.0] if args.quick else [0.0, 0.5, 1.0]
        disconnect = [disconnect_probe(server.url, name, body, delays) for name, body in heavy]
        time.sleep(0.5)
        text = metrics_text(server.url)
        final_running = metric(text, "polycheck_checks_running")
        final_waiting = metric(text, "polycheck_checks_waiting")
        errors_5xx = server_errors(text)
        refused = rejections(text)
        server_alive = server.alive()
    finally:
        server.stop()
    unhandled = server.output().count("unhandled error")
    load_end = loadavg()

    ratio = loaded["p99_ms"] / quiet["p99_ms"]
    slow = [r["case"] for r in rows if not r["target_met"]]
    slow_max = [f"{r['case']} ({r['max_s']:.2f} s)" for r in rows if r["max_s"] > ANSWER_BOUND_S]
    bad = [r["case"] for r in rows if r["bad_5xx"]]
    held = (
        max(max(d["running_after"], d["waiting_after"]) for d in disconnect) + final_running + final_waiting
    )
    runs = [r for d in disconnect for r in d["runs"]]
    all_freed = all(
        r["freed"] and r["work_started"] and r["disconnect_counted"] for r in runs if r["running_at_close"]
    )
    worst_ms = 1e3 * max(r["freed_after_close_s"] for r in runs)
    targets = {
        "every case answered (200, 4xx or 503) within 2 s (median)": {
            "value": f"{len(rows) - len(slow)} of {len(rows)}"
            + (f"; not: {', '.join(slow)}" if slow else ""),
            "target": "all",
            "met": not slow,
        },
        "every repeat of every case answered within 2 s (max, stricter than the issue's median)": {
            "value": f"{len(rows) - len(slow_max)} of {len(rows)}"
            + (f"; not: {', '.join(slow_max)}" if slow_max else ""),
            "target": "all",
            "met": not slow_max,
        },
        "no 5xx other than 503 deadline_exceeded": {
            "value": f"{len(bad)} cases" + (f": {', '.join(bad)}" if bad else ""),
            "target": "0",
            "met": not bad and not errors_5xx.get("500"),
        },
        "valid check p99 loaded / p99 quiet": {
            "value": f"{ratio:.1f} ({loaded['p99_ms']:.0f} / {quiet['p99_ms']:.0f} ms)",
            "target": f"<= {LATENCY_RATIO_BOUND:g}",
            "met": ratio <= LATENCY_RATIO_BOUND,
        },
        "slots held after a client disconnects": {
            "value": f"{held:g} (every probe freed its slot: {all_freed}; at worst {worst_ms:.0f} ms "
            "after the close)",
            "target": "0",
            "met": held == 0 and all_freed,
        },
    }
    result = {
        "command": " ".join(
            ["python", "benchmarks/bench_hostile.py", *(argv if argv is not None else sys.argv[1:])]
        ),
        "machine": machine(),
        "source": source,
        "loadavg_start": load_start,
        "loadavg_end": load_end,
        "client_cores": client_cores,
        "server": {
            "command": server.command,
            "core": SERVER_CORE,
            "workers": 1,
            "slots": 1,  # POLYCHECK_MAX_INFLIGHT defaults to the cores of the affinity mask: 1
            "request_timeout_s": default_timeout,
            "defaults": defaults,
            "plugins": "* (POLYCHECK_PLUGINS unset)",
            "ready_s": ready_s,
            "alive_at_end": server_alive,
            "log": str(server.log_path),
        },
        "repeats": args.repeats,
        "quick": args.quick,
        "cases": rows,
        "latency": {
            "body_bytes": len(s1),
            "quiet": quiet,
            "loaded": loaded,
            "ratio_p99": ratio,
        },
        "disconnect": disconnect,
        "final_running": final_running,
        "final_waiting": final_waiting,
        "server_5xx": errors_5xx,
        "server_rejected_by_reason": refused,
        "unhandled_errors": unhandled,
        "targets": targets,
    }
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "hostile.json").write_text(json.dumps(result, indent=2) + "\n")
    md = markdown(result)
    (out / "hostile.md").write_text(md)
    print(md)
    print(f"wrote {out / 'hostile.json'} and {out / 'hostile.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
