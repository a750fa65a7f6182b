import math

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal
from scipy.integrate import quad

import bifac3_model as bm
from bifac3_model.constants import P_ATM, R_AIR, T_AMBIENT
from bifac3_model.model.effects import FRICTION_VELOCITY
from bifac3_model.supply.integrate import integrate
from bifac3_model.supply.parameters import chamber_mass, pressure_rates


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


def test_the_isometric_step_holds_friction_at_0(prototype):
    """The plate never moves in the step response (L held fixed): friction, with or without a pressure
    dependence, adds nothing to the force, and t99 is the one without it (what a stress locked in before
    the test would add is an offset of the initial and final force alike)."""
    g, k, s = prototype.geometry, prototype.identified, prototype.supply
    plain = bm.step_response(g, k, s, mode="tension", supply_pressure=75e3, L=0.075)
    rubbing = bm.step_response(g, k, s, mode="tension", supply_pressure=75e3, L=0.075,
                               effects=[bm.Effect("friction", (20.0,)), bm.Effect("pressure_friction", (5.0, 1e-4))])
    assert_array_equal(rubbing.F, plain.F)
    assert rubbing.t99 == plain.t99 and rubbing.F_final == plain.F_final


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
        integrate(rhs, (0.0, 1.0), [0.0], None, method="Radau")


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


# --- replay of a recorded run: the input convention ------------------------------------------


def _eq5_reference(prototype, t_span, supply_at, L_at, dL_dt_at, P_0, t_eval, breakpoints=()):
    """Eq. (5) integrated on its own, with the exact volumes V(L(t)) at every evaluation (no
    interpolation), split at the given breakpoints, far tighter than the replay's tolerance."""
    from scipy.integrate import solve_ivp

    s = prototype.supply

    def rhs(tt, P):
        V = bm.chamber_volumes(L_at(tt), prototype.geometry, s.dead_volumes)
        dV = bm.chamber_volume_derivatives(L_at(tt), prototype.geometry) * dL_dt_at(tt)
        G = bm.port_mass_flow(supply_at(tt) + P_ATM, P, s.conductances, s.critical_pressure_ratio,
                              s.subsonic_index, s.laminar_ratio)
        g = s.polytropic_index
        return g * R_AIR * T_AMBIENT / V * (P / P_0) ** ((g - 1) / g) * G - g * P / V * dV

    cuts = sorted({t_span[0], t_span[1], *breakpoints})
    out = [P_0]
    y = P_0
    for a, b in zip(cuts[:-1], cuts[1:], strict=True):
        te = t_eval[(t_eval > a) & (t_eval <= b)]
        sol = solve_ivp(rhs, (a, b), y, t_eval=te, method="Radau", rtol=1e-11, atol=1e-6)
        out.append(sol.y.T)
        y = sol.y[:, -1]
    return np.vstack(out).T - P_ATM


