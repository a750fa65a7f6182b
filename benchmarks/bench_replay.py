"""Benchmark of the replay of a recorded run (bm.replay) and of the batch replay, against the
isometric step response.

    python benchmarks/bench_replay.py [--repeat N]

A 0.3 s compression-A step recorded at 1 kHz (prototype, 75 kPa, L/L_f = 0.84, 2 ms valve ramp):
1. noise-free records (the inputs bend at two samples: three integrations);
2. the synthetic bench's noisy records (200 Pa on every pressure, the supply side included: the
   inputs bend at every sample, one integration per sample interval);
3. the same noisy run with a valve and a tube on each supplied port (more states, dead-time cuts);
4. the noisy run at 1 kHz and 2 kHz without a supply effect, with a dead time (valves on the
   supplied ports), with tubes, with heat exchange: bm.replay (the compiled RODAS4 of
   bifac3_model.supply.adaptive_replay) against the replay as it was before it, solve_ivp's LSODA
   on a Python right-hand side (tests/support/scipy_replay.py: its integration alone, without the
   force and validity checks that both do), measured in the same run;
5. B = 1, 24 and 96 noisy runs (Table 1's nine cells, repeated) replayed together by
   batch_replay.replay_batch (compiled TR-BDF2, 4 substeps per sample), per run, without and
   with the valves and tubes (7 states), and the time to compile the kernel (a process with an
   empty cache) or to load it from the cache (a second process), each including the import.
Baseline in the same run: bm.step_response of the same test (one integration, no sampled input).
Targets: a 0.3 s run at 1 kHz replayed in <= 20 ms (supply-loop issue), and at 1 and 2 kHz with
any supply effect in <= 50 ms (issue 32, /identified/replay's 5 s budget on a busy machine); batch
replay <= 3 ms per run at B >= 24.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import bifac3_model as bm
from bifac3_model._kernels import threads
from bifac3_model.identification.testbench import Noise, synthetic_transient
from bifac3_model.supply.batch_replay import replay_batch
from bifac3_model.supply.effects import SupplyEffect, SupplySystem

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from tests.support.scipy_replay import LSODA_AS_IT_WAS, scipy_replay  # noqa: E402  (the replay before RODAS4)

TARGET = 0.020
SPEED_TARGET = 0.050
BATCH_TARGET = 0.003

_FIRST_CALL = """
import time
t0 = time.perf_counter()
import numpy as np
import bifac3_model as bm
from bifac3_model.supply.batch_replay import replay_batch
from bifac3_model.supply.effects import SupplySystem
imported = time.perf_counter()
s = bm.PROTOTYPE.supply
t = np.arange(11)[None] * 1e-3
replay_batch(bm.PROTOTYPE.geometry, SupplySystem.stack([SupplySystem(s)]), s.dead_volumes.as_array()[None], t=t,
             L=np.full(t.shape, 0.084), p_supply=np.zeros((1, 3, 11)))
print(imported - t0, time.perf_counter() - imported)
"""


def _median(f, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _first_call_times() -> list[tuple[float, float]]:
    """(import, first batch replay) [s] of a process with an empty cache, then of one with it filled."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        out = []
        for _ in range(2):
            r = subprocess.run([sys.executable, "-c", _FIRST_CALL], env=env, capture_output=True, text=True, check=True)
            out.append(tuple(float(x) for x in r.stdout.split()))
        return out


def _against_the_old_replay(g, k, s, L, repeat: int) -> None:
    """bm.replay against the solve_ivp replay it replaced, on the noisy run at 1 and 2 kHz."""
    cases = {"no effect": (),
             "dead time": tuple(SupplyEffect(f"valve_{p}", (0.003, 0.002)) for p in "ci"),
             "tube": tuple(SupplyEffect(f"tubing_{p}", (2e-5, 3e-8)) for p in "ci"),
             "heat exchange": (SupplyEffect("heat_exchange", (0.05,)),)}
    for rate in (1000.0, 2000.0):
        rec = synthetic_transient(g, k, s, mode="compression_a", supply_pressure=75e3, L=L, seed=1, sample_rate=rate)
        inputs = dict(t=rec.t, L=rec.L, p_supply=rec.p_supply)
        for label, fx in cases.items():
            bm.replay(g, k, s, **inputs, supply_effects=fx)
            new = _median(lambda fx=fx, inputs=inputs: bm.replay(g, k, s, **inputs, supply_effects=fx), repeat)
            old = _median(lambda fx=fx, inputs=inputs: scipy_replay(g, s, **inputs, supply_effects=fx,
                                                                    **LSODA_AS_IT_WAS), max(1, repeat // 3))
            print(f"replay at {rate / 1e3:.0f} kHz, {label}: {new * 1e3:5.1f} ms, {new / SPEED_TARGET:.2f} x the "
                  f"{SPEED_TARGET * 1e3:.0f} ms target; the solve_ivp replay: {old * 1e3:6.0f} ms ({old / new:.0f} x)")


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
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, Python "
          f"{platform.python_version()}, numpy {np.__version__}")
    print(f"baseline: step_response of the same test, 0.3 s: {base * 1e3:.1f} ms")
    for label, f in (("noise-free records", lambda: replay(clean)), ("noisy records", lambda: replay(noisy)),
                     ("noisy, valves and tubes", lambda: replay(noisy, effects))):
        m = _median(f, args.repeat)
        print(f"replay, {label}: {m * 1e3:.1f} ms = {m / base:.1f} x the baseline, {m / TARGET:.1f} x the "
              f"{TARGET * 1e3:.0f} ms target")
    _against_the_old_replay(g, k, s, L, args.repeat)
    (cold_import, cold), (warm_import, warm) = _first_call_times()
    print(f"batch replay, first call of a process: {cold:.1f} s compiling (empty cache), {warm * 1e3:.0f} ms "
          f"loading from the cache (import of bifac3_model: {cold_import:.2f} s, {warm_import:.2f} s)")
    cells = [(mode, x) for mode in ("tension", "compression_a", "compression_b") for x in (0.84, 0.88, 0.92)]
    runs = [synthetic_transient(g, k, s, mode=mode, supply_pressure=75e3, L=x * g.L_f, seed=j)
            for j, (mode, x) in enumerate((cells * 11)[:96])]
    for label, fx in (("no effects", ()), ("valves and tubes", effects)):
        for B in (1, 24, 96):
            members = runs[:B]
            system = SupplySystem.stack([SupplySystem(s, fx)] * B)
            dead = np.tile(s.dead_volumes.as_array(), (B, 1))
            inputs = dict(t=np.stack([r.t for r in members]),
                          L=np.stack([np.full(r.t.size, r.L.mean()) for r in members]),
                          p_supply=np.stack([r.p_supply for r in members]))
            replay_batch(g, system, dead, **inputs)
            m = _median(lambda system=system, dead=dead, inputs=inputs: replay_batch(g, system, dead, **inputs),
                        max(1, args.repeat if B < 96 else args.repeat // 2))
            per_run = m / B
            print(f"batch replay, {label} ({system.n_states} states), B = {B:2d}: {m * 1e3:6.1f} ms, "
                  f"{per_run * 1e3:5.2f} ms per run = {per_run / base:.2f} x the baseline, "
                  f"{per_run / BATCH_TARGET:.2f} x the {BATCH_TARGET * 1e3:.0f} ms target "
                  f"({threads.THREADS} threads)")


if __name__ == "__main__":
    main()
