"""Effects the identified model leaves out: a library of named, physical extensions.

Each effect is a documented extension of eq. (21) with its own parameters. Three stages:

* ``input``  - a measurement error on an input (a pressure transducer's offset and gain): the
  model sees the true pressure (p_measured - offset) / (1 + gain);
* ``force``  - a physical force added to eq. (21);
* ``output`` - a measurement error on the force (load cell): F_measured = (1 + gain) F + offset.

Measurement effects (``input``, ``output``) describe the test bench, not the actuator: they are
used when fitting measured data and left out when the actuator is simulated in an application.

Direction of motion: ``direction`` in [-1, 1] is -1 shortening, +1 extending, 0 friction in the
middle of its band [-F_fr, F_fr]; friction adds F_fr direction (pressure_friction (F_0 + beta p_max)
direction). One rule, Coulomb friction against the motion, that holds the plate at rest; which form
it takes depends on who holds the plate:

* In a simulation the plate's velocity is an ODE state and friction is part of its dynamics (the
  load simulation, :func:`bifac3_model.supply.load.simulate`; a velocity given, /forces' ``dL_dt``):
  regularised Coulomb friction, direction = tanh(v / FRICTION_VELOCITY)
  (:func:`direction_from_velocity`), the standard approximation of stick. At rest friction is a
  reaction: it takes whatever value up to F_fr balances the other forces, and a full F_fr held at
  rest would push a plate that nothing else pushes. Under a net force dF < F_fr the plate creeps at
  v = FRICTION_VELOCITY artanh(dF / F_fr) (55 um/s at dF = F_fr / 2), and over long holds it drifts
  to where the other forces balance, with time constant F_fr / (FRICTION_VELOCITY K), K the
  stiffness holding it (26 s for F_fr = 20 N on k = 7800 N/m): a hold much longer than that needs a
  friction model with a state of its own (Dahl, LuGre), which the library does not have.
* In a displacement-controlled series the bench moves the plate and holds it, and reads the force it
  takes: a campaign (:class:`~bifac3_model.identification.dataset.Dataset`), /forces with ``t``, a
  replay of a recorded run (:func:`bifac3_model.supply.replay.replay`). Only the positions are known;
  :func:`bifac3_model.model.motion.series_direction` gives the sign of the last visible motion, held
  while the plate is at rest or turning (static friction keeps the stress the motion left, and the
  bench balances it), 0 before the plate first moves.
* A plate held still throughout (the isometric step response, Table 1) gets 0, what both forms give
  without motion (tanh(0); a series that never moves). The friction it holds is a stress locked in
  by the motion that brought it there, which a pressure step at fixed L does not change (the pressure
  raises friction's capacity F_0 + beta p, not the stress): an offset of F_initial and F_final alike
  that leaves t99 as it is.

``direction`` given explicitly overrides both.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import InvalidInputError, as_finite_array
from .forces import (
    _force,
    fibre_angles,
    identified_force,
    membrane_axial_force,
    membrane_differences,
    noise_corrected_abs,
)
from .geometry import inverse_sinc, membrane_sag
from .parameters import IdentifiedParameters, OperatingPoints
from .signals import first_order_lag

STRIBECK_SPEED = 1e-3
"""Typical Stribeck speed of a rubber membrane on its fibres [m/s] (1 mm/s): where the loop screens and
starts the Stribeck friction (``EffectSpec.null``)."""

MAX_STIFFNESS_DRIFT = 1e-3
"""Largest plausible relative rate of change of the membranes' stiffness [1/s] (6 % a minute)."""

FRICTION_VELOCITY = 1e-4
"""Velocity v_s of regularised Coulomb friction, tanh(v / v_s) [m/s], where the velocity is known (a
simulation's state, a given dL/dt): 0.1 mm/s, so that at a bench's sweep speeds (0.5 mm/s and up:
tanh(5) = 0.9999) friction is the full Coulomb force the loop fits on the series, and a plate at
rest under less than F_fr creeps at under 0.1 mm/s (up to 0.76 F_fr)."""


