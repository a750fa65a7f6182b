"""CSV import (and the one writer) of test-bench data: static campaigns and recorded transients.

Header: one column per quantity, the unit as a suffix after an underscore: ``t_s`` (or ``t_ms``),
``L_mm`` or ``L_m``, ``p_c_kPa`` / ``_Pa`` / ``_bar`` / ``_MPa`` / ``_psi`` (gauge), the same for
``p_i`` and ``p_e``, and ``F_N`` / ``_kN`` / ``_lbf``. Canonical: ``t_s,L_mm,p_c_kPa,p_i_kPa,p_e_kPa,F_N``.

A file with a ``run`` column or a ``ps_c``, ``ps_i`` or ``ps_e`` column is a transient file: recorded
supply transients, ``run`` the integer id of each sample's run (time restarts in each run, the
samples of a run are contiguous), ``ps_*`` the supply pressure upstream of each port's valve (units
as the pressures). Canonical: ``run,t_s,L_mm,p_c_kPa,p_i_kPa,p_e_kPa,F_N,ps_c_kPa,ps_i_kPa,ps_e_kPa``.

Rows are numbered as lines of the file (the header is line 1). Values must lie within the bounds the
JSON API applies (:mod:`app.schemas`). The whole file is parsed and checked before anything is
stored: an error leaves nothing behind.
"""

from __future__ import annotations

import csv
import math
import re

import bifac3_model as bm
from bifac3_model.identification.dataset import MAX_RUN_ID

from .schemas import (
    MAX_CAMPAIGN_VALUE,
    MAX_GAUGE,
    MAX_LENGTH,
    MAX_RECORDED_TIME,
    MAX_SAMPLES,
    MIN_GAUGE,
    MIN_LENGTH,
)
from .units import UNITS, split_unit

MAX_BYTES = 5_000_000
"""Largest CSV accepted [bytes]."""
MAX_ROWS = 100_000
"""Largest number of samples accepted."""
MAX_RUN_SAMPLES = MAX_SAMPLES
"""Largest number of samples of one run of a transient file (what POST /api/v1/identified/replay takes)."""

COLUMNS = {"t": "time", "L": "length", "p_c": "pressure", "p_i": "pressure", "p_e": "pressure", "F": "force"}
"""Column name -> quantity (its units in :data:`app.units.UNITS`) of a static campaign."""
SUPPLY_COLUMNS = {"ps_c": "pressure", "ps_i": "pressure", "ps_e": "pressure"}
"""The supply pressures of a transient file."""
TRANSIENT_COLUMNS = COLUMNS | SUPPLY_COLUMNS
"""Columns with a unit of a transient file (which also has ``run``, without a unit)."""
RUN_COLUMN = "run"
CANONICAL_UNITS = {"t": "s", "L": "mm", "p_c": "kPa", "p_i": "kPa", "p_e": "kPa", "F": "N"}
CANONICAL_HEADER = ",".join(f"{q}_{u}" for q, u in CANONICAL_UNITS.items())
"""``t_s,L_mm,p_c_kPa,p_i_kPa,p_e_kPa,F_N``"""
TRANSIENT_CANONICAL_UNITS = CANONICAL_UNITS | {q: "kPa" for q in SUPPLY_COLUMNS}
TRANSIENT_HEADER = ",".join([RUN_COLUMN, *(f"{q}_{u}" for q, u in TRANSIENT_CANONICAL_UNITS.items())])
"""``run,t_s,L_mm,p_c_kPa,p_i_kPa,p_e_kPa,F_N,ps_c_kPa,ps_i_kPa,ps_e_kPa``"""

_COMMON_BOUNDS = ({"L": (MIN_LENGTH, MAX_LENGTH), "F": (-MAX_CAMPAIGN_VALUE, MAX_CAMPAIGN_VALUE)}
                  | {q: (MIN_GAUGE, MAX_GAUGE) for q in ("p_c", "p_i", "p_e", *SUPPLY_COLUMNS)})
