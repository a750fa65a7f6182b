"""The independent transient bench of issue 32 (tests/support/transient_bench.py and its physics,
tests/support/transient_physics.py), checked on its own - closed forms of its pieces, its integrator's
convergence, its campaigns' structure and noise - and, last, against the library's replay (the only
place here that imports the library's supply side). No loop runs here."""

from __future__ import annotations

import ast
import math
from dataclasses import replace
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import quad

import bifac3_model as bm
from app.csv_import import parse_csv
from bifac3_model.identification.supply_loop.fit import heldout_rmse
from bifac3_model.model.volumes import DeadVolumes
from bifac3_model.supply.effects import SUPPLY_LIBRARY, SupplyEffect
from bifac3_model.supply.replay import replay
from tests.support import bench
from tests.support import transient_bench as tb
from tests.support import transient_physics as tp

SEEDS = (0, 1)
SIZE = 6
"""Training runs of the campaigns checked here (8 runs with the held-out ones)."""
SOURCES = [Path(tb.__file__), Path(tp.__file__)]
R_T = tp.R_GAS * tp.T_0
G = {"r_e": 0.075, "r_i": 0.069, "r_c": 0.0585, "L_fe": 0.105, "L_fc": 0.103}  # the r75 design


@cache
def made(situation: str, size: int = SIZE, seed: int = 0):
    return tb.campaign(situation, size, seed)


def rig(**kw) -> tp.Rig:
    base = {"geometry": G, "conductance": (0.0, 0.0, 0.0), "b": 0.5, "m": 0.5}
    return tp.Rig(**(base | kw))


def constant(p) -> tp.Supply:
    """A supply held at the gauge pressures p from before t = 0."""
    return tp.Supply(tuple(p), tuple(p), -2.0, -1.0)


# --- written apart ---------------------------------------------------------------------------------

def test_the_generator_imports_nothing_of_the_library_and_stays_small():
    for source in SOURCES:
        tree = ast.parse(source.read_text())
        imported = {a.name for node in ast.walk(tree) if isinstance(node, ast.Import) for a in node.names}
        imported |= {node.module or "" for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)}
        top = {name.split(".")[0] for name in imported}
        assert top <= {"__future__", "math", "dataclasses", "numpy", "scipy", "tests"}, imported
        assert {n for n in imported if n.startswith("tests")} <= {"tests.support.bench", "tests.support.transient_physics"}
        assert len(source.read_text().splitlines()) < 600


def test_designs_valves_and_sampling_are_not_the_prototypes_and_span_the_ranges():
    for d in tb.DESIGNS.values():
        g = d["geometry"]
        assert 0.030 <= g["r_e"] <= 0.090 and abs(g["r_e"] - bm.PROTOTYPE.geometry.r_e) > 0.005
        assert abs(g["L_fe"] - bm.PROTOTYPE.geometry.L_fe) > 0.01
        assert g["r_c"] < g["r_i"] < g["r_e"]
    for s in tb.SUPPLIES:
        assert 0.2 <= s["b"] <= 0.5 and 0.3 <= s["m"] <= 0.6
        assert all(0.0 <= v <= 30e-6 for v in s["dead_volume"]) and 1.0 <= s["polytropic_index"] <= 1.4
    assert all(500.0 <= f <= 2000.0 for f in tb.SAMPLE_RATES)
    picked = {tb.choice(seed)[0] for seed in range(4)}, {tb.choice(seed)[1]["name"] for seed in range(6)}
    assert picked == ({"r40", "r75"}, {"A", "B", "C"})
    assert {tb.choice(seed)[2] for seed in range(4)} == set(tb.SAMPLE_RATES)


def test_expected_names_are_the_librarys_and_match_what_is_injected():
    for situation in tb.SITUATIONS:
        _, truth = made(situation)
        expected = set(tb.EXPECTED[situation])
        assert expected <= set(SUPPLY_LIBRARY)
        assert expected == {n for n in truth["effects"] if n in SUPPLY_LIBRARY}
        assert (situation == "cracking") == any(n.startswith("cracking") for n in truth["effects"])
    assert tb.EXPECTED["nothing"] == () == tb.EXPECTED["cracking"]


# --- the pieces, in closed form ----------------------------------------------------------------------

