"""Fitting the supply side to recorded transients (the first stage of the supply loop).

:func:`fit_supply_to_runs` fits the paper's supply parameters - the port conductances C of eqs.
(1)-(4), the critical ratio b, the polytropic index of eq. (5), the dead volumes - and any supply
effects' parameters, to the chamber pressures of many recorded runs at once, by bounded nonlinear
least squares (``scipy.optimize.least_squares``, trust-region reflective) on the residuals of the
three chamber pressures over every sample, scaled by the pressure noise.

Every evaluation replays all runs together (:func:`~bifac3_model.batch_replay.replay_batch`), and
the Jacobian by forward differences replays the runs under every perturbed parameter set in the
same batch. Conductances, dead volumes and the effects' volumes, conductances and times are
fitted in log space (positive, over decades); b, gamma and ratios linearly.

Not yet here (the rest of the supply loop): the forward selection of supply effects with held-out
justification, the data-driven correction, the report.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from .batch_replay import replay_batch
from .dataset import TransientDataset
from .dynamics import SupplyParameters
from .errors import InvalidInputError, SolverError
from .geometry import Geometry
from .supply_effects import SUPPLY_LIBRARY, SupplyEffect, SupplySystem
from .volumes import DeadVolumes

ISOMETRIC_SPREAD = 1e-4
"""A run whose recorded L spans less than this [m] is replayed at its mean L: a displacement
reading's noise would otherwise be taken for plate motion (volume changes)."""

_BASE_BOUNDS = {
    "conductance_c": (1e-10, 1e-6), "conductance_i": (1e-10, 1e-6), "conductance_e": (1e-10, 1e-6),
    "critical_pressure_ratio": (0.05, 0.95), "polytropic_index": (1.0, 1.4),
    "dead_volume_c": (1e-8, 1e-2), "dead_volume_i": (1e-8, 1e-2), "dead_volume_e": (1e-8, 1e-2),
}
_LOG = {"conductance_c", "conductance_i", "conductance_e", "dead_volume_c", "dead_volume_i", "dead_volume_e"}
_LOG_UNITS = {"s", "m^3", "m^3/(s Pa)", "Pa s/kg"}


@dataclass(frozen=True)
class SupplyRunsFit:
    """Result of :func:`fit_supply_to_runs`.

    Attributes
    ----------
    supply : the fitted supply parameters.  supply_effects : the effects with fitted values.
    names, values, stderr : the free parameters, their values and standard errors (SI).
    rmse : RMS chamber-pressure error over the runs fitted [Pa].  noise : the pressure noise
    estimated from the records [Pa].  success, message : from the solver.  n_evaluations : replays.
    """

    supply: SupplyParameters
    supply_effects: tuple[SupplyEffect, ...]
    names: tuple[str, ...]
    values: np.ndarray
    stderr: np.ndarray
    rmse: float
    noise: float
    success: bool
    message: str
    n_evaluations: int


def replayed_length(run) -> np.ndarray:
    """The plate distance a run is replayed with: its mean when it spans less than ISOMETRIC_SPREAD."""
    return np.full(run.n, run.L.mean()) if np.ptp(run.L) < ISOMETRIC_SPREAD else run.L


def pressure_noise(data: TransientDataset) -> float:
    """Noise of the pressure readings [Pa]: the median absolute second difference within runs over
    all three chambers, / (0.6745 sqrt 6) - white noise of standard deviation s has second
    differences of standard deviation s sqrt 6, while a smooth transient's nearly cancel, and the
    median ignores the few samples of a fast fill."""
    diffs = []
    for run in data.runs():
        r = data.run(run)
        for p in (r.p_c, r.p_i, r.p_e):
            diffs.append(np.diff(p, 2))
    d = np.concatenate(diffs)
    return float(np.median(np.abs(d - np.median(d))) / (0.6745 * np.sqrt(6.0)))


def _supply_from(values: dict[str, float]) -> SupplyParameters:
    v = dict(values)
    dead = DeadVolumes(v.pop("dead_volume_c"), v.pop("dead_volume_i"), v.pop("dead_volume_e"))
    return SupplyParameters(**v, dead_volumes=dead)


CRITICAL_RATIO_STARTS = (0.2, 0.35, 0.5, 0.65)
"""Starting values of b for :func:`fit_supply_to_runs`: the least-squares surface has poor local
minima in b (from b = 0.5, a campaign made with b = 0.4 ended at the bound 0.05 with 5 x the
noise), so the fit starts from each and keeps the best."""


