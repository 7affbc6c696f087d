"""``polycheck serve``: run the HTTP service under uvicorn; ``polycheck check``: answer a saved request.

Light at import: uvicorn and the app are imported in ``run``.

Options are written into the ``POLYCHECK_*`` environment before uvicorn starts, so spawned workers
(``--workers N``; uvicorn spawns, never forks, which numba's OpenMP layer requires) read the same
settings. With more than one worker, Prometheus's multiprocess mode gets a fresh directory (unless
``PROMETHEUS_MULTIPROC_DIR`` is already set) so ``/metrics`` aggregates every worker.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile

from polycheck.cli import Command


def _add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--host", default=None, help="interface to bind (default POLYCHECK_HOST or 127.0.0.1)"
    )
    parser.add_argument("--port", type=int, default=None, help="TCP port (default POLYCHECK_PORT or 8000)")
    parser.add_argument(
        "--workers", type=int, default=None, help="worker processes (default POLYCHECK_WORKERS or 1)"
    )
    parser.add_argument(
        "--log-level",
        default=None,
        choices=["debug", "info", "warning", "error"],
        help="default POLYCHECK_LOG_LEVEL or info",
    )


def _run(args: argparse.Namespace) -> int:
    for option, variable in (
        ("host", "HOST"),
        ("port", "PORT"),
        ("workers", "WORKERS"),
        ("log_level", "LOG_LEVEL"),
    ):
        value = getattr(args, option)
        if value is not None:
            os.environ[f"POLYCHECK_{variable}"] = str(value)
    import uvicorn

    from .logs import configure_logging
    from .settings import Settings

    try:
        settings = Settings()
    except ValueError as exc:
        print(f"polycheck serve: invalid settings: {exc}", file=sys.stderr)
        return 2
    configure_logging(settings.log_level, settings.log_json)
    if settings.host not in ("127.0.0.1", "localhost", "::1") and settings.api_token is None:
        print(
            f"polycheck serve: warning: listening on {settings.host} without POLYCHECK_API_TOKEN",
            file=sys.stderr,
        )
    owned_dir = None
    if settings.workers > 1 and not os.environ.get("PROMETHEUS_MULTIPROC_DIR"):
        owned_dir = tempfile.mkdtemp(prefix="polycheck-metrics-")
        os.environ["PROMETHEUS_MULTIPROC_DIR"] = owned_dir
    try:
        uvicorn.run(
            "polycheck_server.app:create_app",
            factory=True,
            host=settings.host,
            port=settings.port,
            workers=settings.workers,
            log_config=None,
            access_log=False,
            server_header=False,
            timeout_graceful_shutdown=10,
        )
    finally:
        if owned_dir is not None:
            shutil.rmtree(owned_dir, ignore_errors=True)
    return 0


COMMAND = Command(
    help="Run the HTTP service (POST /v1/check, /v1/fit; probes /livez, /readyz; /metrics; /docs).",
    add_arguments=_add_arguments,
    run=_run,
    extra="server",
)


# -- polycheck check REQUEST ---------------------------------------------------------------------------------
#: Content-Type of a saved request by its file suffix.
SUFFIX_MEDIA = {
    ".json": "application/json",
    ".msgpack": "application/msgpack",
    ".arrays": "application/vnd.polycheck.arrays+msgpack",
}


def _add_check_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "request", help="a saved POST /v1/check body: .json, .msgpack or .arrays (the array-native body)"
    )
    parser.add_argument(
        "--url", default=None, help="check by this service (e.g. http://127.0.0.1:8000) instead of in process"
    )
    parser.add_argument("--token", default=None, help="bearer token for --url")
    parser.add_argument("--json", action="store_true", help="print the whole answer as JSON")


def _table(answer: dict[str, object]) -> str:
    results = answer.get("results") or []
    assert isinstance(results, list)
    lines = [f"{'plan':<16} {'collides':<8} {'first s':>8} {'actor':<12} {'mode':>4} {'clearance m':>11}"]
    for r in results:
        first = "" if r.get("first_time") is None else f"{r['first_time']:.3f}"
        clearance = "" if r.get("clearance") is None else f"{r['clearance']:.3f}"
        who = r.get("actor_id") or r.get("static_id") or ""
        mode = "" if r.get("mode") is None else str(r["mode"])
        lines.append(
            f"{r['plan_id']!s:<16} {str(r['collides']).lower():<8} {first:>8} {who!s:<12} {mode:>4} "
            f"{clearance:>11}"
        )
    free = sum(1 for r in results if not r.get("collides"))
    lines.append(f"{len(results)} plans, {free} free of contact")
    return "\n".join(lines)


def _check_run(args: argparse.Namespace) -> int:
    import json
    import time
    from pathlib import Path

    path = Path(args.request)
    media = SUFFIX_MEDIA.get(path.suffix.lower())
    if media is None:
        print(f"polycheck check: {path}: expected a .json, .msgpack or .arrays file", file=sys.stderr)
        return 2
    try:
        body = path.read_bytes()
    except OSError as exc:
        print(f"polycheck check: {path}: {exc.strerror}", file=sys.stderr)
        return 2
    if args.url:
        from polycheck.client import Client, ServiceError

        try:
            with Client(args.url, token=args.token) as client:
                answer = client.check_raw(body, media=media)
        except ServiceError as exc:
            print(f"polycheck check: {exc}", file=sys.stderr)
            for item in exc.detail:
                print(f"  at {item.get('loc')}: {item.get('msg')}", file=sys.stderr)
            return 1
    else:  # exactly what the service answers, computed here (its decoding, validation and conversion)
        from fastapi.exceptions import RequestValidationError

        from polycheck.deadline import Deadline

        from . import service
        from .api_error import ApiError
        from .settings import Settings

        try:
            outcome = service.check(
                body, media, "application/json", Settings(), time.perf_counter(), Deadline()
            )
        except ApiError as exc:
            print(f"polycheck check: {path}: {exc.status} {exc.error}: {exc.message}", file=sys.stderr)
            return 1
        except RequestValidationError as exc:
            for item in exc.errors():
                print(f"polycheck check: {path}: at {list(item['loc'])}: {item['msg']}", file=sys.stderr)
            return 1
        answer = json.loads(outcome.body)
    print(json.dumps(answer, indent=1) if args.json else _table(answer))
    return 0


CHECK = Command(
    help="Check a saved POST /v1/check body (JSON, msgpack or array-native) in process or by --url; "
    "print the verdicts.",
    add_arguments=_add_check_arguments,
    run=_check_run,
    extra="server",
)
