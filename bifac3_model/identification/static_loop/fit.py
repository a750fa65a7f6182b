"""Fitting the identified model and its effects to a static campaign: bounded nonlinear least
squares, standard errors, identifiability warnings, jackknife errors, the prediction band."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..._kernels.lazy import LazyModule, lazy_function
from ...budget import check as check_budget
from ...errors import InvalidInputError, ModelDomainError
from ...model.effects import DATA_DRIVEN, LIBRARY, Effect, augmented_force
from ...model.geometry import Geometry
from ...model.parameters import IdentifiedParameters
from ..dataset import Dataset, robust_scale, sweep_median

stats = LazyModule("scipy.stats")
least_squares = lazy_function("scipy.optimize", "least_squares")

BASE = ("k", "c_m", "c_e", "c_c")

MULTISTART_SAMPLES = 1000
"""Above twice this many samples, the starts of a multistart fit run on a subsample of about this
size (every k-th sample) and only the best is refined on all the data: the cost of finding the basin
stays constant while the data grow."""

JACKKNIFE_GROUPS = 30
"""At most this many groups of sweeps for the jackknife: with more sweeps, every JACKKNIFE_GROUPS-th
sweep is pooled into one group (the delete-a-group jackknife; an even number keeps each group to
one direction of motion, as single sweeps are), so its cost is at most 30 refits whatever the
campaign. Fewer groups make a noisier standard error: with 10 groups the errors of the synthetic
campaign's 26 sweeps come out 0.75 to 0.95 times those of the delete-one-sweep jackknife."""


FIT_TOL = 1e-8
"""Relative tolerance of a fit (the solver's xtol, ftol, gtol): a parameter one standard error away
changes the cost by about 1/n of itself, so the estimates come out within 1e-6 of their standard
errors (tighter tolerances only polish digits: 1e-10 took 30 % more evaluations)."""

SEARCH_TOL = 1e-6
"""The tolerance of the fits that search rather than report: a multistart's starts, the
cross-validation's folds, the jackknife's refits and the alternatives compared on held-out data
(their differences are of the order of a standard error; 1e-6 leaves them within 1e-4 of one)."""

SEARCH_EVALUATIONS = 15
"""A multistart's starts run this many evaluations of the model; the best two (the lowest RMSE)
then run to convergence: a start in the wrong basin of |dp|'s kinks is far worse after 15 already."""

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

    def nulls(self) -> dict[str, float]:
        """The named effects' parameters at which they add nothing (``EffectSpec.null``): where a fit
        starts them."""
        return {f"{name}.{p}": v for name, terms in self.effects if name != DATA_DRIVEN
                for p, v in zip(LIBRARY[name].params, LIBRARY[name].null_values(), strict=True)}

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


def _predict(template: Template, theta, data: Dataset, geometry: Geometry, direction, noise,
             neighbours=None) -> np.ndarray:
    """What the bench reads according to the model, at the measured (noisy) inputs.

    ``noise`` - the membranes' pressure-difference noise (Dataset.membrane_noise) [Pa].
    ``neighbours`` - in a fit, eq. (9)'s |dp| at the mean of each sample's sweep neighbours
    (:class:`~bifac3_model.identification.dataset.SweepNeighbours`); predictions take each sample's own dp, as
    ``POST /forces`` does.
    """
    params, effects = template.build(theta)
    return augmented_force(data.L, data.p_c, data.p_i, data.p_e, geometry, params, effects,
                           direction=direction, velocity=data.velocity(), t=data.t, measured=True,
                           pressure_noise=noise, neighbours=neighbours)