def test_phi_solves_eq_7_as_the_static_bench_does():
    x = np.linspace(*tp.REDUCED_RANGE, 301)
    phi = np.array([tp.phi_of(v) for v in x])
    assert np.max(np.abs(np.sin(phi) - x * phi)) < 4e-16
    np.testing.assert_allclose(phi, bench.phi_of_reduced_length(x), rtol=1e-14, atol=0)
    for bad in (0.3, 1.0):
        with pytest.raises(ValueError):
            tp.phi_of(bad)


@pytest.mark.parametrize("bulge", [+1, -1])
@pytest.mark.parametrize("x", [0.66, 0.84, 0.97])
def test_membrane_volume_is_the_revolved_arc(x, bulge):
    """V = pi int rho(z)^2 dz by quadrature of the arc; dV/dL by central differences."""
    r, L_f = 0.05, 0.1
    L = x * L_f
    phi = tp.phi_of(x)
    R = L_f / (2 * phi)
    rho = lambda z: r + bulge * (math.sqrt(R * R - (z - L / 2) ** 2) - R * math.cos(phi))  # noqa: E731
    V_quad = math.pi * quad(lambda z: rho(z) ** 2, 0.0, L, epsabs=0, epsrel=1e-13)[0]
    V, dV = tp.membrane_volume(L, r, L_f, bulge)
    assert math.isclose(V, V_quad, rel_tol=1e-12)
    h = 1e-6 * L_f
    fd = (tp.membrane_volume(L + h, r, L_f, bulge)[0] - tp.membrane_volume(L - h, r, L_f, bulge)[0]) / (2 * h)
    assert math.isclose(dV, fd, rel_tol=1e-7)


def test_chamber_volumes_partition_the_external_membrane():
    dead = (1e-6, 2e-6, 3e-6)
    for x in (0.75, 0.88, 0.97):
        L = x * G["L_fc"]
        V, dV = tp.chamber_volumes(L, G, dead)
        outer, d_outer = tp.membrane_volume(L, G["r_e"], G["L_fe"], +1)
        assert math.isclose(sum(V) - sum(dead), outer, rel_tol=1e-13) and math.isclose(sum(dV), d_outer, rel_tol=1e-12)
        assert min(V) > 0 and dV[0] > 0 > dV[2]  # shortening fills the central arc in, the external one out


def test_flow_is_continuous_at_every_regime_boundary():
    b, m, r_lam = 0.35, 0.42, 0.999
    for edge in (b, r_lam):
        below, above = tp.flow_function(edge - 1e-12, b, m, r_lam), tp.flow_function(edge + 1e-12, b, m, r_lam)
        assert abs(below - above) < 1e-7
    assert tp.flow_function(0.1, b, m, r_lam) == 1.0 and tp.flow_function(1.0, b, m, r_lam) == 0.0
    P = 2.2e5
    assert math.isclose(tp.orifice_flow(P, 0.3 * P, 1e-8, b, m, r_lam), tp.RHO_N * 1e-8 * P)  # choked, eq. (2)
    assert tp.orifice_flow(P, 1.5e5, 1e-8, b, m, r_lam) == -tp.orifice_flow(1.5e5, P, 1e-8, b, m, r_lam)
    # cracking: nothing inside the dead band, continuous at its edge
    cr = rig(conductance=(1e-8, 0.0, 0.0), cracking=(4e3, 0.0, 0.0))
    assert cr.port_flow(0, 1.5e5 + 3.9e3, 1.5e5) == 0.0 == cr.port_flow(0, 1.5e5 - 3.9e3, 1.5e5)
    assert 0.0 < cr.port_flow(0, 1.5e5 + 4e3 + 1e-3, 1.5e5) < 1e-6 * tp.RHO_N * 1e-8 * 1.5e5


