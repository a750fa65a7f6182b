import math
from decimal import Decimal

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.optimize import brentq

import bifac3_model as bm

P = 75e3
X = np.linspace(0.3, 0.995, 141)


def _phi(x):
    """Independent inversion of eq. (7)."""
    return brentq(lambda q: math.sin(q) / q - x, 1e-300, math.pi, xtol=1e-300, rtol=8.9e-16)


def test_compression_a_is_minus_one_eq14():
    g = bm.SimplifiedGeometry(r=0.05, L_f=0.08)
    F = bm.simplified_force(X * g.L_f, p_c=P, p_i=P, p_e=0.0, geometry=g)
    assert_allclose(F / (P * g.area), -1.0, rtol=1e-14)
    assert_allclose(bm.compression_a_characteristic(X, 1.3), -1.0)


@pytest.mark.parametrize("delta", [0.5, 1.0, 1.3, 2.0])
def test_tension_crosses_zero_at_two_over_pi(delta):
    g = bm.SimplifiedGeometry(r=0.05, L_f=0.05 * delta)
    x = np.array([bm.TWO_OVER_PI - 1e-6, bm.TWO_OVER_PI, bm.TWO_OVER_PI + 1e-6])
    F = bm.simplified_force(x * g.L_f, 0.0, P, P, g) / (P * g.area)
    assert F[0] < 0 < F[2]
    assert abs(F[1]) < 1e-12
    f13 = bm.tension_characteristic(x, delta)
    assert f13[0] < 0 < f13[2] and abs(f13[1]) < 1e-12


@pytest.mark.parametrize("delta", [0.7, 1.0, 1.3])
def test_dimensionless_characteristics_eqs_13_15_against_independent_formula(delta):
    g = bm.SimplifiedGeometry(r=0.04, L_f=0.04 * delta)
    for x in (0.5, 0.7, 0.9, 0.99):
        c = math.cos(_phi(x)) / _phi(x)
        assert_allclose(bm.tension_characteristic(x, delta), 2 * delta * c, rtol=1e-12)
        assert_allclose(bm.compression_b_characteristic(x, delta), delta * c - 1, rtol=1e-12)
        assert_allclose(bm.simplified_force(x * g.L_f, 0, P, P, g) / (P * g.area), 2 * delta * c, rtol=1e-12)
        assert_allclose(bm.simplified_force(x * g.L_f, P, P, P, g) / (P * g.area), delta * c - 1, rtol=1e-12)


@pytest.mark.parametrize("delta", [1.0, 1.3])
def test_eq17_limits_match_eq13_and_eq15(delta):
    assert_allclose(bm.ideal_tension_characteristic(X, delta, 0.0), bm.tension_characteristic(X, delta), rtol=1e-14)
    assert_allclose(bm.ideal_tension_characteristic(X, delta, 1.0), bm.compression_b_characteristic(X, delta),
                    rtol=1e-14, atol=1e-14)


@pytest.mark.parametrize("dr_over_r", [0.0, 0.1, 0.3, 0.6])
def test_ideal_force_reduces_to_eq17_in_tension(dr_over_r):
    r, delta = 0.05, 1.0
    r_c = r * (1 - dr_over_r) if dr_over_r else r * (1 - 1e-12)
    g = bm.Geometry(r_e=r, r_i=0.5 * (r + r_c), r_c=r_c, L_fe=delta * r, L_fc=delta * r)
    F = bm.ideal_force(X * g.L_f, 0.0, P, P, g)
    d = (r - r_c) / r
    assert_allclose(F / (P * np.pi * r**2), bm.ideal_tension_characteristic(X, delta, d), rtol=1e-9, atol=1e-12)


def test_ideal_reduces_to_simplified_with_equal_radii(rng):
    g = bm.SimplifiedGeometry(r=0.06, L_f=0.09)
    L = rng.uniform(0.3, 0.999, 500) * g.L_f
    p_c, p_i, p_e = (rng.uniform(0, 3e5, 500) for _ in range(3))
    p_i = np.maximum(p_i, p_c)
    assert_allclose(bm.ideal_force(L, p_c, p_i, p_e, g), bm.simplified_force(L, p_c, p_i, p_e, g), rtol=1e-13)


def test_identified_without_corrections_is_ideal(prototype, rng):
    g = prototype.geometry
    L = rng.uniform(0.5, 0.99, 300) * g.L_f
    p = rng.uniform(0, 2e5, (3, 300))
    zero = bm.IdentifiedParameters(0, 0, 0, 0)
    assert_allclose(bm.identified_force(L, *p, g, zero), bm.ideal_force(L, *p, g), rtol=1e-14)


