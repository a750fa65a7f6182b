"""The supply loop on the loop skeleton (:mod:`..skeleton`): which named supply effect
(:mod:`bifac3_model.supply.effects`) the residual needs.

:class:`SupplyLoop` supplies the pieces - the split by run, the baseline fit of the ports, the noise
floor, a likelihood-ratio screen of every candidate, the most significant fitted and judged on
held-out runs (equivalent explanations named there), the polish of the final fit, a labelled
data-driven correction for what no named effect explains, the report - and :func:`run_supply_loop`
runs them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ...errors import InvalidInputError, ModelDomainError, SolverError
from ...model.effects import actuator_force
from ...model.geometry import Geometry
from ...presets import PROTOTYPE
from ...supply.effects import SUPPLY_LIBRARY, SupplyEffect
from ...supply.integrate import SHORTEST_REDUCED_LENGTH
from ...supply.parameters import SupplyParameters
from ..dataset import TransientDataset
from ..skeleton import Decision, LoopState, Progress, run_skeleton
from .fit import (
    BASELINE_PARAMETERS,
    SUPPLY_NOISE_SAMPLES,
    SupplyRunsFit,
    _fit,
    _Problem,
    fit_supply_to_runs,
    heldout_rmse,
    screen_runs,
    start_from_data,
)
from .floor import EXACT_SUBSTEPS, noise_floor, noise_statistics
from .report import (
    EXPLAINED_BY_NOISE,
    Correction,
    RunPrediction,
    SupplyLoopReport,
    conclusion,
    fit_correction,
    force_rmse,
)

START_GRID = {
    "valve": tuple((d, o) for d in (0.0, 2e-3, 5e-3) for o in (5e-4, 2e-3, 5e-3)),
    "tubing": tuple((v, c) for v in (3e-6, 1e-5, 2e-5, 4e-5, 1e-4) for c in (2e-8, 3e-8, 5e-8, 1e-7)),
    "leak": ((1e-10,), (3e-9,), (1e-8,), (3e-8,)),
    "heat_exchange": ((0.01,), (0.03,), (0.1,), (0.3,), (1.0,)),
    "exhaust": ((0.3,), (0.6,), (1.5,), (3.0,)),
    "droop": ((1e6,), (3e6,), (1e7,), (3e7,)),
}
"""Starting values tried for each kind of effect before it is fitted (the best one is kept): a
tube's least-squares surface is a narrow valley in (volume, conductance, port conductance) with
local minima, a valve's has them in its dead time."""
EQUIVALENT_MARGIN = 0.05
"""Two effects explain the data equally well when their held-out errors differ by less than this
fraction of the larger one's excess over the noise."""
EXPLAINED = 1.05
"""The loop adds nothing more once the held-out error is within this factor of the noise floor
(after its first round, which is always run). Above it, a candidate must still pass the screen,
whose statistic allows for the slow supply noise the chambers carry: without that allowance, a
tube or valve that only smoothed the supply readings' noise passed for an effect - p = 1e-14 to
1e-19 on four campaigns out of 27, for 4 to 10 Pa of held-out gain."""
MIN_ABSOLUTE_GAIN = 0.03
"""...and an effect must lower the held-out error by at least this fraction of the floor (below
that, a held-out gain is the noise of the split, or a tube or valve smoothing the supply readings'
noise: 4 Pa on a 244 Pa floor for a tube that is not there; a tube that is, 30 Pa)."""
TRIALS_PER_ROUND = 3
"""The most significant candidates of a round that are fitted and compared on held-out runs..."""
RIVAL_STATISTIC = 0.25
"""...of those whose likelihood-ratio statistic is at least this fraction of the round's largest (a
candidate that takes a quarter as much off the residual to first order does not explain what the
best one does)."""


def free_with(free, effects) -> tuple[str, ...]:
    """The supply parameters ``free`` that still act with ``effects``: with heat exchange the gas is
    adiabatic and exchanges heat (its own energy balance), and eq. (5)'s gamma drops out."""
    if any(e.name == "heat_exchange" for e in effects):
        return tuple(n for n in free if n != "polytropic_index")
    return tuple(free)


def _kind(name: str) -> str:
    return "heat_exchange" if name == "heat_exchange" else name.split("_")[0]


