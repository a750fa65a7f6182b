"""The loop itself: fit, diagnose, trace, add, report (see the package's notes)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ...errors import InvalidInputError
from ...model.effects import DATA_DRIVEN, LIBRARY
from ...model.geometry import Geometry
from ..dataset import Dataset
from .diagnostics import metrics, residual_diagnostics, several_speeds
from .equivalence import equivalent_explanations
from .fit import _predict, check_lengths, fit, global_fit, noise_model, prediction_band, with_jackknife_errors
from .outliers import HUBER_SCALE, Outliers, deviation, flag, threshold
from .report import RATE_EFFECTS, LoopReport, StepRecord, _with_conclusion
from .selection import DISTINGUISHABLE, CandidateScore, _select_data_driven, cv_rmse, score_candidates

PARSIMONY = 0.01
"""Candidates whose cross-validated RMSE is within this fraction of the best are as good: the one with
the fewest parameters is taken (a friction that does not grow with pressure is named friction, not
pressure_friction with beta = 0); at one sweep speed a rate effect counts one parameter more (friction,
not viscous damping, for a hysteresis seen at one speed)."""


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
    pressure level), never used for fitting or selection."""
    return (data.sweeps() // 2) % every == every - 1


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
    achieves; otherwise it would be claiming structure it does not explain.
    ``exclude`` - indices into ``data`` (0-based, in time order) of samples to leave out of the fits
    as outliers. By default they are found (module :mod:`~bifac3_model.identification.static_loop.outliers`)
    from the robust
    baseline and confirmed against the final model: samples the final model explains (a lagging
    reading's turn-around, not a spike) are put back and the loop runs once more.
    ``progress`` - called as progress(fraction, message) as the loop goes (a job's progress bar);
    it may raise to stop the loop.
    """
    tell = progress or (lambda fraction, message: None)
    check_lengths(data, geometry)
    held_given = heldout
    if heldout is not None:
        check_lengths(heldout, geometry, "held-out")
    if heldout is None:
        mask = split_heldout(data)
        if mask.all() or not mask.any():
            raise InvalidInputError("data", "needs at least two sweeps to hold one out")
        train, heldout = data.subset(~mask), data.subset(mask)
        train_index, heldout_index = np.flatnonzero(~mask), np.flatnonzero(mask)
    else:
        train = data
        train_index, heldout_index = np.arange(data.n), np.arange(heldout.n)
    one_speed = not several_speeds(train)

    def complexity(name: str) -> int:
        # at one sweep speed a rate effect's growth with speed is an assumption the data cannot check
        return len(LIBRARY[name].params) + (1 if one_speed and name in RATE_EFFECTS else 0)

    candidates = list(candidates or LIBRARY)

    noise = train.membrane_noise()
    tell(0.02, "fitting the baseline (from the default start and over the plausible box)")
    ols = global_fit(train, geometry, noise=noise)
    # gross errors: a robust (Huber) fit on residuals standardised by the robust noise model flags them
    weighted = train.with_sigma(noise_model(train, geometry, ols, robust=True))
    robust = fit(weighted, geometry, noise=noise, initial=dict(zip(ols.names, ols.values, strict=True)),
                 loss="huber", f_scale=HUBER_SCALE)
    z = robust.residuals / weighted.F_sigma
    dev = deviation(z, train.sweeps())
    flagged = (np.abs(dev) > threshold(z.size) if exclude is None
               else np.isin(train_index, np.asarray(exclude, dtype=int)))
    outliers = Outliers(threshold(z.size), train_index[flagged], np.array([], dtype=int), train.t, dev, flagged)
    train_all = train
    if flagged.any():
        train = train.subset(~flagged)
        ols = fit(train, geometry, noise=noise, initial=dict(zip(robust.names, robust.values, strict=True)))
    groups = train.sweeps()
    force_range = float(np.ptp(train.F))
    train = train.with_sigma(noise_model(train, geometry, ols))
    baseline = fit(train, geometry, noise=noise, initial=dict(zip(ols.names, ols.values, strict=True)))
    current = baseline
    steps, added, rejected = [], [], {}
    earlier: dict[str, str] = {}  # why a candidate was refused as implausible before others were added
    for round_ in range(max_effects + 1):
        at = 0.1 + 0.6 * round_ / (max_effects + 1)
        tell(at, f"round {round_ + 1}: scoring the candidate effects")
        # an effect refused as implausible is tested again once others are in the model (they may explain
        # what pushed it past its range); one that cannot be told apart from the model stays out
        for c in [c for c, why in rejected.items() if why.startswith("implausible")]:
            earlier[c] = rejected.pop(c)
        scores = score_candidates(current, train, geometry, [c for c in candidates if c not in rejected])
        init = dict(zip(current.names, current.values, strict=True))
        cv_now = cv_rmse(train, geometry, current.template, groups, initial=init, noise=noise)
        terms = _select_data_driven(train, geometry, current, groups)
        cv_dd = None
        if terms and DATA_DRIVEN not in {e.name for e in current.effects}:
            cv_dd = cv_rmse(train, geometry, current.template.with_effect(DATA_DRIVEN, terms), groups,
                            initial=init, noise=noise)
        scored, full_fits = [], {}
        for s in scores:
            if s.distinguishability < DISTINGUISHABLE:
                rejected[s.name] = (f"cannot be told apart from {s.confused_with} with these data (only "
                                    f"{100 * s.distinguishability:.1f} % of its effect is independent of the model's "
                                    "parameters)")
                scored.append(s)
            elif s.p_holm >= alpha:
                scored.append(s)
            else:
                tell(at, f"round {round_ + 1}: fitting {s.name}")
                template_c = current.template.with_effect(s.name)
                candidate_fit = fit(train, geometry, template_c, initial=init, noise=noise, multistart=True)
                edge = [(n, v, b) for n, v, b in candidate_fit.beyond_edges(train, geometry)
                        if n.startswith(s.name + ".")]
                if edge:
                    rejected[s.name] = implausible(s.name, edge)
                    scored.append(s)
                    continue
                full_fits[s.name] = candidate_fit
                cv = cv_rmse(train, geometry, template_c, groups, noise=noise,
                             initial=dict(zip(full_fits[s.name].names, full_fits[s.name].values, strict=True)))
                scored.append(CandidateScore(s.name, s.lm_statistic, s.p_value, s.p_holm, s.distinguishability,
                                             s.confused_with, cv))
        tested = [s for s in scored if s.cv_rmse is not None]
        best = min(tested, key=lambda s: s.cv_rmse) if tested else None
        if best is not None:  # parsimony: the fewest parameters among those as good as the best
            def as_good(s, best=best):
                # at one speed, a rate effect must beat a rate-independent one by a justified margin
                rate_only = one_speed and best.name in RATE_EFFECTS and s.name not in RATE_EFFECTS
                return s.cv_rmse <= best.cv_rmse * (1 + (min_gain if rate_only else PARSIMONY))
            best = min([s for s in tested if as_good(s)], key=lambda s: (complexity(s.name), s.cv_rmse))
        decision, reason = None, "no candidate is significant"
        if best is not None:
            gain_named = cv_now**2 - best.cv_rmse**2
            gain_dd = (cv_now**2 - cv_dd**2) if cv_dd is not None else 0.0
            q = len(LIBRARY[best.name].params)
            gain_dd_q = gain_dd
            if cv_dd is not None and len(terms) > q:
                cv_q = cv_rmse(train, geometry, current.template.with_effect(DATA_DRIVEN, terms[:q]), groups,
                               initial=init, noise=noise)
                gain_dd_q = cv_now**2 - cv_q**2
            if best.cv_rmse > cv_now * (1 - min_gain):
                reason = f"{best.name} is significant but does not lower the held-out error enough"
            elif gain_dd > 0 and (gain_named < claim_fraction * gain_dd_q or gain_named < support_fraction * gain_dd):
                reason = (f"{best.name} explains only {100 * gain_named / gain_dd:.0f} % of what a generic correction "
                          "explains: no named effect is claimed")
            else:
                decision = best.name
                reason = (f"{best.name}: score test p = {best.p_holm:.2g} (Holm), cross-validated RMSE "
                          f"{cv_now:.3g} -> {best.cv_rmse:.3g} N")
        if decision is None and cv_dd is not None and cv_dd < cv_now * (1 - min_gain):
            diag = residual_diagnostics(train, current.residuals, current.residuals + train.F, alpha=alpha)
            if diag.structure_left:
                decision = DATA_DRIVEN
                reason += (f"; structure is left in the residual (p = {diag.p_adjusted:.2g}) and no named effect "
                           f"explains it: a data-driven correction ({', '.join(terms)}) is added, cross-validated "
                           f"RMSE {cv_now:.3g} -> {cv_dd:.3g} N. No physical explanation was found.")
        steps.append(StepRecord(tuple(scored), cv_now, cv_dd, terms, decision, reason))
        if decision is None:
            break
        if decision in full_fits:
            current = full_fits[decision]
        else:
            template = current.template.with_effect(decision, terms if decision == DATA_DRIVEN else ())
            current = fit(train, geometry, template, initial=init, noise=noise)
        evidence = next((s for s in scored if s.name == decision), None)
        added.append({"name": decision, "reason": reason, "cv_rmse_before": cv_now,
                      "cv_rmse_after": evidence.cv_rmse if evidence else cv_dd,
                      "lm_statistic": evidence.lm_statistic if evidence else None,
                      "p_holm": evidence.p_holm if evidence else None})
        if decision == DATA_DRIVEN:
            break
    last = steps[-1] if steps else None
    for s in last.scores if last else ():
        if s.name in rejected or s.name in {a["name"] for a in added}:
            continue
        if s.p_holm >= alpha:
            why = f"not significant (score test p = {s.p_holm:.2g} after Holm correction)"
        else:
            why = (f"significant (p = {s.p_holm:.2g}) but not justified: cross-validated RMSE "
                   f"{last.cv_rmse_current:.3g} N now, {s.cv_rmse:.3g} N with it")
        if s.name in earlier:
            why = f"{earlier[s.name]}; with {', '.join(a['name'] for a in added)} in the model it is {why}"
        rejected[s.name] = why
    for c, why in earlier.items():  # refused again at the last step, or never scored again
        rejected.setdefault(c, why)
    physical = not any(a["name"] == DATA_DRIVEN for a in added)
    tell(0.75, "standard errors (one refit per sweep left out)")
    baseline = with_jackknife_errors(baseline, train, geometry, groups)
    if added:
        # the weights are the baseline's noise model, whose residuals hold the misfit the effects explain:
        # the final model is refitted with its own (the standard errors assume the weights are right)
        train = train.with_sigma(noise_model(train, geometry, current))
        current = fit(train, geometry, current.template, initial=dict(zip(current.names, current.values, strict=True)),
                      noise=noise)
    final = with_jackknife_errors(current, train, geometry, groups) if added else baseline
    dir_h = heldout.direction()
    pred = {w: _predict(f.template, f.values, heldout, geometry, dir_h, f.noise)
            for w, f in (("b", baseline), ("f", final))}
    # held-out outliers: gross errors of the best model there, the same samples for before and after
    r_h = pred["f"] - heldout.F
    out_h = flag(r_h / noise_model(heldout, geometry, final, robust=True, residuals=r_h), heldout.sweeps())
    outliers = replace(outliers, heldout=heldout_index[out_h])
    heldout_before = metrics(pred["b"], heldout.F, force_range, out_h)
    heldout_after = metrics(pred["f"], heldout.F, force_range, out_h)
    # what does not pay on held-out data (its inliers: spikes there favour no model) is not claimed
    if added and heldout_after.rmse_inliers >= heldout_before.rmse_inliers:
        for a in added:
            rejected[a["name"]] = (f"lowered the training error but not the held-out error "
                                   f"({heldout_before.rmse_inliers:.3g} -> {heldout_after.rmse_inliers:.3g} N with "
                                   f"{', '.join(x['name'] for x in added)}): not claimed")
        added, final, physical, heldout_after = [], baseline, True, heldout_before
    tell(0.85, "looking for equivalent explanations")
    significant = {s.name for s in steps[0].scores if s.p_holm < alpha} if steps else set()
    equivalents = equivalent_explanations(final, train, heldout, geometry,
                                          [c for c in candidates if c in significant], ~out_h, noise,
                                          tolerance=min_gain)
    train_before = metrics(baseline.residuals + train.F, train.F, force_range)
    diagnostics_before = residual_diagnostics(train, baseline.residuals, baseline.residuals + train.F, alpha=alpha)
    band_before = prediction_band(baseline, heldout, geometry)
    same = final is baseline  # nothing added (or nothing kept): the "after" figures are the "before" ones
    report = LoopReport(
        geometry=geometry, train=train, heldout=heldout, baseline=baseline, final=final,
        train_before=train_before,
        train_after=train_before if same else metrics(final.residuals + train.F, train.F, force_range),
        heldout_before=heldout_before, heldout_after=heldout_after,
        added=tuple(added), rejected=rejected, steps=tuple(steps),
        diagnostics_before=diagnostics_before,
        diagnostics_after=diagnostics_before if same else residual_diagnostics(
            train, final.residuals, final.residuals + train.F, alpha=alpha),
        band_before=band_before,
        band_after=band_before if same else prediction_band(final, heldout, geometry),
        physical_explanation=physical,
        outliers=outliers,
        equivalents=tuple(equivalents),
    )
    if exclude is None and flagged.any():  # confirm the outliers against the final model
        r = (_predict(final.template, final.values, train_all, geometry, train_all.direction(), final.noise)
             - train_all.F)
        confirmed = flag(r / noise_model(train_all, geometry, final, robust=True, residuals=r), train_all.sweeps())
        confirmed &= flagged  # a sample kept in the fits is not taken out afterwards
        if (confirmed != flagged).any():
            return run_loop(data, geometry, heldout=None if held_given is None else heldout, candidates=candidates,
                            alpha=alpha, min_gain=min_gain, claim_fraction=claim_fraction,
                            support_fraction=support_fraction, max_effects=max_effects,
                            exclude=train_index[confirmed],
                            progress=lambda f, m: tell(0.9 + 0.1 * f, f"again without the samples the final model "
                                                                         f"explains: {m}"))
    return _with_conclusion(report)
