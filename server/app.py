"""The app factory: ``create_app(settings)`` builds the FastAPI app of ``polycheck serve``.

Layers, outside in: :mod:`~polycheck_server.middleware` (request id, auth, log line, metrics) → FastAPI
(routes of :mod:`~polycheck_server.routes`, error handlers of :mod:`~polycheck_server.errors`) →
:mod:`~polycheck_server.admission` (bounded worker threads) → :mod:`~polycheck_server.service` (decode,
:mod:`~polycheck_server.convert`, ``polycheck.check``, encode).

Plug-in contract (``/v1/predict`` and any other extra route)
-------------------------------------------------------------
- A distribution declares an entry point in the group ``polycheck.routers`` naming a callable
  ``register(app: fastapi.FastAPI, settings: polycheck_server.settings.Settings) -> None``::

      [project.entry-points."polycheck.routers"]
      predict = "polycheck_model.serve:register"

- ``create_app`` calls every selected ``register`` (``POLYCHECK_PLUGINS``: ``*`` all, empty none, or
  comma-separated entry-point names) after the built-in routes exist and before the app serves. A
  ``register`` typically calls ``app.include_router(router)``; it must stay cheap (load models lazily or
  in a background thread) and must not fork.
- Readiness: ``app.state.readiness_checks`` is a list of zero-argument callables returning True when
  ready; ``/readyz`` answers 503 (naming the ``__name__`` of the failing ones) until all are. A plug-in
  appends its own, e.g. "model weights loaded".
- Shared machinery a plug-in may use: ``app.state.settings``, ``app.state.metrics``
  (:class:`~polycheck_server.metrics.Metrics`), ``app.state.admission``
  (:class:`~polycheck_server.admission.Admission`: run CPU work with ``await admission.run(fn, ...)``, it
  is bounded, counted and refused with 503 when full; or, for a raw-body POST route, with
  :func:`polycheck_server.routes.run_job`, which adds the request deadline and the disconnect handling),
  :mod:`polycheck_server.codec` (raw body, Content-Type, Accept) and
  :class:`~polycheck_server.errors.ApiError` (rendered as an ErrorResponse).
  Auth, request ids, logging and request metrics apply to plug-in routes automatically.
- A plug-in that fails to load stops the start-up with an error naming it (disable it with
  ``POLYCHECK_PLUGINS``); it never half-loads silently.
"""

from __future__ import annotations

import asyncio
import gc
import logging
import threading
from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager
from importlib.metadata import entry_points
from typing import Any

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi
from pydantic import BaseModel

from . import schema
from .admission import Admission
from .errors import install_handlers
from .logs import configure_logging
from .metrics import Metrics
from .middleware import ServiceMiddleware
from .routes import REQUEST_MODELS, router
from .settings import Settings

log = logging.getLogger("polycheck_server")

PLUGIN_GROUP = "polycheck.routers"

#: Request and error models that raw-body routes reference but FastAPI cannot see.
_EXTRA_SCHEMAS = (schema.CheckRequest, schema.FitRequest, schema.ErrorResponse)


class KernelWarmup:
    """Compiles the kernels on a background thread at start-up; ``ready()`` is its readiness check."""

    def __init__(self, threads: int, enabled: bool) -> None:
        self.threads = threads
        self.done = threading.Event()
        self.error: BaseException | None = None
        if not enabled:
            self.done.set()

    def start(self) -> None:
        """Begin (no-op when disabled or done)."""
        if not self.done.is_set():
            threading.Thread(target=self._run, name="polycheck-warmup", daemon=True).start()

    def _run(self) -> None:
        from .service import warm_up

        try:
            warm_up(self.threads)
        except BaseException as exc:  # a broken kernel must show in the log and keep /readyz at 503
            self.error = exc
            log.error("kernel warm-up failed", exc_info=exc)
            return
        # Everything alive now (modules, numba's and FastAPI's object graphs) lives as long as the process:
        # move it out of the collector's generations, so that the collections a large request's lists
        # trigger do not traverse it every time.
        gc.collect()
        gc.freeze()
        self.done.set()

    def kernels_compiled(self) -> bool:
        """Return True once every kernel is compiled (or loaded from numba's cache)."""
        return self.done.is_set()


