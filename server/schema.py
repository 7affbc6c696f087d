"""Request and response models of the HTTP API (pydantic v2), the one place that defines the wire format.

Every number is a strict, finite float: JSON ``NaN``/``Infinity``/``1e999``, booleans and numeric strings are
rejected (422 naming the JSON path); integers are accepted where a float is expected. Unknown fields are
rejected too (a typo such as ``log_scales`` must not be silently ignored). Values are bounded so that no
request can push the kernel into overflow: coordinates within ±1e7 m, times within ±1e4 s of the reference,
horizons up to 600 s.

Units: metres, radians (counter-clockwise from +x), seconds. ``prediction_time`` and ``plan_start_time`` are
instants on any clock common to both (e.g. UNIX seconds); every other time is relative:

- actor waypoint modes: seconds after ``prediction_time``; ``time_step`` means waypoint k is at
  ``k * time_step`` (k = 0 .. K-1);
- plans: seconds after ``plan_start_time`` (the plan's clock); ``time_step`` as above; a polynomial plan
  covers ``[0, horizon]`` of its clock, ``tau = t / horizon``;
- polynomial modes: coefficients over ``tau = t / horizon`` (the request's ``horizon``), t after
  ``prediction_time``, lowest order first, rows ``[c_x, c_y, s, c]`` (heading ``atan2(s, c)``);
- every time in a response is seconds after ``prediction_time``.
"""

from __future__ import annotations

from typing import Annotated, Any, Final, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Discriminator,
    Field,
    StrictBool,
    StrictInt,
    Tag,
    ValidationInfo,
    field_validator,
    model_validator,
)

#: Largest polynomial degree the kernel takes (``polycheck.basis.MAX_DEGREE``).
MAX_DEGREE: Final = 8
#: |x|, |y| bound (m) of positions and of polynomial coefficients of c_x, c_y.
MAX_COORDINATE_M: Final = 1e7
#: |t| bound (s) of relative times.
MAX_RELATIVE_S: Final = 1e4
#: Longest horizon (s).
MAX_HORIZON_S: Final = 600.0
#: Most waypoints in one mode, plan or ``options.times``.
MAX_POINTS: Final = 10_000
#: Sum of an actor's mode probabilities may exceed 1 by this much (``polycheck.predictions``).
PROBABILITY_SUM_SLACK: Final = 1e-6


def _number(**bounds: Any) -> Any:
    return Field(strict=True, allow_inf_nan=False, **bounds)


Coordinate = Annotated[float, _number(ge=-MAX_COORDINATE_M, le=MAX_COORDINATE_M)]
"""Metres (position or polynomial coefficient)."""
Angle = Annotated[float, _number(ge=-1e4, le=1e4)]
"""Radians."""
Length = Annotated[float, _number(gt=0.0, le=1e3)]
"""A positive size in metres."""
Offset = Annotated[float, _number(ge=-1e3, le=1e3)]
"""A signed distance in metres."""
RelativeTime = Annotated[float, _number(ge=-MAX_RELATIVE_S, le=MAX_RELATIVE_S)]
"""Seconds relative to a reference instant."""
TimeStep = Annotated[float, _number(ge=1e-3, le=60.0)]
"""Seconds between waypoints."""
Horizon = Annotated[float, _number(gt=0.0, le=MAX_HORIZON_S)]
"""Seconds."""
Timestamp = Annotated[float, _number(ge=-1e11, le=1e11)]
"""An instant in seconds on the caller's clock (e.g. UNIX time)."""
Probability = Annotated[float, _number(ge=0.0, le=1.0)]
LogScale = Annotated[float, _number(ge=-50.0, le=50.0)]
"""A coefficient of log b(tau), b in metres."""
Scale = Annotated[float, _number(gt=0.0, le=1e4)]
"""A Laplace scale b in metres."""
Identifier = Annotated[str, Field(strict=True, min_length=1, max_length=128)]

# Fixed-length arrays: lax only in the container (msgpack hands over lists), the numbers stay strict.
Pose = Annotated[tuple[Coordinate, Coordinate, Angle], Field(strict=False)]
"""[x, y, yaw]: metres, metres, radians."""
Point = Annotated[tuple[Coordinate, Coordinate], Field(strict=False)]
"""[x, y] in metres."""
ScalePair = Annotated[tuple[Scale, Scale], Field(strict=False)]
"""Laplace scales [b_x, b_y] (m) along the actor's scale frame."""
CoefficientRow = Annotated[list[Coordinate], Field(min_length=1, max_length=MAX_DEGREE + 1)]
LogScaleRow = Annotated[list[LogScale], Field(min_length=1, max_length=MAX_DEGREE + 1)]


