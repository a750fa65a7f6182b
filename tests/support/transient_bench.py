"""An independent transient test bench for the BiFAC3 supply model (issue 32: the supply loop on a bench
that is not the prototype's).

Written apart from the library and from its loop, with its own code: numpy and scipy only, nothing
imported from ``bifac3_model`` or ``app``. Its physics - chamber volumes from eq. (7) and the revolved
circular arcs, ISO 6358 flow through the valves, the polytropic eq. (5) or an energy balance with heat
exchange, tubes, leaks, dead times, its own stiff integrator - is in
:mod:`tests.support.transient_physics` (equations there); the force is eq. (21) of the static bench
(:func:`tests.support.bench.identified_force`, itself independent).

What it records, as a real transient bench: runs of a pressure step on the ports of one mode (figure 4:
tension supplies i and e, compression A c and i, compression B all three), the others open to the
exhaust. A *fill* run starts with every chamber at ambient; an *exhaust* run starts with the mode's
chambers filled (the steady state after filling from ambient with the plate held, the gas cooled to
T_0 since) and steps their supply down to ambient. The plate is held (isometric) or moves as
L = L_c - A cos(2 pi f t) from rest (A 2-3 % of L_f, f 3-6 Hz). Each run lasts ``duration`` (0.3 s),
sampled at 0.5-2 kHz; time restarts at 0 in each run.

Conventions:

* ``ps_*``: the gauge supply pressure upstream of each port's valve, as its transducer reads it (noise
  and rounding like the chambers'). A port not supplied reads 0 (open to the exhaust). A valve's dead
  time (situation ``dead_time``) lies between that reading and the port.
* The step: the supply pressure ramps linearly between two sample times, from the step's sample
  (10-30 ms into the run, drawn per run) over the whole number of sample periods nearest to
  RAMP_TIME = 2 ms (at least one): the valve's command is clocked with the acquisition, so the
  recorded noise-free supply, linear between samples, is the true one.
* Initial state: the run's chamber pressures (``initial_pressures_Pa``), gas at T_0 = 293.15 K in every
  chamber, eq. (5)'s reference P_0 the chamber's pressure at t = 0; a tube at its steady pressure.
  Ambient 101 325 Pa, the valves' upstream temperature at standard conditions (ISO 8778, rho_N = 1.185).
* Recorded: pressures in kPa gauge with 3 decimals (1 Pa), L in mm with 4, F in N with 3, t in s with
  4 (exact at the sampling rates used). Noise: NOISE, the pressure transducers' standard deviation
  drawn per seed in 100-200 Pa.

API: ``campaign(situation, size=36, seed=0, duration=0.3) -> (csv_text, truth)`` for every name in
SITUATIONS; ``size`` is the number of training runs. The campaign has size + size // 3 runs, ids 0, 1,
...; the supply loop holds out every 4th (``runs[3::4]``, ``truth["heldout_runs"]``) and those runs
are drawn from the same protocol, so they are this bench's held-out runs (each block of 12 runs holds the
12 kinds of run, COMBOS; over 4 blocks the held-out ones go through all 12). The importer takes at most
100 000 rows: about 125 training runs at 2 kHz, 0.3 s each. The seed picks the actuator
(DESIGNS, by seed % 2), the valves and plumbing (SUPPLIES, by seed % 3) and the sampling rate
(SAMPLE_RATES, by seed % 4); the pressure noise, the runs' order, levels, positions, step times and
motions follow from (seed, size, situation).

The truth holds everything injected with SI values, the true geometry and force parameters, the
valves (C per port, b, m, r_lam), dead volumes, the gas model, the noise and sampling, per run its
inputs and noise-free truth at the sample times, and the noise floor: the RMSE of the noise-free
chamber pressures against the recorded ones, per chamber and overall (and the supply readings').
"""

from __future__ import annotations

import math

import numpy as np

from tests.support.bench import identified_force
from tests.support.transient_physics import (
    GAMMA_AIR,
    P_ATM,
    R_GAS,
    RHO_N,
    T_0,
    Plate,
    Rig,
    Supply,
    settled,
    simulate,
)

