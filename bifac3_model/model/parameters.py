"""The identified model's corrective parameters (eqs. 18-20) and checked operating points (L, p_c, p_i, p_e).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import (
    InvalidInputError,
    as_finite_array,
    as_finite_float,
    as_gauge_pressure,
)
from .geometry import Geometry, SimplifiedGeometry, _check_length_domain

AnyGeometry = Geometry | SimplifiedGeometry


@dataclass(frozen=True)
class IdentifiedParameters:
    """Corrective parameters of the identified model, eqs. (18)-(20).

    Parameters
    ----------
    k : float
        Axial stiffness of the set of three membranes [N/m], >= 0.
    c_m : float
        Offset of the elastic force, eq. (18): F_k = k (L - L_f + c_m) [m].
    c_e, c_c : float
        Mean errors of the connection angle of the external and central membranes,
        eqs. (19)-(20) [rad]; phi + c must stay positive.
    """

    k: float
    c_m: float
    c_e: float
    c_c: float

    def __post_init__(self) -> None:
        for name in ("k", "c_m", "c_e", "c_c"):
            object.__setattr__(self, name, as_finite_float(name, getattr(self, name)))
        if self.k < 0:
            raise InvalidInputError("k", f"must be >= 0 (a membrane stiffness); got {self.k!r} N/m")
        for name in ("c_e", "c_c"):
            value = getattr(self, name)
            if not -np.pi / 2 < value < np.pi / 2:
                raise InvalidInputError(
                    name, f"= {value!r} rad is not a plausible angle correction (|c| < pi/2)"
                )

    def as_dict(self) -> dict[str, float]:
        return {"k": self.k, "c_m": self.c_m, "c_e": self.c_e, "c_c": self.c_c}


NO_CORRECTION = IdentifiedParameters(k=0.0, c_m=0.0, c_e=0.0, c_c=0.0)
"""The identified model with these parameters is the ideal model."""


@dataclass(frozen=True)
class OperatingPoints:
    """Validated, broadcast operating points (L [m], p_c, p_i, p_e [Pa gauge])."""

    L: np.ndarray
    p_c: np.ndarray
    p_i: np.ndarray
    p_e: np.ndarray


def operating_points(L, p_c, p_i, p_e, geometry: AnyGeometry) -> OperatingPoints:
    """Validate and broadcast the four operating-point arrays against ``geometry``."""
    L = as_finite_array("L", L)
    pressures = {n: as_gauge_pressure(n, v) for n, v in (("p_c", p_c), ("p_i", p_i), ("p_e", p_e))}
    try:
        L, pc, pi_, pe = np.broadcast_arrays(L, *pressures.values())
    except ValueError:
        shapes = ", ".join(f"`{n}` {np.shape(v)}" for n, v in (("L", L), *pressures.items()))
        raise InvalidInputError("L", f"and the pressures have shapes that do not broadcast: {shapes}") from None
    _check_length_domain(L, geometry.L_f, "L")
    return OperatingPoints(L, pc, pi_, pe)


@dataclass(frozen=True)
class ParameterBatch:
    """The identified parameters of many designs (arrays broadcast together; rules of
    :class:`~bifac3_model.model.parameters.IdentifiedParameters` elementwise)."""

    k: np.ndarray
    c_m: np.ndarray
    c_e: np.ndarray
    c_c: np.ndarray

    def __post_init__(self) -> None:
        names = ("k", "c_m", "c_e", "c_c")
        arrays = np.broadcast_arrays(*(as_finite_array(n, getattr(self, n)) for n in names))
        for name, value in zip(names, arrays, strict=True):
            object.__setattr__(self, name, value)
        if (self.k < 0).any():
            raise InvalidInputError("k", "must be >= 0 (a membrane stiffness) for every design")
        for name in ("c_e", "c_c"):
            if (np.abs(getattr(self, name)) >= np.pi / 2).any():
                raise InvalidInputError(name, "must lie within +-pi/2 rad for every design")
