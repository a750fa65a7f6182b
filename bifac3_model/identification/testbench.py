"""Synthetic test benches: the static campaign (sweeps up and down in each mode, realistic sensor
noise, any effect of the library injected with parameters the identification loop is not told, and
the imperfections of a real bench simulated from their own physics: several sweep speeds, a lagging
and drifting load cell, spikes of a loose connector, extensible fibres) and recorded supply
transients (a valve opening onto the ports of a mode), alone or as a campaign of runs."""

from __future__ import annotations

import itertools
from dataclasses import dataclass, replace

import numpy as np

from ..errors import InvalidInputError, as_finite_array
from ..model.effects import LIBRARY, augmented_force
from ..model.forces import identified_force
from ..model.geometry import Geometry
from ..model.parameters import IdentifiedParameters
from ..model.validity import check_validity
from ..modes import mode_pressures
from ..supply.parameters import SupplyParameters
from ..supply.replay import Replay, replay
from .dataset import Dataset, TransientDataset


@dataclass(frozen=True)
class Noise:
    """Standard deviations of the sensor noise: force [N], length [m], pressure [Pa]."""

    F: float = 2.0
    L: float = 2e-5
    p: float = 200.0


@dataclass(frozen=True)
class CampaignTruth:
    """A synthetic static campaign with what the bench's sensors hid (:func:`synthetic_campaign_with_truth`).

    data : the measured :class:`~bifac3_model.identification.dataset.Dataset` (every sensor effect and noise in it).
    sweeps : sweep index of each sample, consecutive (each direction, each speed a sweep of its own).
    spiked : True on the samples whose force reading took a spike (``spikes``).
    speed : commanded plate speed of each sample [m/s], signed: + extending, - shortening (the rate
        effects act with 0 at a sweep's first sample, the turning point repeated, where the plate is
        at rest, and at the campaign's first).
    direction : the direction friction acts with at each sample [-]: the sweep's (+1 extending, -1
        shortening); at a sweep's first sample, the turning point repeated, the sweep before's (the
        plate is at rest there); 0 at the campaign's first sample, before any motion.
    F_true : force the actuator exerts [N] (physical effects, ``extra_force`` and ``fibre_compliance``
        included), before any sensor effect (load-cell lag, gain, offset, drift, spikes) and noise.
    """

    data: Dataset
    sweeps: np.ndarray
    spiked: np.ndarray
    speed: np.ndarray
    F_true: np.ndarray
    direction: np.ndarray


