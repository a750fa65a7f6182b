"""Long work as jobs: started by one request, followed and cancelled by others.

A job's state lives in the store (:data:`app.store.jobs`), so any worker answers for any job. Each
worker runs its own jobs in a small thread pool (``max_jobs`` at once, ``max_queued_jobs`` waiting;
more are refused with 503). The work gets a ``progress(fraction, message)`` callable: it records
the progress (at most every PROGRESS_INTERVAL) and raises :class:`JobCancelled` once the job's
cancel flag is set (``DELETE /api/v1/jobs/{id}``) or the worker is shutting down, so a cancelled
job stops at its next progress report instead of running on after its client left.

States: queued -> running -> done | failed | cancelled | interrupted. A worker keeps a heartbeat on
each of its jobs, queued or running, every HEARTBEAT_INTERVAL (a long step of the work may report no
progress for minutes); one whose heartbeat is older than STALE_AFTER has lost its worker (killed)
and is reported ``interrupted``. A worker that stops (SIGTERM) marks its jobs ``interrupted`` itself:
nobody cancelled them, they are to be run again.
"""

from __future__ import annotations

import threading
import time
import traceback
from concurrent.futures import ThreadPoolExecutor

import bifac3_model as bm
from bifac3_model.budget import Budget, budget

from .failures import failure
from .store import Store

PROGRESS_INTERVAL = 0.5
"""Seconds between two writes of a job's progress (and two reads of its cancel flag)."""
CANCEL_POLL = 0.2
"""Seconds between two reads of a running job's cancel flag by its watcher."""
JOB_SECONDS = 3600.0
"""Computing budget of one job [s]."""
HEARTBEAT_INTERVAL = 15.0
"""Seconds between two heartbeats of a worker's queued and running jobs."""
STALE_AFTER = 120.0
"""A queued or running job whose heartbeat is this old [s] has lost its worker."""
ACTIVE = ("queued", "running")


class JobCancelled(Exception):
    """Raised inside a job's work by its progress callable when the job is to stop."""


class Busy(Exception):
    """Too many jobs queued in this worker."""


