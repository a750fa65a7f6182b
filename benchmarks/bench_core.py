"""Benchmark of the single-design core (issue 15) against its baselines, in one run.

    python benchmarks/bench_core.py [--points N] [--repeat R]

1. The identified force map, eq. (21), on N points (default 10^7) against one memory-bound numpy
   pass over the same arrays (``L * p_c + p_i``): best of R, with the kernel's threads and on one
   thread. Target: within 5x.
2. Its peak of N-sized temporaries (tracemalloc: numpy reports its allocations) and the growth of
   the resident memory over the call. Target: at most 4.
3. One call at N = 1 [us]. Target: <= 20 us.
4. One isometric step response (prototype, tension, 75 kPa, L/L_f = 0.88, 0.3 s): median over 41
   runs [ms], and its t99. Target: <= 5 ms.
5. Force points per second for a batch of designs (a GeometryBatch with one design per point).
   Target: >= 10^7 per s.
Timings on a shared machine are noisy: the ratios are measured against a baseline of the same run.
"""

from __future__ import annotations

import argparse
import math
import platform
import statistics
import time
import tracemalloc
from pathlib import Path

import numpy as np

import bifac3_model as bm
from bifac3_model.model import forces
from bifac3_model.model.geometry import GeometryBatch


def _best_of(fn, repeat: int) -> float:
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def _rss_mib() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=10_000_000)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    n, repeat = args.points, args.repeat
    P = bm.PROTOTYPE
    g, k = P.geometry, P.identified
    print(f"machine: {platform.machine()}, {platform.processor() or 'cpu'}, Python {platform.python_version()}, "
          f"numpy {np.__version__}")
    rng = np.random.default_rng(1)
    L = rng.uniform(2 / np.pi, 1.0, n) * g.L_f
    p_c, p_i, p_e = rng.uniform(0, 2e5, (3, n))
    bm.identified_force(L[:10], p_c[:10], p_i[:10], p_e[:10], g, k)  # compile or load the kernels

    def memory_pass():
        return L * p_c + p_i

    t_mem = _best_of(memory_pass, repeat)
    t_map = _best_of(lambda: bm.identified_force(L, p_c, p_i, p_e, g, k), repeat)
    threaded = forces.THREADED_POINTS
    forces.THREADED_POINTS = n + 1
    try:
        t_one = _best_of(lambda: bm.identified_force(L, p_c, p_i, p_e, g, k), repeat)
    finally:
        forces.THREADED_POINTS = threaded
    t_mem2 = _best_of(memory_pass, repeat)
    t_mem = min(t_mem, t_mem2)
    print(f"1. identified force map, {n} points: {t_map * 1e3:.0f} ms, on one thread {t_one * 1e3:.0f} ms; "
          f"memory-bound pass L * p_c + p_i {t_mem * 1e3:.0f} ms -> {t_map / t_mem:.1f}x ({t_one / t_mem:.1f}x on one "
          "thread; target <= 5x)")

    rss0 = _rss_mib()
    tracemalloc.start()
    F = bm.identified_force(L, p_c, p_i, p_e, g, k)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    rss1 = _rss_mib()
    del F
    print(f"2. peak of N-sized temporaries {peak / (8 * n):.2f} (the result included; target <= 4), resident memory "
          f"+{rss1 - rss0:.0f} MiB over the call ({8 * n / 2**20:.0f} MiB per N-sized array)")

    calls = 20_000
    per_call = _best_of(lambda: [bm.identified_force(0.08, 0.0, 75e3, 75e3, g, k) for _ in range(calls)], 3) / calls
    print(f"3. one point: {per_call * 1e6:.1f} us per call (target <= 20 us)")

    def step():
        return bm.step_response(g, k, P.supply, mode="tension", supply_pressure=75e3, L=0.88 * g.L_f, duration=0.3)

    step()
    runs = []
    for _ in range(41):
        t0 = time.perf_counter()
        r = step()
        runs.append(time.perf_counter() - t0)
    med = statistics.median(runs)
    lsoda = bm.step_response(g, k, P.supply, mode="tension", supply_pressure=75e3, L=0.88 * g.L_f, duration=0.3,
                             method="LSODA")
    print(f"4. isometric step response, 0.3 s simulated: median {med * 1e3:.2f} ms over {len(runs)} runs (target <= 5 "
          f"ms), {0.3 / med:.0f}x faster than real time; t99 {r.t99 * 1e3:.4f} ms (LSODA through solve_ivp: "
          f"{lsoda.t99 * 1e3:.4f} ms)")

    m = min(n, 2_000_000)
    r_e = rng.uniform(0.06, 0.07, m)
    r_i = r_e - rng.uniform(0.003, 0.006, m)
    r_c = r_i - rng.uniform(0.005, 0.01, m)
    L_f = rng.uniform(0.08, 0.09, m)
    designs = GeometryBatch(r_e, r_i, r_c, L_f, L_f)
    Lb = rng.uniform(0.6, 1.0, m) * L_f
    t_batch = _best_of(lambda: bm.identified_force(Lb, p_c[:m], p_i[:m], p_e[:m], designs, k), repeat)
    print(f"5. a batch of {m} designs, one per point: {m / t_batch / 1e6:.1f} million force points per s "
          f"(target >= 10 million)")


if __name__ == "__main__":
    main()
