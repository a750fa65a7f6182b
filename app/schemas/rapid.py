"""Stage 1, rapid design: the (r, L_f) search and one point of it."""

from __future__ import annotations

from pydantic import BaseModel, Field, model_validator

from .actuator import GeometryOut
from .common import Strict, quantity_field
from .requirements import DetailedCheckOut, RapidIn, RequirementsIn


class RadiusRatiosIn(Strict):
    r_i: float = Field(60.1 / 65.8, gt=0, lt=1, description="r_i / r_e of the starting geometry [-] (prototype's)")
    r_c: float = Field(50.1 / 65.8, gt=0, lt=1, description="r_c / r_e of the starting geometry [-] (prototype's)")

    @model_validator(mode="after")
    def _ordered(self):
        if not self.r_c < self.r_i:
            raise ValueError(f"`r_c` ({self.r_c!r}) must be smaller than `r_i` ({self.r_i!r}): the central membrane "
                             "lies inside the intermediate one")
        return self


class RapidSizeIn(RapidIn):
    n_grid: int = Field(121, ge=11, le=201, description="Grid points per axis of the (r, L_f) search")
    radius_ratios: RadiusRatiosIn = Field(
        default_factory=RadiusRatiosIn, description="Radius ratios of the starting geometry stage 1 builds and checks "
        "with the ideal model (the prototype's by default)")

    def build(self, **extra):
        return super().build(radius_ratios=(self.radius_ratios.r_i, self.radius_ratios.r_c), **extra)


class RapidPointOut(BaseModel):
    r: float = Field(description="Connection radius [m]")
    L_f: float = Field(description="Fibre length [m]")
    delta: float = Field(description="Slimness L_f / r [-]")
    L_max: float = Field(description="Longest working length [m]")
    L_min: float = Field(description="Shortest working length [m]")
    outer_diameter: float = Field(description="Largest outer diameter over the stroke [m]")
    volume: float = Field(description="Volume inside the external membrane at L_max [m^3]")
    geometry: GeometryOut = Field(description="Starting geometry for stage 2: r_e = r, the radius ratios, "
                                              "L_fe = L_fc = L_f [m]")
    tensile_force: float = Field(description="Smallest tensile force over the stroke, ideal model on `geometry` [N]")
    compressive_force: float = Field(description="Smallest push of the compression mode over the stroke, ideal "
                                                 "model on `geometry` [N]")
    margins: dict[str, float] = Field(
        description="Relative margin of each requirement on `geometry` (>= 0: met; forces with the safety factor), "
        "with axis_clearance (central membrane to the axis) and half_circle (phi <= pi/2) [-]")
    simplified_tensile_force: float = Field(description="The simplified model's estimate, eq. (13) [N]")
    simplified_compressive_force: float = Field(description="The simplified model's estimate, eqs. (14)-(15) [N]")
    simplified_margins: dict[str, float] = Field(description="Margins with the simplified model [-]")
    feasible: bool = Field(description="Every margin met, simplified and on `geometry`")


class CurvesOut(BaseModel):
    x: list[float] = Field(description="L / L_f [-]")
    delta: list[float] = Field(description="Slimness of each curve [-]")
    tension: list[list[float]] = Field(description="F/(pA), eq. (13), one row per delta [-]")
    compression_a: list[list[float]] = Field(description="F/(pA), eq. (14) [-]")
    compression_b: list[list[float]] = Field(description="F/(pA), eq. (15) [-]")


class RapidSizeOut(BaseModel):
    r: list[float] = Field(description="Searched connection radii [m]")
    L_f: list[float] = Field(description="Searched fibre lengths [m]")
    feasible: list[list[bool]] = Field(description="feasible[i][j] for r[i], L_f[j]: every requirement met by the "
                                                   "starting geometry (ideal model) and the simplified model")
    simplified_feasible: list[list[bool]] = Field(description="... with the simplified model alone (the paper's)")
    recommendation: RapidPointOut | None
    requirements: RequirementsIn = Field(description="The requirements that produced the recommendation")
    check: DetailedCheckOut | None = Field(description="POST /detailed/check of the recommendation's geometry, "
                                                       "ideal model (null: no recommendation)")
    ruled_out_by: dict[str, float] = Field(description="When nothing is feasible: requirement -> best margin [-]")
    message: str
    curves: CurvesOut


class RapidEvaluateIn(Strict):
    requirements: RapidIn
    r: float = quantity_field("rapid_point.r")
    L_f: float = quantity_field("rapid_point.L_f")


class RapidEvaluateOut(BaseModel):
    point: RapidPointOut
    curves: CurvesOut
