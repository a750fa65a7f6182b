"""The supply loop's baseline on the independent transient bench of issue 32 (tests/support/transient_bench.py:
its own integrator and physics, two actuators that are not the prototype, r_e 40 and 75 mm, and valves,
tubing and gas of its own): started from the records alone, it identifies the bench.

Every expected number comes from the bench's truth: its valves (C per port, b, m), dead volumes and
polytropic index, and the floor is the bench's true model replayed the same way as the baseline (the
library's batch replay, from the same recorded inputs and initial pressures), as issue 32 defines it.
Seed 0 is the r40 actuator with valve set A (m 0.45, b 0.30, gamma 1.40, 8/14/22 cm^3, 1 kHz), seed 1
the r75 with set B (m 0.55, b 0.45, gamma 1.25, 25/4/12 cm^3, 500 Hz). 36 training runs of 0.3 s each,
every 4th of 48 held out. Slow tier: a campaign takes about 20 s to make and its fit 10-15 s."""

from __future__ import annotations

from functools import cache

import pytest

import bifac3_model as bm
from app.csv_import import parse_csv
from bifac3_model.identification.supply_loop.fit import (
    BASELINE_PARAMETERS,
    fit_supply_to_runs,
    heldout_rmse,
    start_from_data,
)
from bifac3_model.identification.supply_loop.run import baseline_parameters, split_runs
from bifac3_model.model.volumes import DeadVolumes
from tests.support import transient_bench as tb

pytestmark = pytest.mark.slow

SEEDS = (0, 1)


@cache
def identified(seed: int):
    """(truth, data, geometry, true supply, baseline fit, train, held) of the 'nothing' campaign."""
    text, truth = tb.campaign("nothing", 36, seed)
    data = parse_csv(text.encode())
    g = truth["geometry"]
    geometry = bm.Geometry(g["r_e"], g["r_i"], g["r_c"], g["L_fe"], g["L_fc"])
    fields = tb.supply_parameters_fields(truth)
    fields["dead_volumes"] = DeadVolumes(*fields["dead_volumes"])
    true_supply = bm.SupplyParameters(**fields)
    train, held, supplied = split_runs(data, None, geometry)
    free, _ = baseline_parameters(data, train, supplied)
    fit = fit_supply_to_runs(data, geometry, start_from_data(data, geometry, train), free=free, runs=train)
    return truth, data, geometry, true_supply, fit, train, held


@pytest.mark.parametrize("seed", SEEDS)
def test_every_parameter_of_the_bench_is_free_when_every_chamber_is_pressurised(seed):
    truth, data, _, _, fit, train, _ = identified(seed)
    assert set(fit.names) == set(BASELINE_PARAMETERS)


@pytest.mark.parametrize("seed", SEEDS)
def test_the_start_read_off_the_fills_is_near_the_bench_s_conductances(seed):
    """The initial slopes of the fills (with ISO 6358's default b, m and 10 cm^3 of dead volume) give
    each port's conductance within 20 % (measured 1-15 %)."""
    truth, data, geometry, true_supply, _, train, _ = identified(seed)
    start = start_from_data(data, geometry, train)
    for port in "cie":
        true = getattr(true_supply, f"conductance_{port}")
        assert abs(getattr(start, f"conductance_{port}") / true - 1) < 0.2, port


@pytest.mark.parametrize("seed", SEEDS)
def test_the_baseline_replays_held_out_runs_as_well_as_the_bench_s_true_model(seed):
    """With nothing injected, the baseline's held-out error within 1.1 x the true model's replayed the
    same way (issue 32 asks 1.2 x before any effect; measured 1.00 at both seeds)."""
    truth, data, geometry, true_supply, fit, _, held = identified(seed)
    floor = heldout_rmse(data, geometry, true_supply, runs=held, substeps=16)
    assert heldout_rmse(data, geometry, fit.supply, runs=held, substeps=16) < 1.1 * floor


@pytest.mark.parametrize("seed", SEEDS)
def test_m_b_gamma_the_conductances_and_the_dead_volumes_are_the_bench_s(seed):
    """Each identified parameter within 3 of its reported standard errors of the bench's value, and within
    10 % (a dead volume: 3 cm^3) of it; the prototype's m = 0.2 and dead volumes (8.09, 2.98, 0.02 cm^3)
    are the bench's in none of these cases."""
    truth, _, _, true_supply, fit, _, _ = identified(seed)
    true = true_supply.as_dict()
    for name, value, se in zip(fit.names, fit.values, fit.stderr, strict=True):
        assert abs(value - true[name]) < 3 * se + 1e-12, (name, value, true[name], se)
        if name.startswith("dead_volume"):
            assert abs(value - true[name]) < 3e-6, (name, value, true[name])
        else:
            assert abs(value / true[name] - 1) < 0.1, (name, value, true[name])
