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

The loop (:func:`run_supply_loop`) then asks which named supply effect
(:mod:`bifac3_model.supply_effects`) the residual needs: score tests at each effect's null values,
the best candidates fitted and judged on held-out runs, equivalent explanations named, and a
labelled data-driven correction for what no named effect explains.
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
                       max_evaluations: int = 60, tick=None) -> SupplyRunsFit:
    """Fit supply parameters (``free``, names of :meth:`SupplyParameters.as_dict`) and the
    parameters of ``supply_effects`` (``free_effects``: effect names, all of them by default) to the
    chamber pressures of ``runs`` (ids; default all) of ``data``, starting from ``start`` and the
    effects' given values. Each run must be uniformly sampled; runs may differ in length.

    With b free, the other parameters are first fitted at each of CRITICAL_RATIO_STARTS (and
    ``start``'s own b), and the whole fit continues from the best of these. ``tick`` (no
    arguments) is called before every replay: a progress report, or a way to cancel (by raising).
    """
    if "critical_pressure_ratio" not in free:
        return _fit(data, geometry, start, free, supply_effects, free_effects, runs, substeps, max_evaluations, tick)
    others = tuple(n for n in free if n != "critical_pressure_ratio")
    best = None
    for b in sorted({*CRITICAL_RATIO_STARTS, start.critical_pressure_ratio}):
        s0 = _supply_from(start.as_dict() | {"critical_pressure_ratio": b})
        pre = _fit(data, geometry, s0, others or free, supply_effects, (), runs, substeps, 15, tick)
        if best is None or pre.rmse < best.rmse:
            best = pre
    return _fit(data, geometry, best.supply, free, best.supply_effects, free_effects, runs, substeps,
                max_evaluations, tick)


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
        for r in recs:
            steps = np.diff(r.t)
            if r.n < 3 or np.ptp(steps) > 1e-3 * steps.mean():
                raise InvalidInputError("t", f"of run {r.run} must be uniformly sampled with at least 3 samples for "
                                        f"the supply fit (intervals {steps.min():.6g} to {steps.max():.6g} s)")
        # runs of different lengths are padded to the longest, their inputs held, the padding masked out
        N = max(r.n for r in recs)
        self.mask = np.zeros((len(recs), 1, N))
        t, L, ps, measured = [], [], [], []
        for j, r in enumerate(recs):
            extra = N - r.n
            dt = (r.t[-1] - r.t[0]) / (r.n - 1)
            t.append(np.concatenate([r.t, r.t[-1] + dt * np.arange(1, extra + 1)]))
            L.append(np.pad(replayed_length(r), (0, extra), mode="edge"))
            ps.append(np.pad(r.p_supply, ((0, 0), (0, extra)), mode="edge"))
            measured.append(np.pad(np.vstack([r.p_c, r.p_i, r.p_e]), ((0, 0), (0, extra)), mode="edge"))
            self.mask[j, 0, :r.n] = 1.0
        self.t, self.L, self.ps, self.measured = np.stack(t), np.stack(L), np.stack(ps), np.stack(measured)
        self.n_residuals = int(3 * self.mask.sum())
        self.noise = max(pressure_noise(data), 1.0)
        self.run_ids = tuple(run_ids)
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
        """Residuals model - measured / noise, flat; zero on the padding."""
        return ((pressures - self.measured) * self.mask / self.noise).ravel()

    def rmse(self, pressures) -> float:
        """RMS chamber-pressure error over the real samples [Pa]."""
        return float(np.sqrt(np.sum(((pressures - self.measured) * self.mask) ** 2) / self.n_residuals))


def _fit(data, geometry, start, free, supply_effects, free_effects, runs, substeps, max_evaluations, tick=None):
    pb = _Problem(data, geometry, start, free, supply_effects, free_effects, runs, substeps)
    cache: dict = {}

    def residuals(x):
        if tick is not None:
            tick()
        key = x.tobytes()
        if key not in cache:
            cache.clear()
            cache[key] = pb.scaled(pb.model(pb.from_x(x)[None])[0])
        return cache[key]

    def jacobian(x):
        if tick is not None:
            tick()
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
    dof = max(pb.n_residuals - values.size, 1)
    s2 = 2 * sol.cost / dof
    try:
        stderr_x = np.sqrt(np.clip(np.diag(np.linalg.inv(sol.jac.T @ sol.jac) * s2), 0.0, None))
    except np.linalg.LinAlgError:
        stderr_x = np.full(values.size, np.inf)
    stderr = np.where(pb.logs, values * stderr_x, stderr_x)  # delta method for the log-space ones
    supply, effects = pb.parts(values)
    rmse = float(np.sqrt(np.sum((sol.fun * pb.noise) ** 2) / pb.n_residuals))
    return SupplyRunsFit(supply, effects, pb.names, values, stderr, rmse, pb.noise, bool(sol.success),
                         str(sol.message), pb.evaluations)


