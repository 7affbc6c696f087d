"""The pure part of a batch run: request bodies in, one row per plan verdict and one record per refusal out.

Every body goes through :func:`polycheck_server.service.check`, the code behind ``POST /v1/check`` (its
decoding, validation, cost limits and conversion), so a batch row is what the service would answer and a
refused request carries the service's status, message and field locations. Nothing here reads or writes
files or knows about engines.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from typing import Any

#: The media types of the bodies, by file suffix (as ``polycheck check`` reads them).
SUFFIX_MEDIA = {
    ".json": "application/json",
    ".msgpack": "application/msgpack",
    ".arrays": "application/vnd.polycheck.arrays+msgpack",
}

#: The columns of a result row, in order: the request, the plan and the service's verdict fields.
ROW_FIELDS = (
    "request_id",
    "plan_id",
    "collides",
    "first_time",
    "actor_id",
    "mode",
    "static_id",
    "probability",
    "clearance",
)


@dataclass(frozen=True)
class Request:
    """One saved check request: ``body`` as the service takes it, of media type ``media``."""

    request_id: str
    body: bytes
    media: str = "application/json"


@dataclass
class Outcome:
    """What a batch of requests gave: ``rows`` (one per plan, :data:`ROW_FIELDS`), ``errors`` (one per
    refused request: request_id, status, error, message, locs) and the seconds spent per service stage."""

    rows: list[dict[str, Any]] = field(default_factory=list)
    errors: list[dict[str, Any]] = field(default_factory=list)
    answered: int = 0
    stages_s: dict[str, float] = field(default_factory=dict)

    def add_stage(self, name: str, seconds: float) -> None:
        """Add ``seconds`` to stage ``name``."""
        self.stages_s[name] = self.stages_s.get(name, 0.0) + seconds


def error_record(
    request_id: str, status: int, error: str, message: str, locs: list[Any] | None = None
) -> dict[str, Any]:
    """An errors-file record: why ``request_id`` has no rows."""
    return {
        "request_id": request_id,
        "status": status,
        "error": error,
        "message": message,
        "locs": locs or [],
    }


def check_requests(requests: list[Request], *, kernel_threads: int = 1) -> Outcome:
    """Check every request as the service would; a refused one becomes an error record, never a lost one.

    Args:
        requests: the bodies, each with its id and media type (:data:`SUFFIX_MEDIA`).
        kernel_threads: numba threads per check (1 when an engine runs one shard per core).

    Returns:
        The rows of every answered request (its plans in request order) and an error record for every
        other one: ``len(requests) == outcome.answered + len(outcome.errors)``.
    """
    from fastapi.exceptions import RequestValidationError
    from polycheck_server import service
    from polycheck_server.api_error import ApiError
    from polycheck_server.settings import Settings

    from polycheck.deadline import Deadline

    settings = Settings(kernel_threads=kernel_threads)
    out = Outcome()
    for request in requests:
        t0 = time.perf_counter()
        try:
            answer = service.check(request.body, request.media, "application/json", settings, t0, Deadline())
        except ApiError as exc:
            locs = [list(item["loc"]) for item in exc.detail if "loc" in item]
            out.errors.append(error_record(request.request_id, exc.status, exc.error, exc.message, locs))
            continue
        except RequestValidationError as exc:
            locs = [list(item["loc"]) for item in exc.errors()]
            first = exc.errors()[0] if exc.errors() else {"msg": "invalid request"}
            out.errors.append(
                error_record(request.request_id, 422, "invalid_request", str(first["msg"]), locs)
            )
            continue
        for name, ms in answer.timing_ms.items():
            if name in ("parse", "convert", "check", "respond"):
                out.add_stage(name, 1e-3 * ms)
        out.answered += 1
        for r in json.loads(answer.body)["results"]:
            out.rows.append({"request_id": request.request_id, **{k: r.get(k) for k in ROW_FIELDS[1:]}})
    return out


__all__ = ["ROW_FIELDS", "SUFFIX_MEDIA", "Outcome", "Request", "check_requests", "error_record"]
