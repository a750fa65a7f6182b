"""The actuator as a request describes it: geometry, identified parameters, supply, effects, a preset."""

from __future__ import annotations

import dataclasses
from typing import Annotated

from pydantic import AfterValidator, BaseModel, Field, model_validator

import bifac3_model as bm

from .common import Builds, Strict, mirror, quantity_field, unique_names


class _BuildsGeometry(Builds):
    def build(self) -> bm.Geometry:
        return bm.Geometry(**self.model_dump())  # raises GeometryError naming the field


GeometryIn = mirror(bm.Geometry, "GeometryIn", "geometry", base=_BuildsGeometry)
"""bifac3_model.Geometry's fields, bounded, checked by building it."""
GeometryOut = mirror(bm.Geometry, "GeometryOut", "geometry", request=False)


class _BuildsIdentified(Strict):
    def build(self) -> bm.IdentifiedParameters:
        return bm.IdentifiedParameters(**self.model_dump())


IdentifiedIn = mirror(bm.IdentifiedParameters, "IdentifiedIn", "identified", base=_BuildsIdentified)
"""bifac3_model.IdentifiedParameters' fields, bounded."""

_SUPPLY_DEFAULTS = {f.name: f.default for f in dataclasses.fields(bm.SupplyParameters)}
_DEAD_DEFAULTS = {f.name: f.default for f in dataclasses.fields(bm.DeadVolumes)}


# bifac3_model.SupplyParameters with its dead volumes (bifac3_model.DeadVolumes) as three fields, the
# defaults the library's (no docstring: it would become the schema's description in /openapi.json)
class SupplyIn(Builds):
    conductance_c: float = quantity_field("supply.conductance_c")
    conductance_i: float = quantity_field("supply.conductance_i")
    conductance_e: float = quantity_field("supply.conductance_e")
    critical_pressure_ratio: float = quantity_field("supply.critical_pressure_ratio",
                                                    _SUPPLY_DEFAULTS["critical_pressure_ratio"])
    polytropic_index: float = quantity_field("supply.polytropic_index", _SUPPLY_DEFAULTS["polytropic_index"])
    subsonic_index: float = quantity_field("supply.subsonic_index", _SUPPLY_DEFAULTS["subsonic_index"])
    laminar_ratio: float = quantity_field("supply.laminar_ratio", _SUPPLY_DEFAULTS["laminar_ratio"])
    dead_volume_c: float = quantity_field("supply.dead_volume_c", _DEAD_DEFAULTS["c"])
    dead_volume_i: float = quantity_field("supply.dead_volume_i", _DEAD_DEFAULTS["i"])
    dead_volume_e: float = quantity_field("supply.dead_volume_e", _DEAD_DEFAULTS["e"])

    def build(self) -> bm.SupplyParameters:
        d = self.model_dump()
        dead = bm.DeadVolumes(d.pop("dead_volume_c"), d.pop("dead_volume_i"), d.pop("dead_volume_e"))
        return bm.SupplyParameters(**d, dead_volumes=dead)


ParameterValue = Annotated[float, Field(ge=-1e13, le=1e13)]
"""An effect's parameter value [SI]."""


def _exact_params(name: str, params: dict[str, float], names: tuple[str, ...]) -> tuple[float, ...]:
    """An effect's parameter values in its library's order; exactly its parameters, by name."""
    unknown = set(params) - set(names)
    missing = [q for q in names if q not in params]
    if unknown or missing:
        raise ValueError(f"`params` of {name} must be exactly {', '.join(names)}; "
                         f"missing {missing}, unknown {sorted(unknown)}")
    return tuple(params[q] for q in names)


class EffectIn(Builds):
    """An effect of the library (GET /api/v1/effects) with its parameter values [SI]."""

    name: str = Field(description="Effect name, e.g. 'friction', or 'data_driven'")
    params: dict[str, ParameterValue] = Field(
        description="Parameter values by name, in the units of GET /api/v1/effects")
    terms: list[str] = Field(default_factory=list, max_length=30, description="Selected terms (data_driven only)")

    def build(self) -> bm.Effect:
        from bifac3_model.model.effects import DATA_DRIVEN, LIBRARY

        if self.name == DATA_DRIVEN:
            if not self.terms:
                raise ValueError("`terms` of data_driven must name at least one term (without, it adds nothing)")
            twice = sorted({t for t in self.terms if self.terms.count(t) > 1})
            if twice:
                raise ValueError(f"`terms` lists {twice} more than once (each term's coefficient would be added twice)")
            missing = [t for t in self.terms if t not in self.params]
            if missing:
                raise ValueError(f"`params` lacks a coefficient for the terms {missing}")
            unused = sorted(set(self.params) - set(self.terms))
            if unused:
                raise ValueError(f"`params` has coefficients {unused} that `terms` does not list (they would be "
                                 "ignored): list them in `terms` or leave them out")
            return bm.Effect(self.name, tuple(self.params[t] for t in self.terms), tuple(self.terms))
        if self.name not in LIBRARY:
            raise ValueError(f"`name` {self.name!r} is not a known effect; known: {', '.join(LIBRARY)}, {DATA_DRIVEN}")
        if self.terms:
            raise ValueError(f"`terms` are the data_driven correction's; {self.name} takes only `params`")
        return bm.Effect(self.name, _exact_params(self.name, self.params, LIBRARY[self.name].params))


