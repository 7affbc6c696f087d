"""``POST /v1/predict``: a ``polycheck.routers`` plug-in of the HTTP service (``polycheck_server``).

Request (JSON or msgpack, validated strictly like every route of the service: finite floats, no unknown
fields; errors are 422 with ``detail[].loc`` the JSON path)::

    {"prediction_time": 1700000000.0,
     "actors": [{"id": "car-1", "type": "vehicle", "shape": {"type": "box", "length": 4.5, "width": 1.9},
                 "times": [-1.0, -0.9, ..., 0.0], "poses": [[x, y, yaw], ...]}, ...],
     "lanes": [[[x, y], ...], ...]}

``times`` are seconds relative to ``prediction_time``. Each history is resampled to 10 Hz over the last
second before the *latest* history instant of the request, which becomes the response's
``prediction_time`` (every output time is relative to it). A history that does not reach back
``history_s`` (1 s for the shipped model) before that instant, or ends more than 0.15 s before it, is a
422 at ``actors[i].times``. ``lanes`` (polylines, m) are accepted and validated but the shipped models do
not use them (the training data carry no maps).

Response: ``{"prediction_time", "horizon", "actors", "models", "timing_ms", "warnings"}`` where
``actors`` is exactly the ``actors`` list of ``POST /v1/check`` (polynomial modes over ``tau = t /
horizon`` with 4 mean rows and 2 or 4 log-scale rows, ``scale_frame`` = the actor's heading at t0), so
``{"prediction_time", "horizon", "actors"}`` can be posted to ``/v1/check`` as they are; ``models`` names
the model that predicted each actor (vehicles: the shipped checkpoint; pedestrians: the pedestrian
checkpoint when present; other types: a constant-velocity polynomial).

Settings (environment): ``POLYCHECK_MODEL_CHECKPOINT`` (vehicle model; default the shipped
``model/checkpoints/default.pt``), ``POLYCHECK_MODEL_PEDESTRIAN_CHECKPOINT`` (default
``model/checkpoints/pedestrian.pt`` if it exists; empty disables), ``POLYCHECK_MODEL_THREADS`` (torch
threads per forward pass, default 1). Weights load on a background thread at start-up; ``/readyz`` names
``model_loaded`` until they are in, and ``/v1/predict`` answers 503 meanwhile. Inference runs on the
service's bounded worker threads (admission control), never on the event loop.
"""

from __future__ import annotations

import logging
import threading
import time
from pathlib import Path
from typing import Annotated, Any, Final

import numpy as np
from fastapi import APIRouter, FastAPI, Request
from fastapi.exceptions import RequestValidationError
from polycheck_server import codec, schema
from polycheck_server.errors import ApiError
from polycheck_server.settings import Settings
from pydantic import BaseModel, Field, ValidationInfo, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict
from starlette.responses import Response

log = logging.getLogger("polycheck_model.serving")

CHECKPOINT_DIR: Final = Path(__file__).resolve().parent / "checkpoints"
#: An actor whose history ends more than this before the request's latest instant is rejected (s).
MAX_STALENESS_S: Final = 0.15
#: Horizon (s) of the constant-velocity fallback when no model is loaded for any actor.
FALLBACK_HORIZON_S: Final = 4.0


