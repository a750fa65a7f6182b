"""Identified evaluation: identified characteristics, isometric step responses, the actuator driving a load."""

from __future__ import annotations

import numpy as np
from fastapi import Depends

import bifac3_model as bm
from bifac3_model.design.detailed import characteristic, force_range, tensile_stroke
from bifac3_model.modes import MODES

from ..limits import heavy_work, quick_work
from ..routing import APIRouter
from ..schemas import (
    ErrorResponse,
    IdentifiedCharacteristicsIn,
    IdentifiedCharacteristicsOut,
    ReplayIn,
    ReplayOut,
    SimulateIn,
    SimulateOut,
    StepIn,
    StepOut,
    build_effects,
    build_history,
    build_supply_effects,
    warnings_out,
)
from .detailed import curve_out

router = APIRouter(prefix="/api/v1/identified", tags=["identified evaluation"],
                   responses={422: {"model": ErrorResponse}})

SIMULATION_BUDGET = 5.0
"""Computing-time budget of one load simulation [s]; beyond it the request is refused (422)."""


@router.post("/characteristics", response_model=IdentifiedCharacteristicsOut,
             summary="Identified-model characteristics (figure 15)")
def characteristics(body: IdentifiedCharacteristicsIn) -> IdentifiedCharacteristicsOut:
    g, k, _ = body.parts()
    x = np.linspace(0.5, 1.0, body.n_points)
    model = {mode: [characteristic(g, mode, p, model="identified", params=k, x=x) for p in body.pressures]
             for mode in MODES}
    strokes = [tensile_stroke(g, p, model="identified", params=k) for p in body.pressures]
    return IdentifiedCharacteristicsOut(curves={mode: [curve_out(c) for c in cs] for mode, cs in model.items()},
                                        strokes=strokes,
                                        force_range=force_range([c for cs in model.values() for c in cs], g, k))


@router.post("/step", response_model=StepOut, summary="Isometric step response (Table 1)",
             dependencies=[Depends(quick_work)])
def step(body: StepIn) -> StepOut:
    """Supply step from ambient to `supply_pressure` on the ports of `mode`, plate distance held at
    `L`; the response is simulated until the force has settled within 1 % (at most 19.2 s)."""
    g, k, s = body.parts(need_supply=True)
    r = bm.step_response(g, k, s, mode=body.mode, supply_pressure=body.supply_pressure, L=body.L,
                         n_samples=body.n_samples, effects=build_effects(body.effects),
                         supply_effects=build_supply_effects(body.supply_effects))
    return step_out(r)


def step_out(r: bm.StepResponse) -> StepOut:
    """The API form of a :class:`bifac3_model.StepResponse`."""
    return StepOut(t=r.t.tolist(), F=r.F.tolist(), p_c=r.p_c.tolist(), p_i=r.p_i.tolist(), p_e=r.p_e.tolist(),
                   t99=r.t99, F_initial=r.F_initial, F_final=r.F_final, warnings=warnings_out(r.warnings))


@router.post("/simulate", response_model=SimulateOut, summary="The actuator driving a load")
def simulate(body: SimulateIn, _slot: None = Depends(heavy_work)) -> SimulateOut:
    """Mass, spring, damper and external force on the moving plate, supply-pressure histories per
    port. Bounded: at most 5 s simulated and 5 s of computing time per request."""
    g, k, s = body.parts(need_supply=True)
    ld = body.load
    load = bm.Load(mass=ld.mass, stiffness=ld.stiffness, spring_length=ld.spring_length, damping=ld.damping,
                   external_force=build_history(ld.external_force) if ld.external_force else bm.Constant(0.0))
    sim = bm.simulate(g, k, s, load, supply_pressures={p: build_history(h) for p, h in body.supply_pressures.items()},
                      duration=body.duration, L0=body.L0, v0=body.v0,
                      initial_pressures=tuple(body.initial_pressures) if body.initial_pressures else None,
                      n_samples=body.n_samples, max_wall_time=SIMULATION_BUDGET, effects=build_effects(body.effects),
                      supply_effects=build_supply_effects(body.supply_effects))
    return SimulateOut(t=sim.t.tolist(), L=sim.L.tolist(), v=sim.v.tolist(), F=sim.F.tolist(),
                       p_c=sim.p_c.tolist(), p_i=sim.p_i.tolist(), p_e=sim.p_e.tolist(),
                       p_sc=sim.p_sc.tolist(), p_si=sim.p_si.tolist(), p_se=sim.p_se.tolist(),
                       warnings=warnings_out(sim.warnings))


@router.post("/replay", response_model=ReplayOut, summary="The model driven by a recorded run's inputs")
def replay(body: ReplayIn, _slot: None = Depends(heavy_work)) -> ReplayOut:
    """Chamber pressures and force of the identified model at exactly the recorded times, driven by
    the recorded supply pressures (upstream of each port's valve) and plate distance: how a
    recorded transient is compared with the model. Inputs are linear between samples (first-order
    hold) and equal to their first value before `t[0]`; the chambers start at `initial_pressures`
    (ambient if absent) with the gas at ambient temperature. Bounded: 5 s of computing time."""
    g, k, s = body.parts(need_supply=True)
    r = bm.replay(g, k, s, t=body.t, L=body.L, p_supply=[body.ps_c, body.ps_i, body.ps_e],
                  initial_pressures=body.initial_pressures, effects=build_effects(body.effects),
                  supply_effects=build_supply_effects(body.supply_effects), max_wall_time=SIMULATION_BUDGET)
    return ReplayOut(t=r.t.tolist(), p_c=r.p_c.tolist(), p_i=r.p_i.tolist(), p_e=r.p_e.tolist(), F=r.F.tolist(),
                     warnings=warnings_out(r.warnings))