HEADER = "run,t_s,L_mm,p_c_kPa,p_i_kPa,p_e_kPa,F_N,ps_c_kPa,ps_i_kPa,ps_e_kPa"
"""The library's transient header (s, mm, kPa gauge, N)."""

MODES = {"tension": (0.0, 1.0, 1.0), "compression_a": (1.0, 1.0, 0.0), "compression_b": (1.0, 1.0, 1.0)}
"""Ports supplied (c, i, e) in each mode (figure 4)."""

DESIGNS = {
    # r_e = 40 mm: r_i / r_e = 0.8875, r_c / r_e = 0.725; central fibre 1 mm shorter (delta = L_fc / r_e = 1.23)
    "r40": {"geometry": {"r_e": 0.040, "r_i": 0.0355, "r_c": 0.0290, "L_fe": 0.050, "L_fc": 0.049},
            "params": {"k": 4200.0, "c_m": 0.003, "c_e": math.radians(5.5), "c_c": math.radians(11.0)},
            "levels": (60e3, 100e3), "conductance": 1.2e-8},
    # r_e = 75 mm: r_i / r_e = 0.92, r_c / r_e = 0.78; central fibre 2 mm shorter (delta = 1.37)
    "r75": {"geometry": {"r_e": 0.075, "r_i": 0.069, "r_c": 0.0585, "L_fe": 0.105, "L_fc": 0.103},
            "params": {"k": 10500.0, "c_m": 0.006, "c_e": math.radians(7.0), "c_c": math.radians(14.0)},
            "levels": (50e3, 80e3), "conductance": 5e-8},
}
"""The two actuators, neither the prototype (r_e = 65.8 mm): geometry [m], eq. (21)'s parameters, the
supply levels of their runs [Pa gauge] and the scale of their valves' conductance [m^3/(s Pa)]."""

SUPPLIES = (
    {"name": "A", "b": 0.30, "m": 0.45, "factors": (1.00, 0.85, 1.15), "dead_volume": (8e-6, 14e-6, 22e-6),
     "polytropic_index": 1.40},
    {"name": "B", "b": 0.45, "m": 0.55, "factors": (0.75, 1.10, 0.95), "dead_volume": (25e-6, 4e-6, 12e-6),
     "polytropic_index": 1.25},
    {"name": "C", "b": 0.22, "m": 0.35, "factors": (1.20, 1.00, 0.80), "dead_volume": (0.0, 18e-6, 30e-6),
     "polytropic_index": 1.32},
)
"""Valves and plumbing: b, m shared by the three valves, each port's conductance a factor of the
design's scale, the tubing's dead volume per chamber [m^3], eq. (5)'s polytropic index."""
LAMINAR_RATIO = 0.999
SAMPLE_RATES = (1000.0, 500.0, 2000.0, 1250.0)
"""[Hz]"""
POSITIONS = (0.84, 0.88, 0.92)
"""L_c / L_f of the runs (Table 1's), L_f the shorter fibre."""
RAMP_TIME = 2e-3
"""A valve's supply ramp [s] (rounded to whole sample periods)."""
STEP_WINDOW = (0.010, 0.030)
"""When the step starts in a run [s]."""
NOISE = {"p_Pa": (100.0, 200.0), "L_m": 3e-6, "F_N": 0.5}
"""Pressure transducers (every chamber and supply one): standard deviation drawn per seed in this range;
LVDT; load cell."""
DIGITS = {"t": 4, "L": 4, "p": 3, "F": 3}

DEAD_TIME = 8e-3
TUBE = {"port": 2, "volume": 15e-6, "conductance_over_port": 1.5}
LEAK = {"port": 1, "conductance_over_port": 0.1}
HEAT_TIME_CONSTANT = 0.05
SLOW_EXHAUST = {"port": 0, "ratio": 0.4}
CRACKING = {"port": 1, "pressure_difference": 4e3}

