"""Rapid design (simplified model): size (r, L_f) from the application's requirements."""

from __future__ import annotations

from bifac3_model.design.rapid import explain, figure_10_curves, rapid_design, rapid_point

from ..routing import APIRouter
from ..schemas import (
    CurvesOut,
    ErrorResponse,
    GeometryOut,
    RapidEvaluateIn,
    RapidEvaluateOut,
    RapidIn,
    RapidPointOut,
    RapidSizeIn,
    RapidSizeOut,
    check_out,
)

router = APIRouter(prefix="/api/v1/rapid", tags=["rapid design"], responses={422: {"model": ErrorResponse}})

def point_out(p) -> RapidPointOut:
    return RapidPointOut(r=p.r, L_f=p.L_f, delta=p.delta, L_max=p.L_max, L_min=p.L_min,
                         outer_diameter=p.outer_diameter, volume=p.volume, geometry=GeometryOut(**p.geometry.as_dict()),
                         tensile_force=_finite(p.tensile_force), compressive_force=_finite(p.compressive_force),
                         margins={k: _finite(v) for k, v in p.margins.items()},
                         simplified_tensile_force=_finite(p.simplified_tensile_force),
                         simplified_compressive_force=_finite(p.simplified_compressive_force),
                         simplified_margins={k: _finite(v) for k, v in p.simplified_margins.items()},
                         feasible=p.feasible)


def _finite(v: float) -> float:
    """JSON has no infinity: a margin or force that is not a number here is reported as -1e8 (far short)."""
    return v if v > -1e8 else -1e8


def curves_out(c) -> CurvesOut:
    return CurvesOut(x=c["x"].tolist(), delta=c["delta"].tolist(), tension=c["tension"].tolist(),
                     compression_a=c["compression_a"].tolist(), compression_b=c["compression_b"].tolist())


@router.post("/size", response_model=RapidSizeOut, summary="Feasible region and recommended (r, L_f)")
def size(body: RapidSizeIn) -> RapidSizeOut:
    """Feasible (r, L_f) region, the recommended point by the chosen criterion, its margins, its
    starting geometry for stage 2 (`geometry`) and that geometry's check with the ideal model, and
    the figure 10 characteristics for its slimness. Margins are relative (achieved/required - 1).
    A point is feasible when the simplified model and the ideal model on its starting geometry both
    meet every requirement (with the safety factor), without contact with the axis and with phi <=
    pi/2 over the stroke: the recommendation passes `POST /detailed/check` with the same requirements."""
    d = rapid_design(body.build(), n_grid=body.n_grid)
    ruled = {k: _finite(v) for k, v in d.ruled_out_by.items()}
    requirements = RapidIn(**body.model_dump(include=set(RapidIn.model_fields)))
    return RapidSizeOut(r=d.r_grid.tolist(), L_f=d.L_f_grid.tolist(), feasible=d.feasible.tolist(),
                        simplified_feasible=d.simplified_feasible.tolist(),
                        recommendation=point_out(d.recommended) if d.recommended else None,
                        requirements=requirements, check=check_out(d.check) if d.check else None,
                        ruled_out_by=ruled, message=explain(d), curves=curves_out(_family(d.curves["delta"][0])))


@router.post("/evaluate", response_model=RapidEvaluateOut, summary="Evaluate a chosen (r, L_f)")
def evaluate(body: RapidEvaluateIn) -> RapidEvaluateOut:
    """Margins and figure 10 curves of any (r, L_f), e.g. a point the user clicked in the region."""
    p = rapid_point(body.requirements.build(), body.r, body.L_f)
    return RapidEvaluateOut(point=point_out(p), curves=curves_out(_family(p.delta)))


def _family(delta: float) -> dict:
    """Figure 10 curves: the design's delta first, then the paper's family for comparison."""
    return figure_10_curves([delta] + [d for d in (0.5, 1.0, 2.0) if abs(d - delta) > 1e-3])