def fit_supply_to_runs(data: TransientDataset, geometry: Geometry, start: SupplyParameters, *,
                       free=("conductance_c", "conductance_i", "conductance_e", "critical_pressure_ratio"),
                       supply_effects=(), free_effects=None, runs=None, substeps: int = 4,
                       max_evaluations: int = 60) -> SupplyRunsFit:
    """Fit supply parameters (``free``, names of :meth:`SupplyParameters.as_dict`) and the
    parameters of ``supply_effects`` (``free_effects``: effect names, all of them by default) to the
    chamber pressures of ``runs`` (ids; default all) of ``data``, starting from ``start`` and the
    effects' given values. The runs must have the same number of samples, uniformly sampled.

    With b free, the fit starts from each of CRITICAL_RATIO_STARTS (and ``start``'s own b) with the
    conductances refitted first, and keeps the lowest residual.
    """
    if "critical_pressure_ratio" not in free:
        return _fit(data, geometry, start, free, supply_effects, free_effects, runs, substeps, max_evaluations)
    others = tuple(n for n in free if n != "critical_pressure_ratio")
    best = None
    for b in sorted({*CRITICAL_RATIO_STARTS, start.critical_pressure_ratio}):
        s0 = _supply_from(start.as_dict() | {"critical_pressure_ratio": b})
        pre = _fit(data, geometry, s0, others, supply_effects, (), runs, substeps, 15) if others else None
        s1 = pre.supply if pre is not None else s0
        fx = pre.supply_effects if pre is not None else supply_effects
        f = _fit(data, geometry, s1, free, fx, free_effects, runs, substeps, max_evaluations)
        if best is None or f.rmse < best.rmse:
            best = f
    return best


class _Problem:
    """A supply fit's parameter vector - the free supply parameters, then the free effects'
    parameters, in SI units - and its model: :meth:`model` replays every run under each row of a
    (M, p) array of parameter sets, in one batch."""

    def __init__(self, data, geometry, start, free, supply_effects, free_effects, runs, substeps):
        self.base = start.as_dict()
        self.free = tuple(free)
        unknown = [n for n in self.free if n not in _BASE_BOUNDS]
        if unknown:
            raise InvalidInputError("free", f"names unknown supply parameters {unknown}; known: "
                                    f"{', '.join(_BASE_BOUNDS)}")
        self.effects = tuple(supply_effects)
        free_effects = tuple(e.name for e in self.effects) if free_effects is None else tuple(free_effects)
        names, lower, upper, logs = list(self.free), [], [], []
        for n in self.free:
            lower.append(_BASE_BOUNDS[n][0])
            upper.append(_BASE_BOUNDS[n][1])
            logs.append(n in _LOG)
        self.slots = []  # (effect index, parameter index) of each free effect parameter
        for j, e in enumerate(self.effects):
            if e.name not in free_effects:
                continue
            spec = SUPPLY_LIBRARY[e.name]
            for q, (pname, unit, (lo, hi)) in enumerate(zip(spec.params, spec.units, spec.bounds, strict=True)):
                names.append(f"{e.name}.{pname}")
                logs.append(unit in _LOG_UNITS)
                lower.append(max(lo, 1e-12) if unit in _LOG_UNITS else lo)
                upper.append(hi)
                self.slots.append((j, q))
        self.names = tuple(names)
        self.logs = np.array(logs, dtype=bool)
        self.lower, self.upper = np.array(lower, dtype=float), np.array(upper, dtype=float)
        v0 = [self.base[n] for n in self.free] + [self.effects[j].values[q] for j, q in self.slots]
        self.v0 = np.clip(np.array(v0, dtype=float), self.lower, self.upper)
        run_ids = list(data.runs()) if runs is None else list(runs)
        if not run_ids:
            raise InvalidInputError("runs", "is empty: nothing to fit")
        recs = [data.run(r) for r in run_ids]
        sizes = {r.n for r in recs}
        if len(sizes) != 1:
            raise InvalidInputError("runs", f"must have the same number of samples for a joint fit; got "
                                    f"{sorted(sizes)}")
        self.t = np.stack([r.t for r in recs])
        self.L = np.stack([replayed_length(r) for r in recs])
        self.ps = np.stack([r.p_supply for r in recs])
        self.measured = np.stack([np.vstack([r.p_c, r.p_i, r.p_e]) for r in recs])  # (R, 3, N)
        self.noise = max(pressure_noise(data), 1.0)
        self.R = len(recs)
        self.geometry, self.substeps = geometry, substeps
        self.evaluations = 0

    def to_x(self, v):
        return np.where(self.logs, np.log(np.maximum(v, 1e-300)), v)

    def from_x(self, x):
        return np.where(self.logs, np.exp(x), x)

    def parts(self, v):
        """(supply parameters, supply effects) of one parameter vector."""
        supply = _supply_from(dict(self.base) | dict(zip(self.free, v[:len(self.free)], strict=True)))
        values = [list(e.values) for e in self.effects]
        for (j, q), val in zip(self.slots, v[len(self.free):], strict=True):
            values[j][q] = val
        return supply, tuple(SupplyEffect(e.name, tuple(vals)) for e, vals in zip(self.effects, values, strict=True))

    def model(self, vs: np.ndarray) -> np.ndarray:
        """Gauge chamber pressures (M, R, 3, N) [Pa] under each row of vs (M, p)."""
        self.evaluations += len(vs)
        systems, dead = [], []
        for v in vs:
            supply, effects = self.parts(v)
            systems += [SupplySystem(supply, effects)] * self.R
            dead += [[supply.dead_volumes.c, supply.dead_volumes.i, supply.dead_volumes.e]] * self.R
        M = len(vs)
        p = replay_batch(self.geometry, SupplySystem.stack(systems), np.array(dead), t=np.tile(self.t, (M, 1)),
                         L=np.tile(self.L, (M, 1)), p_supply=np.tile(self.ps, (M, 1, 1)), substeps=self.substeps)
        return p.reshape(M, self.R, 3, -1)

    def scaled(self, pressures) -> np.ndarray:
        return ((pressures - self.measured) / self.noise).ravel()


