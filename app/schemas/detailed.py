"""Stage 2, detailed design, and stage 3's identified characteristics: force curves and ranges."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, Field

from .actuator import ActuatorIn, GeometryIn, IdentifiedIn, SupplyIn
from .common import Strict, WarningOut
from .requirements import RequirementsIn

Pressures = Annotated[list[Annotated[float, Field(ge=1.0, le=1e8)]], Field(min_length=1, max_length=10)]


class CurveOut(BaseModel):
    mode: str
    pressure: float = Field(description="Supply pressure [Pa gauge]")
    L: list[float] = Field(description="Plate distance [m]")
    F: list[float] = Field(description="Force, tensile positive [N]")
    warnings: list[WarningOut]


class DetailedIn(Strict):
    geometry: GeometryIn
    pressures: Pressures = Field(description="Supply pressures of the curves [Pa gauge]")
    n_points: int = Field(100, ge=10, le=2000, description="Points per curve")


class DetailedCheckIn(Strict):
    geometry: GeometryIn
    requirements: RequirementsIn
    model: Literal["ideal", "identified"] = Field("ideal", description="Force model of the check")
    identified: IdentifiedIn | None = Field(None, description="Identified parameters (the prototype's if omitted)")
    supply: SupplyIn | None = Field(None, description="Supply of the response-time check (identified model; the "
                                                      "prototype's if omitted)")


class ForceAt(BaseModel):
    mode: str
    pressure: float = Field(description="Supply pressure [Pa gauge]")
    L: float = Field(description="Plate distance [m]")


class ForceRangeOut(BaseModel):
    L_min: float = Field(description="Working range: from the start of the tensile stroke (where the tension force "
                                     "becomes positive; never below phi = pi/2) [m]")
    L_max: float = Field(description="... up to 0.95 of the shorter fibre length (away from the singular end) [m]")
    max_tensile: float = Field(description="Largest tensile force in the working range, unflagged points [N]")
    at_tensile: ForceAt | None = Field(description="Where it is reached (null: no tensile force)")
    max_compressive: float = Field(description="Largest compressive force (magnitude) in the working range [N]")
    at_compressive: ForceAt | None = Field(description="Where it is reached (null: no compressive force)")


class DetailedOut(BaseModel):
    curves: dict[str, list[CurveOut]] = Field(description="Per mode, one curve per pressure (ideal model)")
    stroke: float = Field(description="Tensile stroke of the ideal model [m]")
    rapid_stroke: float = Field(description="Tensile stroke of the rapid estimate (r = r_e, L_f = L_fc) [m]")
    stroke_loss: float = Field(description="rapid_stroke - stroke [m]")
    tension_comparison: dict[str, list[float]] = Field(
        description="x = L/L_f and F/(pA) in tension: 'ideal' and 'rapid' (figure 11) [-]")
    force_range: ForceRangeOut = Field(description="Largest tensile / compressive forces over the working range")
    bifac2: dict[str, list[float | None]] = Field(
        description="Same membranes as BiFAC2 at the first pressure: L [m], tension and compression [N], "
                    "and the gain of BiFAC3 compression A over it [-] (null where BiFAC2 does not push)")
    warnings: list[WarningOut]


class IdentifiedCharacteristicsIn(ActuatorIn):
    pressures: Pressures = Field(description="Supply pressures of the curves [Pa gauge]")
    n_points: int = Field(100, ge=10, le=2000, description="Points per curve")


class IdentifiedCharacteristicsOut(BaseModel):
    curves: dict[str, list[CurveOut]]
    strokes: list[float] = Field(description="Tensile stroke at each pressure [m]")
    force_range: ForceRangeOut = Field(description="Largest forces over the working range (identified model)")
