"""Recorded transients as a dataset: structure, checks, the mode of a run."""

import numpy as np
import pytest
from numpy.testing import assert_array_equal

import bifac3_model as bm
from bifac3_model.identification.dataset import MAX_RUN_ID, SUPPLIED_FLOOR, TransientDataset, supplied_mode


def two_runs(**changes):
    """Run 5 (3 samples), then run 9 (2 samples) whose time restarts at 0."""
    base = {
        "run_ids": [5, 5, 5, 9, 9],
        "t": [0.0, 1e-3, 2e-3, 0.0, 1e-3],
        "L": [0.07, 0.07, 0.07, 0.08, 0.08],
        "p_c": [0.0, 1e3, 2e3, 0.0, 0.0],
        "p_i": [0.0, 1e3, 2e3, 0.0, 3e3],
        "p_e": [0.0, 0.0, 0.0, 0.0, 3e3],
        "F": [10.0, 20.0, 30.0, 40.0, 50.0],
        "ps_c": [0.0, 75e3, 75e3, 0.0, 0.0],
        "ps_i": [0.0, 75e3, 75e3, 0.0, 75e3],
        "ps_e": [0.0, 0.0, 0.0, 0.0, 75e3],
    }
    return base | changes


def test_runs_in_order_of_appearance_with_their_own_samples():
    d = TransientDataset(**two_runs())
    assert d.n == 5 and d.runs() == [5, 9]
    r = d.run(9)
    assert r.run == 9 and r.n == 2
    assert_array_equal(r.t, [0.0, 1e-3])
    assert_array_equal(r.F, [40.0, 50.0])
    assert r.duration == pytest.approx(1e-3, rel=1e-12)
    # the replay's p_supply: rows c, i, e
    assert_array_equal(d.p_supply(5), [[0.0, 75e3, 75e3], [0.0, 75e3, 75e3], [0.0, 0.0, 0.0]])
    assert d.p_supply(9).shape == (3, 2)
    assert d.run_modes() == {5: "compression_a", 9: "tension"}
    assert d.run_ids.dtype.kind == "i"


def test_dict_round_trip_keys_as_the_csv_columns():
    d = TransientDataset(**two_runs())
    plain = d.as_dict()
    assert list(plain) == ["run", "t", "L", "p_c", "p_i", "p_e", "F", "ps_c", "ps_i", "ps_e"]
    assert plain["run"] == [5, 5, 5, 9, 9] and all(type(i) is int for i in plain["run"])
    back = TransientDataset.from_dict(plain)
    for name in ("run_ids", "t", "L", "p_c", "ps_e"):
        assert_array_equal(getattr(back, name), getattr(d, name))
    with pytest.raises(bm.InvalidInputError) as exc:
        TransientDataset.from_dict({k: v for k, v in plain.items() if k != "ps_i"})
    assert exc.value.argument == "ps_i"


def test_integral_float_run_ids_are_ints():
    d = TransientDataset(**two_runs(run_ids=[5.0, 5.0, 5.0, 9.0, 9.0]))
    assert d.runs() == [5, 9] and d.run_ids.dtype == np.int64


@pytest.mark.parametrize("changes, field, words", [
    ({"L": [0.07] * 4}, "L", "one value per sample"),
    ({"F": [10.0, np.nan, 30.0, 40.0, 50.0]}, "F", "finite"),
    ({k: [] for k in two_runs()}, "run_ids", "at least one run"),
    ({"run_ids": [5, 5, 5, 9, 7]}, "run_ids", "run 9 has a single sample (index 3)"),
    ({"run_ids": [5, 5, 9, 9, 5], "t": [0, 1e-3, 0, 1e-3, 2e-3]}, "run_ids", "run 5 reappears at index 4 after run 9"),
    ({"t": [0.0, 2e-3, 1e-3, 0.0, 1e-3]}, "t", "t[2] = 0.001 s follows 0.002 s"),
    ({"t": [0.0, 1e-3, 1e-3, 0.0, 1e-3]}, "t", "strictly increasing"),
    ({"ps_e": [0.0, 0.0, 0.0, -bm.P_ATM, 75e3]}, "ps_e", "below -1 atm"),
    ({"p_i": [0.0, 0.0, -2e5, 0.0, 0.0]}, "p_i", "below -1 atm"),
    ({"L": [0.07, 0.0, 0.07, 0.08, 0.08]}, "L", "positive"),
    ({"run_ids": [5, 5, 5, 9.5, 9.5]}, "run_ids", "integers"),
    ({"run_ids": [-1, -1, -1, 9, 9]}, "run_ids", "integers from 0"),
    ({"run_ids": [MAX_RUN_ID + 1] * 3 + [9, 9]}, "run_ids", "integers"),
    ({"run_ids": ["a"] * 5}, "run_ids", "number"),
])
def test_bad_datasets_name_the_field(changes, field, words):
    with pytest.raises(bm.InvalidInputError) as exc:
        TransientDataset(**two_runs(**changes))
    assert exc.value.argument == field
    assert words in str(exc.value)


def test_unknown_run_names_the_argument():
    with pytest.raises(bm.InvalidInputError) as exc:
        TransientDataset(**two_runs()).run(6)
    assert exc.value.argument == "run_id" and "5, 9" in str(exc.value)


@pytest.mark.parametrize("mode", list(bm.MODES))
def test_the_mode_of_a_run_is_the_pattern_of_its_supplied_ports(mode, rng):
    ramp = np.clip(np.arange(300) / 20.0, 0, 1) * 75e3
    p_supply = np.outer(bm.MODES[mode], ramp) + rng.normal(0, 200, (3, 300))
    assert supplied_mode(p_supply) == mode


def test_no_supplied_port_is_exhausted_and_an_unknown_pattern_other(rng):
    assert supplied_mode(rng.normal(0, 200, (3, 300))) == "exhausted"
    assert supplied_mode(np.outer([1.0, 0.0, 0.0], np.full(10, 50e3))) == "other"  # c alone: no mode


@pytest.mark.parametrize("level, supplied", [(0.99, False), (1.01, True)])
def test_a_port_counts_as_supplied_just_above_the_floor(level, supplied):
    # the others at 50 kPa: 3 % of it is 1.5 kPa, below the 2 kPa floor, so the floor decides
    p = np.array([[level * SUPPLIED_FLOOR] * 5, [50e3] * 5, [50e3] * 5])
    assert supplied_mode(p) == ("compression_b" if supplied else "tension")


@pytest.mark.parametrize("fraction, supplied", [(0.0299, False), (0.0301, True)])
def test_a_port_counts_as_supplied_just_above_three_percent_of_the_largest(fraction, supplied):
    # at 500 kPa, 3 % is 15 kPa, above the floor: the fraction decides
    p = np.array([[fraction * 500e3] * 5, [500e3] * 5, [500e3] * 5])
    assert supplied_mode(p) == ("compression_b" if supplied else "tension")
