"""The routes' JSON bodies parsed by pydantic-core's parser (jiter) instead of the standard library's.

FastAPI reads a JSON body with ``Request.json()``, Starlette's ``json.loads``: 270 us of a 200-point
``/forces`` body (16 kB) against 57 us with ``pydantic_core.from_json``, about a seventh of the
server's time per answer. The values are the same: floats to the last bit (checked on 200 000 random
values from 1e-300 to 1e300 and the extremes), integers of any size, the last of duplicate keys,
NaN and Infinity accepted as ``json.loads`` does (the schemas then refuse them by name). A lone
surrogate escape (``"\\ud800"``), which ``json.loads`` turns into a string that is not Unicode, is
refused as invalid JSON. A body nested deeper than jiter goes (200 levels) is read by ``json.loads``.
A syntax error is raised as ``json.JSONDecodeError``, so FastAPI reports it as it reports any
(app.errors: 400, with the parser's reason, line and column).
"""

from __future__ import annotations

import inspect
import json

import fastapi
import pydantic_core
from fastapi import Request, Response
from fastapi.dependencies.utils import request_body_to_args
from fastapi.exceptions import RequestValidationError
from fastapi.routing import APIRoute, _effective_route_context_var
from fastapi.telemetry import get_telemetry_data
from pydantic_core import PydanticUndefined as Undefined
from starlette.exceptions import HTTPException


class JSONRequest(Request):
    async def json(self):
        if not hasattr(self, "_json"):
            body = await self.body()
            try:
                self._json = pydantic_core.from_json(body, allow_inf_nan=True)
            except ValueError as exc:  # "<reason> at line L column C": the reason says where
                if "recursion limit" not in str(exc):
                    raise json.JSONDecodeError(str(exc), body.decode("utf-8", "replace"), 0) from None
                # nested deeper than jiter goes (200): valid JSON all the same, which the schemas refuse
                # by name ("nested more than 32"); the standard library reads it
                self._json = json.loads(body)
        return self._json


class JSONRoute(APIRoute):
    """An APIRoute whose handler sees a :class:`JSONRequest` (``APIRouter(route_class=JSONRoute)``)."""

    def get_route_handler(self):
        handler = super().get_route_handler()

        async def route(request: Request) -> Response:
            return await handler(JSONRequest(request.scope, request.receive))

        return route


class APIRouter(fastapi.APIRouter):
    """fastapi's APIRouter whose routes are :class:`JSONRoute`: what every router of the API uses."""

    def __init__(self, **kwargs) -> None:
        super().__init__(route_class=JSONRoute, **kwargs)


class DirectJSONRoute(JSONRoute):
    """A JSONRoute for a hot endpoint whose whole input is one JSON body model and whose answer is a
    ``Response`` it writes itself (``/forces``): the request is handled by the same steps as FastAPI's
    handler, in its order (the body read and parsed as JSON only for a JSON media type, the route's
    dependencies, FastAPI's own ``request_body_to_args`` for the validation and its errors) without the
    generic machinery around them (a dependency cache key, query, header and cookie parameters, the
    content type parsed by ``email.message``, response models), which cost a 200-point ``/forces``
    answer a sixth of its time in the application (765 us with them, 637 us without, in-process).

    The route must qualify, or building the app fails: an ``async`` endpoint with one body
    parameter and no other, whose dependencies are ``async`` functions of the request alone. With
    dependency overrides (tests) or FastAPI's telemetry active, FastAPI's own handler runs. A test
    sends both handlers the same requests, good and bad, and compares the answers; tests/api/test_auth
    checks that every route, this one included, refuses a request without a user."""

    def get_route_handler(self):
        standard = super().get_route_handler()
        # FastAPI builds the handler again for each inclusion of the route, with the including routers'
        # dependencies merged into an "effective" route (authenticate: app.main); APIRoute reads it so
        route = _effective_route_context_var.get()
        if route is None or route.original_route is not self:
            route = self
        dependant, body_field = route.dependant, route.body_field
        plain = [d for d in dependant.dependencies if d.call is not None and _request_only(d)]
        own = (dependant.path_params, dependant.query_params, dependant.header_params, dependant.cookie_params)
        if (not inspect.iscoroutinefunction(dependant.call) or body_field is None or len(dependant.body_params) != 1
                or any(own) or len(plain) != len(dependant.dependencies) or dependant.request_param_name
                or dependant.response_param_name or dependant.background_tasks_param_name
                or getattr(route, "_embed_body_fields", False)):
            raise TypeError(f"{self.path}: DirectJSONRoute needs an async endpoint with one body parameter and no "
                            "other, and dependencies that are async functions of the request alone")
        calls = [(d.call, d.request_param_name) for d in plain]
        endpoint, name = dependant.call, body_field.name

        async def handle(request: Request) -> Response:
            if request.app.dependency_overrides or get_telemetry_data() is not None:
                return await standard(request)
            request = JSONRequest(request.scope, request.receive)
            body = await _json_body(request)  # before the dependencies, as FastAPI: bad JSON is a 400 even then
            for call, parameter in calls:
                await call(**{parameter: request})
            values, errors = await request_body_to_args([body_field], body, embed_body_fields=False)
            if errors:
                raise RequestValidationError(errors, body=body)
            return await endpoint(**{name: values[name]})

        return handle


def _request_only(dependant) -> bool:
    """A dependency that is an async function of the request alone (no parameters of its own)."""
    return (inspect.iscoroutinefunction(dependant.call) and dependant.request_param_name is not None
            and not (dependant.path_params or dependant.query_params or dependant.header_params
                     or dependant.cookie_params or dependant.body_params or dependant.dependencies)
            and not (dependant.response_param_name or dependant.background_tasks_param_name
                     or dependant.security_scopes_param_name or dependant.websocket_param_name
                     or dependant.http_connection_param_name))


async def _json_body(request: JSONRequest):
    """The body as FastAPI's handler reads it for a body model: nothing (Undefined) when empty, the
    parsed JSON for an application/json or +json media type, else the bytes (which the model then
    refuses); a syntax error is the RequestValidationError FastAPI raises for it."""
    try:
        body_bytes = await request.body()
        if not body_bytes:
            return Undefined
        media = request.headers.get("content-type")
        if media:  # email.message's reading of it: the part before ";", lower case, one "/" (else text/plain)
            media = media.partition(";")[0].strip().lower()
            main, _, sub = media.partition("/") if media.count("/") == 1 else ("text", "", "plain")
            if main == "application" and (sub == "json" or sub.endswith("+json")):
                return await request.json()
        return body_bytes
    except json.JSONDecodeError as e:
        raise RequestValidationError([{"type": "json_invalid", "loc": ("body", e.pos), "msg": "JSON decode error",
                                       "input": {}, "ctx": {"error": e.msg}}], body=e.doc) from e
    except HTTPException:
        raise
    except Exception as e:  # as FastAPI: a body that cannot be read is a 400
        raise HTTPException(status_code=400, detail="There was an error parsing the body") from e