def synthetic_campaign(geometry: Geometry, params: IdentifiedParameters, effects=(), *,
                       pressures=(25e3, 50e3, 100e3, 150e3), modes=("tension", "compression_a", "compression_b"),
                       reduced_lengths=(0.75, 0.97), samples_per_sweep: int = 23, exhausted_sweeps: int = 1,
                       speed: float = 1e-3, noise: Noise = Noise(), seed: int = 0,
                       extra_force=None, speeds: tuple[float, ...] | None = None, force_lag: float = 0.0,
                       force_drift: float = 0.0, spikes: tuple[float, float] = (0.0, 0.0),
                       fibre_compliance: float = 0.0) -> tuple[Dataset, np.ndarray]:
    """A campaign like the paper's (section 6): the plate distance is driven up and down at
    ``speed`` [m/s] with the chamber pressures regulated at each level of each mode.

    Returns the measured dataset and the sweep index of every sample. ``effects`` are applied as a
    real bench would show them (physical effects on the actuator, sensor effects on the readings);
    ``extra_force(L, p_c, p_i, p_e, direction)`` adds a force outside the library [N].

    The keyword arguments after ``extra_force`` add the imperfections of a real bench, each simulated
    here from its own physics (not through :mod:`bifac3_model.model.effects`, whose models are what the
    identification loop is to be tested with). All are off by default, and off they leave the result
    bit for bit what it was without them:

    ``speeds`` : tuple of plate speeds [m/s], or None
        Each (mode, pressure) run's up-and-down sweep pair is recorded once per speed, in the given
        order (``speed`` is then unused). The samples keep their spacing in L, so the sampling
        interval is dL / speed in each sweep; times stay strictly increasing (one dwell of a
        sampling interval after each sweep) and every sweep gets the next sweep index. A bench sweeps
        at several speeds to tell rate-dependent effects (the load cell's lag, viscous damping of
        the rubber) from rate-independent ones (Coulomb friction).
    ``force_lag`` : float, tau [s], >= 0
        Time constant of the load cell's reading (its own dynamics and its amplifier's filter): the
        reading y obeys tau dy/dt + y = F(t), starting from y = F at the first sample. Integrated
        exactly for a force linear in time between consecutive samples (first-order hold), over the
        whole campaign as one continuous recording (the jumps between sweeps included). On a ramp
        the reading lags by tau dF/dt: a hysteresis between the two directions that grows with
        the speed. The load cell's gain and offset effects act on the lagged reading.
    ``force_drift`` : float [N/s]
        Linear drift of the load cell's reading (warm-up, creep of its strain gauges):
        ``force_drift * (t - t[0])`` is added to the reading.
    ``spikes`` : (fraction, amplitude [N]), fraction in [0, 1], amplitude >= 0
        Spikes of a loose connector: ``round(fraction * n)`` of the n samples (Python's round:
        halves to even), drawn without replacement, get +amplitude or -amplitude (random sign,
        equally likely) on their force reading. They are drawn from a generator of their own (a
        child of ``seed``'s seed sequence), so that turning spikes on leaves the noise of every
        sample as it was.
    ``fibre_compliance`` : float, lambda [1/Pa], >= 0
        Extensibility of the fibres, which hypothesis 1 of the paper takes as inextensible: under
        the pressure difference it carries, each fibre-reinforced membrane's fibres are longer by
        the factor (1 + lambda max(dp, 0)), with dp = p_e for the external membrane (L_fe) and
        dp = p_i - p_c for the central one (L_fc). The actuator's force is the identified model's,
        eq. (21), on the geometry with these fibre lengths (the arc of eqs. (6)-(7) then bulges
        more at a given L); the library's force effects are added as computed on the nominal
        geometry. Eq. (18) keeps the nominal L_f: the rubber's elastic term describes a membrane
        whose unloaded shape was made at the nominal fibre length. A lengthening that takes a
        membrane past the model's geometry (a half-circle arc, touching membranes) raises
        :class:`~bifac3_model.errors.InvalidInputError`.

    Use :func:`synthetic_campaign_with_truth` for the true force, the spiked samples and the speeds.
    """
    truth = synthetic_campaign_with_truth(
        geometry, params, effects, pressures=pressures, modes=modes, reduced_lengths=reduced_lengths,
        samples_per_sweep=samples_per_sweep, exhausted_sweeps=exhausted_sweeps, speed=speed, noise=noise, seed=seed,
        extra_force=extra_force, speeds=speeds, force_lag=force_lag, force_drift=force_drift, spikes=spikes,
        fibre_compliance=fibre_compliance)
    return truth.data, truth.sweeps