def _fit(data, geometry, start, free, supply_effects, free_effects, runs, substeps, max_evaluations):
    pb = _Problem(data, geometry, start, free, supply_effects, free_effects, runs, substeps)
    cache: dict = {}

    def residuals(x):
        key = x.tobytes()
        if key not in cache:
            cache.clear()
            cache[key] = pb.scaled(pb.model(pb.from_x(x)[None])[0])
        return cache[key]

    def jacobian(x):
        h = 1e-4 * np.maximum(np.abs(x), 1.0)
        hi = pb.to_x(pb.upper)
        xs = np.array([x] + [x + np.eye(x.size)[k] * h[k] for k in range(x.size)])
        back = xs[1:].diagonal() > hi  # at the upper bound: step back instead
        for k in np.flatnonzero(back):
            xs[k + 1, k] = x[k] - h[k]
        out = pb.model(pb.from_x(xs))
        f0 = pb.scaled(out[0])
        J = np.empty((f0.size, x.size))
        for k in range(x.size):
            J[:, k] = (pb.scaled(out[k + 1]) - f0) / (xs[k + 1, k] - x[k])
        return J

    sol = least_squares(residuals, pb.to_x(pb.v0), jac=jacobian, bounds=(pb.to_x(pb.lower), pb.to_x(pb.upper)),
                        method="trf", x_scale="jac", max_nfev=max_evaluations)
    values = pb.from_x(sol.x)
    dof = max(sol.fun.size - values.size, 1)
    s2 = 2 * sol.cost / dof
    try:
        stderr_x = np.sqrt(np.clip(np.diag(np.linalg.inv(sol.jac.T @ sol.jac) * s2), 0.0, None))
    except np.linalg.LinAlgError:
        stderr_x = np.full(values.size, np.inf)
    stderr = np.where(pb.logs, values * stderr_x, stderr_x)  # delta method for the log-space ones
    supply, effects = pb.parts(values)
    rmse = float(np.sqrt(np.mean((sol.fun * pb.noise) ** 2)))
    return SupplyRunsFit(supply, effects, pb.names, values, stderr, rmse, pb.noise, bool(sol.success),
                         str(sol.message), pb.evaluations)