@pytest.mark.parametrize("gamma", [1.0, 1.25, 1.4])
def test_a_choked_filling_of_a_fixed_volume_follows_eq_5_in_closed_form(gamma):
    """Plate held (dV/dt = 0), choked port (P / P_s <= b): G = rho_N C P_s, and eq. (5) separates,

        P^(-(gamma-1)/gamma) dP = gamma R T_0 rho_N C P_s / (V P_0^((gamma-1)/gamma)) dt
        P(t) = [P_0^(1/gamma) + R T_0 rho_N C P_s t / (V P_0^((gamma-1)/gamma))]^gamma,

    with the initial slope dP/dt = gamma R T_0 rho_N C P_s / V (linear in t when gamma = 1)."""
    C, p_s = 2e-8, 400e3
    r = rig(conductance=(0.0, C, 0.0), polytropic_index=gamma)
    t = np.linspace(0.0, 0.05, 51)
    run = tp.simulate(r, constant((0.0, p_s, 0.0)), tp.Plate(0.88 * G["L_fc"]), t)
    P_s, P_0 = tp.P_ATM + p_s, tp.P_ATM
    V = run["V"][1, 0]
    P = run["p"][1] + tp.P_ATM
    assert P[-1] / P_s < 0.5  # still choked
    n = (gamma - 1) / gamma
    closed = (P_0 ** (1 / gamma) + R_T * tp.RHO_N * C * P_s * t / (V * P_0**n)) ** gamma
    np.testing.assert_allclose(P, closed, rtol=1e-9)
    slope = (P[1] - P[0]) / t[1]
    assert math.isclose(slope, gamma * R_T * tp.RHO_N * C * P_s / V, rel_tol=0.02)
    assert np.all(run["p"][[0, 2]] == 0.0)


def test_a_filled_chamber_ends_at_the_supply_and_a_cracking_valve_short_of_it():
    t = np.linspace(0.0, 1.5, 16)
    level = (60e3, 90e3, 75e3)
    r = rig(conductance=(1e-8, 1.5e-8, 2e-8), b=0.3, m=0.45, dead_volume=(1e-5, 0.0, 2e-5))
    run = tp.simulate(r, constant(level), tp.Plate(0.9 * G["L_fc"]), t)
    np.testing.assert_allclose(run["p"][:, -1], level, atol=1e-3)
    cracked = tp.simulate(replace(r, cracking=(0.0, 4e3, 0.0)), constant(level),
                          tp.Plate(0.9 * G["L_fc"]), t)
    np.testing.assert_allclose(cracked["p"][:, -1], np.array(level) - (0.0, 4e3, 0.0), atol=1e-3)


def test_heat_exchange_goes_from_the_adiabatic_to_the_isothermal_limit():
    """tau -> infinity: the energy balance of a rigid chamber filled at T_0 through a choked port is
    dP/dt = gamma R T_0 rho_N C P_s / V exactly (linear in t), T = P V / (M R) with M = M_0 + G t;
    tau -> 0: the gas stays at T_0 and the filling is eq. (5) with gamma = 1."""
    C, p_s = 2e-8, 400e3
    t = np.linspace(0.0, 0.05, 51)
    plate, supply = tp.Plate(0.88 * G["L_fc"]), constant((0.0, p_s, 0.0))
    adiabatic = tp.simulate(rig(conductance=(0.0, C, 0.0), heat_time_constant=1e9), supply, plate, t)
    V, G_in = adiabatic["V"][1, 0], tp.RHO_N * C * (tp.P_ATM + p_s)
    np.testing.assert_allclose(adiabatic["p"][1], tp.GAMMA_AIR * R_T * G_in * t / V, rtol=1e-8, atol=1e-5)
    M = tp.P_ATM * V / R_T + G_in * t
    np.testing.assert_allclose(adiabatic["T"][1], (adiabatic["p"][1] + tp.P_ATM) * V / (M * tp.R_GAS), rtol=1e-12)
    assert adiabatic["T"][1, -1] > tp.T_0 + 20
    isothermal = tp.simulate(rig(conductance=(0.0, C, 0.0), polytropic_index=1.0), supply, plate, t)
    fast = tp.simulate(rig(conductance=(0.0, C, 0.0), heat_time_constant=1e-5), supply, plate, t)
    assert np.max(np.abs(fast["p"][1] - isothermal["p"][1])) < 1e-4 * np.max(isothermal["p"][1])
    assert np.max(np.abs(fast["T"][1] - tp.T_0)) < 0.05


