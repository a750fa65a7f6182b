"""Saved designs: create, list, get, update, delete, export and import as JSON."""

from __future__ import annotations

from datetime import UTC, datetime

from fastapi import APIRouter, Request, Response

from ..schemas import DesignExport, DesignIn, DesignOut, DesignSummary, DesignUpdate, ErrorResponse

router = APIRouter(prefix="/api/v1/designs", tags=["designs"],
                   responses={404: {"model": ErrorResponse}, 422: {"model": ErrorResponse}})


def _store(request: Request):
    return request.app.state.store


@router.post("", response_model=DesignOut, status_code=201, summary="Save a new design")
def create(body: DesignIn, request: Request) -> DesignOut:
    return DesignOut(**_store(request).create_design(body.name, body.content.model_dump(mode="json")))


@router.get("", response_model=list[DesignSummary], summary="List saved designs, newest first")
def list_designs(request: Request) -> list[DesignSummary]:
    return [DesignSummary(**d) for d in _store(request).list_designs()]


@router.get("/{design_id}", response_model=DesignOut, summary="One design")
def get(design_id: str, request: Request) -> DesignOut:
    return DesignOut(**_store(request).get_design(design_id))


@router.put("/{design_id}", response_model=DesignOut, summary="Replace a design (rename, edit)",
            responses={409: {"model": ErrorResponse}})
def put(design_id: str, body: DesignUpdate, request: Request) -> DesignOut:
    """Give `version` (from the last GET) to be told (409) if someone changed it meanwhile."""
    return DesignOut(**_store(request).update_design(design_id, body.name, body.content.model_dump(mode="json"),
                                                     body.version))


@router.delete("/{design_id}", status_code=204, summary="Delete a design")
def delete(design_id: str, request: Request) -> Response:
    _store(request).delete_design(design_id)
    return Response(status_code=204)


@router.get("/{design_id}/export", response_model=DesignExport, summary="Export a design as JSON")
def export(design_id: str, request: Request) -> Response:
    d = _store(request).get_design(design_id)
    doc = DesignExport(name=d["name"], content=d["content"], exported_at=datetime.now(UTC).isoformat())
    filename = "".join(c if c.isalnum() or c in "-_" else "_" for c in d["name"])[:80] or "design"
    return Response(doc.model_dump_json(indent=2), media_type="application/json",
                    headers={"Content-Disposition": f'attachment; filename="{filename}.bifac3.json"'})


@router.post("/import", response_model=DesignOut, status_code=201, summary="Import an exported design")
def import_design(body: DesignExport, request: Request) -> DesignOut:
    return DesignOut(**_store(request).create_design(body.name, body.content.model_dump(mode="json")))
