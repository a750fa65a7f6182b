"""Campaigns recorded as an independent bench records them (tests/support/bench.py: its own eq. (7)
and eq. (21), other actuators than the prototype): the segmentation into sweeps and the baseline fit.

A sweep never spans two modes, two pressure levels or a pause; so the neighbour mean of each
membrane's |dp| (what the fit evaluates eq. (9) at) never mixes a level with the one before, and the
fit on a clean campaign reaches the parameters the bench was made with."""

import numpy as np
import pytest

import bifac3_model as bm
from app.csv_import import CsvError, parse_csv
from bifac3_model.identification.static_loop import fit
from tests.support.bench import campaign, declared_geometry

CASES = [(situation, seed) for situation in ("clean", "pauses") for seed in (0, 1)]  # seeds 0, 1: two designs


def _read(situation, seed, size=600):
    text, truth = campaign(situation, size, seed)
    return parse_csv(text.encode()), bm.Geometry(*declared_geometry(truth)), truth


@pytest.mark.parametrize(("situation", "seed"), CASES)
def test_a_sweep_holds_one_mode_one_level_and_no_pause(situation, seed):
    d, _, truth = _read(situation, seed)
    sweeps, modes = d.sweeps(), d.modes()
    level = np.round(np.max(np.abs(np.vstack(d.pressures)), axis=0) / 5e3)  # levels are >= 25 kPa apart
    gaps = np.r_[False, np.diff(d.t) > 1.0]  # the bench's pauses last 20-45 s, its steps are ms
    for s in np.unique(sweeps):
        i = np.flatnonzero(sweeps == s)
        assert len(set(modes[i])) == 1 and len(set(level[i])) == 1, (s, set(modes[i]), set(level[i]))
        assert not gaps[i[1:]].any(), f"sweep {s} spans a pause"
    if situation == "pauses":
        assert gaps.sum() == 8  # the bench paused at each of its 8 level changes


@pytest.mark.parametrize(("situation", "seed"), CASES)
def test_the_baseline_fit_reaches_the_bench_s_parameters(situation, seed):
    d, g, truth = _read(situation, seed)
    f = fit(d, g)
    for name, value, error in zip(f.names, f.values, f.stderr, strict=True):
        assert abs(value - truth["params"][name]) < 4 * error, (name, value, truth["params"][name], error)
    assert f.rmse < 1.3 * truth["noise_floor"], (f.rmse, truth["noise_floor"])


def _short(seed):
    """The bench's short campaign: 60 samples, tension at one pressure, one sweep down and one up."""
    return _read("short", seed)


def test_a_campaign_too_short_to_split_asks_for_a_repeat_and_says_why():
    d, g, _ = _short(0)
    assert d.sweeps().max() + 1 == 2
    with pytest.raises(bm.InvalidInputError) as e:
        bm.run_loop(d, g)
    message = str(e.value)
    assert "has 2 sweeps" in message and "at least 7 sweeps" in message and "`heldout`" in message, message


@pytest.mark.parametrize("seed", [0, 1])
def test_two_short_campaigns_in_a_row_hold_the_second_out_and_claim_nothing(seed):
    """Recorded twice (a pause between), the file has two pairs of one mode and level: the loop holds
    the second out, fits the first, and adds nothing to a campaign with nothing injected."""
    d, g, _ = _short(seed)
    again = bm.Dataset(t=d.t + d.t[-1] + 30.0, L=d.L, p_c=d.p_c, p_i=d.p_i, p_e=d.p_e, F=d.F)
    both = bm.Dataset(*(np.concatenate([getattr(d, f), getattr(again, f)]) for f in ("t", "L", "p_c", "p_i", "p_e",
                                                                                     "F")))
    rep = bm.run_loop(both, g)
    assert rep.heldout.n == d.n  # the second recording, whole
    np.testing.assert_array_equal(rep.heldout.t, again.t)
    assert not rep.added, rep.added


def test_a_lab_export_with_semicolons_and_decimal_commas_is_refused_naming_both():
    text, _ = campaign("lab_export", 600, 0)
    with pytest.raises(CsvError) as e:
        parse_csv(text.encode())
    message = str(e.value)
    assert "';'" in message and "decimal commas" in message, message


def test_every_bad_line_is_listed_not_only_the_first():
    text, _ = campaign("clean", 600, 0)
    lines = text.splitlines()
    bad = {3: "x", 10: "", 50: "nan", 51: "1e999", 400: "abc"}  # line numbers of the file (header = 1)
    for number, cell in bad.items():
        fields = lines[number - 1].split(",")
        fields[5] = cell
        lines[number - 1] = ",".join(fields)
    with pytest.raises(CsvError) as e:
        parse_csv("\n".join(lines) + "\n")
    assert [p.row for p in e.value.problems] == sorted(bad), e.value
    assert str(e.value).startswith("5 lines cannot be read: line 3, column 'F_N'"), e.value
