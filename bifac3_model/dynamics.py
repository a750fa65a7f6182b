"""Supply dynamics, eq. (5), the isometric step response (Table 1) and the actuator driving a load.

Each chamber k in (c, i, e) obeys the polytropic continuity equation, eq. (5)::

    dP_k/dt = gamma R_G T_0 / V_k (P_k / P_0k)^((gamma-1)/gamma) G_k  -  gamma P_k / V_k dV_k/dt

with absolute pressures P, the ISO 6358 port flow G_k of :mod:`bifac3_model.flow`, the
chamber volumes V_k(L) of :mod:`bifac3_model.volumes` (dead volumes included) and
P_0k, T_0 the initial state of the chamber. The force block uses gauge pressures.

The supply ODE is stiff near equilibrium (laminar region of the port flow) and, with a
load, couples to a mechanical oscillator: it is integrated with an implicit method
(``Radau`` by default); a solver failure raises :class:`SolverError` with the solver's
message.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ._lazy import lazy_function
from .constants import P_ATM, R_AIR, T_AMBIENT
from .errors import (
    ComputeBudgetError,
    InvalidInputError,
    ModelDomainError,
    SolverError,
    as_finite_array,
    as_gauge_pressure,
)
from .flow import DEFAULT_LAMINAR_RATIO, DEFAULT_SUBSONIC_INDEX, check_flow_parameters
from .forces import NO_CORRECTION, IdentifiedParameters, OperatingPoints, _force, pressure_gradient
from .geometry import Geometry
from .histories import Constant, History
from .modes import mode_pressures
from .supply_effects import SupplySystem
from .validity import ValidityWarning, _warning, check_validity, on_samples
from .volumes import (
    DeadVolumes,
    chamber_volumes,
    chamber_volumes_and_derivatives,
    empty_chamber_error,
    volumes_between_samples,
)

solve_ivp = lazy_function("scipy.integrate", "solve_ivp")

CHAMBERS = ("c", "i", "e")



@dataclass(frozen=True)
class SupplyParameters:
    """Pneumatic parameters of the supply side (not given in the paper; see the preset).

    Parameters
    ----------
    conductance_c, conductance_i, conductance_e : sonic conductance C of each port
        [m^3/(s Pa)].
    critical_pressure_ratio : b of ISO 6358, shared by the three ports [-].
    polytropic_index : gamma of eq. (5), 1 (isothermal) to 1.4 (adiabatic) [-].
    dead_volumes : constant volumes added to each chamber [m^3].
    subsonic_index : m of ISO 6358 (0.5 reproduces eqs. (1), (3)) [-].
    laminar_ratio : pressure ratio above which the flow is laminar [-].
    """

    conductance_c: float
    conductance_i: float
    conductance_e: float
    critical_pressure_ratio: float = 0.5
    polytropic_index: float = 1.4
    dead_volumes: DeadVolumes = field(default_factory=DeadVolumes)
    subsonic_index: float = DEFAULT_SUBSONIC_INDEX
    laminar_ratio: float = DEFAULT_LAMINAR_RATIO

    def __post_init__(self) -> None:
        for name in ("conductance_c", "conductance_i", "conductance_e"):
            value = float(as_finite_array(name, getattr(self, name)))
            if value < 0:
                raise InvalidInputError(name, f"must be >= 0 m^3/(s Pa); got {value!r}")
            object.__setattr__(self, name, value)
        for name in ("critical_pressure_ratio", "polytropic_index", "subsonic_index", "laminar_ratio"):
            object.__setattr__(self, name, float(as_finite_array(name, getattr(self, name))))
        check_flow_parameters(self.critical_pressure_ratio, self.subsonic_index, self.laminar_ratio)
        if not 1.0 <= self.polytropic_index <= 1.4:
            raise InvalidInputError("polytropic_index", f"must lie in [1, 1.4] for air; got {self.polytropic_index!r}")

    @property
    def conductances(self) -> np.ndarray:
        return np.array([self.conductance_c, self.conductance_i, self.conductance_e])

    def as_dict(self) -> dict:
        return {
            "conductance_c": self.conductance_c,
            "conductance_i": self.conductance_i,
            "conductance_e": self.conductance_e,
            "critical_pressure_ratio": self.critical_pressure_ratio,
            "polytropic_index": self.polytropic_index,
            "dead_volume_c": self.dead_volumes.c,
            "dead_volume_i": self.dead_volumes.i,
            "dead_volume_e": self.dead_volumes.e,
            "subsonic_index": self.subsonic_index,
            "laminar_ratio": self.laminar_ratio,
        }


def pressure_rates(P, P_supply, V, dV_dt, supply: SupplyParameters, P_0) -> np.ndarray:
    """dP/dt of the three chambers, eq. (5) [Pa/s] (absolute pressures [Pa], volumes [m^3]): the
    supply's state equations (:class:`~bifac3_model.supply_effects.SupplySystem`) without effects."""
    return SupplySystem(supply).rates(P, P_supply, V, dV_dt, P_0)