def test_a_choked_leak_decays_exponentially_at_its_closed_form_rate():
    """Valves shut, isothermal gas (gamma = 1), choked leak (P_atm / P <= b): dP/dt = -R T_0 rho_N C_l P / V,
    so P = P_0 exp(-k t) with k = R T_0 rho_N C_l / V."""
    C_l = 3e-9
    r = rig(leak=(0.0, 0.0, C_l), polytropic_index=1.0)
    t = np.linspace(0.0, 0.2, 21)
    run = tp.simulate(r, constant((0.0, 0.0, 0.0)), tp.Plate(0.88 * G["L_fc"]), t, initial_gauge=(0.0, 0.0, 500e3))
    P = run["p"][2] + tp.P_ATM
    assert tp.P_ATM / P[-1] < 0.5
    k = R_T * tp.RHO_N * C_l / run["V"][2, 0]
    np.testing.assert_allclose(P, (tp.P_ATM + 500e3) * np.exp(-k * t), rtol=1e-9)
    assert np.all(run["p"][:2] == 0.0)


@pytest.mark.parametrize("gamma", [1.0, 1.4])
def test_a_closed_chamber_on_a_moving_plate_keeps_P_V_to_the_gamma(gamma):
    """No flow: eq. (5) is dP/P = -gamma dV/V, P V^gamma constant - which checks dV/dL against V."""
    t = np.linspace(0.0, 0.3, 61)
    plate = tp.Plate(0.86 * G["L_fc"], 0.03 * G["L_fc"], 5.0)
    run = tp.simulate(rig(polytropic_index=gamma, dead_volume=(5e-6, 5e-6, 5e-6)), constant((0, 0, 0)), plate, t,
                      initial_gauge=(20e3, 50e3, 40e3))
    invariant = (run["p"] + tp.P_ATM) * run["V"] ** gamma
    np.testing.assert_allclose(invariant, invariant[:, :1] * np.ones_like(invariant), rtol=1e-9)
    assert np.ptp(run["p"][2]) > 5e3  # the motion does pump the chambers


def test_the_integrator_converges():
    """A moving run with a tube and heat exchange at the default tolerance, against rtol 100 x tighter and
    against another method (LSODA) at that tighter tolerance."""
    r = rig(conductance=(5e-8, 4e-8, 6e-8), b=0.3, m=0.45, dead_volume=(8e-6, 0.0, 2e-5), heat_time_constant=0.05,
            tube=(2, 15e-6, 9e-8), dead_time=(0.0, 8e-3, 0.0))
    supply = tp.Supply((0.0, 0.0, 0.0), (80e3, 80e3, 80e3), 0.02, 0.022)
    plate = tp.Plate(0.88 * G["L_fc"], 0.025 * G["L_fc"], 4.0)
    t = np.arange(301) / 1000.0
    default = tp.simulate(r, supply, plate, t)
    tight = tp.simulate(r, supply, plate, t, rtol=1e-12)
    other = tp.simulate(r, supply, plate, t, rtol=1e-12, method="LSODA")
    assert np.max(np.abs(default["p"] - tight["p"])) < 0.01
    assert np.max(np.abs(other["p"] - tight["p"])) < 0.01
    assert np.max(np.abs(default["p_tube"] - tight["p_tube"])) < 0.01


# --- the campaigns -------------------------------------------------------------------------------------

@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("situation", list(tb.SITUATIONS))
def test_every_campaign_imports_as_the_truth_says(situation, seed):
    text, truth = made(situation, SIZE, seed)
    assert text.splitlines()[0] == tb.HEADER
    data = parse_csv(text.encode())
    assert isinstance(data, bm.TransientDataset)
    assert data.runs() == list(range(truth["n_runs"])) and truth["n_runs"] == SIZE + SIZE // 3
    assert truth["heldout_runs"] == data.runs()[3::4] and len(truth["training_runs"]) == SIZE
    modes = data.run_modes()
    sigma = truth["noise"]["p_Pa"]
    for spec in truth["runs"]:
        run = data.run(spec["run"])
        assert modes[spec["run"]] == spec["mode"]
        np.testing.assert_allclose(run.t, spec["t"], atol=1e-9)
        assert run.t[0] == 0.0 and np.ptp(np.diff(run.t)) < 1e-3 * np.mean(np.diff(run.t))
        assert math.isclose(1.0 / np.mean(np.diff(run.t)), truth["sample_rate_Hz"])
        np.testing.assert_allclose(np.vstack([run.p_c, run.p_i, run.p_e]), spec["p_true"], atol=6 * sigma)
        np.testing.assert_allclose(run.p_supply, spec["ps_true"], atol=6 * sigma)
        np.testing.assert_allclose(run.L, spec["L"], atol=6 * tb.NOISE["L_m"])
        np.testing.assert_allclose(run.F, spec["F_true"], atol=6 * tb.NOISE["F_N"])
        assert spec["p_true"].shape == (3, run.n) and np.all(np.isfinite(spec["p_true"]))


