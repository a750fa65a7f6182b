"""Many recorded runs, or one run under many parameter sets, replayed at once.

:func:`~bifac3_model.supply.replay.replay` integrates one run with an adaptive method (a compiled
Rosenbrock method, :mod:`~bifac3_model.supply.adaptive_replay`, its step size chosen afresh at every
sample where an input bends): exact to its tolerance, 7-9 ms for 0.3 s of a noisy 1 kHz
record. Fitting the supply side to tens of runs needs hundreds of replays. Here every member of a
batch (a run with its own parameter set) advances on its own sample grid with a fixed number of
TR-BDF2 substeps per sample interval (L-stable, second order; one Newton matrix per substep, from
a forward-difference Jacobian of the same state equations, :func:`~bifac3_model.supply.effects.rates_into`,
that :class:`~bifac3_model.supply.effects.SupplySystem` and the adaptive replay use), in a compiled kernel
(:mod:`bifac3_model._kernels.jit`): about 1.2 ms per 0.3 s run at 1 kHz with 4 substeps, 1.9 ms with a
valve and a tube on two ports, on one core (the numpy version it replaces: 36 ms at 24 runs). The
members are independent (each stage's Newton iteration converges per member), so each one's
result is what it would be replayed alone, and they are shared among THREADS threads.

The input convention is the replay's: inputs linear between samples, their first value before the
first sample, chambers at their initial pressures and ambient temperature at the first sample; the
volumes follow the same cubic Hermite interpolant of V(L(t)) between samples
(:func:`~bifac3_model.model.volumes.volumes_between_samples`, compiled).

Accuracy: second order in the substep where the flow function is smooth (the laminar segment's
corner at r_lam, crossed again and again by a chamber following a noisy supply, costs some of
it); against :func:`replay` (measured on the nine cells of Table 1, prototype, 75 kPa steps, 0.3 s
at 1 kHz, the synthetic bench's noise: 200 Pa on every pressure, 20 um on L): about 19 Pa RMS and
130 Pa at worst with 4 substeps per sample, 8 Pa RMS and 60 Pa at worst with 8 (the same with a
valve, a tube and a clamp leak; a supply droop, the stiffest effect, about three times more) -
below a bench's noise, meant for fitting; report figures with :func:`replay`. Each stage's
simplified Newton iteration runs until converged (NEWTON_TOLERANCE), which a stiff tube or valve
needs; a state far stiffer than the sampling (a tube of 1e-8 m^3) still defeats it, and the
replay then raises :class:`SolverError` rather than return non-finite pressures.
"""

from __future__ import annotations

import numpy as np

from .._kernels.jit import jit
from .._kernels.threads import in_threads
from ..constants import P_ATM
from ..errors import InvalidInputError, SolverError
from ..model.geometry import Geometry
from ..model.volumes import chamber_volumes_and_derivatives, volumes_between_samples
from .effects import (
    CONDUCTANCE,
    DEAD_TIME,
    DROOP,
    EXHAUST_RATIO,
    LAYOUT_TEMPERATURE,
    LAYOUT_TUBE,
    LAYOUT_VALVE,
    LEAK,
    LEAK_CI,
    LEAK_IE,
    N_PARAMS,
    OPENING_TIME,
    TUBE_CONDUCTANCE,
    TUBE_VOLUME,
    SupplySystem,
    clamp_flows,
    port_rates_into,
    rates_into,
)

TRBDF2_GAMMA = 2.0 - np.sqrt(2.0)
"""Fraction of the substep taken by TR-BDF2's trapezoidal stage (the L-stable choice)."""


NEWTON_TOLERANCE = 1e-7
"""Relative size of the last Newton correction at which a stage is taken as solved [-]."""
MAX_NEWTON_ITERATIONS = 12
JACOBIAN_STEP = 1e-7
"""Relative step of the finite-difference Jacobian (of at least 1 in each state's unit) [-]."""

_volumes_between_samples = jit(volumes_between_samples)  # the same interpolant, compiled for scalars


@jit
def _copy(to, source) -> None:
    for q in range(to.shape[0]):  # faster than to[:] = source for a few values
        to[q] = source[q]


@jit
def _at_least_one(x: float) -> float:
    return 1.0 if x < 1.0 else x  # NaN stays NaN, as with np.maximum


