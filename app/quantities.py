"""One row per input quantity of the API: what it is with its SI unit, and the bounds a request accepts.

Keys are ``"group.field"``, the group being the library object or request the field belongs to
(``"geometry.r_e"``, ``"rapid.stroke"``). Read by:

- the API's schemas (:mod:`app.schemas`), whose ``Field(description=..., ge=..., ...)`` come from here
  (:func:`app.schemas.common.quantity_field`), so /openapi.json documents each field from this table;
- the dashboard's help (static/js/help.js), which reads those descriptions from /openapi.json;
- the command line's help, through :func:`help_text` (the description in the engineering unit the
  command line takes) and :func:`si_unit`.

Defaults are the library's (the dataclass a request mirrors), not written here. Conversion factors
are :mod:`app.units`'.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from bifac3_model.constants import P_ATM

from .units import ENGINEERING

MIN_GAUGE = -P_ATM + 1000.0
"""Lowest gauge pressure accepted: 1 kPa absolute."""
MAX_GAUGE = 1e8
"""Highest gauge pressure accepted [Pa]."""
MIN_LENGTH, MAX_LENGTH = 1e-6, 10.0
"""Range of a plate distance accepted [m]."""
MAX_SIMULATED_TIME = 5.0
"""Longest simulated time of one load simulation [s]."""


@dataclass(frozen=True)
class Quantity:
    """An input: its description (what it is, then its SI unit in brackets, as the API documents it)
    and the bounds a request accepts (``ge`` <= value <= ``le``, ``gt`` < value < ``lt``; None: open)."""

    description: str
    ge: float | None = None
    gt: float | None = None
    le: float | None = None
    lt: float | None = None

    @property
    def bounds(self) -> dict[str, float]:
        """The bounds that are set, as pydantic's ``Field`` takes them."""
        return {k: v for k in ("ge", "gt", "le", "lt") if (v := getattr(self, k)) is not None}


_LENGTH = {"ge": 1e-4, "le": 10}
_ANGLE = {"gt": -1.5707, "lt": 1.5707}
_CONDUCTANCE = {"ge": 0, "lt": 1e-3}
_DEAD_VOLUME = {"ge": 0, "lt": 1}

