"""Every setting of the service, in one place: environment variables with the ``POLYCHECK_`` prefix.

``polycheck serve`` writes its command-line options into the same variables before it starts uvicorn, so
spawned worker processes (``--workers N``) read exactly what the parent was given.

- ``POLYCHECK_HOST`` (``127.0.0.1``), ``POLYCHECK_PORT`` (8000): where ``polycheck serve`` listens
  (loopback unless told otherwise).
- ``POLYCHECK_WORKERS`` (1): uvicorn worker processes (spawned, never forked).
- ``POLYCHECK_API_TOKEN`` (unset): when set, every endpoint but ``/livez`` and ``/readyz`` needs
  ``Authorization: Bearer <token>``.
- ``POLYCHECK_KERNEL_THREADS`` (1): numba threads per check; 1 = the serial ``nogil`` kernels (one core
  per request).
- ``POLYCHECK_MAX_INFLIGHT`` (cores / (workers × kernel threads), >= 1): checks running at once per worker
  process.
- ``POLYCHECK_MAX_QUEUE`` (max(8, 4 × max inflight)): checks waiting for a slot per worker; beyond: 503 +
  ``Retry-After: 1``.
- ``POLYCHECK_MAX_BODY_BYTES`` (8 MiB): larger request bodies get 413.
- ``POLYCHECK_MAX_WORK`` (50,000,000): budget of plans × (actor modes + static pieces) ×
  ceil(horizon / 0.1 s); beyond: 413 (the cost model: :mod:`polycheck_server.cost`).
- ``POLYCHECK_MAX_SHAPE_WORK`` (1,000,000): plans × mode-vertices of actors whose shape has a part over
  16 vertices (the python-fcl path); beyond: 413.
- ``POLYCHECK_MAX_STATIC_VERTICES`` (10,000): vertices of all static polygons (their convex decomposition
  takes about 1 s for 10,000 on one core); beyond: 413.
- ``POLYCHECK_MAX_FIT_WORK`` (2,000,000): budget of waypoints × candidate degrees for ``/v1/fit`` and
  ``options.fit_degree``; beyond: 413.
- ``POLYCHECK_REQUEST_TIMEOUT_S`` (1.5): seconds a POST request may take from its arrival (reading the
  body, waiting for a slot, the work); a client may ask for less with the ``X-Request-Timeout`` header
  (seconds). Past it the work stops (the kernels check between plan groups) and the answer is 503
  ``deadline_exceeded``; a body still unread then gets 408. A client that disconnects cancels its work the
  same way.
- ``POLYCHECK_LOG_LEVEL`` (``info``), ``POLYCHECK_LOG_JSON`` (true: one JSON object per line).
- ``POLYCHECK_PLUGINS`` (``*``): entry points of ``polycheck.routers`` to load: ``*`` all, empty none, or
  comma-separated names.
- ``POLYCHECK_WARMUP`` (true): compile (or load from cache) the kernels at start-up; ``/readyz`` is 503
  until done.
"""

from __future__ import annotations

import os
from typing import Literal

from pydantic import Field, SecretStr, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

#: Step (s) of the time grid that sizes the work budget: plans × actor-modes × ceil(horizon / WORK_STEP_S).
WORK_STEP_S = 0.1


def available_cores() -> int:
    """Cores this process may run on (the affinity mask where the OS has one)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not on Linux
        return max(1, os.cpu_count() or 1)


class Settings(BaseSettings):
    """Service settings; see the module docstring for the table of variables."""

    model_config = SettingsConfigDict(env_prefix="POLYCHECK_", extra="ignore", validate_default=True)

    host: str = "127.0.0.1"
    port: int = Field(default=8000, ge=0, le=65535)
    workers: int = Field(default=1, ge=1, le=64)
    api_token: SecretStr | None = None
    kernel_threads: int = Field(default=1, ge=1, le=256)
    max_inflight: int | None = Field(default=None, ge=1, le=1024)
    max_queue: int | None = Field(default=None, ge=0, le=100_000)
    max_body_bytes: int = Field(default=8 * 1024 * 1024, ge=1024)
    max_work: int = Field(default=50_000_000, ge=1)
    max_fit_work: int = Field(default=2_000_000, ge=1)
    max_shape_work: int = Field(default=1_000_000, ge=1)
    max_static_vertices: int = Field(default=10_000, ge=3)
    request_timeout_s: float = Field(default=1.5, gt=0, le=3600)
    log_level: Literal["debug", "info", "warning", "error"] = "info"
    log_json: bool = True
    plugins: str = "*"
    warmup: bool = True

    @model_validator(mode="after")
    def _size_to_cores(self) -> Settings:
        """Fill the admission limits from the cores: one check per core, at least 8 waiting."""
        if self.max_inflight is None:
            self.max_inflight = max(1, available_cores() // (self.workers * self.kernel_threads))
        if self.max_queue is None:
            self.max_queue = max(8, 4 * self.max_inflight)
        if self.api_token is not None and not self.api_token.get_secret_value():
            self.api_token = None  # POLYCHECK_API_TOKEN= (empty) means no token
        return self

    @property
    def inflight(self) -> int:
        """Checks running at once (resolved)."""
        assert self.max_inflight is not None
        return self.max_inflight

    @property
    def queue(self) -> int:
        """Checks waiting at most (resolved)."""
        assert self.max_queue is not None
        return self.max_queue

    def plugin_selected(self, name: str) -> bool:
        """Whether the ``polycheck.routers`` entry point ``name`` is to be loaded."""
        spec = self.plugins.strip()
        if spec == "*":
            return True
        return name in {part.strip() for part in spec.split(",") if part.strip()}
