"""Global sensitivity of the force and t99 to the design's and the identified model's quantities:
Sobol indices (first order and total, Saltelli's scheme) and Morris screening, with SALib.

Each input named in ``bounds`` is uniform and independent over its [low, high] (SI); the others keep
their nominal value. The model is evaluated at every sample SALib draws, at every working point:
the force at the point's supply pressure [N] and the isometric step's t99 [s] (the same chunked
batch as the tolerance study, :func:`~bifac3_model.studies.tolerance.evaluate`). The indices
describe the model over that box, not a manufacturing spread: S1 is the share of the output's
variance an input explains alone, ST its share including every interaction (ST - S1 large: it acts
through interactions); Morris's mu* is the mean absolute elementary effect (in the output's unit),
sigma its spread (large: nonlinear or interacting). Confidence intervals are SALib's bootstrap at
95 %.

The box must hold only actuators the model describes (radii in order, fibres long enough for every
point's L, angle corrections within +-pi/2): it is checked from its corners before anything runs.

:func:`sobol_indices` and :func:`morris_screening` take any vectorised function ``f(X) -> Y``;
the actuator's studies pass theirs, and a test passes the Ishigami function whose indices are known
in closed form, through the same code.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from SALib.analyze import morris as morris_analyze
from SALib.analyze import sobol as sobol_analyze
from SALib.sample import morris as morris_sample
from SALib.sample import sobol as sobol_sample

from ..errors import InvalidInputError, ModelDomainError, as_finite_array
from ..model.geometry import Geometry
from ..model.parameters import IdentifiedParameters
from ..supply.integrate import SHORTEST_REDUCED_LENGTH
from ..supply.parameters import SupplyParameters
from .engine import LocalEngine
from .tolerance import (
    TOLERANCES,
    UNITS,
    check_points,
    chunked,
    describable,
    evaluate,
    nominal_values,
    validity_notes,
)

METHODS = ("sobol", "morris")
CONF_LEVEL = 0.95
RESAMPLES = 200
MAX_EVALUATIONS = 2_000_000
MORRIS_LEVELS = 4
MORRIS_TRAJECTORIES = 4
"""The fewest Morris trajectories a study takes."""
MAX_MORRIS_TRAJECTORIES = 10_000
"""The most: screening needs tens to hundreds of trajectories, and SALib draws them in Python, about
20 us each here, without a way to report progress or stop (a million take over three minutes, at 0 %)."""
STILL_SPREAD = 1e-9
"""An output whose spread over the samples is at most this fraction of its magnitude does not vary:
what is left is rounding (t99 of an isometric step does not depend on k, yet differs by 1e-16
relative between samples), and Sobol's normalisation would share that noise out as if it were a
dependence (an index of 0.96 for k). Its Sobol indices are 0, and a note says so."""


def still(y: np.ndarray) -> bool:
    """Whether the output ``y`` (its values at every sample) does not vary, STILL_SPREAD."""
    return bool(np.ptp(y) <= STILL_SPREAD * np.max(np.abs(y)))


@dataclass(frozen=True)
class Indices:
    """Sensitivity of one output to each input, in ``inputs`` order. Sobol: S1, S1_conf, ST, ST_conf
    (half-widths of the 95 % intervals); Morris: mu_star, mu_star_conf, sigma (output's unit)."""

    output: str
    unit: str
    values: dict[str, np.ndarray]


@dataclass(frozen=True)
class SensitivityResult:
    method: str
    inputs: tuple[str, ...]
    bounds: dict[str, tuple[float, float]]
    outputs: tuple[Indices, ...]
    evaluations: int
    seed: int
    engine: str = "local"
    workers: int = 1
    notes: tuple[str, ...] = ()


def _problem(names, bounds) -> dict:
    return {"num_vars": len(names), "names": list(names), "bounds": [list(b) for b in bounds]}


def _check_evaluated(Y: np.ndarray, n: int) -> np.ndarray:
    Y = np.asarray(Y, dtype=float)
    Y = Y.reshape(n, -1)
    if not np.isfinite(Y).all():
        i = int(np.flatnonzero(~np.isfinite(Y).all(axis=1))[0])
        raise ModelDomainError("bounds", f"hold an input at which the model gives no finite output (sample {i}): "
                               "narrow them")
    return Y


def sobol_indices(f, names, bounds, base_samples: int, *, seed: int = 0, outputs=None) -> tuple[list[dict], int]:
    """Sobol first-order and total indices of every column of ``f(X)`` ((n, d) -> (n,) or (n, m)),
    inputs uniform over ``bounds``; ``base_samples`` N a power of 2 (Saltelli's scheme evaluates
    N (d + 2) points). ([per output {S1, S1_conf, ST, ST_conf}], evaluations)."""
    if base_samples < 2 or base_samples & (base_samples - 1):
        raise InvalidInputError("samples", f"must be a power of 2 for Sobol's sequence (e.g. 1024); got "
                                f"{base_samples!r}")
    problem = _problem(names, bounds)
    X = sobol_sample.sample(problem, base_samples, calc_second_order=False, seed=seed)
    Y = _check_evaluated(f(X), X.shape[0])
    out = []
    for j in range(Y.shape[1]):
        if still(Y[:, j]):  # a constant output (to rounding): no variance to share out
            z = np.zeros(len(names))
            out.append({"S1": z, "S1_conf": z, "ST": z, "ST_conf": z})
            continue
        # SALib's Sobol bootstrap takes a seed of 0 for none (``if seed:``): seed + 1 keeps it reproducible
        s = sobol_analyze.analyze(problem, Y[:, j], calc_second_order=False, num_resamples=RESAMPLES,
                                  conf_level=CONF_LEVEL, seed=seed + 1)
        out.append({k: np.asarray(s[k], dtype=float) for k in ("S1", "S1_conf", "ST", "ST_conf")})
    return out, int(X.shape[0])


def morris_screening(f, names, bounds, trajectories: int, *, seed: int = 0) -> tuple[list[dict], int]:
    """Morris's elementary effects of every column of ``f(X)``: ``trajectories`` r of d + 1 points on
    a 4-level grid. ([per output {mu_star, mu_star_conf, sigma, mu}], evaluations)."""
    if trajectories < MORRIS_TRAJECTORIES:
        raise InvalidInputError("samples", f"must be at least {MORRIS_TRAJECTORIES} Morris trajectories (fewer give no "
                                f"spread to estimate sigma and the intervals from); got {trajectories!r}")
    problem = _problem(names, bounds)
    X = morris_sample.sample(problem, trajectories, num_levels=MORRIS_LEVELS, seed=seed)
    Y = _check_evaluated(f(X), X.shape[0])
    out = []
    for j in range(Y.shape[1]):
        s = morris_analyze.analyze(problem, X, Y[:, j], num_resamples=RESAMPLES, conf_level=CONF_LEVEL,
                                   num_levels=MORRIS_LEVELS, seed=seed)
        out.append({k: np.asarray(s[k], dtype=float) for k in ("mu_star", "mu_star_conf", "sigma", "mu")})
    return out, int(X.shape[0])


def check_bounds(geometry: Geometry, params: IdentifiedParameters, bounds: dict, points) -> dict:
    """``bounds`` name -> (low, high) checked: known names, finite, low < high, and a box whose every
    actuator the model describes at every point (the box's worst corners)."""
    if not bounds:
        raise InvalidInputError("bounds", "must name at least one input to vary")
    out = {}
    for name, b in dict(bounds).items():
        if name not in TOLERANCES:
            raise InvalidInputError("bounds", f"names {name!r}, which is not one of {', '.join(TOLERANCES)}")
        lo, hi = (float(v) for v in np.asarray(as_finite_array(f"bounds.{name}", b), dtype=float).reshape(-1)[:2]) \
            if np.size(b) == 2 else (None, None)
        if lo is None:
            raise InvalidInputError(f"bounds.{name}", f"must be [low, high] in {UNITS[name]}")
        if not lo < hi:
            raise InvalidInputError(f"bounds.{name}", f"must have low < high; got [{lo!r}, {hi!r}] {UNITS[name]}")
        out[name] = (lo, hi)
    nominal = nominal_values(geometry, params)
    lo = {n: out.get(n, (nominal[n], nominal[n]))[0] for n in TOLERANCES}
    hi = {n: out.get(n, (nominal[n], nominal[n]))[1] for n in TOLERANCES}
    if not lo["r_c"] > 0:
        raise ModelDomainError("bounds.r_c", f"must stay above 0; low = {lo['r_c']!r} m")
    for inner, outer in (("r_c", "r_i"), ("r_i", "r_e")):
        if not hi[inner] < lo[outer]:
            name = inner if inner in out else outer  # the bound the user gave (the other is its nominal value)
            raise ModelDomainError(f"bounds.{name}", f"let {inner} reach {hi[inner]!r} m, not below {outer}'s lowest "
                                   f"{lo[outer]!r} m: the membranes' radii must stay in order over the box"
                                   + ("" if inner in out and outer in out else " (the one not in `bounds` is "
                                      "the design's own)"))
    for name in ("c_e", "c_c"):
        if not max(abs(lo[name]), abs(hi[name])) < np.pi / 2:
            raise ModelDomainError(f"bounds.{name}", "must stay within +-pi/2 rad")
    if lo["k"] < 0:
        raise ModelDomainError("bounds.k", f"must stay >= 0 N/m; low = {lo['k']!r}")
    shortest_fibre = min(lo["L_fe"], lo["L_fc"])
    for j, point in enumerate(points):
        if point.L > shortest_fibre:
            name = next((n for n in ("L_fe", "L_fc") if n in out), None)
            raise ModelDomainError(f"bounds.{name}" if name else f"points.{j}.L",
                                   f"let a fibre be shorter ({shortest_fibre:.6g} m) than a working point's L = "
                                   f"{point.L!r} m")
        longest = max(hi["L_fe"], hi["L_fc"])
        if point.L < SHORTEST_REDUCED_LENGTH * longest:
            name = next((n for n in ("L_fe", "L_fc") if n in out), None)
            raise ModelDomainError(f"bounds.{name}" if name else f"points.{j}.L",
                                   f"let L = {point.L!r} m of a working point fall below "
                                   f"{SHORTEST_REDUCED_LENGTH:g} L_f = {SHORTEST_REDUCED_LENGTH * longest:.6g} m")
        # every corner of the box inside the model at the point (straight fibres, empty chambers)
        names = [n for n in TOLERANCES if n in out]
        corners = {n: np.array([(lo, hi)[(c >> j_) & 1][n] for c in range(2 ** len(names))])
                   for j_, n in enumerate(names)}
        box = {n: corners.get(n, np.full(2 ** len(names), nominal[n])) for n in TOLERANCES}
        bad = ~describable(box, point)
        if bad.any():
            c = int(np.flatnonzero(bad)[0])
            at = ", ".join(f"{n} = {box[n][c]:.6g}" for n in names)
            raise ModelDomainError(f"bounds.{names[0]}" if len(names) == 1 else "bounds",
                                   f"reach actuators the model does not describe at working point {j} ({point.mode}, "
                                   f"L = {point.L:.6g} m): at the corner {at} a loaded membrane's fibres are "
                                   "straight or a chamber has no volume; narrow them")
    return out


def check_sensitivity(geometry, params, *, method: str, samples: int, bounds: dict, points) -> tuple:
    """What :func:`sensitivity_study` refuses, found without computing: (points, bounds, evaluations)."""
    if method not in METHODS:
        raise InvalidInputError("method", f"must be one of {', '.join(METHODS)}; got {method!r}")
    points = check_points(geometry, params, points)
    bounds = check_bounds(geometry, params, bounds, points)
    d = len(bounds)
    if method == "sobol" and (samples < 2 or samples & (samples - 1)):
        raise InvalidInputError("samples", f"must be a power of 2 for Sobol's sequence (e.g. 1024); got {samples!r}")
    if method == "morris" and not MORRIS_TRAJECTORIES <= samples <= MAX_MORRIS_TRAJECTORIES:
        raise InvalidInputError("samples", f"must be {MORRIS_TRAJECTORIES} to {MAX_MORRIS_TRAJECTORIES} Morris "
                                f"trajectories (screening needs tens to hundreds; for precise indices use Sobol's); "
                                f"got {samples!r}")
    n = samples * (d + 2) if method == "sobol" else samples * (d + 1)
    if n * len(points) > MAX_EVALUATIONS:
        raise InvalidInputError("samples", f"give {n} evaluations x {len(points)} points, more than the "
                                f"{MAX_EVALUATIONS} one study may compute")
    return points, bounds, n


def sensitivity_study(geometry: Geometry, params: IdentifiedParameters, supply: SupplyParameters, *,
                      method: str = "sobol", samples: int, bounds: dict, points, seed: int = 0, progress=None,
                      engine=None) -> SensitivityResult:
    """Sobol indices (``samples`` = N, a power of 2) or Morris screening (``samples`` = trajectories)
    of the force and t99 at each working point to the inputs of ``bounds`` (module notes)."""
    points, bounds, _ = check_sensitivity(geometry, params, method=method, samples=samples, bounds=bounds,
                                          points=points)
    tell = progress or (lambda fraction, message: None)
    engine = engine or LocalEngine()
    names = tuple(bounds)
    nominal = nominal_values(geometry, params)

    def actuators(X: np.ndarray) -> dict[str, np.ndarray]:
        return {n: (X[:, names.index(n)] if n in names else np.full(X.shape[0], nominal[n])) for n in TOLERANCES}

    def model(X: np.ndarray) -> np.ndarray:
        sampled.append(X)
        drawn = actuators(X)
        idx = np.arange(X.shape[0])
        tasks = [t for point in points for t in chunked(drawn, idx, point, supply)]
        done = engine.map(evaluate, tasks, lambda j, n: tell(0.02 + 0.95 * j / max(n, 1), f"chunk {j + 1} of {n} "
                                                             f"({X.shape[0]} samples x {len(points)} points)"))
        tell(0.97, "the indices (SALib's bootstrap)")
        per = len(tasks) // len(points)
        cols = []
        for j in range(len(points)):
            parts = done[j * per:(j + 1) * per]
            cols += [np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])]
        return np.column_stack(cols)

    run = sobol_indices if method == "sobol" else morris_screening
    evaluated, sampled = [], []
    tell(0.0, f"drawing the samples ({'Sobol, N = ' if method == 'sobol' else 'Morris trajectories: '}{samples})")
    values, n = run(lambda X: evaluated.append(model(X)) or evaluated[-1], names, [bounds[n] for n in names],
                    samples, seed=seed)
    outputs, notes = [], []
    for j, point in enumerate(points):
        label = f"{point.mode}, L = {point.L * 1e3:.4g} mm, {point.supply_pressure / 1e3:.4g} kPa"
        outputs += [Indices(f"force ({label})", "N", values[2 * j]), Indices(f"t99 ({label})", "s", values[2 * j + 1])]
        notes += [f"{label}: {note}" for note in validity_notes(actuators(sampled[0]), np.arange(sampled[0].shape[0]),
                                                                point, geometry, params, supply)]
    notes += [f"{o.output} does not vary over these bounds"
              + (f" (its spread, {np.ptp(y):.2g} {o.unit}, is rounding)" if np.ptp(y) else "") + ": "
              + ("its indices are 0" if method == "sobol" else "its elementary effects are rounding")
              for o, y in zip(outputs, evaluated[0].T, strict=True) if still(y)]
    if method == "sobol":
        widest = max(float(np.max(o.values[k])) for o in outputs for k in ("S1_conf", "ST_conf"))
        outside = any(np.any((o.values[k] + o.values[k + "_conf"] < 0) | (o.values[k] - o.values[k + "_conf"] > 1))
                      for o in outputs for k in ("S1", "ST"))
        if widest > 0.1 or outside:
            notes.append(f"the 95 % intervals reach +-{widest:.2g}" + (" and some indices lie outside [0, 1] beyond "
                         "them" if outside else "") + f": N = {samples} is too small for these inputs; a larger "
                         "power of 2 narrows them as 1/sqrt(N)")
    tell(1.0, "done")
    return SensitivityResult(method, names, bounds, tuple(outputs), n, int(seed), engine.name, engine.workers,
                             tuple(notes))
