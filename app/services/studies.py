"""Studies (:mod:`bifac3_model.studies`): a study's input checked at once and its work planned, the
engine it runs on (this process, or the Dask cluster of the ``dask_scheduler`` setting), its result as
plain JSON with its figures, and that result stored with a design.

Kinds: ``tolerance`` (Monte Carlo over manufacturing tolerances and the identified parameters'
uncertainty), ``sensitivity`` (Sobol indices, Morris screening), ``pareto`` (NSGA-II over the design
variables), ``valves`` (the smallest port conductances meeting target t99s)."""

from __future__ import annotations

import json
import math
import threading
from collections.abc import Callable
from datetime import UTC, datetime

import numpy as np
import plotly.io as pio

import bifac3_model as bm
from bifac3_model.studies import check_study, make_engine, tolerance_study
from bifac3_model.studies.engine import EngineUnavailableError

from ..jobs import JobRunner
from ..plots import pareto_figure, sensitivity_figure, tolerance_figure, valve_figure
from ..schemas import STUDIES_KEPT, StudyIn
from ..store import NotFound, VersionConflict
from .jobs import submit

KIND = "study"
STUDY_BUDGET = 5_000_000
"""Samples x working points one tolerance study may compute (about 5 minutes of this 2-core machine)."""
SCHEDULER_SETTING = "BIFAC3_DASK_SCHEDULER"
"""The setting a bad scheduler address is named by."""
STORE_ATTEMPTS = 5
"""Reads and writes of a design, changed meanwhile by another writer, before a result is not stored."""
JOB_ID_WAIT = 10.0
"""Seconds a study's job waits for its own id (known once it is submitted) before storing its result."""


def configured_engine(scheduler: str) -> str:
    """The engine's name a study submitted now will run on (without connecting to a cluster)."""
    return "dask" if scheduler.strip() else "local"


def open_engine(scheduler: str):
    """The engine of the ``scheduler`` setting (empty: this process); a bad address is named by its setting."""
    try:
        return make_engine(scheduler)
    except bm.InvalidInputError as exc:
        raise bm.InvalidInputError(SCHEDULER_SETTING, exc.reason) from None
    except EngineUnavailableError as exc:
        cause = exc.__cause__
        raise EngineUnavailableError(f"the Dask scheduler at {scheduler.strip()} ({SCHEDULER_SETTING}) cannot be "
                                     f"reached: {cause if cause is not None else exc}") from cause


def finite(x):
    """``x`` (numbers, arrays, dicts, lists of them) as plain JSON, NaN and inf as null."""
    if isinstance(x, dict):
        return {k: finite(v) for k, v in x.items()}
    if isinstance(x, list | tuple | np.ndarray):
        return [finite(v) for v in (x.tolist() if isinstance(x, np.ndarray) else x)]
    if isinstance(x, float | np.floating):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    return x


def _figure(fig) -> dict:
    return json.loads(pio.to_json(fig))


def _common(r) -> dict:
    return {"seed": r.seed, "engine": r.engine, "workers": r.workers}


def tolerance_result(body, r) -> dict:
    out = {"kind": "tolerance", "samples": body.samples, "tolerances": r.tolerances, **_common(r),
           "points": [{"mode": p.point.mode, "L": p.point.L, "supply_pressure": p.point.supply_pressure,
                       "force": finite(p.force.as_dict()), "t99": finite(p.t99.as_dict()),
                       "stroke": finite(p.stroke.as_dict()), "valid": p.valid, "notes": list(p.notes),
                       "p_meets": p.p_meets if p.valid else None}
                      for p in r.points]}
    out["figures"] = {"tolerance": _figure(tolerance_figure(out))}
    return out


def sensitivity_result(body, r) -> dict:
    out = {"kind": "sensitivity", "method": r.method, "samples": body.samples, "evaluations": r.evaluations,
           "bounds": {n: list(b) for n, b in r.bounds.items()}, **_common(r), "notes": list(r.notes),
           "outputs": [{"output": o.output, "unit": o.unit,
                        "indices": {name: finite({k: v[j] for k, v in o.values.items()})
                                    for j, name in enumerate(r.inputs)}} for o in r.outputs]}
    out["figures"] = {"sensitivity": _figure(sensitivity_figure(out))}
    return out


def pareto_result(body, r) -> dict:
    out = {"kind": "pareto", "objectives": list(r.objectives), "bounds": {n: list(b) for n, b in r.bounds.items()},
           "designs": finite(list(r.designs)), "evaluations": r.evaluations, "population": r.population,
           "generations": r.generations, "notes": list(r.notes), **_common(r)}
    out["figures"] = {"pareto": _figure(pareto_figure(out))}
    return out


def valve_result(body, r) -> dict:
    out = {"kind": "valves", "L": r.L, "supply_pressure": r.supply_pressure, "seed": body.seed,
           "engine": r.engine, "workers": r.workers,
           "modes": [finite({"mode": m.mode, "target": m.target, "ports": list(m.ports), "factor": m.factor,
                             "conductances": m.conductances, "diameters": m.diameters, "t99_check": m.t99_check,
                             "t99_present": m.t99_present,
                             "curve": {"factor": m.curve_factor, "C": m.curve_C, "t99": m.curve_t99},
                             "note": m.note})
                     for m in r.modes]}
    out["figures"] = {"valves": _figure(valve_figure(out))}
    return out


