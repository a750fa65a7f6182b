"""Shared test helpers."""

from app.csv_import import CANONICAL_HEADER as _HEADER
from app.csv_import import TRANSIENT_HEADER as _TRANSIENT_HEADER
from app.csv_import import dataset_csv

CANONICAL_HEADER = _HEADER + "\n"
"""The canonical header line, ready to prepend rows to."""
TRANSIENT_HEADER = _TRANSIENT_HEADER + "\n"
"""The canonical header line of a transient file (recorded runs), ready to prepend rows to."""

__all__ = ["CANONICAL_HEADER", "TRANSIENT_HEADER", "dataset_csv"]


def unsettled_step_in(monkeypatch, failing: str) -> None:
    """Make the design summary's step response of mode ``failing`` fail as a response that never
    settles does (SolverError); the other modes run as usual."""
    import bifac3_model as bm
    import bifac3_model.design.summary as summary_module

    real = summary_module.step_response

    def step(*args, mode, **kwargs):
        if mode == failing:
            raise bm.SolverError("the response has not settled within 1% by t = 19.2 s; simulate longer")
        return real(*args, mode=mode, **kwargs)

    monkeypatch.setattr(summary_module, "step_response", step)


def wait_running(client, url: str, timeout: float = 120.0, poll: float = 0.05) -> dict:
    """GET ``url`` (a job, loop or study) until its work has begun: running with its first progress
    report (a message); its state then. Raises if it ends first."""
    import time

    give_up = time.monotonic() + timeout
    while time.monotonic() < give_up:
        job = client.get(url).json()
        if job["status"] not in ("queued", "running"):
            raise AssertionError(f"{url} ended ({job['status']}) before it was seen running: {job}")
        if job["status"] == "running" and job.get("message"):
            return job
        time.sleep(poll)
    raise AssertionError(f"{url} still {job['status']} after {timeout} s")


def wait_job(client, url: str, timeout: float = 120.0, seen: list | None = None, poll: float = 0.05) -> dict:
    """GET ``url`` (a job, loop or study) until it is neither queued nor running; its last state. ``seen``
    collects the progress of every poll."""
    import time

    give_up = time.monotonic() + timeout
    while time.monotonic() < give_up:
        job = client.get(url).json()
        if seen is not None:
            seen.append(job["progress"])
        if job["status"] not in ("queued", "running"):
            return job
        time.sleep(poll)
    raise AssertionError(f"{url} still {job['status']} after {timeout} s")
