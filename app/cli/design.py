"""``bifac3 size | characteristics | step | simulate``: the design stages and the supply dynamics."""

from __future__ import annotations

from ..answers import (
    detailed_out,
    identified_characteristics_out,
    rapid_size_out,
    simulate_out,
    step_out,
)
from ..schemas import DetailedIn, IdentifiedCharacteristicsIn, RapidSizeIn, SimulateIn, StepIn
from ..services import dynamics
from ..services.design import detailed_characteristics, identified_characteristics, rapid_size
from ..units import UNITS
from .common import KPA, MM, CliError, actuator_fields, emit, geometry_in, requirement_fields, validated


def size_command(args) -> int:
    body = validated(RapidSizeIn, **requirement_fields(args), criterion=args.criterion)
    out = rapid_size_out(body, rapid_size(body.build(), body.n_grid))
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
    emit(args, out, text)
    return 0 if rec is not None else 1  # nothing feasible: the message says what rules it out


def characteristics_command(args) -> int:
    pressures = [p * KPA for p in args.pressure]
    if args.model == "ideal":
        body = validated(DetailedIn, geometry=geometry_in(args), pressures=pressures, n_points=args.points)
        out = detailed_out(detailed_characteristics(body.geometry.build(), body.pressures, body.n_points))
        head = f"tensile stroke {out.stroke / MM:.2f} mm (rapid estimate {out.rapid_stroke / MM:.2f} mm)"
    else:
        body = validated(IdentifiedCharacteristicsIn, **actuator_fields(args), pressures=pressures,
                         n_points=args.points)
        g, k, _ = body.parts()
        out = identified_characteristics_out(identified_characteristics(g, k, body.pressures, body.n_points))
        head = "tensile stroke " + ", ".join(f"{s / MM:.2f} mm at {p / KPA:g} kPa"
                                             for s, p in zip(out.strokes, pressures, strict=True))
    lines = [head, "mode           p [kPa]   L [mm]    F [N]"]
    for mode, curves in out.curves.items():
        for c in curves:
            for L, F in list(zip(c.L, c.F, strict=True))[:: max(1, len(c.L) // 10)]:
                lines.append(f"{mode:14s} {c.pressure / KPA:7.1f} {L / MM:8.2f} {F:9.1f}")
    return emit(args, out, "\n".join(lines))


def step_command(args) -> int:
    body = validated(StepIn, **actuator_fields(args), mode=args.mode, supply_pressure=args.pressure * KPA,
                     L=args.length * MM)
    out = step_out(dynamics.step(body))
    return emit(args, out, f"{args.mode}, {args.pressure:g} kPa step at L = {args.length:g} mm: "
                           f"t99 = {out.t99 * 1e3:.2f} ms, force {out.F_initial:.1f} -> {out.F_final:.1f} N")


def simulate_command(args) -> int:
    ports = {}
    for port, kpa, at in args.supply:
        if port in ports:
            raise CliError("--supply", f"port {port} is given twice")
        if at >= args.duration > 0:  # a step the simulation never reaches (a bad duration is refused below)
            raise CliError("--supply", f"the step at {at:g} s comes {'at' if at == args.duration else 'after'} the "
                                       f"end of the simulation (--duration {args.duration:g} s)")
        ports[port] = {"type": "step", "final": kpa * KPA, "time": at}
    body = validated(SimulateIn, **actuator_fields(args),
                     load={"mass": args.mass, "stiffness": args.stiffness * UNITS["stiffness"]["N/mm"],
                           "spring_length": args.spring_length * MM, "damping": args.damping,
                           "external_force": {"type": "constant", "value": args.force}},
                     supply_pressures=ports, duration=args.duration, L0=args.length * MM, n_samples=args.samples)
    out = simulate_out(dynamics.simulate(body))
    lines = ["t [s]      L [mm]    F [N]   p_c   p_i   p_e [kPa]"]
    for j in range(0, len(out.t), max(1, len(out.t) // 20)):
        lines.append(f"{out.t[j]:7.4f} {out.L[j] / MM:9.3f} {out.F[j]:8.1f} {out.p_c[j] / KPA:5.1f} "
                     f"{out.p_i[j] / KPA:5.1f} {out.p_e[j] / KPA:5.1f}")
    lines += [f"warning: {w.code}: {w.message}" for w in out.warnings]
    return emit(args, out, "\n".join(lines))
