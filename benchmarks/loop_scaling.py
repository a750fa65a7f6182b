"""How the measured-data loop's cost grows with the campaign: 600, 6 000 and 60 000 samples.

    python benchmarks/loop_scaling.py [--sizes 600 6000 60000] [--effect friction]

The synthetic bench's campaign (the prototype, 13 sweep pairs of the three modes and an exhausted
sweep, noise 2 N, 20 um, 200 Pa, a 6 N friction) sampled 23, 230 or 2300 times per sweep. Prints the
loop's wall time, its time per sample, and as the baseline in the same run the time of one plain fit
of the identified model on the same data, with the ratios: growth no worse than linear means the
time per sample does not rise with the size. Targets (issue 10): <= 2 s at 600 samples, <= 60 s at
60 000.
"""

from __future__ import annotations

import argparse
import time

import bifac3_model as bm
from bifac3_model.identification.static_loop import fit
from bifac3_model.identification.static_loop.run import run_loop
from bifac3_model.model.effects import Effect

PER_SWEEP = {600: 23, 6000: 230, 60000: 2300}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[600, 6000, 60000])
    args = parser.parse_args()
    P = bm.PROTOTYPE
    effects = [Effect("friction", (6.0,))]
    rows = []
    for size in args.sizes:
        per_sweep = PER_SWEEP.get(size, max(3, round(size / 26)))
        data, _ = bm.synthetic_campaign(P.geometry, P.identified, effects, seed=1, samples_per_sweep=per_sweep)
        t0 = time.perf_counter()
        fit(data, P.geometry)
        one_fit = time.perf_counter() - t0
        t0 = time.perf_counter()
        rep = run_loop(data, P.geometry)
        loop = time.perf_counter() - t0
        rows.append((data.n, loop, one_fit, [a["name"] for a in rep.added]))
        print(f"{data.n:7d} samples: loop {loop:7.2f} s ({1e6 * loop / data.n:6.1f} us/sample), one fit "
              f"{one_fit:6.3f} s, loop / fit {loop / one_fit:6.1f}, added {rows[-1][3]}", flush=True)
    n0, t0_, f0, _ = rows[0]
    print("\nsize ratio, loop time ratio, time-per-sample ratio (<= 1: no worse than linear), fit time ratio")
    for n, t, f, _ in rows[1:]:
        print(f"{n / n0:8.0f} x {t / t0_:8.1f} x {(t / n) / (t0_ / n0):8.2f} {f / f0:8.1f} x")
    targets = {600: 2.0, 60000: 60.0}
    for n, t, _, _ in rows:
        target = next((v for k, v in targets.items() if abs(n - k) / k < 0.05), None)
        if target is not None:
            print(f"{n} samples: {t:.2f} s against the target of {target:g} s: {'met' if t <= target else 'MISSED'}")


if __name__ == "__main__":
    main()