@pytest.mark.parametrize("seed", SEEDS)
def test_the_protocol_steps_fill_and_exhaust_on_sample_times(seed):
    _, truth = made("nothing", SIZE, seed)
    fs = truth["sample_rate_Hz"]
    for spec in truth["runs"]:
        on = np.array(tb.MODES[spec["mode"]]) * spec["level_Pa"]
        ps = spec["ps_true"]
        k_step, k_end = round(spec["t_step_s"] * fs), round(spec["t_ramp_end_s"] * fs)
        assert spec["t"][k_step] == spec["t_step_s"] and spec["t"][k_end] == spec["t_ramp_end_s"] and k_end > k_step
        assert abs(spec["ramp_s"] - tb.RAMP_TIME) <= 0.5 / fs and 0.010 - 0.5 / fs <= spec["t_step_s"] <= 0.030 + 0.5 / fs
        start, end = (np.zeros(3), on) if spec["kind"] == "fill" else (on, np.zeros(3))
        np.testing.assert_array_equal(ps[:, :k_step + 1], np.repeat(start[:, None], k_step + 1, axis=1))
        np.testing.assert_array_equal(ps[:, k_end:], np.repeat(end[:, None], ps.shape[1] - k_end, axis=1))
        np.testing.assert_allclose(spec["initial_pressures_Pa"], start, atol=1e-3)  # nothing injected: steady at the supply
        np.testing.assert_allclose(spec["T"][:, 0], tp.T_0)
        L_f = min(truth["geometry"]["L_fe"], truth["geometry"]["L_fc"])
        if spec["moving"]:
            assert 0.04 * L_f <= np.ptp(spec["L"]) <= 0.06 * L_f
        else:
            assert np.ptp(spec["L"]) == 0.0 and spec["reduced_length"] in tb.POSITIONS
    combos = {(s["kind"], s["moving"], s["mode"]) for s in truth["runs"]}
    assert len(combos) == len(truth["runs"])  # 8 runs of 8 different kinds


def test_the_held_out_runs_go_through_every_kind_of_run():
    specs = tb._protocol(48, tb.DESIGNS["r40"], 1000.0, 0.3, np.random.default_rng(0))
    held = [(s["kind"], s["moving"], s["mode"]) for s in specs[3::4]]
    train = [(s["kind"], s["moving"], s["mode"]) for i, s in enumerate(specs) if i % 4 != 3]
    assert sorted(held) == sorted(tb.COMBOS) and sorted(train) == sorted(tb.COMBOS * 3)


def test_campaigns_are_reproducible_and_seeds_differ():
    text, truth = made("nothing", SIZE, 0)
    again, _ = tb.campaign("nothing", SIZE, 0)
    assert again == text
    other, other_truth = tb.campaign("nothing", SIZE, 2)  # the same actuator, other valves and rate
    assert other != text and other_truth["design"] == truth["design"] and other_truth["valves"] != truth["valves"]
    assert made("nothing", SIZE, 1)[1]["design"] != truth["design"]
    with pytest.raises(ValueError):
        tb.campaign("dripping", SIZE, 0)
    with pytest.raises(ValueError):
        tb.campaign("nothing", 2, 0)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("situation", list(tb.SITUATIONS))
def test_the_noise_floor_is_the_injected_noise(situation, seed):
    _, truth = made(situation, SIZE, seed)
    sigma = truth["noise"]["p_Pa"]
    assert 100.0 <= sigma <= 200.0
    floor = truth["noise_floor"]
    for k in ("c", "i", "e", "overall", "supply"):
        assert 0.94 * sigma < floor[k] < 1.06 * sigma, (k, floor[k], sigma)
    p_true = np.concatenate([r["p_true"] for r in truth["runs"]], axis=1)
    p_rec = np.concatenate([r["p_recorded"] for r in truth["runs"]], axis=1)
    assert math.isclose(floor["overall"], float(np.sqrt(np.mean((p_rec - p_true) ** 2))), rel_tol=1e-12)


