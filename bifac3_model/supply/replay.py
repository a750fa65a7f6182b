"""A recorded run replayed: the model driven by the measured length and supply pressures.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .._kernels.lazy import lazy_function
from ..constants import P_ATM
from ..errors import (
    ComputeBudgetError,
    InvalidInputError,
    ModelDomainError,
    SolverError,
    as_finite_array,
    as_gauge_pressure,
)
from ..model.effects import actuator_force
from ..model.geometry import Geometry
from ..model.motion import series_direction
from ..model.parameters import IdentifiedParameters
from ..model.validity import ValidityWarning, check_validity
from ..model.volumes import chamber_volumes_and_derivatives, volumes_between_samples
from .effects import SupplySystem
from .integrate import SHORTEST_REDUCED_LENGTH
from .parameters import SupplyParameters

solve_ivp = lazy_function("scipy.integrate", "solve_ivp")

@dataclass(frozen=True)
class Replay:
    """The model's answer to a recorded run's inputs, at the recorded times.

    Attributes
    ----------
    t [s], L [m] : the recorded times and plate distances (as given).
    p_c, p_i, p_e : modelled gauge chamber pressures [Pa].  F : modelled force [N].
    warnings : validity warnings met along the run.
    """

    t: np.ndarray
    L: np.ndarray
    p_c: np.ndarray
    p_i: np.ndarray
    p_e: np.ndarray
    F: np.ndarray
    warnings: tuple[ValidityWarning, ...]


REPLAY_METHOD = "LSODA"
"""Integrator of the replay: LSODA, measured 5x faster than Radau on a noisy 1 kHz recording (one
integration per sample interval), at a global error of at most 1e-5 of the absolute pressure
(Radau: 1e-10)."""
REPLAY_RTOL = 1e-8
"""Relative tolerance of the replay's integrator [-] (its absolute tolerance is REPLAY_ATOL)."""
REPLAY_ATOL = 1e-3
"""Absolute tolerance of the replay's integrator on the chamber pressures [Pa]."""


