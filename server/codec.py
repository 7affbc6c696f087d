"""Wire formats: raw bodies, Content-Type dispatch, Accept negotiation, JSON and msgpack codecs.

Bodies are read raw and validated with ``Model.model_validate_json`` (about twice as fast as FastAPI's
``request.json()`` + validation, FACTS.md) or, for msgpack, unpacked and validated with the same strict
model. Malformed bodies (invalid JSON or msgpack, bytes that are not UTF-8, nesting deeper than the parser's
limit, msgpack's too, a key twice in one object: :mod:`polycheck_server.duplicates`) give 400; schema
violations give 422 with the JSON path of each problem.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Final, TypeVar

import msgpack
import pydantic_core
from fastapi import Request
from fastapi.exceptions import RequestValidationError
from pydantic import BaseModel, ValidationError

from .api_error import ApiError
from .duplicates import DuplicateKey, check_pairs, duplicate_json_key

JSON: Final = "application/json"
MSGPACK: Final = "application/msgpack"
#: The array-native ``/v1/check`` body (:mod:`polycheck_server.arrays`): msgpack with binary numeric blocks.
ARRAYS: Final = "application/vnd.polycheck.arrays+msgpack"
#: Request Content-Types read as msgpack.
MSGPACK_TYPES: Final = frozenset({MSGPACK, "application/x-msgpack", "application/vnd.msgpack"})

M = TypeVar("M", bound=BaseModel)


def _error(status: int, code: str, message: str, loc: tuple[str | int, ...] = ("body",)) -> Exception:
    return ApiError(status, code, message, [{"loc": list(loc), "msg": message, "type": code}])


def _parse_media(value: str) -> tuple[str, dict[str, str]]:
    main, *params = value.split(";")
    parsed = {}
    for param in params:
        key, _, val = param.partition("=")
        parsed[key.strip().lower()] = val.strip().strip('"').lower()
    return main.strip().lower(), parsed


def request_media_type(content_type: str | None) -> str:
    """``JSON``, ``MSGPACK`` or ``ARRAYS`` for a request's Content-Type; anything else raises a 415
    ApiError (a route that does not take ``ARRAYS`` refuses it itself)."""
    if not content_type:
        raise _error(
            415,
            "unsupported_media_type",
            "Content-Type is missing: send application/json or application/msgpack",
            ("header", "content-type"),
        )
    media, params = _parse_media(content_type)
    if media == JSON:
        charset = params.get("charset", "utf-8")
        if charset not in ("utf-8", "utf8"):
            raise _error(
                415,
                "unsupported_media_type",
                f"charset={charset}: JSON bodies must be UTF-8",
                ("header", "content-type"),
            )
        return JSON
    if media in MSGPACK_TYPES:
        return MSGPACK
    if media == ARRAYS:
        return ARRAYS
    raise _error(
        415,
        "unsupported_media_type",
        f"Content-Type {media!r} is not supported: send application/json, application/msgpack or "
        f"(POST /v1/check) {ARRAYS}",
        ("header", "content-type"),
    )


def _accept_ranges(accept: str) -> list[tuple[str, float, int]]:
    ranges = []
    for position, item in enumerate(accept.split(",")):
        if not item.strip():
            continue
        media, params = _parse_media(item)
        try:
            q = float(params.get("q", "1"))
        except ValueError:
            q = 0.0
        if not 0.0 <= q <= 1.0:
            q = 0.0
        ranges.append((media, q, position))
    return ranges


def _quality(media: str, ranges: list[tuple[str, float, int]]) -> tuple[float, int]:
    """(q, -position) of the most specific range matching ``media`` (RFC 9110 §12.5.1)."""
    main = media.split("/")[0]
    best: tuple[int, float, int] | None = None  # (specificity, q, position)
    for rng, q, position in ranges:
        if rng == media or (media == MSGPACK and rng in MSGPACK_TYPES):
            spec = 2
        elif rng == f"{main}/*":
            spec = 1
        elif rng == "*/*":
            spec = 0
        else:
            continue
        if best is None or spec > best[0]:
            best = (spec, q, position)
    if best is None:
        return 0.0, 0
    return best[1], -best[2]


def negotiate(accept: str | None) -> str:
    """Choose the response format for an Accept header: ``JSON`` (also when absent) or ``MSGPACK``.

    Raises a 406 ApiError when it accepts neither.
    """
    if accept is None or not accept.strip():
        return JSON
    ranges = _accept_ranges(accept)
    scores = {media: _quality(media, ranges) for media in (JSON, MSGPACK)}
    media = max((JSON, MSGPACK), key=lambda m: (scores[m], m == JSON))
    if scores[media][0] <= 0.0:
        raise _error(
            406,
            "not_acceptable",
            f"Accept {accept!r} names neither application/json nor application/msgpack",
            ("header", "accept"),
        )
    return media


def negotiate_quietly(accept: str | None) -> str:
    """:func:`negotiate`, falling back to JSON (for error responses)."""
    try:
        return negotiate(accept)
    except Exception:
        return JSON


async def read_body(request: Request, limit: int) -> bytes:
    """Read the raw body; a 413 ApiError once it exceeds ``limit`` bytes.

    Content-Length is checked first, then the size while streaming, so an oversized body is never
    buffered whole.
    """
    declared = request.headers.get("content-length")
    if declared is not None and declared.strip().isdigit() and int(declared) > limit:
        raise _error(
            413, "body_too_large", f"body of {int(declared)} bytes exceeds POLYCHECK_MAX_BODY_BYTES = {limit}"
        )
    chunks = []
    size = 0
    async for chunk in request.stream():
        size += len(chunk)
        if size > limit:
            raise _error(413, "body_too_large", f"body exceeds POLYCHECK_MAX_BODY_BYTES = {limit} bytes")
        chunks.append(chunk)
    return b"".join(chunks)


def decode(
    model: type[M],
    body: bytes,
    media: str,
    precheck: Callable[[Any], None] | None = None,
    precheck_bytes: int = 1 << 20,
) -> M:
    """Validate ``body`` as ``model``.

    With ``precheck``, a msgpack body or a JSON body over ``precheck_bytes`` is parsed into plain objects
    first and ``precheck(value)`` runs on them before the validation (the cost model refuses oversized
    requests there, before paying for validation); smaller JSON bodies are validated in one pass.

    Raises a 400 ApiError for malformed bytes, RequestValidationError (422) for schema problems, their
    locations prefixed with ``"body"``; whatever ``precheck`` raises.
    """
    if not body:
        raise _error(400, "invalid_body", "the body is empty")
    if media == JSON:
        repeated = duplicate_json_key(body)
        if repeated is not None:
            key, offset = repeated
            raise _error(
                400,
                "duplicate_key",
                f"the key {key[:60]!r} appears twice in one object (the second at byte {offset}): "
                "parsers keep the last, so the request would not mean what it says",
            )
    try:
        if media == JSON and (precheck is None or len(body) <= precheck_bytes):
            return model.model_validate_json(body)
        if media == JSON:
            try:
                value = pydantic_core.from_json(body, allow_inf_nan=True)
            except ValueError as exc:
                raise _error(400, "invalid_body", f"invalid JSON: {exc}"[:300]) from exc
        else:
            try:
                value = msgpack.unpackb(
                    body, raw=False, strict_map_key=True, use_list=True, object_pairs_hook=check_pairs
                )
            except DuplicateKey as exc:
                message = f"the key {str(exc.key)[:60]!r} appears twice in one map"
                raise _error(400, "duplicate_key", message) from exc
            except (msgpack.ExtraData, msgpack.FormatError, msgpack.StackError, ValueError, TypeError) as exc:
                raise _error(
                    400, "invalid_body", f"invalid msgpack: {type(exc).__name__}: {exc}"[:300]
                ) from exc
        if precheck is not None:
            precheck(value)
        return model.model_validate(value)
    except ValidationError as exc:
        errors = exc.errors(include_url=False, include_input=False, include_context=False)
        malformed = [e for e in errors if e["type"] == "json_invalid"]
        if malformed:
            raise _error(400, "invalid_body", malformed[0]["msg"]) from exc
        raise RequestValidationError([{**e, "loc": ("body", *e["loc"])} for e in errors]) from exc


def encode_data(body: Any, media: str) -> bytes:
    """Plain data (dicts, lists, str, int, float, bool, None; finite floats only) as JSON or msgpack bytes."""
    if media == MSGPACK:
        packed: bytes = msgpack.packb(body, use_bin_type=True)
        return packed
    return pydantic_core.to_json(body)


def encode(model: BaseModel, media: str) -> bytes:
    """``model`` as JSON or msgpack bytes (no NaN ever reaches here: the converters send null)."""
    if media == MSGPACK:
        packed: bytes = msgpack.packb(model.model_dump(mode="python"), use_bin_type=True)
        return packed
    return model.model_dump_json().encode()
