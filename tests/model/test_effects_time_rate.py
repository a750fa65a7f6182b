"""The library's effects that act along the time series or with the velocity, and the pressure- and
fibre-dependent ones, against closed forms and independent computations (scipy's lsim for the lag,
eq. (21) on a lengthened geometry for the fibres)."""

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy import signal

import bifac3_model as bm
from bifac3_model.errors import InvalidInputError
from bifac3_model.model.effects import LIBRARY, Effect, actuator_force, augmented_force, needs
from bifac3_model.model.signals import first_order_lag

P = bm.PROTOTYPE
G, ID = P.geometry, P.identified


def _series(n=400, dt=0.01):
    t = np.arange(n) * dt
    L = G.L_f * (0.75 + 0.15 * np.sin(2 * np.pi * t / (n * dt)))  # one cycle out and back
    return t, L, np.zeros(n), np.full(n, 1e5), np.full(n, 1e5)


def test_first_order_lag_is_lsim_of_the_first_order_system():
    """tau y' + y = u with u linear between samples: scipy's lsim (linear interpolation of the input)
    of 1 / (tau s + 1) from rest at u[0]."""
    t = np.linspace(0, 4, 801)
    u = np.where(t < 1, 0.0, 50.0) + 20 * np.sin(3 * t)
    tau = 0.3
    _, y, _ = signal.lsim(([1.0], [tau, 1.0]), u, t, X0=[u[0] * tau])  # state x with y = x / tau
    assert_allclose(first_order_lag(t, u, tau), y, atol=1e-9 * 70)


def test_first_order_lag_on_a_ramp_trails_by_tau_times_the_slope():
    t = np.linspace(0, 10, 2001)
    u = 3.0 * t
    y = first_order_lag(t, u, 0.5)
    assert_allclose(y[t > 6] - u[t > 6], -0.5 * 3.0, rtol=1e-4)
    assert_allclose(first_order_lag(t, u, 0.0), u)


def test_the_lag_and_the_drift_act_on_what_the_bench_reads_only():
    t, L, p_c, p_i, p_e = _series()
    F = bm.identified_force(L, p_c, p_i, p_e, G, ID)
    lag, drift = Effect("load_cell_lag", (0.2,)), Effect("load_cell_drift", (0.05,))
    read = augmented_force(L, p_c, p_i, p_e, G, ID, [lag, drift], t=t, measured=True)
    assert_allclose(read, first_order_lag(t, F, 0.2) + 0.05 * t, rtol=1e-12)
    # the actuator's own force has neither (and needs no t)
    assert_allclose(augmented_force(L, p_c, p_i, p_e, G, ID, [lag, drift], measured=False), F, rtol=1e-12)
    # with a gain, the lagged reading is scaled and the drift added after it (a drifting zero)
    gain = Effect("load_cell_gain", (0.02,))
    both = augmented_force(L, p_c, p_i, p_e, G, ID, [drift, gain, lag], t=t, measured=True)
    assert_allclose(both, 1.02 * first_order_lag(t, F, 0.2) + 0.05 * t, rtol=1e-12)


def test_time_and_velocity_effects_without_their_inputs_name_what_is_missing():
    t, L, p_c, p_i, p_e = _series(50)
    with pytest.raises(InvalidInputError) as e:
        augmented_force(L, p_c, p_i, p_e, G, ID, [Effect("load_cell_drift", (0.1,))], measured=True)
    assert e.value.argument == "t" and "load_cell_drift" in str(e.value)
    with pytest.raises(InvalidInputError) as e:
        augmented_force(L, p_c, p_i, p_e, G, ID, [Effect("viscous_damping", (100.0,))], direction=1.0)
    assert e.value.argument == "dL_dt" and "viscous_damping" in str(e.value)
    assert needs([Effect("load_cell_lag", (0.1,)), Effect("viscous_damping", (1.0,))], measured=False) == {
        "t": [], "velocity": ["viscous_damping"]}


