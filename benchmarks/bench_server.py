"""Load test of the HTTP service on the S1 payload (loopback only, bounded in time).

    python benchmarks/bench_server.py [--quick] [--duration 15] [--soak 60] [--out PATH]

Starts ``polycheck serve`` on a free loopback port (default settings: 1 worker, serial kernels, admission
sized to the cores), then an httpx async loop sends the pre-encoded payloads of
``benchmarks/payloads/`` (make them with ``make_payloads.py``) from 1 and 8 concurrent clients, JSON,
msgpack and the array-native body, for ``--duration`` seconds each, then ``polycheck.client`` from the
library objects (binary and JSON: encoding and decoding included), and finally a ``--soak`` run at 8
clients (JSON) watching errors and the server's RSS. Prints a table and writes JSON with the machine,
versions and thread counts.

Side by side: the in-process ``polycheck.check`` time on the same objects (threads=1, as the server runs
it) and the in-process time of parsing + converting + checking; the generator's own CPU (it shares the
cores with the server) and the server's CPU.

Targets (issues 4 and 13, 2 cores): 1 client p50 overhead (end-to-end - in-process check) <= 10 ms with
JSON, <= 5 ms with the array-native body; 8 clients throughput >= 1.6 x 1 client and p99 <= 3 x p50; the
soak with 0 errors and RSS growth <= 10 %.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import platform
import resource
import socket
import statistics
import subprocess
import sys
import time
from importlib.metadata import version
from pathlib import Path
from typing import Any

import httpx
import msgpack
import numpy as np

REPO = Path(__file__).resolve().parent.parent
PAYLOADS = REPO / "benchmarks" / "payloads"
MEDIA = {
    "json": "application/json",
    "msgpack": "application/msgpack",
    "arrays": "application/vnd.polycheck.arrays+msgpack",  # the array-native body; answers in msgpack
}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def process_tree(pid: int) -> list[int]:
    """``pid`` and its live descendants (uvicorn's spawned workers)."""
    out = [pid]
    for task in Path(f"/proc/{pid}/task").iterdir():
        children = (task / "children").read_text().split()
        for child in children:
            out += process_tree(int(child))
    return out


def proc_cpu_seconds(pid: int) -> float:
    """utime + stime of a process tree (s)."""
    ticks = os.sysconf("SC_CLK_TCK")
    total = 0.0
    for p in process_tree(pid):
        fields = Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()
        total += (int(fields[11]) + int(fields[12])) / ticks
    return total


def proc_rss_mb(pid: int) -> float:
    """Resident memory of a process tree (MB)."""
    total = 0.0
    for p in process_tree(pid):
        for line in Path(f"/proc/{p}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                total += int(line.split()[1]) / 1024
    return total


def machine() -> dict[str, Any]:
    model = "unknown"
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            model = line.split(":", 1)[1].strip()
            break
    import numba

    return {
        "cpu": model,
        "cores": len(os.sched_getaffinity(0)),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "versions": {
            name: version(name)
            for name in (
                "numpy",
                "numba",
                "fastapi",
                "starlette",
                "uvicorn",
                "pydantic",
                "httpx",
                "msgpack",
                "polycheck",
            )
        },
        "numba_threads_available": int(numba.config.NUMBA_NUM_THREADS),
        "note": "shared VM: other work ran on the same cores; figures are medians of noisy runs",
    }


def in_process(body: bytes, repeats: int) -> dict[str, float]:
    """Median ms of check() alone and of parse + convert + check, as the server does them (threads=1)."""
    from polycheck_server import convert, schema

    from polycheck.checking import check

    def once() -> tuple[float, float]:
        t0 = time.perf_counter()
        request = schema.CheckRequest.model_validate_json(body)
        inputs = convert.check_inputs(request)
        t1 = time.perf_counter()
        check(inputs.predictions, inputs.plans, static=inputs.static, threads=1, **inputs.options)
        t2 = time.perf_counter()
        return 1e3 * (t2 - t1), 1e3 * (t2 - t0)

    once()  # compile / load the kernels
    runs = [once() for _ in range(repeats)]
    return {
        "check_ms": statistics.median(r[0] for r in runs),
        "parse_convert_check_ms": statistics.median(r[1] for r in runs),
    }


async def load(url: str, body: bytes, media: str, clients: int, seconds: float) -> dict[str, Any]:
    """``clients`` concurrent loops posting ``body`` for ``seconds``; latencies in ms."""
    latencies: list[float] = []
    stages: dict[str, list[float]] = {}
    statuses: dict[int, int] = {}
    errors = 0
    headers = {"content-type": media, "accept": media if media != MEDIA["arrays"] else MEDIA["msgpack"]}
    limits = httpx.Limits(max_connections=clients, max_keepalive_connections=clients)
    async with httpx.AsyncClient(base_url=url, timeout=30.0, limits=limits) as http:
        for _ in range(2):  # warm connections
            await http.post("/v1/check", content=body, headers=headers)
        deadline = time.perf_counter() + seconds
        cpu0, wall0 = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()

        async def client() -> None:
            nonlocal errors
            while time.perf_counter() < deadline:
                started = time.perf_counter()
                try:
                    response = await http.post("/v1/check", content=body, headers=headers)
                    statuses[response.status_code] = statuses.get(response.status_code, 0) + 1
                    if response.status_code == 200:
                        latencies.append(1e3 * (time.perf_counter() - started))
                        if len(latencies) % 4 == 1:  # the server's own stage times, sampled
                            decoded = (
                                response.json()
                                if media == MEDIA["json"]
                                else msgpack.unpackb(response.content)
                            )
                            for key, value in decoded["timing_ms"].items():
                                stages.setdefault(key, []).append(value)
                    else:
                        errors += 1
                except httpx.HTTPError:
                    errors += 1

        await asyncio.gather(*(client() for _ in range(clients)))
        wall = time.perf_counter() - wall0
        cpu1 = resource.getrusage(resource.RUSAGE_SELF)
    generator_cpu = (cpu1.ru_utime - cpu0.ru_utime) + (cpu1.ru_stime - cpu0.ru_stime)
    lat = np.array(latencies) if latencies else np.array([np.nan])
    return {
        "clients": clients,
        "requests": len(latencies),
        "errors": errors,
        "statuses": statuses,
        "seconds": wall,
        "throughput_rps": len(latencies) / wall,
        "p50_ms": float(np.percentile(lat, 50)),
        "p90_ms": float(np.percentile(lat, 90)),
        "p99_ms": float(np.percentile(lat, 99)),
        "generator_cpu_cores": generator_cpu / wall,
        "server_stage_ms_median": {k: statistics.median(v) for k, v in stages.items()},
    }


def client_load(url: str, json_body: bytes, fmt: str, seconds: float) -> dict[str, Any]:
    """One ``polycheck.client.Client`` calling ``check(pred, plans)`` in a loop for ``seconds``: a planner's
    whole round trip from its own objects (encoding the body and decoding the answer included)."""
    from polycheck_server import convert, schema

    from polycheck.client import Client

    inputs = convert.check_inputs(schema.CheckRequest.model_validate_json(json_body))
    pred, plans = inputs.predictions, inputs.plans
    latencies: list[float] = []
    errors = 0
    with Client(url, format=fmt) as client:
        for _ in range(2):
            client.check(pred, plans)
        cpu0, wall0 = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()
        deadline = wall0 + seconds
        while time.perf_counter() < deadline:
            started = time.perf_counter()
            try:
                client.check(pred, plans)
                latencies.append(1e3 * (time.perf_counter() - started))
            except Exception:
                errors += 1
        wall = time.perf_counter() - wall0
        cpu1 = resource.getrusage(resource.RUSAGE_SELF)
    lat = np.array(latencies) if latencies else np.array([np.nan])
    return {
        "format": f"client-{fmt}",
        "clients": 1,
        "requests": len(latencies),
        "errors": errors,
        "statuses": {},
        "seconds": wall,
        "throughput_rps": len(latencies) / wall,
        "p50_ms": float(np.percentile(lat, 50)),
        "p90_ms": float(np.percentile(lat, 90)),
        "p99_ms": float(np.percentile(lat, 99)),
        "generator_cpu_cores": ((cpu1.ru_utime - cpu0.ru_utime) + (cpu1.ru_stime - cpu0.ru_stime)) / wall,
        "server_stage_ms_median": {},
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="5 s per load point, 15 s soak")
    parser.add_argument("--duration", type=float, default=15.0, help="seconds per load point")
    parser.add_argument("--soak", type=float, default=60.0, help="seconds of the 8-client soak")
    parser.add_argument(
        "--workers",
        type=int,
        default=len(os.sched_getaffinity(0)),
        help="server worker processes (default: one per core, the throughput setting)",
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("out/benchmarks/server.json"),
        help="result file (default out/benchmarks/server.json; the committed one: benchmarks/results/)",
    )
    args = parser.parse_args()
    if args.quick:
        args.duration, args.soak = 5.0, 15.0
    bodies = {fmt: (PAYLOADS / f"s1.{fmt}").read_bytes() for fmt in MEDIA}

    print("in-process reference ...", flush=True)
    reference = in_process(bodies["json"], 7 if args.quick else 15)

    port = free_port()
    url = f"http://127.0.0.1:{port}"
    env = {k: v for k, v in os.environ.items() if not k.startswith("POLYCHECK_")}
    env.update({"POLYCHECK_PLUGINS": "", "POLYCHECK_LOG_LEVEL": "warning"})
    server = subprocess.Popen(
        [
            str(Path(sys.executable).with_name("polycheck")),
            "serve",
            "--port",
            str(port),
            "--workers",
            str(args.workers),
        ],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    try:
        deadline = time.monotonic() + 300
        while True:
            try:
                if httpx.get(f"{url}/readyz", timeout=2).status_code == 200:
                    break
            except httpx.TransportError:
                pass
            if server.poll() is not None or time.monotonic() > deadline:
                raise SystemExit(
                    f"server did not start: {server.stderr.read().decode() if server.stderr else ''}"
                )
            time.sleep(0.2)
        settings = httpx.get(f"{url}/metrics").text  # touch once
        del settings
        points = []
        for fmt in MEDIA:
            for clients in (1, 8):
                cpu0 = proc_cpu_seconds(server.pid)
                print(f"load: {fmt}, {clients} client(s), {args.duration:.0f} s ...", flush=True)
                point = asyncio.run(load(url, bodies[fmt], MEDIA[fmt], clients, args.duration))
                point["format"] = fmt
                point["server_cpu_cores"] = (proc_cpu_seconds(server.pid) - cpu0) / point["seconds"]
                points.append(point)
        for fmt in ("binary", "json"):
            print(f"load: polycheck.client ({fmt}), 1 client, {args.duration:.0f} s ...", flush=True)
            cpu0 = proc_cpu_seconds(server.pid)
            point = client_load(url, bodies["json"], fmt, args.duration)
            point["server_cpu_cores"] = (proc_cpu_seconds(server.pid) - cpu0) / point["seconds"]
            points.append(point)
        print(f"soak: json, 8 clients, {args.soak:.0f} s ...", flush=True)
        rss0 = proc_rss_mb(server.pid)
        soak = asyncio.run(load(url, bodies["json"], MEDIA["json"], 8, args.soak))
        rss1 = proc_rss_mb(server.pid)
        soak.update(
            {"format": "json", "rss_start_mb": rss0, "rss_end_mb": rss1, "rss_growth": rss1 / rss0 - 1}
        )
    finally:
        server.terminate()
        server.wait(timeout=30)

    def find(fmt: str, clients: int) -> dict[str, Any]:
        return next(p for p in points if p["format"] == fmt and p["clients"] == clients)

    j1, j8 = find("json", 1), find("json", 8)
    a1 = find("arrays", 1)
    targets = {
        "p50_overhead_arrays_1_client_ms": {
            "value": a1["p50_ms"] - reference["check_ms"],
            "target": "<= 5",
            "met": a1["p50_ms"] - reference["check_ms"] <= 5,
        },
        "p50_overhead_json_1_client_ms": {
            "value": j1["p50_ms"] - reference["check_ms"],
            "target": "<= 10",
            "met": j1["p50_ms"] - reference["check_ms"] <= 10,
        },
        "throughput_8_over_1_json": {
            "value": j8["throughput_rps"] / j1["throughput_rps"],
            "target": ">= 1.6",
            "met": j8["throughput_rps"] / j1["throughput_rps"] >= 1.6,
        },
        "p99_over_p50_json_8_clients": {
            "value": j8["p99_ms"] / j8["p50_ms"],
            "target": "<= 3",
            "met": j8["p99_ms"] / j8["p50_ms"] <= 3,
        },
        "soak_errors": {"value": soak["errors"], "target": "0", "met": soak["errors"] == 0},
        "soak_rss_growth": {
            "value": soak["rss_growth"],
            "target": "<= 0.10",
            "met": soak["rss_growth"] <= 0.10,
        },
    }
    check_ms = reference["check_ms"]
    lines = [
        "S1 (200 waypoint plans x 50 cubic actors, 8 s, clearance on); "
        f"server: {args.workers} worker(s), kernel threads 1; "
        f"in-process check {check_ms:.1f} ms, "
        f"parse + convert + check {reference['parse_convert_check_ms']:.1f} ms",
        "",
        "| format | clients | requests | errors | req/s | p50 ms | p99 ms | p50 - check ms "
        "| server: parse / convert / check / respond ms | server CPU | generator CPU |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for p in [*points, {**soak, "clients": "8 (soak)"}]:
        st = p["server_stage_ms_median"]
        stages = ("parse", "convert", "check", "respond")
        stage = " / ".join(f"{st[k]:.1f}" if k in st else "—" for k in stages)
        lines.append(
            f"| {p['format']} | {p['clients']} | {p['requests']} | {p['errors']} | {p['throughput_rps']:.1f} "
            f"| {p['p50_ms']:.1f} | {p['p99_ms']:.1f} | {p['p50_ms'] - check_ms:.1f} | {stage} "
            f"| {p.get('server_cpu_cores', float('nan')):.2f} | {p['generator_cpu_cores']:.2f} |"
        )
    growth = 100 * soak["rss_growth"]
    lines += ["", f"soak RSS {soak['rss_start_mb']:.0f} -> {soak['rss_end_mb']:.0f} MB ({growth:+.1f} %)", ""]
    if args.quick:
        lines.append("(a --quick run: short load points, not the published figures)")
    for name, t in targets.items():
        lines.append(f"- {name}: {t['value']:.3g} (target {t['target']}): {'met' if t['met'] else 'NOT met'}")
    print("\n".join(lines))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    result = {
        "command": " ".join(["python", *sys.argv]),
        "machine": machine(),
        "server": {
            "workers": args.workers,
            "kernel_threads": 1,
            "max_inflight": len(os.sched_getaffinity(0)),
            "payload_bytes": {fmt: len(b) for fmt, b in bodies.items()},
        },
        "in_process": reference,
        "points": points,
        "soak": soak,
        "targets": targets,
        "table": lines,
    }
    args.out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