class Strict(BaseModel):
    """Base of every request model: strict types, no unknown fields, no NaN/inf."""

    model_config = ConfigDict(strict=True, extra="forbid", allow_inf_nan=False, frozen=True)


def _equal_rows(rows: list[list[float]] | None, name: str) -> None:
    if rows is not None and len({len(row) for row in rows}) > 1:
        lengths = [len(row) for row in rows]
        raise ValueError(
            f"{name}: every row needs the same number of coefficients, got row lengths {lengths}"
        )


def _increasing(times: list[float] | None) -> None:
    if times is None:
        return
    for k in range(1, len(times)):
        if not times[k] > times[k - 1]:
            raise ValueError(
                f"times[{k}] = {times[k]!r} s is not after times[{k - 1}] = {times[k - 1]!r} s: "
                "expected strictly increasing times"
            )


def _probability_sum(modes: list[Any]) -> list[Any]:
    total = sum(mode.probability for mode in modes)
    if total > 1.0 + PROBABILITY_SUM_SLACK:
        raise ValueError(f"mode probabilities sum to {total!r} > 1")
    return modes


def _times_match_poses(times: list[float] | None, info: ValidationInfo) -> None:
    poses = info.data.get("poses")
    if times is not None and poses is not None and len(times) != len(poses):
        raise ValueError(f"expected one time per pose ({len(poses)}), got {len(times)}")


class _Timed(Strict):
    """Waypoints with either ``time_step`` (k * time_step) or explicit ``times``."""

    poses: Annotated[list[Pose], Field(min_length=1, max_length=MAX_POINTS)]
    time_step: TimeStep | None = None
    times: Annotated[list[RelativeTime], Field(min_length=1, max_length=MAX_POINTS)] | None = None

    @field_validator("times")
    @classmethod
    def _check_times(cls, times: list[float] | None, info: ValidationInfo) -> list[float] | None:
        _times_match_poses(times, info)
        _increasing(times)
        return times

    @model_validator(mode="after")
    def _one_clock(self) -> _Timed:
        if (self.time_step is None) == (self.times is None):
            raise ValueError("give exactly one of time_step (s) and times (s)")
        return self

    def time_values(self) -> list[float]:
        """Return the K waypoint times in seconds (``k * time_step`` or ``times``)."""
        if self.times is not None:
            return list(self.times)
        assert self.time_step is not None
        return [k * self.time_step for k in range(len(self.poses))]

    @property
    def end_time(self) -> float:
        """Seconds: the last waypoint's time."""
        if self.times is not None:
            return self.times[-1]
        assert self.time_step is not None
        return (len(self.poses) - 1) * self.time_step


# -- shapes ------------------------------------------------------------------------------------------------
class BoxShape(Strict):
    """A rectangle centred on the reference point: ``length`` along the heading, ``width`` across (m)."""

    type: Literal["box"]
    length: Length
    width: Length


class CircleShape(Strict):
    """A disc of ``radius`` metres centred on the reference point."""

    type: Literal["circle"]
    radius: Length


class PolygonShape(Strict):
    """A convex polygon in the body frame (x forward, y left; metres), vertices in any order."""

    type: Literal["polygon"]
    points: Annotated[list[Point], Field(min_length=3, max_length=256)]


SimpleShape = Annotated[BoxShape | CircleShape | PolygonShape, Field(discriminator="type")]


class CompoundShape(Strict):
    """A union of convex parts (e.g. a non-convex outline split into convex pieces)."""

    type: Literal["compound"]
    parts: Annotated[list[SimpleShape], Field(min_length=1, max_length=16)]


Shape = Annotated[BoxShape | CircleShape | PolygonShape | CompoundShape, Field(discriminator="type")]


