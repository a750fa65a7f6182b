"""The HTTP/1.1 protocol the server speaks: uvicorn's httptools (llhttp) parser, with a bound on the
request head.

uvicorn parses requests with h11 (pure Python) unless httptools is installed. h11 took about a sixth
of the server's time per `/forces` answer; with httptools two workers answer 1544-1651 requests/s
instead of 1251-1464 (docs/production.md). But uvicorn applies its bound on the request head
(``h11_max_incomplete_event_size``) to h11 only: with httptools a client could send one endless
header and the parser would buffer it all. :class:`BoundedHttpToolsProtocol` puts the bound back,
in two ways:

* a head that is complete: its request target and header lines add up to more than MAX_HEAD_BYTES;
* a head that is not complete yet: the reads made while it is being read add up to more than
  MAX_HEAD_BYTES (the parser buffers a header until its end, so it cannot be measured there). Bytes
  that follow a complete request in the same read are not counted, so such a head can take at most
  one read (asyncio reads up to 256 KiB) more than the bound: memory stays bounded all the same.

Either way the answer is 431 with the API's error shape and the security headers, the connection
closes, and nothing of that request reaches the application.
"""

from __future__ import annotations

import json

from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol

from .guards import SECURITY_HEADERS

MAX_HEAD_BYTES = 64 * 1024
"""The largest request head, request line and headers [bytes] (uvicorn's default for h11)."""

_REFUSAL = json.dumps({"detail": [{
    "loc": ["header"], "type": "too_large",
    "msg": f"the request head (request line and headers) is larger than {MAX_HEAD_BYTES} bytes"}]}).encode()


class BoundedHttpToolsProtocol(HttpToolsProtocol):
    """uvicorn's httptools protocol with the request head bounded (module notes); for uvicorn.Config's
    ``http``."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._in_head = True  # a request's head is being read (not its body)
        self._received = 0  # bytes of the reads made while it is
        self._head_size = 0  # of its parsed request target and header lines
        self._refused = False

    def data_received(self, data: bytes) -> None:
        if self._in_head:
            self._received += len(data)
        super().data_received(data)  # may end the head, and further requests
        if (self._refused or self._in_head and self._received > MAX_HEAD_BYTES) and not self.transport.is_closing():
            self._refuse_head()

    def on_message_begin(self) -> None:
        self._head_size = 0
        super().on_message_begin()

    def on_url(self, url: bytes) -> None:
        self._head_size += len(url)
        super().on_url(url)

    def on_header(self, name: bytes, value: bytes) -> None:
        self._head_size += len(name) + len(value) + 4  # name: value CRLF
        super().on_header(name, value)

    def on_headers_complete(self) -> None:
        self._in_head = False
        if self._refused or self._head_size > MAX_HEAD_BYTES:
            self._refused = True  # the application never sees it; data_received answers
            return
        super().on_headers_complete()

    def on_body(self, body: bytes) -> None:
        if not self._refused:
            super().on_body(body)

    def on_message_complete(self) -> None:
        self._in_head, self._received = True, 0
        if not self._refused:
            super().on_message_complete()

    def _refuse_head(self) -> None:
        self._refused = True
        self.logger.warning("Request head larger than %d bytes refused.", MAX_HEAD_BYTES)
        headers = [(b"content-type", b"application/json"), (b"content-length", str(len(_REFUSAL)).encode()),
                   (b"connection", b"close")]
        headers += [(k.lower().encode(), v.encode()) for k, v in SECURITY_HEADERS.items()]
        headers += list(self.server_state.default_headers)
        head = b"HTTP/1.1 431 Request Header Fields Too Large\r\n"
        head += b"".join(name + b": " + value + b"\r\n" for name, value in headers)
        self.transport.write(head + b"\r\n" + _REFUSAL)
        self.transport.close()
