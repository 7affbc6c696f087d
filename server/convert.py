"""Schema → library objects, and library results → response models.

The one place that maps the wire format onto ``polycheck``'s constructors.

Ragged input goes through the library's own constructors: ``Predictions.from_actors`` (modes of different
kinds, degrees and lengths), ``EgoPlans.from_waypoints`` / ``from_polynomials`` per run of consecutive
plans that share a time grid (batching, not padding) and ``EgoPlans.concat`` across runs. Problems the
schema cannot see (a non-convex polygon, a plan starting after the horizon, ...) raise :class:`InputError`
with the JSON path of the offending field, which the HTTP layer turns into a 422.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from itertools import chain
from typing import Any

import numpy as np
from pydantic import ValidationError

from polycheck.checking import CheckResult
from polycheck.deadline import Deadline
from polycheck.errors import ArgumentError, ArgumentTypeError
from polycheck.fitting import fit, max_corner_error
from polycheck.plans import EgoPlans
from polycheck.predictions import Actor, PolyMode, Predictions, check_log_scale
from polycheck.predictions import WaypointMode as LibraryWaypointMode
from polycheck.shapes import Box, Circle, Compound, Polygon, Shape, extent_of
from polycheck.static import StaticObstacles
from polycheck.trajectory import PolyTrajectory

from . import schema

Loc = tuple[str | int, ...]

#: Id of the probability-0 actor that carries the request's horizon when no mode is polynomial (see
#: :func:`predictions`); request ids are never empty, so it cannot clash.
HORIZON_CARRIER_ID = ""


class InputError(ValueError):
    """A request the schema accepted but the library cannot take.

    ``loc`` is the JSON path (without the leading ``"body"``), ``msg`` what is wrong.
    """

    def __init__(self, loc: Loc, msg: str, kind: str = "value_error") -> None:
        super().__init__(f"{'.'.join(str(p) for p in loc)}: {msg}")
        self.loc = loc
        self.msg = msg
        self.kind = kind


@dataclass
class CheckInputs:
    """What :func:`polycheck.check` is called with, plus what maps its result back to the request."""

    predictions: Predictions
    plans: EgoPlans
    static: StaticObstacles | None
    options: dict[str, Any]
    n_actors: int
    warnings: list[str] = field(default_factory=list)


# -- budgets -----------------------------------------------------------------------------------------------
def checked_horizon(request: schema.CheckRequest) -> float:
    """Seconds the check can cover at most: the horizon, or the latest waypoint if later."""
    ends = [
        mode.end_time
        for actor in request.actors
        for mode in actor.modes
        if isinstance(mode, schema.WaypointMode)
    ]
    return max([request.horizon, *ends])


def fit_work(modes: Sequence[schema.WaypointMode], candidates: int) -> int:
    """Waypoints × candidate degrees of a fitting job."""
    return sum(len(mode.poses) for mode in modes) * candidates


# -- shapes ------------------------------------------------------------------------------------------------
def to_shape(
    model: schema.BoxShape | schema.CircleShape | schema.PolygonShape | schema.CompoundShape, loc: Loc
) -> Shape:
    """Convert to a :mod:`polycheck.shapes` shape (body frame, metres)."""
    if isinstance(model, schema.BoxShape):
        return Box(model.length, model.width)
    if isinstance(model, schema.CircleShape):
        return Circle(model.radius)
    if isinstance(model, schema.PolygonShape):
        try:
            return Polygon(np.array(model.points, dtype=np.float64))
        except ValueError as exc:
            raise InputError((*loc, "points"), str(exc).removeprefix("points: ")) from exc
    parts = []
    for i, part in enumerate(model.parts):
        converted = to_shape(part, (*loc, "parts", i))
        assert not isinstance(converted, Compound)
        parts.append(converted)
    return Compound(parts)


def grow_shape(shape: Shape, metres: float) -> Shape:
    """Grow ``shape`` by ``metres`` in every direction.

    The result (box, circle, polygon) contains the Minkowski sum with a disc of that radius.
    """
    if metres <= 0:
        return shape
    if isinstance(shape, Box):
        return Box(shape.length + 2 * metres, shape.width + 2 * metres)
    if isinstance(shape, Circle):
        return Circle(shape.radius + metres)
    if isinstance(shape, Polygon):
        import shapely

        outline = shapely.Polygon(np.asarray(shape.points)).buffer(
            metres, join_style="mitre", mitre_limit=10.0
        )
        return Polygon(np.asarray(outline.exterior.coords)[:-1])
    grown = []
    for part in shape.parts:
        g = grow_shape(part, metres)
        assert not isinstance(g, Compound)
        grown.append(g)
    return Compound(grown)


# -- predictions -------------------------------------------------------------------------------------------
def fit_mode(
    mode: schema.WaypointMode,
    degree: int,
    horizon: float,
    extent: np.ndarray,
    loc: Loc,
    crop: bool = False,
    deadline: Deadline | None = None,
) -> tuple[PolyTrajectory, float]:
    """Fit one waypoint mode: ``(PolyTrajectory, max corner error in m)`` over ``[0, horizon]`` s.

    With ``crop``, waypoints after the horizon are left out (else they are an error); ``deadline`` is
    checked every refinement iteration.
    """
    times = np.asarray(mode.time_values(), dtype=np.float64)
    poses = np.asarray(mode.poses, dtype=np.float64)
    scales = None if mode.scales is None else np.asarray(mode.scales, dtype=np.float64)
    if crop:
        keep = times <= horizon * (1 + 1e-12)
        times, poses = times[keep], poses[keep]
        scales = None if scales is None else scales[keep]
    where = "times" if mode.times is not None else "poses"
    if times.size == 0:
        raise InputError((*loc, where), f"no waypoint within the horizon {horizon!r} s")
    if times[0] < 0:
        raise InputError((*loc, where), f"fitting needs times >= 0 s, got {float(times[0])!r} s")
    if times[-1] > horizon * (1 + 1e-12):
        raise InputError(
            (*loc, where),
            f"the last waypoint ({float(times[-1])!r} s) is after the fitted horizon {horizon!r} s",
        )
    if len(times) < degree + 1:
        raise InputError(
            (*loc, "poses"), f"degree {degree} needs at least {degree + 1} waypoints, got {len(times)}"
        )
    try:
        traj = fit(
            times,
            poses,
            degree,
            extent=extent,
            scales=scales,
            horizon=horizon,
            scale_degree=min(1, len(times) - 1),
            deadline=deadline,
        )
    except (ValueError, TypeError) as exc:
        raise InputError(loc, str(exc)) from exc
    assert isinstance(traj, PolyTrajectory)
    error = float(max_corner_error(traj, times, poses, extent))
    return traj, error


def predictions(
    request: schema.CheckRequest, warnings: list[str], deadline: Deadline | None = None
) -> Predictions:
    """Build the request's actors as :class:`Predictions` via ``from_actors``.

    Waypoint modes are checked as waypoints, or fitted with ``options.fit_degree``.

    The check covers the prediction's horizon, which the library takes from the polynomial modes (T) or,
    without any, from the latest waypoint. So that static obstacles and late plan segments are checked over
    the request's ``horizon`` in every case, a request without polynomial modes gets one extra actor of
    probability 0 (never takes part) whose polynomial carries T; it is dropped from the response.
    """
    degree = request.options.fit_degree  # its budget: polycheck_server.cost (fit_work)
    actors = []
    for a, actor in enumerate(request.actors):
        loc: Loc = ("actors", a)
        shape = to_shape(actor.shape, (*loc, "shape"))
        lib_modes: list[PolyMode | LibraryWaypointMode] = []
        grow = 0.0
        for m, mode in enumerate(actor.modes):
            if isinstance(mode, schema.PolynomialMode):
                lib_modes.append(
                    PolyMode(
                        np.asarray(mode.mean, dtype=np.float64),
                        mode.probability,
                        None if mode.log_scale is None else np.asarray(mode.log_scale, dtype=np.float64),
                    )
                )
            elif degree is not None:
                if deadline is not None:
                    deadline.check("fitting the waypoint modes")
                if mode.end_time < request.horizon - 1e-9:
                    raise InputError(
                        (*loc, "modes", m, "times" if mode.times is not None else "poses"),
                        f"options.fit_degree: the waypoints end at {mode.end_time!r} s, before the "
                        f"horizon {request.horizon!r} s; a fitted polynomial would extrapolate",
                    )
                traj, error = fit_mode(
                    mode, degree, request.horizon, extent_of(shape), (*loc, "modes", m), True, deadline
                )
                lib_modes.append(PolyMode(traj.mean, mode.probability, traj.log_scale))
                warnings.append(
                    f"actors[{a}] ({actor.id!r}) mode {m}: fitted with degree {degree}, "
                    f"max corner error {error:.4f} m"
                )
                grow = max(grow, error)
            else:
                lib_modes.append(
                    LibraryWaypointMode(
                        np.asarray(mode.time_values(), dtype=np.float64),
                        np.asarray(mode.poses, dtype=np.float64),
                        mode.probability,
                        None if mode.scales is None else np.asarray(mode.scales, dtype=np.float64),
                    )
                )
        if grow > 0:
            shape = grow_shape(shape, grow)
            warnings.append(
                f"actors[{a}] ({actor.id!r}): shape grown by {grow:.4f} m, the largest corner error "
                "of its fitted modes"
            )
        actors.append(Actor(actor.id, shape, lib_modes, actor.scale_frame))
    try:
        pred = carry_horizon(Predictions.from_actors(actors, horizon=request.horizon), request.horizon)
    except (ArgumentError, ArgumentTypeError) as exc:
        # from_actors locates its errors in the request's own terms (actors[a].modes[m].<field>)
        loc = exc.path if exc.field == "actors" else ("actors",)
        raise InputError(loc, str(exc)) from exc
    except (ValueError, TypeError) as exc:
        raise InputError(("actors",), str(exc)) from exc
    return pred


def carry_horizon(pred: Predictions, horizon: float) -> Predictions:
    """``pred`` checked over at least ``horizon`` s: when its own horizon is shorter (waypoint modes only),
    one extra actor of probability 0 (never takes part; dropped from the response) carries it."""
    if pred.horizon >= horizon:
        return pred
    carrier = Predictions(
        np.array([[[[0.0], [0.0], [0.0], [1.0]]]]),
        np.zeros((1, 1)),
        np.ones((1, 2)),
        horizon,
        ids=[HORIZON_CARRIER_ID],
    )
    return Predictions.concat(pred, carrier) if pred.n_actors else carrier


# -- plans -------------------------------------------------------------------------------------------------
def _grid_key(plan: schema.Plan) -> tuple[Any, ...]:
    if plan.mean is not None:
        return ("polynomial", len(plan.mean[0]))
    if plan.times is not None:
        return ("times", tuple(plan.times))
    assert plan.poses is not None
    return ("step", plan.time_step, len(plan.poses))


def _stack_poses(run: Sequence[schema.Plan]) -> np.ndarray:
    """(P, K, 3) float64 poses of a run of waypoint plans that share K.

    ``np.fromiter`` over the flattened floats: about twice as fast as ``np.array`` on the nested lists,
    which has to discover the nesting first.
    """
    n_poses = len(run[0].poses or ())
    flat = chain.from_iterable(chain.from_iterable(plan.poses or () for plan in run))
    return np.fromiter(flat, dtype=np.float64, count=len(run) * n_poses * 3).reshape(len(run), n_poses, 3)


def plans(request: schema.CheckRequest) -> EgoPlans:
    """Build the request's plans as one :class:`EgoPlans`, in request order (:func:`plans_of`)."""
    return plans_of(request.ego, request.plans)


