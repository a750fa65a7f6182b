"""What the loop found: its rounds, its report and the conclusion in words."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ...model.effects import DATA_DRIVEN
from ...model.geometry import Geometry
from ..dataset import Dataset
from .diagnostics import Diagnostics, Metrics, several_speeds
from .equivalence import Equivalent
from .fit import BASE, FitResult, _predict
from .geometry_check import GeometryCheck
from .outliers import Outliers, criterion
from .selection import CandidateScore


@dataclass(frozen=True)
class StepRecord:
    """One round of the loop: the candidates' evidence and what was decided."""

    scores: tuple[CandidateScore, ...]
    cv_rmse_current: float
    cv_rmse_data_driven: float | None
    data_driven_terms: tuple[str, ...]
    added: str | None
    reason: str


@dataclass(frozen=True)
class LoopReport:
    """Everything the loop found (see module notes).

    baseline, final : fits on the training data.  train_*/heldout_* : error metrics.
    added : the effects added, in order, with their evidence; rejected : name -> reason.
    steps : the rounds.  diagnostics_before/after : residual structure.
    band_before/after : 95 % prediction half-width from parameter uncertainty, on the held-out
    samples [N].  physical_explanation : False when only the data-driven correction was added.
    """

    geometry: Geometry
    train: Dataset
    heldout: Dataset
    baseline: FitResult
    final: FitResult
    train_before: Metrics
    train_after: Metrics
    heldout_before: Metrics
    heldout_after: Metrics
    added: tuple[dict, ...]
    rejected: dict[str, str]
    steps: tuple[StepRecord, ...]
    diagnostics_before: Diagnostics
    diagnostics_after: Diagnostics
    band_before: np.ndarray
    band_after: np.ndarray
    physical_explanation: bool
    outliers: Outliers | None = None
    equivalents: tuple[Equivalent, ...] = ()
    """Other sets of effects that predict the held-out data as well
    (bifac3_model.identification.static_loop.equivalence)."""
    geometry_check: GeometryCheck | None = None
    """The fit with the fibre length free, and whether the geometry may be mis-declared
    (bifac3_model.identification.static_loop.geometry_check)."""
    turns: str = "rest"
    """How the samples that repeat a turning point within the noise are read (one of
    model.motion.TURN_READINGS): at rest, or as a turn between two samples, whichever fits the final
    model's friction or damping better on the training data (StaticLoop.read_turns)."""
    turn_samples: int = 0
    """How many samples of the training and held-out data that reading concerns."""
    conclusion: str = field(default="")

    def predict(self, which: str, data: Dataset) -> np.ndarray:
        """The baseline's or the final model's force at ``data``'s samples, their turns read as the
        loop read its own (:attr:`turns`)."""
        f = self.final if which == "final" else self.baseline
        if self.turns == "turn":
            data = data.read_as_turns()
        return _predict(f.template, f.values, data, self.geometry, data.direction(), f.noise)


