"""GET /api/v1/presets: the built-in actuators with all their parameters."""

from __future__ import annotations

from fastapi import HTTPException

import bifac3_model as bm

from ..answers import preset_out
from ..routing import APIRouter
from ..schemas import PresetOut

router = APIRouter(prefix="/api/v1/presets", tags=["presets"])


@router.get("", response_model=list[PresetOut], summary="All presets")
async def list_presets() -> list[PresetOut]:
    return [preset_out(p) for p in bm.PRESETS.values()]


@router.get("/{name}", response_model=PresetOut, summary="One preset", responses={404: {"description": "Unknown"}})
async def get_preset(name: str) -> PresetOut:
    if name not in bm.PRESETS:
        raise HTTPException(404, detail=[{"loc": ["path", "name"], "msg": f"no preset named {name!r}; known: "
                                          f"{', '.join(bm.PRESETS)}", "type": "not_found"}])
    return preset_out(bm.PRESETS[name])
