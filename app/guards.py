"""Request guards against the attacks a browser on the same machine makes possible.

* **DNS rebinding.** A page on ``attacker.example`` whose name the attacker re-points at 127.0.0.1
  talks to the server as a same-origin page, but its requests carry ``Host: attacker.example``.
  Only the host names in ``BIFAC3_ALLOWED_HOSTS`` are answered (400 otherwise); without that
  setting a server bound to a loopback address answers only its loopback names (localhost,
  127.0.0.1, ::1), and one bound elsewhere (a container's 0.0.0.0, behind a proxy) any name.
* **Cross-site request forgery.** A form on another origin, or a ``no-cors`` fetch, can send a
  POST whose body is ``text/plain``, ``application/x-www-form-urlencoded`` or
  ``multipart/form-data`` without the browser asking the server first. A state-changing request
  (POST, PUT, PATCH, DELETE) must therefore carry a body type of its own (JSON, ``text/csv``) or an
  ``Authorization`` header (415 otherwise; a body-less POST has no type and is refused the same
  way); one that the browser itself marks as coming from another site (``Sec-Fetch-Site:
  cross-site``) is refused (403) whatever its type, unless it is authorised by a header.
"""

from __future__ import annotations

import functools
import ipaddress
import json

LOOPBACK_NAMES = ("localhost", "127.0.0.1", "::1")
STATE_CHANGING = {"POST", "PUT", "PATCH", "DELETE"}
HTTP_METHODS = {"GET", "HEAD", "POST", "PUT", "PATCH", "DELETE", "OPTIONS", "TRACE"}
OWN_TYPES = ("application/json", "text/csv")
"""Body types a state-changing request may carry: neither can be sent across origins without the
browser's preflight (which the server does not grant to other origins)."""
CSP = ("default-src 'self'; img-src 'self' data: blob:; style-src 'self' 'unsafe-inline'; "
       "worker-src 'self' blob:; frame-ancestors 'none'; base-uri 'self'; form-action 'self'")
"""Content-Security-Policy of every answer (dashboard, /docs, /redoc, API, errors): nothing but this
origin; no inline script. Plotly sets element styles and exports images through data:/blob: URLs,
hence style-src 'unsafe-inline' and img-src data: blob:; Swagger UI and ReDoc set styles too (ReDoc
injects <style> elements) and draw icons from data: SVGs, which the same two directives cover.
ReDoc's search runs in a web worker whose code is in ReDoc's own bundle and which it starts from a
blob: URL, hence worker-src blob: (only a script already running on the page can make such a URL;
'self' keeps what default-src allowed)."""
SECURITY_HEADERS = {"Content-Security-Policy": CSP, "X-Content-Type-Options": "nosniff",
                    "Referrer-Policy": "no-referrer"}
"""Headers set on every answer (app.main.SecurityHeaders), including the 500 of an unhandled exception and
the protocol's own refusals (app.http_protocol)."""
SECURITY_HEADER_PAIRS = tuple((name.lower().encode(), value.encode()) for name, value in SECURITY_HEADERS.items())
"""SECURITY_HEADERS as the (lower-case name, value) bytes of an ASGI or raw HTTP answer, encoded once."""


def host_name(value: str) -> str:
    """The host name of a Host header, lower case, without the port ('[::1]:8000' -> '::1')."""
    value = value.strip().lower()
    if value.startswith("["):
        return value[1:value.find("]")] if "]" in value else value
    return value.rsplit(":", 1)[0] if value.count(":") == 1 else value


@functools.lru_cache(maxsize=1024)
def is_loopback(host: str) -> bool:
    if host in ("localhost",):
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def documented_paths(application) -> dict[str, set[str]]:
    """The paths and methods of the application's OpenAPI document, as FastAPI's get_openapi finds them
    (every APIRoute with include_in_schema, under its routers' prefixes), without building the document:
    building it takes 0.3-0.8 s, which each worker's first request would wait for."""
    from fastapi import routing

    paths: dict[str, set[str]] = {}
    for context in routing.iter_route_contexts(application.routes):
        if isinstance(context.original_route, routing.APIRoute) and context.include_in_schema:
            paths.setdefault(context.path_format, set()).update(m.lower() for m in context.methods)
    return paths


