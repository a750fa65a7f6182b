"""The supply side: fits of the supply parameters, recorded transients and the supply loop."""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import BaseModel, Field, model_validator

import bifac3_model as bm

from .actuator import ActuatorIn, GeometryIn, IdentifiedIn, SupplyIn
from .common import (
    MAX_CAMPAIGN_VALUE,
    FloatArray,
    Mode,
    PlateDistance,
    Pressure,
    PressureArray,
    RecordedTime,
    Strict,
    check_one_of,
)


class _StepConditionsIn(Strict):
    """Where a measured isometric step was taken (no docstring on the subclasses: it would describe their
    schemas)."""

    mode: Mode
    supply_pressure: float = Field(ge=1e3, le=1e7, description="[Pa gauge]")
    L: float = Field(ge=1e-4, le=10, description="[m]")


class ResponseTimeIn(_StepConditionsIn):
    t99: float = Field(gt=1e-4, le=100, description="Measured response time [s]")


class MeasuredStepIn(_StepConditionsIn):
    t: FloatArray = Field(description="[s]")
    p_c: PressureArray = Field(description="[Pa gauge]")
    p_i: PressureArray = Field(description="[Pa gauge]")
    p_e: PressureArray = Field(description="[Pa gauge]")

    @model_validator(mode="after")
    def _shape(self):
        n = len(self.t)
        if n < 10 or any(len(getattr(self, k)) != n for k in ("p_c", "p_i", "p_e")):
            raise ValueError("`t`, `p_c`, `p_i`, `p_e` must have the same length, at least 10")
        if any(b <= a for a, b in zip(self.t, self.t[1:], strict=False)) or self.t[-1] > 100:
            raise ValueError("`t` must increase strictly and stay below 100 s")
        return self


class SupplyFitIn(ActuatorIn):
    response_times: list[ResponseTimeIn] | None = Field(None, max_length=50)
    step: MeasuredStepIn | None = Field(None, description="A measured isometric step response")

    @model_validator(mode="after")
    def _one(self):
        check_one_of(self, "response_times", "step")
        return self


class SupplyFitOut(BaseModel):
    supply: dict[str, float]
    free: list[str]
    relative_error: list[float] | None = Field(None, description="Per response time, model/measured - 1 [-]")
    rmse_pressure: float | None = Field(None, description="RMS pressure error of a fitted step [Pa]")
    message: str


MAX_TRANSIENT_SAMPLES = 200_000
"""Most samples, all runs together, of inline transient data."""


def _transient(item):
    return Annotated[list[item], Field(min_length=2, max_length=MAX_TRANSIENT_SAMPLES, fail_fast=True)]


_Force = Annotated[float, Field(ge=-MAX_CAMPAIGN_VALUE, le=MAX_CAMPAIGN_VALUE)]
TimeSeries, LengthSeries, PressureSeries, ForceSeries = (
    _transient(x) for x in (RecordedTime, PlateDistance, Pressure, _Force))


class TransientDataIn(Strict):
    """Recorded transients inline, SI: the arrays of a transient dataset (GET /api/v1/datasets/{id})."""

    run: list[Annotated[int, Field(ge=0, le=1_000_000)]] = Field(min_length=2, max_length=MAX_TRANSIENT_SAMPLES,
                                                                 fail_fast=True,
                                                                 description="Run id of each sample")
    t: TimeSeries = Field(description="Time, restarting in each run [s]")
    L: LengthSeries = Field(description="Plate distance [m]")
    p_c: PressureSeries = Field(description="[Pa gauge]")
    p_i: PressureSeries = Field(description="[Pa gauge]")
    p_e: PressureSeries = Field(description="[Pa gauge]")
    F: ForceSeries = Field(description="Measured force [N]")
    ps_c: PressureSeries = Field(description="Supply pressure upstream of the central port's valve [Pa gauge]")
    ps_i: PressureSeries = Field(description="Supply pressure upstream of the intermediate port's valve [Pa gauge]")
    ps_e: PressureSeries = Field(description="Supply pressure upstream of the external port's valve [Pa gauge]")

    def build(self) -> bm.TransientDataset:
        return bm.TransientDataset.from_dict(self.model_dump())


