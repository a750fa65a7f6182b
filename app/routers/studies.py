"""Studies as job resources: POST /api/v1/studies starts one, GET follows it (status, progress, the result
when done), DELETE cancels it. Kinds: ``tolerance`` (Monte Carlo over manufacturing tolerances and the
identified parameters' uncertainty, :func:`bifac3_model.studies.tolerance_study`)."""

from __future__ import annotations

import json
import math

import plotly.io as pio
from fastapi import APIRouter, Request, Response

import bifac3_model as bm
from bifac3_model.batch_replay import THREADS
from bifac3_model.studies import check_study, tolerance_study

from ..plots import tolerance_figure
from ..schemas import ErrorResponse, StudyIn, StudyJobOut
from .jobs import cancel_or_delete, job_row, job_state, submit_job

router = APIRouter(prefix="/api/v1/studies", tags=["studies"],
                   responses={404: {"model": ErrorResponse}, 422: {"model": ErrorResponse}})
KIND = "study"
ENGINE = "local"
STUDY_BUDGET = 5_000_000
"""Samples x working points one study may compute (about 5 minutes of this 2-core machine)."""


def study_job_out(row: dict) -> StudyJobOut:
    result = row.get("result")
    return StudyJobOut(**job_state(row), kind=(result or {}).get("kind", "tolerance"), engine=ENGINE, result=result)


def _finite(d: dict) -> dict:
    return {k: (v if v is None or math.isfinite(v) else None) for k, v in d.items()}


def _result(body: StudyIn, r) -> dict:
    out = {"kind": body.kind, "samples": body.samples, "seed": r.seed, "tolerances": r.tolerances,
            "engine": ENGINE, "workers": THREADS,
            "points": [{"mode": p.point.mode, "L": p.point.L, "supply_pressure": p.point.supply_pressure,
                        "force": _finite(p.force.as_dict()), "t99": _finite(p.t99.as_dict()), "valid": p.valid,
                        "p_meets": p.p_meets if p.valid else None}
                       for p in r.points]}
    out["figures"] = {"tolerance": json.loads(pio.to_json(tolerance_figure(out)))}
    return out


@router.post("", response_model=StudyJobOut, status_code=202, summary="Start a study as a job",
             responses={503: {"model": ErrorResponse}})
def start_study(body: StudyIn, request: Request, response: Response):
    """Checks the input at once (a 422 names the field), then runs the study in the background. Follow it
    with `GET /api/v1/studies/{id}`: status, progress 0-1, the engine and, once done, the result (per working
    point the force and t99 distributions: mean, std, p05, p50, p95); stop it with `DELETE`."""
    geometry, identified, supply = body.parts(need_supply=True)
    if body.samples * len(body.points) > STUDY_BUDGET:
        raise bm.InvalidInputError("samples", f"x points = {body.samples} x {len(body.points)} is more than the "
                                   f"{STUDY_BUDGET} one study may compute: draw fewer samples or study fewer points")
    covariance = (body.covariance.names, body.covariance.matrix) if body.covariance else None
    points = [p.model_dump() for p in body.points]
    check_study(geometry, samples=body.samples, tolerances=body.tolerances, points=points, covariance=covariance)

    def work(progress):
        r = tolerance_study(geometry, identified, supply, samples=body.samples, tolerances=body.tolerances,
                            points=points, covariance=covariance, seed=body.seed, progress=progress)
        return _result(body, r)

    return submit_job(request, response, KIND, work, "/api/v1/studies", study_job_out)


@router.get("/{study_id}", response_model=StudyJobOut, summary="One study: status, progress, the result when done")
def get_study(study_id: str, request: Request) -> StudyJobOut:
    return study_job_out(job_row(request, study_id, KIND, "study"))


@router.delete("/{study_id}", summary="Cancel a queued or running study; delete a finished one",
               responses={202: {"model": StudyJobOut, "description": "Cancelling: it stops within a second"},
                          204: {"description": "Deleted"}})
def delete_study(study_id: str, request: Request, response: Response):
    row = job_row(request, study_id, KIND, "study", with_result=False)
    return cancel_or_delete(row, request, response, study_job_out)
