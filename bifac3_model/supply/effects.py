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
  filling flow: the port sees p_s - ``resistance`` G [Pa s/kg] (resolved by bracketed iterations).

Energy balance with heat exchange (T_0 ambient, inflow at T_0, outflow at the chamber's T)::

    dP/dt = gamma R (T_0 G_in - T G_out) / V - gamma P dV/dt / V + P (T_0 - T) / (T tau)
    dT/dt = T (dP/dt / P + dV/dt / V - (G_in - G_out) R T / (P V))

G_in and G_out [kg/s] sum every flow into and out of the chamber apart (its port or tube, a leak, the
clamps): a port filling a leaking chamber brings gas at T_0 while the leak takes it out at T.

Initial state at rest (the replay's convention): chamber gas at ambient temperature, a tube at its
chamber's pressure, a valve passing the supply pressure it is given at the first sample.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._kernels.jit import jit
from ..constants import P_ATM, R_AIR, T_AMBIENT
from ..errors import InvalidInputError, as_finite_array
from .flow import laminar_gain, laminar_psi, mass_flow, mass_flow_slope

PORTS = ("c", "i", "e")
ADIABATIC_INDEX = 1.4
"""gamma of air, used by the energy balance of ``heat_exchange`` [-]."""
DROOP_ITERATIONS = 60
DROOP_TOLERANCE = 1e-13
"""At most DROOP_ITERATIONS Newton iterations, safeguarded by bisection in the root's bracket, resolve
G = G_port(p_s - resistance G), until a step is DROOP_TOLERANCE of the undrooped flow: exact in one
for a choked port (G linear in the upstream pressure), 3 to 6 when the droop takes the port out of
choking; a root on the laminar segment (G linear in the pressure difference: most roots, a drooping
supply giving up most of the port's pressure difference) is solved directly, without iterating. (Open secant
iterations leave the bracket at resistances of 1e7 Pa s/kg and more, where a port's flow is about
1e-2 kg/s, and give flows of the wrong sign.)"""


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


# One member's parameters as a flat vector (the compiled state equations take it so): the indices of
# each parameter, three in a row for the per-port ones (c, i, e). A port without a tube or valve
# leaves its slots unused; a missing leak is 0, a missing exhaust ratio 1, a missing droop 0.
CONDUCTANCE = 0
CRITICAL_RATIO, SUBSONIC_INDEX, LAMINAR_RATIO, POLYTROPIC_INDEX, HEAT_TIME_CONSTANT = 3, 4, 5, 6, 7
TUBE_VOLUME, TUBE_CONDUCTANCE, OPENING_TIME, LEAK = 8, 11, 14, 17
LEAK_CI, LEAK_IE = 20, 21
EXHAUST_RATIO, DROOP, DEAD_TIME = 22, 25, 28
LAMINAR_PSI = 31  # psi(r_lam) of the ports' flow function (derived from b, m, r_lam)
N_PARAMS = 32
# ... and where its states are: the index of the first temperature state (-1 without heat
# exchange), then per port the index of its tube's state and of its valve's state (-1: none).
LAYOUT_TEMPERATURE, LAYOUT_TUBE, LAYOUT_VALVE = 0, 1, 4


@jit
def _positive_part(x: float) -> float:
    return 0.0 if x < 0.0 else x  # NaN stays NaN, as with np.maximum (a failed state must show)


@jit
def port_flow(P_upstream: float, P_node: float, conductance: float, exhaust_ratio: float, droop: float,
              b: float, m: float, r_lam: float, psi_lam: float) -> float:
    """Flow through a port into its node [kg/s], with the exhaust ratio (the conductance times
    ``exhaust_ratio`` when the gas leaves) and the supply droop (``droop`` [Pa s/kg]: the port sees
    P_upstream - droop G while filling, G resolved by bracketed iterations, DROOP_ITERATIONS)."""
    C = conductance if P_upstream >= P_node else conductance * exhaust_ratio
    G0 = mass_flow(P_upstream, P_node, C, b, m, r_lam, psi_lam)
    if droop == 0.0 or not G0 > 0.0:
        return G0  # the droop acts on filling flow only: an exhausting port does not draw on the supply
    # where the port sees its node's pressure within the laminar segment (the usual case: a drooping
    # supply gives up most of the pressure difference), G = gain (p - P_node) is linear and the root direct
    gain = laminar_gain(C, r_lam, psi_lam)
    G = gain * (P_upstream - P_node) / (1.0 + droop * gain)
    if P_node > r_lam * (P_upstream - droop * G):
        return G
    # h(G) = G_port(P_upstream - droop G) - G falls strictly from h(0) = G0 > 0 to h(G0) <= 0: its one
    # root lies in [0, G0]: Newton from the linearised root, bisection instead of any Newton step
    # that leaves the bracket or does not halve the previous step (rtsafe)
    lo, hi = 0.0, G0
    G = G0 / (1.0 + droop * mass_flow_slope(P_upstream, P_node, C, b, m, r_lam, psi_lam))
    step, previous = G0, G0
    for _ in range(DROOP_ITERATIONS):
        sagged = P_upstream - droop * G
        if sagged > 1.0:
            h = mass_flow(sagged, P_node, C, b, m, r_lam, psi_lam) - G
            slope = -droop * mass_flow_slope(sagged, P_node, C, b, m, r_lam, psi_lam) - 1.0
        else:  # the port would see less than vacuum: held at 1 Pa
            h = mass_flow(1.0, P_node, C, b, m, r_lam, psi_lam) - G
            slope = -1.0
        if not h == h:
            return h  # NaN stays NaN
        if h > 0.0:
            lo = G
        elif h < 0.0:
            hi = G
        else:
            return G
        newton = G - h / slope
        if lo < newton < hi and abs(2.0 * h) <= abs(previous * slope):
            previous, step = step, newton - G
            G = newton
        else:
            previous, step = step, 0.5 * (hi - lo)
            G = lo + step
        if abs(step) <= DROOP_TOLERANCE * G0:
            break
    return G


@jit
def rates_into(dy, y, P_supply, V, dV_dt, P_0, params, layout) -> None:
    """dy/dt of one member into ``dy`` (see :meth:`SupplySystem.rates`): state ``y`` (n,), the
    supply pressures its valves receive, chamber volumes, their rates and reference pressures (3,)
    each, its flat parameter vector (N_PARAMS,) and state layout (7,) integers."""
    g_ci, g_ie = clamp_flows(y, params)
    for k in range(3):
        _port_rates_inlined(dy, k, g_ci, g_ie, y, P_supply, V, dV_dt, P_0, params, layout)


@jit(inline=True)
def clamp_flows(y, params) -> tuple[float, float]:
    """Gas crossing the membranes' clamps [kg/s]: from c into i, from i into e (negative: the
    other way); 0 without the clamp leaks."""
    b, m, r_lam, psi_lam = params[CRITICAL_RATIO], params[SUBSONIC_INDEX], params[LAMINAR_RATIO], params[LAMINAR_PSI]
    g_ci = mass_flow(y[0], y[1], params[LEAK_CI], b, m, r_lam, psi_lam) if params[LEAK_CI] != 0.0 else 0.0
    g_ie = mass_flow(y[1], y[2], params[LEAK_IE], b, m, r_lam, psi_lam) if params[LEAK_IE] != 0.0 else 0.0
    return g_ci, g_ie


def _port_rates(dy, k, g_ci, g_ie, y, P_supply, V, dV_dt, P_0, params, layout) -> None:
    """The rows of :func:`rates_into` of port k (its chamber's pressure and temperature, its tube,
    its valve), with the clamps' flows ``g_ci``, ``g_ie`` (:func:`clamp_flows`): a port's rows read
    the states of that port and the clamps' flows only."""
    b, m, r_lam, psi_lam = params[CRITICAL_RATIO], params[SUBSONIC_INDEX], params[LAMINAR_RATIO], params[LAMINAR_PSI]
    first_T = layout[LAYOUT_TEMPERATURE]
    P = y[k]
    tube, valve = layout[LAYOUT_TUBE + k], layout[LAYOUT_VALVE + k]
    node = y[tube] if tube >= 0 else P  # what the port feeds: its tube, or the chamber itself
    upstream = y[valve] if valve >= 0 else P_supply[k]
    G_port = port_flow(upstream, node, params[CONDUCTANCE + k], params[EXHAUST_RATIO + k], params[DROOP + k],
                       b, m, r_lam, psi_lam)
    G_in = G_port
    if tube >= 0:
        G_in = mass_flow(node, P, params[TUBE_CONDUCTANCE + k], b, m, r_lam, psi_lam)
        dy[tube] = R_AIR * T_AMBIENT / params[TUBE_VOLUME + k] * (G_port - G_in)
    if valve >= 0:
        dy[valve] = (P_supply[k] - upstream) / params[OPENING_TIME + k]
    # each flow in or out on its own: gas that enters comes at T_0, gas that leaves at the chamber's T
    g_in, g_out = _positive_part(G_in), _positive_part(-G_in)
    if params[LEAK + k] != 0.0:
        G_leak = mass_flow(P, P_ATM, params[LEAK + k], b, m, r_lam, psi_lam)
        G_in = G_in - G_leak
        g_in, g_out = g_in + _positive_part(-G_leak), g_out + _positive_part(G_leak)
    G_clamps = -g_ci if k == 0 else ((g_ci - g_ie) if k == 1 else g_ie)
    if G_clamps != 0.0:
        G_in = G_in + G_clamps
        g_in, g_out = g_in + _positive_part(G_clamps), g_out + _positive_part(-G_clamps)
    if first_T < 0:  # eq. (5)
        gamma = params[POLYTROPIC_INDEX]
        temperature_factor = 1.0 if gamma == 1.0 else (P / P_0[k]) ** ((gamma - 1.0) / gamma)
        dy[k] = gamma * R_AIR * T_AMBIENT / V[k] * temperature_factor * G_in - gamma * P / V[k] * dV_dt[k]
    else:  # the energy balance of the module notes
        gamma, tau, T = ADIABATIC_INDEX, params[HEAT_TIME_CONSTANT], y[first_T + k]
        dP = (gamma * R_AIR * (T_AMBIENT * g_in - T * g_out) / V[k] - gamma * P * dV_dt[k] / V[k]
              + P * (T_AMBIENT - T) / (T * tau))
        dy[k] = dP
        dy[first_T + k] = T * (dP / P + dV_dt[k] / V[k] - G_in * R_AIR * T / (P * V[k]))


port_rates_into = jit(_port_rates)
_port_rates_inlined = jit(_port_rates, inline=True)  # the same rows, inlined into rates_into (a call per port
# there costs the whole replay a third more time)


@jit
def _rates_rows(dy, y, P_supply, V, dV_dt, P_0, params, layout) -> None:
    """rates_into for each row of (M, ...) arrays; ``params`` has M rows or one shared by all."""
    shared = params.shape[0] == 1
    for j in range(y.shape[0]):
        rates_into(dy[j], y[j], P_supply[j], V[j], dV_dt[j], P_0[j], params[0 if shared else j], layout)


class SupplySystem:
    """The supply side's state equations for a set of supply effects.

    State vector: the three absolute chamber pressures P_c, P_i, P_e [Pa]; then, with
    ``heat_exchange``, the three gas temperatures [K]; then the absolute pressure of each tube
    [Pa] and the absolute pressure passed by each valve [Pa], in port order, for the ports that
    have one. :meth:`rates` is eq. (5) (or the energy balance) with every effect's flows.

    The equations are written once, compiled, for one member's 1-D state (:func:`rates_into`, with
    the flat parameter vector ``params`` and the integer ``layout`` of the states); :meth:`rates`
    applies them to numpy arrays, and the batch replay's kernel calls them directly.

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
        self.stacked = False
        self._layout()

    def _layout(self) -> None:
        heat = 3 if self.heat_time_constant is not None else 0
        self._T = slice(3, 3 + heat)
        self._tube = slice(3 + heat, 3 + heat + len(self.tubed))
        self._valve = slice(self._tube.stop, self._tube.stop + len(self.valved))
        self.n_states = self._valve.stop
        layout = np.full(7, -1, dtype=np.int64)
        if heat:
            layout[LAYOUT_TEMPERATURE] = 3
        for j, k in enumerate(self.tubed):
            layout[LAYOUT_TUBE + k] = self._tube.start + j
        for j, k in enumerate(self.valved):
            layout[LAYOUT_VALVE + k] = self._valve.start + j
        self.layout = layout
        self.params = self._pack()

    def _pack(self) -> np.ndarray:
        """The flat parameter vector (N_PARAMS,), or (B, N_PARAMS) when stacked."""
        lead = (len(self.b),) if self.stacked else ()
        out = np.zeros(lead + (N_PARAMS,))

        def put(index, value, ports=(0, 1, 2)):
            value = np.asarray(value, dtype=float).reshape(lead + (-1,))
            for j, k in enumerate(ports):
                out[..., index + k] = value[..., j]

        put(CONDUCTANCE, self.conductances)
        for index, value in ((CRITICAL_RATIO, self.b), (SUBSONIC_INDEX, self.m), (LAMINAR_RATIO, self.r_lam),
                             (POLYTROPIC_INDEX, self.gamma), (LEAK_CI, self.leak_ci), (LEAK_IE, self.leak_ie)):
            put(index, value, (0,))
        if self.heat_time_constant is not None:
            put(HEAT_TIME_CONSTANT, self.heat_time_constant, (0,))
        put(TUBE_VOLUME, self.tube_volume, self.tubed)
        put(TUBE_CONDUCTANCE, self.tube_conductance, self.tubed)
        put(OPENING_TIME, self.opening_time, self.valved)
        for index, value in ((LEAK, self.leak), (EXHAUST_RATIO, self.exhaust_ratio), (DROOP, self.droop),
                             (DEAD_TIME, self.dead_times)):
            put(index, value)
        out[..., LAMINAR_PSI] = laminar_psi(out[..., CRITICAL_RATIO], out[..., SUBSONIC_INDEX], out[..., LAMINAR_RATIO])
        return out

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
        out.stacked = True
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

    def rates(self, y, P_supply, V, dV_dt, P_0) -> np.ndarray:
        """dy/dt for chamber volumes V and their rates dV_dt [m^3, m^3/s], the absolute supply
        pressures ``P_supply`` the valves receive (already delayed by their dead times) and the
        chambers' reference pressures ``P_0`` of eq. (5) [Pa]. Arrays (..., n) or (..., 3), which
        broadcast; for a stacked system of B members the leading axis is the member's."""
        # C-ordered and writable, whatever the caller holds (slices, broadcasts, read-only views): the
        # compiled function has one signature to compile, not one per combination of array flags
        arrays = [np.require(a, dtype=float, requirements="CW") for a in (y, P_supply, V, dV_dt, P_0)]
        n = self.n_states
        if not self.stacked and all(a.shape == (w,) for a, w in zip(arrays, (n, 3, 3, 3, 3), strict=True)):
            dy = np.empty(n)  # one state: the adaptive replay's and the simulation's case
            rates_into(dy, *arrays, self.params, self.layout)
            return dy
        arrays = [np.atleast_1d(a) for a in arrays]
        for name, a, width in zip(("y", "P_supply", "V", "dV_dt", "P_0"), arrays, (n, 3, 3, 3, 3), strict=True):
            if a.shape[-1] not in (1, width):
                raise InvalidInputError(name, f"must have {width} values on its last axis; got shape {a.shape}")
        try:
            lead = np.broadcast_shapes(*(a.shape[:-1] for a in arrays), self.params.shape[:-1])
        except ValueError:
            raise InvalidInputError("y", f"shapes {[a.shape for a in arrays]} do not broadcast with "
                                    f"{self.params.shape[0]} stacked members") from None
        rows = int(np.prod(lead))

        def flat(a, width):
            return np.array(np.broadcast_to(a, lead + (width,)), dtype=float, order="C").reshape(rows, width)

        params = self.params.reshape(-1, N_PARAMS) if not self.stacked else flat(self.params, N_PARAMS)
        dy = np.empty((rows, n))
        _rates_rows(dy, *(flat(a, w) for a, w in zip(arrays, (n, 3, 3, 3, 3), strict=True)), params, self.layout)
        return dy.reshape(lead + (n,))
