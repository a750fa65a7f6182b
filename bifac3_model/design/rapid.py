"""Rapid design (section 4, simplified model): the feasible region of (r, L_f) and the recommended point.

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

from .._kernels.lazy import lazy_function
from ..errors import InvalidInputError, as_finite_array
from ..model.characteristics import compression_b_characteristic, tension_characteristic
from ..model.forces import ideal_force
from ..model.geometry import TWO_OVER_PI, Geometry, GeometryBatch, inverse_sinc, membrane_sag
from ..model.volumes import membrane_volume
from ..modes import mode_pressures
from .detailed import DesignCheck, check_design
from .requirements import RapidRequirements, outer_diameter, starting_geometry

minimize = lazy_function("scipy.optimize", "minimize")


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
    contact :func:`~bifac3_model.model.validity.check_validity` flags; the static modes load no other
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
