"""Measured test-bench data: static campaigns (samples in time order, with their mode, direction and
sweep) and recorded supply transients (runs of step tests, each with its supply pressures)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..budget import check as check_budget
from ..errors import InvalidInputError, as_finite_array, as_gauge_pressure
from ..model.motion import noise_from_differences, series_readings, series_velocity
from ..modes import MODES

MODE_NAMES = ("exhausted", "tension", "compression_a", "compression_b", "other")


@dataclass(frozen=True)
class Dataset:
    """A static campaign in SI units, sorted by time.

    Attributes
    ----------
    t [s], L [m], p_c, p_i, p_e [Pa gauge], F [N] : the samples.
    """

    t: np.ndarray
    L: np.ndarray
    p_c: np.ndarray
    p_i: np.ndarray
    p_e: np.ndarray
    F: np.ndarray
    F_sigma: np.ndarray | None = None
    """Standard deviation of each force sample as the model sees it [N] (None: equal weights)."""
    sweep_ids: np.ndarray | None = None
    """Sweep of each sample; computed from the time series when not given (kept by subsets)."""
    directions: np.ndarray | None = None
    """Direction of motion of each sample; computed from the time series when not given."""
    velocities: np.ndarray | None = None
    """Plate velocity dL/dt of each sample [m/s]; computed from the time series when not given."""
    turn_reading: tuple[np.ndarray, np.ndarray] | None = None
    """(directions, velocities) with the samples that repeat a turning point read as a turn
    (:func:`~bifac3_model.model.motion.series_motion` ``repeat="turn"``; directions and velocities
    read them at rest): computed with them when neither is given, None where the record has no such
    sample (kept by subsets)."""

    def __post_init__(self) -> None:
        arrays = {}
        for name in ("t", "L", "p_c", "p_i", "p_e", "F"):
            a = as_finite_array(name, getattr(self, name)).ravel()
            arrays[name] = a
        n = arrays["t"].size
        for name, a in arrays.items():
            if a.size != n:
                raise InvalidInputError(name, f"has {a.size} samples but `t` has {n}")
        if n < 10:
            raise InvalidInputError("t", f"has {n} samples; at least 10 are needed")
        order = np.argsort(arrays["t"], kind="stable")
        for name, a in arrays.items():
            object.__setattr__(self, name, a[order])
        if self.F_sigma is not None:
            sigma = as_finite_array("F_sigma", self.F_sigma).ravel()
            if sigma.size != n or (sigma <= 0).any():
                raise InvalidInputError("F_sigma", "must hold one positive standard deviation per sample")
            object.__setattr__(self, "F_sigma", sigma[order])
        # velocity, direction and sweeps come from the whole time series, before any subset is taken
        if self.turn_reading is not None:
            turn = tuple(np.asarray(a, dtype=float)[order] for a in self.turn_reading)
            object.__setattr__(self, "turn_reading", turn)
        if self.directions is None:
            (velocity, direction), turn = series_readings(self.t, self.L)  # the one reading of a series
            object.__setattr__(self, "directions", direction)
            if self.velocities is None and self.turn_reading is None and turn is not None:
                object.__setattr__(self, "turn_reading", (turn[1], turn[0]))
        else:
            object.__setattr__(self, "directions", np.asarray(self.directions, dtype=float)[order])
            velocity = None if self.velocities is not None else series_velocity(self.t, self.L, self.directions)
        if self.velocities is None:
            object.__setattr__(self, "velocities", velocity)
        else:
            object.__setattr__(self, "velocities", np.asarray(self.velocities, dtype=float)[order])
        if self.sweep_ids is None:
            object.__setattr__(self, "sweep_ids", self._sweeps_from_series())
        else:
            object.__setattr__(self, "sweep_ids", np.asarray(self.sweep_ids, dtype=int)[order])

    @property
    def n(self) -> int:
        return self.t.size

    @property
    def pressures(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.p_c, self.p_i, self.p_e

    def subset(self, mask) -> Dataset:
        mask = np.asarray(mask)
        turn = None if self.turn_reading is None else tuple(a[mask] for a in self.turn_reading)
        return Dataset(self.t[mask], self.L[mask], self.p_c[mask], self.p_i[mask], self.p_e[mask], self.F[mask],
                       None if self.F_sigma is None else self.F_sigma[mask], self.sweep_ids[mask],
                       self.directions[mask], self.velocities[mask], turn)

    def thinned(self, about: int) -> Dataset:
        """Every k-th sample (:func:`every_kth`): about ``about`` of them when there are more than twice
        as many, every sweep kept; ``self`` otherwise."""
        return self if self.n <= 2 * about else self.subset(every_kth(self.n, about))

    def with_sigma(self, sigma) -> Dataset:
        return Dataset(self.t, self.L, self.p_c, self.p_i, self.p_e, self.F, sigma, self.sweep_ids, self.directions,
                       self.velocities, self.turn_reading)

    def read_as_turns(self) -> Dataset:
        """The same samples with those that repeat a turning point read as a turn (:attr:`turn_reading`);
        ``self`` where there are none."""
        if self.turn_reading is None:
            return self
        direction, velocity = self.turn_reading
        return Dataset(self.t, self.L, self.p_c, self.p_i, self.p_e, self.F, self.F_sigma, self.sweep_ids,
                       direction, velocity, None)

    def replace_arrays(self, **arrays) -> Dataset:
        """The same samples (sweeps, directions, velocities, weights kept) with some arrays replaced."""
        d = {k: getattr(self, k) for k in ("t", "L", "p_c", "p_i", "p_e", "F")} | arrays
        return Dataset(**d, F_sigma=self.F_sigma, sweep_ids=self.sweep_ids, directions=self.directions,
                       velocities=self.velocities, turn_reading=self.turn_reading)

    def length_noise(self) -> float:
        """Standard deviation of the noise on L [m], from second differences within sweeps.

        The bench drives L along ramps, whose second difference vanishes: what is left is noise
        (variance 6 sigma^2); robust estimate from the median absolute value.
        """
        return self._noise_within_sweeps(self.L)

    def force_noise(self) -> float:
        """Standard deviation of the noise of the force reading [N], from its second differences
        within sweeps (robust, as :meth:`length_noise`): the force along a sweep is a smooth function
        of the true plate distance, so what its second differences keep is the load cell's own noise,
        whatever the model misses. (Noise on L does not enter the reading; it enters a residual
        through the model's slope, :func:`~bifac3_model.identification.static_loop.fit.input_variance`.)"""
        return self._noise_within_sweeps(self.F)

    def _noise_within_sweeps(self, x: np.ndarray) -> float:
        """White noise on ``x`` from its second differences within sweeps (robust)."""
        sweeps = self.sweeps()
        d2 = x[2:] - 2 * x[1:-1] + x[:-2]
        same = (sweeps[2:] == sweeps[1:-1]) & (sweeps[1:-1] == sweeps[:-2])
        return noise_from_differences(d2[same], 2)

    def as_dict(self) -> dict[str, list[float]]:
        return {n: getattr(self, n).tolist() for n in ("t", "L", "p_c", "p_i", "p_e", "F")}

    def pressure_noise(self) -> tuple[float, float, float]:
        """Standard deviation of the noise of each pressure channel (c, i, e) [Pa].

        From successive differences within each sweep (robust: median absolute difference /
        (0.6745 sqrt 2)); regulated pressures are constant within a sweep, so what varies is noise.
        """
        sweeps = self.sweeps()
        same = sweeps[1:] == sweeps[:-1]
        out = []
        for p in self.pressures:
            d = np.diff(p)[same]
            out.append(noise_from_differences(d, 1))
        return tuple(out)

    def membrane_noise(self) -> tuple[float, float]:
        """Noise of the membranes' pressure differences (p_i - p_c, p_e) [Pa]."""
        c, i, e = self.pressure_noise()
        return float(np.hypot(c, i)), e

    def direction(self) -> np.ndarray:
        """-1 shortening, +1 extending, the last motion's sign at rest, 0 before the plate first moves
        (from the whole series, see :func:`~bifac3_model.model.motion.series_direction`: the bench
        holds the plate, and static friction keeps that sign; or as given)."""
        return self.directions

    def moving(self) -> np.ndarray:
        """The direction of motion as a label: -1 shortening, +1 extending, 0 where |direction| <= 0.5
        (before the plate first moves, or a small direction given)."""
        d = self.direction()
        return np.where(np.abs(d) > 0.5, np.sign(d), 0.0)

    def velocity(self) -> np.ndarray:
        """Plate velocity dL/dt [m/s] (the smoothed slope of the whole series inside each run of one
        direction, see series_velocity)."""
        return self.velocities

    def sweeps(self) -> np.ndarray:
        """Sweep index of each sample (from the whole series, see _sweeps_from_series)."""
        return self.sweep_ids

    def neighbours(self) -> SweepNeighbours:
        """Each sample's neighbours in its sweep (:class:`SweepNeighbours`)."""
        return SweepNeighbours.of(self.sweep_ids)

    def levels(self) -> np.ndarray:
        """Regulated pressure level of each sample: the cluster of its largest chamber pressure
        (:func:`pressure_levels`)."""
        return pressure_levels(np.max(np.abs(np.vstack(self.pressures)), axis=0))

    def modes(self) -> np.ndarray:
        """Operating mode of each sample from its pressures (tolerance 3 % of the largest, >= 2 kPa)."""
        p = np.vstack(self.pressures)
        tol = max(0.03 * np.abs(p).max(), 2e3)
        on = np.abs(p) > tol
        c, i, e = on
        labels = np.full(self.n, "other", dtype=object)
        labels[~c & ~i & ~e] = "exhausted"
        labels[~c & i & e] = "tension"
        labels[c & i & ~e] = "compression_a"
        labels[c & i & e] = "compression_b"
        return labels.astype(str)

    def _sweeps_from_series(self) -> np.ndarray:
        """Sweep index of each sample: runs of equal mode, pressure level and direction of motion,
        cut also where the record has a time gap (:data:`TIME_GAP`).

        Levels are clusters of the largest chamber pressure (split where sorted values leave a gap
        wider than the regulation's spread), not roundings, so that a level near a rounding
        boundary stays one level. A run shorter than 3 samples (a turning point, or the first sample
        of a level, whose direction is still that of the motion before) joins the run before
        it when both have the same mode and level and no time gap lies between them, else the run
        after it on the same terms, else stays a sweep of its own: a sweep never spans two levels, two
        modes or a pause. Cost: linear in the samples (a sort for the levels).
        """
        level = self.levels()
        moving = self.moving()
        mode = np.unique(self.modes(), return_inverse=True)[1]
        hard = np.zeros(self.n, dtype=bool)
        hard[1:] = (mode[1:] != mode[:-1]) | (level[1:] != level[:-1]) | time_gaps(self.t)
        change = hard.copy()
        change[1:] |= moving[1:] != moving[:-1]
        runs = np.cumsum(change)
        counts = np.bincount(runs)
        long = counts >= 3
        if long.any():
            index = np.arange(counts.size)
            segment = np.cumsum(hard)[np.searchsorted(runs, index)]  # the stretch between hard cuts of each run
            before = np.maximum.accumulate(np.where(long, index, -1))
            after = np.minimum.accumulate(np.where(long, index, counts.size)[::-1])[::-1]
            ok_before = (before >= 0) & (segment[np.maximum(before, 0)] == segment)
            ok_after = (after < counts.size) & (segment[np.minimum(after, counts.size - 1)] == segment)
            target = np.where(long, index, np.where(ok_before, before, np.where(ok_after, after, index)))
            runs = target[runs]
        check_budget()
        return np.unique(runs, return_inverse=True)[1]


def every_kth(n: int, about: int) -> np.ndarray:
    """Mask of every k-th of ``n`` samples, k = n // ``about``: about ``about`` of them (between
    ``about`` and twice as many) when n > 2 ``about``, all of them otherwise. Consecutive samples of a
    sweep are k apart in the mask, so every sweep longer than k keeps samples."""
    return np.arange(n) % max(n // about, 1) == 0 if n > 2 * about else np.ones(n, dtype=bool)


TIME_GAP = 5.0
"""A record's time step longer than this many times its median step is a pause (the bench held the
plate and did not record, e.g. while it changed the pressure level): a sweep ends there."""


def time_gaps(t) -> np.ndarray:
    """For each step of the time series ``t`` [s], whether it is a pause (:data:`TIME_GAP`)."""
    dt = np.diff(np.asarray(t, dtype=float))
    if dt.size == 0:
        return np.zeros(0, dtype=bool)
    return dt > TIME_GAP * np.median(dt)


def robust_scale(r) -> float:
    """Robust standard deviation of ``r``: 1.4826 x its median absolute deviation (equal to the
    standard deviation for Gaussian samples; a few per cent of gross errors barely move it). 0 when
    empty."""
    r = np.asarray(r, dtype=float)
    return float(1.4826 * np.median(np.abs(r - np.median(r)))) if r.size else 0.0


LEVEL_GAP = 2e3
"""Smallest gap between two regulated pressure levels [Pa] (with 8 noise standard deviations)."""


def pressure_levels(p: np.ndarray) -> np.ndarray:
    """Cluster index of each sample's regulated pressure ``p`` [Pa]: sorted values are split where
    they leave a gap wider than max(LEVEL_GAP, 8 sigma), sigma the noise from successive
    differences (robust)."""
    p = np.asarray(p, dtype=float)
    sigma = noise_from_differences(np.diff(p), 1)
    order = np.argsort(p, kind="stable")
    gaps = np.diff(p[order]) > max(LEVEL_GAP, 8 * sigma)
    cluster_sorted = np.concatenate([[0], np.cumsum(gaps)])
    out = np.empty(p.size, dtype=int)
    out[order] = cluster_sorted
    return out


def sweep_bounds(sweeps) -> tuple[np.ndarray, np.ndarray]:
    """The first sample and one past the last of each sample's sweep (a sweep: consecutive samples
    with one sweep index)."""
    sweeps = np.asarray(sweeps)
    n = sweeps.size
    new = np.flatnonzero(np.r_[True, sweeps[1:] != sweeps[:-1]]) if n else np.array([], dtype=int)
    at = np.searchsorted(new, np.arange(n), side="right") - 1
    return new[at], np.r_[new[1:], n][at]


def sweep_windows(sweeps, half: int) -> np.ndarray:
    """Indices of the 2 ``half`` + 1 samples around each sample of a time series, clipped to its sweep
    (a sweep's end samples repeated): shape (n, 2 half + 1). ``sweeps`` - sweep index of each sample."""
    first, stop = sweep_bounds(sweeps)
    j = np.arange(first.size)
    return np.clip(j[:, None] + np.arange(-half, half + 1), first[:, None], stop[:, None] - 1)


KINK_NEIGHBOURS = 10
"""Samples of its sweep over which a sample's membrane pressure difference is averaged, itself left
out, where eq. (9) takes its absolute value in a fit (:class:`SweepNeighbours`)."""


@dataclass(frozen=True)
class SweepNeighbours:
    """For each sample of a series, up to ``m`` other samples of its sweep: the window of m + 1
    consecutive samples around it, shifted inside the sweep at its ends, itself left out.

    Where a fit takes |dp| of a membrane (eq. (9)), the noise on a sample's pressures enters both that
    kink and the sample's pressure-area term; the kink's slope then follows the noise that the area
    term adds to the residual, and the estimates are biased by an amount proportional to the pressure
    noise (errors in variables: a p_c transducer offset comes out -0.68 sigma_p off, 2.4 standard
    errors with 150 Pa of noise). Evaluated at the mean of the other samples' dp, the kink no longer
    shares the sample's noise. The regulated pressures of a static campaign are constant along a
    sweep (as :meth:`Dataset.pressure_noise` assumes); a pressure varying along the sweep is averaged
    over m + 1 samples, exactly where it varies linearly except near the sweep's ends.
    """

    start: np.ndarray
    stop: np.ndarray

    @classmethod
    def of(cls, sweeps, m: int = KINK_NEIGHBOURS) -> SweepNeighbours:
        first, end = sweep_bounds(sweeps)
        start = np.clip(np.arange(first.size) - (m + 1) // 2, first, np.maximum(end - (m + 1), first))
        return cls(start, np.minimum(start + m + 1, end))

    @property
    def count(self) -> np.ndarray:
        """How many other samples each sample's mean is taken over (0 for a sweep of one sample)."""
        return self.stop - self.start - 1

    def mean_of_others(self, x) -> np.ndarray:
        """The mean of ``x`` over each sample's neighbours (``x`` itself where it has none)."""
        x = np.asarray(x, dtype=float)
        if x.ndim == 0:
            return x
        x = np.broadcast_to(x, self.start.shape)
        c = np.r_[0.0, np.cumsum(x)]
        count = self.count
        total = c[self.stop] - c[self.start] - x
        return np.where(count > 0, total / np.maximum(count, 1), x)

    def noise_of_mean(self, sigma: float) -> np.ndarray:
        """Standard deviation of that mean for white noise of ``sigma`` on each sample."""
        return sigma / np.sqrt(np.maximum(self.count, 1))


def sweep_median(x, sweeps, half: int) -> np.ndarray:
    """Median of each sample of ``x`` and its ``half`` neighbours either side in the same sweep."""
    x = np.asarray(x, dtype=float)
    if x.size == 0:
        return x.copy()
    return np.median(x[sweep_windows(sweeps, half)], axis=1)


# --- recorded supply transients ----------------------------------------------------------

TRANSIENT_FIELDS = ("run", "t", "L", "p_c", "p_i", "p_e", "F", "ps_c", "ps_i", "ps_e")
"""Keys of :meth:`TransientDataset.as_dict`: the run id, then the arrays, as the CSV columns name them."""
MAX_RUN_ID = 2**31 - 1
"""Largest run id accepted (ids are non-negative integers)."""
SUPPLIED_FRACTION = 0.03
"""A port counts as supplied in a run when its supply pressure exceeds this fraction of the run's
largest supply pressure [-] ..."""
SUPPLIED_FLOOR = 2e3
"""... and this gauge pressure [Pa] (well above a transducer's noise), as for the static modes."""

_ARRAYS = TRANSIENT_FIELDS[1:]
_PRESSURES = ("p_c", "p_i", "p_e", "ps_c", "ps_i", "ps_e")


def supplied_mode(p_supply) -> str:
    """Operating mode (:data:`~bifac3_model.modes.MODES`) of a run from which ports it supplies.

    ``p_supply``: gauge supply pressures (p_sc, p_si, p_se) upstream of each port's valve, shape
    (3, n) [Pa]. A port is supplied when its largest supply pressure exceeds SUPPLIED_FRACTION of the
    run's largest and SUPPLIED_FLOOR; 'exhausted' when none is, 'other' for a pattern no mode has.
    """
    peak = np.abs(np.asarray(p_supply, dtype=float)).reshape(3, -1).max(axis=1)
    on = tuple(bool(x) for x in peak > max(SUPPLIED_FRACTION * peak.max(), SUPPLIED_FLOOR))
    if not any(on):
        return "exhausted"
    return next((m for m, f in MODES.items() if tuple(x > 0 for x in f) == on), "other")


@dataclass(frozen=True)
class TransientRun:
    """One recorded run of a :class:`TransientDataset` (arrays in SI, time as recorded).

    Attributes
    ----------
    run : its id.  t [s], L [m], p_c, p_i, p_e [Pa gauge], F [N] : the samples.
    ps_c, ps_i, ps_e : supply pressures upstream of each port's valve [Pa gauge].
    """

    run: int
    t: np.ndarray
    L: np.ndarray
    p_c: np.ndarray
    p_i: np.ndarray
    p_e: np.ndarray
    F: np.ndarray
    ps_c: np.ndarray
    ps_i: np.ndarray
    ps_e: np.ndarray

    @property
    def n(self) -> int:
        return self.t.size

    @property
    def p_supply(self) -> np.ndarray:
        """(p_sc, p_si, p_se), shape (3, n) [Pa gauge]: the ``p_supply`` of
        :func:`~bifac3_model.supply.replay.replay`."""
        return np.vstack([self.ps_c, self.ps_i, self.ps_e])

    @property
    def mode(self) -> str:
        """The run's operating mode, from which ports it supplies (:func:`supplied_mode`)."""
        return supplied_mode(self.p_supply)

    @property
    def duration(self) -> float:
        """t[-1] - t[0] [s]."""
        return float(self.t[-1] - self.t[0])


@dataclass(frozen=True)
class TransientDataset:
    """Recorded supply transients (step tests sampled at ~1 kHz), one or more runs, SI units.

    The samples of each run are contiguous and in time order; time restarts in each run.

    Attributes
    ----------
    run_ids : run id of each sample (non-negative integers).
    t [s], L [m], p_c, p_i, p_e [Pa gauge], F [N] : the samples.
    ps_c, ps_i, ps_e : supply pressure measured upstream of each port's valve [Pa gauge].

    Raises :class:`~bifac3_model.errors.InvalidInputError` naming the field when the arrays differ
    in length or hold a non-finite value, when there is no run, a run has fewer than 2 samples or
    reappears after another run, time does not increase strictly within a run, a pressure is at or
    below vacuum, or L <= 0.
    """

    run_ids: np.ndarray
    t: np.ndarray
    L: np.ndarray
    p_c: np.ndarray
    p_i: np.ndarray
    p_e: np.ndarray
    F: np.ndarray
    ps_c: np.ndarray
    ps_i: np.ndarray
    ps_e: np.ndarray

    def __post_init__(self) -> None:
        run = _run_ids(self.run_ids)
        n = run.size
        arrays = {}
        for name in _ARRAYS:
            a = as_finite_array(name, getattr(self, name))
            if a.ndim != 1 or a.size != n:
                raise InvalidInputError(name, f"has shape {a.shape}; it must hold one value per sample ({n}, "
                                              "as `run_ids`)")
            arrays[name] = a
        if n == 0:
            raise InvalidInputError("run_ids", "is empty: at least one run of at least 2 samples is needed")
        for name in _PRESSURES:
            as_gauge_pressure(name, arrays[name])
        if (arrays["L"] <= 0).any():
            k = int(np.flatnonzero(arrays["L"] <= 0)[0])
            raise InvalidInputError("L", f"must be positive; got {float(arrays['L'][k])!r} m at index {k}")
        starts = np.concatenate([[0], np.flatnonzero(np.diff(run) != 0) + 1])
        ids = run[starts]
        _, first = np.unique(ids, return_index=True)
        if first.size < ids.size:  # an id met again in a later block
            j = int(np.setdiff1d(np.arange(ids.size), first)[0])
            raise InvalidInputError("run_ids", f"run {int(ids[j])} reappears at index {int(starts[j])} after run "
                                               f"{int(ids[j - 1])}: the samples of a run must be contiguous")
        lengths = np.diff(np.append(starts, n))
        if (lengths < 2).any():
            j = int(np.flatnonzero(lengths < 2)[0])
            raise InvalidInputError("run_ids", f"run {int(ids[j])} has a single sample (index {int(starts[j])}); "
                                               "every run needs at least 2")
        t = arrays["t"]
        backwards = (np.diff(t) <= 0) & (np.diff(run) == 0)
        if backwards.any():
            k = int(np.flatnonzero(backwards)[0]) + 1
            raise InvalidInputError("t", f"must be strictly increasing within a run; in run {int(run[k])}, "
                                         f"t[{k}] = {float(t[k])!r} s follows {float(t[k - 1])!r} s")
        object.__setattr__(self, "run_ids", run)
        for name, a in arrays.items():
            object.__setattr__(self, name, a)
        # not a field: where each run lies, in order of appearance
        object.__setattr__(self, "_slices", {int(i): slice(int(a), int(a + m))
                                             for i, a, m in zip(ids, starts, lengths, strict=True)})

    @property
    def n(self) -> int:
        """Number of samples, all runs together."""
        return self.t.size

    def runs(self) -> list[int]:
        """Run ids in order of appearance."""
        return list(self._slices)

    def run(self, run_id: int) -> TransientRun:
        """The samples of one run."""
        if run_id not in self._slices:
            shown = ", ".join(str(i) for i in self.runs()[:20]) + (", ..." if len(self._slices) > 20 else "")
            raise InvalidInputError("run_id", f"= {run_id!r} is not a run of this dataset; its runs are {shown}")
        s = self._slices[run_id]
        return TransientRun(int(run_id), *(getattr(self, name)[s] for name in _ARRAYS))

    def p_supply(self, run_id: int) -> np.ndarray:
        """Supply pressures (p_sc, p_si, p_se) of one run, shape (3, n) [Pa gauge], for
        :func:`~bifac3_model.supply.replay.replay`."""
        return self.run(run_id).p_supply

    def run_modes(self) -> dict[int, str]:
        """Run id -> operating mode, from which ports the run supplies (:func:`supplied_mode`)."""
        return {i: self.run(i).mode for i in self.runs()}

    def as_dict(self) -> dict[str, list]:
        """Plain lists keyed as the CSV columns: ``run`` (ints), then t, L, p_c, ..., ps_e (SI floats)."""
        return {"run": self.run_ids.tolist()} | {name: getattr(self, name).tolist() for name in _ARRAYS}

    @classmethod
    def from_dict(cls, data: dict) -> TransientDataset:
        """The inverse of :meth:`as_dict`."""
        missing = [k for k in TRANSIENT_FIELDS if k not in data]
        if missing:
            raise InvalidInputError(missing[0], "is missing: a transient dataset has " + ", ".join(TRANSIENT_FIELDS))
        return cls(data["run"], *(data[name] for name in _ARRAYS))


def _run_ids(value) -> np.ndarray:
    """Run ids as int64: non-negative integers up to MAX_RUN_ID (integral floats accepted)."""
    raw = np.asarray(value)
    ids = as_finite_array("run_ids", raw) if raw.dtype.kind not in "iub" else raw.astype(float)
    if ids.ndim != 1:
        raise InvalidInputError("run_ids", f"must be a 1-D array, one id per sample; got shape {ids.shape}")
    bad = (ids != np.round(ids)) | (ids < 0) | (ids > MAX_RUN_ID)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise InvalidInputError("run_ids", f"must hold integers from 0 to {MAX_RUN_ID}; "
                                           f"got {float(ids[k])!r} at index {k}")
    return ids.astype(np.int64)