@jit
def _lu_factor(A, pivots, inverse_diagonal) -> None:
    """LU decomposition with partial pivoting of the small square A, in place (LAPACK's getf2, which
    also scales by the pivot's reciprocal), skipping the rows whose multiplier is exactly 0: a
    Newton matrix of uncoupled ports is block diagonal."""
    n = A.shape[0]
    for c in range(n):
        p = c
        for r in range(c + 1, n):
            if abs(A[r, c]) > abs(A[p, c]):
                p = r
        pivots[c] = p
        if p != c:
            for q in range(n):
                A[c, q], A[p, q] = A[p, q], A[c, q]
        inverse_diagonal[c] = 1.0 / A[c, c]
        for r in range(c + 1, n):
            if A[r, c] != 0.0:
                A[r, c] *= inverse_diagonal[c]
                for q in range(c + 1, n):
                    A[r, q] -= A[r, c] * A[c, q]


@jit
def _lu_solve(LU, pivots, inverse_diagonal, x) -> None:
    """x <- A^-1 x with A = LU from :func:`_lu_factor`."""
    n = LU.shape[0]
    for c in range(n):
        p = pivots[c]
        if p != c:
            x[c], x[p] = x[p], x[c]
    for r in range(n):
        for q in range(r):
            x[r] -= LU[r, q] * x[q]
    for r in range(n - 1, -1, -1):
        for q in range(r + 1, n):
            x[r] -= LU[r, q] * x[q]
        x[r] *= inverse_diagonal[r]


@jit
def _inputs(supply, V, dV_dt, k, s, t, steps, dt, V_s, dV_s, velocity, P_s, delays) -> None:
    """One member's supply pressures (each delayed by its valve's dead time), volumes and their rates
    at t_k + s h_k (0 <= s <= 1): inputs linear between samples, volumes cubic Hermite."""
    h = steps[k]
    for c in range(3):
        V[c], dV_dt[c] = _volumes_between_samples(V_s[c, k], V_s[c, k + 1], dV_s[c, k], dV_s[c, k + 1],
                                                  velocity[k] * h, s, h)
        supply[c] = _supply_at(P_s[c], k, s, t, steps, dt, delays[c])


@jit
def _supply_at(P_s, k, s, t, steps, dt, delay) -> float:
    """One port's supply pressure at t_k + s h_k, delayed by ``delay`` [s] (its valve's dead time):
    linear between samples, the first sample's value before t[0]."""
    if delay > 0.0:
        f = (t[k] + s * steps[k] - delay - t[0]) / dt
        j = min(max(int(np.floor(f)), 0), t.shape[0] - 2)
        w = min(max(f - j, 0.0), 1.0)
        return P_s[j] + w * (P_s[j + 1] - P_s[j])
    return P_s[k] + s * (P_s[k + 1] - P_s[k])


@jit(allocates=True)
def _ports_of_states(layout, n):
    """The port (0, 1, 2: c, i, e) each state belongs to: its chamber's pressure and temperature, its
    tube, its valve. The state equations of one port read the states of that port only (the clamp
    leaks aside)."""
    port_of = np.empty(n, dtype=np.int64)
    for k in range(3):
        port_of[k] = k
        if layout[LAYOUT_TEMPERATURE] >= 0:
            port_of[layout[LAYOUT_TEMPERATURE] + k] = k
        for first in (LAYOUT_TUBE, LAYOUT_VALVE):
            if layout[first + k] >= 0:
                port_of[layout[first + k]] = k
    return port_of


@jit(allocates=True)
def _column_groups(port_of, coupled):
    """Columns of the Jacobian that one evaluation of the rates can difference together: (groups,
    n) with the state indices of each group, -1 padded. States of different ports share a group
    (each port's rates do not read the other ports' states, so each column comes out exactly as if
    differenced alone), unless the clamp leaks couple the chambers: then one column per group."""
    n = port_of.shape[0]
    groups = np.full((n, n), -1, dtype=np.int64)
    if coupled:
        for col in range(n):
            groups[col, 0] = col
        return groups
    used = np.zeros(3, dtype=np.int64)  # states of each port placed so far
    count = 0
    for col in range(n):
        row = used[port_of[col]]
        groups[row, port_of[col]] = col
        used[port_of[col]] += 1
        count = max(count, row + 1)
    return groups[:count]


