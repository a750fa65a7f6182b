"""The batched isometric step response against the single-design step_response, over random valid
designs; its errors."""

from dataclasses import replace

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.integrate import quad, solve_ivp
from scipy.optimize import brentq

import bifac3_model as bm
from bifac3_model.constants import P_ATM, R_AIR, T_AMBIENT
from bifac3_model.errors import InvalidInputError, ModelDomainError
from bifac3_model.model.geometry import GeometryBatch
from bifac3_model.model.parameters import ParameterBatch
from bifac3_model.supply.batch_steps import isometric_samples, isometric_steps
from bifac3_model.supply.parameters import mode_supply_pressures
from tests.support.designs import random_members

P = bm.PROTOTYPE
MODES = ("tension", "compression_a", "compression_b")


def test_every_batched_step_is_the_single_step_of_its_design():
    """20 random valid designs in one call: t99 within 0.1 ms of step_response (which locates it on 3001
    samples), the forces before the step and at equilibrium to 1e-12 relative."""
    g, k, C, mode, p_s, L = random_members(20, seed=4)
    batch = isometric_steps(g, k, P.supply, mode=mode, supply_pressure=p_s, L=L, conductances=C)
    for i in range(20):
        geometry = bm.Geometry(g.r_e[i], g.r_i[i], g.r_c[i], g.L_fe[i], g.L_fc[i])
        params = bm.IdentifiedParameters(k.k[i], k.c_m[i], k.c_e[i], k.c_c[i])
        supply = replace(P.supply, conductance_c=C[i, 0], conductance_i=C[i, 1], conductance_e=C[i, 2])
        one = bm.step_response(geometry, params, supply, mode=str(mode[i]), supply_pressure=p_s[i], L=L[i])
        assert abs(batch.t99[i] - one.t99) < 1e-4, (i, batch.t99[i], one.t99)
        assert_allclose([batch.F_initial[i], batch.F_final[i]], [one.F_initial, one.F_final], rtol=1e-12, atol=1e-9)


def test_a_batch_is_the_same_whatever_its_size_and_order():
    """Members are independent: a member's result does not depend on the others in its call."""
    g, k, C, mode, p_s, L = random_members(12, seed=7)
    whole = isometric_steps(g, k, P.supply, mode=mode, supply_pressure=p_s, L=L, conductances=C)
    order = np.arange(12)[::-1]
    rev = isometric_steps(GeometryBatch(g.r_e[order], g.r_i[order], g.r_c[order], g.L_fe[order], g.L_fc[order]),
                          ParameterBatch(k.k[order], k.c_m[order], k.c_e[order], k.c_c[order]), P.supply,
                          mode=mode[order], supply_pressure=p_s[order], L=L[order], conductances=C[order])
    assert_allclose(rev.t99[order], whole.t99, rtol=0, atol=0)
    three = isometric_steps(P.geometry, P.identified, P.supply, mode=MODES, supply_pressure=75e3,
                            L=0.88 * P.geometry.L_f)
    for j, m in enumerate(MODES):
        alone = isometric_steps(P.geometry, P.identified, P.supply, mode=m, supply_pressure=75e3,
                                L=0.88 * P.geometry.L_f)
        assert three.t99[j] == alone.t99[0]


def test_no_change_of_force_settles_at_once():
    """An exhausted mode's supply (0 Pa): nothing moves, t99 = 0 as in step_response."""
    r = isometric_steps(P.geometry, P.identified, P.supply, mode="tension", supply_pressure=0.0, L=0.08)
    one = bm.step_response(P.geometry, P.identified, P.supply, mode="tension", supply_pressure=0.0, L=0.08)
    assert r.t99[0] == one.t99 == 0.0


