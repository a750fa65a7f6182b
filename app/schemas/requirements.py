"""What a design must meet (stage 1's requirements, kept with a design through the three stages) and
the check of a geometry against them."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, Field, model_validator

from .common import Strict, WarningOut, warnings_out


class RapidIn(Strict):
    tensile_force: float = Field(ge=0, le=1e7, description="Smallest tensile force over the stroke [N]")
    stroke: float = Field(ge=1e-5, le=10, description="Working stroke [m]")
    compressive_force: float = Field(0.0, ge=0, le=1e7, description="Smallest compressive force magnitude [N]")
    compression_mode: Literal["compression_a", "compression_b"] = "compression_a"
    supply_pressure: float = Field(ge=1e3, le=1e8, description="Largest supply pressure [Pa gauge]")
    max_outer_diameter: float | None = Field(None, ge=1e-4, le=100, description="Envelope: outer diameter [m]")
    max_length: float | None = Field(None, ge=1e-4, le=100, description="Envelope: longest working length [m]")
    max_reduced_length: float = Field(0.95, gt=0.6367, lt=1, description="Longest working L/L_f [-]")
    criterion: Literal["smallest_diameter", "shortest", "smallest_volume"] = "smallest_diameter"
    safety_factor: float = Field(1.0, ge=1, le=10, description="Forces must reach this multiple of the required [-]")
    response_time: float | None = Field(
        None, gt=0, le=100, description="Longest acceptable t99 of a supply step, tension and the compression mode, "
        "over the stroke [s]; checked at stage 3 (identified model and supply)")

    @model_validator(mode="after")
    def _physical(self):
        self.build()
        return self

    def build(self, **extra):
        from bifac3_model.design import RapidRequirements

        return RapidRequirements(**self.model_dump(include=set(RapidIn.model_fields)), **extra)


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
    """The API form of a :class:`bifac3_model.design.DesignCheck`."""
    import math

    return DetailedCheckOut(passed=r.passed, warnings=warnings_out(r.warnings), notes=list(r.notes), criteria=[
        CriterionOut(name=c.name, required=c.required, achieved=c.achieved if math.isfinite(c.achieved) else None,
                     margin=c.margin, at_L=c.at_L, unit=c.unit, passed=c.passed) for c in r.criteria])