@dataclass(frozen=True)
class EffectSpec:
    """Description of one candidate effect."""

    name: str
    stage: str  # "input", "force" or "output"
    kind: str  # "physical" or "measurement"
    params: tuple[str, ...]
    units: tuple[str, ...]
    scales: tuple[float, ...]
    bounds: tuple[tuple[float, float], ...]
    """The plausible range of each parameter (its physical sign and size): the fit stays inside it,
    and a fit that ends on its edge is refused with ``plausibility`` as the reason."""
    description: str
    plausibility: str = ""
    separated_by: str = ""
    """The measurement that tells this effect apart from others that explain the data as well."""
    extends: str = ""
    """The effect this one contains as a special case (pressure_friction with beta = 0 is friction):
    never an other explanation of what that one explains."""
    null: tuple[float, ...] = ()
    """The parameter values at which the effect adds nothing, from which the loop screens and fits it
    (zeros when empty). A shape parameter that acts only through the others' size (the Stribeck speed)
    has a typical value here instead: its size parameters are score-tested with it held there."""

    def null_values(self) -> tuple[float, ...]:
        """:attr:`null`, or zeros."""
        return self.null or (0.0,) * len(self.params)


_LIBRARY = [
    EffectSpec("friction", "force", "physical", ("F_fr",), ("N",), (10.0,), ((0.0, 1e4),),
               "Direction-dependent (Coulomb) friction of the rubber and fibres: hysteresis between extending "
               "and shortening sweeps. dF = F_fr * direction.",
               "friction opposes the motion (F_fr >= 0): a hysteresis of the other sign is not friction - a force "
               "reading that lags the motion gives one",
               separated_by="sweeps at a second speed (viscous damping grows with it) and at more pressure levels "
                            "(pressure-dependent friction grows with them)"),
    EffectSpec("nonlinear_stiffness", "force", "physical", ("k3",), ("N/m^3",), (1e7,), ((-1e13, 1e13),),
               "Cubic hardening of the membranes' axial stiffness, eq. (18) extended: "
               "dF = k3 (L - L_f + c_m)^3.",
               separated_by="sweeps over a wider range of plate distance"),
    *[EffectSpec(f"pressure_sensor_{c}", "input", "measurement", ("offset", "gain"), ("Pa", "-"),
                 (1e3, 1e-2), ((-2e4, 2e4), (-0.1, 0.1)),
                 f"Offset and gain error of the pressure transducer of the {n} chamber: the true pressure is "
                 f"(p_{c} - offset) / (1 + gain).",
                 "a transducer in use is off by at most a few per cent (gain within +-10 %, offset within "
                 "+-20 kPa); a larger error is a fault to repair, not to fit",
                 f"a calibration of the {n} chamber's pressure transducer against a reference gauge")
      for c, n in (("c", "central"), ("i", "intermediate"), ("e", "external"))],
    EffectSpec("load_cell_gain", "output", "measurement", ("gain",), ("-",), (1e-2,), ((-0.1, 0.1),),
               "Gain error of the load cell: F_measured = (1 + gain) F.",
               "a load cell in use is off by at most a few per cent (gain within +-10 %)",
               separated_by="a calibration of the load cell with a known weight"),
    EffectSpec("load_cell_offset", "output", "measurement", ("offset",), ("N",), (10.0,), ((-1e5, 1e5),),
               "Offset of the load cell: F_measured = F + offset. A constant force is already in eq. (18) "
               "(k (c_m - L_f)): this one cannot be told apart from c_m.",
               separated_by="a reading of the load cell with the actuator detached"),
    EffectSpec("intermediate_axial_stiffness", "force", "physical", ("k_ip",), ("N/(m Pa)",), (1e-2,),
               ((0.0, 1e3),),
               "Axial stiffness of the intermediate membrane (hypothesis 3 relaxed), growing with the pressure "
               "difference that holds it round: dF = k_ip max(p_i - p_e, 0) (L - L_f + c_m). Its "
               "pressure-independent part is not distinguishable from k.",
               "a membrane adds stiffness, it cannot take it away (k_ip >= 0)",
               separated_by="sweeps at more intermediate-chamber pressures"),
    EffectSpec("circumferential_stretch", "force", "physical", ("E_h",), ("Pa",), (1e4,), ((0.0, 1e6),),
               "Circumferential stretch of the rubber: the hoop stress of a bulging membrane takes "
               "p_h = E_h sag / r of its pressure difference, dF = -pi r L_f cos(phi + c)/(phi + c) "
               "min(p_h, |dp|) for each loaded fibre membrane.",
               "stretched rubber pulls back (E_h >= 0)",
               separated_by="sweeps at more pressure levels close to the fibre length"),
    EffectSpec("pressure_friction", "force", "physical", ("F_0", "beta"), ("N", "N/Pa"), (10.0, 1e-4),
               ((0.0, 1e4), (0.0, 1e-2)),
               "Friction that grows with the pressure pressing the membranes on each other and on their fibres "
               "(a normal force proportional to the pressure): dF = (F_0 + beta p_max) * direction, p_max the "
               "highest chamber pressure (the supply pressure in every mode).",
               "friction opposes the motion and a higher contact pressure cannot lower it (F_0 >= 0, beta >= 0)",
               separated_by="sweeps at more pressure levels", extends="friction"),
    EffectSpec("viscous_damping", "force", "physical", ("c_v",), ("N s/m",), (1e3,), ((0.0, 1e6),),
               "Rate-dependent (viscous) damping of the rubber and of the air pushed through the fibres: "
               "dF = c_v dL/dt, growing with the sweep speed (friction does not). Needs the velocity (dL_dt, or "
               "the points' times t).",
               "a damper takes energy out of the motion (c_v >= 0): a hysteresis of the other sign is not damping",
               separated_by="a sweep at a second speed"),
    EffectSpec("fibre_extensibility", "force", "physical", ("lambda",), ("1/Pa",), (1e-8,), ((0.0, 2e-7),),
               "Fibres that stretch under the pressure difference they carry (hypothesis 1 relaxed): each fibre "
               "membrane's fibre length is L_f (1 + lambda max(dp, 0)) in eqs. (7) and (9), dp = p_e for the "
               "external membrane and p_i - p_c for the central one; the rubber's elastic term, eq. (18), keeps "
               "the nominal L_f.",
               "a loaded fibre gets longer, not shorter (lambda >= 0), and by far less than 4 % at 200 kPa "
               "(lambda <= 2e-7 1/Pa)",
               separated_by="a measurement of the fibre length under pressure, or sweeps at higher pressures"),
    EffectSpec("load_cell_lag", "output", "measurement", ("tau",), ("s",), (0.1,), ((0.0, 5.0),),
               "First-order lag of the force reading (the load cell's amplifier filter, a damped mounting): "
               "tau dF_read/dt + F_read = F, with F linear between samples. On a sweep the reading trails "
               "by tau dF/dt, a hysteresis that grows with the speed: identifiable from two or more sweep speeds. "
               "Needs the points' times t.",
               "a reading can lag, it cannot lead (tau >= 0); an amplifier's filter lags by less than 5 s",
               separated_by="a sweep at a second speed, or a step of known force on the load cell"),
    EffectSpec("load_cell_drift", "output", "measurement", ("rate",), ("N/s",), (1e-2,), ((-1.0, 1.0),),
               "Drift of the load cell's reading with time (warm-up, creep of the strain gauges): "
               "F_read = F + rate t, t the time since the reading was zeroed (the start of the series). "
               "Needs the points' times t.",
               "a load cell in use drifts by well under 1 N/s; more is a fault to repair, not to fit",
               separated_by="readings of the unloaded load cell at the start and at the end of the campaign"),
    EffectSpec("stribeck_friction", "force", "physical", ("F_c", "dF_s", "v_s"), ("N", "N", "m/s"),
               (10.0, 10.0, STRIBECK_SPEED), ((0.0, 1e4), (0.0, 1e4), (1e-5, 0.1)),
               "Friction that falls from its static level F_s = F_c + dF_s at rest to the Coulomb level F_c as "
               "the plate speeds up (the Stribeck curve of the rubber sliding on its fibres and clamps): "
               "dF = (F_c + dF_s exp(-(|dL/dt| / v_s)^2)) * direction. Needs the velocity (dL_dt, or the points' "
               "times t). Identifiable from sweeps at speeds on either side of v_s (or samples decelerating to "
               "rest); at one speed it is friction of the level of that speed.",
               "friction opposes the motion and is largest at rest (F_c >= 0, dF_s = F_s - F_c >= 0: a friction "
               "that rises with the speed is damping, not a Stribeck curve); a Stribeck speed lies between 0.01 "
               "and 100 mm/s",
               separated_by="sweeps at more speeds, from well below to well above v_s (viscous damping grows with "
                            "the speed, a Stribeck friction falls)",
               extends="friction", null=(0.0, 0.0, STRIBECK_SPEED)),
    EffectSpec("stiffness_drift", "force", "physical", ("rate",), ("1/s",), (1e-5,),
               ((-MAX_STIFFNESS_DRIFT, MAX_STIFFNESS_DRIFT),),
               "The membranes' stiffness changing linearly in time over the campaign (the rubber warming up, "
               "softening in its first cycles, ageing): eq. (18) with k (1 + rate t), dF = k rate t (L - L_f + "
               "c_m), t the time of the series from its zero (k is the stiffness at t = 0). Needs the points' times "
               "t on the bench; the force the actuator exerts in an application (no t) has the stiffness k. "
               "Identifiable when sweeps repeat over the campaign (a reference sweep at its start, middle and "
               "end); without repeats a drift in time is the order of the campaign's levels.",
               "a membrane's stiffness changes by at most a few per cent a minute (rate within +-1e-3 1/s, "
               "6 %/min: rubber warming or softening); faster is a fault (a tear, a clamp slipping)",
               separated_by="a reference sweep repeated at the start, the middle and the end of the campaign"),
]
TIME_EFFECTS = frozenset({"load_cell_lag", "load_cell_drift", "stiffness_drift"})
"""Effects that act along the time series: they need each point's time t on the bench (``measured``)."""
VELOCITY_EFFECTS = frozenset({"viscous_damping", "stribeck_friction"})
"""Effects that need the plate velocity (dL_dt, or the times t of the series)."""
DIRECTION_EFFECTS = frozenset({"friction", "pressure_friction", "stribeck_friction"})
"""Effects that act with the direction of motion (given, or from the plate velocity)."""
LIBRARY: dict[str, EffectSpec] = {e.name: e for e in _LIBRARY}
"""The named candidate effects, by name."""

