"""Measured static test-bench data: samples in time order, with their mode, direction and sweep."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import InvalidInputError, as_finite_array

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
        # direction and sweeps come from the whole time series, before any subset is taken
        if self.directions is None:
            object.__setattr__(self, "directions", self._direction_from_series())
        else:
            object.__setattr__(self, "directions", np.asarray(self.directions, dtype=float)[order])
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
        return Dataset(self.t[mask], self.L[mask], self.p_c[mask], self.p_i[mask], self.p_e[mask], self.F[mask],
                       None if self.F_sigma is None else self.F_sigma[mask], self.sweep_ids[mask],
                       self.directions[mask])

    def with_sigma(self, sigma) -> Dataset:
        return Dataset(self.t, self.L, self.p_c, self.p_i, self.p_e, self.F, sigma, self.sweep_ids, self.directions)

    def replace_arrays(self, **arrays) -> Dataset:
        """The same samples (sweeps, directions, weights kept) with some arrays replaced."""
        d = {k: getattr(self, k) for k in ("t", "L", "p_c", "p_i", "p_e", "F")} | arrays
        return Dataset(**d, F_sigma=self.F_sigma, sweep_ids=self.sweep_ids, directions=self.directions)

    def length_noise(self) -> float:
        """Standard deviation of the noise on L [m], from second differences within sweeps.

        The bench drives L along ramps, whose second difference vanishes: what is left is noise
        (variance 6 sigma^2); robust estimate from the median absolute value.
        """
        sweeps = self.sweeps()
        d2 = self.L[2:] - 2 * self.L[1:-1] + self.L[:-2]
        same = (sweeps[2:] == sweeps[1:-1]) & (sweeps[1:-1] == sweeps[:-2])
        return float(np.median(np.abs(d2[same])) / (0.6745 * np.sqrt(6))) if same.any() else 0.0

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
            out.append(float(np.median(np.abs(d)) / (0.6745 * np.sqrt(2))) if d.size else 0.0)
        return tuple(out)

    def membrane_noise(self) -> tuple[float, float]:
        """Noise of the membranes' pressure differences (p_i - p_c, p_e) [Pa]."""
        c, i, e = self.pressure_noise()
        return float(np.hypot(c, i)), e

    def direction(self) -> np.ndarray:
        """-1 shortening, +1 extending, 0 at rest (from the whole series, see _direction_from_series)."""
        return self.directions

    def sweeps(self) -> np.ndarray:
        """Sweep index of each sample (from the whole series, see _sweeps_from_series)."""
        return self.sweep_ids

    def _direction_from_series(self) -> np.ndarray:
        """-1 shortening, +1 extending, 0 at rest, from the slope of L over +-2 samples."""
        L = self.L
        k = 2
        padded = np.concatenate([np.full(k, L[0]), L, np.full(k, L[-1])])
        slope = padded[2 * k:] - padded[:-2 * k]
        scale = max(np.ptp(L), 1e-12)
        return np.where(np.abs(slope) > 1e-4 * scale, np.sign(slope), 0.0)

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
        """Sweep index of each sample: runs of equal mode, pressure level (5 kPa) and direction."""
        level = np.round(np.max(np.abs(np.vstack(self.pressures)), axis=0) / 5e3)
        key = list(zip(self.modes(), level, self.direction(), strict=True))
        ids = np.zeros(self.n, dtype=int)
        for j in range(1, self.n):
            ids[j] = ids[j - 1] + (key[j] != key[j - 1])
        # merge runs shorter than 3 samples (turning points) into the previous sweep
        counts = np.bincount(ids)
        for s in np.flatnonzero(counts < 3):
            if s > 0:
                ids[ids == s] = ids[np.flatnonzero(ids == s)[0] - 1] if np.flatnonzero(ids == s)[0] > 0 else s
        _, ids = np.unique(ids, return_inverse=True)
        return ids
