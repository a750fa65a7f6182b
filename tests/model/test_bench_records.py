"""Campaigns recorded as an independent bench records them (tests/support/bench.py: its own eq. (7)
and eq. (21), other actuators than the prototype): the segmentation into sweeps and the baseline fit.

A sweep never spans two modes, two pressure levels or a pause; so the neighbour mean of each
membrane's |dp| (what the fit evaluates eq. (9) at) never mixes a level with the one before, and the
fit on a clean campaign reaches the parameters the bench was made with."""

import numpy as np
import pytest

import bifac3_model as bm
from app.csv_import import parse_csv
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
