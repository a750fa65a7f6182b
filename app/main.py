"""The ASGI application: ``app.main:app``."""

from __future__ import annotations

import importlib.util
from contextlib import asynccontextmanager
from pathlib import Path

from fastapi import FastAPI
from fastapi.staticfiles import StaticFiles

from .errors import COMMON_RESPONSES, install_error_handlers
from .routers import data, designs, detailed, forces, identified, presets, rapid
from .settings import Settings, get_settings
from .store import Store


def _static_dir() -> Path:
    """The top-level static/ folder: beside the package in a checkout, app/static when installed."""
    checkout = Path(__file__).resolve().parent.parent / "static"
    if checkout.is_dir():
        return checkout
    spec = importlib.util.find_spec("app.static")
    return Path(next(iter(spec.submodule_search_locations)))


STATIC_DIR = _static_dir()


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or get_settings()

    store = Store(settings.database)

    @asynccontextmanager
    async def lifespan(_application: FastAPI):
        yield
        store.close()

    application = FastAPI(
        title="BiFAC3 design explorer",
        version="0.1.0",
        description="Design procedure of the BiFAC3 bi-directional deformable fluid actuator "
        "(Ferraresi, Franco, Quaglia 2014): rapid design (simplified model), detailed design (ideal model), "
        "identified evaluation (identified model, supply dynamics). SI units throughout: m, Pa gauge, N, s, rad.",
        root_path=settings.root_path,
        lifespan=lifespan,
    )
    application.state.store = store
    install_error_handlers(application)

    @application.get("/api/v1/health", tags=["service"])
    async def health() -> dict[str, str]:
        return {"status": "ok"}

    for module in (forces, rapid, detailed, identified, presets, designs, data):
        application.include_router(module.router, responses=COMMON_RESPONSES)
    application.mount("/", StaticFiles(directory=STATIC_DIR, html=True), name="static")
    return application


app = create_app()
