"""Jobs: long work started by a POST of /api/v1/jobs/..., followed and cancelled here."""

from __future__ import annotations

from fastapi import Request, Response
from fastapi.responses import JSONResponse

from ..auth import principal_of, store_of
from ..jobs import ACTIVE, LOST, Busy, public_status
from ..pages import PageParams, listed
from ..routing import APIRouter
from ..schemas import ErrorResponse, JobOut
from ..store import NotFound

router = APIRouter(prefix="/api/v1/jobs", tags=["jobs"], responses={404: {"model": ErrorResponse}})


def job_state(row: dict) -> dict:
    """The fields of :class:`~app.schemas.JobState` from a job's row."""
    status = public_status(row)
    message = row["message"] if status == row["status"] else f"{LOST} (last news: {row['message']})"
    return {"id": row["id"], "status": status, "progress": row["fraction"], "message": message,
            "cancel_requested": row["cancel"], "created_at": row["created_at"], "updated_at": row["updated_at"],
            "error": row.get("error")}


def job_out(row: dict) -> JobOut:
    return JobOut(**job_state(row), kind=row["kind"], result=row.get("result"))


def submit_job(request: Request, response: Response, kind: str, work, path: str, out):
    """Start ``work(progress)`` as a job of ``kind`` for the caller: ``out`` of its row, with its ``Location``
    (``path``/{id}); a 503 with ``Retry-After`` when the worker's queue is full."""
    try:
        row = request.app.state.jobs.submit(kind, work, owner=principal_of(request).name)
    except Busy as exc:
        return JSONResponse(status_code=503, headers={"Retry-After": "10"},
                            content={"detail": [{"loc": [], "msg": f"{exc}; retry later", "type": "busy"}]})
    response.headers["Location"] = f"{request.scope.get('root_path', '')}{path}/{row['id']}"
    return out(row)


def job_row(request: Request, job_id: str, kind: str, what: str, with_result: bool = True) -> dict:
    """The row of job ``job_id`` if it is of ``kind`` (a loop, a study: their own resources); else 404
    naming ``what``."""
    try:
        row = store_of(request).get_job(job_id, with_result=with_result)
    except NotFound:
        raise NotFound(job_id, what) from None
    if row["kind"] != kind and not row["kind"].startswith(f"{kind}:"):  # a study's: study:<its kind>
        raise NotFound(job_id, what)
    return row


def cancel_or_delete(row: dict, request: Request, response: Response, out):
    """DELETE of a job: an active one is asked to stop (202 with ``out`` of its row), a finished one
    is deleted (204)."""
    if row["status"] in ACTIVE and public_status(row) != "interrupted":
        response.status_code = 202
        return out(request.app.state.jobs.cancel(row["id"]))
    store_of(request).delete_job(row["id"])
    return Response(status_code=204)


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
    return cancel_or_delete(store_of(request).get_job(job_id, with_result=False), request, response, job_out)
