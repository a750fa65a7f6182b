"""POST /api/v1/forces: the force models on arrays of operating points."""

from __future__ import annotations

import numpy as np
import orjson
from fastapi import Response
from starlette.concurrency import run_in_threadpool

import bifac3_model as bm
from bifac3_model.design.detailed import model_force
from bifac3_model.identification.dataset import series_velocity
from bifac3_model.model.effects import moving

from ..routing import APIRouter, DirectJSONRoute
from ..schemas import MAX_PLATE_VELOCITY, ErrorResponse, ForcesIn, ForcesOut, build_effects, warning_objects

router = APIRouter(prefix="/api/v1", tags=["forces"], responses={422: {"model": ErrorResponse}})


INLINE_POINTS = 2000
"""Up to this many points the forces are computed on the event loop (a few hundred microseconds, less
than parsing the request's JSON, which the loop does anyway); more go to the thread pool. The round
trip through the pool cost a 200-point answer about a sixth of its CPU time (measured under wrk)."""


async def forces(body: ForcesIn) -> Response:
    """Force of the simplified (eq. 12), ideal (eq. 16) or identified (eq. 21) model at each point,
    with the validity warnings of those points. Points: at most 100 000 per request."""
    if len(body.points.L) <= INLINE_POINTS:
        return _forces(body)
    return await run_in_threadpool(_forces, body)


# the hot path of the API: its route reads, checks and answers without FastAPI's generic handler (DirectJSONRoute)
router.add_api_route("/forces", forces, methods=["POST"], response_model=ForcesOut,
                     summary="Actuator force at operating points", route_class_override=DirectJSONRoute)


def _forces(body: ForcesIn) -> Response:
    try:
        return _answer(body)
    except bm.InvalidInputError as exc:  # the library names its argument L; the request's field is points.L
        if exc.argument in POINT_ARRAYS:
            raise type(exc)(f"points.{exc.argument}", exc.reason) from None
        raise


POINT_ARRAYS = ("L", "p_c", "p_i", "p_e", "t", "dL_dt", "direction")
"""The library's arguments that are the request's ``points`` arrays."""


def _answer(body: ForcesIn) -> Response:
    geometry = body.geometry.build()
    params = body.identified.build() if body.identified else None
    pts = body.points
    L, p_c, p_i, p_e = (np.asarray(v, dtype=float) for v in (pts.L, pts.p_c, pts.p_i, pts.p_e))
    actuator = geometry  # the warnings are the actuator's: its own radii and fibres, whatever the force model
    if body.model == "simplified":
        geometry = bm.SimplifiedGeometry(r=geometry.r_e, L_f=geometry.L_fc)
    noise = tuple(body.pressure_noise)
    if body.effects or (body.model == "identified" and any(noise)):
        t = None if pts.t is None else np.asarray(pts.t, dtype=float)
        effects = build_effects(body.effects)
        velocity = _velocity(pts, t, L, moving(effects))
        direction = np.asarray(pts.direction, dtype=float) if pts.direction is not None else None
        F = bm.augmented_force(L, p_c, p_i, p_e, geometry, params, effects, direction=direction,
                               velocity=velocity, t=t, measured=body.measured, pressure_noise=noise)
        infinite = ~np.isfinite(F)
        if infinite.any():  # an effect's coefficient times an input beyond what a float holds
            raise bm.InvalidInputError("effects", f"make the force overflow at point {int(np.argmax(infinite))}: "
                                                  "their parameters and the points give more than a float holds")
    else:
        F = model_force(body.model, L, p_c, p_i, p_e, geometry, params)
    warnings = bm.check_validity(L, p_c, p_i, p_e, actuator, params if body.model == "identified" else None)
    # the answer serialised here, as ForcesOut's JSON: returned as a model, FastAPI validated it again, in a
    # round trip through the thread pool; built as models, then serialised by pydantic, it took a seventh of
    # a 200-point answer (orjson writes the force array and the warnings' objects in a quarter of that time)
    return Response(orjson.dumps({"F": np.ascontiguousarray(F, dtype=float), "warnings": warning_objects(warnings)},
                                 option=orjson.OPT_SERIALIZE_NUMPY), media_type="application/json")


def _velocity(pts, t, L, movers: list[str]):
    """The plate velocity of the points [m/s]: given (dL_dt), or the smoothed slope of their time
    series (the loop's rule); None without either. The direction of motion follows from it by the one
    rule of the tool (effects.direction_from_velocity) unless it is given explicitly. ``movers``: the
    effects that act with the motion; a series too short or too fast for them is refused."""
    if pts.dL_dt is not None:
        return np.asarray(pts.dL_dt, dtype=float)
    if t is None:
        return None
    if movers and pts.direction is None and t.size < 3:
        raise bm.InvalidInputError("points.t", f"has {t.size} time(s): the plate velocity that {', '.join(movers)} "
                                               "act with is the slope of a series of 3 points or more; for fewer, "
                                               "send `points.dL_dt` (or `points.direction`)")
    velocity = series_velocity(t, L)
    if movers:
        fast = ~(np.abs(velocity) <= MAX_PLATE_VELOCITY)
        if fast.any():
            j = int(np.argmax(fast))
            raise bm.InvalidInputError(
                "points.t", f"gives the plate a velocity of {velocity[j]:.3g} m/s at point {j}, beyond the "
                            f"+-{MAX_PLATE_VELOCITY:g} m/s of `points.dL_dt`: are the times in s and the lengths in m?")
    return velocity
