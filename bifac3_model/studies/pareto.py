"""Multi-objective design optimisation: the Pareto front of BiFAC3 designs with pymoo's NSGA-II.

The design variables, each within [low, high] (SI):

* ``r_e`` - the external membrane's connection radius [m];
* ``dr_e`` = r_e - r_i and ``dr_i`` = r_i - r_c - the gaps between the membranes [m];
* ``L_f`` - the fibre length of both loaded membranes (L_fe = L_fc) [m];
* ``C`` - the sonic conductance of each of the three ports (one valve size for the actuator)
  [m^3/(s Pa)].

The objectives are chosen from :data:`OBJECTIVES`; each design is evaluated over the requirements'
working stroke (L_max = x_max L_f, L_min = L_max - stroke) at the requirements' supply pressure with
the identified model and the given identified parameters (k, c_m, c_e, c_c: by default the
prototype's, carried over to the new geometry - an assumption; identify the built actuator to
check it):

* ``outer_diameter`` (minimised) - 2 (r_e + the external membrane's bulge at L_min) [m];
* ``length`` (minimised) - L_max [m];
* ``tensile_force`` (maximised) - the smallest tension force over the stroke [N];
* ``compressive_force`` (maximised) - the smallest push of the requirements' compression mode [N];
* ``t99`` (minimised) - the longest isometric step t99 of tension and the compression mode at both
  ends of the stroke [s] (:func:`~bifac3_model.supply.batch_steps.isometric_steps`);
* ``air_per_cycle`` (minimised) - the free air (at the ISO 8778 reference density) one cycle
  takes: the tension chambers filled isothermally from ambient to the supply pressure at L_min, then
  the compression mode's at L_max [m^3 of free air].

The constraints are the requirements (each force at least the safety factor times the required
one, the envelope's diameter and length, the response time when given) and the model's validity
rules: r_c > 0, the stroke within the modelled range (L_min >= 0.5 L_f), no loaded membrane angle
past pi/2 and no central membrane bulging onto the axis at L_min. The result is the non-dominated
feasible designs of the last generation.

:func:`nsga2` takes any vectorised ``f(X) -> (F, G)``; the actuator's study passes its own, and a
test passes a two-objective problem with a known front, through the same code.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pymoo.algorithms.moo.nsga2 import NSGA2
from pymoo.core.callback import Callback
from pymoo.core.problem import Problem
from pymoo.optimize import minimize

from ..constants import R_AIR, RHO_N, T_AMBIENT
from ..design.requirements import COMPRESSION_MODES, RapidRequirements, outer_diameter
from ..errors import InvalidInputError, as_finite_array
from ..model.forces import identified_force
from ..model.geometry import GeometryBatch, inverse_sinc, membrane_sag
from ..model.parameters import IdentifiedParameters
from ..model.volumes import chamber_volumes
from ..modes import MODES
from ..supply.batch_steps import isometric_steps
from ..supply.integrate import SHORTEST_REDUCED_LENGTH
from ..supply.parameters import SupplyParameters
from .engine import LocalEngine

VARIABLES = ("r_e", "dr_e", "dr_i", "L_f", "C")
UNITS = {"r_e": "m", "dr_e": "m", "dr_i": "m", "L_f": "m", "C": "m^3/(s Pa)"}
OBJECTIVES = {"outer_diameter": (1, "m"), "length": (1, "m"), "tensile_force": (-1, "N"),
              "compressive_force": (-1, "N"), "t99": (1, "s"), "air_per_cycle": (1, "m^3")}
"""Objective -> (sign of the minimised quantity: 1 minimised, -1 maximised, unit)."""
STROKE_POINTS = 21
"""Plate distances over the stroke at which each design's forces are evaluated."""
MAX_EVALUATIONS = 200_000
CANDIDATES = 16
"""Designs evaluated per task (about 0.1 s)."""
LARGEST = {"r_e": 1.0, "dr_e": 1.0, "dr_i": 1.0, "L_f": 2.0, "C": 1e-5}
"""The largest bound of each variable [SI]: a 1 m actuator radius, a 2 m fibre, a valve of 1000 dm^3/(s bar)."""
SMALLEST_CENTRAL_RADIUS = 1e-3
"""r_c must stay above this [m] (a membrane of a millimetre is not a design)."""


