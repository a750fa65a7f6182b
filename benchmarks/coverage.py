"""Coverage of the loop's reported 95 % intervals over seeds, per effect, on the synthetic bench.

    python benchmarks/coverage.py [--seeds 50] [--processes 2] [--case NAME ...]

For each case the bench injects an effect with known parameters (from its own physics where the bench
has it: the lagging and drifting load cell, extensible fibres, the pressure-dependent friction);
each seed gives a training and an independent held-out campaign. When the loop names the effect,
each parameter counts as covered when the truth lies within 1.96 reported standard errors of the
estimate; k, c_m, c_e, c_c likewise (in the runs that named it). Prints, per case and parameter, the
coverage, the root-mean-square and the mean of z = (estimate - truth) / standard error (1 and 0 for
honest errors; a mean away from 0 is a bias), and how often the effect was named. Target (issue 10):
coverage >= 90 % per effect.
"""

from __future__ import annotations

import argparse
from multiprocessing import Pool

import numpy as np

import bifac3_model as bm
from bifac3_model.identification.static_loop.run import run_loop
from bifac3_model.identification.testbench import Noise, synthetic_campaign
from bifac3_model.model.effects import Effect

P = bm.PROTOTYPE


def _pressure_friction(L, p_c, p_i, p_e, direction):
    return (8.0 + 1.5e-4 * np.maximum(np.maximum(p_c, p_i), p_e)) * direction


CASES = {
    # name: (effect named by the loop, true parameters, library effects injected, bench keywords)
    "friction 6 N": ("friction", (6.0,), [Effect("friction", (6.0,))], {}),
    "load-cell gain 3 %": ("load_cell_gain", (0.03,), [Effect("load_cell_gain", (0.03,))], {}),
    "p_c offset 4 kPa, 150 Pa noise": ("pressure_sensor_c", (4000.0, 0.0), [Effect("pressure_sensor_c", (4000.0, 0.0))],
                                       {"noise": Noise(p=150.0)}),
    "lag 0.5 s, 1 and 3 mm/s": ("load_cell_lag", (0.5,), [], {"force_lag": 0.5, "speeds": (1e-3, 3e-3)}),
    "drift 0.08 N/s": ("load_cell_drift", (0.08,), [], {"force_drift": 0.08}),
    "friction 8 N + 1.5e-4 p": ("pressure_friction", (8.0, 1.5e-4), [], {"extra_force": _pressure_friction}),
    "fibres 5e-8 1/Pa": ("fibre_extensibility", (5e-8,), [], {"fibre_compliance": 5e-8}),
}


def one(args):
    case, seed = args
    name, truth, effects, bench = CASES[case]
    train, _ = synthetic_campaign(P.geometry, P.identified, effects, seed=seed, **bench)
    held, _ = synthetic_campaign(P.geometry, P.identified, effects, seed=seed + 1000, **bench)
    rep = run_loop(train, P.geometry, heldout=held)
    named = any(e.name == name for e in rep.final.effects)
    z = {}
    if named:  # the base parameters too, when the model is the true one
        for base, true in P.identified.as_dict().items():
            z[base] = (rep.final.value(base) - true) / rep.final.error(base)
        from bifac3_model.model.effects import LIBRARY

        for p, true in zip(LIBRARY[name].params, truth, strict=True):
            se = rep.final.error(f"{name}.{p}")
            z[p] = (rep.final.value(f"{name}.{p}") - true) / se if se > 0 else np.inf
    return case, named, z


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=50)
    parser.add_argument("--processes", type=int, default=2)
    parser.add_argument("--case", action="append", choices=list(CASES))
    args = parser.parse_args()
    cases = args.case or list(CASES)
    jobs = [(c, 10 + 7 * s) for c in cases for s in range(args.seeds)]
    with Pool(args.processes) as pool:
        results = pool.map(one, jobs, chunksize=1)
    print(f"{'case':34s} {'parameter':10s} {'named':>7s} {'coverage':>9s} {'rms z':>7s} {'mean z':>7s}")
    for case in cases:
        rows = [(named, z) for c, named, z in results if c == case]
        n_named = sum(named for named, _ in rows)
        params = list(dict.fromkeys(p for _, z in rows for p in z))
        for p in params:
            zs = np.array([z[p] for _, z in rows if p in z])
            cover = float(np.mean(np.abs(zs) <= 1.96)) if zs.size else float("nan")
            rms = float(np.sqrt(np.mean(np.square(zs[np.isfinite(zs)])))) if zs.size else float("nan")
            mean = float(np.mean(zs[np.isfinite(zs)])) if zs.size else float("nan")
            print(f"{case:34s} {p:10s} {n_named:4d}/{len(rows):<3d} {100 * cover:8.1f} % {rms:7.2f} {mean:7.2f}")


if __name__ == "__main__":
    main()
