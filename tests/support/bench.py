"""An independent static test bench for the BiFAC3 force model (issue 31).

Written apart from the library and from its loop, with its own code: numpy only, nothing imported
from ``bifac3_model``. It simulates what a static bench records (section 6 of Ferraresi, Franco &
Quaglia 2014: a servo-actuator moves the plates, proportional valves hold the chamber pressures,
an LVDT reads L, a load cell reads F) from the paper's identified model, eq. (21):

    F = F_mea + F_mca - F_p + F_k
    F_ma  = pi r L_f cos(phi + c) / (phi + c) |dp|         eq. (9) with (19)-(20); |dp|: a fibre only pulls
    F_p   = pi [r_c^2 p_c + (r_i^2 - r_c^2) p_i + (r_e^2 - r_i^2) p_e]   eq. (10)
    F_k   = k (L - L_f + c_m)                               eq. (18); L_f = min(L_fe, L_fc) (the paper has one)
    L / L_f = sin(phi) / phi                                eq. (7), solved here by bisection on [0, pi]

dp is p_i - p_c across the central membrane and p_e across the external one. Tensile force positive.

Modes (section 2, figure 4, and eqs. (13)-(15)): tension p_c = 0, p_i = p_e = p; compression A
p_c = p_i = p, p_e = 0; compression B all three chambers at p (the paper: "supplying all three
chambers", eq. (15) "p_c = p_i = p_e = p").

API: ``campaign(situation, size, seed) -> (csv_text, truth)`` for every name in ``SITUATIONS`` and
sizes 600 or 6000 (any size >= 60 works); ``identified_force`` and ``phi_of_reduced_length`` (this
module's own eq. (21) and eq. (7)); ``DESIGNS`` (the two actuators, neither the prototype).
The seed picks the design: even seeds the r_e = 45 mm actuator, odd seeds the r_e = 80 mm one.

Each situation is one thing a real bench does (issue 31), on top of the same protocol; the truth
says what was injected and its values, the true and declared geometry, the true parameters, the
noise levels and the noise floor: the RMSE of the true model (every injected effect included,
evaluated at the recorded, noisy and rounded inputs) against the recorded force. Its arrays hold, at
each sample, the true L and v, the sign of the last motion ``last_sign`` (+1 extending, -1
shortening, kept at rest; 0 before the first motion: the direction friction acts with in the
situations that inject it) and ``travel``, how far the plate has moved since it was last at rest [m].
"""

from __future__ import annotations

import math

import numpy as np

HEADER = "t_s,L_mm,p_c_kPa,p_i_kPa,p_e_kPa,F_N"
"""The project's canonical header (s, mm, kPa gauge, N)."""

MODES = {"tension": (0.0, 1.0, 1.0), "compression_a": (1.0, 1.0, 0.0), "compression_b": (1.0, 1.0, 1.0)}
"""(p_c, p_i, p_e) as multiples of the supply pressure (figure 4, eqs. (13)-(15))."""

_PROPORTIONS = (0.0601 / 0.0658, 0.0501 / 0.0658)
"""r_i / r_e and r_c / r_e of the paper's prototype, used to scale the radii of other sizes."""

DESIGNS = {
    # r_e = 45 mm with the prototype's proportions, slimmer fibres (delta = 1.2)
    "r45": {"geometry": {"r_e": 0.045, "r_i": round(0.045 * _PROPORTIONS[0], 5),
                         "r_c": round(0.045 * _PROPORTIONS[1], 5), "L_fe": 0.054, "L_fc": 0.054},
            "params": {"k": 5200.0, "c_m": 0.0035, "c_e": math.radians(5.5), "c_c": math.radians(11.0)},
            "pressures": (30e3, 60e3, 90e3)},
    # r_e = 80 mm, delta = 1.4, a central fibre 2 mm shorter than the external one
    "r80": {"geometry": {"r_e": 0.080, "r_i": 0.0731, "r_c": 0.0609, "L_fe": 0.112, "L_fc": 0.110},
            "params": {"k": 11500.0, "c_m": 0.0065, "c_e": math.radians(7.5), "c_c": math.radians(15.0)},
            "pressures": (25e3, 50e3, 75e3)},
}

