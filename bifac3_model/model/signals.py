"""Sensor dynamics applied to a sampled series: the first-order lag of a reading."""

from __future__ import annotations

import numpy as np

from .._kernels.jit import jit


def first_order_lag(t, u, tau: float) -> np.ndarray:
    """Reading y of a first-order sensor, tau dy/dt + y = u, for an input ``u`` sampled at the
    increasing times ``t`` [s] and linear between samples, settled (y = u) at t[0].

    Exact for a piecewise-linear input: with slope s on [t_k, t_{k+1}] (step h) the lag e = y - u
    obeys e_{k+1} = a e_k - tau s (1 - a), a = exp(-h / tau); on a ramp e tends to -tau s. A gap in
    the series (h >> tau) lets the sensor settle. Cost: one compiled pass over the samples.
    """
    t, u = (np.require(x, dtype=float, requirements="CW") for x in (t, u))  # one compiled signature
    if not tau > 0 or u.size < 2:
        return u.copy()
    e = np.empty(u.size)
    _lag_error(t, u, float(tau), e)
    return u + e


@jit
def _lag_error(t, u, tau, e):
    e[0] = 0.0
    lag = 0.0
    for k in range(1, u.size):
        h = t[k] - t[k - 1]
        if h > 0:
            x = -h / tau
            lag = np.exp(x) * lag + tau * (u[k] - u[k - 1]) / h * np.expm1(x)
        e[k] = lag
