"""The supply side measured: the named supply-side effects and the supply loop (at once, or as a job)."""

from __future__ import annotations

from fastapi import Depends, Request, Response

import bifac3_model as bm
from bifac3_model.identification.supply_loop.run import run_supply_loop, split_runs
from bifac3_model.presets import PROTOTYPE
from bifac3_model.supply.effects import SUPPLY_LIBRARY

from ..auth import store_of
from ..limits import heavy_work
from ..report import supply_report_dict
from ..routing import APIRouter
from ..schemas import ErrorResponse, JobOut, SupplyLoopIn, SupplyLoopOut
from .jobs import job_out, submit_job

router = APIRouter(prefix="/api/v1", tags=["measured data"], responses={422: {"model": ErrorResponse}})


@router.get("/supply/effects", summary="The named supply-side effects")
async def supply_effects() -> dict:
    """Each effect's parameters with their SI units and plausible ranges, and its physical story;
    `supply_effects` of /identified/step, /simulate and /replay take them by name."""
    return {name: {"params": dict(zip(s.params, s.units, strict=True)),
                   "ranges": {p: list(b) for p, b in zip(s.params, s.bounds, strict=True)},
                   "description": s.description} for name, s in SUPPLY_LIBRARY.items()}


def _prepared(body: SupplyLoopIn, request: Request):
    """Everything the loop needs, checked before any work starts: the work itself, as a function of
    a progress callable."""
    if body.dataset_id is not None:
        row = store_of(request).get_dataset(body.dataset_id)
        if row["kind"] != "transient":
            raise bm.InvalidInputError("dataset_id", f"= {body.dataset_id!r} is a static campaign: the supply loop "
                                       "needs recorded transients (CSV header run,t_s,L_mm,p_c_kPa,p_i_kPa,p_e_kPa,"
                                       "F_N,ps_c_kPa,ps_i_kPa,ps_e_kPa)")
        data = bm.TransientDataset.from_dict(row["data"])
    else:
        data = body.data.build()
    g = body.geometry.build()
    split_runs(data, body.heldout_runs, g)  # refuses an unusable split, run or geometry now, not in a job
    identified = body.identified.build() if body.identified else PROTOTYPE.identified
    supply = body.supply.build() if body.supply else PROTOTYPE.supply

    def work(progress=None) -> dict:
        rep = run_supply_loop(data, g, supply, identified, heldout_runs=body.heldout_runs, candidates=body.candidates,
                              alpha=body.alpha, progress=progress)
        return supply_report_dict(rep)

    return work


@router.post("/supply/loop", response_model=SupplyLoopOut, summary="The supply loop on recorded transients",
             responses={404: {"model": ErrorResponse}})
def supply_loop(body: SupplyLoopIn, request: Request, _slot: None = Depends(heavy_work)) -> SupplyLoopOut:
    """Fit the supply side (conductances, b) to recorded transients, find which named supply effect
    the residual needs (score tests, held-out runs), add it, repeat; a labelled data-driven
    correction for what none explains. Pressures RMSE in Pa over the three chambers, forces apart.
    Takes tens of seconds to minutes: `POST /api/v1/jobs/supply-loop` runs it as a job."""
    return SupplyLoopOut(**_prepared(body, request)())


@router.post("/jobs/supply-loop", response_model=JobOut, status_code=202, summary="The supply loop, as a job",
             responses={404: {"model": ErrorResponse}, 503: {"model": ErrorResponse}})
def supply_loop_job(body: SupplyLoopIn, request: Request, response: Response):
    """Checks the input at once (422 as `POST /api/v1/supply/loop`), then runs the loop in the
    background; follow it with `GET /api/v1/jobs/{id}` (its `result` is the loop's report), stop it
    with `DELETE /api/v1/jobs/{id}`."""
    return submit_job(request, response, "supply_loop", _prepared(body, request), "/api/v1/jobs", job_out)
