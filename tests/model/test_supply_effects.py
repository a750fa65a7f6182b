"""Supply-side effects: each against a closed form or eq. (5) extended and integrated on its own."""

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.integrate import solve_ivp

import bifac3_model as bm
from bifac3_model.constants import P_ATM, R_AIR, RHO_N, T_AMBIENT
from bifac3_model.supply.effects import SUPPLY_LIBRARY, SupplyEffect, SupplySystem


@pytest.fixture
def iso_supply(prototype):
    """The prototype's ports, isothermal (gamma = 1): closed forms are simplest there."""
    s = prototype.supply
    return bm.SupplyParameters(s.conductance_c, s.conductance_i, s.conductance_e, polytropic_index=1.0,
                               dead_volumes=s.dead_volumes)


def _run(prototype, supply, effects, t, p_supply, L, initial=None):
    r = bm.replay(prototype.geometry, prototype.identified, supply, t=t, L=np.full(t.size, L),
                  p_supply=p_supply, initial_pressures=initial, supply_effects=effects)
    return np.array([r.p_c, r.p_i, r.p_e])


def test_replay_of_a_constant_supply_is_the_step_response(prototype):
    """The replay convention (inputs equal to their first value before t[0], ambient chambers at
    t[0]) makes a constant supply a step from ambient at t[0]: the step response, to solver tolerance."""
    g, s = prototype.geometry, prototype.supply
    L = 0.88 * g.L_f
    step = bm.step_response(g, prototype.identified, s, mode="compression_b", supply_pressure=75e3, L=L,
                            n_samples=301)
    p = _run(prototype, s, (), step.t, np.full((3, step.t.size), 75e3), L)
    assert np.abs(p - np.array([step.p_c, step.p_i, step.p_e])).max() < 0.5


def _fill_reference(prototype, supply, L, p_s, t, extra_rhs, y0_extra, port=2):
    """Port ``port`` alone filling from ambient, eq. (5) with the valve or tube written out here."""
    V = bm.chamber_volumes(L, prototype.geometry, supply.dead_volumes)[port]
    C = supply.conductances[port]
    b, m, r_lam = supply.critical_pressure_ratio, supply.subsonic_index, supply.laminar_ratio

    def G(P_up, P_down, C=C):
        return bm.port_mass_flow(P_up, P_down, C, b, m, r_lam)

    def rhs(tt, y):
        P, extra = y[0], y[1:]
        g_in, d_extra = extra_rhs(tt, P, extra, G)
        return np.concatenate([[R_AIR * T_AMBIENT / V * g_in], d_extra])

    sol = solve_ivp(rhs, (t[0], t[-1]), np.concatenate([[P_ATM], y0_extra]), t_eval=t, method="Radau",
                    rtol=1e-11, atol=1e-7)
    return sol.y[0] - P_ATM


@pytest.mark.parametrize("t_d", [0.004, 0.003, 0.0037])  # on samples (to rounding) and between them
def test_valve_dead_time_and_opening(prototype, iso_supply, t_d):
    """valve_e: the port sees p_s(t - dead_time) through d p_v/dt = (p_s(t - t_d) - p_v) / tau."""
    L, p_s, tau = 0.84 * prototype.geometry.L_f, 75e3, 0.003
    t = np.arange(0, 201) * 1e-3
    level = np.where(t >= 0.010, 1.0, 0.0)
    level[10] = 0.0  # the supply rises from the sample at 10 ms to the next (linear between samples)
    ps = np.outer([0.0, 0.0, p_s], level)

    def supply_at(tt):
        return P_ATM + p_s * np.interp(tt - t_d, t, level)

    def extra(tt, P, y, G):
        return G(y[0], P), [(supply_at(tt) - y[0]) / tau]

    truth = _fill_reference(prototype, iso_supply, L, p_s, t, extra, [P_ATM])
    got = _run(prototype, iso_supply, (SupplyEffect("valve_e", (t_d, tau)),), t, ps, L)
    assert np.abs(got[2] - truth).max() < 0.5
    assert got[2][13] == pytest.approx(0.0, abs=1e-6)  # nothing before 10 ms + dead time
    plain = _run(prototype, iso_supply, (), t, ps, L)
    assert np.abs(plain[2] - got[2]).max() > 2e3  # the effect is not small


