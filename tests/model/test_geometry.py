import math

import mpmath
import numpy as np
import pytest
from numpy.testing import assert_allclose

import bifac3_model as bm
from bifac3_model.model.geometry import one_minus_sinc, sinc_derivative


def test_prototype_geometry_matches_paper(prototype):
    g = prototype.geometry
    assert (g.r_e, g.r_i, g.r_c, g.L_fe, g.L_fc) == (0.0658, 0.0601, 0.0501, 0.0856, 0.0856)
    assert g.delta == pytest.approx(1.3, abs=0.005)  # section 6: delta = L_fc / r_e = 1.3


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(r_e=-0.06, r_i=0.05, r_c=0.04, L_fe=0.08, L_fc=0.08), "r_e"),
        (dict(r_e=0.06, r_i=0.05, r_c=0.05, L_fe=0.08, L_fc=0.08), "r_c"),
        (dict(r_e=0.06, r_i=0.07, r_c=0.04, L_fe=0.08, L_fc=0.08), "r_i"),
        (dict(r_e=0.06, r_i=0.05, r_c=0.04, L_fe=0.0, L_fc=0.08), "L_fe"),
        (dict(r_e=0.06, r_i=0.05, r_c=0.04, L_fe=0.08, L_fc=float("nan")), "L_fc"),
        (dict(r_e=0.06, r_i=0.05, r_c=0.04, L_fe=0.08, L_fc=float("inf")), "L_fc"),
    ],
)
def test_bad_geometry_names_the_field(kwargs, field):
    with pytest.raises(bm.GeometryError) as err:
        bm.Geometry(**kwargs)
    assert err.value.argument == field
    assert f"`{field}`" in str(err.value)
    assert isinstance(err.value, ValueError)


def test_simplified_geometry_validates():
    with pytest.raises(bm.GeometryError, match="`r`"):
        bm.SimplifiedGeometry(r=0.0, L_f=0.1)
    g = bm.SimplifiedGeometry(r=0.05, L_f=0.1)
    assert g.delta == 2.0 and g.r_c == g.r_i == g.r_e == 0.05 and g.L_fe == g.L_fc == 0.1


@pytest.mark.parametrize("x", [1e-3, 0.02, 0.1, 2 / np.pi, 0.5, 0.84, 0.999, 1 - 1e-9, 1 - 1e-15])
def test_inverse_sinc_scalar_against_mpmath(x):
    mpmath.mp.dps = 60
    lo, hi = mpmath.mpf(0), mpmath.pi
    for _ in range(200):  # bisection in 60-digit arithmetic: independent of the library
        mid = (lo + hi) / 2
        lo, hi = (lo, mid) if mpmath.sin(mid) / mid < mpmath.mpf(x) else (mid, hi)
    ref = (lo + hi) / 2
    assert_allclose(bm.inverse_sinc(x), float(ref), rtol=4e-16)


def test_inverse_sinc_machine_precision_whole_domain():
    x = np.concatenate([np.linspace(1e-6, 1.0, 200_001), 1.0 - np.logspace(-16, -1, 500), np.logspace(-12, -2, 200)])
    phi = bm.inverse_sinc(x)
    assert np.all((phi >= 0) & (phi < np.pi))
    sinc = np.where(phi == 0, 1.0, np.sin(phi) / np.where(phi == 0, 1.0, phi))
    rel = np.abs(sinc - x) / x
    assert rel[x >= 0.02].max() <= 1e-14
    assert np.abs(sinc - x).max() <= 2.3e-16  # near pi the spacing of doubles limits x itself
    assert np.all(np.diff(phi[: 200_001]) <= 0)  # monotone


def test_inverse_sinc_special_points():
    assert bm.inverse_sinc(1.0) == 0.0
    assert_allclose(bm.inverse_sinc(2 / np.pi), np.pi / 2, rtol=1e-15)
    assert bm.inverse_sinc([[0.5]]).shape == (1, 1)


@pytest.mark.parametrize("L", [0.0, -0.01, 0.0857, float("nan")])
def test_phi_outside_domain_raises(L):
    with pytest.raises(ValueError, match="`L`"):
        bm.phi_of_length(L, 0.0856)


def test_phi_of_length_at_full_length_is_zero():
    assert bm.phi_of_length(0.0856, 0.0856) == 0.0


def test_series_helpers_against_direct_formulas():
    phi = np.array([0.6, 1.0, 2.0])
    assert_allclose(one_minus_sinc(phi), 1 - np.sin(phi) / phi, rtol=1e-15)
    assert_allclose(sinc_derivative(phi), (phi * np.cos(phi) - np.sin(phi)) / phi**2, rtol=1e-14)
    small = 1e-3
    assert_allclose(one_minus_sinc(small), small**2 / 6 - small**4 / 120, rtol=1e-12)
    assert_allclose(sinc_derivative(small), -small / 3 + small**3 / 30, rtol=1e-12)


def test_sag_is_the_arc_sagitta():
    L_f = 0.1
    phi = math.pi / 2  # half circle: sagitta = radius = L_f / pi
    assert_allclose(bm.membrane_sag(phi, L_f), L_f / math.pi, rtol=1e-15)
    assert bm.membrane_sag(0.0, L_f) == 0.0


def test_series_stack_multiplies_stroke(prototype):
    stack = bm.Stack(prototype.geometry, 3)
    assert_allclose(stack.stack_length(0.07), 0.21)
    assert_allclose(stack.unit_length(0.21), 0.07)
    assert_allclose(stack.stack_stiffness(9000.0), 3000.0)
    for n in (0, -1, 1.5, True):
        with pytest.raises(bm.GeometryError, match="`n`"):
            bm.Stack(prototype.geometry, n)
