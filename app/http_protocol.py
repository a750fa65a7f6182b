"""The HTTP/1.1 protocol the server speaks: uvicorn's h11 protocol with deadlines on the client.

uvicorn closes a connection that sits idle after an answer (``timeout_keep_alive``), but nothing
else: a connection that never sends its request head, or stops in the middle of a head or a body,
holds one of a worker's ``limit_concurrency`` slots for ever (an independent test held 450 such
connections on two workers, and every other request got 503, indefinitely). Here:

* a request head must be complete ``BIFAC3_HEAD_TIMEOUT`` seconds (10) after the connection opened
  or after the head's first byte (for a pipelined head sent early: after the answer before it);
  else 408 (if part of a head came) and the connection closes; a connection idle after an answer
  keeps uvicorn's keep-alive timeout;
* a request body may not pause for more than ``BIFAC3_BODY_TIMEOUT`` seconds (30) while the server
  is reading it; else the connection closes (the application sees the client gone).

A flood of new connections from many clients still needs a reverse proxy in front
(docs/production.md); these deadlines bound how long one stalled client holds a slot.

h11 is kept as the parser: with uvicorn's httptools protocol two workers answered /forces 8-10 %
faster, but an independent test found six behaviours worse than h11's (a chunked body's trailer
unbounded in size and merged into the request headers, Upgrade requests whose body is parsed as a
new request, a duplicate Host accepted; docs/production.md).
"""

from __future__ import annotations

import asyncio
import json

import h11
from uvicorn.protocols.http.h11_impl import H11Protocol

from .guards import SECURITY_HEADER_PAIRS
from .settings import get_settings


class DeadlineH11Protocol(H11Protocol):
    """uvicorn's h11 protocol with the head and body deadlines of the module notes; for uvicorn.Config's
    ``http``."""

    _timer: asyncio.TimerHandle | None = None
    _owed: str | None = None  # "head" or "body": what the armed timer waits for
    _answered = False  # an answer was sent on this connection

    def connection_made(self, transport) -> None:  # type: ignore[override]
        super().connection_made(transport)
        settings = get_settings()
        self._timeouts = {"head": settings.head_timeout, "body": settings.body_timeout}
        self._watch()

    def data_received(self, data: bytes) -> None:
        super().data_received(data)
        self._watch(progress=True)

    def on_response_complete(self) -> None:
        self._answered = True
        super().on_response_complete()
        self._watch()

    def connection_lost(self, exc: Exception | None) -> None:
        self._arm(None)
        super().connection_lost(exc)

    def _watch(self, progress: bool = False) -> None:
        """Arm the timer for what the client owes now: a head whose first bytes are here; any head, on a
        new connection or one idle after an answer (unless uvicorn's keep-alive timer runs); with
        ``progress``, the next bytes of a body; nothing while the server owes the answer."""
        if self.transport.is_closing():
            return self._arm(None)
        state = self.conn.their_state
        if state is h11.IDLE and self.conn.trailing_data[0]:  # part of a head is here (pipelined, or early)
            self._unset_keepalive_if_required()  # not idle: the head deadline, and its 408, apply
            if self._owed != "head":
                self._arm("head")
        elif state is h11.IDLE and self.timeout_keep_alive_task is None:
            if self._owed != "idle":
                self._arm("idle")
        elif state is h11.SEND_BODY:
            if progress or self._owed != "body":
                self._arm("body")
        else:
            self._arm(None)

    def _arm(self, owed: str | None) -> None:
        """owed: "idle" (nothing sent yet: the head deadline, or after an answer the keep-alive timeout),
        "head", "body", or None."""
        if self._timer is not None:
            self._timer.cancel()
        self._owed = owed
        if owed == "idle":
            wait = self.timeout_keep_alive if self._answered else self._timeouts["head"]
        else:
            wait = None if owed is None else self._timeouts[owed]
        self._timer = None if owed is None else self.loop.call_later(wait, self._expired)

    def _expired(self) -> None:
        self._timer = None
        if self.transport.is_closing():
            return
        if self._owed == "body" and self.flow.read_paused:  # the application is behind, not the client
            return self._arm("body")
        if self._owed == "head" and self.conn.trailing_data[0]:  # part of a head came: say why
            body = json.dumps({"detail": [{"loc": ["header"], "type": "timeout", "msg": (
                f"the request head did not arrive within {self._timeouts['head']:g} s (BIFAC3_HEAD_TIMEOUT)")}]})
            headers = [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode()),
                       (b"connection", b"close")]
            headers += SECURITY_HEADER_PAIRS
            headers += list(self.server_state.default_headers)  # date, server
            head = b"HTTP/1.1 408 Request Timeout\r\n" + b"".join(n + b": " + v + b"\r\n" for n, v in headers)
            self.transport.write(head + b"\r\n" + body.encode())
        self.logger.info("Closed a connection whose client did not send its request %s in time.",
                         "body" if self._owed == "body" else "head")
        self._owed = None
        self.transport.close()