def chamber_mass(P, V, P_0, polytropic_index: float) -> np.ndarray:
    """Air mass in a chamber [kg] whose temperature follows the polytrope from (P_0, T_0)."""
    T = T_AMBIENT * (np.asarray(P) / P_0) ** ((polytropic_index - 1.0) / polytropic_index)
    return np.asarray(P) * np.asarray(V) / (R_AIR * T)


def mode_supply_pressures(mode: str, supply_pressure: float) -> np.ndarray:
    """Gauge supply pressures (p_sc, p_si, p_se) of an operating mode [Pa]."""
    return np.array(mode_pressures(mode, supply_pressure))


def _solve(rhs, t_span, y0, t_eval, breakpoints=(), events=None, method="Radau", **options):
    """solve_ivp over the segments between breakpoints -> (t, y, (time, index) of the terminal event that
    stopped it, or None); raise SolverError on failure."""
    t0, t1 = t_span
    cuts = sorted({t0, t1, *[b for b in breakpoints if t0 < b < t1]})
    ts, ys, term = [], [], None
    y = np.asarray(y0, dtype=float)
    for a, b in zip(cuts[:-1], cuts[1:], strict=True):
        seg_eval = t_eval[(t_eval >= a) & (t_eval <= b)] if t_eval is not None else None
        if seg_eval is not None and ts and seg_eval.size and seg_eval[0] == ts[-1][-1]:
            seg_eval = seg_eval[1:]
        try:
            sol = solve_ivp(rhs, (a, b), y, method=method, t_eval=seg_eval, events=events, dense_output=True,
                            **options)
        except ValueError as exc:  # scipy's own check of a state that became infinite or NaN
            raise SolverError(f"the {method} integrator failed between t = {a:.6g} s and {b:.6g} s: {exc} (the "
                              "inputs drive the model out of its range: check the forces and pressures)") from None
        if sol.status < 0:
            raise SolverError(f"the {method} integrator failed at t = {sol.t[-1]:.6g} s: {sol.message}")
        ts.append(sol.t)
        ys.append(sol.y)
        if sol.status == 1:  # a terminal event
            term = next((float(e[0]), k) for k, e in enumerate(sol.t_events) if e.size)
            break
        # the next segment starts from the state at b: a sample there, else the solver's own dense
        # output (the first version integrated the whole segment again from its last sample's
        # state: a supply step between samples gave another trajectory than one on a sample)
        y = sol.y[:, -1] if seg_eval is not None and seg_eval.size and seg_eval[-1] == b else sol.sol(b)
    return np.concatenate(ts), np.concatenate(ys, axis=1), term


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


WARNING_SAMPLES = 2001
"""Samples on which :func:`simulate` looks for validity warnings, at least (with the ones asked for)."""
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


