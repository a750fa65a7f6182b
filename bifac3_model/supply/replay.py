"""A recorded run replayed: the model driven by the measured length and supply pressures.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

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
from ..model.volumes import chamber_volumes_and_derivatives
from .adaptive_replay import FAILED_STEPS, MAX_STEPS_PER_INTERVAL, SHORTEST_STEP, replay_intervals
from .effects import SupplySystem
from .integrate import SHORTEST_REDUCED_LENGTH
from .parameters import SupplyParameters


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


REPLAY_METHOD = "RODAS4"
"""Integrator of the replay: the Rosenbrock method RODAS4, adaptive, compiled
(:mod:`bifac3_model.supply.adaptive_replay`)."""
REPLAY_RTOL = 1e-8
"""Relative tolerance of the replay's integrator [-] (its absolute tolerance is REPLAY_ATOL)."""
REPLAY_ATOL = 1e-3
"""Absolute tolerance of the replay's integrator on the chamber pressures [Pa]."""
STEPS_PER_CALL = 2000
"""Steps of the compiled integrator between two looks at the clock (``max_wall_time``), at least: a
few milliseconds [-]."""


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
    the membrane geometry out of the integrator's inner loop; at the samples V is exact.

    The integrator (REPLAY_METHOD) is RODAS4, a Rosenbrock method of order 4, L-stable, with an
    embedded solution of order 3 for its step-size control, compiled
    (:mod:`~bifac3_model.supply.adaptive_replay`), with the tolerances REPLAY_RTOL and REPLAY_ATOL
    on every state. Its steps stay within a sample interval, the last one landing on the next
    sample, and none straddles a cut: a sample where an input bends, or the time a valve's dead
    time after a bend of its supply (between samples, or on one); at a cut the step size is chosen
    afresh (a noisy recording bends at every sample). Global error, measured against Radau at rtol
    1e-10 on the same equations (``tests/model/test_adaptive_replay.py``): 6e-4 Pa on a noise-free
    0.3 s step at 1 kHz; 0.001 to 0.07 Pa on the synthetic bench's noisy records with any one
    supply effect, at 1 and 2 kHz, the largest where a chamber following the noisy supply meets a
    corner of the rates (the flow function's laminar segment); 5e-11 of the absolute pressure
    over 250 one-sample intervals of a moving closed chamber. (The solve_ivp LSODA replay it
    replaced: 0.03 Pa, up to 0.13 Pa, 5e-6.) Computing time on one core, the kernel cached
    (``benchmarks/bench_replay.py``, two runs): 7-9 ms for a noisy 0.3 s run at 1 kHz, 9-18 ms with
    heat exchange, valves or tubes, 14-33 ms at 2 kHz (the LSODA replay: 0.46-1.6 s and 0.94-3.3 s).
    ``max_wall_time`` is looked at between sample intervals, every STEPS_PER_CALL steps.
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

    restart = np.zeros(t.size, dtype=np.int64)  # samples where an input bends: the step size starts afresh
    restart[0] = 1
    restart[_slope_changes(t, L)] = 1
    for row in ps:
        restart[_slope_changes(t, row)] = 1
    # where a delayed input bends (and where it starts to move, t[0] + dead_time): cuts between samples,
    # except those that fall (to rounding) on a sample, which restart there; a millionth of a sample
    # interval apart counts as the same time
    close = 1e-6 * float(np.diff(t).min())
    inner = []
    for j in delayed:
        bent = [0, *_slope_changes(t, ps[j]).tolist()]
        for x in t[bent] + system.dead_times[j]:
            if not t[0] < x < t[-1]:
                continue
            k = int(np.searchsorted(t, x))  # t[k - 1] < x <= t[k]
            nearest = k if t[k] - x < x - t[k - 1] else k - 1
            if abs(t[nearest] - x) <= close:
                restart[nearest] = 1
            else:
                inner.append(x)
    inner_cuts = []
    for x in sorted(inner):
        if not inner_cuts or x - inner_cuts[-1] > close:
            inner_cuts.append(x)
    y = np.ascontiguousarray(system.initial_state(P_0, P_s[:, 0]))
    P = np.empty((3, t.size))
    P[:, 0] = P_0
    control = np.zeros(2)
    cursor = np.zeros(4, dtype=np.int64)
    # C order throughout: the kernel is compiled for it (one signature, cached)
    arrays = tuple(np.ascontiguousarray(a) for a in (t, V_s, dV_s, velocity, P_s, P_0, system.params, system.layout,
                                                       restart, np.array(inner_cuts, dtype=float)))
    while cursor[0] < t.size - 1:  # the compiled integrator, looking at the clock every STEPS_PER_CALL steps
        reached = replay_intervals(P, y, control, cursor, *arrays, REPLAY_RTOL, REPLAY_ATOL, STEPS_PER_CALL)
        if reached < 0:
            at = float(control[1])
            j = min(max(int(np.searchsorted(t, at, side="right")) - 1, 0), t.size - 2)
            why = (f"more than {MAX_STEPS_PER_INTERVAL} steps in one sample interval" if reached == FAILED_STEPS else
                   f"the step size fell below {SHORTEST_STEP:g} of the sample interval at t = {at:.6g} s (the "
                   "state left the finite numbers, or its error would not come within the tolerance)")
            raise SolverError(f"the {REPLAY_METHOD} integrator failed between t = {t[j]:.6g} s and {t[j + 1]:.6g} s: "
                              f"{why}")
        if deadline is not None and reached < t.size - 1 and time.perf_counter() > deadline:
            raise ComputeBudgetError(
                f"the replay needs more than {max_wall_time:g} s of computing time (stopped at t = "
                f"{t[reached]:.4g} s); replay a shorter part of the run")
    p = P - P_ATM
    F = actuator_force(L, p[0], p[1], p[2], geometry, params, effects, np.append(velocity, velocity[-1]),
                       direction=series_direction(L, t))
    warnings = tuple(check_validity(L, p[0], p[1], p[2], geometry, params, along=t, axis="t",
                                    pressure_scale=float(np.abs(ps).max())))
    return Replay(t, L, p[0], p[1], p[2], F, warnings)