def synthetic_campaign_with_truth(geometry: Geometry, params: IdentifiedParameters, effects=(), *,
                                  pressures=(25e3, 50e3, 100e3, 150e3),
                                  modes=("tension", "compression_a", "compression_b"),
                                  reduced_lengths=(0.75, 0.97), samples_per_sweep: int = 23,
                                  exhausted_sweeps: int = 1, speed: float = 1e-3, noise: Noise = Noise(),
                                  seed: int = 0, extra_force=None, speeds: tuple[float, ...] | None = None,
                                  force_lag: float = 0.0, force_drift: float = 0.0,
                                  spikes: tuple[float, float] = (0.0, 0.0),
                                  fibre_compliance: float = 0.0) -> CampaignTruth:
    """:func:`synthetic_campaign` (same arguments, documented there) with what the sensors hid: a
    :class:`CampaignTruth`."""
    speed_list = (speed,) if speeds is None else _sweep_speeds(speeds)
    force_lag = _non_negative("force_lag", force_lag, "s (a time constant)")
    force_drift = float(as_finite_array("force_drift", force_drift))
    for e in effects:  # the library's time effects are the bench's own lag and drift
        for name, keyword, given in (("load_cell_lag", "force_lag", force_lag),
                                     ("load_cell_drift", "force_drift", force_drift)):
            if e.name == name:
                if given:
                    raise InvalidInputError(keyword, f"and the effect {name} both give the load cell's {keyword[6:]}: "
                                            "give one")
                force_lag, force_drift = (e.values[0], force_drift) if name == "load_cell_lag" else (
                    force_lag, e.values[0])
    spike_fraction, spike_amplitude = _spikes(spikes)
    fibre_compliance = _non_negative("fibre_compliance", fibre_compliance, "1/Pa (an extensibility)")

    rng = np.random.default_rng(seed)
    x = np.linspace(*reduced_lengths, samples_per_sweep)
    L_up = x * geometry.L_f
    runs = [("exhausted", 0.0)] * exhausted_sweeps + [(m, p) for m in modes for p in pressures]
    t0, rows, sweep = 0.0, [], []
    for mode, level in runs:
        pc, pi, pe = mode_pressures(mode if mode != "exhausted" else "tension", level)
        for v in speed_list:
            dt = (L_up[1] - L_up[0]) / v
            for d, path in ((1.0, L_up), (-1.0, L_up[::-1])):
                t = t0 + dt * np.arange(path.size)
                t0 = t[-1] + dt
                rows.append((t, path, np.full(path.size, pc), np.full(path.size, pi), np.full(path.size, pe),
                             np.full(path.size, d), np.full(path.size, d * v)))
                sweep.append(np.full(path.size, len(sweep)))
    t, L, p_c, p_i, p_e, direction, plate_speed = (np.concatenate(c) for c in zip(*rows, strict=True))
    # a sweep's first sample repeats the turning point the sweep before ended at: the plate is at rest
    # there (no velocity), and friction keeps the sign of the motion that brought it; the campaign's
    # first sample is at rest before any motion, friction in the middle of its band (as the loop reads
    # the series)
    first = np.flatnonzero(np.r_[False, np.diff(np.concatenate(sweep)) != 0])
    direction[first] = direction[first - 1]
    direction[0] = 0.0
    velocity = plate_speed.copy()  # what rate effects act with: the commanded speed, 0 where the plate is at rest
    velocity[first], velocity[0] = 0.0, 0.0
    force_effects = [e for e in effects if LIBRARY.get(e.name) is None or LIBRARY[e.name].stage == "force"]
    F = augmented_force(L, p_c, p_i, p_e, geometry, params, force_effects, direction=direction, velocity=velocity,
                        t=t, measured=False)  # t: a stiffness drift acts along the campaign's time
    if fibre_compliance:
        # eq. (21) on the lengthened fibres, the force effects' part as on the nominal geometry
        F = (_stretched_fibre_force(L, p_c, p_i, p_e, geometry, params, fibre_compliance)
             + (F - identified_force(L, p_c, p_i, p_e, geometry, params)))
    if extra_force is not None:
        F = F + extra_force(L, p_c, p_i, p_e, direction)
    F_true = np.array(F, dtype=float)
    if force_lag:
        F = _first_order_lag(t, F, force_lag)
    p_meas = [p_c.copy(), p_i.copy(), p_e.copy()]
    for e in effects:
        spec = LIBRARY.get(e.name)
        if spec is not None and spec.stage == "input":
            k = "cie".index(e.name[-1])
            p_meas[k] = p_meas[k] * (1.0 + e.values[1]) + e.values[0]
        elif e.name == "load_cell_gain":
            F = F * (1.0 + e.values[0])
        elif e.name == "load_cell_offset":
            F = F + e.values[0]
    if force_drift:
        F = F + force_drift * (t - t[0])
    spiked = np.zeros(t.size, dtype=bool)
    if spike_fraction:
        spike_rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(1)[0])
        chosen = spike_rng.choice(t.size, size=int(round(spike_fraction * t.size)), replace=False)
        spiked[chosen] = True
        F = F.copy()
        F[chosen] += spike_amplitude * spike_rng.choice((-1.0, 1.0), size=chosen.size)
    data = Dataset(
        t=t,
        L=L + rng.normal(0, noise.L, L.size),
        p_c=p_meas[0] + rng.normal(0, noise.p, L.size),
        p_i=p_meas[1] + rng.normal(0, noise.p, L.size),
        p_e=p_meas[2] + rng.normal(0, noise.p, L.size),
        F=F + rng.normal(0, noise.F, L.size),
    )
    return CampaignTruth(data, np.concatenate(sweep), spiked, plate_speed, F_true, direction)


