"""Property-based tests of the OpenAPI contract against the real server (schemathesis): no 5xx, every
status and content type documented, every response matches its schema, schema-invalid bodies rejected.

Bounded: a fixed number of examples per operation (the whole file runs in a few tens of seconds).
"""

from __future__ import annotations

from typing import Any

import msgpack
import pytest
import schemathesis
from hypothesis import HealthCheck, given, reject, settings
from schemathesis import GenerationMode
from schemathesis.checks import not_a_server_error
from schemathesis.specs.openapi.checks import (
    content_type_conformance,
    negative_data_rejection,
    response_schema_conformance,
    status_code_conformance,
)
from server_support import LiveServer


@schemathesis.serializer("application/msgpack")
def _msgpack_body(ctx: Any, value: Any) -> dict[str, Any]:
    return {"data": msgpack.packb(value, use_bin_type=True)}


@schemathesis.deserializer("application/msgpack")
def _msgpack_response(ctx: Any, response: Any) -> Any:
    return msgpack.unpackb(response.content, raw=False)


CHECKS = [
    not_a_server_error,
    status_code_conformance,
    content_type_conformance,
    response_schema_conformance,
    negative_data_rejection,
]


@pytest.mark.parametrize("mode", [GenerationMode.POSITIVE, GenerationMode.NEGATIVE], ids=str)
def test_api_contract(live_server: LiveServer, mode: GenerationMode) -> None:
    schema = schemathesis.openapi.from_url(f"{live_server.url}/openapi.json")
    operations = [result.ok() for result in schema.get_all_operations()]
    assert {op.path for op in operations} >= {
        "/v1/check",
        "/v1/check/autoware",
        "/v1/check/apollo",
        "/v1/check/nuplan",
        "/v1/check/commonroad",
        "/v1/fit",
        "/livez",
        "/readyz",
        "/metrics",
    }
    for operation in operations:
        has_body = operation.method.upper() == "POST"
        if mode is GenerationMode.NEGATIVE and not has_body:
            continue  # a GET without parameters has no invalid form
        examples = 30 if has_body else 3

        @given(case=operation.as_strategy(generation_mode=mode))
        @settings(
            max_examples=examples,
            deadline=None,
            suppress_health_check=list(HealthCheck),
            derandomize=True,
            database=None,
        )
        def run(case: Any) -> None:
            if case.media_type == "application/msgpack":
                try:
                    msgpack.packb(case.body, use_bin_type=True)
                except (OverflowError, TypeError, ValueError):
                    reject()  # no msgpack client can send it (e.g. an integer beyond 64 bits)
            case.call_and_validate(timeout=30, checks=CHECKS)

        run()
