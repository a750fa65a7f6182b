"""The measured-data loop on campaigns of an independent bench (tests/support/bench.py: its own eq. (7)
and eq. (21), other actuators than the prototype, its own seeds), one situation of a real bench each
(issue 31), at two sizes and two seeds (the two actuators).

What is checked comes from the bench's truth, never from the loop: the library effects that name
what was injected (``expected_library_effects``; none where nothing was injected), and the noise
floor - the RMSE of the bench's true model against the recorded force on the samples the loop held
out. Where the loop names what was injected, its final model predicts the held-out samples within
1.3 times that floor."""

import numpy as np
import pytest

import bifac3_model as bm
from app.csv_import import CsvError, parse_csv
from tests.support.bench import campaign, declared_geometry

FLOOR_RATIO = 1.3
"""The final held-out RMSE over the noise floor where the injected effect is named (issue 31)."""

LIBRARY_CASES = [(situation, size, seed) for situation in ("clean", "pauses", "static_friction", "gain_damping")
                 for size in (600, 6000) for seed in (0, 1)]


def _run(situation, size, seed, **kwargs):
    text, truth = campaign(situation, size, seed)
    data = parse_csv(text.encode())
    geometry = bm.Geometry(*declared_geometry(truth))
    return data, geometry, truth, bm.run_loop(data, geometry, **kwargs)


def _floor(report, data, truth) -> float:
    """The bench's true model against the recorded force on the loop's held-out samples [N]."""
    at = np.searchsorted(np.round(data.t, 6), np.round(report.heldout.t, 6))
    return float(np.sqrt(np.mean((report.heldout.F - truth["arrays"]["F_model_at_recorded"][at]) ** 2)))


@pytest.mark.slow
@pytest.mark.parametrize(("situation", "size", "seed"), LIBRARY_CASES)
def test_the_loop_names_what_the_bench_injected_and_reaches_its_floor(situation, size, seed):
    data, _, truth, report = _run(situation, size, seed)
    named = {a["name"] for a in report.added}
    expected = set(truth["expected_library_effects"])
    assert named == expected, (truth["description"], report.added, report.rejected)
    ratio = report.heldout_after.rmse / _floor(report, data, truth)
    if expected:
        assert ratio <= FLOOR_RATIO, (named, ratio)
    else:  # nothing injected: nothing added, and the baseline is at the floor already
        assert report.final is report.baseline and ratio <= FLOOR_RATIO, ratio


@pytest.mark.parametrize("seed", [0, 1])
def test_a_two_sweep_campaign_asks_for_a_repeat_and_with_one_claims_nothing(seed):
    text, truth = campaign("short", 600, seed)  # size // 10 samples
    data = parse_csv(text.encode())
    geometry = bm.Geometry(*declared_geometry(truth))
    assert truth["n"] == 60 and np.unique(data.sweeps()).size == 2
    with pytest.raises(bm.InvalidInputError) as exc:
        bm.run_loop(data, geometry)
    message = str(exc.value)
    assert "2 sweeps" in message and "at least 7 sweeps" in message and "`heldout`" in message, message
    text, repeat_truth = campaign("short", 600, seed + 2)  # the same actuator and protocol, other noise
    report = bm.run_loop(data, geometry, heldout=parse_csv(text.encode()))
    assert report.added == ()
    assert report.heldout_after.rmse <= FLOOR_RATIO * repeat_truth["noise_floor"]


@pytest.mark.parametrize("seed", [0, 1])
def test_a_lab_export_is_refused_naming_its_separator_and_decimal_comma(seed):
    text, _ = campaign("lab_export", 600, seed)
    assert ";" in text.splitlines()[0]
    with pytest.raises(CsvError) as exc:
        parse_csv(text.encode())
    message = str(exc.value)
    assert "';'" in message and "decimal comma" in message, message


@pytest.mark.parametrize(("size", "seed"), [(600, 0), (600, 1), (6000, 0), (6000, 1)])
def test_the_score_test_sees_a_transducer_gain_beside_the_rate_effect_already_in_the_model(size, seed):
    """The bench injected a +5 % gain on the external transducer and viscous damping. With the damping
    in the model, the score test of the transducer's error (its variance from the sensors' noise, not
    from the misfit the gain leaves) is significant at every size and on both actuators."""
    from bifac3_model.identification.static_loop import fit, score_candidates, split_heldout
    from bifac3_model.identification.static_loop.fit import Template, noise_model

    text, truth = campaign("gain_damping", size, seed)
    assert truth["effects"]["pressure_sensor_e_gain"]["gain"] == pytest.approx(0.05)
    data = parse_csv(text.encode())
    geometry = bm.Geometry(*declared_geometry(truth))
    train = data.subset(~split_heldout(data))
    template = Template().with_effect("viscous_damping")
    first = fit(train, geometry, template)
    train = train.with_sigma(noise_model(train, geometry, first))
    damped = fit(train, geometry, template, initial=dict(zip(first.names, first.values, strict=True)))
    sigma = noise_model(train, geometry, damped, force_noise=train.force_noise())
    score = {s.name: s for s in score_candidates(damped, train, geometry, sigma=sigma)}
    assert score["pressure_sensor_e"].p_holm < 1e-3, score["pressure_sensor_e"]
