"""Benchmark of the measured-data loop: 598 samples (the synthetic bench), the whole effect library.

    python benchmarks/bench_loop.py

Prints the loop's wall time per case and, as the baseline measured in the same run, the time of
one plain fit of the identified model on the same data (the ratio is the cost of tracing).
Target (issue 4): a few seconds per loop.
"""

from __future__ import annotations

import statistics
import time

import bifac3_model as bm
from bifac3_model.identification.static_loop import fit
from bifac3_model.identification.static_loop.run import run_loop
from bifac3_model.model.effects import Effect

CASES = {
    "no effect": [],
    "friction": [Effect("friction", (15.0,))],
    "pressure sensor (external)": [Effect("pressure_sensor_e", (3e3, 0.03))],
    "load-cell gain": [Effect("load_cell_gain", (0.03,))],
    "circumferential stretch": [Effect("circumferential_stretch", (1.5e4,))],
}


def main() -> None:
    P = bm.PROTOTYPE
    for name, effects in CASES.items():
        data, _ = bm.synthetic_campaign(P.geometry, P.identified, effects, seed=1)
        fits = []
        for _ in range(5):
            t0 = time.perf_counter()
            fit(data, P.geometry)
            fits.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        rep = run_loop(data, P.geometry)
        loop = time.perf_counter() - t0
        base = statistics.median(fits)
        print(f"{name:28s} {data.n} samples: loop {loop:5.2f} s, one fit {base * 1e3:6.1f} ms "
              f"-> {loop / base:5.0f}x one fit; added {[a['name'] for a in rep.added]}")


if __name__ == "__main__":
    main()
