"""A design at a glance: the figures a design report shows, from the library's own functions.

:func:`design_summary` gathers, for one geometry and its requirements, what the three stages of
the procedure say about it: the requirements checked with the ideal and the identified model
(:func:`~bifac3_model.design.detailed.check_design`), the envelope (outer diameter and length), the ideal
model's tensile stroke, the smallest forces over the working stroke, and the isometric step
responses of the three modes (:func:`~bifac3_model.supply.response.step_response`, Table 1). Nothing is
computed here that another function computes: this module only chooses the operating points and
collects the answers, with every validity warning and a note for whatever could not be computed.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from ..errors import Bifac3Error, InvalidInputError, as_finite_array
from ..model.geometry import Geometry
from ..model.parameters import IdentifiedParameters
from ..model.validity import ValidityWarning
from ..modes import MODES
from ..presets import PROTOTYPE, TABLE_1_SUPPLY_PRESSURE
from ..supply.parameters import SupplyParameters
from ..supply.response import StepResponse, step_response
from .detailed import DesignCheck, check_design, stroke_ends, tensile_stroke
from .requirements import RapidRequirements, outer_diameter

DEFAULT_STEP_REDUCED_LENGTH = 0.88
"""L / L_f of the step responses of a design without requirements [-]: the middle length of
Table 1 (0.84, 0.88, 0.92), the dashboard's default."""
DEFAULT_STEP_PRESSURE = TABLE_1_SUPPLY_PRESSURE
"""Supply step of a design without requirements [Pa gauge]: Table 1's 75 kPa."""
STEP_SAMPLES = 601
"""Samples of each step response kept for a plot (t99 is found on the solver's finer grid)."""
STROKE_PRESSURE = 1e5
"""Pressure at which the ideal tensile stroke is evaluated without requirements [Pa]: the ideal
force is proportional to p, so its stroke does not depend on it."""


@dataclass(frozen=True)
class Envelope:
    """outer_diameter : 2 (r_e + the external membrane's bulge) at the shortest working length
    ``L_min`` [m]; length : the longest working plate distance L_max [m]."""

    outer_diameter: float
    length: float
    L_min: float


@dataclass(frozen=True)
class Forces:
    """Smallest tension force and smallest push (magnitude) of ``compression_mode`` over the
    working stroke at ``pressure`` [Pa gauge], ideal model [N]."""

    pressure: float
    min_tensile: float
    min_compressive: float
    compression_mode: str


@dataclass(frozen=True)
class Steps:
    """Isometric step responses from ambient to ``pressure`` [Pa gauge] at the plate distance ``L``
    [m], per mode; None for a mode whose step could not be computed (see the summary's notes)."""

    pressure: float
    L: float
    responses: dict[str, StepResponse | None]


@dataclass(frozen=True)
class DesignSummary:
    """Result of :func:`design_summary`.

    Attributes
    ----------
    geometry, requirements : what was summarised (requirements None: none given).
    params, supply : the identified parameters and supply used (the prototype's where not given).
    check, check_identified : the requirements checked over the working stroke, ideal and
        identified model (None without requirements, or when the check could not be computed).
    envelope : the envelope over the working stroke (None when the stroke does not fit).
    stroke : the ideal model's tensile stroke [m].
    forces : the smallest forces over the working stroke (None without requirements).
    steps : the step responses of the three modes.
    warnings : every validity warning of the checks and of the steps; ``warning_sources`` says
        where each comes from ("check, ideal model", "step, tension"...).
    notes : what was not computed, or taken by default, and why.
    """

    geometry: Geometry
    requirements: RapidRequirements | None
    params: IdentifiedParameters
    supply: SupplyParameters
    check: DesignCheck | None
    check_identified: DesignCheck | None
    envelope: Envelope | None
    stroke: float
    forces: Forces | None
    steps: Steps
    warnings: tuple[ValidityWarning, ...]
    warning_sources: tuple[str, ...]
    notes: tuple[str, ...]


