"""A stored design read again and summarised: its inputs validated anew (a design stored by an earlier
version may no longer pass), then :func:`bifac3_model.design.summary.design_summary`."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from pydantic import TypeAdapter, ValidationError

import bifac3_model as bm
from bifac3_model.design.requirements import RapidRequirements
from bifac3_model.design.summary import DesignSummary, design_summary

from ..schemas import MIN_GAUGE, DesignContent, SupplyEffects, build_effects, build_supply_effects

_STATE = ("results", "state")
"""Where the dashboard keeps its state in a design's content (``results.state``)."""


class DesignInputError(bm.InvalidInputError):
    """An input of a stored design that does not validate (any more); ``loc`` is its path in the
    design, e.g. ``("content", "detailed", "geometry", "r_c")``."""

    def __init__(self, loc: tuple, reason: str):
        self.loc = tuple(loc)
        super().__init__(".".join(str(x) for x in self.loc), reason)


@dataclass(frozen=True)
class DesignInputs:
    """A stored design read for its summary: the validated content and the library's objects."""

    content: DesignContent
    geometry: bm.Geometry
    geometry_source: str
    requirements: RapidRequirements | None
    library_inputs: dict[str, Any]


def read_design(design: dict) -> DesignInputs:
    """The inputs of a stored design (``Store.get_design``'s dict); DesignInputError naming the
    field when one does not validate or there is no geometry."""
    try:
        content = DesignContent.model_validate(design["content"])
    except ValidationError as exc:
        raise _input_error(("content",), exc) from None
    actuator = content.identified
    preset = bm.PRESETS[actuator.preset] if actuator is not None and actuator.preset else None
    if content.detailed is not None:
        geometry, source = content.detailed.geometry.build(), "content.detailed"
    elif actuator is not None and actuator.geometry is not None:
        geometry, source = actuator.geometry.build(), "content.identified"
    elif preset is not None:
        geometry, source = preset.geometry, f"the preset {preset.name!r} (content.identified.preset)"
    else:
        raise DesignInputError(("content", "detailed"), "is missing and so is a geometry in `content.identified` "
                                                        "(nor a preset): the design has no geometry to report on")
    params = actuator.identified.build() if actuator is not None and actuator.identified else None
    supply = actuator.supply.build() if actuator is not None and actuator.supply else None
    if preset is not None:  # explicit parts override the preset's, as in ActuatorIn.parts
        params = preset.identified if params is None else params
        supply = preset.supply if supply is None else supply
    inputs = {
        "params": params,  # None: the prototype's, and the summary says so
        "supply": supply,
        "effects": build_effects(actuator.effects) if actuator is not None else (),
        "supply_effects": _saved_supply_effects(content.results),
        "step_pressure": _saved_number(content.results, ("identified", "step_pressure"), MIN_GAUGE, 1e7, "Pa"),
        "step_reduced_length": _saved_number(content.results, ("identified", "step_x"), 0.0, 1.0, "-"),
    }
    return DesignInputs(content, geometry, source, content.rapid.build() if content.rapid else None, inputs)


def _input_error(prefix: tuple, exc: ValidationError) -> DesignInputError:
    e = exc.errors(include_url=False)[0]
    return DesignInputError((*prefix, *e["loc"]), str(e["msg"]).removeprefix("Value error, "))


def _saved(results: dict, path: tuple):
    """The value at ``results.state.<path>``, None where any level is missing or not an object."""
    value: Any = results
    for key in (*_STATE[1:], *path):
        if not isinstance(value, dict):
            return None
        value = value.get(key)
    return value


def _saved_number(results: dict, path: tuple, low: float, high: float, unit: str) -> float | None:
    value = _saved(results, path)
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float) or not (math.isfinite(value)
                                                                             and low < value <= high):
        raise DesignInputError(("content", *_STATE, *path), f"must be a number in ({low:g}, {high:g}] {unit}; "
                                                            f"got {value!r}")
    return float(value)


def _saved_supply_effects(results: dict) -> tuple:
    """The supply effects the supply loop found, as the dashboard keeps them
    (``results.state.supplyModel.supply_effects``)."""
    path = ("supplyModel", "supply_effects")
    value = _saved(results, path)
    if value is None:
        return ()
    try:
        return build_supply_effects(TypeAdapter(SupplyEffects).validate_python(value))
    except ValidationError as exc:
        raise _input_error(("content", *_STATE, *path), exc) from None


def summarise(design: dict) -> tuple[DesignInputs, DesignSummary]:
    """The stored ``design`` read and summarised (:func:`bifac3_model.design.summary.design_summary`)."""
    inputs = read_design(design)
    return inputs, design_summary(inputs.geometry, inputs.requirements, **inputs.library_inputs)
