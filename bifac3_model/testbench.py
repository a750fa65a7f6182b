"""Synthetic test benches: the static campaign (sweeps up and down in each mode, realistic sensor
noise, and any effect of the library injected with parameters the identification loop is not
told) and recorded supply transients (a valve opening onto the ports of a mode), alone or as a
campaign of runs."""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from .dataset import Dataset, TransientDataset
from .dynamics import Replay, SupplyParameters, replay
from .effects import LIBRARY, augmented_force
from .errors import InvalidInputError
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


@dataclass(frozen=True)
class Transient:
    """One recorded supply transient as a bench's data logger gives it.

    t [s]; L [m]; p_supply: (p_sc, p_si, p_se) measured upstream of each port's valve [Pa gauge];
    p_c, p_i, p_e [Pa gauge] and F [N] as measured (noise added); truth: the noise-free model run;
    noise_p: standard deviation of the pressure noise [Pa].
    """

    t: np.ndarray
    L: np.ndarray
    p_supply: np.ndarray
    p_c: np.ndarray
    p_i: np.ndarray
    p_e: np.ndarray
    F: np.ndarray
    truth: Replay
    noise_p: float


def synthetic_transient(geometry: Geometry, params: IdentifiedParameters, supply: SupplyParameters, *,
                        mode: str, supply_pressure: float, L: float, valve_time: float = 0.010,
                        ramp_time: float = 0.002, duration: float = 0.3, sample_rate: float = 1000.0,
                        noise: Noise = Noise(), seed: int = 0, supply_effects=(),
                        release_time: float | None = None) -> Transient:
    """An isometric step test recorded at ``sample_rate`` [Hz]: the valves of ``mode``'s ports open
    at ``valve_time`` [s] and the supply pressure upstream of them rises linearly to
    ``supply_pressure`` [Pa gauge] in ``ramp_time`` [s]; the plate is held at ``L`` [m]. With a
    ``release_time`` [s] the valves switch back to exhaust then: the pressure upstream of them falls
    to ambient in ``ramp_time`` and the chambers empty through their ports.

    The truth follows the replay's input convention (:func:`~bifac3_model.dynamics.replay`): the
    recorded supply pressures are linear between samples, so the ramp's start and end are put on
    sample times (rounded to the nearest sample), and the run starts at ambient. ``supply_effects``
    (:mod:`bifac3_model.supply_effects`) are part of the truth, unknown to whoever fits it. Noise is added to
    the measured chamber pressures, supply pressures, L and F, not to the truth's inputs.
    """
    for name, value in (("sample_rate", sample_rate), ("duration", duration)):
        if not value > 0:
            raise InvalidInputError(name, f"must be positive; got {value!r}")
    for name, value in (("ramp_time", ramp_time), ("valve_time", valve_time)):
        if not value >= 0:
            raise InvalidInputError(name, f"must be >= 0 s; got {value!r}")
    if release_time is not None and not valve_time + ramp_time < release_time < duration:
        raise InvalidInputError("release_time", f"must fall after the supply has risen ({valve_time + ramp_time:g} s) "
                                f"and before the end ({duration:g} s); got {release_time!r}")
    rng = np.random.default_rng(seed)
    dt = 1.0 / sample_rate
    t = np.arange(int(round(duration * sample_rate)) + 1) * dt
    start = round(valve_time / dt) * dt
    end = start + max(round(ramp_time / dt), 1) * dt
    if release_time is None:
        level = np.interp(t, [start, end], [0.0, supply_pressure])
    else:
        fall = max(round(release_time / dt) * dt, end + dt)
        level = np.interp(t, [start, end, fall, fall + (end - start)], [0.0, supply_pressure, supply_pressure, 0.0])
    ports = np.array(mode_pressures(mode, 1.0))  # 1 where the mode supplies the port
    p_supply = np.outer(ports, level)
    Ls = np.full(t.size, float(L))
    truth = replay(geometry, params, supply, t=t, L=Ls, p_supply=p_supply, supply_effects=supply_effects)

    def noisy(x, sd):
        return x + rng.normal(0.0, sd, np.shape(x))

    return Transient(t, noisy(Ls, noise.L), noisy(p_supply, noise.p), noisy(truth.p_c, noise.p),
                     noisy(truth.p_i, noise.p), noisy(truth.p_e, noise.p), noisy(truth.F, noise.F), truth, noise.p)


def synthetic_transient_campaign(geometry: Geometry, params: IdentifiedParameters, supply: SupplyParameters, *,
                                 modes=("tension", "compression_a", "compression_b"), supply_pressures=(75e3,),
                                 reduced_lengths=(0.84, 0.88, 0.92), repeats: int = 1, sample_rate: float = 1000.0,
                                 duration: float = 0.3, noise: Noise = Noise(), seed: int = 0,
                                 **transient_kwargs) -> TransientDataset:
    """A campaign of recorded supply transients: one :func:`synthetic_transient` run per (mode,
    supply pressure [Pa gauge], L/L_f [-], repeat), in that nesting order, run ids 0, 1, 2, ...

    The defaults are the cells of Table 1 (75 kPa steps at L/L_f = 0.84, 0.88, 0.92 in each mode).
    Each run has its own noise (seeds drawn from ``seed``), so repeats differ by their noise only.
    ``transient_kwargs`` (``valve_time``, ``ramp_time``, ...) go to every :func:`synthetic_transient`.
    """
    if isinstance(repeats, bool) or not isinstance(repeats, int | np.integer) or repeats < 1:
        raise InvalidInputError("repeats", f"must be a positive integer; got {repeats!r}")
    for name, values in (("modes", modes), ("supply_pressures", supply_pressures),
                         ("reduced_lengths", reduced_lengths)):
        if len(values) == 0:
            raise InvalidInputError(name, "is empty: the campaign would have no run")
    cells = list(itertools.product(modes, supply_pressures, reduced_lengths, range(int(repeats))))
    seeds = np.random.SeedSequence(seed).generate_state(len(cells))
    columns: dict[str, list[np.ndarray]] = {k: [] for k in ("run", "t", "L", "p_c", "p_i", "p_e", "F", "ps")}
    for run, ((mode, pressure, x, _), run_seed) in enumerate(zip(cells, seeds, strict=True)):
        rec = synthetic_transient(geometry, params, supply, mode=mode, supply_pressure=pressure, L=x * geometry.L_f,
                                  duration=duration, sample_rate=sample_rate, noise=noise, seed=int(run_seed),
                                  **transient_kwargs)
        columns["run"].append(np.full(rec.t.size, run))
        for name in ("t", "L", "p_c", "p_i", "p_e", "F"):
            columns[name].append(getattr(rec, name))
        columns["ps"].append(rec.p_supply)
    ps = np.concatenate(columns.pop("ps"), axis=1)
    return TransientDataset(*(np.concatenate(columns[k]) for k in columns), ps_c=ps[0], ps_i=ps[1], ps_e=ps[2])