class SupplyLoopIn(Strict):
    """A transient dataset (stored or inline) and the actuator it was recorded on."""

    geometry: GeometryIn
    identified: IdentifiedIn | None = Field(None, description="The force model, for the forces reported beside the "
                                                              "pressures; the prototype's if absent")
    supply: SupplyIn | None = Field(None, description="Starting values of the supply parameters (the baseline "
                                                      "identifies the conductances, b, m, gamma and the dead "
                                                      "volumes from there); if absent, a start read off the "
                                                      "records (the fills' initial slopes, ISO 6358's defaults)")
    dataset_id: str | None = Field(None, max_length=64, description="A stored transient dataset")
    data: TransientDataIn | None = Field(None, description="Or the runs inline, SI")
    heldout_runs: list[Annotated[int, Field(ge=0)]] | None = Field(
        None, max_length=1000, description="Run ids held out of every fit; every 4th run by default")
    candidates: list[str] | None = Field(None, max_length=20, description="Restrict the candidate supply effects "
                                                                          "(GET /api/v1/supply/effects)")
    alpha: float = Field(1e-3, gt=0, lt=0.5, description="Level of the score test [-]")

    @model_validator(mode="after")
    def _checks(self):
        from bifac3_model.supply.effects import SUPPLY_LIBRARY

        check_one_of(self, "dataset_id", "data")
        unknown = [c for c in (self.candidates or []) if c not in SUPPLY_LIBRARY]
        if unknown:
            raise ValueError(f"`candidates` names unknown supply effects {unknown}; known: {', '.join(SUPPLY_LIBRARY)}")
        return self


class SupplyFitPart(BaseModel):
    params: dict[str, float] = Field(description="Free parameters by name [SI]: conductances [m^3/(s Pa)], b [-], "
                                                 "effect parameters in the units of GET /api/v1/supply/effects")
    stderr: dict[str, float | None] = Field(description="Their standard errors [SI]; null where undetermined")
    rmse: float = Field(description="RMS chamber-pressure error on the training runs [Pa]")


class SupplyEffectOut(BaseModel):
    name: str
    params: dict[str, float]
    stderr: dict[str, float | None]
    evidence: dict[str, Any] = Field(description="likelihood-ratio statistic, its p_value, the held-out RMS "
                                                 "pressure error with the effect [Pa], the effects that explain "
                                                 "the data as well")


class SupplyHeldoutOut(BaseModel):
    before_rmse: float = Field(description="RMS chamber-pressure error of the baseline on the held-out runs [Pa]")
    after_rmse: float = Field(description="... of the final model (with the correction, if any) [Pa]")
    noise: float = Field(description="Noise of the pressure readings [Pa]")
    noise_floor: float = Field(description="Held-out error the true model would make: the pressure readings' noise "
                                           "and the supply readings' noise carried through the model [Pa]")
    force_before_rmse: float = Field(description="RMS force error of the baseline on the held-out runs [N]")
    force_after_rmse: float = Field(description="... of the final model [N]")
    runs: list[int]
    replayed: str = Field(description="How each run is replayed for these errors (its initial pressures, its inputs): "
                                      "what to give /identified/replay to get the same figure")


class SupplyModelOut(BaseModel):
    supply: dict[str, float] = Field(description="Ready for the `supply` of /identified/step, /simulate, /replay")
    supply_effects: list[dict[str, Any]] = Field(description="Ready for their `supply_effects`")


class SupplyLoopOut(BaseModel):
    baseline: SupplyFitPart
    final: SupplyFitPart
    heldout: SupplyHeldoutOut
    train_runs: list[int]
    held_parameters: dict[str, str] = Field(
        description="The supply parameters the baseline did not identify (held at their start), each with why")
    effects: list[SupplyEffectOut]
    rejected: dict[str, str]
    correction: dict[str, Any] | None = Field(description="The data-driven correction (no physical claim), or null")
    rounds: list[dict[str, dict[str, float]]] = Field(description="Per round, each candidate's likelihood-ratio "
                                                                  "statistic and p-value")
    conclusion: str
    model: SupplyModelOut
    runs: list[dict[str, Any]] | None = Field(None, description="Per run: held out or not, RMS pressure error of "
                                                                "the baseline and the final model [Pa]")
    figures: dict[str, Any] | None = Field(None, description="Plotly figures of the report")