NOISE = {"F_N": 0.5, "L_m": 5e-6, "p_Pa": 100.0}
"""Standard deviations of the sensors: load cell, LVDT, each pressure transducer."""
DIGITS = {"t": 4, "L": 4, "p": 3, "F": 3}
"""Decimals written: t [s], L [mm], pressures [kPa], F [N] (as a bench's export would)."""
REDUCED = (0.75, 0.97)
"""Sweep ends as L / L_f (of the declared geometry, the shorter fibre)."""
SPEED = 1e-3
"""Plate speed of the sweeps [m/s] unless a situation sets several."""

SITUATIONS = {
    "clean": "nothing injected: three modes, three pressures, a down and an up sweep at each level",
    "pauses": "the plate held and nothing recorded while the pressure changes: a 20-45 s gap at each level change",
    "static_friction": "Coulomb friction F_fr = 6 N that keeps the sign of the last motion at rest and at a reversal; "
                       "2 s of samples recorded at rest at each sweep end",
    "gain_damping": "the external-chamber transducer reads 1.05 x the true p_e, with viscous damping "
                    "c_v dL/dt (c_v = 1500 N s/m); sweeps at 1, 3 and 6 mm/s",
    "short": "one mode (tension), one pressure, two sweeps: 60 samples at size 600 (size // 10 in general)",
    "drift": "membrane stiffness k rising 5 % linearly in time over the campaign; a reference sweep pair "
             "(tension, middle pressure) at its start, middle and end",
    "stribeck": "Stribeck friction F_s = 14 N, F_c = 5 N, v_s = 1 mm/s, sign of the last motion kept at a "
                "reversal; sweeps at 0.5, 1, 2 and 4 mm/s",
    "fibre_length": "the data made with L_fe and L_fc 2 % longer than the geometry the user declares",
    "lab_export": "the clean campaign written with ';' as separator and decimal commas",
}


# --- the model: eqs. (7), (9), (10), (18), (21) ----------------------------------------------------

def _one_minus_sinc(phi: np.ndarray) -> np.ndarray:
    """1 - sin(phi)/phi, to full relative precision: its series below 0.5 rad (eight terms, the ninth
    under 1e-18 of the sum), the quotient above (cancellation at most 25 ulps there)."""
    phi = np.asarray(phi, dtype=float)
    p2 = phi * phi
    series, term = np.zeros_like(phi), np.ones_like(phi)
    for k in range(1, 9):
        term = term * p2 / ((2 * k) * (2 * k + 1))
        series = series + (term if k % 2 else -term)
    safe = np.where(phi < 0.5, 1.0, phi)
    return np.where(phi < 0.5, series, 1.0 - np.sin(safe) / safe)


def phi_of_reduced_length(x) -> np.ndarray:
    """The root phi in [0, pi) of sin(phi)/phi = x (eq. (7)) for 0 < x <= 1, by bisection to the last bit.

    sin(phi)/phi decreases strictly on [0, pi], from 1 to 0, so the root is unique, and it lies in
    [phi0, min(1.5 phi0, pi)] with phi0 = sqrt(6 (1 - x)) (the series of 1 - sinc alternates): 64
    halvings of that bracket reach the spacing of doubles. The comparison is made on 1 - sin(phi)/phi against 1 - x (exact in floating point for
    x near 1), so that phi keeps its relative precision as L -> L_f (phi ~ sqrt(6 (1 - x))), where a
    comparison of sin(phi)/phi with x would lose half the digits. Raises ValueError outside (0, 1].
    """
    x = np.asarray(x, dtype=float)
    if not np.all((x > 0.0) & (x <= 1.0)):
        raise ValueError("L / L_f must lie in (0, 1]: a fibre cannot stretch and the plates cannot touch")
    gap = 1.0 - x
    lo = np.zeros_like(x)
    hi = np.minimum(math.pi, np.sqrt(6.0 * gap) * 1.5 + 1e-300)  # 1 - sinc(phi) <= phi^2/6: the root is above
    lo = np.minimum(np.sqrt(6.0 * gap), hi)
    lo = np.where(_one_minus_sinc(lo) <= gap, lo, 0.0)
    for _ in range(64):
        mid = 0.5 * (lo + hi)
        below = _one_minus_sinc(mid) < gap  # the root lies beyond mid
        lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
    return np.where(gap == 0.0, 0.0, 0.5 * (lo + hi))


