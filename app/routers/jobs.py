"""Jobs: long work started by a POST of /api/v1/jobs/..., followed and cancelled here."""

from __future__ import annotations

from fastapi import Request, Response

from ..answers import job_out
from ..deps import RunnerDep, StoreDep, stopped_or_deleted
from ..pages import PageParams, listed
from ..routing import APIRouter
from ..schemas import ErrorResponse, JobOut
from ..services.jobs import cancel_or_delete

router = APIRouter(prefix="/api/v1/jobs", tags=["jobs"], responses={404: {"model": ErrorResponse}})


@router.get("", response_model=list[JobOut], summary="Jobs, newest first (without their results)")
def list_jobs(request: Request, response: Response, page: PageParams, store: StoreDep) -> list[JobOut]:
    """A page of `limit` jobs; a full page gives the next one's `cursor` in `X-Next-Cursor` and `Link`."""
    return [job_out(r) for r in listed(store.list_jobs, page, request, response, "created_at")]


@router.get("/{job_id}", response_model=JobOut, summary="One job: status, progress, and its result once done")
def get_job(job_id: str, store: StoreDep) -> JobOut:
    return job_out(store.get_job(job_id))


@router.delete("/{job_id}", summary="Cancel a queued or running job; delete a finished one",
               responses={202: {"model": JobOut, "description": "Cancelling: it stops at its next progress report"},
                          204: {"description": "Deleted"}})
def delete_job(job_id: str, response: Response, store: StoreDep, runner: RunnerDep):
    row = store.get_job(job_id, with_result=False)
    return stopped_or_deleted(cancel_or_delete(store, runner, row), response, job_out)
