"""The integrator shared by the step response, the load simulation and the replay.


The supply ODE is stiff near equilibrium (laminar region of the port flow) and, with a
load, couples to a mechanical oscillator: it is integrated with an implicit method
(``Radau`` by default); a solver failure raises :class:`SolverError` with the solver's
message.
"""

from __future__ import annotations

import numpy as np

from .._kernels.lazy import lazy_function
from ..errors import (
    SolverError,
)

solve_ivp = lazy_function("scipy.integrate", "solve_ivp")

SHORTEST_REDUCED_LENGTH = 0.05
"""Shortest L/L_f a simulation may reach (the arc is then almost a full circle)."""
WARNING_SAMPLES = 2001
"""Samples on which :func:`simulate` looks for validity warnings, at least (with the ones asked for)."""

def integrate(rhs, t_span, y0, t_eval, breakpoints=(), events=None, method="Radau", **options):
    """solve_ivp over the segments between breakpoints -> (t, y, (time, index) of the terminal event that
    stopped it, or None); raise SolverError on failure."""
    t0, t1 = t_span
    cuts = sorted({t0, t1, *[b for b in breakpoints if t0 < b < t1]})
    ts, ys, term = [], [], None
    y = np.asarray(y0, dtype=float)
    for a, b in zip(cuts[:-1], cuts[1:], strict=True):
        seg_eval = t_eval[(t_eval >= a) & (t_eval <= b)] if t_eval is not None else None
        if seg_eval is not None and ts and seg_eval.size and seg_eval[0] == ts[-1][-1]:
            seg_eval = seg_eval[1:]
        try:
            sol = solve_ivp(rhs, (a, b), y, method=method, t_eval=seg_eval, events=events, dense_output=True,
                            **options)
        except ValueError as exc:  # scipy's own check of a state that became infinite or NaN
            raise SolverError(f"the {method} integrator failed between t = {a:.6g} s and {b:.6g} s: {exc} (the "
                              "inputs drive the model out of its range: check the forces and pressures)") from None
        if sol.status < 0:
            raise SolverError(f"the {method} integrator failed at t = {sol.t[-1]:.6g} s: {sol.message}")
        ts.append(sol.t)
        ys.append(sol.y)
        if sol.status == 1:  # a terminal event
            term = next((float(e[0]), k) for k, e in enumerate(sol.t_events) if e.size)
            break
        # the next segment starts from the state at b: a sample there, else the solver's own dense
        # output (an integration restarted from the last sample's state gives another trajectory
        # when a supply step falls between samples than when it falls on one)
        y = sol.y[:, -1] if seg_eval is not None and seg_eval.size and seg_eval[-1] == b else sol.sol(b)
    return np.concatenate(ts), np.concatenate(ys, axis=1), term
