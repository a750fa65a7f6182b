"""Studies over many designs: the tolerance study (Monte Carlo over manufacturing tolerances and the
identified parameters' uncertainty).

A tolerance study draws ``samples`` actuators around a nominal design: each of the geometry's radii
and fibre lengths and of the identified parameters (k, c_m, c_e, c_c) normal about its nominal value
with the standard deviation given in ``tolerances`` (SI: m, N/m, m, rad; independent), and, when a
covariance of identified parameters is given (from a fit or a loop report), those parameters drawn
jointly from it instead. At every working point (mode, plate distance L, supply pressure) it gives
the distribution of the force at the regulated supply pressure (eq. (21), vectorised over the
samples) and of the isometric step's t99 (:func:`~bifac3_model.supply.batch_steps.isometric_steps`, the
whole sample in one compiled call) and of the tensile stroke at that pressure (the paper's definition,
identified model, :func:`~bifac3_model.design.detailed.tensile_strokes`): mean, standard deviation and the 5,
50 and 95 % percentiles, and, when the point carries a requirement, the probability that a drawn
actuator meets it.

A drawn actuator the model cannot describe (radii out of order, a fibre shorter than the point's L,
an angle correction beyond +-pi/2 or one that straightens a loaded membrane's fibres, a chamber of no
volume, a negative stiffness: :func:`describable`) is left out of the statistics and counted; the
result says how many were, and a note says so when it is more than 1 % of them. The model's validity
warnings at a point (:func:`~bifac3_model.model.validity.check_validity`) are notes too: how many drawn
actuators each concerns at the point's steady pressures, and those along the nominal actuator's step
response, as the single-design step gives them (:func:`validity_notes`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..design.detailed import tensile_strokes
from ..errors import InvalidInputError, ModelDomainError, as_finite_array, as_gauge_pressure
from ..model.forces import identified_force
from ..model.geometry import Geometry, GeometryBatch, inverse_sinc
from ..model.parameters import IdentifiedParameters, ParameterBatch
from ..model.validity import check_validity
from ..model.volumes import chamber_volumes
from ..modes import MODES, mode_pressures
from ..supply.batch_steps import isometric_steps
from ..supply.integrate import SHORTEST_REDUCED_LENGTH
from ..supply.parameters import SupplyParameters
from ..supply.response import step_response
from .engine import LocalEngine

GEOMETRY_TOLERANCES = ("r_e", "r_i", "r_c", "L_fe", "L_fc")
PARAMETER_TOLERANCES = ("k", "c_m", "c_e", "c_c")
TOLERANCES = GEOMETRY_TOLERANCES + PARAMETER_TOLERANCES
UNITS = {"r_e": "m", "r_i": "m", "r_c": "m", "L_fe": "m", "L_fc": "m", "k": "N/m", "c_m": "m", "c_e": "rad",
         "c_c": "rad"}
PERCENTILES = (5.0, 50.0, 95.0)
MAX_SAMPLES = 1_000_000
CHUNK = 5_000
"""Samples evaluated at a time (a task of the engine): the progress, and a cancelled study stops between
chunks (about 0.5 s each here)."""


@dataclass(frozen=True)
class WorkingPoint:
    """A working point of a study: mode, plate distance L [m], gauge supply pressure [Pa] (> 0: the step
    goes to it); optional requirements: the force in the mode's direction at least ``force_at_least``
    [N] (a pull in tension, a push in the compression modes), t99 at most ``t99_at_most`` [s]."""

    mode: str
    L: float
    supply_pressure: float
    force_at_least: float | None = None
    t99_at_most: float | None = None

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise InvalidInputError("mode", f"must be one of {', '.join(MODES)}; got {self.mode!r}")
        object.__setattr__(self, "L", float(as_finite_array("L", self.L)))
        if self.L <= 0:
            raise InvalidInputError("L", f"must be a positive plate distance; got {self.L!r} m")
        object.__setattr__(self, "supply_pressure", float(as_gauge_pressure("supply_pressure", self.supply_pressure)))
        if self.supply_pressure <= 0:
            raise InvalidInputError("supply_pressure", f"must be a positive gauge pressure (the step goes to it); "
                                    f"got {self.supply_pressure!r} Pa")
        for name in ("force_at_least", "t99_at_most"):
            value = getattr(self, name)
            if value is not None:
                value = float(as_finite_array(name, value))
                if value < 0:
                    raise InvalidInputError(name, f"must be >= 0; got {value!r}")
                object.__setattr__(self, name, value)


@dataclass(frozen=True)
class Distribution:
    """Statistics of one output over the valid samples."""

    mean: float
    std: float
    p05: float
    p50: float
    p95: float

    @classmethod
    def of(cls, x: np.ndarray) -> Distribution:
        if x.size == 0:
            return cls(*(float("nan"),) * 5)
        p = np.percentile(x, PERCENTILES)
        return cls(float(np.mean(x)), float(np.std(x, ddof=1)) if x.size > 1 else 0.0, *map(float, p))

    def as_dict(self) -> dict[str, float]:
        return {"mean": self.mean, "std": self.std, "p05": self.p05, "p50": self.p50, "p95": self.p95}


@dataclass(frozen=True)
class PointResult:
    """A working point's distributions: force [N], t99 [s]; valid samples; probability of meeting the
    point's requirements (None without any); the tensile stroke at the point's supply pressure [m]
    (the paper's: the range of L ending at L_f where the tension force is positive, identified model)."""

    point: WorkingPoint
    force: Distribution
    t99: Distribution
    valid: int
    p_meets: float | None
    stroke: Distribution | None = None
    notes: tuple[str, ...] = ()


@dataclass(frozen=True)
class ToleranceResult:
    """A tolerance study's result: one PointResult per working point, in order; the samples drawn
    (name -> array, SI) so that any of them can be looked at again; the tolerances applied."""

    points: tuple[PointResult, ...]
    samples: dict[str, np.ndarray] = field(repr=False)
    tolerances: dict[str, float]
    seed: int
    engine: str = "local"
    workers: int = 1


def check_tolerances(tolerances: dict) -> dict[str, float]:
    """Standard deviations by name, checked: known names, finite, >= 0."""
    out = {}
    for name, value in dict(tolerances or {}).items():
        if name not in TOLERANCES:
            raise InvalidInputError("tolerances", f"names {name!r}, which is not one of {', '.join(TOLERANCES)}")
        value = float(as_finite_array(f"tolerances.{name}", value))
        if value < 0:
            raise InvalidInputError(f"tolerances.{name}", f"must be a standard deviation >= 0; got {value!r} "
                                    f"{UNITS[name]}")
        out[name] = value
    return out


def check_covariance(covariance) -> tuple[list[str], np.ndarray] | None:
    """(names, matrix) of identified parameters to draw jointly, checked: known names, a symmetric
    positive semi-definite matrix of their size."""
    if covariance is None:
        return None
    names, matrix = covariance
    names = list(names)
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise InvalidInputError("covariance.names", f"name {', '.join(twice)} more than once: each parameter is one "
                                "row and column of the matrix")
    bad = [n for n in names if n not in PARAMETER_TOLERANCES]
    if bad:
        raise InvalidInputError("covariance", f"names {bad}: only {', '.join(PARAMETER_TOLERANCES)} are drawn "
                                "from a covariance")
    matrix = np.asarray(as_finite_array("covariance", matrix), dtype=float)
    if matrix.shape != (len(names), len(names)) or not np.allclose(matrix, matrix.T, rtol=1e-9, atol=0):
        raise InvalidInputError("covariance", f"must be a symmetric {len(names)} x {len(names)} matrix")
    if np.linalg.eigvalsh(matrix).min() < -1e-12 * max(np.abs(matrix).max(), 1e-300):
        raise InvalidInputError("covariance", "is not positive semi-definite")
    return names, matrix


def nominal_values(geometry: Geometry, params: IdentifiedParameters) -> dict[str, float]:
    """The design's value of each of :data:`TOLERANCES` (SI)."""
    return {n: getattr(geometry, n) for n in GEOMETRY_TOLERANCES} | params.as_dict()


def draw(geometry: Geometry, params: IdentifiedParameters, tolerances: dict, samples: int, seed: int = 0,
         covariance=None) -> dict[str, np.ndarray]:
    """The drawn actuators: name -> (samples,) array (SI). ``covariance`` - (names, matrix) of identified
    parameters drawn jointly (a fit's), replacing their independent tolerances."""
    tolerances = check_tolerances(tolerances)
    covariance = check_covariance(covariance)
    rng = np.random.default_rng(seed)
    nominal = nominal_values(geometry, params)
    out = {n: nominal[n] + rng.normal(0.0, tolerances.get(n, 0.0), samples) for n in TOLERANCES}
    if covariance is not None:
        names, matrix = covariance
        joint = rng.multivariate_normal([nominal[n] for n in names], matrix, samples, method="eigh")
        for j, n in enumerate(names):
            out[n] = joint[:, j]
    return out


def describable(s: dict[str, np.ndarray], point: WorkingPoint) -> np.ndarray:
    """Which actuators of ``s`` (name -> (n,) arrays of :data:`TOLERANCES`) the model describes at
    ``point``: radii in order, k >= 0, angle corrections within +-pi/2, the point's L within 0.5 L_f
    to L_f, every loaded membrane's angle phi + c above 0 (at 0 its fibres are straight and eq. (21) is
    singular), and no chamber of zero volume (a central membrane bulging onto the axis)."""

    L = point.L
    L_f = np.minimum(s["L_fe"], s["L_fc"])
    ok = ((s["r_c"] > 0) & (s["r_c"] < s["r_i"]) & (s["r_i"] < s["r_e"]) & (s["k"] >= 0)
          & (np.abs(s["c_e"]) < np.pi / 2) & (np.abs(s["c_c"]) < np.pi / 2)
          & (L <= L_f) & (L >= SHORTEST_REDUCED_LENGTH * L_f))
    i = np.flatnonzero(ok)
    if i.size:
        p_c, p_i, p_e = mode_pressures(point.mode, point.supply_pressure)
        fine = np.ones(i.size, dtype=bool)
        if p_e != 0:
            fine &= inverse_sinc(L / s["L_fe"][i]) + s["c_e"][i] > 0
        if p_i != p_c:
            fine &= inverse_sinc(L / s["L_fc"][i]) + s["c_c"][i] > 0
        g = GeometryBatch(*(s[n][i] for n in GEOMETRY_TOLERANCES))
        fine &= (chamber_volumes(np.full(i.size, L), g) > 0).all(axis=0)
        ok[i] = fine
    return ok


def meets(F: np.ndarray, t99: np.ndarray, point: WorkingPoint) -> np.ndarray:
    """Which actuators meet ``point``'s requirements: the force in the mode's own direction (a pull in
    tension, a push in the compression modes) at least ``force_at_least``, t99 at most ``t99_at_most``."""
    ok = np.ones(np.size(F), dtype=bool)
    if point.force_at_least is not None:
        ok &= (F if point.mode == "tension" else -F) >= point.force_at_least
    if point.t99_at_most is not None:
        ok &= t99 <= point.t99_at_most
    return ok


def check_points(geometry: Geometry, params: IdentifiedParameters | None, points) -> tuple[WorkingPoint, ...]:
    """The working points (WorkingPoint, or dicts of its fields), at least one, each within the nominal
    actuator's range 0.5 L_f to L_f and, given its identified ``params``, inside the model there
    (:func:`describable`); a ModelDomainError names the point."""
    points = tuple(p if isinstance(p, WorkingPoint) else WorkingPoint(**p) for p in points)
    if not points:
        raise InvalidInputError("points", "must hold at least one working point")
    for j, point in enumerate(points):
        if not SHORTEST_REDUCED_LENGTH * geometry.L_f <= point.L <= geometry.L_f:
            raise ModelDomainError(f"points.{j}.L", f"= {point.L!r} m is outside the nominal actuator's range "
                                   f"{SHORTEST_REDUCED_LENGTH:g} L_f to L_f = {geometry.L_f:.6g} m")
        if params is not None:
            nominal = {n: np.array([v]) for n, v in nominal_values(geometry, params).items()}
            if not describable(nominal, point)[0]:
                raise ModelDomainError(f"points.{j}.L", f"= {point.L!r} m: the nominal actuator is outside the "
                                       f"model there in {point.mode} (a chamber of no volume, the central "
                                       "membrane bulging onto the axis, or a loaded membrane with straight fibres)")
    return points


def check_study(geometry: Geometry, *, samples: int, tolerances: dict, points,
                covariance=None, params: IdentifiedParameters | None = None) -> tuple[WorkingPoint, ...]:
    """What :func:`tolerance_study` refuses, found without computing anything (the API checks a study
    before it starts the job); the working points."""
    if isinstance(samples, bool) or not isinstance(samples, int | np.integer) or not 2 <= samples <= MAX_SAMPLES:
        raise InvalidInputError("samples", f"must be a whole number from 2 to {MAX_SAMPLES}; got {samples!r}")
    points = check_points(geometry, params, points)
    tolerances = check_tolerances(tolerances)
    covariance = check_covariance(covariance)
    both = [n for n in (covariance[0] if covariance else ()) if tolerances.get(n, 0.0) > 0]
    if both:
        raise InvalidInputError(f"tolerances.{both[0]}", f"is drawn from `covariance` as well: {', '.join(both)} "
                                "would be drawn from the covariance and the tolerance left unused; give each "
                                "parameter in one of them")
    return points


def evaluate(task) -> tuple[np.ndarray, ...]:
    """One chunk of a study: ``task`` = (drawn, point, supply, what), ``drawn`` name -> (n,) arrays of
    the nine quantities (:data:`TOLERANCES`) and optionally ``conductances`` (n, 3). ``what`` "force":
    the force at the point's supply pressure [N] and the isometric step's t99 [s] of every member;
    "stroke": (the tensile stroke at that pressure [m],), which depends on the pressure only. A
    module-level function of plain data, so that an engine can run it anywhere."""
    drawn, point, supply, what = task
    g = GeometryBatch(*(drawn[n] for n in GEOMETRY_TOLERANCES))
    k = ParameterBatch(*(drawn[n] for n in PARAMETER_TOLERANCES))
    if what == "stroke":
        return (tensile_strokes(g, point.supply_pressure, k),)
    F = identified_force(point.L, *mode_pressures(point.mode, point.supply_pressure), g, k)
    t99 = isometric_steps(g, k, supply, mode=point.mode, supply_pressure=point.supply_pressure, L=point.L,
                          conductances=drawn.get("conductances")).t99
    return np.asarray(F, dtype=float), t99


def chunked(drawn: dict[str, np.ndarray], idx: np.ndarray, point: WorkingPoint, supply: SupplyParameters,
            chunk: int = CHUNK, what: str = "force") -> list:
    """The tasks of :func:`evaluate` for the members ``idx`` of ``drawn`` at ``point``, ``chunk`` at a time."""
    return [({n: v[idx[lo:lo + chunk]] for n, v in drawn.items()}, point, supply, what)
            for lo in range(0, idx.size, chunk)]


def validity_notes(drawn: dict[str, np.ndarray], idx: np.ndarray, point: WorkingPoint, geometry: Geometry,
                   params: IdentifiedParameters, supply: SupplyParameters) -> list[str]:
    """The model's validity warnings at a working point, as the single-design endpoints give them: those of
    the drawn actuators ``idx`` at the point's steady pressures (how many of them), and those met along the
    nominal actuator's isometric step (the batched steps of the drawn ones carry none)."""
    notes = []
    if idx.size:
        g = GeometryBatch(*(drawn[n][idx] for n in GEOMETRY_TOLERANCES))
        k = ParameterBatch(*(drawn[n][idx] for n in PARAMETER_TOLERANCES))
        for w in check_validity(np.full(idx.size, point.L), *mode_pressures(point.mode, point.supply_pressure), g, k,
                                along=np.arange(idx.size), axis="index"):
            notes.append(f"{w.code}: {w.count} of the {idx.size} drawn actuators at steady pressure: {w.message}")
    step = step_response(geometry, params, supply, mode=point.mode, supply_pressure=point.supply_pressure, L=point.L)
    for w in step.warnings:
        when = ", ".join(f"{1e3 * a:.3g}-{1e3 * b:.3g} ms" for a, b in w.ranges[:3])
        notes.append(f"{w.code}: along the nominal actuator's step response (t = {when}): {w.message}")
    return notes


def tolerance_study(geometry: Geometry, params: IdentifiedParameters, supply: SupplyParameters, *,
                    samples: int, tolerances: dict, points, seed: int = 0, covariance=None,
                    progress=None, engine=None) -> ToleranceResult:
    """Monte Carlo over the tolerances (module notes). ``points`` - WorkingPoint (or dicts of its fields);
    ``progress(fraction, message)`` is called as the study goes and may raise to stop it; ``engine`` -
    where the chunks run (:mod:`~bifac3_model.studies.engine`; by default in this process)."""
    points = check_study(geometry, samples=samples, tolerances=tolerances, points=points, covariance=covariance,
                         params=params)
    tell = progress or (lambda fraction, message: None)
    engine = engine or LocalEngine()
    drawn = draw(geometry, params, tolerances, int(samples), seed, covariance)
    valid = [np.flatnonzero(describable(drawn, point)) for point in points]
    # the stroke depends on the pressure only: once per pressure, for the members valid at any of its points
    pressures = {}
    for point, idx in zip(points, valid, strict=True):
        first, members = pressures.get(point.supply_pressure, (point, np.empty(0, dtype=int)))
        pressures[point.supply_pressure] = (first, np.union1d(members, idx))
    tasks = [t for point, idx in zip(points, valid, strict=True) for t in chunked(drawn, idx, point, supply)]
    tasks += [t for first, members in pressures.values() for t in chunked(drawn, members, first, supply,
                                                                           what="stroke")]
    done = engine.map(evaluate, tasks, lambda j, n: tell(j / max(n, 1), f"chunk {j + 1} of {n} "
                                                         f"({len(points)} working points x {samples} samples)"))
    at = sum(-(-idx.size // CHUNK) for idx in valid)
    strokes = {}
    for p, (_, members) in pressures.items():
        n_chunks = -(-members.size // CHUNK)
        strokes[p] = np.full(int(samples), np.nan)
        strokes[p][members] = np.concatenate([c[0] for c in done[at:at + n_chunks]]) if n_chunks else []
        at += n_chunks
    results, at = [], 0
    for point, idx in zip(points, valid, strict=True):
        n_chunks = -(-idx.size // CHUNK)
        parts = done[at:at + n_chunks]
        at += n_chunks
        F = np.concatenate([p[0] for p in parts]) if parts else np.empty(0)
        t99 = np.concatenate([p[1] for p in parts]) if parts else np.empty(0)
        stroke = strokes[point.supply_pressure][idx]
        p_meets = None
        if point.force_at_least is not None or point.t99_at_most is not None:
            p_meets = float(meets(F, t99, point).mean()) if idx.size else float("nan")
        notes = []
        if idx.size < 0.99 * samples:
            notes.append(f"{samples - idx.size} of the {samples} drawn actuators ({1 - idx.size / samples:.0%}) are "
                         "outside the model at this point and left out: the tolerances may be larger than the "
                         "design can take")
        defined = np.isfinite(stroke)
        if (~defined).any():
            notes.append(f"the stroke of {int((~defined).sum())} drawn actuators with an angle correction <= 0 is "
                         "not defined (their fibres straighten before L_f) and left out of its statistics")
        notes += validity_notes(drawn, idx, point, geometry, params, supply)
        results.append(PointResult(point, Distribution.of(F), Distribution.of(t99), int(idx.size), p_meets,
                                   Distribution.of(stroke[defined]), tuple(notes)))
    tell(1.0, "done")
    return ToleranceResult(tuple(results), drawn, check_tolerances(tolerances), int(seed), engine.name,
                           engine.workers)
