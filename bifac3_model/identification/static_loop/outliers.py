"""Gross errors in a campaign (a loose connector's spikes, a dropped sample): found by a robust fit,
flagged, and left out of the fits that follow.

The baseline model is fitted with Huber's loss on the residuals standardised by the noise model
(whose force noise comes from the robust scale of the residual, not from its mean square, which a few
spikes dominate). A sample is an outlier when its standardised residual stands out from its
neighbours in the sweep (:func:`flag`) by more than :func:`threshold` (6) times the local noise.
The flags are then confirmed against the final model, which may explain a sharp feature (a lagging
reading's turn-around) that the baseline could not (:func:`bifac3_model.identification.static_loop.run_loop`).
Everything
after (the noise model, the fits, the score tests, the cross-validation, the standard errors) runs on the
samples left; the report lists the flagged ones and gives the held-out errors on the inliers as well
as on all samples.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..._kernels.lazy import LazyModule
from ..dataset import sweep_median

ndimage = LazyModule("scipy.ndimage")
stats = LazyModule("scipy.stats")

HUBER_SCALE = 1.345
"""Huber's constant [standard deviations]: 95 % efficiency under Gaussian noise."""

GROSS = 6.0
"""A sample is a gross error when it is this many noise standard deviations off its neighbours:
Gaussian noise goes that far once in 5e8 samples, and still only once in 1e5 if the noise was
estimated 30 % low (4.6 sigma)."""


def threshold(n: int) -> float:
    """|deviation| / noise beyond which one of ``n`` samples is an outlier: GROSS, or the two-sided
    Gaussian quantile with 0.05 false flags per campaign when that is larger (beyond 1e8 samples)."""
    return max(GROSS, float(stats.norm.isf(0.05 / (2 * max(n, 1)))))


NEIGHBOURS = 3
"""A sample is compared with the median of itself and this many neighbours either side in its sweep."""


SCALE_WINDOW = 61
"""Samples over which the local noise of the residual is estimated."""

MEDIAN_DEVIATION = 0.961
"""Standard deviation of a sample's deviation from the median of 2 NEIGHBOURS + 1 independent
Gaussian samples of unit variance (0.9608, from 2e6 windows of 7); the noise of the residual itself is
estimated locally from its successive differences, which a smooth misfit and a few spikes do not
move, and which follow the noise where it changes along the sweep (steep near L_f)."""


def flag(z, sweeps) -> np.ndarray:
    """Outliers among standardised residuals ``z`` of a time series (see :func:`deviation`)."""
    d = deviation(z, sweeps)
    return np.abs(d) > threshold(d.size)


def deviation(z, sweeps) -> np.ndarray:
    """How far each standardised residual ``z`` of a time series stands out from its neighbours in
    the same sweep (a Hampel filter): its deviation from the median of the 2 NEIGHBOURS + 1 samples
    around it, in units of what noise alone gives there; an outlier beyond :func:`threshold`. A
    spike of a loose connector is isolated and stands out; a missing effect changes the residual
    smoothly along the sweep and does not - so what the model lacks is never taken for gross errors."""
    z = np.asarray(z, dtype=float)
    sweeps = np.asarray(sweeps)
    n = z.size
    if n < 3:
        return np.zeros(n)
    # at a sweep's ends the window is clipped to the sweep (repeating its end samples): a window
    # shifted inside would take the sharp turn-around of a lagging reading for an outlier
    d = z - sweep_median(z, sweeps, NEIGHBOURS)
    # the noise around each sample: the median |successive difference| of the residual over the
    # SCALE_WINDOW samples around it (median: a spike moves it by one rank)
    step = np.abs(np.diff(z))
    step = np.r_[step[0], 0.5 * (step[1:] + step[:-1]), step[-1]]
    local = ndimage.median_filter(step, size=min(SCALE_WINDOW, n), mode="mirror")
    scale = MEDIAN_DEVIATION * local / (0.6745 * np.sqrt(2.0))
    floor = 1e-6 * max(float(np.median(local)), 1e-300)
    return d / np.maximum(scale, floor)


def criterion(threshold_: float) -> str:
    """The outlier criterion in words, for the reports."""
    return f"standing out from their neighbours in the sweep by more than {threshold_:.2g} noise standard deviations"


@dataclass(frozen=True)
class Outliers:
    """What the loop flagged.

    threshold : |deviation| beyond which a sample is an outlier [local noise standard deviations].
    train, heldout : indices of the flagged samples in the datasets given to the loop (0-based, in
        time order; with no separate held-out dataset both index the one campaign).
    t, deviation, flagged : time [s], deviation from the neighbours (:func:`deviation`, of the robust
        baseline fit's residual), and the flag, of every training sample (for the plot).
    """

    threshold: float
    train: np.ndarray
    heldout: np.ndarray
    t: np.ndarray
    deviation: np.ndarray
    flagged: np.ndarray

    @property
    def count(self) -> int:
        return int(self.train.size + self.heldout.size)