class RequestGuard:
    """ASGI middleware: the Host allow-list, a method the path does not have (405 with the path's
    own ``Allow``: before the cross-site rules, so that a wrong method is called wrong, and not
    from the static files' catch-all, which would say "GET, HEAD" for every API path), then the
    cross-site rules above, before any route runs."""

    def __init__(self, app, allowed_hosts: list[str] | None = None, application=None, cors: bool = False):
        self.app = app
        self.allowed = {host_name(h) for h in allowed_hosts} if allowed_hosts else None
        self.application = application
        self.cors = cors  # CORS configured: its preflight OPTIONS goes on to the CORS middleware
        self._paths = None
        self._literal = {}  # the methods of each path without parameters (built with _paths)

    def _routes(self):
        """(pattern, methods) of every API path, from the application's OpenAPI document (the one
        public list of its paths and methods), compiled once."""
        import re

        if self._paths is None and self.application is not None:
            paths = []
            found = {t: {m.upper() for m in ops if m.upper() in HTTP_METHODS}  # no HEAD: the API has none
                     for t, ops in documented_paths(self.application).items()}
            for route in self.application.router.routes:  # and the application's own, documented or not
                if getattr(route, "methods", None) and getattr(route, "path", "").startswith("/api/"):
                    found.setdefault(route.path, set()).update(set(route.methods) - {"HEAD"})
            for template, methods in found.items():
                pattern = "^" + re.sub(r"\\\{[^/]+?\\\}", "[^/]+", re.escape(template)) + "$"
                paths.append((re.compile(pattern), methods, template.count("{")))
            self._literal = {t: frozenset(ms) for t, ms in found.items() if "{" not in t}
            self._paths = paths
        return self._paths or []

    def _allow(self, scope, preflight: bool = False) -> list[str] | None:
        """The methods of the path when the request's method is not one of them; [] for an API
        path that does not exist; None otherwise. OPTIONS is no method of any path but a CORS
        ``preflight`` (when CORS is configured)."""
        path, root = scope["path"], scope.get("root_path", "")
        if root and path.startswith(root):
            path = path[len(root):]
        routes = self._routes()
        if scope["method"] in self._literal.get(path, ()) or preflight and path in self._literal:
            return None  # a method of a path without parameters: what the scan below would find first
        matching = [(params, ms) for pattern, ms, params in routes if pattern.match(path)]
        if any(scope["method"] in ms or preflight for _, ms in matching):
            return None
        # the path's own methods: those of its most literal template (/designs/import, not /designs/{id})
        fewest = min((params for params, _ in matching), default=0)
        methods = set().union(*(ms for params, ms in matching if params == fewest))
        if not methods:
            if path.startswith("/api/"):
                return [] if self._routes() else None
            if scope["method"] not in ("GET", "HEAD"):
                methods = {"GET", "HEAD"}  # a static file or page: read-only
        return sorted(methods) if methods else None

    def _host_allowed(self, scope, host: str) -> bool:
        if self.allowed is not None:
            return "*" in self.allowed or host in self.allowed
        server = scope.get("server")
        if server and is_loopback(str(server[0])):
            return host in LOOPBACK_NAMES or is_loopback(host)
        return True

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        headers = {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope.get("headers") or []}
        host = host_name(headers.get("host", ""))
        if not self._host_allowed(scope, host):
            return await _refuse(send, 400, ["header", "host"],
                                 f"the host name {host!r} is not one this server answers to (BIFAC3_ALLOWED_HOSTS)",
                                 "host_not_allowed")
        preflight = (self.cors and scope["method"] == "OPTIONS" and "origin" in headers
                     and "access-control-request-method" in headers)
        allow = self._allow(scope, preflight)
        if allow == []:  # no such API path, whatever the method (not the static files' 405)
            return await _refuse(send, 404, ["path"], f"{scope['path']} is no path of the API (see /docs)", "not_found")
        if allow is not None:
            return await _refuse(send, 405, ["method"], f"{scope['method']} is not a method of {scope['path']}; "
                                 f"it has {', '.join(allow)}", "method_not_allowed", [("allow", ", ".join(allow))])
        if scope["method"] in STATE_CHANGING and "authorization" not in headers:
            if headers.get("sec-fetch-site") == "cross-site":
                return await _refuse(send, 403, ["header", "sec-fetch-site"],
                                     "a state-changing request from another site is refused", "cross_site")
            media = headers.get("content-type", "").split(";", 1)[0].strip().lower()
            has_body = headers.get("content-length", "0") not in ("", "0") or "transfer-encoding" in headers
            if scope["method"] != "DELETE" or has_body:
                if not (media in OWN_TYPES or media.endswith("+json")):
                    return await _refuse(
                        send, 415, ["header", "content-type"],
                        f"a {scope['method']} needs a body of type application/json or text/csv (got "
                        f"{media or 'none'}): other types can be sent by any web page, across origins", "media_type")
        return await self.app(scope, receive, send)


async def _refuse(send, status: int, loc: list[str], msg: str, kind: str, extra=()):
    body = json.dumps({"detail": [{"loc": loc, "msg": msg, "type": kind}]}).encode()
    headers = [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())]
    headers += [(k.encode(), v.encode()) for k, v in extra]  # the security headers: app.main.SecurityHeaders
    await send({"type": "http.response.start", "status": status, "headers": headers})
    await send({"type": "http.response.body", "body": body})
