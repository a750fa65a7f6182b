"""Dimensionless static characteristics of the simplified and ideal models, eqs. (13)-(15) and (17): the
curves of figures 10 and 11.
"""

from __future__ import annotations

import numpy as np

from ..errors import (
    InvalidInputError,
    ModelDomainError,
    as_finite_array,
    first_index,
)
from .forces import cos_over_angle
from .geometry import inverse_sinc

# --- dimensionless static characteristics, eqs. (13)-(15) and (17) ------------------------


def _reduced_length(x, argument: str = "x") -> np.ndarray:
    x = as_finite_array(argument, x)
    bad = (x <= 0) | (x >= 1)
    if bad.any():
        raise ModelDomainError(
            argument,
            f"= {x[bad].flat[0]!r}{first_index(bad)}: the reduced length L/L_f must lie in (0, 1) "
            "(the dimensionless characteristics are unbounded at L = L_f)",
        )
    return x


def tension_characteristic(x, delta) -> np.ndarray:
    """F/(pA) in tension mode (p_e = p_i = p, p_c = 0), eq. (13): 2 delta cos(phi)/phi [-].

    ``x`` is L/L_f in (0, 1), ``delta`` = L_f/r the slimness ratio.
    """
    phi = inverse_sinc(_reduced_length(x))
    return 2.0 * np.asarray(delta, dtype=float) * cos_over_angle(phi)


def compression_a_characteristic(x, delta=1.0) -> np.ndarray:
    """F/(pA) in compression A mode (p_c = p_i = p, p_e = 0), eq. (14): -1 [-]."""
    x = _reduced_length(x)
    return np.broadcast_to(-1.0, np.broadcast(x, np.asarray(delta)).shape).copy()


def compression_b_characteristic(x, delta) -> np.ndarray:
    """F/(pA) in compression B mode (p_c = p_i = p_e = p), eq. (15): delta cos(phi)/phi - 1 [-]."""
    phi = inverse_sinc(_reduced_length(x))
    return np.asarray(delta, dtype=float) * cos_over_angle(phi) - 1.0


def ideal_tension_characteristic(x, delta, dr_over_r) -> np.ndarray:
    """F/(pA) of the ideal model in tension mode, eq. (17) [-].

    (2 - dr/r) (delta cos(phi)/phi - dr/r), with L_fe = L_fc = L_f, r_e = r,
    dr = r_e - r_c, 0 <= dr/r <= 1 (figure 11).
    """
    phi = inverse_sinc(_reduced_length(x))
    d = as_finite_array("dr_over_r", dr_over_r)
    if ((d < 0) | (d > 1)).any():
        raise InvalidInputError("dr_over_r", "must lie in [0, 1] (0 <= r_c <= r_e)")
    return (2.0 - d) * (np.asarray(delta, dtype=float) * cos_over_angle(phi) - d)
