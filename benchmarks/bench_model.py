"""Benchmark of the numerical core against straightforward baselines, in one run.

    python benchmarks/bench_model.py [--points N] [--baseline-points M]

1. phi(L) of eq. (7) on N points: vectorised inversion vs a per-point scipy brentq loop
   (timed on M points, cost scaled per point to N); maximum difference.
2. Identified force, eq. (21), on N points: vectorised vs a per-point loop (brentq + math).
3. One isometric step response of 0.3 s (prototype, tension, 75 kPa, L/L_f = 0.88): median
   wall time, and how much faster than real time.
Targets (issue 2): >= 100x and max error <= 1e-12 for 1-2; <= 10 ms median for 3.
"""

from __future__ import annotations

import argparse
import math
import platform
import statistics
import time

import numpy as np
from scipy.optimize import brentq

import bifac3_model as bm


def _phi_brentq(x: float) -> float:
    if x >= 1.0:
        return 0.0
    return brentq(lambda q: math.sin(q) / q - x, 1e-300, math.pi, xtol=1e-300, rtol=8.9e-16)


def _force_loop(L, p_c, p_i, p_e, g, k):
    out = np.empty(len(L))
    for j in range(len(L)):
        phi = _phi_brentq(L[j] / g.L_fe)
        ae, ac = phi + k.c_e, phi + k.c_c
        out[j] = (math.pi * g.r_e * g.L_fe * math.cos(ae) / ae * abs(p_e[j])
                  + math.pi * g.r_c * g.L_fc * math.cos(ac) / ac * abs(p_i[j] - p_c[j])
                  - math.pi * (g.r_c**2 * p_c[j] + (g.r_i**2 - g.r_c**2) * p_i[j] + (g.r_e**2 - g.r_i**2) * p_e[j])
                  + k.k * (L[j] - g.L_f + k.c_m))
    return out


def _best_of(fn, repeat=3):
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        result = fn()
        best = min(best, time.perf_counter() - t0)
    return best, result


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=1_000_000)
    ap.add_argument("--baseline-points", type=int, default=20_000)
    args = ap.parse_args()
    n, m = args.points, args.baseline_points
    rng = np.random.default_rng(1)
    P = bm.PROTOTYPE
    g, k = P.geometry, P.identified
    print(f"machine: {platform.machine()}, {platform.processor() or 'cpu'}, Python {platform.python_version()}, "
          f"numpy {np.__version__}")

    x = rng.uniform(2 / np.pi, 1.0, n)
    t_vec, phi = _best_of(lambda: bm.inverse_sinc(x))
    t0 = time.perf_counter()
    base = np.array([_phi_brentq(v) for v in x[:m]])
    t_base = (time.perf_counter() - t0) / m * n
    err = np.abs(phi[:m] - base).max()
    print(f"phi inversion, {n} points: vectorised {t_vec * 1e3:.1f} ms, brentq loop {t_base:.2f} s "
          f"(scaled from {m}) -> {t_base / t_vec:.0f}x faster, max |diff| {err:.2e} rad")

    L = x * g.L_f
    p_c, p_i, p_e = rng.uniform(0, 2e5, (3, n))
    t_vec, F = _best_of(lambda: bm.identified_force(L, p_c, p_i, p_e, g, k))
    t0 = time.perf_counter()
    F_base = _force_loop(L[:m], p_c[:m], p_i[:m], p_e[:m], g, k)
    t_base = (time.perf_counter() - t0) / m * n
    err = np.max(np.abs(F[:m] - F_base))
    scale = np.max(np.abs(F_base))
    print(f"identified force, {n} points: vectorised {t_vec * 1e3:.1f} ms, per-point loop {t_base:.2f} s "
          f"(scaled from {m}) -> {t_base / t_vec:.0f}x faster, max |diff| {err:.2e} N "
          f"= {err / scale:.1e} of the largest |F| ({scale:.0f} N)")

    runs = []
    for _ in range(21):
        t0 = time.perf_counter()
        bm.step_response(g, k, P.supply, mode="tension", supply_pressure=75e3, L=0.88 * g.L_f, duration=0.3)
        runs.append(time.perf_counter() - t0)
    med = statistics.median(runs)
    print(f"isometric step response, 0.3 s simulated: median {med * 1e3:.2f} ms over {len(runs)} runs "
          f"-> {0.3 / med:.0f}x faster than real time")


if __name__ == "__main__":
    main()
