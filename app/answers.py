"""The API's answers built from the services' results: one function per result, used by the routers
and, for ``--json``, by the command line (which prints the same JSON). The loop reports' forms are
:mod:`app.report`'s; a study's result is a dict already (:mod:`app.services.studies`)."""

from __future__ import annotations

import math

import numpy as np

import bifac3_model as bm
from bifac3_model.design.rapid import RapidDesign, RapidPoint, explain
from bifac3_model.design.summary import DesignSummary
from bifac3_model.model.effects import DATA_DRIVEN, LIBRARY, data_driven_terms
from bifac3_model.supply.effects import SUPPLY_LIBRARY

from .jobs import LOST, public_status
from .schemas import (
    CurveOut,
    CurvesOut,
    DesignSummaryOut,
    DetailedOut,
    EnvelopeOut,
    GeometryOut,
    IdentifiedCharacteristicsOut,
    JobOut,
    LoopJobOut,
    ModeValues,
    PresetOut,
    RapidEvaluateOut,
    RapidIn,
    RapidPointOut,
    RapidSizeIn,
    RapidSizeOut,
    ReplayOut,
    SimulateOut,
    StepOut,
    StudyJobOut,
    SummaryForcesOut,
    SummaryStepsOut,
    SupplyFitOut,
    check_out,
    warnings_out,
)
from .services.design import DetailedCharacteristics, IdentifiedCharacteristics, figure_10_family
from .services.designs import DesignInputs
from .version import package_version

FAR_SHORT = -1e8
"""JSON has no infinity: a margin or force that is not a number is reported as this (far short)."""


def _finite_margin(v: float) -> float:
    return v if v > FAR_SHORT else FAR_SHORT


def _nullable(a: np.ndarray) -> list[float | None]:
    return [float(v) if np.isfinite(v) else None for v in a]


def _finite(value) -> float | None:
    return float(value) if value is not None and math.isfinite(value) else None


# --- design ---------------------------------------------------------------------------------


def point_out(p: RapidPoint) -> RapidPointOut:
    return RapidPointOut(r=p.r, L_f=p.L_f, delta=p.delta, L_max=p.L_max, L_min=p.L_min,
                         outer_diameter=p.outer_diameter, volume=p.volume, geometry=GeometryOut(**p.geometry.as_dict()),
                         tensile_force=_finite_margin(p.tensile_force),
                         compressive_force=_finite_margin(p.compressive_force),
                         margins={k: _finite_margin(v) for k, v in p.margins.items()},
                         simplified_tensile_force=_finite_margin(p.simplified_tensile_force),
                         simplified_compressive_force=_finite_margin(p.simplified_compressive_force),
                         simplified_margins={k: _finite_margin(v) for k, v in p.simplified_margins.items()},
                         feasible=p.feasible)


def curves_out(c: dict) -> CurvesOut:
    return CurvesOut(x=c["x"].tolist(), delta=c["delta"].tolist(), tension=c["tension"].tolist(),
                     compression_a=c["compression_a"].tolist(), compression_b=c["compression_b"].tolist())


def rapid_size_out(body: RapidSizeIn, d: RapidDesign) -> RapidSizeOut:
    """The answer of POST /rapid/size: the region, the recommendation and its check, the requirements as
    given, the figure 10 curves of the first slimness."""
    requirements = RapidIn(**body.model_dump(include=set(RapidIn.model_fields)))
    return RapidSizeOut(r=d.r_grid.tolist(), L_f=d.L_f_grid.tolist(), feasible=d.feasible.tolist(),
                        simplified_feasible=d.simplified_feasible.tolist(),
                        recommendation=point_out(d.recommended) if d.recommended else None,
                        requirements=requirements, check=check_out(d.check) if d.check else None,
                        ruled_out_by={k: _finite_margin(v) for k, v in d.ruled_out_by.items()}, message=explain(d),
                        curves=curves_out(figure_10_family(d.curves["delta"][0])))


def rapid_evaluate_out(p: RapidPoint) -> RapidEvaluateOut:
    return RapidEvaluateOut(point=point_out(p), curves=curves_out(figure_10_family(p.delta)))


def curve_out(c) -> CurveOut:
    return CurveOut(mode=c.mode, pressure=c.pressure, L=c.L.tolist(), F=c.F.tolist(), warnings=warnings_out(c.warnings))


def detailed_out(r: DetailedCharacteristics) -> DetailedOut:
    """The answer of POST /detailed/characteristics: every curve, and each validity warning once."""
    first = r.design
    curves = {mode: [curve_out(c) for c in cs] for mode, cs in r.curves.items()}
    seen, warnings = set(), []
    for cs in curves.values():
        for c in cs:
            for w in c.warnings:
                if w.code not in seen:
                    seen.add(w.code)
                    warnings.append(w)
    return DetailedOut(
        curves=curves,
        stroke=first.stroke,
        rapid_stroke=first.rapid_stroke,
        stroke_loss=first.rapid_stroke - first.stroke,
        tension_comparison={k: v.tolist() for k, v in first.tension_comparison.items()},
        force_range=r.force_range,
        bifac2={k: _nullable(v) for k, v in first.bifac2.items()},
        warnings=warnings,
    )


def identified_characteristics_out(r: IdentifiedCharacteristics) -> IdentifiedCharacteristicsOut:
    return IdentifiedCharacteristicsOut(curves={mode: [curve_out(c) for c in cs] for mode, cs in r.curves.items()},
                                        strokes=r.strokes, force_range=r.force_range)


