"""Command line: ``bifac3 serve | size | characteristics | step | simulate | fit | loop | export``.

Inputs in engineering units (mm, kPa, N, kg), outputs in engineering units, ``--json`` for machine
output (the API's JSON, SI). Every command runs the same code as the corresponding endpoint.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .units import UNITS

MM, KPA = UNITS["length"]["mm"], UNITS["pressure"]["kPa"]


def _serve(args) -> int:
    from .serve import serve

    return serve(args.host, args.port, args.workers, **({"access_log": False} if args.no_access_log else {}))


def _emit(args, obj, text: str) -> int:
    if args.json:
        print(json.dumps(obj.model_dump(mode="json") if hasattr(obj, "model_dump") else obj, indent=2))
    else:
        print(text)
    return 0


def _actuator(args) -> dict:
    out: dict = {}
    if getattr(args, "preset", None):
        out["preset"] = args.preset
    if getattr(args, "geometry", None):
        out["geometry"] = json.loads(Path(args.geometry).read_text())
    if not out:
        out["preset"] = "prototype"
    return out


def _geometry(args):
    from .schemas import GeometryIn

    if args.geometry:
        return GeometryIn(**json.loads(Path(args.geometry).read_text()))
    import bifac3_model as bm

    return GeometryIn(**bm.PRESETS[args.preset or "prototype"].geometry.as_dict())


def _size(args) -> int:
    from .routers.rapid import size
    from .schemas import RapidSizeIn

    body = RapidSizeIn(tensile_force=args.tensile_force, stroke=args.stroke * MM,
                       compressive_force=args.compressive_force, compression_mode=f"compression_{args.mode}",
                       supply_pressure=args.pressure * KPA,
                       max_outer_diameter=args.max_diameter * MM if args.max_diameter else None,
                       max_length=args.max_length * MM if args.max_length else None, criterion=args.criterion)
    out = size(body)
    rec = out.recommendation
    text = out.message if rec is None else (
        f"{out.message}\nrecommended ({args.criterion}): r = {rec.r / MM:.2f} mm, L_f = {rec.L_f / MM:.2f} mm, "
        f"delta = {rec.delta:.3f}\n  working length {rec.L_min / MM:.2f} .. {rec.L_max / MM:.2f} mm, "
        f"outer diameter {rec.outer_diameter / MM:.1f} mm\n  tensile force >= {rec.tensile_force:.1f} N, "
        f"compressive force >= {rec.compressive_force:.1f} N\n  margins: "
        + ", ".join(f"{k} {v:+.1%}" for k, v in rec.margins.items()))
    return _emit(args, out, text)


def _characteristics(args) -> int:
    from .routers.detailed import characteristics
    from .routers.identified import characteristics as identified_characteristics
    from .schemas import DetailedIn, IdentifiedCharacteristicsIn

    pressures = [p * KPA for p in args.pressure]
    if args.model == "ideal":
        out = characteristics(DetailedIn(geometry=_geometry(args), pressures=pressures, n_points=args.points))
        head = f"tensile stroke {out.stroke / MM:.2f} mm (rapid estimate {out.rapid_stroke / MM:.2f} mm)"
    else:
        out = identified_characteristics(IdentifiedCharacteristicsIn(**_actuator(args), pressures=pressures,
                                                                     n_points=args.points))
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

    out = step(StepIn(**_actuator(args), mode=args.mode, supply_pressure=args.pressure * KPA, L=args.length * MM))
    return _emit(args, out, f"{args.mode}, {args.pressure:g} kPa step at L = {args.length:g} mm: "
                            f"t99 = {out.t99 * 1e3:.2f} ms, force {out.F_initial:.1f} -> {out.F_final:.1f} N")


def _simulate(args) -> int:
    from .routers.identified import simulate
    from .schemas import SimulateIn

    ports = {}
    for spec in args.supply:
        port, _, rest = spec.partition("=")
        value, _, at = rest.partition("@")
        ports[port] = {"type": "step", "final": float(value) * KPA, "time": float(at or 0)}
    body = SimulateIn(**_actuator(args), load={"mass": args.mass, "stiffness": args.stiffness / MM,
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


def _load_data(path: str):
    from .csv_import import CsvError, parse_csv

    try:
        return parse_csv(Path(path).read_bytes())
    except CsvError as exc:
        raise SystemExit(f"{path}: {exc}") from None


def _fit(args) -> int:
    import numpy as np

    from bifac3_model.identification import fit, fit_sequential

    from .report import fit_dict

    data, g = _load_data(args.data), _geometry(args).build()
    f = fit_sequential(data, g) if args.sequential else fit(data, g)
    units = {"k": ("N/m", 1.0), "c_m": ("mm", MM), "c_e": ("deg", np.pi / 180), "c_c": ("deg", np.pi / 180)}
    lines = [f"{n:4s} = {v / units[n][1]:10.4g} +- {s / units[n][1]:.2g} {units[n][0]}"
             for n, v, s in zip(f.names, f.values, f.stderr, strict=True)]
    lines += [f"RMSE {f.rmse:.3g} N"] + [f"warning: {w}" for w in f.warnings]
    return _emit(args, fit_dict(f), "\n".join(lines))


def _loop(args) -> int:
    from bifac3_model.identification import run_loop

    from .report import report_dict, report_html

    data, g = _load_data(args.data), _geometry(args).build()
    rep = run_loop(data, g)
    if args.html:
        Path(args.html).write_text(report_html(rep))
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
        lines.append(f"added {e['name']}: " + ", ".join(f"{p} = {v:.4g} +- {e['stderr'][p]:.2g}"
                                                       for p, v in e["params"].items()))
    for name, why in d["rejected"].items():
        lines.append(f"rejected {name}: {why}")
    return _emit(args, d, "\n".join(lines))


def _export(args) -> int:
    from .schemas import DesignExport
    from .settings import get_settings
    from .store import NotFound, Store

    store = Store(args.database or get_settings().database)
    try:
        d = store.get_design(args.design)
    except NotFound:
        raise SystemExit(f"no design with id {args.design}") from None
    doc = DesignExport(name=d["name"], content=d["content"]).model_dump_json(indent=2)
    if args.output:
        Path(args.output).write_text(doc)
    else:
        print(doc)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="bifac3", description="BiFAC3 actuator design explorer")
    sub = parser.add_subparsers(dest="command", required=True)

    def command(name, func, help_):
        p = sub.add_parser(name, help=help_, description=help_)
        p.set_defaults(func=func)
        if name not in ("serve", "export"):
            p.add_argument("--json", action="store_true", help="print the API's JSON (SI units)")
        return p

    def actuator(p, preset=True):
        p.add_argument("--geometry", help="JSON file with r_e, r_i, r_c, L_fe, L_fc [m]")
        if preset:
            p.add_argument("--preset", help="a preset, e.g. prototype (the default)")

    p = command("serve", _serve, "start the API and dashboard")
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=8000)
    p.add_argument("--workers", type=int, default=1, help="worker processes, each with its own socket")
    p.add_argument("--no-access-log", action="store_true")

    p = command("size", _size, "rapid design: size (r, L_f) for the application's requirements")
    p.add_argument("--tensile-force", type=float, required=True, help="[N]")
    p.add_argument("--stroke", type=float, required=True, help="[mm]")
    p.add_argument("--compressive-force", type=float, default=0.0, help="[N]")
    p.add_argument("--mode", choices=("a", "b"), default="a", help="compression mode")
    p.add_argument("--pressure", type=float, required=True, help="supply pressure [kPa]")
    p.add_argument("--max-diameter", type=float, help="envelope outer diameter [mm]")
    p.add_argument("--max-length", type=float, help="envelope length [mm]")
    p.add_argument("--criterion", choices=("smallest_diameter", "shortest", "smallest_volume"),
                   default="smallest_diameter")

    p = command("characteristics", _characteristics, "static characteristics of the three modes")
    actuator(p)
    p.add_argument("--model", choices=("ideal", "identified"), default="ideal")
    p.add_argument("--pressure", type=float, action="append", required=True, help="[kPa], repeatable")
    p.add_argument("--points", type=int, default=100)

    p = command("step", _step, "isometric step response and t99 (Table 1)")
    actuator(p)
    p.add_argument("--mode", choices=("tension", "compression_a", "compression_b"), required=True)
    p.add_argument("--pressure", type=float, required=True, help="supply step [kPa]")
    p.add_argument("--length", type=float, required=True, help="plate distance [mm]")

    p = command("simulate", _simulate, "the actuator driving a mass-spring-damper")
    actuator(p)
    p.add_argument("--mass", type=float, required=True, help="[kg]")
    p.add_argument("--stiffness", type=float, default=0.0, help="spring rate [N/mm]")
    p.add_argument("--spring-length", type=float, default=0.0, help="free length of the spring [mm]")
    p.add_argument("--damping", type=float, default=0.0, help="[N s/m]")
    p.add_argument("--force", type=float, default=0.0, help="constant external force, extending [N]")
    p.add_argument("--supply", action="append", default=[], help="PORT=KPA[@TIME], e.g. e=75@0.01; repeatable")
    p.add_argument("--duration", type=float, default=0.5, help="[s]")
    p.add_argument("--length", type=float, required=True, help="initial plate distance [mm]")
    p.add_argument("--samples", type=int, default=501)

    for name, func, help_ in (("fit", _fit, "fit the identified parameters to a CSV campaign"),
                              ("loop", _loop, "the measured-data loop on a CSV campaign")):
        p = command(name, func, help_)
        p.add_argument("data", help="CSV file, header like t_s,L_mm,p_c_kPa,p_i_kPa,p_e_kPa,F_N")
        actuator(p)
        if name == "fit":
            p.add_argument("--sequential", action="store_true", help="the paper's sequential procedure")
        else:
            p.add_argument("--html", help="also write the readable report to this file")

    p = command("export", _export, "export a saved design as JSON")
    p.add_argument("design", help="design id")
    p.add_argument("--database", help="database path or URL (default: BIFAC3_DATABASE)")
    p.add_argument("-o", "--output", help="file to write (default: standard output)")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except ValueError as exc:  # pydantic ValidationError and the library's errors
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
