"""The noise floor of the supply loop: the held-out error the true model would make on runs like the
recorded ones, and how slow that noise is (the inflation of a sum of squares that the loop's screens
allow for)."""

from __future__ import annotations

import numpy as np

from ...model.geometry import Geometry
from ..dataset import TransientDataset
from .fit import MAX_CORRELATION_LAG, SupplyRunsFit, _Problem

EXACT_SUBSTEPS = 16
"""Substeps per sample of the batch replay of the polished final fit and the report
(second order: about 1 Pa RMS from the adaptive replay where 4 substeps give 17 Pa)."""

FLOOR_DRAWS = 4
"""Replays with noise added to the supply readings from which :func:`noise_floor` estimates the
supply readings' share of it."""


def noise_statistics(data: TransientDataset, geometry: Geometry, fit: SupplyRunsFit, runs, noise: float,
                     seed: int = 0, substeps: int = EXACT_SUBSTEPS) -> tuple[float, float]:
    """(floor [Pa], inflation [-]) of the residuals the true model is expected to leave on runs like
    ``runs``: the pressure readings' white noise (``noise``) and the supply readings' noise carried
    into the chambers by a model driven by them.

    The carried part is measured: the runs are replayed with the recorded supply pressures and again,
    FLOOR_DRAWS times, with as much noise added to them (estimated from the records as for the
    chambers); the model's answer to that added noise has the statistics of its answer to the noise
    already in the records. Pass every run (training and held out): the carried noise is a slow,
    run-to-run random quantity (its RMS on one run varies by a factor 2 between noise draws), so a
    few runs estimate it poorly. (With a supply droop, which acts on filling flow only, the estimate
    is about 20 % low on the carried part: see EXPLAINED.)

    ``floor`` is the RMS of these residuals. ``inflation`` is their long-run variance (Bartlett
    weights up to the lag where their autocorrelation falls below 0.05) over their variance: the
    factor by which slow noise inflates a sum of squares that smooth regressors remove, and so a
    likelihood-ratio statistic computed as if the samples were independent (:func:`_screen`).
    ``substeps``: of the replays (the rounds use the loop's own; the final floor EXACT_SUBSTEPS)."""
    pb = _Problem(data, geometry, fit.supply, (), fit.supply_effects, (), runs, substeps)
    sigma = pb.supply_noise()
    recorded = pb.ps
    rng = np.random.default_rng(seed)
    noisy = [recorded + rng.normal(0.0, 1.0, recorded.shape) * sigma[None, :, None] for _ in range(FLOOR_DRAWS)]
    clean, *answers = pb.model(np.repeat(pb.v0[None], 1 + FLOOR_DRAWS, axis=0), np.stack([recorded, *noisy]))
    carried = np.stack([(a - clean) * pb.mask for a in answers])  # (D, R, 3, N), zero on the padding
    count = FLOOR_DRAWS * pb.n_residuals
    variance = float(np.sum(carried ** 2)) / count + noise ** 2
    long_run, lag = variance, 1
    bandwidth = min(MAX_CORRELATION_LAG, carried.shape[-1] - 1)
    covariances = []
    while lag <= bandwidth:
        pairs = FLOOR_DRAWS * 3 * float(np.sum(pb.mask[..., lag:] * pb.mask[..., :-lag]))
        c = float(np.sum(carried[..., lag:] * carried[..., :-lag])) / max(pairs, 1.0)
        if c / variance < 0.05:
            break
        covariances.append(c)
        lag += 1
    for k, c in enumerate(covariances, start=1):
        long_run += 2.0 * (1.0 - k / (len(covariances) + 1.0)) * c
    return float(np.sqrt(variance)), float(max(long_run / variance, 1.0))


def noise_floor(data: TransientDataset, geometry: Geometry, fit: SupplyRunsFit, runs, noise: float,
                seed: int = 0) -> float:
    """The RMS pressure error [Pa] the true model is expected to make on runs like ``runs``
    (:func:`noise_statistics`)."""
    return noise_statistics(data, geometry, fit, runs, noise, seed)[0]