def candidate_effects(data: TransientDataset, runs) -> list[str]:
    """The supply effects the runs can show: valves, tubes and droop on the ports they supply,
    exhaust ratios on ports they exhaust from pressure, leaks, heat exchange."""
    supplied, exhausted = set(), set()
    for run in runs:
        r = data.run(run)
        ps = r.p_supply
        chamber = np.vstack([r.p_c, r.p_i, r.p_e])
        for k, port in enumerate("cie"):
            if ps[k].max() > 2e3:
                supplied.add(port)
            if (chamber[k] - ps[k]).max() > 5e3:
                exhausted.add(port)
    names = [f"{kind}_{p}" for kind in ("valve", "tubing", "droop") for p in "cie" if p in supplied]
    names += [f"exhaust_{p}" for p in "cie" if p in exhausted]
    names += [f"leak_{p}" for p in "cie" if p in supplied] + ["leak_ci", "leak_ie", "heat_exchange"]
    return names


SERIES_KINDS = ("tubing", "droop")
"""Effects in series with their port: the baseline's conductance of that port has absorbed part of
them, so their starts are tried with it raised by each of PORT_MULTIPLIERS."""
PORT_MULTIPLIERS = (1.0, 1.2, 1.4, 1.7)
DEAD_VOLUME_LEFT = 0.05
"""A tube's start takes its volume out of its chamber's dead volume, leaving at least this fraction."""
SCREEN_EVALUATIONS = 15
"""Replays of the short fit that screens a candidate."""
SCREEN_SUBSTEPS = 4
"""Substeps of the screen's replays, as the loop's fits: 4 keep a strong supply droop finite, its flow
resolved within its bracket (:data:`bifac3_model.supply.effects.DROOP_TOLERANCE`)."""
TRIAL_EVALUATIONS = 60
"""Replays of a candidate's full fit, which starts from the screen's."""
POLISH_EVALUATIONS = 8
"""Replays of the final fit with the exact replay (EXACT_SUBSTEPS), from its fit at the loop's substeps."""
TRIAL_RUNS = 12
"""Training runs (spread over the modes) a candidate's full fit uses: its held-out error decides, and
the final model is refitted on every training run (:meth:`SupplyLoop.polish`)."""


def _screen(data, geometry, current: SupplyRunsFit, name, runs, substeps, ssr0, s2, tick, free=()):
    """Likelihood-ratio screen of adding effect ``name`` to ``current`` on ``runs``: the best of its
    START_GRID, then its parameters, the effects already there and the supply parameters ``free``
    fitted (SCREEN_EVALUATIONS replays). The statistic is the drop from ``ssr0`` (the sum of
    squared scaled residuals with the same fit without the new effect, on the same runs) over
    ``s2``, the residual variance; with its chi-square p-value and the fit. (The rest is freed
    with it: a tube in series with a port is partly a smaller conductance, which the baseline
    absorbed, partly its chamber's dead volume, which the baseline identified with the tube's
    volume in it, and partly a slower valve, which an earlier round may have added. ``free``: the
    ports' conductances, and the dead volumes a tube may take its volume from.)"""
    from scipy.stats import chi2

    kind = _kind(name)
    port = f"conductance_{name[-1]}" if kind in SERIES_KINDS and f"conductance_{name[-1]}" in free else None
    # a tube's volume is in the chamber's dead volume the baseline identified: each start takes it out
    dead = f"dead_volume_{name[-1]}" if kind == "tubing" and f"dead_volume_{name[-1]}" in free else None
    trial = (*current.supply_effects, SupplyEffect(name, START_GRID[kind][0]))
    pb = _Problem(data, geometry, current.supply, tuple(x for x in (port, dead) if x), trial, (name,), runs, substeps)
    dead_now = getattr(current.supply.dead_volumes, name[-1]) if dead else 0.0
    rows = np.array([([getattr(current.supply, port) * m] if port else [])
                     + ([max(dead_now - start[0], DEAD_VOLUME_LEFT * dead_now)] if dead else []) + list(start)
                     for start in START_GRID[kind] for m in (PORT_MULTIPLIERS if port else (1.0,))])
    rows = np.clip(rows, pb.lower, pb.upper)
    if tick is not None:
        tick()
    try:  # every start in one batch
        ssr = [float(np.sum(pb.scaled(p) ** 2)) for p in pb.model(rows)]
    except SolverError:  # some start is too stiff for the fitting replay: each on its own, skipping those
        ssr = []
        for row in rows:
            try:
                ssr.append(float(np.sum(pb.scaled(pb.model(row[None])[0]) ** 2)))
            except SolverError:
                ssr.append(np.inf)
    if not np.isfinite(min(ssr)):
        raise SolverError(f"no starting value of {name} can be replayed")
    best_supply, best = pb.parts(rows[int(np.argmin(ssr))])
    refit = tuple(x for x in free if not x.startswith("dead_volume_")) + ((dead,) if dead else ())
    f = _fit(data, geometry, best_supply, refit, best, None, runs, substeps, SCREEN_EVALUATIONS, tick)
    ssr1 = (f.rmse / f.noise) ** 2 * pb.n_residuals
    stat = max(ssr0 - ssr1, 0.0) / s2
    return stat, float(chi2.sf(stat, len(SUPPLY_LIBRARY[name].params))), f