@jit
def _newton_matrix(W, y, f0, dh, supply, V, dV_dt, P_0, params, layout, groups, coupled, port_of, yp, fp) -> None:
    """W = I - dh J with J the forward-difference Jacobian of the rates at y (f0 = rates at y), one
    evaluation of the rates per group of columns (:func:`_column_groups`)."""
    n = y.shape[0]
    for q in range(n):
        for col in range(n):
            W[q, col] = 1.0 if q == col else 0.0
    for grp in range(groups.shape[0]):
        _copy(yp, y)
        for slot in range(groups.shape[1]):
            col = groups[grp, slot]
            if col >= 0:
                yp[col] += JACOBIAN_STEP * _at_least_one(abs(y[col]))
        rates_into(fp, yp, supply, V, dV_dt, P_0, params, layout)
        for slot in range(groups.shape[1]):
            col = groups[grp, slot]
            if col < 0:
                continue
            delta = JACOBIAN_STEP * _at_least_one(abs(y[col]))
            for q in range(n):
                if coupled or port_of[q] == port_of[col]:  # other ports' rows: exactly 0
                    W[q, col] -= dh * ((fp[q] - f0[q]) / delta)


@jit
def _stage(z, W, pivots, inverse_diagonal, first, y0, yg, f0, dh, c1, c2, supply, V, dV_dt, P_0, params, layout,
           iterations, f, dz) -> None:
    """Solve one TR-BDF2 stage for z (in place, from the guess in z) by simplified Newton with the
    factored matrix W: the trapezoidal stage z - y0 - dh (f0 + f(z)) = 0 when ``first``, else the
    BDF2 stage z - c1 yg + c2 y0 - dh f(z) = 0. At least ``iterations`` corrections, more (up to
    MAX_NEWTON_ITERATIONS) until the largest is below NEWTON_TOLERANCE of the state."""
    n = z.shape[0]
    for it in range(MAX_NEWTON_ITERATIONS):
        rates_into(f, z, supply, V, dV_dt, P_0, params, layout)
        for q in range(n):
            if first:
                dz[q] = z[q] - y0[q] - dh * (f0[q] + f[q])
            else:
                dz[q] = z[q] - c1 * yg[q] + c2 * y0[q] - dh * f[q]
        _lu_solve(W, pivots, inverse_diagonal, dz)
        converged = True
        for q in range(n):
            z[q] -= dz[q]
            if not abs(dz[q]) < NEWTON_TOLERANCE * _at_least_one(abs(z[q])):
                converged = False
                if dz[q] != dz[q] or z[q] != z[q]:  # NaN: the member left the finite numbers (caught after the sample)
                    return
        if it + 1 >= iterations and converged:
            return


@jit
def _direction_inputs(supply_x, V_x, supply, V, k, s, t, steps, dt, P_s, delays, dparams, dvolumes) -> None:
    """The inputs one direction of the derivatives sees at t_k + s h_k: its chamber volumes shifted by
    its dead volumes' change ``dvolumes`` (3,), its supply delayed by its own dead times (from its
    parameter vector ``dparams``), the base member's ``supply`` where the dead times agree."""
    for c in range(3):
        V_x[c] = V[c] + dvolumes[c]
        delay = dparams[DEAD_TIME + c]
        supply_x[c] = supply[c] if delay == delays[c] else _supply_at(P_s[c], k, s, t, steps, dt, delay)


PORT_SLOTS = (CONDUCTANCE, TUBE_VOLUME, TUBE_CONDUCTANCE, OPENING_TIME, LEAK, EXHAUST_RATIO, DROOP, DEAD_TIME)
"""The first of the three per-port slots (c, i, e) of each per-port parameter in a parameter vector;
the other slots hold what all ports share (b, m, r_lam, gamma, the heat exchange, the clamp leaks)."""


@jit
def _slot_port(slot: int) -> int:
    """The port (0, 1, 2) of a per-port slot of a parameter vector; -1 for a shared one."""
    for first in PORT_SLOTS:
        if first <= slot < first + 3:
            return slot - first
    return -1


@jit
def _direction_ports(params, dparams, dvolumes, ports) -> None:
    """ports[d] = the one port (0, 1, 2) whose parameters or dead volume direction d changes, or -1
    when it changes a shared parameter or more than one port (then every row of the rates moves)."""
    for d in range(dparams.shape[0]):
        port = -2  # none yet
        for slot in range(params.shape[0]):
            if dparams[d, slot] != params[slot]:
                c = _slot_port(slot)
                port = c if c >= 0 and port in (-2, c) else -1
            if port == -1:
                break
        for c in range(3):
            if port != -1 and dvolumes[d, c] != 0.0:
                port = c if port in (-2, c) else -1
        ports[d] = max(port, -1)