# -- predictions -------------------------------------------------------------------------------------------
class PolynomialMode(Strict):
    """A polynomial mode of a predicted actor.

    ``mean``: 4 rows [c_x, c_y, s, c] of d + 1 coefficients over tau = t / horizon, lowest order first,
    d <= 8; and optional ``log_scale`` (2 rows [c_x, c_y] or 4 rows of log b(tau), b in
    metres along the actor's scale frame).
    """

    probability: Probability
    mean: Annotated[list[CoefficientRow], Field(min_length=4, max_length=4)]
    log_scale: Annotated[list[LogScaleRow], Field(min_length=2, max_length=4)] | None = None

    @field_validator("mean")
    @classmethod
    def _mean_rows(cls, mean: list[list[float]]) -> list[list[float]]:
        _equal_rows(mean, "mean")
        return mean

    @field_validator("log_scale")
    @classmethod
    def _log_scale_rows(cls, log_scale: list[list[float]] | None) -> list[list[float]] | None:
        if log_scale is not None and len(log_scale) == 3:
            raise ValueError("log_scale: expected 2 rows [c_x, c_y] or 4 rows [c_x, c_y, s, c], got 3")
        _equal_rows(log_scale, "log_scale")
        return log_scale


class WaypointMode(_Timed):
    """A waypoint mode (as Autoware's PredictedPath sends it), checked as linear segments.

    Poses [x, y, yaw] of the actor's centre at ``k * time_step`` or ``times`` (s after
    ``prediction_time``). Optional per-waypoint Laplace ``scales`` [b_x, b_y] (m).
    """

    probability: Probability
    scales: Annotated[list[ScalePair], Field(min_length=1, max_length=MAX_POINTS)] | None = None

    @field_validator("scales")
    @classmethod
    def _check_scales(cls, scales: list[Any] | None, info: ValidationInfo) -> list[Any] | None:
        poses = info.data.get("poses")
        if scales is not None and poses is not None and len(scales) != len(poses):
            raise ValueError(f"expected one scale pair per pose ({len(poses)}), got {len(scales)}")
        return scales


def _mode_kind(value: Any) -> str:
    has_mean = ("mean" in value) if isinstance(value, dict) else hasattr(value, "mean")
    return "polynomial" if has_mean else "waypoints"


Mode = Annotated[
    Annotated[PolynomialMode, Tag("polynomial")] | Annotated[WaypointMode, Tag("waypoints")],
    Discriminator(_mode_kind),
]
"""A mode: polynomial when it has ``mean``, waypoints otherwise."""

ActorType = Literal["vehicle", "bicyclist", "pedestrian", "other"]


class ActorIn(Strict):
    """One predicted actor.

    Its shape (body frame, origin at the predicted reference point), modes, and ``scale_frame`` (rad):
    the axes along which the c_x, c_y Laplace scales are independent.
    """

    id: Identifier
    type: ActorType = "other"
    scale_frame: Angle = 0.0
    shape: Shape
    modes: Annotated[list[Mode], Field(min_length=1, max_length=64)]

    @field_validator("modes")
    @classmethod
    def _probabilities_sum(cls, modes: list[Any]) -> list[Any]:
        return _probability_sum(modes)


# -- ego ---------------------------------------------------------------------------------------------------
class Ego(Strict):
    """The ego's box (m); its centre lies ``ref_offset`` metres ahead of the planned reference point."""

    length: Length
    width: Length
    ref_offset: Offset = 0.0


