"""The batch replay (compiled TR-BDF2, fixed substeps): against the adaptive replay (an independent
integrator of the same equations), closed forms, and per member."""

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

import bifac3_model as bm
from bifac3_model._kernels import threads
from bifac3_model.constants import P_ATM, R_AIR, RHO_N, T_AMBIENT
from bifac3_model.identification.testbench import Noise, synthetic_transient
from bifac3_model.supply.batch_replay import replay_batch
from bifac3_model.supply.effects import SupplyEffect, SupplySystem

CELLS = [(m, x) for m in ("tension", "compression_a", "compression_b") for x in (0.84, 0.88, 0.92)]


def _stack(recs):
    t = np.stack([r.t for r in recs])
    return t, np.stack([r.L for r in recs]), np.stack([r.p_supply for r in recs])


def _dead(supply, B):
    return np.tile(supply.dead_volumes.as_array(), (B, 1))


def _adaptive(prototype, supply, effects, t, L, ps, initial=None):
    """bm.replay of each member: (B, 3, N) gauge pressures."""
    g, k = prototype.geometry, prototype.identified
    out = []
    for j in range(t.shape[0]):
        r = bm.replay(g, k, supply, t=t[j], L=L[j], p_supply=ps[j], supply_effects=effects,
                      initial_pressures=None if initial is None else initial[j])
        out.append([r.p_c, r.p_i, r.p_e])
    return np.array(out)


def _rms(x):
    return float(np.sqrt(np.mean(np.square(x))))


def _table_1_runs(duration):
    """The nine cells of Table 1 as the synthetic bench records them at 1 kHz: 200 Pa of noise on
    every pressure (the supply readings too) and 20 um on L."""
    P = bm.PROTOTYPE
    g = P.geometry
    return [synthetic_transient(g, P.identified, P.supply, mode=m, supply_pressure=75e3, L=x * g.L_f, seed=j,
                                duration=duration) for j, (m, x) in enumerate(CELLS)]


@pytest.fixture(scope="module")
def table_1_runs():
    return _table_1_runs(0.1)


@pytest.fixture(scope="module")
def three_runs(table_1_runs):
    """One run per mode (every port supplied in some run)."""
    return [table_1_runs[j] for j in (0, 4, 8)]


def test_agrees_with_the_adaptive_replay_within_the_documented_accuracy(prototype):
    """The module's figures hold on the nine noisy cells of 0.3 s (measured: 19 Pa RMS and 128 Pa
    at worst with 4 substeps per 1 ms sample, 8.3 and 57 Pa with 8), and the error is second order
    in the substep (2.3x from 4 to 8 substeps with the kinks of noisy inputs; 4x if smooth)."""
    s = prototype.supply
    t, L, ps = _stack(_table_1_runs(0.3))
    exact = _adaptive(prototype, s, (), t, L, ps)
    system = SupplySystem.stack([SupplySystem(s)] * len(t))
    errors = {m: replay_batch(prototype.geometry, system, _dead(s, len(t)), t=t, L=L, p_supply=ps, substeps=m) - exact
              for m in (4, 8)}
    assert _rms(errors[4]) < 22.0 and np.abs(errors[4]).max() < 160.0
    assert _rms(errors[8]) < 10.0 and np.abs(errors[8]).max() < 70.0
    assert _rms(errors[8]) < 0.6 * _rms(errors[4])


EFFECTS = {
    "valve, dead time between samples": (SupplyEffect("valve_e", (0.0037, 0.002)),),
    "valve, dead time on a sample": (SupplyEffect("valve_i", (0.003, 0.001)),),
    "tubing": (SupplyEffect("tubing_c", (2e-5, 3e-8)),),
    "leak": (SupplyEffect("leak_e", (1e-9,)),),
    "leak_ci": (SupplyEffect("leak_ci", (1e-9,)),),
    "leak_ie": (SupplyEffect("leak_ie", (1e-9,)),),
    "heat_exchange": (SupplyEffect("heat_exchange", (0.05,)),),
    "exhaust": (SupplyEffect("exhaust_c", (0.3,)),),
    "droop": (SupplyEffect("droop_i", (3e8,)),),
    "valve, tube and a clamp leak": (SupplyEffect("valve_e", (0.003, 0.002)), SupplyEffect("tubing_i", (2e-5, 3e-8)),
                                     SupplyEffect("leak_ci", (1e-10,))),
}


