"""Identification of the supply-side parameters from measured response times.

The paper gives no port conductances, critical ratio, dead volumes or polytropic index,
only the response times of Table 1 (which it simulated with its identified model; a bench's
measured response times are used the same way). :func:`fit_supply_to_response_times` finds the supply
parameters whose simulated isometric step responses reproduce a set of measured t99 values,
by bounded nonlinear least squares on log(t99_model / t99_measured) (relative errors, so
every cell weighs the same).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._kernels.lazy import lazy_function
from ..budget import check as check_budget
from ..errors import InvalidInputError, SolverError, as_finite_array
from ..model.geometry import Geometry
from ..model.parameters import IdentifiedParameters
from ..model.volumes import DeadVolumes
from ..modes import MODES
from ..supply.parameters import SupplyParameters
from ..supply.response import step_response

least_squares = lazy_function("scipy.optimize", "least_squares")


@dataclass(frozen=True)
class ResponseTime:
    """One measured isometric step test: mode, supply step [Pa gauge], L [m], t99 [s]."""

    mode: str
    supply_pressure: float
    L: float
    t99: float


@dataclass(frozen=True)
class SupplyFit:
    """Result of :func:`fit_supply_to_response_times`.

    Attributes
    ----------
    supply : the identified parameters.
    model_t99 : simulated t99 of each test [s], in input order.
    relative_error : model_t99 / measured - 1 [-].
    free : names of the parameters that were fitted.
    success, message : from the least-squares solver.
    rms_pressure : RMS pressure error of a fitted step response [Pa] (None for response times).
    """

    supply: SupplyParameters
    model_t99: np.ndarray
    relative_error: np.ndarray
    free: tuple[str, ...]
    success: bool
    message: str
    rms_pressure: float | None = None


_LOG_PARAMS = ("conductance_c", "conductance_i", "conductance_e", "dead_volume_c", "dead_volume_i", "dead_volume_e")
_BOUNDS = {
    "conductance_c": (1e-10, 1e-6), "conductance_i": (1e-10, 1e-6), "conductance_e": (1e-10, 1e-6),
    "dead_volume_c": (1e-8, 1e-3), "dead_volume_i": (1e-8, 1e-3), "dead_volume_e": (1e-8, 1e-3),
    "critical_pressure_ratio": (0.05, 0.528), "polytropic_index": (1.0, 1.4),
    "subsonic_index": (0.2, 1.0),
}


def _supply_from(values: dict) -> SupplyParameters:
    return SupplyParameters(
        values["conductance_c"], values["conductance_i"], values["conductance_e"],
        critical_pressure_ratio=values["critical_pressure_ratio"],
        polytropic_index=values["polytropic_index"],
        subsonic_index=values["subsonic_index"],
        dead_volumes=DeadVolumes(values["dead_volume_c"], values["dead_volume_i"], values["dead_volume_e"]),
    )


def _trend_pairs(tests: list[ResponseTime]) -> list[tuple[int, int]]:
    """Index pairs of consecutive lengths within each (mode, supply pressure) group."""
    groups: dict[tuple, list[int]] = {}
    for k, t in enumerate(tests):
        groups.setdefault((t.mode, t.supply_pressure), []).append(k)
    pairs = []
    for members in groups.values():
        members.sort(key=lambda k: tests[k].L)
        pairs += list(zip(members[:-1], members[1:], strict=False))
    return pairs


FIT_METHOD = "LSODA"
"""Integrator of the step responses the supply fits differentiate (solve_ivp's LSODA, the one the preset
was identified with): with the compiled Dormand-Prince default of step_response, the fit of docs/model.md
ends elsewhere (largest error on Table 1 39 % instead of < 2.5 %: its finite differences see the
step-size controller's jumps differently)."""


def simulated_response_times(geometry: Geometry, params: IdentifiedParameters, supply: SupplyParameters,
                             tests: list[ResponseTime]) -> np.ndarray:
    """t99 [s] of each test simulated with ``supply``."""
    return np.array([
        step_response(geometry, params, supply, mode=t.mode, supply_pressure=t.supply_pressure, L=t.L,
                      n_samples=2001, method=FIT_METHOD).t99
        for t in tests
    ])


def fit_supply_to_response_times(geometry: Geometry, params: IdentifiedParameters, tests: list[ResponseTime], *,
                                 fixed: dict | None = None, initial: dict | None = None,
                                 trend_weight: float = 1.0) -> SupplyFit:
    """Identify supply parameters from measured isometric response times.

    Parameters
    ----------
    geometry, params : the actuator and its identified force model.
    tests : measured response times (at least as many as free parameters).
    fixed : parameters held at a given value, e.g. ``{"critical_pressure_ratio": 0.5,
        "polytropic_index": 1.4}`` (the default; t99 alone barely distinguishes them).
    initial : starting values of the free parameters.
    trend_weight : weight of the trend residuals. Besides each cell's log(t_model/t_measured),
        the fit matches the change of log(t99) between consecutive lengths of the same mode
        and supply pressure, so that a cell-wise good fit cannot invert a measured trend.
    """
    if not tests:
        raise InvalidInputError("tests", "must contain at least one measured response time")
    for k, t in enumerate(tests):
        if t.mode not in MODES:
            raise InvalidInputError(f"tests[{k}].mode", f"must be one of {', '.join(MODES)}; got {t.mode!r}")
        if not t.t99 > 0:
            raise InvalidInputError(f"tests[{k}].t99", f"must be positive; got {t.t99!r} s")
    if fixed is None:
        fixed = {"critical_pressure_ratio": 0.5, "polytropic_index": 1.4, "subsonic_index": 0.5}
    fixed = dict(fixed)
    unknown = set(fixed) - set(_BOUNDS)
    if unknown:
        raise InvalidInputError("fixed", f"names unknown parameters: {', '.join(sorted(unknown))}")
    start = {n: 3e-8 for n in _LOG_PARAMS[:3]} | {n: 2e-5 for n in _LOG_PARAMS[3:]}
    start |= {"critical_pressure_ratio": 0.5, "polytropic_index": 1.4, "subsonic_index": 0.5} | (initial or {})
    free = tuple(n for n in _BOUNDS if n not in fixed)
    if len(free) > len(tests):
        raise InvalidInputError("tests", f"has {len(tests)} tests for {len(free)} free parameters")

    def unpack(x) -> dict:
        values = dict(start) | fixed
        for n, v in zip(free, x, strict=True):
            values[n] = float(np.exp(v)) if n in _LOG_PARAMS else float(v)
        return values

    def to_x(n, v):
        return np.log(v) if n in _LOG_PARAMS else v

    measured = np.array([t.t99 for t in tests])

    pairs = _trend_pairs(tests)

    def residuals(x):
        check_budget()
        try:
            log_ratio = np.log(simulated_response_times(geometry, params, _supply_from(unpack(x)), tests) / measured)
        except SolverError:
            return np.full(len(tests) + len(pairs), 10.0)  # a parameter set whose response never settles
        trend = [log_ratio[b] - log_ratio[a] for a, b in pairs]
        return np.concatenate([log_ratio, trend_weight * np.asarray(trend)])

    lower = [to_x(n, _BOUNDS[n][0]) for n in free]
    upper = [to_x(n, _BOUNDS[n][1]) for n in free]
    x0 = np.clip([to_x(n, start[n]) for n in free], lower, upper)
    sol = least_squares(residuals, x0, bounds=(lower, upper), diff_step=1e-3, xtol=1e-10)
    supply = _supply_from(unpack(sol.x))
    model = simulated_response_times(geometry, params, supply, tests)
    return SupplyFit(supply, model, model / measured - 1.0, free, bool(sol.success), str(sol.message))


def fit_supply_to_step(geometry: Geometry, params: IdentifiedParameters, *, mode: str, supply_pressure: float,
                       L: float, t, p_c, p_i, p_e, initial: SupplyParameters | None = None) -> SupplyFit:
    """Identify the conductances of the supplied ports and the critical ratio from a measured
    isometric step response (chamber pressure time series) by bounded least squares on the
    pressures (relative to the supply step). The polytropic index, subsonic index and dead volumes
    are held at ``initial``'s values (default: gamma 1.4, m 0.5, no dead volume).
    """

    t = as_finite_array("t", t)
    measured = np.vstack([as_finite_array(n, v) for n, v in (("p_c", p_c), ("p_i", p_i), ("p_e", p_e))])
    if measured.shape[1] != t.size or t.size < 10:
        raise InvalidInputError("t", "and the pressures must have the same length, at least 10")
    if mode not in MODES:
        raise InvalidInputError("mode", f"must be one of {', '.join(MODES)}; got {mode!r}")
    supplied = [k for k, on in zip("cie", MODES[mode], strict=True) if on]
    base = initial or SupplyParameters(3e-8, 3e-8, 3e-8)
    free = tuple(f"conductance_{k}" for k in supplied) + ("critical_pressure_ratio",)
    scale = max(abs(supply_pressure), 1.0)

    def build(x) -> SupplyParameters:
        values = base.as_dict()
        for n, v in zip(free, x, strict=True):
            values[n] = float(np.exp(v)) if n.startswith("conductance") else float(v)
        return _supply_from(values)

    def residuals(x):
        check_budget()
        try:
            r = step_response(geometry, params, build(x), mode=mode, supply_pressure=supply_pressure, L=L,
                              duration=float(t[-1]), n_samples=2001, method=FIT_METHOD)
        except SolverError:
            return np.full(measured.size, 10.0)
        sim = np.vstack([np.interp(t, r.t, r.p_c), np.interp(t, r.t, r.p_i), np.interp(t, r.t, r.p_e)])
        return ((sim - measured) / scale).ravel()

    x0 = [np.log(max(getattr(base, n), 1e-10)) for n in free[:-1]] + [base.critical_pressure_ratio]
    lower = [np.log(1e-10)] * (len(free) - 1) + [0.05]
    upper = [np.log(1e-6)] * (len(free) - 1) + [0.528]
    sol = least_squares(residuals, np.clip(x0, lower, upper), bounds=(lower, upper), diff_step=1e-3)
    supply = build(sol.x)
    rms = float(np.sqrt(np.mean(sol.fun**2)) * scale)
    return SupplyFit(supply, np.array([]), np.array([]), free, bool(sol.success),
                     f"{sol.message} (RMS pressure error {rms:.4g} Pa)", rms)
