"""The compiled adaptive integrator of :func:`~bifac3_model.supply.replay.replay`: the Rosenbrock
method RODAS4 with its embedded error estimate and step-size control, stepping within each sample
interval of a recorded run.

RODAS4 (Hairer and Wanner, Solving ordinary differential equations II, 2nd ed., 1996, section IV.7,
the method of their code RODAS; coefficients to 16 digits in its ``rodas.f``) is a six-stage
linearly implicit method of order 4: each stage solves a linear system with the one matrix
I - gamma h J (gamma = 1/4; J the Jacobian at the step's start) - no Newton iteration, so a step
costs the same whatever the stiffness. It is L-stable and stiffly accurate (a valve of 10 us or a
tube of 1e-8 m^3, far faster than any step, is damped, not rung), and its fifth stage is an
embedded solution of order 3: the last stage's increment is the estimate of the local error. A step
is accepted when max_i |est_i| / (atol + rtol max(|y_i|, |y_new_i|)) <= 1 (the largest over the
states, stricter than a root mean square), and the next step is that step times 0.9 err^(-1/4),
within [1/5, 5] times (after a rejection, at most 1 times).

The inputs depend on time within a sample interval: the stages take the time derivative of the rates
at the step's start (forward difference, backward at a segment's end) as the method prescribes, and
the Jacobian is the forward difference of :func:`~bifac3_model.supply.effects.rates_into`, its
columns of different ports differenced together (:mod:`bifac3_model.supply.batch_replay`). A
rejected step is retried from the same Jacobian and time derivative: only I - gamma h J is factored
again.

The steps never straddle a sample: each sample interval [t_k, t_k+1] (split further at the cuts
``inner_cuts`` inside it) is integrated from its start to its end, the last step shortened to land
on the end, where the state is recorded. Across a sample where no input bends the step-size
proposal carries on (the step before it was cut short, its proposal is kept); where an input bends
(``restart``, and at every inner cut) the step size is chosen afresh: the smaller of that proposal
and Hairer, Norsett and Wanner's starting step, from the rates on either side of a trial Euler step
(as scipy's solvers start). A noisy recording bends at every sample; the work there is mostly the
smooth steps between samples (about 40 us at the tolerances of a 75 kPa step, where the error
estimate sets them), the rest the corners of the rates (the flow function's laminar segment, met by
a chamber that follows a noisy supply), which cost a few rejected steps each.
Inputs as the replay's convention has them: supply pressures linear between samples (a valve's at
t - dead_time, its first sample's value before t[0]), volumes the cubic Hermite interpolant of
:func:`~bifac3_model.model.volumes.volumes_between_samples`.
"""

from __future__ import annotations

import numpy as np

from .._kernels.jit import jit
from .batch_replay import (
    _column_groups,
    _copy,
    _lu_factor,
    _lu_solve,
    _newton_matrix,
    _ports_of_states,
    _volumes_between_samples,
)
from .effects import DEAD_TIME, LEAK_CI, LEAK_IE, rates_into

ERROR_SAFETY = 0.9
"""Factor of the step-size proposal below the one that would meet the tolerance exactly [-]."""
SMALLEST_STEP_FACTOR, LARGEST_STEP_FACTOR = 0.2, 5.0
"""Bounds of the ratio of a step to the one before it [-]."""
SHORTEST_STEP = 1e-10
"""Shortest step, as a fraction of the sample interval, before the integration is declared failed [-]."""
MAX_STEPS_PER_INTERVAL = 100_000
LANDING_SLACK = 1e-3
"""A step this fraction longer than proposed is taken to land on the next sample or cut rather than
leave a sliver to it [-]."""
TIME_STEP = 1.5e-8
"""Step of the forward difference of the rates in time, as a fraction of the sample interval
(about the square root of the double precision) [-]."""

# Status codes of replay_intervals (besides the sample index reached, >= 0)
FAILED_STEP = -1
FAILED_STEPS = -2

