"""Fitting the supply side to recorded transients (the first stage of the supply loop).

:func:`fit_supply_to_runs` fits the paper's supply parameters - the port conductances C of eqs.
(1)-(4), the critical ratio b, the polytropic index of eq. (5), the dead volumes - and any supply
effects' parameters, to the chamber pressures of many recorded runs at once, by bounded nonlinear
least squares (``scipy.optimize.least_squares``, trust-region reflective) on the residuals of the
three chamber pressures over every sample, scaled by the pressure noise.

Every evaluation replays all runs together (:func:`~bifac3_model.supply.batch_replay.replay_batch`), and
the Jacobian is the replay's own derivatives (its forward sensitivities, along the same perturbations
a forward difference would take; measured within 0.3 % of forward differences of whole replays and
about 4 x cheaper), or, where those fail, forward differences of replays under every perturbed
parameter set in one batch. Conductances, dead volumes and the effects' volumes, conductances and times are
fitted in log space (positive, over decades); b, gamma and ratios linearly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..._kernels.lazy import lazy_function
from ...budget import check as check_budget
from ...errors import InvalidInputError, SolverError
from ...model.geometry import Geometry
from ...model.volumes import DeadVolumes
from ...supply.batch_replay import replay_batch
from ...supply.effects import SUPPLY_LIBRARY, SupplyEffect, SupplySystem
from ...supply.parameters import SupplyParameters
from ..dataset import TransientDataset

least_squares = lazy_function("scipy.optimize", "least_squares")

ISOMETRIC_SPREAD = 1e-4
"""A run whose recorded L spans less than this [m], or less than ISOMETRIC_NOISE_SPANS times the
noise of its own L readings, is replayed at its mean L: a displacement reading's noise would
otherwise be taken for plate motion (volume changes that move the pressures)."""
ISOMETRIC_NOISE_SPANS = 12.0
"""White noise of standard deviation s spans about 6 s over a few hundred samples; a plate that
moves spans far more than its readings' noise."""

