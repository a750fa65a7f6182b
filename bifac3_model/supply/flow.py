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

import math
import threading

import numpy as np

from .._kernels.jit import jit, vectorize
from ..constants import GAMMA_ADIABATIC, R_AIR, RHO_N, T_N
from ..errors import InvalidInputError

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


@jit
def subsonic_psi(pressure_ratio: float, critical_pressure_ratio: float, subsonic_index: float) -> float:
    """[1 - ((r - b)/(1 - b))^2]^m, the subsonic branch of psi (eqs. 1, 3) [-]."""
    x = (pressure_ratio - critical_pressure_ratio) / (1.0 - critical_pressure_ratio)
    base = min(max(1.0 - x * x, 0.0), 1.0)
    # the paper's m = 0.5: sqrt, exact like pow and faster
    return math.sqrt(base) if subsonic_index == 0.5 else base**subsonic_index


@jit
def psi(pressure_ratio: float, critical_pressure_ratio: float, subsonic_index: float, laminar_ratio: float,
        psi_lam: float) -> float:
    """psi(r) of the module notes for one downstream/upstream ratio r in [0, 1] [-], given
    ``psi_lam`` = psi(r_lam) = subsonic_psi(r_lam, b, m) (a constant of the port, computed once
    by the callers rather than at every call).

    The one definition of the flow function: compiled, it is called element by element by
    :func:`flow_function` and :func:`port_mass_flow`, and directly by the compiled supply state
    equations (:mod:`bifac3_model.supply.effects`)."""
    r, b, r_lam = pressure_ratio, critical_pressure_ratio, laminar_ratio
    if r <= b:
        return 1.0
    if r <= r_lam:
        return subsonic_psi(r, b, subsonic_index)
    return psi_lam * (1.0 - r) / (1.0 - r_lam)


@jit
def psi_slope(pressure_ratio: float, critical_pressure_ratio: float, subsonic_index: float, laminar_ratio: float,
              psi_lam: float) -> float:
    """d psi / d r of :func:`psi` [-] (the left derivative at the branch points)."""
    r, b, m, r_lam = pressure_ratio, critical_pressure_ratio, subsonic_index, laminar_ratio
    if r <= b:
        return 0.0
    if r <= r_lam:
        x = (r - b) / (1.0 - b)
        return -2.0 * m * x / (1.0 - b) * (1.0 - x * x) ** (m - 1.0)
    return -psi_lam / (1.0 - r_lam)


@jit
def mass_flow(P_supply: float, P_chamber: float, conductance: float, critical_pressure_ratio: float,
              subsonic_index: float, laminar_ratio: float, psi_lam: float) -> float:
    """:func:`port_mass_flow` for one port (scalars, compiled; ``psi_lam`` as for :func:`psi`)
    [kg/s]."""
    b, m, r_lam = critical_pressure_ratio, subsonic_index, laminar_ratio
    if P_supply >= P_chamber:
        return RHO_N * conductance * P_supply * psi(P_chamber / P_supply, b, m, r_lam, psi_lam)
    return -(RHO_N * conductance * P_chamber * psi(P_supply / P_chamber, b, m, r_lam, psi_lam))


@jit
def laminar_gain(conductance: float, laminar_ratio: float, psi_lam: float) -> float:
    """G / (P_supply - P_chamber) in the laminar segment of psi (r > r_lam), in either direction
    [kg/(s Pa)]: rho_N C psi(r_lam) / (1 - r_lam). There the flow is linear in the pressure difference:
    filling, rho_N C P_s psi_lam (1 - P/P_s) / (1 - r_lam); venting, the same with the roles swapped."""
    return RHO_N * conductance * psi_lam / (1.0 - laminar_ratio)


@jit
def mass_flow_slope(P_supply: float, P_chamber: float, conductance: float, critical_pressure_ratio: float,
                    subsonic_index: float, laminar_ratio: float, psi_lam: float) -> float:
    """d :func:`mass_flow` / d P_supply [kg/(s Pa)]."""
    b, m, r_lam = critical_pressure_ratio, subsonic_index, laminar_ratio
    if P_supply >= P_chamber:
        r = P_chamber / P_supply
        return RHO_N * conductance * (psi(r, b, m, r_lam, psi_lam) - r * psi_slope(r, b, m, r_lam, psi_lam))
    return -RHO_N * conductance * psi_slope(P_supply / P_chamber, b, m, r_lam, psi_lam)