# RODAS4 (rodas.f, METH = 1): stage times C_i, the stages' arguments A_ij, the couplings C_ij of the
# stage increments and the coefficients D_i of the rates' time derivative
GAMMA = 0.25
C2, C3, C4 = 0.386, 0.21, 0.63
D1, D2, D3, D4 = 0.25, -0.1043, 0.1035, -0.0362
A21 = 1.544
A31, A32 = 0.9466785280815826, 0.2557011698983284
A41, A42, A43 = 3.314825187068521, 2.896124015972201, 0.9986419139977817
A51, A52, A53, A54 = 1.221224509226641, 6.019134481288629, 12.53708332932087, -0.6878860361058950
C21 = -5.6688
C31, C32 = -2.430093356833875, -0.2063599157091915
C41, C42, C43 = -0.1073529058151375, -9.594562251023355, -20.47028614809616
C51, C52, C53, C54 = 7.496443313967647, -10.24680431464352, -33.99990352819905, 11.70890893206160
C61, C62, C63, C64, C65 = (8.083246795921522, -7.981132988064893, -31.52159432874371, 16.31930543123136,
                           -6.058818238834054)


@jit
def _supply_at(x, t, P_s_row) -> float:
    """The supply pressure row linear between samples at time x, its first (last) value before
    (after) the record: np.interp, compiled without allocating."""
    N = t.shape[0]
    if x <= t[0]:
        return P_s_row[0]
    if x >= t[N - 1]:
        return P_s_row[N - 1]
    lo, hi = 0, N - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if t[mid] <= x:
            lo = mid
        else:
            hi = mid
    w = (x - t[lo]) / (t[hi] - t[lo])
    return P_s_row[lo] + w * (P_s_row[hi] - P_s_row[lo])


@jit
def _inputs(supply, V, dV_dt, k, time, t, V_s, dV_s, velocity, P_s, delays) -> None:
    """Supply pressures (each delayed by its valve's dead time), volumes and their rates at ``time``
    within the sample interval [t_k, t_k+1]."""
    h = t[k + 1] - t[k]
    s = (time - t[k]) / h
    for c in range(3):
        V[c], dV_dt[c] = _volumes_between_samples(V_s[c, k], V_s[c, k + 1], dV_s[c, k], dV_s[c, k + 1],
                                                  velocity[k] * h, s, h)
        if delays[c] > 0.0:
            supply[c] = _supply_at(time - delays[c], t, P_s[c])
        else:
            supply[c] = P_s[c, k] + s * (P_s[c, k + 1] - P_s[c, k])


@jit
def _weighted(x, y, rtol, atol) -> float:
    """max_q |x_q| / (atol + rtol |y_q|); NaN if any x_q is NaN."""
    out = 0.0
    for q in range(x.shape[0]):
        e = abs(x[q]) / (atol + rtol * abs(y[q]))
        if e != e:
            return e
        out = max(out, e)
    return out


@jit
def _initial_step(y, f0, k, time, span, t, V_s, dV_s, velocity, P_s, P_0, params, layout, delays, rtol, atol,
                  supply, V, dV_dt, yp, fp) -> float:
    """A first step from ``time`` after a cut (Hairer, Norsett and Wanner's, as scipy's
    ``select_initial_step``, for an error estimate of order 3), at most ``span``; ``supply``, ``V``,
    ``dV_dt``, ``yp`` and ``fp`` are room to work in."""
    d0 = _weighted(y, y, rtol, atol)
    d1 = _weighted(f0, y, rtol, atol)
    h0 = 1e-6 * span if d0 < 1e-5 or d1 < 1e-5 else 0.01 * d0 / d1
    h0 = min(h0, span)
    for q in range(y.shape[0]):
        yp[q] = y[q] + h0 * f0[q]
    _inputs(supply, V, dV_dt, k, time + h0, t, V_s, dV_s, velocity, P_s, delays)
    rates_into(fp, yp, supply, V, dV_dt, P_0, params, layout)
    for q in range(y.shape[0]):
        fp[q] -= f0[q]
    d2 = _weighted(fp, y, rtol, atol) / h0
    if not d2 == d2:  # NaN: the trial step left the finite numbers
        return 1e-3 * h0
    largest = max(d1, d2)
    h1 = max(1e-6, 1e-3 * h0) if largest <= 1e-15 else (0.01 / largest) ** 0.25
    return min(100.0 * h0, h1, span)


@jit
def _stage(u, coupling, f, h, W, pivots, inverse_diagonal) -> None:
    """A stage's increment u <- gamma W^-1 (h f + coupling), with the factored W = I - gamma h J, f the
    rates at the stage's argument and ``coupling`` the earlier increments' and the time derivative's
    terms."""
    for q in range(u.shape[0]):
        u[q] = GAMMA * (h * f[q] + coupling[q])
    _lu_solve(W, pivots, inverse_diagonal, u)


