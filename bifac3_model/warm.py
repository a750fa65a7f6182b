"""Compile the package's kernels once, at install: ``python -m bifac3_model.warm``."""

from __future__ import annotations

import time

from ._jit import cache_dir


def warm() -> float:
    """Compile (or load from the cache) the package's kernels by running each once on the prototype: the
    forces and their checks, the single and batched step responses, a replay. A fresh install compiles
    them in 15-20 s on a 2-core machine; its first request would otherwise wait that long (a client's
    timeout may expire first). The install scripts
    and the Dockerfile run it (``python -m bifac3_model.warm``). Seconds taken."""
    import numpy as np

    from . import PROTOTYPE, check_validity, ideal_force, identified_force
    from .batch_steps import isometric_steps
    from .dynamics import replay, step_response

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
    return time.monotonic() - start


if __name__ == "__main__":
    print(f"bifac3 kernels ready in {warm():.1f} s (cache: {cache_dir() or 'in memory'})")
