"""Mass flow through a supply port, ISO 6358, eqs. (1)-(4), in both directions.

G = rho_N C P_up psi(P_down / P_up), positive into the chamber, with the flow function::

    psi(r) = 1                                     r <= b            (sonic, eqs. 2, 4)
    psi(r) = [1 - ((r - b)/(1 - b))^2]^m           b < r <= r_lam    (subsonic, eqs. 1, 3)
    psi(r) = psi(r_lam) (1 - r)/(1 - r_lam)         r_lam < r <= 1    (laminar)

m = 0.5 is the paper's form. The laminar segment (ISO 6358-1:2013 practice) replaces the
infinite slope of the square root at r = 1 by a finite one, which keeps the supply ODE from
crawling near equilibrium; it is continuous with the subsonic branch at r_lam by
construction. The upstream temperature is taken at standard conditions, as in the paper, so
the ISO 6358 temperature factor sqrt(T_N/T_up) is 1.
"""

from __future__ import annotations

import numpy as np

from .constants import RHO_N
from .errors import InvalidInputError

DEFAULT_SUBSONIC_INDEX = 0.5
DEFAULT_LAMINAR_RATIO = 0.999


def check_flow_parameters(critical_pressure_ratio: float, subsonic_index: float, laminar_ratio: float) -> None:
    """Raise :class:`InvalidInputError` unless 0 <= b < r_lam < 1 and m > 0."""
    b, m, r_lam = critical_pressure_ratio, subsonic_index, laminar_ratio
    if not 0.0 <= b < 1.0:
        raise InvalidInputError("critical_pressure_ratio", f"must lie in [0, 1); got {b!r}")
    if not m > 0.0:
        raise InvalidInputError("subsonic_index", f"must be positive; got {m!r}")
    if not b < r_lam < 1.0:
        raise InvalidInputError("laminar_ratio", f"must lie between the critical ratio {b!r} and 1; got {r_lam!r}")


def flow_function(pressure_ratio, critical_pressure_ratio: float, subsonic_index: float = DEFAULT_SUBSONIC_INDEX,
                  laminar_ratio: float = DEFAULT_LAMINAR_RATIO) -> np.ndarray:
    """psi(r) of the module notes for a downstream/upstream ratio r in [0, 1] [-]."""
    r = np.asarray(pressure_ratio, dtype=float)
    b, m, r_lam = critical_pressure_ratio, subsonic_index, laminar_ratio
    subsonic = np.power(np.clip(1.0 - ((np.minimum(r, r_lam) - b) / (1.0 - b)) ** 2, 0.0, 1.0), m)
    psi_lam = (1.0 - ((r_lam - b) / (1.0 - b)) ** 2) ** m
    laminar = psi_lam * (1.0 - r) / (1.0 - r_lam)
    return np.where(r <= b, 1.0, np.where(r <= r_lam, subsonic, laminar))


def port_mass_flow(P_supply, P_chamber, conductance, critical_pressure_ratio: float,
                   subsonic_index: float = DEFAULT_SUBSONIC_INDEX,
                   laminar_ratio: float = DEFAULT_LAMINAR_RATIO) -> np.ndarray:
    """Mass flow into a chamber through its port, eqs. (1)-(4) [kg/s].

    Parameters
    ----------
    P_supply : absolute pressure upstream of the port, P_s [Pa].
    P_chamber : absolute chamber pressure P [Pa].
    conductance : sonic conductance C [m^3/(s Pa)].
    critical_pressure_ratio : b [-].
    """
    P_s = np.asarray(P_supply, dtype=float)
    P = np.asarray(P_chamber, dtype=float)
    filling = P_s >= P
    P_up = np.where(filling, P_s, P)
    P_down = np.where(filling, P, P_s)
    psi = flow_function(P_down / P_up, critical_pressure_ratio, subsonic_index, laminar_ratio)
    G = RHO_N * np.asarray(conductance, dtype=float) * P_up * psi
    return np.where(filling, G, -G)