def test_replay_of_a_2ms_supply_ramp_sampled_at_1khz(prototype):
    """A valve's 2 ms ramp to 75 kPa (tension: ports i and e) recorded at 1 kHz and replayed gives
    the chamber pressures of eq. (5) driven by the true ramp, to the integrator's tolerance; holding
    each sample instead (zero-order hold) is off by kilopascals."""
    from scipy.integrate import solve_ivp

    g, s = prototype.geometry, prototype.supply
    L = 0.84 * g.L_f
    on = np.array([0.0, 1.0, 1.0])
    t = np.arange(0, 301) * 1e-3  # 0 .. 0.3 s at 1 kHz
    ramp = bm.Ramp(0.0, 75e3, 0.010, 0.012)  # starts and ends on samples: its samples are the ramp
    truth = _eq5_reference(prototype, (0.0, 0.3), lambda tt: on * ramp(tt), lambda tt: L, lambda tt: 0.0,
                           np.full(3, P_ATM), t, breakpoints=(0.010, 0.012))
    r = bm.replay(g, prototype.identified, s, t=t, L=np.full(t.size, L), p_supply=np.outer(on, ramp(t)))
    got = np.array([r.p_c, r.p_i, r.p_e])
    tolerance = 100 * (bm.supply.replay.REPLAY_RTOL * (P_ATM + 75e3) + bm.supply.replay.REPLAY_ATOL)  # 0.28 Pa
    assert np.abs(got - truth).max() < tolerance
    assert truth[2, -1] > 0.99 * 75e3 and np.abs(truth[0]).max() == 0.0  # it did fill; c stays exhausted
    assert_allclose(r.F, bm.identified_force(L, r.p_c, r.p_i, r.p_e, g, prototype.identified), rtol=1e-12)

    # zero-order hold of the same samples: the ramp arrives half a sample late on average
    def zoh(tt, P):
        k = min(int(np.floor(tt * 1e3 + 1e-9)), t.size - 1)
        V = bm.chamber_volumes(L, g, s.dead_volumes)
        return pressure_rates(P, P_ATM + on * ramp(t[k]), V, 0.0, s, np.full(3, P_ATM))

    held = solve_ivp(zoh, (0, 0.3), np.full(3, P_ATM), t_eval=t, method="Radau", rtol=1e-9, atol=1e-4,
                     max_step=2.5e-4).y - P_ATM
    assert np.abs(held - truth).max() > 500.0


def test_replay_with_the_plate_moving_as_given(prototype):
    """L recorded while the plate moves (piecewise linear between samples at 1 kHz, the recording's
    own convention) under a supply ramp: the replay matches eq. (5) with the exact volumes."""
    g, s = prototype.geometry, prototype.supply
    t = np.arange(0, 201) * 1e-3
    knots_t, knots_L = [0.0, 0.05, 0.12, 0.2], [0.80 * g.L_f, 0.92 * g.L_f, 0.86 * g.L_f, 0.86 * g.L_f]
    L = np.interp(t, knots_t, knots_L)
    slopes = np.diff(knots_L) / np.diff(knots_t)
    on = np.array([1.0, 1.0, 0.0])  # compression A
    ramp = bm.Ramp(0.0, 60e3, 0.020, 0.022)
    p0 = np.array([5e3, 5e3, 0.0])
    truth = _eq5_reference(prototype, (0.0, 0.2), lambda tt: on * ramp(tt), lambda tt: np.interp(tt, knots_t, knots_L),
                           lambda tt: slopes[min(np.searchsorted(knots_t, tt, side="right") - 1, 2)],
                           p0 + P_ATM, t, breakpoints=(0.02, 0.022, 0.05, 0.12))
    r = bm.replay(g, prototype.identified, s, t=t, L=L, p_supply=np.outer(on, ramp(t)), initial_pressures=p0)
    assert np.abs(np.array([r.p_c, r.p_i, r.p_e]) - truth).max() < 0.3
    assert_allclose([r.p_c[0], r.p_i[0], r.p_e[0]], p0, atol=1e-9)


def test_a_replayed_recording_holds_friction_at_rest_as_the_bench_held_the_plate(prototype):
    """A recorded run (1 kHz, 5 um of noise on L): up 12 mm, held 50 ms, down 6 mm, held again. The bench
    moved and held the plate, so friction is the sign of its last motion, kept at rest: +1 up and
    through the first hold, -1 down and through the second, 0 at the first sample (no motion before
    it). The replay's friction is that times F_fr, not tanh of each noisy 1 ms slope (which flips with
    the noise at rest: 5 um / 1 ms is 50 v_s)."""
    g, s = prototype.geometry, prototype.supply
    up, down = np.linspace(0.070, 0.082, 61), np.linspace(0.082, 0.076, 31)[1:]
    clean = np.concatenate([up, np.full(50, 0.082), down, np.full(50, 0.076)])
    L = clean + np.random.default_rng(8).normal(0.0, 5e-6, clean.size)
    t = 1e-3 * np.arange(L.size)
    supply = np.outer([0.0, 1.0, 1.0], np.full(t.size, 50e3))  # tension at 50 kPa throughout
    F_fr = 10.0
    bare = bm.replay(g, prototype.identified, s, t=t, L=L, p_supply=supply)
    rubbing = bm.replay(g, prototype.identified, s, t=t, L=L, p_supply=supply, effects=[bm.Effect("friction", (F_fr,))])
    expected = np.concatenate([[0.0], np.ones(up.size - 1 + 50), -np.ones(down.size + 50)])
    assert_allclose((rubbing.F - bare.F) / F_fr, expected, rtol=0, atol=1e-9)


