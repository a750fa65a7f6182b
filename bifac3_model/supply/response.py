"""The isometric step response (Table 1), its settling time, and the stiffness and natural frequency of
closed chambers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._kernels.lazy import lazy_function
from ..constants import P_ATM
from ..errors import (
    InvalidInputError,
    ModelDomainError,
    SolverError,
    as_finite_array,
    as_gauge_pressure,
)
from ..model.effects import actuator_force
from ..model.geometry import Geometry
from ..model.parameters import NO_CORRECTION, IdentifiedParameters, operating_points
from ..model.stiffness import pressure_gradient, regulated_stiffness
from ..model.validity import check_validity, on_samples
from ..model.volumes import chamber_volumes, chamber_volumes_and_derivatives, empty_chamber_error
from .batch_steps import isometric_samples
from .effects import SupplySystem
from .integrate import SHORTEST_REDUCED_LENGTH, integrate
from .parameters import SupplyParameters, mode_supply_pressures
from .replay import replay

solve_ivp = lazy_function("scipy.integrate", "solve_ivp")

@dataclass(frozen=True)
class StepResponse:
    """Isometric response to a supply step (Table 1).

    Attributes
    ----------
    t : time [s].  F : actuator force [N].  p_c, p_i, p_e : gauge chamber pressures [Pa].
    t99 : time to reach and stay within 1 % of the final force change [s].
    F_initial, F_final : force before the step and at equilibrium [N].
    mode, supply_pressure [Pa], L [m] : the test that was simulated.
    warnings : validity warnings met along the response, their ranges in t [s] (found on the
        solver's own grid of at least 3001 samples, whatever the samples returned).
    """

    t: np.ndarray
    F: np.ndarray
    p_c: np.ndarray
    p_i: np.ndarray
    p_e: np.ndarray
    t99: float
    F_initial: float
    F_final: float
    mode: str
    supply_pressure: float
    L: float
    warnings: tuple = ()

    def __iter__(self):
        return iter((self.t, self.F))


STEP_RISE_TIME = 1e-7
"""Rise time standing for the supply step when a step response goes through :func:`replay` [s]."""


def settling_time(t: np.ndarray, F: np.ndarray, F_initial: float, F_final: float, band: float = 0.01) -> float:
    """Time after which |F - F_final| stays within ``band`` |F_final - F_initial| [s].

    The crossing is located by linear interpolation between samples. Raises if the signal
    has not settled by the last sample.
    """
    tol = band * abs(F_final - F_initial)
    outside = np.abs(F - F_final) > tol
    if outside[-1]:
        raise SolverError(f"the response has not settled within {band:.0%} by t = {t[-1]:.4g} s; simulate longer")
    if not outside.any():
        return float(t[0])
    k = int(np.flatnonzero(outside)[-1])
    e0, e1 = abs(F[k] - F_final) - tol, abs(F[k + 1] - F_final) - tol
    return float(t[k] + (t[k + 1] - t[k]) * e0 / (e0 - e1))




def steady_pressures(supply: SupplyParameters, supply_effects, P_supply, V) -> np.ndarray:
    """Absolute chamber pressures [Pa] at rest under constant absolute supply pressures ``P_supply``
    and volumes ``V`` with ``supply_effects``: where every state's rate vanishes. Without effects
    that is the supply pressures; a leak holds its chamber below them, a leak across a clamp puts
    an exhausted chamber between its neighbours."""
    from scipy.optimize import root

    system = SupplySystem(supply, supply_effects)
    P_supply = np.asarray(P_supply, dtype=float)
    P_0 = np.full(3, P_ATM)
    y0 = system.initial_state(P_supply, P_supply)
    scale = np.maximum(np.abs(y0), 1.0)

    def residual(x):
        y = x * scale
        return system.rates(y, P_supply, V, np.zeros(3), P_0) / P_ATM

    sol = root(residual, y0 / scale, method="hybr", options={"xtol": 1e-12})
    if not sol.success or not np.all(np.isfinite(sol.x)):
        raise SolverError(f"no steady state of the supply with {[e.name for e in supply_effects]}: {sol.message}")
    return sol.x[:3] * scale[:3]


def step_response(geometry: Geometry, params: IdentifiedParameters, supply: SupplyParameters, *,
                  mode: str, supply_pressure: float, L: float, duration: float | None = None,
                  n_samples: int = 3001, method: str | None = None, effects=(), supply_effects=()) -> StepResponse:
    """Isometric response of the force to a supply step from ambient (Table 1).

    At t = 0 every chamber is at ambient pressure and the ports of ``mode`` step to
    ``supply_pressure`` (gauge) [Pa]; the plate distance ``L`` [m] is held fixed.
    ``duration`` [s] defaults to 0.3 s, doubled (up to 19.2 s) until the force has settled
    within 1 %. The volumes are constant, so the chambers are three independent scalar ODEs,
    integrated by default (``method=None``) by the compiled Dormand-Prince 5(4) kernel of
    :mod:`bifac3_model.supply.batch_steps` (the tolerances given to solve_ivp: relative 1e-8, 1e-3 Pa;
    t99 within 0.001 ms of LSODA's on the preset), the samples on each step's cubic Hermite interpolant;
    ``method`` names a :func:`scipy.integrate.solve_ivp` method instead (``"LSODA"`` switches to its
    implicit BDF branch when the laminar region makes the chambers stiff).
    ``effects`` - physical effects of :mod:`bifac3_model.model.effects` added to the force; the plate
    never moves, so friction's direction is 0 throughout (the stress a motion before the test would
    have locked in is an offset of the initial and final force alike: "Direction of motion" in
    :mod:`bifac3_model.model.effects`).
    ``supply_effects`` - supply-side effects (:mod:`bifac3_model.supply.effects`): the response is
    then a :func:`replay` of the step, the supply pressure rising in STEP_RISE_TIME from 0 (the
    valves' state at rest is closed) so that a valve's dead time delays it, and the final force is
    the one at the supply's steady state (:func:`steady_pressures`: a leak keeps its chamber below
    the supply pressure).
    """
    p_s = float(as_gauge_pressure("supply_pressure", supply_pressure))
    auto = duration is None
    duration = 0.3 if auto else float(as_finite_array("duration", duration))
    if duration <= 0:
        raise InvalidInputError("duration", f"must be positive; got {duration!r} s")
    if not 10 <= n_samples <= 200_001:
        raise InvalidInputError("n_samples", f"must lie in [10, 200001]; got {n_samples!r}")
    p_supply = mode_supply_pressures(mode, p_s)
    if float(L) < SHORTEST_REDUCED_LENGTH * geometry.L_f:
        raise ModelDomainError("L", f"= {float(L)!r} m is shorter than the shortest modelled length "
                               f"{SHORTEST_REDUCED_LENGTH:g} L_f = {SHORTEST_REDUCED_LENGTH * geometry.L_f:.4g} m")
    V = chamber_volumes(L, geometry, supply.dead_volumes)  # validates L
    if (V <= 0).any():
        raise empty_chamber_error(L, V)
    L = float(L)
    P_supply = p_supply + P_ATM
    P_0 = np.full(3, P_ATM)
    p_final = steady_pressures(supply, supply_effects, P_supply, V) - P_ATM if supply_effects else p_supply
    F_final = float(actuator_force(np.array([L]), *p_final[:, None], geometry, params, effects)[0])

    system, still = SupplySystem(supply), np.zeros(3)

    def rhs(_t, P):
        return system.rates(P, P_supply, V, still, P_0)  # eq. (5), as pressure_rates

    def run(t_eval):
        if not supply_effects and method is None:
            return t_eval, isometric_samples(supply, P_supply, V, t_eval)
        if not supply_effects:
            return integrate(rhs, (0.0, duration), P_0, t_eval, method=method, rtol=1e-8, atol=1e-3)[:2]
        t_in = np.insert(t_eval, 1, STEP_RISE_TIME)
        level = np.where(t_in > 0, 1.0, 0.0)
        r = replay(geometry, params, supply, t=t_in, L=np.full(t_in.size, L), p_supply=np.outer(p_supply, level),
                   supply_effects=supply_effects)
        keep = np.arange(t_in.size) != 1
        return t_in[keep], np.array([r.p_c, r.p_i, r.p_e])[:, keep] + P_ATM

    n_solve = max(n_samples, 3001)  # t99 is located on at least 3001 samples, whatever is returned
    while True:
        t_eval = np.linspace(0.0, duration, n_solve)
        t, P = run(t_eval)
        p = P - P_ATM
        F = actuator_force(np.full_like(t, L), p[0], p[1], p[2], geometry, params, effects)
        F_initial = float(F[0])
        if F_final == F_initial:
            t99 = 0.0
            break
        try:
            t99 = settling_time(t, F, F_initial, F_final)
            break
        except SolverError:
            if not auto or duration >= 19.2:
                raise
            duration *= 2.0
    warnings = check_validity(np.full_like(t, L), p[0], p[1], p[2], geometry, params, along=t, axis="t",
                              pressure_scale=p_s)
    if n_solve != n_samples:
        t_out = np.linspace(0.0, duration, n_samples)
        F = np.interp(t_out, t, F)
        p = np.array([np.interp(t_out, t, row) for row in p])
        t = t_out
        warnings = [on_samples(w, t) for w in warnings]
    return StepResponse(t, F, p[0], p[1], p[2], t99, F_initial, F_final, mode, p_s, L, tuple(warnings))


# --- stiffness with closed chambers (air spring) -------------------------------------------


def closed_chamber_stiffness(L, p_c, p_i, p_e, geometry: Geometry, params: IdentifiedParameters = NO_CORRECTION,
                             supply: SupplyParameters | None = None) -> np.ndarray:
    """Axial stiffness dF/dL with the three chambers closed (air spring) [N/m].

    The chamber gas follows the polytrope P V^gamma = const (eq. (5) with G = 0), so
    dP_k/dL = -gamma P_k / V_k dV_k/dL and::

        dF/dL = (dF/dL)_p + sum_k dF/dp_k * dP_k/dL

    ``supply`` gives gamma and the dead volumes (a closed, slow motion is isothermal:
    gamma = 1). This is the rate that, with a supported mass M, sets the natural frequency
    sqrt(k/M)/(2 pi) of small oscillations (see :func:`natural_frequency`).
    """
    supply = supply if supply is not None else SupplyParameters(0.0, 0.0, 0.0)
    op = operating_points(L, p_c, p_i, p_e, geometry)
    k_p = regulated_stiffness(op.L, op.p_c, op.p_i, op.p_e, geometry, params)
    grads = pressure_gradient(op.L, op.p_c, op.p_i, op.p_e, geometry, params)
    V, dV = chamber_volumes_and_derivatives(op.L, geometry, supply.dead_volumes)
    gamma = supply.polytropic_index
    total = k_p
    for grad, p, Vk, dVk in zip(grads, (op.p_c, op.p_i, op.p_e), V, dV, strict=True):
        total = total + grad * (-gamma * (p + P_ATM) / Vk * dVk)
    return total


def natural_frequency(stiffness, mass) -> np.ndarray:
    """Undamped natural frequency sqrt(k/M) / (2 pi) of a mass on the actuator [Hz].

    Raises where the stiffness is not positive (no oscillation about an unstable point).
    """
    k = as_finite_array("stiffness", stiffness)
    M = as_finite_array("mass", mass)
    if (M <= 0).any():
        raise InvalidInputError("mass", "must be positive [kg]")
    if (k <= 0).any():
        raise InvalidInputError("stiffness", "must be positive for an oscillation: the operating point is not stable")
    return np.sqrt(k / M) / (2 * np.pi)


# --- the actuator driving a load ----------------------------------------------------------
