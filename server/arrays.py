"""The array-native body of ``POST /v1/check``: Content-Type ``application/vnd.polycheck.arrays+msgpack``.

The JSON body spends most of its time turning tens of thousands of numbers into Python objects and back.
This body is msgpack whose numeric blocks are :class:`~polycheck_server.schema.NDArray` maps —
``{"dtype": "<f8", "shape": [...], "data": <bin>}`` — decoded with one ``np.frombuffer`` each; the rest
(ids, shapes, ego, static obstacles, options) is the JSON body's, validated by the same pydantic models.
The request is :class:`~polycheck_server.schema.ArraysCheckRequest`; the response is the JSON body's
(``Accept`` picks JSON or msgpack).

Validation is the JSON body's, block by block, and every problem is a 422 whose ``loc`` points into the
body: a shape that does not fit (``["body", "plans", "poses", "shape"]``), a buffer whose length is not
``8 × prod(shape)`` (``[..., "data"]``), a value that is NaN, infinite or out of the JSON field's bounds
(``["body", "actors", "mean", a, m, row, k]``: the element's index). Malformed msgpack is a 400. NaN is
taken only where the library takes it: as the padding of waypoint plans (``plans.times`` / ``poses``
after a plan's end).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from polycheck._typing import NDArrayFloat
from polycheck.plans import EgoPlans
from polycheck.predictions import Predictions, check_log_scale
from polycheck.shapes import Shape

from . import convert, cost, schema
from .convert import CheckInputs, InputError, Loc, ResponseKeys
from .settings import Settings

#: Largest size of each named dimension (the JSON body's list limits).
DIMENSION_LIMITS = {
    "A": 5000,
    "M": 64,
    "D": schema.MAX_DEGREE + 1,
    "K": schema.MAX_POINTS,
    "L": schema.MAX_DEGREE + 1,
    "P": 100_000,
}
DIMENSION_NAMES = {
    "A": "actors",
    "M": "modes",
    "D": "coefficients",
    "K": "waypoints",
    "L": "log-scale coefficients",
    "P": "plans",
    "C": "log-scale components (2 or 4)",
}


@dataclass(frozen=True)
class Bound:
    """The values a block may hold: ``lo <= v <= hi`` (``lo < v`` when ``lo_open``), NaN only with
    ``nan``; ``what`` says it in the error message."""

    lo: float
    hi: float
    what: str
    lo_open: bool = False
    nan: bool = False


COORDINATE = Bound(-schema.MAX_COORDINATE_M, schema.MAX_COORDINATE_M, "a finite number within ±1e7 (m)")
ANGLE = Bound(-1e4, 1e4, "a finite angle within ±1e4 rad")
LENGTH = Bound(0.0, 1e3, "a length in (0, 1000] m", lo_open=True)
TIME = Bound(-schema.MAX_RELATIVE_S, schema.MAX_RELATIVE_S, "a finite time within ±1e4 s")
HORIZON = Bound(0.0, schema.MAX_HORIZON_S, "a horizon in (0, 600] s", lo_open=True)
PROBABILITY = Bound(0.0, 1.0, "a probability in [0, 1]")
LOG_SCALE = Bound(-50.0, 50.0, "a log-scale coefficient within ±50")
SCALE = Bound(0.0, 1e4, "a Laplace scale in (0, 1e4] m", lo_open=True)


def _dotted(loc: Loc) -> str:
    return ".".join(str(part) for part in loc)


def decode(
    block: schema.NDArray,
    loc: Loc,
    dims: Sequence[int | str],
    sizes: dict[str, int],
    bounds: Bound | Sequence[Bound],
) -> NDArrayFloat:
    """The block as a writable float64 array of shape ``dims`` (named dimensions bind ``sizes``, which
    later blocks must match), its values within ``bounds`` (one, or one per entry of the last axis).

    Raises:
        InputError: the shape (``loc + ("shape",)``), the buffer length (``loc + ("data",)``) or the first
            bad value (``loc + index``), named.
    """
    shape = tuple(block.shape)
    spec = "(" + ", ".join(str(d) for d in dims) + ")"
    if len(shape) != len(dims):
        raise InputError((*loc, "shape"), f"expected {len(dims)} dimensions {spec}, got shape {list(shape)}")
    for axis, (want, got) in enumerate(zip(dims, shape, strict=True)):
        if isinstance(want, int):
            if got != want:
                raise InputError(
                    (*loc, "shape"), f"dimension {axis} of {spec} must be {want}, got {list(shape)}"
                )
            continue
        if want == "C" and got not in (2, 4):
            raise InputError((*loc, "shape"), f"dimension {axis} of {spec} (C) must be 2 or 4, got {got}")
        if want in sizes and sizes[want] != got:
            raise InputError(
                (*loc, "shape"),
                f"dimension {axis} of {spec} is {want} = {sizes[want]} ({DIMENSION_NAMES[want]}, set by an "
                f"earlier field), got {got}",
            )
        limit = DIMENSION_LIMITS.get(want)
        if limit is not None and not 1 <= got <= limit:
            raise InputError(
                (*loc, "shape"), f"{want} = {got} {DIMENSION_NAMES[want]}: expected 1 to {limit:,}"
            )
        sizes[want] = got
    count = math.prod(shape)
    if len(block.data) != 8 * count:
        raise InputError(
            (*loc, "data"),
            f"expected 8 × {count:,} = {8 * count:,} bytes of little-endian float64 for shape {list(shape)}, "
            f"got {len(block.data):,}",
        )
    # a native, writable copy: numba compiles read-only arrays as another type
    arr = np.frombuffer(block.data, dtype="<f8").astype(np.float64).reshape(shape)
    per_entry = [bounds] if isinstance(bounds, Bound) else list(bounds)
    for j, bound in enumerate(per_entry):
        values = arr if len(per_entry) == 1 else arr[..., j]
        below = values <= bound.lo if bound.lo_open else values < bound.lo
        bad = below | (values > bound.hi) | (np.isinf(values))
        bad |= np.isnan(values) if not bound.nan else False
        if bad.any():
            index = tuple(int(i) for i in np.unravel_index(int(np.argmax(bad)), values.shape))
            if len(per_entry) > 1:
                index = (*index, j)
            value = float(arr[index])
            raise InputError(
                (*loc, *index), f"{_dotted(loc)}{list(index)} = {value!r}: expected {bound.what}"
            )
    return arr


def _unique(ids: Sequence[str], loc: Loc) -> None:
    seen: dict[str, int] = {}
    for i, value in enumerate(ids):
        if value in seen:
            raise InputError((*loc, i), f"id {value!r} repeats {_dotted(loc)}[{seen[value]}]")
        seen[value] = i


def _increasing(times: NDArrayFloat, loc: Loc) -> None:
    """Strictly increasing along the last axis (NaN padding excepted)."""
    steps = np.diff(times, axis=-1)
    bad = steps <= 0  # NaN compares False: padding passes here, the library checks its order
    if bad.any():
        index = tuple(int(i) for i in np.unravel_index(int(np.argmax(bad)), steps.shape))
        at = (*index[:-1], index[-1] + 1)
        raise InputError(
            (*loc, *at),
            f"{_dotted(loc)}{list(at)} = {float(times[at])!r} s is not after the previous time: expected "
            "strictly increasing times",
        )


def _shapes(actors: schema.ArrayActors, n_actors: int) -> list[Shape | None] | None:
    if actors.shapes is None:
        return None
    if len(actors.shapes) != n_actors:
        raise InputError(
            ("actors", "shapes"), f"expected {n_actors} entries (one per id), got {len(actors.shapes)}"
        )
    return [
        None if shape is None else convert.to_shape(shape, ("actors", "shapes", a))
        for a, shape in enumerate(actors.shapes)
    ]


def predictions(request: schema.ArraysCheckRequest) -> tuple[Predictions, int, int]:
    """``(predictions, A, M)`` of the request's actors (a horizon carrier appended as in the JSON path)."""
    actors = request.actors
    if actors is None or not actors.ids:
        return Predictions.from_actors([], horizon=request.horizon), 0, 0
    loc: Loc = ("actors",)
    n_actors = len(actors.ids)
    _unique(actors.ids, ("actors", "ids"))
    if actors.types is not None and len(actors.types) != n_actors:
        raise InputError(
            ("actors", "types"), f"expected {n_actors} entries (one per id), got {len(actors.types)}"
        )
    sizes = {"A": n_actors}
    extent = decode(actors.extent, (*loc, "extent"), ("A", 2), sizes, LENGTH)
    frame = None
    if actors.scale_frame is not None:
        frame = decode(actors.scale_frame, (*loc, "scale_frame"), ("A",), sizes, ANGLE)
    prob = decode(actors.prob, (*loc, "prob"), ("A", "M"), sizes, PROBABILITY)
    total = prob.sum(axis=1)
    over = np.flatnonzero(total > 1.0 + schema.PROBABILITY_SUM_SLACK)
    if over.size:
        a = int(over[0])
        raise InputError(
            (*loc, "prob", a),
            f"actor {a} ({actors.ids[a]!r}): mode probabilities sum to {float(total[a])!r} > 1",
        )
    shapes = _shapes(actors, n_actors)
    try:
        if actors.mean is not None:
            mean = decode(actors.mean, (*loc, "mean"), ("A", "M", 4, "D"), sizes, COORDINATE)
            log_scale = None
            if actors.log_scale is not None:
                log_scale = decode(
                    actors.log_scale, (*loc, "log_scale"), ("A", "M", "C", "L"), sizes, LOG_SCALE
                )
                try:
                    check_log_scale("log_scale", log_scale[:, :, :2])
                except ValueError as exc:
                    raise InputError((*loc, "log_scale"), str(exc)) from exc
            pred = Predictions(mean, prob, extent, request.horizon, log_scale, frame, actors.ids, shapes)
        else:
            assert actors.times is not None and actors.poses is not None  # the schema's model validator
            times = decode(actors.times, (*loc, "times"), ("K",), sizes, TIME)
            _increasing(times, (*loc, "times"))
            poses = decode(
                actors.poses, (*loc, "poses"), ("A", "M", "K", 3), sizes, (COORDINATE, COORDINATE, ANGLE)
            )
            scales = None
            if actors.scales is not None:
                scales = decode(actors.scales, (*loc, "scales"), ("A", "M", "K", 2), sizes, SCALE)
            pred = Predictions.from_waypoints(times, poses, prob, extent, scales, frame, actors.ids, shapes)
    except InputError:
        raise
    except (ValueError, TypeError) as exc:  # what only the library checks (e.g. a heading jump)
        raise InputError(loc, str(exc)) from exc
    return convert.carry_horizon(pred, request.horizon), n_actors, sizes["M"]


