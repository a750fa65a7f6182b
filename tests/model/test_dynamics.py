import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.integrate import quad

import bifac3_model as bm
from bifac3_model.constants import P_ATM, R_AIR, T_AMBIENT
from bifac3_model.dynamics import _solve, chamber_mass, pressure_rates


def test_settling_time_of_a_first_order_lag():
    tau = 0.01
    t = np.linspace(0, 0.2, 20001)
    F = 100 * (1 - np.exp(-t / tau))
    assert_allclose(bm.settling_time(t, F, 0.0, 100.0), tau * math.log(100), rtol=1e-6)
    with pytest.raises(bm.SolverError, match="not settled"):
        bm.settling_time(t[:1000], F[:1000], 0.0, 100.0)


def test_isometric_pressure_matches_quadrature(prototype):
    """Isometric chamber: dP/dt = f(P), so t(P) = int dP / f(P) - an independent computation."""
    g, s = prototype.geometry, prototype.supply
    L, p_s = 0.078, 75e3
    resp = bm.step_response(g, prototype.identified, s, mode="tension", supply_pressure=p_s, L=L)
    V = bm.chamber_volumes(L, g, s.dead_volumes)[2]
    gamma = s.polytropic_index
    P_s = P_ATM + p_s

    def rate(P):
        G = bm.port_mass_flow(P_s, P, s.conductance_e, s.critical_pressure_ratio, s.subsonic_index, s.laminar_ratio)
        return gamma * R_AIR * T_AMBIENT / V * (P / P_ATM) ** ((gamma - 1) / gamma) * G

    for frac in (0.3, 0.7, 0.95, 0.99):
        t_quad = quad(lambda P: 1.0 / rate(P), P_ATM, P_ATM + frac * p_s, epsrel=1e-10, limit=200)[0]
        t_ode = np.interp(frac * p_s, resp.p_e, resp.t)
        assert_allclose(t_ode, t_quad, rtol=2e-4)


def test_table_1_reproduced_by_the_preset(prototype):
    g, k, s = prototype.geometry, prototype.identified, prototype.supply
    model = {}
    for mode, x, t_paper in bm.TABLE_1:
        r = bm.step_response(g, k, s, mode=mode, supply_pressure=75e3, L=x * g.L_f)
        assert abs(r.t99 / t_paper - 1) <= 0.05, (mode, x, r.t99, t_paper)
        model.setdefault(mode, []).append(r.t99)
    for mode, times in model.items():
        paper = [t for m, _, t in bm.TABLE_1 if m == mode]
        # same direction as the paper between consecutive lengths (all decreasing with L/L_f)
        assert np.all(np.sign(np.diff(times)) == np.sign(np.diff(paper))), (mode, times)


def test_step_response_final_force_and_shapes(prototype):
    g, k, s = prototype.geometry, prototype.identified, prototype.supply
    r = bm.step_response(g, k, s, mode="compression_a", supply_pressure=75e3, L=0.075)
    assert r.t.shape == r.F.shape == r.p_c.shape
    assert_allclose(r.F_final, bm.identified_force(0.075, 75e3, 75e3, 0, g, k), rtol=1e-14)
    assert_allclose(r.F_initial, bm.identified_force(0.075, 0, 0, 0, g, k), rtol=1e-14)
    assert_allclose(r.F[-1], r.F_final, rtol=1e-3)
    assert np.all(r.p_e == 0)
    t, F = r
    assert t is r.t and F is r.F


@pytest.mark.parametrize("kwargs, field", [
    (dict(mode="push", supply_pressure=75e3, L=0.07), "mode"),
    (dict(mode="tension", supply_pressure=float("nan"), L=0.07), "supply_pressure"),
    (dict(mode="tension", supply_pressure=75e3, L=0.09), "L"),
    (dict(mode="tension", supply_pressure=75e3, L=0.07, duration=-1.0), "duration"),
])
def test_step_response_bad_input(prototype, kwargs, field):
    with pytest.raises(ValueError, match=f"`{field}`"):
        bm.step_response(prototype.geometry, prototype.identified, prototype.supply, **kwargs)


def test_closed_chamber_conserves_mass_while_volume_changes(prototype):
    g, k = prototype.geometry, prototype.identified
    closed = bm.SupplyParameters(0.0, 0.0, 0.0, dead_volumes=bm.DeadVolumes(5e-6, 5e-6, 5e-6), polytropic_index=1.3)
    p0 = (20e3, 80e3, 60e3)
    load = bm.Load(mass=2.0, stiffness=2e4, spring_length=0.06, damping=5.0)
    sim = bm.simulate(g, k, closed, load, supply_pressures={}, duration=0.2, L0=0.064,
                      initial_pressures=p0, n_samples=401)
    P0 = np.array(p0) + P_ATM
    V = bm.chamber_volumes(sim.L, g, closed.dead_volumes)
    assert np.all(np.ptp(V, axis=1) / V.mean(axis=1) > 2e-3)  # the volumes really change
    for j, p in enumerate((sim.p_c, sim.p_i, sim.p_e)):
        m = chamber_mass(p + P_ATM, V[j], P0[j], 1.3)
        assert_allclose(m, m[0], rtol=2e-6)


