import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.optimize import brentq

import bifac3_model as bm
from bifac3_model.design import (
    RapidRequirements,
    characteristic,
    detailed_design,
    figure_10_curves,
    rapid_design,
    tensile_stroke,
)


def _phi(x):
    return brentq(lambda q: math.sin(q) / q - x, 1e-300, math.pi, xtol=1e-300, rtol=8.9e-16)


def verify_with_simplified_model(req, point):
    """Check the recommended point directly with eq. (12) over the working stroke."""
    g = bm.SimplifiedGeometry(r=point.r, L_f=point.L_f)
    L = np.linspace(point.L_min, point.L_max, 400)
    p = req.supply_pressure
    assert_allclose(point.L_max - point.L_min, req.stroke, rtol=1e-12)
    if req.tensile_force:
        assert bm.simplified_force(L, 0, p, p, g).min() >= req.tensile_force * (1 - 1e-9)
    if req.compressive_force:
        pe = 0.0 if req.compression_mode == "compression_a" else p
        assert (-bm.simplified_force(L, p, p, pe, g)).min() >= req.compressive_force * (1 - 1e-9)
    phi = _phi(point.L_min / point.L_f)
    D = 2 * (point.r + point.L_f / (2 * phi) * (1 - math.cos(phi)))
    if req.max_outer_diameter:
        assert D <= req.max_outer_diameter * (1 + 1e-12)
    if req.max_length:
        assert point.L_max <= req.max_length * (1 + 1e-12)
    return D


@pytest.mark.parametrize("criterion", ["smallest_diameter", "shortest", "smallest_volume"])
@pytest.mark.parametrize("mode, x_max", [("compression_a", 0.95), ("compression_b", 0.8)])
def test_rapid_recommendation_meets_every_requirement(criterion, mode, x_max):
    # compression B only pushes where delta cos(phi)/phi < 1, i.e. away from L_f: hence x_max 0.8
    req = RapidRequirements(tensile_force=800, stroke=0.02, compressive_force=300, compression_mode=mode,
                            supply_pressure=400e3, max_outer_diameter=0.3, max_length=0.3, criterion=criterion,
                            max_reduced_length=x_max)
    d = rapid_design(req)
    assert d.recommended is not None and d.recommended.feasible and d.feasible.any()
    verify_with_simplified_model(req, d.recommended)


def test_rapid_criteria_pick_their_optimum():
    base = dict(tensile_force=800, stroke=0.02, compressive_force=300, supply_pressure=400e3)
    pts = {c: rapid_design(RapidRequirements(**base, criterion=c)).recommended for c in
           ("smallest_diameter", "shortest", "smallest_volume")}
    assert pts["smallest_diameter"].outer_diameter <= min(p.outer_diameter for p in pts.values()) * (1 + 1e-9)
    assert pts["shortest"].L_max <= min(p.L_max for p in pts.values()) * (1 + 1e-9)
    assert pts["smallest_volume"].volume <= min(p.volume for p in pts.values()) * (1 + 1e-9)
    # the refined point beats (or equals) every feasible grid point
    d = rapid_design(RapidRequirements(**base, criterion="smallest_diameter"))
    from bifac3_model.design import evaluate_rapid_point
    R, LF = np.meshgrid(d.r_grid, d.L_f_grid, indexing="ij")
    D = evaluate_rapid_point(d.requirements, R, LF)["outer_diameter"]
    assert d.recommended.outer_diameter <= D[d.feasible].min() * (1 + 1e-12)


def test_rapid_infeasible_names_the_requirement():
    req = RapidRequirements(tensile_force=500, stroke=0.02, compressive_force=3000, supply_pressure=300e3,
                            max_outer_diameter=0.05)
    d = rapid_design(req)
    assert d.recommended is None and not d.feasible.any()
    assert set(d.ruled_out_by) == {"outer_diameter"}
    # compression A needs pi r^2 p >= 3000 N: r >= 56.4 mm, so D >= 112.8 mm > 50 mm
    assert d.ruled_out_by["outer_diameter"] < 0.05 / 0.1128 - 1