DATA_DRIVEN = "data_driven"
"""Name of the generic, clearly labelled correction used when no named effect explains the residual."""

# Generic basis: u = (L/L_f - 0.8)/0.2, q_k = p_k / 100 kPa, Legendre polynomials P_n(u).
_P_REF = 1e5


def data_driven_terms() -> tuple[str, ...]:
    """Names of the terms the data-driven correction may select from."""
    terms = [f"P{n}(u)" for n in range(1, 6)]
    for c in "cie":
        terms += [f"q_{c}", f"q_{c}*P1(u)", f"q_{c}*P2(u)", f"q_{c}^2"]
    terms += ["direction"]
    return tuple(terms)


def data_driven_column(term: str, L, p, direction, L_f) -> np.ndarray:
    u = (np.asarray(L) / L_f - 0.8) / 0.2
    leg = [np.ones_like(u), u, 0.5 * (3 * u**2 - 1), 0.5 * (5 * u**3 - 3 * u), (35 * u**4 - 30 * u**2 + 3) / 8,
           (63 * u**5 - 70 * u**3 + 15 * u) / 8]
    if term == "direction":
        return np.asarray(direction, dtype=float) * np.ones_like(u)
    if term.startswith("P"):
        return leg[int(term[1])]
    q = np.asarray(p["cie".index(term[2])]) / _P_REF
    if term.endswith("^2"):
        return q * q
    if "*P" in term:
        return q * leg[int(term.split("*P")[1][0])]
    return q * np.ones_like(u)