def test_tubing_between_valve_and_port(prototype, iso_supply):
    """tubing_e: a node of volume V_t fed through the port's conductance, emptying through C_t."""
    L, p_s, V_t, C_t = 0.88 * prototype.geometry.L_f, 75e3, 2e-5, 2e-8
    t = np.arange(0, 301) * 1e-3

    def extra(_tt, P, y, G):
        g_tube = G(y[0], P, C_t)
        return g_tube, [R_AIR * T_AMBIENT / V_t * (G(P_ATM + p_s, y[0]) - g_tube)]

    truth = _fill_reference(prototype, iso_supply, L, p_s, t, extra, [P_ATM])
    got = _run(prototype, iso_supply, (SupplyEffect("tubing_e", (V_t, C_t)),), t, np.outer([0, 0, p_s], np.ones(t.size)),
               L)
    assert np.abs(got[2] - truth).max() < 0.5


def test_leak_to_atmosphere_is_an_exponential_while_choked(prototype, iso_supply):
    """A closed port, a leak of conductance C_l: while P_atm / P < b the leak is sonic,
    G = -rho_N C_l P, so isothermally P(t) = P_0 exp(-R T_0 rho_N C_l t / V)."""
    closed = bm.SupplyParameters(0.0, 0.0, 0.0, polytropic_index=1.0, critical_pressure_ratio=0.5,
                                 dead_volumes=iso_supply.dead_volumes)
    L, C_l = 0.88 * prototype.geometry.L_f, 2e-9
    V = bm.chamber_volumes(L, prototype.geometry, closed.dead_volumes)[0]
    t = np.linspace(0, 0.5, 101)
    P0 = 300e3 + P_ATM  # stays above P_atm / b = 202.6 kPa over the run
    got = _run(prototype, closed, (SupplyEffect("leak_c", (C_l,)),), t, np.zeros((3, t.size)), L,
               initial=[300e3, 0.0, 0.0])
    expected = P0 * np.exp(-R_AIR * T_AMBIENT * RHO_N * C_l / V * t)
    assert expected[-1] > P_ATM / 0.5
    assert_allclose(got[0] + P_ATM, expected, rtol=2e-6)
    assert np.abs(got[1:]).max() < 1e-6  # the other chambers are untouched


def test_leak_between_chambers_conserves_mass_and_equalises(prototype, iso_supply):
    """leak_ci, closed ports, isothermal: m_c + m_i is constant and both pressures tend to
    (P_c V_c + P_i V_i) / (V_c + V_i)."""
    closed = bm.SupplyParameters(0.0, 0.0, 0.0, polytropic_index=1.0, dead_volumes=iso_supply.dead_volumes)
    L = 0.84 * prototype.geometry.L_f
    V = bm.chamber_volumes(L, prototype.geometry, closed.dead_volumes)
    t = np.linspace(0, 20.0, 201)
    got = _run(prototype, closed, (SupplyEffect("leak_ci", (1e-9,)),), t, np.zeros((3, t.size)), L,
               initial=[100e3, 0.0, 0.0]) + P_ATM
    mass = got[0] * V[0] + got[1] * V[1]
    assert_allclose(mass, mass[0], rtol=1e-6)
    final = ((100e3 + P_ATM) * V[0] + P_ATM * V[1]) / (V[0] + V[1])
    assert_allclose(got[:2, -1], final, rtol=1e-4)
    assert np.all(np.diff(got[0]) <= 1e-3) and got[2, -1] == pytest.approx(P_ATM, abs=1e-6)


def test_heat_exchange_relaxes_with_its_time_constant(prototype):
    """Closed chambers, the plate moved fast (adiabatic), then held: with V and the mass fixed,
    P / T is constant, and dT/dt = (T_0 - T) / tau, so P - P_isothermal decays as exp(-t / tau)."""
    g = prototype.geometry
    closed = bm.SupplyParameters(0.0, 0.0, 0.0, dead_volumes=prototype.supply.dead_volumes)
    tau = 0.2
    t = np.concatenate([np.linspace(0, 0.005, 6), np.linspace(0.01, 1.0, 100)])
    L = np.interp(t, [0, 0.005], [0.92 * g.L_f, 0.80 * g.L_f])
    r = bm.replay(g, prototype.identified, closed, t=t, L=L, p_supply=np.zeros((3, t.size)),
                  supply_effects=(SupplyEffect("heat_exchange", (tau,)),))
    P = r.p_e + P_ATM
    V = bm.chamber_volumes(L, g, closed.dead_volumes)[2]
    P_iso = P_ATM * V[0] / V[-1]  # the same mass at ambient temperature
    hold = t >= 0.01
    excess = P[hold] - P_iso  # one sign: the shortening may compress or expand the external chamber
    assert np.all(excess > 0) or np.all(excess < 0)
    slope = np.polyfit(t[hold], np.log(np.abs(excess)), 1)[0]
    assert slope == pytest.approx(-1 / tau, rel=1e-4)
    # during the 5 ms compression (tau = 200 ms) the gas is nearly adiabatic
    assert P[5] == pytest.approx(P_ATM * (V[0] / V[5]) ** 1.4, rel=0.01)