def load_plugins(app: FastAPI, settings: Settings) -> list[str]:
    """Call ``register(app, settings)`` of every selected ``polycheck.routers`` entry point; their names."""
    loaded = []
    for ep in sorted(entry_points(group=PLUGIN_GROUP), key=lambda e: e.name):
        if not settings.plugin_selected(ep.name):
            continue
        try:
            register = ep.load()
            register(app, settings)
        except Exception as exc:
            raise RuntimeError(
                f"plug-in {ep.name!r} ({ep.value}) of {PLUGIN_GROUP} failed: {exc} "
                "(POLYCHECK_PLUGINS selects the plug-ins)"
            ) from exc
        loaded.append(ep.name)
        log.info("plug-in loaded", extra={"plugin": ep.name, "target": ep.value})
    return loaded


def _openapi(app: FastAPI) -> Callable[[], dict[str, Any]]:
    def build() -> dict[str, Any]:
        if app.openapi_schema is None:
            spec = get_openapi(
                title=app.title, version=app.version, description=app.description, routes=app.routes
            )
            components = spec.setdefault("components", {}).setdefault("schemas", {})
            models: list[type[BaseModel]] = [*_EXTRA_SCHEMAS, *REQUEST_MODELS]
            for model in dict.fromkeys(models):
                model_schema = model.model_json_schema(ref_template="#/components/schemas/{model}")
                for name, definition in model_schema.pop("$defs", {}).items():
                    components[name] = definition  # the request (validation) form wins
                components[model.__name__] = model_schema
            app.openapi_schema = spec
        return app.openapi_schema

    return build


def _local_docs(app: FastAPI) -> None:
    """``/docs`` with Swagger UI's files from the ``swagger-ui-bundle`` package (works offline)."""
    import swagger_ui_bundle
    from fastapi.openapi.docs import get_swagger_ui_html
    from fastapi.staticfiles import StaticFiles
    from starlette.responses import HTMLResponse

    app.mount("/docs-static", StaticFiles(directory=swagger_ui_bundle.swagger_ui_path), name="docs-static")

    @app.get("/docs", include_in_schema=False)
    async def docs() -> HTMLResponse:
        return get_swagger_ui_html(
            openapi_url="/openapi.json",
            title="polycheck API",
            swagger_js_url="/docs-static/swagger-ui-bundle.js",
            swagger_css_url="/docs-static/swagger-ui.css",
            swagger_favicon_url="/docs-static/favicon-32x32.png",
        )


def create_app(settings: Settings | None = None) -> FastAPI:
    """Build the service's ASGI app (``uvicorn --factory polycheck_server.app:create_app``)."""
    from polycheck.runtime import quiet_idle_threads

    quiet_idle_threads()  # before the warm-up's first parallel kernel starts the threading layer
    settings = settings or Settings()
    configure_logging(settings.log_level, settings.log_json)
    metrics = Metrics()
    warmup = KernelWarmup(settings.kernel_threads, settings.warmup)

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        loop = asyncio.get_running_loop()

        def gauges(running: int, waiting: int) -> None:
            metrics.running.set(running)
            metrics.waiting.set(waiting)

        app.state.admission = Admission(settings.inflight, settings.queue, gauges)
        warmup.start()
        log.info(
            "service started",
            extra={
                "max_inflight": settings.inflight,
                "max_queue": settings.queue,
                "kernel_threads": settings.kernel_threads,
                "auth": settings.api_token is not None,
                "plugins": app.state.plugins,
            },
        )
        try:
            yield
        finally:
            app.state.admission.shutdown()
            metrics.process_exit()
            del loop

    from polycheck import __version__

    app = FastAPI(
        title="polycheck",
        version=__version__,
        description="Collision checking of candidate ego plans against polynomial or waypoint predictions. "
        "POST bodies are JSON or msgpack (Content-Type); responses follow Accept.",
        lifespan=lifespan,
        docs_url=None,  # served below from local files: the default page loads its scripts from a CDN
        redoc_url=None,
    )
    _local_docs(app)
    app.state.settings = settings
    app.state.metrics = metrics
    app.state.warmup = warmup

    def slots_not_stuck() -> bool:
        """False while every worker slot has run one job for longer than the request deadline."""
        admission = getattr(app.state, "admission", None)
        return admission is None or not admission.stuck(settings.request_timeout_s)

    app.state.readiness_checks = [warmup.kernels_compiled, slots_not_stuck]
    install_handlers(app)
    app.include_router(router)
    app.state.plugins = load_plugins(app, settings)
    app.openapi = _openapi(app)  # type: ignore[method-assign]
    token = None if settings.api_token is None else settings.api_token.get_secret_value()
    app.add_middleware(ServiceMiddleware, metrics=metrics, token=token)
    return app
