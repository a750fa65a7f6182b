import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.integrate import quad

import bifac3_model as bm
from bifac3_model.model.volumes import membrane_volume_derivative


def _revolved_volume(L, r, L_f, bulge):
    """Numerical integration of the revolved circular-arc profile (independent of the closed form)."""
    phi = float(bm.inverse_sinc(L / L_f))
    if phi == 0:  # straight membrane
        return math.pi * r * r * L
    R = L_f / (2 * phi)
    if phi <= math.pi / 2:  # profile is a function of z: V = int pi rho(z)^2 dz
        def rho(z):
            return r + bulge * (math.sqrt(R * R - (z - L / 2) ** 2) - R * math.cos(phi))
        return quad(lambda z: math.pi * rho(z) ** 2, 0, L, epsabs=0, epsrel=1e-12, limit=200)[0]
    # overhanging arc: integrate along the arc angle, V = closed-contour integral of pi rho^2 dz
    def integrand(th):
        rho = r + bulge * R * (math.cos(th) - math.cos(phi))
        return math.pi * rho * rho * R * math.cos(th)
    return quad(integrand, -phi, phi, epsabs=0, epsrel=1e-12, limit=200)[0]


@pytest.mark.parametrize("x", [0.2, 0.5, 2 / math.pi, 0.8, 0.92, 0.99, 0.9999])
@pytest.mark.parametrize("bulge", [1, -1])
def test_membrane_volume_against_numerical_integration(x, bulge):
    L_f, r = 0.0856, 0.0501
    assert_allclose(bm.membrane_volume(x * L_f, r, L_f, bulge), _revolved_volume(x * L_f, r, L_f, bulge), rtol=1e-10)


def test_straight_membrane_is_a_cylinder():
    assert_allclose(bm.membrane_volume(0.1, 0.05, 0.1, 1), math.pi * 0.05**2 * 0.1, rtol=1e-15)


@pytest.mark.parametrize("x", [0.3, 0.6, 0.84, 0.97, 0.999])
@pytest.mark.parametrize("bulge", [1, -1])
def test_volume_derivative_against_finite_difference(x, bulge):
    L_f, r = 0.0856, 0.0658
    L, h = x * L_f, 1e-8
    fd = (bm.membrane_volume(L + h, r, L_f, bulge) - bm.membrane_volume(L - h, r, L_f, bulge)) / (2 * h)
    assert_allclose(membrane_volume_derivative(L, r, L_f, bulge), fd, rtol=1e-5)


def test_chamber_volumes_partition_the_space(prototype):
    g = prototype.geometry
    L = np.linspace(0.5, 1.0, 11) * g.L_f
    V = bm.chamber_volumes(L, g)
    assert np.all(V[:, :-1] > 0)
    assert_allclose(V[0] + V[1], math.pi * g.r_i**2 * L, rtol=1e-14)
    assert_allclose(V.sum(axis=0), [_revolved_volume(l, g.r_e, g.L_fe, 1) for l in L], rtol=1e-10)
    dead = bm.DeadVolumes(1e-6, 2e-6, 3e-6)
    assert_allclose(bm.chamber_volumes(L, g, dead) - V, np.array([[1e-6], [2e-6], [3e-6]]) * np.ones_like(L), atol=1e-18)


def test_chamber_volume_derivatives(prototype):
    g = prototype.geometry
    L, h = np.array([0.06, 0.072, 0.08]), 1e-8
    fd = (bm.chamber_volumes(L + h, g) - bm.chamber_volumes(L - h, g)) / (2 * h)
    assert_allclose(bm.chamber_volume_derivatives(L, g), fd, rtol=1e-5)


def test_volumes_reject_bad_input(prototype):
    with pytest.raises(ValueError, match="`L`"):
        bm.chamber_volumes(0.09, prototype.geometry)
    with pytest.raises(ValueError, match="`dead_volume_i`"):
        bm.DeadVolumes(0, -1e-6, 0)
