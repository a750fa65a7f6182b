"""Measured data: datasets (CSV upload), fits, the measured-data loop and supply identification."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Query, Request, Response
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import HTMLResponse, JSONResponse

from ..answers import effects_catalogue, supply_fit_out
from ..auth import check_quota
from ..csv_import import MAX_BYTES, CsvError
from ..deps import StoreDep
from ..limits import heavy_work, read_bounded
from ..pages import PageParams, listed
from ..report import fit_dict, report_dict, report_html
from ..routing import APIRouter
from ..schemas import (
    DatasetOut,
    DatasetSummary,
    ErrorResponse,
    FitIn,
    FitOut,
    LoopIn,
    LoopOut,
    SupplyFitIn,
    SupplyFitOut,
    Text,
)
from ..services import measured
from ..services.datasets import store_upload, stored_summary
from ..store import NotFound
from ..units import UNITS

router = APIRouter(prefix="/api/v1", tags=["measured data"], responses={422: {"model": ErrorResponse}})


@router.post("/datasets", response_model=DatasetOut, status_code=201, summary="Upload a CSV campaign",
             responses={413: {"model": ErrorResponse}, 507: {"model": ErrorResponse}},
             openapi_extra={"requestBody": {"required": True, "content": {"text/csv": {"schema": {"type": "string"}}}}})
async def upload(request: Request, store: StoreDep,
                 name: Annotated[Text, Query(min_length=1, max_length=200)] = "dataset") -> DatasetOut:
    """The body is the CSV file: a static campaign (header `t_s,L_mm,p_c_kPa,p_i_kPa,p_e_kPa,F_N`), or
    recorded supply transients (header `run,t_s,L_mm,p_c_kPa,p_i_kPa,p_e_kPa,F_N,ps_c_kPa,ps_i_kPa,ps_e_kPa`:
    `run` the integer id of each sample's run, time restarting in each run, `ps_*` the supply pressure
    upstream of each port's valve); other units by suffix: see GET /api/v1/units. At most 5 MB and
    100 000 samples (20 001 per run). The whole file is checked before it is stored: an error (which
    names the line and column) stores nothing."""
    body = await read_bounded(request, MAX_BYTES)
    await run_in_threadpool(check_quota, request, datasets=1, new_bytes=len(body))
    try:  # parsing 100 000 rows is CPU work, the write waits on the disk: off the event loop
        row, arrays = await run_in_threadpool(store_upload, store, name, body)
    except CsvError as exc:
        return _csv_error(exc)
    summary = row.pop("summary")
    return DatasetOut(**row, **summary, data=arrays)


def _csv_error(exc: CsvError):
    """422 with one entry per problem of the file (each bad line, up to csv_import.MAX_LISTED), the whole
    refusal's message first when it lists several."""
    def entry(e: CsvError, msg: str) -> dict:
        loc = ["body"] + ([f"line {e.row}"] if e.row else []) + ([e.column] if e.column else [])
        return {"loc": loc, "msg": msg, "type": "csv_error"}

    detail = [entry(exc, str(exc))] + ([entry(p, str(p)) for p in exc.problems] if len(exc.problems) > 1 else [])
    return JSONResponse(status_code=422, content={"detail": detail})


@router.get("/datasets", response_model=list[DatasetSummary], summary="Stored datasets")
def list_datasets(request: Request, response: Response, page: PageParams, store: StoreDep) -> list[DatasetSummary]:
    """Newest first: kind, samples and a summary that fits the kind (static: samples per mode and
    sweeps; transient: runs, each with its mode, samples and duration). A page of `limit`; a full
    page gives the next one's `cursor` in `X-Next-Cursor` and `Link`."""
    out = []
    for row in listed(store.list_datasets, page, request, response, "created_at"):
        try:
            summary = stored_summary(store, row)
        except NotFound:  # deleted since it was listed
            continue
        out.append(DatasetSummary(**({k: v for k, v in row.items() if k != "summary"} | summary)))
    return out


@router.get("/datasets/{dataset_id}", response_model=DatasetOut, summary="One dataset, SI arrays",
            responses={404: {"model": ErrorResponse}})
def get_dataset(dataset_id: str, store: StoreDep) -> DatasetOut:
    d = store.get_dataset(dataset_id)
    return DatasetOut(**({k: v for k, v in d.items() if k != "summary"} | stored_summary(store, d)))


@router.delete("/datasets/{dataset_id}", status_code=204, summary="Delete a dataset",
               responses={404: {"model": ErrorResponse}})
def delete_dataset(dataset_id: str, store: StoreDep) -> Response:
    store.delete_dataset(dataset_id)
    return Response(status_code=204)


@router.post("/identified/fit", response_model=FitOut, summary="Fit the identified parameters to data",
             responses={404: {"model": ErrorResponse}})
def fit_data(body: FitIn, store: StoreDep, _slot: None = Depends(heavy_work)) -> FitOut:
    """Bounded nonlinear least squares of (k, c_m, c_e, c_c) with standard errors, correlation and
    identifiability warnings; or the paper's sequential procedure."""
    return FitOut(**fit_dict(measured.fit_data(store, body)))


@router.post("/identified/loop", response_model=LoopOut, summary="The measured-data loop",
             responses={404: {"model": ErrorResponse}, 200: {"content": {"text/html": {}}}})
def loop(body: LoopIn, store: StoreDep, format: str = Query("json", pattern="^(json|html)$"),
         _slot: None = Depends(heavy_work)):
    """Fit, residual diagnostics, trace to a missing effect, add it, repeat; report the error before
    and after on training and held-out data. `format=html` returns the readable report page."""
    rep = measured.loop(store, body)
    if format == "html":
        return HTMLResponse(report_html(rep),
                            headers={"Content-Disposition": 'attachment; filename="loop-report.html"'})
    return LoopOut(**report_dict(rep))


@router.post("/identified/supply-fit", response_model=SupplyFitOut, summary="Identify the supply parameters")
def supply_fit(body: SupplyFitIn, _slot: None = Depends(heavy_work)) -> SupplyFitOut:
    """From measured response times (t99), or from a measured isometric step response."""
    return supply_fit_out(measured.supply_fit(body), to_response_times=body.response_times is not None)


@router.get("/effects", summary="The candidate effects of the measured-data loop")
async def effects() -> dict:
    return effects_catalogue()


@router.get("/units", summary="Unit conversion table used by the CSV import, the CLI and the dashboard")
async def units() -> dict[str, dict[str, float]]:
    """quantity -> unit -> factor to SI (value_SI = value * factor)."""
    return UNITS
