"""The measured-data loop on synthetic test-bench data with undeclared effects and a held-out set."""

import numpy as np
import pytest
from numpy.testing import assert_allclose

import bifac3_model as bm
from bifac3_model.identification.static_loop import fit
from bifac3_model.identification.static_loop.diagnostics import residual_diagnostics
from bifac3_model.identification.static_loop.fit import fit_sequential
from bifac3_model.identification.static_loop.run import run_loop
from bifac3_model.identification.testbench import Noise, synthetic_campaign
from bifac3_model.model.effects import LIBRARY, Effect, augmented_force, stribeck_level

P = bm.PROTOTYPE
INJECTED = {
    "friction": (15.0,),
    "nonlinear_stiffness": (3e7,),
    "pressure_sensor_c": (3e3, 0.03),
    "pressure_sensor_i": (3e3, 0.03),
    "pressure_sensor_e": (3e3, 0.03),
    "load_cell_gain": (0.03,),
    "intermediate_axial_stiffness": (0.05,),
    "circumferential_stretch": (1.5e4,),
}
FROM_BENCH_PHYSICS = {"pressure_friction", "viscous_damping", "fibre_extensibility", "load_cell_lag", "load_cell_drift",
                      "stribeck_friction", "stiffness_drift"}
"""Found by the loop on campaigns whose imperfection the bench simulates itself (tests/model/test_loop_unseen.py;
the Stribeck friction and the stiffness drift on the independent bench's, tests/model/test_loop_bench_effects.py,
and at the end of this file on the synthetic bench swept as they need: levels repeated, several speeds)."""


def campaign(effects=(), seed=1, extra=None):
    data, _ = synthetic_campaign(P.geometry, P.identified, effects, seed=seed, extra_force=extra)
    return data


def noise_floor(hold, effects, extra=None):
    """RMSE of the true model (true parameters, true effects) on the held-out data."""
    truth = augmented_force(hold.L, hold.p_c, hold.p_i, hold.p_e, P.geometry, P.identified, effects,
                            direction=hold.direction(), measured=True, pressure_noise=hold.membrane_noise())
    if extra is not None:
        truth = truth + extra(hold.L, hold.p_c, hold.p_i, hold.p_e, hold.direction())
    return float(np.sqrt(np.mean((truth - hold.F) ** 2)))


def test_library_has_the_required_effects():
    assert set(INJECTED) | {"load_cell_offset"} | FROM_BENCH_PHYSICS == set(LIBRARY)
    for spec in LIBRARY.values():
        assert spec.description and len(spec.params) == len(spec.units) == len(spec.bounds)


LONG_LOOPS = {"pressure_sensor_c", "pressure_sensor_i", "pressure_sensor_e", "load_cell_gain", "circumferential_stretch",
              "intermediate_axial_stiffness"}
"""Effects whose loop takes seconds (the slow tier); friction and the stiffness stay in the fast one."""


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.slow) if n in LONG_LOOPS else n
                                  for n in sorted(INJECTED)])
def test_loop_finds_each_undeclared_effect(name):
    effects = [Effect(name, INJECTED[name])]
    train, hold = campaign(effects, seed=1), campaign(effects, seed=2)
    report = run_loop(train, P.geometry, heldout=hold)
    assert [a["name"] for a in report.added] == [name]
    assert report.physical_explanation
    fitted = next(e for e in report.final.effects if e.name == name)
    for pname, true, est in zip(fitted.param_names, INJECTED[name], fitted.values, strict=True):
        se = report.final.error(f"{name}.{pname}")
        assert abs(est - true) <= 3 * se, (pname, est, true, se)  # within the reported 3-sigma band
    floor = noise_floor(hold, effects)
    assert report.heldout_after.rmse <= 1.3 * floor
    assert report.heldout_before.rmse > report.heldout_after.rmse


def test_loop_adds_nothing_without_an_effect():
    train, hold = campaign(seed=1), campaign(seed=2)
    report = run_loop(train, P.geometry, heldout=hold)
    assert report.added == ()
    assert report.final is report.baseline
    for name, true in zip(("k", "c_m", "c_e", "c_c"), (7800.0, 0.005, np.radians(6.5), np.radians(13.0)), strict=True):
        assert abs(report.final.value(name) - true) <= 3 * report.final.error(name)
    assert "nothing was added" in report.conclusion


def test_effect_outside_the_library_is_not_claimed_as_physical():
    def ripple(L, p_c, p_i, p_e, direction):
        return 25.0 * np.sin(2 * np.pi * (L / P.geometry.L_f - 0.75) / 0.15)

    train, hold = campaign(seed=1, extra=ripple), campaign(seed=2, extra=ripple)
    report = run_loop(train, P.geometry, heldout=hold)
    assert not report.physical_explanation
    assert [a["name"] for a in report.added] == ["data_driven"]
    assert report.heldout_after.rmse < 0.8 * report.heldout_before.rmse
    assert "no physical explanation" in report.conclusion


def test_load_cell_offset_is_reported_as_indistinguishable():
    effects = [Effect("load_cell_offset", (40.0,))]
    report = run_loop(campaign(effects, 1), P.geometry, heldout=campaign(effects, 2))
    assert "load_cell_offset" not in [a["name"] for a in report.added]
    assert "cannot be told apart from c_m" in report.rejected["load_cell_offset"]


