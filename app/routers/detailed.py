"""Detailed design (ideal model): characteristics, stroke, loss against the rapid estimate, BiFAC2."""

from __future__ import annotations

from fastapi import Depends

from ..answers import detailed_out
from ..limits import quick_work
from ..routing import APIRouter
from ..schemas import DetailedCheckIn, DetailedCheckOut, DetailedIn, DetailedOut, ErrorResponse, check_out
from ..services.design import detailed_characteristics, detailed_check

router = APIRouter(prefix="/api/v1/detailed", tags=["detailed design"], responses={422: {"model": ErrorResponse}})


@router.post("/characteristics", response_model=DetailedOut, summary="Ideal-model characteristics of a geometry")
def characteristics(body: DetailedIn) -> DetailedOut:
    """Static characteristics of the three modes at each pressure (ideal model, eq. 16) over
    L/L_f = 0.5..0.995, the tensile stroke against the rapid estimate (eq. 17, figure 11), the force
    range, every validity warning, and the same membranes built as BiFAC2."""
    return detailed_out(detailed_characteristics(body.geometry.build(), body.pressures, body.n_points))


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
    return check_out(detailed_check(body.geometry.build(), body.requirements.build(), body.model,
                                    body.identified.build() if body.identified else None,
                                    body.supply.build() if body.supply else None))