def test_identified_force_against_hand_computation(prototype):
    g, k = prototype.geometry, prototype.identified
    L, p_c, p_i, p_e = 0.075, 20e3, 90e3, 60e3
    phi = _phi(L / 0.0856)
    pe = math.pi * 0.0658 * 0.0856 * math.cos(phi + math.radians(6.5)) / (phi + math.radians(6.5)) * p_e
    pc = math.pi * 0.0501 * 0.0856 * math.cos(phi + math.radians(13)) / (phi + math.radians(13)) * (p_i - p_c)
    Fp = math.pi * (0.0501**2 * p_c + (0.0601**2 - 0.0501**2) * p_i + (0.0658**2 - 0.0601**2) * p_e)
    Fk = 7800 * (L - 0.0856 + 0.005)
    assert_allclose(bm.identified_force(L, p_c, p_i, p_e, g, k), pe + pc - Fp + Fk, rtol=1e-13)


def _tensile_stroke(g, k, p):
    """Range of L with F > 0 in tension mode, by independent root finding [m]."""
    L0 = brentq(lambda L: float(bm.identified_force(L, 0.0, p, p, g, k)), 0.05, g.L_f)
    return g.L_f - L0


@pytest.mark.parametrize("p", [30e3, 50e3, 75e3])
def test_prototype_tensile_stroke_near_15_mm(prototype, p):
    stroke = _tensile_stroke(prototype.geometry, prototype.identified, p)
    # Section 6: "The tensile stroke of the prototype was of about 15 mm" (pressure not given).
    assert 14e-3 < stroke < 17.5e-3


def test_signs_tension_positive_compression_negative(prototype):
    g, k = prototype.geometry, prototype.identified
    L = 0.08
    assert bm.identified_force(L, 0, P, P, g, k) > 0
    assert bm.identified_force(L, P, P, 0, g, k) < 0


def test_regulated_stiffness_matches_finite_difference(prototype):
    g, k = prototype.geometry, prototype.identified
    L = np.array([0.06, 0.07, 0.08, 0.084])
    for p in ((0, P, P), (P, P, 0), (P, P, P), (10e3, 80e3, 50e3)):
        h = 1e-7
        fd = (bm.identified_force(L + h, *p, g, k) - bm.identified_force(L - h, *p, g, k)) / (2 * h)
        assert_allclose(bm.regulated_stiffness(L, *p, g, k), fd, rtol=2e-6)


def test_pressure_gradient_matches_finite_difference(prototype):
    g, k = prototype.geometry, prototype.identified
    L, p = 0.075, np.array([20e3, 90e3, 60e3])
    grads = bm.pressure_gradient(L, *p, g, k)
    for j in range(3):
        dp = np.zeros(3)
        dp[j] = 1.0
        fd = (bm.identified_force(L, *(p + dp), g, k) - bm.identified_force(L, *(p - dp), g, k)) / 2
        assert_allclose(grads[j], fd, rtol=1e-7)


def test_reversed_central_membrane_still_pulls(prototype):
    g = prototype.geometry
    L = 0.075
    F_rev = bm.ideal_force(L, 100e3, 40e3, 0.0, g)
    phi = _phi(L / g.L_fc)
    pull = np.pi * g.r_c * g.L_fc * math.cos(phi) / phi * 60e3  # |p_i - p_c|: fibres only pull
    plate = -np.pi * (g.r_c**2 * 100e3 + (g.r_i**2 - g.r_c**2) * 40e3)
    assert_allclose(F_rev, plate + pull, rtol=1e-12)
    assert any(w.code == "pressure_reversal" for w in bm.check_validity(L, 100e3, 40e3, 0.0, g))


@pytest.mark.parametrize(
    "args, field",
    [
        ((0.0857, 0, P, P), "L"),
        ((0.0, 0, P, P), "L"),
        ((float("nan"), 0, P, P), "L"),
        ((0.07, -2e5, P, P), "p_c"),
        ((0.07, 0, float("inf"), P), "p_i"),
        ((0.07, 0, P, [P, float("nan")]), "p_e"),
        (([0.07, 0.08], 0, [P, P, P], P), "L"),
    ],
)
def test_bad_input_raises_naming_the_argument(prototype, args, field):
    for model in (bm.ideal_force, lambda *a: bm.identified_force(*a, prototype.identified)):
        with pytest.raises(ValueError, match=f"`{field}`"):
            model(*args[:4], prototype.geometry) if model is bm.ideal_force else model(*args, prototype.geometry)