@jit
def _parameter_rates(F, y, f, supply, V, dV_dt, k, s, t, steps, dt, P_s, P_0, delays, dparams, dvolumes, inverse_step,
                     ports, port_of, params, layout, supply_x, V_x, fx) -> None:
    """F[d] = (rates under direction d's parameters - f) / its step, at state y: the derivative of
    the state equations along each direction (forward differences, the step of the fit's). A
    direction of one port's parameters (``ports``, :func:`_direction_ports`) moves that port's rows
    only: only those are evaluated."""
    n = y.shape[0]
    g_ci, g_ie = clamp_flows(y, params)  # a direction of one port's parameters leaves the clamps' flows
    for d in range(F.shape[0]):
        _direction_inputs(supply_x, V_x, supply, V, k, s, t, steps, dt, P_s, delays, dparams[d], dvolumes[d])
        port = ports[d]
        if port < 0:
            rates_into(fx, y, supply_x, V_x, dV_dt, P_0, dparams[d], layout)
            for q in range(n):
                F[d, q] = (fx[q] - f[q]) * inverse_step[d]
        else:
            port_rates_into(fx, port, g_ci, g_ie, y, supply_x, V_x, dV_dt, P_0, dparams[d], layout)
            for q in range(n):
                F[d, q] = (fx[q] - f[q]) * inverse_step[d] if port_of[q] == port else 0.0


