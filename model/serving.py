"""``POST /v1/predict``: a ``polycheck.routers`` plug-in of the HTTP service (``polycheck_server``).

Request (JSON or msgpack, validated strictly like every route of the service: finite floats, no unknown
fields; errors are 422 with ``detail[].loc`` the JSON path)::

    {"prediction_time": 1700000000.0,
     "actors": [{"id": "car-1", "type": "vehicle", "shape": {"type": "box", "length": 4.5, "width": 1.9},
                 "times": [-1.0, -0.9, ..., 0.0], "poses": [[x, y, yaw], ...]}, ...],
     "lanes": [[[x, y], ...], ...]}

``times`` are seconds relative to ``prediction_time``, strictly increasing and at least
``MIN_TIME_STEP_S`` = 1 ms apart (less 1 us for clock rounding); closer samples are a 422 at
``actors[i].times`` naming the index (the last step sets the extrapolation below, and a step of 1.4e-17 s
made coefficients of 2e24 m). Each history is resampled to 10 Hz over the last second before the *latest*
history instant of the request, which becomes the response's ``prediction_time`` (every output time is
relative to it); only those samples (and the one before) are read, so older ones cost their decoding
only. A history that does not reach back ``history_s`` (1 s for the shipped model) before that instant, or
ends more than 0.15 s before it, is a 422 at ``actors[i].times``; one that ends earlier is extrapolated
along its last step (the yaw step the short way round). ``lanes``: lane centre lines (polylines, m, map
frame, each in its direction of travel); a model with a lane encoder (the shipped vehicle model) reads
the lines near each actor (:mod:`polycheck_model.lanes`), and ``warnings`` says when such a model got no
lanes (it then predicts without lane context) or when lanes were sent but no model used them. Lane points
summed over the polylines are budgeted by ``POLYCHECK_MODEL_MAX_LANE_POINTS`` (default 50,000) and actors
x lane points by ``POLYCHECK_MODEL_MAX_LANE_WORK`` (default 2e7); over either: 413 at ``body.lanes``.

Response: ``{"prediction_time", "horizon", "actors", "models", "timing_ms", "warnings"}`` where
``actors`` is exactly the ``actors`` list of ``POST /v1/check`` (polynomial modes over ``tau = t /
horizon`` with 4 mean rows and 2 or 4 log-scale rows, ``scale_frame`` = the actor's heading at t0, in
[-pi, pi]), so ``{"prediction_time", "horizon", "actors"}`` can be posted to ``/v1/check`` as they are;
``models`` names the model that predicted each actor (vehicles: the shipped checkpoint; pedestrians: the
pedestrian checkpoint when present; other types: a constant-velocity polynomial). Before answering, every
mode sent is checked against what ``/v1/check`` accepts: finite, |mean| <= 1e7 m, |log_scale| <= 50, the
Laplace scale within [1e-30, 1e6] m over the horizon (``polycheck.predictions.SCALE_MIN/SCALE_MAX``). An
actor that fails (a history far outside the training data, e.g. a jump of 1e6 m between two samples, or a
neighbour's) is a 422 at ``actors[i]`` with type ``prediction_out_of_range``, never a 200 that ``/v1/check``
refuses.

Budget: ``POLYCHECK_MODEL_MAX_ACTORS`` (default 2000, at most the schema's 5000) and
``POLYCHECK_MODEL_MAX_HISTORY_SAMPLES`` (history samples summed over the actors, default 100,000; one
actor takes at most 10,000). A request over either is a 413 ``predict_budget_exceeded`` with ``detail``
``[{"loc": ["body", "actors"], "type": "predict_budget", "msg": <the term and its limit>}]``, refused right
after decoding (the counts are list lengths), before any other work. The defaults are sized so that a
request at the limit answers in about a second on one core. Measured on a shared 2-core VM (other jobs
kept its load average at 3-5; torch 1 thread; the shipped checkpoint; 3 repeats each): 2000 actors of 11
samples took 0.6-1.3 s in process (0.6-0.9 s of CPU) and 0.45-0.98 s over HTTP (uvicorn); the worst case at
both limits (2000 actors inside one 40 m disc, 50 off-grid samples each, 7.8 MB of JSON) 0.9-1.4 s in
process and 0.8-2.1 s over HTTP. 5000 actors (limit raised) took 1.2-2.1 s: decoding and validating the
4.2 MB body 70-350 ms, the model phase 0.3-0.65 s, building the response 0.5-1.1 s; about half of the
whole is Python's garbage collector walking the ~300,000 objects of torch and the service (with
``gc.freeze()`` after start-up the same request took 0.8-1.1 s). Those figures are the v1 checkpoint's;
the v2 checkpoint (lane encoder) predicts 2000 actors of 11 samples in 0.15-0.29 s in process, with or
without 20 lane lines of 900 points each (3 repeats, torch 1 thread, the machine otherwise idle). Before
the grid neighbour search (``polycheck_model.inference.nearest_neighbours``), 5000 actors took 5.8 s in
process and 0.6 GB. Decoding itself is bounded by ``POLYCHECK_MAX_BODY_BYTES``: 8 MiB of samples (about
450,000) take 0.25-0.45 s to decode and validate, whatever the budget.

Settings (environment): ``POLYCHECK_MODEL_CHECKPOINT`` (vehicle model; default the shipped
``model/checkpoints/default.pt``), ``POLYCHECK_MODEL_PEDESTRIAN_CHECKPOINT`` (default
``model/checkpoints/pedestrian.pt`` if it exists; empty disables), ``POLYCHECK_MODEL_THREADS`` (torch
threads per forward pass, default 1), ``POLYCHECK_MODEL_MAX_ACTORS`` and
``POLYCHECK_MODEL_MAX_HISTORY_SAMPLES``, ``POLYCHECK_MODEL_MAX_LANE_POINTS``,
``POLYCHECK_MODEL_MAX_LANE_WORK`` (the budget above). Weights
load on a background thread at start-up; ``/readyz`` names ``model_loaded`` until they are in, and
``/v1/predict`` answers 503 meanwhile. Inference runs on the service's bounded worker threads (admission
control), never on the event loop.
"""

