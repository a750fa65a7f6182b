"""The supply side's parameters and state, eq. (5): port conductances, critical pressure ratio,
polytropic index and dead volumes, the chambers' pressure rates and air mass.

Each chamber k in (c, i, e) obeys the polytropic continuity equation, eq. (5)::

    dP_k/dt = gamma R_G T_0 / V_k (P_k / P_0k)^((gamma-1)/gamma) G_k  -  gamma P_k / V_k dV_k/dt

with absolute pressures P, the ISO 6358 port flow G_k of :mod:`bifac3_model.supply.flow`, the
chamber volumes V_k(L) of :mod:`bifac3_model.model.volumes` (dead volumes included) and
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..constants import R_AIR, T_AMBIENT
from ..errors import (
    InvalidInputError,
    as_finite_array,
)
from ..model.volumes import DeadVolumes
from ..modes import mode_pressures
from .effects import SupplySystem
from .flow import DEFAULT_LAMINAR_RATIO, DEFAULT_SUBSONIC_INDEX, check_flow_parameters

CHAMBERS = ("c", "i", "e")



@dataclass(frozen=True)
class SupplyParameters:
    """Pneumatic parameters of the supply side (not given in the paper; see the preset).

    Parameters
    ----------
    conductance_c, conductance_i, conductance_e : sonic conductance C of each port
        [m^3/(s Pa)].
    critical_pressure_ratio : b of ISO 6358, shared by the three ports [-].
    polytropic_index : gamma of eq. (5), 1 (isothermal) to 1.4 (adiabatic) [-].
    dead_volumes : constant volumes added to each chamber [m^3].
    subsonic_index : m of ISO 6358 (0.5 reproduces eqs. (1), (3)) [-].
    laminar_ratio : pressure ratio above which the flow is laminar [-].
    """

    conductance_c: float
    conductance_i: float
    conductance_e: float
    critical_pressure_ratio: float = 0.5
    polytropic_index: float = 1.4
    dead_volumes: DeadVolumes = field(default_factory=DeadVolumes)
    subsonic_index: float = DEFAULT_SUBSONIC_INDEX
    laminar_ratio: float = DEFAULT_LAMINAR_RATIO

    def __post_init__(self) -> None:
        for name in ("conductance_c", "conductance_i", "conductance_e"):
            value = float(as_finite_array(name, getattr(self, name)))
            if value < 0:
                raise InvalidInputError(name, f"must be >= 0 m^3/(s Pa); got {value!r}")
            object.__setattr__(self, name, value)
        for name in ("critical_pressure_ratio", "polytropic_index", "subsonic_index", "laminar_ratio"):
            object.__setattr__(self, name, float(as_finite_array(name, getattr(self, name))))
        check_flow_parameters(self.critical_pressure_ratio, self.subsonic_index, self.laminar_ratio)
        if not 1.0 <= self.polytropic_index <= 1.4:
            raise InvalidInputError("polytropic_index", f"must lie in [1, 1.4] for air; got {self.polytropic_index!r}")

    @property
    def conductances(self) -> np.ndarray:
        return np.array([self.conductance_c, self.conductance_i, self.conductance_e])

    def as_dict(self) -> dict:
        return {
            "conductance_c": self.conductance_c,
            "conductance_i": self.conductance_i,
            "conductance_e": self.conductance_e,
            "critical_pressure_ratio": self.critical_pressure_ratio,
            "polytropic_index": self.polytropic_index,
            "dead_volume_c": self.dead_volumes.c,
            "dead_volume_i": self.dead_volumes.i,
            "dead_volume_e": self.dead_volumes.e,
            "subsonic_index": self.subsonic_index,
            "laminar_ratio": self.laminar_ratio,
        }


def pressure_rates(P, P_supply, V, dV_dt, supply: SupplyParameters, P_0) -> np.ndarray:
    """dP/dt of the three chambers, eq. (5) [Pa/s] (absolute pressures [Pa], volumes [m^3]): the
    supply's state equations (:class:`~bifac3_model.supply.effects.SupplySystem`) without effects."""
    return SupplySystem(supply).rates(P, P_supply, V, dV_dt, P_0)


def chamber_mass(P, V, P_0, polytropic_index: float) -> np.ndarray:
    """Air mass in a chamber [kg] whose temperature follows the polytrope from (P_0, T_0)."""
    T = T_AMBIENT * (np.asarray(P) / P_0) ** ((polytropic_index - 1.0) / polytropic_index)
    return np.asarray(P) * np.asarray(V) / (R_AIR * T)


def mode_supply_pressures(mode: str, supply_pressure: float) -> np.ndarray:
    """Gauge supply pressures (p_sc, p_si, p_se) of an operating mode [Pa]."""
    return np.array(mode_pressures(mode, supply_pressure))
