"""Benchmark of the supply loop (bifac3_model.identification.supply_loop.run.run_supply_loop) on 24 recorded runs.

    python benchmarks/bench_supply_loop.py [--effect NAME=V1[,V2]] [--repeat N]

24 isometric step tests of 0.3 s at 1 kHz (the prototype; tension, compression A and B at 75 and
150 kPa, L/L_f = 0.82, 0.86, 0.90, 0.94; 200 Pa of noise on every pressure) with a leaking central
chamber (2e-8 m^3/(s Pa)) unless told otherwise, every candidate the runs can show, every 4th run
held out. Baseline in the same run: one batch replay of the 24 runs (what each evaluation of a
fit costs). Target (supply-loop issue): a loop on 24 runs <= 30 s.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time

import numpy as np

import bifac3_model as bm
from bifac3_model.identification.supply_loop.fit import _Problem
from bifac3_model.identification.supply_loop.run import run_supply_loop
from bifac3_model.identification.testbench import synthetic_transient_campaign
from bifac3_model.supply.effects import SUPPLY_LIBRARY, SupplyEffect

TARGET = 30.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--effect", default="leak_c=2e-8", help="injected supply effect, NAME=V1[,V2] (SI)")
    parser.add_argument("--repeat", type=int, default=1)
    args = parser.parse_args()
    name, _, values = args.effect.partition("=")
    if name not in SUPPLY_LIBRARY:
        parser.error(f"unknown supply effect {name!r}")
    effect = SupplyEffect(name, tuple(float(v) for v in values.split(",")))
    P = bm.PROTOTYPE
    g, k, s = P.geometry, P.identified, P.supply
    data = synthetic_transient_campaign(g, k, s, supply_pressures=(75e3, 150e3),
                                        reduced_lengths=(0.82, 0.86, 0.9, 0.94), seed=1, supply_effects=(effect,))
    runs = list(data.runs())
    assert len(runs) == 24 and data.run(0).n == 301
    pb = _Problem(data, g, s, (), (), (), runs, 4)
    pb.model(pb.v0[None])  # compile
    t0 = time.perf_counter()
    pb.model(pb.v0[None])
    base = time.perf_counter() - t0
    print(f"machine: {platform.processor() or platform.machine()}, Python {platform.python_version()}, "
          f"numpy {np.__version__}")
    print(f"baseline: one batch replay of the 24 runs (4 substeps per sample, as the loop's fits): {base * 1e3:.0f} ms")
    times = []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        rep = run_supply_loop(data, g, s, k)
        times.append(time.perf_counter() - t0)
    m = statistics.median(times)
    print(f"supply loop on 24 runs, injected {effect.name} {effect.values}: {m:.1f} s = {m / base:.0f} x the baseline, "
          f"{m / TARGET:.2f} x the {TARGET:.0f} s target")
    print(f"  -> {rep.conclusion}")


if __name__ == "__main__":
    main()