from __future__ import annotations

import bisect
import logging
import math
import operator
import threading
import time
from pathlib import Path
from typing import Annotated, Any, Final

import numpy as np
from fastapi import APIRouter, FastAPI, Request
from fastapi.exceptions import RequestValidationError
from polycheck_server import codec, schema
from polycheck_server.api_error import ApiError
from polycheck_server.service import stopped_error
from polycheck_server.settings import Settings
from pydantic import BaseModel, Field, ValidationInfo, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict
from starlette.responses import Response

from polycheck.deadline import Deadline
from polycheck.errors import Stopped

log = logging.getLogger("polycheck_model.serving")

CHECKPOINT_DIR: Final = Path(__file__).resolve().parent / "checkpoints"
#: An actor whose history ends more than this before the request's latest instant is rejected (s).
MAX_STALENESS_S: Final = 0.15
#: Horizon (s) of the constant-velocity fallback when no model is loaded for any actor.
FALLBACK_HORIZON_S: Final = 4.0
#: History (s) the constant-velocity fallback reads (``constant_velocity_predictions``' default).
FALLBACK_HISTORY_S: Final = 0.2
#: Consecutive history times closer than this (s) are a 422: the last step sets the extrapolation's rate,
#: and a step of 1e-17 s turned centimetres into coefficients of 1e24 m (the same bound as ``time_step``
#: of ``/v1/check``).
MIN_TIME_STEP_S: Final = 1e-3
#: ... less this much (s), so that a 1 kHz clock's rounded times (steps of 0.000999999...) pass.
TIME_STEP_ROUNDING_S: Final = 1e-6
#: Default of ``POLYCHECK_MODEL_MAX_ACTORS`` (see the module docstring for the measurement).
DEFAULT_MAX_ACTORS: Final = 2000
#: Default of ``POLYCHECK_MODEL_MAX_HISTORY_SAMPLES`` (see the module docstring).
DEFAULT_MAX_HISTORY_SAMPLES: Final = 100_000
#: Default of ``POLYCHECK_MODEL_MAX_LANE_POINTS`` (lane points summed over the polylines): a tangle of
#: 50,000 points costs about 0.5 s to index (simplification keeps what it cannot straighten).
DEFAULT_MAX_LANE_POINTS: Final = 50_000
#: Default of ``POLYCHECK_MODEL_MAX_LANE_WORK`` (actors x lane points): when every lane point is near every
#: actor the lane features cost one (actor, segment) pair each, about 5e7 pairs/s here, so 0.4 s at the limit.
DEFAULT_MAX_LANE_WORK: Final = 20_000_000
#: Bound of a ``log_scale`` coefficient in ``/v1/check`` (``polycheck_server.schema.LogScale``).
MAX_LOG_SCALE: Final = 50.0


