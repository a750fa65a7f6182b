"""Studies as job resources: POST /api/v1/studies starts one, GET follows it (status, progress, the engine,
the result when done), DELETE cancels it. Kinds (:mod:`bifac3_model.studies`): ``tolerance`` (Monte
Carlo over manufacturing tolerances and the identified parameters' uncertainty), ``sensitivity``
(Sobol indices, Morris screening), ``pareto`` (NSGA-II over the design variables), ``valves`` (the
smallest port conductances meeting target t99s). Where they run: this server's threads, or the Dask
cluster of ``BIFAC3_DASK_SCHEDULER``. A study given a ``design_id`` stores its result with that design.
What each does is :mod:`app.services.studies`'."""

from __future__ import annotations

from fastapi import HTTPException, Request, Response

from ..answers import study_job_out
from ..deps import PrincipalDep, RunnerDep, SettingsDep, StoreDep, located, stopped_or_deleted
from ..routing import APIRouter
from ..schemas import ErrorResponse, StudyIn, StudyJobOut
from ..services.jobs import cancel_or_delete, job_of_kind
from ..services.studies import KIND, configured_engine, plan, submit_study
from ..store import NotFound

router = APIRouter(prefix="/api/v1/studies", tags=["studies"],
                   responses={404: {"model": ErrorResponse}, 422: {"model": ErrorResponse}})


@router.post("", response_model=StudyJobOut, status_code=202, summary="Start a study as a job",
             responses={503: {"model": ErrorResponse}})
def start_study(body: StudyIn, request: Request, response: Response, store: StoreDep, runner: RunnerDep,
                principal: PrincipalDep, settings: SettingsDep):
    """Checks the input at once (a 422 names the field), then runs the study in the background, on this
    server or on the Dask cluster it is configured with. Follow it with `GET /api/v1/studies/{id}`: status,
    progress 0-1, the engine and, once done, the result; stop it with `DELETE`. With a `design_id`, the
    result is also stored with that design."""
    work = plan(body)
    if body.design_id is not None:
        try:
            store.get_design(body.design_id)  # 404 now, not after the study
        except NotFound:
            raise HTTPException(404, detail=[{"loc": ["body", "design_id"], "type": "not_found", "msg": (
                f"`design_id` {body.design_id!r}: no design of yours has this id (POST /api/v1/designs)")}]) from None
    row = submit_study(runner, store, principal.name, body, work, scheduler=settings.dask_scheduler,
                       max_design_bytes=settings.max_design_bytes)
    engine = configured_engine(settings.dask_scheduler)
    return study_job_out(located(request, response, "/api/v1/studies", row), engine, body.kind)


@router.get("/{study_id}", response_model=StudyJobOut, summary="One study: status, progress, the result when done")
def get_study(study_id: str, store: StoreDep, settings: SettingsDep) -> StudyJobOut:
    return study_job_out(job_of_kind(store, study_id, KIND, "study"), configured_engine(settings.dask_scheduler))


@router.delete("/{study_id}", summary="Cancel a queued or running study (its cluster tasks too); delete a finished "
               "one", responses={202: {"model": StudyJobOut, "description": "Cancelling: it stops within a second"},
                                 204: {"description": "Deleted"}})
def delete_study(study_id: str, response: Response, store: StoreDep, runner: RunnerDep, settings: SettingsDep):
    row = job_of_kind(store, study_id, KIND, "study", with_result=False)
    engine = configured_engine(settings.dask_scheduler)
    return stopped_or_deleted(cancel_or_delete(store, runner, row), response, lambda r: study_job_out(r, engine))
