"""Presets: the paper's prototype (section 6) with supply parameters identified from Table 1."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .identification.supply_times import ResponseTime
from .model.geometry import Geometry
from .model.parameters import IdentifiedParameters
from .model.volumes import DeadVolumes
from .supply.parameters import SupplyParameters

TABLE_1 = (
    # (mode, L/L_f, t99 [s]) - response to a 75 kPa supply step, section 7: the paper's simulations of
    # the prototype (its identified model), not measurements
    ("tension", 0.84, 0.060), ("tension", 0.88, 0.056), ("tension", 0.92, 0.050),
    ("compression_a", 0.84, 0.043), ("compression_a", 0.88, 0.042), ("compression_a", 0.92, 0.041),
    ("compression_b", 0.84, 0.061), ("compression_b", 0.88, 0.057), ("compression_b", 0.92, 0.051),
)
TABLE_1_SUPPLY_PRESSURE = 75e3
"""Supply step of Table 1 [Pa gauge]."""


@dataclass(frozen=True)
class Preset:
    """A complete actuator: geometry, identified force parameters and supply parameters."""

    name: str
    description: str
    geometry: Geometry
    identified: IdentifiedParameters
    supply: SupplyParameters


PROTOTYPE_GEOMETRY = Geometry(r_e=0.0658, r_i=0.0601, r_c=0.0501, L_fe=0.0856, L_fc=0.0856)
PROTOTYPE_IDENTIFIED = IdentifiedParameters(k=7800.0, c_m=0.005, c_e=np.radians(6.5), c_c=np.radians(13.0))

# Identified once from the nine cells of Table 1 by PROTOTYPE_SUPPLY_FIT below
# (fit_supply_to_response_times with b = 0.5 and gamma = 1.4 held fixed, trend weight 3);
# the fitted values are rounded to three significant digits. See docs/model.md, "How the supply
# parameters were identified".
PROTOTYPE_SUPPLY_FIT = {"fixed": {"critical_pressure_ratio": 0.5, "polytropic_index": 1.4}, "trend_weight": 3.0}
PROTOTYPE_SUPPLY = SupplyParameters(
    conductance_c=3.86e-8,
    conductance_i=3.83e-8,
    conductance_e=3.32e-8,
    critical_pressure_ratio=0.5,
    polytropic_index=1.4,
    subsonic_index=0.2,
    dead_volumes=DeadVolumes(c=8.09e-6, i=2.98e-6, e=1.99e-8),
)

PROTOTYPE = Preset(
    name="prototype",
    description="BiFAC3 prototype of the paper (section 6), supply identified from Table 1",
    geometry=PROTOTYPE_GEOMETRY,
    identified=PROTOTYPE_IDENTIFIED,
    supply=PROTOTYPE_SUPPLY,
)

PRESETS = {PROTOTYPE.name: PROTOTYPE}


def table_1_tests(geometry: Geometry = PROTOTYPE_GEOMETRY) -> list[ResponseTime]:
    """Table 1 as a list of :class:`ResponseTime` for ``geometry``'s fibre length."""
    return [ResponseTime(mode, TABLE_1_SUPPLY_PRESSURE, x * geometry.L_f, t) for mode, x, t in TABLE_1]