def test_replay_of_closed_chambers_follows_the_polytrope(prototype):
    """No flow (conductances 0): each chamber keeps its gas, P V^gamma = P_0 V_0^gamma, whatever the
    plate does - a closed form for dV/dt, the initial state and the start at t[0] != 0."""
    g = prototype.geometry
    s = bm.SupplyParameters(0.0, 0.0, 0.0, polytropic_index=1.3, dead_volumes=prototype.supply.dead_volumes)
    t = 2.0 + np.linspace(0, 0.5, 251)
    L = g.L_f * (0.85 + 0.08 * np.sin(2 * np.pi * 3 * (t - 2.0)))
    p0 = np.array([20e3, 40e3, 30e3])
    r = bm.replay(g, prototype.identified, s, t=t, L=L, p_supply=np.full((3, t.size), 1e5), initial_pressures=p0)
    V = bm.chamber_volumes(L, g, s.dead_volumes)
    expected = (p0[:, None] + P_ATM) * (V[:, :1] / V) ** 1.3
    # absolute pressures, 250 one-sample integrations: the global error bound of REPLAY_METHOD's docs
    assert_allclose(np.array([r.p_c, r.p_i, r.p_e]) + P_ATM, expected, rtol=1e-5)


@pytest.mark.parametrize(("kwargs", "field"), [
    ({"t": [0.0, 0.0, 0.1]}, "t"),
    ({"t": [0.0]}, "t"),
    ({"L": [0.07, 0.07]}, "L"),
    ({"L": [0.07, 0.2, 0.07]}, "L"),
    ({"L": [0.07, 0.001, 0.07]}, "L"),  # shorter than the shortest modelled length, 0.05 L_f
    ({"p_supply": np.zeros((2, 3))}, "p_supply"),
    ({"p_supply": np.full((3, 3), -2e5)}, "p_supply"),
    ({"initial_pressures": [0.0, 0.0]}, "initial_pressures"),
    ({"t": [0.0, np.nan, 0.2]}, "t"),
])
def test_replay_bad_input_names_the_field(prototype, kwargs, field):
    args = {"t": [0.0, 0.1, 0.2], "L": [0.07, 0.071, 0.072], "p_supply": np.zeros((3, 3))} | kwargs
    with pytest.raises(bm.Bifac3Error) as exc:
        bm.replay(prototype.geometry, prototype.identified, prototype.supply, **args)
    assert exc.value.argument == field