@dataclass(frozen=True)
class Effect:
    """An effect with its parameter values (SI, units in LIBRARY[name].units).

    For the data-driven correction, ``terms`` names the selected basis terms and ``values`` holds
    one coefficient [N] per term.
    """

    name: str
    values: tuple[float, ...]
    terms: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        values = tuple(float(v) for v in as_finite_array("values", self.values).ravel())
        object.__setattr__(self, "values", values)
        if self.name == DATA_DRIVEN:
            unknown = set(self.terms) - set(data_driven_terms())
            if unknown or len(self.terms) != len(values):
                raise InvalidInputError("terms",
                                        f"must name one known term per coefficient; unknown: {sorted(unknown)}")
            return
        if self.name not in LIBRARY:
            raise InvalidInputError("name", f"{self.name!r} is not a known effect; known: {', '.join(LIBRARY)}, "
                                    f"{DATA_DRIVEN}")
        spec = LIBRARY[self.name]
        if len(values) != len(spec.params):
            raise InvalidInputError("values", f"{self.name} takes {len(spec.params)} parameters "
                                    f"({', '.join(spec.params)}); got {len(values)}")
        for v, (lo, hi), pname in zip(values, spec.bounds, spec.params, strict=True):
            if not lo <= v <= hi:
                raise InvalidInputError(pname, f"of {self.name} = {v!r} lies outside its plausible range [{lo:g}, "
                                        f"{hi:g}]" + (f": {spec.plausibility}" if spec.plausibility else ""))

    @property
    def kind(self) -> str:
        return "physical" if self.name == DATA_DRIVEN else LIBRARY[self.name].kind

    @property
    def param_names(self) -> tuple[str, ...]:
        return self.terms if self.name == DATA_DRIVEN else LIBRARY[self.name].params

    def as_dict(self) -> dict:
        out = {"name": self.name, "params": dict(zip(self.param_names, self.values, strict=True))}
        if self.name == DATA_DRIVEN:
            out["terms"] = list(self.terms)
        return out


