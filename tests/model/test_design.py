import math

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.optimize import brentq

import bifac3_model as bm
from bifac3_model.design.detailed import characteristic, detailed_design, tensile_stroke
from bifac3_model.design.rapid import figure_10_curves, rapid_design
from bifac3_model.design.requirements import RapidRequirements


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
    assert pts["smallest_volume"].volume <= min(p.volume for p in pts.values()) * (1 + 1e-6)
    # the refined point beats (or equals) every feasible grid point
    d = rapid_design(RapidRequirements(**base, criterion="smallest_diameter"))
    from bifac3_model.design.rapid import evaluate_rapid_point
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


A_RATIO, B_RATIO = 60.1 / 65.8, 50.1 / 65.8  # the prototype's r_i / r_e, r_c / r_e (section 6)


def _starting_geometry_closed_form(R, LF, p, stroke, x_max=0.95):
    """Independent of the library: the ideal model, eq. (16), on r_e = r, r_i = a r, r_c = b r,
    L_fe = L_fc = L_f written out. Tension: p pi [r L_f c (1 + b) - r^2 (1 - b^2)], c = cos(phi)/phi at
    the shortest length (phi from sin(phi)/phi = x by brentq); compression A: p pi a^2 r^2; the
    central membrane's bulge L_f (1 - cos phi) / (2 phi) must stay below b r, phi <= pi/2."""
    from scipy.optimize import brentq

    x_min = x_max - stroke / LF
    usable = x_min >= 2 / np.pi
    x = np.where(usable, x_min, x_max)
    xs = np.unique(x)
    phis = np.array([brentq(lambda f, v=v: np.sin(f) / f - v, 1e-12, np.pi - 1e-12, xtol=1e-15) for v in xs])
    phi = phis[np.searchsorted(xs, x)]
    c = np.cos(phi) / phi
    sag = LF * (1 - np.cos(phi)) / (2 * phi)
    tension = p * np.pi * (R * LF * c * (1 + B_RATIO) - R**2 * (1 - B_RATIO**2))
    return {"usable": usable & (sag < B_RATIO * R), "tension": tension, "compression_a": p * np.pi * A_RATIO**2 * R**2,
            "D": 2 * (R + sag), "L_max": x_max * LF}


def test_the_smallest_envelope_of_an_infeasible_request_does_not_depend_on_the_grid():
    """300 N pull over 12 mm and 200 N push at 600 kPa in a 40 mm diameter: infeasible. The
    smallest outer diameter that would do (starting geometry, ideal model, no contact with the axis)
    is reported within 0.1 mm of a brute-force search (a 1000 x 1000 grid around the optimum, on a
    closed form written out here) at every grid size, where the grid's own best is 56.4 mm at 21
    points, 51.9 at 121 (simplified model)."""
    from bifac3_model.design.rapid import explain, rapid_design
    from bifac3_model.design.requirements import RapidRequirements

    base = dict(tensile_force=300.0, stroke=0.012, compressive_force=200.0, supply_pressure=600e3)
    req = RapidRequirements(**base, max_outer_diameter=0.040)
    R, LF = np.meshgrid(np.geomspace(0.018, 0.024, 1000), np.geomspace(0.048, 0.062, 1000), indexing="ij")
    cf = _starting_geometry_closed_form(R, LF, 600e3, 0.012)
    ok = cf["usable"] & (cf["tension"] >= 300) & (cf["compression_a"] >= 200)
    brute = float(cf["D"][ok].min())
    assert 0.06 < brute < 0.08  # the optimum lies inside the brute-force window
    for n in (11, 21, 41, 121, 401):
        d = rapid_design(req, n_grid=n)
        assert d.recommended is None and set(d.ruled_out_by) == {"outer_diameter"}
        reported = req.max_outer_diameter / (1 + d.ruled_out_by["outer_diameter"])
        assert abs(reported - brute) < 1e-4, (n, reported, brute)
        assert f"{reported * 1e3:.4g} mm" in explain(d)


