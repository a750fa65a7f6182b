"""POST /api/v1/forces: the force models on arrays of operating points."""

from __future__ import annotations

import numpy as np
import orjson
from fastapi import Response
from starlette.concurrency import run_in_threadpool

from ..routing import APIRouter, DirectJSONRoute
from ..schemas import ErrorResponse, ForcesIn, ForcesOut, warning_objects
from ..services.forces import forces as compute_forces

router = APIRouter(prefix="/api/v1", tags=["forces"], responses={422: {"model": ErrorResponse}})


INLINE_POINTS = 2000
"""Up to this many points the forces are computed on the event loop (a few hundred microseconds, less
than parsing the request's JSON, which the loop does anyway); more go to the thread pool. The round
trip through the pool costs a 200-point answer about a sixth of its CPU time (measured under wrk)."""


async def forces(body: ForcesIn) -> Response:
    """Force of the simplified (eq. 12), ideal (eq. 16) or identified (eq. 21) model at each point,
    with the validity warnings of those points. Points: at most 100 000 per request."""
    if len(body.points.L) <= INLINE_POINTS:
        return _answer(body)
    return await run_in_threadpool(_answer, body)


# the hot path of the API: its route reads, checks and answers without FastAPI's generic handler (DirectJSONRoute)
router.add_api_route("/forces", forces, methods=["POST"], response_model=ForcesOut,
                     summary="Actuator force at operating points", route_class_override=DirectJSONRoute)


def _answer(body: ForcesIn) -> Response:
    F, warnings = compute_forces(body)
    # serialised here, as ForcesOut's JSON: returned as a model, FastAPI would validate it again, in a round
    # trip through the thread pool; built as models, then serialised by pydantic, it takes a seventh of a
    # 200-point answer (orjson writes the force array and the warnings' objects in a quarter of that time)
    return Response(orjson.dumps({"F": np.ascontiguousarray(F, dtype=float), "warnings": warning_objects(warnings)},
                                 option=orjson.OPT_SERIALIZE_NUMPY), media_type="application/json")