def _actuator_force(L, p_c, p_i, p_e, geometry, params, effects=(), v=0.0) -> np.ndarray:
    """Force the actuator exerts [N]: eq. (21), plus the physical ``effects`` (measurement effects
    describe a test bench and are left out)."""
    if not effects:
        return _force(OperatingPoints(*np.broadcast_arrays(L, p_c, p_i, p_e)), geometry, params)
    from .effects import augmented_force

    return augmented_force(L, p_c, p_i, p_e, geometry, params, effects, measured=False,
                           velocity=np.broadcast_to(np.asarray(v, dtype=float), np.shape(L)))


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
    :mod:`bifac3_model.batch_steps` (the tolerances of LSODA here before: relative 1e-8, 1e-3 Pa;
    t99 within 0.001 ms of it on the preset), the samples on each step's cubic Hermite interpolant;
    ``method`` names a :func:`scipy.integrate.solve_ivp` method instead (``"LSODA"`` switches to its
    implicit BDF branch when the laminar region makes the chambers stiff).
    ``effects`` - physical effects of :mod:`bifac3_model.effects` added to the force.
    ``supply_effects`` - supply-side effects (:mod:`bifac3_model.supply_effects`): the response is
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
    F_final = float(_actuator_force(np.array([L]), *p_final[:, None], geometry, params, effects)[0])

    system, still = SupplySystem(supply), np.zeros(3)

    def rhs(_t, P):
        return system.rates(P, P_supply, V, still, P_0)  # eq. (5), as pressure_rates

    def run(t_eval):
        if not supply_effects and method is None:
            from .batch_steps import isometric_samples  # it imports this module

            return t_eval, isometric_samples(supply, P_supply, V, t_eval)
        if not supply_effects:
            return _solve(rhs, (0.0, duration), P_0, t_eval, method=method, rtol=1e-8, atol=1e-3)[:2]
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
        F = _actuator_force(np.full_like(t, L), p[0], p[1], p[2], geometry, params, effects)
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
    from .forces import operating_points, regulated_stiffness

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


@dataclass(frozen=True)
class Load:
    """Mechanical system on the moving end plate (the other plate is fixed).

    Equation of motion of the plate distance L::

        M L'' = F_ext(t) - F(L, p) - k_s (L - L_s) - c_s L'

    F is the actuator force (tensile positive, so it pulls L shorter); F_ext extends.

    Parameters
    ----------
    mass : moving mass M, plate included [kg].
    stiffness : spring rate k_s [N/m].  spring_length : free length L_s of that spring [m].
    damping : viscous damping c_s [N s/m].
    external_force : F_ext(t) [N], a :mod:`~bifac3_model.histories` object.
    """

    mass: float
    stiffness: float = 0.0
    spring_length: float = 0.0
    damping: float = 0.0
    external_force: History = field(default_factory=lambda: Constant(0.0))

    def __post_init__(self) -> None:
        for name in ("mass", "stiffness", "spring_length", "damping"):
            object.__setattr__(self, name, float(as_finite_array(name, getattr(self, name))))
        if self.mass <= 0:
            raise InvalidInputError("mass", f"must be positive; got {self.mass!r} kg")
        for name in ("stiffness", "damping", "spring_length"):
            if getattr(self, name) < 0:
                raise InvalidInputError(name, f"must be >= 0; got {getattr(self, name)!r}")


@dataclass(frozen=True)
class Simulation:
    """Time series of the actuator driving a load.

    Attributes
    ----------
    t [s], L [m], v = dL/dt [m/s], F [N], p_c, p_i, p_e [Pa gauge], p_sc, p_si, p_se supply
    pressures [Pa gauge]; warnings: validity warnings met along the way (including
    ``left_domain`` when the motion reached L_f or the shortest modelled length and the
    simulation stopped there).
    """

    t: np.ndarray
    L: np.ndarray
    v: np.ndarray
    F: np.ndarray
    p_c: np.ndarray
    p_i: np.ndarray
    p_e: np.ndarray
    p_sc: np.ndarray
    p_si: np.ndarray
    p_se: np.ndarray
    warnings: tuple[ValidityWarning, ...]


SHORTEST_REDUCED_LENGTH = 0.05
"""Shortest L/L_f a simulation may reach (the arc is then almost a full circle)."""
EMPTY_CHAMBER_FRACTION = 1e-3
"""A simulation stops where a chamber keeps less than this fraction of its volume at L0. A chamber's
pressure rate grows as 1/V, and an integrator step cannot end at V = 0 exactly: the event must lie at a
positive volume, or the steps shrink to nothing at the zero (seen on some machines)."""