@jit
def _replay_member(out, y, t, steps, dt, V_s, dV_s, velocity, P_s, P_0, params, layout, substeps, iterations,
                   port_of, groups, vectors, matrices, pivots, inputs, dparams, dvolumes, inverse_step, derivatives,
                   S, S_g, F_0, F_g, ports):
    """The TR-BDF2 replay of one member from its state y: absolute chamber pressures into out (3, N).
    Returns -1, or the sample interval after which the state (or a derivative) was not finite.
    ``vectors`` (12, n), ``matrices`` (3, n, n), ``pivots`` (2, n) and ``inputs`` (11, 3) are room
    to work in.

    With D > 0 directions (``dparams`` (D, N_PARAMS) perturbed parameter vectors, ``dvolumes``
    (D, 3) their dead volumes' changes, ``inverse_step`` (D,) one over each perturbation's step in
    the fit's variable), the derivatives of the chamber pressures along each go into
    ``derivatives`` (D, 3, N): the forward sensitivities of the same TR-BDF2 steps (the derivative
    of the discrete solution, S' = J S + df/dx per stage, each stage's linear equation with the
    Jacobian J at its own solution; ``S``, ``S_g``, ``F_0``, ``F_g`` (D, n) are room). The
    Jacobian at a substep's end is the next substep's Newton matrix (within a sample interval: at a
    sample dV/dt jumps with the plate's velocity), so a direction costs two
    evaluations of the state equations and two solves per substep, and the stage's own Jacobian
    one more matrix per substep in all; a replay under perturbed parameters costs the whole
    substep (about ten evaluations). The pressures are those of the replay without directions."""
    n = y.shape[0]
    N = t.shape[0]
    D = dparams.shape[0]
    g = TRBDF2_GAMMA
    d = g / 2.0  # = (1 - g) / (2 - g): both stages share one Newton matrix
    c1, c2 = 1.0 / (g * (2.0 - g)), (1.0 - g) ** 2 / (g * (2.0 - g))
    y0, yg, yp, f0, f, fp, dz, inverse_diagonal, fg, fx, rhs, inverse_diagonal_g = (
        vectors[0], vectors[1], vectors[2], vectors[3], vectors[4], vectors[5], vectors[6], vectors[7], vectors[8],
        vectors[9], vectors[10], vectors[11])
    W, W_g, J = matrices[0], matrices[1], matrices[2]
    pivot, pivot_g = pivots[0], pivots[1]
    supply0, V0, dV0, supply_g, V_g, dV_g, supply1, V1, dV1, supply_x, V_x = (
        inputs[0], inputs[1], inputs[2], inputs[3], inputs[4], inputs[5], inputs[6], inputs[7], inputs[8], inputs[9],
        inputs[10])
    delays = params[DEAD_TIME:DEAD_TIME + 3]
    coupled = params[LEAK_CI] != 0.0 or params[LEAK_IE] != 0.0
    for c in range(3):
        out[c, 0] = y[c]
    for e in range(D):  # the initial state does not depend on the parameters
        for q in range(n):
            S[e, q] = 0.0
        for c in range(3):
            derivatives[e, c, 0] = 0.0
    ready = False  # f0, J, W (factored) and F_0 already hold their values at (y, the substep's start)
    ready_dh = 0.0
    for k in range(N - 1):
        h = steps[k] / substeps
        dh = d * h
        _inputs(supply0, V0, dV0, k, 0.0, t, steps, dt, V_s, dV_s, velocity, P_s, delays)
        for j in range(substeps):
            _inputs(supply_g, V_g, dV_g, k, (j + g) / substeps, t, steps, dt, V_s, dV_s, velocity, P_s, delays)
            _inputs(supply1, V1, dV1, k, (j + 1) / substeps, t, steps, dt, V_s, dV_s, velocity, P_s, delays)
            if not (ready and ready_dh == dh and j > 0):  # (at a sample the volumes' rates jump: afresh)
                rates_into(f0, y, supply0, V0, dV0, P_0, params, layout)
                _newton_matrix(W, y, f0, dh, supply0, V0, dV0, P_0, params, layout, groups, coupled, port_of, yp, fp)
                if D > 0:
                    _jacobian_of(J, W, dh)
                    _parameter_rates(F_0, y, f0, supply0, V0, dV0, k, j / substeps, t, steps, dt, P_s, P_0, delays,
                                     dparams, dvolumes, inverse_step, ports, port_of, params, layout, supply_x, V_x, fx)
                _lu_factor(W, pivot, inverse_diagonal)
            ready = False
            _copy(y0, y)
            for q in range(n):
                yg[q] = y0[q] + g * h * f0[q]
            _stage(yg, W, pivot, inverse_diagonal, True, y0, yg, f0, dh, c1, c2, supply_g, V_g, dV_g, P_0, params,
                   layout, iterations, f, dz)
            if D > 0:  # the trapezoidal stage: (I - dh J_g) S_g = S + dh (J S + F_0 + F_g)
                rates_into(fg, yg, supply_g, V_g, dV_g, P_0, params, layout)
                _parameter_rates(F_g, yg, fg, supply_g, V_g, dV_g, k, (j + g) / substeps, t, steps, dt, P_s, P_0,
                                 delays, dparams, dvolumes, inverse_step, ports, port_of, params, layout, supply_x,
                                 V_x, fx)
                _newton_matrix(W_g, yg, fg, dh, supply_g, V_g, dV_g, P_0, params, layout, groups, coupled, port_of,
                               yp, fp)
                _lu_factor(W_g, pivot_g, inverse_diagonal_g)
                for e in range(D):
                    for q in range(n):
                        acc = 0.0
                        for col in range(n):
                            acc += J[q, col] * S[e, col]
                        rhs[q] = S[e, q] + dh * (acc + F_0[e, q] + F_g[e, q])
                    _lu_solve(W_g, pivot_g, inverse_diagonal_g, rhs)
                    for q in range(n):
                        S_g[e, q] = rhs[q]
            for q in range(n):
                y[q] = yg[q] + (yg[q] - y0[q]) * (1.0 - g) / g
            _stage(y, W, pivot, inverse_diagonal, False, y0, yg, f0, dh, c1, c2, supply1, V1, dV1, P_0, params,
                   layout, iterations, f, dz)
            _copy(supply0, supply1)  # the next substep starts where this one ended
            _copy(V0, V1)
            _copy(dV0, dV1)
            if D > 0:  # the BDF2 stage: (I - dh J_1) S_1 = c1 S_g - c2 S + dh F_1, with the next substep's matrix
                rates_into(f0, y, supply0, V0, dV0, P_0, params, layout)
                _newton_matrix(W, y, f0, dh, supply0, V0, dV0, P_0, params, layout, groups, coupled, port_of, yp, fp)
                _jacobian_of(J, W, dh)
                _parameter_rates(F_0, y, f0, supply0, V0, dV0, k, (j + 1) / substeps, t, steps, dt, P_s, P_0, delays,
                                 dparams, dvolumes, inverse_step, ports, port_of, params, layout, supply_x, V_x, fx)
                _lu_factor(W, pivot, inverse_diagonal)
                ready, ready_dh = True, dh
                for e in range(D):
                    for q in range(n):
                        rhs[q] = c1 * S_g[e, q] - c2 * S[e, q] + dh * F_0[e, q]
                    _lu_solve(W, pivot, inverse_diagonal, rhs)
                    for q in range(n):
                        S[e, q] = rhs[q]
        for q in range(n):
            if not np.isfinite(y[q]):
                return k
        for e in range(D):
            for q in range(n):
                if not np.isfinite(S[e, q]):
                    return k
        for c in range(3):
            out[c, k + 1] = y[c]
            for e in range(D):
                derivatives[e, c, k + 1] = S[e, c]
    return -1