@pytest.fixture(scope="module")
def plain_adaptive(three_runs):
    P = bm.PROTOTYPE
    t, L, ps = _stack(three_runs)
    return _adaptive(P, P.supply, (), t, L, ps, np.full((3, 3), 30e3))


@pytest.mark.parametrize("name", EFFECTS)
def test_each_supply_effect_agrees_with_the_adaptive_replay(prototype, three_runs, plain_adaptive, name):
    """Each kind of supply effect, replayed by both integrators from 30 kPa in every chamber (the
    unsupplied ones exhaust, the supplied ones fill): within 30 Pa RMS (measured 14-22 Pa; droop,
    the stiffest, 60 Pa), while the effect itself moves the pressures by 160 Pa RMS or more."""
    s, effects = prototype.supply, EFFECTS[name]
    t, L, ps = _stack(three_runs)
    initial = np.full((3, 3), 30e3)
    exact = _adaptive(prototype, s, effects, t, L, ps, initial)
    got = replay_batch(prototype.geometry, SupplySystem.stack([SupplySystem(s, effects)] * 3), _dead(s, 3), t=t, L=L,
                       p_supply=ps, initial_pressures=initial)
    bound = 80.0 if name == "droop" else 30.0
    assert _rms(got - exact) < bound and np.abs(got - exact).max() < 300.0
    assert _rms(exact - plain_adaptive) > 5 * bound  # the effect is not small next to the tolerance


def test_stacked_members_each_get_their_own_result(prototype, three_runs):
    """Members with different parameters (conductances, polytropic index, dead volumes, and the
    values of the same effects) replayed together: each one's pressures are exactly those it gets
    replayed alone, and each agrees with its own adaptive replay."""
    s = prototype.supply
    t, L, ps = _stack(three_runs)
    supplies = [bm.SupplyParameters(s.conductance_c * (1 + 0.3 * j), s.conductance_i * (1 - 0.2 * j), s.conductance_e,
                                    polytropic_index=1.4 - 0.15 * j, subsonic_index=0.2 + 0.3 * j,
                                    dead_volumes=bm.DeadVolumes(s.dead_volumes.c * (1 + j), s.dead_volumes.i, 1e-6 * j))
                for j in range(3)]
    effects = [(SupplyEffect("valve_e", (0.001 * j, 0.002 + 0.001 * j)), SupplyEffect("tubing_i", (1e-5 * (1 + j), 3e-8)),
                SupplyEffect("leak_c", (1e-9 * j,)), SupplyEffect("exhaust_e", (0.5 + 0.5 * j,)))
               for j in range(3)]
    dead = np.array([sp.dead_volumes.as_array() for sp in supplies])
    system = SupplySystem.stack([SupplySystem(sp, fx) for sp, fx in zip(supplies, effects, strict=True)])
    together = replay_batch(prototype.geometry, system, dead, t=t, L=L, p_supply=ps)
    for j in range(3):
        alone = replay_batch(prototype.geometry, SupplySystem.stack([SupplySystem(supplies[j], effects[j])]), dead[j:j + 1],
                             t=t[j:j + 1], L=L[j:j + 1], p_supply=ps[j:j + 1])
        assert_array_equal(together[j], alone[0])
        exact = _adaptive(prototype, supplies[j], effects[j], t[j:j + 1], L[j:j + 1], ps[j:j + 1])[0]
        assert _rms(together[j] - exact) < 30.0
    assert np.abs(together[0] - together[1]).max() > 1e3  # the members do differ


