r"""Duplicate keys in a JSON object, found in one pass over the raw bytes (numba), before parsing.

JSON parsers (pydantic's included) keep the last of two equal keys, so ``{"margin": 0, "margin": 5}``
would be checked with margin 5 — a verdict that depends on the order of keys a client never meant to send
twice. The scanner tokenises strings (escapes decoded: ``"a"`` and ``"\u0061"`` are the same key),
tracks the open objects, and at each object's end sorts the 64-bit hashes of its keys to find an equal
pair: O(n + k log k) for n bytes and k keys, about 1 ms for the 440 kB S1 payload. Anything malformed is
left to the parser (the scanner then reports nothing); nesting deeper than :data:`MAX_DEPTH` too.
msgpack maps are checked while unpacking (:func:`check_pairs`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

#: Deeper nesting is left to the parser (which refuses far shallower bodies).
MAX_DEPTH = 1024
_FNV_OFFSET = np.uint64(0xCBF29CE484222325)
_FNV_PRIME = np.uint64(0x100000001B3)


@njit(cache=True, nogil=True)
def _hash_byte(h: np.uint64, b: int) -> Any:  # pragma: no cover - compiled
    return (h ^ np.uint64(b)) * _FNV_PRIME


@njit(cache=True, nogil=True)
def _hash_code_point(h: np.uint64, cp: int) -> Any:  # pragma: no cover - compiled
    """Hash a code point as its UTF-8 bytes (so an escaped and a raw character hash alike)."""
    if cp < 0x80:
        return _hash_byte(h, cp)
    if cp < 0x800:
        h = _hash_byte(h, 0xC0 | (cp >> 6))
        return _hash_byte(h, 0x80 | (cp & 0x3F))
    if cp < 0x10000:
        h = _hash_byte(h, 0xE0 | (cp >> 12))
        h = _hash_byte(h, 0x80 | ((cp >> 6) & 0x3F))
        return _hash_byte(h, 0x80 | (cp & 0x3F))
    h = _hash_byte(h, 0xF0 | (cp >> 18))
    h = _hash_byte(h, 0x80 | ((cp >> 12) & 0x3F))
    h = _hash_byte(h, 0x80 | ((cp >> 6) & 0x3F))
    return _hash_byte(h, 0x80 | (cp & 0x3F))


@njit(cache=True, nogil=True)
def _hex4(data: np.ndarray, i: int) -> int:  # pragma: no cover - compiled
    """The value of 4 hex digits at ``data[i:i + 4]``, or -1."""
    if i + 4 > data.shape[0]:
        return -1
    value = 0
    for k in range(4):
        c = data[i + k]
        if 48 <= c <= 57:
            d = c - 48
        elif 97 <= c <= 102:
            d = c - 87
        elif 65 <= c <= 70:
            d = c - 55
        else:
            return -1
        value = value * 16 + d
    return value


@njit(cache=True, nogil=True)
def _simple_escape(e: int) -> int:  # pragma: no cover - compiled
    r"""The byte a one-letter escape stands for (``\n`` → 10), or -1."""
    if e == 34 or e == 92 or e == 47:
        return e
    if e == 98:
        return 8
    if e == 102:
        return 12
    if e == 110:
        return 10
    if e == 114:
        return 13
    if e == 116:
        return 9
    return -1


@njit(cache=True, nogil=True)
def _string(data: np.ndarray, i: int) -> tuple[int, np.uint64]:  # pragma: no cover - compiled
    """Scan the string whose opening quote is at ``i``: ``(index after the closing quote, hash)``, or
    ``(-1, 0)`` if malformed."""
    n = data.shape[0]
    h = _FNV_OFFSET
    i += 1
    while i < n:
        c = data[i]
        if c == 34:  # closing quote
            return i + 1, h
        if c == 92:  # backslash
            if i + 1 >= n:
                return -1, np.uint64(0)
            e = data[i + 1]
            if e == 117:  # \uXXXX, maybe a surrogate pair
                cp = _hex4(data, i + 2)
                if cp < 0:
                    return -1, np.uint64(0)
                i += 6
                if 0xD800 <= cp < 0xDC00 and i + 1 < n and data[i] == 92 and data[i + 1] == 117:
                    low = _hex4(data, i + 2)
                    if 0xDC00 <= low < 0xE000:
                        cp = 0x10000 + ((cp - 0xD800) << 10) + (low - 0xDC00)
                        i += 6
                h = _hash_code_point(h, cp)
                continue
            value = _simple_escape(e)
            if value < 0:
                return -1, np.uint64(0)
            h = _hash_byte(h, value)
            i += 2
            continue
        h = _hash_byte(h, c)
        i += 1
    return -1, np.uint64(0)


@njit(cache=True, nogil=True)
def _scan(data: np.ndarray, max_depth: int) -> tuple[int, int]:  # pragma: no cover - compiled
    """``(start, end)`` of the second of two equal keys of one object (byte offsets of the key string,
    quotes included), or ``(-1, -1)``."""
    n = data.shape[0]
    frame_kind = np.zeros(max_depth, dtype=np.int8)  # 1 object, 2 array
    frame_start = np.zeros(max_depth, dtype=np.int64)  # first key of the object in the key stack
    keys = np.empty(64, dtype=np.uint64)
    key_at = np.empty(64, dtype=np.int64)
    key_end = np.empty(64, dtype=np.int64)
    top = 0  # keys on the stack
    depth = 0
    expect_key = False
    i = 0
    while i < n:
        c = data[i]
        if c == 123:  # {
            if depth >= max_depth:
                return -1, -1
            frame_kind[depth] = 1
            frame_start[depth] = top
            depth += 1
            expect_key = True
            i += 1
        elif c == 91:  # [
            if depth >= max_depth:
                return -1, -1
            frame_kind[depth] = 2
            depth += 1
            expect_key = False
            i += 1
        elif c == 125 or c == 93:  # } or ]
            if depth == 0:
                return -1, -1
            depth -= 1
            if frame_kind[depth] == 1:
                first = frame_start[depth]
                count = top - first
                if count > 1:
                    order = np.argsort(keys[first:top], kind="mergesort")
                    for k in range(count - 1):
                        a, b = first + order[k], first + order[k + 1]
                        if keys[a] == keys[b]:
                            later = a if key_at[a] > key_at[b] else b
                            return key_at[later], key_end[later]
                top = first
            expect_key = False
            i += 1
        elif c == 44:  # ,
            expect_key = depth > 0 and frame_kind[depth - 1] == 1
            i += 1
        elif c == 34:  # a string: a key when an object expects one
            end, h = _string(data, i)
            if end < 0:
                return -1, -1
            if expect_key:
                if top == keys.shape[0]:
                    grown = np.empty(2 * top, dtype=np.uint64)
                    grown[:top] = keys
                    keys = grown
                    grown_at = np.empty(2 * top, dtype=np.int64)
                    grown_at[:top] = key_at
                    key_at = grown_at
                    grown_end = np.empty(2 * top, dtype=np.int64)
                    grown_end[:top] = key_end
                    key_end = grown_end
                keys[top] = h
                key_at[top] = i
                key_end[top] = end
                top += 1
                expect_key = False
            i = end
        else:
            i += 1
    return -1, -1


def duplicate_json_key(body: bytes) -> tuple[str, int] | None:
    """``(key, byte offset)`` of the first repeated key of an object in the JSON ``body``, or None."""
    data = np.frombuffer(body, dtype=np.uint8)
    start, end = _scan(data, MAX_DEPTH)
    if start < 0:
        return None
    raw = body[start:end]
    try:
        import json

        key = str(json.loads(raw))
    except ValueError:
        key = raw.decode("utf-8", "replace")
    return key, int(start)


class DuplicateKey(ValueError):
    """A map with the same key twice (raised by :func:`check_pairs` while unpacking msgpack)."""

    def __init__(self, key: Any) -> None:
        self.key = key
        super().__init__(f"duplicate key {key!r}")


def check_pairs(pairs: list[tuple[Any, Any]]) -> dict[Any, Any]:
    """``object_pairs_hook`` for msgpack: the dict, or :class:`DuplicateKey`."""
    out = dict(pairs)
    if len(out) != len(pairs):
        seen: set[Any] = set()
        for key, _ in pairs:
            if key in seen:
                raise DuplicateKey(key)
            seen.add(key)
    return out