@dataclass(frozen=True)
class ParetoResult:
    objectives: tuple[str, ...]
    bounds: dict[str, tuple[float, float]]
    designs: tuple[dict, ...]
    """Each: variables (r_e, r_i, r_c, L_fe, L_fc, C) and every objective's value, the front's order
    by the first objective."""
    evaluations: int
    generations: int
    population: int
    feasible: int
    seed: int
    engine: str = "local"
    workers: int = 1
    notes: tuple[str, ...] = ()


class _Problem(Problem):
    def __init__(self, f, lower, upper, n_obj, n_constr):
        super().__init__(n_var=len(lower), n_obj=n_obj, n_ieq_constr=n_constr, xl=np.asarray(lower, dtype=float),
                         xu=np.asarray(upper, dtype=float))
        self.f = f

    def _evaluate(self, X, out, *args, **kwargs):
        F, G = self.f(X)
        out["F"] = F
        if G is not None:
            out["G"] = G


class _Progress(Callback):
    def __init__(self, tell, generations):
        super().__init__()
        self.tell, self.generations = tell, generations

    def notify(self, algorithm):
        self.tell(algorithm.n_gen / self.generations, f"generation {algorithm.n_gen} of {self.generations}")


def nsga2(f, lower, upper, *, n_obj: int, n_constr: int = 0, population: int = 64, generations: int = 100,
          seed: int = 0, progress=None) -> tuple[np.ndarray, np.ndarray, int]:
    """The non-dominated feasible points (X, F) of NSGA-II's last generation minimising ``f(X) -> (F, G)``
    ((n, d) -> (n, n_obj), (n, n_constr) or None; feasible: G <= 0) over the box [lower, upper];
    and the number of evaluations."""
    problem = _Problem(f, lower, upper, n_obj, n_constr)
    extra = {"callback": _Progress(progress, generations)} if progress else {}
    res = minimize(problem, NSGA2(pop_size=population), ("n_gen", generations), seed=seed, verbose=False, **extra)
    if res.X is None:
        return np.empty((0, len(lower))), np.empty((0, n_obj)), int(res.algorithm.evaluator.n_eval)
    X, F = np.atleast_2d(res.X), np.atleast_2d(res.F)
    return X, F, int(res.algorithm.evaluator.n_eval)


def designs_of(X: np.ndarray) -> dict[str, np.ndarray]:
    """The geometry and conductance of each row of variables (:data:`VARIABLES`)."""
    r_e, dr_e, dr_i, L_f, C = X.T
    return {"r_e": r_e, "r_i": r_e - dr_e, "r_c": r_e - dr_e - dr_i, "L_fe": L_f, "L_fc": L_f, "C": C}