def _first_order_lag(t, u, tau: float) -> np.ndarray:
    """Response y of tau dy/dt + y = u(t) [units of u] to an input ``u`` sampled at the strictly
    increasing times ``t`` [s] and linear between them (first-order hold), from y = u at t[0].

    Exact discretisation: on [t_k, t_k + h] with slope s = (u_{k+1} - u_k) / h the solution is
    y = u - tau s + (y_k - u_k + tau s) exp(-(t - t_k) / tau), so the lag e = y - u obeys
    e_{k+1} = a e_k - tau s (1 - a), a = exp(-h / tau). On a ramp e tends to -tau s.
    """
    t = np.asarray(t, dtype=float)
    u = np.asarray(u, dtype=float)
    if not tau > 0:
        return u.copy()
    h = np.diff(t)
    a = np.exp(-h / tau)
    b = tau * np.diff(u) / h * np.expm1(-h / tau)  # -tau s (1 - a)
    e = np.empty(u.size)
    e[0] = 0.0
    lag = 0.0
    for k, (a_k, b_k) in enumerate(zip(a.tolist(), b.tolist(), strict=True), start=1):
        lag = a_k * lag + b_k
        e[k] = lag
    return u + e


def _sweep_speeds(speeds) -> tuple[float, ...]:
    values = as_finite_array("speeds", speeds)
    if values.ndim != 1 or values.size == 0:
        raise InvalidInputError("speeds", f"must be a non-empty sequence of plate speeds [m/s]; got {speeds!r}")
    if (values <= 0).any():
        raise InvalidInputError("speeds", f"must all be positive (the plate's speed along a sweep) [m/s]; "
                                f"got {speeds!r}")
    return tuple(float(v) for v in values)


def _non_negative(name: str, value, unit: str) -> float:
    arr = as_finite_array(name, value)
    if arr.ndim != 0 or arr < 0:
        raise InvalidInputError(name, f"must be a number >= 0 {unit}; got {value!r}")
    return float(arr)


def _spikes(spikes) -> tuple[float, float]:
    values = as_finite_array("spikes", spikes)
    if values.shape != (2,):
        raise InvalidInputError("spikes", f"must be a pair (fraction, amplitude [N]); got {spikes!r}")
    fraction, amplitude = (float(v) for v in values)
    if not 0.0 <= fraction <= 1.0:
        raise InvalidInputError("spikes", f"fraction must lie in [0, 1] (a fraction of the samples); got {fraction!r}")
    if amplitude < 0:
        raise InvalidInputError("spikes", f"amplitude must be >= 0 N (the sign is drawn at random); got {amplitude!r}")
    return fraction, amplitude


_GEOMETRIC_WARNINGS = ("phi_past_half_circle", "membranes_touching")
"""Validity warnings that longer fibres can bring (a more bulging arc at the same L)."""


