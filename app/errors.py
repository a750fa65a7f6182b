"""The application's exception handlers: every error a request can end with, as an answer whose message
names the field and the reason. What each library error answers is :mod:`app.failures`' (which the job
runner reads too)."""

from __future__ import annotations

import logging
import sys
from collections.abc import Mapping

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from sqlalchemy.exc import OperationalError
from starlette.exceptions import HTTPException as StarletteHTTPException

import bifac3_model as bm

from .failures import LIBRARY_ERRORS, failure
from .jobs import Busy
from .limits import PayloadTooLarge
from .schemas import STUDY_KINDS, ErrorResponse
from .store import NotFound, VersionConflict


def _untagged(loc) -> list:
    """``loc`` without the tag pydantic puts after "body" for a discriminated union (a study's kind):
    the field a user wrote is body.samples, not body.tolerance.samples."""
    loc = list(loc)
    if len(loc) > 1 and loc[0] == "body" and loc[1] in STUDY_KINDS:
        del loc[1]
    return loc


def _retagged(error: dict) -> dict:
    """A discriminated union's error (a study without a known ``kind``) at the discriminator's field, in
    words: pydantic's is at the body, "Unable to extract tag using discriminator 'kind'"."""
    if error.get("type") not in ("union_tag_not_found", "union_tag_invalid"):
        return error
    ctx = error.get("ctx") or {}
    field = str(ctx.get("discriminator", "kind")).strip("'")
    known = ", ".join(t.strip(" '") for t in str(ctx.get("expected_tags", ", ".join(STUDY_KINDS))).split(","))
    if error["type"] == "union_tag_not_found":
        msg = f"`{field}` is required: one of {known}"
    else:
        msg = f"`{field}` must be one of {known}; got {str(ctx.get('tag'))[:40]!r}"
    return {**error, "loc": (*error.get("loc", ()), field), "msg": msg}


def _message(error: dict) -> str:
    msg = str(error.get("msg", "invalid value")).removeprefix("Value error, ")  # pydantic's, before our sentences
    loc = [str(x) for x in _untagged(error.get("loc", ())) if x != "body"]
    field = ".".join(loc)
    return f"`{field}`: {msg}" if field and f"`{loc[-1]}`" not in msg else msg


def _detail(loc, msg: str, kind: str) -> dict:
    return {"detail": [{"loc": loc, "msg": msg, "type": kind}]}


COMMON_RESPONSES = {
    400: {"model": ErrorResponse, "description": "The body is not valid JSON, or the Host header is not one the "
                                                 "server answers to (BIFAC3_ALLOWED_HOSTS)"},
    403: {"model": ErrorResponse, "description": "A state-changing request the browser marks as cross-site"},
    413: {"model": ErrorResponse, "description": "The body is too large"},
    415: {"model": ErrorResponse, "description": "A state-changing request whose body is not JSON or text/csv "
                                                 "(what any web page could send across origins)"},
    422: {"model": ErrorResponse, "description": "A field is missing, of the wrong type or physically impossible"},
    503: {"model": ErrorResponse, "description": "Busy with other expensive requests: retry after Retry-After"},
}
"""Error answers every endpoint can give, documented once."""


BUSY_RETRY_AFTER = 10
"""Seconds a client refused for a full job queue (503) is told to wait (``Retry-After``)."""
MAX_ERRORS = 50
"""Validation errors listed in one answer; more are counted (a 1.6 MB body of NaN holds 400 000 of them:
listed in full, a 48 MB answer that takes a worker about 10 s and 760 MB to write)."""