def _predict(data, geometry, identified, fit: SupplyRunsFit, runs):
    """Model pressures (R, 3, N) and forces (R, N) of ``fit`` on ``runs``, and the problem (for
    its measured pressures and mask), from the batch replay at EXACT_SUBSTEPS."""

    pb = _Problem(data, geometry, fit.supply, (), fit.supply_effects, (), runs, EXACT_SUBSTEPS)
    p = pb.model(pb.v0[None])[0]
    F = np.stack([actuator_force(pb.L[j], p[j, 0], p[j, 1], p[j, 2], geometry, identified) for j in range(pb.R)])
    return p, F, pb


MIN_RUN_SAMPLES = 3


def baseline_parameters(data: TransientDataset, train, supplied) -> tuple[tuple[str, ...], dict[str, str]]:
    """(the supply parameters a baseline identifies, {parameter: why it is held at its start}).

    Every parameter of :data:`~.fit.BASELINE_PARAMETERS` the training runs excite: each supplied
    port's conductance, b, m and gamma, and the dead volume of each chamber a training run
    pressurises (its supply, or its gas, reaching 2 kPa). A port no training run supplies, a chamber
    none pressurises, has nothing in the records that fixes it: it is held, and the report says so."""
    pressurised = set(supplied)
    for run in train:
        r = data.run(run)
        for k, port in enumerate("cie"):
            if np.abs((r.p_c, r.p_i, r.p_e)[k]).max() > 2e3:
                pressurised.add(port)
    free, held = [], {}
    for name in BASELINE_PARAMETERS:
        port = name[-1] if name.startswith(("conductance_", "dead_volume_")) else None
        if port is None or (port in supplied if name.startswith("conductance_") else port in pressurised):
            free.append(name)
        elif name.startswith("conductance_"):
            held[name] = f"no training run supplies port {port}: held at its start"
        else:
            held[name] = f"no training run pressurises chamber {port}: held at its start"
    return tuple(free), held


