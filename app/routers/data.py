"""Measured data: datasets (CSV upload), fits, the measured-data loop and supply identification."""

from __future__ import annotations

from typing import Annotated

import numpy as np
from fastapi import Depends, Query, Request, Response
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import HTMLResponse, JSONResponse

import bifac3_model as bm
from bifac3_model.identification.static_loop import fit
from bifac3_model.identification.static_loop.fit import fit_sequential
from bifac3_model.identification.static_loop.run import run_loop
from bifac3_model.identification.supply_times import ResponseTime, fit_supply_to_response_times, fit_supply_to_step
from bifac3_model.model.effects import DATA_DRIVEN, LIBRARY, data_driven_terms

from ..auth import check_quota, store_of
from ..csv_import import CANONICAL_HEADER, MAX_BYTES, CsvError, parse_csv
from ..limits import heavy_work, read_bounded
from ..pages import PageParams, listed
from ..report import fit_dict, report_dict, report_html
from ..routing import APIRouter
from ..schemas import (
    DatasetKind,
    DatasetOut,
    DatasetSummary,
    ErrorResponse,
    FitIn,
    FitOut,
    LoopIn,
    LoopOut,
    MeasuredIn,
    SupplyFitIn,
    SupplyFitOut,
    Text,
)
from ..store import NotFound
from ..units import UNITS

router = APIRouter(prefix="/api/v1", tags=["measured data"], responses={422: {"model": ErrorResponse}})


def _kind(d: bm.Dataset | bm.TransientDataset) -> DatasetKind:
    return "transient" if isinstance(d, bm.TransientDataset) else "static"


def _build(row: dict) -> bm.Dataset | bm.TransientDataset:
    """The library's dataset of a stored row."""
    if row["kind"] == "transient":
        return bm.TransientDataset.from_dict(row["data"])
    return bm.Dataset(**row["data"])


def _summary(d: bm.Dataset | bm.TransientDataset) -> dict:
    """What the dataset lists show of it, by kind (the fields of DatasetSummary after `kind`)."""
    if isinstance(d, bm.TransientDataset):
        runs = [d.run(i) for i in d.runs()]
        modes: dict[str, int] = {}
        for r in runs:
            modes[r.mode] = modes.get(r.mode, 0) + r.n
        return {"modes": dict(sorted(modes.items())), "n_runs": len(runs),
                "runs": [{"run": r.run, "mode": r.mode, "n_samples": r.n, "duration": r.duration} for r in runs]}
    modes, counts = np.unique(d.modes(), return_counts=True)
    return {"modes": {str(m): int(c) for m, c in zip(modes, counts, strict=True)}, "sweeps": int(d.sweeps().max() + 1)}


def _stored_summary(store, row: dict) -> dict:
    """The row's summary; computed again (and kept) for a dataset stored before summaries were."""
    if row["summary"] is not None:
        return row["summary"]
    full = row if "data" in row else store.get_dataset(row["id"])
    summary = _summary(_build(full))
    store.set_dataset_summary(row["id"], summary)
    return summary


def _store_upload(store, name: str, body: bytes):
    data = parse_csv(body)
    arrays, summary = data.as_dict(), _summary(data)
    return store.create_dataset(name, arrays, kind=_kind(data), summary=summary), arrays


@router.post("/datasets", response_model=DatasetOut, status_code=201, summary="Upload a CSV campaign",
             responses={413: {"model": ErrorResponse}, 507: {"model": ErrorResponse}},
             openapi_extra={"requestBody": {"required": True, "content": {"text/csv": {"schema": {"type": "string"}}}}})