def heldout_rmse(data: TransientDataset, geometry: Geometry, supply: SupplyParameters, supply_effects=(),
                 runs=None, substeps: int = 8) -> float:
    """RMS chamber-pressure error [Pa] of a supply model on ``runs`` (default all) of ``data``."""
    pb = _Problem(data, geometry, supply, (), supply_effects, (), runs, substeps)
    return float(np.sqrt(np.mean((pb.model(pb.v0[None])[0] - pb.measured) ** 2)))


# --- the loop: which supply effect does the data need? ----------------------------------------

EFFECT_NULL = {"valve": (0.0, 1e-5), "tubing": (1e-6, 1e-6), "leak": (1e-12,), "heat_exchange": (1e3,),
               "exhaust": (1.0,), "droop": (0.0,)}
"""Parameter values at which each kind of supply effect (nearly) vanishes, where its score is taken
(a tube of 1 cm^3 rather than none: a vanishing tube is too stiff for the batch replay)."""
EFFECT_PROBE = {"valve": (1e-4, 1e-4), "tubing": (2e-6, 5e-7), "leak": (1e-11,), "heat_exchange": (2.0,),
                "exhaust": (0.9,), "droop": (1e7,)}
"""A small step of each parameter away from EFFECT_NULL: the finite difference of the score."""
EFFECT_START = {"valve": (2e-3, 2e-3), "tubing": (1e-5, 3e-8), "leak": (1e-10,), "heat_exchange": (0.1,),
                "exhaust": (0.5,), "droop": (1e8,)}
"""Starting values of each kind's parameters when it is fitted."""


def _kind(name: str) -> str:
    return "heat_exchange" if name == "heat_exchange" else name.split("_")[0]


@dataclass(frozen=True)
class SupplyLoopReport:
    """Result of :func:`run_supply_loop`.

    baseline, final : the fits before and after the effects were added.
    heldout_before, heldout_after : RMS chamber-pressure error on the held-out runs [Pa].
    noise : the pressure noise [Pa].  effects : names added, in order.  evidence : name -> (score
    statistic, p-value, held-out RMSE with it [Pa]).  rejected : name -> reason.  conclusion : text.
    train_runs, heldout_runs : the split (by run).
    """

    baseline: SupplyRunsFit
    final: SupplyRunsFit
    heldout_before: float
    heldout_after: float
    noise: float
    effects: tuple[str, ...]
    evidence: dict
    rejected: dict
    conclusion: str
    train_runs: tuple[int, ...]
    heldout_runs: tuple[int, ...]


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


def _exact_residual(data, geometry, fit: SupplyRunsFit, runs, noise) -> np.ndarray:
    """Scaled residual of ``fit`` on ``runs`` from the adaptive replay (free of the batch replay's
    small, systematic integration error, which a score test would take for an effect)."""
    from .dynamics import replay
    from .presets import PROTOTYPE

    out = []
    for run in runs:
        r = data.run(run)
        rep = replay(geometry, PROTOTYPE.identified, fit.supply, t=r.t, L=replayed_length(r), p_supply=r.p_supply,
                     supply_effects=fit.supply_effects)
        out.append(np.vstack([rep.p_c - r.p_c, rep.p_i - r.p_i, rep.p_e - r.p_e]))
    return (np.stack(out) / noise).ravel()


def _score(data, geometry, fit: SupplyRunsFit, free, name, runs, substeps, residual):
    """Lagrange-multiplier (score) statistic of adding effect ``name`` to ``fit`` at its null values,
    the fitted parameters projected out, and its chi-square p-value."""
    from scipy.stats import chi2

    kind = _kind(name)
    null, probe = np.array(EFFECT_NULL[kind]), np.array(EFFECT_PROBE[kind])
    pb = _Problem(data, geometry, fit.supply, free, (*fit.supply_effects, SupplyEffect(name, tuple(null))), None,
                  runs, substeps)
    v0 = pb.v0.copy()
    n_c = null.size
    steps = np.concatenate([1e-3 * np.abs(v0[:-n_c]) + 1e-300, probe - null])
    vs = np.array([v0] + [v0 + np.eye(v0.size)[k] * steps[k] for k in range(v0.size)])
    out = pb.model(vs)
    f0 = pb.scaled(out[0])
    J = np.column_stack([(pb.scaled(out[k + 1]) - f0) / steps[k] for k in range(v0.size)])
    J_base, J_c = J[:, :-n_c], J[:, -n_c:]
    Q = J_c - J_base @ np.linalg.lstsq(J_base, J_c, rcond=None)[0]
    r = -residual  # the score is along -J^T r for r = model - data
    s2 = float(residual @ residual) / max(residual.size - v0.size, 1)
    g = Q.T @ r
    stat = float(g @ np.linalg.lstsq(Q.T @ Q, g, rcond=None)[0] / s2)
    return stat, float(chi2.sf(stat, n_c))


