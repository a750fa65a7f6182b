"""The replay of a recorded run as it was written before its compiled integrator: scipy's solve_ivp on a
Python right-hand side (SupplySystem.rates), one integration per segment between the cuts - the
independent reference of tests/model/test_adaptive_replay.py and the baseline of
benchmarks/bench_replay.py (it is not the library's: bifac3_model.supply.replay integrates with
bifac3_model.supply.adaptive_replay)."""

import numpy as np
from scipy.integrate import solve_ivp

from bifac3_model.constants import P_ATM
from bifac3_model.model.volumes import chamber_volumes_and_derivatives, volumes_between_samples
from bifac3_model.supply.effects import SupplySystem

REFERENCE_RTOL, REFERENCE_ATOL = 1e-10, 1e-6
"""Tolerances of the reference (Radau); it moves by at most 1e-3 Pa at 1e-11 and 1e-7."""
LSODA_AS_IT_WAS = {"method": "LSODA", "rtol": 1e-8, "atol": 1e-3}
"""The replay's integrator before the compiled one."""


def _slope_changes(t, x):
    slope = np.diff(x) / np.diff(t)
    scale = max(float(np.abs(slope).max()), 1e-300)
    return np.flatnonzero(np.abs(np.diff(slope)) > 1e-12 * scale) + 1


def scipy_replay(geometry, supply, *, t, L, p_supply, initial_pressures=None, supply_effects=(), method="Radau",
                 rtol=REFERENCE_RTOL, atol=REFERENCE_ATOL):
    """Gauge chamber pressures (3, N) [Pa] of the replay's input convention, integrated by solve_ivp:
    one integration per segment between cuts (samples where an input bends, and dead-time-shifted
    bends), a Python right-hand side through SupplySystem.rates (the replay before its compiled
    integrator; with method="LSODA", rtol=1e-8, atol=1e-3 it is that replay)."""
    t, L, ps = np.asarray(t, float), np.asarray(L, float), np.asarray(p_supply, float)
    V_s, dV_s = chamber_volumes_and_derivatives(L, geometry, supply.dead_volumes)
    P_0 = (np.zeros(3) if initial_pressures is None else np.asarray(initial_pressures, float)) + P_ATM
    P_s = ps + P_ATM
    system = SupplySystem(supply, supply_effects)
    delayed = np.flatnonzero(system.dead_times > 0)
    velocity = np.diff(L) / np.diff(t)

    def rhs(time_now, y, first, last):
        k = min(max(int(np.searchsorted(t, time_now, side="right")) - 1, first), last)
        h = t[k + 1] - t[k]
        s = (time_now - t[k]) / h
        V, dV_dt = volumes_between_samples(V_s[:, k], V_s[:, k + 1], dV_s[:, k], dV_s[:, k + 1], velocity[k] * h, s, h)
        supply_now = P_s[:, k] + s * (P_s[:, k + 1] - P_s[:, k])
        for j in delayed:
            supply_now[j] = np.interp(time_now - system.dead_times[j], t, P_s[j])
        return system.rates(y, supply_now, V, dV_dt, P_0)

    bends = set(_slope_changes(t, L).tolist())
    for row in ps:
        bends.update(_slope_changes(t, row).tolist())
    cut_times = {t[0], t[-1], *t[sorted(bends)]}
    for j in delayed:
        bent = [0, *sorted(set(_slope_changes(t, ps[j]).tolist()))]
        cut_times.update(x for x in t[bent] + system.dead_times[j] if t[0] < x < t[-1])
    close = 1e-6 * float(np.diff(t).min())
    cuts = []
    for x in sorted(cut_times):
        if not cuts or x - cuts[-1] > close:
            cuts.append(x)
    cuts[-1] = t[-1]
    y = system.initial_state(P_0, P_s[:, 0])
    P = np.empty((3, t.size))
    P[:, 0] = P_0
    for a, b in zip(cuts[:-1], cuts[1:], strict=True):
        first = int(np.searchsorted(t, a, side="right")) - 1
        last = max(int(np.searchsorted(t, b, side="left")) - 1, first)
        inside = np.flatnonzero((t > a) & (t <= b))
        t_out = t[inside] if inside.size and t[inside[-1]] == b else np.append(t[inside], b)
        sol = solve_ivp(rhs, (a, b), y, method=method, t_eval=t_out, args=(first, last), rtol=rtol, atol=atol)
        assert sol.status == 0, sol.message
        P[:, inside] = sol.y[:3, :inside.size]
        y = sol.y[:, -1]
    return P - P_ATM