def plans_of(ego: schema.Ego, items: Sequence[schema.Plan]) -> EgoPlans:
    """The plans ``items`` of the box ``ego`` as one :class:`EgoPlans`, in order.

    Each run of consecutive plans that share a time grid (or a polynomial degree) is built by one library
    call, the runs are concatenated.
    """
    extent = np.array([ego.length, ego.width])
    batches = []
    start = 0
    while start < len(items):
        key = _grid_key(items[start])
        stop = start + 1
        while stop < len(items) and _grid_key(items[stop]) == key:
            stop += 1
        run = items[start:stop]
        try:
            if run[0].is_polynomial:
                batches.append(
                    EgoPlans.from_polynomials(
                        np.array([p.mean for p in run], dtype=np.float64),
                        np.array([p.horizon for p in run], dtype=np.float64),
                        extent,
                        ego.ref_offset,
                    )
                )
            else:
                batches.append(
                    EgoPlans.from_waypoints(
                        np.asarray(run[0].time_values(), dtype=np.float64),
                        _stack_poses(run),
                        extent,
                        ego.ref_offset,
                    )
                )
        except (ValueError, TypeError) as exc:
            raise InputError(("plans", start), str(exc)) from exc
        start = stop
    return batches[0] if len(batches) == 1 else EgoPlans.concat(*batches)