class ModelSettings(BaseSettings):
    """The plug-in's settings (``POLYCHECK_MODEL_*`` environment variables, see the module docstring)."""

    model_config = SettingsConfigDict(env_prefix="POLYCHECK_MODEL_", extra="ignore")

    checkpoint: Path = CHECKPOINT_DIR / "default.pt"
    pedestrian_checkpoint: str | None = None
    threads: int = Field(1, ge=1, le=64)
    max_actors: int = Field(DEFAULT_MAX_ACTORS, ge=1, le=5000)
    max_history_samples: int = Field(DEFAULT_MAX_HISTORY_SAMPLES, ge=2)
    max_lane_points: int = Field(DEFAULT_MAX_LANE_POINTS, ge=2)
    max_lane_work: int = Field(DEFAULT_MAX_LANE_WORK, ge=2)

    def pedestrian_path(self) -> Path | None:
        """Return the pedestrian checkpoint, or None (empty variable, or no shipped file)."""
        if self.pedestrian_checkpoint is not None:
            return Path(self.pedestrian_checkpoint) if self.pedestrian_checkpoint.strip() else None
        shipped = CHECKPOINT_DIR / "pedestrian.pt"
        return shipped if shipped.is_file() else None


# -- request / response ------------------------------------------------------------------------------------
Polyline = Annotated[list[schema.Point], Field(min_length=2, max_length=10_000)]


class HistoryActor(schema.Strict):
    """One actor's recent past.

    ``times``: s relative to ``prediction_time``, strictly increasing, at least ``MIN_TIME_STEP_S`` apart;
    ``poses``: [x, y, yaw] (m, rad; yaw is ignored for pedestrians); its ``shape`` and ``type``.
    """

    id: schema.Identifier
    type: schema.ActorType = "vehicle"
    shape: schema.Shape
    times: Annotated[list[schema.RelativeTime], Field(min_length=2, max_length=schema.MAX_POINTS)]
    poses: Annotated[list[schema.Pose], Field(min_length=2, max_length=schema.MAX_POINTS)]

    @field_validator("times")
    @classmethod
    def _increasing(cls, times: list[float]) -> list[float]:
        least = MIN_TIME_STEP_S - TIME_STEP_ROUNDING_S
        # the smallest step first (C speed: 10,000 samples in 0.6 ms), the offending index only on failure
        if min(map(operator.sub, times[1:], times[:-1])) >= least:
            return times
        for k in range(1, len(times)):
            if not times[k] > times[k - 1]:
                raise ValueError(
                    f"times[{k}] = {times[k]!r} s is not after times[{k - 1}] = {times[k - 1]!r} s: "
                    "expected strictly increasing times"
                )
            if not times[k] - times[k - 1] >= least:
                raise ValueError(
                    f"times[{k}] = {times[k]!r} s is only {times[k] - times[k - 1]:.3g} s after "
                    f"times[{k - 1}] = {times[k - 1]!r} s: expected at least {MIN_TIME_STEP_S:g} s between "
                    "samples"
                )
        return times  # pragma: no cover - the minimum above is below `least` at some k

    @field_validator("poses")
    @classmethod
    def _one_pose_per_time(cls, poses: list[Any], info: ValidationInfo) -> list[Any]:
        times = info.data.get("times")
        if times is not None and len(times) != len(poses):
            raise ValueError(f"expected one pose per time ({len(times)}), got {len(poses)}")
        return poses


