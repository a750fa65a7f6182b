"""The geometry as a suspect: whether the declared fibre length, fitted free, explains the residual.

Every identified parameter is fitted to a campaign on the geometry the user declares. A fibre length
declared shorter or longer than the actuator's moves the whole characteristic of eqs. (7), (9) and
(18): the fit then bends k, c_m, c_e and c_c to follow it (on the independent bench a fibre 2 %
longer than declared takes c_e from 6 to 9 degrees) and leaves a residual that no effect of the
library explains, and that a data-driven correction only partly follows. That is not an effect of the
actuator to claim but a mistake in what was declared, so the loop does not add it: after the loop,
one extra fit (:func:`fibre_length_check`) frees a common scale of both fibre lengths (L_fe and L_fc,
their ratio kept) with the base parameters and the final model's named effects, on at most
:data:`GEOMETRY_SAMPLES` training samples, and the report says the geometry may be mis-declared, and
by how much, when

* that fit predicts the held-out data better than the loop's final model by the loop's ``min_gain``
  (5 %) and its fibre length differs from the declared one by more than :data:`GEOMETRY_Z` standard
  errors, or
* the final base parameters are far from what an actuator of this kind has (:func:`unphysical`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..._kernels.lazy import lazy_function
from ...budget import check as check_budget
from ...errors import ModelDomainError
from ...model.effects import DATA_DRIVEN
from ...model.geometry import Geometry
from ...model.parameters import IdentifiedParameters
from ..dataset import Dataset
from .fit import MULTISTART_SAMPLES, FitResult, Template, _covariance, _predict

least_squares = lazy_function("scipy.optimize", "least_squares")

GEOMETRY_SAMPLES = 2 * MULTISTART_SAMPLES
"""The fibre-length fit runs on every k-th training sample of a campaign larger than this (a scale of
the fibre length is one number: a few thousand samples fix it to a few hundredths of a per cent)."""

GEOMETRY_Z = 3.0
"""A fitted fibre length within this many standard errors of the declared one is no suspicion."""

PLAUSIBLE_BASE = {"c_e": (0.0, np.radians(25.0)), "c_c": (0.0, np.radians(25.0))}
"""Angle corrections of eqs. (19)-(20) an actuator of this kind has [rad]: the paper's prototype
6.5 and 13 degrees; beyond 25 degrees the correction is no longer a correction of the arc's angle."""
PLAUSIBLE_PRELOAD = 0.2
"""|c_m| of eq. (18) beyond this fraction of L_f is far from a membrane's preload (the prototype's
5 mm is 5.8 % of its 85.6 mm fibres)."""


@dataclass(frozen=True)
class GeometryCheck:
    """The fibre-length fit (:func:`fibre_length_check`) and what it says.

    declared, fitted : (L_fe, L_fc) [m].  scale : fitted / declared [-], ``scale_stderr`` its
    standard error.  params : the base parameters fitted with it.  heldout_rmse : its held-out RMSE
    [N]; heldout_rmse_final : the loop's final model's on the same samples [N] (both on the held-out
    samples not flagged as outliers).  explains : the fit explains the residual (module notes).
    unphysical : the final base parameters that are far from physical values, in words.
    """

    declared: tuple[float, float]
    fitted: tuple[float, float]
    scale: float
    scale_stderr: float
    params: IdentifiedParameters
    heldout_rmse: float
    heldout_rmse_final: float
    explains: bool
    unphysical: tuple[str, ...] = ()

    @property
    def suspected(self) -> bool:
        """Whether the report says the geometry may be mis-declared."""
        return self.explains or bool(self.unphysical)

    def sentence(self) -> str:
        """The conclusion's words on the geometry (empty when it is not suspected)."""
        if not self.suspected:
            return ""
        mm = [1e3 * v for v in (*self.fitted, *self.declared)]
        if abs(self.declared[0] - self.declared[1]) < 1e-12:
            lengths = f"the fibre length fits at {mm[0]:.2f} mm against the declared {mm[2]:.2f} mm"
        else:
            lengths = (f"the fibre lengths fit at {mm[0]:.2f} and {mm[1]:.2f} mm (L_fe, L_fc) against the declared "
                       f"{mm[2]:.2f} and {mm[3]:.2f} mm")
        change = f"{100 * (self.scale - 1):+.2f} % +- {100 * self.scale_stderr:.2g} %"
        why = []
        if self.unphysical:
            why.append(f"the base parameters are far from physical values ({'; '.join(self.unphysical)})")
        if self.explains:
            why.append(f"freed, {lengths} ({change}), and the held-out RMSE would be {self.heldout_rmse:.3g} N "
                       f"against the loop's {self.heldout_rmse_final:.3g} N")
        else:
            why.append(f"freed, {lengths} ({change}), which explains the data no better")
        p = self.params
        return (f" The geometry may be mis-declared: {'; '.join(why)} (then k = {p.k:.4g} N/m, c_m = "
                f"{1e3 * p.c_m:.3g} mm, c_e = {np.degrees(p.c_e):.3g} deg, c_c = {np.degrees(p.c_c):.3g} deg). "
                "Measure the fibres and the radii and declare them: a mis-declared geometry is no effect of the "
                "actuator, and the loop does not claim it as one.")


