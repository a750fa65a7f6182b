"""The direction friction acts with in a displacement-controlled series (model/motion.py), on series built
by hand whose answer is known by construction: the sign of the motion that brought the plate to each
sample, kept while the plate is held (a stop, a reversal's turning point, a pause), 0 before it has
moved at all."""

import numpy as np
import pytest
from numpy.testing import assert_array_equal

import bifac3_model as bm
from bifac3_model.model.motion import (
    REST_SPANS,
    held_at_rest,
    length_noise,
    series_direction,
    series_motion,
    series_velocity,
)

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


def test_a_reversal_turns_the_direction_at_the_first_sample_after_the_turning_point():
    """A triangle wave sampled at its turning point: the turning point is reached by the motion up
    (+1); the first sample on the way down is -1."""
    up, down = ramp(0.070, 0.080), ramp(0.080, 0.070)[1:]
    L = noisy(np.concatenate([up, down, ramp(0.070, 0.076)[1:]]))
    expected = np.concatenate([[0.0], np.ones(up.size - 1), -np.ones(down.size), np.ones(30)])
    assert_array_equal(series_direction(L), expected)


def test_a_stop_of_two_samples_at_the_turning_point_holds_the_motion_that_reached_it():
    """The turning point sampled three times (the plate at rest there for two sample periods): +1 at
    all three, -1 from the first sample on the way down."""
    up, down = ramp(0.070, 0.080), ramp(0.080, 0.070)[1:]
    L = noisy(np.concatenate([up, [0.080, 0.080], down]))
    expected = np.concatenate([[0.0], np.ones(up.size - 1 + 2), -np.ones(down.size)])
    assert_array_equal(series_direction(L), expected)


def test_a_one_sample_repeat_of_the_turning_point_is_read_at_rest_or_as_a_turn_as_asked():
    """The turning point sampled twice is, within the noise, also the record of a plate that kept its
    speed and turned half a sample period after the first: the lines of the motions on either side
    cross there, STEP / 2 beyond both samples. Nothing in the positions tells the two apart: read at
    rest (the default) the repeat keeps +1 with no velocity; read as a turn it is the first sample of
    the way down, at the way down's speed."""
    up, down = ramp(0.070, 0.080), ramp(0.080, 0.070)[1:]
    L = noisy(np.concatenate([up, [0.080], down]))
    t = np.arange(L.size, dtype=float)  # one sample per second: STEP per second
    j = up.size  # the repeat
    rest = np.concatenate([[0.0], np.ones(up.size), -np.ones(down.size)])
    assert_array_equal(series_direction(L), rest)
    velocity, direction = series_motion(t, L)
    assert_array_equal(direction, rest)
    assert velocity[j] == 0.0
    velocity, direction = series_motion(t, L, repeat="turn")
    assert_array_equal(direction, np.concatenate([[0.0], np.ones(up.size - 1), -np.ones(1 + down.size)]))
    assert abs(velocity[j] + STEP) < 4 * SIGMA_L


def _triangle(t, L0: float, L1: float, v_up: float, v_down: float, t_turn: float) -> np.ndarray:
    """Up from L0 at v_up until t_turn, then down at v_down (closed form)."""
    top = L0 + v_up * t_turn
    return np.where(t <= t_turn, L0 + v_up * t, top - v_down * (t - t_turn))


@pytest.mark.parametrize(("fraction", "v_down", "repeat"), [(0.3, 2e-3, "rest"), (0.6, 2e-3, "rest"),
                                                           (0.5, 1e-3, "turn"), (0.45, 1e-3, "turn")])
def test_a_turn_between_two_samples_gives_the_sample_after_it_the_new_sign_and_each_side_its_speed(fraction, v_down,
                                                                                                 repeat):
    """A sparse triangle wave (0.25 s between samples, up at 1 mm/s, down at v_down) that turns at a
    ``fraction`` of a sample period after sample 20: at sample 21 the plate has come back
    v_down (1 - fraction) 0.25 s (125-350 um, beyond the 35 um threshold) though its difference from
    sample 20 may still be up (0.3, 0.6: read so whatever ``repeat``), or within the noise (0.5 and 0.45
    at 1 mm/s both ways: 0 and 12.5 um, a repeat of the turning point read as a turn). Sample 21 is
    -1; the velocity of samples 20 and 21 is the speed of their own side (the central difference
    across the turn would average the two), within what the noise on three samples gives."""
    dt, v_up = 0.25, 1e-3
    t = dt * np.arange(40)
    t_turn = (20 + fraction) * dt
    L = noisy(_triangle(t, 0.070, 0.080, v_up, v_down, t_turn), seed=7)
    velocity, direction = series_motion(t, L, repeat)
    assert_array_equal(direction, np.concatenate([[0.0], np.ones(20), -np.ones(19)]))
    if repeat == "rest":
        assert_array_equal(series_direction(L, t), direction)
    tolerance = 4 * SIGMA_L / dt  # two samples' noise over one interval, 4 sigma
    assert abs(velocity[20] - v_up) < tolerance and abs(velocity[21] + v_down) < tolerance


def test_a_sample_at_the_turning_point_has_no_velocity_and_the_sign_that_brought_it_there():
    """Sampled exactly at its turning point (up at 1 mm/s, down at 2 mm/s), the plate is at rest there
    for an instant: velocity 0, direction +1; its neighbours have their own side's speed."""
    dt = 0.25
    t = dt * np.arange(40)
    L = noisy(_triangle(t, 0.070, 0.080, 1e-3, 2e-3, 20 * dt), seed=8)
    velocity, direction = series_motion(t, L)
    assert velocity[20] == 0.0 and direction[20] == 1.0 and direction[21] == -1.0
    assert abs(velocity[19] - 1e-3) < 4 * SIGMA_L / dt and abs(velocity[21] + 2e-3) < 4 * SIGMA_L / dt


def test_a_pause_next_to_a_turn_leaves_the_samples_their_own_differences():
    """The record stops for 30 s after sample 20 while the plate goes on up and turns; nothing says how
    it moved meanwhile, so sample 21 (on its way down at 1 mm/s, 0.1 mm above sample 20) keeps the
    sign of its difference from sample 20 (+1), as a record without a turn finder reads it."""
    dt = 0.25
    t = dt * np.arange(40)
    t[21:] += 30.0
    L = np.where(t <= 5.0, 0.070 + 1e-3 * t, 0.0751 + 1e-3 * 30.0 / 2 - 1e-3 * (t - t[21]) - 1e-3 * 30.0 / 2)
    L = noisy(L, seed=9)
    assert L[21] - L[20] > 5e-5
    assert series_direction(L, t)[21] == 1.0 and series_direction(L, t)[22] == -1.0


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