def test_viscous_damping_and_pressure_friction_closed_forms():
    rng = np.random.default_rng(3)
    L = rng.uniform(0.6, 0.95, 200) * G.L_f
    p_c, p_i, p_e = rng.uniform(0, 2e5, (3, 200))
    v = rng.uniform(-3e-3, 3e-3, 200)
    F0 = bm.identified_force(L, p_c, p_i, p_e, G, ID)
    visc = augmented_force(L, p_c, p_i, p_e, G, ID, [Effect("viscous_damping", (2500.0,))], velocity=v)
    assert_allclose(visc - F0, 2500.0 * v, rtol=1e-9, atol=1e-9)
    pf = augmented_force(L, p_c, p_i, p_e, G, ID, [Effect("pressure_friction", (8.0, 1.5e-4))], velocity=v)
    direction = np.tanh(v / 1e-4)
    assert_allclose(pf - F0, (8.0 + 1.5e-4 * np.max([p_c, p_i, p_e], axis=0)) * direction, rtol=1e-9, atol=1e-9)
    # an explicit direction overrides the velocity's for friction, not the velocity for damping
    both = augmented_force(L, p_c, p_i, p_e, G, ID, [Effect("friction", (5.0,)), Effect("viscous_damping", (2500.0,))],
                           velocity=v, direction=np.ones(200))
    assert_allclose(both - F0, 5.0 + 2500.0 * v, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("p_c, p_i, p_e", [(0.0, 1.5e5, 1.5e5), (0.0, 0.0, 1e5), (1e5, 1e5, 0.0), (2e4, 1.2e5, 6e4)])
def test_fibre_extensibility_is_eq_21_on_the_lengthened_fibres(p_c, p_i, p_e):
    """Each membrane's fibres (1 + lambda max(dp, 0)) longer in eqs. (7) and (9); eq. (18) keeps the nominal L_f."""
    lam = 5e-8
    L = np.linspace(0.6, 0.97, 30) * G.L_f
    g = bm.Geometry(r_e=G.r_e, r_i=G.r_i, r_c=G.r_c, L_fe=G.L_fe * (1 + lam * max(p_e, 0.0)),
                    L_fc=G.L_fc * (1 + lam * max(p_i - p_c, 0.0)))
    expected = bm.identified_force(L, p_c, p_i, p_e, g, ID) + ID.k * (g.L_f - G.L_f)
    got = augmented_force(L, p_c, p_i, p_e, G, ID, [Effect("fibre_extensibility", (lam,))])
    assert_allclose(got, expected, rtol=1e-12, atol=1e-9)


def test_every_new_effect_has_its_physical_story_and_range():
    for name in ("pressure_friction", "viscous_damping", "fibre_extensibility", "load_cell_lag", "load_cell_drift"):
        spec = LIBRARY[name]
        assert len(spec.description) > 80 and spec.plausibility, name
    with pytest.raises(InvalidInputError) as e:
        Effect("load_cell_lag", (-0.1,))
    assert e.value.argument == "tau" and "cannot lead" in str(e.value)
    with pytest.raises(InvalidInputError):
        Effect("pressure_friction", (5.0, -1e-5))


def test_the_bench_takes_the_library_time_effects_as_its_own_lag_and_drift():
    from bifac3_model.identification.testbench import synthetic_campaign

    by_kw, _ = synthetic_campaign(G, ID, seed=4, force_lag=0.3, force_drift=0.02)
    by_effect, _ = synthetic_campaign(G, ID, [Effect("load_cell_lag", (0.3,)), Effect("load_cell_drift", (0.02,))],
                                      seed=4)
    assert_allclose(by_effect.F, by_kw.F, rtol=0, atol=0)
    with pytest.raises(InvalidInputError) as e:
        synthetic_campaign(G, ID, [Effect("load_cell_lag", (0.3,))], force_lag=0.3)
    assert e.value.argument == "force_lag"


# --- the Stribeck friction and the stiffness drift (issue 31) ---------------------------------------

@pytest.mark.parametrize("v, expected", [
    # (F_c + (F_s - F_c) exp(-(v / v_s)^2)) with F_c = 5 N, F_s = 14 N, v_s = 1 mm/s, by hand
    (0.0, 14.0),                          # at rest: the static level
    (0.5e-3, 5.0 + 9.0 * 0.7788007830714049),   # exp(-0.25)
    (1e-3, 5.0 + 9.0 * 0.36787944117144233),    # exp(-1)
    (-2e-3, 5.0 + 9.0 * 0.01831563888873418),   # exp(-4), either way of motion
    (4e-3, 5.0 + 9.0 * 1.1253517471925912e-07),  # exp(-16)
    (0.1, 5.0),                           # far above v_s: Coulomb
])
def test_stribeck_friction_against_the_curve_by_hand(v, expected):
    L = np.full(3, 0.85 * G.L_f)
    p_c, p_i, p_e = np.zeros(3), np.full(3, 5e4), np.full(3, 5e4)
    direction = np.array([1.0, -1.0, 0.5])
    F0 = bm.identified_force(L, p_c, p_i, p_e, G, ID)
    got = augmented_force(L, p_c, p_i, p_e, G, ID, [Effect("stribeck_friction", (5.0, 9.0, 1e-3))],
                          velocity=np.full(3, v), direction=direction)
    assert_allclose(got - F0, expected * direction, rtol=1e-12, atol=1e-12)


def test_stribeck_friction_takes_its_direction_from_the_velocity_and_needs_it():
    v = np.array([-3e-3, -2e-4, 0.0, 1e-3])
    L = np.full(4, 0.8 * G.L_f)
    zero = np.zeros(4)
    F0 = bm.identified_force(L, zero, zero, zero, G, ID)
    got = augmented_force(L, zero, zero, zero, G, ID, [Effect("stribeck_friction", (4.0, 6.0, 5e-4))], velocity=v)
    assert_allclose(got - F0, (4.0 + 6.0 * np.exp(-(v / 5e-4) ** 2)) * np.tanh(v / 1e-4), rtol=1e-12, atol=1e-12)
    with pytest.raises(InvalidInputError) as e:
        augmented_force(L, zero, zero, zero, G, ID, [Effect("stribeck_friction", (4.0, 6.0, 5e-4))], direction=1.0)
    assert e.value.argument == "dL_dt" and "stribeck_friction" in str(e.value)


@pytest.mark.parametrize("values, field", [((5.0, -1.0, 1e-3), "dF_s"), ((-1.0, 9.0, 1e-3), "F_c"),
                                           ((5.0, 9.0, 0.0), "v_s"), ((5.0, 9.0, 1.0), "v_s")])
def test_stribeck_friction_outside_its_plausible_range_is_refused(values, field):
    with pytest.raises(InvalidInputError) as e:
        Effect("stribeck_friction", values)
    assert e.value.argument == field and "stribeck_friction" in str(e.value)


def test_stiffness_drift_is_the_bench_eq_21_with_a_stiffness_rising_in_time():
    """dF = k rate t (L - L_f + c_m): the independent bench's own eq. (21) with k (1 + rate t)."""
    from tests.support import bench

    t = np.linspace(0.0, 600.0, 50)
    L = np.linspace(0.76, 0.96, 50) * G.L_f
    p_c, p_i, p_e = np.zeros(50), np.full(50, 8e4), np.full(50, 8e4)
    rate = 2e-4  # 1/s: 12 % over the ten minutes
    geometry = {"r_e": G.r_e, "r_i": G.r_i, "r_c": G.r_c, "L_fe": G.L_fe, "L_fc": G.L_fc}
    params = {"k": ID.k, "c_m": ID.c_m, "c_e": ID.c_e, "c_c": ID.c_c}
    expected = bench.identified_force(L, p_c, p_i, p_e, geometry, params, k=ID.k * (1 + rate * t))
    got = augmented_force(L, p_c, p_i, p_e, G, ID, [Effect("stiffness_drift", (rate,))], t=t)
    assert_allclose(got, expected, rtol=1e-11, atol=1e-9)
    # one point by hand: k = 7800 N/m, t = 100 s, L = 0.8 L_f: 7800 x 1e-4 x 100 x (0.8 L_f - L_f + 5 mm)
    one = augmented_force(0.8 * G.L_f, 0.0, 0.0, 0.0, G, ID, [Effect("stiffness_drift", (1e-4,))], t=[100.0])
    assert_allclose(one - bm.identified_force(0.8 * G.L_f, 0.0, 0.0, 0.0, G, ID),
                    7800.0 * 1e-4 * 100.0 * (0.005 - 0.2 * 0.0856), rtol=1e-12)


def test_stiffness_drift_needs_t_on_the_bench_and_leaves_the_actuator_at_k():
    t, L, p_c, p_i, p_e = _series(60)
    drift = Effect("stiffness_drift", (5e-4,))
    with pytest.raises(InvalidInputError) as e:
        augmented_force(L, p_c, p_i, p_e, G, ID, [drift], measured=True)
    assert e.value.argument == "t" and "stiffness_drift" in str(e.value)
    assert needs([drift], measured=False) == {"t": [], "velocity": []}
    assert_allclose(actuator_force(L, p_c, p_i, p_e, G, ID, [drift]), bm.identified_force(L, p_c, p_i, p_e, G, ID),
                    rtol=1e-12)
    for rate in (1.1e-3, -1.1e-3):
        with pytest.raises(InvalidInputError) as e:
            Effect("stiffness_drift", (rate,))
        assert e.value.argument == "rate" and "per cent a minute" in str(e.value)


def test_the_loop_screens_and_starts_a_stribeck_friction_at_its_typical_speed():
    """The score test holds the Stribeck speed at its null (1 mm/s) and tests the two levels; a fit
    starts it there (with v_s at the bound, the levels' columns would vanish at a bench's speeds)."""
    from bifac3_model.identification.static_loop.fit import Template
    from bifac3_model.identification.static_loop.selection import _candidate_jacobian
    from bifac3_model.identification.testbench import synthetic_campaign

    assert Template((("stribeck_friction", ()),)).nulls() == {
        "stribeck_friction.F_c": 0.0, "stribeck_friction.dF_s": 0.0, "stribeck_friction.v_s": 1e-3}
    data, _ = synthetic_campaign(G, ID, seed=2, speeds=(0.5e-3, 2e-3))
    base = bm.identification.static_loop.fit(data, G)
    J = _candidate_jacobian("stribeck_friction", base, data, G, data.direction())
    assert J.shape == (data.n, 2)
    assert_allclose(J[:, 0], data.direction(), atol=1e-6)  # F_c: Coulomb
    assert_allclose(J[:, 1], data.direction() * np.exp(-(data.velocity() / 1e-3) ** 2), atol=1e-6)
