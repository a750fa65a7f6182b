"""The replay's compiled adaptive integrator (RODAS4, bifac3_model.supply.adaptive_replay) against an
independent reference: the replay as it was written before it, scipy's solve_ivp on a Python
right-hand side (tests/support/scipy_replay.py, not in the library), run with Radau at rtol 1e-10."""

import re

import numpy as np
import pytest
from numpy.testing import assert_allclose

import bifac3_model as bm
from bifac3_model.constants import P_ATM
from bifac3_model.errors import ComputeBudgetError
from bifac3_model.identification.testbench import Noise, synthetic_transient
from bifac3_model.supply.effects import SUPPLY_LIBRARY, SupplyEffect
from tests.support.scipy_replay import scipy_replay


def _replayed(prototype, supply=None, **inputs):
    r = bm.replay(prototype.geometry, prototype.identified, supply or prototype.supply, **inputs)
    return np.array([r.p_c, r.p_i, r.p_e])


def _error(prototype, supply=None, **inputs) -> float:
    """Largest |replay - reference| over the chambers and samples [Pa]."""
    supply = supply or prototype.supply
    reference = scipy_replay(prototype.geometry, supply, **inputs)
    return float(np.abs(_replayed(prototype, supply, **inputs) - reference).max())


TOLERANCE = 0.15
"""Largest replay - reference on the noisy runs below [Pa]: measured 0.001 to 0.007 Pa, 0.044 Pa with
heat exchange (on 0.3 s runs with one supply effect each, at 1 and 2 kHz: at most 0.067 Pa; the replay
before the compiled integrator, LSODA: 0.015 to 0.13 Pa). The largest errors sit at the corners of the
rates (the flow function's laminar segment, the heat exchange's switch between gas coming in at T_0
and leaving at T) met by a chamber that follows a noisy supply."""
SMOOTH_TOLERANCE = 0.01
"""... and on the noise-free fill step (measured 0.0006 Pa; LSODA: 0.03 Pa) [Pa]."""


BENCH_NOISE = Noise()
"""The synthetic bench's noise: 200 Pa on every pressure, the supply's included, 20 um on L."""


def _run(mode="compression_a", noise=BENCH_NOISE, sample_rate=1000.0, **kwargs):
    P = bm.PROTOTYPE
    rec = synthetic_transient(P.geometry, P.identified, P.supply, mode=mode, supply_pressure=75e3,
                              L=0.84 * P.geometry.L_f, noise=noise, seed=1, sample_rate=sample_rate, **kwargs)
    return {"t": rec.t, "L": rec.L, "p_supply": rec.p_supply}


def test_a_fill_step(prototype):
    """A 75 kPa step (2 ms ramp) recorded without noise at 1 kHz: three segments."""
    assert _error(prototype, **_run(noise=Noise(0.0, 0.0, 0.0))) < SMOOTH_TOLERANCE


def test_an_exhaust(prototype):
    """Filled chambers released to the atmosphere, from 75 kPa, with the noise of the bench."""
    run = _run(release_time=0.1, duration=0.2)
    assert _error(prototype, **run, initial_pressures=[75e3, 75e3, 0.0]) < TOLERANCE


def test_a_moving_plate(prototype):
    """The plate moving through a sine (noisy L at 1 kHz) under a supply ramp, from 20 kPa."""
    g = prototype.geometry
    t = np.arange(201) * 1e-3
    L = g.L_f * (0.85 + 0.06 * np.sin(2 * np.pi * 5 * t)) + np.random.default_rng(3).normal(0.0, 2e-5, t.size)
    p_supply = np.outer([1.0, 0.0, 1.0], np.interp(t, [0.0, 0.02, 0.022, 0.2], [0.0, 0.0, 60e3, 60e3]))
    assert _error(prototype, t=t, L=L, p_supply=p_supply, initial_pressures=[20e3, 20e3, 20e3]) < TOLERANCE


def test_closed_chambers_on_a_moving_plate_follow_the_polytrope(prototype):
    """No flow: P V^gamma stays, over 250 one-sample intervals of a plate in a sine, to 1e-9 of the
    absolute pressure (measured 3e-11)."""
    g = prototype.geometry
    s = bm.SupplyParameters(0.0, 0.0, 0.0, polytropic_index=1.3, dead_volumes=prototype.supply.dead_volumes)
    t = 2.0 + np.linspace(0, 0.5, 251)
    L = g.L_f * (0.85 + 0.08 * np.sin(2 * np.pi * 3 * (t - 2.0)))
    p0 = np.array([20e3, 40e3, 30e3])
    got = _replayed(prototype, s, t=t, L=L, p_supply=np.full((3, t.size), 1e5), initial_pressures=p0) + P_ATM
    V = bm.chamber_volumes(L, g, s.dead_volumes)
    assert_allclose(got, (p0[:, None] + P_ATM) * (V[:, :1] / V) ** 1.3, rtol=1e-9)


