"""The static force loop on the loop skeleton (:mod:`..skeleton`): :class:`StaticLoop` supplies its
pieces - the split into training and held-out sweeps, the outliers, the weighted fit, the score tests
and grouped cross-validation of the candidates, the data-driven correction (tried within a round),
the held-out veto, the equivalent explanations and the report - and :func:`run_loop` runs them (see
the package's notes)."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ...errors import InvalidInputError
from ...model.effects import DATA_DRIVEN, LIBRARY
from ...model.geometry import Geometry
from ..dataset import Dataset
from ..skeleton import Decision, LoopState, Progress, run_skeleton
from .diagnostics import metrics, repeated_sweeps, residual_diagnostics, several_speeds
from .equivalence import equivalent_explanations
from .fit import (
    FitResult,
    _predict,
    check_lengths,
    fit,
    global_fit,
    noise_model,
    prediction_band,
    with_jackknife_errors,
)
from .geometry_check import fibre_length_check
from .outliers import HUBER_SCALE, Outliers, deviation, flag, threshold
from .report import RATE_EFFECTS, REPEAT_EFFECTS, LoopReport, StepRecord, _with_conclusion
from .selection import DISTINGUISHABLE, CandidateScore, _select_data_driven, cv_rmse, score_candidates

PARSIMONY = 0.01
"""Candidates whose cross-validated RMSE is within this fraction of the best are as good: the one with
the fewest parameters is taken (a friction that does not grow with pressure is named friction, not
pressure_friction with beta = 0); at one sweep speed a rate effect counts one parameter more (friction,
not viscous damping, for a hysteresis seen at one speed)."""


RIVAL_SCORE = 0.25
"""An effect is tried in place of one the loop added when its score statistic in the round that added
that one was at least this fraction of the added one's: two effects that explain the same residual
project it alike, so to first order they score alike."""

SELECTION_SAMPLES = 2000
"""The rounds (score tests, candidate fits, cross-validation) of a campaign with more than twice this
many training samples work on every k-th of them (about SELECTION_SAMPLES, every sweep kept); the
baseline and final models are then refitted, and their standard errors found, on every sample. The
choice between models needs a few thousand samples, not tens of thousands: its cost stops growing
with the campaign, and the reported fits lose nothing."""

SCREENED = 4
"""At most this many families of significant candidates (an effect and those that extend it) are fitted
in a round: those with the largest score statistics (the first-order reduction of the standardised
residual sum of squares each would give). A full fit with its multistart and cross-validation costs
about thirty plain fits; a candidate whose score is far below the best one's does not win the
cross-validation."""

SCREEN_FRACTION = 0.05
"""Nor is a candidate fitted whose score statistic is below this fraction of the round's largest."""

SCREEN_GAIN = 0.25
"""Nor one whose score statistic is below this fraction of the reduction of the standardised residual
sum of squares that ``min_gain`` asks of a term (1 - (1 - min_gain)^2 of it): to first order the
statistic is that reduction, and a factor of 4 leaves room for effects whose force grows faster than
linearly from zero. On 6 000 samples a transducer offset with LM 27 (p = 1e-6) has 0.6 % to give where
5 % is asked; its fit cost as much as the round's others together."""


def implausible(name: str, edge) -> str:
    """Why an effect whose fit ends on the edge of its plausible range is refused."""
    spec = LIBRARY[name]
    parts = []
    for full, value, bound in edge:
        p = full.split(".", 1)[1]
        unit = spec.units[spec.params.index(p)]
        parts.append(f"{p} = {value:.3g} {unit} (unconstrained), beyond the edge of its plausible range at "
                     f"{bound:g} {unit}")
    return (f"implausible: the data ask for {name} beyond what it can physically be ({'; '.join(parts)}): "
            f"{spec.plausibility or 'outside its physical range'}")