@dataclass(frozen=True)
class FitResult:
    """Result of :func:`fit`.

    Attributes
    ----------
    params : identified parameters.  effects : fitted effects.
    names, values, stderr : every fitted parameter (SI) and its standard error.
    correlation : parameter correlation matrix (order of ``names``).
    covariance : parameter covariance (order of ``names``).
    residuals : model - measured [N] (0 on samples a fit's ``use`` left out).  rmse [N], of the samples used.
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

    def at_bounds(self, geometry: Geometry) -> list[tuple[str, float, float]]:
        """(name, value, bound) of every parameter that ended on the edge of its range (within
        1e-3 of its typical scale): the data asked for a value beyond it."""
        scales, (lower, upper) = self.template.scales_bounds(geometry)
        out = []
        for n, v, s, lo, hi in zip(self.names, self.values, scales, lower, upper, strict=True):
            for b in (lo, hi):
                if abs(v - b) <= 1e-3 * s:
                    out.append((n, float(v), float(b)))
        return out

    def beyond_edges(self, data: Dataset, geometry: Geometry, z: float = 2.0) -> list[tuple[str, float, float]]:
        """Of the parameters on the edge of their plausible range (:meth:`at_bounds`), those the data
        push beyond it: the Gauss-Newton step from this fit with every parameter free takes them past
        the edge by more than ``z`` standard errors. A parameter whose truth lies on the edge (no
        friction at zero pressure, F_0 = 0) sits there with a step of either sign within the noise;
        a lagging reading fitted as friction asks for F_fr < 0 by many standard errors."""
        edges = self.at_bounds(geometry)
        if not edges:
            return []
        w = 1.0 / data.F_sigma if data.F_sigma is not None else np.ones(data.n)
        J = self.jacobian * w[:, None]
        r = self.residuals * w
        free = np.linalg.norm(J, axis=0) > 0
        step = np.zeros(len(self.names))
        step[free] = np.linalg.lstsq(J[:, free], -r, rcond=None)[0]
        cov, _ = _covariance(J[:, free], r, int(free.sum()))
        se = np.zeros(len(self.names))
        se[free] = np.sqrt(np.clip(np.diag(cov), 0, None))
        _, (lower, _) = self.template.scales_bounds(geometry)
        out = []
        for name, value, bound in edges:
            j = self.names.index(name)
            outward = -1.0 if bound == lower[j] else 1.0
            if outward * (value + step[j] - bound) > z * se[j]:
                out.append((name, float(value + step[j]), bound))
        return out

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
        multistart: bool = False, loss: str = "linear", f_scale: float = 1.0, use=None, tol: float = FIT_TOL,
        max_nfev: int = 500) -> FitResult:
    """Fit ``template``'s parameters to ``data`` by bounded nonlinear least squares.

    ``initial`` - starting values by name (defaults: the prototype's values, effects at zero);
    ``fixed`` - parameters held at a value (they get no standard error);
    ``noise`` - pressure-difference noise [Pa], estimated from ``data`` when not given;
    ``multistart`` - also start each effect parameter left at zero from -3, -1, +1 and +3 times its
    typical scale, and keep the best fit: |dp| in eq. (9) makes the least-squares surface kinked
    where a pressure difference is near zero, with local minima on either side;
    ``loss``, ``f_scale`` - ``least_squares``' robust loss ("huber", "soft_l1") and the residual
    [weighted units] where it starts to down-weight (used to find outliers; the standard errors
    assume the plain loss);
    ``use`` - the samples whose residuals are fitted (default: all); the others are still predicted
    along the series, so that a model with memory (a lagging load cell) runs through them, as it
    does not across the gap a subset leaves (a fast sweep cut out of a lagging series moves tau by
    10 standard errors). Not with ``multistart``.
    ``tol`` - the solver's relative tolerance (FIT_TOL; SEARCH_TOL for fits that only compare);
    ``max_nfev`` - its largest number of model evaluations.
    """
    check_lengths(data, geometry)
    if multistart and use is not None:
        raise ValueError("fit: a multistart fit takes every sample (use=None)")
    if multistart and data.n > 2 * MULTISTART_SAMPLES:
        # the starts find the basin on every k-th sample; the best is refined on all of them
        sub = data.thinned(MULTISTART_SAMPLES)
        noise = data.membrane_noise() if noise is None else noise
        best = fit(sub, geometry, template, initial=initial, fixed=fixed, noise=noise, multistart=True, loss=loss,
                   f_scale=f_scale, tol=SEARCH_TOL)
        local = fit(data, geometry, template, initial=initial, fixed=fixed, noise=noise, loss=loss, f_scale=f_scale,
                    tol=tol)
        refined = fit(data, geometry, template, initial=dict(zip(best.names, best.values, strict=True)), fixed=fixed,
                      noise=noise, loss=loss, f_scale=f_scale, tol=tol)
        return min((local, refined), key=lambda f: f.rmse)
    if multistart:
        names = template.names()
        scales, _ = template.scales_bounds(geometry)
        base_init = template.nulls() | dict(initial or {})  # a shape parameter starts at its null only
        starts = [base_init]
        for j, n in enumerate(names[4:], start=4):
            if n not in base_init or base_init[n] == 0:
                starts += [base_init | {n: m * scales[j]} for m in (-3, -1, 1, 3)]
        if len(starts) <= 2:
            return min((fit(data, geometry, template, initial=s0, fixed=fixed, noise=noise, loss=loss,
                            f_scale=f_scale, tol=tol) for s0 in starts), key=lambda f: f.rmse)
        # every start a few evaluations, the best two to convergence
        quick = sorted((fit(data, geometry, template, initial=s0, fixed=fixed, noise=noise, loss=loss, f_scale=f_scale,
                            tol=SEARCH_TOL, max_nfev=SEARCH_EVALUATIONS) for s0 in starts), key=lambda f: f.rmse)
        fits = [fit(data, geometry, template, initial=dict(zip(q.names, q.values, strict=True)), fixed=fixed,
                    noise=noise, loss=loss, f_scale=f_scale, tol=tol) for q in quick[:2]]
        return min(fits, key=lambda f: f.rmse)
    noise = data.membrane_noise() if noise is None else noise
    names = template.names()
    scales, (lower, upper) = template.scales_bounds(geometry)
    start = {"k": 7800.0, "c_m": 0.005, "c_e": np.radians(6.5), "c_c": np.radians(13.0)} | template.nulls()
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
    if use is not None:
        w = w * np.asarray(use, dtype=bool)
    neighbours = data.neighbours() if max(noise) > 0 else None  # errors in variables at the kinks

    def full(z):
        x = x0.copy()
        x[free] = z
        return x

    def residuals(z):
        check_budget()
        try:
            return (_predict(template, full(z), data, geometry, direction, noise, neighbours) - data.F) * w
        except ModelDomainError:
            return np.full(data.n, 1e9)

    sol = least_squares(residuals, x0[free], bounds=(lower[free], upper[free]), x_scale=scales[free],
                        method="trf", xtol=tol, ftol=tol, gtol=tol, max_nfev=max_nfev, loss=loss, f_scale=f_scale)
    x = full(sol.x)
    J = sol.jac if sol.jac.ndim == 2 else np.atleast_2d(sol.jac)
    used = w > 0
    cov_free, cond = _covariance(J[used], sol.fun[used], int(free.sum()))
    r = np.zeros(data.n)
    r[used] = sol.fun[used] / w[used]  # back to newtons (0 on the samples not used)
    J = np.where(used[:, None], J / np.where(used, w, 1.0)[:, None], 0.0)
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
                     float(np.sqrt(np.mean(r[used] ** 2))), tuple(warnings), bool(sol.success), str(sol.message),
                     noise)


BOX_STARTS = 8
"""Starts of the global baseline fit besides the default one (a scrambled Sobol design, fixed seed)."""


def global_fit(data: Dataset, geometry: Geometry, *, noise=None, starts: int = BOX_STARTS) -> FitResult:
    """The identified model without effects, never worse than a multistart over its plausible box.

    Fitted from the default start (the prototype's values) and from ``starts`` points of a Sobol
    design over the box: k from 10 to 1e5 N/m (log-uniform), c_m within +-L_f/4, c_e and c_c from
    0.001 to 0.8 rad. The starts run on every k-th sample (about MULTISTART_SAMPLES) of a large
    campaign; the best is refined on all the data and kept if it beats the default-start fit.
    """
    from scipy.stats import qmc

    noise = data.membrane_noise() if noise is None else noise
    local = fit(data, geometry, noise=noise)
    sub = data.thinned(MULTISTART_SAMPLES)
    u = qmc.Sobol(4, scramble=True, seed=0).random(starts)
    box = [{"k": 10 ** (1 + 4 * a), "c_m": (b - 0.5) * geometry.L_f / 2, "c_e": 1e-3 + 0.8 * c, "c_c": 1e-3 + 0.8 * d}
           for a, b, c, d in u]
    tried = [fit(sub, geometry, noise=noise, initial=start) for start in box]
    best = min(tried, key=lambda f: f.rmse)
    refined = fit(data, geometry, noise=noise, initial=dict(zip(best.names, best.values, strict=True)))
    return refined if refined.rmse < local.rmse else local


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


def input_variance(data: Dataset, geometry: Geometry, result: FitResult) -> np.ndarray:
    """Variance each force residual gets from the noise on L and on the pressures [N^2]:
    sum over the inputs of (dF/dx sigma_x)^2, the local slopes of ``result``'s model at ``data``."""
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
    return var_in


INPUT_NEIGHBOURS = 3
"""The input noise's variance at a sample is the median over it and this many neighbours either side in its
sweep (:func:`noise_model`)."""


def noise_model(data: Dataset, geometry: Geometry, result: FitResult, *, robust: bool = False,
                residuals=None, force_noise: float | None = None, force_only: bool = False):
    """Standard deviation of each force residual [N] from the sensor noise (effective variance).

    sigma_i^2 = sigma_F^2 + (dF/dL sigma_L)^2 + sum_k (dF/dp_k sigma_pk)^2: noise on L and on the
    pressures reaches the residual through the local slopes of the model, which are steep near
    L_f. sigma_L and sigma_p are estimated from the data (Dataset.length_noise, pressure_noise);
    sigma_F is what remains of the residual variance - with ``robust``, of its robust scale
    (1.4826 x the median absolute deviation), which spikes on a few samples do not inflate.
    Weighting by 1/sigma_i makes the least-squares estimates efficient and their standard errors
    honest on such heteroscedastic data. ``residuals`` - of ``result`` on ``data`` when ``data`` is
    not what it was fitted to (held-out data). ``force_noise`` - sigma_F [N] known from elsewhere
    (:meth:`Dataset.force_noise`, the reading's own noise): the noise alone, without what the model
    misses (the score tests' variance). ``force_only`` - sigma_F alone [N] (a float).
    """
    # the slopes at the noisy inputs follow the noise itself where the characteristic is kinked (|dp| of a
    # membrane whose chambers sit at one pressure): weights that follow the residual's own noise bias the
    # fit. What is wanted is the variance at the sample's place on the characteristic: the median of the
    # slopes' variance over the INPUT_NEIGHBOURS samples either side in the sweep.
    var_in = sweep_median(input_variance(data, geometry, result), data.sweeps(), INPUT_NEIGHBOURS)
    r = result.residuals if residuals is None else np.asarray(residuals, dtype=float)
    if force_noise is not None:
        var_F = force_noise**2
    elif robust:
        var_F = robust_scale(r) ** 2 - float(np.median(var_in))
    else:
        var_F = float(np.mean(r**2 - var_in))
    var_F = max(var_F, (1e-4 * max(np.ptp(data.F), 1.0)) ** 2)
    return float(np.sqrt(var_F)) if force_only else np.sqrt(var_F + var_in)


def with_jackknife_errors(result: FitResult, data: Dataset, geometry: Geometry, groups: np.ndarray) -> FitResult:
    """Standard errors as the larger of the linearised and the delete-one-group jackknife estimate.

    The linearised errors assume a smooth least-squares surface; |dp| in eq. (9) makes it kinked
    where a pressure difference is near zero (two chambers at one regulated pressure), and there
    the linearisation is optimistic. The jackknife refits the model with each group of sweeps left
    out in turn (each sweep, or JACKKNIFE_GROUPS pools of sweeps): out of the fit, not out of the
    series the model runs along (fit's ``use``). The covariance is rescaled to the new errors
    (correlations kept).
    """
    from dataclasses import replace

    u = np.unique(groups)
    if u.size < 3:
        return result
    if u.size > JACKKNIFE_GROUPS:  # pool the sweeps into JACKKNIFE_GROUPS groups, every JACKKNIFE_GROUPS-th
        groups = np.searchsorted(u, groups) % JACKKNIFE_GROUPS
        u = np.unique(groups)
    init = dict(zip(result.names, result.values, strict=True))
    est = np.array([fit(data, geometry, result.template, initial=init, noise=result.noise, use=groups != g,
                        tol=SEARCH_TOL).values for g in u])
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
