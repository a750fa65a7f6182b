"""Pagination of every list: ``limit`` rows (1-500, 100 by default) after ``cursor``; a full page
says where the next one starts in ``X-Next-Cursor`` and a ``Link: <...>; rel="next"`` header (the
body is the plain list, with no envelope)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated

from fastapi import Depends, HTTPException, Query, Request, Response

from .store import BadCursor, next_cursor

MAX_LIMIT = 500


@dataclass(frozen=True)
class Page:
    limit: int
    cursor: str | None


def page_params(limit: int = Query(100, ge=1, le=MAX_LIMIT, description="Rows per page"),
                cursor: str | None = Query(None, max_length=400, description="Where the page starts: the "
                                           "X-Next-Cursor of the page before")) -> Page:
    return Page(limit, cursor)


PageParams = Annotated[Page, Depends(page_params)]
"""A list route's ``page`` parameter."""


def listed(fetch, page: Page, request: Request, response: Response, sort_key: str) -> list[dict]:
    """The rows ``fetch(limit=, cursor=)`` gives for ``page``, with the next page's headers when
    this one is full; a cursor no page gave is 422 naming it."""
    try:
        rows = fetch(limit=page.limit, cursor=page.cursor)
    except BadCursor as exc:
        raise HTTPException(422, detail=[{"loc": ["query", "cursor"], "msg": str(exc), "type": "value_error"}]) \
            from None
    if len(rows) == page.limit:
        nxt = next_cursor(rows[-1], sort_key)
        response.headers["X-Next-Cursor"] = nxt
        url = request.url.include_query_params(cursor=nxt, limit=page.limit)
        response.headers["Link"] = f'<{url}>; rel="next"'
    return rows
