"""The measured-data loop on campaigns with effects it was not built against (issue: right names,
honest claims): the bench's imperfections are simulated by the synthetic bench from their own
physics (bifac3_model.identification.testbench), never through the loop's effect library."""

import numpy as np
import pytest
from numpy.testing import assert_array_equal

import bifac3_model as bm
from bifac3_model.errors import InvalidInputError
from bifac3_model.identification.static_loop.run import run_loop
from bifac3_model.identification.testbench import synthetic_campaign, synthetic_campaign_with_truth
from bifac3_model.model.effects import Effect

P = bm.PROTOTYPE


def _pair(seed, effects=(), **bench):
    train, _ = synthetic_campaign(P.geometry, P.identified, effects, seed=seed, **bench)
    held, _ = synthetic_campaign(P.geometry, P.identified, effects, seed=seed + 1, **bench)
    return train, held


def _floor(held, effects):
    """RMSE of the truth (the true parameters and effects, at the measured inputs) on held-out data."""
    truth = bm.augmented_force(held.L, held.p_c, held.p_i, held.p_e, P.geometry, P.identified, effects,
                               velocity=held.velocity(), t=held.t, measured=True, pressure_noise=held.membrane_noise())
    return float(np.sqrt(np.mean((truth - held.F) ** 2)))


def _named(rep, name, truth):
    """The loop named exactly ``name``; each parameter within 3 of its standard errors of the truth."""
    assert [a["name"] for a in rep.added] == [name], (rep.added, rep.rejected)
    effect = next(e for e in rep.final.effects if e.name == name)
    for p, true, value in zip(effect.param_names, truth, effect.values, strict=True):
        error = rep.final.error(f"{name}.{p}")
        assert abs(value - true) < 3 * error, (p, value, true, error)


@pytest.mark.slow  # a loop of several seconds
def test_a_lagging_force_reading_is_named_as_lag_not_friction():
    """A load cell lagging the motion (first order, tau = 0.5 s, simulated by the bench), swept at 1 and
    3 mm/s: a hysteresis of the wrong sign for friction, growing with the speed. Friction is refused as
    implausible with that reason (it would need F_fr < 0); the lag is named, tau within 3 standard
    errors of 0.5 s, and the held-out RMSE is within 1.3 x the truth's."""
    train, held = _pair(31, force_lag=0.5, speeds=(1e-3, 3e-3))
    rep = run_loop(train, P.geometry, heldout=held)
    _named(rep, "load_cell_lag", (0.5,))
    assert rep.rejected["friction"].startswith("implausible") and "F_fr" in rep.rejected["friction"]
    assert "lags the motion" in rep.rejected["friction"]
    assert rep.heldout_after.rmse < 1.3 * _floor(held, [Effect("load_cell_lag", (0.5,))])
    assert "one sweep speed" not in rep.conclusion


@pytest.mark.slow  # a loop of several seconds
def test_a_lag_seen_at_one_speed_is_reported_as_needing_a_second_speed():
    train, held = _pair(33, force_lag=0.5)
    rep = run_loop(train, P.geometry, heldout=held)
    assert "load_cell_lag" in {a["name"] for a in rep.added}
    assert "identified from one sweep speed" in rep.conclusion and "second speed" in rep.conclusion


def test_viscous_damping_is_named_at_two_speeds():
    """c_v = 3000 N s/m (3 N at 1 mm/s, 9 N at 3 mm/s), applied by the bench with the commanded speed."""
    effects = [Effect("viscous_damping", (3000.0,))]
    train, held = _pair(35, speeds=(1e-3, 3e-3), effects=effects)
    rep = run_loop(train, P.geometry, heldout=held)
    _named(rep, "viscous_damping", (3000.0,))
    assert rep.heldout_after.rmse < 1.3 * _floor(held, effects)


