"""The synthetic transient campaign: one run per cell, inputs as specified, independent noise."""

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

import bifac3_model as bm

P = bm.PROTOTYPE
QUIET = bm.Noise(F=0.0, L=0.0, p=0.0)


@pytest.fixture(scope="module")
def quiet_campaign():
    return bm.synthetic_transient_campaign(P.geometry, P.identified, P.supply, supply_pressures=(50e3, 150e3),
                                           reduced_lengths=(0.84, 0.92), noise=QUIET)


def cells(modes, pressures, lengths, repeats=1):
    return [(m, p, x) for m in modes for p in pressures for x in lengths for _ in range(repeats)]


def test_one_run_per_cell_in_nesting_order(quiet_campaign):
    expected = cells(bm.MODES, (50e3, 150e3), (0.84, 0.92))
    d = quiet_campaign
    assert d.runs() == list(range(12))
    assert list(d.run_modes().values()) == [m for m, _, _ in expected]
    for i, (mode, pressure, x) in enumerate(expected):
        r = d.run(i)
        assert r.n == 301  # 0.3 s at 1 kHz, both ends included
        assert_allclose(r.t, np.arange(301) * 1e-3, rtol=0, atol=1e-15)
        assert_allclose(r.L, x * P.geometry.L_f, rtol=1e-15)
        # the valve's supply: 0 until 10 ms, linear to the supply pressure at 12 ms, on the mode's ports
        ramp = pressure * np.clip((r.t - 0.010) / 0.002, 0.0, 1.0)
        assert_allclose(r.p_supply, np.outer(bm.MODES[mode], ramp), rtol=1e-12, atol=1e-9)


def test_quiet_runs_start_at_ambient_and_settle_at_the_supply_pressure(quiet_campaign):
    """Chambers at ambient before the valve opens; at 0.3 s (five times Table 1's largest t99 of
    0.061 s) every supplied chamber sits at the supply pressure, every exhausted one at 0; the force is
    then the static characteristic's at those pressures."""
    for i, (mode, pressure, x) in enumerate(cells(bm.MODES, (50e3, 150e3), (0.84, 0.92))):
        r = quiet_campaign.run(i)
        before = r.t < 0.010
        assert_allclose(np.array([r.p_c, r.p_i, r.p_e])[:, before], 0.0, atol=1e-9)
        final = np.array([r.p_c[-1], r.p_i[-1], r.p_e[-1]])
        assert_allclose(final, np.array(bm.MODES[mode]) * pressure, rtol=1e-4, atol=1e-6)
        static = bm.identified_force(x * P.geometry.L_f, *(np.array(bm.MODES[mode]) * pressure), P.geometry,
                                     P.identified)
        assert r.F[-1] == pytest.approx(float(static), rel=1e-4, abs=1e-3)


def test_noise_is_what_was_asked_and_independent_between_repeats(quiet_campaign):
    kwargs = {"supply_pressures": (50e3, 150e3), "reduced_lengths": (0.84, 0.92)}
    noisy = bm.synthetic_transient_campaign(P.geometry, P.identified, P.supply, seed=3, **kwargs)
    n = noisy.n
    for name, sd in (("p_c", 200.0), ("ps_e", 200.0), ("L", 2e-5), ("F", 2.0)):
        e = getattr(noisy, name) - getattr(quiet_campaign, name)
        # 3612 samples: the sample standard deviation is within 4 standard errors (sd / sqrt(2 n))
        assert abs(e.std() / sd - 1) < 4 / np.sqrt(2 * n), name
    again = bm.synthetic_transient_campaign(P.geometry, P.identified, P.supply, seed=3, **kwargs)
    assert_array_equal(again.p_i, noisy.p_i)
    other = bm.synthetic_transient_campaign(P.geometry, P.identified, P.supply, seed=4, **kwargs)
    assert not np.allclose(other.p_i, noisy.p_i)

    rep = bm.synthetic_transient_campaign(P.geometry, P.identified, P.supply, modes=("tension",),
                                          reduced_lengths=(0.88,), repeats=2, seed=5)
    assert rep.runs() == [0, 1] and set(rep.run_modes().values()) == {"tension"}
    a, b = rep.run(0), rep.run(1)
    assert_array_equal(a.t, b.t)
    # the same cell twice: the difference of the two records is noise only, with sqrt(2) times its sd
    # if the two noises are independent (0 if they were the same, less if correlated)
    diff = np.concatenate([a.p_c - b.p_c, a.p_i - b.p_i, a.p_e - b.p_e, (a.p_supply - b.p_supply).ravel()])
    assert abs(diff.std() / (np.sqrt(2) * 200.0) - 1) < 4 / np.sqrt(2 * diff.size)


def test_transient_options_reach_every_run():
    d = bm.synthetic_transient_campaign(P.geometry, P.identified, P.supply, modes=("compression_a",),
                                        reduced_lengths=(0.88,), noise=QUIET, valve_time=0.05, ramp_time=0.004,
                                        duration=0.1, sample_rate=2000.0)
    r = d.run(0)
    assert r.n == 201
    assert_allclose(r.t[1], 5e-4, rtol=1e-12)
    assert_allclose(r.ps_c, 75e3 * np.clip((r.t - 0.05) / 0.004, 0.0, 1.0), rtol=1e-12, atol=1e-9)
    assert_allclose(r.ps_e, 0.0, atol=0)


def test_p_supply_of_a_run_replays_it():
    """What a run's p_supply gives bm.replay is the input the bench recorded: the replay of a quiet
    run by the same model returns its chamber pressures."""
    d = bm.synthetic_transient_campaign(P.geometry, P.identified, P.supply, modes=("compression_b",),
                                        reduced_lengths=(0.9,), noise=QUIET)
    r = d.run(0)
    out = bm.replay(P.geometry, P.identified, P.supply, t=r.t, L=r.L, p_supply=d.p_supply(0))
    assert_allclose(np.array([out.p_c, out.p_i, out.p_e]), np.array([r.p_c, r.p_i, r.p_e]), rtol=0, atol=1e-6)


@pytest.mark.parametrize("kwargs, field", [
    ({"repeats": 0}, "repeats"),
    ({"repeats": 1.5}, "repeats"),
    ({"modes": ()}, "modes"),
    ({"supply_pressures": []}, "supply_pressures"),
    ({"reduced_lengths": ()}, "reduced_lengths"),
    ({"modes": ("sideways",)}, "mode"),
    ({"duration": 0.0}, "duration"),
])
def test_bad_campaigns_name_the_argument(kwargs, field):
    with pytest.raises(bm.InvalidInputError) as exc:
        bm.synthetic_transient_campaign(P.geometry, P.identified, P.supply, **kwargs)
    assert exc.value.argument == field
