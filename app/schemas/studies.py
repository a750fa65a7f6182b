"""Studies: tolerances, sensitivity, Pareto front, valve sizing, and their results."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, Field, field_validator, model_validator

from .actuator import ActuatorIn
from .common import Mode, Strict
from .jobs import JobState
from .requirements import RapidIn


class StudyPointIn(Strict):
    mode: Mode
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
    targets: dict[Mode, Annotated[float, Field(gt=0, le=1000)]] = \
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
