"""The measured-data loop on campaigns with effects it was not built against (issue: right names,
honest claims): the bench's imperfections are simulated by the synthetic bench from their own
physics (bifac3_model.testbench), never through the loop's effect library."""

import numpy as np
import pytest

import bifac3_model as bm
from bifac3_model.effects import Effect
from bifac3_model.errors import InvalidInputError
from bifac3_model.loop import run_loop
from bifac3_model.testbench import synthetic_campaign

P = bm.PROTOTYPE


def _pair(seed, **bench):
    train, _ = synthetic_campaign(P.geometry, P.identified, seed=seed, **bench)
    held, _ = synthetic_campaign(P.geometry, P.identified, seed=seed + 1, **bench)
    return train, held


def test_a_lagging_force_reading_is_not_claimed_as_friction():
    """A load cell lagging the motion (first order, tau = 0.5 s), swept at 1 and 3 mm/s, shows a
    hysteresis of the wrong sign for friction: the fit would need F_fr < 0. Friction is refused as
    implausible with that reason; no named effect is claimed for it; nothing reported has a
    negative friction."""
    train, held = _pair(31, force_lag=0.5, speeds=(1e-3, 3e-3))
    rep = run_loop(train, P.geometry, heldout=held)
    assert "friction" not in {a["name"] for a in rep.added}
    assert rep.rejected["friction"].startswith("implausible") and "F_fr" in rep.rejected["friction"]
    assert "lags the motion" in rep.rejected["friction"]
    assert all(e.name != "friction" or e.values[0] >= 0 for e in rep.final.effects)
    assert not rep.physical_explanation or not rep.added


def test_real_friction_is_still_found_at_two_speeds():
    """The same campaign with a true 6 N friction and no lag: friction is named, F_fr within 3
    standard errors of 6 N, held-out RMSE within 1.3 x the truth's own."""
    effects = [Effect("friction", (6.0,))]
    train, _ = synthetic_campaign(P.geometry, P.identified, effects, seed=41, speeds=(1e-3, 3e-3))
    held, _ = synthetic_campaign(P.geometry, P.identified, effects, seed=42, speeds=(1e-3, 3e-3))
    rep = run_loop(train, P.geometry, heldout=held)
    assert [a["name"] for a in rep.added] == ["friction"]
    value, error = rep.final.value("friction.F_fr"), rep.final.error("friction.F_fr")
    assert abs(value - 6.0) < 3 * error, (value, error)
    truth = bm.augmented_force(held.L, held.p_c, held.p_i, held.p_e, P.geometry, P.identified, effects,
                               direction=np.sign(held.direction()), measured=True,
                               pressure_noise=held.membrane_noise())
    floor = float(np.sqrt(np.mean((truth - held.F) ** 2)))
    assert rep.heldout_after.rmse < 1.3 * floor, (rep.heldout_after.rmse, floor)


@pytest.mark.parametrize("name, values, field", [("friction", (-9.8,), "F_fr"),
                                                 ("load_cell_gain", (0.3,), "gain"),
                                                 ("pressure_sensor_i", (0.0, -0.2), "gain"),
                                                 ("intermediate_axial_stiffness", (-1.0,), "k_ip")])
def test_an_implausible_effect_value_is_refused_with_its_physical_reason(name, values, field):
    with pytest.raises(InvalidInputError) as e:
        Effect(name, values)
    assert e.value.argument == field and "plausible range" in str(e.value)


def test_an_effect_that_does_not_pay_on_held_out_data_is_not_claimed():
    """Training sweeps with a 6 N friction, held-out sweeps from a bench without it: friction lowers
    the training error but raises the held-out one. It is not claimed: the final model is the
    baseline, and the reason (both held-out errors) is in `rejected`."""
    train, _ = synthetic_campaign(P.geometry, P.identified, [Effect("friction", (6.0,))], seed=51)
    held, _ = synthetic_campaign(P.geometry, P.identified, seed=52)
    rep = run_loop(train, P.geometry, heldout=held)
    assert rep.added == () and rep.final is rep.baseline
    assert "not the held-out error" in rep.rejected["friction"]
    assert rep.heldout_after.rmse == rep.heldout_before.rmse


def test_a_drifting_load_cell_leaves_structure_in_time_and_the_conclusion_says_so():
    """A load cell drifting +0.08 N/s over the campaign: whatever is added, the conclusion says that
    structure is left against time (the drift itself is not in the library yet)."""
    data, _ = synthetic_campaign(P.geometry, P.identified, seed=5, force_drift=0.08)
    rep = run_loop(data, P.geometry)
    assert "time (p = " in rep.conclusion, rep.conclusion
    assert dict(rep.diagnostics_after.structured())["time"] < 1e-10
    clean = run_loop(synthetic_campaign(P.geometry, P.identified, seed=5)[0], P.geometry)
    assert "time" not in dict(clean.diagnostics_after.structured())
