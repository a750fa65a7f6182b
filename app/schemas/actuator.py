"""The actuator as a request describes it: geometry, identified parameters, supply, effects, a preset."""

from __future__ import annotations

from typing import Annotated

from pydantic import AfterValidator, BaseModel, Field, model_validator

import bifac3_model as bm

from .common import Strict


class GeometryIn(Strict):
    r_e: float = Field(ge=1e-4, le=10, description="Connection radius of the external membrane [m]")
    r_i: float = Field(ge=1e-4, le=10, description="Connection radius of the intermediate membrane [m]")
    r_c: float = Field(ge=1e-4, le=10, description="Connection radius of the central membrane [m]")
    L_fe: float = Field(ge=1e-4, le=10, description="Fibre length of the external membrane [m]")
    L_fc: float = Field(ge=1e-4, le=10, description="Fibre length of the central membrane [m]")

    @model_validator(mode="after")
    def _physical(self):
        self.build()  # raises GeometryError naming the field
        return self

    def build(self) -> bm.Geometry:
        return bm.Geometry(r_e=self.r_e, r_i=self.r_i, r_c=self.r_c, L_fe=self.L_fe, L_fc=self.L_fc)


class GeometryOut(BaseModel):
    r_e: float = Field(description="Connection radius of the external membrane [m]")
    r_i: float = Field(description="Connection radius of the intermediate membrane [m]")
    r_c: float = Field(description="Connection radius of the central membrane [m]")
    L_fe: float = Field(description="Fibre length of the external membrane [m]")
    L_fc: float = Field(description="Fibre length of the central membrane [m]")


class IdentifiedIn(Strict):
    k: float = Field(ge=0, lt=1e9, description="Axial stiffness of the membranes, eq. (18) [N/m]")
    c_m: float = Field(gt=-10, lt=10, description="Offset of the elastic force, eq. (18) [m]")
    c_e: float = Field(gt=-1.5707, lt=1.5707, description="Angle correction of the external membrane, eq. (20) [rad]")
    c_c: float = Field(gt=-1.5707, lt=1.5707, description="Angle correction of the central membrane, eq. (19) [rad]")

    def build(self) -> bm.IdentifiedParameters:
        return bm.IdentifiedParameters(k=self.k, c_m=self.c_m, c_e=self.c_e, c_c=self.c_c)


class SupplyIn(Strict):
    conductance_c: float = Field(ge=0, lt=1e-3, description="Sonic conductance of the central port [m^3/(s Pa)]")
    conductance_i: float = Field(ge=0, lt=1e-3, description="Sonic conductance of the intermediate port [m^3/(s Pa)]")
    conductance_e: float = Field(ge=0, lt=1e-3, description="Sonic conductance of the external port [m^3/(s Pa)]")
    critical_pressure_ratio: float = Field(0.5, ge=0, lt=0.99, description="ISO 6358 critical pressure ratio b [-]")
    polytropic_index: float = Field(1.4, ge=1.0, le=1.4, description="Polytropic index gamma, eq. (5) [-]")
    subsonic_index: float = Field(0.5, gt=0, le=5, description="ISO 6358 subsonic index m [-]")
    laminar_ratio: float = Field(0.999, gt=0, lt=1, description="Pressure ratio above which the flow is laminar [-]")
    dead_volume_c: float = Field(0.0, ge=0, lt=1, description="Dead volume of the central chamber [m^3]")
    dead_volume_i: float = Field(0.0, ge=0, lt=1, description="Dead volume of the intermediate chamber [m^3]")
    dead_volume_e: float = Field(0.0, ge=0, lt=1, description="Dead volume of the external chamber [m^3]")

    @model_validator(mode="after")
    def _physical(self):
        self.build()
        return self

    def build(self) -> bm.SupplyParameters:
        d = self.model_dump()
        dead = bm.DeadVolumes(d.pop("dead_volume_c"), d.pop("dead_volume_i"), d.pop("dead_volume_e"))
        return bm.SupplyParameters(**d, dead_volumes=dead)


def _exact_params(name: str, params: dict[str, float], names: tuple[str, ...]) -> tuple[float, ...]:
    """An effect's parameter values in its library's order; exactly its parameters, by name."""
    unknown = set(params) - set(names)
    missing = [q for q in names if q not in params]
    if unknown or missing:
        raise ValueError(f"`params` of {name} must be exactly {', '.join(names)}; "
                         f"missing {missing}, unknown {sorted(unknown)}")
    return tuple(params[q] for q in names)


class EffectIn(Strict):
    """An effect of the library (GET /api/v1/effects) with its parameter values [SI]."""

    name: str = Field(description="Effect name, e.g. 'friction', or 'data_driven'")
    params: dict[str, Annotated[float, Field(ge=-1e13, le=1e13)]] = Field(
        description="Parameter values by name, in the units of GET /api/v1/effects")
    terms: list[str] = Field(default_factory=list, max_length=30, description="Selected terms (data_driven only)")

    @model_validator(mode="after")
    def _known(self):
        self.build()
        return self

    def build(self) -> bm.Effect:
        from bifac3_model.effects import DATA_DRIVEN, LIBRARY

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
    names = [e.name for e in items]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ValueError(f"names {twice} more than once (an effect listed twice would be added twice): give each "
                         "effect once, with its parameters")
    return items


Effects = Annotated[list[EffectIn], Field(default_factory=list, max_length=20), AfterValidator(_unique_effects)]


class SupplyEffectIn(Strict):
    """A supply-side effect (bifac3_model.supply_effects.SUPPLY_LIBRARY) with its parameter values [SI]."""

    name: str = Field(description="Supply effect name, e.g. 'valve_e', 'tubing_i', 'leak_c', 'heat_exchange'")
    params: dict[str, Annotated[float, Field(ge=-1e13, le=1e13)]] = Field(
        description="Parameter values by name: times [s], volumes [m^3], conductances [m^3/(s Pa)], "
                    "ratio [-], resistance [Pa s/kg]")

    @model_validator(mode="after")
    def _known(self):
        self.build()
        return self

    def build(self):
        from bifac3_model.supply_effects import SUPPLY_LIBRARY, SupplyEffect

        if self.name not in SUPPLY_LIBRARY:
            raise ValueError(f"`name` {self.name!r} is not a known supply effect; known: {', '.join(SUPPLY_LIBRARY)}")
        return SupplyEffect(self.name, _exact_params(self.name, self.params, SUPPLY_LIBRARY[self.name].params))


def _unique_supply_effects(items: list[SupplyEffectIn]) -> list[SupplyEffectIn]:
    names = [e.name for e in items]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ValueError(f"names {twice} more than once")
    return items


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
