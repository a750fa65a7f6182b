"""The measured-data loop: fit, residual diagnostics, trace to a missing effect, add it, report.

1. :func:`fit` - bounded nonlinear least squares (``scipy.optimize.least_squares``, trust-region
   reflective, ``x_scale``) of the identified parameters (k, c_m, c_e, c_c) and of any effects,
   with standard errors from the Jacobian at the solution, the parameter correlation, and
   warnings where a parameter is not identifiable. :func:`fit_sequential` is the paper's own
   procedure (section 6).
2. :func:`residual_diagnostics` - the residual against L, each pressure, the fitted force, sample
   order, mode and direction, with a one-way analysis of variance per variable (binned for the
   continuous ones) and a runs test in sample order; Bonferroni-corrected.
3. :func:`score_candidates` - each named effect scored by a Lagrange-multiplier (score) test on
   the linearised fit (LM = r' P r / sigma^2 ~ chi^2(q), P the projection on the candidate's
   Jacobian columns orthogonalised against the current parameters), Holm-corrected for testing
   many candidates, and by grouped cross-validation (whole sweeps held out). A candidate whose
   Jacobian lies (almost) in the span of the current parameters cannot be told apart from them.
4. :func:`run_loop` - add the best justified effect, refit everything jointly, repeat while
   held-out error improves. A named effect is claimed only if it achieves most of what a generic
   data-driven correction achieves; otherwise that generic correction, clearly labelled, is used
   and the report says that no physical explanation was found.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import stats
from scipy.optimize import least_squares

from .budget import check as check_budget
from .dataset import Dataset
from .effects import DATA_DRIVEN, LIBRARY, Effect, augmented_force, data_driven_terms
from .errors import InvalidInputError, ModelDomainError
from .forces import IdentifiedParameters
from .geometry import Geometry

BASE = ("k", "c_m", "c_e", "c_c")
_BASE_SCALE = (1e3, 1e-3, 0.05, 0.05)


def _base_bounds(geometry: Geometry):
    return ((0.0, 1e6), (-0.5 * geometry.L_f, 0.5 * geometry.L_f), (1e-3, 1.2), (1e-3, 1.2))


@dataclass(frozen=True)
class Template:
    """The structure of a model: which effects, and for the data-driven one which terms."""

    effects: tuple[tuple[str, tuple[str, ...]], ...] = ()

    def names(self) -> list[str]:
        out = list(BASE)
        for name, terms in self.effects:
            pnames = terms if name == DATA_DRIVEN else LIBRARY[name].params
            out += [f"{name}.{p}" for p in pnames]
        return out

    def with_effect(self, name: str, terms: tuple[str, ...] = ()) -> Template:
        return Template(self.effects + ((name, terms),))

    def scales_bounds(self, geometry: Geometry):
        scales, bounds = list(_BASE_SCALE), list(_base_bounds(geometry))
        for name, terms in self.effects:
            if name == DATA_DRIVEN:
                scales += [10.0] * len(terms)
                bounds += [(-1e6, 1e6)] * len(terms)
            else:
                scales += list(LIBRARY[name].scales)
                bounds += list(LIBRARY[name].bounds)
        return np.array(scales), np.array(bounds).T

    def build(self, theta) -> tuple[IdentifiedParameters, tuple[Effect, ...]]:
        theta = np.asarray(theta, dtype=float)
        params = IdentifiedParameters(*theta[:4])
        effects, j = [], 4
        for name, terms in self.effects:
            q = len(terms) if name == DATA_DRIVEN else len(LIBRARY[name].params)
            effects.append(Effect(name, tuple(theta[j:j + q]), terms))
            j += q
        return params, tuple(effects)


def _predict(template: Template, theta, data: Dataset, geometry: Geometry, direction, noise) -> np.ndarray:
    """What the bench reads according to the model, at the measured (noisy) inputs.

    ``noise`` - the membranes' pressure-difference noise (Dataset.membrane_noise) [Pa].
    """
    params, effects = template.build(theta)
    return augmented_force(data.L, data.p_c, data.p_i, data.p_e, geometry, params, effects,
                           direction=direction, measured=True, pressure_noise=noise)


@dataclass(frozen=True)
class FitResult:
    """Result of :func:`fit`.

    Attributes
    ----------
    params : identified parameters.  effects : fitted effects.
    names, values, stderr : every fitted parameter (SI) and its standard error.
    correlation : parameter correlation matrix (order of ``names``).
    covariance : parameter covariance (order of ``names``).
    residuals : model - measured [N].  rmse [N].
    warnings : identifiability warnings, in words.
    success, message : from the solver.
    """

    template: Template
    params: IdentifiedParameters
    effects: tuple[Effect, ...]
    names: tuple[str, ...]
    values: np.ndarray
    stderr: np.ndarray
    correlation: np.ndarray
    covariance: np.ndarray
    jacobian: np.ndarray
    residuals: np.ndarray
    rmse: float
    warnings: tuple[str, ...]
    success: bool
    message: str
    noise: tuple[float, float] = (0.0, 0.0)

    def value(self, name: str) -> float:
        return float(self.values[self.names.index(name)])

    def error(self, name: str) -> float:
        return float(self.stderr[self.names.index(name)])


def _covariance(J: np.ndarray, residuals: np.ndarray, n_params: int):
    n = residuals.size
    dof = max(n - n_params, 1)
    sigma2 = float(residuals @ residuals) / dof
    scale = np.linalg.norm(J, axis=0)
    scale[scale == 0] = 1.0
    U, s, Vt = np.linalg.svd(J / scale, full_matrices=False)
    cond = s[0] / s[-1] if s[-1] > 0 else np.inf
    keep = s > s[0] * 1e-12
    inv = (Vt[keep].T / s[keep] ** 2) @ Vt[keep]
    cov = sigma2 * inv / np.outer(scale, scale)
    return cov, cond


def check_lengths(data: Dataset, geometry: Geometry, name: str = "data") -> None:
    """Raise :class:`ModelDomainError` naming the first sample whose plate distance lies outside the
    model (L <= 0 or L > L_f): a fit to it would compare the data with no model at all."""
    bad = (data.L <= 0) | (data.L > geometry.L_f)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise ModelDomainError("L", f"of {name} sample {k + 1} = {float(data.L[k]) * 1e3:.6g} mm lies outside the "
                               f"model (0 < L <= L_f = {geometry.L_f * 1e3:.6g} mm); {int(bad.sum())} samples do")


def fit(data: Dataset, geometry: Geometry, template: Template = Template(), *, initial=None,
        fixed: dict[str, float] | None = None, noise: tuple[float, float] | None = None,
        multistart: bool = False) -> FitResult:
    """Fit ``template``'s parameters to ``data`` by bounded nonlinear least squares.

    ``initial`` - starting values by name (defaults: the prototype's values, effects at zero);
    ``fixed`` - parameters held at a value (they get no standard error);
    ``noise`` - pressure-difference noise [Pa], estimated from ``data`` when not given;
    ``multistart`` - also start each effect parameter left at zero from -3, -1, +1 and +3 times its
    typical scale, and keep the best fit: |dp| in eq. (9) makes the least-squares surface kinked
    where a pressure difference is near zero, with local minima on either side.
    """
    check_lengths(data, geometry)
    if multistart:
        names = template.names()
        scales, _ = template.scales_bounds(geometry)
        base_init = dict(initial or {})
        starts = [base_init]
        for j, n in enumerate(names[4:], start=4):
            if n not in base_init or base_init[n] == 0:
                starts += [base_init | {n: m * scales[j]} for m in (-3, -1, 1, 3)]
        fits = [fit(data, geometry, template, initial=s0, fixed=fixed, noise=noise) for s0 in starts]
        return min(fits, key=lambda f: f.rmse)
    noise = data.membrane_noise() if noise is None else noise
    names = template.names()
    scales, (lower, upper) = template.scales_bounds(geometry)
    start = {"k": 7800.0, "c_m": 0.005, "c_e": np.radians(6.5), "c_c": np.radians(13.0)}
    x0 = np.array([start.get(n, 0.0) for n in names])
    for n, v in (initial or {}).items():
        if n in names:
            x0[names.index(n)] = v
    fixed = dict(fixed or {})
    unknown = set(fixed) - set(names)
    if unknown:
        raise InvalidInputError("fixed", f"names parameters not in the model: {sorted(unknown)}")
    free = np.array([n not in fixed for n in names])
    for n, v in fixed.items():
        x0[names.index(n)] = v
    x0 = np.clip(x0, lower + 1e-12 * np.abs(lower), upper)
    direction = data.direction()
    w = 1.0 / data.F_sigma if data.F_sigma is not None else np.ones(data.n)

    def full(z):
        x = x0.copy()
        x[free] = z
        return x

    def residuals(z):
        check_budget()
        try:
            return (_predict(template, full(z), data, geometry, direction, noise) - data.F) * w
        except ModelDomainError:
            return np.full(data.n, 1e9)

    sol = least_squares(residuals, x0[free], bounds=(lower[free], upper[free]), x_scale=scales[free],
                        method="trf", xtol=1e-10, ftol=1e-10, gtol=1e-10, max_nfev=500)
    x = full(sol.x)
    J = sol.jac if sol.jac.ndim == 2 else np.atleast_2d(sol.jac)
    cov_free, cond = _covariance(J, sol.fun, int(free.sum()))
    r = sol.fun / w  # back to newtons
    J = J / w[:, None]
    cov = np.zeros((len(names), len(names)))
    cov[np.ix_(free, free)] = cov_free
    se = np.sqrt(np.clip(np.diag(cov), 0, None))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(se, se)
    corr[~np.isfinite(corr)] = 0.0
    np.fill_diagonal(corr, 1.0)
    warnings = _identifiability_warnings(names, x, se, corr, free, lower, upper, cond)
    params, effects = template.build(x)
    full_J = np.zeros((data.n, len(names)))
    full_J[:, free] = J
    return FitResult(template, params, effects, tuple(names), x, se, corr, cov, full_J, r,
                     float(np.sqrt(np.mean(r**2))), tuple(warnings), bool(sol.success), str(sol.message), noise)


def _identifiability_warnings(names, x, se, corr, free, lower, upper, cond) -> list[str]:
    out = []
    idx = np.flatnonzero(free)
    for a in range(len(idx)):
        for b in range(a + 1, len(idx)):
            i, j = idx[a], idx[b]
            if abs(corr[i, j]) > 0.995:
                out.append(f"{names[i]} and {names[j]} cannot be separated by these data "
                           f"(correlation {corr[i, j]:+.4f}); their individual values are not reliable")
    for i in idx:
        if se[i] > 0 and (abs(x[i]) < 2 * se[i] or se[i] > 0.1 * (upper[i] - lower[i])):
            out.append(f"{names[i]} is not determined by these data: {x[i]:.4g} +- {se[i]:.2g} (one standard error)")
        if np.isclose(x[i], lower[i], rtol=1e-9, atol=1e-15) or np.isclose(x[i], upper[i], rtol=1e-9, atol=1e-15):
            out.append(f"{names[i]} sits at its bound ({x[i]:.4g}): the data push it beyond the plausible range")
    if cond > 1e10:
        out.append(f"the fit is ill-conditioned (condition number {cond:.2g}): some parameter combination is "
                   "not identifiable from these data")
    return out


def noise_model(data: Dataset, geometry: Geometry, result: FitResult) -> np.ndarray:
    """Standard deviation of each force residual [N] from the sensor noise (effective variance).

    sigma_i^2 = sigma_F^2 + (dF/dL sigma_L)^2 + sum_k (dF/dp_k sigma_pk)^2: noise on L and on the
    pressures reaches the residual through the local slopes of the model, which are steep near
    L_f. sigma_L and sigma_p are estimated from the data (Dataset.length_noise, pressure_noise);
    sigma_F is what remains of the residual variance. Weighting by 1/sigma_i makes the least-squares
    estimates efficient and their standard errors honest on such heteroscedastic data.
    """
    direction = data.direction()
    x = result.values
    base = _predict(result.template, x, data, geometry, direction, result.noise)
    sig_p = data.pressure_noise()
    var_in = np.zeros(data.n)
    h_L = 1e-6 * geometry.L_f
    fields = {"L": (data.L, data.length_noise(), h_L)}
    fields |= {n: (getattr(data, n), s, 10.0) for n, s in zip(("p_c", "p_i", "p_e"), sig_p, strict=True)}
    for name, (values, sigma, h) in fields.items():
        if sigma <= 0:
            continue
        shifted = data.replace_arrays(**{name: np.minimum(values + h, geometry.L_f) if name == "L" else values + h})
        slope = (_predict(result.template, x, shifted, geometry, direction, result.noise) - base) / (
            shifted.L - data.L if name == "L" else h)
        var_in += (np.nan_to_num(slope) * sigma) ** 2
    r2 = result.residuals**2
    var_F = max(float(np.mean(r2 - var_in)), (1e-4 * max(np.ptp(data.F), 1.0)) ** 2)
    return np.sqrt(var_F + var_in)


def with_jackknife_errors(result: FitResult, data: Dataset, geometry: Geometry, groups: np.ndarray) -> FitResult:
    """Standard errors as the larger of the linearised and the delete-one-group jackknife estimate.

    The linearised errors assume a smooth least-squares surface; |dp| in eq. (9) makes it kinked
    where a pressure difference is near zero (two chambers at one regulated pressure), and there
    the linearisation is optimistic. The jackknife refits the model with each sweep left out in
    turn. The covariance is rescaled to the new errors (correlations kept).
    """
    from dataclasses import replace

    u = np.unique(groups)
    if u.size < 3:
        return result
    init = dict(zip(result.names, result.values, strict=True))
    est = np.array([fit(data.subset(groups != g), geometry, result.template, initial=init,
                        noise=result.noise).values for g in u])
    G = u.size
    se_jack = np.sqrt((G - 1) / G * ((est - est.mean(axis=0)) ** 2).sum(axis=0))
    se = np.maximum(result.stderr, se_jack)
    ratio = np.divide(se, result.stderr, out=np.ones_like(se), where=result.stderr > 0)
    cov = result.covariance * np.outer(ratio, ratio)
    x = result.values
    _, (lower, upper) = result.template.scales_bounds(geometry)
    free = result.stderr > 0
    warnings = _identifiability_warnings(list(result.names), x, se, result.correlation, free, lower, upper, 0.0)
    return replace(result, stderr=se, covariance=cov, warnings=tuple(dict.fromkeys(result.warnings + tuple(warnings))))


def fit_sequential(data: Dataset, geometry: Geometry) -> FitResult:
    """The paper's sequential identification (section 6).

    k and c_m from the exhausted actuator (a straight line F = k (L - L_f + c_m)); then c_e from
    compression B (the central membrane carries no load there); then c_c from tension with c_e = 0,
    as the paper states. Each step is a bounded least-squares fit on its own subset; the standard
    errors are those of the final joint linearisation at the sequential estimate.
    """
    check_lengths(data, geometry)
    modes = data.modes()
    need = {"exhausted": "k and c_m", "compression_b": "c_e", "tension": "c_c"}
    for mode, what in need.items():
        if not (modes == mode).sum() >= 3:
            raise InvalidInputError("data", f"has no {mode.replace('_', ' ')} samples: the sequential procedure "
                                    f"identifies {what} from them")
    ex = data.subset(modes == "exhausted")
    A = np.column_stack([ex.L, np.ones(ex.n)])
    (k, b), *_ = np.linalg.lstsq(A, ex.F, rcond=None)
    k = max(k, 0.0)
    c_m = b / k + geometry.L_f if k > 0 else 0.0
    noise = data.membrane_noise()
    c_e = fit(data.subset(modes == "compression_b"), geometry, fixed={"k": k, "c_m": c_m, "c_c": 0.1},
              noise=noise).value("c_e")
    c_c = fit(data.subset(modes == "tension"), geometry, fixed={"k": k, "c_m": c_m, "c_e": 1e-3},
              noise=noise).value("c_c")
    return _linearised(data, geometry, np.array([k, c_m, c_e, c_c]))


def _linearised(data: Dataset, geometry: Geometry, x: np.ndarray) -> FitResult:
    """A FitResult at given base parameters, with the Jacobian-based uncertainty there."""
    template = Template()
    direction = data.direction()
    noise = data.membrane_noise()
    r = _predict(template, x, data, geometry, direction, noise) - data.F
    scales, (lower, upper) = template.scales_bounds(geometry)
    J = np.empty((data.n, 4))
    for j in range(4):
        h = scales[j] * 1e-6
        xp, xm = x.copy(), x.copy()
        xp[j] += h
        xm[j] -= h
        J[:, j] = (_predict(template, xp, data, geometry, direction, noise)
                   - _predict(template, xm, data, geometry, direction, noise)) / (2 * h)
    cov, cond = _covariance(J, r, 4)
    se = np.sqrt(np.clip(np.diag(cov), 0, None))
    corr = cov / np.outer(se, se)
    free = np.ones(4, dtype=bool)
    warnings = _identifiability_warnings(list(BASE), x, se, corr, free, lower, upper, cond)
    params, effects = template.build(x)
    return FitResult(template, params, effects, BASE, x, se, corr, cov, J, r, float(np.sqrt(np.mean(r**2))),
                     tuple(warnings), True, "sequential identification (paper, section 6)", noise)


# --- residual diagnostics -------------------------------------------------------------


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
    """Residual against L, p_c, p_i, p_e, fitted force, sample order, mode and direction."""
    r = np.asarray(residuals, dtype=float)
    tests: dict[str, dict] = {}
    continuous = {"L": data.L, "fitted_force": np.asarray(fitted), "sample_order": np.arange(data.n, dtype=float)}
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
    for name, labels in (("mode", data.modes()), ("direction", data.direction())):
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


# --- candidates -----------------------------------------------------------------------


@dataclass(frozen=True)
class CandidateScore:
    """Evidence for one candidate effect against the current fit.

    lm_statistic, p_value (chi^2 score test), p_holm (corrected for the number of candidates),
    distinguishability (smallest fraction of a candidate Jacobian column outside the span of the
    current parameters), confused_with (the current parameter it most resembles), cv_rmse (grouped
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
    template = current.template.with_effect(name)
    spec = LIBRARY[name]
    x0 = np.concatenate([current.values, np.zeros(len(spec.params))])
    base = _predict(template, x0, data, geometry, direction, current.noise)
    cols = []
    for j, s in enumerate(spec.scales):
        x = x0.copy()
        x[len(current.values) + j] = s * 1e-3
        cols.append((_predict(template, x, data, geometry, direction, current.noise) - base) / (s * 1e-3))
    return np.column_stack(cols)


def score_candidates(current: FitResult, data: Dataset, geometry: Geometry, names=None) -> list[CandidateScore]:
    """Score test and distinguishability of each candidate against ``current`` (no refits)."""
    names = [n for n in (names or LIBRARY) if n not in {e.name for e in current.effects}]
    direction = data.direction()
    r = current.residuals
    sigma2 = float(r @ r) / data.n
    Jb = current.jacobian[:, np.linalg.norm(current.jacobian, axis=0) > 0]
    Q, _ = np.linalg.qr(Jb / np.linalg.norm(Jb, axis=0))
    out = []
    for name in names:
        Jc = _candidate_jacobian(name, current, data, geometry, direction)
        norms = np.linalg.norm(Jc, axis=0)
        if np.any(norms == 0):
            out.append(CandidateScore(name, 0.0, 1.0, 1.0, 0.0, "(no effect on these data)"))
            continue
        perp = Jc - Q @ (Q.T @ Jc)
        frac = np.linalg.norm(perp, axis=0) / norms
        Qc, _ = np.linalg.qr(perp / np.maximum(np.linalg.norm(perp, axis=0), 1e-300))
        lm = float((Qc.T @ r) @ (Qc.T @ r)) / sigma2 if frac.min() > 1e-6 else 0.0
        p = float(stats.chi2.sf(lm, Jc.shape[1]))
        col = Jc[:, int(np.argmin(frac))]
        cos = [abs(col @ current.jacobian[:, j]) / (norms.min() * max(np.linalg.norm(current.jacobian[:, j]), 1e-300))
               for j in range(current.jacobian.shape[1])]
        out.append(CandidateScore(name, lm, p, p, float(frac.min()), current.names[int(np.argmax(cos))]))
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
    """Grouped cross-validated RMSE [N]: whole groups (sweeps) are held out in turn."""
    errs = []
    direction = data.direction()
    noise = data.membrane_noise() if noise is None else noise
    for held in _folds(groups, k):
        check_budget()
        f = fit(data.subset(~held), geometry, template, initial=initial, noise=noise)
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
    from .effects import _data_driven_column

    return _data_driven_column(term, data.L, data.pressures, direction, geometry.L_f)


# --- the loop -------------------------------------------------------------------------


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


def metrics(predicted, measured, force_range: float) -> Metrics:
    e = np.asarray(predicted) - np.asarray(measured)
    rmse, mae, mx = float(np.sqrt(np.mean(e**2))), float(np.mean(np.abs(e))), float(np.max(np.abs(e)))
    fr = max(force_range, 1e-12)
    return Metrics(rmse, mae, mx, 100 * rmse / fr, 100 * mae / fr, 100 * mx / fr, int(e.size))


@dataclass(frozen=True)
class StepRecord:
    """One round of the loop: the candidates' evidence and what was decided."""

    scores: tuple[CandidateScore, ...]
    cv_rmse_current: float
    cv_rmse_data_driven: float | None
    data_driven_terms: tuple[str, ...]
    added: str | None
    reason: str


@dataclass(frozen=True)
class LoopReport:
    """Everything the loop found (see module notes).

    baseline, final : fits on the training data.  train_*/heldout_* : error metrics.
    added : the effects added, in order, with their evidence; rejected : name -> reason.
    steps : the rounds.  diagnostics_before/after : residual structure.
    band_before/after : 95 % prediction half-width from parameter uncertainty, on the held-out
    samples [N].  physical_explanation : False when only the data-driven correction was added.
    """

    geometry: Geometry
    train: Dataset
    heldout: Dataset
    baseline: FitResult
    final: FitResult
    train_before: Metrics
    train_after: Metrics
    heldout_before: Metrics
    heldout_after: Metrics
    added: tuple[dict, ...]
    rejected: dict[str, str]
    steps: tuple[StepRecord, ...]
    diagnostics_before: Diagnostics
    diagnostics_after: Diagnostics
    band_before: np.ndarray
    band_after: np.ndarray
    physical_explanation: bool
    conclusion: str = field(default="")

    def predict(self, which: str, data: Dataset) -> np.ndarray:
        f = self.final if which == "final" else self.baseline
        return _predict(f.template, f.values, data, self.geometry, data.direction(), f.noise)


def prediction_band(result: FitResult, data: Dataset, geometry: Geometry, level: float = 0.95) -> np.ndarray:
    """Half-width of the ``level`` band that the parameter uncertainty gives on ``data`` [N]."""
    direction = data.direction()
    x0 = result.values
    scales, _ = result.template.scales_bounds(geometry)
    base = _predict(result.template, x0, data, geometry, direction, result.noise)
    G = np.zeros((data.n, x0.size))
    for j in range(x0.size):
        check_budget()
        if result.stderr[j] == 0:
            continue
        h = max(result.stderr[j], scales[j] * 1e-6) * 1e-2
        x = x0.copy()
        x[j] += h
        G[:, j] = (_predict(result.template, x, data, geometry, direction, result.noise) - base) / h
    var = np.einsum("ij,jk,ik->i", G, result.covariance, G)
    return stats.norm.ppf(0.5 + level / 2) * np.sqrt(np.clip(var, 0, None))


def split_heldout(data: Dataset, every: int = 4) -> np.ndarray:
    """Held-out mask: every ``every``-th pair of consecutive sweeps (an up and a down sweep of one
    pressure level), never used for fitting or selection."""
    return (data.sweeps() // 2) % every == every - 1


def run_loop(data: Dataset, geometry: Geometry, *, heldout: Dataset | None = None, candidates=None,
             alpha: float = 1e-3, min_gain: float = 0.05, claim_fraction: float = 0.7,
             support_fraction: float = 0.5, max_effects: int = 4) -> LoopReport:
    """Fit, diagnose, trace, add, report (module notes).

    ``heldout`` - a separate held-out dataset; without it every 4th sweep of ``data`` is held out.
    ``alpha`` - level of the Holm-corrected score test; ``min_gain`` - smallest relative
    improvement of the cross-validated RMSE that justifies a term (5 %: below that, what is
    gained is within what noise on L and on the pressures, passed through the steep
    characteristic near L_f, lets a flexible term pick up). A named effect is claimed only if
    its gain in mean square error reaches ``claim_fraction`` of what a data-driven correction
    with as many terms achieves and ``support_fraction`` of what the full data-driven correction
    achieves; otherwise it would be claiming structure it does not explain.
    """
    check_lengths(data, geometry)
    if heldout is not None:
        check_lengths(heldout, geometry, "held-out")
    if heldout is None:
        mask = split_heldout(data)
        if mask.all() or not mask.any():
            raise InvalidInputError("data", "needs at least two sweeps to hold one out")
        train, heldout = data.subset(~mask), data.subset(mask)
    else:
        train = data
    groups = train.sweeps()
    force_range = float(np.ptp(train.F))
    candidates = list(candidates or LIBRARY)

    noise = train.membrane_noise()
    ols = fit(train, geometry, noise=noise)
    train = train.with_sigma(noise_model(train, geometry, ols))
    baseline = fit(train, geometry, noise=noise, initial=dict(zip(ols.names, ols.values, strict=True)))
    current = baseline
    steps, added, rejected = [], [], {}
    for _ in range(max_effects + 1):
        scores = score_candidates(current, train, geometry, [c for c in candidates if c not in rejected])
        init = dict(zip(current.names, current.values, strict=True))
        cv_now = cv_rmse(train, geometry, current.template, groups, initial=init, noise=noise)
        terms = _select_data_driven(train, geometry, current, groups)
        cv_dd = None
        if terms and DATA_DRIVEN not in {e.name for e in current.effects}:
            cv_dd = cv_rmse(train, geometry, current.template.with_effect(DATA_DRIVEN, terms), groups,
                            initial=init, noise=noise)
        scored, full_fits = [], {}
        for s in scores:
            if s.distinguishability < 0.03:
                rejected[s.name] = (f"cannot be told apart from {s.confused_with} with these data (only "
                                    f"{100 * s.distinguishability:.1f} % of its effect is independent of the model's "
                                    "parameters)")
                scored.append(s)
            elif s.p_holm >= alpha:
                scored.append(s)
            else:
                template_c = current.template.with_effect(s.name)
                full_fits[s.name] = fit(train, geometry, template_c, initial=init, noise=noise, multistart=True)
                cv = cv_rmse(train, geometry, template_c, groups, noise=noise,
                             initial=dict(zip(full_fits[s.name].names, full_fits[s.name].values, strict=True)))
                scored.append(CandidateScore(s.name, s.lm_statistic, s.p_value, s.p_holm, s.distinguishability,
                                             s.confused_with, cv))
        tested = [s for s in scored if s.cv_rmse is not None]
        best = min(tested, key=lambda s: s.cv_rmse) if tested else None
        decision, reason = None, "no candidate is significant"
        if best is not None:
            gain_named = cv_now**2 - best.cv_rmse**2
            gain_dd = (cv_now**2 - cv_dd**2) if cv_dd is not None else 0.0
            q = len(LIBRARY[best.name].params)
            gain_dd_q = gain_dd
            if cv_dd is not None and len(terms) > q:
                cv_q = cv_rmse(train, geometry, current.template.with_effect(DATA_DRIVEN, terms[:q]), groups,
                               initial=init, noise=noise)
                gain_dd_q = cv_now**2 - cv_q**2
            if best.cv_rmse > cv_now * (1 - min_gain):
                reason = f"{best.name} is significant but does not lower the held-out error enough"
            elif gain_dd > 0 and (gain_named < claim_fraction * gain_dd_q or gain_named < support_fraction * gain_dd):
                reason = (f"{best.name} explains only {100 * gain_named / gain_dd:.0f} % of what a generic correction "
                          "explains: no named effect is claimed")
            else:
                decision = best.name
                reason = (f"{best.name}: score test p = {best.p_holm:.2g} (Holm), cross-validated RMSE "
                          f"{cv_now:.3g} -> {best.cv_rmse:.3g} N")
        if decision is None and cv_dd is not None and cv_dd < cv_now * (1 - min_gain):
            diag = residual_diagnostics(train, current.residuals, current.residuals + train.F, alpha=alpha)
            if diag.structure_left:
                decision = DATA_DRIVEN
                reason += (f"; structure is left in the residual (p = {diag.p_adjusted:.2g}) and no named effect "
                           f"explains it: a data-driven correction ({', '.join(terms)}) is added, cross-validated "
                           f"RMSE {cv_now:.3g} -> {cv_dd:.3g} N. No physical explanation was found.")
        steps.append(StepRecord(tuple(scored), cv_now, cv_dd, terms, decision, reason))
        if decision is None:
            break
        if decision in full_fits:
            current = full_fits[decision]
        else:
            template = current.template.with_effect(decision, terms if decision == DATA_DRIVEN else ())
            current = fit(train, geometry, template, initial=init, noise=noise)
        evidence = next((s for s in scored if s.name == decision), None)
        added.append({"name": decision, "reason": reason, "cv_rmse_before": cv_now,
                      "cv_rmse_after": evidence.cv_rmse if evidence else cv_dd,
                      "lm_statistic": evidence.lm_statistic if evidence else None,
                      "p_holm": evidence.p_holm if evidence else None})
        if decision == DATA_DRIVEN:
            break
    last = steps[-1] if steps else None
    for s in last.scores if last else ():
        if s.name in rejected or s.name in {a["name"] for a in added}:
            continue
        if s.p_holm >= alpha:
            rejected[s.name] = f"not significant (score test p = {s.p_holm:.2g} after Holm correction)"
        else:
            rejected[s.name] = (f"significant (p = {s.p_holm:.2g}) but not justified: cross-validated RMSE "
                                f"{last.cv_rmse_current:.3g} N now, {s.cv_rmse:.3g} N with it")
    physical = not any(a["name"] == DATA_DRIVEN for a in added)
    baseline = with_jackknife_errors(baseline, train, geometry, groups)
    final = with_jackknife_errors(current, train, geometry, groups) if added else baseline
    dir_h = heldout.direction()
    pred = {w: _predict(f.template, f.values, heldout, geometry, dir_h, f.noise)
            for w, f in (("b", baseline), ("f", final))}
    report = LoopReport(
        geometry=geometry, train=train, heldout=heldout, baseline=baseline, final=final,
        train_before=metrics(baseline.residuals + train.F, train.F, force_range),
        train_after=metrics(final.residuals + train.F, train.F, force_range),
        heldout_before=metrics(pred["b"], heldout.F, force_range),
        heldout_after=metrics(pred["f"], heldout.F, force_range),
        added=tuple(added), rejected=rejected, steps=tuple(steps),
        diagnostics_before=residual_diagnostics(train, baseline.residuals, baseline.residuals + train.F, alpha=alpha),
        diagnostics_after=residual_diagnostics(train, final.residuals, final.residuals + train.F, alpha=alpha),
        band_before=prediction_band(baseline, heldout, geometry),
        band_after=prediction_band(final, heldout, geometry),
        physical_explanation=physical,
    )
    return _with_conclusion(report)


def _with_conclusion(report: LoopReport) -> LoopReport:
    names = [a["name"] for a in report.added]
    hb, ha = report.heldout_before.rmse, report.heldout_after.rmse
    if not names:
        text = (f"The identified model leaves no structure that a named effect explains; nothing was added "
                f"(held-out RMSE {hb:.3g} N).")
    elif not report.physical_explanation:
        phys = [n for n in names if n != DATA_DRIVEN]
        text = ((f"Added {', '.join(phys)}; then " if phys else "") +
                f"a data-driven correction: no physical explanation was found for the remaining structure. "
                f"Held-out RMSE {hb:.3g} -> {ha:.3g} N.")
    else:
        text = f"Added {', '.join(names)}. Held-out RMSE {hb:.3g} -> {ha:.3g} N."
    from dataclasses import replace

    return replace(report, conclusion=text)