BOUNDS = {
    "static": _COMMON_BOUNDS | {"t": (-MAX_CAMPAIGN_VALUE, MAX_CAMPAIGN_VALUE)},
    "transient": _COMMON_BOUNDS | {"t": (-MAX_RECORDED_TIME, MAX_RECORDED_TIME)},
}
"""Kind -> column -> (lowest, highest) value accepted [SI], as the JSON schemas bound them
(a static campaign's time as POST /api/v1/identified/fit takes it, a run's as the replay does)."""
_WHAT = {"t": "the time", "L": "the plate distance", "F": "the force"}


class CsvError(ValueError):
    """A CSV problem, located by line and column; ``problems`` every problem of the file found (itself,
    or each bad line's, up to :data:`MAX_LISTED`)."""

    def __init__(self, message: str, row: int | None = None, column: str | None = None):
        self.row, self.column = row, column
        where = ", ".join(x for x in (f"line {row}" if row else "", f"column {column!r}" if column else "") if x)
        super().__init__(f"{where}: {message}" if where else message)
        self.problems: list[CsvError] = [self]


MAX_LISTED = 20
"""Bad lines of a file listed in one refusal (the file is read to its end; the count covers them all)."""


def _refusal(problems: list[CsvError], bad_lines: int) -> CsvError:
    """One error for the bad lines of a file: the first's location, every one listed (up to MAX_LISTED)."""
    if len(problems) == 1:
        return problems[0]
    shown = f" (the first {len(problems)} listed)" if bad_lines > len(problems) else ""
    out = CsvError(f"{bad_lines} lines cannot be read{shown}: " + "; ".join(str(p) for p in problems))
    out.row, out.column, out.problems = problems[0].row, problems[0].column, problems
    return out


_DECIMAL_COMMA = re.compile(r"^[-+]?\d*,\d+(?:[eE][-+]?\d+)?$")


def _not_a_number(cell: str, delimiter: str) -> str:
    """Why ``cell`` is refused, naming the separator and decimal comma the file seems to use."""
    if _DECIMAL_COMMA.match(cell):
        sep = {";": "';'", "\t": "tabs"}.get(delimiter, repr(delimiter))
        return (f"{cell!r} is not a number: the file separates its fields with {sep} and writes decimal commas; "
                "export it with decimal points ('0.5', not '0,5')")
    return f"{cell!r} is not a number"


def dataset_csv(data: bm.Dataset | bm.TransientDataset, digits: int | None = None) -> str:
    """``data`` as CSV with the canonical header (s, mm, kPa gauge, N), the format :func:`parse_csv` reads:
    :data:`CANONICAL_HEADER` for a static campaign, :data:`TRANSIENT_HEADER` for recorded transients.

    ``digits`` significant digits per value; None writes every float exactly (``repr``), so that
    the file reads back to the same arrays. Run ids are written as integers.
    """
    transient = isinstance(data, bm.TransientDataset)
    units, header = (TRANSIENT_CANONICAL_UNITS, TRANSIENT_HEADER) if transient else (CANONICAL_UNITS, CANONICAL_HEADER)
    quantities = TRANSIENT_COLUMNS if transient else COLUMNS
    cell = repr if digits is None else (lambda v: f"{v:.{digits}g}")
    columns = [[cell(float(v)) for v in getattr(data, q) / UNITS[quantities[q]][u]] for q, u in units.items()]
    if transient:
        columns.insert(0, [str(int(i)) for i in data.run_ids])
    rows = (",".join(row) for row in zip(*columns, strict=True))
    return header + "\n" + "".join(row + "\n" for row in rows)