def _perturbed(supply, effects, k, step):
    """The supply and effects with the k-th of (conductances, b, m, gamma, dead volumes, every
    effect parameter) multiplied by exp(step)."""
    fields = supply.as_dict()
    names = ["conductance_c", "conductance_i", "conductance_e", "critical_pressure_ratio", "subsonic_index",
             "polytropic_index", "dead_volume_c", "dead_volume_i", "dead_volume_e"]
    slots = [(j, q) for j, e in enumerate(effects) for q in range(len(e.values))]
    values = [list(e.values) for e in effects]
    if k < len(names):
        fields[names[k]] *= np.exp(step)
    else:
        j, q = slots[k - len(names)]
        values[j][q] *= np.exp(step)
    dead = bm.DeadVolumes(fields.pop("dead_volume_c"), fields.pop("dead_volume_i"), fields.pop("dead_volume_e"))
    return (bm.SupplyParameters(**fields, dead_volumes=dead),
            tuple(SupplyEffect(e.name, tuple(v)) for e, v in zip(effects, values, strict=True)))


@pytest.mark.parametrize("name", ["none", "valve, tube and a clamp leak", "heat_exchange", "droop", "exhaust"])
def test_derivatives_agree_with_central_differences_of_replays(prototype, three_runs, name):
    """The replay's own derivatives (forward sensitivities) along each parameter, against central
    differences of whole replays at +-1e-3 in the log of the parameter (an independent way to
    differentiate the same discrete replay): within 1 % of each column's norm, for every effect
    kind's parameters, the dead time included; the pressures are those of the replay without
    derivatives, bit for bit."""
    s = bm.SupplyParameters(prototype.supply.conductance_c, prototype.supply.conductance_i,
                            prototype.supply.conductance_e, critical_pressure_ratio=0.4, subsonic_index=0.5,
                            polytropic_index=1.3, dead_volumes=bm.DeadVolumes(5e-6, 3e-6, 2e-6))
    effects = () if name == "none" else EFFECTS[name]
    if name == "valve, tube and a clamp leak":  # a real dead time, between samples
        effects = (SupplyEffect("valve_e", (0.0037, 0.002)),) + effects[1:]
    t, L, ps = _stack(three_runs)
    B = len(t)
    initial = np.full((B, 3), 30e3)
    n_params = 9 + sum(len(e.values) for e in effects)
    h = 1e-4
    base = SupplySystem(s, effects)
    perturbed = [_perturbed(s, effects, k, h) for k in range(n_params)]
    directions = (np.tile(np.array([SupplySystem(*pk).params for pk in perturbed])[None], (B, 1, 1)),
                  np.tile(np.array([pk[0].dead_volumes.as_array() for pk in perturbed])[None], (B, 1, 1)),
                  np.full((B, n_params), h))
    args = dict(t=t, L=L, p_supply=ps, initial_pressures=initial)
    p, derivatives = replay_batch(prototype.geometry, SupplySystem.stack([base] * B), _dead(s, B), directions=directions,
                                  **args)
    assert_array_equal(p, replay_batch(prototype.geometry, SupplySystem.stack([base] * B), _dead(s, B), **args))
    for k in range(n_params):
        if name == "heat_exchange" and k == 5:
            continue  # gamma of eq. (5) has no part in the energy balance
        runs = []
        for sign in (1.0, -1.0):
            sk, ek = _perturbed(s, effects, k, sign * 1e-3)
            runs.append(replay_batch(prototype.geometry, SupplySystem.stack([SupplySystem(sk, ek)] * B), _dead(sk, B),
                                     **args))
        central = (runs[0] - runs[1]) / 2e-3
        assert np.linalg.norm(central) > 10.0  # each parameter moves the pressures (Pa per unit log)
        assert np.linalg.norm(derivatives[:, k] - central) < 0.01 * np.linalg.norm(central), k


def test_threads_change_nothing(prototype, table_1_runs, monkeypatch):
    s = prototype.supply
    t, L, ps = _stack(table_1_runs)
    system = SupplySystem.stack([SupplySystem(s, EFFECTS["valve, tube and a clamp leak"])] * len(t))
    args = dict(t=t, L=L, p_supply=ps)
    monkeypatch.setattr(threads, "THREADS", 1)
    one = replay_batch(prototype.geometry, system, _dead(s, len(t)), **args)
    monkeypatch.setattr(threads, "THREADS", 4)
    assert_array_equal(replay_batch(prototype.geometry, system, _dead(s, len(t)), **args), one)


