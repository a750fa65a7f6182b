"""Synthetic static test bench: sweeps up and down in each mode, realistic sensor noise, and any
effect of the library injected with parameters the identification loop is not told."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .dataset import Dataset
from .effects import LIBRARY, augmented_force
from .forces import IdentifiedParameters
from .geometry import Geometry
from .modes import mode_pressures


@dataclass(frozen=True)
class Noise:
    """Standard deviations of the sensor noise: force [N], length [m], pressure [Pa]."""

    F: float = 2.0
    L: float = 2e-5
    p: float = 200.0


def synthetic_campaign(geometry: Geometry, params: IdentifiedParameters, effects=(), *,
                       pressures=(25e3, 50e3, 100e3, 150e3), modes=("tension", "compression_a", "compression_b"),
                       reduced_lengths=(0.75, 0.97), samples_per_sweep: int = 23, exhausted_sweeps: int = 1,
                       speed: float = 1e-3, noise: Noise = Noise(), seed: int = 0,
                       extra_force=None) -> tuple[Dataset, np.ndarray]:
    """A campaign like the paper's (section 6): the plate distance is driven up and down at
    ``speed`` [m/s] with the chamber pressures regulated at each level of each mode.

    Returns the measured dataset and the sweep index of every sample. ``effects`` are applied as a
    real bench would show them (physical effects on the actuator, sensor effects on the readings);
    ``extra_force(L, p_c, p_i, p_e, direction)`` adds a force outside the library [N].
    """
    rng = np.random.default_rng(seed)
    x = np.linspace(*reduced_lengths, samples_per_sweep)
    L_up = x * geometry.L_f
    runs = [("exhausted", 0.0)] * exhausted_sweeps + [(m, p) for m in modes for p in pressures]
    t0, rows, sweep = 0.0, [], []
    dt = (L_up[1] - L_up[0]) / speed
    for k, (mode, level) in enumerate(runs):
        pc, pi, pe = mode_pressures(mode if mode != "exhausted" else "tension", level)
        for d, path in ((1.0, L_up), (-1.0, L_up[::-1])):
            t = t0 + dt * np.arange(path.size)
            t0 = t[-1] + dt
            rows.append((t, path, np.full(path.size, pc), np.full(path.size, pi), np.full(path.size, pe),
                         np.full(path.size, d)))
            sweep.append(np.full(path.size, 2 * k + (d < 0)))
    t, L, p_c, p_i, p_e, direction = (np.concatenate(c) for c in zip(*rows, strict=True))
    F = augmented_force(L, p_c, p_i, p_e, geometry, params, [e for e in effects if LIBRARY.get(e.name) is None
                                                             or LIBRARY[e.name].stage == "force"],
                        direction=direction, measured=False)
    if extra_force is not None:
        F = F + extra_force(L, p_c, p_i, p_e, direction)
    p_meas = [p_c.copy(), p_i.copy(), p_e.copy()]
    for e in effects:
        spec = LIBRARY.get(e.name)
        if spec is not None and spec.stage == "input":
            k = "cie".index(e.name[-1])
            p_meas[k] = p_meas[k] * (1.0 + e.values[1]) + e.values[0]
        elif spec is not None and spec.stage == "output":
            F = F * (1.0 + e.values[0]) if e.name == "load_cell_gain" else F + e.values[0]
    data = Dataset(
        t=t,
        L=L + rng.normal(0, noise.L, L.size),
        p_c=p_meas[0] + rng.normal(0, noise.p, L.size),
        p_i=p_meas[1] + rng.normal(0, noise.p, L.size),
        p_e=p_meas[2] + rng.normal(0, noise.p, L.size),
        F=F + rng.normal(0, noise.F, L.size),
    )
    return data, np.concatenate(sweep)
