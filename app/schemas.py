"""Request and response schemas (the edge of the API: SI units, every field documents its unit)."""

from __future__ import annotations

import enum
import types
import typing
from collections import abc
from typing import Annotated, Any, ClassVar, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, field_validator, model_validator

import bifac3_model as bm

MAX_POINTS = 100_000
"""Largest array accepted in one request (operating points, histories)."""
MAX_SAMPLES = 20_001
"""Largest number of output samples of a time response."""
MAX_SIMULATED_TIME = 5.0
"""Longest simulated time of one load simulation [s]."""


MAX_JSON_DEPTH = 32
"""Deepest nesting accepted in free-form JSON (a design's `results`); deeper gets 422 (300 levels
made the store's serialiser fail with 500)."""


def _has_nul(value) -> bool:
    """A NUL character in a string or a list's strings (one level: nested models check their own
    fields; free-form JSON is walked by :func:`plain_json`)."""
    if isinstance(value, str):
        return "\x00" in value
    if isinstance(value, list | tuple):
        if set(map(type, value)) <= _NOT_STRINGS:  # a list of numbers, looked at in C (200 points: 9 us, not 160)
            return False
        return any(isinstance(v, str) and "\x00" in v for v in value)
    return False


_NOT_STRINGS = {float, int, bool, type(None), list, dict}


def plain_json(value, name: str):
    """Free-form JSON as the API accepts it everywhere: at most MAX_JSON_DEPTH levels, finite
    numbers (NaN and infinity refused as in every other field, not stored as null), no NUL in a
    string. Walked without recursion. Returns ``value``; raises ValueError naming ``name``."""
    stack = [(value, 1)]
    while stack:
        v, depth = stack.pop()
        if depth > MAX_JSON_DEPTH:
            raise ValueError(f"`{name}` is nested more than {MAX_JSON_DEPTH} levels deep")
        if isinstance(v, float) and v != v or isinstance(v, float) and v in (float("inf"), float("-inf")):
            raise ValueError(f"`{name}` holds {v!r}: JSON has no NaN or infinity; give null or a number")
        if isinstance(v, str) and "\x00" in v:
            raise ValueError(f"`{name}` holds a string with a NUL character (\\0)")
        if isinstance(v, dict):
            for k, item in v.items():
                if "\x00" in str(k):
                    raise ValueError(f"`{name}` holds a key with a NUL character (\\0)")
                stack.append((item, depth + 1))
        elif isinstance(v, list | tuple):
            stack.extend((item, depth + 1) for item in v)
    return value


def _may_hold_text(annotation) -> bool:
    """Whether a field of this type accepts a free string, or a list of them (what :func:`_has_nul`
    looks into): a number, a bool, a literal, an enum, a dict or a nested model does not (a string
    there fails the field's own validation, and a nested model checks its own fields). Unknown
    types count as text."""
    if annotation in (str, Any, object):
        return True
    origin = typing.get_origin(annotation)
    if origin is Literal:
        return False
    if origin is Annotated:
        return _may_hold_text(typing.get_args(annotation)[0])
    if origin in (typing.Union, types.UnionType, list, tuple, set, frozenset, abc.Sequence):
        return any(_may_hold_text(a) for a in typing.get_args(annotation) if a is not Ellipsis)
    if origin is dict or annotation is type(None):
        return False
    if isinstance(annotation, type) and issubclass(annotation, (bool, int, float, enum.Enum, BaseModel, dict)):
        return False
    return True


def no_nul_text(value: str) -> str:
    """A query parameter's text without a NUL character (the store cannot keep one)."""
    if "\x00" in value:
        raise ValueError("contains a NUL character (\\0), which no field accepts")
    return value


Text = Annotated[str, AfterValidator(no_nul_text)]
"""Free text outside a body model (a query parameter), refused with a NUL as the models' strings are."""


