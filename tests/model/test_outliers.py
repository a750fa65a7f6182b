"""The outlier filter (bifac3_model.identification.static_loop.outliers) on series built for it: Gaussian noise, spikes, a
smooth misfit and a sharp but real feature."""

import numpy as np
from scipy import stats

from bifac3_model.identification.static_loop.outliers import GROSS, MEDIAN_DEVIATION, deviation, flag, threshold


def test_the_threshold_is_gross_or_the_bonferroni_quantile():
    assert threshold(600) == GROSS == 6.0
    n = 10**9  # 0.05 false flags among 1e9 Gaussian samples need 6.5 sigma
    assert threshold(n) == stats.norm.isf(0.05 / (2 * n)) > GROSS


def test_the_median_deviation_constant_is_that_of_gaussian_windows_of_seven():
    x = np.random.default_rng(0).normal(size=(400_000, 7))
    assert abs(np.std(x[:, 3] - np.median(x, axis=1)) - MEDIAN_DEVIATION) < 0.005


def test_noise_alone_is_never_flagged_and_its_deviation_is_in_noise_units():
    rng = np.random.default_rng(1)
    sweeps = np.repeat(np.arange(100), 200)
    for scale in (0.01, 1.0, 300.0):
        z = rng.normal(0, scale, sweeps.size)
        d = deviation(z, sweeps)
        assert not flag(z, sweeps).any()
        assert 0.9 < np.std(d) < 1.1  # the local noise is estimated, whatever its size


def test_spikes_over_a_smooth_misfit_are_flagged_and_only_they():
    """A misfit of 30 noise standard deviations varying smoothly along each sweep (what a missing
    effect gives) is not an outlier; 1 % spikes of 20 standard deviations on top of it are (20 series),
    but for spikes on the first or last sample of a sweep, which a window clipped to the sweep cannot
    tell from a sharp turn-around (a known limit)."""
    n_sweeps, per = 40, 150
    sweeps = np.repeat(np.arange(n_sweeps), per)
    u = np.tile(np.linspace(0, 1, per), n_sweeps)
    for seed in range(20):
        rng = np.random.default_rng(seed)
        z = 30 * np.sin(3 * u) * np.where(sweeps % 2, -1, 1) + rng.normal(0, 1, sweeps.size)
        inner = np.flatnonzero((np.arange(sweeps.size) % per != 0) & (np.arange(sweeps.size) % per != per - 1))
        spiked = np.sort(rng.choice(inner, size=sweeps.size // 100, replace=False))
        z[spiked] += 20 * rng.choice((-1.0, 1.0), size=spiked.size)
        assert np.array_equal(np.flatnonzero(flag(z, sweeps)), spiked), seed


def test_a_jump_between_sweeps_is_no_outlier():
    """The windows stop at the sweep's ends: a residual that jumps by 50 noise standard deviations from
    one sweep to the next (friction missing from the model) flags nothing."""
    rng = np.random.default_rng(3)
    sweeps = np.repeat(np.arange(20), 30)
    z = 50.0 * (sweeps % 2) + rng.normal(0, 1, sweeps.size)
    assert not flag(z, sweeps).any()