def static_obstacles(request: schema.CheckRequest | schema.ArraysCheckRequest) -> StaticObstacles | None:
    """Decompose the static polygons (world frame) into convex pieces, or return None."""
    if not request.static_obstacles:
        return None
    import shapely

    polygons = []
    for i, obstacle in enumerate(request.static_obstacles):
        polygon = shapely.Polygon(obstacle.polygon)
        if not polygon.is_valid or polygon.area <= 0:
            reason = shapely.is_valid_reason(polygon) if not polygon.is_valid else "zero area"
            raise InputError(
                ("static_obstacles", i, "polygon"), f"expected a simple polygon with positive area ({reason})"
            )
        polygons.append(polygon)
    try:
        return StaticObstacles(polygons, [o.id for o in request.static_obstacles])
    except (ValueError, TypeError) as exc:
        raise InputError(("static_obstacles",), str(exc)) from exc


def unique_ids(items: Sequence[Any], name: str) -> None:
    """Raise an :class:`InputError` at the first item whose ``id`` repeats an earlier one."""
    seen: dict[str, int] = {}
    for i, item in enumerate(items):
        if item.id in seen:
            raise InputError((name, i, "id"), f"id {item.id!r} repeats {name}[{seen[item.id]}]")
        seen[item.id] = i


def check_inputs(request: schema.CheckRequest, deadline: Deadline | None = None) -> CheckInputs:
    """Everything :func:`polycheck.check` needs for ``request`` (raises :class:`InputError`; ``deadline``
    is checked between fitted modes)."""
    unique_ids(request.actors, "actors")
    unique_ids(request.plans, "plans")
    unique_ids(request.static_obstacles, "static_obstacles")
    warnings: list[str] = []
    pred = predictions(request, warnings, deadline)
    ego = plans(request)
    return finish_inputs(
        pred,
        ego,
        request.plan_time_offset,
        request.options,
        static_obstacles(request),
        len(request.actors),
        warnings,
    )


