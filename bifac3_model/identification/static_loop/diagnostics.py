"""Residual diagnostics: structure left against each variable, and the error metrics."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..._kernels.lazy import LazyModule
from ..dataset import Dataset, robust_scale

stats = LazyModule("scipy.stats")


@dataclass(frozen=True)
class Diagnostics:
    """Residual structure: per variable, a test statistic, its p-value and binned means.

    ``tests[name] = {"statistic", "p_value", "x", "mean", "count"}``; ``p_adjusted`` is the
    Bonferroni-corrected smallest p-value; ``structure_left`` when it is below ``alpha``.
    """

    tests: dict[str, dict]
    p_adjusted: float
    structure_left: bool
    alpha: float

    def structured(self) -> list[tuple[str, float]]:
        """(variable, Bonferroni-adjusted p) of every variable the residual still depends on, the
        strongest first."""
        m = len(self.tests)
        out = [(name, min(1.0, t["p_value"] * m)) for name, t in self.tests.items()]
        return sorted([(n, p) for n, p in out if p < self.alpha], key=lambda x: x[1])


def _anova(residuals: np.ndarray, groups: np.ndarray):
    labels = [g for g in np.unique(groups) if (groups == g).sum() >= 2]
    if len(labels) < 2:
        return 0.0, 1.0
    samples = [residuals[groups == g] for g in labels]
    if all(np.ptp(s) == 0 for s in samples):
        return 0.0, 1.0
    stat, p = stats.f_oneway(*samples)
    return float(stat), float(p) if np.isfinite(p) else 1.0


def _runs_test(residuals: np.ndarray):
    s = residuals > np.median(residuals)
    n1, n2 = int(s.sum()), int((~s).sum())
    if n1 == 0 or n2 == 0:
        return 0.0, 1.0
    runs = 1 + int(np.sum(s[1:] != s[:-1]))
    mean = 2 * n1 * n2 / (n1 + n2) + 1
    var = 2 * n1 * n2 * (2 * n1 * n2 - n1 - n2) / ((n1 + n2) ** 2 * (n1 + n2 - 1))
    z = (runs - mean) / np.sqrt(var) if var > 0 else 0.0
    return float(z), float(2 * stats.norm.sf(abs(z)))


def _grouped_test(r: np.ndarray, x: np.ndarray, group: np.ndarray) -> dict:
    stat, p = _anova(r, group)
    u = np.unique(group)
    return {"statistic": stat, "p_value": p, "x": [float(x[group == g].mean()) for g in u],
            "mean": [float(r[group == g].mean()) for g in u], "count": [int((group == g).sum()) for g in u]}


def residual_diagnostics(data: Dataset, residuals, fitted, *, alpha: float = 1e-3, bins: int = 8) -> Diagnostics:
    """Residual against L, p_c, p_i, p_e, fitted force, sample order, time, sweep speed, mode and
    direction of motion."""
    r = np.asarray(residuals, dtype=float)
    tests: dict[str, dict] = {}
    continuous = {"L": data.L, "fitted_force": np.asarray(fitted), "sample_order": np.arange(data.n, dtype=float),
                  "time": data.t}
    if several_speeds(data):
        continuous["speed"] = sweep_speed(data)
    for name, x in continuous.items():
        edges = np.unique(np.quantile(x, np.linspace(0, 1, bins + 1)))
        group = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, max(len(edges) - 2, 0))
        tests[name] = _grouped_test(r, x, group)
    # Pressures are regulated levels: group by the level of each sweep (its median), not by the noisy
    # reading, whose noise the residual shares through the model (errors in variables).
    sweeps = data.sweeps()
    for name in ("p_c", "p_i", "p_e"):
        p = getattr(data, name)
        ids, inverse = np.unique(sweeps, return_inverse=True)
        level = np.array([np.median(p[sweeps == s]) for s in ids])[inverse]
        group = np.round(level / 1e3).astype(int)
        tests[name] = _grouped_test(r, level, group)
    for name, labels in (("mode", data.modes()), ("direction", data.moving())):
        stat, p = _anova(r, np.asarray(labels))
        u = np.unique(labels)
        tests[name] = {"statistic": stat, "p_value": p, "x": [str(v) for v in u],
                       "mean": [float(r[labels == v].mean()) for v in u],
                       "count": [int((labels == v).sum()) for v in u]}
    z, p = _runs_test(r)
    tests["runs_in_order"] = {"statistic": z, "p_value": p, "x": [], "mean": [], "count": []}
    p_min = min(t["p_value"] for t in tests.values())
    p_adj = min(1.0, p_min * len(tests))
    return Diagnostics(tests, p_adj, p_adj < alpha, alpha)


def sweep_speed(data: Dataset) -> np.ndarray:
    """Plate speed of each sample's sweep [m/s]: the median |dL/dt| (the smoothed velocity) over its
    sweep. Cost: one sort."""
    v = np.abs(data.velocity())
    _, inverse, counts = np.unique(data.sweeps(), return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    ordered = v[np.lexsort((v, inverse))]
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    median = 0.5 * (ordered[starts + (counts - 1) // 2] + ordered[starts + counts // 2])
    return median[inverse]


def several_speeds(data: Dataset, spread: float = 0.05) -> bool:
    """Whether the campaign was swept at more than one speed (sweep speeds differ by more than
    ``spread`` of the fastest): rate effects (a lagging reading, viscous damping) are identifiable
    only then."""
    speed = sweep_speed(data)
    return bool(np.ptp(speed) > spread * max(float(speed.max()), 1e-12))


@dataclass(frozen=True)
class Metrics:
    """Errors of a model on a dataset [N], and relative to the measured force range [%]."""

    rmse: float
    mae: float
    max_error: float
    rmse_percent: float
    mae_percent: float
    max_percent: float
    n: int
    rmse_inliers: float
    """RMSE over the samples not flagged as outliers [N] (equal to ``rmse`` when none is)."""
    robust_scale: float
    """1.4826 x the median absolute deviation of the error [N]: its standard deviation, robust to outliers."""
    n_outliers: int = 0


def metrics(predicted, measured, force_range: float, outliers=None) -> Metrics:
    e = np.asarray(predicted) - np.asarray(measured)
    rmse, mae, mx = float(np.sqrt(np.mean(e**2))), float(np.mean(np.abs(e))), float(np.max(np.abs(e)))
    fr = max(force_range, 1e-12)
    out = np.zeros(e.size, dtype=bool) if outliers is None else np.asarray(outliers, dtype=bool)
    inliers = e[~out] if (~out).any() else e
    return Metrics(rmse, mae, mx, 100 * rmse / fr, 100 * mae / fr, 100 * mx / fr, int(e.size),
                   float(np.sqrt(np.mean(inliers**2))), robust_scale(e), int(out.sum()))
