"""Benchmark of the replay of a recorded run (bm.replay), against the isometric step response.

    python benchmarks/bench_replay.py [--repeat N]

A 0.3 s compression-A step recorded at 1 kHz (prototype, 75 kPa, L/L_f = 0.84, 2 ms valve ramp):
1. noise-free records (the inputs bend at two samples: three integrations);
2. the synthetic bench's noisy records (200 Pa on every pressure, the supply side included: the
   inputs bend at every sample, one integration per sample interval);
3. the same noisy run with a valve and a tube on each supplied port (more states, dead-time cuts);
4. 24 noisy runs (Table 1's nine cells, repeated) replayed together by batch_replay.replay_batch
   (TR-BDF2, 4 substeps per sample), per run.
Baseline in the same run: bm.step_response of the same test (one integration, no sampled input).
Target (supply-loop issue): a 0.3 s run at 1 kHz replayed in <= 20 ms.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time

import numpy as np

import bifac3_model as bm
from bifac3_model.batch_replay import replay_batch
from bifac3_model.supply_effects import SupplyEffect, SupplySystem
from bifac3_model.testbench import Noise, synthetic_transient

TARGET = 0.020


def _median(f, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    P = bm.PROTOTYPE
    g, k, s = P.geometry, P.identified, P.supply
    L = 0.84 * g.L_f
    clean = synthetic_transient(g, k, s, mode="compression_a", supply_pressure=75e3, L=L, noise=Noise(0, 0, 0))
    noisy = synthetic_transient(g, k, s, mode="compression_a", supply_pressure=75e3, L=L, seed=1)
    effects = tuple(SupplyEffect(f"valve_{p}", (0.003, 0.002)) for p in "ci") + tuple(
        SupplyEffect(f"tubing_{p}", (2e-5, 3e-8)) for p in "ci")

    def replay(rec, fx=()):
        return bm.replay(g, k, s, t=rec.t, L=rec.L, p_supply=rec.p_supply, supply_effects=fx)

    base = _median(lambda: bm.step_response(g, k, s, mode="compression_a", supply_pressure=75e3, L=L,
                                            duration=0.3), args.repeat)
    print(f"machine: {platform.processor() or platform.machine()}, Python {platform.python_version()}, "
          f"numpy {np.__version__}")
    print(f"baseline: step_response of the same test, 0.3 s: {base * 1e3:.1f} ms")
    for label, f in (("noise-free records", lambda: replay(clean)), ("noisy records", lambda: replay(noisy)),
                     ("noisy, valves and tubes", lambda: replay(noisy, effects))):
        m = _median(f, args.repeat)
        print(f"replay, {label}: {m * 1e3:.1f} ms = {m / base:.1f} x the baseline, {m / TARGET:.1f} x the "
              f"{TARGET * 1e3:.0f} ms target")
    cells = [(mode, x) for mode in ("tension", "compression_a", "compression_b") for x in (0.84, 0.88, 0.92)]
    runs = [synthetic_transient(g, k, s, mode=mode, supply_pressure=75e3, L=x * g.L_f, seed=j)
            for j, (mode, x) in enumerate((cells * 3)[:24])]
    system = SupplySystem.stack([SupplySystem(s)] * len(runs))
    dead = np.tile([s.dead_volumes.c, s.dead_volumes.i, s.dead_volumes.e], (len(runs), 1))
    m = _median(lambda: replay_batch(g, system, dead, t=np.stack([r.t for r in runs]),
                                     L=np.stack([np.full(r.t.size, r.L.mean()) for r in runs]),
                                     p_supply=np.stack([r.p_supply for r in runs])), max(1, args.repeat // 2))
    per_run = m / len(runs)
    print(f"batch replay of {len(runs)} noisy runs: {m * 1e3:.0f} ms, {per_run * 1e3:.1f} ms per run = "
          f"{per_run / base:.1f} x the baseline, {per_run / TARGET:.1f} x the {TARGET * 1e3:.0f} ms target")


if __name__ == "__main__":
    main()
