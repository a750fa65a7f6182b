"""Validity warnings of time responses: complete (every affected stretch, in time), free of
numerical noise (a pressure tolerance), and independent of the sampling asked for; the load
simulation's trajectory independent of where its samples fall (issue: design answers an engineer
can act on)."""

import numpy as np
import pytest

import bifac3_model as bm
from bifac3_model.model.validity import PRESSURE_TOLERANCE_FLOOR, PRESSURE_TOLERANCE_FRACTION
from bifac3_model.supply.histories import Constant, Step


def _dashboard_default(prototype, n_samples, step_time=0.01, duration=0.3):
    """The dashboard's default load simulation: 5 kg, 2000 N s/m, 200 N extending, a 75 kPa
    tension step at 10 ms, from L = 75 mm."""
    load = bm.Load(mass=5.0, damping=2000.0, external_force=Constant(200.0))
    steps = {p: Step(75e3, time=step_time) for p in ("i", "e")}
    return bm.simulate(prototype.geometry, prototype.identified, prototype.supply, load, supply_pressures=steps,
                       duration=duration, L0=0.075, n_samples=n_samples)


@pytest.mark.parametrize("n_samples", [11, 101, 601])
def test_the_default_load_simulation_has_no_warning_at_any_sampling(prototype, n_samples):
    """Before the step the closed chambers are squeezed by the load (p_e - p_i of a few hundred
    Pa), at steady state they equalise to 1e-8 Pa: neither is a collapse of the intermediate
    membrane, whatever the sampling."""
    sim = _dashboard_default(prototype, n_samples)
    assert sim.warnings == ()
    assert sim.t.size == n_samples


def test_a_real_reversal_is_reported_with_its_time_ranges(prototype):
    """p_e driven 20 kPa above p_i: an intermediate collapse, over the whole stretch it lasts (a
    time range), found alike at 11 and 601 samples."""
    g, k, s = prototype.geometry, prototype.identified, prototype.supply
    load = bm.Load(mass=5.0, damping=2000.0)
    found = []
    for n in (11, 601):
        sim = bm.simulate(g, k, s, load, supply_pressures={"e": Step(20e3, time=0.05)}, duration=0.2,
                          L0=0.075, n_samples=n)
        w = {x.code: x for x in sim.warnings}["intermediate_collapse"]
        assert w.axis == "t" and len(w.ranges) == 1
        start, end = w.ranges[0]
        found.append((start, end))
        # an independent look at the samples returned: p_e above p_i by more than the tolerance
        tol = max(PRESSURE_TOLERANCE_FLOOR, PRESSURE_TOLERANCE_FRACTION * 20e3)
        flagged = sim.t[sim.p_e > sim.p_i + tol]
        assert w.count == flagged.size
        assert start <= flagged.min() and flagged.max() <= end
    assert 0.05 <= found[0][0] < 0.06 and found[0][1] == pytest.approx(0.2)
    assert found[0] == pytest.approx(found[1], abs=1e-4)  # the same stretch, whatever the sampling


def test_a_supply_step_between_samples_gives_the_same_trajectory(prototype):
    """A step at 12.3 ms on a 1 ms sampling (between samples) and on a 0.1 ms sampling (on a
    sample): the same trajectory at the common times, to solver tolerance (an integration of the
    segment after the step restarted from the last sample's state gives 78.009 mm at 20 ms against
    76.823 mm)."""
    g, k, s = prototype.geometry, prototype.identified, prototype.supply
    load = bm.Load(mass=5.0, damping=2000.0, external_force=Constant(200.0))
    steps = {p: Step(75e3, time=0.0123) for p in ("i", "e")}
    coarse = bm.simulate(g, k, s, load, supply_pressures=steps, duration=0.05, L0=0.075, n_samples=51)
    fine = bm.simulate(g, k, s, load, supply_pressures=steps, duration=0.05, L0=0.075, n_samples=501)
    assert np.isclose(fine.t, 0.0123).any() and not np.isclose(coarse.t, 0.0123).any()
    np.testing.assert_allclose(coarse.L, fine.L[::10], rtol=0, atol=1e-6)  # 1 um of a 75 mm stroke
    np.testing.assert_allclose(coarse.p_i, fine.p_i[::10], rtol=0, atol=0.01 * 75e3)
    assert abs(coarse.L[20] - fine.L[200]) < 1e-6


def test_step_responses_carry_their_warnings_in_time(prototype):
    """Compression A at L/L_f = 0.84 (Table 1): the central chamber fills ahead of the
    intermediate one, a reversed central membrane while it lasts; the warning says when, and
    is the same at 31 and 3001 returned samples. Tension (no central chamber) has none."""
    g, k, s = prototype.geometry, prototype.identified, prototype.supply
    L = 0.84 * g.L_f
    few = bm.step_response(g, k, s, mode="compression_a", supply_pressure=75e3, L=L, n_samples=31)
    many = bm.step_response(g, k, s, mode="compression_a", supply_pressure=75e3, L=L, n_samples=3001)
    lead = many.p_c - many.p_i  # independent look at the dense samples
    tol = max(PRESSURE_TOLERANCE_FLOOR, PRESSURE_TOLERANCE_FRACTION * 75e3)
    codes = {w.code for w in many.warnings}
    assert lead.max() > 10e3  # the central chamber leads by 26.9 kPa
    assert "pressure_reversal" in codes
    w = {x.code: x for x in many.warnings}["pressure_reversal"]
    assert w.axis == "t" and w.ranges[0][0] <= many.t[lead > tol].min() and w.ranges[-1][1] >= many.t[lead > tol].max()
    assert codes == {w.code for w in few.warnings}
    assert [x.ranges for x in few.warnings] == [x.ranges for x in many.warnings]
    tension = bm.step_response(g, k, s, mode="tension", supply_pressure=75e3, L=L)
    assert not any(w.code == "pressure_reversal" for w in tension.warnings)
