"""Duplicate keys are a 400 naming the key (JSON and msgpack), checked against ``json.loads`` with a
pairs hook as the reference on random documents."""

from __future__ import annotations

import json
from typing import Any

import msgpack
from hypothesis import given, settings
from hypothesis import strategies as st
from polycheck_server.duplicates import duplicate_json_key
from server_support import TestClient, mixed_request, post_json


def reference(body: bytes) -> set[str] | None:
    """The repeated keys of the first object (in the order objects close) that repeats one, by Python's
    parser with a pairs hook; None if no object does."""
    found: list[set[str]] = []

    def hook(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
        names = [k for k, _ in pairs]
        repeated = {k for k in names if names.count(k) > 1}
        if repeated and not found:
            found.append(repeated)
        return dict(pairs)

    json.loads(body, object_pairs_hook=hook)
    return found[0] if found else None


keys = st.sampled_from(["a", "b", "margin", "é", "\u0061", 'q"', "\\", "😀"]) | st.text(max_size=4)
documents = st.recursive(
    st.none() | st.booleans() | st.floats(allow_nan=False, allow_infinity=False) | st.text(max_size=5),
    lambda inner: st.lists(inner, max_size=4) | st.lists(st.tuples(keys, inner), max_size=5),
    max_leaves=25,
)


def render(doc: Any, ascii_only: bool) -> str:
    """JSON text of ``doc`` where lists of pairs become objects (so keys can repeat)."""
    if isinstance(doc, list) and doc and all(isinstance(x, tuple) for x in doc):
        items = ", ".join(
            f"{json.dumps(k, ensure_ascii=ascii_only)}: {render(v, ascii_only)}" for k, v in doc
        )
        return "{" + items + "}"
    if isinstance(doc, list):
        return "[" + ", ".join(render(x, ascii_only) for x in doc) + "]"
    return json.dumps(doc, ensure_ascii=ascii_only)


@settings(max_examples=300, deadline=None)
@given(doc=documents, ascii_only=st.booleans())
def test_the_scanner_agrees_with_python(doc: Any, ascii_only: bool) -> None:
    body = render(doc, ascii_only).encode()
    expected = reference(body)
    got = duplicate_json_key(body)
    assert (got is None) == (expected is None), (body, got, expected)
    if got is not None and expected is not None:
        assert got[0] in expected, (body, got, expected)  # a key repeated in the first such object


def test_duplicate_keys_are_400_naming_the_key(client: TestClient) -> None:
    text = json.dumps(mixed_request())
    doubled = text.replace('"margin": 0.0', '"margin": 0.0, "margin": 5.0', 1)
    if doubled == text:  # the request has no margin: add one twice
        doubled = text.replace('"options": {', '"options": {"margin": 0.0, "margin": 5.0, ', 1)
    assert doubled != text
    response = post_json(client, "/v1/check", doubled)
    assert response.status_code == 400, response.text
    payload = response.json()
    assert payload["error"] == "duplicate_key" and "'margin'" in payload["message"]
    escaped = text.replace('"horizon": 8.0', '"horizon": 8.0, "horizo\\u006e": 4.0', 1)
    assert post_json(client, "/v1/check", escaped).json()["error"] == "duplicate_key"
    # msgpack: a map with a repeated key, written by hand (msgpack-python would merge a dict's keys)
    body = msgpack.packb(mixed_request())
    packer = msgpack.Packer()
    raw = b"\x82" + packer.pack("horizon") + packer.pack(8.0) + packer.pack("horizon") + packer.pack(4.0)
    response = client.post("/v1/check", content=raw, headers={"content-type": "application/msgpack"})
    assert response.status_code == 400 and response.json()["error"] == "duplicate_key", response.text
    assert (
        client.post("/v1/check", content=body, headers={"content-type": "application/msgpack"}).status_code
        == 200
    )
