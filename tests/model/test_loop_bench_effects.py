"""The loop on the independent bench's situations of issue 31 (tests/support/bench.py: its own eq. (7)
and eq. (21), actuators of r_e 45 and 80 mm, written as bench files and read by the importer): a
Stribeck friction, a stiffness drifting over the campaign, fibres longer than declared, and nothing.

Every expected number comes from the bench's truth (its injected effects, its geometry, its true
model at the recorded inputs), never from the library. "/ floor" is benchmarks/loop_bench_cases.py's:
the loop's final held-out RMSE over the RMSE of the bench's true model on the same held-out samples.
Seeds 0 and 1 are the two actuators; the 6 000-sample campaigns are the slow tier."""

import re

import numpy as np
import pytest

import bifac3_model as bm
from app.csv_import import parse_csv
from bifac3_model.model.effects import LIBRARY, stribeck_level
from tests.support.bench import campaign, declared_geometry

RATIO = 1.3
"""Final held-out RMSE within this factor of the floor where the effect is named (issue 31)."""


def _cases(*, slow_from: int = 6000):
    return [pytest.param(size, seed, marks=pytest.mark.slow) if size >= slow_from else (size, seed)
            for size in (600, 6000) for seed in (0, 1)]


@pytest.fixture(scope="module")
def loop():
    """run(situation, size, seed, without=()) -> (report, truth, data), each campaign's loop run once."""
    done = {}

    def run(situation, size, seed, without=()):
        key = (situation, size, seed, tuple(without))
        if key not in done:
            text, truth = campaign(situation, size, seed)
            data = parse_csv(text.encode())
            geometry = bm.Geometry(*declared_geometry(truth))
            candidates = [c for c in LIBRARY if c not in without]
            done[key] = (bm.run_loop(data, geometry, candidates=candidates), truth, data)
        return done[key]

    return run


def _over_floor(report, truth, data) -> float:
    """benchmarks/loop_bench_cases.py's ratio: final held-out RMSE over the bench's true model's there."""
    at = np.searchsorted(np.round(data.t, 6), np.round(report.heldout.t, 6))
    floor = float(np.sqrt(np.mean((report.heldout.F - truth["arrays"]["F_model_at_recorded"][at]) ** 2)))
    return report.heldout_after.rmse / floor


def _named(report):
    return [a["name"] for a in report.added]


STRIBECK_CASES = _cases()


@pytest.mark.parametrize(("size", "seed"), STRIBECK_CASES)
def test_a_stribeck_friction_is_named_with_the_bench_s_curve(loop, size, seed):
    rep, truth, _ = loop("stribeck", size, seed)
    assert _named(rep) == ["stribeck_friction"] and rep.physical_explanation
    e = truth["effects"]["stribeck_friction"]
    fitted = next(f for f in rep.final.effects if f.name == "stribeck_friction").values
    # the friction at each of the bench's sweep speeds within 1 N of the bench's curve (its levels 14 -> 5 N)
    for v in truth["protocol"]["speeds_m_per_s"]:
        true = e["F_c_N"] + (e["F_s_N"] - e["F_c_N"]) * np.exp(-(v / e["v_s_m_per_s"]) ** 2)
        assert abs(stribeck_level(v, *fitted) - true) < 1.0, (v, stribeck_level(v, *fitted), true)
    F_c, dF_s, v_s = fitted
    assert abs(F_c - e["F_c_N"]) < 0.5 and abs(F_c + dF_s - e["F_s_N"]) < 1.5
    assert abs(v_s / e["v_s_m_per_s"] - 1) < 0.25


@pytest.mark.parametrize(("size", "seed"), STRIBECK_CASES)
def test_with_the_stribeck_friction_the_held_out_error_is_within_the_floor(loop, size, seed):
    rep, truth, data = loop("stribeck", size, seed)
    assert _named(rep) == ["stribeck_friction"]
    assert _over_floor(rep, truth, data) < RATIO


@pytest.mark.parametrize(("size", "seed"), _cases())
def test_a_drifting_stiffness_is_named_with_the_bench_s_rate(loop, size, seed):
    rep, truth, data = loop("drift", size, seed)
    assert _named(rep) == ["stiffness_drift"] and rep.physical_explanation
    # the bench: k (1 + 0.05 t / t_end), t from the first sample (t = 0) to the last
    true_rate = truth["effects"]["stiffness_drift"]["relative_rise"] / float(truth["arrays"]["t"][-1])
    rate = rep.final.value("stiffness_drift.rate")
    assert abs(rate - true_rate) < max(3 * rep.final.error("stiffness_drift.rate"), 0.1 * true_rate), (rate, true_rate)
    assert abs(rep.final.value("k") / truth["params"]["k"] - 1) < 0.01  # k is the stiffness at t = 0
    assert _over_floor(rep, truth, data) < RATIO


@pytest.mark.parametrize(("size", "seed"), _cases())
def test_fibres_longer_than_declared_are_reported_as_a_mis_declared_geometry(loop, size, seed):
    rep, truth, _ = loop("fibre_length", size, seed)
    true_scale = truth["effects"]["fibre_length_misdeclared"]["true_over_declared"]  # 1.02
    check = rep.geometry_check
    assert check.suspected and check.explains
    assert abs(check.scale - true_scale) < 1e-3  # within 0.1 % of L_f of the bench's fibres
    for fitted, true in zip(check.fitted, (truth["geometry_true"]["L_fe"], truth["geometry_true"]["L_fc"]),
                            strict=True):
        assert abs(fitted - true) < 1e-3 * true
    # the parameters fitted with it are the bench's, not those bent to the declared fibres
    assert abs(check.params.k / truth["params"]["k"] - 1) < 0.02
    assert abs(np.degrees(check.params.c_e - truth["params"]["c_e"])) < 0.5
    assert check.heldout_rmse < 0.5 * check.heldout_rmse_final
    declared_mm = 1e3 * truth["geometry_declared"]["L_fe"]
    assert "The geometry may be mis-declared" in rep.conclusion and f"declared {declared_mm:.2f}" in rep.conclusion
    said = re.search(r"\(([+-]\d+\.\d+) % \+- ", rep.conclusion)  # "(+2.00 % +- 0.006 %)"
    assert said and abs(float(said.group(1)) - 100 * (true_scale - 1)) < 0.1, rep.conclusion
    # a geometry is no effect of the actuator: nothing physical is claimed for it
    assert all(a["name"] == "data_driven" for a in rep.added)


@pytest.mark.parametrize(("size", "seed"), _cases())
def test_a_clean_campaign_names_nothing_and_suspects_no_geometry(loop, size, seed):
    rep, truth, data = loop("clean", size, seed)
    assert _named(rep) == []
    assert not rep.geometry_check.suspected and abs(rep.geometry_check.scale - 1) < 1e-3
    assert "geometry" not in rep.conclusion
    assert _over_floor(rep, truth, data) < RATIO


def test_the_conclusion_names_time_when_no_candidate_explains_a_drift(loop):
    rep, _, _ = loop("drift", 600, 1, without=("stiffness_drift",))
    assert "stiffness_drift" not in _named(rep)
    assert "time between repeats of a sweep" in rep.conclusion
    assert "The residual follows time: repeats of the same sweep differ" in rep.conclusion


def test_the_conclusion_names_a_speed_dependent_hysteresis_when_it_is_left(loop):
    rep, _, _ = loop("stribeck", 600, 1, without=("stribeck_friction",))
    assert "stribeck_friction" not in _named(rep)
    assert "direction x sweep speed" in rep.conclusion
    assert "The hysteresis between extending and shortening sweeps changes with the sweep speed" in rep.conclusion