SITUATIONS = {
    "nothing": "the paper's supply model on this bench: valves, dead volumes, eq. (5)",
    "dead_time": "every valve passes the supply pressure 8 ms late (a pure dead time)",
    "tube": "a 15 cm^3 tube between the external port's valve and its chamber, of 1.5 x the port's conductance",
    "leak": "the intermediate chamber leaks to the atmosphere through 0.1 x its port's conductance",
    "heat_exchange": "adiabatic gas (gamma 1.4) exchanging heat with walls at T_0, time constant 50 ms",
    "slow_exhaust": "the central port exhausts through 0.4 x the conductance it fills through",
    "cracking": "the intermediate valve passes nothing below a 4 kPa pressure difference (outside the library)",
    "dead_time+leak": "the dead time and the leak together",
    "tube+heat_exchange": "the tube and the heat exchange together",
}

EXPECTED = {
    "nothing": (), "dead_time": ("valve_c", "valve_i", "valve_e"), "tube": ("tubing_e",), "leak": ("leak_i",),
    "heat_exchange": ("heat_exchange",), "slow_exhaust": ("exhaust_c",), "cracking": (),
    "dead_time+leak": ("valve_c", "valve_i", "valve_e", "leak_i"), "tube+heat_exchange": ("tubing_e", "heat_exchange"),
}
"""The library's supply effects (bifac3_model.supply.effects.SUPPLY_LIBRARY) that describe what was
injected; () where nothing was, or where the library has no such effect (a cracking valve: the loop
should make no physical claim)."""

COMBOS = [(kind, moving, mode) for kind in ("fill", "exhaust") for moving in (False, True) for mode in MODES]
"""The 12 kinds of run: each block of 12 runs has all of them, rotated by one per block so that the
held-out runs (every 4th) go through all 12 in 4 blocks."""


def choice(seed: int) -> tuple[str, dict, float]:
    """(design name, supply set, sampling rate [Hz]) a seed uses."""
    return ("r40", "r75")[seed % 2], SUPPLIES[seed % 3], SAMPLE_RATES[seed % 4]


def _rig(situation: str, design: dict, supply: dict) -> tuple[Rig, dict]:
    """The bench's rig for a situation, and the injected effects (library names where it has them; SI)."""
    C = tuple(design["conductance"] * f for f in supply["factors"])
    kw = {"geometry": dict(design["geometry"]), "conductance": C, "b": supply["b"], "m": supply["m"],
          "r_lam": LAMINAR_RATIO, "dead_volume": supply["dead_volume"], "polytropic_index": supply["polytropic_index"]}
    effects = {}
    parts = situation.split("+")
    if "dead_time" in parts:
        kw["dead_time"] = (DEAD_TIME,) * 3
        effects |= {f"valve_{k}": {"dead_time": DEAD_TIME, "opening_time": 0.0} for k in "cie"}
    if "tube" in parts:
        k = TUBE["port"]
        kw["tube"] = (k, TUBE["volume"], TUBE["conductance_over_port"] * C[k])
        effects[f"tubing_{'cie'[k]}"] = {"volume": TUBE["volume"], "conductance": kw["tube"][2]}
    if "leak" in parts:
        k = LEAK["port"]
        leak = [0.0, 0.0, 0.0]
        leak[k] = LEAK["conductance_over_port"] * C[k]
        kw["leak"] = tuple(leak)
        effects[f"leak_{'cie'[k]}"] = {"conductance": leak[k]}
    if "heat_exchange" in parts:
        kw["heat_time_constant"] = HEAT_TIME_CONSTANT
        effects["heat_exchange"] = {"time_constant": HEAT_TIME_CONSTANT}
    if "slow_exhaust" in parts:
        k = SLOW_EXHAUST["port"]
        kw["exhaust_ratio"] = tuple(SLOW_EXHAUST["ratio"] if j == k else 1.0 for j in range(3))
        effects[f"exhaust_{'cie'[k]}"] = {"ratio": SLOW_EXHAUST["ratio"]}
    if "cracking" in parts:
        k = CRACKING["port"]
        kw["cracking"] = tuple(CRACKING["pressure_difference"] if j == k else 0.0 for j in range(3))
        effects[f"cracking_{'cie'[k]}"] = {"pressure_difference": CRACKING["pressure_difference"]}
    return Rig(**kw), effects


