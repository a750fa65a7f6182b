"""The supply side measured: the named supply-side effects (and, next, the supply loop)."""

from __future__ import annotations

from fastapi import APIRouter

from bifac3_model.supply_effects import SUPPLY_LIBRARY

router = APIRouter(prefix="/api/v1/supply", tags=["measured data"])


@router.get("/effects", summary="The named supply-side effects")
async def supply_effects() -> dict:
    """Each effect's parameters with their SI units and plausible ranges, and its physical story;
    `supply_effects` of /identified/step, /simulate and /replay take them by name."""
    return {name: {"params": dict(zip(s.params, s.units, strict=True)),
                   "ranges": {p: list(b) for p, b in zip(s.params, s.bounds, strict=True)},
                   "description": s.description} for name, s in SUPPLY_LIBRARY.items()}