@pytest.mark.parametrize("changes, field", [
    ({"L": [0.08, 0.2]}, "L"),
    ({"L": 0.001}, "L"),
    ({"supply_pressure": -2e5}, "supply_pressure"),  # below vacuum
    ({"mode": "sideways"}, "mode"),
    ({"conductances": [[-1e-9, 1e-9, 1e-9]]}, "conductances"),
    ({"L": [0.08, 0.08, 0.08], "supply_pressure": [1e5, 2e5]}, "batch"),
])
def test_bad_members_name_the_field(changes, field):
    args = {"mode": "tension", "supply_pressure": 75e3, "L": 0.08} | changes
    with pytest.raises((InvalidInputError, ModelDomainError)) as err:
        isometric_steps(P.geometry, P.identified, P.supply, **args)
    assert err.value.argument == field


def test_a_member_with_an_empty_chamber_is_named_or_left_out():
    from bifac3_model.model.geometry import Geometry
    from bifac3_model.presets import PROTOTYPE_GEOMETRY, PROTOTYPE_IDENTIFIED, PROTOTYPE_SUPPLY
    from bifac3_model.supply.response import step_response

    # r_c = 4.2 mm with L_f = 123.5 mm: at L = 0.83 L_f the central membrane's bulge reaches the axis
    bad = Geometry(0.0329, 0.0180, 0.0042, 0.1235, 0.1235)
    g = GeometryBatch(*(np.array([getattr(PROTOTYPE_GEOMETRY, n), getattr(bad, n)]) for n in
                        ("r_e", "r_i", "r_c", "L_fe", "L_fc")))
    L = np.array([0.88 * PROTOTYPE_GEOMETRY.L_f, 0.83 * bad.L_f])
    with pytest.raises(ModelDomainError) as e:
        isometric_steps(g, PROTOTYPE_IDENTIFIED, PROTOTYPE_SUPPLY, mode="tension", supply_pressure=3e5, L=L)
    assert e.value.argument == "geometry" and "member 1" in str(e.value)
    r = isometric_steps(g, PROTOTYPE_IDENTIFIED, PROTOTYPE_SUPPLY, mode="tension", supply_pressure=3e5, L=L,
                        failed="nan")
    assert np.isnan(r.t99[1]) and np.isfinite(r.t99[0])
    alone = step_response(PROTOTYPE_GEOMETRY, PROTOTYPE_IDENTIFIED, PROTOTYPE_SUPPLY, mode="tension",
                          supply_pressure=3e5, L=L[0]).t99
    assert abs(r.t99[0] - alone) < 1e-4


def _radau_t99(geometry, params, supply, mode, supply_pressure, L, conductances):
    """An independent t99: each chamber's eq. (5) through SciPy's implicit Radau (relative 1e-11) on the
    numpy port flow, the force of identified_force on 200 001 samples of its dense output, the last
    band entry refined by brentq."""
    V = bm.chamber_volumes(L, geometry, supply.dead_volumes)
    P_s = mode_supply_pressures(mode, supply_pressure) + P_ATM
    gamma = supply.polytropic_index

    def rhs(_t, y):
        G = bm.port_mass_flow(P_s, y, conductances, supply.critical_pressure_ratio, supply.subsonic_index,
                              supply.laminar_ratio)
        return gamma * R_AIR * T_AMBIENT / V * (y / P_ATM) ** ((gamma - 1) / gamma) * G

    def force(t):
        return bm.identified_force(np.full(np.size(t), L), *(sol.sol(t) - P_ATM).reshape(3, -1), geometry, params)

    F_initial = float(bm.identified_force(np.array([L]), *np.zeros((3, 1)), geometry, params)[0])
    F_final = float(bm.identified_force(np.array([L]), *(P_s - P_ATM)[:, None], geometry, params)[0])
    tol = 0.01 * abs(F_final - F_initial)
    T = 1.0
    while True:
        sol = solve_ivp(rhs, (0, T), np.full(3, P_ATM), method="Radau", rtol=1e-11, atol=1e-7, dense_output=True)
        t = np.linspace(0, T, 200_001)
        out = np.flatnonzero(np.abs(force(t) - F_final) > tol)
        if out[-1] < t.size - 1000:
            break
        T *= 4
    j = out[-1]
    return brentq(lambda x: abs(float(force(x)[0]) - F_final) - tol, t[j], t[j + 1], xtol=1e-12)