def plans(request: schema.ArraysCheckRequest) -> tuple[EgoPlans, list[str]]:
    """``(plans, ids)`` of the request's plans."""
    body = request.plans
    loc: Loc = ("plans",)
    extent = np.array([request.ego.length, request.ego.width])
    offset = request.ego.ref_offset
    sizes: dict[str, int] = {}
    padded = Bound(
        TIME.lo, TIME.hi, "a time within ±1e4 s (NaN only as padding after the plan's end)", nan=True
    )
    try:
        if body.mean is not None:
            assert body.horizon is not None  # the schema's model validator
            mean = decode(body.mean, (*loc, "mean"), ("P", 4, "D"), sizes, COORDINATE)
            dims: tuple[str, ...] = () if not body.horizon.shape else ("P",)
            horizon = decode(body.horizon, (*loc, "horizon"), dims, sizes, HORIZON)
            ego = EgoPlans.from_polynomials(mean, horizon, extent, offset)
        else:
            assert body.times is not None and body.poses is not None
            nan_coordinate = Bound(
                COORDINATE.lo, COORDINATE.hi, COORDINATE.what + " or NaN padding", nan=True
            )
            nan_angle = Bound(ANGLE.lo, ANGLE.hi, ANGLE.what + " or NaN padding", nan=True)
            poses = decode(
                body.poses, (*loc, "poses"), ("P", "K", 3), sizes, (nan_coordinate, nan_coordinate, nan_angle)
            )
            times_dims = ("K",) if len(body.times.shape) == 1 else ("P", "K")
            times = decode(body.times, (*loc, "times"), times_dims, sizes, padded)
            # their order is the library's to check: only the times before each plan's end count
            end_time = None
            if body.end_time is not None:
                end_time = decode(body.end_time, (*loc, "end_time"), ("P",), sizes, TIME)
            ego = EgoPlans.from_waypoints(times, poses, extent, offset, end_time)
    except InputError:
        raise
    except (ValueError, TypeError) as exc:  # e.g. a finite waypoint after NaN padding, named by index
        raise InputError(loc, str(exc)) from exc
    n_plans = ego.n_plans
    if body.ids is None:
        ids = [str(p) for p in range(n_plans)]
    else:
        if len(body.ids) != n_plans:
            raise InputError((*loc, "ids"), f"expected {n_plans} ids (one per plan), got {len(body.ids)}")
        _unique(body.ids, (*loc, "ids"))
        ids = list(body.ids)
    return ego, ids


