"""Compile the package's kernels once, at install: ``python -m bifac3_model.warm``."""

from __future__ import annotations

import time

from ._kernels.jit import cache_dir


def warm() -> float:
    """Compile (or load from the cache) the package's kernels by running each once on the prototype: the
    forces and their checks, the single and batched step responses, a replay (its compiled adaptive
    integrator, :mod:`bifac3_model.supply.adaptive_replay`), the design stage's bound, the loops' replays
    and effects. A fresh install compiles them in 30-35 s on a 2-core machine (the replay's integrator
    about 4 s of it); its first request would otherwise wait that long (a client's timeout may expire first).
    The install scripts and the Dockerfile run it (``python -m bifac3_model.warm``). Seconds taken."""
    import numpy as np

    from . import PROTOTYPE, check_validity, ideal_force, identified_force
    from .model.geometry import one_minus_sinc
    from .supply.batch_steps import isometric_steps
    from .supply.replay import replay
    from .supply.response import step_response

    start = time.monotonic()
    g, k, s = PROTOTYPE.geometry, PROTOTYPE.identified, PROTOTYPE.supply
    L = [0.07, 0.08]
    identified_force(L, [0.0, 1e3], 7e4, 7e4, g, k)
    identified_force(0.08, 0.0, 7e4, 7e4, g, k)  # one point: its own kernel
    ideal_force(L, [0.0, 1e3], 7e4, 7e4, g)
    check_validity(L, [0.0, 1e3], 7e4, 7e4, g, k)
    step_response(g, k, s, mode="tension", supply_pressure=7.5e4, L=0.075, n_samples=10)
    isometric_steps(g, k, s, mode=["tension", "compression_a"], supply_pressure=7.5e4, L=0.075)
    t = np.linspace(0.0, 0.05, 51)
    replay(g, k, s, t=t, L=np.full(t.size, 0.075), p_supply=np.tile([[0.0], [7.5e4], [7.5e4]], (1, t.size)))
    one_minus_sinc(np.pi / 2 - 0.1)  # the design stage's bound on the working stroke
    _warm_measured_data(g, k, s)
    return time.monotonic() - start


def _warm_measured_data(g, k, s) -> None:
    """The kernels of the loops: a short recorded transient with a supply effect of each kind, replayed
    adaptively and as a batch, and the static loop's effects on a short campaign."""

    from .identification.supply_loop.fit import heldout_rmse
    from .identification.testbench import synthetic_campaign, synthetic_transient_campaign
    from .model.effects import LIBRARY, Effect, augmented_force
    from .supply.effects import SUPPLY_LIBRARY, SupplyEffect

    kinds = {}
    for name, spec in SUPPLY_LIBRARY.items():  # one of each kind: valve, tubing, leak, heat exchange...
        kinds.setdefault(name.split("_")[0], SupplyEffect(name, spec.scales))
    effects = tuple(kinds.values())
    data = synthetic_transient_campaign(g, k, s, modes=("tension",), reduced_lengths=(0.88,), duration=0.02,
                                        supply_effects=effects)
    heldout_rmse(data, g, s)
    heldout_rmse(data, g, s, supply_effects=effects)
    d, _ = synthetic_campaign(g, k, (), seed=0)
    force_effects = [Effect(name, spec.scales) for name, spec in LIBRARY.items()]
    augmented_force(d.L, d.p_c, d.p_i, d.p_e, g, k, force_effects, direction=d.direction(), velocity=d.velocity(),
                    measured=True, pressure_noise=d.membrane_noise(), t=d.t)


if __name__ == "__main__":
    print(f"bifac3 kernels ready in {warm():.1f} s (cache: {cache_dir() or 'in memory'})")