def test_exhaust_ratio_acts_only_when_the_gas_leaves(prototype, iso_supply):
    """exhaust_e = 0.4: an exhausting chamber empties as with 0.4 C_e; a filling one as with C_e."""
    s = iso_supply
    L = 0.88 * prototype.geometry.L_f
    t = np.linspace(0, 0.4, 201)
    effect = (SupplyEffect("exhaust_e", (0.4,)),)
    slow = bm.SupplyParameters(s.conductance_c, s.conductance_i, 0.4 * s.conductance_e, polytropic_index=1.0,
                               dead_volumes=s.dead_volumes)
    emptying = _run(prototype, s, effect, t, np.zeros((3, t.size)), L, initial=[0.0, 0.0, 75e3])
    assert_allclose(emptying[2], _run(prototype, slow, (), t, np.zeros((3, t.size)), L, initial=[0, 0, 75e3])[2],
                    atol=0.5)
    ps = np.outer([0, 0, 75e3], np.ones(t.size))
    assert_allclose(_run(prototype, s, effect, t, ps, L)[2], _run(prototype, s, (), t, ps, L)[2], atol=0.5)


def test_supply_droop_in_the_choked_flow(prototype, iso_supply):
    """Choked port (P / (p_s - R G) < b): G = rho_N C (P_s - R G), so G = rho_N C P_s / (1 + R rho_N C)."""
    s = iso_supply
    R = 0.25 / (RHO_N * s.conductance_e)  # R rho_N C = 0.25
    system = SupplySystem(s, (SupplyEffect("droop_e", (R,)),))
    V = np.full(3, 1e-4)
    P_s = np.array([P_ATM, P_ATM, 500e3 + P_ATM])
    dy = system.rates(np.full(3, P_ATM), P_s, V, np.zeros(3), np.full(3, P_ATM))
    G = RHO_N * s.conductance_e * P_s[2] / 1.25
    assert dy[2] == pytest.approx(R_AIR * T_AMBIENT / V[2] * G, rel=1e-5)


@pytest.mark.parametrize("droop_rho_c", [0.05, 0.3, 1.0, 3.0, 30.0, 300.0])
@pytest.mark.parametrize("P_node", [P_ATM, 150e3, 230e3, 248e3])
def test_supply_droop_solves_its_implicit_flow(prototype, droop_rho_c, P_node):
    """G = G_port(p_s - R G), choked or not, from a slight droop to one that takes almost all the
    supply pressure (R rho_N C up to 300): the flow computed from the chamber's rates equals the
    root that scipy's brentq finds of the same equation with the same ISO 6358 flow function."""
    from scipy.optimize import brentq

    s = prototype.supply
    b, m, r_lam = s.critical_pressure_ratio, s.subsonic_index, s.laminar_ratio

    def psi(r):  # ISO 6358, eqs. (1)-(4), with the laminar end segment, written out here
        def sub(x):
            return (1.0 - ((x - b) / (1.0 - b)) ** 2) ** m
        return 1.0 if r <= b else sub(r) if r <= r_lam else sub(r_lam) * (1.0 - r) / (1.0 - r_lam)

    C = s.conductance_e
    R = droop_rho_c / (RHO_N * C)
    P_s = 150e3 + P_ATM
    system = SupplySystem(s, (SupplyEffect("droop_e", (R,)),))
    V = np.full(3, 1e-4)
    # isothermal reference state (P_0 = P) so that eq. (5) is dP/dt = R T G / V
    P = np.array([P_ATM, P_ATM, P_node])
    dy = system.rates(P, np.array([P_ATM, P_ATM, P_s]), V, np.zeros(3), P)
    gamma = s.polytropic_index

    def port(upstream):  # filling flow from upstream into the chamber, reverse flow negative
        if upstream >= P_node:
            return RHO_N * C * upstream * psi(P_node / upstream)
        return -RHO_N * C * P_node * psi(max(upstream, 1.0) / P_node)

    G = brentq(lambda g: port(P_s - R * g) - g, 0.0, port(P_s), xtol=1e-18, rtol=1e-13)
    assert dy[2] == pytest.approx(gamma * R_AIR * T_AMBIENT / V[2] * G, rel=1e-9)
    assert 0.0 < G < port(P_s)


def test_supply_effects_are_validated():
    with pytest.raises(bm.InvalidInputError, match="dead_time"):
        SupplyEffect("valve_c", (-1e-3, 1e-3))
    with pytest.raises(bm.InvalidInputError, match="not a known supply effect"):
        SupplyEffect("valve_x", (0.0, 1e-3))
    assert {s.name for s in SUPPLY_LIBRARY.values()} >= {"valve_c", "tubing_i", "leak_e", "leak_ci", "leak_ie",
                                                         "heat_exchange", "exhaust_c", "droop_e"}