async def upload(request: Request,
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
        row, arrays = await run_in_threadpool(_store_upload, store_of(request), name, body)
    except CsvError as exc:
        return _csv_error(exc)
    summary = row.pop("summary")
    return DatasetOut(**row, **summary, data=arrays)


def _csv_error(exc: CsvError):
    loc = ["body"] + ([f"line {exc.row}"] if exc.row else []) + ([exc.column] if exc.column else [])
    return JSONResponse(status_code=422, content={"detail": [{"loc": loc, "msg": str(exc), "type": "csv_error"}]})


@router.get("/datasets", response_model=list[DatasetSummary], summary="Stored datasets")
def list_datasets(request: Request, response: Response, page: PageParams) -> list[DatasetSummary]:
    """Newest first: kind, samples and a summary that fits the kind (static: samples per mode and
    sweeps; transient: runs, each with its mode, samples and duration). A page of `limit`; a full
    page gives the next one's `cursor` in `X-Next-Cursor` and `Link`."""
    store, out = store_of(request), []
    for row in listed(store.list_datasets, page, request, response, "created_at"):
        try:
            summary = _stored_summary(store, row)
        except NotFound:  # deleted since it was listed
            continue
        out.append(DatasetSummary(**({k: v for k, v in row.items() if k != "summary"} | summary)))
    return out


@router.get("/datasets/{dataset_id}", response_model=DatasetOut, summary="One dataset, SI arrays",
            responses={404: {"model": ErrorResponse}})
def get_dataset(dataset_id: str, request: Request) -> DatasetOut:
    store = store_of(request)
    d = store.get_dataset(dataset_id)
    return DatasetOut(**({k: v for k, v in d.items() if k != "summary"} | _stored_summary(store, d)))


@router.delete("/datasets/{dataset_id}", status_code=204, summary="Delete a dataset",
               responses={404: {"model": ErrorResponse}})
def delete_dataset(dataset_id: str, request: Request) -> Response:
    store_of(request).delete_dataset(dataset_id)
    return Response(status_code=204)


def _dataset(body: MeasuredIn, request: Request, field: str = "dataset_id") -> bm.Dataset:
    """The static campaign of ``field`` (a stored dataset's id), or the inline data."""
    key = getattr(body, field)
    if key is None:
        return body.data.build()
    row = store_of(request).get_dataset(key)
    if row["kind"] != "static":
        runs = (row["summary"] or {}).get("n_runs")
        raise bm.InvalidInputError(field, f"= {key!r} is a transient dataset (recorded supply transients"
                                          + (f", {runs} runs" if runs else "") + "): the fit and the measured-data "
                                          f"loop need a static campaign (CSV header {CANONICAL_HEADER})")
    return _build(row)


@router.post("/identified/fit", response_model=FitOut, summary="Fit the identified parameters to data",
             responses={404: {"model": ErrorResponse}})
def fit_data(body: FitIn, request: Request, _slot: None = Depends(heavy_work)) -> FitOut:
    """Bounded nonlinear least squares of (k, c_m, c_e, c_c) with standard errors, correlation and
    identifiability warnings; or the paper's sequential procedure."""
    data, g = _dataset(body, request), body.geometry.build()
    f = fit_sequential(data, g) if body.method == "sequential" else fit(data, g)
    return FitOut(**fit_dict(f))


def loop_inputs(body: LoopIn, request: Request):
    """The loop's campaign, held-out campaign (or None) and geometry."""
    data, g = _dataset(body, request), body.geometry.build()
    heldout = _dataset(body, request, "heldout_dataset_id") if body.heldout_dataset_id else None
    return data, heldout, g


LOOP_BUDGET = {"request": 300_000, "job": 4_000_000}
"""Samples x (candidate effects + 1) one loop may take: a request answered at once (about 20 000 samples
with the whole library, a few tens of seconds), a job (about 250 000 samples). The loop's cost grows
linearly with both (benchmarks/loop_scaling.py)."""


def check_loop_budget(data: bm.Dataset, candidates, where: str) -> None:
    """A 422 naming `data` when the loop would cost more than its budget."""
    m = len(candidates) if candidates else len(LIBRARY)
    cost = data.n * (m + 1)
    if cost > LOOP_BUDGET[where]:
        hint = ("; or run it as a job, POST /api/v1/loops, which may take "
                f"{LOOP_BUDGET['job'] // (m + 1)} samples") if where == "request" else ""
        raise bm.InvalidInputError("data", f"has {data.n} samples for {m} candidate effects: {data.n} x {m + 1} = "
                                   f"{cost} is more than the {LOOP_BUDGET[where]} one loop "
                                   f"{'request ' if where == 'request' else ''}may compute (the cost grows with "
                                   f"both): send at most {LOOP_BUDGET[where] // (m + 1)} samples, or fewer "
                                   f"`candidates`{hint}")


@router.post("/identified/loop", response_model=LoopOut, summary="The measured-data loop",
             responses={404: {"model": ErrorResponse}, 200: {"content": {"text/html": {}}}})
def loop(body: LoopIn, request: Request, format: str = Query("json", pattern="^(json|html)$"),
         _slot: None = Depends(heavy_work)):
    """Fit, residual diagnostics, trace to a missing effect, add it, repeat; report the error before
    and after on training and held-out data. `format=html` returns the readable report page."""
    data, heldout, g = loop_inputs(body, request)
    check_loop_budget(data, body.candidates, "request")
    rep = run_loop(data, g, heldout=heldout, candidates=body.candidates, alpha=body.alpha)
    if format == "html":
        return HTMLResponse(report_html(rep),
                            headers={"Content-Disposition": 'attachment; filename="loop-report.html"'})
    return LoopOut(**report_dict(rep))


@router.post("/identified/supply-fit", response_model=SupplyFitOut, summary="Identify the supply parameters")
def supply_fit(body: SupplyFitIn, _slot: None = Depends(heavy_work)) -> SupplyFitOut:
    """From measured response times (t99), or from a measured isometric step response."""
    g, k, s = body.parts()
    if body.response_times is not None:
        tests = [ResponseTime(r.mode, r.supply_pressure, r.L, r.t99) for r in body.response_times]
        try:
            f = fit_supply_to_response_times(g, k, tests, fixed={"critical_pressure_ratio": 0.5,
                                                                 "polytropic_index": 1.4, "subsonic_index": 0.5}
                                             if len(tests) < 7 else None)
        except bm.InvalidInputError as exc:  # the library's names for the API's fields
            if exc.argument in ("tests", "L"):
                raise bm.InvalidInputError("response_times" if exc.argument == "tests" else "response_times.L",
                                           exc.reason.replace("tests", "response times")) from None
            raise
        return SupplyFitOut(supply=f.supply.as_dict(), free=list(f.free), relative_error=f.relative_error.tolist(),
                            message=f.message)
    st = body.step
    f = fit_supply_to_step(g, k, mode=st.mode, supply_pressure=st.supply_pressure, L=st.L, t=st.t, p_c=st.p_c,
                           p_i=st.p_i, p_e=st.p_e, initial=s)
    return SupplyFitOut(supply=f.supply.as_dict(), free=list(f.free), rmse_pressure=f.rms_pressure,
                        message=f.message)


@router.get("/effects", summary="The candidate effects of the measured-data loop")
async def effects() -> dict:
    out = {name: {"stage": e.stage, "kind": e.kind, "params": dict(zip(e.params, e.units, strict=True)),
                  "description": e.description} for name, e in LIBRARY.items()}
    out[DATA_DRIVEN] = {"stage": "force", "kind": "data-driven", "params": {t: "N" for t in data_driven_terms()},
                        "description": "Generic correction, sum of selected terms; u = (L/L_f - 0.8)/0.2, "
                                       "q = p / 100 kPa. Used when no physical effect explains the residual."}
    return out


@router.get("/units", summary="Unit conversion table used by the CSV import, the CLI and the dashboard")
async def units() -> dict[str, dict[str, float]]:
    """quantity -> unit -> factor to SI (value_SI = value * factor)."""
    return UNITS
