import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

import bifac3_model as bm
from bifac3_model.constants import RHO_N

C, B = 3e-8, 0.3
P_UP = 500e3


@pytest.mark.parametrize("m", [0.5, 0.3, 0.8])
@pytest.mark.parametrize("boundary", ["b", "laminar"])
def test_flow_continuous_across_regime_boundaries(m, boundary):
    r0 = B if boundary == "b" else bm.supply.flow.DEFAULT_LAMINAR_RATIO
    eps = 1e-10
    below = bm.port_mass_flow(P_UP, P_UP * (r0 - eps), C, B, m)
    above = bm.port_mass_flow(P_UP, P_UP * (r0 + eps), C, B, m)
    at = bm.port_mass_flow(P_UP, P_UP * r0, C, B, m)
    scale = RHO_N * C * P_UP
    # the slope of the subsonic branch is finite at both boundaries (laminar ratio < 1)
    assert abs(below - above) / scale < 1e-6
    assert abs(at - below) / scale < 1e-6


def test_flow_continuous_at_equal_pressures():
    r_l = bm.supply.flow.DEFAULT_LAMINAR_RATIO
    slope = math.sqrt(1 - ((r_l - B) / (1 - B)) ** 2) / (1 - r_l)  # laminar: psi = slope (1 - r)
    for eps in (1e-4, 1e-7, 1e-10):
        into = bm.port_mass_flow(P_UP, P_UP * (1 - eps), C, B)
        out = bm.port_mass_flow(P_UP * (1 - eps), P_UP, C, B)
        assert_allclose(into, RHO_N * C * P_UP * slope * eps, rtol=1e-5)
        assert_allclose(out, -into, rtol=1e-5)
    assert bm.port_mass_flow(P_UP, P_UP, C, B) == 0.0


def test_sonic_and_subsonic_values_eqs_1_to_4():
    assert_allclose(bm.port_mass_flow(P_UP, 0.2 * P_UP, C, B), RHO_N * C * P_UP, rtol=1e-15)  # eq. (2)
    r = 0.6
    eq1 = RHO_N * C * P_UP * math.sqrt(1 - ((r - B) / (1 - B)) ** 2)
    assert_allclose(bm.port_mass_flow(P_UP, r * P_UP, C, B), eq1, rtol=1e-14)  # eq. (1)
    assert_allclose(bm.port_mass_flow(r * P_UP, P_UP, C, B), -eq1, rtol=1e-14)  # eq. (3)
    assert_allclose(bm.port_mass_flow(0.2 * P_UP, P_UP, C, B), -RHO_N * C * P_UP, rtol=1e-15)  # eq. (4)


def test_flow_is_antisymmetric_and_monotone():
    P = np.linspace(50e3, 900e3, 2001)
    G = bm.port_mass_flow(400e3, P, C, B)
    assert_allclose(G, -bm.port_mass_flow(P, 400e3, C, B), rtol=1e-15)
    assert np.all(np.diff(G) <= 0)


def test_laminar_segment_is_linear():
    r_l = bm.supply.flow.DEFAULT_LAMINAR_RATIO
    r = np.array([r_l, 0.5 * (1 + r_l), 1.0])
    psi = bm.flow_function(r, B)
    assert_allclose(psi[1], 0.5 * psi[0], rtol=1e-12)
    assert psi[2] == 0.0


@pytest.mark.parametrize("kwargs, field", [
    (dict(critical_pressure_ratio=1.0, subsonic_index=0.5, laminar_ratio=0.999), "critical_pressure_ratio"),
    (dict(critical_pressure_ratio=0.5, subsonic_index=0.0, laminar_ratio=0.999), "subsonic_index"),
    (dict(critical_pressure_ratio=0.5, subsonic_index=0.5, laminar_ratio=0.4), "laminar_ratio"),
])
def test_flow_parameters_validated(kwargs, field):
    with pytest.raises(ValueError, match=f"`{field}`"):
        bm.supply.flow.check_flow_parameters(**kwargs)


@pytest.mark.parametrize("m", [0.5, 0.2])
def test_mass_flow_slope_is_the_derivative_of_the_flow(m):
    """d G / d P_up (used by the supply droop's Newton iterations): sonic, subsonic, laminar and
    reverse flow, against central differences of the same flow, away from the branch points."""
    from bifac3_model.supply.flow import laminar_psi, mass_flow, mass_flow_slope

    r_lam = 0.999
    psi_lam = float(laminar_psi(B, m, r_lam))  # a float, as the library passes it
    P_node = 200e3
    for P_up in (400e3, 800e3, 300e3, 210e3, 200.1e3, 190e3, 100e3):  # r = 0.5 ... reverse flow
        h = 1e-6 * P_up
        numeric = (mass_flow(P_up + h, P_node, C, B, m, r_lam, psi_lam)
                   - mass_flow(P_up - h, P_node, C, B, m, r_lam, psi_lam)) / (2 * h)
        assert mass_flow_slope(P_up, P_node, C, B, m, r_lam, psi_lam) == pytest.approx(numeric, rel=1e-5), P_up
    # sonic (r <= b): G = rho_N C P_up, a slope of rho_N C exactly
    assert mass_flow_slope(P_node / 0.2, P_node, C, B, m, r_lam, psi_lam) == pytest.approx(RHO_N * C, rel=1e-12)


@pytest.mark.parametrize("b, m, r_lam", [(0.5, 0.5, 0.999), (0.3, 0.7, 0.99), (0.0, 0.5, 0.9999)])
def test_laminar_gain_is_the_flow_per_pressure_difference_in_the_laminar_segment(b, m, r_lam):
    """In the laminar segment psi(r) = psi(r_lam) (1 - r) / (1 - r_lam), so G = rho_N C P_up psi(r) =
    rho_N C psi(r_lam) (P_s - P) / (1 - r_lam) whichever way the air flows (psi(r_lam) from eq. (3))."""
    from bifac3_model.supply.flow import laminar_gain

    C, P_s = 2.4e-9, 3.0e5
    psi_lam = math.sqrt(1 - ((r_lam - b) / (1 - b)) ** 2) ** (2 * m)
    gain = laminar_gain(C, r_lam, psi_lam)
    assert_allclose(gain, RHO_N * C * psi_lam / (1 - r_lam), rtol=1e-15)
    for P in (P_s * (1 - 0.5 * (1 - r_lam)), P_s * (1 - 1e-6), P_s / (1 - 0.3 * (1 - r_lam))):
        G = bm.port_mass_flow(P_s, P, C, b, m, r_lam)
        assert_allclose(G, gain * (P_s - P), rtol=1e-9)
