"""What a design must do, and the shapes stage 1 hands on: the rapid-design requirements, the
starting geometry of a point (r, L_f) and its outer diameter.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InvalidInputError, as_finite_array
from ..model.geometry import TWO_OVER_PI, Geometry, inverse_sinc, membrane_sag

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


def starting_geometry(r: float, L_f: float, radius_ratios=PROTOTYPE_RADIUS_RATIOS) -> Geometry:
    """The detailed geometry stage 1 hands to stage 2 for its (r, L_f) [m]: r_e = r, r_i and r_c
    from ``radius_ratios`` (r_i / r_e, r_c / r_e; the prototype's by default), L_fe = L_fc = L_f."""
    a, b = radius_ratios
    return Geometry(r_e=float(r), r_i=a * float(r), r_c=b * float(r), L_fe=float(L_f), L_fc=float(L_f))


def outer_diameter(r, L_f, x) -> np.ndarray:
    """The envelope's diameter 2 (r + sag) [m] of a membrane of connection radius ``r`` and fibre
    length ``L_f`` [m] at the reduced length ``x`` = L/L_f, where it bulges most (the shortest)."""
    return 2 * (r + membrane_sag(inverse_sinc(x), L_f))
