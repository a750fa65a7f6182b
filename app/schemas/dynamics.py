"""Stage 3's dynamics: isometric steps, load simulations with their input histories, replays of
recorded runs."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, Field, model_validator

import bifac3_model as bm

from ..quantities import MIN_GAUGE
from .actuator import ActuatorIn, SupplyEffects
from .common import (
    MAX_SAMPLES,
    Mode,
    PlateDistance,
    Pressure,
    RecordedTime,
    Strict,
    WarningOut,
    check_increasing,
    check_same_length,
    mirror,
    quantity_field,
)


class StepIn(ActuatorIn):
    supply_effects: SupplyEffects
    mode: Mode
    supply_pressure: float = quantity_field("step.supply_pressure")
    L: float = quantity_field("step.L")
    n_samples: int = Field(1001, ge=10, le=MAX_SAMPLES, description="Output samples")


class StepOut(BaseModel):
    t: list[float] = Field(description="Time [s]")
    F: list[float] = Field(description="Force [N]")
    p_c: list[float] = Field(description="Central chamber gauge pressure [Pa]")
    p_i: list[float] = Field(description="Intermediate chamber gauge pressure [Pa]")
    p_e: list[float] = Field(description="External chamber gauge pressure [Pa]")
    t99: float = Field(description="Time to reach and stay within 1 % of the final force change [s]")
    F_initial: float = Field(description="Force before the step [N]")
    F_final: float = Field(description="Force at equilibrium [N]")
    warnings: list[WarningOut] = Field(default_factory=list,
                                       description="Validity warnings met along the response (ranges in t [s])")


Finite = Annotated[float, Field(ge=-1e8, le=1e8)]


class ConstantIn(Strict):
    type: Literal["constant"]
    value: Finite = Field(description="Value [Pa gauge, or N for a force]")


class StepHistoryIn(Strict):
    type: Literal["step"]
    final: Finite = Field(description="Value from `time` on [Pa or N]")
    initial: Finite = Field(0.0, description="Value before `time` [Pa or N]")
    time: float = Field(0.0, ge=0, lt=1e3, description="Step time [s]")


class RampIn(Strict):
    type: Literal["ramp"]
    initial: Finite
    final: Finite
    start: float = Field(ge=0, lt=1e3, description="[s]")
    end: float = Field(gt=0, lt=1e3, description="[s]")

    @model_validator(mode="after")
    def _order(self):
        if self.end <= self.start:
            raise ValueError("`end` must be later than `start`")
        return self


class SineIn(Strict):
    type: Literal["sine"]
    mean: Finite
    amplitude: Finite
    frequency: float = Field(gt=0, le=1e3, description="[Hz]")
    phase: float = Field(0.0, gt=-1e3, lt=1e3, description="[rad]")
    start: float = Field(0.0, ge=0, lt=1e3, description="[s]")


class TableIn(Strict):
    type: Literal["table"]
    times: list[Annotated[float, Field(ge=0, lt=1e3)]] = Field(min_length=1, max_length=10_000, description="[s]")
    values: list[Finite] = Field(min_length=1, max_length=10_000, description="[Pa or N]")

    @model_validator(mode="after")
    def _shape(self):
        bm.Table(tuple(self.times), tuple(self.values))
        return self


HistoryIn = Annotated[ConstantIn | StepHistoryIn | RampIn | SineIn | TableIn, Field(discriminator="type")]


def build_history(h) -> bm.supply.histories.History:
    data = h.model_dump()
    kind = data.pop("type")
    cls = {"constant": bm.Constant, "step": bm.Step, "ramp": bm.Ramp, "sine": bm.Sine, "table": bm.Table}[kind]
    if kind == "table":
        return cls(tuple(data["times"]), tuple(data["values"]))
    return cls(**data)


LoadIn = mirror(bm.Load, "LoadIn", "load", base=Strict, fields={
    "external_force": (HistoryIn | None, quantity_field("load.external_force", None))})
"""bifac3_model.Load's fields, bounded; the external force is optional (none: no force)."""


