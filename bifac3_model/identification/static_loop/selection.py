"""Tracing the residual to a missing effect: score tests of the candidates, grouped
cross-validation, the data-driven correction's terms."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..._kernels.lazy import LazyModule
from ...budget import check as check_budget
from ...model.effects import LIBRARY, data_driven_column, data_driven_terms
from ...model.geometry import Geometry
from ..dataset import Dataset, every_kth
from .fit import SEARCH_TOL, FitResult, Template, _predict, fit

stats = LazyModule("scipy.stats")

CV_SAMPLES = 2000
"""Samples the cross-validation works on at most (see :func:`cv_rmse`)."""

DISTINGUISHABLE = 0.03
"""A candidate parameter whose Jacobian column has less than this fraction outside the span of the
current parameters cannot be told apart from them."""


@dataclass(frozen=True)
class CandidateScore:
    """Evidence for one candidate effect against the current fit.

    lm_statistic, p_value (chi^2 score test, over the parameters that can be told apart), p_holm
    (corrected for the number of candidates), distinguishability (largest fraction of a candidate
    Jacobian column outside the span of the current parameters: below DISTINGUISHABLE the whole
    effect cannot be told apart), confused_with (the current parameter its least distinguishable
    parameter most resembles), cv_rmse (grouped
    cross-validated RMSE with the candidate added, when computed) [N].
    """

    name: str
    lm_statistic: float
    p_value: float
    p_holm: float
    distinguishability: float
    confused_with: str
    cv_rmse: float | None = None


def _candidate_jacobian(name: str, current: FitResult, data: Dataset, geometry: Geometry, direction) -> np.ndarray:
    """The candidate's Jacobian columns at its null (``EffectSpec.null``), one per size parameter: a
    shape parameter (one whose null is not zero, the Stribeck speed) is held at its null value."""
    template = current.template.with_effect(name)
    spec = LIBRARY[name]
    null = spec.null_values()
    x0 = np.concatenate([current.values, null])
    base = _predict(template, x0, data, geometry, direction, current.noise)
    cols = []
    for j, s in enumerate(spec.scales):
        if null[j] != 0:
            continue
        x = x0.copy()
        x[len(current.values) + j] = s * 1e-3
        cols.append((_predict(template, x, data, geometry, direction, current.noise) - base) / (s * 1e-3))
    return np.column_stack(cols)


def score_candidates(current: FitResult, data: Dataset, geometry: Geometry, names=None, *,
                     sigma=None) -> list[CandidateScore]:
    """Score test and distinguishability of each candidate against ``current`` (no refits).

    ``sigma`` - the standard deviation of each residual that the sensors' noise alone gives [N]
    (:func:`~.fit.noise_model` with the force noise from the data, ``force_noise``): the score
    statistic is then the explained sum of squares of the standardised residual, whose variance
    is 1 under the null whatever else the model misses. Without it the variance is the current
    misfit's (the mean squared residual), which a second missing effect inflates: on the campaign
    issue 31 reports, a +5 % transducer gain beside undeclared damping scored LM 1.1 (p = 0.57) that
    way, though a nested fit finds it at 60 standard errors.
    """
    names = [n for n in (names or LIBRARY) if n not in {e.name for e in current.effects}]
    direction = data.direction()
    w = np.ones(data.n) if sigma is None else 1.0 / np.asarray(sigma, dtype=float)
    r = current.residuals * w
    sigma2 = float(r @ r) / data.n if sigma is None else 1.0
    J = current.jacobian * w[:, None]
    Jb = J[:, np.linalg.norm(J, axis=0) > 0]
    Q, _ = np.linalg.qr(Jb / np.linalg.norm(Jb, axis=0))
    out = []
    for name in names:
        Jc = _candidate_jacobian(name, current, data, geometry, direction) * w[:, None]
        norms = np.linalg.norm(Jc, axis=0)
        if np.any(norms == 0):
            out.append(CandidateScore(name, 0.0, 1.0, 1.0, 0.0, "(no effect on these data)"))
            continue
        perp = Jc - Q @ (Q.T @ Jc)
        frac = np.linalg.norm(perp, axis=0) / norms
        # the parameters that add something the model cannot do already (an offset of p_i that the
        # offset of p_c stands for leaves its gain to be tested)
        new = frac > DISTINGUISHABLE
        lm, dof = 0.0, max(int(new.sum()), 1)
        if new.any():
            Qc, _ = np.linalg.qr(perp[:, new] / np.linalg.norm(perp[:, new], axis=0))
            lm = float((Qc.T @ r) @ (Qc.T @ r)) / sigma2
        p = float(stats.chi2.sf(lm, dof))
        worst = int(np.argmin(frac))
        col = Jc[:, worst]
        cos = [abs(col @ J[:, j]) / (norms[worst] * max(np.linalg.norm(J[:, j]), 1e-300))
               for j in range(J.shape[1])]
        out.append(CandidateScore(name, lm, p, p, float(frac.max()), current.names[int(np.argmax(cos))]))
    # Holm step-down correction
    order = np.argsort([s.p_value for s in out])
    m, running = len(out), 0.0
    adjusted = {}
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * out[i].p_value))
        adjusted[i] = running
    return [CandidateScore(s.name, s.lm_statistic, s.p_value, adjusted[i], s.distinguishability, s.confused_with)
            for i, s in enumerate(out)]


def _folds(groups: np.ndarray, k: int) -> list[np.ndarray]:
    u = np.unique(groups)
    k = min(k, u.size)
    return [np.isin(groups, u[j::k]) for j in range(k)]


def cv_rmse(data: Dataset, geometry: Geometry, template: Template, groups: np.ndarray, *, initial=None,
            k: int = 5, noise: tuple[float, float] | None = None) -> float:
    """Grouped cross-validated RMSE [N]: whole groups (sweeps) are held out in turn. Above twice
    CV_SAMPLES samples it is computed on every k-th sample (about CV_SAMPLES of them): it compares
    models, which that many samples do as well, at a cost that stops growing with the data."""
    keep = every_kth(data.n, CV_SAMPLES)
    data, groups = data.subset(keep), np.asarray(groups)[keep]
    errs = []
    direction = data.direction()
    noise = data.membrane_noise() if noise is None else noise
    for held in _folds(groups, k):
        check_budget()
        f = fit(data.subset(~held), geometry, template, initial=initial, noise=noise, tol=SEARCH_TOL)
        pred = _predict(template, f.values, data.subset(held), geometry, direction[held], noise)
        errs.append(pred - data.F[held])
    e = np.concatenate(errs)
    return float(np.sqrt(np.mean(e**2)))


def _select_data_driven(data: Dataset, geometry: Geometry, current: FitResult, groups, max_terms: int = 6):
    """Forward selection of generic terms on the current residual, by grouped CV of a linear fit."""
    direction = data.direction()
    cols = {t: _column(t, data, geometry, direction) for t in data_driven_terms()}
    cols = {t: c for t, c in cols.items() if np.ptp(c) > 0}
    y = -current.residuals  # what the correction must add
    folds = _folds(groups, 5)

    def cv(terms):
        if not terms:
            return float(np.sqrt(np.mean(y**2)))
        X = np.column_stack([cols[t] for t in terms])
        errs = []
        for held in folds:
            check_budget()
            beta, *_ = np.linalg.lstsq(X[~held], y[~held], rcond=None)
            errs.append(X[held] @ beta - y[held])
        return float(np.sqrt(np.mean(np.concatenate(errs) ** 2)))

    chosen, best = [], cv([])
    while len(chosen) < max_terms:
        trial = {t: cv(chosen + [t]) for t in cols if t not in chosen}
        if not trial:
            break
        t, v = min(trial.items(), key=lambda kv: kv[1])
        if v > best * 0.98:
            break
        chosen.append(t)
        best = v
    return tuple(chosen)


def _column(term, data, geometry, direction):
    return data_driven_column(term, data.L, data.pressures, direction, geometry.L_f)