def test_the_shortest_design_is_a_finite_optimum_at_every_grid_size():
    """The simplified model's shortest design lies at r -> infinity; the ideal model on the starting
    geometry loses tension as r grows (the r^2 (1 - b^2) term), so the shortest length is reached by
    a finite design: the smallest length for 300 N / 12 mm / 200 N at 600 kPa matches the brute
    force within 0.1 mm, as the limit of a 30 mm request and as the "shortest" recommendation, at
    every grid size; for a push only, the length is the half-circle bound x_max s / (x_max - 2/pi)
    (a closed form) and the slimmest radius there is chosen, whatever the grid."""
    from bifac3_model.design.rapid import explain, rapid_design
    from bifac3_model.design.requirements import RapidRequirements
    from bifac3_model.model.geometry import TWO_OVER_PI

    base = dict(tensile_force=300.0, stroke=0.012, compressive_force=200.0, supply_pressure=600e3)
    R, LF = np.meshgrid(np.geomspace(0.015, 0.03, 1000), np.geomspace(0.050, 0.058, 1000), indexing="ij")
    cf = _starting_geometry_closed_form(R, LF, 600e3, 0.012)
    ok = cf["usable"] & (cf["tension"] >= 300) & (cf["compression_a"] >= 200)
    brute = float(cf["L_max"][ok].min())
    push_only_limit = 0.95 * 0.012 / (0.95 - TWO_OVER_PI)
    radii = []
    for n in (21, 121):
        d = rapid_design(RapidRequirements(**base, max_length=0.030), n_grid=n)
        reported = 0.030 / (1 + d.ruled_out_by["length"])
        assert abs(reported - brute) < 1e-4 and "not reached by any finite design" not in explain(d)
        shortest = rapid_design(RapidRequirements(**base, criterion="shortest"), n_grid=n)
        assert abs(shortest.recommended.L_max - brute) < 1e-4 and shortest.check.passed
        assert "no best design" not in explain(shortest)
        push = rapid_design(RapidRequirements(**(base | {"tensile_force": 0.0}), criterion="shortest"), n_grid=n)
        assert abs(push.recommended.L_max - push_only_limit) < 1e-6 and push.check.passed
        radii.append(push.recommended.r)
    assert radii[0] == pytest.approx(radii[1], rel=1e-6)


def test_headline_forces_come_from_the_working_range(prototype):
    """The prototype at 75 kPa (ideal model): the working range runs from the start of the tensile
    stroke - where eq. (16)'s tension vanishes, cos(phi)/phi = (r_e - r_c) / L_f for equal fibre
    lengths (closed form, phi by brentq) - to 0.95 L_f. The largest compressive force in it is
    compression A's pi r_i^2 p (compression B pushes less there, as the paper says; below the stroke,
    near phi = pi/2, it would reach towards pi r_e^2 p); the largest tensile force is the tension at
    0.95 L_f, far from the 12.9 kN the curve reaches next to L_f (over the whole curve they would be
    25 710 N and 2 487 N, from where the model does not hold)."""
    from bifac3_model.design.detailed import detailed_design, model_force

    g = prototype.geometry
    p = 75e3
    d = detailed_design(g, p)
    fr = d.force_range
    phi0 = brentq(lambda f: np.cos(f) / f - (g.r_e - g.r_c) / g.L_f, 0.1, np.pi / 2)
    assert fr["L_min"] == pytest.approx(np.sin(phi0) / phi0 * g.L_f, rel=1e-9)
    assert fr["L_max"] == pytest.approx(0.95 * g.L_f, rel=1e-12)
    assert fr["max_compressive"] == pytest.approx(np.pi * g.r_i ** 2 * p, rel=1e-9)
    assert fr["at_compressive"]["mode"] == "compression_a" and fr["at_compressive"]["L"] >= fr["L_min"]
    b = d.curves["compression_b"]
    inside = (b.L >= fr["L_min"]) & (b.L <= fr["L_max"])
    assert np.all(-b.F[inside] < np.pi * g.r_i ** 2 * p)  # compression A pushes harder over the stroke
    top = float(model_force("ideal", np.array([fr["at_tensile"]["L"]]), 0.0, p, p, g)[0])
    assert fr["max_tensile"] == pytest.approx(top) and fr["at_tensile"]["L"] <= fr["L_max"]
    assert fr["max_tensile"] < 0.3 * d.curves["tension"].F.max()


def test_identified_headline_forces_stay_within_compression_a_and_the_stiffness(prototype):
    """Stage 3 (identified model, prototype at 25, 50, 75 kPa): over the working range at each
    pressure (from the identified tensile stroke's start, where eq. (21)'s tension vanishes) the
    largest push is compression A's, pi r_i^2 p - F_k, at most pi r_i^2 p + k (L_f - c_m - L_min)
    (eq. (18) written out); compression B's larger push below the stroke is left out."""
    from bifac3_model.design.detailed import characteristic, force_range

    g, k = prototype.geometry, prototype.identified
    curves = [characteristic(g, m, p, model="identified", params=k)
              for m in ("tension", "compression_a", "compression_b") for p in (25e3, 50e3, 75e3)]
    fr = force_range(curves, g, k)
    p = fr["at_compressive"]["pressure"]
    L = fr["at_compressive"]["L"]
    assert p == 75e3 and fr["at_compressive"]["mode"] == "compression_a"
    assert fr["max_compressive"] == pytest.approx(np.pi * g.r_i ** 2 * p - k.k * (L - g.L_f + k.c_m), rel=1e-9)
    assert fr["max_compressive"] <= np.pi * g.r_i ** 2 * p + k.k * (g.L_f - k.c_m - fr["L_min"])
    tension_75 = next(c for c in curves if c.mode == "tension" and c.pressure == 75e3)
    start = tension_75.L[np.argmax(tension_75.F > 0)]  # the first sample with a pull
    assert abs(fr["L_min"] - start) <= (tension_75.L[1] - tension_75.L[0])
