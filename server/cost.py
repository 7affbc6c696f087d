"""The cost model: what a request will cost, counted before the work, so that an over-budget request is
refused (413, naming the term) instead of holding a worker.

Terms of ``POST /v1/check`` (each against its setting):

- ``work`` = plans × (actor modes + static pieces) × steps, steps = ceil(horizon / 0.1 s) (or the count of
  ``options.times`` if larger); a static polygon of n <= 16 vertices is one piece, a larger one counts
  n - 2 (its triangulation's size, the most its convex decomposition can have). ``POLYCHECK_MAX_WORK``.
- ``shape_work`` = plans × Σ over actors whose shape has a part of more than 16 vertices (checked by the
  python-fcl path, whose cost grows with the vertices) of modes × vertices. ``POLYCHECK_MAX_SHAPE_WORK``
  (default 1,000,000: about 2.6 s of python-fcl work on one core; 16 parts of 256 vertices against 2,000
  plans, 21.7 s before this term, is 8.2 million).
- ``static_vertices`` = Σ vertices of the static polygons (their convex decomposition is O(n log n) but
  not free, and not interruptible: 0.7-1.1 s for a 10,000-vertex star on one core).
  ``POLYCHECK_MAX_STATIC_VERTICES`` (default 10,000).
- ``fit_work`` = waypoints × candidate degrees of fitted modes (``options.fit_degree``; ``/v1/fit``).
  ``POLYCHECK_MAX_FIT_WORK``.

**Before validation.** A body over :data:`PRECHECK_BYTES` (and every msgpack body, which is unpacked
anyway) is parsed into plain objects first (``pydantic_core.from_json``: about a third of the cost of the
full validation) and :func:`raw_check_terms` counts the same terms from them, so an oversized request is
refused in milliseconds, not after seconds of validation. The raw count is tolerant (anything malformed
counts 0 and is left to validation to name) and never exceeds the exact count, so it refuses nothing the
exact check (:func:`check_terms`, after validation) would accept. Smaller JSON bodies are validated in
one pass (``model_validate_json``, the fastest path) and counted exactly.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from polycheck.shapes import MAX_NATIVE_VERTICES

from . import schema
from .api_error import ApiError
from .settings import WORK_STEP_S, Settings

#: JSON bodies larger than this are parsed and counted before the full validation (bytes).
PRECHECK_BYTES = 1 << 20


@dataclass(frozen=True)
class Term:
    """One term of the cost model: its value, the limit, the setting and where in the body it comes from."""

    name: str
    value: int
    limit: int
    setting: str
    loc: tuple[str | int, ...]
    formula: str


def over_budget(terms: Iterable[Term]) -> None:
    """Raise a 413 naming every term over its limit (the first one in the message).

    Raises:
        ApiError: 413 ``work_budget_exceeded`` (``fit_budget_exceeded`` when only ``fit_work`` is over).
    """
    over = [t for t in terms if t.value > t.limit]
    if not over:
        return
    messages = [f"{t.name} {t.value:,} = {t.formula} exceeds {t.setting} = {t.limit:,}" for t in over]
    detail = [
        {"loc": ["body", *t.loc], "msg": message, "type": f"{t.name}_budget"}
        for t, message in zip(over, messages, strict=True)
    ]
    code = "fit_budget_exceeded" if all(t.name == "fit_work" for t in over) else "work_budget_exceeded"
    raise ApiError(413, code, messages[0], detail)


# -- exact, on a validated request --------------------------------------------------------------------------
def shape_vertices(shape: Any) -> tuple[int, bool]:
    """``(vertices, native)`` of a validated shape (boxes 4, circles 1)."""
    parts = shape.parts if isinstance(shape, schema.CompoundShape) else [shape]
    total, native = 0, True
    for part in parts:
        n = len(part.points) if isinstance(part, schema.PolygonShape) else 4
        total += n
        native = native and n <= MAX_NATIVE_VERTICES
    return total, native


def static_pieces(n_vertices: int) -> int:
    """Slots a static polygon of ``n_vertices`` may become in the kernel (an upper bound)."""
    return 1 if n_vertices <= MAX_NATIVE_VERTICES else max(1, n_vertices - 2)


def _steps(horizon: float, n_times: int) -> int:
    return max(1, math.ceil(horizon / WORK_STEP_S - 1e-9), n_times)


def terms(  # noqa: D103  (the module docstring defines the terms)
    settings: Settings,
    n_plans: int,
    n_modes: int,
    static_sizes: list[int],
    horizon: float,
    n_times: int,
    heavy_shapes: int,
    fit_waypoints: int,
) -> list[Term]:
    pieces = sum(static_pieces(n) for n in static_sizes)
    steps = _steps(horizon, n_times)
    return [
        Term(
            "work",
            n_plans * (n_modes + pieces) * steps,
            settings.max_work,
            "POLYCHECK_MAX_WORK",
            (),
            f"{n_plans} plans × ({n_modes} actor modes + {pieces} static pieces) × {steps} steps of "
            f"{WORK_STEP_S} s",
        ),
        Term(
            "shape_work",
            n_plans * heavy_shapes,
            settings.max_shape_work,
            "POLYCHECK_MAX_SHAPE_WORK",
            ("actors",),
            f"{n_plans} plans × {heavy_shapes} mode-vertices of shapes with a part over "
            f"{MAX_NATIVE_VERTICES} vertices",
        ),
        Term(
            "static_vertices",
            sum(static_sizes),
            settings.max_static_vertices,
            "POLYCHECK_MAX_STATIC_VERTICES",
            ("static_obstacles",),
            f"vertices of {len(static_sizes)} static polygons",
        ),
        Term(
            "fit_work",
            fit_waypoints,
            settings.max_fit_work,
            "POLYCHECK_MAX_FIT_WORK",
            ("options", "fit_degree"),
            "waypoints of the modes to fit × 1 degree",
        ),
    ]


def check_terms(request: schema.CheckRequest, settings: Settings) -> list[Term]:
    """The terms of a validated ``/v1/check`` request (see the module docstring)."""
    n_modes, heavy, fit_waypoints, ends = 0, 0, 0, [request.horizon]
    for actor in request.actors:
        n_modes += len(actor.modes)
        vertices, native = shape_vertices(actor.shape)
        if not native:
            heavy += len(actor.modes) * vertices
        for mode in actor.modes:
            if isinstance(mode, schema.WaypointMode):
                ends.append(mode.end_time)
                if request.options.fit_degree is not None:
                    fit_waypoints += len(mode.poses)
    times = request.options.times
    return terms(
        settings,
        len(request.plans),
        n_modes,
        [len(o.polygon) for o in request.static_obstacles],
        max(ends),
        0 if times is None else len(times),
        heavy,
        fit_waypoints,
    )


# -- a lower bound, from the parsed body, before validation -------------------------------------------------
def _list(value: Any) -> list[Any]:
    return value if isinstance(value, list) else []


def _dict(value: Any) -> dict[str, Any]:
    return value if isinstance(value, dict) else {}


def _number(value: Any) -> float:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    return float(value) if ok else 0.0


def _raw_shape_vertices(shape: Any) -> tuple[int, bool]:
    shape = _dict(shape)
    parts = _list(shape.get("parts")) if shape.get("type") == "compound" else [shape]
    total, native = 0, True
    for part in parts:
        part = _dict(part)
        n = len(_list(part.get("points"))) if part.get("type") == "polygon" else 4
        total += n
        native = native and n <= MAX_NATIVE_VERTICES
    return total, native


def raw_check_terms(body: Any, settings: Settings) -> list[Term]:
    """The terms counted from a parsed but unvalidated ``/v1/check`` body (never above the exact ones)."""
    body = _dict(body)
    options = _dict(body.get("options"))
    fitting = options.get("fit_degree") is not None
    n_modes, heavy, fit_waypoints = 0, 0, 0
    for actor in _list(body.get("actors")):
        actor = _dict(actor)
        modes = _list(actor.get("modes"))
        n_modes += len(modes)
        vertices, native = _raw_shape_vertices(actor.get("shape"))
        if not native:
            heavy += len(modes) * vertices
        if fitting:
            fit_waypoints += sum(len(_list(_dict(m).get("poses"))) for m in modes if "mean" not in _dict(m))
    horizon = max(0.0, min(_number(body.get("horizon")), schema.MAX_HORIZON_S))
    return terms(
        settings,
        len(_list(body.get("plans"))),
        n_modes,
        [len(_list(_dict(o).get("polygon"))) for o in _list(body.get("static_obstacles"))],
        horizon,
        len(_list(options.get("times"))),
        heavy,
        fit_waypoints,
    )


def raw_fit_work(body: Any) -> int:
    """Waypoints × candidate degrees of a parsed ``/v1/fit`` body (a lower bound of the exact count)."""
    body = _dict(body)
    candidates = 1 if body.get("degree") is not None else schema.MAX_DEGREE + 1
    waypoints = sum(
        len(_list(_dict(mode).get("poses")))
        for actor in _list(body.get("actors"))
        for mode in _list(_dict(actor).get("modes"))
    )
    return waypoints * candidates