def _unique_effects(items: list[EffectIn]) -> list[EffectIn]:
    return unique_names(items, " (an effect listed twice would be added twice): give each effect once, with its "
                               "parameters")


Effects = Annotated[list[EffectIn], Field(default_factory=list, max_length=20), AfterValidator(_unique_effects)]


class SupplyEffectIn(Builds):
    """A supply-side effect (bifac3_model.supply.effects.SUPPLY_LIBRARY) with its parameter values [SI]."""

    name: str = Field(description="Supply effect name, e.g. 'valve_e', 'tubing_i', 'leak_c', 'heat_exchange'")
    params: dict[str, ParameterValue] = Field(
        description="Parameter values by name: times [s], volumes [m^3], conductances [m^3/(s Pa)], "
                    "ratio [-], resistance [Pa s/kg]")

    def build(self):
        from bifac3_model.supply.effects import SUPPLY_LIBRARY, SupplyEffect

        if self.name not in SUPPLY_LIBRARY:
            raise ValueError(f"`name` {self.name!r} is not a known supply effect; known: {', '.join(SUPPLY_LIBRARY)}")
        return SupplyEffect(self.name, _exact_params(self.name, self.params, SUPPLY_LIBRARY[self.name].params))


def _unique_supply_effects(items: list[SupplyEffectIn]) -> list[SupplyEffectIn]:
    return unique_names(items)


SupplyEffects = Annotated[list[SupplyEffectIn], Field(default_factory=list, max_length=20,
                                                      description="Supply-side effects (valves, tubes, leaks, heat "
                                                                  "exchange...) added to the supply model"),
                          AfterValidator(_unique_supply_effects)]


def build_supply_effects(items: list[SupplyEffectIn]) -> tuple:
    return tuple(e.build() for e in items)


def build_effects(effects: list[EffectIn]) -> tuple[bm.Effect, ...]:
    return tuple(e.build() for e in effects)


class ActuatorIn(Strict):
    """A preset, or explicit parts; explicit parts override the preset's."""

    preset: str | None = Field(None, max_length=64, description="Name of a preset (GET /api/v1/presets), e.g. "
                                                                "'prototype'")
    geometry: GeometryIn | None = None
    identified: IdentifiedIn | None = None
    supply: SupplyIn | None = None
    effects: Effects = Field(description="Effects added to the identified model (e.g. from the measured-data loop); "
                                         "measurement effects are ignored in simulations")

    @model_validator(mode="after")
    def _complete(self):
        if self.preset is not None and self.preset not in bm.PRESETS:
            raise ValueError(f"`preset` {self.preset!r} is unknown; known presets: {', '.join(bm.PRESETS)}")
        return self

    def parts(self, need_supply: bool = False):
        base = bm.PRESETS[self.preset] if self.preset else None
        geometry = self.geometry.build() if self.geometry else (base.geometry if base else None)
        identified = self.identified.build() if self.identified else (base.identified if base else None)
        supply = self.supply.build() if self.supply else (base.supply if base else None)
        missing = [n for n, v in (("geometry", geometry), ("identified", identified)) if v is None]
        if need_supply and supply is None:
            missing.append("supply")
        if missing:
            raise bm.InvalidInputError(missing[0], "is required (give it, or a `preset`)")
        return geometry, identified, supply


class PresetOut(BaseModel):
    name: str
    description: str
    geometry: dict[str, float] = Field(description="[m]")
    identified: dict[str, float] = Field(description="k [N/m], c_m [m], c_e and c_c [rad]")
    supply: dict[str, float] = Field(description="conductances [m^3/(s Pa)], dead volumes [m^3], b, gamma, m [-]")