def finish_inputs(
    pred: Predictions,
    ego: EgoPlans,
    offset: float,
    opts: schema.CheckOptions,
    static: StaticObstacles | None,
    n_actors: int,
    warnings: list[str],
) -> CheckInputs:
    """The checks every body format shares once its predictions and plans are built (plans inside the
    horizon, ``options.times`` inside it), and the keyword arguments of ``polycheck.check``."""
    starts = np.asarray(ego.start_time) + offset
    late = np.flatnonzero(starts > pred.horizon + 1e-9)
    if late.size:
        p = int(late[0])
        loc: Loc = ("plan_start_time",) if offset > pred.horizon else ("plans", p)
        raise InputError(
            loc,
            f"plan {p} starts {float(starts[p])!r} s after prediction_time, beyond the checked "
            f"horizon {pred.horizon!r} s",
        )
    ends = np.asarray(ego.end_time) + offset
    early = np.flatnonzero(ends < 0.0)
    if early.size:  # nothing of it is checked: an answer would say "free" about nothing
        p = int(early[0])
        raise InputError(
            ("plans", p),
            f"plan {p} ends {float(ends[p])!r} s after prediction_time, before it: no instant of the plan "
            "lies in the predictions' horizon",
        )
    if opts.times is not None and not any(0.0 <= t <= pred.horizon + 1e-9 for t in opts.times):
        raise InputError(
            ("options", "times"),
            f"no time lies in the checked horizon [0, {pred.horizon!r}] s: nothing would be checked",
        )
    options: dict[str, Any] = {
        "times": None if opts.times is None else np.asarray(opts.times, dtype=np.float64),
        "plan_time_offset": offset,
        "margin": opts.margin,
        "confidence": opts.confidence,
        "min_probability": opts.min_probability,
        "probability": opts.probability,
        "clearance": opts.clearance,
        "clearance_cap": opts.clearance_cap,
        "detail": opts.detail,
    }
    return CheckInputs(pred, ego, static, options, n_actors, warnings)