def direction_from_velocity(dL_dt) -> np.ndarray:
    """Smooth direction of motion tanh(v / FRICTION_VELOCITY) [-]."""
    return np.tanh(as_finite_array("dL_dt", dL_dt) / FRICTION_VELOCITY)


def _stage(effects, stage):
    return [e for e in effects if e.name != DATA_DRIVEN and LIBRARY[e.name].stage == stage]


def needs(effects, *, measured: bool = True) -> dict[str, list[str]]:
    """What the ``effects`` need besides the operating points: {"t": [names], "velocity": [names]}
    (only what the bench reads, ``measured``, needs t: the load cell's lag and drift are measurement
    effects, and the force the actuator exerts has the stiffness k of a stiffness drift)."""
    names = [e.name for e in effects]
    return {"t": [n for n in names if n in TIME_EFFECTS and measured],
            "velocity": [n for n in names if n in VELOCITY_EFFECTS]}


def moving(effects) -> list[str]:
    """The names of the ``effects`` that act with the plate's motion (its velocity or direction): without
    the motion given, they add nothing."""
    return [e.name for e in effects
            if e.name in VELOCITY_EFFECTS or e.name in DIRECTION_EFFECTS or "direction" in e.terms]


def augmented_force(L, p_c, p_i, p_e, geometry, params: IdentifiedParameters, effects=(), *,
                    direction=None, velocity=None, t=None, measured: bool = True,
                    pressure_noise: tuple[float, float] = (0.0, 0.0), neighbours=None) -> np.ndarray:
    """Eq. (21) with ``effects`` [N].

    ``measured=True`` gives what the test bench reads (measurement effects included);
    ``measured=False`` the force the actuator exerts (physical effects only).
    ``direction`` - of motion in [-1, 1]; by default direction_from_velocity(``velocity``), or at
    rest without a velocity. ``velocity`` - dL/dt [m/s], needed by viscous damping and the
    Stribeck friction.
    ``t`` - time of each point [s], strictly increasing (a series in order), needed by the time
    effects (load-cell lag and drift, stiffness drift) when ``measured``; without it a stiffness
    drift adds nothing (the actuator at its stiffness k).
    ``pressure_noise``, ``neighbours`` - see :func:`bifac3_model.model.forces.identified_force`.
    """
    L = as_finite_array("L", L)
    p = [as_finite_array(n, v) for n, v in (("p_c", p_c), ("p_i", p_i), ("p_e", p_e))]
    need = needs(effects, measured=measured)
    if need["t"] and t is None:
        raise InvalidInputError("t", f"is needed by {', '.join(need['t'])}: these effects act along the time "
                                "series, so every point needs its time t [s], in order")
    if need["velocity"] and velocity is None:
        raise InvalidInputError("dL_dt", f"is needed by {', '.join(need['velocity'])}: give the plate velocity "
                                "dL_dt [m/s] of every point, or their times t [s] as a series")
    if velocity is not None:
        velocity = as_finite_array("dL_dt", velocity)
    if direction is None:
        direction = 0.0 if velocity is None else direction_from_velocity(velocity)
    direction = np.asarray(direction, dtype=float)
    if measured:
        for e in _stage(effects, "input"):
            k = "cie".index(e.name[-1])
            offset, gain = e.values
            p[k] = (p[k] - offset) / (1.0 + gain)
    stretch = next((e.values[0] for e in effects if e.name == "fibre_extensibility"), 0.0)
    try:
        F = identified_force(L, *p, geometry, params, pressure_noise=pressure_noise, neighbours=neighbours)
    except InvalidInputError as exc:  # a corrected pressure: say so, the user sent the reading
        sensor = next((e.name for e in _stage(effects, "input") if measured and exc.argument == f"p_{e.name[-1]}"),
                      None)
        if sensor is None:
            raise
        raise type(exc)(exc.argument, f"{exc.reason}, after {sensor}'s correction of the reading "
                                      "(p = (p_read - offset) / (1 + gain))") from None
    hoop = any(e.name == "circumferential_stretch" for e in effects)
    membranes = membrane_differences(*p, pressure_noise, neighbours) if stretch or hoop else None
    if stretch:
        F = F + _fibre_stretch_force(L, membranes, geometry, params, stretch)
    dL = L - geometry.L_f + params.c_m
    for e in effects:
        if e.name == DATA_DRIVEN:
            for term, coef in zip(e.terms, e.values, strict=True):
                F = F + coef * data_driven_column(term, L, p, direction, geometry.L_f)
        elif e.name == "friction":
            F = F + e.values[0] * direction
        elif e.name == "pressure_friction":
            p_max = np.maximum(np.maximum(p[0], p[1]), np.maximum(p[2], 0.0))
            F = F + (e.values[0] + e.values[1] * p_max) * direction
        elif e.name == "viscous_damping":
            F = F + e.values[0] * velocity
        elif e.name == "stribeck_friction":
            F = F + stribeck_level(velocity, *e.values) * direction
        elif e.name == "stiffness_drift" and t is not None:  # no t: the actuator at its stiffness k
            F = F + params.k * e.values[0] * np.asarray(t, dtype=float) * dL
        elif e.name == "nonlinear_stiffness":
            F = F + e.values[0] * dL**3
        elif e.name == "intermediate_axial_stiffness":
            F = F + e.values[0] * np.maximum(p[1] - p[2], 0.0) * dL
        elif e.name == "circumferential_stretch":
            F = F + _hoop_force(L, membranes, geometry, params, e.values[0])
    if measured:
        output = {e.name: e.values for e in _stage(effects, "output")}
        if "load_cell_lag" in output:
            F = first_order_lag(t, np.broadcast_to(F, np.shape(t)), output["load_cell_lag"][0])
        if "load_cell_gain" in output:
            F = F * (1.0 + output["load_cell_gain"][0])
        if "load_cell_offset" in output:
            F = F + output["load_cell_offset"][0]
        if "load_cell_drift" in output:
            F = F + output["load_cell_drift"][0] * np.asarray(t, dtype=float)
    return F