def membrane_pull(r: float, L_f: float, phi, c: float, dp) -> np.ndarray:
    """Eq. (9) with the angle correction c (eqs. (19)-(20)) and |dp| [N]."""
    angle = np.asarray(phi) + c
    return math.pi * r * L_f * np.cos(angle) / angle * np.abs(dp)


def plate_pressure(p_c, p_i, p_e, g: dict) -> np.ndarray:
    """Eq. (10) [N]."""
    return math.pi * (g["r_c"] ** 2 * np.asarray(p_c) + (g["r_i"] ** 2 - g["r_c"] ** 2) * np.asarray(p_i)
                      + (g["r_e"] ** 2 - g["r_i"] ** 2) * np.asarray(p_e))


def identified_force(L, p_c, p_i, p_e, geometry: dict, params: dict, k=None) -> np.ndarray:
    """Eq. (21) [N]: ``geometry`` {r_e, r_i, r_c, L_fe, L_fc} [m], ``params`` {k [N/m], c_m [m], c_e, c_c [rad]};
    ``k`` overrides params["k"] (one value per sample for a drifting stiffness)."""
    g, q = geometry, params
    L = np.asarray(L, dtype=float)
    phi_e = phi_of_reduced_length(L / g["L_fe"])
    phi_c = phi_e if g["L_fc"] == g["L_fe"] else phi_of_reduced_length(L / g["L_fc"])
    p_c, p_i, p_e = (np.asarray(p, dtype=float) for p in (p_c, p_i, p_e))
    F_mea = membrane_pull(g["r_e"], g["L_fe"], phi_e, q["c_e"], p_e)
    F_mca = membrane_pull(g["r_c"], g["L_fc"], phi_c, q["c_c"], p_i - p_c)
    F_k = (q["k"] if k is None else np.asarray(k)) * (L - min(g["L_fe"], g["L_fc"]) + q["c_m"])
    return F_mea + F_mca - plate_pressure(p_c, p_i, p_e, g) + F_k


# --- the protocol: what the servo-actuator and the valves do ----------------------------------------

def _levels(situation: str, design: dict) -> list[tuple[str, float, tuple[float, ...], bool]]:
    """(mode, supply pressure [Pa], speed of each sweep [m/s], a reference pair?) of each pressure level."""
    pressures = design["pressures"]
    if situation == "short":
        return [("tension", pressures[1], (SPEED, SPEED), False)]
    speeds = {"gain_damping": (1e-3, 3e-3, 6e-3), "stribeck": (0.5e-3, 1e-3, 2e-3, 4e-3)}.get(situation, (SPEED,))
    levels, i = [], 0
    for mode in MODES:
        for p in pressures:
            levels.append((mode, p, (speeds[i % len(speeds)], speeds[(i + 1) % len(speeds)]), False))
            i += 2
    if situation == "drift":  # the reference pair at the start, in the middle and at the end
        ref = ("tension", pressures[1], (SPEED, SPEED), True)
        half = len(levels) // 2
        levels = [ref, *levels[:half], ref, *levels[half:], ref]
    return levels


def _segments(situation: str, design: dict, L_lo: float, L_hi: float, rng) -> list[dict]:
    """The plate's programme: moves (recorded), dwells (recorded, at rest) and gaps (not recorded)."""
    dwell = 2.0 if situation == "static_friction" else 0.0
    out = []
    for j, (mode, p, speeds, _) in enumerate(_levels(situation, design)):
        level = {"mode": mode, "p": p, "level": j}
        if situation == "pauses" and j > 0:
            out.append({"kind": "gap", "dur": float(rng.uniform(20.0, 45.0)), "L0": L_hi, "L1": L_hi, **level})
        for s, (L0, L1) in enumerate(((L_hi, L_lo), (L_lo, L_hi))):
            speed = speeds[s % len(speeds)]
            out.append({"kind": "move", "dur": abs(L1 - L0) / speed, "L0": L0, "L1": L1,
                        "v": math.copysign(speed, L1 - L0), **level})
            if dwell:
                out.append({"kind": "dwell", "dur": dwell, "L0": L1, "L1": L1, **level})
    return out


