"""The physics of the independent transient bench (tests/support/transient_bench.py), written apart
from the library: math, numpy and scipy only, nothing imported from ``bifac3_model`` or ``app``.

Chamber volumes (hypothesis 2 of Ferraresi, Franco & Quaglia 2014: each fibre a circular arc of
fixed length L_f, radius R = L_f / (2 phi), eq. (6)). An arc attached at radius r on both plates,
bulging by s = +1 (outwards) or -1 (inwards), is rho(z) = r + s (sqrt(R^2 - u^2) - R cos phi),
u = z - L/2 in [-L/2, L/2]; revolved about the axis it encloses

    V = pi int rho^2 dz = pi [r^2 L + 2 s r R^2 g(phi) + R^3 f(phi)]
    g = phi - sin(phi) cos(phi)       (R^2 g: the area between the arc and its chord)
    f = 3/2 sin(phi) + 1/6 sin(3 phi) - 2 phi cos(phi)   (int (sqrt(R^2 - u^2) - R cos phi)^2 du / R^3)

with L / L_f = sin(phi) / phi (eq. (7), solved by Newton's method). dV/dL = pi r^2 + pi (2 s r
dA/dphi + dB/dphi) / (dL/dphi), A = R^2 g, B = R^3 f, g' = 2 sin^2 phi, f' = 2 sin(phi) g.
Chambers: the central membrane keeps the inward bulge of tension mode, the intermediate membrane is
a cylinder of radius r_i (hypothesis 3), the external membrane bulges outwards:

    V_c = V(r_c, L_fc, -1) + D_c,   V_i = pi r_i^2 L - V(r_c, L_fc, -1) + D_i,
    V_e = V(r_e, L_fe, +1) - pi r_i^2 L + D_e          (D: dead volume of tubing and passages)

Port flow, ISO 6358 (eqs. (1)-(4)) with a subsonic index m and a laminar end: from the node at the
higher absolute pressure P_up to the other, r = P_down / P_up,

    G = rho_N C P_up psi(r),  psi = 1 (r <= b),  [1 - ((r - b)/(1 - b))^2]^m (b < r <= r_lam),
    psi(r_lam) (1 - r) / (1 - r_lam) (r > r_lam, linear in the pressure difference),

the upstream temperature taken at standard conditions (the paper's convention: no sqrt(T_N / T)).
A port with an exhaust ratio uses ratio x C while gas leaves the chamber; a port with a cracking
pressure difference dp_cr passes nothing while |P_up - P_down| <= dp_cr and otherwise flows as an
orifice fed at P_up - dp_cr (the poppet's spring takes dp_cr: continuous at cracking).

Chamber gas, two models. Polytropic, eq. (5), the temperature tied to the pressure by the
polytrope from the run's initial state (P_0, T_0) of each chamber:

    dP/dt = gamma R T_0 (P / P_0)^((gamma - 1)/gamma) G / V  -  gamma P dV/dt / V

Energy balance with heat exchange (gamma = 1.4, state: P and the mass M, T = P V / (M R); inflow
at T_0, outflow at the chamber's T; each stream counted apart; the walls at T_0 with a thermal time
constant tau: a closed rigid chamber's gas relaxes as dT/dt = (T_0 - T) / tau):

    dM/dt = G_in - G_out
    dP/dt = gamma R (T_0 G_in - T G_out) / V - gamma P dV/dt / V + P (T_0 - T) / (T tau)

A tube between a port's valve and its chamber is an isothermal node (T_0) of volume V_t:
dP_t/dt = R T_0 (G_port - G_tube) / V_t, G_tube through the tube's own conductance (same b, m,
r_lam). A leak: a chamber to the atmosphere through its own conductance (same law). A valve's dead
time d: the port sees the supply pressure of t - d (before t = 0, that of t = 0).

Integration: scipy's Radau (stiff, implicit, order 5) with rtol 1e-10 and atol 1e-6 Pa (1e-15 kg on
masses), split at every kink of the inputs (ramp ends, delayed ramp ends) so that no step straddles
one; a failure raises with the solver's message. Its convergence is checked by the tests against
rtol 1e-12 and another method.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.integrate import solve_ivp

P_ATM = 101_325.0
"""Ambient absolute pressure [Pa]; the gauge pressures of the bench are P - P_ATM."""
T_0 = 293.15
"""Ambient, wall and supply temperature [K]."""
R_GAS = 287.05
"""Specific gas constant of dry air [J/(kg K)]."""
RHO_N = 1.185
"""Air density of the ISO 8778 standard reference atmosphere (100 kPa, 20 C, 65 % RH) [kg/m^3]."""
GAMMA_AIR = 1.4
"""Ratio of specific heats of air [-] (the energy balance's)."""
RTOL, ATOL_PRESSURE, ATOL_MASS = 1e-10, 1e-6, 1e-15
CHAMBERS = ("c", "i", "e")
REDUCED_RANGE = (0.65, 0.99)
"""L / L_f this module accepts: phi < pi/2 (the arc is less than a half circle), and the direct volume
formulas keep 12 digits."""


# --- geometry: eq. (7) and the revolved arcs -------------------------------------------------------

def phi_of(x: float) -> float:
    """The root phi in (0, pi) of sin(phi) / phi = x, eq. (7), for x in REDUCED_RANGE [rad]: Newton on
    sin(phi) - x phi from the root of the series' first three terms (converges in 3-5 steps)."""
    if not REDUCED_RANGE[0] <= x <= REDUCED_RANGE[1]:
        raise ValueError(f"L / L_f = {x!r} lies outside {REDUCED_RANGE}, where this bench's volumes hold")
    phi = math.sqrt(60.0 * (1.0 / 6.0 - math.sqrt(1.0 / 36.0 - (1.0 - x) / 30.0)))
    for _ in range(50):
        step = (math.sin(phi) - x * phi) / (math.cos(phi) - x)
        phi -= step
        if abs(step) < 1e-15 * phi:
            break
    return phi


def membrane_volume(L: float, r: float, L_f: float, bulge: int) -> tuple[float, float]:
    """(V [m^3], dV/dL [m^2]) enclosed by one revolved circular-arc membrane (module notes)."""
    phi = phi_of(L / L_f)
    s, c = math.sin(phi), math.cos(phi)
    g = phi - s * c
    f = 1.5 * s + math.sin(3.0 * phi) / 6.0 - 2.0 * phi * c
    A, B = L_f**2 / 4.0 * g / phi**2, L_f**3 / 8.0 * f / phi**3
    dA = L_f**2 / 4.0 * (2.0 * s * s / phi**2 - 2.0 * g / phi**3)
    dB = L_f**3 / 8.0 * (2.0 * s * g / phi**3 - 3.0 * f / phi**4)
    dL_dphi = L_f * (phi * c - s) / phi**2
    V = math.pi * (r * r * L + 2.0 * bulge * r * A + B)
    return V, math.pi * r * r + math.pi * (2.0 * bulge * r * dA + dB) / dL_dphi


def chamber_volumes(L: float, geometry: dict, dead=(0.0, 0.0, 0.0)) -> tuple[list[float], list[float]]:
    """([V_c, V_i, V_e] [m^3], their dV/dL [m^2]) at the plate distance L [m] (module notes)."""
    g = geometry
    Vc, dVc = membrane_volume(L, g["r_c"], g["L_fc"], -1)
    Ve, dVe = membrane_volume(L, g["r_e"], g["L_fe"], +1)
    cyl, dcyl = math.pi * g["r_i"] ** 2 * L, math.pi * g["r_i"] ** 2
    V = [Vc + dead[0], cyl - Vc + dead[1], Ve - cyl + dead[2]]
    if min(V) <= 0.0:
        raise ValueError(f"a chamber has no volume at L = {L!r} m: {V}")
    return V, [dVc, dcyl - dVc, dVe - dcyl]


# --- ISO 6358 ------------------------------------------------------------------------------------

def flow_function(r: float, b: float, m: float, r_lam: float) -> float:
    """psi(r) of the module notes for a downstream/upstream ratio r in [0, 1] [-]."""
    if r <= b:
        return 1.0
    if r <= r_lam:
        x = (r - b) / (1.0 - b)
        return max(1.0 - x * x, 0.0) ** m
    x = (r_lam - b) / (1.0 - b)
    return (1.0 - x * x) ** m * (1.0 - r) / (1.0 - r_lam)


def orifice_flow(P_a: float, P_b: float, C: float, b: float, m: float, r_lam: float) -> float:
    """Mass flow from node a to node b through an orifice of conductance C [kg/s] (negative: b to a)."""
    if C == 0.0 or P_a == P_b:
        return 0.0
    if P_a > P_b:
        return RHO_N * C * P_a * flow_function(P_b / P_a, b, m, r_lam)
    return -RHO_N * C * P_b * flow_function(P_a / P_b, b, m, r_lam)


# --- the rig and one run's inputs ----------------------------------------------------------------

@dataclass(frozen=True)
class Rig:
    """An actuator on a bench: geometry [m], valves, plumbing, gas model and injected effects (SI).

    conductance : C of each port's valve (c, i, e) [m^3/(s Pa)]; b, m, r_lam : shared by the valves.
    dead_volume : per chamber [m^3].  polytropic_index : eq. (5)'s gamma, unless ``heat_time_constant``
    [s] is set (then the energy balance with GAMMA_AIR).  dead_time : per valve [s].  tube : None or
    (port index, volume [m^3], conductance [m^3/(s Pa)]).  leak : conductance of each chamber to the
    atmosphere.  exhaust_ratio : per port.  cracking : per port, pressure difference [Pa].
    """

    geometry: dict
    conductance: tuple[float, float, float]
    b: float
    m: float
    r_lam: float = 0.999
    dead_volume: tuple[float, float, float] = (0.0, 0.0, 0.0)
    polytropic_index: float = 1.4
    heat_time_constant: float | None = None
    dead_time: tuple[float, float, float] = (0.0, 0.0, 0.0)
    tube: tuple[int, float, float] | None = None
    leak: tuple[float, float, float] = (0.0, 0.0, 0.0)
    exhaust_ratio: tuple[float, float, float] = (1.0, 1.0, 1.0)
    cracking: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def port_flow(self, k: int, P_up: float, P_node: float) -> float:
        """Flow through port k's valve from its supply side (at P_up) into its node [kg/s]."""
        C, dp = self.conductance[k], self.cracking[k]
        if P_node > P_up:
            C *= self.exhaust_ratio[k]
        if dp == 0.0:
            return orifice_flow(P_up, P_node, C, self.b, self.m, self.r_lam)
        if P_up - P_node > dp:
            return orifice_flow(P_up - dp, P_node, C, self.b, self.m, self.r_lam)
        if P_node - P_up > dp:
            return orifice_flow(P_up, P_node - dp, C, self.b, self.m, self.r_lam)
        return 0.0


@dataclass(frozen=True)
class Supply:
    """Gauge supply pressure upstream of each valve [Pa]: ``before`` until ``t_start``, ``after`` from
    ``t_end`` [s], linear in between (the valve's ramp)."""

    before: tuple[float, float, float]
    after: tuple[float, float, float]
    t_start: float
    t_end: float

    def at(self, k: int, t: float) -> float:
        s = min(max((t - self.t_start) / (self.t_end - self.t_start), 0.0), 1.0)
        return self.before[k] + s * (self.after[k] - self.before[k])

    def samples(self, t: np.ndarray) -> np.ndarray:
        """(3, n) gauge pressures at the times t [Pa]."""
        s = np.clip((np.asarray(t) - self.t_start) / (self.t_end - self.t_start), 0.0, 1.0)
        return np.array(self.before)[:, None] + s * (np.array(self.after) - np.array(self.before))[:, None]


@dataclass(frozen=True)
class Plate:
    """The plate distance L(t) = L_c - A cos(2 pi f t) [m]: held at L_c when A = 0, else moving from
    rest at L_c - A."""

    L_c: float
    amplitude: float = 0.0
    frequency: float = 0.0

    def at(self, t: float) -> tuple[float, float]:
        """(L [m], dL/dt [m/s]) at the time t [s]."""
        w = 2.0 * math.pi * self.frequency
        return self.L_c - self.amplitude * math.cos(w * t), self.amplitude * w * math.sin(w * t)

    def samples(self, t: np.ndarray) -> np.ndarray:
        """L [m] at the times t [s]."""
        return self.L_c - self.amplitude * np.cos(2.0 * math.pi * self.frequency * np.asarray(t))


@dataclass
class _Layout:
    n: int
    heat: bool
    tube: int | None = None
    atol: list = field(default_factory=list)


def _layout(rig: Rig) -> _Layout:
    heat = rig.heat_time_constant is not None
    n = 6 if heat else 3
    tube = None
    if rig.tube is not None:
        tube, n = n, n + 1
    atol = [ATOL_PRESSURE] * 3 + ([ATOL_MASS] * 3 if heat else []) + ([ATOL_PRESSURE] if tube else [])
    return _Layout(n, heat, tube, atol)


def rates(t: float, y, rig: Rig, supply: Supply, plate: Plate, P_0, held=None, lay=None) -> list[float]:
    """dy/dt of the state y = (P_c, P_i, P_e[, M_c, M_i, M_e][, P_tube]) at time t (module notes);
    ``P_0`` the chambers' initial absolute pressures (eq. (5)'s reference), ``held`` the volumes and
    dV/dL if the plate is held (computed once), ``lay`` the rig's state layout."""
    lay = _layout(rig) if lay is None else lay
    L, v = plate.at(t)
    V, dV_dL = held if held is not None else chamber_volumes(L, rig.geometry, rig.dead_volume)
    dy = [0.0] * lay.n
    for k in range(3):
        P = y[k]
        P_up = P_ATM + supply.at(k, t - rig.dead_time[k])
        tubed = rig.tube is not None and rig.tube[0] == k
        node = y[lay.tube] if tubed else P
        G_port = rig.port_flow(k, P_up, node)
        G_in, G_out = max(G_port, 0.0), max(-G_port, 0.0)
        if tubed:
            G_tube = orifice_flow(node, P, rig.tube[2], rig.b, rig.m, rig.r_lam)
            dy[lay.tube] = R_GAS * T_0 * (G_port - G_tube) / rig.tube[1]
            G_in, G_out = max(G_tube, 0.0), max(-G_tube, 0.0)
        if rig.leak[k]:
            G_leak = orifice_flow(P, P_ATM, rig.leak[k], rig.b, rig.m, rig.r_lam)
            G_in, G_out = G_in + max(-G_leak, 0.0), G_out + max(G_leak, 0.0)
        dVdt = dV_dL[k] * v
        if lay.heat:
            M = y[3 + k]
            T = P * V[k] / (M * R_GAS)
            dy[3 + k] = G_in - G_out
            dy[k] = (GAMMA_AIR * R_GAS * (T_0 * G_in - T * G_out) / V[k] - GAMMA_AIR * P * dVdt / V[k]
                     + P * (T_0 - T) / (T * rig.heat_time_constant))
        else:
            n = rig.polytropic_index
            factor = (P / P_0[k]) ** ((n - 1.0) / n)
            dy[k] = n * R_GAS * T_0 * factor * (G_in - G_out) / V[k] - n * P * dVdt / V[k]
    return dy


def kinks(rig: Rig, supply: Supply, duration: float) -> list[float]:
    """Times in (0, duration) where an input of the run bends: the ramp's ends, delayed by each valve."""
    out = {supply.t_start + d for d in rig.dead_time} | {supply.t_end + d for d in rig.dead_time}
    return sorted(x for x in out if 0.0 < x < duration)


def simulate(rig: Rig, supply: Supply, plate: Plate, t: np.ndarray, initial_gauge=(0.0, 0.0, 0.0),
             initial_tube_gauge: float | None = None, rtol: float = RTOL, method: str = "Radau") -> dict:
    """One run from rest at t = 0 (chambers at ``initial_gauge`` [Pa], gas at T_0; a tube at
    ``initial_tube_gauge``, by default its chamber's pressure), sampled at the times t [s], t[0] = 0.

    Returns gauge ``p`` (3, n) [Pa], gas temperatures ``T`` (3, n) [K], ``p_tube`` (n,) [Pa gauge, or
    None], the volumes ``V`` (3, n) [m^3], and the solver's number of right-hand-side evaluations."""
    t = np.asarray(t, dtype=float)
    if t[0] != 0.0 or np.any(np.diff(t) <= 0):
        raise ValueError("the sample times must start at 0 and increase strictly")
    lay = _layout(rig)
    P_0 = [P_ATM + p for p in initial_gauge]
    L0 = plate.at(0.0)[0]
    V0, _ = chamber_volumes(L0, rig.geometry, rig.dead_volume)
    y0 = list(P_0)
    if lay.heat:
        y0 += [P_0[k] * V0[k] / (R_GAS * T_0) for k in range(3)]
    if lay.tube is not None:
        tube_p = initial_gauge[rig.tube[0]] if initial_tube_gauge is None else initial_tube_gauge
        y0.append(P_ATM + tube_p)
    held = chamber_volumes(plate.L_c, rig.geometry, rig.dead_volume) if plate.amplitude == 0.0 else None
    cuts = [0.0, *kinks(rig, supply, float(t[-1])), float(t[-1])]
    Y = np.empty((lay.n, t.size))
    Y[:, 0] = y0
    y, evaluations = np.array(y0), 0
    for a, b in zip(cuts[:-1], cuts[1:], strict=True):
        inside = np.flatnonzero((t > a) & (t <= b))
        t_eval = np.append(t[inside], b) if not inside.size or t[inside[-1]] != b else t[inside]
        sol = solve_ivp(rates, (a, b), y, method=method, t_eval=t_eval, rtol=rtol, atol=lay.atol,
                        args=(rig, supply, plate, P_0, held, lay))
        if not sol.success:
            raise RuntimeError(f"the {method} integrator failed between t = {a:.6g} and {b:.6g} s: {sol.message}")
        evaluations += sol.nfev
        Y[:, inside] = sol.y[:, :inside.size]
        y = sol.y[:, -1]
    L = plate.samples(t)
    V = np.array([chamber_volumes(float(x), rig.geometry, rig.dead_volume)[0] for x in L]).T
    P = Y[:3]
    if lay.heat:
        T = P * V / (Y[3:6] * R_GAS)
    else:
        n = rig.polytropic_index
        T = T_0 * (P / np.array(P_0)[:, None]) ** ((n - 1.0) / n)
    p_tube = None if lay.tube is None else Y[lay.tube] - P_ATM
    return {"p": P - P_ATM, "T": T, "p_tube": p_tube, "V": V, "L": L, "evaluations": evaluations}


SETTLE_TIME = 3.0
"""Seconds a chamber is filled (plate held) before an exhaust run, until it is steady [s]."""


def settled(rig: Rig, level: tuple[float, float, float], L: float) -> tuple[np.ndarray, float | None]:
    """The steady gauge pressures (3,) [Pa] (and its tube's) after filling from ambient with the
    supply held at ``level`` [Pa] and the plate at L [m]: the start of an exhaust run, where the gas
    has cooled to T_0 since (a leak, a tube, a cracking valve leave it below the supply)."""
    t = np.linspace(0.0, SETTLE_TIME, 7)
    run = simulate(rig, Supply(level, level, -2.0, -1.0), Plate(L), t)
    if np.max(np.abs(run["p"][:, -1] - run["p"][:, -2])) > 0.5:
        raise RuntimeError(f"the chambers are not steady after {SETTLE_TIME} s of filling: {run['p'][:, -2:]}")
    return run["p"][:, -1], None if run["p_tube"] is None else float(run["p_tube"][-1])
