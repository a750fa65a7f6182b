"""Saved designs: create, list, get, update, delete, export and import as JSON; a design's summary
and its printable report."""

from __future__ import annotations

import json
from datetime import UTC, datetime

from fastapi import Depends, HTTPException, Request, Response
from fastapi.responses import HTMLResponse

from ..answers import summary_out
from ..auth import check_quota
from ..deps import SettingsDep, StoreDep
from ..design_report import content_disposition, report_html
from ..errors import COMMON_RESPONSES
from ..limits import quick_work
from ..pages import PageParams, listed
from ..routing import APIRouter
from ..schemas import DesignExport, DesignIn, DesignOut, DesignSummary, DesignSummaryOut, DesignUpdate, ErrorResponse
from ..services.designs import summarise

router = APIRouter(prefix="/api/v1/designs", tags=["designs"],
                   responses={404: {"model": ErrorResponse}, 422: {"model": ErrorResponse}})


def _content(body, request: Request, settings: SettingsDep, new: bool) -> dict:
    """The design's content as stored, refused (413) past BIFAC3_MAX_DESIGN_BYTES and (507) past the
    user's quota."""
    content = body.content.model_dump(mode="json")
    size = len(json.dumps(content))
    limit = settings.max_design_bytes
    if size > limit:
        raise HTTPException(413, detail=[{"loc": ["body", "content"], "type": "too_large",
                                          "msg": f"the design has {size} bytes; the limit is {limit}"}])
    check_quota(request, designs=1 if new else 0, new_bytes=size)
    return content


@router.post("", response_model=DesignOut, status_code=201, summary="Save a new design",
             responses={507: {"model": ErrorResponse}})
def create(body: DesignIn, request: Request, store: StoreDep, settings: SettingsDep) -> DesignOut:
    return DesignOut(**store.create_design(body.name, _content(body, request, settings, True)))


@router.get("", response_model=list[DesignSummary], summary="List saved designs, newest first")
def list_designs(request: Request, response: Response, page: PageParams, store: StoreDep) -> list[DesignSummary]:
    """A page of `limit` designs; a full page gives the next one's `cursor` in `X-Next-Cursor` and `Link`."""
    return [DesignSummary(**d) for d in listed(store.list_designs, page, request, response, "updated_at")]


@router.get("/{design_id}", response_model=DesignOut, summary="One design")
def get(design_id: str, store: StoreDep) -> DesignOut:
    return DesignOut(**store.get_design(design_id))


@router.put("/{design_id}", response_model=DesignOut, summary="Replace a design (rename, edit)",
            responses={409: {"model": ErrorResponse}})
def put(design_id: str, body: DesignUpdate, request: Request, store: StoreDep, settings: SettingsDep) -> DesignOut:
    """Give `version` (from the last GET) to be told (409) if someone changed it meanwhile."""
    return DesignOut(**store.update_design(design_id, body.name, _content(body, request, settings, False),
                                           body.version))


@router.delete("/{design_id}", status_code=204, summary="Delete a design")
def delete(design_id: str, store: StoreDep) -> Response:
    store.delete_design(design_id)
    return Response(status_code=204)


@router.get("/{design_id}/export", response_model=DesignExport, summary="Export a design as JSON")
def export(design_id: str, store: StoreDep) -> Response:
    d = store.get_design(design_id)
    doc = DesignExport(name=d["name"], content=d["content"], exported_at=datetime.now(UTC).isoformat())
    return Response(doc.model_dump_json(indent=2), media_type="application/json",
                    headers={"Content-Disposition": content_disposition(d["name"], ".bifac3.json")})


@router.post("/import", response_model=DesignOut, status_code=201, summary="Import an exported design",
             responses={507: {"model": ErrorResponse}})
def import_design(body: DesignExport, request: Request, store: StoreDep, settings: SettingsDep) -> DesignOut:
    return DesignOut(**store.create_design(body.name, _content(body, request, settings, True)))


@router.get("/{design_id}/summary", response_model=DesignSummaryOut, response_model_by_alias=True,
            summary="A design at a glance: checks, envelope, stroke, forces, response times",
            dependencies=[Depends(quick_work)])
def summary(design_id: str, store: StoreDep) -> DesignSummaryOut:
    """The saved design's geometry (`content.detailed`, else `content.identified`, else its preset's)
    checked against its requirements (`content.rapid`) with the ideal and the identified model
    (POST /detailed/check), the envelope over the working stroke, the ideal tensile stroke, the
    smallest forces at the requirement's supply pressure, and the isometric step responses of the
    three modes (identified model and supply, the prototype's where the design has none) in the
    middle of the working stroke; every validity warning, and notes on what was not computed."""
    d = store.get_design(design_id)
    return summary_out(d, *summarise(d))


_JSON_ERROR = {"application/json": {"schema": {"$ref": "#/components/schemas/ErrorResponse"}}}
HTML_PAGE_RESPONSES = {
    200: {"content": {"text/html": {}}, "description": "The page"},
    404: {"description": "No design with this id", "content": _JSON_ERROR},
    **{code: {"description": r["description"], "content": _JSON_ERROR} for code, r in COMMON_RESPONSES.items()},
}
"""The answers of a page: its errors are JSON (the `model` of the usual responses would document
them as the route's text/html)."""


@router.get("/{design_id}/report", response_class=HTMLResponse, summary="A printable report of a design (HTML)",
            responses=HTML_PAGE_RESPONSES, dependencies=[Depends(quick_work)])
def report(design_id: str, request: Request, store: StoreDep) -> HTMLResponse:
    """One page with the design's requirements and their check (ideal, identified with the response
    time), geometry, envelope, stroke, forces, t99, warnings, notes, the characteristic and
    step-response plots, and the exported JSON to reproduce it; print it (A4) to get a PDF."""
    d = store.get_design(design_id)
    return HTMLResponse(report_html(d, root_path=request.scope.get("root_path", "")))
