"""What a library error answers: one mapping, read by the request handlers (app/errors.py) and by the
job runner (app/jobs.py).

Each error the library raises on purpose has one entry here, with both of its forms side by side: the
HTTP status and ``detail`` item of a request that raised it, and the status message and ``error`` a job
that raised it records. They differ where a request and a job differ: a request's error lies in its
``body``; a job's computation has no body to point into (``loc`` empty) and keeps its own names for a
solver's failure and a spent budget."""

from __future__ import annotations

from dataclasses import dataclass

import bifac3_model as bm
from bifac3_model.studies.engine import EngineUnavailableError


def argument_loc(argument: str) -> list:
    """Where a library error's argument lies in the body: ``points.0.L`` -> ["body", "points", 0, "L"]."""
    return ["body", *(int(x) if x.isdigit() else x for x in str(argument).split("."))]


@dataclass(frozen=True)
class Failure:
    """The two forms of one error: ``status`` and ``detail`` of a request's answer (``status`` None: not
    an error a request can raise, left to the 500 handler), ``job_message`` and ``job_error`` of a job
    that failed with it."""

    status: int | None
    detail: dict
    job_message: str
    job_error: dict


def failure(exc: BaseException) -> Failure | None:
    """The answers to ``exc``; None for an error the library does not raise on purpose (an internal one)."""
    msg = str(exc)
    if isinstance(exc, bm.ComputeBudgetError):
        simulation = "simulat" in msg  # the load simulation's own budget, set by its `duration`
        loc = ["body", "duration"] if simulation else ["body"]
        spent = "more than its budget" in msg and not simulation
        advice = ("; one request may compute for BIFAC3_MAX_COMPUTE_SECONDS: run a long loop, supply loop or "
                  "study as a job (POST /api/v1/loops, /api/v1/jobs/supply-loop, /api/v1/studies), whose budget "
                  "is larger") if spent else ""
        return Failure(422, {"loc": loc, "msg": msg + advice, "type": "compute_budget"},
                       "over its budget", {"loc": [], "msg": msg, "type": "budget"})
    if isinstance(exc, bm.InvalidInputError):
        # an error that knows its place in the input (a stored design's field) carries it as ``loc``
        loc = list(getattr(exc, "loc", None) or argument_loc(exc.argument))
        error = {"loc": loc, "msg": msg, "type": "value_error"}
        return Failure(422, error, "invalid input", error)
    if isinstance(exc, EngineUnavailableError):
        return Failure(None, {"loc": [], "msg": msg, "type": "engine_unavailable"},
                       "the cluster cannot be reached", {"loc": [], "msg": msg, "type": "engine_unavailable"})
    if isinstance(exc, bm.SolverError):
        return Failure(422, {"loc": ["body"], "msg": f"the computation failed: {msg}", "type": "solver_error"},
                       "the solver failed", {"loc": [], "msg": msg, "type": "solver_error"})
    return None


LIBRARY_ERRORS = (bm.ComputeBudgetError, bm.InvalidInputError, bm.SolverError)
"""The library errors a request can raise: each answered by :func:`failure`."""