class Plan(Strict):
    """One candidate plan of the ego's reference point: waypoints or a polynomial.

    - Waypoints: ``poses`` [x, y, yaw] with ``time_step`` (waypoint k at ``k * time_step``) or ``times``
      (s after ``plan_start_time``), linear between waypoints.
    - Polynomial: ``mean``, 4 rows [c_x, c_y, s, c] over tau = t / horizon, with the plan's own ``horizon``
      (s, t after ``plan_start_time``).

    One model rather than a tagged union: a union needs a callable discriminator (the wire format has no
    tag), which makes pydantic build the whole plan as Python objects before validating it a second time;
    on 200 plans of 80 waypoints that doubled the parse time.
    """

    id: Identifier
    poses: Annotated[list[Pose], Field(min_length=1, max_length=MAX_POINTS)] | None = None
    time_step: TimeStep | None = None
    times: Annotated[list[RelativeTime], Field(min_length=1, max_length=MAX_POINTS)] | None = None
    mean: Annotated[list[CoefficientRow], Field(min_length=4, max_length=4)] | None = None
    horizon: Horizon | None = None

    @field_validator("times")
    @classmethod
    def _check_times(cls, times: list[float] | None, info: ValidationInfo) -> list[float] | None:
        _times_match_poses(times, info)
        _increasing(times)
        return times

    @field_validator("mean")
    @classmethod
    def _mean_rows(cls, mean: list[list[float]] | None) -> list[list[float]] | None:
        _equal_rows(mean, "mean")
        return mean

    @model_validator(mode="after")
    def _one_kind(self) -> Plan:
        if self.mean is not None:
            extra = [name for name in ("poses", "time_step", "times") if getattr(self, name) is not None]
            if extra:
                raise ValueError(
                    f"a polynomial plan (mean) takes no {', '.join(extra)}: give either mean and horizon "
                    "or poses with time_step or times"
                )
            if self.horizon is None:
                raise ValueError("a polynomial plan (mean) needs its horizon (s)")
            return self
        if self.poses is None:
            raise ValueError("give either poses (with time_step or times) or mean (with horizon)")
        if self.horizon is not None:
            raise ValueError(
                "horizon belongs to polynomial plans (mean); a waypoint plan ends at its last pose"
            )
        if (self.time_step is None) == (self.times is None):
            raise ValueError("give exactly one of time_step (s) and times (s)")
        return self

    @property
    def is_polynomial(self) -> bool:
        """True for a polynomial plan (``mean``), False for waypoints."""
        return self.mean is not None

    def time_values(self) -> list[float]:
        """Return the K waypoint times in seconds (``k * time_step`` or ``times``) of a waypoint plan."""
        if self.times is not None:
            return list(self.times)
        assert self.time_step is not None and self.poses is not None
        return [k * self.time_step for k in range(len(self.poses))]


class StaticObstacle(Strict):
    """A static polygon in the world frame (m), convex or not, without holes."""

    id: Identifier
    polygon: Annotated[list[Point], Field(min_length=3, max_length=10_000)]


class CheckOptions(Strict):
    """How to check (see ``polycheck.check``).

    ``times``: seconds after ``prediction_time`` for a discrete check at exactly those instants (null:
    continuous, certified). ``margin``: metres every shape is grown by. ``confidence``: grow actors by their
    per-axis alpha-quantile (needs scales). ``min_probability``: modes below it do not take part.
    ``probability``: lower bound on the collision probability (needs scales). ``clearance``: minimum
    distance (m), reported when below ``clearance_cap``. ``detail``: per actor mode hits. ``fit_degree``:
    fit waypoint modes with polynomials of that degree first (their max corner error is reported in
    ``warnings`` and the actor's shape grown by it).
    """

    times: Annotated[list[RelativeTime], Field(min_length=1, max_length=MAX_POINTS)] | None = None
    margin: Annotated[float, _number(ge=0.0, le=100.0)] = 0.0
    confidence: Annotated[float, _number(gt=0.0, lt=1.0)] | None = None
    min_probability: Probability = 0.0
    probability: StrictBool = False
    clearance: StrictBool = True
    clearance_cap: Annotated[float, _number(gt=0.0, le=1000.0)] = 10.0
    detail: StrictBool = False
    fit_degree: Annotated[StrictInt, Field(ge=0, le=MAX_DEGREE)] | None = None

    @field_validator("times")
    @classmethod
    def _check_times(cls, times: list[float] | None) -> list[float] | None:
        _increasing(times)
        return times


class CheckRequest(Strict):
    """``POST /v1/check``: predictions and candidate plans of one planning cycle."""

    prediction_time: Timestamp
    plan_start_time: Timestamp | None = Field(None, description="defaults to prediction_time")
    horizon: Horizon
    actors: Annotated[list[ActorIn], Field(max_length=5000)] = []
    ego: Ego
    plans: Annotated[list[Plan], Field(min_length=1, max_length=100_000)]
    static_obstacles: Annotated[list[StaticObstacle], Field(max_length=10_000)] = []
    options: CheckOptions = CheckOptions()

    @property
    def plan_time_offset(self) -> float:
        """Seconds: plan clock minus prediction clock (``plan_start_time - prediction_time``)."""
        start = self.prediction_time if self.plan_start_time is None else self.plan_start_time
        return start - self.prediction_time


#: Content-Type of the array-native ``/v1/check`` body (:class:`ArraysCheckRequest`).
ARRAYS_MEDIA_TYPE: Final = "application/vnd.polycheck.arrays+msgpack"


