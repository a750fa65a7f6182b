"""The supply side measured: the named supply-side effects and the supply loop (at once, or as a job)."""

from __future__ import annotations

from fastapi import Depends, Request, Response

from ..answers import job_out, supply_effects_catalogue
from ..deps import PrincipalDep, RunnerDep, StoreDep, located
from ..limits import heavy_work
from ..routing import APIRouter
from ..schemas import ErrorResponse, JobOut, SupplyLoopIn, SupplyLoopOut
from ..services.jobs import submit
from ..services.supply import supply_loop_work

router = APIRouter(prefix="/api/v1", tags=["measured data"], responses={422: {"model": ErrorResponse}})


@router.get("/supply/effects", summary="The named supply-side effects")
async def supply_effects() -> dict:
    """Each effect's parameters with their SI units and plausible ranges, and its physical story;
    `supply_effects` of /identified/step, /simulate and /replay take them by name."""
    return supply_effects_catalogue()


@router.post("/supply/loop", response_model=SupplyLoopOut, summary="The supply loop on recorded transients",
             responses={404: {"model": ErrorResponse}})
def supply_loop(body: SupplyLoopIn, store: StoreDep, _slot: None = Depends(heavy_work)) -> SupplyLoopOut:
    """Fit the supply side (conductances, b) to recorded transients, find which named supply effect
    the residual needs (score tests, held-out runs), add it, repeat; a labelled data-driven
    correction for what none explains. Pressures RMSE in Pa over the three chambers, forces apart.
    Takes tens of seconds to minutes: `POST /api/v1/jobs/supply-loop` runs it as a job."""
    return SupplyLoopOut(**supply_loop_work(store, body)())


@router.post("/jobs/supply-loop", response_model=JobOut, status_code=202, summary="The supply loop, as a job",
             responses={404: {"model": ErrorResponse}, 503: {"model": ErrorResponse}})
def supply_loop_job(body: SupplyLoopIn, request: Request, response: Response, store: StoreDep, runner: RunnerDep,
                    principal: PrincipalDep):
    """Checks the input at once (422 as `POST /api/v1/supply/loop`), then runs the loop in the
    background; follow it with `GET /api/v1/jobs/{id}` (its `result` is the loop's report), stop it
    with `DELETE /api/v1/jobs/{id}`."""
    row = submit(runner, "supply_loop", supply_loop_work(store, body), principal.name)
    return job_out(located(request, response, "/api/v1/jobs", row))
