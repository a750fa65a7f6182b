"""The independent test bench of issue 31 (tests/support/bench.py), checked on its own and against the
library: the same eq. (21) to 1e-6 relative where nothing is injected, every campaign importable (the
lab export refused today, with a message), and gaps, dwells, drifts and the rest where they should be.
No loop runs here."""

from __future__ import annotations

import ast
import math
from functools import cache
from pathlib import Path

import numpy as np
import pytest

import bifac3_model as bm
from app.csv_import import CsvError, parse_csv
from tests.support import bench

SIZES = (600, 6000)
SEEDS = (0, 1)
CASES = [(s, n, seed) for s in bench.SITUATIONS for n in SIZES for seed in SEEDS]
SOURCE = Path(bench.__file__)


@cache
def made(situation: str, size: int, seed: int):
    return bench.campaign(situation, size, seed)


def library_geometry(g: dict) -> bm.Geometry:
    return bm.Geometry(g["r_e"], g["r_i"], g["r_c"], g["L_fe"], g["L_fc"])


def library_params(q: dict) -> bm.IdentifiedParameters:
    return bm.IdentifiedParameters(k=q["k"], c_m=q["c_m"], c_e=q["c_e"], c_c=q["c_c"])


def relative(a, b) -> np.ndarray:
    return np.abs(np.asarray(a) - np.asarray(b)) / np.maximum(np.abs(np.asarray(b)), 1.0)


# --- written apart ------------------------------------------------------------------------------

def test_the_generator_imports_nothing_of_the_library_and_stays_small():
    tree = ast.parse(SOURCE.read_text())
    imported = {a.name.split(".")[0] for node in ast.walk(tree) if isinstance(node, ast.Import) for a in node.names}
    imported |= {(node.module or "").split(".")[0] for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)}
    assert imported <= {"__future__", "math", "numpy"}, imported
    assert len(SOURCE.read_text().splitlines()) < 600


def test_modes_are_the_papers():
    """Figure 4 and eqs. (13)-(15): compression B supplies all three chambers."""
    assert bench.MODES == {m: tuple(float(f) for f in bm.MODES[m]) for m in bm.MODES}


def test_designs_are_not_the_prototype():
    proto = bm.PROTOTYPE.geometry
    for d in bench.DESIGNS.values():
        assert abs(d["geometry"]["r_e"] - proto.r_e) > 0.01
        assert d["params"]["k"] != bm.PROTOTYPE.identified.k


# --- (a) the same model as the library ------------------------------------------------------------

def test_phi_solves_eq_7_to_machine_precision():
    x = np.concatenate([np.linspace(1e-3, 1.0, 2001), 1.0 - np.logspace(-12, -2, 50)])
    phi = bench.phi_of_reduced_length(x)
    assert np.all((phi >= 0) & (phi < math.pi))
    assert np.max(np.abs(np.sin(phi) - x * phi)) < 8 * np.finfo(float).eps  # a few ulps of terms of order 1
    # to the last bits in phi, also as L -> L_f (phi ~ sqrt(6 (1 - x))), where the library agrees (both
    # were checked against a 40-digit root: within 3e-16 relative)
    assert np.allclose(phi, bm.phi_of_length(x, 1.0), rtol=1e-14, atol=0)
    with pytest.raises(ValueError):
        bench.phi_of_reduced_length([1.01])


@pytest.mark.parametrize("name", bench.DESIGNS)
def test_identified_force_agrees_with_the_library_over_the_operating_range(name):
    d = bench.DESIGNS[name]
    g, q = d["geometry"], d["params"]
    L_f = min(g["L_fe"], g["L_fc"])
    L = np.linspace(0.66, 1.0, 400) * L_f
    worst = 0.0
    for fc, fi, fe in bench.MODES.values():
        for p in (*d["pressures"], 0.0, 150e3):
            ours = bench.identified_force(L, fc * p, fi * p, fe * p, g, q)
            lib = bm.identified_force(L, fc * p, fi * p, fe * p, library_geometry(g), library_params(q))
            worst = max(worst, float(relative(ours, lib).max()))
    # off the modes too: reversed differences (|dp|), p_e above p_i
    rng = np.random.default_rng(5)
    p = rng.uniform(-50e3, 200e3, (3, L.size))
    ours = bench.identified_force(L, *p, g, q)
    lib = bm.identified_force(L, *p, library_geometry(g), library_params(q))
    worst = max(worst, float(relative(ours, lib).max()))
    assert worst < 1e-6, worst


@pytest.mark.parametrize("situation", ["clean", "pauses", "short", "lab_export"])
@pytest.mark.parametrize("seed", SEEDS)
def test_a_campaign_with_nothing_injected_is_the_librarys_eq_21(situation, seed):
    _, truth = made(situation, 600, seed)
    a = truth["arrays"]
    lib = bm.identified_force(a["L"], *a["p_true"].T, library_geometry(truth["geometry_true"]),
                              library_params(truth["params"]))
    assert relative(a["F_clean"], lib).max() < 1e-6


