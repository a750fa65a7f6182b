"""The three-stage design procedure (sections 3-7): rapid design and detailed design.

Rapid design (simplified model, section 4)
------------------------------------------
The two fundamental numbers are the connection radius r and the fibre length L_f
(delta = L_f / r). The actuator works between L_max = x_max L_f (the longest working length; the
simplified model is unbounded at L = L_f, so a real actuator is not used up to it) and
L_min = L_max - stroke. With supply pressure p:

* tensile force: the tension characteristic, eq. (13), falls as the actuator shortens, so the
  requirement is checked at L_min: 2 delta cos(phi)/phi * p A >= F_t;
* compressive force: compression A gives p A everywhere (eq. (14)); compression B gives
  (1 - delta cos(phi)/phi) p A (eq. (15)), weakest at L_max;
* envelope: the outer diameter 2 (r + sag) at L_min, where the external membrane bulges most;
  the length L_max.

Each requirement has a relative margin (achieved / required - 1, >= 0 when met), the forces
against the safety factor times the required force.

The simplified model is the paper's sizing tool, but it promises more than an actuator built from
it delivers: eq. (12) has every membrane at r, and the radial gaps Delta r between the membranes
cost tensile force (eq. (17), figure 11) and the compression A area (pi r_i^2 instead of pi r^2);
a slim design's central membrane also reaches the axis on the stroke. So every (r, L_f) is also
judged on its *starting geometry* (:func:`starting_geometry`: r_e = r, the prototype's radius
ratios r_i/r_e and r_c/r_e, L_fe = L_fc = L_f) with the ideal model over the stroke, as
:func:`check_design` judges it at stage 2: the same force margins, plus the central membrane's
clearance to the axis and phi <= pi/2 at the shortest length. A point is feasible when both hold;
the ideal forces are below the simplified ones everywhere (a point the simplified model rules out
stays out). The feasible region is computed on a logarithmic grid of (r, L_f); the recommended
point minimises the chosen criterion on the grid, is refined continuously (SLSQP, following the
optimum past the grid's window) while keeping every margin >= 0, and is accepted only if its
starting geometry passes :func:`check_design`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ._lazy import lazy_function
from .errors import InvalidInputError, as_finite_array
from .forces import (
    IdentifiedParameters,
    compression_b_characteristic,
    ideal_force,
    identified_force,
    simplified_force,
    tension_characteristic,
)
from .geometry import TWO_OVER_PI, Geometry, GeometryBatch, SimplifiedGeometry, inverse_sinc, membrane_sag
from .modes import MODES, mode_pressures
from .validity import ValidityWarning, check_validity, covered
from .volumes import membrane_volume

minimize = lazy_function("scipy.optimize", "minimize")

CRITERIA = ("smallest_diameter", "shortest", "smallest_volume")
WORKING_REDUCED_LENGTH = 0.95
"""Longest working length as a fraction of L_f [-]: the rapid stage's default x_max, and the end of
the working range of :func:`working_range` (the models are singular at L = L_f: the ideal
prototype's tension reaches 12.9 kN at 0.995 L_f against 3.2 kN at 0.95 at 75 kPa)."""
COMPRESSION_MODES = ("compression_a", "compression_b")
PROTOTYPE_RADIUS_RATIOS = (60.1 / 65.8, 50.1 / 65.8)
"""(r_i / r_e, r_c / r_e) of the prototype (section 6: 65.8, 60.1, 50.1 mm): the radius ratios of
the starting geometry stage 1 hands to stage 2 (:func:`starting_geometry`)."""


@dataclass(frozen=True)
class RapidRequirements:
    """What the application needs (rapid design stage).

    Parameters
    ----------
    tensile_force : smallest tensile force over the whole working stroke [N] (0: none).
    stroke : working stroke [m].
    compressive_force : smallest compressive force (magnitude) over the stroke [N] (0: none).
    compression_mode : "compression_a" or "compression_b".
    supply_pressure : largest available supply pressure p [Pa gauge].
    max_outer_diameter, max_length : envelope [m]; None for no limit.
    max_reduced_length : x_max = L_max / L_f, longest working length as a fraction of L_f [-].
    criterion : "smallest_diameter", "shortest" or "smallest_volume".
    safety_factor : the forces must reach this multiple of the required ones (>= 1) [-].
    response_time : the longest acceptable t99 of a supply step, tension and the compression
        mode, over the stroke [s]; None for none. Checked at stage 3 (identified model and supply).
    radius_ratios : (r_i / r_e, r_c / r_e) of the starting geometry stage 1 builds and checks
        (not a requirement: how the rapid stage's (r, L_f) becomes a geometry); the prototype's.
    """

    tensile_force: float
    stroke: float
    compressive_force: float = 0.0
    compression_mode: str = "compression_a"
    supply_pressure: float = 300e3
    max_outer_diameter: float | None = None
    max_length: float | None = None
    max_reduced_length: float = WORKING_REDUCED_LENGTH
    criterion: str = "smallest_diameter"
    safety_factor: float = 1.0
    response_time: float | None = None
    radius_ratios: tuple[float, float] = PROTOTYPE_RADIUS_RATIOS

    def __post_init__(self) -> None:
        for name in ("tensile_force", "stroke", "compressive_force", "supply_pressure", "max_reduced_length",
                     "safety_factor"):
            object.__setattr__(self, name, float(as_finite_array(name, getattr(self, name))))
        if not self.safety_factor >= 1.0:
            raise InvalidInputError("safety_factor", f"must be at least 1; got {self.safety_factor!r}")
        if self.response_time is not None:
            t = float(as_finite_array("response_time", self.response_time))
            if t <= 0:
                raise InvalidInputError("response_time", f"must be positive when given; got {t!r} s")
            object.__setattr__(self, "response_time", t)
        ratios = tuple(float(v) for v in as_finite_array("radius_ratios", self.radius_ratios).reshape(-1))
        if len(ratios) != 2 or not 0 < ratios[1] < ratios[0] < 1:
            raise InvalidInputError("radius_ratios", "must be (r_i / r_e, r_c / r_e) with 0 < r_c/r_e < r_i/r_e < 1; "
                                    f"got {ratios!r}")
        object.__setattr__(self, "radius_ratios", ratios)
        for name in ("tensile_force", "compressive_force"):
            value = getattr(self, name)
            if value < 0:
                raise InvalidInputError(name, "must be >= 0: give the magnitude of the force [N]")
            if 0 < value < 1e-3:
                raise InvalidInputError(name, f"= {value!r} N is below 1 mN: give 0 for no requirement")
        if self.stroke <= 0:
            raise InvalidInputError("stroke", f"must be positive; got {self.stroke!r} m")
        if self.supply_pressure <= 0:
            raise InvalidInputError("supply_pressure",
                                    f"must be a positive gauge pressure; got {self.supply_pressure!r} Pa")
        if self.tensile_force == 0 and self.compressive_force == 0:
            raise InvalidInputError("tensile_force", "and `compressive_force` are both zero: nothing to size for")
        for name in ("max_outer_diameter", "max_length"):
            value = getattr(self, name)
            if value is not None:
                value = float(as_finite_array(name, value))
                if value <= 0:
                    raise InvalidInputError(name, f"must be positive when given; got {value!r} m")
                object.__setattr__(self, name, value)
        if not TWO_OVER_PI < self.max_reduced_length < 1:
            raise InvalidInputError(
                "max_reduced_length",
                f"must lie between 2/pi ({TWO_OVER_PI:.4f}), below which the tension force vanishes, and 1, where "
                f"the simplified model is unbounded; got {self.max_reduced_length!r}",
            )
        if self.compression_mode not in COMPRESSION_MODES:
            raise InvalidInputError("compression_mode", f"must be one of {', '.join(COMPRESSION_MODES)}")
        if self.criterion not in CRITERIA:
            raise InvalidInputError("criterion", f"must be one of {', '.join(CRITERIA)}; got {self.criterion!r}")


@dataclass(frozen=True)
class RapidPoint:
    """A candidate (r, L_f) with everything the rapid stage reports about it.

    Lengths [m], forces [N], volume [m^3]. ``tensile_force``, ``compressive_force`` are the
    smallest over the stroke with the ideal model on the starting ``geometry``; ``margins`` maps
    each requirement to its relative margin there (>= 0 met; the forces against the safety factor
    times the requirement), with ``axis_clearance`` (r_c over the central membrane's inward bulge
    at the shortest length, - 1) and ``half_circle`` (L_min / L_f over 2/pi, - 1). The
    ``simplified_*`` fields are the paper's rapid estimate (eqs. (13)-(15)).
    """

    r: float
    L_f: float
    delta: float
    L_max: float
    L_min: float
    outer_diameter: float
    volume: float
    tensile_force: float
    compressive_force: float
    margins: dict[str, float]
    simplified_tensile_force: float
    simplified_compressive_force: float
    simplified_margins: dict[str, float]
    geometry: Geometry

    @property
    def feasible(self) -> bool:
        """Every requirement met by the starting geometry (ideal model) and the simplified model."""
        return all(m >= 0 for m in (*self.margins.values(), *self.simplified_margins.values()))


@dataclass(frozen=True)
class RapidDesign:
    """Result of :func:`rapid_design`.

    Attributes
    ----------
    r_grid, L_f_grid : the searched values [m].
    feasible : boolean grid, shape (len(r_grid), len(L_f_grid)): every margin met, simplified and
        starting geometry. simplified_feasible : with the simplified model alone (the paper's region).
    margins : per requirement, the grid of relative margins (starting geometry, ideal model).
    recommended : the recommended point, or None if nothing is feasible.
    check : :func:`check_design` of the recommendation's starting geometry (ideal model), or None.
    ruled_out_by : when nothing is feasible, the requirements that rule the design out with
        their best margin (e.g. -0.2: 20 % short); see :func:`_ruling_requirements`.
    curves : figure 10 characteristics for the recommended delta: x = L/L_f and F/(pA) per mode.
    beyond_search : what lies past the search's edge. With a recommendation: the criterion's
        quantity and the edge its best grid point sits on (the criterion has no interior optimum:
        a limit on the other dimension is missing). Without: the ruling requirements whose best
        margin is only approached as r or L_f grows or shrinks without bound.
    """

    requirements: RapidRequirements
    r_grid: np.ndarray
    L_f_grid: np.ndarray
    feasible: np.ndarray
    margins: dict[str, np.ndarray]
    recommended: RapidPoint | None
    ruled_out_by: dict[str, float]
    curves: dict[str, np.ndarray] = field(default_factory=dict)
    beyond_search: tuple[str, ...] = ()
    simplified_feasible: np.ndarray | None = None
    check: DesignCheck | None = None


def starting_geometry(r: float, L_f: float, radius_ratios=PROTOTYPE_RADIUS_RATIOS) -> Geometry:
    """The detailed geometry stage 1 hands to stage 2 for its (r, L_f) [m]: r_e = r, r_i and r_c
    from ``radius_ratios`` (r_i / r_e, r_c / r_e; the prototype's by default), L_fe = L_fc = L_f."""
    a, b = radius_ratios
    return Geometry(r_e=float(r), r_i=a * float(r), r_c=b * float(r), L_fe=float(L_f), L_fc=float(L_f))


def outer_diameter(r, L_f, x) -> np.ndarray:
    """The envelope's diameter 2 (r + sag) [m] of a membrane of connection radius ``r`` and fibre
    length ``L_f`` [m] at the reduced length ``x`` = L/L_f, where it bulges most (the shortest)."""
    return 2 * (r + membrane_sag(inverse_sinc(x), L_f))


def _finite_margins(req: RapidRequirements, r: float, L_f: float) -> dict[str, float]:
    """The margins of one (r, L_f) (:func:`evaluate_rapid_point`: the starting geometry's, and the
    simplified ones prefixed ``simplified_``), -1e3 where not finite (a stroke that does not fit):
    the optimisers need numbers."""
    ev = evaluate_rapid_point(req, r, L_f)
    m = {**ev["margins"], **{f"simplified_{k}": v for k, v in ev["simplified_margins"].items()}}
    return {k: float(v) if np.isfinite(v) else -1e3 for k, v in m.items()}


def _feasible_near(req: RapidRequirements, r: float, L_f: float, accept=None) -> RapidPoint | None:
    """The rapid point at (r, L_f), or the first a hair larger in both (strictly on the feasible side
    of the active constraints an optimiser ends on), that meets every requirement and ``accept``
    (a predicate on the point; any by default); None if none does."""
    for shrink in (0.0, 1e-9, 1e-7, 1e-5, 1e-3):
        try:
            candidate = rapid_point(req, r * (1 + shrink), L_f * (1 + shrink))
        except InvalidInputError:
            return None
        if candidate.feasible and (accept is None or accept(candidate)):
            return candidate
    return None


def evaluate_rapid_point(req: RapidRequirements, r, L_f) -> dict[str, np.ndarray]:
    """Achieved values and margins of (r, L_f) (arrays broadcast) for ``req``: the simplified
    model's (``simplified_tensile_force``, ``simplified_compressive_force``, ``simplified_margins``)
    and the starting geometry's with the ideal model (``tensile_force``, ``compressive_force``,
    ``margins``, with ``axis_clearance`` and ``half_circle``; see :class:`RapidPoint`)."""
    r, L_f = np.broadcast_arrays(np.asarray(r, dtype=float), np.asarray(L_f, dtype=float))
    delta = L_f / r
    area = np.pi * r * r
    p = req.supply_pressure
    x_max = req.max_reduced_length
    x_min = x_max - req.stroke / L_f
    usable = x_min > 0
    x_eval = np.where(usable, x_min, x_max)  # placeholder where the stroke does not fit
    F_t = np.where(usable, tension_characteristic(x_eval, delta) * p * area, -np.inf)
    if req.compression_mode == "compression_a":
        F_c = p * area
    else:
        F_c = -compression_b_characteristic(x_max, delta) * p * area
    D = np.where(usable, outer_diameter(r, L_f, x_eval), np.inf)
    L_max = x_max * L_f
    ideal = _starting_geometry_forces(req, r, L_f, np.where(usable, x_eval * L_f, L_max), L_max)
    out = {
        "simplified_tensile_force": F_t, "simplified_compressive_force": F_c, "outer_diameter": D, "L_max": L_max,
        "L_min": x_min * L_f, "delta": delta,
        "volume": np.where(usable, membrane_volume(L_max, r, L_f, 1) if np.ndim(L_max) == 0 else
                           _volume_grid(L_max, r, L_f), np.inf),
        "tensile_force": np.where(usable, ideal["tensile_force"], -np.inf),
        "compressive_force": np.where(usable, ideal["compressive_force"], -np.inf),
    }
    need_t, need_c = req.safety_factor * req.tensile_force, req.safety_factor * req.compressive_force
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        for prefix in ("simplified_", ""):
            margins = {}
            if need_t > 0:
                margins["tensile_force"] = out[f"{prefix}tensile_force"] / need_t - 1
            if need_c > 0:
                margins["compressive_force"] = out[f"{prefix}compressive_force"] / need_c - 1
            if req.max_outer_diameter is not None:
                margins["outer_diameter"] = req.max_outer_diameter / D - 1
            if req.max_length is not None:
                margins["length"] = req.max_length / L_max - 1
            out[f"{prefix}margins"] = margins
        out["margins"]["axis_clearance"] = np.where(usable, ideal["axis_clearance"], -np.inf)
        out["margins"]["half_circle"] = np.where(usable, x_eval / TWO_OVER_PI - 1, -np.inf)
    return out


def _starting_geometry_forces(req: RapidRequirements, r, L_f, L_min, L_max) -> dict[str, np.ndarray]:
    """The ideal model on the starting geometries of (r, L_f) (arrays) over the stroke [L_min,
    L_max]: the smallest tension force and push of the compression mode [N] (both monotone in L
    for a geometry with L_fe = L_fc, so the smaller of the stroke's ends) and the central
    membrane's clearance to the axis in tension, r_c / (its inward bulge at L_min) - 1 (the
    contact :func:`~bifac3_model.validity.check_validity` flags; the static modes load no other
    membrane towards a neighbour)."""
    a, b = req.radius_ratios
    g = GeometryBatch(r_e=r, r_i=a * r, r_c=b * r, L_fe=L_f, L_fc=L_f)
    p = req.supply_pressure
    ends = np.stack([L_min, L_max])
    tension = ideal_force(ends, *mode_pressures("tension", p), g)
    push = -ideal_force(ends, *mode_pressures(req.compression_mode, p), g)
    sag_c = membrane_sag(inverse_sinc(L_min / L_f), L_f)
    with np.errstate(divide="ignore"):
        clearance = g.r_c / sag_c - 1
    return {"tensile_force": tension.min(axis=0), "compressive_force": push.min(axis=0), "axis_clearance": clearance}


def _volume_grid(L_max, r, L_f):
    L_max, r, L_f = np.broadcast_arrays(L_max, r, L_f)
    out = np.empty(L_max.shape)
    flat_L, flat_r, flat_f = L_max.ravel(), r.ravel(), L_f.ravel()
    for lf in np.unique(flat_f):  # membrane_volume vectorises over L and r for one fibre length
        sel = flat_f == lf
        out.ravel()[sel] = membrane_volume(flat_L[sel], flat_r[sel], lf, 1)
    return out


def rapid_point(req: RapidRequirements, r: float, L_f: float) -> RapidPoint:
    """Everything the rapid stage reports about one (r [m], L_f [m])."""
    r = float(as_finite_array("r", r))
    L_f = float(as_finite_array("L_f", L_f))
    if r <= 0 or L_f <= 0:
        raise InvalidInputError("r" if r <= 0 else "L_f", "must be positive [m]")
    if req.stroke >= req.max_reduced_length * L_f:
        raise InvalidInputError(
            "L_f", f"= {L_f!r} m is too short for a stroke of {req.stroke!r} m below L_max = "
            f"{req.max_reduced_length} L_f: the stroke must be shorter than the working length")
    ev = evaluate_rapid_point(req, r, L_f)
    return RapidPoint(
        r=float(r), L_f=float(L_f), delta=float(ev["delta"]), L_max=float(ev["L_max"]), L_min=float(ev["L_min"]),
        outer_diameter=float(ev["outer_diameter"]), volume=float(ev["volume"]),
        tensile_force=float(ev["tensile_force"]), compressive_force=float(ev["compressive_force"]),
        margins={k: float(v) for k, v in ev["margins"].items()},
        simplified_tensile_force=float(ev["simplified_tensile_force"]),
        simplified_compressive_force=float(ev["simplified_compressive_force"]),
        simplified_margins={k: float(v) for k, v in ev["simplified_margins"].items()},
        geometry=starting_geometry(r, L_f, req.radius_ratios),
    )


_OBJECTIVE = {"smallest_diameter": "outer_diameter", "shortest": "L_max", "smallest_volume": "volume"}


def rapid_design(req: RapidRequirements, n_grid: int = 121) -> RapidDesign:
    """Feasible region and recommended (r, L_f) for ``req`` (see module notes)."""
    if not 11 <= n_grid <= 401:
        raise InvalidInputError("n_grid", f"must lie in [11, 401]; got {n_grid!r}")
    p, x_max = req.supply_pressure, req.max_reduced_length
    r_scale = np.sqrt(max(req.tensile_force, req.compressive_force) / (np.pi * p))
    # the grid is not clipped to the envelope, so that an infeasible envelope can be reported
    r_lo, r_hi = r_scale / 20, 20 * r_scale
    Lf_lo = req.stroke / (x_max - TWO_OVER_PI)  # shorter fibres cannot give the stroke with F > 0
    Lf_hi = max(30 * Lf_lo, 5 * r_hi)
    r_grid = np.geomspace(r_lo, r_hi, n_grid)
    Lf_grid = np.geomspace(Lf_lo * 1.000001, Lf_hi, n_grid)
    R, LF = np.meshgrid(r_grid, Lf_grid, indexing="ij")
    ev = evaluate_rapid_point(req, R, LF)
    margins = ev["margins"]
    simplified_feasible = np.all([m >= 0 for m in ev["simplified_margins"].values()], axis=0)
    feasible = simplified_feasible & np.all([m >= 0 for m in margins.values()], axis=0)
    key = _OBJECTIVE[req.criterion]
    objective = ev[key]

    recommended = None
    ruled_out: dict[str, float] = {}
    beyond: tuple[str, ...] = ()
    for i, j in zip(*np.unravel_index(np.argsort(np.where(feasible, objective, np.inf), axis=None)[:5],
                                      feasible.shape), strict=True):
        if not feasible[i, j]:
            break
        recommended = _refine(req, float(R[i, j]), float(LF[i, j]))
        if recommended is not None:  # else the next best grid point (its check failed on a flagged point)
            break
    if recommended is not None:
        _, (r_far, Lf_far), edge = _follow(lambda r, L_f: float(evaluate_rapid_point(req, r, L_f)[key]),
                                           lambda r, L_f: list(_finite_margins(req, r, L_f).values()),
                                           recommended.r, recommended.L_f)
        if edge:  # the criterion keeps improving past any window: no interior optimum
            beyond = ({"L_max": "length"}.get(key, key), f"r = {r_far:.4g} m", f"L_f = {Lf_far:.4g} m")
        else:  # the optimum the window found, where the grid's refinement stopped short of it
            candidate = _feasible_near(req, r_far, Lf_far, accept=_passes_check(req))
            if candidate is not None and getattr(candidate, key) < getattr(recommended, key):
                recommended = candidate
            if key == "L_max":  # many radii give the shortest length: of them, the slimmest
                recommended = _slimmest_of_length(req, recommended)
    elif not feasible.any():
        ruled_out, beyond = _ruling_requirements(margins, req, R, LF)
    check = check_design(recommended.geometry, req) if recommended is not None else None
    delta = recommended.delta if recommended else float(np.sqrt(Lf_lo * Lf_hi) / np.sqrt(r_lo * r_hi))
    return RapidDesign(req, r_grid, Lf_grid, feasible, margins, recommended, ruled_out, figure_10_curves([delta]),
                       beyond, simplified_feasible, check)


def _slimmest_of_length(req: RapidRequirements, best: RapidPoint) -> RapidPoint:
    """The smallest radius (and so outer diameter) at the fibre length of ``best``: "shortest" is
    flat in r where the length is set by the stroke alone, and without this the grid's spacing
    would pick the radius. The smallest feasible r of a scan down to best.r / 1000, bisected."""

    def ok(r):
        ev = evaluate_rapid_point(req, r, best.L_f)
        return np.all([m >= 0 for m in (*ev["margins"].values(), *ev["simplified_margins"].values())], axis=0)

    r = np.geomspace(best.r / 1e3, best.r, 400)
    feasible = ok(r)
    k = int(np.argmax(feasible))
    if not feasible[k] or k == 0 or not feasible[k:].all():  # none, or not one interval: leave it
        return best
    lo, hi = float(r[k - 1]), float(r[k])
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if ok(mid) else (mid, hi)
    candidate = _feasible_near(req, hi, best.L_f / (1 + 1e-5), accept=lambda c: c.L_max <= best.L_max * (1 + 1e-9)
                               and _passes_check(req)(c))
    return candidate if candidate is not None and candidate.outer_diameter < best.outer_diameter else best


def _passes_check(req: RapidRequirements):
    """A predicate on a :class:`RapidPoint`: its starting geometry passes :func:`check_design`
    (ideal model) for ``req`` - the acceptance of every recommendation."""
    return lambda point: check_design(point.geometry, req).passed


def explain(design: RapidDesign) -> str:
    """One sentence for the user: how much is feasible, or what rules the design out and by how much."""
    if design.recommended is not None:
        text = f"{int(design.feasible.sum())} of {design.feasible.size} grid points meet every requirement"
        if design.beyond_search:
            what, *edges = design.beyond_search
            text += (f"; the {what.replace('_', ' ')} keeps improving up to the search's edge ({', '.join(edges)}): "
                     "there is no best design without a limit on the other dimension (give an envelope)")
        return text
    req = design.requirements
    parts = []
    for name, m in sorted(design.ruled_out_by.items(), key=lambda kv: kv[1]):
        if name == "tensile_force":
            parts.append(f"the tensile force reaches at most {(1 + m) * req.tensile_force:.4g} N of the "
                         f"{req.tensile_force:.4g} N required")
        elif name == "compressive_force":
            parts.append(f"the compressive force reaches at most {max(1 + m, 0) * req.compressive_force:.4g} N of "
                         f"the {req.compressive_force:.4g} N required")
        elif name == "outer_diameter":
            parts.append(f"the outer diameter must be at least {req.max_outer_diameter / (1 + m) * 1e3:.4g} mm "
                         f"against {req.max_outer_diameter * 1e3:.4g} mm allowed" if m > -1 else
                         "no outer diameter fits the envelope")
        elif name == "length":
            parts.append(f"the length must be at least {req.max_length / (1 + m) * 1e3:.4g} mm against "
                         f"{req.max_length * 1e3:.4g} mm allowed" if m > -1 else "no length fits the envelope")
    text = "No actuator meets every requirement: " + "; ".join(parts) + "."
    if design.beyond_search:
        text += (f" ({', '.join(n.replace('_', ' ') for n in design.beyond_search)}: a limit approached as the "
                 "radius or the fibre length grows or shrinks without bound, not reached by any finite design.)")
    return text


def _ruling_requirements(margins: dict[str, np.ndarray], req: RapidRequirements | None = None, R=None,
                         LF=None) -> tuple[dict[str, float], tuple[str, ...]]:
    """Which requirements make the problem infeasible, and by how much.

    For each requirement: its best margin among the points that meet every other one, refined
    from the best grid point to the continuous optimum (:func:`_best_margin`, when ``req`` and the
    grid ``R``, ``LF`` are given: the grid's best depends on its spacing, 56.4 mm at 21 points
    against 50.7 mm). A requirement reported this way alone rules the design out. If no single
    requirement does (two or more conflict), the point closest to feasibility (largest smallest
    margin) is used and its unmet requirements are reported. Also returned: the requirements whose
    best margin is a limit approached beyond the search (:func:`_best_margin`).
    """
    clean = {k: np.where(np.isfinite(m), m, -1e9) for k, m in margins.items()}
    out, unbounded = {}, []
    for name, m in clean.items():
        others = np.all([mm >= 0 for k, mm in clean.items() if k != name], axis=0) if len(clean) > 1 \
            else np.ones(m.shape, dtype=bool)
        if others.any():
            i, j = np.unravel_index(np.argmax(np.where(others, m, -np.inf)), m.shape)
            best = float(m[i, j])
            if req is not None and best < 0:
                refined, beyond = _best_margin(req, name, float(R[i, j]), float(LF[i, j]))
                if refined > best:
                    best = refined
                    if beyond:
                        unbounded.append(name)
            if best < 0:
                out[name] = best
    if out:
        return out, tuple(n for n in unbounded if n in out)
    worst = np.min(list(clean.values()), axis=0)
    i, j = np.unravel_index(np.argmax(worst), worst.shape)
    return {name: float(m[i, j]) for name, m in clean.items() if m[i, j] < 0}, ()


WINDOW_MOVES = 8
"""Times :func:`_best_margin` moves its search window (a factor e^0.5 in r and L_f either way) to
follow an optimum that lies on the window's edge."""


def _best_margin(req: RapidRequirements, name: str, r0: float, L_f0: float) -> tuple[float, bool]:
    """(the largest margin of requirement ``name`` over (r, L_f) with every other requirement met,
    whether it lies beyond the search: still on the edge after WINDOW_MOVES moves, a limit that the
    margin approaches as r or L_f grows or shrinks without bound) from the grid point (r0, L_f0)
    (:func:`_follow`); (-inf, False) if no point meeting the others is found."""

    value, _, edge = _follow(lambda r, L_f: -_finite_margins(req, r, L_f)[name],
                             lambda r, L_f: [v for k, v in _finite_margins(req, r, L_f).items()
                                             if k not in (name, f"simplified_{name}")],
                             r0, L_f0)
    return -value, edge


def _follow(objective, constraints, r0: float, L_f0: float) -> tuple[float, tuple[float, float], bool]:
    """(the least ``objective(r, L_f)`` with every ``constraints(r, L_f)`` >= 0, where, whether it
    lies beyond the search) by SLSQP from (r0, L_f0), in a window of a factor e^0.5 either way that
    moves with an optimum on its edge, at most WINDOW_MOVES times; (inf, start, False) if no point
    meeting the constraints is found."""
    best, where, edge = np.inf, (r0, L_f0), False
    scale = abs(objective(r0, L_f0)) or 1.0  # SLSQP's tolerances are absolute: work near 1
    for _ in range(WINDOW_MOVES):
        def unpack(z, r0=r0, L_f0=L_f0):
            return np.exp(z[0]) * r0, np.exp(z[1]) * L_f0

        def met(z, unpack=unpack):
            return np.array(list(constraints(*unpack(z))) or [1.0])

        try:
            sol = minimize(lambda z, unpack=unpack: objective(*unpack(z)) / scale, [0.0, 0.0], method="SLSQP",
                           bounds=[(-0.5, 0.5), (-0.5, 0.5)], constraints=[{"type": "ineq", "fun": met}],
                           options={"ftol": 1e-12, "maxiter": 200})
        except (ValueError, FloatingPointError):  # pragma: no cover - defensive
            break
        # SLSQP often ends on "positive directional derivative" at the optimum itself: judge the point
        if not np.all(np.isfinite(sol.x)) or (met(sol.x) < -1e-9).any():
            break
        value = objective(*unpack(sol.x))
        if value >= best - 1e-12 * max(abs(best), 1.0):
            edge = False
            break
        best, where = value, unpack(sol.x)
        edge = bool(np.any(np.abs(sol.x) > 0.499))
        if not edge:
            break
        r0, L_f0 = where
    return best, where, edge


def _refine(req: RapidRequirements, r0: float, L_f0: float) -> RapidPoint | None:
    """Continuous refinement of the best grid point, accepted when its starting geometry passes
    :func:`check_design`; falls back to the grid point (or one a hair larger) if refinement fails,
    None if that does not pass either."""
    key = _OBJECTIVE[req.criterion]
    start = rapid_point(req, r0, L_f0)
    scale = getattr(start, key)

    def unpack(z):
        return np.exp(z[0]) * r0, np.exp(z[1]) * L_f0

    def objective(z):
        return float(evaluate_rapid_point(req, *unpack(z))[key]) / scale

    def constraints(z):
        return np.array(list(_finite_margins(req, *unpack(z)).values()))

    try:
        sol = minimize(objective, [0.0, 0.0], method="SLSQP", bounds=[(-0.5, 0.5), (-0.5, 0.5)],
                       constraints=[{"type": "ineq", "fun": constraints}], options={"ftol": 1e-10, "maxiter": 200})
    except (ValueError, FloatingPointError):  # pragma: no cover - defensive
        return start
    if not sol.success:
        return start
    passes = _passes_check(req)
    fallback = start if passes(start) else _feasible_near(req, r0, L_f0, accept=passes)
    if not sol.success:
        return fallback
    candidate = _feasible_near(req, *unpack(sol.x),
                               accept=lambda c: getattr(c, key) <= getattr(start, key) and passes(c))
    return fallback if candidate is None else candidate


def figure_10_curves(deltas, x=None) -> dict[str, np.ndarray]:
    """Dimensionless characteristics of figure 10: F/(pA) of eqs. (13)-(15) against x = L/L_f.

    Returns {"x": x, "delta": deltas, "tension": (n_delta, n_x), "compression_a": ...,
    "compression_b": ...}.
    """
    x = np.linspace(0.5, 0.995, 100) if x is None else as_finite_array("x", x)
    d = as_finite_array("deltas", deltas).reshape(-1, 1)
    return {
        "x": x,
        "delta": d.ravel(),
        "tension": tension_characteristic(x, d),
        "compression_a": np.full((d.size, x.size), -1.0),
        "compression_b": compression_b_characteristic(x, d),
    }


# --- detailed design (ideal model) and identified characteristics ------------------------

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
    from .geometry import one_minus_sinc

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
    from .batch_steps import ParameterBatch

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
      model and a ``supply`` (:class:`~bifac3_model.dynamics.SupplyParameters`) only, else a note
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
    from .dynamics import step_response
    from .errors import SolverError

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