def split_runs(data: TransientDataset, heldout_runs=None, geometry: Geometry | None = None
               ) -> tuple[list[int], list[int], list[str]]:
    """The training and held-out run ids of a supply loop (held out: ``heldout_runs``, or every 4th
    run), and the ports the training runs supply. Raises InvalidInputError naming what makes the
    data unusable: a split without runs on both sides, a run too short or not uniformly sampled,
    a plate distance outside the modelled range of ``geometry``, no port supplied."""

    runs = list(data.runs())
    for run in runs:
        r = data.run(run)
        if geometry is not None:
            lo, hi = SHORTEST_REDUCED_LENGTH * geometry.L_f, geometry.L_f
            bad = (r.L < lo) | (r.L > hi)
            if bad.any():
                k = int(np.flatnonzero(bad)[0])
                raise ModelDomainError("L_mm", f"of run {run} at t = {r.t[k]:.6g} s is {r.L[k] * 1e3:.6g} mm, outside "
                                       f"the modelled range {lo * 1e3:.4g} to {hi * 1e3:.4g} mm (0.05 L_f to L_f) "
                                       "of this geometry: is it the actuator the data was recorded on?")
        steps = np.diff(r.t)
        if r.n < MIN_RUN_SAMPLES:
            raise InvalidInputError("run", f"run {run} has {r.n} samples; a transient needs at least {MIN_RUN_SAMPLES}")
        if np.ptp(steps) > 1e-3 * steps.mean():
            k = int(np.argmax(np.abs(steps - np.median(steps))))
            raise InvalidInputError("t_s", f"of run {run} must be uniformly sampled: the interval after t = "
                                    f"{r.t[k]:.6g} s is {steps[k]:.6g} s where most are {np.median(steps):.6g} s")
    held = list(runs[3::4] if heldout_runs is None else dict.fromkeys(heldout_runs))
    unknown_runs = [r for r in held if r not in runs]
    if unknown_runs:
        raise InvalidInputError("heldout_runs", f"names runs the data does not have: {unknown_runs[:5]}")
    train = [r for r in runs if r not in held]
    if not held or not train:
        raise InvalidInputError("heldout_runs", f"must leave runs on both sides of the split; the data has "
                                f"{len(runs)} run{'s' if len(runs) != 1 else ''}, at least 2 are needed")
    supplied = [p for p in "cie" if any(data.run(r).p_supply["cie".index(p)].max() > 2e3 for r in train)]
    if not supplied:
        raise InvalidInputError("ps_c", "no training run supplies any port (every supply pressure stays below "
                                "2 kPa): there is no transient to fit")
    return train, held, supplied




@dataclass
class SupplyRound:
    """One round from its screen to its decision: ``scores`` (name -> [likelihood-ratio statistic,
    p]) and ``screened`` (name -> the screen's fit) of the candidates screened, the ``significant``
    ones by decreasing statistic, and after the trial, ``trials`` (name -> (fit on every training
    run, held-out RMSE [Pa]))."""

    scores: dict[str, list]
    screened: dict[str, SupplyRunsFit]
    significant: list[str]
    trials: dict[str, tuple[SupplyRunsFit, float]] = field(default_factory=dict)


