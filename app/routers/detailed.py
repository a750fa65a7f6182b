"""Detailed design (ideal model): characteristics, stroke, loss against the rapid estimate, BiFAC2."""

from __future__ import annotations

import numpy as np
from fastapi import Depends

import bifac3_model as bm
from bifac3_model.design.detailed import characteristic, check_design, detailed_design, force_range
from bifac3_model.modes import MODES

from ..limits import quick_work
from ..routing import APIRouter
from ..schemas import (
    CurveOut,
    DetailedCheckIn,
    DetailedCheckOut,
    DetailedIn,
    DetailedOut,
    ErrorResponse,
    check_out,
    warnings_out,
)

router = APIRouter(prefix="/api/v1/detailed", tags=["detailed design"], responses={422: {"model": ErrorResponse}})


def curve_out(c) -> CurveOut:
    return CurveOut(mode=c.mode, pressure=c.pressure, L=c.L.tolist(), F=c.F.tolist(), warnings=warnings_out(c.warnings))


def _nullable(a: np.ndarray) -> list[float | None]:
    return [float(v) if np.isfinite(v) else None for v in a]


@router.post("/characteristics", response_model=DetailedOut, summary="Ideal-model characteristics of a geometry")
def characteristics(body: DetailedIn) -> DetailedOut:
    """Static characteristics of the three modes at each pressure (ideal model, eq. 16) over
    L/L_f = 0.5..0.995, the tensile stroke against the rapid estimate (eq. 17, figure 11), the force
    range, every validity warning, and the same membranes built as BiFAC2."""
    g = body.geometry.build()
    x = np.linspace(0.5, 0.995, body.n_points)
    first = detailed_design(g, body.pressures[0], x=x)
    others = {mode: [characteristic(g, mode, p, model="ideal", x=x) for p in body.pressures[1:]] for mode in MODES}
    curves = {mode: [curve_out(c) for c in (first.curves[mode], *others[mode])] for mode in MODES}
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
        force_range=force_range([*first.curves.values(), *(c for cs in others.values() for c in cs)], g),
        bifac2={k: _nullable(v) for k, v in first.bifac2.items()},
        warnings=warnings,
    )


@router.post("/check", response_model=DetailedCheckOut, response_model_by_alias=True,
             summary="A geometry against the requirements, over the working stroke",
             dependencies=[Depends(quick_work)])
def check(body: DetailedCheckIn) -> DetailedCheckOut:
    """Each requirement (tensile and compressive force with the safety factor, envelope, validity
    over the stroke, and with the identified model the response time: the longest t99 of a supply
    step in tension and the compression mode at the stroke's ends) evaluated at the requirement's
    supply pressure over the working stroke, L from L_max - stroke to L_max = max_reduced_length x
    L_f, with the ideal or identified model: pass or fail, each criterion's required and achieved
    values, margin and where it is decided; `notes` say what was not checked."""
    g = body.geometry.build()
    params = body.identified.build() if body.identified else bm.PROTOTYPE.identified
    supply = body.supply.build() if body.supply else bm.PROTOTYPE.supply
    return check_out(check_design(g, body.requirements.build(), model=body.model, params=params, supply=supply))
