"""The command line's parser: argparse with one-line errors and negative numbers taken as values, and
every command's options."""

from __future__ import annotations

import argparse
import json
import re
import sys
import textwrap

import bifac3_model as bm
from bifac3_model.model.effects import LIBRARY
from bifac3_model.modes import MODES

from ..quantities import help_text
from ..units import UNITS, engineering
from ..version import package_version
from .common import (
    DEFAULT_PRESET,
    GEOMETRY_KEYS,
    IDENTIFIED_SI_UNITS,
    KPA,
    MAX_PORT,
    MM,
    NEGATIVE_NUMBER,
    integer,
    number,
    supply_step,
)
from .design import characteristics_command, simulate_command, size_command, step_command
from .measured import effect_parameters, fit_command, loop_command, supply_loop_command, synth_command, synth_default
from .server import export_command, report_command, serve_command, users_command
from .studies import TOLERANCE_UNITS, range_option, study_command, target_option, tolerance_option, working_point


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


def _settings_epilog() -> str:
    from ..settings import Settings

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

    p = command("serve", serve_command, "start the API and dashboard", json_out=False, epilog=_settings_epilog(),
                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--host", default="127.0.0.1",
                   help="address to listen on; 0.0.0.0 or :: for all interfaces (default: %(default)s)")
    p.add_argument("--port", type=integer(1, MAX_PORT, "a TCP port"), default=8000,
                   help=f"TCP port, 1 to {MAX_PORT} (default: %(default)s)")
    p.add_argument("--workers", type=integer(1), default=1,
                   help="worker processes, each with its own socket (default: %(default)s)")
    p.add_argument("--no-access-log", action="store_true",
                   help="do not log every request (default: log them)")

    p = command("size", size_command, "rapid design: size (r, L_f) for the application's requirements; "
                               "exit code 1 when nothing meets them")
    p.add_argument("--tensile-force", type=number, metavar="N", required=True,
                   help=help_text("rapid.tensile_force"))
    p.add_argument("--stroke", type=number, metavar="MM", required=True, help=help_text("rapid.stroke"))
    p.add_argument("--compressive-force", type=number, metavar="N", default=0.0,
                   help=help_text("rapid.compressive_force") + " (default: %(default)s, none)")
    p.add_argument("--mode", choices=("a", "b"), default="a", help="compression mode (default: %(default)s)")
    p.add_argument("--pressure", type=number, metavar="KPA", required=True, help=help_text("rapid.supply_pressure"))
    p.add_argument("--max-diameter", type=number, metavar="MM",
                   help=help_text("rapid.max_outer_diameter") + " (default: no limit)")
    p.add_argument("--max-length", type=number, metavar="MM",
                   help=help_text("rapid.max_length") + " (default: no limit)")
    p.add_argument("--criterion", choices=("smallest_diameter", "shortest", "smallest_volume"),
                   default="smallest_diameter", help="which feasible point to recommend (default: %(default)s)")
    p.add_argument("--safety-factor", type=number, default=1.0,
                   help=help_text("rapid.safety_factor") + " (default: %(default)s)")

    p = command("characteristics", characteristics_command, "static characteristics of the three modes")
    actuator(p)
    p.add_argument("--model", choices=("ideal", "identified"), default="ideal",
                   help="force model: ideal, eq. (16), from the geometry alone, or identified, eq. (21), with "
                        "the preset's identified parameters (default: %(default)s)")
    p.add_argument("--pressure", type=number, metavar="KPA", action="append", required=True,
                   help="supply pressure [kPa], repeatable")
    p.add_argument("--points", type=int, default=100, help="points per curve (default: %(default)s)")

    p = command("step", step_command, "isometric step response and t99 (Table 1)")
    actuator(p)
    p.add_argument("--mode", choices=tuple(MODES), required=True, help="operating mode (chambers supplied)")
    p.add_argument("--pressure", type=number, metavar="KPA", required=True, help=help_text("step.supply_pressure"))
    p.add_argument("--length", type=number, metavar="MM", required=True, help=help_text("step.L"))

    p = command("simulate", simulate_command, "the actuator driving a mass-spring-damper")
    actuator(p)
    p.add_argument("--mass", type=number, metavar="KG", required=True, help=help_text("load.mass"))
    p.add_argument("--stiffness", type=number, metavar="N/MM", default=0.0,
                   help=help_text("load.stiffness") + " (default: %(default)s)")
    p.add_argument("--spring-length", type=number, metavar="MM", default=0.0,
                   help=help_text("load.spring_length") + " (default: %(default)s)")
    p.add_argument("--damping", type=number, metavar="N*S/M", default=0.0,
                   help=help_text("load.damping") + " (default: %(default)s)")
    p.add_argument("--force", type=number, metavar="N", default=0.0,
                   help="constant external force, extending [N] (default: %(default)s)")
    p.add_argument("--supply", type=supply_step, action="append", default=[], metavar="PORT=KPA[@TIME]",
                   help="supply step of port c, i or e to KPA [kPa] at TIME [s], e.g. e=75@0.01; repeatable; "
                        "a port not given is exhausted")
    p.add_argument("--duration", type=number, metavar="S", default=0.5,
                   help=help_text("simulate.duration") + " (default: %(default)s)")
    p.add_argument("--length", type=number, metavar="MM", required=True, help=help_text("simulate.L0"))
    p.add_argument("--samples", type=int, default=501, help="output samples (default: %(default)s)")

    data_help = "CSV file, header like t_s,L_mm,p_c_kPa,p_i_kPa,p_e_kPa,F_N (other units by suffix)"
    for name, func, help_ in (("fit", fit_command, "fit the identified parameters to a CSV campaign"),
                              ("loop", loop_command, "the measured-data loop on a CSV campaign")):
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

    p = command("study", study_command, "a study of many actuators: 'tolerance' draws them around the design with the "
                                 "given standard deviations (force and t99 distributions at each working point); "
                                 "'sensitivity' gives Sobol indices or Morris screening over ranges of the design "
                                 "quantities; 'pareto' the Pareto-optimal designs for requirements; 'valves' the "
                                 "smallest port conductances meeting target t99s")
    p.add_argument("kind", choices=("tolerance", "sensitivity", "pareto", "valves"), help="the study")
    actuator(p)
    p.add_argument("--samples", type=integer(2), help="tolerance: actuators drawn (default 10000); sensitivity: "
                                                       "Sobol's N, a power of 2 (default 1024), or Morris's "
                                                       "trajectories (default 50)")
    p.add_argument("--tolerance", type=tolerance_option, action="append", metavar="NAME=SD",
                   help="tolerance: standard deviation of a design quantity, repeatable: " + ", ".join(
                       f"{n} [{u}]" for n, (u, _) in TOLERANCE_UNITS.items()))
    p.add_argument("--range", type=range_option, action="append", metavar="NAME=LOW:HIGH",
                   help="sensitivity: an input varied uniformly over [LOW, HIGH], units as --tolerance; repeatable")
    p.add_argument("--method", choices=("sobol", "morris"), default="sobol", help="sensitivity (default: %(default)s)")
    p.add_argument("--point", type=working_point, action="append", metavar="MODE:L_MM:KPA",
                   help="tolerance, sensitivity: a working point: mode, plate distance [mm], supply pressure [kPa]; "
                        "repeatable")
    p.add_argument("--objective", action="append", choices=("outer_diameter", "length", "tensile_force",
                                                            "compressive_force", "t99", "air_per_cycle"),
                   help="pareto: an objective, repeatable (default: outer_diameter and t99)")
    p.add_argument("--tensile-force", type=number, metavar="N", help="pareto: " + help_text("rapid.tensile_force"))
    p.add_argument("--stroke", type=number, metavar="MM", help="pareto: " + help_text("rapid.stroke"))
    p.add_argument("--compressive-force", type=number, metavar="N", default=0.0, help="pareto: smallest push [N]")
    p.add_argument("--mode", choices=("a", "b"), default="a", help="pareto: compression mode (default: %(default)s)")
    p.add_argument("--pressure", type=number, metavar="KPA", help="pareto, valves: supply pressure [kPa]")
    p.add_argument("--max-diameter", type=number, metavar="MM", help="pareto: " + help_text("rapid.max_outer_diameter"))
    p.add_argument("--max-length", type=number, metavar="MM", help="pareto: " + help_text("rapid.max_length"))
    p.add_argument("--safety-factor", type=number, default=1.0, help="pareto: on the forces (default: %(default)s)")
    p.add_argument("--response-time", type=number, metavar="MS",
                   help="pareto: " + help_text("rapid.response_time", "ms"))
    p.add_argument("--population", type=integer(4, 1000), default=48, help="pareto (default: %(default)s)")
    p.add_argument("--generations", type=integer(1, 2000), default=60, help="pareto (default: %(default)s)")
    p.add_argument("--target", type=target_option, action="append", metavar="MODE=MS",
                   help="valves: target t99 of a mode [ms], repeatable")
    p.add_argument("--length", type=number, metavar="MM", help="valves: plate distance of the step [mm]")
    p.add_argument("--seed", type=integer(0), default=0, help="of the random draws (default: %(default)s)")
    p.add_argument("--progress", action="store_true", help="a progress bar on standard error")

    p = command("supply-loop", supply_loop_command, "the supply loop on recorded transients: fit the ports, find the "
                                             "supply effects the records show (valves, tubes, leaks...)")
    p.add_argument("data", metavar="DATA", help="CSV of recorded runs, header like run,t_s,L_mm,p_c_kPa,p_i_kPa,"
                                                "p_e_kPa,F_N,ps_c_kPa,ps_i_kPa,ps_e_kPa (other units by suffix)")
    actuator(p)
    p.add_argument("--identified", metavar="FILE|JSON", help="the identified parameters for the forces: a JSON file "
                                                            "or inline object of k [N/mm], c_m [mm], c_e, c_c [deg] "
                                                            "(unit suffixes as --geometry); default: the preset's")
    p.add_argument("--heldout-run", type=integer(0), action="append", metavar="RUN",
                   help="a run id held out of the fits, repeatable (default: every 4th run)")
    p.add_argument("--candidate", action="append", metavar="EFFECT",
                   help="restrict the candidate supply effects, repeatable (default: all the runs can show)")
    p.add_argument("--figures", metavar="FILE", help="also write the figures (measured vs model per run) as HTML")
    p.add_argument("--progress", action="store_true", help="report progress on standard error")

    noise = bm.Noise()
    p = command("synth", synth_command, "write a synthetic test-bench campaign (CSV, canonical header) to try the "
                                 "measured-data loop without a bench", json_out=False)
    actuator(p)
    for name, si_unit in IDENTIFIED_SI_UNITS.items():
        unit, factor = engineering(si_unit)
        value = getattr(bm.PRESETS[DEFAULT_PRESET].identified, name) / factor
        p.add_argument("--" + name.replace("_", "-"), type=number, metavar=unit.upper(),
                       help=f"identified parameter {name} [{unit}], eqs. (18)-(20) (default: the preset's; "
                            f"{DEFAULT_PRESET}: {value:.4g})")
    p.add_argument("--effect", action="append", default=[], metavar="NAME=V1[,V2]",
                   help="inject an effect the model lacks, values in these units: "
                        + "; ".join(f"{n}={effect_parameters(n)}" for n in LIBRARY)
                        + "; repeatable; see --list-effects")
    p.add_argument("--list-effects", action="store_true", help="list the effects, their parameters and units")
    p.add_argument("--noise-force", type=number, metavar="N", default=noise.F,
                   help="force noise, standard deviation [N] (default: %(default)s)")
    p.add_argument("--noise-length", type=number, metavar="MM", default=noise.L / MM,
                   help="length noise, standard deviation [mm] (default: %(default)s)")
    p.add_argument("--noise-pressure", type=number, metavar="KPA", default=noise.p / KPA,
                   help="pressure noise, standard deviation [kPa] (default: %(default)s)")
    p.add_argument("--pressure", type=number, metavar="KPA", action="append",
                   help="supply pressure level [kPa], repeatable (default: "
                        + ", ".join(f"{v / KPA:g}" for v in synth_default("pressures")) + ")")
    p.add_argument("--mode", action="append", choices=tuple(MODES),
                   help="operating mode, repeatable (default: all three)")
    p.add_argument("--seed", type=integer(0), default=0, help="seed of the noise, >= 0 (default: %(default)s)")
    p.add_argument("-o", "--output", help="file to write (default: standard output)")

    p = command("users", users_command, "API users for BIFAC3_AUTH=token: add one (its token is printed once, alone on "
                                 "the last line), list them, revoke one", json_out=False)
    p.add_argument("action", choices=("add", "list", "revoke"))
    p.add_argument("name", metavar="NAME", nargs="?", help="the user (add, revoke)")
    p.add_argument("--admin", action="store_true", help="add: the user sees and changes every user's designs")
    p.add_argument("--database", help="database path or URL (default: BIFAC3_DATABASE)")

    p = command("export", export_command, "export a saved design as JSON", json_out=False)
    p.add_argument("design", metavar="DESIGN", help="design id")
    p.add_argument("--database", help="database path or URL (default: BIFAC3_DATABASE)")
    p.add_argument("-o", "--output", help="file to write (default: standard output)")

    p = command("report", report_command, "write a saved design's printable report: one HTML file that opens with no "
                                   "server (print it to PDF from the browser)", json_out=False)
    p.add_argument("design", metavar="DESIGN", help="design id")
    p.add_argument("--database", help="database path or URL (default: BIFAC3_DATABASE)")
    p.add_argument("--out", metavar="FILE", help="file to write (default: NAME-report.html, the design's name with "
                                                 "anything but letters, digits, - and _ as _)")
    return parser