def design_summary(geometry: Geometry, requirements: RapidRequirements | None = None, *,
                   params: IdentifiedParameters | None = None, supply: SupplyParameters | None = None,
                   effects=(), supply_effects=(), step_pressure: float | None = None,
                   step_reduced_length: float | None = None, n_samples: int = STEP_SAMPLES) -> DesignSummary:
    """Everything a design report shows about ``geometry`` with ``requirements``.

    Parameters
    ----------
    geometry : the detailed geometry [m].
    requirements : what the application needs; None for none (no check, no forces).
    params, supply : identified parameters and supply of the identified model; the prototype's
        when None (a note says so).
    effects, supply_effects : effects added to the identified model and to its supply
        (:mod:`bifac3_model.model.effects`, :mod:`bifac3_model.supply.effects`), in the step responses.
    step_pressure : supply step [Pa gauge] when there are no requirements (they give theirs);
        75 kPa (Table 1) when None.
    step_reduced_length : L / L_f of the steps when there are no requirements (they put the steps
        in the middle of their working stroke); 0.88 when None.
    n_samples : samples of each step response returned.

    Notes
    -----
    The checks are those of :func:`~bifac3_model.design.detailed.check_design` (the identified one with
    ``params`` and ``supply``; its response time is the longest t99 of tension and the
    compression mode at the stroke's ends, without ``effects`` and ``supply_effects``, which it
    does not model). The forces are the achieved values of the ideal check, the envelope the
    outer diameter (:func:`~bifac3_model.design.requirements.outer_diameter`) at the shortest working length.
    """
    notes: list[str] = []
    if params is None:
        params = PROTOTYPE.identified
        notes.append("identified parameters: the prototype's (the design gives none)")
    if supply is None:
        supply = PROTOTYPE.supply
        notes.append("supply: the prototype's (the design gives none)")
    req = requirements
    warnings: list[tuple[str, ValidityWarning]] = []

    check = check_identified = forces = None
    if req is None:
        notes.append("check, check_identified, forces: not computed, the design has no requirements")
    else:
        check = _checked("check", notes, check_design, geometry, req)
        check_identified = _checked("check_identified", notes, check_design, geometry, req, model="identified",
                                    params=params, supply=supply)
        if (effects or supply_effects) and check_identified is not None and req.response_time is not None:
            notes.append("check_identified: its response time is computed without the design's effects and "
                         "supply effects (the step responses below have them)")
        for source, c in (("check, ideal model", check), ("check, identified model", check_identified)):
            warnings += [(source, w) for w in (c.warnings if c is not None else ())]
        forces = _forces(geometry, req, notes)

    L_min, L_max = stroke_ends(geometry, req)
    envelope = None
    if L_min > 0:
        D = float(outer_diameter(geometry.r_e, geometry.L_fe, L_min / geometry.L_fe))
        envelope = Envelope(outer_diameter=D, length=float(L_max), L_min=float(L_min))
    else:
        notes.append(f"envelope: not computed, the stroke ({req.stroke:.6g} m) is longer than the longest working "
                     f"length ({L_max:.6g} m)")
    if req is None:
        notes.append("envelope: over the working range of the geometry (no requirements give a stroke)")
    stroke = tensile_stroke(geometry, req.supply_pressure if req else STROKE_PRESSURE, model="ideal")

    steps = _steps(geometry, req, params, supply, effects, supply_effects, step_pressure, step_reduced_length,
                   (L_min, L_max), n_samples, notes)
    for mode, r in steps.responses.items():
        warnings += [(f"step, {mode}", w) for w in (r.warnings if r is not None else ())]
    return DesignSummary(geometry=geometry, requirements=req, params=params, supply=supply, check=check,
                         check_identified=check_identified, envelope=envelope, stroke=stroke, forces=forces,
                         steps=steps, warnings=tuple(w for _, w in warnings),
                         warning_sources=tuple(s for s, _ in warnings), notes=tuple(notes))


def _checked(name: str, notes: list, func, *args, **kwargs):
    """``func(*args, **kwargs)``, or None with a note saying why it failed."""
    try:
        return func(*args, **kwargs)
    except Bifac3Error as exc:
        notes.append(f"{name}: not computed ({exc})")
        return None


def _forces(geometry: Geometry, req: RapidRequirements, notes: list) -> Forces | None:
    """The smallest forces over the working stroke: the achieved values of the ideal check, asked
    for both forces (a requirement of zero has no criterion, but the report shows the force)."""
    probe = replace(req, tensile_force=req.tensile_force or 1.0, compressive_force=req.compressive_force or 1.0,
                    max_outer_diameter=None, max_length=None, response_time=None)
    c = _checked("forces", notes, check_design, geometry, probe)
    achieved = {k.name: k.achieved for k in (c.criteria if c is not None else ())}
    if "tensile_force" not in achieved:
        if c is not None:
            notes.append("forces: not computed, the stroke does not fit in the geometry")
        return None
    return Forces(pressure=req.supply_pressure, min_tensile=achieved["tensile_force"],
                  min_compressive=achieved["compressive_force"], compression_mode=req.compression_mode)


def _steps(geometry, req, params, supply, effects, supply_effects, step_pressure, step_reduced_length, ends,
           n_samples, notes) -> Steps:
    if req is not None:
        pressure, L = req.supply_pressure, 0.5 * (ends[0] + ends[1])
    else:
        pressure = DEFAULT_STEP_PRESSURE if step_pressure is None else float(as_finite_array("step_pressure",
                                                                                            step_pressure))
        x = DEFAULT_STEP_REDUCED_LENGTH if step_reduced_length is None else float(
            as_finite_array("step_reduced_length", step_reduced_length))
        if not 0 < x <= 1:
            raise InvalidInputError("step_reduced_length", f"must lie in (0, 1]; got {x!r}")
        L = x * geometry.L_f
    responses: dict[str, StepResponse | None] = {}
    for mode in MODES:
        try:
            responses[mode] = step_response(geometry, params, supply, mode=mode, supply_pressure=pressure, L=L,
                                            n_samples=n_samples, effects=effects, supply_effects=supply_effects)
        except Bifac3Error as exc:
            notes.append(f"steps: the {mode} step at {pressure:.6g} Pa, L = {L:.6g} m gave no t99 ({exc})")
            responses[mode] = None
    return Steps(pressure=float(pressure), L=float(L), responses=responses)
