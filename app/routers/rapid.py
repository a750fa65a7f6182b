"""Rapid design (simplified model): size (r, L_f) from the application's requirements."""

from __future__ import annotations

from fastapi import APIRouter

from bifac3_model.design import explain, figure_10_curves, rapid_design, rapid_point

from ..schemas import (
    CurvesOut,
    ErrorResponse,
    RapidEvaluateIn,
    RapidEvaluateOut,
    RapidPointOut,
    RapidSizeIn,
    RapidSizeOut,
)

router = APIRouter(prefix="/api/v1/rapid", tags=["rapid design"], responses={422: {"model": ErrorResponse}})

def point_out(p) -> RapidPointOut:
    return RapidPointOut(r=p.r, L_f=p.L_f, delta=p.delta, L_max=p.L_max, L_min=p.L_min,
                         outer_diameter=p.outer_diameter, volume=p.volume, tensile_force=p.tensile_force,
                         compressive_force=p.compressive_force, margins=p.margins, feasible=p.feasible)


def curves_out(c) -> CurvesOut:
    return CurvesOut(x=c["x"].tolist(), delta=c["delta"].tolist(), tension=c["tension"].tolist(),
                     compression_a=c["compression_a"].tolist(), compression_b=c["compression_b"].tolist())


@router.post("/size", response_model=RapidSizeOut, summary="Feasible region and recommended (r, L_f)")
def size(body: RapidSizeIn) -> RapidSizeOut:
    """Feasible (r, L_f) region, the recommended point by the chosen criterion, its margins and the
    figure 10 characteristics for its slimness. Margins are relative (achieved/required - 1)."""
    d = rapid_design(body.build(), n_grid=body.n_grid)
    ruled = {k: (v if v > -1e8 else -1e8) for k, v in d.ruled_out_by.items()}
    return RapidSizeOut(r=d.r_grid.tolist(), L_f=d.L_f_grid.tolist(), feasible=d.feasible.tolist(),
                        recommendation=point_out(d.recommended) if d.recommended else None,
                        ruled_out_by=ruled, message=explain(d), curves=curves_out(_family(d.curves["delta"][0])))


@router.post("/evaluate", response_model=RapidEvaluateOut, summary="Evaluate a chosen (r, L_f)")
def evaluate(body: RapidEvaluateIn) -> RapidEvaluateOut:
    """Margins and figure 10 curves of any (r, L_f), e.g. a point the user clicked in the region."""
    p = rapid_point(body.requirements.build(), body.r, body.L_f)
    return RapidEvaluateOut(point=point_out(p), curves=curves_out(_family(p.delta)))


def _family(delta: float) -> dict:
    """Figure 10 curves: the design's delta first, then the paper's family for comparison."""
    return figure_10_curves([delta] + [d for d in (0.5, 1.0, 2.0) if abs(d - delta) > 1e-3])