@pytest.mark.parametrize("name", SUPPLY_LIBRARY)
def test_each_supply_effect(prototype, name):
    """Each supply effect at its typical value (SUPPLY_LIBRARY's scales), on the bench's noisy records
    of a compression-A step (c and i fill, e exhausts) from 30 kPa in every chamber: the valves open at
    10 ms, the chambers settle by 0.06 s, then follow the noisy supply."""
    effects = (SupplyEffect(name, SUPPLY_LIBRARY[name].scales),)
    assert _error(prototype, **_run(duration=0.1), supply_effects=effects, initial_pressures=[30e3] * 3) < TOLERANCE


@pytest.mark.parametrize("effects", [
    (SupplyEffect("valve_c", (0.0037, 0.002)),),  # a dead time between samples: cuts inside intervals
    (SupplyEffect("valve_i", (0.003, 1e-5)), SupplyEffect("tubing_i", (1e-8, 1e-5))),  # far faster than a step
    (SupplyEffect("valve_e", (0.003, 0.002)), SupplyEffect("tubing_i", (2e-5, 3e-8)), SupplyEffect("leak_ci", (1e-9,)),
     SupplyEffect("heat_exchange", (0.05,)), SupplyEffect("droop_c", (3e8,)), SupplyEffect("exhaust_e", (0.3,))),
], ids=["dead time between samples", "stiff valve and tube", "six effects"])
def test_effects_together_at_2khz(prototype, effects):
    assert _error(prototype, **_run(mode="tension", sample_rate=2000.0, duration=0.1), supply_effects=effects,
                  initial_pressures=[30e3] * 3) < TOLERANCE


def test_uneven_sampling_with_a_dead_time(prototype):
    """Sample times jittered by up to 0.3 of the interval: the delayed supply is looked up on them."""
    run = _run(mode="tension", duration=0.1)
    run["t"] = run["t"] + np.random.default_rng(5).uniform(-0.3e-3, 0.3e-3, run["t"].size) * (np.arange(run["t"].size) > 0)
    assert (np.diff(run["t"]) > 0).all()
    effects = (SupplyEffect("valve_e", (0.0042, 0.002)),)
    assert _error(prototype, **run, supply_effects=effects) < TOLERANCE


def test_the_budget_stops_between_sample_intervals(prototype):
    """A budget far below what the run takes: ComputeBudgetError, stopped at a sample time."""
    run = _run(sample_rate=2000.0)
    with pytest.raises(ComputeBudgetError) as exc:
        bm.replay(prototype.geometry, prototype.identified, prototype.supply, **run, max_wall_time=1e-6)
    message = str(exc.value)
    assert message.startswith("the replay needs more than 1e-06 s of computing time (stopped at t = ")
    assert message.endswith("s); replay a shorter part of the run")
    stopped = float(re.search(r"t = (\S+) s\)", message).group(1))
    assert 0.0 < stopped < run["t"][-1]
    assert np.abs(run["t"] - stopped).min() < 1e-4 * stopped  # a sample time (to the 4 digits shown)
    ok = bm.replay(prototype.geometry, prototype.identified, prototype.supply, **run, max_wall_time=5.0)
    assert np.isfinite(ok.p_c).all()


def test_a_failed_integration_raises_with_where_and_why(prototype, monkeypatch):
    """The kernel's failure codes become a SolverError naming the sample interval (the kernel
    itself stood in for: no input of the model's range makes it fail)."""
    from bifac3_model.errors import SolverError
    from bifac3_model.supply import adaptive_replay
    from bifac3_model.supply import replay as replay_module

    def failing(P, y, control, cursor, *args):
        control[1] = 0.0125
        return adaptive_replay.FAILED_STEP

    monkeypatch.setattr(replay_module, "replay_intervals", failing)
    with pytest.raises(SolverError, match=r"the RODAS4 integrator failed between t = 0\.012 s and 0\.013 s: the step "
                                          r"size fell below 1e-10 of the sample interval at t = 0\.0125 s"):
        bm.replay(prototype.geometry, prototype.identified, prototype.supply, **_run(duration=0.05))
