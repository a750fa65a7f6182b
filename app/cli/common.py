"""What every command shares: the error a bad input is (:class:`CliError`, named by the option the user
typed), the values typed on the command line (numbers, ports, JSON geometries), the actuator of
``--preset`` and ``--geometry``, notes, the printed result, the progress bar."""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from pathlib import Path

from pydantic import ValidationError

import bifac3_model as bm

from ..schemas import GeometryIn
from ..units import ENGINEERING, UNITS, engineering, split_unit

MM, KPA = UNITS["length"]["mm"], UNITS["pressure"]["kPa"]


DEFAULT_PRESET = "prototype"
GEOMETRY_KEYS = tuple(GeometryIn.model_fields)
IDENTIFIED_SI_UNITS = {"k": "N/m", "c_m": "m", "c_e": "rad", "c_c": "rad"}
"""SI units of the identified parameters, eqs. (18)-(20); shown in their engineering units."""
SYNTH_DIGITS = 7
"""Significant digits of the values ``bifac3 synth`` writes: far below the sensor noise."""
MAX_PORT = 65535
DATABASE_VARIABLE = "BIFAC3_DATABASE"
NEGATIVE_NUMBER = re.compile(r"-(\d+\.?\d*|\.\d+)(e[+-]?\d+)?|-(inf|infinity|nan)", re.IGNORECASE)
"""A command-line word that is a negative number, which argparse would take for an option when it
has an exponent (``-1e5``) or is not a plain decimal."""


class CliError(Exception):
    """A bad input: printed as one line ``error: OPTION: reason``, exit code 2."""

    def __init__(self, option: str | None, reason: str):
        # a library reason "= 0.2 m exceeds ..." (its message without the name): "--length: 0.2 m exceeds ..."
        self.option, self.reason = option, reason.removeprefix("= ") if option else reason
        super().__init__(f"{option}: {self.reason}" if option else reason)


# Where a schema field or a library argument came from: (option, SI unit of its value or None).
OPTIONS: dict[str, tuple[str, str | None]] = {
    "preset": ("--preset", None),
    "geometry": ("--geometry", None),
    "tensile_force": ("--tensile-force", "N"),
    "compressive_force": ("--compressive-force", "N"),
    "stroke": ("--stroke", "m"),
    "supply_pressure": ("--pressure", "Pa"),
    "pressures": ("--pressure", "Pa"),
    "max_outer_diameter": ("--max-diameter", "m"),
    "max_length": ("--max-length", "m"),
    "n_points": ("--points", None),
    "L": ("--length", "m"),
    "L0": ("--length", "m"),
    "mass": ("--mass", "kg"),
    "stiffness": ("--stiffness", "N/m"),
    "spring_length": ("--spring-length", "m"),
    "damping": ("--damping", "N s/m"),
    "external_force": ("--force", "N"),
    "supply_pressures": ("--supply", "Pa"),
    "duration": ("--duration", "s"),
    "n_samples": ("--samples", None),
    **{k: (f"--geometry {k}", "m") for k in GEOMETRY_KEYS},
    **{k: ("--" + k.replace("_", "-"), u) for k, u in IDENTIFIED_SI_UNITS.items()},
}
_BOUNDS = {"greater_than_equal": (">=", "ge"), "greater_than": (">", "gt"),
           "less_than_equal": ("<=", "le"), "less_than": ("<", "lt")}


def library_error(exc: bm.InvalidInputError) -> CliError:
    if exc.argument in OPTIONS:
        return CliError(OPTIONS[exc.argument][0], exc.reason)
    return CliError(None, str(exc))


def validation_error(exc: ValidationError) -> CliError:
    """The first problem of a schema, named by the option the user typed, bounds in its units."""
    e = exc.errors(include_url=False)[0]
    cause = (e.get("ctx") or {}).get("error")
    if isinstance(cause, bm.InvalidInputError):
        return library_error(cause)
    msg = e["msg"].removeprefix("Value error, ")
    name = next((str(x) for x in reversed(e["loc"]) if str(x) in OPTIONS), None)
    if name is None:
        named = re.search(r"`(\w+)`", msg)
        name = named.group(1) if named and named.group(1) in OPTIONS else None
    if name is None:
        return CliError(None, msg)
    option, si_unit = OPTIONS[name]
    value = e.get("input")
    if e["type"] in _BOUNDS and isinstance(value, int | float):
        unit, factor = engineering(si_unit) if si_unit else ("", 1.0)
        unit = f" {unit}" if unit else ""
        op, key = _BOUNDS[e["type"]]
        msg = f"must be {op} {e['ctx'][key] / factor:.4g}{unit}; got {value / factor:.4g}{unit}"
    return CliError(option, msg)


def validated(model, **fields):
    try:
        return model(**fields)
    except ValidationError as exc:
        raise validation_error(exc) from None


# --- values typed on the command line -------------------------------------------------------


