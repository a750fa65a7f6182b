"""Jobs: long work started by a POST of /api/v1/jobs/..., followed and cancelled here."""

from __future__ import annotations

from fastapi import APIRouter, Request, Response

from ..auth import store_of
from ..jobs import ACTIVE, public_status
from ..pages import PageParams, listed
from ..schemas import ErrorResponse, JobOut

router = APIRouter(prefix="/api/v1/jobs", tags=["jobs"], responses={404: {"model": ErrorResponse}})


def job_out(row: dict) -> JobOut:
    return JobOut(id=row["id"], kind=row["kind"], status=public_status(row), progress=row["fraction"],
                  message=row["message"], cancel_requested=row["cancel"], created_at=row["created_at"],
                  updated_at=row["updated_at"], result=row.get("result"), error=row.get("error"))


@router.get("", response_model=list[JobOut], summary="Jobs, newest first (without their results)")
def list_jobs(request: Request, response: Response, page: PageParams) -> list[JobOut]:
    """A page of `limit` jobs; a full page gives the next one's `cursor` in `X-Next-Cursor` and `Link`."""
    return [job_out(r) for r in listed(store_of(request).list_jobs, page, request, response, "created_at")]


@router.get("/{job_id}", response_model=JobOut, summary="One job: status, progress, and its result once done")
def get_job(job_id: str, request: Request) -> JobOut:
    return job_out(store_of(request).get_job(job_id))


@router.delete("/{job_id}", summary="Cancel a queued or running job; delete a finished one",
               responses={202: {"model": JobOut, "description": "Cancelling: it stops at its next progress report"},
                          204: {"description": "Deleted"}})
def delete_job(job_id: str, request: Request, response: Response):
    store = store_of(request)
    row = store.get_job(job_id, with_result=False)
    if row["status"] in ACTIVE and public_status(row) != "interrupted":
        response.status_code = 202
        return job_out(request.app.state.jobs.cancel(job_id))
    store.delete_job(job_id)
    return Response(status_code=204)
