"""Bounds that keep the server answering: request body size, and concurrency of expensive work."""

from __future__ import annotations

import contextlib
import logging

from fastapi import HTTPException, Request

from .settings import app_settings


class BodyLimit:
    """ASGI middleware: refuse (413) a request body larger than ``max_bytes``, by its declared
    length before reading it, or as soon as the streamed body exceeds the limit."""

    def __init__(self, app, max_bytes: int):
        self.app, self.max_bytes = app, max_bytes

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        length = dict(scope.get("headers") or []).get(b"content-length")
        if length is not None and length.isdigit() and int(length) > self.max_bytes:
            return await self._refuse(send, f"the body has {int(length)} bytes; the limit is {self.max_bytes}")
        seen, refused = 0, False

        async def guarded_send(message):
            if not refused:  # once refused, whatever the application still says is dropped
                await send(message)

        async def limited_receive():
            nonlocal seen, refused
            message = await receive()
            if message["type"] == "http.request" and not refused:
                seen += len(message.get("body", b""))
                if seen > self.max_bytes:
                    refused = True
                    await self._refuse(send, f"the body exceeds the limit of {self.max_bytes} bytes")
                    return {"type": "http.disconnect"}
            return message

        return await self.app(scope, limited_receive, guarded_send)

    @staticmethod
    async def _refuse(send, msg: str):
        import json

        body = json.dumps({"detail": [{"loc": ["body"], "msg": msg, "type": "too_large"}]}).encode()
        await send({"type": "http.response.start", "status": 413,
                    "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())]})
        await send({"type": "http.response.body", "body": body})


QUICK_WAIT = 10.0
"""How long a quick computation (a step response, a check, a summary) waits for a slot [s] before 503."""
_running: set = set()
"""The budgets of the expensive requests running in this worker (stopped all at once on shutdown)."""


async def heavy_work(request: Request):
    """FastAPI dependency of every expensive computation (fit, loop, supply fit, simulation): one
    of the few slots (503 at once when none is free) and a budget (:func:`_budgeted`)."""
    slots = request.app.state.heavy_slots  # BIFAC3_MAX_HEAVY_REQUESTS of the app's settings (app.main)
    if not slots.acquire(blocking=False):
        raise _busy("fits or simulations")
    async with _budgeted(request, slots) as b:
        yield b


async def quick_work(request: Request):
    """FastAPI dependency of the computations of tens of milliseconds that a dashboard or a script
    asks several of at once (step responses, replays of recorded runs, a check with its response
    time, a design's summary): one of
    BIFAC3_MAX_QUICK_REQUESTS slots, waited for up to QUICK_WAIT s (without holding the event
    loop) before 503, and a budget. Bounded so that many clients cannot take every thread and the
    interpreter from the cheap requests (/health, static files)."""
    import asyncio
    import time

    slots = request.app.state.quick_slots
    give_up = time.monotonic() + QUICK_WAIT
    while not slots.acquire(blocking=False):
        if time.monotonic() > give_up:
            raise _busy("step responses")
        await asyncio.sleep(0.005)
    async with _budgeted(request, slots) as b:
        yield b


def _busy(what: str) -> HTTPException:
    return HTTPException(503, detail=[{"loc": [], "msg": f"the server is busy with other {what}; retry in a few "
                                       "seconds", "type": "busy"}], headers={"Retry-After": "2"})


@contextlib.asynccontextmanager
async def _budgeted(request: Request, slot):
    """Run the request, holding ``slot`` (acquired), under a computing budget of
    BIFAC3_MAX_COMPUTE_SECONDS that the library's fitting loops check (:mod:`bifac3_model.budget`),
    stopped as soon as the client goes away (watched every 0.1 s) or the server shuts down
    (:func:`stop_all`): the slot is free again within a fraction of a second instead of when the
    computation would have ended."""
    import asyncio

    from bifac3_model.budget import CURRENT, Budget

    b = Budget(app_settings(request.app).max_compute_seconds)
    _running.add(b)

    async def watch():
        while not b.cancel.is_set():
            if await request.is_disconnected():
                b.cancel.set()
                return
            await asyncio.sleep(0.1)

    task = asyncio.create_task(watch())
    token = CURRENT.set(b)
    try:
        yield b
    except asyncio.CancelledError:  # a shutdown past BIFAC3_SHUTDOWN_TIMEOUT cancels the request: its work stops too
        b.reason = "the server is shutting down"
        b.cancel.set()
        logging.getLogger("uvicorn.error").info("Stopped %s %s: %s", request.method, request.url.path, b.reason)
        raise
    finally:
        task.cancel()
        _running.discard(b)
        slot.release()
        try:
            CURRENT.reset(token)
        except ValueError:  # the teardown runs in another context: nothing to reset there
            pass


def stop_all(reason: str = "the server is shutting down") -> None:
    """Stop every expensive computation of this worker at its next check (shutdown: SIGTERM)."""
    for b in list(_running):
        b.reason = reason
        b.cancel.set()


class PayloadTooLarge(Exception):
    pass


async def read_bounded(request: Request, limit: int) -> bytes:
    """The request body, streamed, refused (413) past ``limit`` bytes without reading the rest."""
    declared = request.headers.get("content-length")
    if declared and declared.isdigit() and int(declared) > limit:
        raise PayloadTooLarge(f"the body has {declared} bytes; the limit is {limit}")
    chunks, size = [], 0
    async for chunk in request.stream():
        size += len(chunk)
        if size > limit:
            raise PayloadTooLarge(f"the body exceeds the limit of {limit} bytes")
        chunks.append(chunk)
    return b"".join(chunks)
