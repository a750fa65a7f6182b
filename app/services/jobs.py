"""Jobs: work submitted to this worker's runner, found by id and kind, stopped or deleted."""

from __future__ import annotations

from collections.abc import Callable

from ..jobs import ACTIVE, JobRunner, public_status
from ..store import NotFound


def submit(runner: JobRunner, kind: str, work: Callable, owner: str | None) -> dict:
    """Start ``work(progress) -> result dict`` as a job of ``kind`` for ``owner``: its row.
    :class:`app.jobs.Busy` when the worker's queue is full."""
    return runner.submit(kind, work, owner=owner)


def job_of_kind(store, job_id: str, kind: str, what: str, with_result: bool = True) -> dict:
    """The row of job ``job_id`` if it is of ``kind`` (a loop, a study: their own resources); else
    NotFound naming ``what``."""
    try:
        row = store.get_job(job_id, with_result=with_result)
    except NotFound:
        raise NotFound(job_id, what) from None
    if row["kind"] != kind and not row["kind"].startswith(f"{kind}:"):  # a study's: study:<its kind>
        raise NotFound(job_id, what)
    return row


def cancel_or_delete(store, runner: JobRunner, row: dict) -> dict | None:
    """An active job is asked to stop (its row, now cancelling); a finished one is deleted (None)."""
    if row["status"] in ACTIVE and public_status(row) != "interrupted":
        return runner.cancel(row["id"])
    store.delete_job(row["id"])
    return None
