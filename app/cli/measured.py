"""``bifac3 fit | loop | supply-loop | synth``: measured data, its loops, and a synthetic campaign to try
them on. The loops' libraries and report pages are imported at the command's first use, not when the
command line starts (``bifac3 serve`` and ``--help`` need none of them)."""

from __future__ import annotations

import argparse
import inspect
import sys
import textwrap
from pathlib import Path

import bifac3_model as bm
from bifac3_model.model.effects import LIBRARY

from ..schemas import IdentifiedIn
from ..units import engineering
from .common import (
    IDENTIFIED_SI_UNITS,
    KPA,
    SYNTH_DIGITS,
    CliError,
    emit,
    estimate,
    geometry_in,
    identified_si,
    load_data,
    note,
    number,
    on_data,
    preset_name,
    progress_bar,
    unit_label,
    validated,
)


def fit_command(args) -> int:
    from ..report import fit_dict
    from ..services.measured import fit_campaign

    g = geometry_in(args).build()
    data = load_data(args.data)
    f = on_data(args.data, fit_campaign, data, g, args.sequential)
    lines = []
    for n, v, s in zip(f.names, f.values, f.stderr, strict=True):
        unit, factor = engineering(IDENTIFIED_SI_UNITS[n])
        lines.append(f"{n:4s} = {v / factor:10.4g} +- {s / factor:.2g} {unit}")
    lines += [f"RMSE {f.rmse:.3g} N"] + [f"warning: {w}" for w in f.warnings]
    return emit(args, fit_dict(f), "\n".join(lines))


def _effect_units(name: str) -> tuple[str, ...]:
    """SI units of an effect's parameters (the data-driven correction's terms are forces)."""
    return LIBRARY[name].units if name in LIBRARY else ()


def loop_command(args) -> int:
    from ..report import report_dict, report_html
    from ..services.measured import static_loop

    g = geometry_in(args).build()
    data = load_data(args.data)
    heldout = load_data(args.heldout, "--heldout") if args.heldout else None
    bar = progress_bar(args.progress)
    rep = on_data(args.data, static_loop, data, g, "job", heldout=heldout, progress=bar)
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
            f"{p} = {estimate(v, e['stderr'][p], units.get(p, 'N'))}" for p, v in e["params"].items()))
    for n, m in d["parameter_movement"].items():
        unit = IDENTIFIED_SI_UNITS[n]
        lines.append(f"moved {n}: {estimate(m['baseline'], m['baseline_stderr'], unit, with_unit=False)} -> "
                     f"{estimate(m['final'], m['final_stderr'], unit)}")
    for name, why in d["rejected"].items():
        lines.append(f"rejected {name}: {why}")
    return emit(args, d, "\n".join(lines))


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


def supply_loop_command(args) -> int:
    from ..csv_import import CsvError, parse_csv
    from ..report import supply_report_dict
    from ..services.supply import supply_loop

    g = geometry_in(args).build()
    preset = bm.PRESETS[preset_name(args)]
    identified = bm.IdentifiedParameters(**identified_si(args.identified)) if args.identified else preset.identified
    if args.identified is None:
        note(args, f"the forces use the {preset_name(args)!r} preset's identified parameters (--identified)")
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
    rep = on_data(args.data, supply_loop, data, g, None, identified, heldout_runs=args.heldout_run,
                   candidates=args.candidate, progress=progress)
    d = supply_report_dict(rep, figures=bool(args.figures))
    if args.figures:
        import plotly.io as pio

        from ..plots import supply_loop_figures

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
    return emit(args, d, "\n".join(lines))


def effect_parameters(name: str) -> str:
    spec = LIBRARY[name]
    return ", ".join(f"{p} [{unit_label(u)}]" for p, u in zip(spec.params, spec.units, strict=True))


def effects_table() -> str:
    """The effects ``--effect`` injects, their parameters in the units it takes, and their physics."""
    lines = [f"{'effect':30s} {'parameters [units of --effect]':32s} kind"]
    for name, spec in LIBRARY.items():
        lines.append(f"{name:30s} {effect_parameters(name):32s} {spec.kind} ({spec.stage})")
        lines += textwrap.wrap(spec.description, 96, initial_indent="    ", subsequent_indent="    ")
    return "\n".join(lines)


def effects_option(specs: list[str]) -> list[bm.Effect]:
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
            raise CliError(option, f"takes {len(lib.params)} value(s), {effect_parameters(name)}; "
                                   f"got {spec!r}")
        given, si = [], []
        for text, p, u in zip(texts, lib.params, lib.units, strict=True):
            try:
                value = number(text)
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


def synth_command(args) -> int:
    from ..csv_import import dataset_csv

    if args.list_effects:
        print(effects_table())
        return 0
    geometry = geometry_in(args).build()
    identified = bm.PRESETS[preset_name(args)].identified.as_dict()
    for name, si_unit in IDENTIFIED_SI_UNITS.items():
        if getattr(args, name) is not None:
            identified[name] = getattr(args, name) * engineering(si_unit)[1]
    identified = validated(IdentifiedIn, **identified).build()
    effects = effects_option(args.effect)
    noise = {}
    for option, field, si_unit in (("--noise-force", "F", "N"), ("--noise-length", "L", "m"),
                                   ("--noise-pressure", "p", "Pa")):
        value = getattr(args, option[2:].replace("-", "_"))
        if value < 0:
            raise CliError(option, f"must be >= 0 (a standard deviation); got {value:g} {unit_label(si_unit)}")
        noise[field] = value * engineering(si_unit)[1]
    pressures = args.pressure or [p / KPA for p in synth_default("pressures")]
    for p in pressures:
        if p <= 0:
            raise CliError("--pressure", f"must be a positive supply pressure; got {p:g} kPa")
    modes = tuple(dict.fromkeys(args.mode or synth_default("modes")))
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
        f"{p} = {v / engineering(u)[1]:g}" + (f" {unit_label(u)}" if u != "-" else "")
        for p, v, u in zip(LIBRARY[e.name].params, e.values, LIBRARY[e.name].units, strict=True)) for e in effects)
    print(f"{args.output}: {data.t.size} samples in {int(sweeps.max()) + 1} sweeps ({', '.join(modes)} at "
          f"{', '.join(f'{p:g}' for p in pressures)} kPa), seed {args.seed}; effects: {injected or 'none'}")
    return 0


def synth_default(name: str):
    return inspect.signature(bm.synthetic_campaign).parameters[name].default