def install_error_handlers(app: FastAPI, security_headers: Mapping[str, str]) -> None:
    """Register the handlers; ``security_headers`` go on the 500 answer, which Starlette sends from
    outside every middleware (so the one that sets them on other answers never sees it)."""

    @app.exception_handler(Exception)
    async def _internal(_request: Request, _exc: Exception):
        # the exception itself is logged by Starlette after this answer; its text stays out of it
        return JSONResponse(status_code=500, headers=dict(security_headers),
                            content=_detail([], "internal server error", "internal_error"))

    @app.exception_handler(OperationalError)
    async def _database(_request: Request, exc: OperationalError):
        if disk_full(exc):
            return JSONResponse(status_code=507, content=_detail(
                [], "the server's disk is full: nothing was stored; delete designs or datasets to free space, or "
                    "ask the administrator", "disk_full"))
        return JSONResponse(status_code=500, headers=dict(security_headers),
                            content=_detail([], "internal server error", "internal_error"))

    @app.exception_handler(PayloadTooLarge)
    async def _too_large(_request: Request, exc: PayloadTooLarge):
        return JSONResponse(status_code=413, content=_detail(["body"], str(exc), "too_large"))

    @app.exception_handler(StarletteHTTPException)
    async def _http(_request: Request, exc: StarletteHTTPException):
        detail = exc.detail if isinstance(exc.detail, list) else [
            {"loc": ["body"] if exc.status_code == 400 else ["path"], "msg": str(exc.detail), "type": "http_error"}]
        return JSONResponse(status_code=exc.status_code, content={"detail": detail}, headers=exc.headers)

    @app.exception_handler(RequestValidationError)
    async def _validation(_request: Request, exc: RequestValidationError):
        broken = next((e for e in exc.errors() if e.get("type") == "json_invalid"), None)
        if broken is not None:  # a syntax error, not a field's: 400, with the parser's where and why
            why = (broken.get("ctx") or {}).get("error") or "JSON decode error"
            at = [x for x in broken.get("loc", ()) if isinstance(x, int)]
            where = f" at character {at[0]}" if at and "line" not in why else ""  # counted from 0
            if "out of range" in why:  # valid JSON, but a number no double holds (1e400, a 5000-digit integer)
                return JSONResponse(status_code=400, content=_detail(["body"], (
                    f"the body holds a number this server cannot read ({why}{where}): every number must be within "
                    f"the range of a double (|x| <= {sys.float_info.max:.4g}) and have at most 4300 digits"),
                    "json_invalid"))
            return JSONResponse(status_code=400, content=_detail(
                ["body"], f"the body is not valid JSON: {why}{where}", "json_invalid"))
        # Only where and why: echoing the input back could hold NaN (not JSON) or 100 000 numbers.
        errors = [_retagged(e) for e in exc.errors()]
        detail = [{"loc": _untagged(e.get("loc", ())), "msg": _message(e), "type": e.get("type", "value_error")}
                  for e in errors[:MAX_ERRORS]]
        if len(errors) > MAX_ERRORS:
            detail.append({"loc": ["body"], "type": "too_many_errors", "msg": (
                f"and {len(errors) - MAX_ERRORS} more errors, not listed ({len(errors)} in all): fix the ones above "
                "and send the request again")})
        return JSONResponse(status_code=422, content={"detail": detail})

    async def _library(request: Request, exc: Exception):
        answer = failure(exc)
        if isinstance(exc, bm.ComputeBudgetError):
            # in the server's log too: the client that went away never reads the answer, and an operator
            # sees which computations a budget or a shutdown stopped
            logging.getLogger("uvicorn.error").info("Stopped %s %s: %s", request.method, request.url.path, exc)
        return JSONResponse(status_code=answer.status, content={"detail": [answer.detail]})

    for error in LIBRARY_ERRORS:
        app.add_exception_handler(error, _library)

    @app.exception_handler(Busy)
    async def _busy(_request: Request, exc: Busy):
        return JSONResponse(status_code=503, headers={"Retry-After": str(BUSY_RETRY_AFTER)},
                            content=_detail([], f"{exc}; retry later", "busy"))

    @app.exception_handler(NotFound)
    async def _not_found(_request: Request, exc: NotFound):
        return JSONResponse(status_code=404, content=_detail(["path", "id"], f"no {exc.what} with id {exc}",
                                                             "not_found"))

    @app.exception_handler(VersionConflict)
    async def _conflict(_request: Request, exc: VersionConflict):
        return JSONResponse(status_code=409, content=_detail(["body", "version"], str(exc), "version_conflict"))


def disk_full(exc: Exception) -> bool:
    """A database error that says the disk (or the database's file system) is full: SQLite's
    SQLITE_FULL, PostgreSQL's disk_full (SQLSTATE 53100)."""
    orig = getattr(exc, "orig", exc)
    return "disk is full" in str(orig).lower() or getattr(orig, "sqlstate", None) == "53100"