@jit
def _jacobian_of(J, W, dh) -> None:
    """J = (I - W) / dh: the Jacobian of the rates from a Newton matrix W = I - dh J (not factored)."""
    n = W.shape[0]
    for q in range(n):
        for col in range(n):
            J[q, col] = ((1.0 if q == col else 0.0) - W[q, col]) / dh


@jit(allocates=True)
def _replay_members(out, failed, y, t, steps, dt, V_s, dV_s, velocity, P_s, P_0, params, dparams, dvolumes,
                    inverse_step, derivatives, layout, substeps, iterations) -> None:
    """:func:`_replay_member` of every member (the first axis of every argument but ``layout``):
    out (B, 3, N); failed[b] = the sample interval after which member b's state was not finite, or -1.
    y holds the initial states and is overwritten. dparams (B, D, N_PARAMS), dvolumes (B, D, 3),
    inverse_step (B, D) and derivatives (B, D, 3, N): the directions of each member (D may be 0)."""
    n = y.shape[1]
    D = dparams.shape[1]
    port_of = _ports_of_states(layout, n)
    vectors, matrices, inputs = np.empty((12, n)), np.empty((3, n, n)), np.empty((11, 3))
    pivots = np.empty((2, n), dtype=np.int64)
    S, S_g, F_0, F_g = np.empty((D, n)), np.empty((D, n)), np.empty((D, n)), np.empty((D, n))
    ports = np.empty(D, dtype=np.int64)
    for b in range(y.shape[0]):
        groups = _column_groups(port_of, params[b, LEAK_CI] != 0.0 or params[b, LEAK_IE] != 0.0)
        _direction_ports(params[b], dparams[b], dvolumes[b], ports)
        failed[b] = _replay_member(out[b], y[b], t[b], steps[b], dt[b], V_s[b], dV_s[b], velocity[b], P_s[b],
                                   P_0[b], params[b], layout, substeps, iterations, port_of, groups, vectors,
                                   matrices, pivots, inputs, dparams[b], dvolumes[b], inverse_step[b], derivatives[b],
                                   S, S_g, F_0, F_g, ports)