def evaluate_designs(task) -> tuple[np.ndarray, np.ndarray]:
    """Every objective (:data:`OBJECTIVES`, as values, not signs) and the constraints (<= 0 feasible) of
    each row of ``X``: ``task`` = (X, requirements, params, supply). A module-level function of plain
    data, so that an engine can run it anywhere."""
    X, req, params, supply = task
    n = X.shape[0]
    d = designs_of(X)
    L_f = d["L_fe"]
    L_max = req.max_reduced_length * L_f
    L_min = L_max - req.stroke
    ok_r = d["r_c"] >= SMALLEST_CENTRAL_RADIUS
    ok_L = L_min >= SHORTEST_REDUCED_LENGTH * L_f
    ok = ok_r & ok_L
    values = np.full((n, len(OBJECTIVES)), np.nan)
    G = [SMALLEST_CENTRAL_RADIUS - d["r_c"], SHORTEST_REDUCED_LENGTH * L_f - L_min]
    forces = {"tension": np.full(n, np.nan), req.compression_mode: np.full(n, np.nan)}
    t99 = np.full(n, np.nan)
    air = np.full(n, np.nan)
    phi_hi = np.full(n, np.nan)
    sag_c = np.full(n, np.nan)
    i = np.flatnonzero(ok)
    if i.size:
        g = GeometryBatch(*(d[f][i] for f in ("r_e", "r_i", "r_c", "L_fe", "L_fc")))
        s = np.linspace(0.0, 1.0, STROKE_POINTS)
        L = L_min[i, None] + (L_max - L_min)[i, None] * s  # (m, STROKE_POINTS)
        g_rows = GeometryBatch(*(np.repeat(getattr(g, f), STROKE_POINTS) for f in ("r_e", "r_i", "r_c", "L_fe",
                                                                                  "L_fc")))
        for mode in forces:
            p = tuple(f * req.supply_pressure for f in MODES[mode])
            F = identified_force(L.ravel(), *p, g_rows, params).reshape(L.shape)
            forces[mode][i] = F.min(axis=1) if mode == "tension" else (-F).min(axis=1)
        modes = np.repeat(np.array(["tension", req.compression_mode], dtype=object), 2 * i.size)
        at = np.concatenate([L_min[i], L_max[i], L_min[i], L_max[i]])
        member = np.tile(np.arange(i.size), 4)
        gb = GeometryBatch(*(getattr(g, f)[member] for f in ("r_e", "r_i", "r_c", "L_fe", "L_fc")))
        conductances = np.repeat(d["C"][i][member, None], 3, axis=1)
        steps = isometric_steps(gb, params, supply, mode=modes, supply_pressure=req.supply_pressure, L=at,
                                conductances=conductances, failed="nan").t99
        t99[i] = steps.reshape(4, i.size).max(axis=0)
        # free air of one cycle: tension's chambers at L_min, the compression mode's at L_max
        V_min = chamber_volumes(L_min[i], g, supply.dead_volumes)
        V_max = chamber_volumes(L_max[i], g, supply.dead_volumes)
        mass = (req.supply_pressure / (R_AIR * T_AMBIENT)
                * (np.tensordot(MODES["tension"], V_min, axes=1) + np.tensordot(MODES[req.compression_mode], V_max,
                                                                               axes=1)))
        air[i] = mass / RHO_N
        phi_hi[i] = inverse_sinc(L_min[i] / L_f[i])
        sag_c[i] = membrane_sag(phi_hi[i], L_f[i])
    values[:, list(OBJECTIVES).index("outer_diameter")] = np.where(ok, outer_diameter(d["r_e"], L_f, np.clip(
        L_min / L_f, 0.05, 1.0)), np.nan)
    values[:, list(OBJECTIVES).index("length")] = L_max
    values[:, list(OBJECTIVES).index("tensile_force")] = forces["tension"]
    values[:, list(OBJECTIVES).index("compressive_force")] = forces[req.compression_mode]
    values[:, list(OBJECTIVES).index("t99")] = t99
    values[:, list(OBJECTIVES).index("air_per_cycle")] = air
    # validity at the shortest length (largest angle and bulge); the angle corrections of both membranes
    G.append(phi_hi + max(params.c_e, params.c_c) - np.pi / 2)
    G.append(sag_c - d["r_c"])
    sf = req.safety_factor
    if req.tensile_force > 0:
        G.append(sf * req.tensile_force - forces["tension"])
    if req.compressive_force > 0:
        G.append(sf * req.compressive_force - forces[req.compression_mode])
    if req.max_outer_diameter is not None:
        G.append(values[:, 0] - req.max_outer_diameter)
    if req.max_length is not None:
        G.append(L_max - req.max_length)
    if req.response_time is not None:
        G.append(t99 - req.response_time)
    G = np.column_stack(G)
    # a design the model cannot describe violates its constraints; pymoo needs finite numbers
    G = np.where(np.isfinite(G), G, 1.0)
    return values, G


