"""Engineering units at the edge: the one table of conversions to SI.

Used by the CSV importer and the command line, and served to the dashboard
(GET /api/v1/units), so that every conversion factor lives here only.
"""

from __future__ import annotations

from bifac3_model.constants import P_ATM

UNITS: dict[str, dict[str, float]] = {
    "time": {"s": 1.0, "ms": 1e-3},
    "length": {"m": 1.0, "mm": 1e-3},
    "pressure": {"Pa": 1.0, "kPa": 1e3, "bar": 1e5, "MPa": 1e6, "psi": 6894.757293168361},
    "force": {"N": 1.0, "kN": 1e3, "lbf": 4.4482216152605},
    "angle": {"rad": 1.0, "deg": 0.017453292519943295},
    "stiffness": {"N/m": 1.0, "N/mm": 1e3},
    "volume": {"m^3": 1.0, "cm^3": 1e-6},
    "conductance": {"m^3/(s Pa)": 1.0, "dm^3/(s bar)": 1e-8},
    "mass": {"kg": 1.0},
    "damping": {"N s/m": 1.0},
}
"""quantity -> unit -> factor to SI (value_SI = value * factor). Pressures are gauge."""

ATMOSPHERE = P_ATM


def to_si(value: float, quantity: str, unit: str) -> float:
    return value * UNITS[quantity][unit]


def from_si(value: float, quantity: str, unit: str) -> float:
    return value / UNITS[quantity][unit]
