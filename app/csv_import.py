"""CSV import (and the one writer) of static test-bench campaigns.

Header: one column per quantity, the unit as a suffix after an underscore: ``t_s`` (or ``t_ms``),
``L_mm`` or ``L_m``, ``p_c_kPa`` / ``_Pa`` / ``_bar`` / ``_MPa`` / ``_psi`` (gauge), the same for
``p_i`` and ``p_e``, and ``F_N`` / ``_kN`` / ``_lbf``. Canonical: ``t_s,L_mm,p_c_kPa,p_i_kPa,p_e_kPa,F_N``.
Rows are numbered as lines of the file (the header is line 1). The whole file is parsed and
checked before anything is stored: an error leaves nothing behind.
"""

from __future__ import annotations

import csv
import math

import bifac3_model as bm

from .units import UNITS, split_unit

MAX_BYTES = 5_000_000
"""Largest CSV accepted [bytes]."""
MAX_ROWS = 100_000
"""Largest number of samples accepted."""

COLUMNS = {"t": "time", "L": "length", "p_c": "pressure", "p_i": "pressure", "p_e": "pressure", "F": "force"}
"""Column name -> quantity (its units in :data:`app.units.UNITS`)."""
CANONICAL_UNITS = {"t": "s", "L": "mm", "p_c": "kPa", "p_i": "kPa", "p_e": "kPa", "F": "N"}
CANONICAL_HEADER = ",".join(f"{q}_{u}" for q, u in CANONICAL_UNITS.items())
"""``t_s,L_mm,p_c_kPa,p_i_kPa,p_e_kPa,F_N``"""


class CsvError(ValueError):
    """A CSV problem, located by line and column."""

    def __init__(self, message: str, row: int | None = None, column: str | None = None):
        self.row, self.column = row, column
        where = ", ".join(x for x in (f"line {row}" if row else "", f"column {column!r}" if column else "") if x)
        super().__init__(f"{where}: {message}" if where else message)


def dataset_csv(data: bm.Dataset, digits: int | None = None) -> str:
    """``data`` as CSV with the canonical header (s, mm, kPa gauge, N), the format :func:`parse_csv` reads.

    ``digits`` significant digits per value; None writes every float exactly (``repr``), so that
    the file reads back to the same arrays.
    """
    factors = [UNITS[COLUMNS[q]][u] for q, u in CANONICAL_UNITS.items()]
    columns = [getattr(data, q) / f for q, f in zip(CANONICAL_UNITS, factors, strict=True)]
    cell = repr if digits is None else (lambda v: f"{v:.{digits}g}")
    rows = (",".join(cell(float(v)) for v in row) for row in zip(*columns, strict=True))
    return CANONICAL_HEADER + "\n" + "".join(row + "\n" for row in rows)


def parse_csv(content: bytes | str, *, max_bytes: int = MAX_BYTES, max_rows: int = MAX_ROWS) -> bm.Dataset:
    """Parse a campaign into a :class:`~bifac3_model.dataset.Dataset` in SI units, or raise CsvError."""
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
        return _parse_rows(csv.reader(text.splitlines(), dialect), max_rows)
    except csv.Error as exc:
        raise CsvError(f"not readable as CSV ({exc})") from None


def _parse_rows(reader, max_rows: int) -> bm.Dataset:
    header = next(reader)
    header = [h.strip() for h in header]
    seen: dict[str, int] = {}
    factors: dict[str, tuple[int, float, str]] = {}
    for j, name in enumerate(header):
        if name in seen:
            raise CsvError(f"the header names {name!r} twice (columns {seen[name] + 1} and {j + 1})", 1, name)
        seen[name] = j
        split = split_unit(name, COLUMNS)
        if split is None or split[1] is None:
            continue
        quantity, unit = split
        table = UNITS[COLUMNS[quantity]]
        if unit not in table:
            raise CsvError(f"unknown unit {unit!r} for {quantity}; use one of {', '.join(table)}", 1, name)
        if quantity in factors:
            raise CsvError(f"{quantity} is given twice ({factors[quantity][2]!r} and {name!r})", 1, name)
        factors[quantity] = (j, table[unit], name)
    missing = [q for q in COLUMNS if q not in factors]
    if missing:
        raise CsvError("missing column(s) " + ", ".join(f"{q}_<unit>" for q in missing)
                       + f"; the canonical header is {CANONICAL_HEADER}", 1)
    columns: dict[str, list[float]] = {q: [] for q in COLUMNS}
    for line, row in enumerate(reader, start=2):
        if not row or all(not c.strip() for c in row):
            continue
        if len(row) != len(header):
            raise CsvError(f"has {len(row)} fields; the header has {len(header)}", line)
        if len(columns["t"]) >= max_rows:
            raise CsvError(f"more than {max_rows} samples; the limit is {max_rows}", line)
        for q, (j, factor, name) in factors.items():
            cell = row[j].strip()
            try:
                value = float(cell)
            except ValueError:
                raise CsvError(f"{cell!r} is not a number", line, name) from None
            if not math.isfinite(value):
                raise CsvError(f"{cell!r} is not a finite number", line, name)
            columns[q].append(value * factor)
        if columns["L"][-1] <= 0:
            raise CsvError(f"the plate distance must be positive; got {row[factors['L'][0]]!r}", line, factors["L"][2])
        for q in ("p_c", "p_i", "p_e"):
            if columns[q][-1] <= -bm.P_ATM:
                raise CsvError("the gauge pressure is below -1 atm (absolute pressure <= 0)", line, factors[q][2])
    if len(columns["t"]) < 10:
        raise CsvError(f"only {len(columns['t'])} samples; at least 10 are needed")
    return bm.Dataset(**columns)
