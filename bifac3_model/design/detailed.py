"""Detailed design (section 5, ideal model) and the check of a design against its requirements.

The ideal model (eq. 16) gives each mode's characteristic and the working range; a design is checked
against the stage-1 requirements over the stroke (forces, envelope, validity) and, given supply
parameters, its response time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InvalidInputError, SolverError, as_finite_array
from ..model.characteristics import tension_characteristic
from ..model.forces import ideal_force, identified_force, simplified_force
from ..model.geometry import Geometry, GeometryBatch, SimplifiedGeometry, one_minus_sinc
from ..model.parameters import IdentifiedParameters, ParameterBatch
from ..model.validity import ValidityWarning, check_validity, covered
from ..modes import MODES, mode_pressures
from ..supply.response import step_response
from .requirements import WORKING_REDUCED_LENGTH, RapidRequirements, outer_diameter

MODELS = ("simplified", "ideal", "identified")


def model_force(model: str, L, p_c, p_i, p_e, geometry, params: IdentifiedParameters | None = None) -> np.ndarray:
    """Dispatch to the simplified, ideal or identified force model [N]."""
    if model == "simplified":
        if not isinstance(geometry, SimplifiedGeometry):
            geometry = SimplifiedGeometry(r=geometry.r_e, L_f=geometry.L_fc)
        return simplified_force(L, p_c, p_i, p_e, geometry)
    if model == "ideal":
        return ideal_force(L, p_c, p_i, p_e, geometry)
    if model == "identified":
        if params is None:
            raise InvalidInputError("identified", "parameters are required for the identified model")
        return identified_force(L, p_c, p_i, p_e, geometry, params)
    raise InvalidInputError("model", f"must be one of {', '.join(MODELS)}; got {model!r}")


@dataclass(frozen=True)
class ModeCurve:
    """Static characteristic of one mode: L [m], F [N], and the warnings along it."""

    mode: str
    pressure: float
    L: np.ndarray
    F: np.ndarray
    warnings: tuple[ValidityWarning, ...]


def characteristic(geometry, mode: str, pressure: float, *, model: str = "ideal",
                   params: IdentifiedParameters | None = None, x=None) -> ModeCurve:
    """F(L) of one mode at one pressure; x = L/L_f defaults to 0.5..0.995 (to 1 for identified)."""
    L_f = min(geometry.L_fe, geometry.L_fc)
    if x is None:
        x = np.linspace(0.5, 1.0 if model == "identified" else 0.995, 100)
    L = as_finite_array("x", x) * L_f
    p = mode_pressures(mode, pressure)
    F = model_force(model, L, *p, geometry, params)
    warnings = check_validity(L, *p, geometry, params if model == "identified" else None)
    return ModeCurve(mode, float(pressure), L, F, tuple(warnings))


def working_range(geometry, params: IdentifiedParameters | None = None,
                  pressure: float | None = None) -> tuple[float, float]:
    """(L_min, L_max) [m] of the range where the models hold and the actuator works for
    ``geometry``: from the start of its tensile stroke (the paper's stroke, section 5: where the
    tension force becomes positive; with the ideal model a property of the geometry since that
    force is proportional to p, with the identified ``params`` and a ``pressure`` [Pa] that of the
    identified model at that pressure, whose stiffness term does not scale with p) - and at least
    from where every membrane's angle is at most pi/2 (L / L_f >= 2/pi, or sinc(pi/2 - c) with the
    identified angle corrections ``params``) - up to
    WORKING_REDUCED_LENGTH of the shorter fibre length (away from the singular end). Below the
    tensile stroke the external membrane, nearly a half circle, stops pulling axially and compression
    B would push with up to pi r_e^2 p, more than compression A's pi r_i^2 p, on a shape the paper
    never validated. A geometry with no tensile stroke below the end keeps the pi/2 bound. Points
    inside can still be flagged (contact, collapse): see :func:`force_range`."""

    c_e = params.c_e if params is not None else 0.0
    c_c = params.c_c if params is not None else 0.0
    L_f = {"e": geometry.L_fe, "c": geometry.L_fc} if hasattr(geometry, "L_fe") else {"e": geometry.L_f}
    corrections = {"e": c_e, "c": c_c}
    lo = max((1.0 - float(one_minus_sinc(np.pi / 2 - corrections[k]))) * v for k, v in L_f.items())
    hi = WORKING_REDUCED_LENGTH * min(L_f.values())
    if params is not None and pressure is not None:
        stroke = tensile_stroke(geometry, pressure, model="identified", params=params)
    else:
        stroke = tensile_stroke(geometry, 1e5, model="ideal")
    stroke_start = min(L_f.values()) - stroke
    if lo < stroke_start < hi:
        lo = stroke_start
    return lo, hi


def force_range(curves, geometry, params: IdentifiedParameters | None = None) -> dict:
    """The largest tensile and compressive forces [N] of ``curves`` (:class:`ModeCurve`, any number
    per mode) over the working range (:func:`working_range`, at each curve's pressure), leaving out
    the points a warning flags; with the mode, pressure [Pa] and L [m] where each is reached (None
    where none), and the range (the union over the curves' pressures)."""
    ranges = {c.pressure: working_range(geometry, params, c.pressure) for c in curves}
    lo = min((r[0] for r in ranges.values()), default=working_range(geometry, params)[0])
    hi = WORKING_REDUCED_LENGTH * min(geometry.L_fe, geometry.L_fc)
    best = {"max_tensile": (0.0, None), "max_compressive": (0.0, None)}
    for c in curves:
        valid = (c.L >= ranges[c.pressure][0]) & (c.L <= ranges[c.pressure][1])
        for w in c.warnings:
            valid &= ~covered(w, c.L)
        for key, sign in (("max_tensile", 1.0), ("max_compressive", -1.0)):
            F = np.where(valid, sign * c.F, -np.inf)
            k = int(np.argmax(F))
            if F[k] > best[key][0]:
                best[key] = (float(F[k]), (c.mode, c.pressure, float(c.L[k])))
    out = {"L_min": lo, "L_max": hi}
    for key, (value, where) in best.items():
        out[key] = value
        out[key.replace("max", "at")] = None if where is None else {"mode": where[0], "pressure": where[1],
                                                                      "L": where[2]}
    return out


STROKE_GRID = 400
"""Plate distances, from L_f down to 1e-3 L_f, on which the tensile stroke's end is bracketed."""


def _strokes(force, top: np.ndarray, L_f: np.ndarray) -> np.ndarray:
    """The tensile stroke [m] of each of n actuators: L_f minus the largest L below ``top`` (their (n,)
    upper ends, at or just below L_f) where the tension force stops being positive, bracketed on a grid
    and bisected to 1e-12 m; 0 where the force at ``top`` is not positive, L_f minus the grid's end where
    it stays positive. ``force(L, rows)``: the tension forces at plate distances L ((len(rows), m)) of the
    actuators ``rows``."""
    n = top.size
    grid = top[:, None] + (1e-3 * L_f - top)[:, None] * np.linspace(0.0, 1.0, STROKE_GRID)[None, :]
    values = force(grid, np.arange(n))
    negative = values <= 0
    out = L_f - grid[:, -1]
    out[values[:, 0] <= 0] = 0.0
    rows = np.flatnonzero(negative.any(axis=1) & (values[:, 0] > 0))
    k = np.argmax(negative[rows], axis=1)
    lo, hi = grid[rows, k], grid[rows, k - 1]  # F(lo) <= 0 < F(hi)
    while rows.size and np.max(hi - lo) > 1e-12:
        mid = 0.5 * (lo + hi)
        up = force(mid[:, None], rows)[:, 0] > 0
        hi, lo = np.where(up, mid, hi), np.where(up, lo, mid)
    out[rows] = L_f[rows] - 0.5 * (lo + hi)
    return out


def tensile_strokes(geometry: GeometryBatch, pressure: float, params) -> np.ndarray:
    """:func:`tensile_stroke` of the identified model for every member of ``geometry`` (a GeometryBatch)
    with ``params`` (IdentifiedParameters, or a ParameterBatch of as many members) at ``pressure`` [Pa];
    NaN for a member with an angle correction <= 0, whose force is singular inside that range (its
    fibres straighten before L_f)."""

    L_f = np.minimum(geometry.L_fe, geometry.L_fc)
    p = mode_pressures("tension", pressure)
    names = ("r_e", "r_i", "r_c", "L_fe", "L_fc")
    k_names = ("k", "c_m", "c_e", "c_c")
    n = L_f.size
    columns = {f: np.broadcast_to(getattr(params, f), (n,)) for f in k_names}
    defined = np.flatnonzero((columns["c_e"] > 0) & (columns["c_c"] > 0))

    def force(L, rows):  # each actuator a row, broadcast along its plate distances
        at = defined[rows]
        g = GeometryBatch(*(getattr(geometry, f)[at, None] for f in names))
        k = ParameterBatch(*(columns[f][at, None] for f in k_names))
        return identified_force(L, *p, g, k)

    out = np.full(n, np.nan)
    if defined.size:
        out[defined] = _strokes(force, L_f[defined].copy(), L_f[defined])
    return out


def tensile_stroke(geometry, pressure: float, *, model: str = "ideal",
                   params: IdentifiedParameters | None = None) -> float:
    """Tensile stroke: length of the range of L, ending at L_f, where the tension force is > 0 [m].

    The paper's definition (section 5): the range of L/L_f in which F/(pA) > 0.
    """
    L_f = min(geometry.L_fe, geometry.L_fc) if hasattr(geometry, "L_fe") else geometry.L_f
    top = L_f if model == "identified" else L_f * (1 - 1e-9)
    p = mode_pressures("tension", pressure)

    def force(L, rows):
        return model_force(model, L, *p, geometry, params)

    return float(_strokes(force, np.array([top]), np.array([L_f]))[0])


@dataclass(frozen=True)
class DetailedDesign:
    """Result of :func:`detailed_design` (ideal model, section 5).

    Attributes
    ----------
    curves : per mode, the ideal characteristic.
    stroke : tensile stroke of the ideal model [m]; rapid_stroke : of the simplified model with
        r = r_e, L_f = L_fc (the rapid estimate) [m].
    tension_comparison : x = L/L_f and F/(pA) in tension for the ideal model ("ideal") and for the
        rapid estimate ("rapid", eq. (13) with delta = L_fc/r_e) - the loss of figure 11 / eq. (17).
    force_range : largest tensile and compressive forces over the working range, where they are
        reached, and that range (:func:`force_range`).
    bifac2 : the same membranes built as the two-membrane BiFAC2: its tension and compression
        curves and the gain of BiFAC3 compression A over BiFAC2 compression.
    """

    geometry: Geometry
    pressure: float
    curves: dict[str, ModeCurve]
    stroke: float
    rapid_stroke: float
    tension_comparison: dict[str, np.ndarray]
    force_range: dict
    bifac2: dict[str, np.ndarray]


def detailed_design(geometry: Geometry, pressure: float, x=None) -> DetailedDesign:
    """Detailed design of ``geometry`` at supply pressure ``pressure`` [Pa] with the ideal model."""
    p = float(as_finite_array("pressure", pressure))
    if p <= 0:
        raise InvalidInputError("pressure", f"must be a positive gauge pressure; got {p!r} Pa")
    x = np.linspace(0.5, 0.995, 100) if x is None else as_finite_array("x", x)
    curves = {mode: characteristic(geometry, mode, p, model="ideal", x=x) for mode in MODES}
    rapid = SimplifiedGeometry(r=geometry.r_e, L_f=geometry.L_fc)
    pA = p * geometry.area
    # BiFAC2: no intermediate membrane, the annulus between r_c and r_e is one (external) chamber:
    # tension supplies it alone (= BiFAC3 tension), compression supplies both (= compression B).
    F2_tension = curves["tension"].F
    F2_comp = curves["compression_b"].F
    gain = np.divide(curves["compression_a"].F, F2_comp, out=np.full_like(F2_comp, np.nan), where=F2_comp < 0)
    return DetailedDesign(
        geometry=geometry,
        pressure=p,
        curves=curves,
        stroke=tensile_stroke(geometry, p, model="ideal"),
        rapid_stroke=tensile_stroke(rapid, p, model="simplified"),
        tension_comparison={"x": x, "ideal": curves["tension"].F / pA,
                            "rapid": tension_characteristic(x, rapid.delta)},
        force_range=force_range(curves.values(), geometry),
        bifac2={"L": x * geometry.L_f, "tension": F2_tension, "compression": F2_comp,
                "compression_gain_bifac3": gain},
    )


# --- the requirements checked against a detailed geometry ------------------------------------


@dataclass(frozen=True)
class Criterion:
    """One requirement checked: ``achieved`` against ``required`` [``unit``], the relative margin
    (>= 0: met), and the plate distance ``at_L`` [m] where it is decided (None: not a function of L)."""

    name: str
    required: float
    achieved: float
    margin: float
    at_L: float | None
    unit: str

    @property
    def passed(self) -> bool:
        return bool(self.margin >= 0)


@dataclass(frozen=True)
class DesignCheck:
    """Result of :func:`check_design`: ``passed`` when every criterion is met."""

    passed: bool
    criteria: tuple[Criterion, ...]
    warnings: tuple[ValidityWarning, ...]
    notes: tuple[str, ...] = ()


def stroke_ends(geometry, req: RapidRequirements | None) -> tuple[float, float]:
    """(L_min, L_max) of the working stroke [m]: the requirements' (L_max = max_reduced_length L_f,
    L_min = L_max - stroke, L_f the shorter fibre length), or without requirements the working
    range of :func:`working_range`."""
    if req is None:
        return working_range(geometry)
    L_max = req.max_reduced_length * min(geometry.L_fe, geometry.L_fc)
    return L_max - req.stroke, L_max


CHECK_POINTS = 201
"""Plate distances over the working stroke at which :func:`check_design` evaluates the forces."""


def check_design(geometry: Geometry, req: RapidRequirements, *, model: str = "ideal",
                 params: IdentifiedParameters | None = None, supply=None) -> DesignCheck:
    """Every requirement of ``req`` evaluated on ``geometry`` at the requirement's supply pressure
    over the working stroke, L from L_max - stroke to L_max = x_max L_f (x_max: the requirement's
    max_reduced_length, L_f the shorter fibre length), with the ``model`` ("ideal" or
    "identified"):

    * ``tensile_force`` - the smallest tension force over the stroke, against the safety factor
      times the required force [N];
    * ``compressive_force`` - the smallest push of the requirement's compression mode over the
      stroke, against the safety factor times the required force [N];
    * ``outer_diameter`` - 2 (r_e + the external membrane's bulge at the shortest length) [m];
    * ``length`` - L_max, the longest plate distance [m];
    * ``response_time`` - the longest t99 of an isometric supply step (:func:`step_response`) in
      tension and in the compression mode, at both ends of the stroke [s]: with the identified
      model and a ``supply`` (:class:`~bifac3_model.supply.parameters.SupplyParameters`) only, else a note
      says it was not checked;
    * ``valid_over_stroke`` - the points of the stroke a validity warning flags (contact of a
      membrane with the axis or a neighbour, collapse, phi > pi/2): none allowed.
    """
    if model not in ("ideal", "identified"):
        raise InvalidInputError("model", f"must be 'ideal' or 'identified'; got {model!r}")
    sf = req.safety_factor
    p = req.supply_pressure
    L_f = min(geometry.L_fe, geometry.L_fc)
    L_min, L_max = stroke_ends(geometry, req)
    criteria, notes = [], []
    if L_min <= 0.05 * L_f:
        criteria.append(Criterion("stroke", req.stroke, L_max - 0.05 * L_f, (L_max - 0.05 * L_f) / req.stroke - 1,
                                  None, "m"))
        return DesignCheck(False, tuple(criteria), ())
    L = np.linspace(L_min, L_max, CHECK_POINTS)
    used = params if model == "identified" else None
    curves = {mode: characteristic(geometry, mode, p, model=model, params=used, x=L / L_f)
              for mode in ("tension", req.compression_mode)}
    if req.tensile_force > 0:
        F = curves["tension"].F
        k = int(np.argmin(F))
        need = sf * req.tensile_force
        criteria.append(Criterion("tensile_force", need, float(F[k]), float(F[k]) / need - 1, float(L[k]), "N"))
    if req.compressive_force > 0:
        push = -curves[req.compression_mode].F
        k = int(np.argmin(push))
        need = sf * req.compressive_force
        criteria.append(Criterion("compressive_force", need, float(push[k]), float(push[k]) / need - 1,
                                  float(L[k]), "N"))
    if req.max_outer_diameter is not None:
        D = float(outer_diameter(geometry.r_e, geometry.L_fe, L_min / geometry.L_fe))
        criteria.append(Criterion("outer_diameter", req.max_outer_diameter, D, req.max_outer_diameter / D - 1, L_min,
                                  "m"))
    if req.max_length is not None:
        criteria.append(Criterion("length", req.max_length, L_max, req.max_length / L_max - 1, L_max, "m"))
    if req.response_time is not None:
        if model == "identified" and supply is not None:
            criteria.append(_response_time(geometry, req, params, supply, (L_min, L_max), notes))
        else:
            notes.append("response_time: not checked here; it needs the identified model and a supply (stage 3)")
    warnings = tuple(w for c in curves.values() for w in c.warnings)
    flagged = np.zeros(L.size, dtype=bool)
    for w in warnings:
        flagged |= covered(w, L)
    first = float(L[np.argmax(flagged)]) if flagged.any() else None
    share = float(flagged.mean()) if flagged.any() else 0.0
    criteria.append(Criterion("valid_over_stroke", 0.0, float(flagged.sum()), 0.0 - share, first, "points flagged"))
    return DesignCheck(all(c.passed for c in criteria), tuple(criteria), warnings, tuple(notes))


def _response_time(geometry, req: RapidRequirements, params, supply, ends, notes: list) -> Criterion:
    """The ``response_time`` criterion of :func:`check_design`: the longest t99 of tension and the
    compression mode at the stroke's ends (inf, with a note, for a step that does not settle)."""

    worst, where = 0.0, None
    for mode in ("tension", req.compression_mode):
        for L in ends:
            try:
                t99 = step_response(geometry, params, supply, mode=mode, supply_pressure=req.supply_pressure, L=L,
                                    n_samples=10).t99
            except SolverError as exc:
                notes.append(f"response_time: the {mode} step at L = {L:.6g} m did not settle ({exc})")
                t99 = np.inf
            if t99 >= worst:
                worst, where = t99, L
    return Criterion("response_time", req.response_time, worst, req.response_time / worst - 1 if worst > 0 else 0.0,
                     where, "s")
