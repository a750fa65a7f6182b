"""Command line: ``bifac3 serve | size | characteristics | step | simulate | fit | loop | study |
supply-loop | synth | users | export | report``.

Inputs in engineering units (lengths always in mm; kPa, N, kg), outputs in engineering units,
``--json`` for machine output (the API's JSON, SI). Every command calls the same service as the
corresponding endpoint (:mod:`app.services`) and prints the same answer (:mod:`app.answers`); units are
converted here, with the factors of :mod:`app.units`. A bad input is one line on stderr,
``error: OPTION: reason``, and exit code 2; a computation that failed (or, for ``size``, found nothing
feasible) exits with 1. Notes (``note: ...``, standard error) are printed only when the command
succeeded, after its result.

* :mod:`.common` - errors, typed values, the actuator options, the printed result.
* :mod:`.design` - size, characteristics, step, simulate.
* :mod:`.measured` - fit, loop, supply-loop, synth.
* :mod:`.studies` - study.
* :mod:`.server` - serve, users, export, report.
* :mod:`.parser` - the parser and every command's options.
"""

from __future__ import annotations

import sys

from pydantic import ValidationError

import bifac3_model as bm

from ..units import engineering_text
from .common import CliError, library_error, validation_error
from .parser import build_parser
from .server import serve_banner

__all__ = ["build_parser", "main", "serve_banner"]


def one_line(text: str) -> str:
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
        message = str(validation_error(exc))
    except bm.ComputeBudgetError as exc:
        message = f"--duration: {exc}"
    except bm.InvalidInputError as exc:
        message = str(library_error(exc))
    except bm.SolverError as exc:
        print(f"error: the computation failed: {engineering_text(one_line(exc))}", file=sys.stderr)
        return 1
    except ValueError as exc:  # any other input the library refused
        message = str(exc)
    print(f"error: {engineering_text(one_line(message))}", file=sys.stderr)  # the library speaks SI
    return 2