class SupplyLoop:
    """The supply loop's pieces (:class:`~bifac3_model.identification.skeleton.LoopPieces`) on one
    set of runs; the arguments are :func:`run_supply_loop`'s. After the baseline it holds the split
    (``train``, ``held``), the candidates (``names``), the parameters fitted with every effect
    (``free``), the noise, the noise floor and inflation and the held-out error of the current
    model (``current_held``); ``failed`` the candidates that could not be replayed (out of every
    later round)."""

    def __init__(self, data: TransientDataset, geometry: Geometry, start: SupplyParameters, identified, *,
                 heldout_runs, candidates, alpha, min_gain, max_effects, substeps, progress):
        self.data, self.geometry, self.start, self.identified = data, geometry, start, identified
        self.heldout_runs, self.candidates, self.alpha, self.min_gain = heldout_runs, candidates, alpha, min_gain
        self.max_effects, self.substeps = max_effects, substeps
        self.progress = Progress(progress, 0.0, "baseline fit")
        self.failed: dict[str, str] = {}
        self.history: list[tuple] = []  # (model, held-out error, floor, inflation) before each effect added

    def baseline(self) -> SupplyRunsFit:
        data, geometry = self.data, self.geometry
        train, held, supplied = split_runs(data, self.heldout_runs, geometry)
        self.train, self.held = train, held
        names = list(self.candidates) if self.candidates is not None else candidate_effects(data, train)
        unknown = [n for n in names if n not in SUPPLY_LIBRARY]
        if unknown:
            raise InvalidInputError("candidates", f"names unknown supply effects {unknown}")
        self.names = names
        self.free, self.held_parameters = baseline_parameters(data, train, supplied)
        self.ports = tuple(f"conductance_{p}" for p in supplied)  # what a screen fits with the new effect
        self.dead_volumes = tuple(n for n in self.free if n.startswith("dead_volume_"))  # and a tube's chamber's
        start = self.start if self.start is not None else start_from_data(data, geometry, train)
        self.progress.stage(0.0, "baseline fit")
        baseline = fit_supply_to_runs(data, geometry, start, free=self.free, runs=train, substeps=self.substeps,
                                      tick=self.progress.tick)
        self.noise = baseline.noise
        self.floor, self.inflation = noise_statistics(data, geometry, baseline, train + held, self.noise,
                                                      substeps=self.substeps)
        self.current_held = self.before = heldout_rmse(data, geometry, baseline.supply, runs=held,
                                                       substeps=EXACT_SUBSTEPS)
        self.screen_on = screen_runs(data, train)
        self.trial_on = screen_runs(data, train, TRIAL_RUNS)
        self.n_screen = _Problem(data, geometry, baseline.supply, (), (), (), self.screen_on, 1).n_residuals
        return baseline

    def open_names(self, state: LoopState) -> list[str]:
        # every candidate not added is screened again each round: what an added effect explains changes
        added = state.added_names()
        return [n for n in self.names if n not in added and n not in self.failed]

    def another_round(self, state: LoopState, round_no: int) -> bool:
        """The first round always (a tube's volume in the baseline's dead volume can leave it within
        EXPLAINED of the floor, 208 against 199 Pa, while its screen tells it clearly); later
        rounds while the held-out error is above EXPLAINED x the floor."""
        return (len(state.added) < self.max_effects and (round_no == 1 or self.current_held > EXPLAINED * self.floor)
                and bool(self.open_names(state)))

    def screen(self, state: LoopState, round_no: int) -> SupplyRound:
        data, geometry, current, tick = self.data, self.geometry, state.current, self.progress.tick
        open_names = self.open_names(state)
        scores, screened = {}, {}
        null = _fit(data, geometry, current.supply, self.ports, current.supply_effects, None, self.screen_on,
                    SCREEN_SUBSTEPS, SCREEN_EVALUATIONS, tick)
        ssr0 = (null.rmse / null.noise) ** 2 * self.n_screen
        # the residual variance, inflated for the slow supply noise the chambers carry
        s2 = ssr0 / max(self.n_screen - len(null.names) - len(current.names), 1) * self.inflation
        for j, n in enumerate(open_names):
            self.progress.stage(0.2 + 0.6 * (len(state.added) + 0.5 * j / len(open_names)) / self.max_effects,
                                f"round {round_no}: screening {n} ({j + 1} of {len(open_names)})")
            try:
                *scores[n], screened[n] = _screen(data, geometry, current, n, self.screen_on, SCREEN_SUBSTEPS, ssr0,
                                                  s2, tick, free=self.ports + self.dead_volumes)
            except SolverError as exc:
                self.failed[n] = f"could not be screened: {exc}"
        open_names = [n for n in open_names if n in scores]
        significant = sorted((n for n in open_names if scores[n][1] < self.alpha), key=lambda n: -scores[n][0])
        if significant:  # rivals only: what scores far lower explains far less of what the best one explains
            best = scores[significant[0]][0]
            for n in significant[1:]:
                if scores[n][0] < RIVAL_STATISTIC * best:
                    state.rejected[n] = (f"significant (likelihood-ratio p = {scores[n][1]:.2g}) but not fitted: its "
                                         f"statistic {scores[n][0]:.3g} is under {RIVAL_STATISTIC:g} of the best "
                                         f"candidate's ({significant[0]}, {best:.3g})")
            significant = [n for n in significant if scores[n][0] >= RIVAL_STATISTIC * best]
        for n in open_names:
            if n not in significant:
                state.rejected[n] = f"not significant (likelihood-ratio p = {scores[n][1]:.2g})"
        return SupplyRound(scores, screened, significant)

    def trial(self, state: LoopState, round_no: int, r: SupplyRound) -> SupplyRound:
        """The TRIALS_PER_ROUND most significant fitted on every training run, each with its held-out error."""
        data, geometry, free, tick = self.data, self.geometry, self.free, self.progress.tick
        for n in r.significant[:TRIALS_PER_ROUND]:
            self.progress.stage(0.2 + 0.6 * (len(state.added) + 0.5 + 0.5 * len(r.trials) / TRIALS_PER_ROUND)
                                / self.max_effects, f"round {round_no}: fitting {n}")
            start = r.screened[n]  # the screen's fit: the new effect's values, the conductances with it
            try:
                # from the screen's fit, everything free (b, m, gamma and the dead volumes were identified
                # by the baseline, with no bound to escape from)
                free_n = free_with(free, start.supply_effects)
                trial = _fit(data, geometry, start.supply, free_n, start.supply_effects, None, self.trial_on,
                             self.substeps, TRIAL_EVALUATIONS, tick)
                held = heldout_rmse(data, geometry, trial.supply, trial.supply_effects, runs=self.held,
                                    substeps=EXACT_SUBSTEPS)
                r.trials[n] = (trial, held)
            except SolverError as exc:
                self.failed[n] = f"significant (p = {r.scores[n][1]:.2g}) but its fit failed: {exc}"
        return r

    def judge(self, state: LoopState, r: SupplyRound) -> Decision:
        """The trial with the lowest held-out error, if it removes ``min_gain`` of the held-out error
        above the noise floor and MIN_ABSOLUTE_GAIN of the floor; the other trials are refused, those
        within EQUIVALENT_MARGIN of it as equivalent explanations."""
        if not r.trials:
            return Decision(None, "no candidate is significant" if not r.significant else "no trial could be fitted")
        trials, scores, min_gain, floor, current_held = r.trials, r.scores, self.min_gain, self.floor, self.current_held
        best = min(trials, key=lambda n: trials[n][1])
        trial_held = trials[best][1]
        excess = max(current_held - floor, 1e-9)
        if not self.gains_enough(current_held, trial_held, floor):
            for n, (_, h) in trials.items():
                state.rejected[n] = (f"significant (p = {scores[n][1]:.2g}) but removes "
                                     f"{(current_held - h) / excess:.0%} of the held-out error above the noise floor "
                                     f"({current_held:.0f} -> {h:.0f} Pa, floor {floor:.0f} Pa): it needs "
                                     f"{min_gain:.0%} and {MIN_ABSOLUTE_GAIN * floor:.0f} Pa")
            return Decision(None, f"{best} does not lower the held-out error enough")
        same = [n for n, (_, h) in trials.items() if n != best and
                h - trial_held < EQUIVALENT_MARGIN * max(trial_held - floor, current_held - trial_held)]
        for n, (_, h) in trials.items():
            if n != best:
                state.rejected[n] = (f"explains the data as well as {best} ({h:.0f} against {trial_held:.0f} Pa held "
                                     "out): the data cannot tell them apart" if n in same else
                                     f"fitted, but {best} explains the held-out runs better ({trial_held:.0f} against "
                                     f"{h:.0f} Pa)")
        return Decision(best, f"{best}: likelihood-ratio p = {scores[best][1]:.2g}, held-out RMS pressure error "
                        f"{current_held:.0f} -> {trial_held:.0f} Pa",
                        {"statistic": scores[best][0], "p_value": scores[best][1], "heldout_rmse": trial_held,
                         "equivalent": same})

    def gains_enough(self, before: float, after: float, floor: float) -> bool:
        """Whether a held-out error going from ``before`` to ``after`` [Pa] is worth an effect: it
        removes ``min_gain`` of the error above the noise floor and MIN_ABSOLUTE_GAIN of the floor."""
        return ((before - after) / max(before - floor, 1e-9) >= self.min_gain
                and before - after >= MIN_ABSOLUTE_GAIN * floor)

    def fallback(self, state: LoopState, r: SupplyRound, decision: Decision) -> Decision:
        """``decision``: the supply loop tries its correction after the rounds (:meth:`correct`)."""
        return decision

    def record(self, r: SupplyRound, decision: Decision) -> dict:
        return {n: tuple(v) for n, v in r.scores.items()}

    def accept(self, state: LoopState, r: SupplyRound, decision: Decision) -> None:
        self.history.append((state.current, self.current_held, self.floor, self.inflation))
        state.current, self.current_held = r.trials[decision.name]
        # what the true model would leave, and how slow it is, now judged with the better model
        self.floor, self.inflation = noise_statistics(self.data, self.geometry, state.current, self.train + self.held,
                                                      self.noise, substeps=self.substeps)

    def close(self, state: LoopState) -> None:
        """The candidates that failed join those refused; an effect added is neither."""
        added = state.added_names()
        state.rejected = {n: r for n, r in (state.rejected | self.failed).items() if n not in added}

    def polish(self, state: LoopState) -> None:
        """A model with effects refitted on every training run, then with the replay at EXACT_SUBSTEPS,
        and its held-out error again. The last effect added must still earn its place so refitted
        (:meth:`gains_enough` against the model before it: its round judged it on a fit to
        TRIAL_RUNS, which on a small campaign can fit the noise): else it is dropped, and the model
        before it is polished instead. The noise floor of the final model at EXACT_SUBSTEPS."""
        data, geometry = self.data, self.geometry
        while state.added:
            self.progress.stage(0.85, "polishing the final fit")
            current = state.current
            free = free_with(self.free, current.supply_effects)
            # on every training run (the trials fitted TRIAL_RUNS), then with the exact replay
            current = _fit(data, geometry, current.supply, free, current.supply_effects, None, self.train,
                           self.substeps, TRIAL_EVALUATIONS, self.progress.tick)
            current = _fit(data, geometry, current.supply, free, current.supply_effects, None, self.train,
                           EXACT_SUBSTEPS, POLISH_EVALUATIONS, self.progress.tick, SUPPLY_NOISE_SAMPLES)
            held = heldout_rmse(data, geometry, current.supply, current.supply_effects, runs=self.held,
                                substeps=EXACT_SUBSTEPS)
            previous, previous_held, previous_floor, previous_inflation = self.history[-1]
            if self.gains_enough(previous_held, held, self.floor):
                state.current, self.current_held = current, held
                break
            dropped = state.added.pop()
            self.history.pop()
            state.rejected[dropped.name] = (
                f"added in its round ({previous_held:.0f} -> {dropped.evidence['heldout_rmse']:.0f} Pa held out, "
                f"fitted to {len(self.trial_on)} training runs), but refitted on all {len(self.train)} it leaves "
                f"{held:.0f} Pa: not enough gain to keep it")
            state.current, self.current_held = previous, previous_held
            self.floor, self.inflation = previous_floor, previous_inflation
        self.floor = noise_floor(data, geometry, state.current, self.train + self.held, self.noise)

    def judge_heldout(self, state: LoopState) -> None:
        """Nothing left to judge: every effect was added on its held-out error (:meth:`judge`)."""

    def equivalents(self, state: LoopState) -> None:
        """Nothing left to find: the equivalent explanations are the trials :meth:`judge` could not
        tell from the one added."""

    def correct(self, state: LoopState) -> None:
        """The data-driven correction, when the held-out error is above EXPLAINED_BY_NOISE x the floor,
        kept if it removes ``min_gain`` of the held-out error above the floor.

        Named effects that leave the held-out error above EXPLAINED_BY_NOISE x the floor are not
        claimed: the records hold something the library does not have (a valve's cracking pressure,
        say), which a named effect can only mimic in part (a leak, an exhaust ratio each take some
        of it). They go to the rejected with their figures, and the correction is fitted on the
        baseline instead."""
        data, geometry = self.data, self.geometry
        self.progress.stage(0.9, "correction and report")
        self.unclaimed: tuple[str, ...] = ()
        if state.added and self.current_held > EXPLAINED_BY_NOISE * self.floor:
            names = tuple(state.added_names())
            for d in state.added:
                state.rejected[d.name] = (
                    f"lowers the held-out error ({self.before:.0f} -> {self.current_held:.0f} Pa with "
                    f"{', '.join(names)}) but leaves it at {self.current_held / self.floor:.1f} x the noise floor "
                    f"({self.floor:.0f} Pa): the records hold an effect outside the library, which a named one "
                    "would only mimic; not claimed")
            self.unclaimed = names
            state.added.clear()
            state.current, self.current_held = state.baseline, self.before
            self.floor = noise_floor(data, geometry, state.baseline, self.train + self.held, self.noise)
        self.p_train, self.F_train, self.pb_train = _predict(data, geometry, self.identified, state.current, self.train)
        self.p_held, self.F_held, self.pb_held = _predict(data, geometry, self.identified, state.current, self.held)
        self.correction: Correction | None = None
        current_held, floor = self.current_held, self.floor
        if current_held > EXPLAINED_BY_NOISE * floor:
            trial_corr, corr_held = fit_correction(self.p_train, self.p_held, self.pb_train, self.pb_held)
            if (current_held - corr_held) / max(current_held - floor, 1e-9) >= self.min_gain:
                self.correction, self.current_held = trial_corr, corr_held
            else:
                state.rejected["data-driven correction"] = (
                    f"removes {(current_held - corr_held) / (current_held - floor):.0%} of the held-out error above "
                    f"the noise floor, less than {self.min_gain:.0%}")

    def report(self, state: LoopState) -> SupplyLoopReport:
        data, geometry, train, held, correction = self.data, self.geometry, self.train, self.held, self.correction
        p0_train, F0_train, _ = _predict(data, geometry, self.identified, state.baseline, train)
        p0_held, F0_held, _ = _predict(data, geometry, self.identified, state.baseline, held)
        predictions = []
        for ids, p0, p1, F0, F1, pb, is_held in (
                (train, p0_train, self.p_train, F0_train, self.F_train, self.pb_train, False),
                (held, p0_held, self.p_held, F0_held, self.F_held, self.pb_held, True)):
            for j, r in enumerate(ids):
                rec = data.run(r)
                n = rec.n
                final = p1[j, :, :n]
                if correction is not None:
                    final = correction.apply(final, pb.ps[j, :, :n], rec.t)
                predictions.append(RunPrediction(r, is_held, rec.t, np.vstack([rec.p_c, rec.p_i, rec.p_e]),
                                                 p0[j, :, :n], final, rec.F, F0[j, :n], F1[j, :n]))
        predictions.sort(key=lambda p: p.run)
        force_before, force_after = force_rmse(data, held, F0_held), force_rmse(data, held, self.F_held)
        added = tuple(state.added_names())
        equivalents = {d.name: d.evidence["equivalent"] for d in state.added}
        text = conclusion(added, equivalents, correction, self.before, self.current_held, self.floor, self.noise,
                          self.held_parameters, self.unclaimed)
        self.progress.stage(1.0, "done")
        return SupplyLoopReport(state.baseline, state.current, self.before, self.current_held, force_before,
                                force_after, self.noise, self.floor, added, {d.name: d.evidence for d in state.added},
                                state.rejected, correction, equivalents, tuple(state.rounds), text, tuple(train),
                                tuple(held), tuple(predictions), dict(self.held_parameters))


