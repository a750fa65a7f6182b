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


GAP_FACTOR = 1.5
"""A sample interval longer than this many times the intervals around it is a pause in the record: the
plate's motion through it is unknown (:func:`sparse_turns`)."""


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


def series_velocity(t, L, direction=None) -> np.ndarray:
    """Plate velocity dL/dt of each sample of a time series [m/s], robust to the noise on L.

    A central difference over +-h samples, h the smallest power of two for which the plate
    travels (75th percentile of |L[j+h] - L[j-h]|) at least MOTION_SPAN standard deviations of the
    noise on L (:func:`length_noise`): on a 23-sample sweep h = 1, on a 1 kHz recording with 10 um
    of noise at 1 mm/s h is about 128 (0.26 s). Ends use the samples there are. With ``direction``
    (:func:`series_direction`) the window also stays inside the sample's run of one direction: a
    difference across a reversal averages the two motions (at the first sample after a turn between
    two samples, half the new speed or less), so the samples next to a reversal take the one-sided
    difference of their own motion; a run of one sample keeps the central difference. Cost: linear
    in the samples.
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
    if direction is not None:
        run = np.concatenate([[0], np.cumsum(np.diff(np.asarray(direction, dtype=float)) != 0)])
        first = np.searchsorted(run, run, side="left")
        last = np.searchsorted(run, run, side="right") - 1
        wide = last > first
        hi, lo = np.where(wide, np.minimum(hi, last), hi), np.where(wide, np.maximum(lo, first), lo)
    dt = t[hi] - t[lo]
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(dt > 0, (L[hi] - L[lo]) / dt, 0.0)


def series_direction(L, t=None) -> np.ndarray:
    """Direction of motion friction acts with at each sample of a displacement-controlled series of
    plate distances ``L`` [m] in time order (at times ``t`` [s], or evenly spaced when None): -1, +1,
    or 0 before the plate is first seen to move.

    The motion that brought the plate to sample j is its displacement from where it was a few samples
    before, L[j] - L[j - h], over the shortest window h of 1, 2, 4, ... samples (up to len(L) // 20;
    fewer at the start) over which that displacement exceeds REST_SPANS of its noise standard
    deviations (sqrt(2) sigma_L, :func:`length_noise`): the plate moves, Coulomb friction is the full
    F_fr against it, and the direction is the displacement's sign. Where no window shows a motion the
    plate is at rest (a dwell longer than the windows), and static friction keeps the sign of the
    last motion (:func:`held_at_rest`). The sign does not depend on the time the displacement took:
    a pause in the record (the plate held, or moved, while nothing was recorded) needs no special
    case, and a slow sweep is seen over a longer window than a fast one. In a sparse record (the
    plate travels more than the threshold between two samples) a turn between two samples is found
    from the motions on either side (:func:`sparse_turns`), and the sample after it takes the new sign.

    Notes
    -----
    The threshold is 5 sqrt(2) sigma_L, 35 um at 5 um of noise on L. A plate that starts from rest is
    seen to move once it has travelled that far; after a reversal, where the longer windows reach back
    past the turning point to the motion before it, once it has come back by between one and two
    thresholds. A reversal between two samples leaves their difference the sign of the longer of its
    two motions, or within the noise when they are alike, which is why the sparse record's turns are
    looked for apart. A series without noise (sigma_L = 0) is at rest exactly where L repeats; so is
    a reading quantised so coarsely that most of its second differences are 0, and a one-step flicker
    of it at rest then counts as a motion. With fewer than 3 samples the noise is unknown and every
    sample gets 0. Cost: about log2(len(L) / 20) passes over the samples.
    """
    return _direction_and_turns(L, t)[0]


TURN_READINGS = ("rest", "turn")
"""How :func:`series_motion` reads a sparse record's sample that repeats its turning point within the
noise (:func:`sparse_turns`): at rest there ("rest": the old sign, no velocity), or already on its
way back ("turn": the new sign, the new motion's speed)."""


def series_motion(t, L, repeat: str = "rest") -> tuple[np.ndarray, np.ndarray]:
    """(velocity [m/s], direction [-]) of each sample of a series of plate distances ``L`` [m] at
    times ``t`` [s]: the one rule the loop, ``/forces`` and the replays read a recorded series with.

    The direction is :func:`series_direction`'s; the velocity :func:`series_velocity`'s inside each
    run of one direction, and 0 at a sample a sparse record takes at its turning point
    (:func:`sparse_turns`): the plate is at rest there for an instant, whatever speed it had on
    either side. ``repeat`` (one of TURN_READINGS) reads the samples that repeat a turning point
    within the noise, which the positions leave open: "rest" (the default, :func:`series_direction`'s)
    or "turn"; the loop chooses between them on the data when a friction or damping is in its model."""
    if repeat not in TURN_READINGS:
        raise ValueError(f"repeat must be one of {TURN_READINGS}; got {repeat!r}")
    rest, turn = series_readings(t, L)
    return turn if repeat == "turn" and turn is not None else rest


def series_readings(t, L) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray] | None]:
    """:func:`series_motion`'s (velocity, direction) of a series read "rest", and read "turn" (None
    when no sample repeats a turning point, the two readings then being the same), from one pass
    over the series."""
    direction, at_turn, repeats, new_sign = _direction_and_turns(L, t)
    rest = _with_velocity(t, L, direction, at_turn)
    if not repeats.any():
        return rest, None
    return rest, _with_velocity(t, L, np.where(repeats, new_sign, direction), at_turn & ~repeats)