def test_batched_t99_against_an_independent_implicit_integration():
    """16 random valid designs: t99 within 1 us of the Radau reference (measured: 0.2 us over 40; the
    issue asks for 0.1 ms), the laminar tail stepped over by its closed form."""
    g, k, C, mode, p_s, L = random_members(16, seed=23)
    batch = isometric_steps(g, k, P.supply, mode=mode, supply_pressure=p_s, L=L, conductances=C)
    for i in range(16):
        geometry = bm.Geometry(g.r_e[i], g.r_i[i], g.r_c[i], g.L_fe[i], g.L_fc[i])
        params = bm.IdentifiedParameters(k.k[i], k.c_m[i], k.c_e[i], k.c_c[i])
        ref = _radau_t99(geometry, params, P.supply, str(mode[i]), p_s[i], L[i], C[i])
        assert abs(batch.t99[i] - ref) < 1e-6, (i, batch.t99[i], ref)


@pytest.mark.parametrize("case", ["isothermal", "laminar from the start", "ports 100x apart", "venting"])
def test_laminar_tail_cases_against_the_implicit_integration(case):
    """Cases the closed form must get right: gamma = 1 (where it is exact), a supply 50 Pa above ambient
    (every port laminar from t = 0), one port 100 times faster than the others (its chamber long in its
    laminar tail while the others fill), and a port that vents (its chamber above the supply)."""
    supply, p_s, C = P.supply, 75e3, np.array(P.supply.conductances)
    mode = "compression_a"
    if case == "isothermal":
        supply = replace(P.supply, polytropic_index=1.0)
    elif case == "laminar from the start":
        p_s = 50.0
    elif case == "ports 100x apart":
        C = C * np.array([100.0, 1.0, 1.0])
    L = 0.88 * P.geometry.L_f
    if case == "venting":  # a vacuum supply: the chambers empty towards 40 kPa below ambient
        p_s = -40e3
    batch = isometric_steps(P.geometry, P.identified, supply, mode=mode, supply_pressure=p_s, L=L, conductances=C)
    ref = _radau_t99(P.geometry, P.identified, supply, mode, p_s, L, C)
    assert abs(batch.t99[0] - ref) < 1e-6, (batch.t99[0], ref)


def test_the_laminar_tail_is_on_time_by_quadrature():
    """One chamber, dP/dt = f(P): the time to reach P is the integral of dP / f(P), an independent
    computation (split at the laminar segment's start). Deep in the laminar segment (up to 1e-7 of the
    step from the supply pressure), the kernel's pressure at that time is that P to within 1 us of
    its own rate (measured 0.11 us), and never on the far side of the supply pressure."""
    s, g, L, p_s = P.supply, P.geometry, 0.078, 75e3
    V = bm.chamber_volumes(L, g, s.dead_volumes)
    gamma, P_s = s.polytropic_index, P_ATM + p_s

    def rate(x):
        G = bm.port_mass_flow(P_s, x, s.conductance_e, s.critical_pressure_ratio, s.subsonic_index, s.laminar_ratio)
        return gamma * R_AIR * T_AMBIENT / V[2] * (x / P_ATM) ** ((gamma - 1) / gamma) * G

    P_lam = s.laminar_ratio * P_s
    t_lam = quad(lambda x: 1 / rate(x), P_ATM, P_lam, epsrel=1e-12, limit=400)[0]
    for frac in (0.9995, 0.99999, 0.9999999):
        target = P_ATM + frac * p_s
        t = t_lam + quad(lambda x: 1 / rate(x), P_lam, target, epsrel=1e-12, limit=400)[0]
        got = isometric_samples(s, np.array([P_ATM, P_ATM, P_s]), V, np.array([0.0, t]))[2, 1]
        assert abs(got - target) / rate(target) < 1e-6 and got < P_s, (frac, got - target)
