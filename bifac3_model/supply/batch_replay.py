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
    DEAD_TIME,
    LAYOUT_TEMPERATURE,
    LAYOUT_TUBE,
    LAYOUT_VALVE,
    LEAK_CI,
    LEAK_IE,
    N_PARAMS,
    SupplySystem,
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
    N = t.shape[0]
    for c in range(3):
        V[c], dV_dt[c] = _volumes_between_samples(V_s[c, k], V_s[c, k + 1], dV_s[c, k], dV_s[c, k + 1],
                                                  velocity[k] * h, s, h)
        if delays[c] > 0.0:  # linear between samples, the first sample's value before t[0]
            f = (t[k] + s * h - delays[c] - t[0]) / dt
            j = min(max(int(np.floor(f)), 0), N - 2)
            w = min(max(f - j, 0.0), 1.0)
            supply[c] = P_s[c, j] + w * (P_s[c, j + 1] - P_s[c, j])
        else:
            supply[c] = P_s[c, k] + s * (P_s[c, k + 1] - P_s[c, k])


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
def _replay_member(out, y, t, steps, dt, V_s, dV_s, velocity, P_s, P_0, params, layout, substeps, iterations,
                   port_of, groups, vectors, W, pivots, inputs):
    """The TR-BDF2 replay of one member from its state y: absolute chamber pressures into out (3, N).
    Returns -1, or the sample interval after which the state was not finite. ``vectors`` (8, n),
    ``W`` (n, n), ``pivots`` (n,) and ``inputs`` (9, 3) are room to work in."""
    n = y.shape[0]
    N = t.shape[0]
    g = TRBDF2_GAMMA
    d = g / 2.0  # = (1 - g) / (2 - g): both stages share one Newton matrix
    c1, c2 = 1.0 / (g * (2.0 - g)), (1.0 - g) ** 2 / (g * (2.0 - g))
    y0, yg, yp, f0, f, fp, dz, inverse_diagonal = (vectors[0], vectors[1], vectors[2], vectors[3], vectors[4],
                                                   vectors[5], vectors[6], vectors[7])
    supply0, V0, dV0, supply_g, V_g, dV_g, supply1, V1, dV1 = (inputs[0], inputs[1], inputs[2], inputs[3], inputs[4],
                                                                inputs[5], inputs[6], inputs[7], inputs[8])
    delays = params[DEAD_TIME:DEAD_TIME + 3]
    coupled = params[LEAK_CI] != 0.0 or params[LEAK_IE] != 0.0
    for c in range(3):
        out[c, 0] = y[c]
    for k in range(N - 1):
        h = steps[k] / substeps
        dh = d * h
        _inputs(supply0, V0, dV0, k, 0.0, t, steps, dt, V_s, dV_s, velocity, P_s, delays)
        for j in range(substeps):
            _inputs(supply_g, V_g, dV_g, k, (j + g) / substeps, t, steps, dt, V_s, dV_s, velocity, P_s, delays)
            _inputs(supply1, V1, dV1, k, (j + 1) / substeps, t, steps, dt, V_s, dV_s, velocity, P_s, delays)
            rates_into(f0, y, supply0, V0, dV0, P_0, params, layout)
            _newton_matrix(W, y, f0, dh, supply0, V0, dV0, P_0, params, layout, groups, coupled, port_of, yp, fp)
            _lu_factor(W, pivots, inverse_diagonal)
            _copy(y0, y)
            for q in range(n):
                yg[q] = y0[q] + g * h * f0[q]
            _stage(yg, W, pivots, inverse_diagonal, True, y0, yg, f0, dh, c1, c2, supply_g, V_g, dV_g, P_0, params,
                   layout, iterations, f, dz)
            for q in range(n):
                y[q] = yg[q] + (yg[q] - y0[q]) * (1.0 - g) / g
            _stage(y, W, pivots, inverse_diagonal, False, y0, yg, f0, dh, c1, c2, supply1, V1, dV1, P_0, params,
                   layout, iterations, f, dz)
            _copy(supply0, supply1)  # the next substep starts where this one ended
            _copy(V0, V1)
            _copy(dV0, dV1)
        for q in range(n):
            if not np.isfinite(y[q]):
                return k
        for c in range(3):
            out[c, k + 1] = y[c]
    return -1


@jit(allocates=True)
def _replay_members(out, failed, y, t, steps, dt, V_s, dV_s, velocity, P_s, P_0, params, layout, substeps,
                    iterations) -> None:
    """:func:`_replay_member` of every member (the first axis of every argument but ``layout``):
    out (B, 3, N); failed[b] = the sample interval after which member b's state was not finite, or -1.
    y holds the initial states and is overwritten."""
    n = y.shape[1]
    port_of = _ports_of_states(layout, n)
    vectors, W, pivots, inputs = np.empty((8, n)), np.empty((n, n)), np.empty(n, dtype=np.int64), np.empty((9, 3))
    for b in range(y.shape[0]):
        groups = _column_groups(port_of, params[b, LEAK_CI] != 0.0 or params[b, LEAK_IE] != 0.0)
        failed[b] = _replay_member(out[b], y[b], t[b], steps[b], dt[b], V_s[b], dV_s[b], velocity[b], P_s[b],
                                   P_0[b], params[b], layout, substeps, iterations, port_of, groups, vectors, W,
                                   pivots, inputs)



def replay_batch(geometry: Geometry, system: SupplySystem, dead_volumes, *, t, L, p_supply, initial_pressures=None,
                 substeps: int = 4, newton_iterations: int = 2) -> np.ndarray:
    """Gauge chamber pressures (B, 3, N) [Pa] of B members replayed together.

    Parameters
    ----------
    system : B stacked parameter sets (:meth:`SupplySystem.stack`), one per member.
    dead_volumes : (B, 3) dead volumes of each member [m^3].
    t : (B, N) sample times of each member's run, uniform within a run [s].
    L : (B, N) plate distances [m].  p_supply : (B, 3, N) gauge supply pressures [Pa].
    initial_pressures : (B, 3) gauge chamber pressures at the first sample [Pa]; ambient if None.
    substeps : TR-BDF2 steps per sample interval.  newton_iterations : per stage.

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
    members = (out, failed, y, t, steps, dt, V_s, dV_s, velocity, P_s, P_0, params)
    in_threads(lambda *part: _replay_members(*part, system.layout, int(substeps), int(newton_iterations)), members)
    if (failed >= 0).any():
        k = int(failed[failed >= 0].min())
        bad = np.flatnonzero(failed == k)
        raise SolverError(f"the batch replay left the finite numbers at t = {t[bad[0], k + 1]:.6g} s "
                          f"for members {bad[:10].tolist()}: a state too stiff for {substeps} substeps per "
                          "sample (a tube or valve far faster than the sampling); use the adaptive replay")
    return out - P_ATM