# --- (b) the importer -------------------------------------------------------------------------------

@pytest.mark.parametrize("situation,size,seed", [c for c in CASES if c[0] != "lab_export"])
def test_every_campaign_imports(situation, size, seed):
    text, truth = made(situation, size, seed)
    assert text.splitlines()[0] == bench.HEADER
    data = parse_csv(text.encode())
    assert isinstance(data, bm.Dataset) and data.n == truth["n"]
    assert np.all(np.diff(data.t) > 0)
    # the floor again, from what the importer read and this module's own truth model
    a = truth["arrays"]
    assert np.allclose(data.L, a["L"], atol=5 * bench.NOISE["L_m"])
    assert np.allclose(data.p_c, a["p_true"][:, 0], atol=6 * bench.NOISE["p_Pa"])
    resid = data.F - truth["arrays"]["F_model_at_recorded"]
    assert math.isclose(float(np.sqrt(np.mean(resid ** 2))), truth["noise_floor"], rel_tol=1e-9)


@pytest.mark.parametrize("size,seed", [(n, s) for n in SIZES for s in SEEDS])
def test_the_lab_export_is_refused_today_with_a_message(size, seed):
    text, truth = made("lab_export", size, seed)
    assert truth["csv"] == {"separator": ";", "decimal": ","}
    assert text.splitlines()[0] == bench.HEADER.replace(",", ";")
    assert "," in text.splitlines()[1] and "." not in text.splitlines()[1]
    with pytest.raises(CsvError) as refused:
        parse_csv(text.encode())
    assert str(refused.value)  # what it says is reported by the session; the issue wants ';' and ',' named
    # the same numbers as the clean campaign once converted: the export is the only difference
    converted = text.replace(",", ".").replace(";", ",")
    assert parse_csv(converted.encode()).n == truth["n"]


# --- (c) where things are ---------------------------------------------------------------------------

@pytest.mark.parametrize("size,seed", [(n, s) for n in SIZES for s in SEEDS])
def test_pauses_leave_a_gap_at_each_level_change_and_only_there(size, seed):
    text, truth = made("pauses", size, seed)
    data = parse_csv(text.encode())
    proto = truth["protocol"]
    dt = np.diff(data.t)
    big = np.flatnonzero(dt > 5 * proto["sample_period_s"]) + 1
    assert big.tolist() == proto["level_starts"] == [g["index"] for g in proto["gaps"]]
    assert len(big) == proto["levels"] - 1
    assert np.all((dt[big - 1] > 20.0) & (dt[big - 1] < 45.0 + proto["sample_period_s"]))
    # the plate is held through the gap: L before and after it at the same end of the sweep
    assert np.all(np.abs(truth["arrays"]["L"][big] - truth["arrays"]["L"][big - 1]) < 0.01 * data.L.max())
    clean = parse_csv(made("clean", size, seed)[0].encode())
    assert np.max(np.diff(clean.t)) < 1.5 * made("clean", size, seed)[1]["protocol"]["sample_period_s"]


@pytest.mark.parametrize("size,seed", [(n, s) for n in SIZES for s in SEEDS])
def test_static_friction_holds_its_sign_at_rest(size, seed):
    _, truth = made("static_friction", size, seed)
    a, proto = truth["arrays"], truth["protocol"]
    dwell = proto["dwell_index"]
    assert dwell.size >= 2 * proto["sweeps"]  # samples at rest at each sweep end
    assert np.all(a["v"][dwell] == 0.0) and np.all(a["last_sign"][dwell] != 0.0)
    F_fr = truth["effects"]["static_friction"]["F_fr_N"]
    model = bench.identified_force(a["L"], *a["p_true"].T, truth["geometry_true"], truth["params"])
    extra = a["F_clean"] - model
    assert np.allclose(np.abs(extra[1:]), F_fr)  # never 0: not at a reversal, not at rest
    # at rest after a sweep down (L falling) the friction is the sign of that motion
    L_lo = min(a["L"])
    low = dwell[np.isclose(a["L"][dwell], L_lo)]
    assert low.size and np.all(extra[low] < 0)


@pytest.mark.parametrize("size,seed", [(n, s) for n in SIZES for s in SEEDS])
def test_the_external_transducer_reads_five_percent_high_and_damping_follows_speed(size, seed):
    text, truth = made("gain_damping", size, seed)
    data = parse_csv(text.encode())
    a = truth["arrays"]
    loaded = a["p_true"][:, 2] > 0
    ratio = np.median(data.p_e[loaded] / a["p_true"][loaded, 2])
    assert abs(ratio - 1.05) < 0.003
    assert abs(np.median(data.p_i[loaded] / a["p_true"][loaded, 1]) - 1.0) < 0.003
    model = bench.identified_force(a["L"], *a["p_true"].T, truth["geometry_true"], truth["params"])
    c_v = truth["effects"]["viscous_damping"]["c_v_Ns_per_m"]
    assert np.allclose(a["F_clean"] - model, c_v * a["v"])
    assert len(truth["protocol"]["speeds_m_per_s"]) == 3