class SimulateIn(ActuatorIn):
    supply_effects: SupplyEffects
    load: LoadIn
    supply_pressures: dict[Literal["c", "i", "e"], HistoryIn] = Field(
        description="Supply pressure history per port [Pa gauge, above -1 atm]; a missing port is exhausted")

    @model_validator(mode="after")
    def _above_vacuum(self):
        for port, h in self.supply_pressures.items():
            d = h.model_dump()
            values = d.get("values") or [d[k] for k in ("value", "initial", "final") if k in d]
            if h.type == "sine":
                values = [d["mean"] - abs(d["amplitude"])]
            low = [v for v in values if v < MIN_GAUGE]
            if low:
                raise ValueError(f"`supply_pressures.{port}` reaches {min(low):g} Pa gauge, below -1 atm + 1 kPa "
                                 f"({MIN_GAUGE:g} Pa): the absolute pressure would be (nearly) zero or negative")
        return self
    duration: float = quantity_field("simulate.duration")
    L0: float = quantity_field("simulate.L0")
    v0: float = quantity_field("simulate.v0", 0.0)
    initial_pressures: list[Pressure] | None = Field(None, min_length=3, max_length=3,
                                                     description="Initial gauge pressures (c, i, e) [Pa]")
    n_samples: int = Field(1001, ge=10, le=MAX_SAMPLES)


class SimulateOut(BaseModel):
    t: list[float] = Field(description="[s]")
    L: list[float] = Field(description="Plate distance [m]")
    v: list[float] = Field(description="dL/dt [m/s]")
    F: list[float] = Field(description="Actuator force [N]")
    p_c: list[float] = Field(description="[Pa gauge]")
    p_i: list[float] = Field(description="[Pa gauge]")
    p_e: list[float] = Field(description="[Pa gauge]")
    p_sc: list[float] = Field(description="Supply pressure of the central port [Pa gauge]")
    p_si: list[float] = Field(description="[Pa gauge]")
    p_se: list[float] = Field(description="[Pa gauge]")
    warnings: list[WarningOut]


SampleArray = Annotated[list[RecordedTime],
                        Field(min_length=2, max_length=MAX_SAMPLES, fail_fast=True)]
RecordedPressures = Annotated[list[Pressure], Field(min_length=2, max_length=MAX_SAMPLES, fail_fast=True)]
RecordedLengths = Annotated[list[PlateDistance],
                            Field(min_length=2, max_length=MAX_SAMPLES, fail_fast=True)]


class ReplayIn(ActuatorIn):
    """A recorded run's inputs. Input convention: `ps_c`, `ps_i`, `ps_e` and `L` are linear between
    samples and, before `t[0]`, equal to their value at `t[0]`; the run starts at `t[0]` with the
    chamber pressures `initial_pressures` (ambient if absent) and the chamber gas at ambient
    temperature."""

    supply_effects: SupplyEffects
    t: SampleArray = Field(description="Sample times, strictly increasing [s]")
    L: RecordedLengths = Field(description="Plate distance at each sample (the plate moves as given) [m]")
    ps_c: RecordedPressures = Field(description="Supply pressure upstream of the central port's valve [Pa gauge]")
    ps_i: RecordedPressures = Field(description="Supply pressure upstream of the intermediate port's valve [Pa gauge]")
    ps_e: RecordedPressures = Field(description="Supply pressure upstream of the external port's valve [Pa gauge]")
    initial_pressures: list[Pressure] | None = Field(
        None, min_length=3, max_length=3,
        description="Chamber gauge pressures (c, i, e) at t[0] [Pa]; ambient if absent")

    @model_validator(mode="after")
    def _same_length(self):
        check_same_length(self, ("L", "ps_c", "ps_i", "ps_e"), "t", ": one value per sample time")
        check_increasing(self.t)
        return self


class ReplayOut(BaseModel):
    t: list[float] = Field(description="The sample times, as given [s]")
    p_c: list[float] = Field(description="Modelled central chamber gauge pressure [Pa]")
    p_i: list[float] = Field(description="Modelled intermediate chamber gauge pressure [Pa]")
    p_e: list[float] = Field(description="Modelled external chamber gauge pressure [Pa]")
    F: list[float] = Field(description="Modelled actuator force, tensile positive [N]")
    warnings: list[WarningOut]
