"""The measured-data loop on the independent bench's cases (tests/support/bench.py): time, what it named,
and its held-out error against the noise floor, for every situation of a real bench.

    python benchmarks/loop_bench_cases.py [--sizes 600 6000] [--seeds 0 1] [--situations clean pauses ...]

Each campaign is made by the bench's own code (its own eq. (7) and eq. (21), other actuators than the
prototype), written as a bench file and read by the importer, then run through the loop with the
default candidates. The baseline in the same run is one plain fit of the identified model on the same
campaign: ``x fit`` is the loop's time over it. ``floor`` is the RMSE of the bench's true model against
the recorded force on the loop's held-out samples; ``/ floor`` the loop's final held-out RMSE over it.
Targets (issue 31): the slowest 600-sample case <= 5 s, the slowest 6 000-sample case <= 20 s.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests.support.bench, from a checkout

import bifac3_model as bm  # noqa: E402
from app.csv_import import CsvError, parse_csv  # noqa: E402
from bifac3_model.identification.static_loop import fit  # noqa: E402
from tests.support import bench  # noqa: E402


def run_case(situation: str, size: int, seed: int) -> dict:
    text, truth = bench.campaign(situation, size, seed)
    out = {"case": f"{situation} n={truth['n']} seed={seed}", "expected": truth.get("expected_library_effects")}
    try:
        data = parse_csv(text.encode())
    except CsvError as exc:
        return out | {"note": f"refused by the importer: {str(exc)[:90]}"}
    g = bm.Geometry(*bench.declared_geometry(truth))
    t0 = time.perf_counter()
    fit(data, g)
    base = time.perf_counter() - t0
    t0 = time.perf_counter()
    try:
        rep = bm.run_loop(data, g)
    except bm.Bifac3Error as exc:
        return out | {"seconds": time.perf_counter() - t0, "fit": base, "note": f"{type(exc).__name__}: "
                                                                                 f"{str(exc)[:90]}"}
    seconds = time.perf_counter() - t0
    at = np.searchsorted(np.round(data.t, 6), np.round(rep.heldout.t, 6))
    floor = float(np.sqrt(np.mean((rep.heldout.F - truth["arrays"]["F_model_at_recorded"][at]) ** 2)))
    return out | {"seconds": seconds, "fit": base, "named": [a["name"] for a in rep.added],
                  "ratio": rep.heldout_after.rmse / floor}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[600, 6000])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    parser.add_argument("--situations", nargs="+", default=list(bench.SITUATIONS))
    args = parser.parse_args()
    print(f"{'case':34s} {'loop [s]':>9s} {'x fit':>7s} {'/ floor':>8s}  named (expected)")
    slowest: dict[int, float] = {}
    for size in args.sizes:
        for situation in args.situations:
            for seed in args.seeds:
                r = run_case(situation, size, seed)
                if "seconds" in r:
                    slowest[size] = max(slowest.get(size, 0.0), r["seconds"])
                seconds = f"{r['seconds']:9.1f} {r['seconds'] / r['fit']:7.1f}" if "seconds" in r else " " * 17
                ratio = f"{r['ratio']:8.2f}" if "ratio" in r else " " * 8
                what = r.get("note") or f"{r['named']} ({r['expected']})"
                print(f"{r['case']:34s} {seconds} {ratio}  {what}", flush=True)
    for size, s in slowest.items():
        print(f"slowest at size {size}: {s:.1f} s")


if __name__ == "__main__":
    main()