# the ufuncs' kernels (functions of their own, for their own cache entries)
def _subsonic_psi_element(r, b, m):
    return subsonic_psi(r, b, m)


def _psi_element(r, b, m, r_lam, psi_lam):
    return psi(r, b, m, r_lam, psi_lam)


def _mass_flow_element(P_supply, P_chamber, conductance, b, m, r_lam, psi_lam):
    return mass_flow(P_supply, P_chamber, conductance, b, m, r_lam, psi_lam)


_UFUNCS: list = []
_MAKING_UFUNCS = threading.Lock()


def _ufuncs():
    """subsonic_psi, psi and the port flow as numpy ufuncs (compiled, or loaded from the cache, at
    the first use rather than at import)."""
    if not _UFUNCS:
        with _MAKING_UFUNCS:
            if not _UFUNCS:
                _UFUNCS.extend((
                    vectorize("float64(float64, float64, float64)", _subsonic_psi_element),
                    vectorize("float64(float64, float64, float64, float64, float64)", _psi_element),
                    vectorize("float64(float64, float64, float64, float64, float64, float64, float64)",
                              _mass_flow_element)))
    return _UFUNCS


def laminar_psi(critical_pressure_ratio, subsonic_index, laminar_ratio) -> np.ndarray:
    """psi(r_lam), the height of the laminar segment [-] (broadcast over array arguments)."""
    return np.asarray(_ufuncs()[0](laminar_ratio, critical_pressure_ratio, subsonic_index))


def flow_function(pressure_ratio, critical_pressure_ratio: float, subsonic_index: float = DEFAULT_SUBSONIC_INDEX,
                  laminar_ratio: float = DEFAULT_LAMINAR_RATIO) -> np.ndarray:
    """psi(r) of the module notes for a downstream/upstream ratio r in [0, 1] [-] (:func:`psi`,
    broadcast over array arguments)."""
    b, m, r_lam = critical_pressure_ratio, subsonic_index, laminar_ratio
    return np.asarray(_ufuncs()[1](pressure_ratio, b, m, r_lam, laminar_psi(b, m, r_lam)))


def port_mass_flow(P_supply, P_chamber, conductance, critical_pressure_ratio: float,
                   subsonic_index: float = DEFAULT_SUBSONIC_INDEX,
                   laminar_ratio: float = DEFAULT_LAMINAR_RATIO) -> np.ndarray:
    """Mass flow into a chamber through its port, eqs. (1)-(4) [kg/s].

    G = rho_N C P_up psi(P_down / P_up), with P_up the larger of the two pressures, and the sign of
    P_supply - P_chamber. Broadcasts over array arguments.

    Parameters
    ----------
    P_supply : absolute pressure upstream of the port, P_s [Pa].
    P_chamber : absolute chamber pressure P [Pa].
    conductance : sonic conductance C [m^3/(s Pa)].
    critical_pressure_ratio : b [-].
    """
    b, m, r_lam = critical_pressure_ratio, subsonic_index, laminar_ratio
    return np.asarray(_ufuncs()[2](P_supply, P_chamber, conductance, b, m, r_lam, laminar_psi(b, m, r_lam)))


def _ideal_orifice_area_per_conductance() -> float:
    """A / C of the ideal orifice with the same choked flow as a port of conductance C [m^2 per
    m^3/(s Pa)]: rho_N C P_1 = A P_1 sqrt(kappa / (R T_N)) (2 / (kappa + 1))^((kappa + 1) / (2 (kappa - 1)))
    (isentropic choked flow of air, discharge coefficient 1, upstream at the reference temperature)."""
    kappa = GAMMA_ADIABATIC
    choked = (2.0 / (kappa + 1.0)) ** ((kappa + 1.0) / (2.0 * (kappa - 1.0)))
    return RHO_N / (math.sqrt(kappa / (R_AIR * T_N)) * choked)


def equivalent_orifice_diameter(conductance) -> np.ndarray:
    """Diameter [m] of the ideal orifice (isentropic, discharge coefficient 1) whose choked mass flow
    equals that of a port of sonic conductance ``conductance`` [m^3/(s Pa)]: about 5.0 mm^2 of area
    per dm^3/(s bar). A real sharp-edged orifice (discharge coefficient 0.6-0.8) must be larger by
    1/sqrt of its coefficient; the subsonic part of the characteristic (b, m) is not matched."""
    area = np.asarray(conductance, dtype=float) * _ideal_orifice_area_per_conductance()
    return np.sqrt(4.0 * area / np.pi)
