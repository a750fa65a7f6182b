import numpy as np
import pytest

import bifac3_model as bm

P = 75e3


def codes(*args, **kwargs):
    return {w.code for w in bm.check_validity(*args, **kwargs)}


def test_paper_modes_inside_the_model(prototype):
    g = prototype.geometry
    L = np.linspace(0.7, 0.99, 30) * g.L_f
    for p in ((0, P, P), (P, P, 0), (P, P, P)):
        assert codes(L, *p, g) == set()


def test_phi_past_half_circle(prototype):
    g = prototype.geometry
    L = np.array([0.5, 0.9]) * g.L_f
    w = bm.check_validity(L, 0, P, P, g)
    past = next(x for x in w if x.code == "phi_past_half_circle")
    assert past.count == 1 and past.indices == (0,)
    # the identified angle corrections reach pi/2 at a longer L
    x = 0.66
    assert "phi_past_half_circle" not in codes(x * g.L_f, 0, P, P, g)
    assert "phi_past_half_circle" in codes(x * g.L_f, 0, P, P, g, prototype.identified)


def test_intermediate_collapse_and_reversal(prototype):
    g = prototype.geometry
    assert "intermediate_collapse" in codes(0.075, 0, 30e3, 60e3, g)
    assert "pressure_reversal" in codes(0.075, 80e3, 40e3, 40e3, g)
    assert "pressure_reversal" in codes(0.075, 0, 0, -20e3, g)


def test_membranes_touching(prototype):
    g = prototype.geometry
    # reversed central bulge of ~15 mm against a 10 mm gap to the intermediate membrane
    assert "membranes_touching" in codes(0.075, 80e3, 40e3, 40e3, g)
    slim = bm.Geometry(r_e=0.02, r_i=0.015, r_c=0.01, L_fe=0.1, L_fc=0.1)
    assert "membranes_touching" in codes(0.07, 0, P, P, slim)  # inward bulge reaches the axis
    assert "membranes_touching" not in codes(0.098, 0, P, P, slim)


def test_warning_fields(prototype):
    w = bm.check_validity([0.075, 0.075], [80e3, 0], [40e3, P], [40e3, P], prototype.geometry)[0]
    assert w.count == 1 and w.indices == (0,) and w.message


@pytest.mark.parametrize("bad", [float("nan"), -2e5])
def test_validity_rejects_bad_input(prototype, bad):
    with pytest.raises(ValueError, match="`p_i`"):
        bm.check_validity(0.07, 0, bad, 0, prototype.geometry)
