"""The supply loop on synthetic transients with each supply-side effect injected (issue: close the
loop on dynamic measured data). The truth is made by the adaptive replay (bm.replay) with the
effect, with 200 Pa of noise on every pressure; the loop sees only the records and the library.

For each effect: it is named (and nothing else), its parameters lie within 3 of the loop's
standard errors of the injected values, and the held-out runs' RMS pressure error ends within 1.3 x
the noise floor: the error of the truth itself on them, replayed (bm.replay, adaptive) from the
recorded - noisy - supply pressures, as any model must be. That floor is above the pressure
readings' 200 Pa: the supply readings' noise goes through the ports into the chambers."""

import numpy as np
import pytest

import bifac3_model as bm
from bifac3_model.identification.supply_loop.run import run_supply_loop
from bifac3_model.identification.testbench import synthetic_transient_campaign
from bifac3_model.supply.effects import SupplyEffect

pytestmark = pytest.mark.slow  # large statistical runs: a supply loop per injected effect

RELEASE = {"release_time": 0.12, "duration": 0.24}
"""Runs that fill and then exhaust: a tube is told from a slow valve by the volume it adds, which
the exhaust must empty too (on fills alone the two explain the records equally well, and the loop
says so)."""
CASES = {
    # name: (injected effects, modes, campaign options)
    "valve_c": ((SupplyEffect("valve_c", (0.004, 0.003)),), ("compression_a", "compression_b"), {}),
    "tubing_i": ((SupplyEffect("tubing_i", (2e-5, 3e-8)),), ("compression_a", "tension"), RELEASE),
    "leak_e": ((SupplyEffect("leak_e", (2e-8,)),), ("tension", "compression_b"), {}),
    "leak_ci": ((SupplyEffect("leak_ci", (2e-8,)),), ("tension",), {}),
    "leak_ie": ((SupplyEffect("leak_ie", (2e-8,)),), ("compression_a",), {}),
    "heat_exchange": ((SupplyEffect("heat_exchange", (0.05,)),), ("compression_b", "tension"), {}),
    "exhaust_i": ((SupplyEffect("exhaust_i", (0.5,)),), ("compression_a", "tension"), RELEASE),
    "droop_e": ((SupplyEffect("droop_e", (3e7,)),), ("tension", "compression_b"), {}),
    "valve_c+tubing_c": ((SupplyEffect("valve_c", (0.004, 1e-4)), SupplyEffect("tubing_c", (2e-5, 3e-8))),
                         ("compression_a", "compression_b"), RELEASE),
}


def truth_floor(prototype, data, effects, runs) -> float:
    """RMS pressure error of the true model on ``runs`` of ``data`` (the adaptive replay)."""
    err = []
    for run in runs:
        r = data.run(run)
        rep = bm.replay(prototype.geometry, prototype.identified, prototype.supply, t=r.t, L=np.full(r.n, r.L.mean()),
                        p_supply=r.p_supply, supply_effects=effects)
        err.append(np.vstack([rep.p_c - r.p_c, rep.p_i - r.p_i, rep.p_e - r.p_e]).ravel())
    return float(np.sqrt(np.mean(np.concatenate(err) ** 2)))


def _campaign(prototype, effects, modes, options, seed):
    g, k, s = prototype.geometry, prototype.identified, prototype.supply
    kwargs = {"duration": 0.12, "reduced_lengths": (0.84, 0.88, 0.92), "supply_pressures": (75e3, 150e3)} | options
    return synthetic_transient_campaign(g, k, s, modes=modes, seed=seed, supply_effects=effects, **kwargs)


@pytest.mark.parametrize("case", CASES)
def test_each_supply_effect_is_named_and_measured(prototype, case):
    effects, modes, options = CASES[case]
    data = _campaign(prototype, effects, modes, options, seed=sum(map(ord, case)))
    rep = run_supply_loop(data, prototype.geometry, prototype.supply, prototype.identified)
    floor = truth_floor(prototype, data, effects, rep.heldout_runs)
    assert rep.noise_floor == pytest.approx(floor, rel=0.15)  # the loop's own estimate of it
    assert sorted(rep.effects) == sorted(e.name for e in effects), rep.conclusion + str(rep.rejected)
    values = dict(zip(rep.final.names, rep.final.values, strict=True))
    se = rep.stderr()
    for e in effects:
        for p, truth in e.params.items():
            name = f"{e.name}.{p}"
            if case == "valve_c+tubing_c" and p == "opening_time":
                continue  # 0.1 ms behind a 20 cm^3 tube: no record can see it (its bound is 0.01 ms)
            assert abs(values[name] - truth) < 3 * se[name], (name, values[name], se[name], truth)
    assert rep.heldout_after < 1.3 * floor, (rep.heldout_before, rep.heldout_after, floor)
    assert rep.heldout_before > rep.heldout_after


def test_nothing_injected_adds_nothing(prototype):
    data = _campaign(prototype, (), ("compression_a", "tension"), {}, seed=11)
    rep = run_supply_loop(data, prototype.geometry, prototype.supply, prototype.identified)
    assert rep.effects == () and rep.correction is None, rep.conclusion + str(rep.rejected)
    assert rep.heldout_after < 1.3 * truth_floor(prototype, data, (), rep.heldout_runs)


def test_an_effect_outside_the_library_gets_a_labelled_correction(prototype):
    """Pressure transducers that read 4 % high per 100 kPa (a quadratic gain error: 75 kPa reads as
    77.3 kPa). No supply effect can put a chamber above its supply at rest, so no named effect may
    be claimed; the data-driven correction, labelled as such, must improve the held-out runs."""
    data = _campaign(prototype, (), ("compression_a", "tension"), {}, seed=12)
    d = data.as_dict()
    for key in ("p_c", "p_i", "p_e"):
        p = np.asarray(d[key])
        d[key] = p * (1 + 0.04 * p / 1e5)
    skewed = bm.TransientDataset.from_dict(d)
    rep = run_supply_loop(skewed, prototype.geometry, prototype.supply, prototype.identified)
    assert rep.effects == (), rep.conclusion
    assert rep.correction is not None and "no physical meaning" in rep.correction.label
    assert rep.heldout_after < 0.5 * rep.heldout_before
    assert "data-driven correction" in rep.conclusion