def _sample(segments: list[dict], n: int) -> dict:
    """n samples at a uniform period over the recorded time (gaps add time but no samples)."""
    rec = [s for s in segments if s["kind"] != "gap"]
    durations = np.array([s["dur"] for s in rec])
    starts_rec = np.concatenate([[0.0], np.cumsum(durations)[:-1]])
    dt = durations.sum() / n
    t_rec = np.arange(n) * dt
    seg = np.searchsorted(starts_rec, t_rec, side="right") - 1
    # wall-clock start of each recorded segment: recorded time before it plus the gaps before it
    gap_before, acc = [], 0.0
    for s in segments:
        if s["kind"] == "gap":
            acc += s["dur"]
        else:
            gap_before.append(acc)
    gap_before = np.array(gap_before)
    tau = t_rec - starts_rec[seg]
    L0 = np.array([s["L0"] for s in rec])[seg]
    v_seg = np.array([s.get("v", 0.0) for s in rec])[seg]
    L = L0 + v_seg * tau
    # a move's first instant is at rest: a sample that falls on it lands a rounding error (1e-13 s) after it
    moving = np.array([s["kind"] == "move" for s in rec])[seg] & (tau > 1e-9 * dt)
    v = np.where(moving, v_seg, 0.0)
    # the sign of the last motion, kept at rest (a dwell, the instant of a reversal): a forward fill
    idx = np.where(moving, np.arange(n), -1)
    idx = np.maximum.accumulate(idx)
    last = np.where(idx >= 0, np.sign(v_seg)[np.maximum(idx, 0)], 0.0)
    # how far the plate has moved since it was last at rest (a move starts at rest): 0 at rest
    travel = np.where(moving, np.abs(v_seg) * tau, 0.0)
    t = t_rec + gap_before[seg]
    return {"t": t, "L": L, "v": v, "last_sign": last, "travel": travel, "segment": seg, "dt": dt,
            "mode": [rec[i]["mode"] for i in seg], "p": np.array([s["p"] for s in rec])[seg],
            "level": np.array([s["level"] for s in rec])[seg], "kind": np.array([s["kind"] for s in rec])[seg]}


# --- a campaign --------------------------------------------------------------------------------------

def _effects(situation: str) -> dict:
    return {
        "static_friction": {"static_friction": {"F_fr_N": 6.0}},
        "gain_damping": {"pressure_sensor_e_gain": {"gain": 0.05}, "viscous_damping": {"c_v_Ns_per_m": 1500.0}},
        "drift": {"stiffness_drift": {"relative_rise": 0.05, "over": "the campaign's time, linearly"}},
        "stribeck": {"stribeck_friction": {"F_s_N": 14.0, "F_c_N": 5.0, "v_s_m_per_s": 1e-3}},
        "fibre_length": {"fibre_length_misdeclared": {"true_over_declared": 1.02}},
    }.get(situation, {})


EXPECTED = {
    "clean": (), "pauses": (), "short": (), "lab_export": (),
    "static_friction": ("friction",), "gain_damping": ("pressure_sensor_e", "viscous_damping"),
    "drift": ("stiffness_drift",), "stribeck": ("stribeck_friction",), "fibre_length": (),
}
"""The library effect(s) that name what was injected, where the library has one (issue 31: "the right
effect named"); () where nothing was injected or what was injected is no effect of the actuator (a
mis-declared geometry: the loop's report says so, tests/model/test_loop_bench_effects.py)."""