def test_ideal_model_is_singular_at_full_length_but_identified_is_finite(prototype):
    g = prototype.geometry
    with pytest.raises(bm.ModelDomainError, match="singularity"):
        bm.ideal_force(g.L_f, 0, P, P, g)
    assert_allclose(bm.ideal_force(g.L_f, P, P, 0, g), -np.pi * g.r_i**2 * P)  # no loaded membrane
    F = bm.identified_force(g.L_f, 0, P, P, g, prototype.identified)
    assert np.isfinite(F) and F > 0


def test_no_nan_over_the_domain(prototype, rng):
    g, k = prototype.geometry, prototype.identified
    L = np.concatenate([rng.uniform(1e-4, 1, 2000), [1.0]]) * g.L_f
    p = rng.uniform(-1e5, 5e5, (3, L.size))
    assert np.all(np.isfinite(bm.identified_force(L, *p, g, k)))


def test_identified_parameters_validate():
    with pytest.raises(ValueError, match="`k`"):
        bm.IdentifiedParameters(k=-1, c_m=0, c_e=0, c_c=0)
    with pytest.raises(ValueError, match="`c_e`"):
        bm.IdentifiedParameters(k=1, c_m=0, c_e=2.0, c_c=0)
    with pytest.raises(ValueError, match="`c_m`"):
        bm.IdentifiedParameters(k=1, c_m=float("nan"), c_e=0, c_c=0)


@pytest.mark.parametrize("shape", [(), (1,), (300,)])
def test_design_batches_give_the_forces_of_their_designs(prototype, rng, shape):
    """A GeometryBatch and a ParameterBatch (scalars, one member, one design per point) give what each
    design gives alone, whatever path the fused kernel takes."""
    from bifac3_model.model.geometry import GeometryBatch
    from bifac3_model.model.parameters import ParameterBatch

    g, k = prototype.geometry, prototype.identified
    L = rng.uniform(0.5, 0.99, 300) * g.L_f
    p = rng.uniform(0, 2e5, (3, 300))
    L_fc = np.full(shape, g.L_fc)
    batch = GeometryBatch(*(np.full(shape, getattr(g, f)) for f in ("r_e", "r_i", "r_c", "L_fe")), L_fc)
    params = ParameterBatch(*(np.full(shape, getattr(k, f)) for f in ("k", "c_m", "c_e", "c_c")))
    expected = bm.identified_force(L, *p, g, k)
    assert_allclose(bm.identified_force(L, *p, batch, k), expected, rtol=1e-13, atol=1e-9)
    assert_allclose(bm.identified_force(L, *p, batch, params), expected, rtol=1e-13, atol=1e-9)
    assert_allclose(bm.identified_force(L[0], *p[:, 0], batch, params), np.broadcast_to(expected[0], shape),
                    rtol=1e-13)