def run_supply_loop(data: TransientDataset, geometry: Geometry, start: SupplyParameters | None = None,
                    identified=None, *,
                    heldout_runs=None, candidates=None, alpha: float = 1e-3, min_gain: float = 0.1,
                    max_effects: int = 5, substeps: int = 4, progress=None) -> SupplyLoopReport:
    """Fit the supply side to recorded runs, find which named supply effect the residual needs, add
    it, repeat (the static loop's discipline, on transients).

    The runs are split by run: ``heldout_runs`` (default every 4th) are never fitted. The baseline
    identifies the bench (:func:`baseline_parameters`: the conductances of the ports the training runs
    supply, b, m, gamma and the dead volumes), from ``start`` or, when None, from a start read off
    the records (:func:`~.fit.start_from_data`); what no training run excites is held at the start
    and listed in the report. Each round screens every
    candidate (:func:`candidate_effects`) with a likelihood-ratio test (:func:`_screen`: its own
    parameters fitted on a few training runs); the TRIALS_PER_ROUND most significant (p <
    ``alpha``, and within RIVAL_STATISTIC of the best) are fitted on TRIAL_RUNS training runs with
    everything else free, from their screen's fit, and the one with the
    lowest held-out error is kept if it removes at least ``min_gain`` of the held-out error in
    excess of the noise floor (:func:`noise_floor`); others within EQUIVALENT_MARGIN of it are
    reported as equivalent explanations. The final fit is refitted on every training run, then
    polished with the replay at EXACT_SUBSTEPS (its parameters and standard errors free of the
    fitting replay's integration error). When no named effect is left to add and the held-out
    error is still above 1.3 x the floor, a data-driven :class:`Correction` is tried, kept on the
    same held-out rule, labelled.

    ``identified`` (the force model; the prototype's by default) gives the forces reported beside
    the pressures. ``progress(fraction, message)`` is called as the loop goes (it may raise to cancel).
    """

    identified = PROTOTYPE.identified if identified is None else identified
    return run_skeleton(SupplyLoop(data, geometry, start, identified, heldout_runs=heldout_runs,
                                   candidates=candidates, alpha=alpha, min_gain=min_gain, max_effects=max_effects,
                                   substeps=substeps, progress=progress))