class NDArray(Strict):
    """A numeric block of the array-native body: ``shape`` and the values as one buffer of
    little-endian float64 (``dtype "<f8"``) in C order, ``8 × prod(shape)`` bytes (msgpack ``bin``).

    Decoded with ``np.frombuffer``: no Python object per number. The values obey the same bounds as the
    JSON fields they stand for (finite; NaN only where a field says so).
    """

    dtype: Literal["<f8"]
    shape: Annotated[
        list[Annotated[StrictInt, Field(ge=0, le=10_000_000)]], Field(min_length=0, max_length=4)
    ]
    data: bytes = Field(strict=True)


class ArrayActors(Strict):
    """A actors × M modes as arrays: polynomial modes (``mean``) or waypoint modes (``times`` + ``poses``).

    - ``ids`` (A), optional ``types`` (A) and ``shapes`` (A entries, each a shape object or null = the box
      of ``extent``); ``extent`` ``(A, 2)`` [length, width] m; ``scale_frame`` ``(A,)`` rad.
    - ``prob`` ``(A, M)``: mode probabilities, 0 = padding (an actor with fewer modes pads with 0).
    - Polynomial: ``mean`` ``(A, M, 4, D)`` over tau = t / ``horizon``, ``log_scale`` ``(A, M, C, K)``
      (C = 2 or 4) optional.
    - Waypoints: ``times`` ``(K,)`` s after ``prediction_time`` (shared), ``poses`` ``(A, M, K, 3)``
      [x, y, yaw], ``scales`` ``(A, M, K, 2)`` optional.
    """

    ids: Annotated[list[Identifier], Field(max_length=5000)]
    types: Annotated[list[ActorType], Field(max_length=5000)] | None = None
    shapes: Annotated[list[Shape | None], Field(max_length=5000)] | None = None
    extent: NDArray
    scale_frame: NDArray | None = None
    prob: NDArray
    mean: NDArray | None = None
    log_scale: NDArray | None = None
    times: NDArray | None = None
    poses: NDArray | None = None
    scales: NDArray | None = None

    @model_validator(mode="after")
    def _one_kind(self) -> ArrayActors:
        if (self.mean is None) == (self.poses is None):
            raise ValueError("give either mean (polynomial modes) or times and poses (waypoint modes)")
        if self.poses is not None and self.times is None:
            raise ValueError("poses: waypoint modes need times")
        if self.mean is not None and (self.times is not None or self.scales is not None):
            raise ValueError("times / scales belong to waypoint modes, not with mean")
        if self.poses is not None and self.log_scale is not None:
            raise ValueError("log_scale belongs to polynomial modes; waypoint modes take scales")
        return self


class ArrayPlans(Strict):
    """P plans as arrays: waypoints (``times`` + ``poses``) or polynomials (``mean`` + ``horizon``).

    - Waypoints: ``times`` ``(K,)`` or ``(P, K)`` s after ``plan_start_time``; ``poses`` ``(P, K, 3)``;
      a plan shorter than K ends with all-NaN waypoints (or at ``end_time`` ``(P,)``, optional).
    - Polynomial: ``mean`` ``(P, 4, D)``; ``horizon`` ``(P,)`` or ``()`` s.
    - ``ids`` (P), default "0", "1", ...
    """

    ids: Annotated[list[Identifier], Field(max_length=100_000)] | None = None
    times: NDArray | None = None
    poses: NDArray | None = None
    end_time: NDArray | None = None
    mean: NDArray | None = None
    horizon: NDArray | None = None

    @model_validator(mode="after")
    def _one_kind(self) -> ArrayPlans:
        if (self.mean is None) == (self.poses is None):
            raise ValueError("give either poses and times (waypoint plans) or mean and horizon (polynomial)")
        if self.poses is not None and self.times is None:
            raise ValueError("poses: waypoint plans need times")
        if self.mean is not None and self.horizon is None:
            raise ValueError("mean: polynomial plans need horizon")
        if self.mean is not None and (self.times is not None or self.end_time is not None):
            raise ValueError("times / end_time belong to waypoint plans, not with mean")
        return self