def stribeck_level(velocity, F_c: float, dF_s: float, v_s: float) -> np.ndarray:
    """Size of the Stribeck friction at the plate velocity ``velocity`` [m/s]: F_c + dF_s
    exp(-(|v| / v_s)^2) [N] (F_c the Coulomb level [N], F_c + dF_s the static level [N], v_s the
    Stribeck speed [m/s]); it acts with the direction of motion."""
    return F_c + dF_s * np.exp(-np.square(np.asarray(velocity, dtype=float) / v_s))


def actuator_force(L, p_c, p_i, p_e, geometry, params, effects=(), v=0.0, direction=None) -> np.ndarray:
    """Force the actuator exerts [N]: eq. (21), plus the physical ``effects`` (measurement effects
    describe a test bench and are left out); ``v`` the plate's velocity [m/s], a simulation's state
    (friction's direction tanh(v / FRICTION_VELOCITY)); ``direction`` [-] instead of that, for a
    series of positions the plate was held at (:func:`~bifac3_model.model.motion.series_direction`).
    See the module's "Direction of motion"."""
    if not effects:
        return _force(OperatingPoints(*np.broadcast_arrays(L, p_c, p_i, p_e)), geometry, params)
    return augmented_force(L, p_c, p_i, p_e, geometry, params, effects, measured=False, direction=direction,
                           velocity=np.broadcast_to(np.asarray(v, dtype=float), np.shape(L)))


