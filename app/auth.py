"""Who is asking: users, their API tokens, and what each may see (BIFAC3_AUTH).

* ``open`` (the default for a loopback-only ``bifac3 serve``): no user; every design and dataset is
  everyone's.
* ``token``: every API request carries ``Authorization: Bearer TOKEN`` (``bifac3 users add``); a
  missing, unknown or revoked token is 401. Designs, datasets and jobs belong to their creator:
  another user's id answers 404, as a missing one would (nothing says it exists); admins see all.
* ``proxy``: a reverse proxy that authenticates users names them in ``BIFAC3_PROXY_USER_HEADER``;
  the header is believed only from the addresses in ``FORWARDED_ALLOW_IPS`` (uvicorn's list of
  trusted proxies), and a request from anywhere else is 401.

What a user may not do (the admin-only routes) is 403. ``/api/v1/health`` stays open for load
balancers; the dashboard's static files and the API documentation hold no data and stay open.
"""

from __future__ import annotations

import ipaddress
import os
from dataclasses import dataclass

from fastapi import HTTPException, Request
from starlette.concurrency import run_in_threadpool

from .settings import app_settings


@dataclass(frozen=True)
class Principal:
    """The user of a request: ``name`` None when the API is open; ``admin`` sees every row."""

    name: str | None
    admin: bool

    @property
    def scope(self) -> str | None:
        """The owner the store restricts this user's reads to (None: every row)."""
        return None if self.admin or self.name is None else self.name


OPEN = Principal(None, True)


def _unauthorised(msg: str) -> HTTPException:
    return HTTPException(401, detail=[{"loc": ["header", "authorization"], "msg": msg, "type": "unauthorised"}],
                         headers={"WWW-Authenticate": 'Bearer realm="bifac3"'})


def _trusted_proxy(host: str | None) -> bool:
    allowed = [a.strip() for a in os.environ.get("FORWARDED_ALLOW_IPS", "127.0.0.1").split(",") if a.strip()]
    if "*" in allowed:
        return True
    if host is None:
        return False
    for a in allowed:
        try:
            if ipaddress.ip_address(host) in ipaddress.ip_network(a, strict=False):
                return True
        except ValueError:
            if host == a:
                return True
    return False


async def authenticate(request: Request) -> Principal:
    """FastAPI dependency of every API route: the request's :class:`Principal`, kept on
    ``request.state.principal``; 401 when the mode needs a user and the request names none.

    ``async``: in the open and proxy modes it only reads the request, and a plain ``def`` cost every
    request a round trip through the thread pool (about a seventh of a /forces answer); the
    token's database lookup goes to the thread pool."""
    settings = app_settings(request.app)
    if settings.auth == "open":
        principal = OPEN
    elif settings.auth == "token":
        header = request.headers.get("authorization", "")
        scheme, _, token = header.partition(" ")
        if scheme.lower() != "bearer" or not token.strip():
            raise _unauthorised("this server needs `Authorization: Bearer TOKEN` (a token from `bifac3 users add`)")
        user = await run_in_threadpool(request.app.state.store.user_for_token, token.strip())
        if user is None:
            raise _unauthorised("the token is unknown or revoked")
        principal = Principal(user["name"], user["admin"])
    else:
        peer = request.scope.get("client")
        # uvicorn's proxy_headers may have replaced the peer by X-Forwarded-For; the socket's own
        # address is what must be a trusted proxy
        if not _trusted_proxy(peer[0] if peer else None):
            raise _unauthorised("requests must come through the authenticating proxy")
        name = request.headers.get(settings.proxy_user_header, "").strip()
        if not name:
            raise _unauthorised(f"the proxy sent no `{settings.proxy_user_header}` header")
        principal = Principal(name, name in settings.proxy_admins)
    request.state.principal = principal
    return principal


def principal_of(request: Request) -> Principal:
    return getattr(request.state, "principal", OPEN)


async def require_admin(request: Request) -> Principal:
    p = await authenticate(request)
    if not p.admin:
        raise HTTPException(403, detail=[{"loc": [], "msg": f"user {p.name!r} is not an admin", "type": "forbidden"}])
    return p


class OwnedStore:
    """The store as one request's user sees it: rows are created as theirs, and read, changed and
    deleted only if theirs (an admin, or an open API, sees every row)."""

    CREATES = ("create_design", "create_dataset", "create_job")
    SCOPED = ("list_designs", "get_design", "update_design", "delete_design", "list_datasets", "get_dataset",
              "delete_dataset", "list_jobs", "get_job", "delete_job")

    def __init__(self, store, principal: Principal):
        self._store, self._principal = store, principal

    def __getattr__(self, name):
        fn = getattr(self._store, name)
        if name in self.CREATES:
            return lambda *a, **k: fn(*a, owner=self._principal.name, **k)
        if name in self.SCOPED:
            return lambda *a, **k: fn(*a, owner=self._principal.scope, **k)
        return fn


def store_of(request: Request) -> OwnedStore:
    """The store as the request's user sees it."""
    return OwnedStore(request.app.state.store, principal_of(request))


def check_quota(request: Request, *, designs: int = 0, datasets: int = 0, new_bytes: int = 0) -> None:
    """507 when storing ``designs`` more designs, ``datasets`` more datasets and ``new_bytes`` more
    bytes would take the request's user past their quota (BIFAC3_MAX_*_PER_USER); a message says
    which and what to delete."""
    s = app_settings(request.app)
    who = principal_of(request).name
    used = request.app.state.store.usage(who)
    for what, now, more, limit in (("designs", used["designs"], designs, s.max_designs_per_user),
                                   ("datasets", used["datasets"], datasets, s.max_datasets_per_user),
                                   ("bytes", used["bytes"], new_bytes, s.max_bytes_per_user)):
        if more and now + more > limit:
            raise HTTPException(507, detail=[{"loc": ["body"], "type": "quota", "msg": (
                f"{'this server' if who is None else f'user {who!r}'} keeps {now} {what} of the {limit} allowed: "
                f"delete some to store more")}])