def parse_csv(content: bytes | str, *, max_bytes: int = MAX_BYTES,
              max_rows: int = MAX_ROWS) -> bm.Dataset | bm.TransientDataset:
    """Parse a file into a :class:`~bifac3_model.identification.dataset.Dataset` (static campaign) or a
    :class:`~bifac3_model.identification.dataset.TransientDataset` (a ``run`` or ``ps_*`` column) in SI units,
    or raise CsvError."""
    if isinstance(content, bytes):
        if len(content) > max_bytes:
            raise CsvError(f"the file has {len(content)} bytes; the limit is {max_bytes}")
        try:
            text = content.decode("utf-8-sig")
        except UnicodeDecodeError as exc:
            raise CsvError(f"the file is not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    else:
        text = content
    if not text.strip():
        raise CsvError("the file is empty")
    try:
        dialect = csv.Sniffer().sniff(text.split("\n", 1)[0], delimiters=",;\t")
    except csv.Error:
        dialect = csv.excel
    try:
        return _parse_rows(csv.reader(text.splitlines(), dialect), max_rows, dialect.delimiter)
    except csv.Error as exc:
        raise CsvError(f"not readable as CSV ({exc})") from None


def is_transient_header(header: list[str]) -> bool:
    """A ``run`` column, or a ``ps_c`` / ``ps_i`` / ``ps_e`` column with or without a unit."""
    return RUN_COLUMN in header or any(split_unit(h, SUPPLY_COLUMNS) is not None for h in header)


def _parse_rows(reader, max_rows: int, delimiter: str = ",") -> bm.Dataset | bm.TransientDataset:
    header = [h.strip() for h in next(reader)]
    transient = is_transient_header(header)
    quantities = TRANSIENT_COLUMNS if transient else COLUMNS
    bounds = BOUNDS["transient" if transient else "static"]
    seen: dict[str, int] = {}
    factors: dict[str, tuple[int, float, str]] = {}
    for j, name in enumerate(header):
        if name in seen:
            raise CsvError(f"the header names {name!r} twice (columns {seen[name] + 1} and {j + 1})", 1, name)
        seen[name] = j
        split = split_unit(name, quantities)
        if split is None or split[1] is None:
            continue
        quantity, unit = split
        table = UNITS[quantities[quantity]]
        if unit not in table:
            raise CsvError(f"unknown unit {unit!r} for {quantity}; use one of {', '.join(table)}", 1, name)
        if quantity in factors:
            raise CsvError(f"{quantity} is given twice ({factors[quantity][2]!r} and {name!r})", 1, name)
        factors[quantity] = (j, table[unit], name)
    missing = [f"{q}_<unit>" for q in quantities if q not in factors]
    if transient and RUN_COLUMN not in seen:
        missing.insert(0, RUN_COLUMN)
    if missing:
        what = ("a transient file (it has a run or ps_* column) needs every column: " if transient else "")
        raise CsvError(f"{what}missing column(s) " + ", ".join(missing) + "; the canonical header is "
                       + (TRANSIENT_HEADER if transient else CANONICAL_HEADER), 1, missing[0])
    columns: dict[str, list[float]] = {q: [] for q in quantities}
    runs = _RunChecker(factors["t"][2]) if transient else None
    problems: list[CsvError] = []
    bad_lines = 0
    for line, row in enumerate(reader, start=2):
        if not row or all(not c.strip() for c in row):
            continue
        if len(columns["t"]) >= max_rows:
            raise CsvError(f"more than {max_rows} samples; the limit is {max_rows}", line)
        try:
            values = _row_values(row, header, factors, bounds, line, delimiter)
            run_id = _run_id(row[seen[RUN_COLUMN]].strip(), line) if transient else None
            if runs is not None and not problems:
                runs.add(line, run_id, values["t"], row[factors["t"][0]].strip())
        except CsvError as exc:
            bad_lines += 1
            if len(problems) < MAX_LISTED:
                problems.append(exc)
            continue
        for q, v in values.items():
            columns[q].append(v)
    if problems:
        raise _refusal(problems, bad_lines)
    if runs is None:
        if len(columns["t"]) < 10:
            raise CsvError(f"only {len(columns['t'])} samples; at least 10 are needed")
        return bm.Dataset(**columns)
    runs.finish()
    try:
        return bm.TransientDataset(runs.ids, **columns)
    except bm.InvalidInputError as exc:  # every check above is the library's, by line: not expected
        raise CsvError(str(exc)) from None


def _row_values(row, header, factors, bounds, line: int, delimiter: str) -> dict[str, float]:
    """The SI values of one line, or the CsvError of its first bad cell."""
    if len(row) != len(header):
        raise CsvError(f"has {len(row)} fields; the header has {len(header)}", line)
    values = {}
    for q, (j, factor, name) in factors.items():
        cell = row[j].strip()
        try:
            value = float(cell)
        except ValueError:
            raise CsvError(_not_a_number(cell, delimiter), line, name) from None
        if not math.isfinite(value):
            raise CsvError(f"{cell!r} is not a finite number", line, name)
        _check_bounds(q, value * factor, cell, factor, name, bounds[q], line)
        values[q] = value * factor
    return values


def _check_bounds(q: str, value: float, cell: str, factor: float, name: str, bound: tuple[float, float],
                  line: int) -> None:
    lo, hi = bound
    if lo <= value <= hi:
        return
    unit = name.rsplit("_", 1)[1]
    if q.startswith(("p_", "ps_")):
        if value <= -bm.P_ATM:
            raise CsvError("the gauge pressure is below -1 atm (absolute pressure <= 0)", line, name)
        if value < lo:
            raise CsvError(f"the gauge pressure {cell} {unit} is below -1 atm + 1 kPa ({lo / factor:.6g} {unit}): "
                           "the absolute pressure would be under 1 kPa", line, name)
        raise CsvError(f"the gauge pressure {cell} {unit} is above the {hi / factor:.6g} {unit} accepted", line, name)
    raise CsvError(f"{_WHAT[q]} must lie in [{lo / factor:.6g}, {hi / factor:.6g}] {unit}; got {cell}", line, name)


def _run_id(cell: str, line: int) -> int:
    """A run id: a non-negative integer (``3`` or ``3.0``) up to MAX_RUN_ID."""
    try:
        value = int(cell)
    except ValueError:
        try:
            number = float(cell)
        except ValueError:
            number = math.nan
        if not (math.isfinite(number) and number.is_integer()):
            raise CsvError(f"{cell!r} is not an integer run id", line, RUN_COLUMN) from None
        value = int(number)
    if not 0 <= value <= MAX_RUN_ID:
        raise CsvError(f"the run id {cell} must lie in [0, {MAX_RUN_ID}]", line, RUN_COLUMN)
    return value


class _RunChecker:
    """The structure of a transient file, checked row by row so that an error names its line: the
    samples of a run contiguous, at least 2 and at most MAX_RUN_SAMPLES of them, time strictly
    increasing within a run (what :class:`~bifac3_model.identification.dataset.TransientDataset` requires)."""

    def __init__(self, time_column: str):
        self.time_column = time_column
        self.ids: list[int] = []
        self.first_line: dict[int, int] = {}
        self.current: int | None = None
        self.count = 0
        self.previous: tuple[int, float, str] = (0, 0.0, "")

    def add(self, line: int, run_id: int, t: float, t_cell: str) -> None:
        if run_id != self.current:
            if run_id in self.first_line:
                raise CsvError(f"run {run_id} reappears after run {self.current} (its samples start at line "
                               f"{self.first_line[run_id]}): the samples of a run must be contiguous", line, RUN_COLUMN)
            self._close()
            self.first_line[run_id], self.current, self.count = line, run_id, 0
        else:
            prev_line, prev_t, prev_cell = self.previous
            if t <= prev_t:
                how = "repeats" if t == prev_t else "goes backwards"
                raise CsvError(f"the time {how} within run {run_id} ({t_cell} after {prev_cell} on line {prev_line}); "
                               "it must increase strictly within a run", line, self.time_column)
        self.count += 1
        if self.count > MAX_RUN_SAMPLES:
            raise CsvError(f"run {run_id} has more than {MAX_RUN_SAMPLES} samples; the limit per run is "
                           f"{MAX_RUN_SAMPLES}", line, RUN_COLUMN)
        self.ids.append(run_id)
        self.previous = (line, t, t_cell)

    def _close(self) -> None:
        if self.current is not None and self.count < 2:
            raise CsvError(f"run {self.current} has a single sample; a run needs at least 2",
                           self.first_line[self.current], RUN_COLUMN)

    def finish(self) -> None:
        if self.current is None:
            raise CsvError("the file ends after its header: a transient file needs at least one run "
                           "(of at least 2 samples)", 1, RUN_COLUMN)
        self._close()