def _slope_changes(t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Interior sample indices where the piecewise-linear interpolant of x bends."""
    slope = np.diff(x) / np.diff(t)
    scale = max(float(np.abs(slope).max()), 1e-300)
    return np.flatnonzero(np.abs(np.diff(slope)) > 1e-12 * scale) + 1


def replay(geometry: Geometry, params: IdentifiedParameters, supply: SupplyParameters, *, t, L, p_supply,
           initial_pressures=None, effects=(), supply_effects=(), max_wall_time: float | None = None) -> Replay:
    """Chamber pressures and force of the model driven by a recorded run's inputs.

    Input convention (fixed, so that a recording and the model are comparable):

    * the sampled inputs - the supply pressures ``p_supply`` upstream of each port and the plate
      distance ``L`` - are linear between samples (first-order hold); before ``t[0]`` they equal
      their value at ``t[0]``. The plate moves as given: dV/dt = dV/dL dL/dt with dL/dt the slope
      of the segment. At 1 kHz a valve's 2 ms supply ramp spans two samples; holding each sample
      until the next (zero-order hold) would delay the ramp by half a sample on average and put
      even the true model at a few times the noise floor.
    * the run starts at ``t[0]`` with the chamber pressures ``initial_pressures`` (3 gauge
      values [Pa]; ambient if None) and the chamber gas at ambient temperature T_0 (the reference
      state P_0k, T_0 of eq. (5)).

    Parameters
    ----------
    t : sample times, strictly increasing [s].  L : plate distance at each sample [m].
    p_supply : gauge supply pressures (p_sc, p_si, p_se), shape (3, len(t)) [Pa].
    effects : physical effects added to the force. The recorded plate was moved and held by the
        bench: friction's direction is the sign of its last motion, held at rest
        (:func:`~bifac3_model.model.motion.series_direction`); viscous damping takes at each sample the
        slope dL/dt of the segment after it (the last sample the last segment's).
    supply_effects : supply-side effects (:mod:`bifac3_model.supply.effects`); their states start
        at rest at ``t[0]``: tubes at their chamber's pressure, valves passing ``p_supply[:, 0]``.
        A valve's dead time reads the supply pressure dead_time earlier, so before ``t[0]`` it
        reads ``p_supply[:, 0]``.
    max_wall_time : computing-time budget [s]; :class:`ComputeBudgetError` past it.

    Notes
    -----
    Between two samples the chamber volumes follow the cubic Hermite interpolant of V(L(t)) through
    the exact V and dV/dt at both samples (L is linear there, so its error is of order
    (Delta L)^4 d^4V/dL^4 / 384: measured 7e-10 relative for 0.26 mm between samples), which keeps
    the membrane geometry out of the integrator's inner loop; at the samples V is exact. The
    integration (REPLAY_METHOD, tolerances REPLAY_RTOL and REPLAY_ATOL; global error measured at
    0.03 Pa on a 0.3 s step at 1 kHz and below 1e-5 of the absolute pressure over 250 one-sample
    segments of a moving closed chamber) is split at every sample where an
    input bends, so that no step straddles a kink (for a noisy recording that is every sample: one
    short integration per sample interval, measured faster than one long integration taking the
    kinks by step rejection).
    Returns the pressures and force at exactly the given times.
    """
    t = as_finite_array("t", t)
    if t.ndim != 1 or t.size < 2:
        raise InvalidInputError("t", f"must be a list of at least 2 times; got {t.size}")
    if (np.diff(t) <= 0).any():
        k = int(np.flatnonzero(np.diff(t) <= 0)[0]) + 1
        raise InvalidInputError("t", f"must be strictly increasing; t[{k}] = {t[k]!r} s follows {t[k - 1]!r} s")
    L = as_finite_array("L", L)
    if L.shape != t.shape:
        raise InvalidInputError("L", f"must have one value per time ({t.size}); got {L.size}")
    short = L < SHORTEST_REDUCED_LENGTH * geometry.L_f
    if short.any():
        k = int(np.flatnonzero(short)[0])
        raise ModelDomainError("L", f"[{k}] = {L[k]!r} m is shorter than the shortest modelled length "
                               f"{SHORTEST_REDUCED_LENGTH:g} L_f = {SHORTEST_REDUCED_LENGTH * geometry.L_f:.4g} m")
    V_s, dV_s = chamber_volumes_and_derivatives(L, geometry, supply.dead_volumes)  # validates every L <= L_f
    ps = as_gauge_pressure("p_supply", p_supply)
    if ps.shape != (3, t.size):
        raise InvalidInputError("p_supply", f"must be 3 rows of {t.size} supply pressures; got shape {ps.shape}")
    p0 = np.zeros(3) if initial_pressures is None else as_gauge_pressure("initial_pressures", initial_pressures)
    if p0.shape != (3,):
        raise InvalidInputError("initial_pressures", f"must be 3 gauge pressures (c, i, e); got {p0.size}")
    P_0 = p0 + P_ATM
    P_s = ps + P_ATM
    system = SupplySystem(supply, supply_effects)
    delayed = np.flatnonzero(system.dead_times > 0)
    velocity = np.diff(L) / np.diff(t)
    deadline = None if max_wall_time is None else time.perf_counter() + max_wall_time

    def rhs(time_now, y, first, last):
        if deadline is not None and time.perf_counter() > deadline:
            raise ComputeBudgetError(
                f"the replay needs more than {max_wall_time:g} s of computing time (stopped at t = {time_now:.4g} s); "
                "replay a shorter part of the run")
        # the sample interval [t_k, t_k+1] that holds the time, within the segment being integrated
        # (at a cut the inputs' slopes jump: the segment's own slope applies up to its end)
        k = min(max(int(np.searchsorted(t, time_now, side="right")) - 1, first), last)
        h = t[k + 1] - t[k]
        s = (time_now - t[k]) / h
        V, dV_dt = volumes_between_samples(V_s[:, k], V_s[:, k + 1], dV_s[:, k], dV_s[:, k + 1], velocity[k] * h, s, h)
        supply_now = P_s[:, k] + s * (P_s[:, k + 1] - P_s[:, k])
        for j in delayed:  # linear between samples, the first sample's value before t[0]
            supply_now[j] = np.interp(time_now - system.dead_times[j], t, P_s[j])
        return system.rates(y, supply_now, V, dV_dt, P_0)

    bends = set(_slope_changes(t, L).tolist())
    for row in ps:
        bends.update(_slope_changes(t, row).tolist())
    cut_times = {t[0], t[-1], *t[sorted(bends)]}
    for j in delayed:  # where a delayed input bends
        bent = [0, *sorted(set(_slope_changes(t, ps[j]).tolist()))]
        cut_times.update(x for x in t[bent] + system.dead_times[j] if t[0] < x < t[-1])
    # a dead-time cut that falls (to rounding) on a sample or another cut would make a segment of
    # almost no length, which LSODA refuses: merge cuts closer than a millionth of a sample interval
    close = 1e-6 * float(np.diff(t).min())
    cuts = []
    for x in sorted(cut_times):
        if not cuts or x - cuts[-1] > close:
            cuts.append(x)
    cuts[-1] = t[-1]
    y = system.initial_state(P_0, P_s[:, 0])
    P = np.empty((3, t.size))
    P[:, 0] = P_0
    for a, b in zip(cuts[:-1], cuts[1:], strict=True):
        first = int(np.searchsorted(t, a, side="right")) - 1
        last = max(int(np.searchsorted(t, b, side="left")) - 1, first)
        inside = np.flatnonzero((t > a) & (t <= b))
        # output at the samples inside, and at b itself to carry the state on (b may be a dead-time cut)
        t_out = t[inside] if inside.size and t[inside[-1]] == b else np.append(t[inside], b)
        sol = solve_ivp(rhs, (a, b), y, method=REPLAY_METHOD, t_eval=t_out, args=(first, last),
                        rtol=REPLAY_RTOL, atol=REPLAY_ATOL)
        if sol.status < 0:
            raise SolverError(f"the {REPLAY_METHOD} integrator failed between t = {a:.6g} s and {b:.6g} s: "
                              f"{sol.message}")
        P[:, inside] = sol.y[:3, :inside.size]
        y = sol.y[:, -1]
    p = P - P_ATM
    F = actuator_force(L, p[0], p[1], p[2], geometry, params, effects, np.append(velocity, velocity[-1]),
                       direction=series_direction(L, t))
    warnings = tuple(check_validity(L, p[0], p[1], p[2], geometry, params, along=t, axis="t",
                                    pressure_scale=float(np.abs(ps).max())))
    return Replay(t, L, p[0], p[1], p[2], F, warnings)