def split_heldout(data: Dataset, every: int = 4) -> np.ndarray:
    """Held-out mask: every ``every``-th pair of consecutive sweeps (an up and a down sweep of one
    pressure level), never used for fitting or selection. A campaign with fewer than 2 ``every`` - 1
    sweeps has no such pair: then its last pair whose mode and pressure level another pair also has
    (the fit keeps both directions of that level); none (an all-False mask) when no pair qualifies."""
    pair = data.sweeps() // 2
    mask = pair % every == every - 1
    if mask.any() and not mask.all():
        return mask
    level = data.levels()
    kinds = {}  # (mode, level) -> the pairs that have it
    for p, m, lv in {(int(p), m, int(lv)) for p, m, lv in zip(pair, data.modes(), level, strict=True)}:
        kinds.setdefault((m, lv), set()).add(p)
    repeated = [p for pairs in kinds.values() if len(pairs) > 1 for p in pairs]
    return pair == max(repeated) if repeated else np.zeros(data.n, dtype=bool)


@dataclass
class StaticRound:
    """One round from its screen to its decision: ``at`` its progress fraction, the candidates'
    ``scores`` (score tests), ``init`` the current values, ``cv_now`` the current model's grouped
    cross-validated RMSE [N], the data-driven ``terms`` and ``cv_dd`` the RMSE with them (None when
    none is tried), ``standardised_rss`` the current residual's sum of squares over the sensors'
    noise variance (the score tests' scale); after the trial, ``scored`` (with the cross-validated
    RMSE of those fitted) and their ``full_fits``."""

    at: float
    scores: list[CandidateScore]
    init: dict
    cv_now: float
    terms: tuple[str, ...]
    cv_dd: float | None
    standardised_rss: float = 0.0
    scored: list[CandidateScore] = field(default_factory=list)
    full_fits: dict[str, FitResult] = field(default_factory=dict)