def simulate(geometry: Geometry, params: IdentifiedParameters, supply: SupplyParameters, load: Load, *,
             supply_pressures: dict[str, History], duration: float, L0: float, v0: float = 0.0,
             initial_pressures: tuple[float, float, float] | None = None, n_samples: int = 1001,
             method: str = "Radau", max_wall_time: float | None = None, effects=(),
             supply_effects=()) -> Simulation:
    """Simulate the actuator driving ``load`` under supply-pressure histories.

    Parameters
    ----------
    supply_pressures : {"c": history, "i": history, "e": history} of gauge supply pressures
        [Pa]; a port left out is connected to the exhaust (0 Pa).
    duration : simulated time [s].  L0, v0 : initial plate distance [m] and velocity [m/s].
    initial_pressures : gauge chamber pressures at t = 0 [Pa]; default ambient.
    max_wall_time : computing-time budget [s]; :class:`ComputeBudgetError` past it.
    effects : physical effects added to the force (friction uses the plate velocity).
    supply_effects : supply-side effects (:mod:`bifac3_model.supply_effects`), their states at
        rest at t = 0 (valves passing the supply pressure of t = 0, tubes at their chamber's
        pressure, gas at ambient temperature); a valve's dead time reads the history earlier.

    States (P_c, P_i, P_e, the supply effects' states, L, v) are integrated with an implicit
    method. The run stops early, with a ``left_domain`` warning, if L reaches L_f (fibres
    straight), SHORTEST_REDUCED_LENGTH * L_f, or a length where a chamber has almost no volume left
    (EMPTY_CHAMBER_FRACTION of its volume at L0: the central membrane's bulge reaches the axis; at L0
    already: ModelDomainError).
    """
    unknown = set(supply_pressures) - set(CHAMBERS)
    if unknown:
        raise InvalidInputError("supply_pressures", f"has unknown ports {sorted(unknown)}; use 'c', 'i', 'e'")
    histories = [supply_pressures.get(k, Constant(0.0)) for k in CHAMBERS]
    duration = float(as_finite_array("duration", duration))
    if duration <= 0:
        raise InvalidInputError("duration", f"must be positive; got {duration!r} s")
    L0 = float(as_finite_array("L0", L0))
    v0 = float(as_finite_array("v0", v0))
    L_f = geometry.L_f
    L_min = SHORTEST_REDUCED_LENGTH * L_f
    if not L_min < L0 < L_f:
        raise ModelDomainError("L0", f"= {L0!r} m must lie strictly between {L_min:.4g} m and L_f = {L_f!r} m")
    p0 = np.zeros(3) if initial_pressures is None else np.array(
        [float(as_gauge_pressure(f"initial_pressures[{k}]", v)) for k, v in enumerate(initial_pressures)])
    if not 10 <= n_samples <= 200_001:
        raise InvalidInputError("n_samples", f"must lie in [10, 200001]; got {n_samples!r}")
    P_0 = p0 + P_ATM
    dead = supply.dead_volumes
    V0 = chamber_volumes(L0, geometry, dead)
    if (V0 <= 0).any():
        raise empty_chamber_error(L0, V0)
    one = np.ones(1)
    system = SupplySystem(supply, supply_effects)
    n = system.n_states  # index of L in the state vector; v follows

    def supply_at(t):  # what each valve receives: its history, dead_time earlier
        return np.array([h(t - d) for h, d in zip(histories, system.dead_times, strict=True)], dtype=float) + P_ATM

    deadline = None if max_wall_time is None else time.perf_counter() + max_wall_time

    def rhs(t, y):
        if deadline is not None and time.perf_counter() > deadline:
            raise ComputeBudgetError(
                f"the simulation needs more than {max_wall_time:g} s of computing time (stopped at t = {t:.4g} s "
                "of simulated time); shorten `duration` or use smoother supply histories")
        L, v = y[n], y[n + 1]
        L = min(L, L_f)
        V, dV = chamber_volumes_and_derivatives(L, geometry, dead)
        dy = system.rates(y[:n], supply_at(t), V, dV * v, P_0)
        p = y[:3] - P_ATM
        F = _actuator_force(L * one, p[0:1], p[1:2], p[2:3], geometry, params, effects, v)[0]
        a = (load.external_force(t) - F - load.stiffness * (L - load.spring_length) - load.damping * v) / load.mass
        return np.concatenate([dy, [v, a]])

    def reached_full_length(_t, y):
        return y[n] - L_f * (1 - 1e-9)

    def reached_shortest(_t, y):
        return y[n] - L_min

    V_stop = EMPTY_CHAMBER_FRACTION * V0

    def emptied_a_chamber(_t, y):  # the central membrane's bulge reaches the axis (empty_chamber_error)
        return float((chamber_volumes(min(y[n], L_f), geometry, dead) - V_stop).min())

    reached_full_length.terminal = reached_shortest.terminal = emptied_a_chamber.terminal = True

    breaks = {b for h in (*histories, load.external_force) for b in h.breakpoints}
    breaks |= {b + d for h, d in zip(histories, system.dead_times, strict=True) if d > 0 for b in h.breakpoints}
    t_samples = np.linspace(0.0, duration, n_samples)
    # the warnings are found on at least WARNING_SAMPLES samples, whatever the samples returned
    t_eval = np.union1d(t_samples, np.linspace(0.0, duration, WARNING_SAMPLES))
    y0 = np.concatenate([system.initial_state(P_0, supply_at(0.0)), [L0, v0]])
    atol = np.concatenate([np.full(3, 1.0), np.full(n - 3, 1.0), [1e-9, 1e-7]])  # Pa, K or Pa, m, m/s
    t, y, stop = _solve(rhs, (0.0, duration), y0, t_eval, breakpoints=sorted(breaks),
                        events=[reached_full_length, reached_shortest, emptied_a_chamber], method=method, rtol=1e-6,
                        atol=atol)
    p = y[:3] - P_ATM
    L = np.minimum(y[n], L_f)
    supplies = np.array([h(t) for h in histories], dtype=float).reshape(3, -1)
    warnings = check_validity(L, p[0], p[1], p[2], geometry, params, along=t, axis="t",
                              pressure_scale=float(np.abs(supplies).max()))
    keep = np.isin(t, t_samples)  # back to the samples asked for (the run may have stopped early)
    t, y, p, L, supplies = t[keep], y[:, keep], p[:, keep], L[keep], supplies[:, keep]
    warnings = [on_samples(w, t) for w in warnings]
    F = _actuator_force(L, p[0], p[1], p[2], geometry, params, effects, y[n + 1])
    if stop is not None:
        stop, event = stop
        end = ("its fibre length L_f (fibres straight)", "the shortest modelled length",
               f"a length where a chamber has almost no volume left (under {EMPTY_CHAMBER_FRACTION:.1%} of its volume "
               "at the start: the central membrane's bulge reaches the axis)")[event]
        warnings.append(_warning("left_domain", f"the motion reached {end} at t = {stop:.4g} s; the simulation "
                                 "stops there", np.ones(1, dtype=bool), [stop], "t"))
    return Simulation(t, L, y[n + 1], F, p[0], p[1], p[2], supplies[0], supplies[1], supplies[2], tuple(warnings))


# --- replay of a recorded run --------------------------------------------------------------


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
    effects : physical effects added to the force (friction takes dL/dt).
    supply_effects : supply-side effects (:mod:`bifac3_model.supply_effects`); their states start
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
    F = _actuator_force(L, p[0], p[1], p[2], geometry, params, effects, np.append(velocity, velocity[-1]))
    warnings = tuple(check_validity(L, p[0], p[1], p[2], geometry, params, along=t, axis="t",
                                    pressure_scale=float(np.abs(ps).max())))
    return Replay(t, L, p[0], p[1], p[2], F, warnings)
