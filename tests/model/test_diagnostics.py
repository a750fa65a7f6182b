"""The residual diagnostics of the interaction of direction and speed, and of time between repeats of
a sweep, on residuals made by hand (a known structure plus white noise) on synthetic campaigns."""

import numpy as np
import pytest

import bifac3_model as bm
from bifac3_model.identification.static_loop.diagnostics import (
    direction_by_speed,
    residual_diagnostics,
    time_between_repeats,
)
from bifac3_model.identification.testbench import synthetic_campaign

P = bm.PROTOTYPE
NOISE = 0.5  # [N]


def _campaign(speeds, seed=3):
    data, _ = synthetic_campaign(P.geometry, P.identified, seed=seed, speeds=speeds)
    return data, np.random.default_rng(seed).normal(0.0, NOISE, data.n)


def _stribeck(v):
    return 5.0 + 9.0 * np.exp(-(v / 1e-3) ** 2)


@pytest.mark.parametrize("structure, significant", [
    (lambda d, v, t: d * _stribeck(v), True),          # a friction falling with the speed
    (lambda d, v, t: 1500.0 * d * v, True),            # viscous damping: growing with it
    (lambda d, v, t: 6.0 * d, False),                  # Coulomb friction: the same at every speed
    (lambda d, v, t: 3.0 * np.log1p(v / 1e-3), False),  # a speed effect without the direction (0 at rest)
    (lambda d, v, t: 0.0 * v, False),                  # noise alone
])
def test_direction_x_speed_sees_a_hysteresis_that_changes_with_the_speed_only(structure, significant):
    data, noise = _campaign((0.5e-3, 2e-3))
    d = data.moving()
    v = np.abs(data.velocity())
    r = structure(d, v, data.t) + noise
    found = direction_by_speed(data, r)
    assert (found["p_value"] < 1e-10) if significant else (found["p_value"] > 1e-3), found["p_value"]
    assert len(found["x"]) == 2  # the two speeds


def test_direction_x_speed_shows_the_friction_at_each_speed():
    data, noise = _campaign((0.5e-3, 1e-3, 2e-3))
    r = -data.moving() * _stribeck(np.abs(data.velocity())) + noise  # model - measured: the friction missing
    found = direction_by_speed(data, r)
    np.testing.assert_allclose(found["x"], [0.5e-3, 1e-3, 2e-3], rtol=0.02)
    # minus the friction there (the turning samples, at a lower smoothed speed, bring a little more)
    np.testing.assert_allclose(-np.asarray(found["mean"]), _stribeck(np.array([0.5e-3, 1e-3, 2e-3])), atol=0.6)


def test_no_direction_x_speed_test_at_one_speed():
    data, noise = _campaign(None)
    assert direction_by_speed(data, noise) is None
    assert "direction_x_speed" not in residual_diagnostics(data, noise, data.F).tests


def test_time_between_repeats_follows_time_not_the_order_of_the_levels():
    data, noise = _campaign((1e-3, 1e-3))  # every level swept twice in a row: each condition repeats
    k_drift = 7800.0 * 1e-4 * (data.L - P.geometry.L_f + 0.005)  # a stiffness rising 1e-4 1/s: dF / t
    drift = time_between_repeats(data, k_drift * data.t + noise)
    assert drift["p_value"] < 1e-6  # 0.4 N between repeats at the short end, under 0.5 N of noise
    # a residual that depends on the level (p_i) only: in time order too, since the levels follow each other
    levels = 3.0 * data.p_i / 1e5 + noise
    assert time_between_repeats(data, levels)["p_value"] > 1e-3
    assert residual_diagnostics(data, levels, data.F).tests["time"]["p_value"] < 1e-10
    assert time_between_repeats(data, noise)["p_value"] > 1e-3


def test_no_time_between_repeats_when_no_sweep_repeats():
    data, noise = _campaign(None)
    assert time_between_repeats(data, noise) is None
    assert "time_between_repeats" not in residual_diagnostics(data, noise, data.F).tests
