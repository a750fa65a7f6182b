"""Stored campaigns: what is kept of an uploaded CSV, the library's dataset of a stored row, and the
campaigns a fit, a loop or the supply loop works on (stored, or sent inline)."""

from __future__ import annotations

import numpy as np

import bifac3_model as bm

from ..csv_import import CANONICAL_HEADER, parse_csv
from ..schemas import DatasetKind, LoopIn, MeasuredIn, SupplyLoopIn

TRANSIENT_HEADER_TEXT = "run,t_s,L_mm,p_c_kPa,p_i_kPa,p_e_kPa,F_N,ps_c_kPa,ps_i_kPa,ps_e_kPa"
"""The CSV header of recorded transients, as the supply loop's refusal of a static campaign names it."""


def kind_of(d: bm.Dataset | bm.TransientDataset) -> DatasetKind:
    return "transient" if isinstance(d, bm.TransientDataset) else "static"


def build(row: dict) -> bm.Dataset | bm.TransientDataset:
    """The library's dataset of a stored row."""
    if row["kind"] == "transient":
        return bm.TransientDataset.from_dict(row["data"])
    return bm.Dataset(**row["data"])


def summary_of(d: bm.Dataset | bm.TransientDataset) -> dict:
    """What the dataset lists show of it, by kind (the fields of DatasetSummary after `kind`)."""
    if isinstance(d, bm.TransientDataset):
        runs = [d.run(i) for i in d.runs()]
        modes: dict[str, int] = {}
        for r in runs:
            modes[r.mode] = modes.get(r.mode, 0) + r.n
        return {"modes": dict(sorted(modes.items())), "n_runs": len(runs),
                "runs": [{"run": r.run, "mode": r.mode, "n_samples": r.n, "duration": r.duration} for r in runs]}
    modes, counts = np.unique(d.modes(), return_counts=True)
    return {"modes": {str(m): int(c) for m, c in zip(modes, counts, strict=True)}, "sweeps": int(d.sweeps().max() + 1)}


def stored_summary(store, row: dict) -> dict:
    """The row's summary; computed again (and kept) for a dataset stored before summaries were."""
    if row["summary"] is not None:
        return row["summary"]
    full = row if "data" in row else store.get_dataset(row["id"])
    summary = summary_of(build(full))
    store.set_dataset_summary(row["id"], summary)
    return summary


def store_upload(store, name: str, body: bytes) -> tuple[dict, dict]:
    """The CSV ``body`` checked whole (:class:`app.csv_import.CsvError` naming the line and column), then
    stored as ``name``: its row and its SI arrays."""
    data = parse_csv(body)
    arrays, summary = data.as_dict(), summary_of(data)
    return store.create_dataset(name, arrays, kind=kind_of(data), summary=summary), arrays


def static_dataset(store, body: MeasuredIn, field: str = "dataset_id") -> bm.Dataset:
    """The static campaign of ``field`` (a stored dataset's id), or the inline data."""
    key = getattr(body, field)
    if key is None:
        return body.data.build()
    row = store.get_dataset(key)
    if row["kind"] != "static":
        runs = (row["summary"] or {}).get("n_runs")
        raise bm.InvalidInputError(field, f"= {key!r} is a transient dataset (recorded supply transients"
                                          + (f", {runs} runs" if runs else "") + "): the fit and the measured-data "
                                          f"loop need a static campaign (CSV header {CANONICAL_HEADER})")
    return build(row)


def loop_inputs(store, body: LoopIn) -> tuple[bm.Dataset, bm.Dataset | None, bm.Geometry]:
    """The loop's campaign, held-out campaign (or None) and geometry."""
    data, g = static_dataset(store, body), body.geometry.build()
    heldout = static_dataset(store, body, "heldout_dataset_id") if body.heldout_dataset_id else None
    return data, heldout, g


def transient_dataset(store, body: SupplyLoopIn) -> bm.TransientDataset:
    """The recorded transients of ``body.dataset_id`` (a stored dataset's id), or the inline data."""
    if body.dataset_id is None:
        return body.data.build()
    row = store.get_dataset(body.dataset_id)
    if row["kind"] != "transient":
        raise bm.InvalidInputError("dataset_id", f"= {body.dataset_id!r} is a static campaign: the supply loop "
                                   f"needs recorded transients (CSV header {TRANSIENT_HEADER_TEXT})")
    return bm.TransientDataset.from_dict(row["data"])