def run_supply_loop(data: TransientDataset, geometry: Geometry, start: SupplyParameters, *, heldout_runs=None,
                    candidates=None, alpha: float = 1e-3, min_gain: float = 0.1, max_effects: int = 3,
                    substeps: int = 4) -> SupplyLoopReport:
    """Fit the supply side to recorded runs, find which named supply effect the residual needs, add
    it, repeat (the static loop's discipline, on transients).

    The runs are split by run: ``heldout_runs`` (default every 4th) are never fitted. The baseline
    fits the conductances of the ports the training runs supply and b. Each round scores every
    candidate (:func:`candidate_effects`) at its null values - a Lagrange-multiplier test, the
    residual from the adaptive replay, the fitted parameters projected out; the most significant
    (p < ``alpha``) is fitted with everything else free, and kept only if it removes at least
    ``min_gain`` of the held-out error in excess of the noise; otherwise it is rejected with that
    reason and the next is tried.
    """
    runs = list(data.runs())
    held = list(runs[3::4] if heldout_runs is None else heldout_runs)
    train = [r for r in runs if r not in held]
    if not held or not train:
        raise InvalidInputError("heldout_runs", f"must leave runs on both sides of the split; {len(runs)} runs")
    supplied = [p for p in "cie" if any(data.run(r).p_supply["cie".index(p)].max() > 2e3 for r in train)]
    free = tuple(f"conductance_{p}" for p in supplied) + ("critical_pressure_ratio",)
    baseline = fit_supply_to_runs(data, geometry, start, free=free, runs=train, substeps=substeps)
    noise = baseline.noise
    current, current_held = baseline, heldout_rmse(data, geometry, baseline.supply, runs=held)
    before = current_held
    names = list(candidates) if candidates is not None else candidate_effects(data, train)
    unknown = [n for n in names if n not in SUPPLY_LIBRARY]
    if unknown:
        raise InvalidInputError("candidates", f"names unknown supply effects {unknown}")
    added, evidence, rejected = [], {}, {}
    while len(added) < max_effects:
        open_names = [n for n in names if n not in added and n not in rejected]
        if not open_names:
            break
        residual = _exact_residual(data, geometry, current, train, noise)
        scores = {}
        for n in list(open_names):
            try:
                scores[n] = _score(data, geometry, current, free, n, train, substeps, residual)
            except SolverError as exc:
                rejected[n] = f"could not be scored: {exc}"
                open_names.remove(n)
        significant = sorted((n for n in open_names if scores[n][1] < alpha), key=lambda n: -scores[n][0])
        for n in open_names:
            if n not in significant:
                rejected[n] = f"not significant (score p = {scores[n][1]:.2g})"
        accepted = False
        for n in significant:
            trial_effects = (*current.supply_effects, SupplyEffect(n, EFFECT_START[_kind(n)]))
            trial = _fit(data, geometry, current.supply, free, trial_effects, None, train, substeps, 60)
            trial_held = heldout_rmse(data, geometry, trial.supply, trial.supply_effects, runs=held)
            gain = (current_held - trial_held) / max(current_held - noise, 1e-9)
            if gain >= min_gain:
                added.append(n)
                evidence[n] = (scores[n][0], scores[n][1], trial_held)
                current, current_held = trial, trial_held
                accepted = True
                break
            rejected[n] = (f"significant (score p = {scores[n][1]:.2g}) but removes {gain:.0%} of the held-out "
                           f"error above the noise ({current_held:.0f} -> {trial_held:.0f} Pa), less than "
                           f"{min_gain:.0%}")
        if not accepted:
            break
    if added:
        text = (f"Added {', '.join(added)}: held-out RMS pressure error {before:.0f} -> {current_held:.0f} Pa "
                f"(noise {noise:.0f} Pa).")
    else:
        text = f"No supply effect is needed: held-out RMS pressure error {before:.0f} Pa (noise {noise:.0f} Pa)."
    return SupplyLoopReport(baseline, current, before, current_held, noise, tuple(added), evidence, rejected, text,
                            tuple(train), tuple(held))