def test_a_leaking_closed_chamber_decays_exponentially(prototype):
    """Closed ports, a sonic leak from the central chamber, isothermal: P = P_0 exp(-R T_0 rho_N C_l t / V)
    while P_atm / P < b (closed form), to the integrator's second-order accuracy."""
    closed = bm.SupplyParameters(0.0, 0.0, 0.0, polytropic_index=1.0, critical_pressure_ratio=0.5,
                                 dead_volumes=prototype.supply.dead_volumes)
    L, C_l = 0.88 * prototype.geometry.L_f, 2e-9
    V = bm.chamber_volumes(L, prototype.geometry, closed.dead_volumes)[0]
    t = np.arange(501)[None] * 1e-3
    system = SupplySystem.stack([SupplySystem(closed, (SupplyEffect("leak_c", (C_l,)),))])
    p = replay_batch(prototype.geometry, system, _dead(closed, 1), t=t, L=np.full(t.shape, L),
                     p_supply=np.zeros((1, 3, t.size)), initial_pressures=[[300e3, 0.0, 0.0]])
    expected = (300e3 + P_ATM) * np.exp(-R_AIR * T_AMBIENT * RHO_N * C_l / V * t[0])
    assert expected[-1] > P_ATM / 0.5
    assert_allclose(p[0, 0] + P_ATM, expected, rtol=1e-9)
    assert np.abs(p[0, 1:]).max() < 1e-6


def test_a_stiff_tube_converges_and_an_absurd_one_is_a_solver_error(prototype):
    """A small tube (1 cm^3, conductance 1e-6) is far faster than the sampling: the converged Newton
    iteration keeps it right (the chamber never exceeds its supply); an absurdly stiff one
    (1e-8 m^3) is a SolverError naming the member and the time, not NaN pressures."""
    g, k, s = prototype.geometry, prototype.identified, prototype.supply
    r = synthetic_transient(g, k, s, mode="tension", supply_pressure=75e3, L=0.88 * g.L_f, duration=0.1,
                            noise=Noise(0, 0, 0))
    small = (SupplyEffect("tubing_e", (1e-6, 1e-6)),)
    p = replay_batch(g, SupplySystem.stack([SupplySystem(s, small)]), _dead(s, 1), t=r.t[None], L=r.L[None],
                     p_supply=r.p_supply[None])
    assert p.max() <= 75e3 * 1.001
    exact = bm.replay(g, k, s, t=r.t, L=r.L, p_supply=r.p_supply, supply_effects=small)
    assert np.abs(p[0, 2] - exact.p_e).max() < 500.0
    noisy = synthetic_transient(g, k, s, mode="tension", supply_pressure=75e3, L=0.88 * g.L_f, duration=0.1, seed=7)
    fine, absurd = SupplyEffect("tubing_e", (2e-5, 3e-8)), SupplyEffect("tubing_e", (1e-8, 1e-5))
    system = SupplySystem.stack([SupplySystem(s, (fx,)) for fx in (fine, absurd, fine)])
    args = dict(t=np.tile(noisy.t, (3, 1)), L=np.tile(noisy.L, (3, 1)), p_supply=np.tile(noisy.p_supply, (3, 1, 1)))
    with pytest.raises(bm.SolverError, match=r"at t = 0\.0\d+ s for members \[1\]: a state too stiff"):
        replay_batch(g, system, _dead(s, 3), **args)


def test_inputs_are_validated(prototype):
    s = prototype.supply
    system = SupplySystem.stack([SupplySystem(s)] * 2)
    t = np.tile(np.arange(5) * 1e-3, (2, 1))
    L = np.full(t.shape, 0.88 * prototype.geometry.L_f)
    with pytest.raises(bm.InvalidInputError, match="p_supply"):
        replay_batch(prototype.geometry, system, _dead(s, 2), t=t, L=L, p_supply=np.zeros((2, 2, 5)))
    with pytest.raises(bm.InvalidInputError, match="uniformly sampled"):
        replay_batch(prototype.geometry, system, _dead(s, 2), t=t ** 1.01, L=L, p_supply=np.zeros((2, 3, 5)))
    with pytest.raises(bm.InvalidInputError, match="stacks 2 parameter sets for 3 members"):
        replay_batch(prototype.geometry, system, _dead(s, 3), t=np.tile(t[0], (3, 1)), L=np.tile(L[0], (3, 1)),
                     p_supply=np.zeros((3, 3, 5)))