# -- results -----------------------------------------------------------------------------------------------
def _finite(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


@dataclass(frozen=True)
class ResponseKeys:
    """What maps a result back to a request's terms, whatever its body format: the plan and static ids,
    the modes each actor gave (hits on padding modes are never reported) and ``options.detail``."""

    plan_ids: Sequence[str]
    static_ids: Sequence[str]
    modes_per_actor: Sequence[int]
    detail: bool
    arrays: bool = False  # the array-native body: an actor's fields are blocks indexed [a, m, ...]

    def mode_loc(self, actor: int, mode: int) -> Loc:
        """Where actor ``actor``'s mode ``mode`` (the library's indices: the request's order) is given."""
        return ("actors", "mean", actor, mode) if self.arrays else ("actors", actor, "modes", mode, "mean")

    @classmethod
    def of(cls, request: schema.CheckRequest) -> ResponseKeys:
        """The keys of a JSON / msgpack request."""
        return cls(
            [plan.id for plan in request.plans],
            [o.id for o in request.static_obstacles],
            [len(actor.modes) for actor in request.actors],
            request.options.detail,
        )


def check_response(
    keys: ResponseKeys, inputs: CheckInputs, result: CheckResult, timing_ms: dict[str, float]
) -> dict[str, Any]:
    """The ``/v1/check`` answer of ``result`` as plain data, field by field :class:`schema.CheckResponse`
    (times are already relative to ``prediction_time``: t = 0). Built from lists, not models: on 200
    plans this is a tenth of a millisecond, about a tenth of building the models."""
    actor_ids = result.actor_ids
    static_ids = keys.static_ids
    n_actors = inputs.n_actors
    hits: dict[int, list[dict[str, Any]]] = {}
    if keys.detail:
        n_modes = np.zeros(max(1, n_actors), dtype=np.int64)
        n_modes[:n_actors] = keys.modes_per_actor
        pm = result.pair_mode_first_time
        prob = result.pair_mode_probability
        if pm is not None and n_actors:
            for p, a, m in np.argwhere(np.isfinite(pm[:, :n_actors])):
                if m < n_modes[a]:
                    probability = None if prob is None else _finite(prob[p, a, m])
                    hits.setdefault(int(p), []).append(
                        {
                            "actor_id": actor_ids[a],
                            "mode": int(m),
                            "static_id": None,
                            "first_time": float(pm[p, a, m]),
                            "probability": probability,
                        }
                    )
        for p, s in np.argwhere(np.isfinite(result.static_first_time)):
            hits.setdefault(int(p), []).append(
                {
                    "actor_id": None,
                    "mode": None,
                    "static_id": static_ids[s],
                    "first_time": float(result.static_first_time[p, s]),
                    "probability": None,
                }
            )
    columns = zip(
        keys.plan_ids,
        result.collides.tolist(),
        _finite_list(result.first_time),
        result.actor.tolist(),
        result.mode.tolist(),
        result.static.tolist(),
        _finite_list(result.probability),
        _finite_list(result.clearance),
        strict=True,
    )
    results = []
    for p, (plan_id, collides, first, actor, mode, static, probability, clearance) in enumerate(columns):
        by_actor = 0 <= actor < n_actors
        results.append(
            {
                "plan_id": plan_id,
                "collides": collides,
                "first_time": first,
                "actor_id": actor_ids[actor] if by_actor else None,
                "mode": mode if by_actor and mode >= 0 else None,
                "static_id": static_ids[static] if static >= 0 else None,
                "probability": probability,
                "clearance": clearance,
                "hits": hits.get(p, []) if keys.detail else None,
            }
        )
    warnings = list(inputs.warnings)
    if result.degenerate_heading_intervals:
        warnings.append(
            f"{result.degenerate_heading_intervals} intervals with an undefined actor heading were "
            "checked with the actor's circumscribed disc"
        )
    return {"results": results, "timing_ms": timing_ms, "warnings": warnings}


def _finite_list(values: Any) -> list[float | None]:
    return [v if math.isfinite(v) else None for v in np.asarray(values, dtype=np.float64).tolist()]


# -- fitting -----------------------------------------------------------------------------------------------
def fit_response(
    request: schema.FitRequest,
    max_fit_work: int,
    timing_ms: dict[str, float],
    deadline: Deadline | None = None,
) -> schema.FitResponse:
    """Fit every waypoint mode of ``request`` (``/v1/fit``); raises :class:`InputError`.

    ``deadline`` is checked before every fit. A fit whose polynomial ``/v1/check`` would refuse (a
    coefficient or a log-scale beyond the schema's limits) is a 422 at its mode: the response is always a
    valid ``/v1/check`` input.
    """
    unique_ids(request.actors, "actors")
    horizon = request.horizon
    if horizon is None:
        horizon = max(mode.end_time for actor in request.actors for mode in actor.modes)
        if not horizon > 0:
            raise InputError(("horizon",), "every waypoint is at t <= 0 s: give the horizon (s) explicitly")
    modes = [mode for actor in request.actors for mode in actor.modes]
    candidates = 1 if request.degree is not None else schema.MAX_DEGREE + 1
    work = fit_work(modes, candidates)
    if work > max_fit_work:
        raise InputError(
            ("actors",),
            f"fitting {work} waypoint-degrees exceeds the fit budget POLYCHECK_MAX_FIT_WORK = {max_fit_work}",
            "fit_budget",
        )
    out_actors, fits, warnings = [], [], []
    for a, actor in enumerate(request.actors):
        shape = to_shape(actor.shape, ("actors", a, "shape"))
        extent = extent_of(shape)
        fitted_modes: list[schema.PolynomialMode | schema.WaypointMode] = []
        for m, mode in enumerate(actor.modes):
            loc: Loc = ("actors", a, "modes", m)
            if request.degree is not None:
                degrees = [request.degree]
            else:
                degrees = list(
                    range(1 if len(mode.poses) > 1 else 0, min(schema.MAX_DEGREE, len(mode.poses) - 1) + 1)
                )
            best: tuple[float, int, Any] | None = None
            for degree in degrees:
                if deadline is not None:
                    deadline.check("fitting the waypoint modes")
                traj, error = fit_mode(mode, degree, horizon, extent, loc, deadline=deadline)
                if best is None or error < best[0]:
                    best = (error, degree, traj)
                if request.degree is None and error <= request.max_error:
                    best = (error, degree, traj)
                    break
            assert best is not None
            error, degree, traj = best
            if request.degree is None and error > request.max_error:
                warnings.append(
                    f"actors[{a}] mode {m}: no degree reaches max_error = {request.max_error} m; "
                    f"degree {degree} has the least error, {error:.4f} m"
                )
            if mode.end_time < horizon - 1e-9:
                warnings.append(
                    f"actors[{a}] mode {m}: its waypoints end at {mode.end_time!r} s, before the "
                    f"horizon {horizon!r} s: the polynomial extrapolates beyond"
                )
            try:
                fitted = schema.PolynomialMode(
                    probability=mode.probability,
                    mean=np.asarray(traj.mean).tolist(),
                    log_scale=None if traj.log_scale is None else np.asarray(traj.log_scale).tolist(),
                )
                if fitted.log_scale is not None:
                    check_log_scale("log_scale", np.asarray(fitted.log_scale)[:2])
            except (ValidationError, ValueError) as exc:
                first = exc.errors()[0]["msg"] if isinstance(exc, ValidationError) else str(exc)
                raise InputError(
                    (*loc, "poses"),
                    f"the degree-{degree} polynomial fitted to these waypoints is outside what /v1/check "
                    f"accepts ({first}): check the poses and scales",
                ) from exc
            fitted_modes.append(fitted)
            fits.append(schema.FitInfo(actor_id=actor.id, mode=m, degree=degree, max_corner_error=error))
        out_actors.append(
            schema.ActorIn(
                id=actor.id,
                type=actor.type,
                scale_frame=actor.scale_frame,
                shape=actor.shape,
                modes=fitted_modes,
            )
        )
    return schema.FitResponse(
        horizon=horizon, actors=out_actors, fits=fits, timing_ms=timing_ms, warnings=warnings
    )
