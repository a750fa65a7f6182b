"""Measured data: static datasets, the static fit and the measured-data loop."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, Field, model_validator

import bifac3_model as bm
from bifac3_model.identification.static_loop.diagnostics import Metrics

from .actuator import GeometryIn
from .common import (
    MAX_CAMPAIGN_VALUE,
    FloatArray,
    LengthArray,
    PressureArray,
    Strict,
    check_one_of,
    check_same_length,
    mirror,
)


class DataIn(Strict):
    t: FloatArray = Field(description="Time [s]")
    L: LengthArray = Field(description="Plate distance [m]")
    p_c: PressureArray = Field(description="[Pa gauge]")
    p_i: PressureArray = Field(description="[Pa gauge]")
    p_e: PressureArray = Field(description="[Pa gauge]")
    F: FloatArray = Field(description="Measured force, tensile positive [N]")

    @model_validator(mode="after")
    def _same_length(self):
        check_same_length(self, ("L", "p_c", "p_i", "p_e", "F"), "t")
        n = len(self.t)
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
        check_one_of(self, "dataset_id", "data")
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


MetricsOut = mirror(Metrics, "MetricsOut", "metrics", request=False)
"""bifac3_model.identification.static_loop.diagnostics.Metrics' fields, all in every answer."""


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


class FibreLengthsOut(BaseModel):
    L_fe: float = Field(description="External membrane's fibre length [m]")
    L_fc: float = Field(description="Central membrane's fibre length [m]")


class GeometryCheckOut(BaseModel):
    suspected: bool = Field(description="The conclusion says the geometry may be mis-declared")
    explains: bool = Field(description="The fit with the fibre length free predicts the held-out data better than "
                                       "the final model, by the loop's margin, and its length differs from the "
                                       "declared one beyond 3 standard errors")
    unphysical: list[str] = Field(description="The final base parameters far from physical values, in words")
    declared: FibreLengthsOut
    fitted: FibreLengthsOut = Field(description="Both fibre lengths times the fitted scale")
    scale: float = Field(description="Fitted over declared fibre length [-]")
    scale_stderr: float = Field(description="Its standard error [-]")
    identified: dict[str, float] = Field(description="k [N/m], c_m [m], c_e, c_c [rad] fitted with it")
    heldout_rmse: float = Field(description="Its held-out RMSE, on the samples not flagged as outliers [N]")
    heldout_rmse_final: float = Field(description="The final model's on the same samples [N]")


class TurnsOut(BaseModel):
    reading: Literal["rest", "turn"] = Field(
        description="'rest': a sample that repeats a turning point within the noise is the plate held there (the "
                    "old direction, no velocity), as POST /api/v1/forces reads a `t` series; 'turn': the plate turned "
                    "between that sample and the one before (the new direction and speed), chosen because the final "
                    "model's friction or damping fits the training data better so (send `points.direction` and "
                    "`points.dL_dt` to /forces to read a series so)")
    samples: int = Field(description="How many training and held-out samples repeat a turning point")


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
    geometry_check: GeometryCheckOut | None = Field(
        None, description="The fit with both fibre lengths scaled free (one extra fit after the loop): whether the "
                          "declared geometry may be wrong, and by how much")
    turns: TurnsOut = Field(description="How the samples that repeat a turning point within the noise on L were read")
    conclusion: str
    model: ModelOut = Field(description="Ready for POST /api/v1/forces (model 'identified')")
    figures: dict[str, Any] | None = Field(None, description="Plotly figures of the report")
