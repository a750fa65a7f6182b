"""Valve sizing: the smallest sonic conductance of the ports a mode fills that meets a target t99.

For each mode with a target, the conductances of the ports that mode supplies (tension: i and e;
compression A: c and i; compression B: all three) are scaled together by one factor s, keeping
their ratio; the other ports do not take part in the step. The curve t99(s) is computed on a
logarithmic grid of s (one batched call, :func:`~bifac3_model.supply.batch_steps.isometric_steps`), the
smallest s on it that meets the target is bracketed, and refined by Brent's method to
``RTOL``; each sized port's C is then s times its present one, with the diameter of the ideal
orifice of the same choked flow (:func:`~bifac3_model.supply.flow.equivalent_orifice_diameter`). The
sized supply is checked once through :func:`~bifac3_model.supply.response.step_response`.

In this isometric model (plain ISO 6358 ports, no valve dynamics or tubing) the mass flows are
proportional to C, so t99 is exactly proportional to 1/s: the curve is a straight line of slope
-1 on log axes, which the result shows; a supply with effects would bend it (not in the batched
core yet).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import brentq

from ..errors import InvalidInputError, ModelDomainError, as_finite_array, as_gauge_pressure
from ..model.geometry import Geometry
from ..model.parameters import IdentifiedParameters
from ..modes import MODES
from ..supply.batch_steps import isometric_steps
from ..supply.flow import equivalent_orifice_diameter
from ..supply.integrate import SHORTEST_REDUCED_LENGTH
from ..supply.parameters import SupplyParameters
from ..supply.response import step_response
from .engine import LocalEngine
from .tolerance import WorkingPoint, describable, nominal_values

PORTS = ("c", "i", "e")
CURVE_POINTS = 41
RTOL = 1e-6
DEFAULT_SPAN = (0.02, 50.0)
"""Factors of the present conductances the curve spans by default."""


@dataclass(frozen=True)
class ModeSizing:
    """One mode's sizing: the target [s]; ``ports`` it fills; the smallest factor of their present
    conductances (None: not reached within the span); the sized C per port [m^3/(s Pa)] and the
    ideal orifice's diameter [m]; t99 of the sized supply by ``step_response`` [s]; the curve
    (factors, C of the first port, t99)."""

    mode: str
    target: float
    ports: tuple[str, ...]
    factor: float | None
    conductances: dict[str, float] | None
    diameters: dict[str, float] | None
    t99_check: float | None
    t99_present: float
    curve_factor: np.ndarray
    curve_C: np.ndarray
    curve_t99: np.ndarray
    note: str | None = None
    """Why ``factor`` is None: the target met even at the span's smallest factor, or not at its largest."""


@dataclass(frozen=True)
class ValveSizing:
    L: float
    supply_pressure: float
    modes: tuple[ModeSizing, ...]
    engine: str = "local"
    workers: int = 1


def supplied_ports(mode: str) -> tuple[int, ...]:
    """Indices (c, i, e) of the ports ``mode`` fills."""
    return tuple(j for j, f in enumerate(MODES[mode]) if f != 0)


def _scaled(supply: SupplyParameters, mode: str, factors: np.ndarray) -> np.ndarray:
    """(n, 3) conductances: the mode's ports scaled by each factor, the others as they are."""
    C = np.tile(supply.conductances, (np.size(factors), 1))
    for j in supplied_ports(mode):
        C[:, j] *= factors
    return C


def curve_task(task) -> np.ndarray:
    """t99 [s] of each factor: ``task`` = (geometry, params, supply, mode, supply_pressure, L, factors)."""
    geometry, params, supply, mode, p, L, factors = task
    return isometric_steps(geometry, params, supply, mode=mode, supply_pressure=p, L=L,
                           conductances=_scaled(supply, mode, factors)).t99


