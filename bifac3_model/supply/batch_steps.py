"""Isometric step responses (Table 1) of many designs at once, in one compiled call.

The studies need thousands of step responses (tolerances, sensitivity, valve sizing). Here every member
of a batch (a design, its identified parameters and supply, a mode, a supply pressure and a plate
distance) is integrated in a compiled kernel (:mod:`bifac3_model._kernels.jit`), the members shared
among the batch replay's threads. The single :func:`~bifac3_model.supply.response.step_response` uses
the same integrator on one member (:func:`isometric_samples`).

The physics is the single step's: the plate held at L, so the volumes are constant and each chamber
is a scalar ODE, eq. (5) with the ISO 6358 port flow of :func:`bifac3_model.supply.flow.mass_flow`::

    dP/dt = gamma R T_0 / V (P / P_0)^((gamma - 1) / gamma) G(P_s, P)

from ambient pressure at t = 0 with the ports of the mode at the supply pressure. At fixed L the
force, eq. (21), is affine in |p_e|, |p_i - p_c| and the three pressures; its coefficients are taken
from the model's own functions (:func:`~bifac3_model.model.forces.membrane_axial_force` at a unit pressure
difference, :func:`~bifac3_model.model.forces.plate_pressure_force` at unit pressures, eq. (18)), so each
formula stays in one place. Physical force effects and supply effects are not in the batch (use
:func:`~bifac3_model.supply.response.step_response`).

Integration. The chambers are independent scalar ODEs; each advances by Dormand-Prince 5(4) steps with
error control (relative ``rtol`` of the pressure, an absolute 1e-3 Pa, as the single step's LSODA), the
three sharing the step size, until its port enters the laminar segment of psi (pressure ratio above
r_lam, :mod:`bifac3_model.supply.flow`). There the flow is linear in the pressure difference,
G = g (P_s - P) with g = :func:`~bifac3_model.supply.flow.laminar_gain`, so with u = P_s - P::

    du/dt = -a (P / P_0)^beta u,   a = gamma R T_0 g / V,   beta = (gamma - 1) / gamma.

|u| < (1 - r_lam) P_s there, and (P / P_0)^beta = (P_s / P_0)^beta (1 - beta u / P_s + O((u / P_s)^2)),
so to first order du/dt = -lambda u (1 - beta u / P_s) with lambda = a (P_s / P_0)^beta, a Bernoulli
equation with the closed form::

    u(t) = u_0 e^(-lambda t) / (1 + (beta u_0 / P_s) (e^(-lambda t) - 1)).

The neglected term changes the rate by at most beta (1 - beta) / 2 (1 - r_lam)^2 of itself (1e-7 for
r_lam = 0.999), so the closed form's pressure is within about 1e-7 (1 - r_lam) P_s of the exact one
(5e-5 Pa at 500 kPa), far inside the step tolerance; for gamma = 1 it is exact. Laminar chambers move
by their closed form and take no part in the error control, so a small chamber that reaches its supply
pressure early does not hold the step size of the others at the explicit method's stability limit
(the laminar segment's slope, 1 / (1 - r_lam) times the sonic one, makes it stiff). While a laminar
chamber's share of the force still counts, a step spans at most one of its time constants 1 / lambda,
so that the force's entry into its band is not stepped over.

The chambers approach their supply pressure monotonically, so once sum_k |dF/dp_k| |P_k - P_sk| is
below 1 % of the 1 % band the force cannot leave the band again: the integration stops there, with no
duration to guess (or once every chamber is within 10 tolerances of its supply pressure, where a force
change too small to resolve better than the integrator's tolerance settles, as it does in the single
step). t99 is the last time the force enters the band, located by bisection on each step's
interpolant: the closed form of a laminar chamber, the cubic Hermite interpolant (pressures and their
rates at both ends) of the others.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._kernels.jit import jit
from .._kernels.threads import in_threads
from ..constants import P_ATM, R_AIR, T_AMBIENT
from ..errors import InvalidInputError, ModelDomainError, SolverError, as_finite_array, as_gauge_pressure
from ..model.forces import fibre_angles, membrane_axial_force, plate_pressure_force
from ..model.geometry import Geometry, GeometryBatch
from ..model.parameters import IdentifiedParameters, ParameterBatch
from ..model.volumes import chamber_volumes, empty_chamber_error
from .flow import laminar_gain, laminar_psi, mass_flow
from .integrate import SHORTEST_REDUCED_LENGTH
from .parameters import SupplyParameters, mode_supply_pressures

BAND = 0.01
"""t99: the force stays within this fraction of its change."""
RTOL = 1e-8
"""Relative tolerance of each step on the pressures (the single step's LSODA uses 1e-8)."""
ATOL = 1e-3
"""Absolute tolerance of each step on the pressures [Pa] (as the single step's LSODA)."""
MAX_STEPS = 2_000_000


@dataclass(frozen=True)
class StepBatch:
    """Isometric step responses of a batch: t99 [s], the force before the step and at equilibrium
    [N], and the integrator's accepted steps per member."""

    t99: np.ndarray
    F_initial: np.ndarray
    F_final: np.ndarray
    steps: np.ndarray


@jit
def _rate(P, P_s, V, conductance, gamma, b, m, r_lam, psi_lam) -> float:
    """dP/dt of one chamber, eq. (5) at constant volume with the port flow of :func:`mass_flow` [Pa/s]; no
    flow between equal pressures (an exhausted port of a chamber at ambient)."""
    if P == P_s:
        return 0.0
    factor = 1.0 if gamma == 1.0 else (P / P_ATM) ** ((gamma - 1.0) / gamma)
    return gamma * R_AIR * T_AMBIENT / V * factor * mass_flow(P_s, P, conductance, b, m, r_lam, psi_lam)


@jit
def _laminar_rates(P_s, V, C, gamma, r_lam, psi_lam, lam) -> None:
    """lam[k] = lambda_k [1/s] of chamber k's closed form in the laminar segment (module notes)."""
    for k in range(3):
        factor = 1.0 if gamma == 1.0 else (P_s[k] / P_ATM) ** ((gamma - 1.0) / gamma)
        lam[k] = gamma * R_AIR * T_AMBIENT / V[k] * factor * laminar_gain(C[k], r_lam, psi_lam)


@jit(inline=True)
def _is_laminar(P, P_s, r_lam) -> bool:
    """The port works in the laminar segment of psi: the pressure ratio of :func:`mass_flow` above r_lam
    (a chamber at its supply pressure included). The chamber approaches P_s monotonically, so it stays
    there."""
    return (P / P_s if P_s >= P else P_s / P) > r_lam


@jit(inline=True)
def _laminar_pressure(P_0, P_s, lam, beta, t) -> float:
    """The chamber pressure a time t after P_0, both in the laminar segment: the closed form of
    du/dt = -lambda u (1 - beta u / P_s), u = P_s - P (module notes)."""
    u_0 = P_s - P_0
    e1 = math.expm1(-lam * t)
    return P_s - u_0 * (1.0 + e1) / (1.0 + beta * u_0 / P_s * e1)


@jit
def _force(y, coef) -> float:
    """Eq. (21) at fixed L: coef = (F at zero pressure, K_e, K_c, a_c, a_i, a_e); y absolute pressures."""
    p_c, p_i, p_e = y[0] - P_ATM, y[1] - P_ATM, y[2] - P_ATM
    return coef[0] + coef[1] * abs(p_e) + coef[2] * abs(p_i - p_c) - (coef[3] * p_c + coef[4] * p_i + coef[5] * p_e)


@jit(inline=True)
def _interpolate(y, y_new, dy, dy_new, h, s, P_s, lam, laminar, beta, out) -> None:
    """The pressures a fraction s of the step h from y to y_new: a laminar chamber's closed form, the others'
    cubic Hermite interpolant (written in increments, so that a chamber at rest stays exactly at its
    pressure)."""
    for k in range(3):
        if laminar[k]:
            out[k] = _laminar_pressure(y[k], P_s[k], lam[k], beta, s * h)
        else:
            dp = y_new[k] - y[k]
            out[k] = y[k] + s * (h * dy[k] + s * ((3.0 * dp - h * (2.0 * dy[k] + dy_new[k]))
                                                  + s * (h * (dy[k] + dy_new[k]) - 2.0 * dp)))


# Dormand-Prince 5(4) tableau
_A = np.array([
    [0, 0, 0, 0, 0, 0],
    [1 / 5, 0, 0, 0, 0, 0],
    [3 / 40, 9 / 40, 0, 0, 0, 0],
    [44 / 45, -56 / 15, 32 / 9, 0, 0, 0],
    [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0, 0],
    [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656, 0],
])
_B = np.array([35 / 384, 0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84])
_E = np.array([71 / 57600, 0, -71 / 16695, 71 / 1920, -17253 / 339200, 22 / 525, -1 / 40])


@jit(inline=True)
def _start(P_s, V, C, gamma, r_lam, psi_lam, b, m, y, dy, lam, laminar) -> float:
    """Every chamber at ambient pressure, its rate, lambda and laminar flag; returns the first step [s]: a
    thousandth of the fastest integrated chamber's time scale."""
    _laminar_rates(P_s, V, C, gamma, r_lam, psi_lam, lam)
    h = 1e-3
    for k in range(3):
        y[k] = P_ATM
        dy[k] = _rate(P_ATM, P_s[k], V[k], C[k], gamma, b, m, r_lam, psi_lam)
        laminar[k] = _is_laminar(P_ATM, P_s[k], r_lam)
        if dy[k] != 0.0 and not laminar[k]:
            h = min(h, 1e-3 * abs(P_s[k] - y[k]) / abs(dy[k]))
    return h


@jit
def _step_member(P_s, V, C, gamma, b, m, r_lam, psi_lam, coef, slopes, rtol, A, B, E, out, work, laminar, K) -> None:
    """One member: out = (t99, steps, status, F_initial, F_final); status 0 settled, 1 too many steps, 2 not
    finite."""
    y, y_new, dy, dy_new, stage, lam = work[0], work[1], work[2], work[3], work[4], work[5]
    beta = (gamma - 1.0) / gamma
    h = _start(P_s, V, C, gamma, r_lam, psi_lam, b, m, y, dy, lam, laminar)
    F_initial, F_final = _force(y, coef), _force(P_s, coef)
    tol = BAND * abs(F_final - F_initial)
    out[0], out[1], out[2], out[3], out[4] = 0.0, 0.0, 0.0, F_initial, F_final
    if tol == 0.0:
        return
    t, t99, steps = 0.0, 0.0, 0
    outside = abs(F_initial - F_final) > tol
    while True:
        remaining, resolved = 0.0, True
        for k in range(3):
            remaining += slopes[k] * abs(y[k] - P_s[k])
            resolved = resolved and abs(y[k] - P_s[k]) <= 10.0 * (ATOL + rtol * P_s[k])
        if remaining < 0.01 * tol or resolved:
            break
        if steps >= MAX_STEPS:
            out[0], out[1], out[2] = t, steps, 1.0
            return
        for k in range(3):  # a laminar chamber whose force still counts: at most one time constant a step
            if laminar[k] and slopes[k] * abs(y[k] - P_s[k]) >= 0.01 * tol:
                h = min(h, 1.0 / lam[k])
        err = _dopri_attempt(y, dy, h, P_s, V, C, gamma, b, m, r_lam, psi_lam, lam, laminar, rtol, A, B, E, y_new,
                             dy_new, K)
        if not np.isfinite(err):
            out[0], out[1], out[2] = t, steps, 2.0
            return
        if err <= 1.0:
            F_new = _force(y_new, coef)
            out_new = abs(F_new - F_final) > tol
            if outside and not out_new:  # the force enters the band in this step: bisect the interpolant
                lo, hi = 0.0, 1.0
                for _ in range(60):
                    mid = 0.5 * (lo + hi)
                    _interpolate(y, y_new, dy, dy_new, h, mid, P_s, lam, laminar, beta, stage)
                    if abs(_force(stage, coef) - F_final) > tol:
                        lo = mid
                    else:
                        hi = mid
                t99 = t + h * hi
            outside = out_new
            t += h
            steps += 1
            _accept(y, dy, y_new, dy_new, laminar, P_s, r_lam)
        h *= _step_factor(err)
    out[0], out[1] = t99, steps


@jit(inline=True)
def _dopri_attempt(y, dy, h, P_s, V, C, gamma, b, m, r_lam, psi_lam, lam, laminar, rtol, A, B, E, y_new, dy_new,
                   K) -> float:
    """One step of h from (y, dy = rates at y): y_new and its rates dy_new. A laminar chamber moves by its
    closed form; the others by a Dormand-Prince 5(4) step each (the chambers are independent). Returns the
    largest error estimate of the integrated chambers in units of the tolerance (<= 1: accept; 0 when
    every chamber is laminar)."""
    beta = (gamma - 1.0) / gamma
    err = 0.0
    for k in range(3):
        if laminar[k]:
            y_new[k] = _laminar_pressure(y[k], P_s[k], lam[k], beta, h)
            dy_new[k] = _rate(y_new[k], P_s[k], V[k], C[k], gamma, b, m, r_lam, psi_lam)
            continue
        K[0] = dy[k]
        for s in range(1, 6):
            acc = y[k]
            for j in range(s):
                acc += h * A[s, j] * K[j]
            K[s] = _rate(acc, P_s[k], V[k], C[k], gamma, b, m, r_lam, psi_lam)
        acc = y[k]
        for j in range(6):
            acc += h * B[j] * K[j]
        y_new[k] = acc
        dy_new[k] = K[6] = _rate(acc, P_s[k], V[k], C[k], gamma, b, m, r_lam, psi_lam)
        e = 0.0
        for j in range(7):
            e += h * E[j] * K[j]
        err = max(err, abs(e) / (ATOL + rtol * max(abs(y[k]), abs(acc))))
    return err


@jit(inline=True)
def _accept(y, dy, y_new, dy_new, laminar, P_s, r_lam) -> None:
    """The step is taken: its end becomes the state, and a chamber that entered the laminar segment stays
    there (it approaches P_s monotonically)."""
    for k in range(3):
        y[k], dy[k] = y_new[k], dy_new[k]
        laminar[k] = laminar[k] or _is_laminar(y[k], P_s[k], r_lam)


@jit(inline=True)
def _step_factor(err: float) -> float:
    factor = 0.9 * (1.0 / err) ** 0.2 if err > 0.0 else 5.0
    return min(5.0, max(0.2, factor))


@jit
def _step_samples(P_s, V, C, gamma, b, m, r_lam, psi_lam, rtol, A, B, E, t_eval, P_out, work, laminar, K) -> int:
    """The chamber pressures of one isometric step at the times ``t_eval`` (increasing, from 0) into
    ``P_out`` (3, len(t_eval)): the integration of :func:`_step_member` carried to the last time, each
    sample on its step's :func:`_interpolate`. Returns the accepted steps, -1 past MAX_STEPS, -2 for a
    state that is not finite."""
    y, y_new, dy, dy_new, stage, lam = work[0], work[1], work[2], work[3], work[4], work[5]
    beta = (gamma - 1.0) / gamma
    h = _start(P_s, V, C, gamma, r_lam, psi_lam, b, m, y, dy, lam, laminar)
    n = t_eval.shape[0]
    t, steps, i = 0.0, 0, 0
    while i < n and t_eval[i] <= 0.0:
        for k in range(3):
            P_out[k, i] = y[k]
        i += 1
    while i < n:
        if steps >= MAX_STEPS:
            return -1
        err = _dopri_attempt(y, dy, h, P_s, V, C, gamma, b, m, r_lam, psi_lam, lam, laminar, rtol, A, B, E, y_new,
                             dy_new, K)
        if not np.isfinite(err):
            return -2
        if err <= 1.0:
            while i < n and t_eval[i] <= t + h:
                _interpolate(y, y_new, dy, dy_new, h, (t_eval[i] - t) / h, P_s, lam, laminar, beta, stage)
                for k in range(3):
                    P_out[k, i] = stage[k]
                i += 1
            t += h
            steps += 1
            _accept(y, dy, y_new, dy_new, laminar, P_s, r_lam)
        h *= _step_factor(err)
    return steps


def isometric_samples(supply: SupplyParameters, P_supply, V, t_eval, rtol: float = RTOL) -> np.ndarray:
    """Absolute chamber pressures (3, len(t_eval)) [Pa] of one isometric step from ambient to the
    absolute supply pressures ``P_supply`` [Pa] in the volumes ``V`` [m^3], at the increasing times
    ``t_eval`` [s] from 0: the batch's compiled Dormand-Prince integration (tolerances RTOL, ATOL: the
    single step's LSODA's) without effects, for :func:`~bifac3_model.supply.response.step_response`."""
    t_eval = np.ascontiguousarray(t_eval, dtype=float)
    P = np.empty((3, t_eval.size))
    psi_lam = float(laminar_psi(supply.critical_pressure_ratio, supply.subsonic_index, supply.laminar_ratio))
    gamma = supply.polytropic_index
    status = _step_samples(np.asarray(P_supply, dtype=float), np.asarray(V, dtype=float), supply.conductances,
                           gamma, supply.critical_pressure_ratio, supply.subsonic_index, supply.laminar_ratio,
                           psi_lam, float(rtol), _A, _B, _E, t_eval, P, np.empty((6, 3)), np.empty(3, dtype=np.bool_),
                           np.empty(7))
    if status < 0:
        why = f"took more than {MAX_STEPS} steps" if status == -1 else "left the finite numbers"
        raise SolverError(f"the isometric step {why} (Dormand-Prince integration to t = {t_eval[-1]:.6g} s)")
    return P


@jit(allocates=True)
def _step_members(P_s, V, C, gamma, b, m, r_lam, psi_lam, coef, slopes, rtol, A, B, E, out) -> None:
    work, laminar, K = np.empty((6, 3)), np.empty(3, dtype=np.bool_), np.empty(7)
    for i in range(P_s.shape[0]):
        _step_member(P_s[i], V[i], C[i], gamma[i], b, m, r_lam, psi_lam, coef[i], slopes[i], rtol, A, B, E, out[i],
                     work, laminar, K)


def _members(n: int, name: str, value) -> np.ndarray:
    a = as_finite_array(name, value)
    try:
        return np.broadcast_to(a, (n,) + a.shape[1:] if a.ndim > 1 else (n,)).astype(float)
    except ValueError:
        raise InvalidInputError(name, f"has {a.shape[0]} values for a batch of {n}") from None


def isometric_steps(geometry: Geometry | GeometryBatch, params: IdentifiedParameters | ParameterBatch,
                    supply: SupplyParameters, *, mode, supply_pressure, L, conductances=None,
                    rtol: float = RTOL, failed: str = "raise") -> StepBatch:
    """t99 and the forces of the isometric step response of every member of a batch.

    Each argument holds one value for the whole batch or one per member (N members: the longest);
    ``mode`` a mode name or one per member; ``supply_pressure`` gauge [Pa]; ``L`` [m];
    ``conductances`` (N, 3) sonic conductances of the ports c, i, e [m^3/(s Pa)], by default the
    supply's. The rest of the supply (critical pressure ratio, subsonic index, laminar ratio,
    polytropic index, dead volumes) is shared by the batch. Each member's result is what
    :func:`~bifac3_model.supply.response.step_response` gives for it without effects (to its tolerance).
    A member whose step does not settle (more than MAX_STEPS steps, or non-finite states) raises a
    SolverError naming it, or with ``failed="nan"`` gets NaN results (an optimiser's wild candidates).
    """
    if failed not in ("raise", "nan"):
        raise InvalidInputError("failed", f"must be 'raise' or 'nan'; got {failed!r}")
    modes = np.atleast_1d(np.asarray(mode, dtype=object))
    geo_n = np.size(geometry.r_e) if isinstance(geometry, GeometryBatch) else 1
    par_n = np.size(params.k) if isinstance(params, ParameterBatch) else 1
    sizes = [modes.size, np.size(supply_pressure), np.size(L), geo_n, par_n,
             1 if conductances is None else np.shape(np.atleast_2d(conductances))[0]]
    n = max(sizes)
    if any(s not in (1, n) for s in sizes):
        raise InvalidInputError("batch", f"arguments have {sorted(set(sizes))} members: give 1 or {n} of each")
    p_s = np.broadcast_to(np.asarray(as_gauge_pressure("supply_pressure", supply_pressure), dtype=float), (n,))
    modes = np.broadcast_to(modes, (n,))
    L = _members(n, "L", L)
    # one design, or one per member, as arrays of the batch's length
    g = GeometryBatch(*(np.broadcast_to(getattr(geometry, f), (n,)) for f in ("r_e", "r_i", "r_c", "L_fe", "L_fc")))
    k, c_m, c_e, c_c = (np.broadcast_to(getattr(params, f), (n,)) for f in ("k", "c_m", "c_e", "c_c"))
    short = L < SHORTEST_REDUCED_LENGTH * g.L_f
    if short.any():
        i = int(np.flatnonzero(short)[0])
        raise ModelDomainError("L", f"of member {i} = {L[i]!r} m is shorter than the shortest modelled length "
                               f"{SHORTEST_REDUCED_LENGTH:g} L_f = {SHORTEST_REDUCED_LENGTH * g.L_f[i]:.4g} m")
    V = chamber_volumes(L, g, supply.dead_volumes).T.copy()  # validates L (0 < L <= L_f)
    empty = (V <= 0).any(axis=1)
    if empty.any() and failed == "raise":
        i = int(np.flatnonzero(empty)[0])
        raise empty_chamber_error(L[i], V[i], member=i)
    P_supply = np.array([mode_supply_pressures(md, ps) for md, ps in zip(modes, p_s, strict=True)]) + P_ATM
    C = (np.broadcast_to(supply.conductances, (n, 3)) if conductances is None
         else _members(n, "conductances", np.atleast_2d(conductances)))
    if (C < 0).any():
        raise InvalidInputError("conductances", "must be >= 0 m^3/(s Pa)")
    # eq. (21) at fixed L as coefficients of |p_e|, |p_i - p_c| and the pressures, from the model's functions
    phi_e, phi_c = fibre_angles(L, g)
    ones = np.ones(n)
    K_e = membrane_axial_force(g.r_e, g.L_fe, phi_e + c_e, ones, membrane="external")
    K_c = membrane_axial_force(g.r_c, g.L_fc, phi_c + c_c, ones, membrane="central")
    zeros = np.zeros(n)
    a = [plate_pressure_force(*(ones if q == j else zeros for q in range(3)), g) for j in range(3)]
    F_0 = k * (L - g.L_f + c_m)
    coef = np.column_stack([F_0, K_e, K_c, *a])
    slopes = np.column_stack([np.abs(K_c) + np.abs(a[0]), np.abs(K_c) + np.abs(a[1]),
                              np.abs(K_e) + np.abs(a[2])])  # bounds of |dF/dp_k|
    gamma = np.full(n, supply.polytropic_index)
    out = np.empty((n, 5))
    psi_lam = float(laminar_psi(supply.critical_pressure_ratio, supply.subsonic_index, supply.laminar_ratio))

    def run(P_s_, V_, C_, gamma_, coef_, slopes_, out_):
        _step_members(P_s_, V_, C_, gamma_, supply.critical_pressure_ratio, supply.subsonic_index,
                      supply.laminar_ratio, psi_lam, coef_, slopes_, float(rtol), _A, _B, _E, out_)

    live = np.flatnonzero(~empty)
    part = np.empty((live.size, 5))
    if live.size:
        in_threads(run, [np.ascontiguousarray(a[live]) for a in (P_supply, V, C, gamma, coef, slopes)] + [part])
    out[live] = part
    out[empty] = (np.nan, 0, 2, np.nan, np.nan)
    bad = out[:, 2] != 0
    if bad.any() and failed == "nan":
        out[bad, 0] = out[bad, 3] = out[bad, 4] = np.nan
    elif bad.any():
        i = int(np.flatnonzero(bad)[0])
        why = f"took more than {MAX_STEPS} steps" if out[i, 2] == 1 else "left the finite numbers"
        raise SolverError(f"the isometric step of member {i} {why} by t = {out[i, 0]:.6g} s (mode {modes[i]}, "
                          f"{p_s[i]:g} Pa, L = {L[i]:g} m)")
    return StepBatch(out[:, 0].copy(), out[:, 3].copy(), out[:, 4].copy(), out[:, 1].astype(int))