@pytest.mark.parametrize("seed", [11, 12])
def test_a_noisy_recorded_transient_replayed_with_the_true_model_sits_at_the_noise_floor(prototype, seed):
    """The synthetic bench records a compression-A step (2 ms valve ramp, 1 kHz, 200 Pa sensor noise
    on every pressure, supply side included). Replayed from its own noisy records by the true
    model, the residual is the noise: the chamber's own 200 Pa plus what the supply's noise drives
    through the port (expected sqrt(1 + a fraction) times 200 Pa); the zero-order hold of the same
    records is well above it."""
    from scipy.integrate import solve_ivp

    from bifac3_model.identification.testbench import synthetic_transient

    g, k, s = prototype.geometry, prototype.identified, prototype.supply
    rec = synthetic_transient(g, k, s, mode="compression_a", supply_pressure=75e3, L=0.84 * g.L_f, seed=seed)
    assert rec.noise_p == 200.0
    r = bm.replay(g, k, s, t=rec.t, L=rec.L, p_supply=rec.p_supply)
    measured = np.array([rec.p_c, rec.p_i])  # the supplied chambers
    rms = np.sqrt(np.mean((measured - np.array([r.p_c, r.p_i])) ** 2))
    assert 200.0 <= rms < 1.5 * 200.0

    V = bm.chamber_volumes(rec.L.mean(), g, s.dead_volumes)

    def held(tt, P):
        j = min(int(np.floor(tt * 1e3 + 1e-9)), rec.t.size - 1)
        return pressure_rates(P, P_ATM + rec.p_supply[:, j], V, 0.0, s, np.full(3, P_ATM))

    z = solve_ivp(held, (0, rec.t[-1]), np.full(3, P_ATM), t_eval=rec.t, method="LSODA", rtol=1e-8, atol=1e-3,
                  max_step=1e-3).y[:2] - P_ATM
    assert np.sqrt(np.mean((measured - z) ** 2)) > 2 * 200.0


def test_a_leaking_chamber_settles_below_its_supply_and_the_step_settles_there(prototype):
    """A central chamber leaking to the atmosphere through 2e-8 m^3/(s Pa) settles where the port's
    inflow rho_N C P_s psi(P/P_s) equals the leak's rho_N C_leak P psi(P_atm/P) (solved here by
    brentq on that one equation); the step response's final force is the force there, and the
    response reaches it (without it, t99 would never come: the force stays below the supply's)."""
    from scipy.optimize import brentq

    from bifac3_model.constants import P_ATM
    from bifac3_model.supply.effects import SupplyEffect
    from bifac3_model.supply.flow import flow_function
    from bifac3_model.supply.response import steady_pressures

    g, k, s = prototype.geometry, prototype.identified, prototype.supply
    leak = (SupplyEffect("leak_c", (2e-8,)),)
    P_s = 75e3 + P_ATM
    P = brentq(lambda P: s.conductance_c * P_s * flow_function(P / P_s, s.critical_pressure_ratio,
                                                                s.subsonic_index, s.laminar_ratio)
               - 2e-8 * P * flow_function(P_ATM / P, s.critical_pressure_ratio, s.subsonic_index, s.laminar_ratio),
               P_ATM, P_s, xtol=1e-6)
    L = 0.88 * g.L_f
    V = bm.chamber_volumes(L, g, s.dead_volumes)
    steady = steady_pressures(s, leak, np.array([P_s, P_s, P_ATM]), V)
    assert steady[0] == pytest.approx(P, abs=1.0)
    assert steady[1] == pytest.approx(P_s, abs=1.0) and steady[2] == pytest.approx(P_ATM, abs=1.0)
    r = bm.step_response(g, k, s, mode="compression_a", supply_pressure=75e3, L=L, supply_effects=leak)
    expected = bm.identified_force(L, P - P_ATM, 75e3, 0.0, g, k)
    assert r.F_final == pytest.approx(float(expected), abs=1e-6)
    assert abs(r.F[-1] - r.F_final) < 0.01 * abs(r.F_final - r.F_initial) and 0 < r.t99 < 1.0


# r_c = 4.2 mm with L_f = 123.5 mm: the central membrane's inward bulge crosses the axis near L = 0.84 L_f
THIN_CORE = bm.Geometry(0.0329, 0.0180, 0.0042, 0.1235, 0.1235)