@pytest.mark.parametrize("seed", SEEDS)
def test_the_short_campaign(seed):
    text, truth = made("short", 600, seed)
    data = parse_csv(text.encode())
    assert data.n == 60 and truth["protocol"]["sweeps"] == 2
    assert truth["protocol"]["modes"] == ["tension"] and len(truth["protocol"]["pressures_Pa"]) == 1
    assert made("short", 6000, seed)[1]["n"] == 600


@pytest.mark.parametrize("size,seed", [(n, s) for n in SIZES for s in SEEDS])
def test_the_stiffness_drifts_in_time_and_the_reference_sweep_repeats(size, seed):
    _, truth = made("drift", size, seed)
    a = truth["arrays"]
    refs = truth["protocol"]["reference_sweeps"]
    assert len(refs) == 3 and refs[0]["level"] == 0 and refs[-1]["level"] == truth["protocol"]["levels"] - 1
    t0, t_mid, t_end = (r["t_start_s"] for r in refs)
    assert t0 == 0.0 and 0.35 < t_mid / a["t"][-1] < 0.65 and t_end / a["t"][-1] > 0.85
    model = bench.identified_force(a["L"], *a["p_true"].T, truth["geometry_true"], truth["params"])
    g, q = truth["geometry_true"], truth["params"]
    dL = a["L"] - min(g["L_fe"], g["L_fc"]) + q["c_m"]
    k_t = (a["F_clean"] - model) / dL / q["k"]
    assert np.allclose(k_t, 0.05 * a["t"] / a["t"][-1], atol=1e-9)
    # the three reference pairs: same mode, pressure and L path
    ref_rows = [np.flatnonzero(a["level"] == r["level"]) for r in refs]
    assert len({tuple(np.round(a["p_true"][i[0]], 6)) for i in ref_rows}) == 1


@pytest.mark.parametrize("size,seed", [(n, s) for n in SIZES for s in SEEDS])
def test_stribeck_friction_falls_with_speed(size, seed):
    _, truth = made("stribeck", size, seed)
    a = truth["arrays"]
    e = truth["effects"]["stribeck_friction"]
    model = bench.identified_force(a["L"], *a["p_true"].T, truth["geometry_true"], truth["params"])
    extra = np.abs(a["F_clean"] - model)
    speeds = truth["protocol"]["speeds_m_per_s"]
    assert speeds == [0.5e-3, 1e-3, 2e-3, 4e-3]
    level = [float(np.median(extra[np.isclose(np.abs(a["v"]), v)])) for v in speeds]
    expect = [e["F_c_N"] + (e["F_s_N"] - e["F_c_N"]) * math.exp(-(v / e["v_s_m_per_s"]) ** 2) for v in speeds]
    assert np.allclose(level, expect) and level == sorted(level, reverse=True)
    assert np.allclose(extra[(a["v"] == 0) & (a["last_sign"] != 0)], e["F_s_N"])


@pytest.mark.parametrize("size,seed", [(n, s) for n in SIZES for s in SEEDS])
def test_the_fibre_is_longer_than_declared(size, seed):
    text, truth = made("fibre_length", size, seed)
    true, declared = truth["geometry_true"], truth["geometry_declared"]
    for f in ("L_fe", "L_fc"):
        assert math.isclose(true[f], 1.02 * declared[f])
    for f in ("r_e", "r_i", "r_c"):
        assert true[f] == declared[f]
    data = parse_csv(text.encode())
    assert data.L.max() < min(declared["L_fe"], declared["L_fc"])  # inside what the user's geometry allows
    bm.Geometry(*bench.declared_geometry(truth))


def test_campaigns_are_reproducible_and_seeds_differ():
    assert made("clean", 600, 0)[0] == bench.campaign("clean", 600, 0)[0]
    assert bench.campaign("clean", 600, 2)[0] != made("clean", 600, 0)[0]
    assert made("clean", 600, 0)[1]["design"] == "r45" and made("clean", 600, 1)[1]["design"] == "r80"


@pytest.mark.parametrize("situation,size,seed", CASES)
def test_sizes_and_noise_floor_are_sane(situation, size, seed):
    _, truth = made(situation, size, seed)
    assert truth["n"] == (size // 10 if situation == "short" else size)
    assert 0.9 * bench.NOISE["F_N"] < truth["force_noise_rms"] < 1.1 * bench.NOISE["F_N"] * (1 + 30 / truth["n"])
    assert truth["noise_floor"] >= 0.9 * truth["force_noise_rms"]