_BASE_BOUNDS = {
    "conductance_c": (1e-10, 1e-6), "conductance_i": (1e-10, 1e-6), "conductance_e": (1e-10, 1e-6),
    "critical_pressure_ratio": (0.05, 0.95), "polytropic_index": (1.0, 1.4), "subsonic_index": (0.1, 1.0),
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
    estimated from the records [Pa].  success, message : from the solver.  n_evaluations : replays
    (one with the derivatives counts once).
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
    """The plate distance a run is replayed with: its mean when the run is isometric (it spans less
    than ISOMETRIC_SPREAD, or than ISOMETRIC_NOISE_SPANS times its readings' noise)."""
    spread = np.ptp(run.L)
    if spread < ISOMETRIC_SPREAD or (run.n >= 3 and spread < ISOMETRIC_NOISE_SPANS * _median_noise([run.L])):
        return np.full(run.n, run.L.mean())
    return run.L


START_SAMPLES = 20
"""At most this many samples, before the run's supply first moves, give its initial chamber pressures."""
START_SUPPLY_CHANGE = 2e3
"""A supply reading this far [Pa] from its first value has moved (the steps are tens of kPa; the
readings' noise a few hundred Pa)."""


def initial_pressures(run) -> np.ndarray:
    """The gauge chamber pressures (c, i, e) [Pa] a recorded run is replayed from: the mean of each
    chamber's readings over its first samples before any supply reading moves (at most START_SAMPLES,
    at least the first). A fill run starts at ambient, an exhaust run from its filled state; replayed
    from ambient, an exhaust run is off by its whole initial pressure until its valves have let it
    go."""
    moved = np.flatnonzero(np.any(np.abs(run.p_supply - run.p_supply[:, :1]) > START_SUPPLY_CHANGE, axis=0))
    k = max(1, min(START_SAMPLES, int(moved[0]) if moved.size else run.n))
    return np.array([run.p_c[:k].mean(), run.p_i[:k].mean(), run.p_e[:k].mean()])


def _median_noise(rows) -> float:
    """Standard deviation of white noise on smooth signals: the median absolute second difference /
    (0.6745 sqrt 6) (a smooth signal's second differences nearly cancel; the median ignores the few
    samples of a fast fill or a valve switching)."""
    d = np.concatenate([np.diff(row, 2) for row in rows])
    return float(np.median(np.abs(d - np.median(d))) / (0.6745 * np.sqrt(6.0)))


def pressure_noise(data: TransientDataset) -> float:
    """Noise of the pressure readings [Pa]: :func:`_median_noise` of the three chambers' readings
    within every run (the median ignores the few samples of a fast fill)."""
    return _median_noise([p for run in data.runs() for p in (data.run(run).p_c, data.run(run).p_i, data.run(run).p_e)])


def _supply_from(values: dict[str, float]) -> SupplyParameters:
    v = dict(values)
    dead = DeadVolumes(v.pop("dead_volume_c"), v.pop("dead_volume_i"), v.pop("dead_volume_e"))
    return SupplyParameters(**v, dead_volumes=dead)


BASELINE_PARAMETERS = ("conductance_c", "conductance_i", "conductance_e", "critical_pressure_ratio",
                       "subsonic_index", "polytropic_index", "dead_volume_c", "dead_volume_i", "dead_volume_e")
"""What the supply loop's baseline identifies from the records (issue 32: the bench's own valves,
plumbing and gas, not the prototype's): each port's conductance, b and m of ISO 6358 (shared by the
valves), eq. (5)'s gamma and each chamber's dead volume, tubing included
(run.baseline_parameters leaves out what no training run excites)."""
START_DEAD_VOLUME = 1e-5
"""The dead volume of each chamber [m^3] a baseline fit starts from (10 cm^3 of tubing and fittings):
the records fix its value, not its start (the fit moves it in log space over decades)."""
START_POLYTROPIC_INDEX = 1.3
"""gamma of eq. (5) a baseline fit starts from: between isothermal (1) and adiabatic (1.4)."""
SLOPE_RISE = 0.2
"""A fill's initial slope is read over the samples after its supply ramp until the chamber has risen
this fraction of the way to its supply (the flow there is near its initial value)."""


def start_from_data(data: TransientDataset, geometry: Geometry, runs) -> SupplyParameters:
    """A baseline fit's starting point from the records themselves, not from another bench's valves.

    Each port's conductance C from the initial slope of its fill runs: just after the supply steps
    up, the chamber's gas follows eq. (5) at its start, dP/dt = gamma R T_0 G / V, with G = rho_N C
    P_up psi(P / P_up) (eqs. (1)-(4)) at the start's pressure ratio, the chamber's volume V at the
    run's plate distance plus START_DEAD_VOLUME, gamma START_POLYTROPIC_INDEX and ISO 6358's default
    b = 0.5, m = 0.5 for psi: C = V dP/dt / (gamma R T_0 rho_N P_up psi), the median over the runs. A
    port no fill run supplies gets the median of the others (1e-8 m^3/(s Pa) when none has one).
    b, m, gamma and the dead volumes start at their defaults: the fit identifies them
    (:data:`BASELINE_PARAMETERS`)."""
    from ...constants import P_ATM, R_AIR, RHO_N, T_AMBIENT
    from ...model.volumes import chamber_volumes
    from ...supply.flow import flow_function

    estimates: list[list[float]] = [[], [], []]
    for run in runs:
        r = data.run(run)
        V = chamber_volumes(replayed_length(r)[:1], geometry)[:, 0] + START_DEAD_VOLUME
        chambers = (r.p_c, r.p_i, r.p_e)
        for k in range(3):
            ps, p = r.p_supply[k], chambers[k]
            top = float(ps.max())
            if top < START_SUPPLY_CHANGE or ps[0] > 0.5 * top:
                continue  # not a fill of this port
            j0 = int(np.argmax(ps > 0.95 * top))  # the ramp's end
            gap = top - p[j0]
            rising = np.flatnonzero(p[j0:] - p[j0] > SLOPE_RISE * gap)
            j1 = j0 + (int(rising[0]) if rising.size else 0)
            if gap <= 0 or j1 - j0 < 3:
                continue
            slope = float(np.polyfit(r.t[j0:j1 + 1], p[j0:j1 + 1], 1)[0])
            P_up, P = top + P_ATM, p[j0] + P_ATM
            psi0 = float(flow_function(min(P / P_up, 1.0), 0.5, 0.5))
            if slope > 0 and psi0 > 0:
                estimates[k].append(V[k] * slope / (START_POLYTROPIC_INDEX * R_AIR * T_AMBIENT * RHO_N * P_up * psi0))
    found = [float(np.median(e)) for e in estimates if e]
    fallback = float(np.median(found)) if found else 1e-8
    C = [float(np.clip(np.median(e), *_BASE_BOUNDS["conductance_c"])) if e else fallback for e in estimates]
    return SupplyParameters(*C, critical_pressure_ratio=0.5, polytropic_index=START_POLYTROPIC_INDEX,
                            dead_volumes=DeadVolumes(START_DEAD_VOLUME, START_DEAD_VOLUME, START_DEAD_VOLUME),
                            subsonic_index=0.5)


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
    ``start``'s own b) on a few runs of every mode (:func:`screen_runs`), and the whole fit
    continues from the best of these on all ``runs``. ``tick`` (no
    arguments) is called before every replay: a progress report, or a way to cancel (by raising).
    """
    if "critical_pressure_ratio" not in free:
        return _fit(data, geometry, start, free, supply_effects, free_effects, runs, substeps, max_evaluations, tick)
    others = tuple(n for n in free if n != "critical_pressure_ratio")
    pres = []
    all_runs = list(data.runs()) if runs is None else list(runs)
    few = screen_runs(data, all_runs)  # the starts are compared on a few runs of every mode
    for b in sorted({*CRITICAL_RATIO_STARTS, start.critical_pressure_ratio}):
        s0 = _supply_from(start.as_dict() | {"critical_pressure_ratio": b})
        try:
            pres.append(_fit(data, geometry, s0, others or free, supply_effects, (), few, substeps, 15, tick))
        except SolverError:  # this b makes the runs too stiff to replay (with a strong droop, say)
            continue
    for pre in sorted(pres, key=lambda f: f.rmse):  # the best start that all the runs can be replayed from
        try:
            return _fit(data, geometry, pre.supply, free, pre.supply_effects, free_effects, runs, substeps,
                        max_evaluations, tick, SUPPLY_NOISE_SAMPLES)
        except SolverError:
            continue
    raise SolverError("no starting value of the critical pressure ratio b can be replayed on every run")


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
        self.P0 = np.array([initial_pressures(r) for r in recs])  # (R, 3) gauge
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

    def model(self, vs: np.ndarray, p_supply=None) -> np.ndarray:
        """Gauge chamber pressures (M, R, 3, N) [Pa] under each row of vs (M, p), the runs' recorded
        supply pressures replaced by ``p_supply`` if given: (R, 3, N) for every row, or (M, R, 3, N)."""
        self.evaluations += len(vs)
        ps = self.ps if p_supply is None else p_supply
        systems, dead = [], []
        for v in vs:
            supply, effects = self.parts(v)
            systems += [SupplySystem(supply, effects)] * self.R
            dead += [[supply.dead_volumes.c, supply.dead_volumes.i, supply.dead_volumes.e]] * self.R
        M = len(vs)
        ps = np.reshape(ps, (M * self.R, *self.ps.shape[1:])) if np.ndim(ps) == 4 else np.tile(ps, (M, 1, 1))
        p = replay_batch(self.geometry, SupplySystem.stack(systems), np.array(dead), t=np.tile(self.t, (M, 1)),
                         L=np.tile(self.L, (M, 1)), p_supply=ps, initial_pressures=np.tile(self.P0, (M, 1)),
                         substeps=self.substeps)
        return p.reshape(M, self.R, 3, -1)

    def model_and_derivatives(self, x: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Gauge chamber pressures (R, 3, N) [Pa] at the fit's variables x (p,), and their derivatives
        (p, R, 3, N) per unit of each variable, along the perturbations x + h_k e_k (forward
        sensitivities of the batch replay: the derivative of the same discrete replay, at the cost
        of about a third of p perturbed replays)."""
        self.evaluations += 1
        v = self.from_x(x)
        supply, effects = self.parts(v)
        base = SupplySystem(supply, effects)
        dparams, dvolumes = [], []
        for k in range(x.size):
            s_k, e_k = self.parts(self.from_x(x + np.eye(x.size)[k] * h[k]))
            dparams.append(SupplySystem(s_k, e_k).params)
            dvolumes.append([s_k.dead_volumes.c, s_k.dead_volumes.i, s_k.dead_volumes.e])
        R = self.R
        dead = np.tile([supply.dead_volumes.c, supply.dead_volumes.i, supply.dead_volumes.e], (R, 1))
        directions = (np.tile(np.array(dparams)[None], (R, 1, 1)), np.tile(np.array(dvolumes)[None], (R, 1, 1)),
                      np.tile(np.asarray(h, dtype=float)[None], (R, 1)))
        p, dp = replay_batch(self.geometry, SupplySystem.stack([base] * R), dead, t=self.t, L=self.L, p_supply=self.ps,
                             initial_pressures=self.P0, substeps=self.substeps, directions=directions)
        return p, np.moveaxis(dp, 1, 0)

    def supply_noise(self) -> np.ndarray:
        """Noise of each port's supply readings (3,) [Pa], estimated as for the chambers
        (:func:`_median_noise` over the runs' real samples)."""
        return np.array([_median_noise([self.ps[j, k, :int(self.mask[j, 0].sum())] for j in range(self.R)])
                         for k in range(3)])

    def scaled(self, pressures) -> np.ndarray:
        """Residuals model - measured / noise, flat; zero on the padding."""
        return ((pressures - self.measured) * self.mask / self.noise).ravel()

    def rmse(self, pressures) -> float:
        """RMS chamber-pressure error over the real samples [Pa]."""
        return float(np.sqrt(np.sum(((pressures - self.measured) * self.mask) ** 2) / self.n_residuals))


SUPPLY_NOISE_SAMPLES = 8
"""Replays with noise added to the supply readings from which their share of the parameters'
uncertainty is estimated (:func:`_supply_noise_covariance`)."""


def _supply_noise_covariance(pb: _Problem, v: np.ndarray, J: np.ndarray, samples: int, seed: int = 0) -> np.ndarray:
    """Covariance (in the fit's x space) of the parameters that the noise of the supply readings
    causes: the model is driven by noisy readings, so its answer carries their noise (through the
    ports, with the flow function's curvature), which the fit takes for signal. Estimated by
    replaying with as much noise again added (estimated from the readings as for the chambers) and
    projecting each answer's change on the parameters, (J'J)^-1 J' e; the mean square includes the
    bias that the curvature makes."""
    sigma = pb.supply_noise()
    A = np.linalg.pinv(J.T @ J)
    rng = np.random.default_rng(seed)
    noisy = [pb.ps + rng.normal(0.0, 1.0, pb.ps.shape) * sigma[None, :, None] for _ in range(samples)]
    base, *answers = (pb.scaled(p) for p in pb.model(np.repeat(v[None], 1 + samples, axis=0),
                                                      np.stack([pb.ps, *noisy])))  # one batch
    d = np.array([A @ (J.T @ (e - base)) for e in answers])
    return d.T @ d / samples


FIT_TOLERANCE = 1e-5
"""Relative change of the sum of squares, and of the variables (log conductances, volumes and times;
b, m, gamma), at which a supply fit stops. The sum of squares of scaled residuals is at least half
their number (thousands): 1e-5 of it is a few hundredths of a chi-square unit, far below what
the loop's likelihood-ratio screens and held-out comparisons tell apart, and 1e-5 of a variable
is far inside its standard error (scipy's default, 1e-8, ran on to the evaluation limit)."""


def _fit(data, geometry, start, free, supply_effects, free_effects, runs, substeps, max_evaluations, tick=None,
         supply_noise_samples: int = 0):
    pb = _Problem(data, geometry, start, free, supply_effects, free_effects, runs, substeps)
    cache: dict = {}
    last_good: list = [None]

    def residuals(x):
        check_budget()
        if tick is not None:
            tick()
        key = x.tobytes()
        if key not in cache:
            try:
                r = pb.scaled(pb.model(pb.from_x(x)[None])[0])
            except SolverError:
                # a trial point too stiff for the fitting replay (a tiny tube, a huge droop): a large
                # residual makes the solver step back, instead of ending the fit
                if last_good[0] is None:
                    raise
                r = 10.0 * np.abs(last_good[0]) + 10.0
            else:
                last_good[0] = r
            cache.clear()
            cache[key] = r
        return cache[key]

    def jacobian(x):
        if tick is not None:
            tick()
        h = 1e-4 * np.maximum(np.abs(x), 1.0)
        hi = pb.to_x(pb.upper)
        h = np.where(x + h > hi, -h, h)  # at the upper bound: step back instead
        try:  # the replay's own derivatives
            _, dp = pb.model_and_derivatives(x, h)
            J = (dp * pb.mask / pb.noise).reshape(x.size, -1).T
            if np.isfinite(J).all():
                return J
        except SolverError:
            pass
        # a point too stiff for them: forward differences of replays, each on its own if need be
        xs = np.array([x] + [x + np.eye(x.size)[k] * h[k] for k in range(x.size)])
        try:
            out = list(pb.model(pb.from_x(xs)))
        except SolverError:  # one perturbed point too stiff to replay: each on its own, backwards if need be
            out = [pb.model(pb.from_x(xs[:1]))[0]]
            for k in range(x.size):
                try:
                    out.append(pb.model(pb.from_x(xs[k + 1:k + 2]))[0])
                except SolverError:
                    xs[k + 1, k] = x[k] - h[k]
                    out.append(pb.model(pb.from_x(xs[k + 1:k + 2]))[0])
        f0 = pb.scaled(out[0])
        J = np.empty((f0.size, x.size))
        for k in range(x.size):
            J[:, k] = (pb.scaled(out[k + 1]) - f0) / (xs[k + 1, k] - x[k])
        return J

    sol = least_squares(residuals, pb.to_x(pb.v0), jac=jacobian, bounds=(pb.to_x(pb.lower), pb.to_x(pb.upper)),
                        method="trf", x_scale="jac", max_nfev=max_evaluations, ftol=FIT_TOLERANCE,
                        xtol=FIT_TOLERANCE)
    values = pb.from_x(sol.x)
    dof = max(pb.n_residuals - values.size, 1)
    try:
        cov = _serial_covariance(sol.jac, sol.fun, pb.measured.shape[-1], pb.n_residuals / dof)
        if supply_noise_samples:
            cov = cov + _supply_noise_covariance(pb, values, sol.jac, supply_noise_samples)
        stderr_x = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    except np.linalg.LinAlgError:
        stderr_x = np.full(values.size, np.inf)
    stderr = np.where(pb.logs, values * stderr_x, stderr_x)  # delta method for the log-space ones
    supply, effects = pb.parts(values)
    rmse = float(np.sqrt(np.sum((sol.fun * pb.noise) ** 2) / pb.n_residuals))
    return SupplyRunsFit(supply, effects, pb.names, values, stderr, rmse, pb.noise, bool(sol.success),
                         str(sol.message), pb.evaluations)


MAX_CORRELATION_LAG = 100
"""Longest lag [samples] over which the residuals' serial correlation enters the standard errors."""


def _serial_covariance(J: np.ndarray, r: np.ndarray, n: int, small_sample: float = 1.0) -> np.ndarray:
    """Covariance of least-squares parameters whose residuals ``r`` (one series of ``n`` samples per
    run and chamber, back to back) are correlated in time: the sandwich (J'J)^-1 S (J'J)^-1 with S
    the Newey-West (Bartlett) estimate of the score's long-run covariance. A chamber driven by a
    noisy supply reading carries that noise, filtered by its port, over tens of samples; the usual
    s^2 (J'J)^-1 takes those samples for independent and makes the errors several times too small.
    The bandwidth is the lag at which the residuals' mean autocorrelation falls below 0.05."""
    series = r.reshape(-1, n)
    g = (J * r[:, None]).reshape(series.shape[0], n, -1)  # each residual's score contribution
    centred = series - series.mean(axis=1, keepdims=True)
    var = float(np.sum(centred ** 2))
    bandwidth = 0
    for lag in range(1, min(MAX_CORRELATION_LAG, n - 1)):
        if var == 0 or np.sum(centred[:, lag:] * centred[:, :-lag]) / var < 0.05:
            break
        bandwidth = lag
    S = np.einsum("snp,snq->pq", g, g)
    for lag in range(1, bandwidth + 1):
        G = np.einsum("snp,snq->pq", g[:, lag:], g[:, :-lag])
        S += (1.0 - lag / (bandwidth + 1.0)) * (G + G.T)
    A = np.linalg.inv(J.T @ J)
    return A @ S @ A * small_sample


def heldout_rmse(data: TransientDataset, geometry: Geometry, supply: SupplyParameters, supply_effects=(),
                 runs=None, substeps: int = 8) -> float:
    """RMS chamber-pressure error [Pa] of a supply model on ``runs`` (default all) of ``data``."""
    pb = _Problem(data, geometry, supply, (), supply_effects, (), runs, substeps)
    return pb.rmse(pb.model(pb.v0[None])[0])


SCREEN_RUNS = 6
"""Training runs (spread over the modes) on which every candidate is screened."""


def screen_runs(data: TransientDataset, train, count: int = SCREEN_RUNS) -> list[int]:
    """Up to ``count`` training runs, taken in turn from each mode's runs."""
    by_mode: dict[str, list[int]] = {}
    for r in train:
        by_mode.setdefault(data.run(r).mode, []).append(r)
    queues = [list(v) for v in by_mode.values()]
    picked: list[int] = []
    while len(picked) < min(count, len(train)):
        for q in queues:
            if q and len(picked) < count:
                picked.append(q.pop(0))
    return sorted(picked)
