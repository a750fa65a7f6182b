"""What the routes take besides their body, as typed dependencies (``store: StoreDep``), and the two
helpers the job routes share: a new job's ``Location``, a DELETE's 202 or 204.

The dependencies are ``async``: each only reads what the application or the request already holds, so
it runs on the event loop rather than costing a trip through the thread pool."""

from __future__ import annotations

from collections.abc import Callable
from typing import Annotated, Any

from fastapi import Depends, Request, Response

from .auth import OwnedStore, Principal, principal_of, store_of
from .jobs import JobRunner
from .settings import Settings, app_settings


async def _store(request: Request) -> OwnedStore:
    return store_of(request)


async def _runner(request: Request) -> JobRunner:
    return request.app.state.jobs


async def _settings(request: Request) -> Settings:
    return app_settings(request.app)


async def _principal(request: Request) -> Principal:
    return principal_of(request)


StoreDep = Annotated[OwnedStore, Depends(_store)]
"""The store, as the caller may see it (their own designs, datasets and jobs)."""
RunnerDep = Annotated[JobRunner, Depends(_runner)]
"""This worker's job runner."""
SettingsDep = Annotated[Settings, Depends(_settings)]
"""The settings the application was created with."""
PrincipalDep = Annotated[Principal, Depends(_principal)]
"""Who is asking."""


def located(request: Request, response: Response, path: str, row: dict) -> dict:
    """``row`` (a job's, just submitted), with ``Location: path/{id}`` set on ``response``."""
    response.headers["Location"] = f"{request.scope.get('root_path', '')}{path}/{row['id']}"
    return row


def stopped_or_deleted(row: dict | None, response: Response, out: Callable[[dict], Any]):
    """The answer of a job's DELETE (:func:`app.services.jobs.cancel_or_delete`'s ``row``): 202 with
    ``out`` of the row of a job asked to stop, 204 for one deleted (None)."""
    if row is None:
        return Response(status_code=204)
    response.status_code = 202
    return out(row)
