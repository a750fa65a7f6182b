"""Design: rapid sizing and evaluation (simplified model), detailed characteristics and check (ideal or
identified model), identified characteristics."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import bifac3_model as bm
from bifac3_model.design.detailed import (
    DesignCheck,
    DetailedDesign,
    ModeCurve,
    characteristic,
    check_design,
    detailed_design,
    force_range,
    tensile_stroke,
)
from bifac3_model.design.rapid import RapidDesign, RapidPoint, figure_10_curves, rapid_design, rapid_point
from bifac3_model.design.requirements import RapidRequirements
from bifac3_model.modes import MODES

DETAILED_RANGE = (0.5, 0.995)
"""Reduced lengths L/L_f of the detailed characteristics (ideal model)."""
IDENTIFIED_RANGE = (0.5, 1.0)
"""Reduced lengths L/L_f of the identified characteristics."""
FIGURE_10_FAMILY = (0.5, 1.0, 2.0)
"""The slimness values delta of the paper's figure 10, drawn beside a design's own."""


def rapid_size(requirements: RapidRequirements, n_grid: int) -> RapidDesign:
    """The feasible (r, L_f) region and the recommended point for ``requirements``."""
    return rapid_design(requirements, n_grid=n_grid)


def rapid_evaluate(requirements: RapidRequirements, r: float, L_f: float) -> RapidPoint:
    """The margins of one (r, L_f) [m] against ``requirements``."""
    return rapid_point(requirements, r, L_f)


def figure_10_family(delta: float) -> dict:
    """Figure 10 curves: the design's slimness ``delta`` first, then the paper's family for comparison."""
    return figure_10_curves([delta] + [d for d in FIGURE_10_FAMILY if abs(d - delta) > 1e-3])


@dataclass(frozen=True)
class DetailedCharacteristics:
    """The ideal-model characteristics of a geometry: ``design`` at the first pressure (stroke, rapid
    estimate, BiFAC2), ``curves`` of each mode at every pressure (the first's first), the ``force_range``
    over all of them."""

    design: DetailedDesign
    curves: dict[str, list[ModeCurve]]
    force_range: dict


def detailed_characteristics(geometry: bm.Geometry, pressures: list[float], n_points: int) -> DetailedCharacteristics:
    """Static characteristics of the three modes at each of ``pressures`` [Pa] (ideal model, eq. 16) over
    L/L_f in DETAILED_RANGE, ``n_points`` each, with the tensile stroke against the rapid estimate."""
    x = np.linspace(*DETAILED_RANGE, n_points)
    first = detailed_design(geometry, pressures[0], x=x)
    others = {mode: [characteristic(geometry, mode, p, model="ideal", x=x) for p in pressures[1:]] for mode in MODES}
    curves = {mode: [first.curves[mode], *others[mode]] for mode in MODES}
    every = [*first.curves.values(), *(c for cs in others.values() for c in cs)]
    return DetailedCharacteristics(first, curves, force_range(every, geometry))


def detailed_check(geometry: bm.Geometry, requirements: RapidRequirements, model: str,
                   params: bm.IdentifiedParameters | None, supply: bm.SupplyParameters | None) -> DesignCheck:
    """``geometry`` against ``requirements`` over the working stroke with the ``model`` ("ideal" or
    "identified"); the prototype's identified and supply parameters where none are given."""
    return check_design(geometry, requirements, model=model,
                        params=bm.PROTOTYPE.identified if params is None else params,
                        supply=bm.PROTOTYPE.supply if supply is None else supply)


@dataclass(frozen=True)
class IdentifiedCharacteristics:
    """The identified-model characteristics: ``curves`` of each mode at every pressure, the tensile
    ``strokes`` [m] at each pressure, the ``force_range``."""

    curves: dict[str, list[ModeCurve]]
    strokes: list[float]
    force_range: dict


def identified_characteristics(geometry: bm.Geometry, params: bm.IdentifiedParameters, pressures: list[float],
                               n_points: int) -> IdentifiedCharacteristics:
    """Characteristics of the three modes at each of ``pressures`` [Pa] with the identified model (eq. 21,
    figure 15) over L/L_f in IDENTIFIED_RANGE."""
    x = np.linspace(*IDENTIFIED_RANGE, n_points)
    curves = {mode: [characteristic(geometry, mode, p, model="identified", params=params, x=x) for p in pressures]
              for mode in MODES}
    strokes = [tensile_stroke(geometry, p, model="identified", params=params) for p in pressures]
    return IdentifiedCharacteristics(curves, strokes, force_range([c for cs in curves.values() for c in cs],
                                                                  geometry, params))
