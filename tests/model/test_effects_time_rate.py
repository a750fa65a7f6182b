"""The library's effects that act along the time series or with the velocity, and the pressure- and
fibre-dependent ones, against closed forms and independent computations (scipy's lsim for the lag,
eq. (21) on a lengthened geometry for the fibres)."""

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy import signal

import bifac3_model as bm
from bifac3_model.errors import InvalidInputError
from bifac3_model.model.effects import LIBRARY, Effect, augmented_force, needs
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
