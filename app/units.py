"""Engineering units at the edge: the one table of conversions to SI.

Used by the CSV importer and the command line, and served to the dashboard
(GET /api/v1/units), so that every conversion factor lives here only.
"""

from __future__ import annotations

import re
from collections.abc import Iterable

from bifac3_model.constants import P_ATM

UNITS: dict[str, dict[str, float]] = {
    "time": {"s": 1.0, "ms": 1e-3},
    "length": {"m": 1.0, "mm": 1e-3},
    "pressure": {"Pa": 1.0, "kPa": 1e3, "bar": 1e5, "MPa": 1e6, "psi": 6894.757293168361},
    "force": {"N": 1.0, "kN": 1e3, "lbf": 4.4482216152605},
    "angle": {"rad": 1.0, "deg": 0.017453292519943295},
    "stiffness": {"N/m": 1.0, "N/mm": 1e3},
    "cubic_stiffness": {"N/m^3": 1.0, "N/mm^3": 1e9},
    "pressure_stiffness": {"N/(m Pa)": 1.0, "N/(mm kPa)": 1.0},
    "volume": {"m^3": 1.0, "cm^3": 1e-6},
    "conductance": {"m^3/(s Pa)": 1.0, "dm^3/(s bar)": 1e-8},
    "flow_resistance": {"Pa s/kg": 1.0, "kPa s/g": 1e6},
    "mass": {"kg": 1.0},
    "damping": {"N s/m": 1.0},
    "force_per_pressure": {"N/Pa": 1.0, "N/kPa": 1e-3},
    "compliance": {"1/Pa": 1.0, "1/MPa": 1e-6},
    "force_rate": {"N/s": 1.0},
    "velocity": {"m/s": 1.0, "mm/s": 1e-3},
    "relative_rate": {"1/s": 1.0, "1/h": 1.0 / 3600.0},
    "ratio": {"-": 1.0},
}
"""quantity -> unit -> factor to SI (value_SI = value * factor). Pressures are gauge."""

ENGINEERING_UNITS: dict[str, str] = {
    "time": "s",
    "length": "mm",
    "pressure": "kPa",
    "force": "N",
    "angle": "deg",
    "stiffness": "N/mm",
    "cubic_stiffness": "N/mm^3",
    "pressure_stiffness": "N/(mm kPa)",
    "volume": "cm^3",
    "conductance": "dm^3/(s bar)",
    "flow_resistance": "kPa s/g",
    "mass": "kg",
    "damping": "N s/m",
    "force_per_pressure": "N/kPa",
    "compliance": "1/MPa",
    "force_rate": "N/s",
    "velocity": "m/s",
    "relative_rate": "1/h",
    "ratio": "-",
}
"""quantity -> the unit of :data:`UNITS` a mechanical engineer types and reads."""

SI_UNITS: dict[str, str] = {quantity: next(iter(units)) for quantity, units in UNITS.items()}
"""quantity -> its SI unit: the first of its units in :data:`UNITS`, whose factor is 1."""

ENGINEERING: dict[str, tuple[str, str]] = {SI_UNITS[q]: (q, unit) for q, unit in ENGINEERING_UNITS.items()}
"""SI unit -> (quantity, the unit a mechanical engineer types and reads): what the command line uses."""

ATMOSPHERE = P_ATM


def to_si(value: float, quantity: str, unit: str) -> float:
    return value * UNITS[quantity][unit]


def from_si(value: float, quantity: str, unit: str) -> float:
    return value / UNITS[quantity][unit]


def engineering(si_unit: str) -> tuple[str, float]:
    """The engineering unit for values in ``si_unit`` and its factor to SI (value_SI = value * factor)."""
    quantity, unit = ENGINEERING[si_unit]
    return unit, UNITS[quantity][unit]


def split_unit(name: str, names: Iterable[str]) -> tuple[str, str | None] | None:
    """Split a name with a unit suffix, ``p_c_kPa`` -> ``("p_c", "kPa")``, ``r_e_mm`` -> ``("r_e", "mm")``.

    ``names`` are the known bare names; a bare name gives ``(name, None)``; a name that neither is
    nor starts with a known name followed by ``_`` gives None. The unit is not checked here (look it
    up in :data:`UNITS`). The longest matching name wins, so ``p_c`` is never read as ``p`` + ``c_...``.
    """
    names = sorted(names, key=len, reverse=True)
    if name in names:
        return name, None
    for base in names:
        if name.startswith(base + "_") and len(name) > len(base) + 1:
            return base, name[len(base) + 1:]
    return None



_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_SI_IN_TEXT = re.compile(
    rf"(?<![\w.])({_NUMBER}(?:(?:, | and | to ){_NUMBER})*) "
    rf"({'|'.join(re.escape(u) for u in sorted(ENGINEERING, key=len, reverse=True) if u not in ('-', 's', 'N'))})"
    r"(?![\w^/(])")


def engineering_text(text: str) -> str:
    """``text`` (a library message, SI throughout) with each quantity written as a number, or a list of
    numbers joined by ", ", " and " or " to ", followed by an SI unit of ENGINEERING, in the engineering
    unit instead: "L = 0.2 m exceeds L_f = 0.0856 m" -> "L = 200 mm exceeds L_f = 85.6 mm"."""
    def convert(match: re.Match) -> str:
        numbers, si_unit = match.group(1), match.group(2)
        unit, factor = engineering(si_unit)
        return re.sub(_NUMBER, lambda m: f"{float(m.group(0)) / factor:.4g}", numbers) + " " + unit

    return _SI_IN_TEXT.sub(convert, text)