def check_inputs(request: schema.ArraysCheckRequest) -> tuple[CheckInputs, ResponseKeys]:
    """What ``polycheck.check`` is called with and what maps its result back (raises :class:`InputError`)."""
    if request.options.fit_degree is not None:
        raise InputError(
            ("options", "fit_degree"),
            "the arrays body takes no fit_degree: fit waypoint modes with POST /v1/fit (or in the library) "
            "and send the polynomials",
        )
    convert.unique_ids(request.static_obstacles, "static_obstacles")
    pred, n_actors, n_modes = predictions(request)
    ego, plan_ids = plans(request)
    inputs = convert.finish_inputs(
        pred, ego, request.plan_time_offset, request.options, convert.static_obstacles(request), n_actors, []
    )
    keys = ResponseKeys(
        plan_ids, [o.id for o in request.static_obstacles], [n_modes] * n_actors, request.options.detail, True
    )
    return inputs, keys


def _last_time(block: schema.NDArray | None) -> float:
    """The last value of a times block, read without decoding it (0 when it has none or is malformed)."""
    if block is None or len(block.data) < 8 or len(block.data) % 8:
        return 0.0
    (value,) = struct.unpack_from("<d", block.data, len(block.data) - 8)
    return value if math.isfinite(value) and abs(value) <= schema.MAX_RELATIVE_S else 0.0