class PredictRequest(schema.Strict):
    """``POST /v1/predict``: actor histories of one instant (see the module docstring)."""

    prediction_time: schema.Timestamp
    actors: Annotated[list[HistoryActor], Field(min_length=1, max_length=5000)]
    lanes: Annotated[list[Polyline], Field(max_length=10_000)] | None = None

    @field_validator("actors")
    @classmethod
    def _unique_ids(cls, actors: list[HistoryActor]) -> list[HistoryActor]:
        seen: set[str] = set()
        for actor in actors:
            if actor.id in seen:
                raise ValueError(f"actor id {actor.id!r} appears twice: expected unique ids")
            seen.add(actor.id)
        return actors


class PredictResponse(BaseModel):
    """Predictions in the ``/v1/check`` actor format.

    ``actors`` with ``horizon`` (s) and ``prediction_time`` (the latest history instant, on the request's
    clock); ``models`` maps actor id to the model used.
    """

    prediction_time: float
    horizon: float
    actors: list[schema.ActorIn]
    models: dict[str, str]
    timing_ms: dict[str, float]
    warnings: list[str]


class _WireResponse(BaseModel):
    """:class:`PredictResponse` as it is encoded: ``actors`` as plain dicts in the ``schema.ActorIn``
    format (built in one pass from the prediction arrays; checked by :func:`output_problem`)."""

    prediction_time: float
    horizon: float
    actors: list[dict[str, Any]]
    models: dict[str, str]
    timing_ms: dict[str, float]
    warnings: list[str]


# -- the model holder --------------------------------------------------------------------------------------
class ModelHolder:
    """Loads the predictors on a background thread; ``model_loaded`` is the readiness check."""

    def __init__(self, settings: ModelSettings, service_settings: Settings | None = None) -> None:
        self.settings = settings
        self.service_settings = service_settings  # the service's (deadline messages); None in-process
        self.predictors: dict[str, Any] = {}
        self.error: BaseException | None = None
        self.done = threading.Event()

    def start(self) -> None:
        """Begin loading (returns at once)."""
        threading.Thread(target=self._load, name="polycheck-model-load", daemon=True).start()

    def _load(self) -> None:
        try:
            from polycheck_model.inference import Predictor

            threads = self.settings.threads
            predictors = {"vehicle": Predictor.from_checkpoint(self.settings.checkpoint, threads)}
            pedestrian = self.settings.pedestrian_path()
            if pedestrian is not None:
                predictors["pedestrian"] = Predictor.from_checkpoint(pedestrian, threads)
            horizons = {p.horizon_s for p in predictors.values()}
            if len(horizons) != 1:
                raise ValueError(
                    f"the checkpoints have different horizons {sorted(horizons)} s: one response "
                    "carries one horizon"
                )
            self.predictors = predictors
            log.info("model loaded", extra={"models": {k: p.label for k, p in predictors.items()}})
        except BaseException as exc:  # keep /readyz at 503 and say why in the log
            self.error = exc
            log.error("model loading failed", exc_info=exc)
            return
        self.done.set()

    def model_loaded(self) -> bool:
        """Tell whether the weights are in memory."""
        return self.done.is_set()


def _extent(shape: Any, index: int) -> tuple[float, float]:
    """Return [length, width] (m) of a request shape: its body-frame bounding box (``extent_of``)."""
    # boxes and discs directly (what extent_of gives them, bit for bit): 40 us an actor otherwise
    if isinstance(shape, schema.BoxShape):
        return float(shape.length), float(shape.width)
    if isinstance(shape, schema.CircleShape):
        return 2.0 * shape.radius, 2.0 * shape.radius
    from polycheck_server.convert import InputError, to_shape

    from polycheck.shapes import extent_of

    try:
        ext = extent_of(to_shape(shape, ("actors", index, "shape")))
    except InputError as exc:
        raise _validation_error(exc.loc, exc.msg, exc.kind) from exc
    return float(ext[0]), float(ext[1])


def _validation_error(loc: tuple[str | int, ...], msg: str, kind: str) -> RequestValidationError:
    return RequestValidationError([{"loc": ("body", *loc), "msg": msg, "type": kind}])


