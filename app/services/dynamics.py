"""The supply side in time: isometric step responses (Table 1), the actuator driving a load, the model
driven by a recorded run's inputs."""

from __future__ import annotations

import bifac3_model as bm

from ..schemas import ReplayIn, SimulateIn, StepIn, build_effects, build_history, build_supply_effects

SIMULATION_BUDGET = 5.0
"""Computing-time budget of one load simulation or replay [s]; beyond it the request is refused (422)."""


def step(body: StepIn) -> bm.StepResponse:
    """The supply step from ambient to ``body.supply_pressure`` on the ports of ``body.mode``, plate
    distance held at ``body.L``, until the force has settled within 1 %."""
    g, k, s = body.parts(need_supply=True)
    return bm.step_response(g, k, s, mode=body.mode, supply_pressure=body.supply_pressure, L=body.L,
                            n_samples=body.n_samples, effects=build_effects(body.effects),
                            supply_effects=build_supply_effects(body.supply_effects))


def simulate(body: SimulateIn):
    """The actuator driving ``body.load`` under the supply-pressure histories of ``body``, at most
    SIMULATION_BUDGET of computing time."""
    g, k, s = body.parts(need_supply=True)
    ld = body.load
    load = bm.Load(mass=ld.mass, stiffness=ld.stiffness, spring_length=ld.spring_length, damping=ld.damping,
                   external_force=build_history(ld.external_force) if ld.external_force else bm.Constant(0.0))
    return bm.simulate(g, k, s, load, supply_pressures={p: build_history(h) for p, h in body.supply_pressures.items()},
                       duration=body.duration, L0=body.L0, v0=body.v0,
                       initial_pressures=tuple(body.initial_pressures) if body.initial_pressures else None,
                       n_samples=body.n_samples, max_wall_time=SIMULATION_BUDGET, effects=build_effects(body.effects),
                       supply_effects=build_supply_effects(body.supply_effects))


def replay(body: ReplayIn):
    """Chamber pressures and force of the identified model at the recorded times of ``body``, driven by its
    recorded supply pressures and plate distance, at most SIMULATION_BUDGET of computing time."""
    g, k, s = body.parts(need_supply=True)
    return bm.replay(g, k, s, t=body.t, L=body.L, p_supply=[body.ps_c, body.ps_i, body.ps_e],
                     initial_pressures=body.initial_pressures, effects=build_effects(body.effects),
                     supply_effects=build_supply_effects(body.supply_effects), max_wall_time=SIMULATION_BUDGET)