def replay_batch(geometry: Geometry, system: SupplySystem, dead_volumes, *, t, L, p_supply, initial_pressures=None,
                 substeps: int = 4, newton_iterations: int = 2, directions=None):
    """Gauge chamber pressures (B, 3, N) [Pa] of B members replayed together.

    Parameters
    ----------
    system : B stacked parameter sets (:meth:`SupplySystem.stack`), one per member.
    dead_volumes : (B, 3) dead volumes of each member [m^3].
    t : (B, N) sample times of each member's run, uniform within a run [s].
    L : (B, N) plate distances [m].  p_supply : (B, 3, N) gauge supply pressures [Pa].
    initial_pressures : (B, 3) gauge chamber pressures at the first sample [Pa]; ambient if None.
    substeps : TR-BDF2 steps per sample interval.  newton_iterations : per stage.
    directions : None, or (params, dead_volumes, steps): each member's D perturbed parameter sets
        (B, D, N_PARAMS) (rows of :attr:`SupplySystem.params`, the same effects), their dead volumes
        (B, D, 3) [m^3] and the step of each perturbation in the caller's variable (B, D). Then
        the answer is (pressures, derivatives (B, D, 3, N)): the derivative of each member's
        chamber pressures along each direction per unit of its step, by forward sensitivities of
        the same TR-BDF2 steps (:func:`_replay_member`), at a fraction of D perturbed replays.

    The members are independent: each one's result is what it would be replayed alone. The time
    stepping runs compiled: the first call of a process loads it from the cache of
    :mod:`bifac3_model._kernels.jit` (about 0.3 s), or compiles it (5 to 15 s) when the cache is empty.
    """
    t = np.ascontiguousarray(t, dtype=float)  # C order: the kernel is compiled for it
    L = np.asarray(L, dtype=float)
    ps = np.asarray(p_supply, dtype=float)
    B, N = t.shape
    if L.shape != (B, N) or ps.shape != (B, 3, N):
        raise InvalidInputError("p_supply", f"must be (B, 3, N) = ({B}, 3, {N}) with L (B, N); got {ps.shape}, "
                                f"{L.shape}")
    if N < 2 or substeps < 1 or newton_iterations < 1:
        raise InvalidInputError("t", "needs at least 2 samples, 1 substep and 1 Newton iteration")
    steps = np.diff(t, axis=1)
    dt = (t[:, -1] - t[:, 0]) / (N - 1)
    if (steps <= 0).any() or (np.abs(steps - dt[:, None]) > 1e-6 * dt[:, None]).any():
        raise InvalidInputError("t", "must be uniformly sampled within each run for a batch replay")
    if system.stacked and system.params.shape[0] not in (1, B):
        raise InvalidInputError("system", f"stacks {system.params.shape[0]} parameter sets for {B} members")
    dead = np.asarray(dead_volumes, dtype=float).reshape(B, 3)
    Vc, dVc = chamber_volumes_and_derivatives(L, geometry)  # (3, B, N) each
    V_s = np.ascontiguousarray(np.moveaxis(Vc, 0, 1) + dead[:, :, None])  # (B, 3, N)
    dV_s = np.ascontiguousarray(np.moveaxis(dVc, 0, 1))
    velocity = np.diff(L, axis=1) / steps  # (B, N-1)
    P_s = np.ascontiguousarray(ps + P_ATM)
    P_0 = np.full((B, 3), P_ATM) if initial_pressures is None else np.asarray(initial_pressures, float) + P_ATM
    P_0 = np.ascontiguousarray(np.broadcast_to(P_0, (B, 3)))
    params = np.ascontiguousarray(np.broadcast_to(system.params, (B, N_PARAMS)))
    y = np.ascontiguousarray(system.initial_state(P_0, P_s[:, :, 0]))
    out = np.empty((B, 3, N))
    failed = np.full(B, -1, dtype=np.int64)
    if directions is None:
        dparams, dvolumes, inverse_step = np.empty((B, 0, N_PARAMS)), np.empty((B, 0, 3)), np.empty((B, 0))
    else:
        dparams = np.ascontiguousarray(directions[0], dtype=float)
        D = dparams.shape[1] if dparams.ndim == 3 else -1
        dvolumes = np.ascontiguousarray(np.asarray(directions[1], dtype=float) - dead[:, None, :])
        step = np.asarray(directions[2], dtype=float)
        if dparams.shape != (B, D, N_PARAMS) or dvolumes.shape != (B, D, 3) or step.shape != (B, D):
            raise InvalidInputError("directions", f"must be (B, D, {N_PARAMS}), (B, D, 3) and (B, D) arrays with "
                                    f"B = {B}; got {dparams.shape}, {dvolumes.shape}, {step.shape}")
        if not (np.isfinite(step).all() and (step != 0).all()):
            raise InvalidInputError("directions", "steps must be finite and non-zero")
        inverse_step = np.ascontiguousarray(1.0 / step)
    derivatives = np.empty((B, dparams.shape[1], 3, N))
    members = (out, failed, y, t, steps, dt, V_s, dV_s, velocity, P_s, P_0, params, dparams, dvolumes, inverse_step,
               derivatives)
    in_threads(lambda *part: _replay_members(*part, system.layout, int(substeps), int(newton_iterations)), members)
    if (failed >= 0).any():
        k = int(failed[failed >= 0].min())
        bad = np.flatnonzero(failed == k)
        raise SolverError(f"the batch replay left the finite numbers at t = {t[bad[0], k + 1]:.6g} s "
                          f"for members {bad[:10].tolist()}: a state too stiff for {substeps} substeps per "
                          "sample (a tube or valve far faster than the sampling); use the adaptive replay")
    return out - P_ATM if directions is None else (out - P_ATM, derivatives)