def check_sizing(geometry: Geometry, supply: SupplyParameters, *, targets: dict, L, supply_pressure,
                 span=DEFAULT_SPAN, params: IdentifiedParameters | None = None
                 ) -> tuple[dict, float, float, tuple[float, float]]:
    """What :func:`valve_sizing` refuses, found without computing: (targets, L, supply_pressure, span); given
    the identified ``params``, an L where the actuator is outside the model in a target's mode too."""
    if not targets:
        raise InvalidInputError("targets", "must give a target t99 for at least one mode")
    out = {}
    for mode, t in dict(targets).items():
        if mode not in MODES:
            raise InvalidInputError("targets", f"names {mode!r}, which is not one of {', '.join(MODES)}")
        t = float(as_finite_array(f"targets.{mode}", t))
        if t <= 0:
            raise InvalidInputError(f"targets.{mode}", f"must be a positive t99 [s]; got {t!r}")
        if not all(supply.conductances[j] > 0 for j in supplied_ports(mode)):
            raise InvalidInputError("supply", f"has a closed port (C = 0) that {mode} fills: give its present "
                                    "conductance, which the sizing scales")
        out[mode] = t
    L = float(as_finite_array("L", L))
    if not SHORTEST_REDUCED_LENGTH * geometry.L_f <= L <= geometry.L_f:
        raise ModelDomainError("L", f"= {L!r} m is outside {SHORTEST_REDUCED_LENGTH:g} L_f to L_f = "
                               f"{geometry.L_f:.6g} m")
    p = float(as_gauge_pressure("supply_pressure", supply_pressure))
    if p <= 0:
        raise InvalidInputError("supply_pressure", f"must be a positive gauge pressure; got {p!r} Pa")
    lo, hi = (float(v) for v in as_finite_array("span", span))
    if not 0 < lo < 1 < hi:
        raise InvalidInputError("span", f"must be [low, high] factors of the present conductances with 0 < low < 1 "
                                f"< high; got [{lo!r}, {hi!r}]")
    if params is not None:
        nominal = {n: np.array([v]) for n, v in nominal_values(geometry, params).items()}
        for mode in out:
            if not describable(nominal, WorkingPoint(mode, L, p))[0]:
                raise ModelDomainError("L", f"= {L!r} m: the actuator is outside the model there in {mode} (a chamber "
                                       "of no volume, the central membrane bulging onto the axis, or a loaded "
                                       "membrane with straight fibres)")
    return out, L, p, (lo, hi)


def valve_sizing(geometry: Geometry, params: IdentifiedParameters, supply: SupplyParameters, *, targets: dict,
                 L: float, supply_pressure: float, span=DEFAULT_SPAN, progress=None, engine=None) -> ValveSizing:
    """The smallest conductances that meet ``targets`` (mode -> t99 [s]) at plate distance ``L`` [m] for a
    step to ``supply_pressure`` [Pa gauge] (module notes)."""
    targets, L, p, (lo, hi) = check_sizing(geometry, supply, targets=targets, L=L, supply_pressure=supply_pressure,
                                           span=span, params=params)
    engine = engine or LocalEngine()
    tell = progress or (lambda fraction, message: None)
    factors = np.geomspace(lo, hi, CURVE_POINTS)
    grid = np.concatenate([[1.0], factors])
    curves = engine.map(curve_task, [(geometry, params, supply, mode, p, L, grid) for mode in targets],
                        lambda j, n: tell(0.8 * j / max(n, 1), f"t99(C) of {list(targets)[j]}"))
    out = []
    for mode, t99 in zip(targets, curves, strict=True):
        target, present, t99 = targets[mode], float(t99[0]), t99[1:]
        ports = tuple(PORTS[j] for j in supplied_ports(mode))
        C_first = factors * supply.conductances[supplied_ports(mode)[0]]
        meets = np.flatnonzero(t99 <= target)
        factor = sized = diameters = check = note = None
        if not meets.size:
            note = (f"not reached within the span: t99 = {t99[-1]:.4g} s at {factors[-1]:g} x the present "
                    "conductances; widen the span upward")
        elif meets[0] == 0 and t99[0] < target:
            note = (f"met even at the span's smallest factor {factors[0]:g} (t99 = {t99[0]:.4g} s): smaller valves "
                    "would do; widen the span downward to size them")
        else:
            k = int(meets[0])
            if k == 0:
                factor = float(factors[0])
            else:
                def gap(s, mode=mode, target=target):
                    return float(curve_task((geometry, params, supply, mode, p, L, np.array([s])))[0]) - target
                factor = float(brentq(gap, factors[k - 1], factors[k], rtol=RTOL, xtol=1e-300))
        if factor is not None:
            C = _scaled(supply, mode, np.array([factor]))[0]
            sized = {PORTS[j]: float(C[j]) for j in supplied_ports(mode)}
            diameters = {name: float(equivalent_orifice_diameter(c)) for name, c in sized.items()}
            check = float(step_response(geometry, params, replace(supply, conductance_c=C[0], conductance_i=C[1],
                                                                  conductance_e=C[2]),
                                        mode=mode, supply_pressure=p, L=L, n_samples=10).t99)
        out.append(ModeSizing(mode, target, ports, factor, sized, diameters, check, present, factors, C_first, t99,
                              note))
    tell(1.0, "done")
    return ValveSizing(L, p, tuple(out), engine.name, engine.workers)