def plan(body) -> Callable:
    """Checks ``body`` at once, without computing (an InvalidInputError names the field); the study's work,
    ``work(progress, engine) -> result dict``. The sensitivity and Pareto kinds' libraries (SALib and its
    pandas, pymoo) are imported at their first study, not with the application (its workers' start-up)."""
    from bifac3_model.studies.pareto import check_pareto, default_bounds, pareto_study
    from bifac3_model.studies.sensitivity import check_sensitivity, sensitivity_study
    from bifac3_model.studies.valves import check_sizing, valve_sizing

    geometry, identified, supply = body.parts(need_supply=True)
    if body.kind == "tolerance":
        if body.samples * len(body.points) > STUDY_BUDGET:
            raise bm.InvalidInputError("samples", f"x points = {body.samples} x {len(body.points)} is more than "
                                       f"the {STUDY_BUDGET} one study may compute: draw fewer samples or study "
                                       "fewer points")
        covariance = (body.covariance.names, body.covariance.matrix) if body.covariance else None
        points = [p.model_dump() for p in body.points]
        check_study(geometry, samples=body.samples, tolerances=body.tolerances, points=points, covariance=covariance,
                    params=identified)
        return lambda progress, engine: tolerance_result(body, tolerance_study(
            geometry, identified, supply, samples=body.samples, tolerances=body.tolerances, points=points,
            covariance=covariance, seed=body.seed, progress=progress, engine=engine))
    if body.kind == "sensitivity":
        points = [p.model_dump() for p in body.points]
        check_sensitivity(geometry, identified, method=body.method, samples=body.samples, bounds=body.bounds,
                          points=points)
        return lambda progress, engine: sensitivity_result(body, sensitivity_study(
            geometry, identified, supply, method=body.method, samples=body.samples, bounds=body.bounds,
            points=points, seed=body.seed, progress=progress, engine=engine))
    if body.kind == "pareto":
        req = body.requirements.build()
        bounds = default_bounds(geometry, supply) | (body.bounds or {})  # each variable not given: its default
        check_pareto(req, objectives=body.objectives, bounds=bounds, population=body.population,
                     generations=body.generations)
        return lambda progress, engine: pareto_result(body, pareto_study(
            req, identified, supply, objectives=body.objectives, bounds=bounds, population=body.population,
            generations=body.generations, seed=body.seed, progress=progress, engine=engine))
    check_sizing(geometry, supply, targets=body.targets, L=body.L, supply_pressure=body.supply_pressure,
                 span=body.span, params=identified)
    return lambda progress, engine: valve_result(body, valve_sizing(
        geometry, identified, supply, targets=body.targets, L=body.L, supply_pressure=body.supply_pressure,
        span=body.span, progress=progress, engine=engine))


def store_with_design(store, max_design_bytes: int, design_id: str, study_id: str, result: dict,
                      request: dict) -> str:
    """Put ``result`` (without its figures, which are rebuilt from it) in the design's
    ``content.results.studies`` (``store``: as the study's owner sees it), newest first, the newest
    STUDIES_KEPT kept, with the ``request`` that made it (the actuator as given: a preset or its parts, so
    that it can be run again) and when; what happened, as text."""
    entry = {"id": study_id, "kind": result["kind"],
             "computed_at": datetime.now(UTC).isoformat(timespec="seconds"), "request": request,
             "result": {k: v for k, v in result.items() if k != "figures"}}
    for _ in range(STORE_ATTEMPTS):  # another writer may change the design meanwhile: read it again and retry
        try:
            d = store.get_design(design_id)
        except NotFound:
            return "not stored: the design was deleted while the study ran"
        content = d["content"]
        results = content.setdefault("results", {})
        kept = [s for s in results.get("studies", []) if isinstance(s, dict) and s.get("id") != study_id]
        results["studies"] = [entry] + kept[:STUDIES_KEPT - 1]
        if len(json.dumps(content)) > max_design_bytes:
            return f"not stored: the design would exceed its {max_design_bytes} bytes (BIFAC3_MAX_DESIGN_BYTES)"
        try:
            store.update_design(design_id, d["name"], content, version=d["version"])
            return f"stored with design {design_id} (content.results.studies)"
        except VersionConflict:
            continue
        except NotFound:
            return "not stored: the design was deleted while the study ran"
    return "not stored: the design kept changing while the result was being stored"


def submit_study(runner: JobRunner, store, owner: str | None, body: StudyIn, work: Callable, *, scheduler: str,
                 max_design_bytes: int) -> dict:
    """Start ``work`` (:func:`plan`'s) as a job on the engine of ``scheduler``; with ``body.design_id``, its
    result is also stored with that design (``store``: as ``owner`` sees it). The job's row; Busy when
    the worker's queue is full."""
    holder, known = {}, threading.Event()

    def job(progress):
        engine = open_engine(scheduler)
        try:
            result = work(progress, engine)
        finally:
            engine.close()
        if body.design_id is not None:
            known.wait(JOB_ID_WAIT)  # the job's id, set once it is submitted
            result["design_id"] = body.design_id
            result["stored"] = store_with_design(store, max_design_bytes, body.design_id, holder.get("id"), result,
                                                 body.model_dump(mode="json", exclude={"design_id"}))
        return result

    try:
        row = submit(runner, f"{KIND}:{body.kind}", job, owner)
        holder["id"] = row["id"]
        return row
    finally:
        known.set()
