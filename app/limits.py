"""Bounds that keep the server answering: request body size, and concurrency of expensive work."""

from __future__ import annotations

import threading

from fastapi import HTTPException, Request

from .settings import get_settings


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


_heavy = threading.BoundedSemaphore(get_settings().max_heavy_requests)


def heavy_slot():
    """FastAPI dependency: one of the few slots for expensive work, or 503 at once (no queueing
    that would leave clients waiting on a saturated server)."""
    if not _heavy.acquire(blocking=False):
        raise HTTPException(503, detail=[{"loc": [], "msg": "the server is busy with other fits or simulations; "
                                          "retry in a few seconds", "type": "busy"}], headers={"Retry-After": "2"})
    try:
        yield
    finally:
        _heavy.release()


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
