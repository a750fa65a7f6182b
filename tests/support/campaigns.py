"""A bench file of the size that kept a worker busy: the long loop of the bounded-work tests and of
benchmarks/cancel_loops.py."""

import numpy as np

import bifac3_model as bm
from app.csv_import import dataset_csv

GEOMETRY = {"r_e": 0.0658, "r_i": 0.0601, "r_c": 0.0501, "L_fe": 0.0856, "L_fc": 0.0856}
LONG_LOOP = {"geometry": GEOMETRY, "candidates": ["friction"]}
"""A loop of ~96 000 samples with one candidate: within the request's budget of samples x candidates,
and seconds long (about 10 s on a 2-core machine)."""


def big_campaign_csv(copies: int = 160) -> str:
    """The prototype's synthetic campaign (598 samples) repeated to ~96 000 samples, each copy later
    in time: a bench file of the size that kept a worker busy for half an hour."""
    P = bm.PROTOTYPE
    d, _ = bm.synthetic_campaign(P.geometry, P.identified, (), seed=3)
    span = float(d.t[-1] - d.t[0]) + 1.0
    parts = [bm.Dataset(t=d.t + k * span, L=d.L, p_c=d.p_c, p_i=d.p_i, p_e=d.p_e, F=d.F) for k in range(copies)]
    t, L, p_c, p_i, p_e, F = (np.concatenate([getattr(p, f) for p in parts]) for f in ("t", "L", "p_c", "p_i", "p_e",
                                                                                        "F"))
    rows = np.column_stack([t, L * 1e3, p_c / 1e3, p_i / 1e3, p_e / 1e3, F])
    lines = "\n".join(f"{a:.3f},{b:.4f},{c:.3f},{e:.3f},{f:.3f},{g:.2f}" for a, b, c, e, f, g in rows)
    return dataset_csv(parts[0]).split("\n", 1)[0] + "\n" + lines + "\n"  # the canonical header
