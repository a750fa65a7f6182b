"""The supply loop on the independent transient bench's cases (tests/support/transient_bench.py): time, what it
named, and its held-out error against the floor, for each supply-side situation of issue 32.

    python benchmarks/supply_loop_bench_cases.py [--seeds 0 1] [--situations nothing dead_time ...] [--size 36]
                                                 [--repeat 3]

Each campaign is made by the bench's own code (its own integrator and physics, actuators of r_e 40 and
75 mm, valves, tubing and gas of its own), written as a bench file and read by the importer, then run
through the supply loop with every candidate and no `supply` given (the start is read off the records).
The baseline in the same run is one plain fit of the loop's baseline parameters on the same campaign:
``x fit`` is the loop's time over it. ``floor`` is the bench's true model (every injected effect)
replayed the same way as the loop's (the library's batch replay at 16 substeps, from the same recorded
inputs and initial pressures) on the loop's held-out runs, as issue 32 defines it (outside the
library, a cracking valve, the loop's own estimate of the noise floor); ``/ floor`` the
loop's final held-out error over it; ``excess`` the error above the floor after over before.
``--repeat N`` runs each loop N times and gives the median time (the campaign is made once).
Targets (issue 32): the 36-run loop at most 60 s (median of 3); the effect named and nothing else,
within 1.3 x the floor; with nothing injected, nothing added; outside the library (cracking),
nothing named and the error above the floor at least halved.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests.support, from a checkout

import bifac3_model as bm  # noqa: E402
from app.csv_import import parse_csv  # noqa: E402
from bifac3_model.identification.supply_loop.fit import (  # noqa: E402
    fit_supply_to_runs,
    heldout_rmse,
    start_from_data,
)
from bifac3_model.identification.supply_loop.run import baseline_parameters, run_supply_loop, split_runs  # noqa: E402
from bifac3_model.model.volumes import DeadVolumes  # noqa: E402
from bifac3_model.supply.effects import SUPPLY_LIBRARY, SupplyEffect  # noqa: E402
from tests.support import transient_bench as tb  # noqa: E402


def true_model(truth: dict) -> tuple[bm.Geometry, bm.IdentifiedParameters, bm.SupplyParameters, tuple]:
    """The bench's truth as the library's objects: geometry, force parameters, supply, supply effects
    (a pure dead time as the library's valve with the shortest opening time it takes)."""
    g = truth["geometry"]
    geometry = bm.Geometry(g["r_e"], g["r_i"], g["r_c"], g["L_fe"], g["L_fc"])
    fields = tb.supply_parameters_fields(truth)
    fields["dead_volumes"] = DeadVolumes(*fields["dead_volumes"])
    effects = []
    for name, values in truth["effects"].items():
        if name not in SUPPLY_LIBRARY:
            continue  # outside the library (a cracking valve): the floor is then the bench's without it
        v = [values[p] for p in SUPPLY_LIBRARY[name].params]
        if name.startswith("valve_"):
            v[1] = max(v[1], 1e-5)
        effects.append(SupplyEffect(name, tuple(v)))
    return geometry, bm.IdentifiedParameters(**truth["params"]), bm.SupplyParameters(**fields), tuple(effects)


def run_case(situation: str, seed: int, size: int, repeat: int = 1) -> dict:
    text, truth = tb.campaign(situation, size, seed)
    data = parse_csv(text.encode())
    geometry, params, supply, effects = true_model(truth)
    out = {"case": f"{situation} seed={seed}", "expected": tuple(truth["expected_library_effects"])}
    train, held, supplied = split_runs(data, None, geometry)
    t0 = time.perf_counter()
    fit_supply_to_runs(data, geometry, start_from_data(data, geometry, train),
                       free=baseline_parameters(data, train, supplied)[0], runs=train)
    base = time.perf_counter() - t0
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        rep = run_supply_loop(data, geometry, None, params)
        times.append(time.perf_counter() - t0)
    seconds = statistics.median(times)
    outside = any(name not in SUPPLY_LIBRARY for name in truth["effects"])
    # outside the library no model of the library's is the truth: the floor is the loop's own estimate of it
    floor = rep.noise_floor if outside else heldout_rmse(data, geometry, supply, effects, runs=list(rep.heldout_runs),
                                                         substeps=16)
    return out | {"seconds": seconds, "fit": base, "named": list(rep.effects),
                  "correction": rep.correction is not None, "before": rep.heldout_before,
                  "after": rep.heldout_after, "floor": floor}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    parser.add_argument("--situations", nargs="+", default=list(tb.SITUATIONS))
    parser.add_argument("--size", type=int, default=36, help="training runs (the campaign holds a third more)")
    parser.add_argument("--repeat", type=int, default=1, help="loops per case; the median time is shown")
    args = parser.parse_args()
    print(f"{'case':28s} {'loop [s]':>8s} {'x fit':>6s} {'before':>7s} {'after':>6s} {'floor':>6s} {'/ floor':>7s} "
          f"{'excess':>7s}  named (expected)")
    slowest = 0.0
    for situation in args.situations:
        for seed in args.seeds:
            r = run_case(situation, seed, args.size, args.repeat)
            slowest = max(slowest, r["seconds"])
            named = r["named"] + (["data-driven correction"] if r["correction"] else [])
            print(f"{r['case']:28s} {r['seconds']:8.1f} {r['seconds'] / r['fit']:6.1f} {r['before']:7.0f} "
                  f"{r['after']:6.0f} {r['floor']:6.0f} {r['after'] / r['floor']:7.2f} "
                  f"{(r['after'] - r['floor']) / max(r['before'] - r['floor'], 1e-9):7.2f}  {named} ({r['expected']})",
                  flush=True)
    print(f"slowest: {slowest:.1f} s")


if __name__ == "__main__":
    main()