def cost_terms(request: schema.ArraysCheckRequest, settings: Settings) -> list[cost.Term]:
    """The cost model's terms (:mod:`polycheck_server.cost`) from the blocks' shapes, before decoding."""
    body = request.plans
    # tolerant, as the JSON body's raw count: a block of the wrong rank counts 0 (decoding names it)
    n_plans = 0
    if body.poses is not None and len(body.poses.shape) == 3:
        n_plans = body.poses.shape[0]
    elif body.mean is not None and len(body.mean.shape) == 3:
        n_plans = body.mean.shape[0]
    actors = request.actors
    n_actors = 0 if actors is None else len(actors.ids)
    n_modes_each = actors.prob.shape[1] if actors is not None and len(actors.prob.shape) == 2 else 0
    heavy = 0
    if actors is not None and actors.shapes is not None:
        for shape in actors.shapes:
            if shape is not None:
                vertices, native = cost.shape_vertices(shape)
                if not native:
                    heavy += n_modes_each * vertices
    times = request.options.times
    return cost.terms(
        settings,
        n_plans,
        n_actors * n_modes_each,
        [len(o.polygon) for o in request.static_obstacles],
        max(request.horizon, _last_time(None if actors is None else actors.times)),
        0 if times is None else len(times),
        heavy,
        0,
    )


__all__ = ["check_inputs", "cost_terms", "decode"]