def _with_velocity(t, L, direction, at_turn) -> tuple[np.ndarray, np.ndarray]:
    """(velocity inside each run of ``direction``, 0 ``at_turn``; direction)."""
    velocity = series_velocity(t, L, direction)
    velocity[at_turn] = 0.0
    return velocity, direction


def _direction_and_turns(L, t) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(series_direction, samples at a sparse record's turning point, those of them that repeat it,
    the sign of the motion after each turn) of a series (:func:`sparse_turns`)."""
    L = np.asarray(L, dtype=float)
    n = L.size
    if n < 3:
        return np.zeros(n), np.zeros(n, dtype=bool), np.zeros(n, dtype=bool), np.zeros(n)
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
    new_sign, after_turn, at_turn, repeats = sparse_turns(L, t, threshold)
    direction = np.where(after_turn, new_sign, held_at_rest(direction, ~moved))
    return direction, at_turn | repeats, repeats, new_sign


def sparse_turns(L, t, threshold) -> tuple[np.ndarray, np.ndarray]:
    """Where a sparse record turns, from the lines the motions on either side draw: (the sign of the
    motion after the turn at each sample next to one, 0 elsewhere; three masks: the samples past a
    turn, those at a turning point, those that repeat a turning point).

    Sample j is next to a turn when the plate moves one way from j-2 to j-1 and the other way from j
    to j+1 and from j+1 to j+2 (each difference beyond ``threshold``) at regular sample intervals.
    The turning point is then where the line through (t[j-2], L[j-2]) and (t[j-1], L[j-1]) crosses
    the line through j+1 and j+2 (sample numbers for ``t`` None): the record of a plate that kept
    each side's speed up to the turn. Within ``threshold`` of the crossing along either line, sample j
    is at the turning point (at rest for an instant, with the sign of the motion that brought it
    there); farther from it, after the crossing and before t[j], the plate has already come back, and
    j is past the turn (:func:`series_direction` gives it the new sign) if it moved from j - 1 (their
    difference beyond the threshold); a crossing after t[j] leaves the first new sign to j + 1, as
    the differences already give it.

    A sample past the crossing that has not moved from j - 1 repeats the turning point: a plate that
    stopped there for about one sample period (friction holding the old sign, a step-and-hold bench)
    makes that record within the noise, and so does one that kept its speeds and turned between the
    two samples, their travels on either side of the turn alike (the new sign, a bench sampling a
    triangle wave on a clock of its own). Nothing in the positions tells the two apart: these samples
    are at a turning point for :func:`series_direction`, and :func:`series_motion` reads them either
    way. A stop of two samples or more is rest (no difference beyond the threshold on one side).
    Across a pause in the record next to j (an interval more than GAP_FACTOR times the sampling period
    around it) nothing says how the plate moved meanwhile, and nothing is found."""
    L = np.asarray(L, dtype=float)
    n = L.size
    new_sign = np.zeros(n)
    after_turn, at_turn, repeats = (np.zeros(n, dtype=bool) for _ in range(3))
    if n < 5:
        return new_sign, after_turn, at_turn, repeats
    x = np.arange(n, dtype=float) if t is None else np.asarray(t, dtype=float)
    d, dx = np.diff(L), np.diff(x)
    j = np.arange(2, n - 2)
    s = np.sign(d[j - 2])  # L[j-1] - L[j-2]; then L[j+1] - L[j] and L[j+2] - L[j+1] the other way
    regular = ((np.minimum(dx[j - 2], dx[j + 1]) > 0)
               & (np.maximum(dx[j - 1], dx[j]) <= GAP_FACTOR * np.minimum(dx[j - 2], dx[j + 1])))
    turn = (regular & (np.abs(d[j - 2]) > threshold) & (np.abs(d[j]) > threshold) & (np.abs(d[j + 1]) > threshold)
            & (np.sign(d[j]) == -s) & (np.sign(d[j + 1]) == -s))
    j = j[turn]
    v_before, v_after = d[j - 2] / dx[j - 2], d[j + 1] / dx[j + 1]
    crossing = (L[j + 1] - L[j - 1] + v_before * x[j - 1] - v_after * x[j + 1]) / (v_before - v_after)
    back = np.abs(v_after) * (x[j] - crossing)  # how far the plate has come back at t[j] (< 0: not yet turned)
    ahead = np.abs(v_before) * (crossing - x[j])  # how far it has still to go
    at = np.where(crossing <= x[j], back <= threshold, ahead <= threshold)
    past = ~at & (crossing > x[j - 1]) & (crossing < x[j])
    moved = np.abs(d[j - 1]) > threshold  # L[j] - L[j-1]
    new_sign[j] = -s[turn]
    at_turn[j[at]], after_turn[j[past & moved]], repeats[j[past & ~moved]] = True, True, True
    return new_sign, after_turn, at_turn, repeats


def held_at_rest(direction, rest) -> np.ndarray:
    """``direction`` [-] where the plate moves; where ``rest``, the sign of the last sample before it
    that moved, or 0 before any has: nothing in the series says which way friction holds a plate that
    has not moved yet, and 0, the middle of its band [-F_fr, F_fr], is off by at most F_fr whichever
    way it holds."""
    direction, rest = np.asarray(direction, dtype=float), np.asarray(rest, dtype=bool)
    last = np.maximum.accumulate(np.where(rest, -1, np.arange(direction.size)))
    held = np.where(last >= 0, np.sign(direction[np.maximum(last, 0)]), 0.0) if direction.size else direction
    return np.where(rest, held, direction)