def _true_force(s: dict, L, p_c, p_i, p_e, t, geometry: dict, params: dict, effects: dict, t_end: float) -> np.ndarray:
    """The bench's truth: eq. (21) plus every injected effect, at the given inputs (true pressures)."""
    k = None
    if "stiffness_drift" in effects:
        k = params["k"] * (1.0 + effects["stiffness_drift"]["relative_rise"] * np.asarray(t) / t_end)
    F = identified_force(L, p_c, p_i, p_e, geometry, params, k=k)
    if "static_friction" in effects:
        F = F + effects["static_friction"]["F_fr_N"] * s["last_sign"]
    if "stribeck_friction" in effects:
        e = effects["stribeck_friction"]
        speed = np.abs(s["v"])
        F = F + s["last_sign"] * (e["F_c_N"] + (e["F_s_N"] - e["F_c_N"]) * np.exp(-(speed / e["v_s_m_per_s"]) ** 2))
    if "viscous_damping" in effects:
        F = F + effects["viscous_damping"]["c_v_Ns_per_m"] * s["v"]
    return F


def _format(columns: list[np.ndarray], digits: list[int], sep: str = ",", decimal: str = ".") -> str:
    header = HEADER.replace(",", sep)
    fmt = sep.join(f"{{:.{d}f}}" for d in digits)
    lines = [fmt.format(*row) for row in zip(*(c.tolist() for c in columns), strict=True)]
    text = header + "\n" + "\n".join(lines) + "\n"
    if decimal != ".":
        body = "\n".join(lines).replace(".", decimal)
        text = header + "\n" + body + "\n"
    return text


def design_for(seed: int) -> str:
    """The design a seed uses: even seeds r45, odd seeds r80."""
    return "r45" if seed % 2 == 0 else "r80"


def campaign(situation: str, size: int = 600, seed: int = 0) -> tuple[str, dict]:
    """A static campaign as a bench records it: (CSV text, truth). See SITUATIONS."""
    if situation not in SITUATIONS:
        raise ValueError(f"situation must be one of {', '.join(SITUATIONS)}; got {situation!r}")
    if size < 60:
        raise ValueError(f"size must be at least 60; got {size}")
    name = design_for(seed)
    design = DESIGNS[name]
    rng = np.random.default_rng([31, seed, size, list(SITUATIONS).index(situation)])
    declared = dict(design["geometry"])
    params = dict(design["params"])
    effects = _effects(situation)
    true_geometry = dict(declared)
    if "fibre_length_misdeclared" in effects:
        f = effects["fibre_length_misdeclared"]["true_over_declared"]
        true_geometry["L_fe"], true_geometry["L_fc"] = declared["L_fe"] * f, declared["L_fc"] * f
    L_f = min(declared["L_fe"], declared["L_fc"])
    L_lo, L_hi = REDUCED[0] * L_f, REDUCED[1] * L_f
    n = size // 10 if situation == "short" else size
    segments = _segments(situation, design, L_lo, L_hi, rng)
    s = _sample(segments, n)
    factors = np.array([MODES[m] for m in s["mode"]])
    p_true = factors * s["p"][:, None]  # columns p_c, p_i, p_e
    t_end = float(s["t"][-1])
    F_clean = _true_force(s, s["L"], *p_true.T, s["t"], true_geometry, params, effects, t_end)
    # the sensors: noise on each reading, a gain on the external transducer, rounding of the export
    gain_e = effects.get("pressure_sensor_e_gain", {}).get("gain", 0.0)
    L_rec = np.round((s["L"] + rng.normal(0.0, NOISE["L_m"], n)) * 1e3, DIGITS["L"])  # mm
    p_read = p_true + rng.normal(0.0, NOISE["p_Pa"], p_true.shape)
    p_read[:, 2] = (1.0 + gain_e) * p_true[:, 2] + (p_read[:, 2] - p_true[:, 2])
    p_rec = np.round(p_read / 1e3, DIGITS["p"])  # kPa
    F_rec = np.round(F_clean + rng.normal(0.0, NOISE["F_N"], n), DIGITS["F"])
    t_rec = np.round(s["t"], DIGITS["t"])
    # the floor: the true model (every effect) at the recorded inputs, against the recorded force
    p_back = p_rec * 1e3
    p_back[:, 2] = p_back[:, 2] / (1.0 + gain_e)
    L_back = np.minimum(L_rec * 1e-3, min(true_geometry["L_fe"], true_geometry["L_fc"]))
    F_model_rec = _true_force(s, L_back, *p_back.T, t_rec, true_geometry, params, effects, t_end)
    floor = float(np.sqrt(np.mean((F_rec - F_model_rec) ** 2)))
    columns = [t_rec, L_rec, p_rec[:, 0], p_rec[:, 1], p_rec[:, 2], F_rec]
    digits = [DIGITS["t"], DIGITS["L"], DIGITS["p"], DIGITS["p"], DIGITS["p"], DIGITS["F"]]
    lab = situation == "lab_export"
    text = _format(columns, digits, ";" if lab else ",", "," if lab else ".")
    truth = _truth(situation, size, seed, name, design, declared, true_geometry, params, effects, segments, s,
                   floor, F_rec - F_clean, F_clean, F_model_rec, p_true, lab)
    return text, truth