class ArraysCheckRequest(Strict):
    """``POST /v1/check`` with Content-Type ``application/vnd.polycheck.arrays+msgpack``: the same request
    as :class:`CheckRequest`, every numeric block an :class:`NDArray` (see :mod:`polycheck_server.arrays`).
    ``options.fit_degree`` is not taken here (fit with ``/v1/fit`` first)."""

    prediction_time: Timestamp
    plan_start_time: Timestamp | None = Field(None, description="defaults to prediction_time")
    horizon: Horizon
    actors: ArrayActors | None = None
    ego: Ego
    plans: ArrayPlans
    static_obstacles: Annotated[list[StaticObstacle], Field(max_length=10_000)] = []
    options: CheckOptions = CheckOptions()

    @property
    def plan_time_offset(self) -> float:
        """Seconds: plan clock minus prediction clock (``plan_start_time - prediction_time``)."""
        start = self.prediction_time if self.plan_start_time is None else self.plan_start_time
        return start - self.prediction_time


class AutowareCheckRequest(Strict):
    """``POST /v1/check/autoware``: Autoware's own messages, as ``ros2 topic echo`` or a rosbridge gives
    them (``polycheck.io.autoware``): ``predicted_objects`` an ``autoware_perception_msgs/PredictedObjects``
    (its ``header.stamp`` is t = 0), ``trajectories`` one ``autoware_planning_msgs/Trajectory`` per
    candidate plan (each at its own ``header.stamp``; without stamps, at the prediction's), ``ego`` the
    box of the trajectories' pose (Autoware: the rear axle; ``ref_offset`` forward to the box centre),
    ``options`` the JSON body's (``fit_degree`` excepted). ``initial_scales``: every object's Laplace scales
    from its ``initial_pose_with_covariance`` (needed by ``confidence`` / ``probability``).

    Plan ids in the answer are the trajectories' indices ("0", "1", ...); actor ids the uuids in hex.
    """

    predicted_objects: dict[str, Any]
    trajectories: Annotated[list[dict[str, Any]], Field(min_length=1, max_length=10_000)]
    ego: Ego
    options: CheckOptions = CheckOptions()
    initial_scales: StrictBool = False


class ApolloCheckRequest(Strict):
    """``POST /v1/check/apollo``: Apollo's own messages in protobuf's JSON mapping (``polycheck.io.apollo``):
    ``prediction_obstacles`` an ``apollo.prediction.PredictionObstacles`` (``header.timestamp_sec`` is
    t = 0; each point's ``gaussian_info`` becomes Laplace scales), ``trajectories`` one
    ``apollo.planning.ADCTrajectory`` per candidate plan, ``ego`` the box of their pose (the rear axle;
    ``ref_offset`` forward to the box centre), ``options`` the JSON body's (``fit_degree`` excepted).

    Plan ids in the answer are the trajectories' indices; actor ids the obstacle ids. Obstacles without a
    trajectory are not checked (named in ``warnings``).
    """

    prediction_obstacles: dict[str, Any]
    trajectories: Annotated[list[dict[str, Any]], Field(min_length=1, max_length=10_000)]
    ego: Ego
    options: CheckOptions = CheckOptions()


class NuplanCheckRequest(Strict):
    """``POST /v1/check/nuplan``: nuPlan agents with their predictions as JSON (``polycheck.io.nuplan``:
    the fields of nuplan-devkit's ``Agent``, ``OrientedBox``, ``StateSE2``, ``SceneObjectMetadata``,
    ``PredictedTrajectory`` and ``Waypoint``; a waypoint may be null), the ego's ``plans`` as in
    ``/v1/check`` on the prediction's clock (seconds after ``reference_time_us``, by default the first
    agent's ``metadata.timestamp_us``), ``options`` the JSON body's (``fit_degree`` excepted)."""

    agents: Annotated[list[dict[str, Any]], Field(max_length=5000)]
    reference_time_us: Annotated[StrictInt, Field(ge=0)] | None = None
    ego: Ego
    plans: Annotated[list[Plan], Field(min_length=1, max_length=100_000)]
    options: CheckOptions = CheckOptions()


class CommonRoadCheckRequest(Strict):
    """``POST /v1/check/commonroad``: a CommonRoad scenario's XML text (``polycheck.io
    .commonroad_predictions``: its TrajectoryPredictions and SetBasedPredictions from time step
    ``t0_step`` on, t = 0 there), the ego's ``plans`` as in ``/v1/check`` (seconds after that step),
    ``options`` the JSON body's (``fit_degree`` excepted)."""

    scenario_xml: Annotated[str, Field(min_length=1, max_length=8_000_000)]
    t0_step: Annotated[StrictInt, Field(ge=0, le=1_000_000)] = 0
    ego: Ego
    plans: Annotated[list[Plan], Field(min_length=1, max_length=100_000)]
    options: CheckOptions = CheckOptions()


