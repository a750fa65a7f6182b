"""What a design must meet (stage 1's requirements, kept with a design through the three stages) and
the check of a geometry against them."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, Field

from bifac3_model.design.requirements import RapidRequirements

from .common import Builds, CompressionMode, WarningOut, mirror, warnings_out

Criterion = Literal["smallest_diameter", "shortest", "smallest_volume"]
"""Which feasible (r, L_f) stage 1 recommends."""


class _BuildsRequirements(Builds):
    def build(self, **extra) -> RapidRequirements:
        return RapidRequirements(**self.model_dump(include=set(RapidIn.model_fields)), **extra)


RapidIn = mirror(RapidRequirements, "RapidIn", "rapid", base=_BuildsRequirements, exclude=("radius_ratios",),
                 types={"compression_mode": CompressionMode, "criterion": Criterion}, required=("supply_pressure",))
"""bifac3_model.design.requirements.RapidRequirements' fields but the radius ratios (RapidSizeIn's), bounded; the API
requires the supply pressure."""
RequirementsIn = RapidIn
"""The requirements object that lives with a design through the three stages."""


class CriterionOut(BaseModel):
    name: str
    required: float
    achieved: float | None = Field(description="null: not reached (a step that does not settle)")
    margin: float = Field(description="Relative margin (>= 0: met) [-]")
    at_L: float | None = Field(description="Plate distance where the criterion is decided [m]")
    unit: str
    passed: bool


class DetailedCheckOut(BaseModel):
    passed: bool = Field(alias="pass", description="Every requirement met over the working stroke")
    criteria: list[CriterionOut]
    warnings: list[WarningOut]
    notes: list[str] = Field(default_factory=list, description="What was not checked, and why")

    model_config = {"populate_by_name": True}


def check_out(r) -> DetailedCheckOut:
    """The API form of a :class:`bifac3_model.design.detailed.DesignCheck`."""
    import math

    return DetailedCheckOut(passed=r.passed, warnings=warnings_out(r.warnings), notes=list(r.notes), criteria=[
        CriterionOut(name=c.name, required=c.required, achieved=c.achieved if math.isfinite(c.achieved) else None,
                     margin=c.margin, at_L=c.at_L, unit=c.unit, passed=c.passed) for c in r.criteria])