def preset_out(p: bm.presets.Preset) -> PresetOut:
    return PresetOut(name=p.name, description=p.description, geometry=p.geometry.as_dict(),
                     identified=p.identified.as_dict(), supply=p.supply.as_dict())


# --- dynamics -------------------------------------------------------------------------------


def step_out(r: bm.StepResponse) -> StepOut:
    """The API form of a :class:`bifac3_model.StepResponse`."""
    return StepOut(t=r.t.tolist(), F=r.F.tolist(), p_c=r.p_c.tolist(), p_i=r.p_i.tolist(), p_e=r.p_e.tolist(),
                   t99=r.t99, F_initial=r.F_initial, F_final=r.F_final, warnings=warnings_out(r.warnings))


def simulate_out(sim) -> SimulateOut:
    return SimulateOut(t=sim.t.tolist(), L=sim.L.tolist(), v=sim.v.tolist(), F=sim.F.tolist(),
                       p_c=sim.p_c.tolist(), p_i=sim.p_i.tolist(), p_e=sim.p_e.tolist(),
                       p_sc=sim.p_sc.tolist(), p_si=sim.p_si.tolist(), p_se=sim.p_se.tolist(),
                       warnings=warnings_out(sim.warnings))


def replay_out(r) -> ReplayOut:
    return ReplayOut(t=r.t.tolist(), p_c=r.p_c.tolist(), p_i=r.p_i.tolist(), p_e=r.p_e.tolist(), F=r.F.tolist(),
                     warnings=warnings_out(r.warnings))


def supply_fit_out(f, *, to_response_times: bool) -> SupplyFitOut:
    """A supply fit to response times (with each test's relative error) or to a step (with the RMS
    pressure error)."""
    if to_response_times:
        return SupplyFitOut(supply=f.supply.as_dict(), free=list(f.free), relative_error=f.relative_error.tolist(),
                            message=f.message)
    return SupplyFitOut(supply=f.supply.as_dict(), free=list(f.free), rmse_pressure=f.rms_pressure,
                        message=f.message)


# --- designs --------------------------------------------------------------------------------


def summary_out(design: dict, inputs: DesignInputs, s: DesignSummary) -> DesignSummaryOut:
    """The API form of a design's summary."""
    responses = s.steps.responses
    return DesignSummaryOut(
        id=design["id"], name=design["name"], version=design["version"], model_version=package_version(),
        geometry=GeometryOut(**s.geometry.as_dict()),
        requirements=inputs.content.rapid,
        check=check_out(s.check) if s.check is not None else None,
        check_identified=check_out(s.check_identified) if s.check_identified is not None else None,
        envelope=EnvelopeOut(**vars(s.envelope)) if s.envelope is not None else None,
        stroke=s.stroke,
        forces=SummaryForcesOut(**vars(s.forces)) if s.forces is not None else None,
        steps=SummaryStepsOut(
            pressure=s.steps.pressure, L=s.steps.L,
            t99=ModeValues(**{m: _finite(r.t99) if r is not None else None for m, r in responses.items()}),
            F_final=ModeValues(**{m: _finite(r.F_final) if r is not None else None for m, r in responses.items()})),
        warnings=warnings_out(s.warnings),
        notes=list(s.notes),
    )


# --- jobs -----------------------------------------------------------------------------------


def job_state(row: dict) -> dict:
    """The fields of :class:`~app.schemas.JobState` from a job's row."""
    status = public_status(row)
    message = row["message"] if status == row["status"] else f"{LOST} (last news: {row['message']})"
    return {"id": row["id"], "status": status, "progress": row["fraction"], "message": message,
            "cancel_requested": row["cancel"], "created_at": row["created_at"], "updated_at": row["updated_at"],
            "error": row.get("error")}


def job_out(row: dict) -> JobOut:
    return JobOut(**job_state(row), kind=row["kind"], result=row.get("result"))


def loop_job_out(row: dict) -> LoopJobOut:
    return LoopJobOut(**job_state(row), report=row.get("result"))


def study_job_out(row: dict, engine: str, kind: str | None = None) -> StudyJobOut:
    """A study's job; ``engine`` the one it runs on until its result names it."""
    result = row.get("result")
    kind = kind or row["kind"].partition(":")[2] or "study"  # the job's kind: study:<the study's kind>
    return StudyJobOut(**job_state(row), kind=(result or {}).get("kind", kind),
                       engine=(result or {}).get("engine", engine), result=result)


def effects_catalogue() -> dict:
    """GET /api/v1/effects: every candidate effect of the measured-data loop with its parameters' SI units."""
    out = {name: {"stage": e.stage, "kind": e.kind, "params": dict(zip(e.params, e.units, strict=True)),
                  "description": e.description} for name, e in LIBRARY.items()}
    out[DATA_DRIVEN] = {"stage": "force", "kind": "data-driven", "params": {t: "N" for t in data_driven_terms()},
                        "description": "Generic correction, sum of selected terms; u = (L/L_f - 0.8)/0.2, "
                                       "q = p / 100 kPa. Used when no physical effect explains the residual."}
    return out


def supply_effects_catalogue() -> dict:
    """GET /api/v1/supply/effects: each supply-side effect's parameters with their SI units and plausible
    ranges, and its physical story."""
    return {name: {"params": dict(zip(s.params, s.units, strict=True)),
                   "ranges": {p: list(b) for p, b in zip(s.params, s.bounds, strict=True)},
                   "description": s.description} for name, s in SUPPLY_LIBRARY.items()}
