"""Random valid designs around the prototype, for the batched core's tests and benchmarks."""

import numpy as np

import bifac3_model as bm
from bifac3_model.model.geometry import GeometryBatch
from bifac3_model.model.parameters import ParameterBatch

P = bm.PROTOTYPE
MODES = ("tension", "compression_a", "compression_b")


def random_members(n, seed):
    """Valid designs around the prototype: radii, fibre lengths, parameters, conductances, the test."""
    rng = np.random.default_rng(seed)
    g = P.geometry
    r_e = g.r_e * rng.uniform(0.7, 1.5, n)
    r_i = r_e * rng.uniform(0.6, 0.9, n) * (g.r_i / g.r_e) / 0.75
    r_c = r_i * rng.uniform(0.5, 0.85, n) * (g.r_c / g.r_i) / 0.7
    r_i, r_c = np.minimum(r_i, 0.97 * r_e), np.minimum(r_c, 0.95 * np.minimum(r_i, 0.97 * r_e))
    L_fe = g.L_fe * rng.uniform(0.7, 1.4, n)
    L_fc = L_fe * rng.uniform(0.97, 1.03, n)
    k = P.identified.k * rng.uniform(0.5, 2.0, n)
    c_m = P.identified.c_m * rng.uniform(-1.0, 2.0, n)
    c_e = P.identified.c_e * rng.uniform(0.5, 1.5, n)
    c_c = P.identified.c_c * rng.uniform(0.5, 1.5, n)
    C = P.supply.conductances * rng.uniform(0.3, 3.0, (n, 3))
    mode = rng.choice(MODES, n)
    p_s = rng.uniform(20e3, 300e3, n)
    L = np.minimum(L_fe, L_fc) * rng.uniform(0.6, 0.98, n)
    return GeometryBatch(r_e, r_i, r_c, L_fe, L_fc), ParameterBatch(k, c_m, c_e, c_c), C, mode, p_s, L