def _truth(situation, size, seed, name, design, declared, true_geometry, params, effects, segments, s, floor,
           force_noise, F_clean, F_model_rec, p_true, lab) -> dict:
    t, n = s["t"], s["t"].size
    level = s["level"]
    changes = np.flatnonzero(np.diff(level) != 0) + 1  # first sample of each new pressure level
    gaps = [{"after_t_s": float(t[i - 1]), "before_t_s": float(t[i]), "gap_s": float(t[i] - t[i - 1]),
             "index": int(i)} for i in changes if t[i] - t[i - 1] > 5 * s["dt"]]
    dwell_idx = np.flatnonzero(s["kind"] == "dwell")
    moves = [g for g in segments if g["kind"] == "move"]
    ref = []
    if situation == "drift":
        first = [int(np.flatnonzero(level == j)[0]) for j in np.unique(level)]
        ref = [{"level": j, "t_start_s": float(t[first[j]])}
               for j, level_j in enumerate(_levels(situation, design)) if level_j[3]]
    return {
        "situation": situation, "description": SITUATIONS[situation], "size": size, "seed": seed, "n": n,
        "design": name,
        "geometry_true": true_geometry, "geometry_declared": declared,
        "params": params, "params_deg": {"c_e": math.degrees(params["c_e"]), "c_c": math.degrees(params["c_c"])},
        "effects": effects, "expected_library_effects": EXPECTED[situation],
        "noise": dict(NOISE), "digits": dict(DIGITS),
        "noise_floor": floor,
        "force_noise_rms": float(np.sqrt(np.mean(force_noise ** 2))),
        "csv": {"separator": ";" if lab else ",", "decimal": "," if lab else "."},
        "protocol": {
            "modes": sorted({m for m in s["mode"]}), "pressures_Pa": sorted({float(p) for p in s["p"]}),
            "reduced_lengths": REDUCED, "speeds_m_per_s": sorted({abs(g["v"]) for g in moves}),
            "sweeps": len(moves), "levels": int(level.max()) + 1, "sample_period_s": s["dt"],
            "duration_s": float(t[-1] - t[0]), "level_starts": [int(i) for i in changes],
            "gaps": gaps, "dwell_samples": int(dwell_idx.size), "dwell_index": dwell_idx,
            "reference_sweeps": ref,
        },
        "arrays": {"t": t, "L": s["L"], "v": s["v"], "last_sign": s["last_sign"], "travel": s["travel"],
                   "p_true": p_true,
                   "level": level, "kind": s["kind"], "F_clean": F_clean, "F_model_at_recorded": F_model_rec},
    }


def declared_geometry(truth: dict) -> tuple[float, float, float, float, float]:
    """(r_e, r_i, r_c, L_fe, L_fc) [m] the user declares, in the order of ``bifac3_model.Geometry``."""
    g = truth["geometry_declared"]
    return g["r_e"], g["r_i"], g["r_c"], g["L_fe"], g["L_fc"]