def _stretched_fibre_force(L, p_c, p_i, p_e, geometry: Geometry, params: IdentifiedParameters,
                           compliance: float) -> np.ndarray:
    """Eq. (21) with each membrane's fibres lengthened by (1 + compliance max(dp, 0)) [N], evaluated
    once per distinct pressure triple (the regulated levels of a campaign)."""
    if not isinstance(geometry, Geometry):
        raise InvalidInputError("fibre_compliance", f"needs a Geometry (distinct L_fe, L_fc); got a "
                                f"{type(geometry).__name__}")
    F = np.empty(L.shape)
    triples, group = np.unique(np.column_stack([p_c, p_i, p_e]), axis=0, return_inverse=True)
    group = group.reshape(-1)
    for j, (pc, pi, pe) in enumerate(triples.tolist()):
        at = group == j
        L_fe = geometry.L_fe * (1.0 + compliance * max(pe, 0.0))
        L_fc = geometry.L_fc * (1.0 + compliance * max(pi - pc, 0.0))
        where = (f"at (p_c, p_i, p_e) = ({pc / 1e3:g}, {pi / 1e3:g}, {pe / 1e3:g}) kPa the fibres are lengthened to "
                 f"L_fe = {L_fe:.6g} m, L_fc = {L_fc:.6g} m")
        try:
            stretched = replace(geometry, L_fe=L_fe, L_fc=L_fc)
            # the rubber's elastic term, eq. (18), keeps the nominal L_f: its unloaded shape is made there
            F[at] = identified_force(L[at], pc, pi, pe, stretched, params) + params.k * (stretched.L_f - geometry.L_f)
            nominal = check_validity(L[at], pc, pi, pe, geometry, params)
            found = check_validity(L[at], pc, pi, pe, stretched, params)
        except InvalidInputError as exc:
            raise InvalidInputError("fibre_compliance", f"= {compliance!r} 1/Pa: {where}, and the model fails "
                                    f"there: {exc}") from exc
        before = {w.code: w.count for w in nominal}
        for w in found:
            if w.code in _GEOMETRIC_WARNINGS and w.count > before.get(w.code, 0):
                raise InvalidInputError("fibre_compliance", f"= {compliance!r} 1/Pa: {where}, and {w.message} "
                                        f"({w.count} samples, L from {w.ranges[0][0]:.6g} m)")
        if not np.isfinite(F[at]).all():
            raise InvalidInputError("fibre_compliance", f"= {compliance!r} 1/Pa: {where}, where the force is "
                                    "not finite")
    return F


@dataclass(frozen=True)
class Transient:
    """One recorded supply transient as a bench's data logger gives it.

    t [s]; L [m]; p_supply: (p_sc, p_si, p_se) measured upstream of each port's valve [Pa gauge];
    p_c, p_i, p_e [Pa gauge] and F [N] as measured (noise added); truth: the noise-free model run;
    noise_p: standard deviation of the pressure noise [Pa].
    """

    t: np.ndarray
    L: np.ndarray
    p_supply: np.ndarray
    p_c: np.ndarray
    p_i: np.ndarray
    p_e: np.ndarray
    F: np.ndarray
    truth: Replay
    noise_p: float


def synthetic_transient(geometry: Geometry, params: IdentifiedParameters, supply: SupplyParameters, *,
                        mode: str, supply_pressure: float, L: float, valve_time: float = 0.010,
                        ramp_time: float = 0.002, duration: float = 0.3, sample_rate: float = 1000.0,
                        noise: Noise = Noise(), seed: int = 0, supply_effects=(),
                        release_time: float | None = None) -> Transient:
    """An isometric step test recorded at ``sample_rate`` [Hz]: the valves of ``mode``'s ports open
    at ``valve_time`` [s] and the supply pressure upstream of them rises linearly to
    ``supply_pressure`` [Pa gauge] in ``ramp_time`` [s]; the plate is held at ``L`` [m]. With a
    ``release_time`` [s] the valves switch back to exhaust then: the pressure upstream of them falls
    to ambient in ``ramp_time`` and the chambers empty through their ports.

    The truth follows the replay's input convention (:func:`~bifac3_model.supply.replay.replay`): the
    recorded supply pressures are linear between samples, so the ramp's start and end are put on
    sample times (rounded to the nearest sample), and the run starts at ambient. ``supply_effects``
    (:mod:`bifac3_model.supply.effects`) are part of the truth, unknown to whoever fits it. Noise is added to
    the measured chamber pressures, supply pressures, L and F, not to the truth's inputs.
    """
    for name, value in (("sample_rate", sample_rate), ("duration", duration)):
        if not value > 0:
            raise InvalidInputError(name, f"must be positive; got {value!r}")
    for name, value in (("ramp_time", ramp_time), ("valve_time", valve_time)):
        if not value >= 0:
            raise InvalidInputError(name, f"must be >= 0 s; got {value!r}")
    if release_time is not None and not valve_time + ramp_time < release_time < duration:
        raise InvalidInputError("release_time", f"must fall after the supply has risen ({valve_time + ramp_time:g} s) "
                                f"and before the end ({duration:g} s); got {release_time!r}")
    rng = np.random.default_rng(seed)
    dt = 1.0 / sample_rate
    t = np.arange(int(round(duration * sample_rate)) + 1) * dt
    start = round(valve_time / dt) * dt
    end = start + max(round(ramp_time / dt), 1) * dt
    if release_time is None:
        level = np.interp(t, [start, end], [0.0, supply_pressure])
    else:
        fall = max(round(release_time / dt) * dt, end + dt)
        level = np.interp(t, [start, end, fall, fall + (end - start)], [0.0, supply_pressure, supply_pressure, 0.0])
    ports = np.array(mode_pressures(mode, 1.0))  # 1 where the mode supplies the port
    p_supply = np.outer(ports, level)
    Ls = np.full(t.size, float(L))
    truth = replay(geometry, params, supply, t=t, L=Ls, p_supply=p_supply, supply_effects=supply_effects)

    def noisy(x, sd):
        return x + rng.normal(0.0, sd, np.shape(x))

    return Transient(t, noisy(Ls, noise.L), noisy(p_supply, noise.p), noisy(truth.p_c, noise.p),
                     noisy(truth.p_i, noise.p), noisy(truth.p_e, noise.p), noisy(truth.F, noise.F), truth, noise.p)


