"""Prometheus metrics: request counts, latency histograms, kernel time, admission state.

Each app has its own registry (tests build many apps in one process). With several worker processes
(``polycheck serve --workers N``) the CLI points ``PROMETHEUS_MULTIPROC_DIR`` at a fresh directory before
spawning them; every worker then writes its values there and ``/metrics`` aggregates all workers through
``MultiProcessCollector`` (gauges: the live sum over workers).
"""

from __future__ import annotations

import os

from prometheus_client import (
    CONTENT_TYPE_LATEST,
    CollectorRegistry,
    Counter,
    Gauge,
    Histogram,
    generate_latest,
)

#: Seconds; from well under the kernel's time for a small scene to the slowest sane request.
LATENCY_BUCKETS = (
    0.001,
    0.0025,
    0.005,
    0.0075,
    0.01,
    0.015,
    0.02,
    0.03,
    0.05,
    0.075,
    0.1,
    0.15,
    0.25,
    0.5,
    1.0,
    2.5,
    5.0,
    10.0,
)


def multiprocess_dir() -> str | None:
    """Return the directory of Prometheus's multiprocess mode, or None."""
    return os.environ.get("PROMETHEUS_MULTIPROC_DIR") or None


class Metrics:
    """The service's metrics, registered on a private registry."""

    def __init__(self) -> None:
        self.registry = CollectorRegistry(auto_describe=True)
        r = self.registry
        self.requests = Counter(
            "polycheck_requests", "HTTP requests answered", ["route", "method", "status"], registry=r
        )
        self.latency = Histogram(
            "polycheck_request_duration_seconds",
            "Time from request to response (s)",
            ["route", "method"],
            buckets=LATENCY_BUCKETS,
            registry=r,
        )
        self.kernel = Histogram(
            "polycheck_kernel_seconds",
            "Time inside polycheck.check (s)",
            ["route"],
            buckets=LATENCY_BUCKETS,
            registry=r,
        )
        self.stage = Histogram(
            "polycheck_stage_seconds",
            "Time per server stage (s): queue, parse, convert, check, respond",
            ["stage"],
            buckets=LATENCY_BUCKETS,
            registry=r,
        )
        self.plans = Counter("polycheck_plans_checked", "Ego plans checked", registry=r)
        self.rejected = Counter(
            "polycheck_rejected", "Requests refused before the kernel", ["reason"], registry=r
        )
        self.deadline_stops = Counter(
            "polycheck_deadline_stops", "Requests whose work a deadline stopped (503)", ["route"], registry=r
        )
        self.disconnects = Counter(
            "polycheck_disconnects",
            "Requests whose client went away before the answer (work cancelled)",
            ["route"],
            registry=r,
        )
        self.running = Gauge(
            "polycheck_checks_running", "Jobs on worker threads", registry=r, multiprocess_mode="livesum"
        )
        self.waiting = Gauge(
            "polycheck_checks_waiting", "Jobs waiting for a slot", registry=r, multiprocess_mode="livesum"
        )

    def render(self) -> tuple[bytes, str]:
        """``(exposition text, content type)`` of every metric (of all workers in multiprocess mode)."""
        directory = multiprocess_dir()
        if directory is None:
            return generate_latest(self.registry), CONTENT_TYPE_LATEST
        from prometheus_client import multiprocess

        registry = CollectorRegistry()
        multiprocess.MultiProcessCollector(registry, path=directory)  # type: ignore[no-untyped-call]
        return generate_latest(registry), CONTENT_TYPE_LATEST

    @staticmethod
    def process_exit() -> None:
        """Tell the multiprocess store that this worker is gone (its live gauges stop counting)."""
        if multiprocess_dir() is not None:
            from prometheus_client import multiprocess

            multiprocess.mark_process_dead(os.getpid())  # type: ignore[no-untyped-call]
