"""Command line: ``bifac3 serve | size | characteristics | step | simulate | fit | loop | synth | export |
report``.

Inputs in engineering units (lengths always in mm; kPa, N, kg), outputs in engineering units,
``--json`` for machine output (the API's JSON, SI). Every command runs the same code as the
corresponding endpoint; units are converted here, with the factors of :mod:`app.units`. A bad
input is one line on stderr, ``error: OPTION: reason``, and exit code 2; a computation that failed
(or, for ``size``, found nothing feasible) exits with 1. Notes (``note: ...``, standard error) are
printed only when the command succeeded, after its result.
"""

from __future__ import annotations

import argparse
import errno
import importlib.metadata
import inspect
import json
import math
import re
import sys
import textwrap
import tomllib
from pathlib import Path

from pydantic import ValidationError

import bifac3_model as bm
from bifac3_model.model.effects import LIBRARY
from bifac3_model.modes import MODES

from .schemas import GeometryIn, IdentifiedIn
from .units import ENGINEERING, UNITS, engineering, engineering_text, split_unit

MM, KPA = UNITS["length"]["mm"], UNITS["pressure"]["kPa"]
DEFAULT_PRESET = "prototype"
GEOMETRY_KEYS = tuple(GeometryIn.model_fields)
IDENTIFIED_SI_UNITS = {"k": "N/m", "c_m": "m", "c_e": "rad", "c_c": "rad"}
"""SI units of the identified parameters, eqs. (18)-(20); shown in their engineering units."""
SYNTH_DIGITS = 7
"""Significant digits of the values ``bifac3 synth`` writes: far below the sensor noise."""
ALL_INTERFACES = ("0.0.0.0", "::", "")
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
_OPTIONS: dict[str, tuple[str, str | None]] = {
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


def _library_error(exc: bm.InvalidInputError) -> CliError:
    if exc.argument in _OPTIONS:
        return CliError(_OPTIONS[exc.argument][0], exc.reason)
    return CliError(None, str(exc))


def _validation_error(exc: ValidationError) -> CliError:
    """The first problem of a schema, named by the option the user typed, bounds in its units."""
    e = exc.errors(include_url=False)[0]
    cause = (e.get("ctx") or {}).get("error")
    if isinstance(cause, bm.InvalidInputError):
        return _library_error(cause)
    msg = e["msg"].removeprefix("Value error, ")
    name = next((str(x) for x in reversed(e["loc"]) if str(x) in _OPTIONS), None)
    if name is None:
        named = re.search(r"`(\w+)`", msg)
        name = named.group(1) if named and named.group(1) in _OPTIONS else None
    if name is None:
        return CliError(None, msg)
    option, si_unit = _OPTIONS[name]
    value = e.get("input")
    if e["type"] in _BOUNDS and isinstance(value, int | float):
        unit, factor = engineering(si_unit) if si_unit else ("", 1.0)
        unit = f" {unit}" if unit else ""
        op, key = _BOUNDS[e["type"]]
        msg = f"must be {op} {e['ctx'][key] / factor:.4g}{unit}; got {value / factor:.4g}{unit}"
    return CliError(option, msg)


def _validated(model, **fields):
    try:
        return model(**fields)
    except ValidationError as exc:
        raise _validation_error(exc) from None


# --- values typed on the command line -------------------------------------------------------


def _number(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return value


def _integer(lowest: int, highest: int | None = None, what: str = "an integer"):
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


def _supply(text: str) -> tuple[str, float, float]:
    """``PORT=KPA[@TIME]`` -> (port, kPa, s)."""
    port, sep, rest = text.partition("=")
    value, _, at = rest.partition("@")
    try:
        if not sep or port not in ("c", "i", "e"):
            raise argparse.ArgumentTypeError
        kpa, time = _number(value), _number(at or "0")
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
                                              + ", ".join(f"{n} {_default_unit(q)}" for n, q in keys.items())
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
        values[name] = value * units[unit or _default_unit(keys[name])]
        if unit is None:
            bare[name] = value
    missing = [k for k in keys if k not in values]
    if missing:
        raise CliError(option, f"{source} lacks {', '.join(missing)} (give all of {names})")
    return values, bare, source


def _default_unit(quantity: str) -> str:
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


def _preset(args) -> str:
    name = getattr(args, "preset", None) or DEFAULT_PRESET
    if name not in bm.PRESETS:
        raise CliError("--preset", f"unknown preset {name!r} (known: {', '.join(bm.PRESETS)})")
    return name


def _actuator(args) -> dict:
    """ActuatorIn fields: the preset, its geometry replaced by ``--geometry`` if given."""
    out: dict = {"preset": _preset(args)}
    if getattr(args, "geometry", None) is not None:
        out["geometry"] = geometry_si(args.geometry)
        # a new geometry with another actuator's identified and supply parameters: say so, once the
        # command has succeeded (before an error it would make the error two lines)
        _note(args, f"identified and supply parameters are the {out['preset']!r} preset's (--preset)")
    return out


def _note(args, text: str) -> None:
    """Keep a note for :func:`main` to print after the result of a command that succeeded."""
    notes = getattr(args, "notes", None)
    if notes is None:
        notes = args.notes = []
    if text not in notes:
        notes.append(text)


def _geometry(args) -> GeometryIn:
    if args.geometry is not None:
        return _validated(GeometryIn, **geometry_si(args.geometry))
    return GeometryIn(**bm.PRESETS[_preset(args)].geometry.as_dict())


def _unit_label(si_unit: str) -> str:
    return engineering(si_unit)[0]


# --- commands -------------------------------------------------------------------------------


def _database_source(from_environment: bool) -> str:
    return f"from {DATABASE_VARIABLE}" if from_environment else f"default; set {DATABASE_VARIABLE} to change"


def serve_banner(host: str, port: int, database: str, *, from_environment: bool) -> list[str]:
    """What ``bifac3 serve`` prints before it serves: the database (and whether it is the one
    ``BIFAC3_DATABASE`` gives or the default) and the URLs to open."""
    from .store import describe_database

    lines = [f"bifac3: database {describe_database(database)} ({_database_source(from_environment)})"]
    local = host
    if host in ALL_INTERFACES:
        lines.append(f"bifac3: listening on all interfaces ({host or '0.0.0.0'}), port {port}")
        local = "127.0.0.1"
    base = f"http://{f'[{local}]' if ':' in local else local}:{port}/"
    return lines + [f"bifac3: dashboard {base}", f"bifac3: API docs  {base}docs"]


def _settings():
    """The environment settings; a bad one is an error naming its variable."""
    from .settings import get_settings

    try:
        return get_settings()
    except ValidationError as exc:
        e = exc.errors(include_url=False)[0]
        raise CliError("BIFAC3_" + "_".join(str(x) for x in e["loc"]).upper(), e["msg"]) from None


def _serve(args) -> int:
    from .serve import check_address, serve

    settings = _settings()
    try:  # refused here, in one line, rather than by every worker with a traceback
        check_address(args.host, args.port)
    except OSError as exc:
        option = "--port" if isinstance(exc, PermissionError) or exc.errno == errno.EADDRINUSE else "--host"
        raise CliError(option, f"cannot listen on {args.host or '0.0.0.0'} port {args.port}: "
                               f"{exc.strerror or exc}") from None
    from .guards import is_loopback

    loopback = is_loopback(args.host)
    if settings.auth == "open" and not loopback and not settings.allow_open:
        raise CliError("--host", f"{args.host or '0.0.0.0'} is reachable from other machines and the API is open "
                                 "(anyone could read, change and delete every design): set BIFAC3_AUTH=token (users "
                                 "from `bifac3 users add`) or proxy, or BIFAC3_ALLOW_OPEN=1 on a trusted network")
    from_environment = "database" in settings.model_fields_set
    for line in serve_banner(args.host, args.port, settings.database, from_environment=from_environment):
        print(line, flush=True)
    if settings.auth == "open":
        where = " (loopback only: this machine's users and pages)" if loopback else " (BIFAC3_ALLOW_OPEN)"
        print(f"bifac3: the API is open: no user, no token{where}", flush=True)
    else:
        print(f"bifac3: users by {'API token' if settings.auth == 'token' else 'the reverse proxy'} (BIFAC3_AUTH="
              f"{settings.auth})", flush=True)
    return serve(args.host, args.port, args.workers, **({"access_log": False} if args.no_access_log else {}))


def _emit(args, obj, text: str) -> int:
    if args.json:
        print(json.dumps(obj.model_dump(mode="json") if hasattr(obj, "model_dump") else obj, indent=2))
    else:
        print(text)
    return 0


def _requirements(args) -> dict:
    """The requirements' fields (SI) from the options of `size` and `study pareto` (mm, kPa)."""
    return {"tensile_force": args.tensile_force, "stroke": args.stroke * MM,
            "compressive_force": args.compressive_force, "compression_mode": f"compression_{args.mode}",
            "supply_pressure": args.pressure * KPA,
            "max_outer_diameter": args.max_diameter * MM if args.max_diameter is not None else None,
            "max_length": args.max_length * MM if args.max_length is not None else None,
            "safety_factor": args.safety_factor}


def _size(args) -> int:
    from .routers.rapid import size
    from .schemas import RapidSizeIn

    body = _validated(RapidSizeIn, **_requirements(args), criterion=args.criterion)
    out = size(body)
    rec = out.recommendation
    text = out.message if rec is None else (
        f"{out.message}\nrecommended ({args.criterion}): r = {rec.r / MM:.2f} mm, L_f = {rec.L_f / MM:.2f} mm, "
        f"delta = {rec.delta:.3f}\n  starting geometry r_e, r_i, r_c = {rec.geometry.r_e / MM:.2f}, "
        f"{rec.geometry.r_i / MM:.2f}, {rec.geometry.r_c / MM:.2f} mm, L_fe = L_fc = {rec.L_f / MM:.2f} mm"
        f"\n  working length {rec.L_min / MM:.2f} .. {rec.L_max / MM:.2f} mm, "
        f"outer diameter {rec.outer_diameter / MM:.1f} mm\n  tensile force >= {rec.tensile_force:.1f} N, "
        f"compressive force >= {rec.compressive_force:.1f} N (ideal model on that geometry; simplified model "
        f"{rec.simplified_tensile_force:.1f} N, {rec.simplified_compressive_force:.1f} N)\n  margins: "
        + ", ".join(f"{k} {v:+.1%}" for k, v in rec.margins.items())
        + f"\n  detailed check (ideal model): {'pass' if out.check.passed else 'FAIL'}")
    _emit(args, out, text)
    return 0 if rec is not None else 1  # nothing feasible: the message says what rules it out


def _characteristics(args) -> int:
    from .routers.detailed import characteristics
    from .routers.identified import characteristics as identified_characteristics
    from .schemas import DetailedIn, IdentifiedCharacteristicsIn

    pressures = [p * KPA for p in args.pressure]
    if args.model == "ideal":
        out = characteristics(_validated(DetailedIn, geometry=_geometry(args), pressures=pressures,
                                         n_points=args.points))
        head = f"tensile stroke {out.stroke / MM:.2f} mm (rapid estimate {out.rapid_stroke / MM:.2f} mm)"
    else:
        out = identified_characteristics(_validated(IdentifiedCharacteristicsIn, **_actuator(args),
                                                    pressures=pressures, n_points=args.points))
        head = "tensile stroke " + ", ".join(f"{s / MM:.2f} mm at {p / KPA:g} kPa"
                                             for s, p in zip(out.strokes, pressures, strict=True))
    lines = [head, "mode           p [kPa]   L [mm]    F [N]"]
    for mode, curves in out.curves.items():
        for c in curves:
            for L, F in list(zip(c.L, c.F, strict=True))[:: max(1, len(c.L) // 10)]:
                lines.append(f"{mode:14s} {c.pressure / KPA:7.1f} {L / MM:8.2f} {F:9.1f}")
    return _emit(args, out, "\n".join(lines))


def _step(args) -> int:
    from .routers.identified import step
    from .schemas import StepIn

    out = step(_validated(StepIn, **_actuator(args), mode=args.mode, supply_pressure=args.pressure * KPA,
                          L=args.length * MM))
    return _emit(args, out, f"{args.mode}, {args.pressure:g} kPa step at L = {args.length:g} mm: "
                            f"t99 = {out.t99 * 1e3:.2f} ms, force {out.F_initial:.1f} -> {out.F_final:.1f} N")


def _simulate(args) -> int:
    from .routers.identified import simulate
    from .schemas import SimulateIn

    ports = {}
    for port, kpa, at in args.supply:
        if port in ports:
            raise CliError("--supply", f"port {port} is given twice")
        if at >= args.duration > 0:  # a step the simulation never reaches (a bad duration is refused below)
            raise CliError("--supply", f"the step at {at:g} s comes {'at' if at == args.duration else 'after'} the "
                                       f"end of the simulation (--duration {args.duration:g} s)")
        ports[port] = {"type": "step", "final": kpa * KPA, "time": at}
    body = _validated(SimulateIn, **_actuator(args),
                      load={"mass": args.mass, "stiffness": args.stiffness * UNITS["stiffness"]["N/mm"],
                            "spring_length": args.spring_length * MM, "damping": args.damping,
                            "external_force": {"type": "constant", "value": args.force}},
                      supply_pressures=ports, duration=args.duration, L0=args.length * MM, n_samples=args.samples)
    out = simulate(body)
    lines = ["t [s]      L [mm]    F [N]   p_c   p_i   p_e [kPa]"]
    for j in range(0, len(out.t), max(1, len(out.t) // 20)):
        lines.append(f"{out.t[j]:7.4f} {out.L[j] / MM:9.3f} {out.F[j]:8.1f} {out.p_c[j] / KPA:5.1f} "
                     f"{out.p_i[j] / KPA:5.1f} {out.p_e[j] / KPA:5.1f}")
    lines += [f"warning: {w.code}: {w.message}" for w in out.warnings]
    return _emit(args, out, "\n".join(lines))


def _load_data(path: str, option: str = "DATA") -> bm.Dataset:
    from .csv_import import CsvError, parse_csv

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


def _on_data(path: str, func, *args, **kwargs):
    """Run a library function on measured data; its input errors are about that file."""
    try:
        return func(*args, **kwargs)
    except bm.InvalidInputError as exc:
        raise CliError(f"DATA {path}", str(exc)) from None


def _fit(args) -> int:
    from bifac3_model.identification.static_loop import fit
    from bifac3_model.identification.static_loop.fit import fit_sequential

    from .report import fit_dict

    g = _geometry(args).build()
    data = _load_data(args.data)
    f = _on_data(args.data, fit_sequential if args.sequential else fit, data, g)
    lines = []
    for n, v, s in zip(f.names, f.values, f.stderr, strict=True):
        unit, factor = engineering(IDENTIFIED_SI_UNITS[n])
        lines.append(f"{n:4s} = {v / factor:10.4g} +- {s / factor:.2g} {unit}")
    lines += [f"RMSE {f.rmse:.3g} N"] + [f"warning: {w}" for w in f.warnings]
    return _emit(args, fit_dict(f), "\n".join(lines))


def _estimate(value: float, stderr: float, si_unit: str, with_unit: bool = True) -> str:
    """``value +- stderr unit`` in the engineering unit of ``si_unit``."""
    unit, factor = engineering(si_unit)
    shown = f" {unit}" if with_unit and unit != "-" else ""
    return f"{value / factor:.4g} +- {stderr / factor:.2g}{shown}"


def _effect_units(name: str) -> tuple[str, ...]:
    """SI units of an effect's parameters (the data-driven correction's terms are forces)."""
    return LIBRARY[name].units if name in LIBRARY else ()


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


def _loop(args) -> int:
    from bifac3_model.identification.static_loop.run import run_loop

    from .report import report_dict, report_html

    g = _geometry(args).build()
    data = _load_data(args.data)
    heldout = _load_data(args.heldout, "--heldout") if args.heldout else None
    bar = progress_bar(args.progress)
    rep = _on_data(args.data, run_loop, data, g, heldout=heldout, progress=bar)
    bar(1.0, "done")
    if args.progress and sys.stderr.isatty():
        sys.stderr.write("\n")
    if args.html:
        try:
            Path(args.html).write_text(report_html(rep))
        except OSError as exc:
            raise CliError("--html", f"cannot write {args.html!r}: {exc.strerror or exc}") from None
    d = report_dict(rep, figures=False)
    lines = [d["conclusion"], "",
             "                 RMSE [N]  MAE [N]  max [N]  RMSE [% range]"]
    for label, key in (("training", "train"), ("held-out", "heldout")):
        for when in ("before", "after"):
            m = d[key][when]
            lines.append(f"{label:9s} {when:6s} {m['rmse']:8.3g} {m['mae']:8.3g} {m['max_error']:8.3g} "
                         f"{m['rmse_percent']:8.2f}")
    lines.append("")
    for e in d["effects"]:
        units = dict(zip(e["params"], _effect_units(e["name"]), strict=False))
        lines.append(f"added {e['name']}: " + ", ".join(
            f"{p} = {_estimate(v, e['stderr'][p], units.get(p, 'N'))}" for p, v in e["params"].items()))
    for n, m in d["parameter_movement"].items():
        unit = IDENTIFIED_SI_UNITS[n]
        lines.append(f"moved {n}: {_estimate(m['baseline'], m['baseline_stderr'], unit, with_unit=False)} -> "
                     f"{_estimate(m['final'], m['final_stderr'], unit)}")
    for name, why in d["rejected"].items():
        lines.append(f"rejected {name}: {why}")
    return _emit(args, d, "\n".join(lines))


TOLERANCE_UNITS = {"r_e": ("mm", MM), "r_i": ("mm", MM), "r_c": ("mm", MM), "L_fe": ("mm", MM), "L_fc": ("mm", MM),
                   "k": ("N/mm", 1e3), "c_m": ("mm", MM), "c_e": ("deg", math.pi / 180), "c_c": ("deg", math.pi / 180)}
"""The units the command line takes each tolerance in (standard deviations), and their size in SI."""


def _tolerance(text: str) -> tuple[str, float]:
    name, _, value = text.partition("=")
    if name not in TOLERANCE_UNITS:
        raise argparse.ArgumentTypeError(f"{name!r} is not one of {', '.join(TOLERANCE_UNITS)} (NAME=SD)")
    return name, _number(value) * TOLERANCE_UNITS[name][1]


def _working_point(text: str) -> dict:
    parts = text.split(":")
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"{text!r} is not MODE:L_MM:KPA (e.g. tension:75:75)")
    return {"mode": parts[0], "L": _number(parts[1]) * MM, "supply_pressure": _number(parts[2]) * KPA}


def _range(text: str) -> tuple[str, list[float]]:
    name, _, value = text.partition("=")
    low, sep, high = value.partition(":")
    if name not in TOLERANCE_UNITS or not sep:
        raise argparse.ArgumentTypeError(f"{text!r} is not NAME=LOW:HIGH with NAME one of {', '.join(TOLERANCE_UNITS)}")
    return name, [_number(low) * TOLERANCE_UNITS[name][1], _number(high) * TOLERANCE_UNITS[name][1]]


def _target(text: str) -> tuple[str, float]:
    mode, _, value = text.partition("=")
    if mode not in MODES:
        raise argparse.ArgumentTypeError(f"{mode!r} is not one of {', '.join(MODES)} (MODE=MS)")
    return mode, _number(value) * 1e-3


STUDY_OPTIONS = {"points": "--point", "tolerances": "--tolerance", "bounds": "--range", "targets": "--target",
                 "objectives": "--objective", "requirements": None, "samples": "--samples", "L": "--length",
                 "supply_pressure": "--pressure", "population": "--population", "generations": "--generations",
                 "method": "--method"}
"""The study command's option for each field of a study body."""


STUDY_KIND_OPTIONS = {
    "samples": (("tolerance", "sensitivity"), None), "tolerance": (("tolerance",), None),
    "range": (("sensitivity",), None), "method": (("sensitivity",), "sobol"),
    "point": (("tolerance", "sensitivity"), None), "objective": (("pareto",), None),
    "tensile_force": (("pareto",), None), "stroke": (("pareto",), None), "compressive_force": (("pareto",), 0.0),
    "mode": (("pareto",), "a"), "pressure": (("pareto", "valves"), None), "max_diameter": (("pareto",), None),
    "max_length": (("pareto",), None), "safety_factor": (("pareto",), 1.0), "response_time": (("pareto",), None),
    "population": (("pareto",), 48), "generations": (("pareto",), 60), "target": (("valves",), None),
    "length": (("valves",), None)}
"""The study command's kind-specific options: (the kinds that take it, its default)."""


def _study_body(args) -> dict:
    kind = args.kind
    for dest, (kinds, default) in STUDY_KIND_OPTIONS.items():
        if kind not in kinds and getattr(args, dest) != default:
            raise CliError("--" + dest.replace("_", "-"), f"does not apply to a {kind} study (only to "
                           f"{' and '.join(kinds)})")
    body = {**_actuator(args), "kind": kind, "seed": args.seed}
    if kind in ("tolerance", "sensitivity"):
        if not args.point:
            raise CliError("--point", f"is required for a {kind} study (MODE:L_MM:KPA, repeatable)")
        body["points"] = args.point
    if kind == "tolerance":
        body |= {"samples": args.samples or 10_000, "tolerances": dict(args.tolerance or [])}
    elif kind == "sensitivity":
        if not args.range:
            raise CliError("--range", "is required for a sensitivity study (NAME=LOW:HIGH, repeatable)")
        body |= {"method": args.method, "samples": args.samples or (1024 if args.method == "sobol" else 50),
                 "bounds": dict(args.range)}
    elif kind == "pareto":
        for option, value in (("--tensile-force", args.tensile_force), ("--stroke", args.stroke),
                              ("--pressure", args.pressure)):
            if value is None:
                raise CliError(option, "is required for a pareto study")
        body |= {"objectives": args.objective or ["outer_diameter", "t99"], "population": args.population,
                 "generations": args.generations, "requirements": {
                     **_requirements(args),
                     "response_time": args.response_time * 1e-3 if args.response_time is not None else None}}
    else:
        for option, value in (("--target", args.target), ("--length", args.length), ("--pressure", args.pressure)):
            if not value:
                raise CliError(option, "is required for a valves study")
        body |= {"targets": dict(args.target), "L": args.length * MM, "supply_pressure": args.pressure * KPA}
    return body


def _study(args) -> int:
    from pydantic import TypeAdapter

    from bifac3_model.studies import engine_from_env

    from .routers.studies import plan
    from .schemas import StudyIn

    try:
        body = TypeAdapter(StudyIn).validate_python(_study_body(args))
    except ValidationError as exc:  # a study's field is named by the option it came from
        err, loc = _validation_error(exc), exc.errors(include_url=False)[0]["loc"]
        loc = [str(x) for x in loc if str(x) != args.kind]
        option = STUDY_OPTIONS.get(loc[0] if loc else "")
        if option is None:
            raise err from None
        raise CliError(option, f"{loc[-1]} {err.reason}" if len(loc) > 1 else err.reason) from None
    try:
        work = plan(body)
        bar = progress_bar(args.progress)
        engine = engine_from_env()
        try:
            d = work(bar, engine)
        finally:
            engine.close()
    except bm.InvalidInputError as exc:
        field = exc.argument.split(".")[0]
        if args.kind in ("tolerance", "sensitivity") and field in ("L", "mode", "supply_pressure"):
            raise CliError("--point", f"{exc.argument} {exc.reason}") from None  # a working point's
        if field in STUDY_OPTIONS and STUDY_OPTIONS[field]:
            raise CliError(STUDY_OPTIONS[field], f"{exc.argument} {exc.reason}") from None
        raise
    if args.progress and sys.stderr.isatty():
        sys.stderr.write("\n")
    text = {"tolerance": _tolerance_text, "sensitivity": _sensitivity_text, "pareto": _pareto_text,
            "valves": _valves_text}[args.kind](d)
    return _emit(args, d, f"{text}{_study_notes(d)}\n(engine {d['engine']}, {d['workers']} workers)")


def _study_notes(d: dict) -> str:
    """The study's notes (what it left out, how far to trust it, the model's warnings), one per line."""
    notes = list(d.get("notes") or [])
    notes += [f"{p['mode']} at {p['L'] / MM:.2f} mm, {p['supply_pressure'] / KPA:g} kPa: {n}"
              for p in d.get("points") or () for n in p.get("notes") or ()]
    return "\n" + "".join(f"\nnote: {n}" for n in notes) if notes else ""


def _num(v, scale=1.0, w=7, digits=1):
    return f"{v * scale:{w}.{digits}f}" if v is not None else f"{'-':>{w}s}"


def _tolerance_text(d: dict) -> str:
    lines = [f"tolerance study: {d['samples']} actuators drawn (seed {d['seed']}), " + (", ".join(
        f"{n} +- {v / TOLERANCE_UNITS[n][1]:g} {TOLERANCE_UNITS[n][0]}" for n, v in d["tolerances"].items())
        or "no tolerance"), "",
        "mode           L [mm]  p [kPa]  valid   force [N]: mean    std    p05    p50    p95   t99 [ms]: p05    p50"
        "    p95   stroke [mm]: p05    p50    p95"]
    for p in d["points"]:
        f, t = p["force"], p["t99"]
        lines.append(f"{p['mode']:14s} {p['L'] / MM:6.2f} {p['supply_pressure'] / KPA:8.1f} {p['valid']:6d}    "
                     + " ".join(_num(f[k]) for k in ("mean", "std", "p05", "p50", "p95")) + "        "
                     + " ".join(_num(t[k], 1e3, 6) for k in ("p05", "p50", "p95")) + "            "
                     + " ".join(_num(p["stroke"][k], 1e3, 6, 2) for k in ("p05", "p50", "p95")))
    return "\n".join(lines)


def _sensitivity_text(d: dict) -> str:
    sobol = d["method"] == "sobol"
    keys = ("S1", "S1_conf", "ST", "ST_conf") if sobol else ("mu_star", "mu_star_conf", "sigma")
    lines = [f"sensitivity ({'Sobol indices, N = ' if sobol else 'Morris screening, trajectories '}{d['samples']}; "
             f"{d['evaluations']} evaluations per point; +-: 95 % intervals); inputs uniform over "
             + ", ".join(f"{n} {lo / TOLERANCE_UNITS[n][1]:g}..{hi / TOLERANCE_UNITS[n][1]:g} "
                         f"{TOLERANCE_UNITS[n][0]}" for n, (lo, hi) in d["bounds"].items())]
    for o in d["outputs"]:
        lines += ["", f"{o['output']}" + ("" if sobol else f" [{o['unit']}]"),
                  "input         " + ("S1              ST" if sobol else "mu*                  sigma")]
        for name, v in sorted(o["indices"].items(), key=lambda kv: -(kv[1][keys[2 if sobol else 0]] or 0)):
            if sobol:
                lines.append(f"{name:10s} {_num(v['S1'], 1, 7, 3)} +- {_num(v['S1_conf'], 1, 5, 3)}"
                             f" {_num(v['ST'], 1, 7, 3)} +- {_num(v['ST_conf'], 1, 5, 3)}")
            else:
                lines.append(f"{name:10s} {v['mu_star']:10.4g} +- {v['mu_star_conf']:8.2g} {v['sigma']:10.4g}")
    return "\n".join(lines)


def _pareto_text(d: dict) -> str:
    count = f"{len(d['designs'])} design{'' if len(d['designs']) == 1 else 's'}"
    lines = [f"Pareto front of {', '.join(d['objectives'])}: {count} ({d['generations']} "
             f"generations of {d['population']}, {d['evaluations']} evaluations)", "",
             "r_e [mm] r_i [mm] r_c [mm] L_f [mm] C [dm3/(s bar)]  D [mm] L_max [mm]  F_t [N]  F_c [N] t99 [ms] "
             "air [l]"]
    for x in d["designs"]:
        lines.append(f"{x['r_e'] / MM:8.2f} {x['r_i'] / MM:8.2f} {x['r_c'] / MM:8.2f} {x['L_fe'] / MM:8.2f} "
                     f"{x['C'] / 1e-8:15.3g} {_num(x['outer_diameter'], 1e3, 7)} {_num(x['length'], 1e3, 10)} "
                     f"{_num(x['tensile_force'], 1, 8, 0)} {_num(x['compressive_force'], 1, 8, 0)} "
                     f"{_num(x['t99'], 1e3, 8)} {_num(x['air_per_cycle'], 1e3, 7, 3)}")
    if not d["designs"]:
        lines.append("no design within the bounds meets the requirements and the validity rules")
    return "\n".join(lines)


def _valves_text(d: dict) -> str:
    lines = [f"valve sizing at L = {d['L'] / MM:.2f} mm, step to {d['supply_pressure'] / KPA:g} kPa", ""]
    for m in d["modes"]:
        head = f"{m['mode']}: target t99 {m['target'] * 1e3:g} ms (now {m['t99_present'] * 1e3:.1f} ms)"
        if m["factor"] is None:
            lines.append(f"{head}: {m['note']}")
            continue
        lines.append(f"{head}: x{m['factor']:.3f} of the present conductances of ports {', '.join(m['ports'])}; "
                     f"step_response gives {m['t99_check'] * 1e3:.2f} ms")
        for port in m["ports"]:
            lines.append(f"  port {port}: C = {m['conductances'][port] / 1e-8:.4g} dm3/(s bar), ideal orifice "
                         f"{m['diameters'][port] / MM:.2f} mm")
    return "\n".join(lines)


SUPPLY_SHOWN = {"s": ("ms", 1e-3)}
"""Supply-side quantities shown in other units than ENGINEERING's (valve times in ms)."""


def _supply_value(value: float, si_unit: str, stderr: float | None = None) -> str:
    unit, factor = SUPPLY_SHOWN.get(si_unit) or engineering(si_unit)
    shown = "" if unit == "-" else f" {unit}"
    if stderr is None:
        return f"{value / factor:.4g}{shown}"
    return f"{value / factor:.4g} +- {stderr / factor:.2g}{shown}"


def _supply_param_unit(name: str) -> str:
    """SI unit of a supply-loop parameter name (``conductance_c``, ``leak_c.conductance``...)."""
    from bifac3_model.supply.effects import SUPPLY_LIBRARY

    if "." in name:
        effect, param = name.split(".", 1)
        spec = SUPPLY_LIBRARY[effect]
        return spec.units[spec.params.index(param)]
    return "m^3/(s Pa)" if name.startswith("conductance") else "m^3" if name.startswith("dead_volume") else "-"


def _supply_loop(args) -> int:
    from bifac3_model.identification.supply_loop.run import run_supply_loop

    from .csv_import import CsvError, parse_csv
    from .report import supply_report_dict

    g = _geometry(args).build()
    preset = bm.PRESETS[_preset(args)]
    identified = bm.IdentifiedParameters(**identified_si(args.identified)) if args.identified else preset.identified
    if args.identified is None:
        _note(args, f"the forces use the {_preset(args)!r} preset's identified parameters (--identified)")
    try:
        data = parse_csv(Path(args.data).read_bytes())
    except OSError as exc:
        raise CliError(f"DATA {args.data}", f"cannot read it: {exc.strerror or exc}") from None
    except CsvError as exc:
        raise CliError(f"DATA {args.data}", str(exc)) from None
    if not isinstance(data, bm.TransientDataset):
        raise CliError(f"DATA {args.data}", "is a static campaign; the supply loop needs recorded transients (CSV "
                                            "header run,t_s,L_mm,p_c_kPa,p_i_kPa,p_e_kPa,F_N,ps_c_kPa,ps_i_kPa,"
                                            "ps_e_kPa)")
    from bifac3_model.supply.effects import SUPPLY_LIBRARY

    unknown = [c for c in args.candidate or () if c not in SUPPLY_LIBRARY]
    if unknown:
        raise CliError("--candidate", f"unknown supply effects {unknown}; known: {', '.join(SUPPLY_LIBRARY)}")
    progress = progress_bar(args.progress)
    rep = _on_data(args.data, run_supply_loop, data, g, preset.supply, identified, heldout_runs=args.heldout_run,
                   candidates=args.candidate, progress=progress)
    d = supply_report_dict(rep, figures=bool(args.figures))
    if args.figures:
        import plotly.io as pio

        from .plots import supply_loop_figures

        try:
            Path(args.figures).write_text("".join(pio.to_html(f, full_html=i == 0, include_plotlyjs=(i == 0))
                                                  for i, f in enumerate(supply_loop_figures(rep).values())))
        except OSError as exc:
            raise CliError("--figures", f"cannot write {args.figures!r}: {exc.strerror or exc}") from None
        d.pop("figures", None)
    h = d["heldout"]
    lines = [d["conclusion"], "",
             f"held-out runs {', '.join(map(str, h['runs']))}: RMS pressure error {h['before_rmse'] / KPA:.3g} -> "
             f"{h['after_rmse'] / KPA:.3g} kPa (noise floor {h['noise_floor'] / KPA:.3g} kPa); RMS force error "
             f"{h['force_before_rmse']:.3g} -> {h['force_after_rmse']:.3g} N", ""]
    for label, part in (("baseline", d["baseline"]), ("final", d["final"])):
        lines.append(f"{label}: " + ", ".join(
            f"{n} = {_supply_value(v, _supply_param_unit(n), part['stderr'][n])}" for n, v in part["params"].items()
            if "." not in n))
    for e in d["effects"]:
        units = dict(zip(SUPPLY_LIBRARY[e["name"]].params, SUPPLY_LIBRARY[e["name"]].units, strict=True))
        lines.append(f"added {e['name']}: " + ", ".join(f"{p} = {_supply_value(v, units[p], e['stderr'][p])}"
                                                         for p, v in e["params"].items())
                     + f" (likelihood-ratio p = {e['evidence']['p_value']:.2g})")
    if d["correction"]:
        lines.append(f"added a {d['correction']['label']}")
    for name, why in d["rejected"].items():
        lines.append(f"rejected {name}: {why}")
    return _emit(args, d, "\n".join(lines))


def _effect_parameters(name: str) -> str:
    spec = LIBRARY[name]
    return ", ".join(f"{p} [{_unit_label(u)}]" for p, u in zip(spec.params, spec.units, strict=True))


def effects_table() -> str:
    """The effects ``--effect`` injects, their parameters in the units it takes, and their physics."""
    lines = [f"{'effect':30s} {'parameters [units of --effect]':32s} kind"]
    for name, spec in LIBRARY.items():
        lines.append(f"{name:30s} {_effect_parameters(name):32s} {spec.kind} ({spec.stage})")
        lines += textwrap.wrap(spec.description, 96, initial_indent="    ", subsequent_indent="    ")
    return "\n".join(lines)


def _effects(specs: list[str]) -> list[bm.Effect]:
    """``NAME=V1[,V2]`` in engineering units -> library effects (SI)."""
    effects: dict[str, bm.Effect] = {}
    for spec in specs:
        name, sep, rest = spec.partition("=")
        name = name.strip()
        if name not in LIBRARY:
            raise CliError("--effect", f"unknown effect {name!r} (known: {', '.join(LIBRARY)}; "
                                       "see bifac3 synth --list-effects)")
        option, lib = f"--effect {name}", LIBRARY[name]
        texts = rest.split(",") if sep else []
        if len(texts) != len(lib.params):
            raise CliError(option, f"takes {len(lib.params)} value(s), {_effect_parameters(name)}; "
                                   f"got {spec!r}")
        given, si = [], []
        for text, p, u in zip(texts, lib.params, lib.units, strict=True):
            try:
                value = _number(text)
            except argparse.ArgumentTypeError as exc:
                raise CliError(option, f"{p}: {exc}") from None
            given.append(value)
            si.append(value * engineering(u)[1])
        if name in effects:
            raise CliError(option, "is given twice")
        try:
            effects[name] = bm.Effect(name, tuple(si))
        except bm.InvalidInputError as exc:
            j = lib.params.index(exc.argument) if exc.argument in lib.params else 0
            unit, factor = engineering(lib.units[j])
            lo, hi = lib.bounds[j]
            raise CliError(option, f"{lib.params[j]} = {given[j]:g} {unit} lies outside its plausible range "
                                   f"[{lo / factor:g}, {hi / factor:g}] {unit}") from None
    return list(effects.values())


def _synth(args) -> int:
    from .csv_import import dataset_csv

    if args.list_effects:
        print(effects_table())
        return 0
    geometry = _geometry(args).build()
    identified = bm.PRESETS[_preset(args)].identified.as_dict()
    for name, si_unit in IDENTIFIED_SI_UNITS.items():
        if getattr(args, name) is not None:
            identified[name] = getattr(args, name) * engineering(si_unit)[1]
    identified = _validated(IdentifiedIn, **identified).build()
    effects = _effects(args.effect)
    noise = {}
    for option, field, si_unit in (("--noise-force", "F", "N"), ("--noise-length", "L", "m"),
                                   ("--noise-pressure", "p", "Pa")):
        value = getattr(args, option[2:].replace("-", "_"))
        if value < 0:
            raise CliError(option, f"must be >= 0 (a standard deviation); got {value:g} {_unit_label(si_unit)}")
        noise[field] = value * engineering(si_unit)[1]
    pressures = args.pressure or [p / KPA for p in _synth_default("pressures")]
    for p in pressures:
        if p <= 0:
            raise CliError("--pressure", f"must be a positive supply pressure; got {p:g} kPa")
    modes = tuple(dict.fromkeys(args.mode or _synth_default("modes")))
    data, sweeps = bm.synthetic_campaign(geometry, identified, effects, pressures=tuple(p * KPA for p in pressures),
                                         modes=modes, noise=bm.Noise(**noise), seed=args.seed)
    text = dataset_csv(data, digits=SYNTH_DIGITS)
    if not args.output:
        sys.stdout.write(text)
        return 0
    try:
        Path(args.output).write_text(text)
    except OSError as exc:
        raise CliError("-o/--output", f"cannot write {args.output!r}: {exc.strerror or exc}") from None
    injected = "; ".join(f"{e.name} " + ", ".join(
        f"{p} = {v / engineering(u)[1]:g}" + (f" {_unit_label(u)}" if u != "-" else "")
        for p, v, u in zip(LIBRARY[e.name].params, e.values, LIBRARY[e.name].units, strict=True)) for e in effects)
    print(f"{args.output}: {data.t.size} samples in {int(sweeps.max()) + 1} sweeps ({', '.join(modes)} at "
          f"{', '.join(f'{p:g}' for p in pressures)} kPa), seed {args.seed}; effects: {injected or 'none'}")
    return 0


def _synth_default(name: str):
    return inspect.signature(bm.synthetic_campaign).parameters[name].default


def _without_link(text: str) -> str:
    """SQLAlchemy's message without its "(Background on this error at: URL)"."""
    return re.sub(r"\s*\(Background on this error at: [^)]*\)", "", str(text))


def _read_design(setting: str, design_id: str) -> dict:
    """The design ``design_id`` of the database ``setting``, which is never created nor written to."""
    from sqlalchemy.exc import ArgumentError, DBAPIError, SQLAlchemyError

    from .store import NoDatabase, Store, describe_database

    where = describe_database(setting)
    try:
        store = Store(setting, read_only=True)
        try:
            return store.get_design(design_id)
        finally:
            store.close()
    except NoDatabase as exc:
        raise CliError("--database", str(exc)) from None
    except ImportError as exc:  # the driver of a database URL
        hint = "; install the postgres extra: pip install 'bifac3[postgres]'" if "postgres" in setting else ""
        raise CliError("--database", f"{where}: its Python driver is not installed ({exc}){hint}") from None
    except ArgumentError as exc:  # not a URL SQLAlchemy reads, or a dialect it does not know
        raise CliError("--database", f"{where}: not a database SQLAlchemy can open ({_without_link(exc)})") from None
    except DBAPIError as exc:  # cannot connect, not a database, no permission
        raise CliError("--database", f"cannot read {where}: {exc.orig}") from None
    except SQLAlchemyError as exc:
        raise CliError("--database", f"cannot read {where}: {_without_link(exc)}") from None


def _stored_design(args) -> dict:
    """The design ``args.design`` of ``--database`` (else BIFAC3_DATABASE, else the default), read only."""
    from .store import NotFound, describe_database

    if args.database is not None:
        setting, source = args.database, ""
    else:
        settings = _settings()
        from_environment = "database" in settings.model_fields_set
        setting = settings.database
        source = f" ({'from' if from_environment else 'the default; give --database or set'} {DATABASE_VARIABLE})"
    try:
        d = _read_design(setting, args.design)
    except NotFound:
        raise CliError("DESIGN", f"no design with id {args.design!r} in {describe_database(setting)}{source}") \
            from None
    except CliError as exc:
        if source:  # not typed: say where the database came from
            raise CliError(exc.option, exc.reason + source) from None
        raise
    return d


def _users(args) -> int:
    """``bifac3 users add NAME [--admin]`` (the new token alone on the last line, shown once),
    ``users list``, ``users revoke NAME``, on --database (else BIFAC3_DATABASE)."""
    from .store import NotFound, Store

    setting = args.database if args.database is not None else _settings().database
    store = Store(setting)
    try:
        if args.action == "add":
            if not args.name or not args.name.strip() or "\x00" in args.name or len(args.name) > 200:
                raise CliError("NAME", "give a user name of 1 to 200 characters")
            try:
                token = store.add_user(args.name.strip(), admin=args.admin)
            except ValueError as exc:
                raise CliError("NAME", str(exc)) from None
            print(f"bifac3: user {args.name.strip()!r} added{' (admin)' if args.admin else ''}; its API token, "
                  "shown only now (send it as `Authorization: Bearer TOKEN`):")
            print(token)
        elif args.action == "list":
            for u in store.list_users():
                flags = ", ".join(f for f, on in (("admin", u["admin"]), ("revoked", u["revoked"])) if on)
                print(f"{u['name']}\t{u['created_at']}{f'  ({flags})' if flags else ''}")
        else:
            if not args.name:
                raise CliError("NAME", "give the user to revoke")
            try:
                store.revoke_user(args.name)
            except NotFound:
                raise CliError("NAME", f"no user {args.name!r}") from None
            print(f"bifac3: user {args.name!r} revoked: its token no longer works")
    finally:
        store.close()
    return 0


def _export(args) -> int:
    from .schemas import DesignExport

    d = _stored_design(args)
    doc = DesignExport(name=d["name"], content=d["content"]).model_dump_json(indent=2)
    if args.output:
        try:
            Path(args.output).write_text(doc)
        except OSError as exc:
            raise CliError("-o/--output", f"cannot write {args.output!r}: {exc.strerror or exc}") from None
    else:
        print(doc)
    return 0


def _report(args) -> int:
    from .design_report import report_html, safe_filename

    d = _stored_design(args)
    page = report_html(d, standalone=True)
    path = Path(args.out or f"{safe_filename(d['name'])}-report.html")
    try:
        path.write_text(page, encoding="utf-8")
    except OSError as exc:
        raise CliError("--out", f"cannot write {str(path)!r}: {exc.strerror or exc}") from None
    print(f"wrote {path}")
    return 0


# --- the parser -----------------------------------------------------------------------------


class _Parser(argparse.ArgumentParser):
    """argparse, with its errors on one line like every other error of the command line, pointing
    to the help of the subcommand, and negative numbers taken as values (``--force -1e5``)."""

    def error(self, message: str):
        message = re.sub(r"^argument ([^:]+): ", r"\1: ", message)
        self.exit(2, f"error: {message} (see {self.prog} --help)\n")

    def parse_args(self, args=None, namespace=None):
        namespace, extras = self.parse_known_args(args, namespace)
        if extras:  # reported by the subcommand's parser, whose --help lists what it takes
            self._command_parser(namespace).error(f"unrecognized arguments: {' '.join(extras)}")
        return namespace

    def parse_known_args(self, args=None, namespace=None):
        words = list(sys.argv[1:] if args is None else args)
        return super().parse_known_args(self._negative_values_attached(words), namespace)

    def _subparsers_actions(self) -> list:
        return [a for a in self._actions if isinstance(a.choices, dict) and a.option_strings == []]

    def _command_parser(self, namespace) -> argparse.ArgumentParser:
        for action in self._subparsers_actions():
            parser = action.choices.get(getattr(namespace, action.dest, None))
            if isinstance(parser, _Parser):
                return parser._command_parser(namespace)
        return self

    def _options_with_one_value(self) -> set[str]:
        options: set[str] = set()
        for action in self._actions:
            if action in self._subparsers_actions():
                for parser in action.choices.values():
                    options |= parser._options_with_one_value()
            elif action.option_strings and action.nargs is None:
                options.update(action.option_strings)
        return options

    def _negative_values_attached(self, words: list[str]) -> list[str]:
        """``--force -1e5`` as ``--force=-1e5``: argparse takes a word that starts with ``-`` for an
        option unless it is a plain negative decimal (``-1``, ``-0.5``), and then says the option
        "expected one argument"."""
        options, out, k = self._options_with_one_value(), [], 0
        while k < len(words):
            word = words[k]
            if word == "--":
                out += words[k:]
                break
            if word in options and k + 1 < len(words) and NEGATIVE_NUMBER.fullmatch(words[k + 1]):
                out.append(f"{word}={words[k + 1]}" if word.startswith("--") else word + words[k + 1])
                k += 2
            else:
                out.append(word)
                k += 1
        return out


def package_version() -> str:
    """The installed package's version; in a source tree that is not installed, pyproject.toml's."""
    try:
        return importlib.metadata.version("bifac3")
    except importlib.metadata.PackageNotFoundError:
        pass
    version = getattr(sys.modules.get(__package__ or ""), "__version__", None)
    if version:
        return str(version)
    try:
        with open(Path(__file__).resolve().parents[1] / "pyproject.toml", "rb") as f:
            return str(tomllib.load(f)["project"]["version"])
    except (OSError, KeyError, tomllib.TOMLDecodeError):
        return "unknown"


def _settings_epilog() -> str:
    from .settings import Settings

    lines = ["environment settings (read when the server starts):"]
    for name, field in Settings.model_fields.items():
        default = field.default
        shown = json.dumps(default) if isinstance(default, list) else (default or "empty")
        text = f"BIFAC3_{name.upper()}: {(field.description or '').replace('``', '')} (default: {shown})"
        lines += textwrap.wrap(text, 96, initial_indent="  ", subsequent_indent="      ")
    lines += textwrap.wrap("FORWARDED_ALLOW_IPS: addresses of reverse proxies whose X-Forwarded-* headers uvicorn "
                           "trusts (default: 127.0.0.1)", 96, initial_indent="  ", subsequent_indent="      ")
    return "\n".join(lines)


GEOMETRY_HELP = (
    "the geometry: a JSON file, or an inline JSON object, with " + ", ".join(GEOMETRY_KEYS)
    + "; bare keys are in mm, or give the unit as a suffix like a CSV header (" + ", ".join(
        f"r_e_{u}" for u in UNITS["length"]) + "), e.g. '{\"r_e\": 65.8, \"r_i\": 60.1, \"r_c\": 50.1, "
    "\"L_fe\": 85.6, \"L_fc\": 85.6}'. The API's geometry (SI, bare keys) needs the _m suffix. "
    "Replaces the preset's geometry")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="bifac3", description="BiFAC3 actuator design explorer. Lengths in mm, pressures in "
                                                "kPa gauge, forces in N.")
    parser.add_argument("--version", action="version", version=f"bifac3 {package_version()}")
    sub = parser.add_subparsers(dest="command", required=True)

    def command(name, func, help_, json_out=True, **kwargs):
        p = sub.add_parser(name, help=help_, description=help_, **kwargs)
        p.set_defaults(func=func)
        if json_out:
            p.add_argument("--json", action="store_true", help="print the API's JSON (SI units)")
        return p

    def actuator(p):
        p.add_argument("--geometry", metavar="FILE|JSON", help=GEOMETRY_HELP)
        p.add_argument("--preset", help=f"the actuator preset ({', '.join(bm.PRESETS)}); its identified and "
                                        "supply parameters, and its geometry unless --geometry "
                                        f"(default: {DEFAULT_PRESET})")

    p = command("serve", _serve, "start the API and dashboard", json_out=False, epilog=_settings_epilog(),
                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--host", default="127.0.0.1",
                   help="address to listen on; 0.0.0.0 or :: for all interfaces (default: %(default)s)")
    p.add_argument("--port", type=_integer(1, MAX_PORT, "a TCP port"), default=8000,
                   help=f"TCP port, 1 to {MAX_PORT} (default: %(default)s)")
    p.add_argument("--workers", type=_integer(1), default=1,
                   help="worker processes, each with its own socket (default: %(default)s)")
    p.add_argument("--no-access-log", action="store_true",
                   help="do not log every request (default: log them)")

    p = command("size", _size, "rapid design: size (r, L_f) for the application's requirements; "
                               "exit code 1 when nothing meets them")
    p.add_argument("--tensile-force", type=_number, metavar="N", required=True,
                   help="smallest tensile force over the stroke [N]")
    p.add_argument("--stroke", type=_number, metavar="MM", required=True, help="working stroke [mm]")
    p.add_argument("--compressive-force", type=_number, metavar="N", default=0.0,
                   help="smallest compressive force [N] (default: %(default)s, none)")
    p.add_argument("--mode", choices=("a", "b"), default="a", help="compression mode (default: %(default)s)")
    p.add_argument("--pressure", type=_number, metavar="KPA", required=True, help="supply pressure [kPa]")
    p.add_argument("--max-diameter", type=_number, metavar="MM",
                   help="envelope outer diameter [mm] (default: no limit)")
    p.add_argument("--max-length", type=_number, metavar="MM", help="envelope length [mm] (default: no limit)")
    p.add_argument("--criterion", choices=("smallest_diameter", "shortest", "smallest_volume"),
                   default="smallest_diameter", help="which feasible point to recommend (default: %(default)s)")
    p.add_argument("--safety-factor", type=_number, default=1.0,
                   help="the forces must reach this multiple of the required (default: %(default)s)")

    p = command("characteristics", _characteristics, "static characteristics of the three modes")
    actuator(p)
    p.add_argument("--model", choices=("ideal", "identified"), default="ideal",
                   help="force model: ideal, eq. (16), from the geometry alone, or identified, eq. (21), with "
                        "the preset's identified parameters (default: %(default)s)")
    p.add_argument("--pressure", type=_number, metavar="KPA", action="append", required=True,
                   help="supply pressure [kPa], repeatable")
    p.add_argument("--points", type=int, default=100, help="points per curve (default: %(default)s)")

    p = command("step", _step, "isometric step response and t99 (Table 1)")
    actuator(p)
    p.add_argument("--mode", choices=tuple(MODES), required=True, help="operating mode (chambers supplied)")
    p.add_argument("--pressure", type=_number, metavar="KPA", required=True, help="supply step [kPa]")
    p.add_argument("--length", type=_number, metavar="MM", required=True, help="plate distance [mm]")

    p = command("simulate", _simulate, "the actuator driving a mass-spring-damper")
    actuator(p)
    p.add_argument("--mass", type=_number, metavar="KG", required=True, help="moving mass [kg]")
    p.add_argument("--stiffness", type=_number, metavar="N/MM", default=0.0,
                   help="spring rate [N/mm] (default: %(default)s)")
    p.add_argument("--spring-length", type=_number, metavar="MM", default=0.0,
                   help="free length of the spring [mm] (default: %(default)s)")
    p.add_argument("--damping", type=_number, metavar="N*S/M", default=0.0,
                   help="viscous damping [N s/m] (default: %(default)s)")
    p.add_argument("--force", type=_number, metavar="N", default=0.0,
                   help="constant external force, extending [N] (default: %(default)s)")
    p.add_argument("--supply", type=_supply, action="append", default=[], metavar="PORT=KPA[@TIME]",
                   help="supply step of port c, i or e to KPA [kPa] at TIME [s], e.g. e=75@0.01; repeatable; "
                        "a port not given is exhausted")
    p.add_argument("--duration", type=_number, metavar="S", default=0.5,
                   help="simulated time [s] (default: %(default)s)")
    p.add_argument("--length", type=_number, metavar="MM", required=True, help="initial plate distance [mm]")
    p.add_argument("--samples", type=int, default=501, help="output samples (default: %(default)s)")

    data_help = "CSV file, header like t_s,L_mm,p_c_kPa,p_i_kPa,p_e_kPa,F_N (other units by suffix)"
    for name, func, help_ in (("fit", _fit, "fit the identified parameters to a CSV campaign"),
                              ("loop", _loop, "the measured-data loop on a CSV campaign")):
        p = command(name, func, help_)
        p.add_argument("data", metavar="DATA", help=data_help)
        actuator(p)
        if name == "fit":
            p.add_argument("--sequential", action="store_true", help="the paper's sequential procedure")
        else:
            p.add_argument("--heldout", metavar="FILE", help="a separate held-out campaign (CSV); default: every "
                                                             "4th pair of sweeps of DATA is held out")
            p.add_argument("--html", help="also write the readable report to this file")
            p.add_argument("--progress", action="store_true", help="a progress bar on standard error")

    p = command("study", _study, "a study of many actuators: 'tolerance' draws them around the design with the "
                                 "given standard deviations (force and t99 distributions at each working point); "
                                 "'sensitivity' gives Sobol indices or Morris screening over ranges of the design "
                                 "quantities; 'pareto' the Pareto-optimal designs for requirements; 'valves' the "
                                 "smallest port conductances meeting target t99s")
    p.add_argument("kind", choices=("tolerance", "sensitivity", "pareto", "valves"), help="the study")
    actuator(p)
    p.add_argument("--samples", type=_integer(2), help="tolerance: actuators drawn (default 10000); sensitivity: "
                                                       "Sobol's N, a power of 2 (default 1024), or Morris's "
                                                       "trajectories (default 50)")
    p.add_argument("--tolerance", type=_tolerance, action="append", metavar="NAME=SD",
                   help="tolerance: standard deviation of a design quantity, repeatable: " + ", ".join(
                       f"{n} [{u}]" for n, (u, _) in TOLERANCE_UNITS.items()))
    p.add_argument("--range", type=_range, action="append", metavar="NAME=LOW:HIGH",
                   help="sensitivity: an input varied uniformly over [LOW, HIGH], units as --tolerance; repeatable")
    p.add_argument("--method", choices=("sobol", "morris"), default="sobol", help="sensitivity (default: %(default)s)")
    p.add_argument("--point", type=_working_point, action="append", metavar="MODE:L_MM:KPA",
                   help="tolerance, sensitivity: a working point: mode, plate distance [mm], supply pressure [kPa]; "
                        "repeatable")
    p.add_argument("--objective", action="append", choices=("outer_diameter", "length", "tensile_force",
                                                            "compressive_force", "t99", "air_per_cycle"),
                   help="pareto: an objective, repeatable (default: outer_diameter and t99)")
    p.add_argument("--tensile-force", type=_number, metavar="N", help="pareto: smallest tension force [N]")
    p.add_argument("--stroke", type=_number, metavar="MM", help="pareto: working stroke [mm]")
    p.add_argument("--compressive-force", type=_number, metavar="N", default=0.0, help="pareto: smallest push [N]")
    p.add_argument("--mode", choices=("a", "b"), default="a", help="pareto: compression mode (default: %(default)s)")
    p.add_argument("--pressure", type=_number, metavar="KPA", help="pareto, valves: supply pressure [kPa]")
    p.add_argument("--max-diameter", type=_number, metavar="MM", help="pareto: envelope outer diameter [mm]")
    p.add_argument("--max-length", type=_number, metavar="MM", help="pareto: envelope length [mm]")
    p.add_argument("--safety-factor", type=_number, default=1.0, help="pareto: on the forces (default: %(default)s)")
    p.add_argument("--response-time", type=_number, metavar="MS", help="pareto: longest acceptable t99 [ms]")
    p.add_argument("--population", type=_integer(4, 1000), default=48, help="pareto (default: %(default)s)")
    p.add_argument("--generations", type=_integer(1, 2000), default=60, help="pareto (default: %(default)s)")
    p.add_argument("--target", type=_target, action="append", metavar="MODE=MS",
                   help="valves: target t99 of a mode [ms], repeatable")
    p.add_argument("--length", type=_number, metavar="MM", help="valves: plate distance of the step [mm]")
    p.add_argument("--seed", type=_integer(0), default=0, help="of the random draws (default: %(default)s)")
    p.add_argument("--progress", action="store_true", help="a progress bar on standard error")

    p = command("supply-loop", _supply_loop, "the supply loop on recorded transients: fit the ports, find the "
                                             "supply effects the records show (valves, tubes, leaks...)")
    p.add_argument("data", metavar="DATA", help="CSV of recorded runs, header like run,t_s,L_mm,p_c_kPa,p_i_kPa,"
                                                "p_e_kPa,F_N,ps_c_kPa,ps_i_kPa,ps_e_kPa (other units by suffix)")
    actuator(p)
    p.add_argument("--identified", metavar="FILE|JSON", help="the identified parameters for the forces: a JSON file "
                                                            "or inline object of k [N/mm], c_m [mm], c_e, c_c [deg] "
                                                            "(unit suffixes as --geometry); default: the preset's")
    p.add_argument("--heldout-run", type=_integer(0), action="append", metavar="RUN",
                   help="a run id held out of the fits, repeatable (default: every 4th run)")
    p.add_argument("--candidate", action="append", metavar="EFFECT",
                   help="restrict the candidate supply effects, repeatable (default: all the runs can show)")
    p.add_argument("--figures", metavar="FILE", help="also write the figures (measured vs model per run) as HTML")
    p.add_argument("--progress", action="store_true", help="report progress on standard error")

    noise = bm.Noise()
    p = command("synth", _synth, "write a synthetic test-bench campaign (CSV, canonical header) to try the "
                                 "measured-data loop without a bench", json_out=False)
    actuator(p)
    for name, si_unit in IDENTIFIED_SI_UNITS.items():
        unit, factor = engineering(si_unit)
        value = getattr(bm.PRESETS[DEFAULT_PRESET].identified, name) / factor
        p.add_argument("--" + name.replace("_", "-"), type=_number, metavar=unit.upper(),
                       help=f"identified parameter {name} [{unit}], eqs. (18)-(20) (default: the preset's; "
                            f"{DEFAULT_PRESET}: {value:.4g})")
    p.add_argument("--effect", action="append", default=[], metavar="NAME=V1[,V2]",
                   help="inject an effect the model lacks, values in these units: "
                        + "; ".join(f"{n}={_effect_parameters(n)}" for n in LIBRARY)
                        + "; repeatable; see --list-effects")
    p.add_argument("--list-effects", action="store_true", help="list the effects, their parameters and units")
    p.add_argument("--noise-force", type=_number, metavar="N", default=noise.F,
                   help="force noise, standard deviation [N] (default: %(default)s)")
    p.add_argument("--noise-length", type=_number, metavar="MM", default=noise.L / MM,
                   help="length noise, standard deviation [mm] (default: %(default)s)")
    p.add_argument("--noise-pressure", type=_number, metavar="KPA", default=noise.p / KPA,
                   help="pressure noise, standard deviation [kPa] (default: %(default)s)")
    p.add_argument("--pressure", type=_number, metavar="KPA", action="append",
                   help="supply pressure level [kPa], repeatable (default: "
                        + ", ".join(f"{v / KPA:g}" for v in _synth_default("pressures")) + ")")
    p.add_argument("--mode", action="append", choices=tuple(MODES),
                   help="operating mode, repeatable (default: all three)")
    p.add_argument("--seed", type=_integer(0), default=0, help="seed of the noise, >= 0 (default: %(default)s)")
    p.add_argument("-o", "--output", help="file to write (default: standard output)")

    p = command("users", _users, "API users for BIFAC3_AUTH=token: add one (its token is printed once, alone on "
                                 "the last line), list them, revoke one", json_out=False)
    p.add_argument("action", choices=("add", "list", "revoke"))
    p.add_argument("name", metavar="NAME", nargs="?", help="the user (add, revoke)")
    p.add_argument("--admin", action="store_true", help="add: the user sees and changes every user's designs")
    p.add_argument("--database", help="database path or URL (default: BIFAC3_DATABASE)")

    p = command("export", _export, "export a saved design as JSON", json_out=False)
    p.add_argument("design", metavar="DESIGN", help="design id")
    p.add_argument("--database", help="database path or URL (default: BIFAC3_DATABASE)")
    p.add_argument("-o", "--output", help="file to write (default: standard output)")

    p = command("report", _report, "write a saved design's printable report: one HTML file that opens with no "
                                   "server (print it to PDF from the browser)", json_out=False)
    p.add_argument("design", metavar="DESIGN", help="design id")
    p.add_argument("--database", help="database path or URL (default: BIFAC3_DATABASE)")
    p.add_argument("--out", metavar="FILE", help="file to write (default: NAME-report.html, the design's name with "
                                                 "anything but letters, digits, - and _ as _)")
    return parser


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    args.notes = []
    try:
        code = args.func(args)
        for note in args.notes if code == 0 else ():
            print(f"note: {note}", file=sys.stderr)
        return code
    except CliError as exc:
        message = str(exc)
    except ValidationError as exc:
        message = str(_validation_error(exc))
    except bm.ComputeBudgetError as exc:
        message = f"--duration: {exc}"
    except bm.InvalidInputError as exc:
        message = str(_library_error(exc))
    except bm.SolverError as exc:
        print(f"error: the computation failed: {engineering_text(_one_line(exc))}", file=sys.stderr)
        return 1
    except ValueError as exc:  # any other input the library refused
        message = str(exc)
    print(f"error: {engineering_text(_one_line(message))}", file=sys.stderr)  # the library speaks SI
    return 2


if __name__ == "__main__":
    raise SystemExit(main())
