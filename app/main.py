"""The ASGI application: ``app.main:app``."""

from __future__ import annotations

import importlib.util
from pathlib import Path

from fastapi import FastAPI
from fastapi.staticfiles import StaticFiles

from .settings import get_settings


def _static_dir() -> Path:
    """The top-level static/ folder: beside the package in a checkout, app/static when installed."""
    checkout = Path(__file__).resolve().parent.parent / "static"
    if checkout.is_dir():
        return checkout
    spec = importlib.util.find_spec("app.static")
    return Path(next(iter(spec.submodule_search_locations)))


STATIC_DIR = _static_dir()


def create_app() -> FastAPI:
    settings = get_settings()
    application = FastAPI(
        title="BiFAC3 design explorer",
        version="0.1.0",
        description="Design procedure of the BiFAC3 bi-directional deformable fluid actuator "
        "(Ferraresi, Franco, Quaglia 2014). SI units throughout: m, Pa gauge, N, s, rad.",
        root_path=settings.root_path,
    )

    @application.get("/api/v1/health", tags=["service"])
    async def health() -> dict[str, str]:
        return {"status": "ok"}

    application.mount("/", StaticFiles(directory=STATIC_DIR, html=True), name="static")
    return application


app = create_app()