def default_bounds(geometry, supply: SupplyParameters) -> dict[str, tuple[float, float]]:
    """Bounds around a design: r_e and L_f from half to twice its own, the gaps from a quarter to
    four times, C from a tenth to ten times its largest port's."""
    C = float(max(supply.conductances))
    return {"r_e": (0.5 * geometry.r_e, 2.0 * geometry.r_e),
            "dr_e": (0.25 * (geometry.r_e - geometry.r_i), 4.0 * (geometry.r_e - geometry.r_i)),
            "dr_i": (0.25 * (geometry.r_i - geometry.r_c), 4.0 * (geometry.r_i - geometry.r_c)),
            "L_f": (0.5 * min(geometry.L_fe, geometry.L_fc), 2.0 * min(geometry.L_fe, geometry.L_fc)),
            "C": (0.1 * C, 10.0 * C)}


def check_pareto(requirements: RapidRequirements, *, objectives, bounds: dict, population: int,
                 generations: int) -> tuple[tuple[str, ...], dict]:
    """What :func:`pareto_study` refuses, found without computing: (objectives, bounds)."""
    objectives = tuple(objectives)
    unknown = [o for o in objectives if o not in OBJECTIVES]
    if unknown:
        raise InvalidInputError("objectives", f"names {unknown}; known: {', '.join(OBJECTIVES)}")
    if len(objectives) < 2 or len(set(objectives)) != len(objectives):
        raise InvalidInputError("objectives", "must name at least two different objectives")
    if requirements.compression_mode not in COMPRESSION_MODES:
        raise InvalidInputError("compression_mode", f"must be one of {', '.join(COMPRESSION_MODES)}")
    out = {}
    unknown = sorted(set(bounds) - set(VARIABLES))
    if unknown:
        raise InvalidInputError("bounds", f"names {unknown}; the variables are {', '.join(VARIABLES)}")
    for name in sorted(VARIABLES, key=lambda n: n not in bounds):  # those given first: their errors by name
        if name not in bounds:
            raise InvalidInputError("bounds", f"must give [low, high] for each of {', '.join(VARIABLES)}; "
                                    f"{name} is missing (default_bounds gives the usual ones)")
        lo, hi = (float(v) for v in as_finite_array(f"bounds.{name}", bounds[name]))
        if not 0 < lo < hi:
            raise InvalidInputError(f"bounds.{name}", f"must have 0 < low < high; got [{lo!r}, {hi!r}] "
                                    f"{UNITS[name]}")
        if hi > LARGEST[name]:
            raise InvalidInputError(f"bounds.{name}", f"high = {hi!r} {UNITS[name]} is beyond any actuator this model "
                                    f"describes (at most {LARGEST[name]:g} {UNITS[name]})")
        out[name] = (lo, hi)
    out = {name: out[name] for name in VARIABLES}
    if out["dr_e"][0] + out["dr_i"][0] >= out["r_e"][1]:  # r_c = r_e - dr_e - dr_i > 0 nowhere in the box
        raise InvalidInputError("bounds", f"hold no actuator: the smallest gaps dr_e + dr_i = "
                                f"{out['dr_e'][0] + out['dr_i'][0]:.4g} m leave no central membrane inside the largest "
                                f"r_e = {out['r_e'][1]:.4g} m (r_c = r_e - dr_e - dr_i must be > 0)")
    if not 4 <= population <= 1000:
        raise InvalidInputError("population", f"must be 4 to 1000; got {population!r}")
    if not 1 <= generations <= 2000:
        raise InvalidInputError("generations", f"must be 1 to 2000; got {generations!r}")
    if population * generations > MAX_EVALUATIONS:
        raise InvalidInputError("generations", f"x population = {population * generations} evaluations, more "
                                f"than the {MAX_EVALUATIONS} one study may compute")
    return objectives, out


ON_BOUND = 0.005
"""A front design's variable within this fraction of its range from a bound is on that bound."""


