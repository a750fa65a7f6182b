import math

import pytest
from numpy.testing import assert_allclose

import bifac3_model as bm
from bifac3_model.design.detailed import working_range
from bifac3_model.design.requirements import RapidRequirements
from bifac3_model.design.summary import design_summary

from ..helpers import unsettled_step_in

G = bm.PROTOTYPE.geometry
P = 150e3


def test_forces_of_a_requirement_of_zero_are_still_reported():
    # no push required: the check has no compressive criterion, the summary still gives the push
    req = RapidRequirements(tensile_force=300.0, stroke=0.012, supply_pressure=P)
    s = design_summary(G, req)
    assert "compressive_force" not in {c.name for c in s.check.criteria}
    assert_allclose(s.forces.min_compressive, math.pi * G.r_i**2 * P, rtol=1e-12)
    assert {w.code for w in s.warnings} == set().union(*({w.code for w in r.warnings}
                                                         for r in s.steps.responses.values()))
    assert len(s.warning_sources) == len(s.warnings)


def test_a_stroke_longer_than_the_actuator_is_said_not_computed():
    req = RapidRequirements(tensile_force=300.0, stroke=0.09, supply_pressure=P)  # L_max = 81.3 mm
    s = design_summary(G, req, params=bm.PROTOTYPE.identified, supply=bm.PROTOTYPE.supply)
    assert s.check.passed is False and [c.name for c in s.check.criteria] == ["stroke"]
    assert s.envelope is None and s.forces is None
    assert any(n.startswith("envelope: not computed") for n in s.notes)
    assert any(n.startswith("forces: not computed") for n in s.notes)
    # the steps still in the middle of the stroke asked for, (0.95 L_f - 90 mm + 0.95 L_f) / 2 = 36.3 mm,
    # far past the half circle, as their warnings say
    assert_allclose(s.steps.L, 0.95 * G.L_f - 0.045, rtol=1e-12)
    assert "phi_past_half_circle" in {w.code for w in s.steps.responses["tension"].warnings}


def test_without_requirements_the_working_range_and_the_prototype_by_default():
    s = design_summary(G)
    lo, hi = working_range(G)
    assert (s.envelope.L_min, s.envelope.length) == (lo, hi)
    assert s.check is None and s.forces is None
    assert s.params == bm.PROTOTYPE.identified and s.supply == bm.PROTOTYPE.supply
    assert "identified parameters: the prototype's (the design gives none)" in s.notes
    assert (s.steps.pressure, s.steps.L) == (75e3, 0.88 * G.L_f)


def test_a_step_that_does_not_settle_has_no_response_and_a_note(monkeypatch):
    unsettled_step_in(monkeypatch, "compression_b")
    s = design_summary(G)
    assert s.steps.responses["compression_b"] is None
    assert s.steps.responses["tension"].t99 > 0
    assert any("compression_b step" in n and "not settled" in n for n in s.notes)


@pytest.mark.parametrize("x", [0.0, -0.5, 1.2, math.nan])
def test_bad_step_length_is_refused(x):
    with pytest.raises(bm.InvalidInputError, match="step_reduced_length"):
        design_summary(G, step_reduced_length=x)
