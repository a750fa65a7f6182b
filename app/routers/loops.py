"""The measured-data loop as a job resource: POST /api/v1/loops starts it, GET follows it (status,
progress, the report when done), DELETE cancels it. For large campaigns; POST
/api/v1/identified/loop answers small ones at once."""

from __future__ import annotations

from fastapi import Request, Response

from ..answers import loop_job_out
from ..deps import PrincipalDep, RunnerDep, StoreDep, located, stopped_or_deleted
from ..routing import APIRouter
from ..schemas import ErrorResponse, LoopIn, LoopJobOut
from ..services.jobs import cancel_or_delete, job_of_kind, submit
from ..services.measured import loop_work

router = APIRouter(prefix="/api/v1/loops", tags=["measured data"],
                   responses={404: {"model": ErrorResponse}, 422: {"model": ErrorResponse}})
KIND = "loop"


@router.post("", response_model=LoopJobOut, status_code=202, summary="Start the measured-data loop as a job",
             responses={503: {"model": ErrorResponse}})
def start_loop(body: LoopIn, request: Request, response: Response, store: StoreDep, runner: RunnerDep,
               principal: PrincipalDep):
    """Checks the input at once (a 422 names the field, as `POST /api/v1/identified/loop`, with a larger
    budget), then runs the loop in the background. Follow it with `GET /api/v1/loops/{id}`: status,
    progress 0-1 and, once done, the report; stop it with `DELETE /api/v1/loops/{id}`."""
    row = submit(runner, KIND, loop_work(store, body), principal.name)
    return loop_job_out(located(request, response, "/api/v1/loops", row))


@router.get("/{loop_id}", response_model=LoopJobOut, summary="One loop: status, progress, the report when done")
def get_loop(loop_id: str, store: StoreDep) -> LoopJobOut:
    return loop_job_out(job_of_kind(store, loop_id, KIND, "loop"))


@router.delete("/{loop_id}", summary="Cancel a queued or running loop; delete a finished one",
               responses={202: {"model": LoopJobOut, "description": "Cancelling: it stops within a second"},
                          204: {"description": "Deleted"}})
def delete_loop(loop_id: str, response: Response, store: StoreDep, runner: RunnerDep):
    row = job_of_kind(store, loop_id, KIND, "loop", with_result=False)
    return stopped_or_deleted(cancel_or_delete(store, runner, row), response, loop_job_out)