class ModelSettings(BaseSettings):
    """The plug-in's settings (``POLYCHECK_MODEL_*`` environment variables, see the module docstring)."""

    model_config = SettingsConfigDict(env_prefix="POLYCHECK_MODEL_", extra="ignore")

    checkpoint: Path = CHECKPOINT_DIR / "default.pt"
    pedestrian_checkpoint: str | None = None
    threads: int = Field(1, ge=1, le=64)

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

    ``times``: s relative to ``prediction_time``, strictly increasing; ``poses``: [x, y, yaw] (m, rad; yaw
    is ignored for pedestrians); its ``shape`` and ``type``.
    """

    id: schema.Identifier
    type: schema.ActorType = "vehicle"
    shape: schema.Shape
    times: Annotated[list[schema.RelativeTime], Field(min_length=2, max_length=schema.MAX_POINTS)]
    poses: Annotated[list[schema.Pose], Field(min_length=2, max_length=schema.MAX_POINTS)]

    @field_validator("times")
    @classmethod
    def _increasing(cls, times: list[float]) -> list[float]:
        for k in range(1, len(times)):
            if not times[k] > times[k - 1]:
                raise ValueError(
                    f"times[{k}] = {times[k]!r} s is not after times[{k - 1}] = {times[k - 1]!r} s: "
                    "expected strictly increasing times"
                )
        return times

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


# -- the model holder --------------------------------------------------------------------------------------
class ModelHolder:
    """Loads the predictors on a background thread; ``model_loaded`` is the readiness check."""

    def __init__(self, settings: ModelSettings) -> None:
        self.settings = settings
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
    from polycheck_server.convert import InputError, to_shape

    from polycheck.shapes import extent_of

    try:
        ext = extent_of(to_shape(shape, ("actors", index, "shape")))
    except InputError as exc:
        raise _validation_error(exc.loc, exc.msg, exc.kind) from exc
    return float(ext[0]), float(ext[1])


def _validation_error(loc: tuple[str | int, ...], msg: str, kind: str) -> RequestValidationError:
    return RequestValidationError([{"loc": ("body", *loc), "msg": msg, "type": kind}])


def predict_job(body: bytes, media_in: str, media_out: str, holder: ModelHolder, enqueued: float) -> bytes:
    """Decode, predict, encode (runs on a worker thread); raises RequestValidationError / ApiError."""
    from polycheck_model.inference import ActorHistory, HistoryError, constant_velocity_predictions

    t0 = time.perf_counter()
    request = codec.decode(PredictRequest, body, media_in)
    t1 = time.perf_counter()
    last = max(actor.times[-1] for actor in request.actors)
    histories = []
    for i, actor in enumerate(request.actors):
        times = np.asarray(actor.times, dtype=np.float64) - last
        poses = np.asarray(actor.poses, dtype=np.float64)
        gap = -times[-1]
        if gap > MAX_STALENESS_S:
            raise _validation_error(
                ("actors", i, "times"),
                f"history ends {gap:.3f} s before the latest history "
                f"instant of the request: expected at most {MAX_STALENESS_S} s",
                "history_stale",
            )
        if gap > 0:  # extrapolate the last segment to the common instant
            rate = (poses[-1] - poses[-2]) / (times[-1] - times[-2])
            times = np.append(times, 0.0)
            poses = np.vstack([poses, poses[-1] + rate * gap])
        if actor.type == "pedestrian":
            poses[:, 2] = np.nan
        histories.append(ActorHistory(actor.id, times, poses, np.array(_extent(actor.shape, i)), actor.type))
    predictors = holder.predictors
    horizon = next(iter(predictors.values())).horizon_s if predictors else FALLBACK_HORIZON_S
    groups: dict[str, list[int]] = {}
    for i, h in enumerate(histories):
        groups.setdefault(h.agent_type if h.agent_type in predictors else "fallback", []).append(i)
    results: dict[int, tuple[Any, int, str]] = {}
    warnings: list[str] = []
    for kind, members in groups.items():
        try:
            if kind == "fallback":
                pred = constant_velocity_predictions([histories[i] for i in members], horizon)
                label = "CV (no model for this type)"
            else:
                # every actor of the request is a neighbour candidate (as in training); targets: this group
                pred = predictors[kind].predict(histories, targets=members)
                label = f"{predictors[kind].label} ({kind})"
        except HistoryError as exc:
            index = exc.index if kind != "fallback" else members[exc.index]
            raise _validation_error(("actors", index, exc.field), exc.reason, "history_too_short") from exc
        for j, i in enumerate(members):
            results[i] = (pred, j, label)
    t2 = time.perf_counter()
    actors = []
    models = {}
    for i, actor in enumerate(request.actors):
        pred, j, label = results[i]
        mean = pred.mean[j]
        log_scale = pred.log_scale[j] if pred.log_scale is not None else None
        modes = [
            schema.PolynomialMode.model_construct(
                probability=float(pred.prob[j, m]),
                mean=mean[m].tolist(),
                log_scale=None if log_scale is None else log_scale[m].tolist(),
            )
            for m in range(pred.n_modes)
            if pred.prob[j, m] > 0
        ]
        actors.append(
            schema.ActorIn.model_construct(
                id=actor.id,
                type=actor.type,
                scale_frame=float(pred.scale_frame[j]),
                shape=actor.shape,
                modes=modes,
            )
        )
        models[actor.id] = label
    if request.lanes:
        warnings.append("lanes were given but the loaded models do not use lane polylines")
    t3 = time.perf_counter()
    timing = {
        "queue": 1e3 * (t0 - enqueued),
        "parse": 1e3 * (t1 - t0),
        "predict": 1e3 * (t2 - t1),
        "respond": 1e3 * (t3 - t2),
        "total": 1e3 * (t3 - enqueued),
    }
    response = PredictResponse.model_construct(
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
    from polycheck_server.routes import raw_body_openapi, responses_openapi

    holder = ModelHolder(ModelSettings())  # type: ignore[call-arg]  # (pydantic-settings reads the env)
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
        state = request.app.state
        media_in = codec.request_media_type(request.headers.get("content-type"))
        media_out = codec.negotiate(request.headers.get("accept"))
        body = await codec.read_body(request, state.settings.max_body_bytes)
        out, _ = await state.admission.run(
            predict_job, body, media_in, media_out, holder, time.perf_counter()
        )
        return Response(out, media_type=media_out)

    app.include_router(router)
    holder.start()
