"""Identified evaluation: identified characteristics, isometric step responses, the actuator driving a load."""

from __future__ import annotations

from fastapi import Depends

from ..answers import identified_characteristics_out, replay_out, simulate_out, step_out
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
)
from ..services import dynamics
from ..services.design import identified_characteristics

router = APIRouter(prefix="/api/v1/identified", tags=["identified evaluation"],
                   responses={422: {"model": ErrorResponse}})


@router.post("/characteristics", response_model=IdentifiedCharacteristicsOut,
             summary="Identified-model characteristics (figure 15)")
def characteristics(body: IdentifiedCharacteristicsIn) -> IdentifiedCharacteristicsOut:
    g, k, _ = body.parts()
    return identified_characteristics_out(identified_characteristics(g, k, body.pressures, body.n_points))


@router.post("/step", response_model=StepOut, summary="Isometric step response (Table 1)",
             dependencies=[Depends(quick_work)])
def step(body: StepIn) -> StepOut:
    """Supply step from ambient to `supply_pressure` on the ports of `mode`, plate distance held at
    `L`; the response is simulated until the force has settled within 1 % (at most 19.2 s)."""
    return step_out(dynamics.step(body))


@router.post("/simulate", response_model=SimulateOut, summary="The actuator driving a load")
def simulate(body: SimulateIn, _slot: None = Depends(heavy_work)) -> SimulateOut:
    """Mass, spring, damper and external force on the moving plate, supply-pressure histories per
    port. Bounded: at most 5 s simulated and 5 s of computing time per request."""
    return simulate_out(dynamics.simulate(body))


@router.post("/replay", response_model=ReplayOut, summary="The model driven by a recorded run's inputs",
             dependencies=[Depends(quick_work)])
def replay(body: ReplayIn) -> ReplayOut:
    """Chamber pressures and force of the identified model at exactly the recorded times, driven by
    the recorded supply pressures (upstream of each port's valve) and plate distance: how a
    recorded transient is compared with the model. Inputs are linear between samples (first-order
    hold) and equal to their first value before `t[0]`; the chambers start at `initial_pressures`
    (ambient if absent) with the gas at ambient temperature. Bounded: 5 s of computing time. A quick
    computation (tens of milliseconds for a 0.3 s run at 1-2 kHz): requests beyond the worker's
    slots wait for one, as step responses do, instead of being refused."""
    return replay_out(dynamics.replay(body))