@jit(allocates=True)
def replay_intervals(P_out, y, control, cursor, t, V_s, dV_s, velocity, P_s, P_0, params, layout, restart,
                     inner_cuts, rtol, atol, steps_per_call) -> int:
    """Integrate the sample intervals from ``cursor[0]`` on, until the end of the record or until
    ``steps_per_call`` steps have been taken (then at the end of a sample interval, so that the
    caller may look at the clock between sample intervals). Absolute chamber pressures at each sample
    reached into P_out (3, N); the state ``y`` (n,) is carried on in place.

    ``control`` (2,) floats: the step-size proposal (0 for none), then the time of a failure.
    ``cursor`` (4,) integers: the next sample interval, the next entry of ``inner_cuts`` (times of
    cuts strictly inside sample intervals, sorted), the steps and the rejected steps taken so far.
    ``restart`` (N,): 1 where an input bends at the sample (the step size is chosen afresh).

    Returns the sample index reached (N - 1: the end), or FAILED_STEP (the step size fell below
    SHORTEST_STEP of the sample interval: the state left the finite numbers, or the error estimate
    would not come down) or FAILED_STEPS (more than MAX_STEPS_PER_INTERVAL steps in one interval),
    with the time reached in control[1]."""
    n = y.shape[0]
    N = t.shape[0]
    delays = params[DEAD_TIME:DEAD_TIME + 3]
    coupled = params[LEAK_CI] != 0.0 or params[LEAK_IE] != 0.0
    port_of = _ports_of_states(layout, n)
    groups = _column_groups(port_of, coupled)
    W = np.empty((n, n))
    I_plus_J = np.empty((n, n))
    pivots = np.empty(n, dtype=np.int64)
    vectors = np.empty((14, n))
    inverse_diagonal, y_new, f0, f, fp, yp, f_t, u1, u2, u3, u4, u5, u6, scale_y = (
        vectors[0], vectors[1], vectors[2], vectors[3], vectors[4], vectors[5], vectors[6], vectors[7], vectors[8],
        vectors[9], vectors[10], vectors[11], vectors[12], vectors[13])
    inputs = np.empty((6, 3))
    supply0, V0, dV0, supply, V, dV = inputs[0], inputs[1], inputs[2], inputs[3], inputs[4], inputs[5]
    h = control[0]
    cut = cursor[1]
    steps_here = 0
    k = cursor[0]
    while k < N - 1:
        interval = t[k + 1] - t[k]
        shortest = SHORTEST_STEP * interval
        a = t[k]
        fresh = restart[k] != 0 or not h > 0.0
        while a < t[k + 1]:
            b = t[k + 1]
            if cut < inner_cuts.shape[0] and inner_cuts[cut] < b:
                b = inner_cuts[cut]
            time = a
            _inputs(supply0, V0, dV0, k, time, t, V_s, dV_s, velocity, P_s, delays)
            rates_into(f0, y, supply0, V0, dV0, P_0, params, layout)
            if fresh:
                start = _initial_step(y, f0, k, time, b - a, t, V_s, dV_s, velocity, P_s, P_0, params, layout,
                                      delays, rtol, atol, supply, V, dV, yp, fp)
                h = start if not h > 0.0 else min(h, start)
            in_interval = 0
            rejected = False
            jacobian = False  # J and the rates' time derivative at (time, y), kept while a step is retried
            while time < b:
                wanted = h
                last = time + (1.0 + LANDING_SLACK) * h >= b
                step = b - time if last else h
                end = b if last else time + step
                if not jacobian:
                    # the rates' time derivative at the step's start, differenced within the segment (whose
                    # cuts are at least a millionth of a sample interval apart: far more than dt)
                    dt = TIME_STEP * interval
                    if time + dt > b:
                        dt = -dt
                    _inputs(supply, V, dV, k, time + dt, t, V_s, dV_s, velocity, P_s, delays)
                    rates_into(f_t, y, supply, V, dV, P_0, params, layout)
                    for q in range(n):
                        f_t[q] = (f_t[q] - f0[q]) / dt
                    # I + J: the batch replay's Newton matrix I - dh J with dh = -1
                    _newton_matrix(I_plus_J, y, f0, -1.0, supply0, V0, dV0, P_0, params, layout, groups, coupled,
                                   port_of, yp, fp)
                    jacobian = True
                for q in range(n):
                    for col in range(n):
                        unit = 1.0 if q == col else 0.0
                        W[q, col] = unit - GAMMA * step * (I_plus_J[q, col] - unit)
                _lu_factor(W, pivots, inverse_diagonal)
                hh = step * step
                for q in range(n):
                    yp[q] = hh * D1 * f_t[q]
                _stage(u1, yp, f0, step, W, pivots, inverse_diagonal)
                for q in range(n):
                    y_new[q] = y[q] + A21 * u1[q]
                _inputs(supply, V, dV, k, time + C2 * step, t, V_s, dV_s, velocity, P_s, delays)
                rates_into(f, y_new, supply, V, dV, P_0, params, layout)
                for q in range(n):
                    yp[q] = C21 * u1[q] + hh * D2 * f_t[q]
                _stage(u2, yp, f, step, W, pivots, inverse_diagonal)
                for q in range(n):
                    y_new[q] = y[q] + A31 * u1[q] + A32 * u2[q]
                _inputs(supply, V, dV, k, time + C3 * step, t, V_s, dV_s, velocity, P_s, delays)
                rates_into(f, y_new, supply, V, dV, P_0, params, layout)
                for q in range(n):
                    yp[q] = C31 * u1[q] + C32 * u2[q] + hh * D3 * f_t[q]
                _stage(u3, yp, f, step, W, pivots, inverse_diagonal)
                for q in range(n):
                    y_new[q] = y[q] + A41 * u1[q] + A42 * u2[q] + A43 * u3[q]
                _inputs(supply, V, dV, k, time + C4 * step, t, V_s, dV_s, velocity, P_s, delays)
                rates_into(f, y_new, supply, V, dV, P_0, params, layout)
                for q in range(n):
                    yp[q] = C41 * u1[q] + C42 * u2[q] + C43 * u3[q] + hh * D4 * f_t[q]
                _stage(u4, yp, f, step, W, pivots, inverse_diagonal)
                for q in range(n):
                    y_new[q] = y[q] + A51 * u1[q] + A52 * u2[q] + A53 * u3[q] + A54 * u4[q]
                _inputs(supply, V, dV, k, end, t, V_s, dV_s, velocity, P_s, delays)
                rates_into(f, y_new, supply, V, dV, P_0, params, layout)
                for q in range(n):
                    yp[q] = C51 * u1[q] + C52 * u2[q] + C53 * u3[q] + C54 * u4[q]
                _stage(u5, yp, f, step, W, pivots, inverse_diagonal)
                for q in range(n):
                    y_new[q] += u5[q]  # the embedded solution, of order 3
                rates_into(f, y_new, supply, V, dV, P_0, params, layout)
                for q in range(n):
                    yp[q] = C61 * u1[q] + C62 * u2[q] + C63 * u3[q] + C64 * u4[q] + C65 * u5[q]
                _stage(u6, yp, f, step, W, pivots, inverse_diagonal)
                finite = True
                for q in range(n):
                    y_new[q] += u6[q]  # order 4; u6 estimates the embedded solution's error
                    scale_y[q] = max(abs(y[q]), abs(y_new[q]))
                    finite = finite and np.isfinite(y_new[q])
                err = _weighted(u6, scale_y, rtol, atol) if finite else np.inf
                steps_here += 1
                in_interval += 1
                cursor[2] += 1
                if in_interval > MAX_STEPS_PER_INTERVAL:
                    control[1] = time
                    return FAILED_STEPS
                if not err == err or err == np.inf:  # the state left the finite numbers
                    err = 1e10
                factor = LARGEST_STEP_FACTOR if err == 0.0 else ERROR_SAFETY * err ** -0.25
                factor = min(max(factor, SMALLEST_STEP_FACTOR), LARGEST_STEP_FACTOR)
                if err > 1.0:
                    cursor[3] += 1
                    rejected = True
                    h = step * min(factor, 1.0)
                    if h < shortest:
                        control[1] = time
                        return FAILED_STEP
                    continue
                _copy(y, y_new)
                time = end
                jacobian = False
                h = step * (min(factor, 1.0) if rejected else factor)
                rejected = False
                if last and wanted > h:
                    h = wanted  # a step shortened to land on the cut says little about the next one
                if time < b:
                    _copy(supply0, supply)
                    _copy(V0, V)
                    _copy(dV0, dV)
                    rates_into(f0, y, supply0, V0, dV0, P_0, params, layout)
            if b < t[k + 1]:
                cut += 1
                fresh = True  # an inner cut: a delayed input bends there
            a = b
        for c in range(3):
            P_out[c, k + 1] = y[c]
        k += 1
        if steps_here >= steps_per_call:
            break
    control[0] = h
    cursor[0] = k
    cursor[1] = cut
    return k
