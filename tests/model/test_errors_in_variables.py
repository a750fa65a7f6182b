"""Noise on the inputs (errors in variables): the sweep-neighbour mean behind eq. (9)'s |dp| in fits, the
noise-corrected |dp| per sample, the noise model's input variance, and the transducer trades among the
equivalent explanations."""

import sys

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

import bifac3_model as bm
from bifac3_model.identification.dataset import SweepNeighbours
from bifac3_model.identification.static_loop.equivalence import alternatives
from bifac3_model.identification.testbench import Noise, synthetic_campaign
from bifac3_model.model.effects import Effect
from bifac3_model.model.forces import noise_corrected_abs

P = bm.PROTOTYPE
loop_fit = sys.modules["bifac3_model.identification.static_loop.fit"]


def _others_by_hand(x, sweeps, m):
    """Mean of the m other samples of a window of m + 1 consecutive samples of the same sweep around each
    sample, shifted inside the sweep at its ends (the whole sweep when it is shorter)."""
    out = np.empty(len(x))
    for j in range(len(x)):
        same = [k for k in range(len(x)) if sweeps[k] == sweeps[j]]
        first, last = same[0], same[-1]
        lo = min(max(j - (m + 1) // 2, first), max(last + 1 - (m + 1), first))
        window = [k for k in range(lo, min(lo + m + 1, last + 1)) if k != j]
        out[j] = np.mean(x[window]) if window else x[j]
    return out


@pytest.mark.parametrize("m", [1, 4, 10])
def test_sweep_neighbours_mean_the_other_samples_of_the_sweep(m):
    rng = np.random.default_rng(m)
    sweeps = np.repeat([0, 1, 2, 3], [1, 3, 12, 25])
    x = rng.normal(size=sweeps.size)
    nb = SweepNeighbours.of(sweeps, m)
    assert_allclose(nb.mean_of_others(x), _others_by_hand(x, sweeps, m), rtol=0, atol=1e-12)
    sizes = np.bincount(sweeps)[sweeps]
    assert_array_equal(nb.count, np.minimum(sizes - 1, m))
    assert_allclose(nb.noise_of_mean(3.0), 3.0 / np.sqrt(np.maximum(np.minimum(sizes - 1, m), 1)))


def test_noise_corrected_abs_takes_one_noise_per_sample():
    x = np.array([-300.0, -10.0, 0.0, 40.0, 900.0])
    sigma = np.array([0.0, 50.0, 200.0, 100.0, 150.0])
    each = [noise_corrected_abs(np.array([v]), s)[0] for v, s in zip(x, sigma, strict=True)]
    assert_allclose(noise_corrected_abs(x, sigma), each, rtol=1e-15)
    assert noise_corrected_abs(x, sigma)[0] == 300.0  # no noise: |x|
    # the zero-mean property the correction exists for: x = 0 + noise of sigma averages to 0
    eps = np.random.default_rng(0).normal(0.0, 200.0, 400_000)
    assert abs(np.mean(noise_corrected_abs(eps, np.full(eps.size, 200.0)))) < 1.0  # mean |eps| is 160 Pa


def test_a_transducer_offset_under_pressure_noise_is_not_biased():
    """A +4 kPa offset of the central transducer under 600 Pa of pressure noise. Evaluated at each sample's
    own noisy dp, the |dp| of a membrane whose chambers sit at one pressure (compression modes) shares the
    noise of that sample's pressure-area term, and the offset comes out about 0.68 sigma_p (400 Pa) low. With
    |dp| at the mean of the sweep neighbours, five seeds' offsets lie within 3 reported standard errors of the
    truth each, and their mean within 3 standard errors of a mean."""
    template = loop_fit.Template((("pressure_sensor_c", ()),))
    z = []
    for seed in range(5):
        data, _ = synthetic_campaign(P.geometry, P.identified, [Effect("pressure_sensor_c", (4000.0, 0.0))],
                                     seed=300 + seed, noise=Noise(p=600.0))
        first = loop_fit.fit(data, P.geometry, template)
        weighted = data.with_sigma(loop_fit.noise_model(data, P.geometry, first))
        f = loop_fit.fit(weighted, P.geometry, template, initial=dict(zip(first.names, first.values, strict=True)),
                         noise=first.noise)
        z.append((f.value("pressure_sensor_c.offset") - 4000.0) / f.error("pressure_sensor_c.offset"))
    z = np.array(z)
    assert np.all(np.abs(z) < 3.0), z
    assert abs(z.mean()) < 3.0 / np.sqrt(z.size), z


def test_predictions_take_each_samples_own_pressure_difference():
    """The sweep-neighbour mean is a device of the fit: what the loop predicts on other data (and what
    POST /forces gives) is eq. (21) at each sample's own pressures."""
    data, _ = synthetic_campaign(P.geometry, P.identified, seed=5, noise=Noise(p=300.0))
    noise = data.membrane_noise()
    template = loop_fit.Template()
    theta = np.array(list(P.identified.as_dict().values()))
    plain = loop_fit._predict(template, theta, data, P.geometry, data.direction(), noise)
    expected = bm.identified_force(data.L, data.p_c, data.p_i, data.p_e, P.geometry, P.identified,
                                   pressure_noise=noise)
    assert_allclose(plain, expected, rtol=1e-14)
    smoothed = loop_fit._predict(template, theta, data, P.geometry, data.direction(), noise, data.neighbours())
    assert np.max(np.abs(smoothed - plain)) > 0.1  # the fit's version differs where |dp| is near its kink


def test_a_named_transducer_is_traded_for_one_or_both_others_with_the_load_cell():
    """A gain on one transducer is, within the noise, opposite gains on the other two and a load-cell
    gain, or a gain on one of them with the load cell: the equivalence search tries every such trade."""
    candidates = ["pressure_sensor_c", "pressure_sensor_i", "pressure_sensor_e", "load_cell_gain", "friction"]
    sets = {frozenset(a) for a in alternatives(["pressure_sensor_c", "friction"], candidates)}
    for trade in (["pressure_sensor_i"], ["pressure_sensor_e"], ["pressure_sensor_i", "pressure_sensor_e"]):
        assert frozenset(["friction", "load_cell_gain", *trade]) in sets
    assert frozenset(["pressure_sensor_c", "friction"]) not in sets  # the set itself is not an alternative


def test_a_fit_to_some_samples_of_a_series_is_the_fit_to_their_subset_without_memory():
    """``use`` leaves samples out of the fit but not out of the series: for a model without memory that is
    the fit to the subset, to the solver's tolerance."""
    data, _ = synthetic_campaign(P.geometry, P.identified, [Effect("friction", (6.0,))], seed=8)
    template = loop_fit.Template((("friction", ()),))
    keep = data.sweeps() != 5
    noise = data.membrane_noise()
    masked = loop_fit.fit(data, P.geometry, template, use=keep, noise=noise)
    subset = loop_fit.fit(data.subset(keep), P.geometry, template, noise=noise)
    assert_allclose(masked.values, subset.values, rtol=1e-6)
    assert masked.rmse == pytest.approx(subset.rmse, rel=1e-6)
    assert np.all(masked.residuals[~keep] == 0.0)


def test_a_lagging_reading_fitted_without_a_sweep_still_runs_along_the_whole_series():
    """A load cell lagging by 0.5 s, sweeps at 1 and 3 mm/s: cutting a fast sweep out of the series leaves a
    gap the lag runs across wrongly, and moves tau by many standard errors (the jackknife's errors of tau came
    out 60 times too wide); leaving it out of the fit only moves tau by less than one."""
    data, _ = synthetic_campaign(P.geometry, P.identified, seed=10, force_lag=0.5, speeds=(1e-3, 3e-3))
    template = loop_fit.Template((("load_cell_lag", ()),))
    full = loop_fit.fit(data, P.geometry, template, initial={"load_cell_lag.tau": 0.4})
    init = dict(zip(full.names, full.values, strict=True))
    keep = data.sweeps() != 35  # a 3 mm/s sweep
    masked = loop_fit.fit(data, P.geometry, template, initial=init, noise=full.noise, use=keep)
    cut = loop_fit.fit(data.subset(keep), P.geometry, template, initial=init, noise=full.noise)
    se = full.error("load_cell_lag.tau")
    assert abs(masked.value("load_cell_lag.tau") - full.value("load_cell_lag.tau")) < se
    assert abs(cut.value("load_cell_lag.tau") - full.value("load_cell_lag.tau")) > 3 * se
