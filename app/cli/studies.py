"""``bifac3 study``: tolerance, sensitivity, Pareto and valve studies, run on the engine of the
``dask_scheduler`` setting. The studies' libraries are imported at the command's first use."""

from __future__ import annotations

import argparse
import math
import sys

from pydantic import TypeAdapter, ValidationError

import bifac3_model as bm
from bifac3_model.modes import MODES

from ..schemas import StudyIn
from .common import (
    KPA,
    MM,
    CliError,
    actuator_fields,
    emit,
    env_settings,
    number,
    progress_bar,
    requirement_fields,
    validation_error,
)

TOLERANCE_UNITS = {"r_e": ("mm", MM), "r_i": ("mm", MM), "r_c": ("mm", MM), "L_fe": ("mm", MM), "L_fc": ("mm", MM),
                   "k": ("N/mm", 1e3), "c_m": ("mm", MM), "c_e": ("deg", math.pi / 180), "c_c": ("deg", math.pi / 180)}
"""The units the command line takes each tolerance in (standard deviations), and their size in SI."""


def tolerance_option(text: str) -> tuple[str, float]:
    name, _, value = text.partition("=")
    if name not in TOLERANCE_UNITS:
        raise argparse.ArgumentTypeError(f"{name!r} is not one of {', '.join(TOLERANCE_UNITS)} (NAME=SD)")
    return name, number(value) * TOLERANCE_UNITS[name][1]


def working_point(text: str) -> dict:
    parts = text.split(":")
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"{text!r} is not MODE:L_MM:KPA (e.g. tension:75:75)")
    return {"mode": parts[0], "L": number(parts[1]) * MM, "supply_pressure": number(parts[2]) * KPA}


def range_option(text: str) -> tuple[str, list[float]]:
    name, _, value = text.partition("=")
    low, sep, high = value.partition(":")
    if name not in TOLERANCE_UNITS or not sep:
        raise argparse.ArgumentTypeError(f"{text!r} is not NAME=LOW:HIGH with NAME one of {', '.join(TOLERANCE_UNITS)}")
    return name, [number(low) * TOLERANCE_UNITS[name][1], number(high) * TOLERANCE_UNITS[name][1]]


def target_option(text: str) -> tuple[str, float]:
    mode, _, value = text.partition("=")
    if mode not in MODES:
        raise argparse.ArgumentTypeError(f"{mode!r} is not one of {', '.join(MODES)} (MODE=MS)")
    return mode, number(value) * 1e-3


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
    body = {**actuator_fields(args), "kind": kind, "seed": args.seed}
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
                     **requirement_fields(args),
                     "response_time": args.response_time * 1e-3 if args.response_time is not None else None}}
    else:
        for option, value in (("--target", args.target), ("--length", args.length), ("--pressure", args.pressure)):
            if not value:
                raise CliError(option, "is required for a valves study")
        body |= {"targets": dict(args.target), "L": args.length * MM, "supply_pressure": args.pressure * KPA}
    return body


def study_command(args) -> int:
    from ..services.studies import open_engine, plan  # plotly and the studies' libraries: at first use

    try:
        body = TypeAdapter(StudyIn).validate_python(_study_body(args))
    except ValidationError as exc:  # a study's field is named by the option it came from
        err, loc = validation_error(exc), exc.errors(include_url=False)[0]["loc"]
        loc = [str(x) for x in loc if str(x) != args.kind]
        option = STUDY_OPTIONS.get(loc[0] if loc else "")
        if option is None:
            raise err from None
        raise CliError(option, f"{loc[-1]} {err.reason}" if len(loc) > 1 else err.reason) from None
    try:
        work = plan(body)
        bar = progress_bar(args.progress)
        engine = open_engine(env_settings().dask_scheduler)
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
    return emit(args, d, f"{text}{_study_notes(d)}\n(engine {d['engine']}, {d['workers']} workers)")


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