def _protocol(n_runs: int, design: dict, fs: float, duration: float, rng) -> list[dict]:
    """Each run's kind, mode, motion, level, position and step (sample-aligned)."""
    L_f = min(design["geometry"]["L_fe"], design["geometry"]["L_fc"])
    n_ramp = max(1, round(RAMP_TIME * fs))
    runs = []
    for j in range(n_runs):
        kind, moving, mode = COMBOS[(j + j // len(COMBOS)) % len(COMBOS)]
        x = float(rng.choice(POSITIONS))
        level = float(rng.choice(design["levels"]))
        k_step = round(rng.uniform(*STEP_WINDOW) * fs)
        amplitude = float(rng.uniform(0.02, 0.03)) * L_f if moving else 0.0
        frequency = float(rng.uniform(3.0, 6.0)) if moving else 0.0
        runs.append({"run": j, "kind": kind, "mode": mode, "moving": moving, "level_Pa": level,
                     "L_c": x * L_f, "reduced_length": x, "amplitude_m": amplitude, "frequency_Hz": frequency,
                     "t_step_s": k_step / fs, "t_ramp_end_s": (k_step + n_ramp) / fs, "ramp_s": n_ramp / fs,
                     "duration_s": duration})
    return runs


def _simulate_run(rig: Rig, spec: dict, t: np.ndarray) -> dict:
    on = tuple(spec["level_Pa"] * f for f in MODES[spec["mode"]])
    plate = Plate(spec["L_c"], spec["amplitude_m"], spec["frequency_Hz"])
    t_a, t_b = spec["t_step_s"], spec["t_ramp_end_s"]  # k / fs, as the sample times: the ramp ends on them
    if spec["kind"] == "fill":
        supply, p0, tube0 = Supply((0.0, 0.0, 0.0), on, t_a, t_b), (0.0, 0.0, 0.0), None
    else:
        p0, tube0 = settled(rig, on, plate.at(0.0)[0])
        supply = Supply(on, (0.0, 0.0, 0.0), t_a, t_b)
    out = simulate(rig, supply, plate, t, tuple(float(p) for p in p0), tube0)
    out["ps"] = supply.samples(t)
    out["initial_pressures_Pa"] = tuple(float(p) for p in p0)
    out["initial_tube_Pa"] = tube0
    return out


def campaign(situation: str, size: int = 36, seed: int = 0, duration: float = 0.3) -> tuple[str, dict]:
    """A transient campaign as the bench records it: (CSV text, truth). See SITUATIONS."""
    if situation not in SITUATIONS:
        raise ValueError(f"situation must be one of {', '.join(SITUATIONS)}; got {situation!r}")
    if size < 3:
        raise ValueError(f"size (training runs) must be at least 3; got {size}")
    if not 0.1 <= duration <= 2.0:
        raise ValueError(f"duration must lie in [0.1, 2] s; got {duration!r}")
    name, supply_set, fs = choice(seed)
    design = DESIGNS[name]
    sigma_p = float(np.random.default_rng([32, seed]).uniform(*NOISE["p_Pa"]))
    rng = np.random.default_rng([32, seed, size, list(SITUATIONS).index(situation)])
    rig, effects = _rig(situation, design, supply_set)
    n_runs = size + size // 3
    specs = _protocol(n_runs, design, fs, duration, rng)
    t = np.arange(round(duration * fs) + 1) / fs
    rows, runs = [], []
    for spec in specs:
        out = _simulate_run(rig, spec, t)
        F = identified_force(out["L"], *out["p"], design["geometry"], design["params"])
        n = t.size
        p_rec = np.round((out["p"] + rng.normal(0.0, sigma_p, (3, n))) / 1e3, DIGITS["p"])
        ps_rec = np.round((out["ps"] + rng.normal(0.0, sigma_p, (3, n))) / 1e3, DIGITS["p"])
        L_rec = np.round((out["L"] + rng.normal(0.0, NOISE["L_m"], n)) * 1e3, DIGITS["L"])
        F_rec = np.round(F + rng.normal(0.0, NOISE["F_N"], n), DIGITS["F"])
        rows.append(np.column_stack([np.full(n, spec["run"]), t, L_rec, *p_rec, F_rec, *ps_rec]))
        runs.append(spec | {"initial_pressures_Pa": out["initial_pressures_Pa"], "initial_tube_Pa": out["initial_tube_Pa"],
                            "t": t, "L": out["L"], "p_true": out["p"], "ps_true": out["ps"], "F_true": F,
                            "T": out["T"], "p_tube": out["p_tube"], "V": out["V"],
                            "p_recorded": p_rec * 1e3, "ps_recorded": ps_rec * 1e3})
    text = _format(np.vstack(rows))
    return text, _truth(situation, size, seed, name, design, supply_set, fs, sigma_p, rig, effects, runs)


def _format(table: np.ndarray) -> str:
    d = DIGITS
    fmt = ",".join(["{:d}", f"{{:.{d['t']}f}}", f"{{:.{d['L']}f}}", *[f"{{:.{d['p']}f}}"] * 3, f"{{:.{d['F']}f}}",
                    *[f"{{:.{d['p']}f}}"] * 3])
    lines = [fmt.format(int(r[0]), *r[1:]) for r in table.tolist()]
    return HEADER + "\n" + "\n".join(lines) + "\n"


def _rmse(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean((a - b) ** 2)))


def _truth(situation, size, seed, name, design, supply_set, fs, sigma_p, rig, effects, runs) -> dict:
    p_true = np.concatenate([r["p_true"] for r in runs], axis=1)
    p_rec = np.concatenate([r["p_recorded"] for r in runs], axis=1)
    ps_true = np.concatenate([r["ps_true"] for r in runs], axis=1)
    ps_rec = np.concatenate([r["ps_recorded"] for r in runs], axis=1)
    floor = {k: _rmse(p_rec[j], p_true[j]) for j, k in enumerate("cie")}
    floor["overall"] = _rmse(p_rec, p_true)
    floor["supply"] = _rmse(ps_rec, ps_true)
    ids = [r["run"] for r in runs]
    heat = rig.heat_time_constant is not None
    return {
        "situation": situation, "description": SITUATIONS[situation], "size": size, "seed": seed,
        "n_runs": len(runs), "heldout_runs": ids[3::4], "training_runs": [i for i in ids if i % 4 != 3],
        "design": name, "geometry": dict(design["geometry"]), "params": dict(design["params"]),
        "valves": {"conductance": dict(zip("cie", rig.conductance, strict=True)), "critical_pressure_ratio": rig.b,
                   "subsonic_index": rig.m, "laminar_ratio": rig.r_lam, "set": supply_set["name"]},
        "dead_volumes": dict(zip("cie", rig.dead_volume, strict=True)),
        "gas": ({"model": "energy balance with heat exchange", "gamma": GAMMA_AIR,
                 "heat_time_constant": rig.heat_time_constant} if heat else
                {"model": "polytropic, eq. (5)", "polytropic_index": rig.polytropic_index}),
        "constants": {"P_atm": P_ATM, "T_0": T_0, "R": R_GAS, "rho_N": RHO_N},
        "effects": effects, "expected_library_effects": EXPECTED[situation],
        "noise": {"p_Pa": sigma_p, "ps_Pa": sigma_p, "L_m": NOISE["L_m"], "F_N": NOISE["F_N"]},
        "digits": dict(DIGITS), "sample_rate_Hz": fs, "duration_s": runs[0]["duration_s"],
        "noise_floor": floor, "runs": runs,
    }


def supply_parameters_fields(truth: dict) -> dict:
    """The truth's supply side as the keyword arguments of ``bifac3_model.SupplyParameters`` (plain
    numbers; the dead volumes as (c, i, e)) - for a test to build the library's from."""
    v = truth["valves"]
    return {"conductance_c": v["conductance"]["c"], "conductance_i": v["conductance"]["i"],
            "conductance_e": v["conductance"]["e"], "critical_pressure_ratio": v["critical_pressure_ratio"],
            "polytropic_index": truth["gas"].get("polytropic_index", GAMMA_AIR),
            "subsonic_index": v["subsonic_index"], "laminar_ratio": v["laminar_ratio"],
            "dead_volumes": tuple(truth["dead_volumes"][k] for k in "cie")}
