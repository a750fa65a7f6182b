"""The actuator driving a load: a mass, a damper and an external force with supply-pressure histories.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..constants import P_ATM
from ..errors import (
    ComputeBudgetError,
    InvalidInputError,
    ModelDomainError,
    as_finite_array,
    as_gauge_pressure,
)
from ..model.effects import actuator_force
from ..model.geometry import Geometry
from ..model.parameters import IdentifiedParameters
from ..model.validity import ValidityWarning, check_validity, on_samples, validity_warning
from ..model.volumes import chamber_volumes, chamber_volumes_and_derivatives, empty_chamber_error
from .effects import SupplySystem
from .histories import Constant, History
from .integrate import SHORTEST_REDUCED_LENGTH, WARNING_SAMPLES, integrate
from .parameters import CHAMBERS, SupplyParameters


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
    external_force : F_ext(t) [N], a :mod:`~bifac3_model.supply.histories` object.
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
    effects : physical effects added to the force. Friction acts with the plate's velocity, a state
        of the integration: regularised Coulomb friction tanh(v / FRICTION_VELOCITY), the stick
        approximation (at rest it balances a net force up to F_fr; under one of dF < F_fr the plate
        creeps at FRICTION_VELOCITY artanh(dF / F_fr)): see "Direction of motion" in
        :mod:`bifac3_model.model.effects`.
    supply_effects : supply-side effects (:mod:`bifac3_model.supply.effects`), their states at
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
        F = actuator_force(L * one, p[0:1], p[1:2], p[2:3], geometry, params, effects, v)[0]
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
    t, y, stop = integrate(rhs, (0.0, duration), y0, t_eval, breakpoints=sorted(breaks),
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
    F = actuator_force(L, p[0], p[1], p[2], geometry, params, effects, y[n + 1])
    if stop is not None:
        stop, event = stop
        end = ("its fibre length L_f (fibres straight)", "the shortest modelled length",
               f"a length where a chamber has almost no volume left (under {EMPTY_CHAMBER_FRACTION:.1%} of its volume "
               "at the start: the central membrane's bulge reaches the axis)")[event]
        warnings.append(validity_warning("left_domain", f"the motion reached {end} at t = {stop:.4g} s; the simulation "
                                 "stops there", np.ones(1, dtype=bool), [stop], "t"))
    return Simulation(t, L, y[n + 1], F, p[0], p[1], p[2], supplies[0], supplies[1], supplies[2], tuple(warnings))


# --- replay of a recorded run --------------------------------------------------------------
