"""Application settings, read from environment variables prefixed ``BIFAC3_``: the one place the
application (and, through its arguments, the library) reads its configuration."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path
from typing import Literal

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="BIFAC3_", use_attribute_docstrings=True)

    database: str = str(Path.home() / ".bifac3" / "bifac3.sqlite3")
    """SQLite file path, or a database URL (``sqlite:///...``, ``postgresql://...``)."""
    root_path: str = ""
    """Path prefix when served behind a reverse proxy."""
    cors_origins: list[str] = []
    """Origins allowed to call the API from a browser (none by default: same origin only)."""
    max_body_bytes: int = 16_000_000
    """Largest request body [bytes]; larger ones get 413."""
    max_heavy_requests: int = 2
    """Fits, loops and simulations running at once per worker; more get 503 with Retry-After."""
    max_quick_requests: int = 4
    """Step responses, replays, checks and summaries computed at once per worker; more wait up to 10 s, then 503."""
    max_compute_seconds: float = 120.0
    """Computing budget of one expensive request (fit, loop, supply fit, step, simulation, replay,
    check with response time, summary) [s]; past it the answer is 422 saying what to reduce."""
    max_jobs: int = 1
    """Jobs (POST /api/v1/jobs/...) running at once per worker; the others wait in its queue."""
    max_queued_jobs: int = 4
    """Jobs queued or running per worker; more get 503 with Retry-After."""
    auth: Literal["open", "token", "proxy"] = "open"
    """Who may use the API: "open" (anyone who reaches the port; `bifac3 serve` refuses it on a
    non-loopback address unless allow_open), "token" (`Authorization: Bearer` with a token from
    `bifac3 users add`), "proxy" (the user named by proxy_user_header, trusted only from the
    addresses in FORWARDED_ALLOW_IPS)."""
    proxy_user_header: str = "X-Forwarded-User"
    """With auth = "proxy": the header the reverse proxy sets to the authenticated user's name."""
    proxy_admins: list[str] = []
    """With auth = "proxy": the users who see and change every user's designs and datasets."""
    allow_open: bool = False
    """Serve with auth = "open" on an address other than loopback anyway (a trusted network only)."""
    max_design_bytes: int = 2_000_000
    """Largest design (its content as JSON) [bytes]; larger gets 413."""
    max_designs_per_user: int = 2000
    """Designs one user (or the open API, as one) may keep; more get 507."""
    max_datasets_per_user: int = 200
    """Datasets one user may keep; more get 507."""
    max_bytes_per_user: int = 500_000_000
    """Bytes of designs and datasets one user may keep; more get 507."""
    head_timeout: float = Field(10.0, gt=0, le=3600)
    """Seconds a client has to send a request head, from the connection's opening or the head's
    first byte; past it 408 and the connection closes (app/http_protocol.py)."""
    body_timeout: float = Field(30.0, gt=0, le=3600)
    """Seconds a request body may go without a byte while the server reads it; past it the
    connection closes."""
    shutdown_timeout: float = Field(10.0, gt=0, le=3600)
    """Seconds a SIGTERM waits for the requests in flight to end; then the expensive computations still
    running are stopped at their next check (app.limits.stop_all) and their requests cancelled."""
    telemetry: bool = False
    """FastAPI's own OpenTelemetry instrumentation (spans, metrics and logs to the providers configured
    in the process). Off: with no provider configured it still costs every request a check
    (about 15 us of a /forces answer)."""
    dask_scheduler: str = ""
    """Address of the Dask distributed scheduler studies run on (``tcp://host:8786``); empty: this
    server's threads."""
    allowed_hosts: list[str] | None = None
    """Host names the server answers to (others get 400: DNS rebinding); "*" for any. Unset: the
    loopback names when bound to a loopback address, any name otherwise (app/guards.py)."""


@lru_cache
def get_settings() -> Settings:
    """The settings of the environment (BIFAC3_*), read once per process."""
    return Settings()


def app_settings(app) -> Settings:
    """The settings ``app`` was created with (app.main.create_app), else the environment's."""
    return getattr(app.state, "settings", None) or get_settings()