def test_the_injected_effects_show_where_they_should():
    """Steady states that tell the effects apart from the truth alone (held fill runs' last samples)."""
    def held_fills(situation):
        _, truth = made(situation, 9, 0)
        return [s for s in truth["runs"] if s["kind"] == "fill" and not s["moving"]]

    for s in held_fills("cracking"):
        assert math.isclose(s["p_true"][1, -1], s["level_Pa"] - tb.CRACKING["pressure_difference"], abs_tol=50.0)
    for s in held_fills("leak"):
        assert 100.0 < s["level_Pa"] - s["p_true"][1, -1] < 5e3
    for s in held_fills("nothing"):
        on = np.array(tb.MODES[s["mode"]]) * s["level_Pa"]
        np.testing.assert_allclose(s["p_true"][:, -1], on, atol=50.0)
    for s in held_fills("dead_time"):  # nothing moves before the delayed ramp reaches the ports
        k = round((s["t_step_s"] + tb.DEAD_TIME) / s["t"][1])
        assert np.max(np.abs(s["p_true"][:, :k])) < 1e-6


# --- against the library (the only place it is asked) ----------------------------------------------------

def library_inputs(truth: dict):
    g = truth["geometry"]
    geometry = bm.Geometry(g["r_e"], g["r_i"], g["r_c"], g["L_fe"], g["L_fc"])
    fields = tb.supply_parameters_fields(truth)
    fields["dead_volumes"] = DeadVolumes(*fields["dead_volumes"])
    return geometry, bm.IdentifiedParameters(**truth["params"]), bm.SupplyParameters(**fields)


def library_effects(truth: dict, opening_time: float = 0.0) -> tuple:
    out = []
    for name, values in truth["effects"].items():
        spec = SUPPLY_LIBRARY[name]
        v = [values[p] for p in spec.params]
        if name.startswith("valve_"):
            v[1] = opening_time  # a pure dead time: the library's valve takes an opening time >= 1e-5 s
        out.append(SupplyEffect(name, tuple(v)))
    return tuple(out)


def replay_error(truth: dict, spec: dict, effects=()) -> np.ndarray:
    """The library's replay of one run's noise-free inputs from its initial state, minus this bench's truth [Pa]."""
    geometry, params, supply = library_inputs(truth)
    rep = replay(geometry, params, supply, t=spec["t"], L=spec["L"], p_supply=spec["ps_true"],
                 initial_pressures=spec["initial_pressures_Pa"], supply_effects=effects)
    return np.vstack([rep.p_c, rep.p_i, rep.p_e]) - spec["p_true"]


HELD_TOLERANCE = 0.2
"""Largest replay - truth of an isometric run [Pa] (measured 0.06 Pa at most)."""
MOVING_TOLERANCE = 0.1
"""Largest replay - truth of a moving run, as a fraction of the pressure noise (measured 9 Pa at most, at
500 Hz, 0.5 Pa at 2 kHz: the replay's first-order hold of the sampled L, whose error falls as 1/fs^2)."""


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_the_librarys_replay_agrees_where_nothing_is_injected(seed):
    """Every run of the campaign (4 seeds: both actuators, the three valve sets, the four rates)."""
    _, truth = made("nothing", SIZE, seed)
    assert truth["effects"] == {}
    sigma = truth["noise"]["p_Pa"]
    for spec in truth["runs"]:
        worst = float(np.max(np.abs(replay_error(truth, spec))))
        assert worst < (MOVING_TOLERANCE * sigma if spec["moving"] else HELD_TOLERANCE), (spec["run"], worst)


@pytest.mark.parametrize("situation", ["tube", "leak", "heat_exchange", "slow_exhaust", "tube+heat_exchange"])
@pytest.mark.parametrize("seed", SEEDS)
def test_the_expected_library_effects_describe_what_was_injected(situation, seed):
    """The library's replay with the EXPECTED effects at the injected values reproduces the truth."""
    _, truth = made(situation, SIZE, seed)
    sigma = truth["noise"]["p_Pa"]
    for spec in truth["runs"]:
        worst = float(np.max(np.abs(replay_error(truth, spec, library_effects(truth)))))
        assert worst < (MOVING_TOLERANCE * sigma if spec["moving"] else HELD_TOLERANCE), (spec["run"], worst)