def test_pressure_dependent_friction_is_named_with_both_parameters():
    """F_fr = 8 N + 1.5e-4 N/Pa x p, simulated by the bench as an extra force (p the highest chamber
    pressure): pressure_friction is named with F_0 and beta each within 3 standard errors."""
    def friction(L, p_c, p_i, p_e, direction):
        return (8.0 + 1.5e-4 * np.maximum(np.maximum(p_c, p_i), p_e)) * direction

    train, held = _pair(37, extra_force=friction)
    rep = run_loop(train, P.geometry, heldout=held)
    _named(rep, "pressure_friction", (8.0, 1.5e-4))
    assert rep.heldout_after.rmse < 1.3 * _floor(held, [Effect("pressure_friction", (8.0, 1.5e-4))])


@pytest.mark.slow  # a loop of several seconds
def test_extensible_fibres_are_named():
    """Fibres 0.75 % longer under 150 kPa (lambda = 5e-8 1/Pa, the bench's own eq. (21) on the
    lengthened fibres): fibre_extensibility is named, lambda within 3 standard errors."""
    train, held = _pair(39, fibre_compliance=5e-8)
    rep = run_loop(train, P.geometry, heldout=held)
    _named(rep, "fibre_extensibility", (5e-8,))
    assert rep.heldout_after.rmse < 1.3 * _floor(held, [Effect("fibre_extensibility", (5e-8,))])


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


def test_a_drifting_load_cell_is_named_as_drift_never_as_a_gain():
    """A load cell drifting +0.08 N/s over the campaign (simulated by the bench): the drift is named,
    its rate within 3 standard errors, no gain is claimed, and no structure in time is left."""
    train, held = _pair(5, force_drift=0.08)
    rep = run_loop(train, P.geometry, heldout=held)
    _named(rep, "load_cell_drift", (0.08,))
    assert "time" not in dict(rep.diagnostics_after.structured())
    assert "time" in dict(rep.diagnostics_before.structured())
    assert rep.heldout_after.rmse < 1.3 * _floor(held, [Effect("load_cell_drift", (0.08,))])


def test_drift_outside_the_candidates_is_reported_as_structure_in_time():
    """Without the drift among the candidates, the conclusion says structure is left against time."""
    from bifac3_model.model.effects import LIBRARY

    data, _ = synthetic_campaign(P.geometry, P.identified, seed=5, force_drift=0.08)
    rep = run_loop(data, P.geometry, candidates=[c for c in LIBRARY if c != "load_cell_drift"])
    assert "time (p = " in rep.conclusion, rep.conclusion


def test_spikes_are_flagged_and_the_friction_under_them_is_found():
    """1 % of the load-cell samples spiked by +-200 N (a loose connector, simulated by the bench) over a
    6 N friction. Every spike is flagged (and nothing else), the friction is found within 3 standard
    errors, and on the held-out samples that are not spikes the RMSE is within 1.3 x the truth's; the
    plain RMSE, which the spikes dominate, is reported beside it."""
    effects = [Effect("friction", (6.0,))]
    train = synthetic_campaign_with_truth(P.geometry, P.identified, effects, seed=61, spikes=(0.01, 200.0))
    held = synthetic_campaign_with_truth(P.geometry, P.identified, effects, seed=62, spikes=(0.01, 200.0))
    rep = run_loop(train.data, P.geometry, heldout=held.data)
    assert_array_equal(rep.outliers.train, np.flatnonzero(train.spiked))
    assert_array_equal(rep.outliers.heldout, np.flatnonzero(held.spiked))
    _named(rep, "friction", (6.0,))
    clean = held.data.subset(~held.spiked)
    assert rep.heldout_after.rmse_inliers < 1.3 * _floor(clean, effects)
    assert rep.heldout_after.rmse > 3 * rep.heldout_after.rmse_inliers  # the spikes' plain RMSE, reported too
    assert f"{train.spiked.sum()} training and {held.spiked.sum()} held-out samples were flagged" in rep.conclusion