def heldout_rmse(data: TransientDataset, geometry: Geometry, supply: SupplyParameters, supply_effects=(),
                 runs=None, substeps: int = 8) -> float:
    """RMS chamber-pressure error [Pa] of a supply model on ``runs`` (default all) of ``data``."""
    pb = _Problem(data, geometry, supply, (), supply_effects, (), runs, substeps)
    return pb.rmse(pb.model(pb.v0[None])[0])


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
EXACT_SUBSTEPS = 16
"""Substeps per sample of the batch replay whose residuals the score tests and the report use
(second order: about 1 Pa RMS from the adaptive replay where 4 substeps give 17 Pa)."""
EQUIVALENT_MARGIN = 0.05
"""Two effects explain the data equally well when their held-out errors differ by less than this
fraction of the larger one's excess over the noise."""
TRIALS_PER_ROUND = 3
"""The most significant candidates of a round that are fitted and compared on held-out runs."""


def _kind(name: str) -> str:
    return "heat_exchange" if name == "heat_exchange" else name.split("_")[0]


@dataclass(frozen=True)
class Correction:
    """A data-driven correction of the chamber pressures: no physical claim, a regression of what
    the named effects leave on the training runs, per chamber, on the model's own signals.

    terms : the regressors, described.  coefficients : (3, len(terms)) per chamber (c, i, e).
    heldout_before, heldout_after : held-out RMS pressure error without and with it [Pa].
    """

    terms: tuple[str, ...]
    coefficients: np.ndarray
    heldout_before: float
    heldout_after: float
    label: str = ("data-driven correction: a regression of the residual on the model's pressure, its square, "
                  "its rate and the port's pressure drop; no physical meaning")

    def apply(self, p_model: np.ndarray, p_supply: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Corrected pressures (3, N) of one run from its model pressures and supply (3, N) [Pa]."""
        return p_model + np.einsum("knj,kj->kn", _features(p_model, p_supply, t), self.coefficients)


CORRECTION_TERMS = ("1 [Pa]", "p [Pa]", "p^2 / 100 kPa [Pa]", "dp/dt x 1 ms [Pa]", "(p_s - p) [Pa]")


def _features(p: np.ndarray, ps: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Regressors (3, N, 5) of CORRECTION_TERMS for one run's model pressures p and supply ps (3, N)."""
    rate = np.gradient(p, t, axis=1) * 1e-3
    return np.stack([np.ones_like(p), p, p ** 2 / 1e5, rate, ps - p], axis=-1)


@dataclass(frozen=True)
class RunPrediction:
    """One run, measured and modelled: t [s], pressures (3, N) [Pa], forces [N]."""

    run: int
    heldout: bool
    t: np.ndarray
    measured: np.ndarray
    baseline: np.ndarray
    final: np.ndarray
    F_measured: np.ndarray
    F_baseline: np.ndarray
    F_final: np.ndarray


@dataclass(frozen=True)
class SupplyLoopReport:
    """Result of :func:`run_supply_loop`.

    baseline, final : the fits before and after the effects were added.
    heldout_before, heldout_after : RMS chamber-pressure error on the held-out runs [Pa] (after:
    with the correction, if one was added).  force_before, force_after : RMS force error on them [N].
    noise : the pressure noise [Pa].  effects : names added, in order.  evidence : name -> dict
    (score statistic, p-value, held-out RMSE with it [Pa], equivalent explanations).
    rejected : name -> reason.  correction : the data-driven correction, or None.
    equivalents : name added -> the effects that explain the data as well.  rounds : per round, the
    score (statistic, p) of every candidate.  conclusion : text.  train_runs, heldout_runs : the
    split (by run).  predictions : every run, measured and modelled.
    """

    baseline: SupplyRunsFit
    final: SupplyRunsFit
    heldout_before: float
    heldout_after: float
    force_before: float
    force_after: float
    noise: float
    effects: tuple[str, ...]
    evidence: dict
    rejected: dict
    correction: Correction | None
    equivalents: dict
    rounds: tuple
    conclusion: str
    train_runs: tuple[int, ...]
    heldout_runs: tuple[int, ...]
    predictions: tuple[RunPrediction, ...]

    def stderr(self) -> dict[str, float]:
        return dict(zip(self.final.names, self.final.stderr, strict=True))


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


def _exact_residual(data, geometry, fit: SupplyRunsFit, runs) -> np.ndarray:
    """Scaled residual of ``fit`` on ``runs`` from the batch replay at EXACT_SUBSTEPS (free of the
    fitting replay's small, systematic integration error, which a score test would take for an effect)."""
    pb = _Problem(data, geometry, fit.supply, (), fit.supply_effects, (), runs, EXACT_SUBSTEPS)
    return pb.scaled(pb.model(pb.v0[None])[0])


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
    s2 = float(residual @ residual) / max(pb.n_residuals - v0.size, 1)
    g = Q.T @ r
    stat = float(g @ np.linalg.lstsq(Q.T @ Q, g, rcond=None)[0] / s2)
    return stat, float(chi2.sf(stat, n_c))


def _predict(data, geometry, identified, fit: SupplyRunsFit, runs):
    """Model pressures (R, 3, N) and forces (R, N) of ``fit`` on ``runs``, and the problem (for
    its measured pressures and mask), from the batch replay at EXACT_SUBSTEPS."""
    from .dynamics import _actuator_force

    pb = _Problem(data, geometry, fit.supply, (), fit.supply_effects, (), runs, EXACT_SUBSTEPS)
    p = pb.model(pb.v0[None])[0]
    F = np.stack([_actuator_force(pb.L[j], p[j, 0], p[j, 1], p[j, 2], geometry, identified) for j in range(pb.R)])
    return p, F, pb


def _force_rmse(data, runs, F) -> float:
    err = [F[j, :data.run(r).n] - data.run(r).F for j, r in enumerate(runs)]
    return float(np.sqrt(np.mean(np.concatenate(err) ** 2)))


def _fit_correction(data, train, held, p_train, p_held, pb_train, pb_held) -> tuple[Correction, float]:
    """The data-driven correction fitted on the training runs' residuals, and its held-out RMSE [Pa]."""
    def design(pb, p):
        X = np.stack([_features(p[j], pb.ps[j], pb.t[j]) for j in range(pb.R)])  # (R, 3, N, 5)
        return X, (pb.measured - p), pb.mask[:, 0, :].astype(bool)

    X, y, m = design(pb_train, p_train)
    coef = np.empty((3, len(CORRECTION_TERMS)))
    for k in range(3):
        A, b = X[:, k][m], y[:, k][m]
        scale = np.maximum(np.sqrt(np.mean(A ** 2, axis=0)), 1e-12)
        coef[k] = np.linalg.lstsq(A / scale, b, rcond=None)[0] / scale
    Xh, yh, mh = design(pb_held, p_held)
    corrected = np.einsum("rknj,kj->rkn", Xh, coef)
    before = float(np.sqrt(np.sum((yh * pb_held.mask) ** 2) / pb_held.n_residuals))
    after = float(np.sqrt(np.sum(((yh - corrected) * pb_held.mask) ** 2) / pb_held.n_residuals))
    return Correction(CORRECTION_TERMS, coef, before, after), after


MIN_RUN_SAMPLES = 3


def split_runs(data: TransientDataset, heldout_runs=None, geometry: Geometry | None = None
               ) -> tuple[list[int], list[int], list[str]]:
    """The training and held-out run ids of a supply loop (held out: ``heldout_runs``, or every 4th
    run), and the ports the training runs supply. Raises InvalidInputError naming what makes the
    data unusable: a split without runs on both sides, a run too short or not uniformly sampled,
    a plate distance outside the modelled range of ``geometry``, no port supplied."""
    from .dynamics import SHORTEST_REDUCED_LENGTH
    from .errors import ModelDomainError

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


def run_supply_loop(data: TransientDataset, geometry: Geometry, start: SupplyParameters, identified=None, *,
                    heldout_runs=None, candidates=None, alpha: float = 1e-3, min_gain: float = 0.1,
                    max_effects: int = 3, substeps: int = 4, progress=None) -> SupplyLoopReport:
    """Fit the supply side to recorded runs, find which named supply effect the residual needs, add
    it, repeat (the static loop's discipline, on transients).

    The runs are split by run: ``heldout_runs`` (default every 4th) are never fitted. The baseline
    fits the conductances of the ports the training runs supply and b. Each round scores every
    candidate (:func:`candidate_effects`) at its null values - a Lagrange-multiplier test, the
    residual from the batch replay at EXACT_SUBSTEPS, the fitted parameters projected out; the
    TRIALS_PER_ROUND most significant (p < ``alpha``) are fitted with everything else free, and the
    one with the lowest held-out error is kept if it removes at least ``min_gain`` of the held-out
    error in excess of the noise; others within EQUIVALENT_MARGIN of it are reported as equivalent
    explanations. When no named effect pays and the held-out error is still above 1.3 x the noise,
    a data-driven :class:`Correction` is tried, kept on the same held-out rule, labelled as such.

    ``identified`` (the force model; the prototype's by default) gives the forces reported beside
    the pressures. ``progress(fraction, message)`` is called as the loop goes (it may raise to cancel).
    """
    from .presets import PROTOTYPE

    identified = PROTOTYPE.identified if identified is None else identified
    say = progress or (lambda fraction, message: None)
    train, held, supplied = split_runs(data, heldout_runs, geometry)
    names = list(candidates) if candidates is not None else candidate_effects(data, train)
    unknown = [n for n in names if n not in SUPPLY_LIBRARY]
    if unknown:
        raise InvalidInputError("candidates", f"names unknown supply effects {unknown}")
    free = tuple(f"conductance_{p}" for p in supplied) + ("critical_pressure_ratio",)
    now = {"fraction": 0.0, "message": "baseline fit", "replays": 0}

    def tick():  # before every replay: progress within the current stage, and a chance to cancel
        now["replays"] += 1
        say(now["fraction"], f"{now['message']} (replay {now['replays']})")

    def stage(fraction, message):
        now.update(fraction=fraction, message=message)
        say(fraction, message)

    stage(0.0, "baseline fit")
    baseline = fit_supply_to_runs(data, geometry, start, free=free, runs=train, substeps=substeps, tick=tick)
    noise = baseline.noise
    current, current_held = baseline, heldout_rmse(data, geometry, baseline.supply, runs=held,
                                                   substeps=EXACT_SUBSTEPS)
    before = current_held
    added, evidence, rejected, equivalents, rounds = [], {}, {}, {}, []
    while len(added) < max_effects:
        open_names = [n for n in names if n not in added and n not in rejected]
        if not open_names:
            break
        round_no = len(rounds) + 1
        stage(0.3 + 0.6 * len(added) / max_effects, f"round {round_no}: scoring {len(open_names)} candidates")
        residual = _exact_residual(data, geometry, current, train)
        scores = {}
        for n in list(open_names):
            tick()
            try:
                scores[n] = _score(data, geometry, current, free, n, train, substeps, residual)
            except SolverError as exc:
                rejected[n] = f"could not be scored: {exc}"
                open_names.remove(n)
        rounds.append({n: scores[n] for n in open_names})
        significant = sorted((n for n in open_names if scores[n][1] < alpha), key=lambda n: -scores[n][0])
        for n in open_names:
            if n not in significant:
                rejected[n] = f"not significant (score p = {scores[n][1]:.2g})"
        trials = {}
        for n in significant[:TRIALS_PER_ROUND]:
            stage(0.3 + 0.6 * len(added) / max_effects, f"round {round_no}: fitting {n}")
            trial_effects = (*current.supply_effects, SupplyEffect(n, EFFECT_START[_kind(n)]))
            try:
                trial = _fit(data, geometry, current.supply, free, trial_effects, None, train, substeps, 60, tick)
                trials[n] = (trial, heldout_rmse(data, geometry, trial.supply, trial.supply_effects, runs=held,
                                                 substeps=EXACT_SUBSTEPS))
            except SolverError as exc:
                rejected[n] = f"significant (score p = {scores[n][1]:.2g}) but its fit failed: {exc}"
        if not trials:
            break
        best = min(trials, key=lambda n: trials[n][1])
        trial, trial_held = trials[best]
        excess = max(current_held - noise, 1e-9)
        gain = (current_held - trial_held) / excess
        if gain < min_gain:
            for n, (_, h) in trials.items():
                rejected[n] = (f"significant (score p = {scores[n][1]:.2g}) but removes "
                               f"{(current_held - h) / excess:.0%} of the held-out error above the noise "
                               f"({current_held:.0f} -> {h:.0f} Pa), less than {min_gain:.0%}")
            break
        same = [n for n, (_, h) in trials.items() if n != best and
                h - trial_held < EQUIVALENT_MARGIN * max(trial_held - noise, current_held - trial_held)]
        for n, (_, h) in trials.items():
            if n != best:
                rejected[n] = (f"explains the data as well as {best} ({h:.0f} against {trial_held:.0f} Pa held out): "
                               "the data cannot tell them apart" if n in same else
                               f"fitted, but {best} explains the held-out runs better ({trial_held:.0f} against "
                               f"{h:.0f} Pa)")
        added.append(best)
        equivalents[best] = same
        evidence[best] = {"score": scores[best][0], "p_value": scores[best][1], "heldout_rmse": trial_held,
                          "equivalent": same}
        current, current_held = trial, trial_held
    stage(0.9, "correction and report")
    p_train, F_train, pb_train = _predict(data, geometry, identified, current, train)
    p_held, F_held, pb_held = _predict(data, geometry, identified, current, held)
    correction = None
    if current_held > 1.3 * noise:
        trial_corr, corr_held = _fit_correction(data, train, held, p_train, p_held, pb_train, pb_held)
        if (current_held - corr_held) / max(current_held - noise, 1e-9) >= min_gain:
            correction, current_held = trial_corr, corr_held
        else:
            rejected["data-driven correction"] = (f"removes {(current_held - corr_held) / (current_held - noise):.0%} "
                                                  f"of the held-out error above the noise, less than {min_gain:.0%}")
    p0_train, F0_train, _ = _predict(data, geometry, identified, baseline, train)
    p0_held, F0_held, _ = _predict(data, geometry, identified, baseline, held)
    predictions = []
    for ids, p0, p1, F0, F1, pb, is_held in ((train, p0_train, p_train, F0_train, F_train, pb_train, False),
                                             (held, p0_held, p_held, F0_held, F_held, pb_held, True)):
        for j, r in enumerate(ids):
            rec = data.run(r)
            n = rec.n
            final = p1[j, :, :n]
            if correction is not None:
                final = correction.apply(final, pb.ps[j, :, :n], rec.t)
            predictions.append(RunPrediction(r, is_held, rec.t, np.vstack([rec.p_c, rec.p_i, rec.p_e]),
                                             p0[j, :, :n], final, rec.F, F0[j, :n], F1[j, :n]))
    predictions.sort(key=lambda p: p.run)
    force_before, force_after = _force_rmse(data, held, F0_held), _force_rmse(data, held, F_held)
    parts = []
    if added:
        parts.append(f"Added {', '.join(added)}.")
        for n in added:
            if equivalents[n]:
                parts.append(f"The data cannot tell {n} from {', '.join(equivalents[n])}: they explain it equally "
                             "well; measure differently (other supply pressures, an exhaust phase) to decide.")
    else:
        parts.append("No named supply effect is needed." if correction is None and current_held <= 1.3 * noise
                     else "No named supply effect explains the residual.")
    if correction is not None:
        parts.append("A data-driven correction (no physical meaning) was added for what no named effect explains.")
    parts.append(f"Held-out RMS pressure error {before:.0f} -> {current_held:.0f} Pa (noise {noise:.0f} Pa)"
                 + ("." if current_held <= 1.3 * noise else "; structure is left in the residual."))
    say(1.0, "done")
    return SupplyLoopReport(baseline, current, before, current_held, force_before, force_after, noise, tuple(added),
                            evidence, rejected, correction, equivalents, tuple(rounds), " ".join(parts),
                            tuple(train), tuple(held), tuple(predictions))