def _fibre_stretch_force(L, membranes, geometry, params, lam) -> np.ndarray:
    """Change of eq. (9)'s membrane pulls when each membrane's fibres are longer by the factor
    (1 + lam max(dp, 0)) [N] (eq. (7) at the longer fibre; eq. (18) unchanged). ``membranes`` - the
    central and external (dp, noise) of :func:`~bifac3_model.model.forces.membrane_differences`."""
    g = geometry
    (dp_c, sig_c), (dp_e, sig_e) = membranes
    out = np.zeros(np.broadcast(L, dp_c, dp_e).shape)
    phi_e, phi_c = fibre_angles(np.broadcast_to(L, out.shape), g)
    for name, r, L_f, c, dp, sigma, phi in (
            ("external", g.r_e, g.L_fe, params.c_e, dp_e, sig_e, phi_e),
            ("central", g.r_c, g.L_fc, params.c_c, dp_c, sig_c, phi_c)):
        longer = L_f * (1.0 + lam * np.maximum(dp, 0.0))
        nominal = membrane_axial_force(r, L_f, phi + c, dp, membrane=name, noise=sigma)
        stretched = membrane_axial_force(r, longer, inverse_sinc(np.asarray(L) / longer) + c, dp, membrane=name,
                                         noise=sigma)
        out = out + stretched - nominal
    return out


def _hoop_force(L, membranes, geometry, params, E_h) -> np.ndarray:
    g = geometry
    (dp_c, sig_c), (dp_e, sig_e) = membranes
    out = np.zeros(np.broadcast(L, dp_c, dp_e).shape)
    phi_e, phi_c = fibre_angles(np.broadcast_to(L, out.shape), g)
    for r, L_f, c, dp, sigma, phi in ((g.r_e, g.L_fe, params.c_e, dp_e, sig_e, phi_e),
                                      (g.r_c, g.L_fc, params.c_c, dp_c, sig_c, phi_c)):
        angle = phi + c
        p_h = E_h * membrane_sag(phi, L_f) / r
        load = np.maximum(noise_corrected_abs(dp, sigma), 0.0)  # a slack membrane takes no hoop stress
        with np.errstate(divide="ignore", invalid="ignore"):
            term = -np.pi * r * L_f * np.cos(angle) / angle * np.minimum(p_h, load)
        out = out + np.where(load > 0, term, 0.0)
    return out
