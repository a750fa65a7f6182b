"""A job's status is the truth about its work: a long step without progress keeps it running, a
stopped server marks its jobs interrupted (nobody cancelled them), a killed one is found out."""

from __future__ import annotations

import threading
import time

import pytest

from app import jobs
from app.answers import job_state
from app.jobs import JobRunner, public_status
from app.store import Store


@pytest.fixture
def store(tmp_path):
    s = Store(str(tmp_path / "jobs.sqlite3"))
    yield s
    s.close()


STALE_AFTER = 1.5
"""The staleness of these tests [s]: thirty heartbeats missed, which a busy machine does not miss."""
HANG = 60.0
"""What a test waits for before it calls it a hang [s]."""


@pytest.fixture
def fast_clock(monkeypatch):
    """Staleness after STALE_AFTER and a heartbeat every 0.05 s, so that the test waits seconds, not minutes."""
    monkeypatch.setattr(jobs, "STALE_AFTER", STALE_AFTER)
    monkeypatch.setattr(jobs, "HEARTBEAT_INTERVAL", 0.05)


def _wait(predicate, seconds=HANG):
    end = time.monotonic() + seconds
    while not predicate():
        assert time.monotonic() < end, "timed out"
        time.sleep(0.02)


def _status(store, job_id):
    return public_status(store.get_job(job_id, with_result=False))


def test_a_long_step_without_progress_stays_running_and_the_queue_behind_it_queued(store, fast_clock):
    """The work reports no progress for 2 x STALE_AFTER (a library call that cannot report); the worker's
    heartbeat keeps it running, and the job queued behind it queued, until it is done."""
    release = threading.Event()
    runner = JobRunner(store, max_jobs=1)
    try:
        first = runner.submit("test", lambda progress: (release.wait(HANG), {"ok": 1})[1])
        second = runner.submit("test", lambda progress: {"ok": 2})
        _wait(lambda: store.get_job(first["id"])["status"] == "running")
        for _ in range(round(2 * STALE_AFTER / 0.2)):
            time.sleep(0.2)
            assert (_status(store, first["id"]), _status(store, second["id"])) == ("running", "queued")
        release.set()
        _wait(lambda: _status(store, second["id"]) == "done")
        assert store.get_job(first["id"])["result"] == {"ok": 1} and _status(store, first["id"]) == "done"
    finally:
        release.set()
        runner.shutdown()


def test_a_killed_worker_leaves_its_jobs_interrupted_with_their_last_news(store, fast_clock):
    """A worker that dies (no shutdown, no heartbeat): after STALE_AFTER its job is reported interrupted,
    with what it was doing when it was last heard of."""
    row = store.create_job("test")
    store.update_job(row["id"], status="running", fraction=0.25, message="chunk 7 of 56")
    assert job_state(store.get_job(row["id"]))["status"] == "running"
    time.sleep(STALE_AFTER + 0.1)
    state = job_state(store.get_job(row["id"]))
    assert state["status"] == "interrupted" and state["progress"] == 0.25
    assert "stopped answering" in state["message"] and "chunk 7 of 56" in state["message"]


def test_a_server_that_stops_marks_its_running_and_queued_jobs_interrupted_not_cancelled(store):
    """SIGTERM: the running job stops inside its work (at its next progress report) and the queued one never
    starts; neither was cancelled by anyone: both are interrupted, each saying what happened."""
    started, stopped = threading.Event(), threading.Event()

    def work(progress):
        started.set()
        try:
            while True:
                progress(0.5, "half way")
                time.sleep(0.05)
        finally:
            stopped.set()

    runner = JobRunner(store, max_jobs=1)
    running = runner.submit("test", work)
    queued = runner.submit("test", lambda progress: {"never": True})
    assert started.wait(HANG)
    runner.shutdown()
    assert stopped.wait(HANG)
    _wait(lambda: {_status(store, j["id"]) for j in (running, queued)}.isdisjoint({"queued", "running"}))
    a, b = store.get_job(running["id"]), store.get_job(queued["id"])
    assert (public_status(a), public_status(b)) == ("interrupted", "interrupted")
    assert "stopped while it ran" in a["message"] and "stopped before it ran" in b["message"]
    assert a["result"] is None and b["result"] is None


def test_a_cancelled_job_is_still_cancelled(store):
    """DELETE's cancel flag, not a shutdown: cancelled, with the reason."""
    started = threading.Event()

    def work(progress):
        started.set()
        while True:
            progress(0.1, "working")
            time.sleep(0.05)

    runner = JobRunner(store, max_jobs=1)
    try:
        row = runner.submit("test", work)
        assert started.wait(HANG)
        runner.cancel(row["id"])
        _wait(lambda: store.get_job(row["id"])["status"] == "cancelled")
        assert store.get_job(row["id"])["message"] == "cancelled by request"
    finally:
        runner.shutdown()
