"""Many recorded runs, or one run under many parameter sets, replayed at once.

:func:`~bifac3_model.dynamics.replay` integrates one run with an adaptive implicit solver,
split at every sample where an input bends: exact to its tolerance, but a noisy 1 kHz recording
bends at every sample and costs one solver start per sample interval (about 1 s for 0.3 s of
record). Fitting the supply side to tens of runs needs hundreds of replays. Here every member of a
batch (a run with its own parameter set) advances together on its own sample grid with a fixed
number of TR-BDF2 substeps per sample interval (L-stable, second order; one Newton matrix per
substep, from a finite-difference Jacobian of the same :class:`SupplySystem` rates), so the cost
of a time step is shared by the whole batch.

The input convention is the replay's: inputs linear between samples, their first value before the
first sample, chambers at their initial pressures and ambient temperature at the first sample; the
volumes follow the same cubic Hermite interpolant of V(L(t)) between samples.

Accuracy: second order in the substep where the flow function is smooth (the laminar segment's
corner at r_lam, crossed again and again by a chamber following a noisy supply, costs some of
it); against :func:`replay` (measured, prototype, 75 kPa steps with 200 Pa of input noise):
about 17 Pa RMS and 100 Pa at worst with 4 substeps per 1 ms sample, about 7 Pa RMS with 8 -
below a bench's noise, meant for fitting; report figures with :func:`replay`. Each stage's
simplified Newton iteration runs until converged (NEWTON_TOLERANCE), which a stiff tube or valve
needs; a state far stiffer than the sampling (a tube of 1e-8 m^3) still defeats it, and the
replay then raises :class:`SolverError` rather than return non-finite pressures.
"""

from __future__ import annotations

import numpy as np

from .constants import P_ATM
from .errors import InvalidInputError, SolverError
from .geometry import Geometry
from .supply_effects import SupplySystem
from .volumes import chamber_volumes_and_derivatives, volumes_between_samples

TRBDF2_GAMMA = 2.0 - np.sqrt(2.0)
"""Fraction of the substep taken by TR-BDF2's trapezoidal stage (the L-stable choice)."""


NEWTON_TOLERANCE = 1e-7
"""Relative size of the last Newton correction at which a stage is taken as solved [-]."""
MAX_NEWTON_ITERATIONS = 12


def _newton(residual, W, z, iterations: int):
    """At least ``iterations`` simplified-Newton corrections with the matrix W, more (up to
    MAX_NEWTON_ITERATIONS) until the largest correction is below NEWTON_TOLERANCE of the state:
    a stiff node (a small tube, a fast valve) needs more than the usual two."""
    for k in range(MAX_NEWTON_ITERATIONS):
        dz = np.linalg.solve(W, residual(z)[:, :, None])[:, :, 0]
        z = z - dz
        if k + 1 >= iterations and np.max(np.abs(dz) / np.maximum(np.abs(z), 1.0)) < NEWTON_TOLERANCE:
            break
    return z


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
    """
    t = np.asarray(t, dtype=float)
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
    dead = np.asarray(dead_volumes, dtype=float).reshape(B, 3)
    Vc, dVc = chamber_volumes_and_derivatives(L, geometry)  # (3, B, N) each
    V_s = np.moveaxis(Vc, 0, 1) + dead[:, :, None]  # (B, 3, N)
    dV_s = np.moveaxis(dVc, 0, 1)
    velocity = np.diff(L, axis=1) / steps  # (B, N-1)
    P_s = ps + P_ATM
    P_0 = np.full((B, 3), P_ATM) if initial_pressures is None else np.asarray(initial_pressures, float) + P_ATM
    delays = np.broadcast_to(np.asarray(system.dead_times, dtype=float), (B, 3))
    delayed = bool(np.any(delays > 0))
    rows = np.arange(B)[:, None]

    def inputs(k: int, s: float):
        """Supply (B, 3), volumes and their rates (B, 3) at t_k + s h_k (0 <= s <= 1)."""
        h = steps[:, k][:, None]
        V, dV = volumes_between_samples(V_s[:, :, k], V_s[:, :, k + 1], dV_s[:, :, k], dV_s[:, :, k + 1],
                                        velocity[:, k][:, None] * h, s, h)
        if not delayed:
            return P_s[:, :, k] + s * (P_s[:, :, k + 1] - P_s[:, :, k]), V, dV
        when = (t[:, k] + s * steps[:, k])[:, None] - delays  # (B, 3)
        f = (when - t[:, :1]) / dt[:, None]
        j = np.clip(np.floor(f).astype(int), 0, N - 2)
        w = np.clip(f - j, 0.0, 1.0)
        chan = np.arange(3)[None, :]
        supply = P_s[rows, chan, j] + w * (P_s[rows, chan, j + 1] - P_s[rows, chan, j])
        return supply, V, dV

    n = system.n_states
    eye = np.eye(n)
    g = TRBDF2_GAMMA
    d = g / 2.0  # = (1 - g) / (2 - g): both stages share one Newton matrix
    c1, c2 = 1.0 / (g * (2.0 - g)), (1.0 - g) ** 2 / (g * (2.0 - g))
    y = system.initial_state(P_0, P_s[:, :, 0])
    out = np.empty((B, 3, N))
    out[:, :, 0] = y[:, :3]
    # a member whose state leaves the physical range (negative pressure) is caught below as non-finite
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        for k in range(N - 1):
            h = (steps[:, k] / substeps)[:, None]
            for j in range(substeps):
                s0, sg, s1 = j / substeps, (j + g) / substeps, (j + 1) / substeps
                u0, ug, u1 = inputs(k, s0), inputs(k, sg), inputs(k, s1)
                f0 = system.rates(y, u0[0], u0[1], u0[2], P_0)
                J = np.empty((B, n, n))
                for col in range(n):
                    delta = 1e-7 * np.maximum(np.abs(y[:, col]), 1.0)
                    yp = y.copy()
                    yp[:, col] += delta
                    J[:, :, col] = (system.rates(yp, u0[0], u0[1], u0[2], P_0) - f0) / delta[:, None]
                W = eye - d * h[:, :, None] * J
                y0, step_h = y, h

                def trapezoid(z, y0=y0, step_h=step_h, f0=f0, ug=ug):
                    return z - y0 - d * step_h * (f0 + system.rates(z, ug[0], ug[1], ug[2], P_0))

                yg = _newton(trapezoid, W, y0 + g * step_h * f0, newton_iterations)

                def bdf2(z, y0=y0, yg=yg, step_h=step_h, u1=u1):
                    return z - c1 * yg + c2 * y0 - d * step_h * system.rates(z, u1[0], u1[1], u1[2], P_0)

                y = _newton(bdf2, W, yg + (yg - y0) * (1.0 - g) / g, newton_iterations)
            if not np.isfinite(y).all():
                bad = np.flatnonzero(~np.isfinite(y).all(axis=1))
                raise SolverError(f"the batch replay left the finite numbers at t = {t[bad[0], k + 1]:.6g} s "
                                  f"for members {bad[:10].tolist()}: a state too stiff for {substeps} substeps per "
                                  "sample (a tube or valve far faster than the sampling); use the adaptive replay")
            out[:, :, k + 1] = y[:, :3]
    return out - P_ATM