def test_fit_reports_uncertainty_and_correlation():
    f = fit(campaign(seed=3), P.geometry)
    assert f.success and f.correlation.shape == (4, 4)
    assert_allclose(np.diag(f.correlation), 1.0)
    assert np.all(f.stderr > 0)
    assert abs(f.value("k") - 7800) < 4 * f.error("k")


def test_fit_warns_when_parameters_are_not_identifiable():
    data = campaign(seed=3)
    only_exhausted = data.subset(data.modes() == "exhausted")
    f = fit(only_exhausted, P.geometry)
    assert any("c_e" in w for w in f.warnings) and any("c_c" in w for w in f.warnings)


def test_sequential_procedure_of_the_paper():
    data, _ = synthetic_campaign(P.geometry, P.identified, seed=4, noise=Noise(F=1.0, L=0.0, p=0.0))
    f = fit_sequential(data, P.geometry)
    assert_allclose(f.value("k"), 7800, rtol=0.01)
    assert_allclose(f.value("c_m"), 0.005, rtol=0.02)
    assert_allclose(f.value("c_e"), np.radians(6.5), rtol=0.02)
    # c_c is identified with c_e = 0, as the paper states: it absorbs the external correction
    assert f.value("c_c") > 0
    with pytest.raises(ValueError, match="exhausted"):
        fit_sequential(data.subset(data.modes() != "exhausted"), P.geometry)


def test_residual_diagnostics_see_hysteresis():
    data = campaign([Effect("friction", (15.0,))], seed=5)
    f = fit(data, P.geometry)
    d = residual_diagnostics(data, f.residuals, f.residuals + data.F)
    assert d.structure_left and d.tests["direction"]["p_value"] < 1e-10
    clean = campaign(seed=5)
    g = fit(clean, P.geometry)
    assert not residual_diagnostics(clean, g.residuals, g.residuals + clean.F).structure_left


def test_report_metrics_and_band():
    effects = [Effect("friction", (15.0,))]
    report = run_loop(campaign(effects, 1), P.geometry)  # internal held-out split
    assert report.heldout.n > 0 and report.train.n + report.heldout.n == 598
    for m in (report.train_before, report.train_after, report.heldout_before, report.heldout_after):
        assert m.rmse <= m.max_error and m.mae <= m.rmse and m.rmse_percent > 0
    assert report.band_after.shape == (report.heldout.n,) and np.all(report.band_after >= 0)


def _protocol_pair(effects, **protocol):
    train, _ = synthetic_campaign(P.geometry, P.identified, effects, seed=1, **protocol)
    hold, _ = synthetic_campaign(P.geometry, P.identified, effects, seed=2, **protocol)
    return run_loop(train, P.geometry, heldout=hold), hold


def _lib_floor(hold, effects):
    """noise_floor with the loop's velocity (the smoothed one of the series), as the rate effects take it."""
    truth = augmented_force(hold.L, hold.p_c, hold.p_i, hold.p_e, P.geometry, P.identified, effects,
                            velocity=hold.velocity(), t=hold.t, measured=True, pressure_noise=hold.membrane_noise())
    return float(np.sqrt(np.mean((truth - hold.F) ** 2)))


@pytest.mark.slow  # a campaign of 1 200 samples
def test_loop_finds_a_stiffness_drift_where_every_level_is_swept_twice():
    effects = [Effect("stiffness_drift", (1e-4,))]  # 1e-4 1/s: k 11 % stiffer at the end of the campaign
    report, hold = _protocol_pair(effects, speeds=(1e-3, 1e-3))
    assert [a["name"] for a in report.added] == ["stiffness_drift"], report.rejected
    assert abs(report.final.value("stiffness_drift.rate") - 1e-4) <= 3 * report.final.error("stiffness_drift.rate")
    assert abs(report.final.value("k") - 7800.0) <= 3 * report.final.error("k")
    assert report.heldout_after.rmse <= 1.3 * _lib_floor(hold, effects)


@pytest.mark.slow  # a campaign of 2 400 samples
def test_loop_finds_a_stribeck_curve_from_sweeps_around_its_speed():
    """F_c = 4 N, F_s = 12 N, v_s = 1 mm/s swept at 0.5 to 4 mm/s. On 23-sample sweeps the smoothed
    velocity of the sample at each end spans the reversal, so the friction fitted there is low by up to
    1 N at the slowest speed (15 % of dF_s: 4 standard errors); the curve is within 1 N at every speed."""
    effects = [Effect("stribeck_friction", (4.0, 8.0, 1e-3))]
    speeds = (0.5e-3, 1e-3, 2e-3, 4e-3)
    report, hold = _protocol_pair(effects, speeds=speeds)
    assert [a["name"] for a in report.added] == ["stribeck_friction"], report.rejected
    fitted = next(e for e in report.final.effects if e.name == "stribeck_friction").values
    for v in speeds:
        assert abs(stribeck_level(v, *fitted) - (4.0 + 8.0 * np.exp(-(v / 1e-3) ** 2))) < 1.0, (v, fitted)
    assert report.heldout_after.rmse <= 1.3 * _lib_floor(hold, effects)


def test_a_stiffness_drift_is_not_claimed_when_no_sweep_repeats():
    effects = [Effect("stiffness_drift", (1e-4,))]
    report = run_loop(campaign(effects, 1), P.geometry, heldout=campaign(effects, 2))
    assert "stiffness_drift" not in [a["name"] for a in report.added]
    assert "no sweep of these data repeats" in report.rejected["stiffness_drift"]