@pytest.mark.parametrize("kwargs, field", [
    (dict(tensile_force=-1, stroke=0.01), "tensile_force"),
    (dict(tensile_force=100, stroke=0.0), "stroke"),
    (dict(tensile_force=100, stroke=0.01, supply_pressure=-5), "supply_pressure"),
    (dict(tensile_force=100, stroke=0.01, max_reduced_length=0.5), "max_reduced_length"),
    (dict(tensile_force=100, stroke=0.01, criterion="cheapest"), "criterion"),
    (dict(tensile_force=100, stroke=0.01, compression_mode="tension"), "compression_mode"),
    (dict(tensile_force=100, stroke=0.01, max_outer_diameter=float("nan")), "max_outer_diameter"),
    (dict(tensile_force=0, stroke=0.01, compressive_force=0), "tensile_force"),
])
def test_rapid_requirements_validated(kwargs, field):
    with pytest.raises(ValueError, match=f"`{field}`"):
        RapidRequirements(**kwargs)


def test_figure_10_curves():
    c = figure_10_curves([1.0, 2.0], x=[2 / np.pi, 0.9])
    assert_allclose(c["tension"][:, 0], 0.0, atol=1e-15)
    assert_allclose(c["tension"][1, 1], 2 * 2.0 * math.cos(_phi(0.9)) / _phi(0.9), rtol=1e-12)
    assert np.all(c["compression_a"] == -1.0)


def test_detailed_design_of_the_prototype(prototype):
    g = prototype.geometry
    d = detailed_design(g, 75e3)
    assert set(d.curves) == {"tension", "compression_a", "compression_b"}
    # compression A of the ideal model: F = -pi r_i^2 p at every L
    assert_allclose(d.curves["compression_a"].F, -math.pi * g.r_i**2 * 75e3, rtol=1e-12)
    # the stroke is where the ideal tension force vanishes (independent root finding)
    L0 = brentq(lambda L: float(bm.ideal_force(L, 0, 75e3, 75e3, g)), 0.03, g.L_f * 0.999)
    assert_allclose(d.stroke, g.L_f - L0, rtol=1e-9)
    # rapid estimate: simplified model with r = r_e, L_f = L_fc: zero at 2/pi
    assert_allclose(d.rapid_stroke, g.L_fc * (1 - 2 / math.pi), rtol=1e-9)
    assert d.stroke < d.rapid_stroke  # dr = r_e - r_c costs stroke (figure 11)
    assert np.all(d.tension_comparison["ideal"] < d.tension_comparison["rapid"])
    # BiFAC3 compression A beats BiFAC2 compression on the extended part of the stroke; near
    # L/L_f = 2/pi the membranes stop pulling and BiFAC2 pushes on the larger area pi r_e^2
    x, gain = d.tension_comparison["x"], d.bifac2["compression_gain_bifac3"]
    assert np.all(gain[(x >= 0.75) & np.isfinite(gain)] > 1.0)
    assert np.all(np.isnan(gain[x >= 0.9]))  # there BiFAC2 cannot push at all
    assert np.all(d.bifac2["compression"][x >= 0.9] > 0)
    assert d.force_range["max_compressive"] >= math.pi * g.r_i**2 * 75e3 * (1 - 1e-12)


def test_identified_characteristic_and_stroke(prototype):
    g, k = prototype.geometry, prototype.identified
    c = characteristic(g, "tension", 50e3, model="identified", params=k)
    assert_allclose(c.L[-1], g.L_f) and np.isfinite(c.F).all()
    s = tensile_stroke(g, 50e3, model="identified", params=k)
    assert bm.identified_force(g.L_f - s + 1e-6, 0, 50e3, 50e3, g, k) > 0 > bm.identified_force(
        g.L_f - s - 1e-6, 0, 50e3, 50e3, g, k)