class StaticLoop:
    """The static loop's pieces (:class:`~bifac3_model.identification.skeleton.LoopPieces`) on one
    campaign; the arguments are :func:`run_loop`'s. After the baseline it holds the split
    (``train``, ``heldout`` and their indices into the data), the outliers, the sweeps (``groups``),
    the noise; after the held-out judgement, the held-out metrics and outliers; after the equivalence
    stage, the equivalent explanations."""

    def __init__(self, data: Dataset, geometry: Geometry, *, heldout, candidates, alpha, min_gain, claim_fraction,
                 support_fraction, max_effects, exclude, progress):
        self.data, self.geometry, self.heldout_given, self.candidates = data, geometry, heldout, candidates
        self.alpha, self.min_gain, self.claim_fraction, self.support_fraction = (alpha, min_gain, claim_fraction,
                                                                                 support_fraction)
        self.max_effects, self.exclude, self.progress = max_effects, exclude, Progress(progress)
        self.earlier: dict[str, str] = {}  # why a candidate was refused as implausible before others were added
        self.turns = "rest"  # how the samples that repeat a turning point are read (read_turns)
        self.turn_samples = 0

    def baseline(self) -> FitResult:
        data, geometry, heldout = self.data, self.geometry, self.heldout_given
        check_lengths(data, geometry)
        if heldout is not None:
            check_lengths(heldout, geometry, "held-out")
        if heldout is None:
            mask = split_heldout(data)
            if mask.all() or not mask.any():
                n = int(data.sweeps().max()) + 1
                raise InvalidInputError(
                    "data", f"has {n} sweep{'s' * (n != 1)} ({(n + 1) // 2} up-and-down pair{'s' * (n > 2)}): the loop "
                    "judges every model on held-out data, and the default split holds out every 4th pair (it "
                    "needs at least 7 sweeps); here no pair can be held out while another pair of the same mode "
                    "and pressure level stays to fit: give a repeat of the campaign as the held-out data "
                    "(`heldout`)")
            train, heldout = data.subset(~mask), data.subset(mask)
            self.train_index, self.heldout_index = np.flatnonzero(~mask), np.flatnonzero(mask)
        else:
            train = data
            self.train_index, self.heldout_index = np.arange(data.n), np.arange(heldout.n)
        self.heldout = heldout
        self.one_speed = not several_speeds(train)
        self.repeated = repeated_sweeps(train)
        self.candidates = list(self.candidates or LIBRARY)
        self.noise = noise = train.membrane_noise()
        self.progress.stage(0.02, "fitting the baseline (from the default start and over the plausible box)")
        ols = global_fit(train, geometry, noise=noise)
        # gross errors: a robust (Huber) fit on residuals standardised by the robust noise model flags them
        weighted = train.with_sigma(noise_model(train, geometry, ols, robust=True))
        robust = fit(weighted, geometry, noise=noise, initial=dict(zip(ols.names, ols.values, strict=True)),
                     loss="huber", f_scale=HUBER_SCALE)
        z = robust.residuals / weighted.F_sigma
        dev = deviation(z, train.sweeps())
        flagged = (np.abs(dev) > threshold(z.size) if self.exclude is None
                   else np.isin(self.train_index, np.asarray(self.exclude, dtype=int)))
        self.outliers = Outliers(threshold(z.size), self.train_index[flagged], np.array([], dtype=int), train.t, dev,
                                 flagged)
        self.train_all, self.flagged = train, flagged
        if flagged.any():
            train = train.subset(~flagged)
            ols = fit(train, geometry, noise=noise, initial=dict(zip(robust.names, robust.values, strict=True)))
        # the reading's own noise: its second differences along the sweeps overstate it where the force curves
        # between coarse samples (0.7-1.05 N for 0.5 N on 23-sample sweeps), the robust residual where the
        # baseline misses something; each is an upper bound, the smaller is kept
        robust_F = noise_model(train, geometry, ols, robust=True, residuals=ols.residuals, force_only=True)
        self.force_noise = min(train.force_noise(), robust_F)
        self.force_range = float(np.ptp(train.F))
        self.full = train = train.with_sigma(noise_model(train, geometry, ols))
        self.full_groups = train.sweeps()
        train = train.thinned(SELECTION_SAMPLES)  # the rounds choose on every k-th sample; polish refits on all
        self.train, self.groups = train, train.sweeps()
        return fit(train, geometry, noise=noise, initial=dict(zip(ols.names, ols.values, strict=True)))

    def complexity(self, name: str) -> int:
        # at one sweep speed a rate effect's growth with speed is an assumption the data cannot check
        return len(LIBRARY[name].params) + (1 if self.one_speed and name in RATE_EFFECTS else 0)

    def another_round(self, state: LoopState, round_no: int) -> bool:
        return round_no <= self.max_effects + 1

    def screen(self, state: LoopState, round_no: int) -> StaticRound:
        train, geometry, groups, noise, current = self.train, self.geometry, self.groups, self.noise, state.current
        at = 0.1 + 0.6 * (round_no - 1) / (self.max_effects + 1)
        self.progress.stage(at, f"round {round_no}: scoring the candidate effects")
        # an effect refused as implausible is tested again once others are in the model (they may explain
        # what pushed it past its range); one that cannot be told apart from the model stays out
        for c in [c for c, why in state.rejected.items() if why.startswith("implausible")]:
            self.earlier[c] = state.rejected.pop(c)
        # the score tests' variance is the sensors' noise alone (the force reading's from its own second
        # differences), not the current misfit, which another missing effect inflates
        sigma = noise_model(train, geometry, current, force_noise=self.force_noise)
        scores = score_candidates(current, train, geometry, [c for c in self.candidates if c not in state.rejected],
                                  sigma=sigma)
        standardised_rss = float(np.sum((current.residuals / sigma) ** 2))
        init = dict(zip(current.names, current.values, strict=True))
        cv_now = cv_rmse(train, geometry, current.template, groups, initial=init, noise=noise)
        terms = _select_data_driven(train, geometry, current, groups)
        cv_dd = None
        if terms and DATA_DRIVEN not in {e.name for e in current.effects}:
            cv_dd = cv_rmse(train, geometry, current.template.with_effect(DATA_DRIVEN, terms), groups,
                            initial=init, noise=noise)
        return StaticRound(at, scores, init, cv_now, terms, cv_dd, standardised_rss)

    def trial(self, state: LoopState, round_no: int, r: StaticRound) -> StaticRound:
        train, geometry, groups, noise = self.train, self.geometry, self.groups, self.noise
        promising = sorted((s for s in r.scores if s.distinguishability >= DISTINGUISHABLE and s.p_holm < self.alpha),
                           key=lambda s: -s.lm_statistic)
        top = promising[0].lm_statistic if promising else 0.0
        asked = SCREEN_GAIN * (1 - (1 - self.min_gain) ** 2) * r.standardised_rss
        # an effect and those that extend it (friction, pressure_friction, stribeck_friction) are one family: the
        # SCREENED best families are fitted whole, so that parsimony can prefer the simplest member
        families = list(dict.fromkeys(LIBRARY[s.name].extends or s.name for s in promising))[:SCREENED]
        fitted = {s.name for s in promising if (LIBRARY[s.name].extends or s.name) in families
                  and s.lm_statistic >= max(SCREEN_FRACTION * top, asked)}
        for s in r.scores:
            if s.distinguishability < DISTINGUISHABLE:
                state.rejected[s.name] = (f"cannot be told apart from {s.confused_with} with these data (only "
                                          f"{100 * s.distinguishability:.1f} % of its effect is independent of the "
                                          "model's parameters)")
                r.scored.append(s)
            elif s.p_holm >= self.alpha or s.name not in fitted:
                r.scored.append(s)
            elif s.name in REPEAT_EFFECTS and not self.repeated:
                state.rejected[s.name] = (f"significant (p = {s.p_holm:.2g}) but no sweep of these data repeats: a "
                                          "change in time cannot be told apart from the order in which the levels "
                                          "were swept (repeat a reference sweep at the start, the middle and the end)")
                r.scored.append(s)
            else:
                self.progress.stage(r.at, f"round {round_no}: fitting {s.name}")
                template_c = state.current.template.with_effect(s.name)
                candidate_fit = fit(train, geometry, template_c, initial=r.init, noise=noise, multistart=True)
                edge = [(n, v, b) for n, v, b in candidate_fit.beyond_edges(train, geometry)
                        if n.startswith(s.name + ".")]
                if edge:
                    state.rejected[s.name] = implausible(s.name, edge)
                    r.scored.append(s)
                    continue
                r.full_fits[s.name] = candidate_fit
                cv = cv_rmse(train, geometry, template_c, groups, noise=noise,
                             initial=dict(zip(candidate_fit.names, candidate_fit.values, strict=True)))
                r.scored.append(CandidateScore(s.name, s.lm_statistic, s.p_value, s.p_holm, s.distinguishability,
                                               s.confused_with, cv))
        return r

    def judge(self, state: LoopState, r: StaticRound) -> Decision:
        """The candidate with the lowest cross-validated RMSE (parsimony: the fewest parameters among
        those as good), if it lowers that RMSE by ``min_gain`` and achieves enough of what a
        data-driven correction achieves (:func:`run_loop`)."""
        min_gain, cv_now, cv_dd, terms = self.min_gain, r.cv_now, r.cv_dd, r.terms
        tested = [s for s in r.scored if s.cv_rmse is not None]
        best = min(tested, key=lambda s: s.cv_rmse) if tested else None
        if best is None:
            return Decision(None, "no candidate is significant")

        def as_good(s):
            # at one speed, a rate effect must beat a rate-independent one by a justified margin
            rate_only = self.one_speed and best.name in RATE_EFFECTS and s.name not in RATE_EFFECTS
            return s.cv_rmse <= best.cv_rmse * (1 + (min_gain if rate_only else PARSIMONY))

        best = min([s for s in tested if as_good(s)], key=lambda s: (self.complexity(s.name), s.cv_rmse))
        gain_named = cv_now**2 - best.cv_rmse**2
        gain_dd = (cv_now**2 - cv_dd**2) if cv_dd is not None else 0.0
        q = len(LIBRARY[best.name].params)
        gain_dd_q = gain_dd
        if cv_dd is not None and len(terms) > q:
            cv_q = cv_rmse(self.train, self.geometry, state.current.template.with_effect(DATA_DRIVEN, terms[:q]),
                           self.groups, initial=r.init, noise=self.noise)
            gain_dd_q = cv_now**2 - cv_q**2
        if best.cv_rmse > cv_now * (1 - min_gain):
            return Decision(None, f"{best.name} is significant but does not lower the held-out error enough")
        if gain_dd > 0 and (gain_named < self.claim_fraction * gain_dd_q
                            or gain_named < self.support_fraction * gain_dd):
            return Decision(None, f"{best.name} explains only {100 * gain_named / gain_dd:.0f} % of what a generic "
                            "correction explains: no named effect is claimed")
        return Decision(best.name, f"{best.name}: score test p = {best.p_holm:.2g} (Holm), cross-validated RMSE "
                        f"{cv_now:.3g} -> {best.cv_rmse:.3g} N",
                        {"cv_rmse_before": cv_now, "cv_rmse_after": best.cv_rmse,
                         "lm_statistic": best.lm_statistic, "p_holm": best.p_holm})

    def fallback(self, state: LoopState, r: StaticRound, decision: Decision) -> Decision:
        """The data-driven correction, when it lowers the cross-validated RMSE by ``min_gain`` and
        structure is left in the residual; no round follows it."""
        if r.cv_dd is not None and r.cv_dd < r.cv_now * (1 - self.min_gain):
            current, train = state.current, self.train
            diag = residual_diagnostics(train, current.residuals, current.residuals + train.F, alpha=self.alpha)
            if diag.structure_left:
                reason = decision.reason + (
                    f"; structure is left in the residual (p = {diag.p_adjusted:.2g}) and no named effect "
                    f"explains it: a data-driven correction ({', '.join(r.terms)}) is added, cross-validated "
                    f"RMSE {r.cv_now:.3g} -> {r.cv_dd:.3g} N. No physical explanation was found.")
                return Decision(DATA_DRIVEN, reason, {"cv_rmse_before": r.cv_now, "cv_rmse_after": r.cv_dd,
                                                      "lm_statistic": None, "p_holm": None}, last=True)
        return decision

    def record(self, r: StaticRound, decision: Decision) -> StepRecord:
        return StepRecord(tuple(r.scored), r.cv_now, r.cv_dd, r.terms, decision.name, decision.reason)

    def accept(self, state: LoopState, r: StaticRound, decision: Decision) -> None:
        if decision.name in r.full_fits:
            state.current = r.full_fits[decision.name]
        else:
            template = state.current.template.with_effect(decision.name,
                                                          r.terms if decision.name == DATA_DRIVEN else ())
            state.current = fit(self.train, self.geometry, template, initial=r.init, noise=self.noise)

    def close(self, state: LoopState) -> None:
        """Why each candidate of the last round that is neither added nor refused was not added."""
        last = state.rounds[-1] if state.rounds else None
        added = state.added_names()
        for s in last.scores if last else ():
            if s.name in state.rejected or s.name in added:
                continue
            if s.p_holm >= self.alpha:
                why = f"not significant (score test p = {s.p_holm:.2g} after Holm correction)"
            elif s.cv_rmse is None:
                best = max(x.lm_statistic for x in last.scores)
                why = (f"significant (p = {s.p_holm:.2g}) but not fitted: to first order it takes {s.lm_statistic:.3g} "
                       f"noise variances off the residual's sum of squares (the best candidate {best:.3g}), too little "
                       f"to lower the error by the {100 * self.min_gain:.0g} % a term must")
            else:
                why = (f"significant (p = {s.p_holm:.2g}) but not justified: cross-validated RMSE "
                       f"{last.cv_rmse_current:.3g} N now, {s.cv_rmse:.3g} N with it")
            if s.name in self.earlier:
                why = f"{self.earlier[s.name]}; with {', '.join(added)} in the model it is {why}"
            state.rejected[s.name] = why
        for c, why in self.earlier.items():  # refused again at the last step, or never scored again
            state.rejected.setdefault(c, why)

    def polish(self, state: LoopState) -> None:
        """Standard errors (jackknife); a model with effects is refitted with its own noise model
        first."""
        train, geometry, groups = self.full, self.geometry, self.full_groups
        self.progress.stage(0.75, "standard errors (one refit per sweep left out)")
        baseline = state.baseline
        if self.train is not train:  # chosen on a subsample: the reported fits use every sample
            baseline = fit(train, geometry, initial=dict(zip(baseline.names, baseline.values, strict=True)),
                           noise=self.noise)
        state.baseline = with_jackknife_errors(baseline, train, geometry, groups)
        if state.added:
            # the weights are the baseline's noise model, whose residuals hold the misfit the effects explain:
            # the final model is refitted with its own (the standard errors assume the weights are right)
            current = state.current
            r = _predict(current.template, current.values, train, geometry, train.direction(), current.noise) - train.F
            train = train.with_sigma(noise_model(train, geometry, current, residuals=r))
            current = fit(train, geometry, current.template, initial=dict(zip(current.names, current.values,
                                                                              strict=True)), noise=self.noise)
            train, current = self.read_turns(train, current)
            state.current = with_jackknife_errors(current, train, geometry, groups)
        else:
            state.current = state.baseline
        self.train, self.groups = train, groups

    def read_turns(self, train: Dataset, current: FitResult) -> tuple[Dataset, FitResult]:
        """The reading of the samples that repeat a turning point (model.motion.series_motion) that
        fits ``current``'s effects better: read at rest (the default) or as a turn between the two
        samples. The positions cannot tell (a step-and-hold bench and a bench sampling a triangle wave
        on its own clock make the same record), the force can when friction or damping is in the
        model: one choice for the bench, made on the training data, and the held-out data read alike.
        (train, fit) under the reading chosen; :attr:`turns` says which."""
        if train.turn_reading is None:
            return train, current
        turned = train.read_as_turns()
        alternative = fit(turned, self.geometry, current.template, noise=self.noise,
                          initial=dict(zip(current.names, current.values, strict=True)))
        if (np.sum((alternative.residuals / turned.F_sigma) ** 2)
                >= np.sum((current.residuals / train.F_sigma) ** 2)):
            return train, current
        self.turns = "turn"
        self.turn_samples = sum(int(np.sum(d.turn_reading[0] != d.direction()))
                                for d in (self.train_all, self.heldout) if d.turn_reading is not None)
        self.heldout, self.train_all = self.heldout.read_as_turns(), self.train_all.read_as_turns()
        return turned, alternative

    def judge_heldout(self, state: LoopState) -> None:
        """Held-out metrics before and after (their outliers: those of the final model); what does
        not lower the held-out error on the inliers is not claimed."""
        heldout, geometry, baseline, final = self.heldout, self.geometry, state.baseline, state.current
        dir_h = heldout.direction()
        pred = {w: _predict(f.template, f.values, heldout, geometry, dir_h, f.noise)
                for w, f in (("b", baseline), ("f", final))}
        # held-out outliers: gross errors of the best model there, the same samples for before and after
        r_h = pred["f"] - heldout.F
        self.out_h = out_h = flag(r_h / noise_model(heldout, geometry, final, robust=True, residuals=r_h),
                                  heldout.sweeps())
        self.outliers = replace(self.outliers, heldout=self.heldout_index[out_h])
        self.heldout_before = metrics(pred["b"], heldout.F, self.force_range, out_h)
        self.heldout_after = metrics(pred["f"], heldout.F, self.force_range, out_h)
        # what does not pay on held-out data (its inliers: spikes there favour no model) is not claimed
        if state.added and self.heldout_after.rmse_inliers >= self.heldout_before.rmse_inliers:
            names = ", ".join(state.added_names())
            for d in state.added:
                state.rejected[d.name] = (f"lowered the training error but not the held-out error "
                                          f"({self.heldout_before.rmse_inliers:.3g} -> "
                                          f"{self.heldout_after.rmse_inliers:.3g} N with {names}): not claimed")
            state.added.clear()
            state.current, self.heldout_after = baseline, self.heldout_before

    def equivalents(self, state: LoopState) -> None:
        """Sets of effects that explain the held-out data as well, among the candidates significant
        in the first round."""
        self.progress.stage(0.85, "looking for equivalent explanations")
        significant = {s.name for s in state.rounds[0].scores if s.p_holm < self.alpha} if state.rounds else set()
        # a candidate that explains what an added effect explains scored as high, to first order, in its round
        rivals = {}
        for d, record in zip(state.added, state.rounds, strict=False):
            own = next((s.lm_statistic for s in record.scores if s.name == d.name), None)
            if own is not None:
                rivals[d.name] = {s.name for s in record.scores if s.lm_statistic >= RIVAL_SCORE * own}
        self.equivalent = equivalent_explanations(state.current, self.train, self.heldout, self.geometry,
                                                  [c for c in self.candidates if c in significant], ~self.out_h,
                                                  self.noise, tolerance=self.min_gain, rivals=rivals)

    def correct(self, state: LoopState) -> None:
        """Nothing: the static loop's data-driven correction is a round's :meth:`fallback`."""

    def report(self, state: LoopState) -> LoopReport:
        train, heldout, geometry = self.train, self.heldout, self.geometry
        baseline, final = state.baseline, state.current
        train_before = metrics(baseline.residuals + train.F, train.F, self.force_range)
        diagnostics_before = residual_diagnostics(train, baseline.residuals, baseline.residuals + train.F,
                                                  alpha=self.alpha)
        band_before = prediction_band(baseline, heldout, geometry)
        same = final is baseline  # nothing added (or nothing kept): the "after" figures are the "before" ones
        return _with_conclusion(LoopReport(
            geometry=geometry, train=train, heldout=heldout, baseline=baseline, final=final,
            train_before=train_before,
            train_after=train_before if same else metrics(final.residuals + train.F, train.F, self.force_range),
            heldout_before=self.heldout_before, heldout_after=self.heldout_after,
            added=tuple({"name": d.name, "reason": d.reason, **d.evidence} for d in state.added),
            rejected=state.rejected, steps=tuple(state.rounds),
            diagnostics_before=diagnostics_before,
            diagnostics_after=diagnostics_before if same else residual_diagnostics(
                train, final.residuals, final.residuals + train.F, alpha=self.alpha),
            band_before=band_before,
            band_after=band_before if same else prediction_band(final, heldout, geometry),
            physical_explanation=DATA_DRIVEN not in state.added_names(),
            outliers=self.outliers,
            equivalents=tuple(self.equivalent),
            geometry_check=fibre_length_check(final, train, heldout, geometry, ~self.out_h, min_gain=self.min_gain),
            turns=self.turns, turn_samples=self.turn_samples,
        ))

    def confirmed_outliers(self, final: FitResult) -> np.ndarray:
        """The training outliers that ``final`` does not explain either (a subset of those flagged)."""
        train_all, geometry = self.train_all, self.geometry
        r = (_predict(final.template, final.values, train_all, geometry, train_all.direction(), final.noise)
             - train_all.F)
        confirmed = flag(r / noise_model(train_all, geometry, final, robust=True, residuals=r), train_all.sweeps())
        return confirmed & self.flagged  # a sample kept in the fits is not taken out afterwards