@pytest.mark.parametrize("situation", ["dead_time", "dead_time+leak"])
def test_the_librarys_valve_is_the_dead_time_once_its_opening_time_goes_to_zero(situation):
    """The library's valve needs an opening time >= 1e-5 s; the error is linear in it (22.5, 44.2 and 86.7 Pa
    at 1e-5, 2e-5 and 4e-5 s on run 0), and its extrapolation to 0, 2 e(1e-5) - e(2e-5), is the dead time's
    own difference: measured 0.8-1.4 Pa on the isometric runs, 1.8 Pa on the moving one."""
    _, truth = made(situation, SIZE, 0)
    for spec in truth["runs"][:4]:
        e1, e2 = (replay_error(truth, spec, library_effects(truth, tau)) for tau in (1e-5, 2e-5))
        assert np.max(np.abs(e1)) < 100.0
        limit = float(np.max(np.abs(2 * e1 - e2)))
        assert limit < (MOVING_TOLERANCE * truth["noise"]["p_Pa"] if spec["moving"] else 2.0), (spec["run"], limit)


def _loop_replay_rmse(truth: dict, data, runs) -> float:
    geometry, _, supply = library_inputs(truth)
    return heldout_rmse(data, geometry, supply, runs=runs, substeps=16)


@pytest.mark.parametrize("seed", SEEDS)
def test_the_supply_loops_replay_of_the_true_model_on_fill_runs_is_near_the_noise(seed):
    """The loop's own replay (driven by the recorded, noisy readings) of the true parameters: above the
    bench's floor by the supply readings' noise it carries into the chambers (measured 1.09-1.17 x)."""
    text, truth = made("nothing", SIZE, seed)
    data = parse_csv(text.encode())
    fills = [s["run"] for s in truth["runs"] if s["kind"] == "fill"]
    assert _loop_replay_rmse(truth, data, fills) < 1.25 * truth["noise_floor"]["overall"]


@pytest.mark.parametrize("seed", SEEDS)
def test_the_supply_loop_replays_an_exhaust_run_from_its_pressurised_start(seed):
    """An exhaust run starts with its chambers filled: replayed from ambient (as the loop did) it was
    11-18 kPa RMS off with the true parameters; from the pressures recorded before its supply moves,
    within the bound of the fill runs."""
    text, truth = made("nothing", SIZE, seed)
    data = parse_csv(text.encode())
    exhausts = [s["run"] for s in truth["runs"] if s["kind"] == "exhaust"]
    assert _loop_replay_rmse(truth, data, exhausts) < 1.25 * truth["noise_floor"]["overall"]


@pytest.mark.parametrize("leak_over_port", [0.1, 0.5])
def test_the_librarys_energy_balance_counts_a_leak_and_the_inflow_apart(leak_over_port):
    """While a port fills a leaking chamber, the gas it brings enters at T_0 and the leak takes gas out at
    the chamber's T. Netted before the split (as the library did), the leaking gas left at T_0: 146 Pa off
    for a leak of 0.1 x the port's conductance, 508 Pa for 0.5 x."""
    _, truth = made("heat_exchange", SIZE, 0)
    name, supply_set, _ = tb.choice(0)
    rig_, _ = tb._rig("heat_exchange", tb.DESIGNS[name], supply_set)
    C_l = leak_over_port * rig_.conductance[1]
    spec = truth["runs"][0]  # a fill, plate held
    out = tb._simulate_run(replace(rig_, leak=(0.0, C_l, 0.0)), spec, spec["t"])
    geometry, params, supply = library_inputs(truth)
    rep = replay(geometry, params, supply, t=spec["t"], L=out["L"], p_supply=out["ps"],
                 initial_pressures=out["initial_pressures_Pa"],
                 supply_effects=(SupplyEffect("heat_exchange", (tb.HEAT_TIME_CONSTANT,)), SupplyEffect("leak_i", (C_l,))))
    assert np.max(np.abs(rep.p_i - out["p"][1])) < HELD_TOLERANCE
