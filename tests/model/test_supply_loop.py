"""Fitting the supply side to recorded transients (bifac3_model.identification.supply_loop)."""

import numpy as np
import pytest

import bifac3_model as bm
from bifac3_model.identification.supply_loop.fit import _supply_from, fit_supply_to_runs, heldout_rmse, pressure_noise
from bifac3_model.identification.testbench import Noise, synthetic_transient_campaign


@pytest.mark.parametrize("sigma", [100.0, 400.0])
def test_pressure_noise_is_estimated_from_the_records(prototype, sigma):
    """White noise of standard deviation sigma on every chamber pressure, fills included."""
    data = synthetic_transient_campaign(prototype.geometry, prototype.identified, prototype.supply, duration=0.15,
                                        noise=Noise(p=sigma), seed=3)
    assert pressure_noise(data) == pytest.approx(sigma, rel=0.05)


def test_a_campaign_made_with_other_ports_is_fitted_to_its_noise_floor(prototype):
    """Six recorded steps (two per mode) of an actuator whose ports differ from the prototype's
    (C x 1.3, 0.8, 1.1; b = 0.4 instead of 0.5), fitted from the prototype's values: three runs
    held out reach the error of the true parameters on them (the noise floor) within 1.3 x, and
    every conductance comes within 3 % of the truth (measured: 1.6-1.7 %, which is 3-4 of the fit's
    standard errors: they under-cover, a known limitation of this first stage)."""
    g, k, s = prototype.geometry, prototype.identified, prototype.supply
    true = _supply_from(s.as_dict() | dict(conductance_c=1.3 * s.conductance_c, conductance_i=0.8 * s.conductance_i,
                                           conductance_e=1.1 * s.conductance_e, critical_pressure_ratio=0.4))
    data = synthetic_transient_campaign(g, k, true, duration=0.15, seed=5)
    train = [r for r in data.runs() if r % 3 != 2]
    held = [r for r in data.runs() if r % 3 == 2]
    before = heldout_rmse(data, g, s, runs=held)
    f = fit_supply_to_runs(data, g, s, runs=train)
    floor = heldout_rmse(data, g, true, runs=held)
    after = heldout_rmse(data, g, f.supply, runs=held)
    assert f.success and before > 10 * floor
    assert after < 1.3 * floor
    assert np.all(np.abs(f.supply.conductances / true.conductances - 1) < 0.03)
    assert f.noise == pytest.approx(200.0, rel=0.05)


def test_fit_inputs_are_checked(prototype):
    data = synthetic_transient_campaign(prototype.geometry, prototype.identified, prototype.supply, duration=0.05,
                                        reduced_lengths=(0.88,), modes=("tension",))
    with pytest.raises(bm.InvalidInputError) as exc:
        fit_supply_to_runs(data, prototype.geometry, prototype.supply, free=("conductance_x",))
    assert exc.value.argument == "free"
    with pytest.raises(bm.InvalidInputError) as exc:
        fit_supply_to_runs(data, prototype.geometry, prototype.supply, runs=[])
    assert exc.value.argument == "runs"


@pytest.mark.parametrize("injected", [None, ("leak_c", (2e-8,))])
def test_the_supply_loop_names_a_leak_and_adds_nothing_when_nothing_is_there(prototype, injected):
    """Six recorded steps (compression A and B, three lengths, 0.1 s) of the prototype, one held
    out... with a leak of the central chamber to the atmosphere (2e-8 m^3/(s Pa): a 1 kPa sag of a
    75 kPa steady state) the loop names leak_c, finds its conductance within 3 % and brings the
    held-out error to within 1.3 x the noise; without it, it adds nothing. Candidates: a valve,
    a tube and a leak on the central port, and heat exchange (the full list costs minutes)."""
    from bifac3_model.identification.supply_loop.run import run_supply_loop
    from bifac3_model.supply.effects import SupplyEffect

    g, k, s = prototype.geometry, prototype.identified, prototype.supply
    effects = () if injected is None else (SupplyEffect(*injected),)
    data = synthetic_transient_campaign(g, k, s, modes=("compression_a", "compression_b"), duration=0.1, seed=7,
                                        supply_effects=effects)
    report = run_supply_loop(data, g, s, candidates=("valve_c", "tubing_c", "leak_c", "heat_exchange"))
    assert set(report.train_runs).isdisjoint(report.heldout_runs) and report.heldout_runs
    if injected is None:
        assert report.effects == ()
        assert report.heldout_after < 1.3 * report.noise_floor
    else:
        assert report.effects == ("leak_c",)
        fitted = dict(zip(report.final.names, report.final.values, strict=True))["leak_c.conductance"]
        assert fitted == pytest.approx(2e-8, rel=0.03)
        assert report.heldout_before > 2 * report.noise_floor and report.heldout_after < 1.3 * report.noise_floor
        assert "leak_c" in report.conclusion