QUANTITIES: dict[str, Quantity] = {
    # the geometry, bifac3_model.Geometry (sections 3-5)
    "geometry.r_e": Quantity("Connection radius of the external membrane [m]", **_LENGTH),
    "geometry.r_i": Quantity("Connection radius of the intermediate membrane [m]", **_LENGTH),
    "geometry.r_c": Quantity("Connection radius of the central membrane [m]", **_LENGTH),
    "geometry.L_fe": Quantity("Fibre length of the external membrane [m]", **_LENGTH),
    "geometry.L_fc": Quantity("Fibre length of the central membrane [m]", **_LENGTH),
    # the identified parameters, bifac3_model.IdentifiedParameters, eqs. (18)-(20)
    "identified.k": Quantity("Axial stiffness of the membranes, eq. (18) [N/m]", ge=0, lt=1e9),
    "identified.c_m": Quantity("Offset of the elastic force, eq. (18) [m]", gt=-10, lt=10),
    "identified.c_e": Quantity("Angle correction of the external membrane, eq. (20) [rad]", **_ANGLE),
    "identified.c_c": Quantity("Angle correction of the central membrane, eq. (19) [rad]", **_ANGLE),
    # the supply, bifac3_model.SupplyParameters (ISO 6358 flow, eqs. (1)-(5))
    "supply.conductance_c": Quantity("Sonic conductance of the central port [m^3/(s Pa)]", **_CONDUCTANCE),
    "supply.conductance_i": Quantity("Sonic conductance of the intermediate port [m^3/(s Pa)]", **_CONDUCTANCE),
    "supply.conductance_e": Quantity("Sonic conductance of the external port [m^3/(s Pa)]", **_CONDUCTANCE),
    "supply.critical_pressure_ratio": Quantity("ISO 6358 critical pressure ratio b [-]", ge=0, lt=0.99),
    "supply.polytropic_index": Quantity("Polytropic index gamma, eq. (5) [-]", ge=1.0, le=1.4),
    "supply.subsonic_index": Quantity("ISO 6358 subsonic index m [-]", gt=0, le=5),
    "supply.laminar_ratio": Quantity("Pressure ratio above which the flow is laminar [-]", gt=0, lt=1),
    "supply.dead_volume_c": Quantity("Dead volume of the central chamber [m^3]", **_DEAD_VOLUME),
    "supply.dead_volume_i": Quantity("Dead volume of the intermediate chamber [m^3]", **_DEAD_VOLUME),
    "supply.dead_volume_e": Quantity("Dead volume of the external chamber [m^3]", **_DEAD_VOLUME),
    # stage 1's requirements, bifac3_model.design.requirements.RapidRequirements (section 4)
    "rapid.tensile_force": Quantity("Smallest tensile force over the stroke [N]", ge=0, le=1e7),
    "rapid.stroke": Quantity("Working stroke [m]", ge=1e-5, le=10),
    "rapid.compressive_force": Quantity("Smallest compressive force magnitude [N]", ge=0, le=1e7),
    "rapid.supply_pressure": Quantity("Largest supply pressure [Pa gauge]", ge=1e3, le=1e8),
    "rapid.max_outer_diameter": Quantity("Envelope: outer diameter [m]", ge=1e-4, le=100),
    "rapid.max_length": Quantity("Envelope: longest working length [m]", ge=1e-4, le=100),
    "rapid.max_reduced_length": Quantity("Longest working L/L_f [-]", gt=0.6367, lt=1),
    "rapid.safety_factor": Quantity("Forces must reach this multiple of the required [-]", ge=1, le=10),
    "rapid.response_time": Quantity(
        "Longest acceptable t99 of a supply step, tension and the compression mode, over the stroke [s]; checked "
        "at stage 3 (identified model and supply)", gt=0, le=100),
    "rapid_point.r": Quantity("Connection radius [m]", **_LENGTH),
    "rapid_point.L_f": Quantity("Fibre length [m]", **_LENGTH),
    # the load on the moving plate, bifac3_model.Load
    "load.mass": Quantity("Moving mass [kg]", ge=1e-4, le=1e6),
    "load.stiffness": Quantity("Spring rate [N/m]", ge=0, lt=1e10),
    "load.spring_length": Quantity("Free length of that spring [m]", ge=0, lt=100),
    "load.damping": Quantity("Viscous damping [N s/m]", ge=0, lt=1e8),
    "load.external_force": Quantity("External force, extending positive [N]"),
    # an isometric step (stage 3, Table 1) and a load simulation
    "step.supply_pressure": Quantity("Supply step from ambient [Pa gauge]", ge=MIN_GAUGE, le=1e7),
    "step.L": Quantity("Fixed plate distance [m]", ge=1e-6, le=10),
    "simulate.duration": Quantity("Simulated time [s]", gt=0, le=MAX_SIMULATED_TIME),
    "simulate.L0": Quantity("Initial plate distance [m]", ge=1e-6, le=10),
    "simulate.v0": Quantity("Initial dL/dt [m/s]", gt=-100, lt=100),
    # the errors of a model on a dataset, bifac3_model.identification.static_loop.diagnostics.Metrics (outputs)
    "metrics.rmse_inliers": Quantity("RMSE over the samples not flagged as outliers [N]"),
    "metrics.robust_scale": Quantity("1.4826 x the median absolute deviation of the error [N]"),
}
"""``"group.field"`` -> :class:`Quantity`."""

_UNIT = re.compile(r"\[([^\]]+)\]")


def si_unit(name: str) -> str:
    """The SI unit of quantity ``name`` (``"rapid.stroke"`` -> ``"m"``, ``"rapid.supply_pressure"`` -> ``"Pa"``;
    ``"-"`` for a ratio): the last bracket of its description that holds a unit of
    :data:`app.units.ENGINEERING`, else its last bracket (a unit the tables have no other unit for)."""
    brackets = [inside.removesuffix(" gauge") for inside in _UNIT.findall(QUANTITIES[name].description)]
    if not brackets:
        raise ValueError(f"the description of `{name}` gives no unit in brackets")
    return next((u for u in reversed(brackets) if u in ENGINEERING), brackets[-1])


def engineering_unit(name: str) -> str:
    """The unit the command line and the dashboard take quantity ``name`` in (``"rapid.stroke"`` -> ``"mm"``)."""
    si = si_unit(name)
    return ENGINEERING[si][1] if si in ENGINEERING else si


def help_text(name: str, unit: str | None = None) -> str:
    """The description of quantity ``name`` as a command-line help, in ``unit`` (by default its engineering
    unit, :func:`engineering_unit`), the first letter in lower case unless the first word is a symbol or an
    abbreviation: ``"rapid.stroke"`` -> ``"working stroke [mm]"``, ``"rapid.supply_pressure"`` ->
    ``"largest supply pressure [kPa gauge]"``, ``help_text("rapid.response_time", "ms")`` -> ``"longest
    acceptable t99 ... [ms]; ..."``."""
    text = QUANTITIES[name].description
    si = si_unit(name)
    text = re.sub(rf"\[{re.escape(si)}(?=[\] ])", f"[{unit or engineering_unit(name)}", text, count=1)
    first = text.split(" ", 1)[0]
    if first[:1].isupper() and first[1:2].islower():
        text = text[0].lower() + text[1:]
    return text