def on_bounds(X: np.ndarray, bounds: dict) -> tuple[str, ...]:
    """Notes on the design variables the front presses against a bound of: the true optimum may lie beyond."""
    notes = []
    for j, (name, (lo, hi)) in enumerate(bounds.items()):
        for side, value, at in (("lower", lo, X[:, j] <= lo + ON_BOUND * (hi - lo)),
                                ("upper", hi, X[:, j] >= hi - ON_BOUND * (hi - lo))):
            if at.any():
                notes.append(f"{name} is at its {side} bound ({value:.4g} {UNITS[name]}) in {int(at.sum())} of the "
                             f"{X.shape[0]} front designs: the best trade-off may lie beyond it; widen bounds.{name} "
                             "if the design allows")
    return tuple(notes)


def pareto_study(requirements: RapidRequirements, params: IdentifiedParameters, supply: SupplyParameters, *,
                 objectives=("outer_diameter", "t99"), bounds: dict, population: int = 48, generations: int = 60,
                 seed: int = 0, progress=None, engine=None) -> ParetoResult:
    """The Pareto front of the ``objectives`` over the design variables' ``bounds`` (module notes)."""
    objectives, bounds = check_pareto(requirements, objectives=objectives, bounds=bounds, population=population,
                                      generations=generations)
    engine = engine or LocalEngine()
    tell = progress or (lambda fraction, message: None)
    columns = [list(OBJECTIVES).index(o) for o in objectives]
    signs = np.array([OBJECTIVES[o][0] for o in objectives], dtype=float)
    chunks = max(1, engine.workers)

    def f(X):
        # tasks of CANDIDATES designs: a cancelled study stops between them, not only between generations
        parts = np.array_split(X, max(chunks, -(-X.shape[0] // CANDIDATES)))
        done = engine.map(evaluate_designs, [(p, requirements, params, supply) for p in parts])
        values = np.concatenate([v for v, _ in done])
        G = np.concatenate([g for _, g in done])
        F = values[:, columns] * signs
        return np.where(np.isfinite(F), F, 1e30), G

    n_constr = f(np.array([[b[0] for b in bounds.values()]]))[1].shape[1]
    lower, upper = [b[0] for b in bounds.values()], [b[1] for b in bounds.values()]
    X, F, evaluations = nsga2(f, lower, upper, n_obj=len(objectives), n_constr=n_constr, population=population,
                              generations=generations, seed=seed, progress=tell)
    # NSGA-II's last front can hold designs equal in every objective (a variable that changes nothing
    # chosen), or equal to a part in a million (the same trade-off): one of each is shown
    scale = np.maximum(np.abs(F).max(axis=0), 1e-300) if F.size else 1.0
    _, first = (np.unique(np.round(F / scale, 6), axis=0, return_index=True) if F.size
                else (None, np.empty(0, dtype=int)))
    X, F = X[np.sort(first)], F[np.sort(first)]
    order = np.argsort(F[:, 0]) if F.size else np.empty(0, dtype=int)
    designs = []
    if X.shape[0]:
        values, _ = evaluate_designs((X[order], requirements, params, supply))
        d = designs_of(X[order])
        for j in range(X.shape[0]):
            designs.append({"r_e": float(d["r_e"][j]), "r_i": float(d["r_i"][j]), "r_c": float(d["r_c"][j]),
                            "L_fe": float(d["L_fe"][j]), "L_fc": float(d["L_fc"][j]), "C": float(d["C"][j]),
                            **{o: float(values[j, k]) for k, o in enumerate(OBJECTIVES)}})
    notes = on_bounds(X, bounds) if designs else (
        "no design within the bounds meets the requirements and the validity rules: relax the requirements or widen "
        "the bounds",)
    tell(1.0, "done")
    return ParetoResult(objectives, bounds, tuple(designs), evaluations, generations, population, len(designs),
                        int(seed), engine.name, engine.workers, notes)
