"""POST /api/v1/forces: the force models on arrays of operating points."""

from __future__ import annotations

import numpy as np
from fastapi import APIRouter

import bifac3_model as bm
from bifac3_model.design import model_force
from bifac3_model.effects import direction_from_velocity

from ..schemas import ErrorResponse, ForcesIn, ForcesOut, build_effects, warnings_out

router = APIRouter(prefix="/api/v1", tags=["forces"], responses={422: {"model": ErrorResponse}})


@router.post("/forces", response_model=ForcesOut, summary="Actuator force at operating points")
def forces(body: ForcesIn) -> ForcesOut:
    """Force of the simplified (eq. 12), ideal (eq. 16) or identified (eq. 21) model at each point,
    with the validity warnings of those points. Points: at most 100 000 per request."""
    geometry = body.geometry.build()
    params = body.identified.build() if body.identified else None
    pts = body.points
    L, p_c, p_i, p_e = (np.asarray(v, dtype=float) for v in (pts.L, pts.p_c, pts.p_i, pts.p_e))
    if body.model == "simplified":
        geometry = bm.SimplifiedGeometry(r=geometry.r_e, L_f=geometry.L_fc)
    if body.effects:
        direction = direction_from_velocity(pts.dL_dt) if pts.dL_dt is not None else 0.0
        F = bm.augmented_force(L, p_c, p_i, p_e, geometry, params, build_effects(body.effects),
                               direction=direction, measured=body.measured)
    else:
        F = model_force(body.model, L, p_c, p_i, p_e, geometry, params)
    warnings = bm.check_validity(L, p_c, p_i, p_e, geometry, params if body.model == "identified" else None)
    return ForcesOut(F=F.tolist(), warnings=warnings_out(warnings))