class FitActor(Strict):
    """An actor whose waypoint modes are to be fitted; the shape sizes the corner error."""

    id: Identifier
    type: ActorType = "other"
    scale_frame: Angle = 0.0
    shape: Shape
    modes: Annotated[list[WaypointMode], Field(min_length=1, max_length=64)]

    @field_validator("modes")
    @classmethod
    def _probabilities_sum(cls, modes: list[Any]) -> list[Any]:
        return _probability_sum(modes)


class FitRequest(Strict):
    """``POST /v1/fit``: waypoint predictions in, polynomial predictions out.

    ``degree``: the mean degree (0..8), or null to let the service pick the lowest degree whose max corner
    error is at most ``max_error`` m (else the degree with the least error). ``horizon``: T (s) of the
    fitted polynomials (default: the latest waypoint); every waypoint time must lie in [0, T].
    """

    horizon: Horizon | None = None
    degree: Annotated[StrictInt, Field(ge=0, le=MAX_DEGREE)] | None = None
    max_error: Annotated[float, _number(gt=0.0, le=100.0)] = 0.1
    actors: Annotated[list[FitActor], Field(min_length=1, max_length=5000)]


# -- responses ---------------------------------------------------------------------------------------------
class Hit(BaseModel):
    """A contact of one plan with one actor mode or one static obstacle.

    ``actor_id`` and ``mode``, or ``static_id``; the earliest contact time (s after
    ``prediction_time``) and, when computed, the mode's collision probability lower bound.
    """

    actor_id: str | None = None
    mode: int | None = None
    static_id: str | None = None
    first_time: float
    probability: float | None = None


class PlanResult(BaseModel):
    """The verdict on one plan.

    ``first_time``: s after ``prediction_time`` (null: no contact); the earliest
    contact is with actor ``actor_id`` mode ``mode`` (index into that actor's ``modes``) or static
    obstacle ``static_id``. ``probability``: lower bound on the horizon collision probability (null unless
    requested). ``clearance``: metres (0 on contact; null when not requested or above ``clearance_cap``).
    ``hits``: every actor mode and static obstacle it touches, with ``options.detail``.
    """

    plan_id: str
    collides: bool
    first_time: float | None
    actor_id: str | None
    mode: int | None
    static_id: str | None
    probability: float | None
    clearance: float | None
    hits: list[Hit] | None = None


class CheckResponse(BaseModel):
    """Per-plan verdicts in request order; ``timing_ms`` the server's phases (ms); ``warnings`` text."""

    results: list[PlanResult]
    timing_ms: dict[str, float]
    warnings: list[str]


class FitInfo(BaseModel):
    """How one mode was fitted: its degree and max corner error (m) against the waypoints."""

    actor_id: str
    mode: int
    degree: int
    max_corner_error: float


class FitResponse(BaseModel):
    """Fitted polynomial predictions.

    ``actors`` (with ``horizon``) can be posted to ``/v1/check`` as they are; ``fits`` says per mode
    which degree was used and its max corner error.
    """

    horizon: float
    actors: list[ActorIn]
    fits: list[FitInfo]
    timing_ms: dict[str, float]
    warnings: list[str]


class ErrorItem(BaseModel):
    """One problem of a request.

    ``loc`` the path in the request (``["body", "plans", 0, "poses", 3, 1]``), ``msg`` what is wrong,
    ``type`` a machine-readable kind.
    """

    loc: list[str | int]
    msg: str
    type: str


class ErrorResponse(BaseModel):
    """Every error response.

    A code (``error``), a sentence (``message``), the problems (``detail``) and the
    request id (also in the ``X-Request-ID`` header).
    """

    error: str
    message: str
    detail: list[ErrorItem]
    request_id: str


class Status(BaseModel):
    """A probe's answer."""

    status: str
    failing: list[str] = []


#: Tags of the discriminated unions above; pydantic puts them into error locations, the API drops them from
#: the ``loc`` it reports (the client never writes a tag as a key).
UNION_TAGS: Final = frozenset({"polynomial", "waypoints", "box", "circle", "polygon", "compound"})
#: Fields that hold a tagged union (the tag follows the field name in ``loc``).
UNION_FIELDS: Final = frozenset({"shape"})
#: Fields whose items are tagged unions (the tag follows the item index in ``loc``).
UNION_LISTS: Final = frozenset({"modes", "parts"})
