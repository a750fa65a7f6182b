"""The supply loop on the independent transient bench of issue 32 (tests/support/transient_bench.py: its own
integrator and physics, actuators that are not the prototype, valves, tubing and gas of its own), started
from the records alone, with every candidate: what it names, and its held-out error against the bench's
true model replayed the same way (the library's batch replay at 16 substeps from the same recorded
inputs and initial pressures), as issue 32 defines the floor.

A sample of benchmarks/supply_loop_bench_cases.py's matrix (every situation at two seeds, in
docs/measured_data.md): one effect of the library, nothing injected, and a valve cracking pressure,
which the library does not have. Slow tier: a campaign takes about 20 s to make, a loop 5-80 s."""

from __future__ import annotations

from functools import cache

import pytest

from app.csv_import import parse_csv
from benchmarks.supply_loop_bench_cases import true_model  # the bench's truth as the library's objects
from bifac3_model.identification.supply_loop.fit import heldout_rmse
from bifac3_model.identification.supply_loop.run import run_supply_loop
from tests.support import transient_bench as tb

pytestmark = pytest.mark.slow


@cache
def looped(situation: str, seed: int):
    text, truth = tb.campaign(situation, 36, seed)
    data = parse_csv(text.encode())
    geometry, params, supply, effects = true_model(truth)
    report = run_supply_loop(data, geometry, None, params)
    floor = heldout_rmse(data, geometry, supply, effects, runs=list(report.heldout_runs), substeps=16)
    return truth, report, floor


@pytest.mark.parametrize(("situation", "seed"), [("slow_exhaust", 1), ("leak", 1)])
def test_an_effect_of_the_library_is_named_alone_and_the_error_reaches_the_floor(situation, seed):
    truth, report, floor = looped(situation, seed)
    assert sorted(report.effects) == sorted(truth["expected_library_effects"]), report.conclusion
    assert report.correction is None
    assert report.heldout_after < 1.3 * floor, (report.heldout_before, report.heldout_after, floor)


def test_nothing_injected_adds_nothing_and_the_baseline_is_at_the_floor():
    _, report, floor = looped("nothing", 1)
    assert report.effects == () and report.correction is None, report.conclusion
    assert report.heldout_before < 1.1 * floor, (report.heldout_before, floor)


def test_outside_the_library_nothing_is_claimed_and_the_error_above_the_floor_is_halved():
    """A valve that passes nothing below 4 kPa of pressure difference: a leak and an exhaust ratio each
    mimic part of it, and lower the error, but leave it many times the floor; none is claimed, and
    the labelled correction takes at least half of the error above the noise floor (the loop's own
    estimate of it: no model of the library's is the truth here)."""
    truth, report, _ = looped("cracking", 0)
    assert truth["expected_library_effects"] == ()
    assert report.effects == (), report.conclusion
    assert report.correction is not None
    assert "outside the library" in report.conclusion
    floor = report.noise_floor
    assert report.heldout_after - floor < 0.5 * (report.heldout_before - floor), (report.heldout_before,
                                                                                    report.heldout_after, floor)
