"""The ASGI application: ``app.main:app``."""

from __future__ import annotations

import threading
from contextlib import asynccontextmanager

from fastapi import Depends, FastAPI
from fastapi.middleware.cors import CORSMiddleware
from fastapi.responses import FileResponse
from fastapi.staticfiles import StaticFiles

from . import api_docs
from .assets import PLOTLY_JS, STATIC_DIR
from .auth import authenticate
from .errors import COMMON_RESPONSES, ErrorResponse, install_error_handlers
from .guards import SECURITY_HEADER_PAIRS, SECURITY_HEADERS, RequestGuard
from .jobs import JobRunner
from .limits import BodyLimit, stop_all
from .routers import data, designs, detailed, forces, identified, jobs, loops, presets, rapid, studies, supply, users
from .settings import Settings, get_settings
from .store import Store
from .version import package_version

AUTH_RESPONSES = {**COMMON_RESPONSES, 401: {"model": ErrorResponse, "description": "BIFAC3_AUTH needs a user: no, "
                                            "an unknown or a revoked token (or not through the proxy)"}}
def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or get_settings()

    store = Store(settings.database)
    runner = JobRunner(store, settings.max_jobs, settings.max_queued_jobs)

    @asynccontextmanager
    async def lifespan(_application: FastAPI):
        yield
        stop_all()  # SIGTERM: the running fits and simulations stop at their next check
        runner.shutdown()
        store.close()

    application = FastAPI(
        docs_url=None,  # replaced by api_docs' pages, which need no CDN and no inline script
        redoc_url=None,
        title="BiFAC3 design explorer",
        version=package_version(),
        description="Design procedure of the BiFAC3 bi-directional deformable fluid actuator "
        "(Ferraresi, Franco, Quaglia 2014): rapid design (simplified model), detailed design (ideal model), "
        "identified evaluation (identified model, supply dynamics). SI units throughout: m, Pa gauge, N, s, rad.",
        lifespan=lifespan,
        telemetry=None if settings.telemetry else {"tracing": False, "metrics": False, "logs": False,
                                                   "operation_spans": False},
    )
    application.state.settings = settings  # what auth, quotas, limits and budgets read (settings.app_settings)
    application.state.store = store
    application.state.jobs = runner
    application.state.heavy_slots = threading.BoundedSemaphore(settings.max_heavy_requests)
    application.state.quick_slots = threading.BoundedSemaphore(settings.max_quick_requests)
    install_error_handlers(application, SECURITY_HEADERS)
    application.add_middleware(BodyLimit, max_bytes=settings.max_body_bytes)
    if settings.cors_origins:
        application.add_middleware(CORSMiddleware, allow_origins=settings.cors_origins, allow_methods=["*"],
                                   allow_headers=["*"])

    @application.get("/api/v1/health", tags=["service"])
    async def health() -> dict[str, str]:
        return {"status": "ok"}

    for module in (forces, rapid, detailed, identified, presets, designs, data, loops, studies, supply, jobs, users):
        application.include_router(module.router, responses=AUTH_RESPONSES, dependencies=[Depends(authenticate)])

    application.include_router(api_docs.router)

    @application.get("/vendor/plotly.min.js", include_in_schema=False)
    async def plotly_js() -> FileResponse:
        # served from the installed plotly package: no request leaves the machine
        return FileResponse(PLOTLY_JS, media_type="text/javascript",
                            headers={"Cache-Control": "public, max-age=604800"})


    application.mount("/", StaticFiles(directory=STATIC_DIR, html=True), name="static")
    application.add_middleware(RequestGuard, allowed_hosts=settings.allowed_hosts,  # refuses before any route
                               application=application, cors=bool(settings.cors_origins))
    application.add_middleware(SecurityHeaders)  # around everything, the guard's refusals included
    if settings.root_path:
        application.add_middleware(RootPath, root_path=settings.root_path)
    return application


class SecurityHeaders:
    """ASGI middleware: SECURITY_HEADERS on every answer that does not set its own. Plain ASGI, not
    Starlette's BaseHTTPMiddleware: that one hides a client's disconnect from the application
    (``request.is_disconnected()`` stays false), so a loop whose client has gone would run on."""

    def __init__(self, app):
        self.app = app

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)

        async def with_headers(message):
            if message["type"] == "http.response.start":
                have = {k.lower() for k, _ in message.get("headers", [])}
                extra = [(k, v) for k, v in SECURITY_HEADER_PAIRS if k not in have]
                message = {**message, "headers": [*message.get("headers", []), *extra]}
            await send(message)

        return await self.app(scope, receive, with_headers)


class RootPath:
    """Serve under a path prefix set by a reverse proxy (BIFAC3_ROOT_PATH): the ASGI root_path of
    every request, as FastAPI's own ``root_path`` argument (deprecated) does; the OpenAPI
    document's server URL and the docs pages' asset URLs carry it."""

    def __init__(self, app, root_path: str):
        self.app = app
        self.root_path = root_path

    async def __call__(self, scope, receive, send):
        if scope["type"] in ("http", "websocket"):
            scope = dict(scope, root_path=self.root_path)
        return await self.app(scope, receive, send)


app = create_app()