def test_the_smallest_envelope_of_an_infeasible_request_does_not_depend_on_the_grid():
    """300 N pull over 12 mm and 200 N push at 600 kPa in a 40 mm diameter: infeasible. The
    smallest outer diameter that would do is reported within 0.1 mm of a brute-force search (a
    1000 x 1000 grid around the optimum, independent of the refinement) at every grid size, where
    the grid's own best was 56.4 mm at 21 points, 51.9 at 121."""
    from bifac3_model.design import RapidRequirements, evaluate_rapid_point, explain, rapid_design

    base = dict(tensile_force=300.0, stroke=0.012, compressive_force=200.0, supply_pressure=600e3)
    req = RapidRequirements(**base, max_outer_diameter=0.040)
    R, LF = np.meshgrid(np.geomspace(0.008, 0.02, 1000), np.geomspace(0.035, 0.09, 1000), indexing="ij")
    ev = evaluate_rapid_point(RapidRequirements(**base), R, LF)
    ok = (ev["margins"]["tensile_force"] >= 0) & (ev["margins"]["compressive_force"] >= 0)
    brute = float(ev["outer_diameter"][ok].min())
    for n in (11, 21, 41, 121, 401):
        d = rapid_design(req, n_grid=n)
        assert d.recommended is None and set(d.ruled_out_by) == {"outer_diameter"}
        reported = req.max_outer_diameter / (1 + d.ruled_out_by["outer_diameter"])
        assert abs(reported - brute) < 1e-4, (n, reported, brute)
        assert f"{reported * 1e3:.4g} mm" in explain(d)


def test_a_limit_approached_beyond_the_search_is_said():
    """No length limit can be met below x_max s / (x_max - 2/pi) (the stroke needs fibres that long
    with a positive tension: a closed form), which is approached as r grows without bound: the
    report gives it and says no finite design reaches it. "shortest" with no diameter limit has no
    best design at all: said, instead of the grid's edge returned silently."""
    from bifac3_model.design import TWO_OVER_PI, RapidRequirements, explain, rapid_design

    base = dict(tensile_force=300.0, stroke=0.012, compressive_force=200.0, supply_pressure=600e3)
    limit = 0.95 * 0.012 / (0.95 - TWO_OVER_PI)
    for n in (21, 121):
        d = rapid_design(RapidRequirements(**base, max_length=0.030), n_grid=n)
        reported = 0.030 / (1 + d.ruled_out_by["length"])
        assert limit <= reported < limit + 3e-4 and "not reached by any finite design" in explain(d)
        shortest = rapid_design(RapidRequirements(**base, criterion="shortest"), n_grid=n)
        assert shortest.recommended is not None and "no best design" in explain(shortest)
        bounded = rapid_design(RapidRequirements(**base, max_outer_diameter=0.09), n_grid=n)
        assert "no best design" not in explain(bounded)


def test_headline_forces_come_from_the_working_range(prototype):
    """The prototype at 75 kPa (ideal model): the working range runs from 2/pi L_f (phi = pi/2,
    closed form) to 0.95 L_f. The largest compressive force in it lies between compression A's
    pi r_i^2 p and compression B's bound pi r_e^2 p (the external membrane, a half circle at
    phi = pi/2, pulls no longer axially); the largest tensile force is the tension at 0.95 L_f,
    far from the 12.9 kN the curve reaches next to L_f. Before: 25 710 N and 2 487 N from where the
    model does not hold."""
    from bifac3_model.design import detailed_design, model_force

    g = prototype.geometry
    p = 75e3
    d = detailed_design(g, p)
    fr = d.force_range
    assert fr["L_min"] == pytest.approx(2 / np.pi * g.L_f, rel=1e-12)
    assert fr["L_max"] == pytest.approx(0.95 * g.L_f, rel=1e-12)
    assert np.pi * g.r_i ** 2 * p <= fr["max_compressive"] <= np.pi * g.r_e ** 2 * p
    assert fr["at_compressive"]["mode"] == "compression_b" and fr["at_compressive"]["L"] >= fr["L_min"]
    top = float(model_force("ideal", np.array([fr["at_tensile"]["L"]]), 0.0, p, p, g)[0])
    assert fr["max_tensile"] == pytest.approx(top) and fr["at_tensile"]["L"] <= fr["L_max"]
    assert fr["max_tensile"] < 0.3 * d.curves["tension"].F.max()
