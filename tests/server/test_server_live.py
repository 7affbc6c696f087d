"""A real uvicorn process (``polycheck serve``) on a free loopback port: probes, checks, concurrency,
multiprocess metrics, admission control, and the README's curl example."""

from __future__ import annotations

import asyncio
import json
import re
import subprocess
from pathlib import Path
from typing import Any

import httpx
import msgpack
from server_support import REPO, LiveServer, mixed_request, variant

README = REPO / "README.md"


def _requests() -> list[dict[str, Any]]:
    """Requests whose answers differ (margins, plan subsets, plan clocks)."""
    out = []
    for k in range(12):
        body = variant(mixed_request(), margin=0.1 * (k % 4), detail=k % 2 == 0)
        body["plans"] = body["plans"][k % 3 :]
        body["plan_start_time"] += 0.05 * k
        out.append(body)
    return out


def test_live_server_check_and_probes(live_server: LiveServer) -> None:
    with httpx.Client(base_url=live_server.url, timeout=30.0) as http:
        assert http.get("/livez").json()["status"] == "ok"
        assert http.get("/readyz").status_code == 200
        body = mixed_request()
        response = http.post(
            "/v1/check", content=json.dumps(body), headers={"content-type": "application/json"}
        )
        assert response.status_code == 200, response.text
        assert len(response.json()["results"]) == len(body["plans"])
        assert "server-timing" in response.headers and response.headers["x-request-id"]
        packed = http.post(
            "/v1/check",
            content=msgpack.packb(body),
            headers={"content-type": "application/msgpack", "accept": "application/msgpack"},
        )
        assert msgpack.unpackb(packed.content)["results"] == response.json()["results"]
        bad = http.post(
            "/v1/check", content=b'{"horizon": NaN}', headers={"content-type": "application/json"}
        )
        assert bad.status_code == 422


def test_concurrent_clients_get_the_sequential_answers(live_server: LiveServer) -> None:
    bodies = _requests()
    with httpx.Client(base_url=live_server.url, timeout=60.0) as http:
        sequential = [
            http.post("/v1/check", content=json.dumps(b), headers={"content-type": "application/json"})
            for b in bodies
        ]
    assert all(r.status_code == 200 for r in sequential)

    async def burst() -> list[httpx.Response]:
        limits = httpx.Limits(max_connections=8)
        async with httpx.AsyncClient(base_url=live_server.url, timeout=60.0, limits=limits) as http:
            jobs = [
                http.post("/v1/check", content=json.dumps(b), headers={"content-type": "application/json"})
                for b in bodies * 2
            ]
            return list(await asyncio.gather(*jobs))

    concurrent = asyncio.run(burst())
    assert all(r.status_code == 200 for r in concurrent), [r.text for r in concurrent if r.status_code != 200]
    expected = [r.json()["results"] for r in sequential] * 2
    assert [r.json()["results"] for r in concurrent] == expected
    assert len({json.dumps(r.json()["results"]) for r in sequential}) == len(
        bodies
    )  # the answers really differ


def test_metrics_aggregate_the_workers(live_server: LiveServer) -> None:
    with httpx.Client(base_url=live_server.url, timeout=30.0) as http:
        for _ in range(6):
            http.post(
                "/v1/check", content=json.dumps(mixed_request()), headers={"content-type": "application/json"}
            )
        text = http.get("/metrics").text
    counts = re.findall(
        r'polycheck_requests_total\{method="POST",route="/v1/check",status="200"\} ([0-9.e+]+)', text
    )
    assert counts and float(counts[0]) >= 6
    assert "polycheck_kernel_seconds_bucket" in text and "polycheck_checks_running" in text
    assert live_server.metrics_dir is not None  # every worker writes its own files there
    pids = {path.stem.rsplit("_", 1)[-1] for path in live_server.metrics_dir.glob("*.db")}
    assert len(pids) == 2, sorted(pids)


def test_overload_is_503_with_retry_after_and_nothing_is_dropped(s1_json: bytes) -> None:
    server = LiveServer(workers=1, POLYCHECK_MAX_INFLIGHT="1", POLYCHECK_MAX_QUEUE="1")
    try:
        server.wait_ready()

        async def burst() -> tuple[list[httpx.Response], float]:
            async with httpx.AsyncClient(base_url=server.url, timeout=60.0) as http:
                jobs = [
                    asyncio.ensure_future(
                        http.post("/v1/check", content=s1_json, headers={"content-type": "application/json"})
                    )
                    for _ in range(8)
                ]
                await asyncio.sleep(0.02)
                loop = asyncio.get_running_loop()
                started = loop.time()
                probe = await http.get("/livez")
                probe_s = loop.time() - started
                assert probe.status_code == 200
                return list(await asyncio.gather(*jobs)), probe_s

        responses, probe_s = asyncio.run(burst())
        statuses = sorted(r.status_code for r in responses)
        assert len(responses) == 8 and set(statuses) <= {200, 503}, statuses
        assert statuses.count(200) >= 2 and statuses.count(503) >= 1, statuses
        for r in responses:
            if r.status_code == 503:
                assert r.headers["retry-after"] == "1" and r.json()["error"] == "overloaded"
        assert probe_s < 1.0  # the probe bypasses admission and the event loop stays free
    finally:
        server.stop()


def _readme_commands() -> list[str]:
    text = README.read_text()
    blocks = re.findall(r"```(?:bash|sh|shell)\n(.*?)```", text, flags=re.S)
    return [b for b in blocks if "curl" in b]


def test_readme_curl_example(live_server: LiveServer) -> None:
    commands = _readme_commands()
    assert commands, f"no curl example in {README}"
    for script in commands:
        script = script.replace("http://127.0.0.1:8000", live_server.url)
        done = subprocess.run(
            ["bash", "-euo", "pipefail", "-c", script],
            capture_output=True,
            text=True,
            timeout=60,
            cwd=Path(REPO),
        )
        assert done.returncode == 0, done.stderr
        payload = json.loads(done.stdout)
        assert payload["results"] and payload["results"][0]["plan_id"]


def test_demo_over_the_live_service_gives_the_in_process_verdicts(
    live_server: LiveServer, tmp_path: Path
) -> None:
    """``polycheck demo --url``: the cycle is checked by POST /v1/check; the verdicts equal the in-process
    run of the same cycle."""
    from polycheck.cli import main

    local, remote = tmp_path / "local", tmp_path / "remote"
    assert main(["demo", "--plans", "80", "--no-pictures", "--out", str(local)]) == 0
    assert (
        main(["demo", "--plans", "80", "--no-pictures", "--url", live_server.url, "--out", str(remote)]) == 0
    )
    a = json.loads((local / "summary.json").read_text())
    b = json.loads((remote / "summary.json").read_text())
    assert b["checked_by"] == live_server.url
    for ra, rb in zip(a["plans"], b["plans"], strict=True):
        assert {
            k: ra[k] for k in ("id", "collides", "first_time", "actor", "mode", "probability", "clearance")
        } == {k: rb[k] for k in ("id", "collides", "first_time", "actor", "mode", "probability", "clearance")}
    assert a["chosen"] == b["chosen"]
