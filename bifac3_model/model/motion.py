"""The plate's motion read from a series of positions in time: its velocity, and the direction of
motion friction acts with when the bench holds the plate.

A measured series is displacement-controlled: the bench's servo-actuator moves the plate and holds it.
Static friction then keeps the sign of the last motion while the plate is at rest (a dwell, a pause,
the instant of a reversal): it is the stress the motion left in the rubber and fibres, and nothing
makes it relax until the plate moves again. :func:`series_direction` reads that sign from the
positions alone; :func:`~bifac3_model.model.effects.direction_from_velocity` is the rule where the
velocity is known instead (a simulation's state, a given dL/dt). The module docstring of
:mod:`bifac3_model.model.effects` says which part of the tool uses which.
"""

from __future__ import annotations

import numpy as np

MOTION_SPAN = 20.0
"""The smoothed velocity's window spans at least this many standard deviations of the noise on L."""

REST_SPANS = 5.0
"""A displacement within this many of its noise standard deviations of 0 is no motion: the plate is at
rest, or turning. White noise passes it in one comparison in 1.7 million; a sample at rest is compared
over at most log2(len / 20) + 1 windows (13 for 100 000 samples), so about one sample at rest in
130 000 passes for a motion, and half of those flip the sign friction holds."""


def noise_from_differences(d, order: int) -> float:
    """Standard deviation of white noise on a signal from its first (``order`` 1) or second (2)
    differences ``d``, robustly: median |d| / (0.6745 sqrt(2) or sqrt(6)) (a ramp's or a constant's
    differences vanish or are constant and small against the noise; the median ignores the few
    steps and turning points). 0 without differences."""
    d = np.asarray(d, dtype=float)
    return float(np.median(np.abs(d)) / (0.6745 * np.sqrt((2.0, 6.0)[order - 1]))) if d.size else 0.0


def length_noise(L) -> float:
    """Standard deviation of the noise on a series of plate distances ``L`` [m] in time order, from its
    second differences (robustly: ramps and holds have none, turning points are few)."""
    L = np.asarray(L, dtype=float)
    return noise_from_differences(L[2:] - 2 * L[1:-1] + L[:-2], 2)


def series_velocity(t, L) -> np.ndarray:
    """Plate velocity dL/dt of each sample of a time series [m/s], robust to the noise on L.

    A central difference over +-h samples, h the smallest power of two for which the plate
    travels (75th percentile of |L[j+h] - L[j-h]|) at least MOTION_SPAN standard deviations of the
    noise on L (:func:`length_noise`): on a 23-sample sweep h = 1, on a 1 kHz recording with 10 um
    of noise at 1 mm/s h is about 128 (0.26 s). Ends use the samples there are. Cost: linear in the
    samples.
    """
    t = np.asarray(t, dtype=float)
    L = np.asarray(L, dtype=float)
    n = L.size
    if n < 3:
        return np.zeros(n)
    sigma = length_noise(L)
    h, cap = 1, max(1, n // 20)
    while h < cap:
        travel = np.abs(L[2 * h:] - L[:-2 * h])
        if travel.size == 0 or np.percentile(travel, 75) >= MOTION_SPAN * sigma:
            break
        h *= 2
    h = min(h, cap)
    j = np.arange(n)
    hi, lo = np.minimum(j + h, n - 1), np.maximum(j - h, 0)
    dt = t[hi] - t[lo]
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(dt > 0, (L[hi] - L[lo]) / dt, 0.0)


def series_direction(L) -> np.ndarray:
    """Direction of motion friction acts with at each sample of a displacement-controlled series of
    plate distances ``L`` [m] in time order: -1, +1, or 0 before the plate is first seen to move.

    The motion that brought the plate to sample j is its displacement from where it was a few samples
    before, L[j] - L[j - h], over the shortest window h of 1, 2, 4, ... samples (up to len(L) // 20;
    fewer at the start) over which that displacement exceeds REST_SPANS of its noise standard
    deviations (sqrt(2) sigma_L, :func:`length_noise`): the plate moves, Coulomb friction is the full
    F_fr against it, and the direction is the displacement's sign. Where no window shows a motion the
    plate is at rest (a dwell longer than the windows), and static friction keeps the sign of the
    last motion (:func:`held_at_rest`). The sign does not depend on the time the displacement took:
    a pause in the record (the plate held, or moved, while nothing was recorded) needs no special
    case, and a slow sweep is seen over a longer window than a fast one.

    Notes
    -----
    The threshold is 5 sqrt(2) sigma_L, 35 um at 5 um of noise on L. A plate that starts from rest is
    seen to move once it has travelled that far; after a reversal, where the longer windows reach back
    past the turning point to the motion before it, once it has come back by between one and two
    thresholds; and a reversal between two samples leaves their difference the sign of the longer of
    its two motions, so the sample after it may keep the old sign. A series without
    noise (sigma_L = 0) is at rest exactly where L repeats; so is a reading quantised so coarsely
    that most of its second differences are 0, and a one-step flicker of it at rest then counts as a
    motion. With fewer than 3 samples the noise is unknown and every sample gets 0. Cost: about
    log2(len(L) / 20) passes over the samples.
    """
    L = np.asarray(L, dtype=float)
    n = L.size
    if n < 3:
        return np.zeros(n)
    threshold = REST_SPANS * np.sqrt(2.0) * length_noise(L)
    j = np.arange(n)
    direction, moved = np.zeros(n), np.zeros(n, dtype=bool)
    h, cap = 1, max(1, n // 20)
    while True:
        back = L - L[np.maximum(j - h, 0)]
        new = ~moved & (np.abs(back) > threshold)
        direction[new] = np.sign(back[new])
        moved |= new
        if h >= cap or moved.all():
            break
        h = min(2 * h, cap)
    return held_at_rest(direction, ~moved)


def held_at_rest(direction, rest) -> np.ndarray:
    """``direction`` [-] where the plate moves; where ``rest``, the sign of the last sample before it
    that moved, or 0 before any has: nothing in the series says which way friction holds a plate that
    has not moved yet, and 0, the middle of its band [-F_fr, F_fr], is off by at most F_fr whichever
    way it holds."""
    direction, rest = np.asarray(direction, dtype=float), np.asarray(rest, dtype=bool)
    last = np.maximum.accumulate(np.where(rest, -1, np.arange(direction.size)))
    held = np.where(last >= 0, np.sign(direction[np.maximum(last, 0)]), 0.0) if direction.size else direction
    return np.where(rest, held, direction)
