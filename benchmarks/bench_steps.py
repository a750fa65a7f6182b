"""Batched isometric step responses against the single-design step_response, in one run.

    python benchmarks/bench_steps.py [--members N] [--single M]

Random valid designs around the prototype (tests/model/test_batch_steps.py's generator: radii, fibre
lengths, identified parameters, conductances, mode, supply pressure 20-300 kPa, L/L_f 0.6-0.98).
Times ``isometric_steps`` on N members in one call (best of 3, after a warm-up call that compiles or
loads the kernel) and ``step_response`` in a loop over the first M of them, with its default compiled
integration (which shares the batch's kernel) and with SciPy's LSODA (an independent integrator),
and prints steps per second of each, the ratios, and the largest |t99 difference| over the M members.
Target (issue 15): >= 10 000 isometric step responses per second on this machine, t99 within 0.1 ms.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

import bifac3_model as bm
from bifac3_model._kernels.threads import THREADS
from bifac3_model.supply.batch_steps import isometric_steps

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tests.support.designs import random_members  # noqa: E402  (the tests' generator of valid designs)

P = bm.PROTOTYPE


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--members", type=int, default=20_000)
    ap.add_argument("--single", type=int, default=40)
    args = ap.parse_args()
    g, k, C, mode, p_s, L = random_members(args.members, seed=11)
    call = dict(mode=mode, supply_pressure=p_s, L=L, conductances=C)
    isometric_steps(P.geometry, P.identified, P.supply, mode="tension", supply_pressure=1e5, L=0.08)  # compile or load
    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        batch = isometric_steps(g, k, P.supply, **call)
        best = min(best, time.perf_counter() - t0)
    m = args.single
    rates, t99 = {}, {}
    for method in (None, "LSODA"):
        t0 = time.perf_counter()
        t99[method] = []
        for i in range(m):
            geometry = bm.Geometry(g.r_e[i], g.r_i[i], g.r_c[i], g.L_fe[i], g.L_fc[i])
            params = bm.IdentifiedParameters(k.k[i], k.c_m[i], k.c_e[i], k.c_c[i])
            supply = replace(P.supply, conductance_c=C[i, 0], conductance_i=C[i, 1], conductance_e=C[i, 2])
            t99[method].append(bm.step_response(geometry, params, supply, mode=str(mode[i]), supply_pressure=p_s[i],
                                                L=L[i], method=method).t99)
        rates[method] = m / (time.perf_counter() - t0)
    rate_batch = args.members / best
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, {THREADS} threads")
    print(f"batched isometric_steps: {args.members} members in {best:.3f} s = {rate_batch:,.0f} steps/s "
          f"(median {np.median(batch.steps):.0f} integrator steps per member)")
    for method, name in ((None, "compiled"), ("LSODA", "LSODA")):
        dt = np.abs(batch.t99[:m] - np.array(t99[method]))
        print(f"step_response ({name:>8}) loop: {1e3 / rates[method]:.2f} ms each = {rates[method]:,.0f} steps/s; "
              f"batched / it: {rate_batch / rates[method]:,.0f} x; largest |t99 difference| over the {m}: "
              f"{1e3 * dt.max():.4f} ms (target < 0.1 ms)")
    print(f"target >= 10 000 batched steps/s: {'met' if rate_batch >= 1e4 else 'NOT met'}")

if __name__ == "__main__":
    main()
