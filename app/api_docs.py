"""The interactive API documentation, /docs (Swagger UI) and /redoc (ReDoc), with no network.

FastAPI's own pages load Swagger UI and ReDoc from a CDN and start Swagger UI with an inline script;
neither works under the app's Content-Security-Policy nor on an isolated network. These pages take
the assets from the installed ``fastapi_offline`` package (Swagger UI 5, which reads OpenAPI 3.1,
and ReDoc 2) and start Swagger UI from ``static/js/api-docs.js``. URLs carry the ASGI ``root_path``,
so the pages work behind a reverse proxy that serves the app under a prefix.

No OAuth2 redirect page: the API declares no security scheme, so Swagger UI never needs one.
"""

from __future__ import annotations

from functools import cache
from html import escape
from pathlib import Path

import fastapi_offline
from fastapi import APIRouter, Request
from fastapi.responses import FileResponse, HTMLResponse, Response

ASSETS_DIR = Path(fastapi_offline.__file__).parent / "static"
"""Swagger UI's bundle and stylesheet and ReDoc's standalone bundle, served under /vendor/."""
VENDOR_CACHE = "public, max-age=604800"
"""The assets change only with the installed package: browsers may keep them a week."""

router = APIRouter(include_in_schema=False)

_SWAGGER_PAGE = """<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{title} - Swagger UI</title>
<link rel="icon" href="{root}/favicon.svg" type="image/svg+xml">
<link rel="stylesheet" href="{root}/vendor/swagger-ui.css">
</head>
<body>
<div id="swagger-ui" data-openapi-url="{root}/openapi.json"></div>
<script src="{root}/vendor/swagger-ui-bundle.js"></script>
<script src="{root}/js/api-docs.js"></script>
</body>
</html>
"""

# ReDoc's standalone bundle starts itself on the <redoc> element: no script of ours is needed.
# Without the google-fonts link FastAPI's page has, ReDoc falls back to the system fonts.
_REDOC_PAGE = """<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{title} - ReDoc</title>
<link rel="icon" href="{root}/favicon.svg" type="image/svg+xml">
<style>body {{ margin: 0; }}</style>
</head>
<body>
<redoc spec-url="{root}/openapi.json"></redoc>
<script src="{root}/vendor/redoc.standalone.js"></script>
</body>
</html>
"""


def _page(template: str, request: Request) -> HTMLResponse:
    root = request.scope.get("root_path", "").rstrip("/")
    return HTMLResponse(template.format(title=escape(request.app.title), root=escape(root, quote=True)))


@router.get("/docs")
async def swagger_ui(request: Request) -> HTMLResponse:
    return _page(_SWAGGER_PAGE, request)


@router.get("/redoc")
async def redoc(request: Request) -> HTMLResponse:
    return _page(_REDOC_PAGE, request)


REDOC_LOGO_URL = b"https://cdn.redoc.ly/redoc/logo-mini.svg"
"""The one outside URL ReDoc 2 loads: the logo beside "API docs by Redocly" at the foot of its menu."""


@cache
def _redoc_bundle() -> bytes:
    # ReDoc has no option to leave the logo out. An image that fails to load is removed by ReDoc
    # itself (its onError handler), so an empty data: URL drops the logo with no request and no
    # CSP violation; the link's text stays.
    return (ASSETS_DIR / "redoc.standalone.js").read_bytes().replace(REDOC_LOGO_URL, b"data:,")


def _asset(name: str, media_type: str) -> FileResponse:
    return FileResponse(ASSETS_DIR / name, media_type=media_type, headers={"Cache-Control": VENDOR_CACHE})


@router.get("/vendor/swagger-ui-bundle.js")
async def swagger_ui_js() -> FileResponse:
    return _asset("swagger-ui-bundle.js", "text/javascript")


@router.get("/vendor/swagger-ui.css")
async def swagger_ui_css() -> FileResponse:
    return _asset("swagger-ui.css", "text/css")


@router.get("/vendor/redoc.standalone.js")
async def redoc_js() -> Response:
    return Response(_redoc_bundle(), media_type="text/javascript", headers={"Cache-Control": VENDOR_CACHE})