def number(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return value


def integer(lowest: int, highest: int | None = None, what: str = "an integer"):
    """An argparse type: an integer in [lowest, highest], refused with the range it must lie in."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = None
        if value is None or value < lowest or (highest is not None and value > highest):
            bounds = f">= {lowest}" if highest is None else f"from {lowest} to {highest}"
            raise argparse.ArgumentTypeError(f"must be {what} {bounds}; got {text}")
        return value

    return parse


def supply_step(text: str) -> tuple[str, float, float]:
    """``PORT=KPA[@TIME]`` -> (port, kPa, s)."""
    port, sep, rest = text.partition("=")
    value, _, at = rest.partition("@")
    try:
        if not sep or port not in ("c", "i", "e"):
            raise argparse.ArgumentTypeError
        kpa, time = number(value), number(at or "0")
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"{text!r} is not PORT=KPA[@TIME] with PORT c, i or e, e.g. e=75@0.01") \
            from None
    if time < 0:
        raise argparse.ArgumentTypeError(f"the time after @ must be >= 0 s; got {time:g} s ({text!r})")
    return port, kpa, time


def _json_option(text: str, option: str, keys: dict[str, str], example: str, what: str) -> tuple[dict, dict, str]:
    """A JSON file or inline JSON object of ``keys`` (name -> quantity of :data:`app.units.UNITS`),
    each bare (in the quantity's engineering unit) or with a unit suffix like a CSV header; ``what``
    names them in messages. Returns the SI values, the bare values as typed, and where they came from."""
    names = ", ".join(keys)
    if not text.strip():
        raise CliError(option, f"is empty; give a JSON file or an inline JSON object of {what} ({names})")
    if text.lstrip()[0] in "{[":  # JSON, not a file name
        source, raw = "the inline JSON", text
    else:
        try:
            raw = Path(text).read_text()
        except (OSError, UnicodeDecodeError) as exc:
            raise CliError(option, f"cannot read {text!r}: {getattr(exc, 'strerror', None) or exc}") from None
        source = repr(text)
    try:
        obj = json.loads(raw)
    except json.JSONDecodeError as exc:
        raise CliError(option, f"{source} is not valid JSON ({exc})") from None
    if not isinstance(obj, dict):
        kind = {list: "an array", str: "a string", bool: "a boolean", type(None): "null"}.get(type(obj), "a number")
        raise CliError(option, f"must be a JSON object of {what} ({names}), e.g. {example}; {source} is {kind}")
    values: dict[str, float] = {}
    bare: dict[str, float] = {}
    for key, value in obj.items():
        split = split_unit(key, keys)
        if split is None:
            first = next(iter(keys))
            raise CliError(f"{option} {key}", f"unknown key; the keys are {names}, bare (in "
                                              + ", ".join(f"{n} {default_unit(q)}" for n, q in keys.items())
                                              + f") or with a unit suffix (like {first}_"
                                              f"{next(iter(UNITS[keys[first]]))})")
        name, unit = split
        units = UNITS[keys[name]]
        if unit is not None and unit not in units:
            raise CliError(f"{option} {key}", f"unknown unit {unit!r} for {name}; use one of {', '.join(units)}")
        if name in values:
            raise CliError(f"{option} {key}", f"{name} is given twice")
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise CliError(f"{option} {key}", f"{json.dumps(value)} is not a number")
        values[name] = value * units[unit or default_unit(keys[name])]
        if unit is None:
            bare[name] = value
    missing = [k for k in keys if k not in values]
    if missing:
        raise CliError(option, f"{source} lacks {', '.join(missing)} (give all of {names})")
    return values, bare, source


def default_unit(quantity: str) -> str:
    """The engineering unit of a quantity (what a bare value is in)."""
    return next(u for q, u in ENGINEERING.values() if q == quantity)


def geometry_si(text: str) -> dict[str, float]:
    """``--geometry``: a JSON file or an inline JSON object -> r_e, r_i, r_c, L_fe, L_fc [m].

    Keys are bare (mm) or carry a length unit of :data:`app.units.UNITS` as a suffix, the way CSV
    headers do (``r_e_mm``, ``r_e_m``). A bare geometry whose lengths are all below 1 mm is refused:
    it is almost certainly in metres (the API's SI export), and read as mm it would be a
    micro-actuator.
    """
    example = '{"r_e": 65.8, "r_i": 60.1, "r_c": 50.1, "L_fe": 85.6, "L_fc": 85.6} (mm)'
    values, bare, _ = _json_option(text, "--geometry", dict.fromkeys(GEOMETRY_KEYS, "length"), example, "lengths")
    if bare and all(abs(v) < 1 for v in bare.values()):
        raise CliError("--geometry", ", ".join(f"{k} = {v:g}" for k, v in bare.items())
                       + ": every bare length is below 1 mm, so these look like metres (bare keys are mm); "
                       + "give mm, or metres with the _m suffix (" + ", ".join(k + "_m" for k in bare) + ")")
    return values


IDENTIFIED_QUANTITIES = {"k": "stiffness", "c_m": "length", "c_e": "angle", "c_c": "angle"}


def identified_si(text: str) -> dict[str, float]:
    """``--identified``: a JSON file or inline JSON object -> k [N/m], c_m [m], c_e, c_c [rad];
    bare keys in N/mm, mm and degrees, or with a unit suffix (``k_N/m``, ``c_e_rad``)."""
    example = '{"k": 7.06, "c_m": 8.6, "c_e": -2.4, "c_c": 3.1} (N/mm, mm, deg)'
    return _json_option(text, "--identified", IDENTIFIED_QUANTITIES, example, "identified parameters")[0]


def preset_name(args) -> str:
    name = getattr(args, "preset", None) or DEFAULT_PRESET
    if name not in bm.PRESETS:
        raise CliError("--preset", f"unknown preset {name!r} (known: {', '.join(bm.PRESETS)})")
    return name


def actuator_fields(args) -> dict:
    """ActuatorIn fields: the preset, its geometry replaced by ``--geometry`` if given."""
    out: dict = {"preset": preset_name(args)}
    if getattr(args, "geometry", None) is not None:
        out["geometry"] = geometry_si(args.geometry)
        # a new geometry with another actuator's identified and supply parameters: say so, once the
        # command has succeeded (before an error it would make the error two lines)
        note(args, f"identified and supply parameters are the {out['preset']!r} preset's (--preset)")
    return out


def note(args, text: str) -> None:
    """Keep a note for :func:`main` to print after the result of a command that succeeded."""
    notes = getattr(args, "notes", None)
    if notes is None:
        notes = args.notes = []
    if text not in notes:
        notes.append(text)


def geometry_in(args) -> GeometryIn:
    if args.geometry is not None:
        return validated(GeometryIn, **geometry_si(args.geometry))
    return GeometryIn(**bm.PRESETS[preset_name(args)].geometry.as_dict())


def unit_label(si_unit: str) -> str:
    return engineering(si_unit)[0]


def env_settings():
    """The environment settings; a bad one is an error naming its variable."""
    from ..settings import get_settings

    try:
        return get_settings()
    except ValidationError as exc:
        e = exc.errors(include_url=False)[0]
        raise CliError("BIFAC3_" + "_".join(str(x) for x in e["loc"]).upper(), e["msg"]) from None


def emit(args, obj, text: str) -> int:
    if args.json:
        print(json.dumps(obj.model_dump(mode="json") if hasattr(obj, "model_dump") else obj, indent=2))
    else:
        print(text)
    return 0


def requirement_fields(args) -> dict:
    """The requirements' fields (SI) from the options of `size` and `study pareto` (mm, kPa)."""
    return {"tensile_force": args.tensile_force, "stroke": args.stroke * MM,
            "compressive_force": args.compressive_force, "compression_mode": f"compression_{args.mode}",
            "supply_pressure": args.pressure * KPA,
            "max_outer_diameter": args.max_diameter * MM if args.max_diameter is not None else None,
            "max_length": args.max_length * MM if args.max_length is not None else None,
            "safety_factor": args.safety_factor}


def load_data(path: str, option: str = "DATA") -> bm.Dataset:
    from ..csv_import import CsvError, parse_csv

    try:
        data = parse_csv(Path(path).read_bytes())
    except OSError as exc:
        raise CliError(f"{option} {path}", f"cannot read it: {exc.strerror or exc}") from None
    except CsvError as exc:
        raise CliError(f"{option} {path}", str(exc)) from None
    if isinstance(data, bm.TransientDataset):
        raise CliError(f"{option} {path}", f"holds recorded transients ({len(data.runs())} runs: it has a run or ps_* "
                                           "column); fit and loop need a static campaign "
                                           "(t_s,L_mm,p_c_kPa,p_i_kPa,p_e_kPa,F_N)")
    return data


def on_data(path: str, func, *args, **kwargs):
    """Run a library function on measured data; its input errors are about that file."""
    try:
        return func(*args, **kwargs)
    except bm.InvalidInputError as exc:
        raise CliError(f"DATA {path}", str(exc)) from None


def estimate(value: float, stderr: float, si_unit: str, with_unit: bool = True) -> str:
    """``value +- stderr unit`` in the engineering unit of ``si_unit``."""
    unit, factor = engineering(si_unit)
    shown = f" {unit}" if with_unit and unit != "-" else ""
    return f"{value / factor:.4g} +- {stderr / factor:.2g}{shown}"


def progress_bar(enabled: bool, stream=None):
    """A progress(fraction, message) callable drawing a bar on standard error: redrawn in place on a
    terminal, one line per 5 % otherwise (a log file)."""
    stream = stream or sys.stderr
    last = [-1.0]
    tty = stream.isatty()

    def progress(fraction, message):
        if not enabled or (not tty and fraction - last[0] < 0.05):
            return
        last[0] = fraction
        filled = int(round(20 * fraction))
        text = f"[{'#' * filled}{'.' * (20 - filled)}] {100 * fraction:3.0f} % {message}"
        stream.write(f"\r{text[:100]:100s}" if tty else text + "\n")
        stream.flush()

    return progress