def test_step_and_simulate_take_supply_effects(prototype):
    """A dead time of 5 ms on the supplied ports delays the isometric step response by 5 ms (the
    model is time-invariant), in step_response and in a load simulation with a stiff spring."""
    g, k, s = prototype.geometry, prototype.identified, prototype.supply
    L = 0.84 * g.L_f
    plain = bm.step_response(g, k, s, mode="tension", supply_pressure=75e3, L=L)
    delayed = bm.step_response(g, k, s, mode="tension", supply_pressure=75e3, L=L,
                               supply_effects=(SupplyEffect("valve_i", (0.005, 1e-5)),
                                               SupplyEffect("valve_e", (0.005, 1e-5))))
    # the dead time, plus at most the opening's lag (t99 located on a 0.1 ms grid: 2 us)
    assert 0.005 - 2e-6 <= delayed.t99 - plain.t99 <= 0.005 + 1e-5 + 2e-6
    load = bm.Load(mass=1.0, stiffness=1e6, spring_length=L, damping=3e3)
    sims = [bm.simulate(g, k, s, load, supply_pressures={"e": bm.Step(75e3, time=0.01)}, duration=0.1, L0=L,
                        n_samples=201, supply_effects=fx)
            for fx in ((), (SupplyEffect("valve_e", (0.005, 1e-5)),))]
    shifted = np.interp(sims[1].t, sims[0].t + 0.005, sims[0].p_e)
    assert np.abs(sims[1].p_e - shifted)[sims[1].t > 0.02].max() < 0.01 * 75e3


def test_stacked_systems_give_each_member_its_own_parameters(prototype):
    """A batch of two members with different conductances: each member's rates equal its own
    system's rates (the batch axis carries the parameters)."""
    s = prototype.supply
    other = bm.SupplyParameters(2 * s.conductance_c, s.conductance_i, 0.5 * s.conductance_e,
                                dead_volumes=s.dead_volumes)
    fx = (SupplyEffect("leak_ci", (1e-10,)), SupplyEffect("exhaust_e", (0.5,)))
    single = [SupplySystem(s, fx), SupplySystem(other, fx)]
    both = SupplySystem.stack(single)
    y = np.array([[150e3, 120e3, 180e3], [110e3, 160e3, 101325.0]])
    P_s = np.array([[P_ATM, 175e3, 175e3], [175e3, 175e3, P_ATM]])
    V, dV = np.full((2, 3), 2e-4), np.array([[1e-4, -1e-4, 0.0], [0.0, 2e-4, -2e-4]])
    batch = both.rates(y, P_s, V, dV, np.full((2, 3), P_ATM))
    for j in range(2):
        assert_allclose(batch[j], single[j].rates(y[j], P_s[j], V[j], dV[j], np.full(3, P_ATM)), rtol=1e-12)
    with pytest.raises(bm.InvalidInputError):
        SupplySystem.stack([SupplySystem(s, fx), SupplySystem(s, ())])


def test_rates_broadcast_over_leading_axes(prototype):
    """rates of a single system on (..., n) states: each row is the rates of that row alone, with
    the inputs broadcast (a scalar dV_dt, one supply for all rows); the chambers' eq. (5) closed
    form holds for a closed, moving chamber."""
    s = prototype.supply
    fx = (SupplyEffect("tubing_i", (2e-5, 3e-8)), SupplyEffect("valve_e", (0.0, 1e-3)), SupplyEffect("leak_ie", (1e-9,)))
    system = SupplySystem(s, fx)
    rng = np.random.default_rng(3)
    y = rng.uniform(1.1e5, 1.8e5, (4, 2, system.n_states))
    P_s, V, P_0 = np.array([P_ATM, 1.6e5, 1.7e5]), np.full(3, 1e-4), np.full(3, P_ATM)
    dy = system.rates(y, P_s, V, 0.0, P_0)
    assert dy.shape == y.shape
    for j in np.ndindex(4, 2):
        assert_allclose(dy[j], system.rates(y[j], P_s, V, np.zeros(3), P_0), rtol=1e-14)
    closed = SupplySystem(bm.SupplyParameters(0.0, 0.0, 0.0, polytropic_index=1.3))
    P = np.array([1.5e5, 2e5, 1.2e5])
    dV = np.array([1e-3, -2e-3, 0.0])
    assert_allclose(closed.rates(P, P, V, dV, P_0), -1.3 * P / V * dV, rtol=1e-14)
    with pytest.raises(bm.InvalidInputError, match="y"):
        system.rates(y[..., :3], P_s, V, 0.0, P_0)