def _budget_error(message: str, field: str = "actors") -> ApiError:
    return ApiError(
        413,
        "predict_budget_exceeded",
        message,
        [{"loc": ["body", field], "msg": message, "type": "predict_budget"}],
    )


def check_budget(request: PredictRequest, settings: ModelSettings) -> None:
    """Refuse (413) a request over the predict budget, before any of its work is done.

    Counts only what decoding already built (lengths of lists), so it costs microseconds.
    """
    n_actors = len(request.actors)
    if n_actors > settings.max_actors:
        raise _budget_error(
            f"{n_actors} actors exceed the predict budget POLYCHECK_MODEL_MAX_ACTORS = {settings.max_actors}"
        )
    samples = sum(len(actor.times) for actor in request.actors)
    if samples > settings.max_history_samples:
        raise _budget_error(
            f"{samples} history samples exceed the predict budget POLYCHECK_MODEL_MAX_HISTORY_SAMPLES = "
            f"{settings.max_history_samples}"
        )
    lane_points = sum(len(line) for line in request.lanes or ())
    if lane_points > settings.max_lane_points:
        raise _budget_error(
            f"{lane_points} lane points exceed the predict budget POLYCHECK_MODEL_MAX_LANE_POINTS = "
            f"{settings.max_lane_points}",
            "lanes",
        )
    if lane_points * n_actors > settings.max_lane_work:
        raise _budget_error(
            f"{n_actors} actors x {lane_points} lane points exceed the predict budget "
            f"POLYCHECK_MODEL_MAX_LANE_WORK = {settings.max_lane_work}",
            "lanes",
        )


def _history(index: int, actor: HistoryActor, last: float, window_s: float) -> Any:
    """The actor's history relative to the request's latest instant ``last``, as an ``ActorHistory``.

    Only the samples the resampling reads are converted: those of the last ``window_s`` seconds and the one
    before (the grid is interpolated between them), so a long history costs its list slicing only. A history
    that ends before ``last`` is extrapolated along its last step.
    """
    from polycheck_model.inference import ActorHistory

    # bisect on the validated (increasing) list; one sample more than needed, against rounding of last - t
    start = max(0, bisect.bisect_right(actor.times, last - window_s) - 2)
    times = np.asarray(actor.times[start:], dtype=np.float64) - last
    poses = np.asarray(actor.poses[start:], dtype=np.float64)
    gap = -times[-1]
    if gap > MAX_STALENESS_S:
        raise _validation_error(
            ("actors", index, "times"),
            f"history ends {gap:.3f} s before the latest history "
            f"instant of the request: expected at most {MAX_STALENESS_S} s",
            "history_stale",
        )
    if gap > 0:  # extrapolate the last step to the common instant
        # the step is >= MIN_TIME_STEP_S (validated), so the rate is bounded by the coordinates; the yaw
        # step is taken the short way round (a heading crossing +-pi is not a fast turn)
        step = poses[-1] - poses[-2]
        step[2] = math.remainder(step[2], 2 * math.pi)
        rate = step / (times[-1] - times[-2])
        times = np.append(times, 0.0)
        poses = np.vstack([poses, poses[-1] + rate * gap])
    if actor.type == "pedestrian":
        poses[:, 2] = np.nan
    return ActorHistory(actor.id, times, poses, np.array(_extent(actor.shape, index)), actor.type)


def _wrap_angle(angle: np.ndarray) -> np.ndarray:
    """Angles in [-pi, pi] (unchanged there): ``scale_frame`` is the unwrapped heading at t0, which a
    long or spinning history can push past the +-1e4 rad that ``/v1/check`` accepts."""
    a = np.asarray(angle, dtype=np.float64)
    return np.where(np.abs(a) <= math.pi, a, np.remainder(a + math.pi, 2 * math.pi) - math.pi)


