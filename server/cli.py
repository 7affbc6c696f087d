"""``polycheck serve``: run the HTTP service under uvicorn.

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
