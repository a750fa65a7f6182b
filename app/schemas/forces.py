"""POST /forces: operating points in, forces out."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, Field, model_validator

from .actuator import Effects, GeometryIn, IdentifiedIn
from .common import MAX_POINTS, LengthArray, PressureArray, Strict, WarningOut, check_increasing, check_same_length

MAX_PLATE_VELOCITY = 100.0
"""The largest plate velocity a request may give or imply [m/s] (a pneumatic actuator moves at well under
10 m/s)."""


class PointsIn(Strict):
    L: LengthArray = Field(description="Plate distance [m]")
    p_c: PressureArray = Field(description="Gauge pressure of the central chamber [Pa]")
    p_i: PressureArray = Field(description="Gauge pressure of the intermediate chamber [Pa]")
    p_e: PressureArray = Field(description="Gauge pressure of the external chamber [Pa]")

    dL_dt: list[Annotated[float, Field(ge=-MAX_PLATE_VELOCITY, le=MAX_PLATE_VELOCITY)]] | None = Field(
        None, max_length=MAX_POINTS, fail_fast=True,
        description="Plate velocity for rate-dependent effects (friction, viscous "
                    "damping, Stribeck friction) [m/s]; the direction of motion is tanh(dL_dt / 0.1 mm/s)")
    direction: list[Annotated[float, Field(ge=-1, le=1)]] | None = Field(
        None, max_length=MAX_POINTS, fail_fast=True,
        description="Direction of motion given explicitly (-1 shortening, 0 at rest, "
                    "+1 extending) instead of `dL_dt`")
    t: list[Annotated[float, Field(ge=-1e9, le=1e9)]] | None = Field(
        None, max_length=MAX_POINTS, fail_fast=True,
        description="Time of each point [s], strictly increasing: the points are a "
                    "recorded time series, whose smoothed slope gives the velocity and "
                    "whose positions the direction of motion (the sign of the last "
                    "motion, held while the plate is at rest or turning) when neither "
                    "`dL_dt` nor `direction` is given (as the measured-data loop does); "
                    "needed by the time effects (load_cell_lag, load_cell_drift, stiffness_drift)")

    @model_validator(mode="after")
    def _same_length(self):
        if self.dL_dt is not None and self.direction is not None:
            raise ValueError("give the direction of motion as `dL_dt` or as `direction`, not both")
        check_increasing(self.t)
        check_same_length(self, ("p_c", "p_i", "p_e", "dL_dt", "direction", "t"), "L",
                          ": every array must have the same length")
        return self


class ForcesIn(Strict):
    model: Literal["simplified", "ideal", "identified"] = Field(description="Force model: eq. (12), (16) or (21)")
    geometry: GeometryIn = Field(description="For 'simplified': r = r_e and L_f = L_fc are used by the force; the "
                                             "warnings are always those of this geometry")
    identified: IdentifiedIn | None = Field(None, description="Required for the identified model")
    effects: Effects = Field(description="Effects added to the identified model")
    measured: bool = Field(False, description="Include measurement effects (sensor and load-cell errors) to "
                                              "reproduce what the test bench reads")
    pressure_noise: list[Annotated[float, Field(ge=0, le=1e5)]] = Field(
        [0.0, 0.0], min_length=2, max_length=2,
        description="Noise of the measured membrane pressure differences (p_i - p_c, p_e) [Pa] the force is averaged "
                    "over (identified model; from the loop's `model`, to predict what the bench reads)")
    points: PointsIn

    @model_validator(mode="after")
    def _identified_present(self):
        if self.model == "identified" and self.identified is None:
            raise ValueError("`identified` parameters are required when `model` is 'identified'")
        if self.effects and self.model != "identified":
            raise ValueError("`effects` extend the identified model: use `model` 'identified'")
        if self.identified is not None and self.model != "identified":  # else silently not used
            raise ValueError(f"`identified` parameters belong to the identified model; the {self.model} model does not "
                             "use them: leave them out, or use `model` 'identified'")
        if any(self.pressure_noise) and self.model != "identified":  # else silently the exact force
            raise ValueError("`pressure_noise` averages the identified model's |dp| over the noise: use `model` "
                             "'identified', or [0, 0]")
        if not self.effects and not self.measured:  # nothing needs the time or the velocity
            return self
        from bifac3_model.model.effects import moving, needs

        effects = [e.build() for e in self.effects]
        need = needs(effects, measured=self.measured)
        if need["t"] and self.points.t is None:
            raise ValueError(f"`points.t` is needed by {', '.join(need['t'])} with `measured` true: these effects act "
                             "along the time series, so every point needs its time t [s], strictly increasing")
        if need["velocity"] and self.points.dL_dt is None and self.points.t is None:
            raise ValueError(f"`points.dL_dt` (or `points.t`) is needed by {', '.join(need['velocity'])}: it acts "
                             "with the plate velocity, which an explicit `direction` does not give")
        movers = moving(effects)
        if movers and self.points.dL_dt is None and self.points.direction is None and self.points.t is None:
            raise ValueError(f"`points.direction` (or `points.dL_dt`, or `points.t`) is needed by {', '.join(movers)}: "
                             "they act with the motion of the plate; send direction 0 for points at rest")
        n = len(self.points.L) * (1 + len(self.effects))
        if n > MAX_POINT_EFFECTS:
            raise ValueError(f"`points` x (1 + effects) = {len(self.points.L)} x {1 + len(self.effects)} = {n} is more "
                             f"than the {MAX_POINT_EFFECTS} one request may compute (its memory grows with both): "
                             "send fewer points per request")
        return self


MAX_POINT_EFFECTS = 500_000
"""Points times (1 + effects) of one /forces request: 100 000 points with 20 effects take a worker to
1 GB; this bound keeps one request near 100 MB."""


class ForcesOut(BaseModel):
    F: list[float] = Field(description="Actuator force, tensile positive [N]")
    warnings: list[WarningOut]