def test_a_step_where_a_chamber_has_no_volume_names_the_geometry(prototype):
    """At L = 0.83 L_f the volumes give V_i < 0 (pi r_i^2 L - V_c, the central arc crossing the axis):
    the step names the geometry and why, instead of integrating a negative volume into NaN pressures."""
    L = 0.83 * THIN_CORE.L_f
    assert bm.chamber_volumes(L, THIN_CORE, prototype.supply.dead_volumes)[1] < 0
    with pytest.raises(bm.ModelDomainError, match="bulge reaches the axis") as err:
        bm.step_response(THIN_CORE, prototype.identified, prototype.supply, mode="tension", supply_pressure=3e5, L=L)
    assert err.value.argument == "geometry"


def test_a_motion_into_an_empty_chamber_stops_there_with_a_warning(prototype):
    from scipy.optimize import brentq

    from bifac3_model.supply.histories import Constant

    s, k = prototype.supply, prototype.identified
    with pytest.raises(bm.ModelDomainError, match="bulge reaches the axis"):
        bm.simulate(THIN_CORE, k, s, bm.Load(mass=1.0), supply_pressures={"e": Constant(3e5)}, duration=0.3,
                    L0=0.83 * THIN_CORE.L_f)
    run = bm.simulate(THIN_CORE, k, s, bm.Load(mass=1.0), supply_pressures={"e": Constant(3e5)}, duration=0.3,
                      L0=0.95 * THIN_CORE.L_f)  # tension contracts it towards the empty region
    [stop] = [w for w in run.warnings if w.code == "left_domain"]
    assert "no volume left" in stop.message
    # where V_i reaches zero, found independently of the run
    L_empty = brentq(lambda x: bm.chamber_volumes(x, THIN_CORE, s.dead_volumes)[1], 0.8 * THIN_CORE.L_f,
                     0.9 * THIN_CORE.L_f)
    assert run.t[-1] < 0.3 and L_empty < run.L[-1] < L_empty + 0.5e-3
    assert (bm.chamber_volumes(run.L, THIN_CORE, s.dead_volumes) > 0).all()


@pytest.mark.parametrize("push", [0.0, 0.5, 2.0])
def test_friction_holds_a_plate_at_rest_under_less_than_its_force(prototype, push):
    """A 1 kg plate at rest with every chamber at ambient (ports to the exhaust), pushed to extend by
    push x F_fr beyond the elastic force k (L0 - L_f + c_m) of eq. (18) that holds it at p = 0, with
    F_fr = 20 N of friction. The simulation's friction is F_fr tanh(v / v_s): at rest it balances any
    net force below F_fr, so with no push the plate stays where it is, and at half of F_fr it only
    creeps, at v_s artanh(1/2) = 55 um/s (the imbalance falls as it moves, so at most that). At twice
    F_fr it breaks away and slides, Coulomb friction taking F_fr of the push: it travels over 50 times
    as far in the same 0.2 s (to where it stops and sticks, 2 (dF - F_fr) / K: 5 mm on the elastic
    k = 7800 N/m alone, less with the gas its chambers compress as they vent)."""
    g, k = prototype.geometry, prototype.identified
    F_fr, L0, T = 20.0, 0.075, 0.2
    F_hold = k.k * (L0 - g.L_f + k.c_m)  # eq. (18) at p = 0: the membranes carry no pressure difference
    load = bm.Load(mass=1.0, external_force=bm.Constant(F_hold + push * F_fr))
    sim = bm.simulate(g, k, prototype.supply, load, supply_pressures={}, duration=T, L0=L0, n_samples=201,
                      effects=[bm.Effect("friction", (F_fr,))])
    travel = sim.L[-1] - L0
    creep = FRICTION_VELOCITY * math.atanh(0.5) * T  # 11 um
    if push == 0.0:
        assert abs(travel) < 1e-9
    elif push < 1.0:
        assert 0.9 * creep < travel <= 1.001 * creep, (travel, creep)
        assert_allclose(sim.v[len(sim.v) // 2], FRICTION_VELOCITY * math.atanh(0.5), rtol=0.1)
    else:
        assert travel > 50 * creep, (travel, creep)