def test_mass_balance_with_flow(prototype):
    """Integrate eq. (5) with moving volumes; the chamber mass equals the integral of the port flow."""
    g, s = prototype.geometry, prototype.supply
    load = bm.Load(mass=3.0, stiffness=0.0, damping=30.0)
    hist = {"i": bm.Ramp(0.0, 60e3, 0.0, 0.05), "e": bm.Sine(40e3, 20e3, 15.0)}
    sim = bm.simulate(g, prototype.identified, s, load, supply_pressures=hist, duration=0.2, L0=0.078,
                      n_samples=20001)
    assert np.ptp(sim.L) > 1e-3
    V = bm.chamber_volumes(sim.L, g, s.dead_volumes)
    m_e = chamber_mass(sim.p_e + P_ATM, V[2], P_ATM, s.polytropic_index)
    G = bm.port_mass_flow(sim.p_se + P_ATM, sim.p_e + P_ATM, s.conductance_e, s.critical_pressure_ratio,
                          s.subsonic_index, s.laminar_ratio)
    inflow = np.concatenate([[0.0], np.cumsum(0.5 * (G[1:] + G[:-1]) * np.diff(sim.t))])
    assert_allclose(m_e - m_e[0], inflow, atol=2e-4 * np.abs(inflow).max())


def test_natural_frequency_of_a_mass_on_the_air_spring(prototype):
    g, k = prototype.geometry, prototype.identified
    closed = bm.SupplyParameters(0.0, 0.0, 0.0, dead_volumes=prototype.supply.dead_volumes, polytropic_index=1.4)
    L0, p = 0.075, (0.0, 75e3, 75e3)
    M = 10.0
    F0 = float(bm.identified_force(L0, *p, g, k))
    load = bm.Load(mass=M, external_force=bm.Constant(F0))  # static equilibrium at L0
    sim = bm.simulate(g, k, closed, load, supply_pressures={}, duration=0.4, L0=L0, v0=1e-4,
                      initial_pressures=p, n_samples=40001)
    x = sim.L - L0
    crossings = sim.t[1:][(x[:-1] < 0) & (x[1:] >= 0)]
    measured = (len(crossings) - 1) / (crossings[-1] - crossings[0])
    stiffness = bm.closed_chamber_stiffness(L0, *p, g, k, closed)
    assert_allclose(measured, bm.natural_frequency(stiffness, M), rtol=5e-3)
    assert stiffness > bm.regulated_stiffness(L0, *p, g, k)  # the trapped gas adds stiffness


def test_simulation_stops_at_full_length_with_a_warning(prototype):
    load = bm.Load(mass=1.0, external_force=bm.Constant(3000.0))
    sim = bm.simulate(prototype.geometry, prototype.identified, prototype.supply, load, supply_pressures={},
                      duration=0.5, L0=0.08)
    assert sim.t[-1] < 0.5
    assert any(w.code == "left_domain" for w in sim.warnings)
    assert sim.L[-1] <= prototype.geometry.L_f


def test_solver_failure_raises_with_message():
    def rhs(t, y):
        return np.array([np.nan]) if t > 0.01 else np.array([1.0])

    with pytest.raises(bm.SolverError, match="integrator failed"):
        _solve(rhs, (0.0, 1.0), [0.0], None, method="Radau")


def test_pressure_rates_eq5_closed_form():
    s = bm.SupplyParameters(0.0, 0.0, 0.0, polytropic_index=1.2)
    P = np.full(3, 2e5)
    V = np.full(3, 1e-4)
    dV = np.array([1e-3, -1e-3, 0.0])
    assert_allclose(pressure_rates(P, P, V, dV, s, np.full(3, P_ATM)), -1.2 * P / V * dV)


def test_simulation_inputs_validated(prototype):
    args = (prototype.geometry, prototype.identified, prototype.supply, bm.Load(mass=1.0))
    with pytest.raises(ValueError, match="`L0`"):
        bm.simulate(*args, supply_pressures={}, duration=0.1, L0=0.09)
    with pytest.raises(ValueError, match="`supply_pressures`"):
        bm.simulate(*args, supply_pressures={"x": bm.Constant(1.0)}, duration=0.1, L0=0.07)
    with pytest.raises(ValueError, match="`mass`"):
        bm.Load(mass=0.0)
    with pytest.raises(ValueError, match="`end`"):
        bm.Ramp(0, 1, 0.5, 0.2)
