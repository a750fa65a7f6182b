"""Rapid design (simplified model): size (r, L_f) from the application's requirements."""

from __future__ import annotations

from ..answers import rapid_evaluate_out, rapid_size_out
from ..routing import APIRouter
from ..schemas import ErrorResponse, RapidEvaluateIn, RapidEvaluateOut, RapidSizeIn, RapidSizeOut
from ..services.design import rapid_evaluate, rapid_size

router = APIRouter(prefix="/api/v1/rapid", tags=["rapid design"], responses={422: {"model": ErrorResponse}})


@router.post("/size", response_model=RapidSizeOut, summary="Feasible region and recommended (r, L_f)")
def size(body: RapidSizeIn) -> RapidSizeOut:
    """Feasible (r, L_f) region, the recommended point by the chosen criterion, its margins, its
    starting geometry for stage 2 (`geometry`) and that geometry's check with the ideal model, and
    the figure 10 characteristics for its slimness. Margins are relative (achieved/required - 1).
    A point is feasible when the simplified model and the ideal model on its starting geometry both
    meet every requirement (with the safety factor), without contact with the axis and with phi <=
    pi/2 over the stroke: the recommendation passes `POST /detailed/check` with the same requirements."""
    return rapid_size_out(body, rapid_size(body.build(), body.n_grid))


@router.post("/evaluate", response_model=RapidEvaluateOut, summary="Evaluate a chosen (r, L_f)")
def evaluate(body: RapidEvaluateIn) -> RapidEvaluateOut:
    """Margins and figure 10 curves of any (r, L_f), e.g. a point the user clicked in the region."""
    return rapid_evaluate_out(rapid_evaluate(body.requirements.build(), body.r, body.L_f))
