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
    direction of motion; against time between repeats of the same sweep (:func:`time_between_repeats`,
    when sweeps repeat) and the interaction of direction and speed (:func:`direction_by_speed`, when
    the campaign has several speeds)."""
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
    for name, found in (("time_between_repeats", time_between_repeats(data, r)),
                        ("direction_x_speed", direction_by_speed(data, r, bins=bins))):
        if found is not None:
            tests[name] = found
    p_min = min(t["p_value"] for t in tests.values())
    p_adj = min(1.0, p_min * len(tests))
    return Diagnostics(tests, p_adj, p_adj < alpha, alpha)


def _conditions(data: Dataset, bins: int, *, direction: bool) -> np.ndarray:
    """Index of each sample's condition: its mode, pressure level, place along the stroke (``bins``
    quantile bins of L) and, with ``direction``, its sweep's direction of motion (the sign of the
    sweep's summed direction: a turning sample stays with its sweep). Samples of one condition differ
    only by when (and, without ``direction``, which way) they were taken."""
    edges = np.unique(np.quantile(data.L, np.linspace(0, 1, bins + 1)))
    place = np.clip(np.searchsorted(edges, data.L, side="right") - 1, 0, max(len(edges) - 2, 0))
    keys = [np.unique(data.modes(), return_inverse=True)[1].reshape(-1), data.levels(), place]
    if direction:
        _, at = np.unique(data.sweeps(), return_inverse=True)
        at = at.reshape(-1)
        keys.append(np.sign(np.bincount(at, data.moving()))[at].astype(int))
    return np.unique(np.column_stack(keys), axis=0, return_inverse=True)[1].reshape(-1)


def _within(x: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """``x`` less its mean over each sample's cell."""
    return x - (np.bincount(cells, x) / np.bincount(cells))[cells]


def _f_test(extra: float, df1: int, rss: float, df2: int) -> tuple[float, float]:
    if df1 <= 0 or df2 <= 0 or rss <= 0:
        return 0.0, 1.0
    F = (extra / df1) / (rss / df2)
    return float(F), float(stats.f.sf(F, df1, df2))


REPEAT_DEGREE = 3
"""Degree of the polynomial in L that a sweep's residual shares with its repeats (the model's misfit
along the stroke) in :func:`time_between_repeats`."""


def _repeats(data: Dataset) -> list[np.ndarray]:
    """The samples of each condition (mode, pressure level, the sweep's direction) swept more than once,
    by sweeps of REPEAT_DEGREE + 2 samples or more."""
    groups = _conditions(data, 1, direction=True)
    sweeps = data.sweeps()
    out = []
    for g in np.unique(groups):
        idx = np.flatnonzero(groups == g)
        ids, counts = np.unique(sweeps[idx], return_counts=True)
        full = ids[counts >= REPEAT_DEGREE + 2]
        if full.size > 1:
            out.append(idx[np.isin(sweeps[idx], full)])
    return out


def repeated_sweeps(data: Dataset) -> bool:
    """Whether some condition (mode, pressure level, direction) is swept more than once: a change in
    time is then identifiable apart from the order of the levels (:func:`time_between_repeats`)."""
    return bool(_repeats(data))


def time_between_repeats(data: Dataset, residuals) -> dict | None:
    """Whether the residual follows time between repeats of the same sweep: in each condition (mode,
    pressure level, direction) swept more than once, the residual against a polynomial in L shared by
    its sweeps (degree REPEAT_DEGREE: the model's misfit along the stroke), and an F test of that plus a
    slope of its level and of its slope in L against the sweep's mean time - a load cell's zero or a
    stiffness drifting. The residual's trend over the campaign's time then cannot be its trend with the
    conditions (levels swept in order), as it can be in the binned test against time. None when no
    condition repeats. ``x``: each repeated sweep's mean time [s]; ``mean``: its mean residual less
    the shared polynomial [N]."""
    r = np.asarray(residuals, dtype=float)
    repeats = _repeats(data)
    if not repeats:
        return None
    sweeps = data.sweeps()
    rss0 = rss1 = 0.0
    df1 = df2 = 0
    shown = []
    for idx in repeats:
        u = data.L[idx] - data.L[idx].mean()
        u = u / max(float(np.ptp(u)), 1e-12)
        ids, at = np.unique(sweeps[idx], return_inverse=True)
        at = at.reshape(-1)
        t_sweep = (np.bincount(at, data.t[idx]) / np.bincount(at))[at]
        x = (t_sweep - t_sweep.mean()) / max(float(np.ptp(t_sweep)), 1e-12)
        shared = np.vander(u, REPEAT_DEGREE + 1)
        e0, a, rank0 = _least_squares(shared, r[idx])
        e1, _, rank1 = _least_squares(np.column_stack([shared, x, x * u]), r[idx])
        rss0, rss1 = rss0 + a, rss1 + float(e1 @ e1)
        df1, df2 = df1 + rank1 - rank0, df2 + idx.size - rank1
        for j in range(ids.size):
            shown.append((float(t_sweep[at == j][0]), float(e0[at == j].mean()), int((at == j).sum())))
    F, p = _f_test(rss0 - rss1, df1, rss1, df2)
    shown.sort()
    return {"statistic": F, "p_value": p, "x": [a for a, _, _ in shown], "mean": [b for _, b, _ in shown],
            "count": [c for _, _, c in shown]}


def _least_squares(X: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, float, int]:
    """Residual of ``y`` on the columns of ``X``, its sum of squares and the rank of ``X``."""
    beta, *_ = np.linalg.lstsq(X, y, rcond=None)
    e = y - X @ beta
    return e, float(e @ e), int(np.linalg.matrix_rank(X))


def direction_by_speed(data: Dataset, residuals, *, bins: int = 8) -> dict | None:
    """Whether the residual's direction-dependent part (the hysteresis between extending and
    shortening) changes with the sweep speed: on the moving samples, within each condition (mode,
    pressure level, place along the stroke; its mean removed), an F test of direction x log(speed)
    over direction and log(speed) alone - the signature of a speed-dependent friction (Stribeck) or a
    rate effect (damping, a lagging reading), which a test of each variable alone does not isolate.
    None at one sweep speed. ``x``: the sweep speeds [m/s]; ``mean``: the mean of direction x residual
    at each [N] (minus half the hysteresis there, the conditions' means not removed: within a condition
    swept one way at one speed and back at another, only the sum of the two is seen)."""
    if not several_speeds(data):
        return None
    r = np.asarray(residuals, dtype=float)
    moving = data.moving()
    speed = sweep_speed(data)
    use = (moving != 0) & (speed > 0)
    if use.sum() < 10:
        return None
    d, log_v = moving[use], np.log(speed[use])
    log_v = log_v - log_v.mean()
    cells = _conditions(data.subset(use), bins, direction=False)
    y = _within(r[use], cells)
    alone = np.column_stack([_within(d, cells), _within(log_v, cells)])
    both = np.column_stack([alone, _within(d * log_v, cells)])
    _, rss0, rank0 = _least_squares(alone, y)
    _, rss1, rank1 = _least_squares(both, y)
    F, p = _f_test(rss0 - rss1, rank1 - rank0, rss1, y.size - np.unique(cells).size - rank1)
    group = np.round(np.log(speed[use]) / 0.05).astype(int)  # speeds within 5 % are one speed
    u = np.unique(group)
    return {"statistic": F, "p_value": p, "x": [float(np.median(speed[use][group == g])) for g in u],
            "mean": [float(np.mean((d * r[use])[group == g])) for g in u],
            "count": [int((group == g).sum()) for g in u]}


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
