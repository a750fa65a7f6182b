"""Supply-side effects the paper's supply model leaves out, and the state equations that carry them.

The paper's supply block (section 3.1) is one ISO 6358 port per chamber, eqs. (1)-(4), fed by the
pressure upstream of the port, and the polytropic continuity equation, eq. (5). A real bench adds:

* ``valve_K`` - the valve between the recorded supply pressure and port K is not instantaneous: the
  port sees the recorded supply pressure ``dead_time`` later [s], through a first-order opening of
  time constant ``opening_time`` [s]: d p_v/dt = (p_s(t - dead_time) - p_v) / opening_time.
* ``tubing_K`` - a tube between valve and port: a node of ``volume`` [m^3] (isothermal: thin tubes
  exchange heat fast) fed through the port's conductance and emptying into the chamber through the
  tube's own sonic ``conductance`` [m^3/(s Pa)] (same flow function as the port).
* ``leak_K`` - chamber K leaks to the atmosphere through a sonic ``conductance`` [m^3/(s Pa)].
* ``leak_ci``, ``leak_ie`` - gas crosses a membrane's clamp between neighbouring chambers (central
  and intermediate, intermediate and external) through a sonic ``conductance`` [m^3/(s Pa)].
* ``heat_exchange`` - the gas is adiabatic (gamma = 1.4) and exchanges heat with the walls, held at
  ambient temperature, with a thermal ``time_constant`` [s]: the chamber gets a temperature state,
  eq. (5) becomes the energy balance below, and the effective polytropic index moves from 1.4
  (fast transients) towards 1 (slow ones) during a transient.
* ``exhaust_K`` - port K exhausts through a different conductance than it fills: ``ratio`` [-] times
  the filling conductance when the gas leaves the chamber.
* ``droop_K`` - the supply pressure measured upstream of the valve sags under the port's own
  filling flow: the port sees p_s - ``resistance`` G [Pa s/kg] (resolved by secant iterations).

Energy balance with heat exchange (T_0 ambient, inflow at T_0, outflow at the chamber's T)::

    dP/dt = gamma R (T_0 G_in - T G_out) / V - gamma P dV/dt / V + P (T_0 - T) / (T tau)
    dT/dt = T (dP/dt / P + dV/dt / V - (G_in - G_out) R T / (P V))

Initial state at rest (the replay's convention): chamber gas at ambient temperature, a tube at its
chamber's pressure, a valve passing the supply pressure it is given at the first sample.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .constants import P_ATM, R_AIR, T_AMBIENT
from .errors import InvalidInputError, as_finite_array
from .flow import port_mass_flow

PORTS = ("c", "i", "e")
ADIABATIC_INDEX = 1.4
"""gamma of air, used by the energy balance of ``heat_exchange`` [-]."""
DROOP_ITERATIONS = 4
"""Secant iterations resolving G = G_port(p_s - resistance G) (exact in one for a choked port, where
G is linear in the upstream pressure)."""


@dataclass(frozen=True)
class SupplyEffectSpec:
    """One candidate supply-side effect: parameters, their SI units, plausible ranges and story."""

    name: str
    params: tuple[str, ...]
    units: tuple[str, ...]
    bounds: tuple[tuple[float, float], ...]
    scales: tuple[float, ...]
    description: str


_NAMES = {"c": "central", "i": "intermediate", "e": "external"}
_SPECS = [
    *[SupplyEffectSpec(f"valve_{k}", ("dead_time", "opening_time"), ("s", "s"), ((0.0, 0.1), (1e-5, 0.1)),
                       (2e-3, 2e-3),
                       f"The valve of the {_NAMES[k]} port: the port sees the recorded supply pressure dead_time "
                       "later, through a first-order opening of time constant opening_time.") for k in PORTS],
    *[SupplyEffectSpec(f"tubing_{k}", ("volume", "conductance"), ("m^3", "m^3/(s Pa)"), ((1e-8, 1e-3), (1e-10, 1e-5)),
                       (1e-5, 3e-8),
                       f"A tube between the valve and the {_NAMES[k]} port: a volume filled through the port's "
                       "conductance, emptying into the chamber through the tube's own conductance.") for k in PORTS],
    *[SupplyEffectSpec(f"leak_{k}", ("conductance",), ("m^3/(s Pa)",), ((0.0, 1e-7),), (1e-10,),
                       f"The {_NAMES[k]} chamber leaks to the atmosphere (a seal, a fitting).") for k in PORTS],
    SupplyEffectSpec("leak_ci", ("conductance",), ("m^3/(s Pa)",), ((0.0, 1e-7),), (1e-10,),
                     "Gas crosses the central membrane's clamp between the central and intermediate chambers."),
    SupplyEffectSpec("leak_ie", ("conductance",), ("m^3/(s Pa)",), ((0.0, 1e-7),), (1e-10,),
                     "Gas crosses the intermediate membrane's clamp between the intermediate and external chambers."),
    SupplyEffectSpec("heat_exchange", ("time_constant",), ("s",), ((1e-3, 1e3),), (0.1,),
                     "The chamber gas is adiabatic and exchanges heat with the walls (at ambient temperature) with "
                     "a thermal time constant: the effective polytropic index falls from 1.4 towards 1 during a "
                     "transient. Replaces the fixed polytropic index of eq. (5)."),
    *[SupplyEffectSpec(f"exhaust_{k}", ("ratio",), ("-",), ((0.05, 20.0),), (0.1,),
                       f"The {_NAMES[k]} port exhausts through ratio times its filling conductance.") for k in PORTS],
    *[SupplyEffectSpec(f"droop_{k}", ("resistance",), ("Pa s/kg",), ((0.0, 1e10),), (1e8,),
                       f"The supply pressure of the {_NAMES[k]} port sags under the port's own flow: the port "
                       "sees p_s - resistance G.") for k in PORTS],
]
SUPPLY_LIBRARY: dict[str, SupplyEffectSpec] = {s.name: s for s in _SPECS}
"""The named supply-side effects, by name."""


@dataclass(frozen=True)
class SupplyEffect:
    """A supply-side effect with its parameter values (SI, units in SUPPLY_LIBRARY[name].units)."""

    name: str
    values: tuple[float, ...]

    def __post_init__(self) -> None:
        if self.name not in SUPPLY_LIBRARY:
            raise InvalidInputError("name", f"{self.name!r} is not a known supply effect; known: "
                                    f"{', '.join(SUPPLY_LIBRARY)}")
        spec = SUPPLY_LIBRARY[self.name]
        values = tuple(float(v) for v in as_finite_array("values", self.values).ravel())
        if len(values) != len(spec.params):
            raise InvalidInputError("values", f"{self.name} takes {len(spec.params)} parameters "
                                    f"({', '.join(spec.params)}); got {len(values)}")
        for v, (lo, hi), pname, unit in zip(values, spec.bounds, spec.params, spec.units, strict=True):
            if not lo <= v <= hi:
                raise InvalidInputError(pname, f"of {self.name} = {v!r} {unit} lies outside its plausible range "
                                        f"[{lo:g}, {hi:g}] {unit}")
        object.__setattr__(self, "values", values)

    @property
    def params(self) -> dict[str, float]:
        return dict(zip(SUPPLY_LIBRARY[self.name].params, self.values, strict=True))

    def as_dict(self) -> dict:
        return {"name": self.name, "params": self.params}


class SupplySystem:
    """The supply side's state equations for a set of supply effects.

    State vector: the three absolute chamber pressures P_c, P_i, P_e [Pa]; then, with
    ``heat_exchange``, the three gas temperatures [K]; then the absolute pressure of each tube
    [Pa] and the absolute pressure passed by each valve [Pa], in port order, for the ports that
    have one. :meth:`rates` is eq. (5) (or the energy balance) with every effect's flows.

    :meth:`stack` makes one system of many parameter sets with the same effects (a leading batch
    axis on every state and parameter), for integrating many runs or parameter sets at once.
    """

    def __init__(self, supply, effects=()):
        by_name: dict[str, SupplyEffect] = {}
        for e in effects:
            if not isinstance(e, SupplyEffect):
                raise InvalidInputError("supply_effects", f"must be SupplyEffect objects; got {e!r}")
            if e.name in by_name:
                raise InvalidInputError("supply_effects", f"names {e.name} twice")
            by_name[e.name] = e
        self.effects = tuple(by_name.values())
        p = {n: e.values for n, e in by_name.items()}
        self.conductances = supply.conductances
        self.b, self.m, self.r_lam = supply.critical_pressure_ratio, supply.subsonic_index, supply.laminar_ratio
        self.gamma = supply.polytropic_index
        self.heat_time_constant = p["heat_exchange"][0] if "heat_exchange" in p else None
        self.tubed = [k for k, port in enumerate(PORTS) if f"tubing_{port}" in p]
        self.tube_volume = np.array([p[f"tubing_{PORTS[k]}"][0] for k in self.tubed])
        self.tube_conductance = np.array([p[f"tubing_{PORTS[k]}"][1] for k in self.tubed])
        self.valved = [k for k, port in enumerate(PORTS) if f"valve_{port}" in p]
        self.dead_times = np.array([p[f"valve_{port}"][0] if f"valve_{port}" in p else 0.0 for port in PORTS])
        self.opening_time = np.array([p[f"valve_{PORTS[k]}"][1] for k in self.valved])
        self.leak = np.array([p[f"leak_{port}"][0] if f"leak_{port}" in p else 0.0 for port in PORTS])
        self.leak_ci = p["leak_ci"][0] if "leak_ci" in p else 0.0
        self.leak_ie = p["leak_ie"][0] if "leak_ie" in p else 0.0
        self.exhaust_ratio = np.array([p[f"exhaust_{port}"][0] if f"exhaust_{port}" in p else 1.0 for port in PORTS])
        self.droop = np.array([p[f"droop_{port}"][0] if f"droop_{port}" in p else 0.0 for port in PORTS])
        self._layout()

    def _layout(self) -> None:
        self._has_exhaust = bool(np.any(self.exhaust_ratio != 1.0))
        self._has_leak = bool(np.any(self.leak))
        self._has_cross_leak = bool(np.any(self.leak_ci) or np.any(self.leak_ie))
        self._has_droop = bool(np.any(self.droop))
        heat = 3 if self.heat_time_constant is not None else 0
        self._T = slice(3, 3 + heat)
        self._tube = slice(3 + heat, 3 + heat + len(self.tubed))
        self._valve = slice(self._tube.stop, self._tube.stop + len(self.valved))
        self.n_states = self._valve.stop

    @classmethod
    def stack(cls, systems) -> SupplySystem:
        """One system of B parameter sets: every parameter gets a leading axis of length B (scalars
        become (B, 1)), and states, inputs and volumes are then (B, ...) arrays. The systems must
        carry the same effects (the same state layout)."""
        systems = list(systems)
        first = systems[0]
        names = [e.name for e in first.effects]
        if any([e.name for e in s.effects] != names for s in systems):
            raise InvalidInputError("systems", "must all carry the same supply effects, in the same order")
        out = object.__new__(cls)
        out.effects, out.tubed, out.valved = first.effects, first.tubed, first.valved

        def col(name):
            return np.array([np.atleast_1d(np.asarray(getattr(s, name), dtype=float)) for s in systems])

        for name in ("conductances", "b", "m", "r_lam", "gamma", "tube_volume", "tube_conductance", "dead_times",
                     "opening_time", "leak", "leak_ci", "leak_ie", "exhaust_ratio", "droop"):
            setattr(out, name, col(name))
        out.heat_time_constant = None if first.heat_time_constant is None else col("heat_time_constant")
        out._layout()
        return out

    def initial_state(self, P_0: np.ndarray, P_supply_0: np.ndarray) -> np.ndarray:
        """At rest: ambient temperature, tubes at their chamber's pressure, valves passing the supply
        pressure of the first sample (absolute pressures [Pa]; (..., 3) arrays)."""
        P_0 = np.asarray(P_0, dtype=float)
        y = np.empty(P_0.shape[:-1] + (self.n_states,))
        y[..., :3] = P_0
        y[..., self._T] = T_AMBIENT
        y[..., self._tube] = P_0[..., self.tubed]
        y[..., self._valve] = np.asarray(P_supply_0, dtype=float)[..., self.valved]
        return y

    def _orifice(self, P_up_side, P_down_side, conductance):
        return port_mass_flow(P_up_side, P_down_side, conductance, self.b, self.m, self.r_lam)

    def _port_flow(self, P_upstream, P_node, conductance):
        """Flow through the ports into their nodes, with the exhaust ratio and the supply droop."""
        C = np.where(P_upstream >= P_node, conductance, conductance * self.exhaust_ratio) if self._has_exhaust \
            else conductance
        if not self._has_droop:
            return self._orifice(P_upstream, P_node, C)

        def residual(G):  # the droop acts on filling flow only: an exhausting port does not draw on the supply
            return self._orifice(np.maximum(P_upstream - self.droop * np.maximum(G, 0.0), 1.0), P_node, C) - G

        G0 = self._orifice(P_upstream, P_node, C)
        r0 = residual(G0)
        G1 = G0 + r0
        for _ in range(DROOP_ITERATIONS):
            r1 = residual(G1)
            step = r1 - r0
            safe = np.abs(step) > 1e-300
            G_next = np.where(safe, G1 - r1 * (G1 - G0) / np.where(safe, step, 1.0), G1)
            G0, r0, G1 = G1, r1, G_next
        return G1

    def rates(self, y, P_supply, V, dV_dt, P_0) -> np.ndarray:
        """dy/dt for chamber volumes V and their rates dV_dt [m^3, m^3/s], the absolute supply
        pressures ``P_supply`` the valves receive (already delayed by their dead times) and the
        chambers' reference pressures ``P_0`` of eq. (5) [Pa]. Arrays (..., n) or (..., 3)."""
        P = y[..., :3]
        node = P  # what each port feeds: its tube, or the chamber itself
        if self.tubed:
            node = P.copy()
            node[..., self.tubed] = y[..., self._tube]
        upstream = P_supply
        if self.valved:
            upstream = np.array(P_supply, dtype=float)
            upstream[..., self.valved] = y[..., self._valve]
        G_port = self._port_flow(upstream, node, self.conductances)
        G_in = G_port
        if self.tubed:
            G_tube = self._orifice(y[..., self._tube], P[..., self.tubed], self.tube_conductance)
            G_in = G_port.copy()
            G_in[..., self.tubed] = G_tube
        if self._has_leak:
            G_in = G_in - self._orifice(P, np.full(P.shape, P_ATM), self.leak)
        if self._has_cross_leak:
            leak_ci, leak_ie = self.leak_ci, self.leak_ie  # scalars, or (B, 1) when stacked
            g_ci = self._orifice(P[..., 0:1], P[..., 1:2], leak_ci)[..., 0]  # from c into i (negative: i into c)
            g_ie = self._orifice(P[..., 1:2], P[..., 2:3], leak_ie)[..., 0]
            G_in = G_in + np.stack([-g_ci, g_ci - g_ie, g_ie], axis=-1)
        dy = np.empty_like(y)
        if self.heat_time_constant is None:
            gamma = self.gamma
            dy[..., :3] = (gamma * R_AIR * T_AMBIENT / V * (P / P_0) ** ((gamma - 1.0) / gamma) * G_in
                           - gamma * P / V * dV_dt)
        else:
            gamma, tau, T = ADIABATIC_INDEX, self.heat_time_constant, y[..., self._T]
            g_in, g_out = np.maximum(G_in, 0.0), np.maximum(-G_in, 0.0)
            dP = (gamma * R_AIR * (T_AMBIENT * g_in - T * g_out) / V - gamma * P * dV_dt / V
                  + P * (T_AMBIENT - T) / (T * tau))
            dy[..., :3] = dP
            dy[..., self._T] = T * (dP / P + dV_dt / V - G_in * R_AIR * T / (P * V))
        if self.tubed:
            dy[..., self._tube] = R_AIR * T_AMBIENT / self.tube_volume * (G_port[..., self.tubed] - G_tube)
        if self.valved:
            dy[..., self._valve] = (np.asarray(P_supply)[..., self.valved] - y[..., self._valve]) / self.opening_time
        return dy