class Strict(BaseModel):
    """Base: unknown fields rejected, NaN and infinity rejected (JSON has neither), and no NUL
    character in any string (PostgreSQL cannot store one: a name with it answered 500)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, strict=True)
    _text_fields: ClassVar[frozenset[str]] = frozenset()

    @classmethod
    def __pydantic_init_subclass__(cls, **kwargs):
        super().__pydantic_init_subclass__(**kwargs)
        # the fields a NUL could reach the store through; the 200-point arrays of /forces are not
        # looked at (a tenth of its validation time)
        cls._text_fields = frozenset(name for name, field in cls.model_fields.items()
                                     if _may_hold_text(field.annotation))

    @model_validator(mode="before")
    @classmethod
    def _no_nul(cls, data):
        if isinstance(data, dict):
            for key, value in data.items():
                if key in cls._text_fields and _has_nul(value):
                    raise ValueError(f"`{key}` contains a NUL character (\\0), which no field accepts")
        return data


class ErrorDetail(BaseModel):
    loc: list[str | int] = Field(description="Where the problem is: body, then the field path")
    msg: str = Field(description="What is wrong and why")
    type: str


class ErrorResponse(BaseModel):
    detail: list[ErrorDetail]


MIN_GAUGE = -bm.P_ATM + 1000.0
"""Lowest gauge pressure accepted: 1 kPa absolute."""
MAX_GAUGE = 1e8
"""Highest gauge pressure accepted [Pa]."""
MIN_LENGTH, MAX_LENGTH = 1e-6, 10.0
"""Range of a plate distance accepted [m]."""
MAX_RECORDED_TIME = 1e3
"""Largest magnitude of a sample time of a recorded run [s]."""
MAX_CAMPAIGN_VALUE = 1e9
"""Largest magnitude of a time [s] or force [N] of a static campaign."""
Pressure = Annotated[float, Field(ge=MIN_GAUGE, le=MAX_GAUGE, description="Gauge pressure [Pa]")]


# --- actuator description -----------------------------------------------------------------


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
    names = [e.name for e in items]
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ValueError(f"names {twice} more than once (an effect listed twice would be added twice): give each "
                         "effect once, with its parameters")
    return items


Effects = Annotated[list[EffectIn], Field(default_factory=list, max_length=20), AfterValidator(_unique_effects)]


class SupplyEffectIn(Strict):
    """A supply-side effect (bifac3_model.supply.effects.SUPPLY_LIBRARY) with its parameter values [SI]."""

    name: str = Field(description="Supply effect name, e.g. 'valve_e', 'tubing_i', 'leak_c', 'heat_exchange'")
    params: dict[str, Annotated[float, Field(ge=-1e13, le=1e13)]] = Field(
        description="Parameter values by name: times [s], volumes [m^3], conductances [m^3/(s Pa)], "
                    "ratio [-], resistance [Pa s/kg]")

    @model_validator(mode="after")
    def _known(self):
        self.build()
        return self

    def build(self):
        from bifac3_model.supply.effects import SUPPLY_LIBRARY, SupplyEffect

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


class WarningOut(BaseModel):
    code: str = Field(description="Stable identifier of the failed assumption")
    message: str
    count: int = Field(description="Number of points concerned (of those returned)")
    indices: list[int] = Field(description="First (at most 20) indices of the points concerned")
    axis: Literal["L", "t", "index"] = Field(
        "index", description="What `ranges` are measured in: L [m], t [s], or the points' order")
    ranges: list[tuple[float, float]] = Field(
        default_factory=list, description="Every stretch concerned, as (first, last) values of `axis` [m or s]; "
        "a time response's are found on the solver's own fine grid, so they do not depend on the samples asked for")


_WARNING_FIELDS = tuple(WarningOut.model_fields)


def warning_objects(warnings) -> list[dict]:
    """The warnings (bifac3_model.ValidityWarning) as the JSON objects of WarningOut, its fields in its order,
    without building the models: for an answer serialised directly (/forces)."""
    return [{f: getattr(w, f) for f in _WARNING_FIELDS} for w in warnings]


def warnings_out(warnings) -> list[WarningOut]:
    return [WarningOut(**o) for o in warning_objects(warnings)]


# --- forces -------------------------------------------------------------------------------
#
# The big arrays stop at their first bad element (fail_fast): without it 400 000 NaN give as many errors,
# which take pydantic and FastAPI seconds and most of a gigabyte to list.

FloatArray = Annotated[list[float], Field(min_length=1, max_length=MAX_POINTS, fail_fast=True)]
LengthArray = Annotated[list[Annotated[float, Field(ge=MIN_LENGTH, le=MAX_LENGTH)]],
                        Field(min_length=1, max_length=MAX_POINTS, fail_fast=True)]
PressureArray = Annotated[list[Pressure], Field(min_length=1, max_length=MAX_POINTS, fail_fast=True)]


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
                    "damping) [m/s]; the direction of motion is tanh(dL_dt / 0.1 mm/s)")
    direction: list[Annotated[float, Field(ge=-1, le=1)]] | None = Field(
        None, max_length=MAX_POINTS, fail_fast=True,
        description="Direction of motion given explicitly (-1 shortening, 0 at rest, "
                    "+1 extending) instead of `dL_dt`")
    t: list[Annotated[float, Field(ge=-1e9, le=1e9)]] | None = Field(
        None, max_length=MAX_POINTS, fail_fast=True,
        description="Time of each point [s], strictly increasing: the points are a "
                    "recorded time series, whose smoothed velocity gives the velocity "
                    "and direction of motion when neither `dL_dt` nor `direction` is "
                    "given (as the measured-data loop does); needed by the time "
                    "effects (load_cell_lag, load_cell_drift)")

    @model_validator(mode="after")
    def _same_length(self):
        n = len(self.L)
        if self.dL_dt is not None and self.direction is not None:
            raise ValueError("give the direction of motion as `dL_dt` or as `direction`, not both")
        k = next((j for j in range(1, len(self.t)) if self.t[j] <= self.t[j - 1]), None) if self.t else None
        if k is not None:
            raise ValueError(f"`t` must be strictly increasing: t[{k}] = {self.t[k]} s follows t[{k - 1}] = "
                             f"{self.t[k - 1]} s")
        for name in ("p_c", "p_i", "p_e", "dL_dt", "direction", "t"):
            if getattr(self, name) is None:
                continue
            if len(getattr(self, name)) != n:
                raise ValueError(f"`{name}` has {len(getattr(self, name))} values but `L` has {n}: "
                                 "every array must have the same length")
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


# --- rapid design -------------------------------------------------------------------------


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
        from bifac3_model.design.requirements import RapidRequirements

        return RapidRequirements(**self.model_dump(include=set(RapidIn.model_fields)), **extra)


RequirementsIn = RapidIn
"""The requirements object that lives with a design through the three stages."""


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
    r: float = Field(ge=1e-4, le=10, description="Connection radius [m]")
    L_f: float = Field(ge=1e-4, le=10, description="Fibre length [m]")


class RapidEvaluateOut(BaseModel):
    point: RapidPointOut
    curves: CurvesOut


# --- detailed design and identified characteristics ---------------------------------------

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


# --- dynamics -----------------------------------------------------------------------------


class StepIn(ActuatorIn):
    supply_effects: SupplyEffects
    mode: Literal["tension", "compression_a", "compression_b"]
    supply_pressure: float = Field(ge=MIN_GAUGE, le=1e7, description="Supply step from ambient [Pa gauge]")
    L: float = Field(ge=1e-6, le=10, description="Fixed plate distance [m]")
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


class LoadIn(Strict):
    mass: float = Field(ge=1e-4, le=1e6, description="Moving mass [kg]")
    stiffness: float = Field(0.0, ge=0, lt=1e10, description="Spring rate [N/m]")
    spring_length: float = Field(0.0, ge=0, lt=100, description="Free length of that spring [m]")
    damping: float = Field(0.0, ge=0, lt=1e8, description="Viscous damping [N s/m]")
    external_force: HistoryIn | None = Field(None, description="External force, extending positive [N]")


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
    duration: float = Field(gt=0, le=MAX_SIMULATED_TIME, description="Simulated time [s]")
    L0: float = Field(ge=1e-6, le=10, description="Initial plate distance [m]")
    v0: float = Field(0.0, gt=-100, lt=100, description="Initial dL/dt [m/s]")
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


SampleArray = Annotated[list[Annotated[float, Field(ge=-MAX_RECORDED_TIME, le=MAX_RECORDED_TIME)]],
                        Field(min_length=2, max_length=MAX_SAMPLES, fail_fast=True)]
RecordedPressures = Annotated[list[Pressure], Field(min_length=2, max_length=MAX_SAMPLES, fail_fast=True)]
RecordedLengths = Annotated[list[Annotated[float, Field(ge=MIN_LENGTH, le=MAX_LENGTH)]],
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
        n = len(self.t)
        for name in ("L", "ps_c", "ps_i", "ps_e"):
            if len(getattr(self, name)) != n:
                raise ValueError(f"`{name}` has {len(getattr(self, name))} values but `t` has {n}: "
                                 "one value per sample time")
        bad = next((k for k in range(1, n) if self.t[k] <= self.t[k - 1]), None)
        if bad is not None:
            raise ValueError(f"`t` must be strictly increasing: t[{bad}] = {self.t[bad]!r} s follows "
                             f"t[{bad - 1}] = {self.t[bad - 1]!r} s")
        return self


class ReplayOut(BaseModel):
    t: list[float] = Field(description="The sample times, as given [s]")
    p_c: list[float] = Field(description="Modelled central chamber gauge pressure [Pa]")
    p_i: list[float] = Field(description="Modelled intermediate chamber gauge pressure [Pa]")
    p_e: list[float] = Field(description="Modelled external chamber gauge pressure [Pa]")
    F: list[float] = Field(description="Modelled actuator force, tensile positive [N]")
    warnings: list[WarningOut]


# --- presets ------------------------------------------------------------------------------


class PresetOut(BaseModel):
    name: str
    description: str
    geometry: dict[str, float] = Field(description="[m]")
    identified: dict[str, float] = Field(description="k [N/m], c_m [m], c_e and c_c [rad]")
    supply: dict[str, float] = Field(description="conductances [m^3/(s Pa)], dead volumes [m^3], b, gamma, m [-]")


# --- designs ------------------------------------------------------------------------------


class DesignContent(Strict):
    """Everything a user keeps of a design: the inputs of each stage and the chosen results."""

    rapid: RapidIn | None = Field(None, description="Rapid-design requirements")
    chosen_point: dict[str, float] | None = Field(None, description="Chosen (r, L_f) and what came with it [SI]")
    detailed: DetailedIn | None = Field(None, description="Detailed-design inputs")
    identified: ActuatorIn | None = Field(None, description="Identified-evaluation inputs")
    results: dict[str, Any] = Field(default_factory=dict, description="Chosen results, free-form JSON (at most 32 "
                                    "levels deep, finite numbers)")
    notes: str = Field("", max_length=20_000)

    @model_validator(mode="after")
    def _plain(self):
        plain_json(self.results, "results")
        plain_json(self.chosen_point, "chosen_point")
        return self


class DesignIn(Strict):
    name: str = Field(min_length=1, max_length=200, description="Name shown to the user")
    content: DesignContent = Field(default_factory=DesignContent)


class DesignUpdate(DesignIn):
    version: int | None = Field(None, ge=1, description="If given, the update fails with 409 unless the stored "
                                                        "design still has this version (no lost updates)")


class DesignSummary(BaseModel):
    id: str
    name: str
    version: int
    created_at: str
    updated_at: str


class DesignOut(DesignSummary):
    content: DesignContent


class DesignExport(Strict):
    format: Literal["bifac3-design"] = "bifac3-design"
    format_version: Literal[1] = 1
    name: str = Field(min_length=1, max_length=200)
    content: DesignContent
    exported_at: str | None = None


# --- measured data -------------------------------------------------------------------------


class DataIn(Strict):
    t: FloatArray = Field(description="Time [s]")
    L: LengthArray = Field(description="Plate distance [m]")
    p_c: PressureArray = Field(description="[Pa gauge]")
    p_i: PressureArray = Field(description="[Pa gauge]")
    p_e: PressureArray = Field(description="[Pa gauge]")
    F: FloatArray = Field(description="Measured force, tensile positive [N]")

    @model_validator(mode="after")
    def _same_length(self):
        n = len(self.t)
        for name in ("L", "p_c", "p_i", "p_e", "F"):
            if len(getattr(self, name)) != n:
                raise ValueError(f"`{name}` has {len(getattr(self, name))} values but `t` has {n}")
        if n < 10:
            raise ValueError(f"`t` has {n} samples; at least 10 are needed")
        if any(abs(v) > MAX_CAMPAIGN_VALUE for v in self.F) or any(abs(v) > MAX_CAMPAIGN_VALUE for v in self.t):
            raise ValueError(f"`F` and `t` must be below {MAX_CAMPAIGN_VALUE:g} in magnitude")
        return self

    def build(self) -> bm.Dataset:
        return bm.Dataset(**self.model_dump())


DatasetKind = Literal["static", "transient"]


class RunSummary(BaseModel):
    run: int = Field(description="Run id, as in the file's `run` column")
    mode: str = Field(description="Operating mode, from which ports the run supplies (tension, compression_a, "
                                  "compression_b; exhausted when none, other for a pattern no mode has)")
    n_samples: int = Field(description="Samples of the run")
    duration: float = Field(description="Time from the run's first sample to its last [s]")


class DatasetSummary(BaseModel):
    id: str
    name: str
    kind: DatasetKind = Field(description="'static': a campaign of (quasi-)static sweeps, for the fit and the "
                                          "measured-data loop; 'transient': recorded supply transients in runs")
    n_samples: int = Field(description="Samples, all runs together for a transient dataset")
    created_at: str
    modes: dict[str, int] = Field(description="Samples per operating mode: static, detected from each sample's "
                                              "pressures; transient, the mode of the sample's run")
    sweeps: int | None = Field(None, description="Number of detected sweeps (static datasets; null for transient)")
    n_runs: int | None = Field(None, description="Number of runs (transient datasets; null for static)")
    runs: list[RunSummary] | None = Field(None, description="Each run in file order: id, mode, samples, duration "
                                                            "(transient datasets; null for static)")


class DatasetOut(DatasetSummary):
    data: dict[str, list[int] | list[float]] = Field(
        description="SI arrays: t [s] (restarting in each run of a transient dataset), L [m], p_c, p_i, p_e "
                    "[Pa gauge], F [N]; transient datasets also have run (the integer run id of each sample) and "
                    "ps_c, ps_i, ps_e, the supply pressures upstream of each port's valve [Pa gauge]")


class MeasuredIn(Strict):
    geometry: GeometryIn
    dataset_id: str | None = Field(None, max_length=64, description="A stored dataset (POST /api/v1/datasets)")
    data: DataIn | None = Field(None, description="Or the data inline, SI")

    @model_validator(mode="after")
    def _one_source(self):
        if (self.dataset_id is None) == (self.data is None):
            raise ValueError("give exactly one of `dataset_id` and `data`")
        return self


class LoopIn(MeasuredIn):
    heldout_dataset_id: str | None = Field(None, max_length=64, description="A separate held-out dataset; "
                                           "without it every 4th pair of sweeps is held out")
    candidates: list[str] | None = Field(None, max_length=20, description="Restrict the candidate effects")
    alpha: float = Field(1e-3, gt=0, lt=0.5, description="Level of the Holm-corrected score test [-]")

    @model_validator(mode="after")
    def _known_candidates(self):
        from bifac3_model.model.effects import LIBRARY

        unknown = [c for c in (self.candidates or []) if c not in LIBRARY]
        if unknown:
            raise ValueError(f"`candidates` names unknown effects {unknown}; known: {', '.join(LIBRARY)}")
        return self


class FitIn(MeasuredIn):
    method: Literal["joint", "sequential"] = Field("joint", description="Joint bounded least squares, or the "
                                                   "paper's sequential procedure (k, c_m; then c_e; then c_c)")


class FitOut(BaseModel):
    params: dict[str, float] = Field(description="k [N/m], c_m [m], c_e, c_c [rad], effect parameters [SI]")
    stderr: dict[str, float]
    correlation: dict[str, Any] = Field(description="names and matrix")
    rmse: float = Field(description="[N]")
    warnings: list[str]


class MetricsOut(BaseModel):
    rmse: float
    mae: float
    max_error: float
    rmse_percent: float
    mae_percent: float
    max_percent: float
    n: int
    rmse_inliers: float = Field(description="RMSE over the samples not flagged as outliers [N]")
    robust_scale: float = Field(description="1.4826 x the median absolute deviation of the error [N]")
    n_outliers: int


class OutliersOut(BaseModel):
    threshold: float = Field(description="|residual| / its robust standard deviation beyond which a sample is an "
                                         "outlier [-]")
    count: int
    train_indices: list[int] = Field(description="Flagged training samples: indices into the dataset, 0-based, in "
                                                 "time order")
    heldout_indices: list[int] = Field(description="Flagged held-out samples: indices into the held-out dataset (or "
                                                   "into the one dataset when the held-out sweeps come from it)")


class EquivalentOut(BaseModel):
    effects: list[dict[str, Any]] = Field(description="The set's effects with their fitted parameters [SI]")
    heldout_rmse: float = Field(description="[N], on the held-out samples not flagged as outliers")
    train_rmse: float = Field(description="[N]")
    differs: list[str] = Field(description="Effects in this set and not in the loop's, or the other way round")
    tell_apart: str = Field(description="The measurements that would tell this set from the loop's")


class HeldoutOut(BaseModel):
    before_rmse: float = Field(description="[N]")
    after_rmse: float = Field(description="[N]")
    before: MetricsOut
    after: MetricsOut
    n_samples: int


class TrainOut(BaseModel):
    before: MetricsOut
    after: MetricsOut
    n_samples: int


class EffectOut(BaseModel):
    name: str
    params: dict[str, float]
    stderr: dict[str, float]
    kind: str
    evidence: dict[str, Any]


class ModelOut(BaseModel):
    model: Literal["identified"] = "identified"
    identified: dict[str, float]
    effects: list[dict[str, Any]]
    measured: bool = Field(description="true: what the test bench reads (sensor effects, pressure noise) - the "
                                       "loop's own predictions; false: the force the actuator exerts")
    pressure_noise: list[float] = Field(description="Noise of the measured membrane pressure differences "
                                                    "(p_i - p_c, p_e) the fit averaged over [Pa]")


class LoopOut(BaseModel):
    baseline: FitOut
    final: FitOut
    heldout: HeldoutOut
    train: TrainOut
    effects: list[EffectOut]
    rejected: dict[str, str]
    parameter_movement: dict[str, dict[str, float]]
    prediction_band_95: dict[str, float] = Field(description="Half-width of the 95 % band on held-out data [N]")
    diagnostics: dict[str, Any]
    steps: list[dict[str, Any]]
    physical_explanation: bool
    outliers: OutliersOut
    equivalent_explanations: list[EquivalentOut] = Field(
        description="Other sets of effects that predict the held-out data as well as the loop's (the data cannot tell "
                    "them apart), the fewest effects first")
    conclusion: str
    model: ModelOut = Field(description="Ready for POST /api/v1/forces (model 'identified')")
    figures: dict[str, Any] | None = Field(None, description="Plotly figures of the report")


class ResponseTimeIn(Strict):
    mode: Literal["tension", "compression_a", "compression_b"]
    supply_pressure: float = Field(ge=1e3, le=1e7, description="[Pa gauge]")
    L: float = Field(ge=1e-4, le=10, description="[m]")
    t99: float = Field(gt=1e-4, le=100, description="Measured response time [s]")


class MeasuredStepIn(Strict):
    mode: Literal["tension", "compression_a", "compression_b"]
    supply_pressure: float = Field(ge=1e3, le=1e7, description="[Pa gauge]")
    L: float = Field(ge=1e-4, le=10, description="[m]")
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
        if (self.response_times is None) == (self.step is None):
            raise ValueError("give exactly one of `response_times` and `step`")
        return self


class SupplyFitOut(BaseModel):
    supply: dict[str, float]
    free: list[str]
    relative_error: list[float] | None = Field(None, description="Per response time, model/measured - 1 [-]")
    rmse_pressure: float | None = Field(None, description="RMS pressure error of a fitted step [Pa]")
    message: str


# --- the supply loop and jobs ------------------------------------------------------------------

MAX_TRANSIENT_SAMPLES = 200_000
"""Most samples, all runs together, of inline transient data."""


def _transient(item):
    return Annotated[list[item], Field(min_length=2, max_length=MAX_TRANSIENT_SAMPLES, fail_fast=True)]


_Time = Annotated[float, Field(ge=-MAX_RECORDED_TIME, le=MAX_RECORDED_TIME)]
_Length = Annotated[float, Field(ge=MIN_LENGTH, le=MAX_LENGTH)]
_Force = Annotated[float, Field(ge=-MAX_CAMPAIGN_VALUE, le=MAX_CAMPAIGN_VALUE)]
TimeSeries, LengthSeries, PressureSeries, ForceSeries = (_transient(x) for x in (_Time, _Length, Pressure, _Force))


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
    supply: SupplyIn | None = Field(None, description="Starting values of the supply parameters; the prototype's "
                                                      "if absent")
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

        if (self.dataset_id is None) == (self.data is None):
            raise ValueError("give exactly one of `dataset_id` and `data`")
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


class SupplyModelOut(BaseModel):
    supply: dict[str, float] = Field(description="Ready for the `supply` of /identified/step, /simulate, /replay")
    supply_effects: list[dict[str, Any]] = Field(description="Ready for their `supply_effects`")


class SupplyLoopOut(BaseModel):
    baseline: SupplyFitPart
    final: SupplyFitPart
    heldout: SupplyHeldoutOut
    train_runs: list[int]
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


JobStatus = Literal["queued", "running", "done", "failed", "cancelled", "interrupted"]


class JobState(BaseModel):
    """What every job says of itself (a job of /api/v1/jobs, a loop of /api/v1/loops)."""

    id: str
    status: JobStatus
    progress: float = Field(description="Fraction done [-]")
    message: str = Field(description="What it is doing now, or how it ended")
    cancel_requested: bool
    created_at: str
    updated_at: str
    error: dict[str, Any] | None = Field(None, description="Why it failed: loc, msg, type")


class JobOut(JobState):
    kind: str = Field(description="What the job does, e.g. 'supply_loop'")
    result: dict[str, Any] | None = Field(None, description="The answer, once done (the endpoint's own response)")


class LoopJobOut(JobState):
    report: dict[str, Any] | None = Field(None, description="The loop's report once done (as POST "
                                                            "/api/v1/identified/loop answers)")


# --- studies -----------------------------------------------------------------------------------


class StudyPointIn(Strict):
    mode: Literal["tension", "compression_a", "compression_b"]
    L: float = Field(ge=1e-6, le=10, description="Plate distance [m]")
    supply_pressure: float = Field(ge=1e3, le=1e7, description="Supply pressure [Pa gauge], at least 1 kPa: the "
                                   "force at it, the isometric step to it (a step of a few Pa settles at once)")
    force_at_least: float | None = Field(None, ge=0, le=1e8, description="Requirement: the force in the mode's "
                                         "direction (a pull in tension, a push in compression) at least [N]")
    t99_at_most: float | None = Field(None, gt=0, le=1e3, description="Requirement: t99 at most [s]")


class CovarianceIn(Strict):
    names: list[Literal["k", "c_m", "c_e", "c_c"]] = Field(min_length=1, max_length=4)
    matrix: list[list[Annotated[float, Field(ge=-1e12, le=1e12)]]] = Field(
        description="Covariance of the named identified parameters (SI: N/m, m, rad), e.g. a fit's")


STUDIES_KEPT = 20
"""Studies kept with a design (the newest)."""


class StudyBaseIn(ActuatorIn):
    """What every study takes: the actuator given by ``preset`` and/or explicit parts (no effects: the
    batched core has none), a seed, and optionally a saved design to store the result with."""

    seed: int = Field(0, ge=0, le=2**32 - 1, description="Seed of the draws: the same seed gives the same study")
    design_id: str | None = Field(None, min_length=1, max_length=64, description=(
        "A saved design (yours) to store the result with, in its `content.results.studies` (the newest "
        f"{STUDIES_KEPT} kept)"))

    effects: list = Field(default_factory=list, max_length=20, description=(
        "Not in the studies' batched model yet: leave it out (or send []); a study evaluates the identified "
        "model without the measured-data loop's effects"))

    @field_validator("effects")
    @classmethod
    def _no_effects(cls, effects):
        if effects:
            raise ValueError("`effects` are not in the studies' batched model yet: leave them out")
        return effects


class ToleranceStudyIn(StudyBaseIn):
    kind: Literal["tolerance"] = Field(description="Monte Carlo over manufacturing tolerances")
    samples: int = Field(ge=2, le=1_000_000, description="Actuators drawn")
    tolerances: dict[str, Annotated[float, Field(ge=0, le=1e6)]] = Field(
        default_factory=dict, max_length=9,
        description="Standard deviation of each of r_e, r_i, r_c, L_fe, L_fc [m], k [N/m], c_m [m], c_e, c_c [rad]")
    points: list[StudyPointIn] = Field(min_length=1, max_length=50, description="Working points")
    covariance: CovarianceIn | None = Field(None, description="Identified parameters drawn jointly from it "
                                                              "instead of their own tolerances (a parameter "
                                                              "named here takes no tolerance)")

    @model_validator(mode="after")
    def _known_tolerances(self):
        from bifac3_model.studies import TOLERANCES

        unknown = sorted(set(self.tolerances) - set(TOLERANCES))
        if unknown:
            raise ValueError(f"`tolerances` names {unknown}; known: {', '.join(TOLERANCES)}")
        return self


Bound = Annotated[list[Annotated[float, Field(ge=-1e6, le=1e6)]], Field(min_length=2, max_length=2,
                                                                        description="[low, high] (SI)")]
StudyInput = Literal["r_e", "r_i", "r_c", "L_fe", "L_fc", "k", "c_m", "c_e", "c_c"]


class SensitivityStudyIn(StudyBaseIn):
    kind: Literal["sensitivity"] = Field(description="Global sensitivity: Sobol indices or Morris screening")
    method: Literal["sobol", "morris"] = Field("sobol", description="'sobol': first-order and total indices "
                                               "(Saltelli); 'morris': elementary effects mu*, sigma")
    samples: int = Field(ge=2, le=1_000_000, description="Sobol: the base sample N, a power of 2 (N (d + 2) "
                         "evaluations); Morris: trajectories, 4 to 10 000 (d + 1 evaluations each)")
    bounds: dict[StudyInput, Bound] = Field(min_length=1, max_length=9, description=(
        "The inputs varied, each uniform over [low, high]: r_e, r_i, r_c, L_fe, L_fc [m], k [N/m], c_m [m], c_e, "
        "c_c [rad]; the others keep their nominal values"))
    points: list[StudyPointIn] = Field(min_length=1, max_length=10, description="Working points: the force and "
                                       "t99 at each are the outputs")


ParetoVariable = Literal["r_e", "dr_e", "dr_i", "L_f", "C"]
ParetoObjective = Literal["outer_diameter", "length", "tensile_force", "compressive_force", "t99", "air_per_cycle"]


class ParetoStudyIn(StudyBaseIn):
    kind: Literal["pareto"] = Field(description="Multi-objective design optimisation (NSGA-II)")
    requirements: RapidIn = Field(description="What the designs must meet (forces with the safety factor, "
                                              "envelope, response time) over the stroke")
    objectives: list[ParetoObjective] = Field(min_length=2, max_length=6, description=(
        "outer_diameter [m], length [m], t99 [s], air_per_cycle [m^3 of free air] are minimised; tensile_force, "
        "compressive_force (the smallest over the stroke) [N] maximised"))
    bounds: dict[ParetoVariable, Bound] | None = Field(None, description=(
        "[low, high] of r_e, dr_e = r_e - r_i, dr_i = r_i - r_c, L_f [m], C (every port) [m^3/(s Pa)]; each one "
        "not given keeps its default: half to twice the actuator's r_e and L_f, a quarter to four times its gaps, "
        "a tenth to ten times its largest port's C"))
    population: int = Field(48, ge=4, le=1000)
    generations: int = Field(60, ge=1, le=2000)


class ValveStudyIn(StudyBaseIn):
    kind: Literal["valves"] = Field(description="The smallest port conductances meeting target t99s")
    targets: dict[Literal["tension", "compression_a", "compression_b"], Annotated[float, Field(gt=0, le=1000)]] = \
        Field(min_length=1, description="Target t99 per mode [s]")
    L: float = Field(ge=1e-6, le=10, description="Plate distance of the isometric step [m]")
    supply_pressure: float = Field(ge=1e3, le=1e7, description="Step to this supply pressure [Pa gauge], at least "
                                                               "1 kPa")
    span: list[Annotated[float, Field(gt=0, le=1e4)]] = Field(
        [0.02, 50.0], min_length=2, max_length=2, description="[low < 1, high > 1]: factors of the present "
        "conductances the curve t99(C) spans")


STUDY_KINDS = ("tolerance", "sensitivity", "pareto", "valves")
StudyIn = Annotated[ToleranceStudyIn | SensitivityStudyIn | ParetoStudyIn | ValveStudyIn, Field(discriminator="kind")]


class DistributionOut(BaseModel):
    """Statistics over the valid drawn actuators (null when none is)."""

    mean: float | None
    std: float | None
    p05: float | None = Field(description="5 % percentile")
    p50: float | None = Field(description="Median")
    p95: float | None = Field(description="95 % percentile")


class StudyPointOut(BaseModel):
    mode: str
    L: float = Field(description="[m]")
    supply_pressure: float = Field(description="[Pa gauge]")
    force: DistributionOut = Field(description="Force at the supply pressure [N]")
    t99: DistributionOut = Field(description="Isometric step's t99 [s]")
    stroke: DistributionOut = Field(description="Tensile stroke at the supply pressure (identified model) [m]")
    valid: int = Field(description="Drawn actuators the model describes at this point (the others are left out)")
    p_meets: float | None = Field(None, description="Fraction of them meeting the point's requirements (the force "
                                                    "in the mode's direction: a pull in tension, a push in "
                                                    "compression)")
    notes: list[str] = Field(default_factory=list, description="What to know about these figures (actuators left "
                                                                "out, strokes not defined)")


class StudyResultBase(BaseModel):
    seed: int
    engine: str = Field(description="Where it ran: 'local' (this server's threads) or 'dask' (a cluster)")
    workers: int = Field(description="Workers that ran it")
    figures: dict[str, Any] = Field(default_factory=dict, description="Plotly figures")
    design_id: str | None = Field(None, description="The design it was stored with")
    stored: str | None = Field(None, description="Whether it was stored with the design, and if not why")
    notes: list[str] = Field(default_factory=list, description="What to know about the result (an empty front, "
                                                                "wide intervals...)")


class ToleranceResultOut(StudyResultBase):
    kind: Literal["tolerance"]
    samples: int
    tolerances: dict[str, float]
    points: list[StudyPointOut]


class IndicesOut(BaseModel):
    output: str = Field(description="The output: force or t99 at a working point")
    unit: str
    indices: dict[str, dict[str, float | None]] = Field(description=(
        "Per input: Sobol S1, S1_conf, ST, ST_conf (conf: half-width of the 95 % interval) or Morris mu_star, "
        "mu_star_conf, sigma, mu (in the output's unit)"))


class SensitivityResultOut(StudyResultBase):
    kind: Literal["sensitivity"]
    method: str
    samples: int
    evaluations: int = Field(description="Model evaluations per working point")
    bounds: dict[str, tuple[float, float]]
    outputs: list[IndicesOut]


class ParetoResultOut(StudyResultBase):
    kind: Literal["pareto"]
    objectives: list[str]
    bounds: dict[str, tuple[float, float]]
    designs: list[dict[str, float | None]] = Field(description=(
        "The front, in order of the first objective: r_e, r_i, r_c, L_fe, L_fc [m], C [m^3/(s Pa)] and every "
        "objective's value (SI)"))
    evaluations: int
    population: int
    generations: int


class ValveModeOut(BaseModel):
    mode: str
    target: float = Field(description="Target t99 [s]")
    ports: list[str] = Field(description="The ports the mode fills, scaled together")
    factor: float | None = Field(description="Smallest factor of their present C that meets the target (null: not "
                                             "within the span)")
    conductances: dict[str, float] | None = Field(description="Sized C per port [m^3/(s Pa)]")
    diameters: dict[str, float] | None = Field(description="Ideal orifice of the same choked flow, per port [m]")
    t99_check: float | None = Field(description="t99 of the sized supply by the single step response [s]")
    t99_present: float = Field(description="t99 with the present conductances [s]")
    curve: dict[str, list[float | None]] = Field(description="factor, C (the first port's) [m^3/(s Pa)], t99 [s]")
    note: str | None = Field(None, description="Why `factor` is null: met even at the span's smallest factor, or "
                                               "not reached at its largest")


class ValveResultOut(StudyResultBase):
    kind: Literal["valves"]
    L: float
    supply_pressure: float
    modes: list[ValveModeOut]


StudyResultOut = Annotated[ToleranceResultOut | SensitivityResultOut | ParetoResultOut | ValveResultOut,
                           Field(discriminator="kind")]


class StudyJobOut(JobState):
    kind: str
    engine: str = Field(description="Where it runs: 'local' or 'dask'")
    result: StudyResultOut | None = Field(None, description="Once done")


# --- the design summary and report --------------------------------------------------------


class EnvelopeOut(BaseModel):
    outer_diameter: float = Field(description="2 (r_e + the external membrane's bulge) at the shortest working "
                                              "length [m]")
    length: float = Field(description="Longest working plate distance L_max [m]")
    L_min: float = Field(description="Shortest working plate distance, where the diameter is taken [m]")


class SummaryForcesOut(BaseModel):
    pressure: float = Field(description="The requirement's supply pressure [Pa gauge]")
    min_tensile: float = Field(description="Smallest tension force over the working stroke, ideal model [N]")
    min_compressive: float = Field(description="Smallest push (magnitude) of the compression mode over the "
                                               "working stroke, ideal model [N]")
    compression_mode: Literal["compression_a", "compression_b"]


class ModeValues(BaseModel):
    tension: float | None = None
    compression_a: float | None = None
    compression_b: float | None = None


class SummaryStepsOut(BaseModel):
    pressure: float = Field(description="Supply step from ambient [Pa gauge]")
    L: float = Field(description="Fixed plate distance [m]")
    t99: ModeValues = Field(description="Time to reach and stay within 1 % of the final force change, per mode "
                                        "[s]; null: the step did not settle (see `notes`)")
    F_final: ModeValues = Field(description="Force at equilibrium per mode, tensile positive [N]")


class DesignSummaryOut(BaseModel):
    id: str
    name: str
    version: int = Field(description="The design's version (GET /designs/{id})")
    model_version: str = Field(description="Version of the installed bifac3 package that computed this")
    geometry: GeometryOut = Field(description="content.detailed's geometry, else content.identified's, else its "
                                              "preset's [m]")
    requirements: RequirementsIn | None = Field(description="content.rapid (null: none)")
    check: DetailedCheckOut | None = Field(description="POST /detailed/check, ideal model (null without "
                                                       "requirements)")
    check_identified: DetailedCheckOut | None = Field(
        description="The same with the identified model, the design's identified parameters and supply (the "
                    "prototype's where absent), with the response time")
    envelope: EnvelopeOut | None = Field(description="Over the requirements' stroke, else the geometry's working "
                                                     "range (null: the stroke does not fit)")
    stroke: float = Field(description="Tensile stroke of the ideal model [m]")
    forces: SummaryForcesOut | None = Field(description="At the requirement's supply pressure over the working "
                                                        "stroke (null without requirements)")
    steps: SummaryStepsOut = Field(description="Isometric step responses of the three modes, identified model and "
                                               "supply, in the middle of the working stroke")
    warnings: list[WarningOut] = Field(description="Every validity warning of the checks and of the steps")
    notes: list[str] = Field(description="What was not computed, or taken by default, and why")


class UserOut(BaseModel):
    name: str
    admin: bool
    revoked: bool
    created_at: str


RapidSizeOut.model_rebuild()  # it refers to DetailedCheckOut, defined after it