class JobRunner:
    def __init__(self, store: Store, max_jobs: int = 1, max_queued: int = 4):
        self.store = store
        self.max_queued = max_queued
        self._pool = ThreadPoolExecutor(max_workers=max_jobs, thread_name_prefix="bifac3-job")
        self._stopping = threading.Event()
        self._lock = threading.Lock()
        self._pending: set[str] = set()
        self._beating: threading.Thread | None = None

    def submit(self, kind: str, work, owner: str | None = None) -> dict:
        """Start ``work(progress) -> result dict`` as a job of ``kind`` for ``owner`` (a user's name,
        None without users); its row, status queued."""
        with self._lock:
            if len(self._pending) >= self.max_queued:
                raise Busy(f"{len(self._pending)} jobs are already queued or running in this worker")
            row = self.store.create_job(kind, owner=owner)
            self._pending.add(row["id"])
            if self._beating is None:  # started with the first job: a worker that runs none has no thread
                self._beating = threading.Thread(target=self._beat, daemon=True, name="bifac3-job-heartbeat")
                self._beating.start()
        self._pool.submit(self._run, row["id"], work)
        return row

    def _beat(self) -> None:
        """The heartbeat of this worker's jobs, queued or running, until it stops."""
        while not self._stopping.wait(HEARTBEAT_INTERVAL):
            with self._lock:
                pending = list(self._pending)
            try:
                self.store.touch_jobs(pending)
            except Exception:  # noqa: BLE001 - a store hiccup: the next beat tries again, well within STALE_AFTER
                continue

    def _run(self, job_id: str, work) -> None:
        try:
            if (self._stopping.is_set() or self.store.get_job(job_id, with_result=False)["cancel"]
                    or not self.store.update_job(job_id, only_if_active=True, status="running", message="started")):
                self.store.update_job(job_id, only_if_active=True, status="cancelled", message="cancelled before "
                                      "it started")
                return
            last = [0.0]

            def progress(fraction: float, message: str) -> None:
                if self._stopping.is_set():
                    raise JobCancelled("the server is shutting down")
                now = time.monotonic()
                if now - last[0] < PROGRESS_INTERVAL:
                    return
                last[0] = now
                if self.store.get_job(job_id, with_result=False)["cancel"]:
                    raise JobCancelled("cancelled by request")
                self.store.update_job(job_id, only_if_active=True, fraction=min(max(fraction, 0.0), 1.0),
                                      message=message)

            # the work also stops inside a long computation: its budget's cancel flag is set by a watcher
            # that reads the job's cancel flag every CANCEL_POLL (the library checks it at every evaluation)
            b = Budget(JOB_SECONDS, reason="cancelled by request")
            done = threading.Event()
            watcher = threading.Thread(target=self._watch, args=(job_id, b, done), daemon=True,
                                       name=f"bifac3-job-watch-{job_id[:8]}")
            watcher.start()
            try:
                with budget(b):
                    try:
                        result = work(progress)
                    except Exception as exc:
                        if b.cancel.is_set() and not isinstance(exc, JobCancelled):
                            # stopped by its budget's cancel flag, whatever the work made of it (a fit that
                            # takes a solver error for a bad start tries the next, which stops at once too)
                            raise JobCancelled(b.reason) from exc
                        raise
            except JobCancelled as exc:
                if self._stopping.is_set():
                    self.store.update_job(job_id, status="interrupted", message=STOPPED_WHILE_RUNNING)
                else:
                    self.store.update_job(job_id, status="cancelled", message=str(exc))
            except Exception as exc:  # noqa: BLE001 - a job's failure is reported in the job, never lost
                cancelled = isinstance(exc, bm.ComputeBudgetError) and b.cancel.is_set()
                if cancelled and self._stopping.is_set():
                    self.store.update_job(job_id, status="interrupted", message=STOPPED_WHILE_RUNNING)
                    return
                if cancelled:  # its budget's cancel flag: stopped by request, not failed
                    self.store.update_job(job_id, status="cancelled", message=b.reason, error=None)
                    return
                answer = failure(exc)
                if answer is None:
                    traceback.print_exc()
                    self.store.update_job(job_id, status="failed", message="internal error",
                                          error={"loc": [], "msg": f"internal error ({type(exc).__name__})",
                                                 "type": "internal_error"})
                else:
                    self.store.update_job(job_id, status="failed", message=answer.job_message,
                                          error=answer.job_error)
            else:
                self.store.update_job(job_id, status="done", fraction=1.0, message="done", result=result)
            finally:
                done.set()
        finally:
            with self._lock:
                self._pending.discard(job_id)

    def _watch(self, job_id: str, b: Budget, done: threading.Event) -> None:
        while not done.wait(CANCEL_POLL):
            if self._stopping.is_set():
                b.reason = "the server is shutting down"
                b.cancel.set()
                return
            try:
                if self.store.get_job(job_id, with_result=False)["cancel"]:
                    b.cancel.set()
                    return
            except Exception:  # noqa: BLE001 - a store hiccup: look again at the next poll
                continue

    def cancel(self, job_id: str) -> dict:
        """Ask an active job to stop; its row."""
        self.store.update_job(job_id, only_if_active=True, cancel=1, message="cancelling")
        return self.store.get_job(job_id, with_result=False)

    def shutdown(self) -> None:
        """Stop: running jobs end at their next progress report (or within CANCEL_POLL inside a
        computation), queued ones never start; both are marked ``interrupted`` (the process may end
        before a running job's thread records it)."""
        self._stopping.set()
        with self._lock:
            pending = list(self._pending)
        self._pool.shutdown(wait=False, cancel_futures=True)
        for job_id in pending:
            try:
                running = self.store.get_job(job_id, with_result=False)["status"] == "running"
            except Exception:  # noqa: BLE001 - deleted meanwhile
                continue
            self.store.update_job(job_id, only_if_active=True, status="interrupted",
                                  message=STOPPED_WHILE_RUNNING if running else STOPPED_BEFORE_RUNNING)


STOPPED_WHILE_RUNNING = "interrupted: the server stopped while it ran; run it again"
STOPPED_BEFORE_RUNNING = "interrupted: the server stopped before it ran; run it again"
LOST = "interrupted: its server stopped answering (killed?) while it ran; run it again"


def public_status(row: dict) -> str:
    """The status to show: a running job whose worker has gone silent is ``interrupted``."""
    if row["status"] in ACTIVE and time.time() - row["heartbeat"] > STALE_AFTER:
        return "interrupted"
    return row["status"]