def output_problem(pred: Any) -> tuple[int, str] | None:
    """The first actor (row of ``pred``, and why) whose modes ``/v1/check`` would refuse, or None.

    The last guard before answering (the model's own output is checked in ``Predictor.predict_batch``):
    every coefficient of a mode that is sent (probability > 0) finite and within the schema's bounds
    (|mean| <= ``schema.MAX_COORDINATE_M``, |log_scale| <= :data:`MAX_LOG_SCALE`), and at least one mode.
    """
    prob = np.asarray(pred.prob)
    sent = prob > 0
    with np.errstate(invalid="ignore"):
        bad_mode = ~(np.abs(np.asarray(pred.mean)) <= schema.MAX_COORDINATE_M).all(axis=(2, 3))
        if pred.log_scale is not None:
            bad_mode |= ~(np.abs(np.asarray(pred.log_scale)) <= MAX_LOG_SCALE).all(axis=(2, 3))
    bad = (bad_mode & sent).any(axis=1) | ~sent.any(axis=1) | ~np.isfinite(prob).all(axis=1)
    rows = np.flatnonzero(bad)
    if rows.size == 0:
        return None
    row = int(rows[0])
    if not sent[row].any() or not np.isfinite(prob[row]).all():
        return row, "the model gives this actor no mode of positive probability"
    return row, (
        f"a predicted coefficient leaves what /v1/check accepts (|mean| <= {schema.MAX_COORDINATE_M:g} m, "
        f"|log_scale| <= {MAX_LOG_SCALE:g})"
    )


def _out_of_range(index: int, reason: str) -> RequestValidationError:
    return _validation_error(
        ("actors", index),
        f"{reason}: its history (or a neighbour's) is outside what the model can predict from",
        "prediction_out_of_range",
    )


def predict_job(
    body: bytes,
    media_in: str,
    media_out: str,
    holder: ModelHolder,
    enqueued: float,
    deadline: Deadline | None = None,
) -> bytes:
    """Decode, predict, encode (runs on a worker thread); raises RequestValidationError / ApiError.

    ``deadline`` (the request's, from :func:`polycheck_server.routes.run_job`) is checked between the
    stages and the type groups: a 503 ``deadline_exceeded`` once it passes, 499 when the client went.
    """
    try:
        return _predict(body, media_in, media_out, holder, enqueued, deadline or Deadline())
    except Stopped as exc:
        raise stopped_error(exc, holder.service_settings or Settings()) from exc


