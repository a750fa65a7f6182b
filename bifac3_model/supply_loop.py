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
from .errors import InvalidInputError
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
        self.L = np.stack([np.full(r.n, r.L.mean()) if np.ptp(r.L) < ISOMETRIC_SPREAD else r.L for r in recs])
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
    run_ids = list(data.runs()) if runs is None else list(runs)
    recs = [data.run(r) for r in run_ids]
    t = np.stack([r.t for r in recs])
    L = np.stack([np.full(r.n, r.L.mean()) if np.ptp(r.L) < ISOMETRIC_SPREAD else r.L for r in recs])
    system = SupplySystem.stack([SupplySystem(supply, tuple(supply_effects))] * len(recs))
    dead = np.tile([supply.dead_volumes.c, supply.dead_volumes.i, supply.dead_volumes.e], (len(recs), 1))
    p = replay_batch(geometry, system, dead, t=t, L=L, p_supply=np.stack([r.p_supply for r in recs]),
                     substeps=substeps)
    measured = np.stack([np.vstack([r.p_c, r.p_i, r.p_e]) for r in recs])
    return float(np.sqrt(np.mean((p - measured) ** 2)))