def unphysical(params: IdentifiedParameters, geometry: Geometry) -> tuple[str, ...]:
    """The base parameters far from what an actuator of this kind has (PLAUSIBLE_BASE,
    PLAUSIBLE_PRELOAD), in words."""
    out = []
    for name, (lo, hi) in PLAUSIBLE_BASE.items():
        v = getattr(params, name)
        if not lo <= v <= hi:
            out.append(f"{name} = {np.degrees(v):.3g} deg, beyond {np.degrees(lo):.3g} to {np.degrees(hi):.3g} deg")
    if abs(params.c_m) > PLAUSIBLE_PRELOAD * geometry.L_f:
        out.append(f"c_m = {1e3 * params.c_m:.3g} mm, beyond +-{100 * PLAUSIBLE_PRELOAD:.0f} % of L_f = "
                   f"{1e3 * geometry.L_f:.4g} mm")
    return tuple(out)


def scaled_fibres(geometry: Geometry, scale: float) -> Geometry:
    """``geometry`` with both fibre lengths times ``scale``."""
    return replace(geometry, L_fe=geometry.L_fe * scale, L_fc=geometry.L_fc * scale)


def fibre_length_check(final: FitResult, train: Dataset, heldout: Dataset, geometry: Geometry, inliers, *,
                       min_gain: float = 0.05) -> GeometryCheck:
    """One fit of the base parameters, the final model's named effects and a common scale of both
    fibre lengths to ``train`` (weighted by its ``F_sigma``; every k-th sample above GEOMETRY_SAMPLES),
    from the final model's values and the declared lengths; judged on the held-out ``inliers`` (a
    mask) against ``final`` (module notes). The scale lies between the longest plate distance of the
    data over L_f (the fibres cannot be shorter than the plates are apart) and 1.5."""
    template = Template(tuple((n, t) for n, t in final.template.effects if n != DATA_DRIVEN))
    names = template.names()
    start = np.array([final.value(n) for n in names])
    data = train if train.n <= GEOMETRY_SAMPLES else train.subset(
        np.arange(train.n) % (train.n // GEOMETRY_SAMPLES + 1) == 0)
    lowest = max(float(np.max(train.L)), float(np.max(heldout.L))) / geometry.L_f * (1 + 1e-6)
    scales, (lower, upper) = template.scales_bounds(geometry)
    lower, upper = np.append(lower, lowest), np.append(upper, 1.5)
    x0 = np.clip(np.append(start, max(1.0, lowest)), lower, upper)
    w = 1.0 / data.F_sigma if data.F_sigma is not None else np.ones(data.n)
    direction, neighbours = data.direction(), (data.neighbours() if max(final.noise) > 0 else None)

    def residuals(x):
        check_budget()
        try:
            return (_predict(template, x[:-1], data, scaled_fibres(geometry, x[-1]), direction, final.noise,
                             neighbours) - data.F) * w
        except ModelDomainError:
            return np.full(data.n, 1e9)

    sol = least_squares(residuals, x0, bounds=(lower, upper), x_scale=np.append(scales, 1e-3), method="trf",
                        xtol=1e-10, ftol=1e-10, gtol=1e-10, max_nfev=200)
    cov, _ = _covariance(sol.jac, sol.fun, sol.x.size)
    scale, scale_se = float(sol.x[-1]), float(np.sqrt(max(cov[-1, -1], 0.0)))
    fitted = scaled_fibres(geometry, scale)
    inliers = np.asarray(inliers, dtype=bool)
    h = heldout.subset(inliers) if inliers.sum() >= 10 else heldout  # a Dataset has 10 samples or more
    e_free = _predict(template, sol.x[:-1], h, fitted, h.direction(), final.noise) - h.F
    e_final = _predict(final.template, final.values, h, geometry, h.direction(), final.noise) - h.F
    rmse_free, rmse_final = (float(np.sqrt(np.mean(e**2))) for e in (e_free, e_final))
    explains = rmse_free <= (1 - min_gain) * rmse_final and abs(scale - 1) > GEOMETRY_Z * scale_se
    params, _ = template.build(sol.x[:-1])
    return GeometryCheck((geometry.L_fe, geometry.L_fc), (fitted.L_fe, fitted.L_fc), scale, scale_se, params,
                         rmse_free, rmse_final, bool(explains), unphysical(final.params, geometry))