def _with_conclusion(report: LoopReport) -> LoopReport:
    names = [a["name"] for a in report.added]
    hb, ha = report.heldout_before.rmse, report.heldout_after.rmse
    if not names:
        text = (f"The identified model leaves no structure that a named effect explains; nothing was added "
                f"(held-out RMSE {hb:.3g} N).")
    elif not report.physical_explanation:
        phys = [n for n in names if n != DATA_DRIVEN]
        found = ("adding one effect at a time found no physical explanation for the remaining structure, but "
                 "a set of named effects explains the data as well (below)" if report.equivalents else
                 "no physical explanation was found for the remaining structure")
        text = ((f"Added {', '.join(phys)}; then " if phys else "") +
                f"a data-driven correction: {found}. Held-out RMSE {hb:.3g} -> {ha:.3g} N.")
    else:
        text = f"Added {', '.join(names)}. Held-out RMSE {hb:.3g} -> {ha:.3g} N."
    if report.equivalents:
        own = report.heldout_after.rmse_inliers
        sets = "; ".join(f"{' + '.join(e.name for e in q.effects)} (held-out RMSE {q.heldout_rmse:.3g} N"
                         f"{', lower' if q.heldout_rmse < 0.95 * own else ''})" for q in report.equivalents)
        how = "; ".join(dict.fromkeys(part for q in report.equivalents for part in q.tell_apart.split("; ") if part))
        text += (f" These data cannot tell {' + '.join(names)} (held-out RMSE "
                 f"{report.heldout_after.rmse_inliers:.3g} N) apart from {sets}: "
                 f"{'it explains' if len(report.equivalents) == 1 else 'each explains'} them as well"
                 f"{' (errors without the outliers)' if report.heldout_after.n_outliers else ''}. "
                 f"To tell them apart: {how}.")
    out = report.outliers
    if out is not None and out.count:
        text += (f" {out.train.size} training and {out.heldout.size} held-out samples were flagged as outliers "
                 f"({criterion(out.threshold)}: spikes, a loose connector) and left out of the fits; held-out "
                 "RMSE on the other samples "
                 f"{report.heldout_before.rmse_inliers:.3g} -> {report.heldout_after.rmse_inliers:.3g} N.")
    edge = [n for n, _, _ in report.baseline.at_bounds(report.geometry) if n in BASE]
    if edge:
        text += (f" The baseline's {', '.join(edge)} {'sits' if len(edge) == 1 else 'sit'} on the edge of "
                 f"{'its' if len(edge) == 1 else 'their'} range even after starts over the whole plausible box: "
                 "the data ask for values the model does not take (check the geometry and the units of the data).")
    one_speed = not several_speeds(report.train)
    rate = [n for n in names if n in RATE_EFFECTS]
    if rate and one_speed:
        text += (f" {', '.join(rate)} {'was' if len(rate) == 1 else 'were'} identified from one sweep speed: at one "
                 "speed a rate effect cannot be told apart from a rate-independent hysteresis of the same shape "
                 "(friction, or a stiffness that depends on the direction); record a sweep at a second speed to "
                 "confirm it.")
    left = report.diagnostics_after.structured()
    if left:
        text += (" Structure is left in the residual against " +
                 ", ".join(f"{LEFT_NAMES.get(n, n)} (p = {p:.2g})" for n, p in left) +
                 ": the model still misses something that depends on " + ("it" if len(left) == 1 else "these") + ".")
        text += _left_in_words(dict(left), names)
    if report.geometry_check is not None:
        text += report.geometry_check.sentence()
    if report.turns == "turn":
        text += (f" {report.turn_samples} samples repeat a turning point within the noise on L; the positions "
                 "cannot tell a plate held there for a sample period from one that turned between the two samples, "
                 "and the model's friction fits these data better read as turns between samples (the new sign, "
                 "the new motion's speed), as a bench sampling continuous sweeps on its own clock records them.")
    from dataclasses import replace

    return replace(report, conclusion=text)


def _left_in_words(left: dict[str, float], names: list[str]) -> str:
    """What the structure left against time and against direction x speed says."""
    text = ""
    if "time_between_repeats" in left:
        text += (" The residual follows time: repeats of the same sweep differ in proportion to the time between "
                 f"them (p = {left['time_between_repeats']:.2g}), so the actuator or the bench changed over the "
                 "campaign (a stiffness drifting, the load cell's zero drifting).")
    elif "time" in left:
        text += (f" The residual follows time (p = {left['time']:.2g}); no sweep of these data repeats, so a drift "
                 "cannot be told from the order in which the levels were swept: repeat a reference sweep at the "
                 "start, the middle and the end of the campaign.")
    if "direction_x_speed" in left:
        rate = [n for n in names if n in RATE_EFFECTS or n == "friction"]
        text += (" The hysteresis between extending and shortening sweeps changes with the sweep speed "
                 f"(p = {left['direction_x_speed']:.2g}): a speed-dependent hysteresis is left "
                 f"({'the fitted ' + ', '.join(rate) + ' does not follow it' if rate else 'none is in the model'}"
                 "; a Stribeck friction falls with the speed, viscous damping and a lagging reading grow with it).")
    return text


RATE_EFFECTS = ("load_cell_lag", "viscous_damping", "stribeck_friction")
"""Effects whose size changes with the sweep speed (grows, or falls as a Stribeck friction's does):
identifiable from two or more speeds (at one speed, a hysteresis of the same shape as friction)."""

REPEAT_EFFECTS = ("stiffness_drift",)
"""Effects identifiable only from sweeps repeated over the campaign (a change of the actuator in time:
without repeats, the order in which the levels were swept). The loop does not add them otherwise."""

LEFT_NAMES = {"sample_order": "sample order", "runs_in_order": "runs in sample order",
              "fitted_force": "the fitted force", "time": "time", "speed": "the sweep speed",
              "direction": "the direction of motion", "time_between_repeats": "time between repeats of a sweep",
              "direction_x_speed": "direction x sweep speed"}
