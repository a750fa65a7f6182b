"""The measured-data loop as a job resource: POST /api/v1/loops starts it, GET follows it (status,
progress, the report when done), DELETE cancels it. For large campaigns; POST
/api/v1/identified/loop answers small ones at once."""

from __future__ import annotations

from fastapi import Request, Response

from bifac3_model.identification.static_loop.run import run_loop

from ..report import report_dict
from ..routing import APIRouter
from ..schemas import ErrorResponse, LoopIn, LoopJobOut
from .data import check_loop_budget, loop_inputs
from .jobs import cancel_or_delete, job_row, job_state, submit_job

router = APIRouter(prefix="/api/v1/loops", tags=["measured data"],
                   responses={404: {"model": ErrorResponse}, 422: {"model": ErrorResponse}})
KIND = "loop"


def loop_job_out(row: dict) -> LoopJobOut:
    return LoopJobOut(**job_state(row), report=row.get("result"))


@router.post("", response_model=LoopJobOut, status_code=202, summary="Start the measured-data loop as a job",
             responses={503: {"model": ErrorResponse}})
def start_loop(body: LoopIn, request: Request, response: Response):
    """Checks the input at once (a 422 names the field, as `POST /api/v1/identified/loop`, with a larger
    budget), then runs the loop in the background. Follow it with `GET /api/v1/loops/{id}`: status,
    progress 0-1 and, once done, the report; stop it with `DELETE /api/v1/loops/{id}`."""
    data, heldout, geometry = loop_inputs(body, request)
    check_loop_budget(data, body.candidates, "job")

    def work(progress):
        rep = run_loop(data, geometry, heldout=heldout, candidates=body.candidates, alpha=body.alpha,
                       progress=progress)
        return report_dict(rep)

    return submit_job(request, response, KIND, work, "/api/v1/loops", loop_job_out)


@router.get("/{loop_id}", response_model=LoopJobOut, summary="One loop: status, progress, the report when done")
def get_loop(loop_id: str, request: Request) -> LoopJobOut:
    return loop_job_out(job_row(request, loop_id, KIND, "loop"))


@router.delete("/{loop_id}", summary="Cancel a queued or running loop; delete a finished one",
               responses={202: {"model": LoopJobOut, "description": "Cancelling: it stops within a second"},
                          204: {"description": "Deleted"}})
def delete_loop(loop_id: str, request: Request, response: Response):
    return cancel_or_delete(job_row(request, loop_id, KIND, "loop", with_result=False), request, response, loop_job_out)