def synthetic_transient_campaign(geometry: Geometry, params: IdentifiedParameters, supply: SupplyParameters, *,
                                 modes=("tension", "compression_a", "compression_b"), supply_pressures=(75e3,),
                                 reduced_lengths=(0.84, 0.88, 0.92), repeats: int = 1, sample_rate: float = 1000.0,
                                 duration: float = 0.3, noise: Noise = Noise(), seed: int = 0,
                                 **transient_kwargs) -> TransientDataset:
    """A campaign of recorded supply transients: one :func:`synthetic_transient` run per (mode,
    supply pressure [Pa gauge], L/L_f [-], repeat), in that nesting order, run ids 0, 1, 2, ...

    The defaults are the cells of Table 1 (75 kPa steps at L/L_f = 0.84, 0.88, 0.92 in each mode).
    Each run has its own noise (seeds drawn from ``seed``), so repeats differ by their noise only.
    ``transient_kwargs`` (``valve_time``, ``ramp_time``, ...) go to every :func:`synthetic_transient`.
    """
    if isinstance(repeats, bool) or not isinstance(repeats, int | np.integer) or repeats < 1:
        raise InvalidInputError("repeats", f"must be a positive integer; got {repeats!r}")
    for name, values in (("modes", modes), ("supply_pressures", supply_pressures),
                         ("reduced_lengths", reduced_lengths)):
        if len(values) == 0:
            raise InvalidInputError(name, "is empty: the campaign would have no run")
    cells = list(itertools.product(modes, supply_pressures, reduced_lengths, range(int(repeats))))
    seeds = np.random.SeedSequence(seed).generate_state(len(cells))
    columns: dict[str, list[np.ndarray]] = {k: [] for k in ("run", "t", "L", "p_c", "p_i", "p_e", "F", "ps")}
    for run, ((mode, pressure, x, _), run_seed) in enumerate(zip(cells, seeds, strict=True)):
        rec = synthetic_transient(geometry, params, supply, mode=mode, supply_pressure=pressure, L=x * geometry.L_f,
                                  duration=duration, sample_rate=sample_rate, noise=noise, seed=int(run_seed),
                                  **transient_kwargs)
        columns["run"].append(np.full(rec.t.size, run))
        for name in ("t", "L", "p_c", "p_i", "p_e", "F"):
            columns[name].append(getattr(rec, name))
        columns["ps"].append(rec.p_supply)
    ps = np.concatenate(columns.pop("ps"), axis=1)
    return TransientDataset(*(np.concatenate(columns[k]) for k in columns), ps_c=ps[0], ps_i=ps[1], ps_e=ps[2])