def _predict(
    body: bytes, media_in: str, media_out: str, holder: ModelHolder, enqueued: float, deadline: Deadline
) -> bytes:
    from polycheck_model.inference import HistoryError, PredictionError, constant_velocity_predictions

    deadline.check("waiting for a slot")
    t0 = time.perf_counter()
    request = codec.decode(PredictRequest, body, media_in)
    check_budget(request, holder.settings)
    deadline.check("validating the request")
    t1 = time.perf_counter()
    predictors = holder.predictors
    window_s = max([FALLBACK_HISTORY_S, *(p.history_s for p in predictors.values())])
    last = max(actor.times[-1] for actor in request.actors)
    histories = [_history(i, actor, last, window_s) for i, actor in enumerate(request.actors)]
    horizon = next(iter(predictors.values())).horizon_s if predictors else FALLBACK_HORIZON_S
    lanes = [np.asarray(line, dtype=np.float64) for line in request.lanes] if request.lanes else None
    groups: dict[str, list[int]] = {}
    for i, h in enumerate(histories):
        groups.setdefault(h.agent_type if h.agent_type in predictors else "fallback", []).append(i)
    predictions: dict[str, tuple[Any, list[int], str]] = {}
    for kind, members in groups.items():
        deadline.check("predicting")
        try:
            if kind == "fallback":
                pred = constant_velocity_predictions(
                    [histories[i] for i in members], horizon, min_history_s=FALLBACK_HISTORY_S
                )
                label = "CV (no model for this type)"
            else:
                # every actor of the request is a neighbour candidate (as in training); targets: this group
                pred = predictors[kind].predict(histories, targets=members, lanes=lanes)
                label = f"{predictors[kind].label} ({kind})"
        except HistoryError as exc:
            index = exc.index if kind != "fallback" else members[exc.index]
            raise _validation_error(("actors", index, exc.field), exc.reason, "history_too_short") from exc
        except PredictionError as exc:
            index = exc.index if kind != "fallback" else members[exc.index]
            raise _out_of_range(index, exc.reason) from exc
        problem = output_problem(pred)
        if problem is not None:
            raise _out_of_range(members[problem[0]], problem[1])
        predictions[kind] = (pred, members, label)
    t2 = time.perf_counter()
    # Plain lists from whole arrays at once, and dicts rather than models: a tolist and a model_construct
    # per mode made this phase 1.0-1.5 s of a 5,000-actor request; now 0.5-1.1 s, most of it Python's
    # garbage collector walking the heap while the ~70 lists per actor are made (pydantic still writes
    # the JSON, in ~60 ms: formatting the floats in Python instead was slower).
    actors: list[dict[str, Any]] = [{} for _ in histories]
    labels = [""] * len(histories)
    for pred, members, label in predictions.values():
        prob = pred.prob.tolist()
        mean = pred.mean.tolist()
        log_scale = None if pred.log_scale is None else pred.log_scale.tolist()
        frame = _wrap_angle(pred.scale_frame).tolist()
        for j, i in enumerate(members):
            actor = request.actors[i]
            actors[i] = {
                "id": actor.id,
                "type": actor.type,
                "scale_frame": frame[j],
                "shape": actor.shape,
                "modes": [
                    {
                        "probability": p,
                        "mean": mean[j][m],
                        "log_scale": None if log_scale is None else log_scale[j][m],
                    }
                    for m, p in enumerate(prob[j])
                    if p > 0
                ],
            }
            labels[i] = label
    models = {actor.id: label for actor, label in zip(request.actors, labels, strict=True)}
    warnings = []
    used = [kind for kind in predictions if kind in predictors and predictors[kind].uses_lanes]
    if request.lanes and not used:
        warnings.append(
            "lanes were given but the models that predicted these actors do not use lane polylines"
        )
    if not request.lanes and used:
        warnings.append(
            f"no lanes were given: the {', '.join(used)} model uses lane centre lines and predicted without "
            "lane context (every lane slot empty), which it was not trained for; send the lanes near the "
            "actors as polylines in their direction of travel"
        )
    t3 = time.perf_counter()
    timing = {
        "queue": 1e3 * (t0 - enqueued),
        "parse": 1e3 * (t1 - t0),
        "predict": 1e3 * (t2 - t1),
        "respond": 1e3 * (t3 - t2),
        "total": 1e3 * (t3 - enqueued),
    }
    response = _WireResponse.model_construct(
        prediction_time=request.prediction_time + last,
        horizon=horizon,
        actors=actors,
        models=models,
        timing_ms=timing,
        warnings=warnings,
    )
    return codec.encode(response, media_out)


def register(app: FastAPI, settings: Settings) -> None:
    """Add ``POST /v1/predict`` and the ``model_loaded`` readiness check to the service's app."""
    from polycheck_server.routes import raw_body_openapi, responses_openapi, run_job

    holder = ModelHolder(ModelSettings(), settings)  # type: ignore[call-arg]  # (pydantic-settings: env)
    app.state.model_holder = holder
    app.state.readiness_checks.append(holder.model_loaded)
    router = APIRouter()

    @router.post(
        "/v1/predict",
        response_model=PredictResponse,
        openapi_extra=raw_body_openapi(PredictRequest),
        responses=responses_openapi(PredictResponse),
        summary="Predict actors from their histories",
        tags=["predict"],
    )
    async def post_predict(request: Request) -> Response:
        """Polynomial predictions (the ``/v1/check`` actor format) from actor histories."""
        if not holder.model_loaded():
            reason = (
                "the model is loading"
                if holder.error is None
                else f"the model failed to load: {holder.error}"
            )
            raise ApiError(
                503,
                "model_not_ready",
                reason,
                [{"loc": ["body"], "msg": reason, "type": "model_not_ready"}],
                headers={"Retry-After": "1"},
            )
        out: bytes = await run_job(request, _job, route="/v1/predict")
        return Response(out, media_type=codec.negotiate(request.headers.get("accept")))

    def _job(body: bytes, media_in: str, media_out: str, enqueued: float, deadline: Deadline) -> bytes:
        return predict_job(body, media_in, media_out, holder, enqueued, deadline)

    app.include_router(router)
    holder.start()
