"""Shared test helpers."""

import bifac3_model as bm

CANONICAL_HEADER = "t_s,L_mm,p_c_kPa,p_i_kPa,p_e_kPa,F_N\n"


def dataset_csv(d: bm.Dataset) -> str:
    """A dataset as a CSV file with the canonical header (mm, kPa, N), full precision."""
    rows = zip(d.t, d.L * 1e3, d.p_c / 1e3, d.p_i / 1e3, d.p_e / 1e3, d.F, strict=True)
    return CANONICAL_HEADER + "".join(",".join(repr(float(v)) for v in r) + "\n" for r in rows)