@pytest.mark.slow  # a loop of several seconds
def test_a_clean_campaign_has_no_outliers_and_a_lag_turn_around_is_not_one():
    """No spike: nothing flagged, on a clean campaign nor on a lagging reading's sharp turn-arounds
    (which the baseline cannot follow, but the final model with the lag explains)."""
    for bench in ({}, {"force_lag": 0.5, "speeds": (1e-3, 3e-3)}):
        data, _ = synthetic_campaign(P.geometry, P.identified, [Effect("friction", (6.0,))] if not bench else (),
                                     seed=7, **bench)
        rep = run_loop(data, P.geometry)
        assert rep.outliers.count == 0, (bench, rep.outliers.train, rep.outliers.heldout)


@pytest.mark.slow  # a loop of several seconds
def test_aliased_gains_are_reported_as_equivalent_explanations_with_the_calibration_that_separates_them():
    """+4 % gain on the intermediate transducer and +2.5 % on the load cell (issue's case): the force is
    nearly proportional to the three pressures together, so other transducers' gains explain the data
    as well. Unless the loop names the true set itself, the report lists it among the equivalent
    explanations (its gains 4 % and 2.5 % to within 0.5 %, its held-out error within 5 % of the loop's),
    and says that calibrating the transducers and the load cell would tell them apart."""
    effects = [Effect("pressure_sensor_i", (0.0, 0.04)), Effect("load_cell_gain", (0.025,))]
    train, _ = synthetic_campaign(P.geometry, P.identified, effects, seed=1)
    held, _ = synthetic_campaign(P.geometry, P.identified, effects, seed=101)
    rep = run_loop(train, P.geometry, heldout=held)
    named = {e.name for e in rep.final.effects}
    sets = [{e.name: e.values for e in q.effects} for q in rep.equivalents]
    truth = next((s for s in sets if set(s) == {"pressure_sensor_i", "load_cell_gain"}), None)
    assert named == {"pressure_sensor_i", "load_cell_gain"} or truth is not None, (named, sets)
    if truth is not None:
        assert abs(truth["pressure_sensor_i"][1] - 0.04) < 0.005 and abs(truth["load_cell_gain"][0] - 0.025) < 0.005
        q = next(q for q in rep.equivalents if {e.name for e in q.effects} == set(truth))
        assert "intermediate chamber's pressure transducer" in q.tell_apart
        assert q.heldout_rmse <= 1.05 * rep.heldout_after.rmse_inliers
    assert "cannot tell" in rep.conclusion and "calibration" in rep.conclusion
    assert rep.heldout_after.rmse < 1.3 * _floor(held, effects)


@pytest.mark.parametrize("scale, k_factor", [(1.0, 1.0), (1.8, 6.0), (0.6, 0.2)])
def test_the_baseline_is_never_worse_than_a_fit_from_any_corner_of_the_plausible_box(scale, k_factor):
    """The baseline (global_fit) against 24 independent local fits started from the corners of the box
    (k = 1, 7800 or 5e5 N/m; c_m = -+L_f/2; c_e, c_c = 0.001 or 1.2 rad), on the prototype and on two
    actuators far from it (1.8 x its size with 6 x its stiffness; 0.6 x, 0.2 x), whose default start is
    the prototype's values."""
    import itertools

    from bifac3_model.identification.static_loop import fit
    from bifac3_model.identification.static_loop.fit import global_fit

    G = P.geometry
    g = bm.Geometry(r_e=G.r_e * scale, r_i=G.r_i * scale, r_c=G.r_c * scale, L_fe=G.L_fe * scale,
                    L_fc=G.L_fc * scale)
    truth = bm.IdentifiedParameters(k=P.identified.k * k_factor, c_m=P.identified.c_m * scale, c_e=0.2, c_c=0.3)
    data, _ = synthetic_campaign(g, truth, seed=71)
    best = global_fit(data, g)
    corners = [fit(data, g, initial={"k": k, "c_m": s * g.L_f / 2, "c_e": ce, "c_c": cc}).rmse
               for k, s, ce, cc in itertools.product((1.0, 7800.0, 5e5), (-1, 1), (1e-3, 1.2), (1e-3, 1.2))]
    assert best.rmse <= min(corners) * (1 + 1e-6), (best.rmse, min(corners))
    for name, true in truth.as_dict().items():
        assert abs(best.value(name) - true) < 4 * best.error(name) + 1e-12, (name, best.value(name), true)