def test_one_point_of_one_design_equals_the_array_path_and_the_numpy_formulation(rng):
    """Four numbers and one design take the one-point path; it gives the force of the fused kernel's
    array path and of the numpy formulation (forces._force) over random designs, models and points."""
    from bifac3_model.model.forces import _force
    from bifac3_model.model.parameters import NO_CORRECTION, operating_points

    for _ in range(200):
        r_c = rng.uniform(0.01, 0.05)
        r_i, r_e = r_c + rng.uniform(0.002, 0.02), r_c + rng.uniform(0.022, 0.04)
        L_fe = rng.uniform(0.03, 0.3)
        L_fc = L_fe if rng.random() < 0.5 else L_fe * rng.uniform(0.95, 1.05)
        g = bm.Geometry(r_e, r_i, r_c, L_fe, L_fc)
        k = bm.IdentifiedParameters(rng.uniform(0, 1e4), rng.uniform(-0.01, 0.01), rng.uniform(0, 0.3),
                                    rng.uniform(0, 0.3))
        L = float(rng.uniform(0.3, 0.99) * g.L_f)
        p_c, p_i, p_e = (float(v) for v in rng.uniform(-5e4, 3e5, 3))
        for point in ((L, p_c, p_i, p_e), (np.float64(L), int(p_c), p_i, int(p_e))):
            one = bm.identified_force(*point, g, k)
            assert type(one) is np.ndarray and one.shape == () and one.dtype == np.float64
            assert_allclose(one, bm.identified_force(*([v] for v in point), g, k)[0], rtol=1e-14, atol=1e-12)
            expected = _force(operating_points(*point, g), g, k)
            assert_allclose(one, expected, rtol=1e-12, atol=1e-9)
            assert_allclose(bm.ideal_force(*point, g), _force(operating_points(*point, g), g, NO_CORRECTION),
                            rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("point, field", [((10**400, 0, P, P), "L"), ((0.07, 0, -(10**400), P), "p_i"),
                                          ((0.07, True, P, P), "p_c")])
def test_one_point_path_refuses_what_the_array_path_refuses(prototype, point, field):
    g, k = prototype.geometry, prototype.identified
    with pytest.raises(ValueError, match=f"`{field}`"):
        bm.identified_force(*point, g, k)


NOT_NUMBERS = [(True, "booleans"), ([True, False], "booleans"), ("0.07", "text"), (["0.07", "0.08"], "text"),
               ([0.07, "0.08"], "text"), (np.datetime64("2026-12-17"), "dates"), (0.07 + 0j, "complex"),
               ([0.07, None], "None at index 1"), (np.array([0.07, Decimal("0.08"), "x"], dtype=object), "'x' at index 2"),
               (np.ma.masked_array([0.07, 0.08], mask=[False, True]), "1 masked values")]


@pytest.mark.parametrize("value, reason", NOT_NUMBERS)
def test_what_is_not_numbers_is_refused_not_converted(prototype, value, reason):
    """numpy would take True as 1, "0.07" as 0.07, a date as its day count, a complex number as its real part,
    None as NaN and a masked array as its hidden values: every entry point refuses them, naming the argument."""
    g, k = prototype.geometry, prototype.identified
    calls = {"L": lambda v: bm.identified_force(v, 0.0, 1e4, 1e4, g, k),
             "p_i": lambda v: bm.ideal_force(0.07, 0.0, v, 0.0, g),
             "p_e": lambda v: bm.check_validity(0.07, 0.0, 1e4, v, g, k)}
    for field, call in calls.items():
        with pytest.raises(bm.InvalidInputError, match=f"`{field}`.*{reason}"):
            call(value)


def test_numbers_of_every_numeric_kind_are_taken():
    """float32, Decimals in an object array, numpy ints and an unmasked masked array are numbers
    (values exact in binary, so that float32 changes nothing)."""
    g, k = bm.PROTOTYPE.geometry, bm.PROTOTYPE.identified
    want = bm.identified_force(np.array([0.0625, 0.078125]), 0.0, 1e4, 1e4, g, k)
    for L in (np.array([0.0625, 0.078125], dtype=np.float32), np.array([Decimal("0.0625"), Decimal("0.078125")]),
              np.ma.masked_array([0.0625, 0.078125])):
        assert_allclose(bm.identified_force(L, 0, 10_000, np.int64(10_000), g, k), want, rtol=1e-15)


@pytest.mark.parametrize("noise", [(-500.0, 0.0), (float("nan"), 0.0), (float("inf"), 0.0), (10**400, 0.0), 1.0, None,
                                   (5.0, 5.0, 9.0)])
def test_pressure_noise_is_checked(prototype, noise):
    with pytest.raises(ValueError, match="`pressure_noise`"):
        bm.identified_force(0.08, 0.0, 7e4, 7e4, prototype.geometry, prototype.identified, pressure_noise=noise)


def test_a_negative_angle_correction_names_its_own_singularity(prototype):
    """phi_e + c_e = 0 before L = L_f when c_e < 0: eq. (7) gives phi_e = 0.3 rad at L/L_fe = sin(0.3)/0.3."""
    import dataclasses

    g = prototype.geometry
    k = dataclasses.replace(prototype.identified, c_e=-0.3)
    L_straight = math.sin(0.3) / 0.3 * g.L_fe
    assert np.isfinite(bm.identified_force(L_straight * 0.999, 0.0, P, P, g, k))
    with pytest.raises(bm.ModelDomainError, match=r"phi \+ c <= 0 for the external membrane.*c = -0.3 rad"):
        bm.identified_force(L_straight * 1.001, 0.0, P, P, g, k)


@pytest.mark.parametrize("geometry, params, field", [(None, "k", "geometry"), ({"r_e": 0.06}, "k", "geometry"),
                                                     ("g", None, "params"), ("g", "g", "params")])
def test_a_wrong_design_object_is_named(prototype, geometry, params, field):
    g, k = prototype.geometry, prototype.identified
    geometry, params = ({"g": g, "k": k}.get(v, v) if isinstance(v, str) else v for v in (geometry, params))
    with pytest.raises(ValueError, match=f"`{field}` must be"):
        bm.identified_force(0.08, 0.0, P, P, geometry, params)
