"""The direction friction acts with in a displacement-controlled series (model/motion.py), on series built
by hand whose answer is known by construction: the sign of the motion that brought the plate to each
sample, kept while the plate is held (a stop, a reversal's turning point, a pause), 0 before it has
moved at all."""

import numpy as np
import pytest
from numpy.testing import assert_array_equal

import bifac3_model as bm
from bifac3_model.model.motion import REST_SPANS, held_at_rest, length_noise, series_direction, series_velocity

SIGMA_L = 5e-6
"""Noise on L of these series [m] (a bench's LVDT)."""
STEP = 2e-4
"""Plate travel between two samples of a sweep [m]: 40 noise standard deviations."""


def ramp(L0: float, L1: float) -> np.ndarray:
    """The samples of a sweep from L0 to L1 [m], both ends included, STEP apart."""
    return np.linspace(L0, L1, int(round(abs(L1 - L0) / STEP)) + 1)


def noisy(L, seed: int = 0) -> np.ndarray:
    return np.asarray(L) + np.random.default_rng(seed).normal(0.0, SIGMA_L, len(L))


def test_a_stop_holds_the_sign_of_the_motion_that_brought_the_plate_there():
    """Up 10 mm, held 60 samples (the noise on L the only change), down 10 mm."""
    up, down = ramp(0.070, 0.080), ramp(0.080, 0.070)[1:]
    L = noisy(np.concatenate([up, np.full(60, 0.080), down]))
    expected = np.concatenate([[0.0], np.ones(up.size - 1 + 60), -np.ones(down.size)])
    assert_array_equal(series_direction(L), expected)


@pytest.mark.parametrize("repeated", [False, True])
def test_a_reversal_turns_the_direction_at_the_first_sample_after_the_turning_point(repeated):
    """A triangle wave: the turning point is reached by the motion up (+1), and so is its repeat when the
    bench samples it twice (the plate at rest there); the first sample on the way down is -1."""
    up, down = ramp(0.070, 0.080), ramp(0.080, 0.070)[1:]
    apex = [0.080] if repeated else []
    L = noisy(np.concatenate([up, apex, down, ramp(0.070, 0.076)[1:]]))
    up_to_apex = up.size - 1 + len(apex)
    expected = np.concatenate([[0.0], np.ones(up_to_apex), -np.ones(down.size), np.ones(30)])
    assert_array_equal(series_direction(L), expected)


def test_motion_before_the_first_stop_is_the_sign_the_stop_holds():
    """The series starts moving down, stops, then moves up: the stop holds the motion before it (-1), not
    the one after it; the first sample, reached by no motion the series shows, is 0."""
    down, up = ramp(0.080, 0.072), ramp(0.072, 0.078)[1:]
    L = noisy(np.concatenate([down, np.full(50, 0.072), up]), seed=1)
    expected = np.concatenate([[0.0], -np.ones(down.size - 1 + 50), np.ones(up.size)])
    assert_array_equal(series_direction(L), expected)


def test_rest_before_any_motion_is_friction_in_the_middle_of_its_band():
    """Held 40 samples, then up: nothing says which way friction holds before the first motion (0)."""
    up = ramp(0.075, 0.080)[1:]
    L = noisy(np.concatenate([np.full(40, 0.075), up]), seed=2)
    assert_array_equal(series_direction(L), np.concatenate([np.zeros(40), np.ones(up.size)]))


@pytest.mark.parametrize("L", [
    noisy(np.full(2000, 0.075), seed=3),  # 2000 samples of noise: no motion passes REST_SPANS
    np.full(50, 0.075),  # without noise
    np.array([0.075, 0.076]),  # too short to know the noise
], ids=["noise", "constant", "two samples"])
def test_a_series_at_rest_throughout_is_0_everywhere(L):
    assert_array_equal(series_direction(L), np.zeros(L.size))


def test_a_noiseless_series_is_at_rest_exactly_where_L_repeats():
    L = np.concatenate([ramp(0.070, 0.072), np.full(5, 0.072), ramp(0.072, 0.071)[1:]])
    assert length_noise(L) < 1e-15
    expected = np.concatenate([[0.0], np.ones(10 + 5), -np.ones(5)])
    assert_array_equal(series_direction(L), expected)


def test_a_slow_sweep_is_seen_over_a_longer_window():
    """10 um between samples, under the threshold of one difference (5 sqrt(2) x 5 um = 35 um): the plate
    is seen to move from where it has travelled past the threshold (sample 4 at the latest, 40 um) on,
    and from sample 8 (80 um: two thresholds) on every sample is +1; never -1."""
    L = noisy(0.075 + 1e-5 * np.arange(400), seed=4)
    assert REST_SPANS * np.sqrt(2) * SIGMA_L < 4e-5
    d = series_direction(L)
    assert set(d[:8].tolist()) <= {0.0, 1.0}
    assert_array_equal(d[8:], 1.0)


def test_a_time_gap_between_levels_the_plate_held_or_moved_meanwhile():
    """A campaign's record pauses 30 s between two pressure levels. Held at L_hi through the pause, the
    plate keeps the sign it reached L_hi with (+1) until it moves down; moved to L_lo while nothing was
    recorded, it is -1 at L_lo and stays -1 at rest there until it moves up. The times play no part, so
    the dataset (whose sweeps are cut at the pause) gets the same."""
    up, down = ramp(0.070, 0.080), ramp(0.080, 0.070)[1:]
    dt, gap = 0.2, 30.0
    for after, expected_after in (
            (np.concatenate([np.full(5, 0.080), down]), np.concatenate([np.ones(5), -np.ones(down.size)])),
            (np.concatenate([np.full(5, 0.070), up[1:]]), np.concatenate([-np.ones(5), np.ones(up.size - 1)]))):
        L = noisy(np.concatenate([up, after]), seed=5)
        t = np.concatenate([dt * np.arange(up.size), up.size * dt + gap + dt * np.arange(after.size)])
        expected = np.concatenate([[0.0], np.ones(up.size - 1), expected_after])
        assert_array_equal(series_direction(L), expected)
        p = np.where(np.arange(L.size) < up.size, 25e3, 50e3)  # tension at two levels
        data = bm.Dataset(t, L, np.zeros(L.size), p, p, np.zeros(L.size))
        assert_array_equal(data.direction(), expected)
        assert data.sweeps()[up.size] != data.sweeps()[up.size - 1]


def test_held_at_rest_keeps_the_last_moving_samples_sign_and_0_before_any():
    direction = [0.3, -0.8, 0.5, 0.2, 1.0, -0.1]
    rest = [True, False, True, True, False, True]
    assert_array_equal(held_at_rest(direction, rest), [0.0, -0.8, -1.0, -1.0, 1.0, 1.0])
    assert_array_equal(held_at_rest([0.4, 0.9], [True, True]), [0.0, 0.0])
    assert held_at_rest([], []).size == 0


def test_the_velocity_is_the_central_difference_of_the_series():
    """A ramp at 1 mm/s sampled at 10 Hz, with no noise: 1 mm/s at every sample, ends included."""
    t = 0.1 * np.arange(30)
    np.testing.assert_allclose(series_velocity(t, 0.07 + 1e-3 * t), 1e-3, rtol=1e-9)