def run_loop(data: Dataset, geometry: Geometry, *, heldout: Dataset | None = None, candidates=None,
             alpha: float = 1e-3, min_gain: float = 0.05, claim_fraction: float = 0.7,
             support_fraction: float = 0.5, max_effects: int = 4, exclude=None, progress=None) -> LoopReport:
    """Fit, diagnose, trace, add, report (module notes).

    ``heldout`` - a separate held-out dataset; without it every 4th sweep of ``data`` is held out.
    ``alpha`` - level of the Holm-corrected score test; ``min_gain`` - smallest relative
    improvement of the cross-validated RMSE that justifies a term (5 %: below that, what is
    gained is within what noise on L and on the pressures, passed through the steep
    characteristic near L_f, lets a flexible term pick up). A named effect is claimed only if
    its gain in mean square error reaches ``claim_fraction`` of what a data-driven correction
    with as many terms achieves and ``support_fraction`` of what the full data-driven correction
    achieves; otherwise it would be claiming structure it does not explain. ``max_effects`` - the
    rounds are at most ``max_effects + 1``, each adding at most one effect.
    ``exclude`` - indices into ``data`` (0-based, in time order) of samples to leave out of the fits
    as outliers. By default they are found (module :mod:`~bifac3_model.identification.static_loop.outliers`)
    from the robust
    baseline and confirmed against the final model: samples the final model explains (a lagging
    reading's turn-around, not a spike) are put back and the loop runs once more.
    ``progress`` - called as progress(fraction, message) as the loop goes (a job's progress bar);
    it may raise to stop the loop.
    """
    pieces = StaticLoop(data, geometry, heldout=heldout, candidates=candidates, alpha=alpha, min_gain=min_gain,
                        claim_fraction=claim_fraction, support_fraction=support_fraction, max_effects=max_effects,
                        exclude=exclude, progress=progress)
    report = run_skeleton(pieces)
    if exclude is None and pieces.flagged.any():  # confirm the outliers against the final model
        confirmed = pieces.confirmed_outliers(report.final)
        if (confirmed != pieces.flagged).any():
            tell = pieces.progress.say
            return run_loop(data, geometry, heldout=heldout, candidates=pieces.candidates, alpha=alpha,
                            min_gain=min_gain, claim_fraction=claim_fraction, support_fraction=support_fraction,
                            max_effects=max_effects, exclude=pieces.train_index[confirmed],
                            progress=lambda f, m: tell(0.9 + 0.1 * f, f"again without the samples the final model "
                                                                         f"explains: {m}"))
    return report
